"""Validate a target topology against the self-assembly model (Sec. 4.1-4.2, Definition 1).

Checks, in order:

1. at least one module, positive module width, unique ids of 1 to :data:`MAX_ID_BYTES` bytes;
2. every connection joins two known, distinct modules;
3. each face of a module is used at most once;
4. no BOTTOM-BOTTOM connection with Orientation 1 (Fig. 3b, excluded in Sec. 4.2);
5. the graph is a tree: connected (Definition 1, condition 1) and without
   loops (|E| = |V| - 1).  With ``spanning_tree=True`` loop-closing
   connections are dropped (Sec. 4.1: "converted into an acyclic configuration
   by running a spanning tree algorithm") and reported;
6. it unfolds onto the plane with every centre at a unique location
   (conditions 2-3; done by :func:`smores_cli.core.unfolding.unfold`);
7. the working pose, if given (``joints:``): known modules, each once, finite
   angles, TILT within +-90 deg (Sec. 3; :func:`check_joints`).

Errors carry the YAML field path (``connections[2].face_b``) so the I/O edge
can point at the line.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from .dofs import TILT_LIMIT, TILT_SLACK, Dof
from .errors import InputError
from .geometry import ACCEPT_ANGLE, ACCEPT_NORMAL, ACCEPT_PARALLEL, Face, face_gap, mates, wrap_angle
from .model import Floor, Kinematics, Plan, Topology, Unfolding
from .unfolding import unfold

__all__ = ["MAX_FLOOR_EXTENT", "MAX_ID_BYTES", "MAX_MANOEUVRE_STEPS", "OVERLAP_TOLERANCE", "TARGET_TOLERANCE",
           "check_floor", "check_id", "check_initial_connections", "check_joints", "check_kinematics",
           "check_plan_inputs", "check_plan_references", "check_poses", "check_structure", "check_targets",
           "overlapping", "validate"]

MAX_ID_BYTES = 64
"""Longest module id, bytes of UTF-8 of its text (``str(id)``): the hardware protocol's limit (docs/protocol.md)."""

MAX_FLOOR_EXTENT = 1000
"""Module widths the floor's centres may span along x or y (80 m for SMORES-EP): the routing grid covers them."""


def _topology_error(message, **kw):
    return InputError(message, subject="topology", **kw)


def _poses_error(message, **kw):
    return InputError(message, subject="poses", **kw)


class _DisjointSet:
    def __init__(self, items):
        self.parent = {x: x for x in items}

    def find(self, x):
        root = x
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[x] != root:
            self.parent[x], x = root, self.parent[x]
        return root

    def union(self, a, b) -> bool:
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[ra] = rb
        return True


def check_structure(topology: Topology, spanning_tree: bool = False) -> Topology:
    """Checks 1-5 and 7 above.

    Parameters
    ----------
    topology : Topology
    spanning_tree : bool
        Drop loop-closing connections (later ones in file order) instead of failing.

    Returns
    -------
    Topology
        ``topology`` itself, or a copy whose ``dropped`` lists the removed connections.

    Raises
    ------
    InputError
        Naming the offending field and modules.
    """
    if not topology.modules:
        raise _topology_error("the topology has no modules", field="modules", expected="at least one module")
    w = topology.module_width
    if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0):
        raise _topology_error(f"module width {w!r} is not a positive finite number", field="module_width",
                         expected="a positive number of metres, e.g. 0.08")
    seen = {}
    for i, m in enumerate(topology.modules):
        check_id(m, f"modules[{i}]", "topology")
        key = str(m)
        if key in seen:
            raise _topology_error(f"module id {m!r} is listed twice (also modules[{seen[key]}])",
                             field=f"modules[{i}]", expected="unique module ids")
        seen[key] = i
    known = set(topology.modules)
    used = {}
    dsu = _DisjointSet(topology.modules)
    kept, dropped = [], []
    for i, c in enumerate(topology.connections):
        for side, m in (("a", c.a), ("b", c.b)):
            if m not in known:
                raise _topology_error(f"connection refers to unknown module {m!r}", field=f"connections[{i}].{side}",
                                 expected="an id listed under modules")
        if c.a == c.b:
            raise _topology_error(f"module {c.a!r} is connected to itself", field=f"connections[{i}]",
                             expected="two different modules")
        for side, m, f in (("a", c.a, c.face_a), ("b", c.b, c.face_b)):
            if (m, f) in used:
                raise _topology_error(f"face {f.value} of module {m!r} is used twice (also connections[{used[(m, f)]}])",
                                 field=f"connections[{i}].face_{side}", expected="each face in at most one connection")
            used[(m, f)] = i
        if c.face_a is Face.BOTTOM and c.face_b is Face.BOTTOM and c.orientation == 1:
            raise _topology_error(f"BOTTOM-BOTTOM connection between {c.a!r} and {c.b!r} has orientation 1, "
                             "which cannot be self-assembled on the floor (Sec. 4.2, Fig. 3b)",
                             field=f"connections[{i}].orientation", expected="orientation 0")
        if dsu.union(c.a, c.b):
            kept.append(c)
        elif spanning_tree:
            dropped.append(c)
        else:
            raise _topology_error(f"connection {c.a!r}-{c.b!r} closes a loop: the topology is not a tree "
                             "(use --spanning-tree to drop loop-closing connections)",
                             field=f"connections[{i}]", expected="a tree, |E| = |V| - 1")
    first = dsu.find(topology.modules[0])
    for i, m in enumerate(topology.modules):
        if dsu.find(m) != first:
            raise _topology_error(f"module {m!r} is not connected to module {topology.modules[0]!r}: "
                             "the topology is disconnected (Definition 1)", field=f"modules[{i}]",
                             expected="a connected topology")
    check_joints(topology)
    if dropped:
        return replace(topology, connections=tuple(kept), dropped=tuple(dropped))
    return topology


