"""smores' JSON documents: the core's dataclasses to and from plain JSON.

Formats (schemas under ``schemas/``):

* ``smores.unfolded/1`` - topology, root tau, CN table, depths, unfolded poses;
* ``smores.assigned/1`` - plus the floor, m_tau, f: V -> M, its cost, targets;
* ``smores.plan/1``     - plus the groups of Algorithm 2 (and, with ``--deploy``, the deploy phase);
* ``smores.deploy/1``   - joint trajectories from the flat assembly to the working pose (issue 18).

A topology's working pose (``joints:``) travels in ``topology.joints`` of
every document, so a plan can be deployed without its YAML.

Ids keep their YAML type as values; object keys are strings and are mapped
back to typed ids through the typed id lists each document carries
(``topology.modules`` for targets, ``initial`` for physical modules).
"""

from __future__ import annotations

import numpy as np

from smores_cli.core import (
    Action,
    Assignment,
    Choreography,
    Connection,
    Deployment,
    Dof,
    Face,
    Floor,
    Group,
    InputError,
    JointAngles,
    Kinematics,
    Plan,
    Poses,
    ScheduledAction,
    Topology,
    Unfolding,
    check_id,
    check_initial_connections,
    check_structure,
    unfold,
)

__all__ = [
    "ASSIGNED",
    "DEPLOY",
    "PLAN",
    "REPORT",
    "UNFOLDED",
    "assigned_document",
    "check_document",
    "deploy_document",
    "plan_document",
    "read_assignment",
    "read_deployment",
    "read_initial_connections",
    "read_plan",
    "read_unfolding",
    "reconfiguration_document",
    "report_document",
    "root_document",
    "unfolded_document",
    "validation_document",
    "working_pose_document",
]

UNFOLDED, ASSIGNED, PLAN = "smores.unfolded/1", "smores.assigned/1", "smores.plan/1"
REPORT = "smores.report/1"
DEPLOY = "smores.deploy/1"


def _pose(row) -> dict:
    return {"x": float(row[0]), "y": float(row[1]), "theta": float(row[2])}


def _poses_object(poses: Poses) -> dict:
    return {str(m): _pose(poses.array[i]) for i, m in enumerate(poses.ids)}


def _poses_list(poses: Poses) -> list:
    return [{"id": m, **_pose(poses.array[i])} for i, m in enumerate(poses.ids)]


def _connection(c: Connection) -> dict:
    out = {"a": c.a, "face_a": c.face_a.value, "b": c.b, "face_b": c.face_b.value}
    if c.orientation is not None:
        out["orientation"] = c.orientation
    return out


def _angles(a: JointAngles) -> dict:
    return {d.key: float(a.of(d)) for d in (Dof.PAN, Dof.TILT, Dof.LEFT, Dof.RIGHT)}


def _topology(t: Topology) -> dict:
    out = {"modules": list(t.modules), "connections": [_connection(c) for c in t.connections]}
    if t.dropped:
        out["dropped_connections"] = [_connection(c) for c in t.dropped]
    if t.joints:
        out["joints"] = {str(m): _angles(a) for m, a in t.joints}
    return out


def root_document(u: Unfolding) -> dict:
    """``smores root`` output: ``{"root": tau, "cn": {module: {face: count}}}`` (Algorithm 1)."""
    return {"root": u.root, "cn": {str(v): {f.value: u.cn[v][f] for f in Face} for v in u.topology.modules}}


def validation_document(u: Unfolding, floor: Floor | None = None, working=None) -> dict:
    """``smores validate`` output: a summary of a valid topology (and floor); with ``working`` (a
    :class:`~smores_cli.core.WorkingPose`, when the topology has ``joints:``) its ``working_pose``."""
    doc = {
        "format": "smores.validation/1",
        "valid": True,
        "name": u.topology.name,
        "modules": len(u.topology.modules),
        "connections": len(u.topology.connections),
        "root": u.root,
        "depth": u.tree.height,
        "dropped_connections": [_connection(c) for c in u.topology.dropped],
    }
    if floor is not None:
        doc["helpers"] = len(floor.helpers)
    if working is not None:
        doc["working_pose"] = working_pose_document(working)
    return doc


def _num(x: float) -> float:
    """A load or length as the documents give it: to 1e-6 (N, N m, m), no negative zero."""
    return round(float(x), 6) + 0.0


def working_pose_document(wp) -> dict:
    """The ``working_pose`` of ``smores validate``: the posture of the topology's ``joints:`` on the floor, its
    collisions, contacts, stability and the static load on every joint and connection (docs/joints.md)."""
    m = wp.posture.model
    com = wp.centre_of_mass
    return {
        "module": {"mass": m.mass, "connector_pull": m.connector_pull, "connector_bending": m.connector_bending,
                   "torque": {"TILT": m.tilt_torque, "PAN": m.pan_torque, "LEFT": m.wheel_torque,
                              "RIGHT": m.wheel_torque}},
        "lift": _num(wp.lift),
        "collisions": [{"a": c.a, "b": c.b, "depth": _num(c.depth)} for c in wp.collisions],
        "contacts": list(wp.contacts),
        "centre_of_mass": {"x": _num(com[0]), "y": _num(com[1]), "z": _num(com[2])},
        "stable": wp.stable,
        "stability_margin": _num(wp.margin),
        "joints": [{"module": j.module, "dof": j.dof.value, "torque": _num(j.torque), "limit": j.limit,
                    "overloaded": j.overloaded} for j in wp.joint_loads],
        "connections": [_connection(c.connection) | {
            "pull": _num(c.pull), "shear": _num(c.shear), "bending": _num(c.bending), "torsion": _num(c.torsion),
            "pull_limit": c.pull_limit, "bending_limit": c.bending_limit, "overloaded": c.overloaded}
            for c in wp.connection_loads],
        "overloaded": len(wp.overloads()),
    }


def _header(fmt: str, t: Topology) -> dict:
    return {"format": fmt, "name": t.name, "module_width": t.module_width, "topology": _topology(t)}


def unfolded_document(u: Unfolding) -> dict:
    """``smores.unfolded/1``: the target unfolded from its root (Eq. 2), poses in tau's frame."""
    doc = _header(UNFOLDED, u.topology)
    doc["root"] = u.root
    doc["depth"] = {str(v): u.tree.depth[v] for v in u.tree.order}
    doc["cn"] = root_document(u)["cn"]
    doc["unfolded"] = _poses_object(u.poses())
    return doc


def _assignment_body(a: Assignment) -> dict:
    doc = _header(ASSIGNED, a.unfolding.topology)
    doc["initial"] = {"modules": _poses_list(a.floor.modules), "helpers": _poses_list(a.floor.helpers)}
    doc["root"] = {"target": a.unfolding.root, "module": a.root_module}
    doc["assignment"] = {str(v): m for v, m in a.mapping.items()}
    doc["assignment_cost"] = a.cost
    doc["targets"] = _poses_object(a.targets)
    return doc


def assigned_document(a: Assignment) -> dict:
    """``smores.assigned/1``: f: V -> M (Sec. 5.1) with every module's world target pose."""
    return _assignment_body(a)


ROUND = 9
"""Decimals kept for route rows and schedule times (nanometres, nanoseconds)."""


def plan_document(p: Plan) -> dict:
    """``smores.plan/1``: the assignment, the parallel groups of Algorithm 2 and, when routed,
    ``routes``, ``schedule``, ``makespan``, ``kinematics`` and ``schedule_mode``."""
    doc = _assignment_body(p.assignment)
    doc["format"] = PLAN
    doc["groups"] = [
        {"depth": g.depth, "actions": [{"module": a.module, "face": a.face.value, "to": a.to,
                                        "to_face": a.to_face.value, "helper": a.helper} for a in g.actions]}
        for g in p.groups
    ]
    c = p.choreography
    if c is not None:
        doc["schedule_mode"] = c.mode
        doc["kinematics"] = {"speed": c.kinematics.speed, "turn_rate": c.kinematics.turn_rate,
                             "approach_speed": c.kinematics.approach_speed, "dock_time": c.kinematics.dock_time,
                             "cell": c.kinematics.cell}
        doc["makespan"] = round(c.makespan, ROUND)
        doc["schedule"] = [_scheduled(s) for s in c.schedule]
        doc["routes"] = {str(e): [[round(float(v), ROUND) for v in row] for row in rows]
                         for e, rows in c.routes.items()}
    return doc