def check_joints(topology: Topology) -> None:
    """Check the working pose (``topology.joints``): every module known and listed once, every angle a finite
    number of radians, TILT within +-90 deg (Sec. 3, :data:`~smores_cli.core.dofs.TILT_LIMIT`).

    Raises
    ------
    InputError
        Naming the field (``joints.<id>.tilt``).
    """
    known = {str(m) for m in topology.modules}
    seen = set()
    for m, angles in topology.joints:
        field = f"joints.{m}"
        if str(m) not in known:
            raise _topology_error(f"joint angles for unknown module {m!r}", field=field,
                                  expected="an id listed under modules")
        if str(m) in seen:
            raise _topology_error(f"module {m!r} has joint angles twice", field=field,
                                  expected="each module once under joints")
        seen.add(str(m))
        for dof in Dof:
            value = angles.of(dof)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise _topology_error(f"{value!r} is not a finite number", field=f"{field}.{dof.key}",
                                      expected="an angle in radians")
            if dof is Dof.TILT and abs(value) > TILT_LIMIT + TILT_SLACK:
                raise _topology_error(f"TILT {value!r} rad ({math.degrees(value):.1f} deg) is beyond +-90 deg",
                                      field=f"{field}.tilt",
                                      expected="a TILT from -1.5708 to 1.5708 rad (Sec. 3: limited to +-90 deg)")


def validate(topology: Topology, spanning_tree: bool = False) -> Unfolding:
    """Run every check and return the unfolded topology (Algorithm 1 root, Eq. 2 poses)."""
    return unfold(check_structure(topology, spanning_tree))


def check_id(m, field: str, subject: str) -> None:
    """Refuse a module id whose text is empty or longer than :data:`MAX_ID_BYTES` bytes of UTF-8.

    Raises
    ------
    InputError
        Naming ``field``; ``subject`` (``"topology"``, ``"poses"``) says which input is at fault.
    """
    size = len(str(m).encode("utf-8", "surrogatepass"))
    if not 1 <= size <= MAX_ID_BYTES:
        shown = repr(m) if size <= 2 * MAX_ID_BYTES else repr(str(m)[:MAX_ID_BYTES]) + "..."
        raise InputError(f"module id {shown} is {size} bytes long", field=field, subject=subject,
                         expected=f"an id of 1 to {MAX_ID_BYTES} bytes of UTF-8 (the hardware protocol's limit)")