def reconfiguration_document(r) -> dict:
    """``smores.plan/1`` of a reconfiguration (Sec. 6.4): the assembly plan of the goal (``topology``; its
    ``groups`` skip the kept connections) plus ``mapping`` (f: initial id -> goal id), ``mapping_exact``
    (whether f is proven to keep the most connections), ``kept`` (their number), ``initial_connections``
    (G_i, physical ids) and ``undock`` (run before every dock)."""
    doc = plan_document(r.plan)
    doc["mapping"] = {str(p): g for p, g in r.mapping.f.items()}
    doc["mapping_exact"] = r.mapping.exact
    doc["kept"] = len(r.initial.connections) - len(r.undock)  # what the plan keeps (<= what f keeps)
    doc["initial_connections"] = [_connection(c) for c in r.initial.connections]
    doc["undock"] = [{"module": u.module, "face": u.face.value, "to": u.to, "to_face": u.to_face.value}
                     for u in r.undock]
    return doc


def read_initial_connections(doc: dict, plan=None) -> tuple:
    """``(initial, undock)`` of a reconfiguration plan document (empty for an assembly plan): connections
    as ``(a, face_a, b, face_b)`` with :class:`Face` values; with ``plan`` (the document's, :func:`read_plan`),
    held to its floor (:func:`smores_cli.core.check_initial_connections`).

    Raises
    ------
    InputError
        Naming the field (``undock[0].face``) when ``initial_connections`` or ``undock`` is not a list of
        connections: objects with two module ids and two faces (TOP, BOTTOM, LEFT, RIGHT); with ``plan``,
        when one names a module off the floor, a module to itself, a face twice or faces apart.
    """
    def rows(name, a, fa, b, fb):
        items = doc.get(name, [])
        if not isinstance(items, list):
            raise InputError(f"{name} is not a list", field=name, expected="a list of connections")
        out = []
        for i, c in enumerate(items):
            if not isinstance(c, dict):
                raise InputError("not an object", field=f"{name}[{i}]", expected=f"{{{a}, {fa}, {b}, {fb}}}")
            for key in (a, b):
                if isinstance(c.get(key), bool) or not isinstance(c.get(key), (int, str)):
                    raise InputError(f"{c.get(key)!r} is not a module id", field=f"{name}[{i}].{key}",
                                     expected="an integer or a string")
            for key in (fa, fb):
                if c.get(key) not in _FACES:
                    raise InputError(f"{c.get(key)!r} is not a face", field=f"{name}[{i}].{key}",
                                     expected="TOP, BOTTOM, LEFT or RIGHT")
            out.append((c[a], Face(c[fa]), c[b], Face(c[fb])))
        return out
    initial, undock = (rows("initial_connections", "a", "face_a", "b", "face_b"),
                       rows("undock", "module", "face", "to", "to_face"))
    if plan is not None:
        check_initial_connections(plan.assignment.floor, plan.assignment.unfolding.topology.module_width, initial,
                                  undock)
    return initial, undock


_FACES = {f.value for f in Face}


def _scheduled(s: ScheduledAction) -> dict:
    out = {"module": s.module, "to": s.to, "start": round(s.start, ROUND), "approach": round(s.approach, ROUND),
           "docked": round(s.docked, ROUND)}
    if s.helper is not None:
        out.update(helper=s.helper, pickup=round(s.pickup, ROUND), release=round(s.release, ROUND))
    return out


def report_document(outcome, world: str) -> dict:
    """``smores.report/1``: what a run of a plan did (``smores simulate``, ``smores execute``); seconds of
    world time (simulated or wall), ``realtime_factor`` = world time / wall time."""
    def t(x):
        return None if x is None else round(x, ROUND)
    return {
        "format": REPORT,
        "world": world,
        "success": outcome.success,
        "message": outcome.message,
        "makespan": t(outcome.makespan),
        "connections": outcome.connections,
        "actions": [{"module": r.module, "to": r.to, "helper": r.helper, "outcome": r.outcome,
                     "retries": r.retries, "start": t(r.start), "aligned": t(r.aligned), "docked": t(r.docked)}
                    for r in outcome.actions],
        "sim_time": t(outcome.sim_time),
        "wall_time": round(outcome.wall_time, 3),
        "realtime_factor": round(outcome.sim_time / outcome.wall_time, 2) if outcome.wall_time > 0 else None,
        "interrupted": outcome.interrupted,
        "final_poses": {str(e): [round(float(v), ROUND) for v in p] for e, p in outcome.final_poses.items()},
    }


def _load(load, t) -> dict:
    """A peak load of a deploy check as the document gives it."""
    if load is None:
        return None
    if hasattr(load, "dof"):
        return {"module": load.module, "dof": load.dof.value, "torque": _num(load.torque), "limit": load.limit,
                "time": round(t, ROUND)}
    return _connection(load.connection) | {"pull": _num(load.pull), "bending": _num(load.bending),
                                           "pull_limit": load.pull_limit, "bending_limit": load.bending_limit,
                                           "time": round(t, ROUND)}


def deploy_document(deployment: Deployment, name: str, check=None) -> dict:
    """``smores.deploy/1``: the deploy phase's joint trajectories (s, rad), its working pose and, with
    ``check`` (a :class:`~smores_cli.verify.DeployCheck`), what the independent check found; schema-checked."""
    doc = {
        "format": DEPLOY,
        "name": name,
        "duration": round(deployment.duration, ROUND),
        "joint_speed": deployment.joint_speed,
        "staging": deployment.staging,
        "trajectories": [{"module": m, "dof": Dof(d).key,
                          "samples": [[round(float(t), ROUND), round(float(a), ROUND)] for t, a in rows]}
                         for (m, d), rows in deployment.trajectories.items()],
        "working": {str(m): _angles(a) for m, a in deployment.working.items()},
    }
    if check is not None:
        margin = None if np.isnan(check.least_margin) else _num(check.least_margin)
        doc["check"] = {"ok": check.ok, "samples": check.samples, "step": check.step, "least_margin": margin,
                        "peak_joint": _load(check.peak_joint, check.peak_joint_time),
                        "peak_connection": _load(check.peak_connection, check.peak_connection_time),
                        "violations": [{"kind": v.kind, "message": v.message,
                                        "time": None if v.time is None else round(v.time, ROUND)}
                                       for v in check.violations]}
    from .schemas import check as schema_check
    from .yaml_source import Source

    schema_check(doc, "deploy", Source(f"<{DEPLOY}>"))
    return doc


def read_deployment(doc: dict, modules: tuple = (), field: str = "") -> Deployment:
    """Rebuild a :class:`~smores_cli.core.Deployment` from a ``smores.deploy/1`` document (schema-checked; errors
    name the field under ``field``, e.g. ``deploy`` for a plan's deploy phase); ids of ``working`` are typed by
    ``modules`` (a plan's topology) or by the trajectories' ids, and with ``modules`` every trajectory must be of
    one of them."""
    from .schemas import check as schema_check
    from .yaml_source import Source

    prefix = f"{field}." if field else ""
    schema_check(doc, "deploy", Source(""), within=field)
    ids = list(modules) + [t["module"] for t in doc["trajectories"]]
    trajectories = {}
    for i, t in enumerate(doc["trajectories"]):
        if modules and t["module"] not in modules:
            raise InputError(f"{t['module']!r} is not a module of the topology", field=f"{prefix}trajectories[{i}].module",
                             expected="a module id of topology.modules (ids keep their JSON type)")
        key = (t["module"], Dof(t["dof"].upper()))
        if key in trajectories:
            raise InputError(f"{key[1].value} of module {t['module']!r} has two trajectories",
                             field=f"{prefix}trajectories[{i}]", expected="one trajectory per joint")
        trajectories[key] = np.array(t["samples"], dtype=float).reshape(-1, 2)
    working = {}
    for k, a in doc["working"].items():
        table = {str(m): m for m in ids}
        working[table.get(k, k)] = JointAngles(**a)
    return Deployment(trajectories, float(doc["duration"]), working, float(doc["joint_speed"]), doc["staging"])


def check_document(violations) -> dict:
    """``smores check`` output: ``{"format": "smores.check/1", "ok", "violations": [...]}`` (first 100)."""
    return {"format": "smores.check/1", "ok": not violations, "count": len(violations),
            "violations": [{"kind": v.kind, "message": v.message, "modules": list(v.modules),
                            "time": None if v.time is None else round(v.time, ROUND)} for v in violations[:100]]}


# --------------------------------------------------------------------------- reading


def _read_topology(doc: dict) -> Topology:
    t = doc["topology"]

    def conn(c):
        return Connection(c["a"], Face(c["face_a"]), c["b"], Face(c["face_b"]), c.get("orientation"))

    modules = tuple(t["modules"])
    joints = tuple((_typed(modules, k, f"topology.joints.{k}"), JointAngles(**a))
                   for k, a in t.get("joints", {}).items())
    return Topology(name=doc["name"], module_width=float(doc["module_width"]), modules=modules,
                    connections=tuple(conn(c) for c in t["connections"]),
                    dropped=tuple(conn(c) for c in t.get("dropped_connections", [])), joints=joints)