def check_floor(floor: Floor, topology: Topology) -> None:
    """Check the initial poses of the free modules (Sec. 4.2): one pose per target module (physical ids are
    their own namespace, only the counts must match), then :func:`check_poses` at the topology's module width.

    Raises
    ------
    InputError
        Naming the field (``modules.<id>.x``) and, for a too-close pair, both modules.
    """
    n = len(topology.modules)
    if len(floor.modules) != n:
        given = len(floor.modules)
        raise _poses_error(f"{given} module pose{'s' if given != 1 else ''} given for a topology of {n} "
                           f"module{'s' if n != 1 else ''}", field="modules", expected=f"{n} module poses")
    check_poses(floor, topology.module_width)


def check_poses(floor: Floor, w: float) -> None:
    """Check the poses of modules and helpers on the floor, whatever they will build.

    Ids of 1 to :data:`MAX_ID_BYTES` bytes (:func:`check_id`), helper ids
    distinct from module ids (``1`` and ``'1'`` count as the same), finite
    numbers, centres within :data:`MAX_FLOOR_EXTENT` module widths along x
    and y, every pair of centres at least ``w`` apart ("d_ij greater than w"),
    and no two start squares intersecting by more than
    :data:`OVERLAP_TOLERANCE` (:func:`overlapping`: two squares at different
    headings overlap at centre distances up to w sqrt(2)).

    Raises
    ------
    InputError
        Naming the field (``modules.<id>.x``) and, for a too-close pair, both modules.
    """
    names = {}
    for group, poses in (("modules", floor.modules), ("helpers", floor.helpers)):
        for m in poses.ids:
            check_id(m, f"{group}.{m}", "poses")
            if str(m) in names:
                other_group, other = names[str(m)]
                raise _poses_error(f"{group[:-1]} id {m!r} clashes with {other_group[:-1]} id {other!r}",
                                   field=f"{group}.{m}",
                                   expected="distinct ids for all modules and helpers (1 and '1' count as the same)")
            names[str(m)] = (group, m)
    for group, poses in (("modules", floor.modules), ("helpers", floor.helpers)):
        bad = ~np.isfinite(poses.array)
        if bad.any():
            i, j = map(int, np.argwhere(bad)[0])
            raise _poses_error(f"{poses.array[i, j]} is not a finite number", field=f"{group}.{poses.ids[i]}.{'xy'[j] if j < 2 else 'theta'}",
                             expected="a finite number (metres or radians)")
    ids = [("modules", m) for m in floor.modules.ids] + [("helpers", h) for h in floor.helpers.ids]
    xy = np.vstack([floor.modules.array[:, :2], floor.helpers.array[:, :2]])
    _check_extent(xy, ids, w)
    pairs = cKDTree(xy).query_pairs(r=w * (1 - 1e-9), output_type="ndarray") if len(xy) > 1 else np.zeros((0, 2), int)
    if len(pairs):
        dist = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        i, j = pairs[order[0]]
        (_, a), (gb, b) = ids[i], ids[j]
        raise _poses_error(f"{a!r} and {b!r} stand {dist[order[0]]:.4f} m apart, closer than the module width {w} m",
                         field=f"{gb}.{b}", expected=f"centres at least {w} m apart")
    helpers = set(floor.helpers.ids)
    for a, b, depth in overlapping(floor, w)[:1]:
        raise _poses_error(f"{a!r} and {b!r} overlap by {depth * 1000:.1f} mm at their start poses, as squares of "
                           f"side {w} m at these headings", field=f"{'helpers' if b in helpers else 'modules'}.{b}",
                           expected=f"start squares that intersect by at most {OVERLAP_TOLERANCE * 1000:g} mm")


def _check_extent(xy: np.ndarray, ids: list, w: float) -> None:
    """Refuse centres that span more than :data:`MAX_FLOOR_EXTENT` module widths along x or y."""
    if not len(xy):
        return
    span = xy.max(axis=0) - xy.min(axis=0)
    limit = MAX_FLOOR_EXTENT * w
    if span.max() <= limit:
        return
    out = np.abs(xy - np.median(xy, axis=0)).max(axis=1)
    far = len(out) - 1 - int(np.argmax(out[::-1]))  # the last of equals: with two, the one listed second
    group, m = ids[far]
    raise _poses_error(f"the floor spans {span.max():.1f} m along {'xy'[int(np.argmax(span))]}, more than "
                       f"{MAX_FLOOR_EXTENT} module widths ({limit:g} m); {m!r} stands farthest out",
                       field=f"{group}.{m}", expected=f"every centre within a square of side {limit:g} m")