def _typed(ids, key: str, field: str):
    table = {str(m): m for m in ids}
    if key not in table:
        raise InputError(f"unknown module id {key!r}", field=field, expected="an id of this document")
    return table[key]


def read_unfolding(doc: dict) -> Unfolding:
    """Rebuild the :class:`Unfolding` of an unfolded, assigned or plan document.

    The unfolding is recomputed from the topology and the stored root, so it
    is consistent whatever the document says besides.
    """
    topology = _read_topology(doc)
    root = doc["root"]["target"] if isinstance(doc["root"], dict) else doc["root"]
    if root not in topology.modules:
        raise InputError(f"root {root!r} is not a module of the topology", field="root")
    try:
        return unfold(check_structure(topology), root=root)
    except InputError as err:  # fields of a document's topology live under "topology."
        raise InputError(err.message, field=f"topology.{err.field}" if err.field else "topology",
                         expected=err.expected) from None


def _read_poses(rows: list, group: str) -> Poses:
    for i, r in enumerate(rows):  # the ids go on the wire: the protocol's limit, as at load of a poses file
        check_id(r["id"], f"initial.{group}[{i}].id", "poses")
    return Poses(tuple(r["id"] for r in rows), np.array([[r["x"], r["y"], r["theta"]] for r in rows], dtype=float))


def read_assignment(doc: dict) -> Assignment:
    """Rebuild the :class:`Assignment` of an assigned or plan document."""
    unfolding = read_unfolding(doc)
    floor = Floor(modules=_read_poses(doc["initial"]["modules"], "modules"),
                  helpers=_read_poses(doc["initial"].get("helpers", []), "helpers"))
    targets = unfolding.topology.modules
    mapping = {_typed(targets, k, f"assignment.{k}"): m for k, m in doc["assignment"].items()}
    if set(mapping) != set(targets) or sorted(map(str, mapping.values())) != sorted(map(str, floor.modules.ids)):
        raise InputError("the assignment is not one-to-one between target and physical modules", field="assignment")
    rows = []
    for m in floor.modules.ids:
        t = doc["targets"].get(str(m))
        if t is None:
            raise InputError(f"no target pose for module {m!r}", field="targets")
        rows.append([t["x"], t["y"], t["theta"]])
    m_tau = doc["root"]["module"]
    if mapping.get(unfolding.root) != m_tau:
        raise InputError(f"root module {m_tau!r} is not the module assigned to the root {unfolding.root!r}",
                         field="root.module", expected=repr(mapping.get(unfolding.root)))
    return Assignment(unfolding=unfolding, floor=floor, root_module=m_tau,
                      mapping={v: mapping[v] for v in targets}, cost=float(doc["assignment_cost"]),
                      targets=Poses(floor.modules.ids, np.array(rows, dtype=float)))


def read_plan(doc: dict) -> Plan:
    """Rebuild a :class:`Plan` from a ``smores.plan/1`` document."""
    groups = tuple(
        Group(depth=g["depth"], actions=tuple(
            Action(module=a["module"], face=Face(a["face"]), to=a["to"], to_face=Face(a["to_face"]), helper=a.get("helper"))
            for a in g["actions"]))
        for g in doc["groups"]
    )
    assignment = read_assignment(doc)
    return Plan(assignment=assignment, groups=groups, choreography=_read_choreography(doc, assignment))


def _read_choreography(doc: dict, assignment: Assignment) -> Choreography | None:
    if "routes" not in doc:
        return None
    ids = list(assignment.floor.modules.ids) + list(assignment.floor.helpers.ids)
    routes = {_typed(ids, k, f"routes.{k}"): np.array(rows, dtype=float).reshape(-1, 4)
              for k, rows in doc["routes"].items()}
    schedule = tuple(ScheduledAction(s["module"], s["to"], s["start"], s["approach"], s["docked"], s.get("helper"),
                                     s.get("pickup"), s.get("release")) for s in doc.get("schedule", []))
    kin = Kinematics(**doc["kinematics"]) if "kinematics" in doc else Kinematics()
    return Choreography(routes=routes, schedule=schedule, makespan=float(doc.get("makespan", 0.0)),
                        kinematics=kin, mode=doc.get("schedule_mode", "pipelined"))