MAX_MANOEUVRE_STEPS = {"turn_rate": 20, "dock_time": 100, "approach_speed": 20}
"""Routing steps (cell / speed) a quarter turn, the dock time and one cell of straight approach may take: the
router's time grows with them (the defaults take 0.8, 1 and 2.5 steps)."""


def check_kinematics(kin: Kinematics) -> None:
    """Refuse limits whose manoeuvres take more than :data:`MAX_MANOEUVRE_STEPS` routing steps.

    The router moves in steps of ``cell / speed`` seconds; a quarter turn at
    ``turn_rate``, the ``dock_time`` and a cell of approach at
    ``approach_speed`` each take a number of them that grows without bound as
    the ratios do (0.01 rad/s turns at 10 m/s: 15,708 steps a turn).

    Raises
    ------
    InputError
        ``field`` the name of the limit at fault (``turn_rate``, ``dock_time``, ``approach_speed``), or of
        one that is not a finite number (NaN passes every range, and a command-line range lets it through).
    """
    for name in ("speed", "turn_rate", "approach_speed", "dock_time", "cell", "clearance"):
        value = getattr(kin, name)
        if not math.isfinite(value):
            raise InputError(f"{value} is not a finite number", field=name, expected="a finite number")
    step = kin.cell / kin.speed
    takes = {"turn_rate": (math.pi / 2) / kin.turn_rate / step, "dock_time": kin.dock_time / step,
             "approach_speed": kin.speed / kin.approach_speed}
    least = {"turn_rate": f"a turn rate of at least {(math.pi / 2) / (MAX_MANOEUVRE_STEPS['turn_rate'] * step):.3g} "
                          "rad/s",
             "dock_time": f"a dock time of at most {MAX_MANOEUVRE_STEPS['dock_time'] * step:.3g} s",
             "approach_speed": f"an approach speed of at least {kin.speed / MAX_MANOEUVRE_STEPS['approach_speed']:.3g} "
                               "m/s"}
    what = {"turn_rate": "a quarter turn", "dock_time": "docking", "approach_speed": "a cell of approach"}
    for name, steps in takes.items():
        if steps > MAX_MANOEUVRE_STEPS[name]:
            raise InputError(f"{what[name]} takes {steps:.0f} routing steps of {step:.3g} s (cell / speed), more "
                             f"than {MAX_MANOEUVRE_STEPS[name]}", field=name,
                             expected=f"{least[name]} at speed {kin.speed:g} m/s and cell {kin.cell:g} m")


OVERLAP_TOLERANCE = 1e-3
"""Metres two start squares may intersect by: touching modules seen through motion-capture noise."""


def overlapping(floor: Floor, width: float, tolerance: float = OVERLAP_TOLERANCE) -> list:
    """Pairs of modules (and helpers) whose cubes intersect at their floor poses.

    Centres ``w`` apart (Sec. 4.2) are not enough: two cubes at different
    headings may be that far apart and still overlap (they need up to
    ``w sqrt(2)``).  Each pair closer than that is tested exactly as two
    squares of side ``w`` (separating axis theorem); an overlap deeper than
    ``tolerance`` (m; 1 mm by default, so that touching modules seen through
    motion-capture noise pass) is reported.

    Returns
    -------
    list of (a, b, depth)
        Ids in floor order (modules, then helpers) and the overlap depth, metres.
    """
    ids = list(floor.modules.ids) + list(floor.helpers.ids)
    if len(ids) < 2:
        return []
    poses = np.vstack([floor.modules.array, floor.helpers.array])
    h = width / 2
    out = []
    for i, j in sorted(cKDTree(poses[:, :2]).query_pairs(r=width * math.sqrt(2))):
        axes = [(math.cos(t), math.sin(t)) for t in (poses[i, 2], poses[j, 2])]
        axes += [(-s, c) for c, s in axes]
        d = poses[j, :2] - poses[i, :2]
        depth = math.inf
        for u in axes:
            radius = sum(h * (abs(c * u[0] + s * u[1]) + abs(-s * u[0] + c * u[1]))
                         for c, s in axes[:2])
            depth = min(depth, radius - abs(d[0] * u[0] + d[1] * u[1]))
        if depth > tolerance:
            out.append((ids[i], ids[j], float(depth)))
    return out


def check_plan_references(plan: Plan, *, routed: bool = True) -> None:
    """Refuse a plan whose groups (and, with ``routed``, schedule and routes) name ids that are not on its floor.

    ``smores check`` reports such a plan's faults as violations; a command that acts on the plan (``smores
    route``, ``simulate``, ``execute``) calls this first, so a hand-edited document is one error, not a crash.

    Parameters
    ----------
    plan : Plan
        As rebuilt from its document (:func:`smores_cli.io.documents.read_plan`).
    routed : bool
        Also check the choreography: one schedule entry per action, naming the action's helper with its
        ``pickup`` and ``release``, and a route for every module and helper.

    Raises
    ------
    InputError
        Naming the field (``groups[0].actions[1].to``, ``schedule[2].helper``, ``routes``) and the id.
    """
    floor = plan.assignment.floor
    modules, helpers = set(floor.modules.ids), set(floor.helpers.ids)
    root = plan.assignment.root_module
    actions = {}
    for g, group in enumerate(plan.groups):
        for i, a in enumerate(group.actions):
            where = f"groups[{g}].actions[{i}]"
            for key, value, known, what in (("module", a.module, modules - {root},
                                             "a module of the floor other than the root module"),
                                            ("to", a.to, modules, "a module of the floor"),
                                            ("helper", a.helper, helpers | {None}, "a helper of the floor or null")):
                if value not in known:
                    raise InputError(f"{value!r} is not {what}", field=f"{where}.{key}",
                                     expected=f"{what} (ids keep their JSON type: 1 and '1' differ)")
            if a.module in actions:
                raise InputError(f"module {a.module!r} docks twice (also {actions[a.module][0]})", field=where,
                                 expected="one action per module")
            actions[a.module] = (where, a)
    if not routed or plan.choreography is None:
        return
    chor = plan.choreography
    scheduled = {}
    for i, s in enumerate(chor.schedule):
        where = f"schedule[{i}]"
        if s.module not in actions:
            raise InputError(f"module {s.module!r} is scheduled but has no action in groups", field=f"{where}.module",
                             expected="a module that an action of groups docks")
        if s.module in scheduled:
            raise InputError(f"module {s.module!r} is scheduled twice (also {scheduled[s.module]})", field=where,
                             expected="one schedule entry per action")
        a = actions[s.module][1]
        if s.to != a.to or s.helper != a.helper:
            raise InputError(f"module {s.module!r} is scheduled to dock to {s.to!r} with helper {s.helper!r}, but its "
                             f"action docks it to {a.to!r} with helper {a.helper!r}", field=where,
                             expected=f"the {actions[s.module][0]} action's 'to' and 'helper'")
        if s.helper is not None and (s.pickup is None or s.release is None):
            raise InputError(f"module {s.module!r} is scheduled with helper {s.helper!r} but no pickup and release "
                             "times", field=where, expected="'pickup' and 'release' with a helper")
        scheduled[s.module] = where
    for m, (where, _) in actions.items():
        if m not in scheduled:
            raise InputError(f"the action of module {m!r} ({where}) is not scheduled", field="schedule",
                             expected="one schedule entry per action")
    missing = [e for e in (*floor.modules.ids, *floor.helpers.ids) if e not in chor.routes]
    if missing:
        more = f" ({len(missing) - 1} more)" if len(missing) > 1 else ""
        raise InputError(f"{'helper' if missing[0] in helpers else 'module'} {missing[0]!r} has no route{more}",
                         field="routes", expected="a route for every module and helper of the floor")


def check_initial_connections(floor: Floor, w: float, initial, undock=()) -> None:
    """Refuse a reconfiguration plan's ``initial_connections`` and ``undock`` that its floor cannot hold.

    Each names two modules of the floor (ids keep their JSON type), two different ones; an initial
    connection's two faces touch at the modules' start poses (in each other's area of acceptance,
    :func:`~smores_cli.core.geometry.mates`) and no face
    is in two of them.

    Parameters
    ----------
    floor : Floor
        The plan's initial floor.
    w : float
        Module width, m.
    initial, undock : sequence of (a, Face, b, Face)
        As :func:`smores_cli.io.documents.read_initial_connections` returns them.

    Raises
    ------
    InputError
        Naming the field (``initial_connections[2].b``, ``undock[0]``).
    """
    modules = set(floor.modules.ids)
    by_text = {str(m): m for m in modules}
    used = {}
    for name, rows, keys in (("initial_connections", initial, ("a", "face_a", "b", "face_b")),
                             ("undock", undock, ("module", "face", "to", "to_face"))):
        for i, (a, fa, b, fb) in enumerate(rows):
            where = f"{name}[{i}]"
            for m, key in ((a, keys[0]), (b, keys[2])):
                if m not in modules:
                    other = by_text.get(str(m))
                    hint = f" ({m!r} and {other!r} differ)" if other is not None else ""
                    raise InputError(f"{m!r} is not a module of the floor{hint}", field=f"{where}.{key}",
                                     expected="a module of the plan's initial floor (ids keep their JSON type)")
            if a == b:
                raise InputError(f"module {a!r} is connected to itself", field=where, expected="two different modules")
            if name == "undock":
                continue
            for m, f, key in ((a, fa, keys[1]), (b, fb, keys[3])):
                if (m, f) in used:
                    raise InputError(f"face {f.value} of module {m!r} is in two initial connections (also "
                                     f"{used[(m, f)]})", field=f"{where}.{key}", expected="each face in one at most")
                used[(m, f)] = where
            pose_a, pose_b = floor.modules.pose(a), floor.modules.pose(b)
            if not mates(pose_a, Face(fa), pose_b, Face(fb), w):
                gap, offset, _ = face_gap(pose_a, Face(fa), pose_b, Face(fb), w)
                raise InputError(f"the start poses do not put face {Face(fa).value} of {a!r} against face "
                                 f"{Face(fb).value} of {b!r} (gap {gap * 1000:.1f} mm, offset {abs(offset) * 1000:.1f} "
                                 "mm)", field=where, expected=f"faces within {ACCEPT_NORMAL * 1000:g} mm along the "
                                 f"normal, {ACCEPT_PARALLEL * 1000:g} mm across it and "
                                 f"{math.degrees(ACCEPT_ANGLE):g} degrees of opposed (the EP-Face's area of "
                                 "acceptance, Sec. 3)")


TARGET_TOLERANCE = 1e-6
"""How far (m, rad) a plan's target pose may lie from where the unfolding puts it (documents round to 1e-9)."""


def check_targets(plan: Plan) -> None:
    """Refuse a plan whose target poses are not the unfolding's (Eq. 2: the unfolded poses composed onto
    the root module's start pose, each on the module assigned to it), as a hand-edited document may hold.

    The routing grid covers the floor and the targets, so a target moved far away would make routing
    take unbounded memory and time.

    Raises
    ------
    InputError
        Naming ``targets.<module>``, the pose found and the pose the unfolding gives.
    """
    a = plan.assignment
    placed = a.unfolding.placed(a.floor.modules.pose(a.root_module))
    for v, want in zip(placed.ids, placed.array):
        m = a.mapping[v]
        got = a.targets.pose(m)
        if not (abs(got[0] - want[0]) <= TARGET_TOLERANCE and abs(got[1] - want[1]) <= TARGET_TOLERANCE
                and abs(wrap_angle(got[2] - want[2])) <= TARGET_TOLERANCE):
            raise InputError(f"module {m!r}'s target ({got[0]:.6g}, {got[1]:.6g}, {got[2]:.6g}) is not where the "
                             f"unfolding puts it", field=f"targets.{m}",
                             expected=f"({want[0]:.6g}, {want[1]:.6g}, {want[2]:.6g}): the root module's start "
                             "composed with the unfolded pose of its role (Eq. 2)")


def check_plan_inputs(plan: Plan, *, routed: bool) -> None:
    """What a command acting on a plan read from a document needs of it, in one call: the floor by the
    planner's rule (:func:`check_poses`), ids of that floor only (:func:`check_plan_references`), and, to
    route it (``routed`` False), targets where the unfolding puts them (:func:`check_targets`; the routing
    grid covers them).  With ``routed``, the schedule and routes are checked instead.

    Raises
    ------
    InputError
        The first fault, as those functions name it.
    """
    check_poses(plan.assignment.floor, plan.assignment.unfolding.topology.module_width)
    check_plan_references(plan, routed=routed)
    if not routed:
        check_targets(plan)
