"""An independent verifier of a routed plan: the safety contract of Sec. 5.2-5.3.

:func:`check_plan` re-derives, from the plan alone, everything a routed plan
promises, without calling any of the code that produced the routes (it uses
only the data model, the geometry helpers, numpy and scipy):

``route``
    every module and helper has a route: rows ``[t, x, y, theta]`` (s, m, m,
    rad), at least one, all finite, times strictly increasing from t = 0;
    no route for an unknown id.
``structure``
    the plan is for the bodies it will drive and for its topology: its
    ``module_width`` is the modules' side (:class:`Limits`, not read from the
    plan); its actions are the topology's connections, recomputed from the
    unfolding (Eq. 2) and the assignment, with the faces they name: none
    dropped (unless the module starts docked there, a reconfiguration's kept
    connection), none added, no face changed; a declared helper is one of the
    floor's helpers.
``start``
    each route starts at the entity's pose on the floor (Sec. 4.2), and no
    two start squares (side w, at their headings) intersect by more than
    1 mm.
``end``
    each module's route ends at its target pose f^{-1}(m) (Sec. 5.1),
    recomputed from the root module's pose on the floor and the unfolding
    (Eq. 2) at the modules' side, not read from the plan; helpers may park
    anywhere.
``speed``, ``turn_rate``
    no segment is faster than the differential-drive limits |v| and |omega|
    of Eq. 4 (Sec. 5.3.1), the modules' limits (:class:`Limits`) and not the
    ones the plan declares; a displacement in (next to) no time is a
    *teleport*.
``heading``
    the non-holonomic constraint of Eq. 4: a differential drive moves only
    along its heading (forwards or backwards), so each segment's chord lies
    along the heading half-way through its turn (the chord of a
    constant-curvature arc) within :attr:`Limits.slip` radians; a module
    carried by its helper (from ``pickup`` to its ``docked`` time, moving as
    one rigid body with it, one module width apart) is moved by the helper
    and exempt.
``schedule``
    exactly one :class:`~smores_cli.core.model.ScheduledAction` per assembly
    action, with ``start <= approach <= docked``, the makespan equal to the
    last ``docked``, and each module at its target when it is docked and
    from then on.
``order``
    a module starts its approach only once the module it docks to is docked
    (Sec. 5.2; the root is in place from the start); the root's LEFT/RIGHT
    docks finish before any approach to its TOP/BOTTOM faces starts (the
    root split of Algorithm 2, Sec. 5.2); in ``"paper"`` mode a group starts
    only when the previous group is docked.
``collision``
    safety contract v2: every module and helper is a square of side w at its
    pose; at every instant, turns included, no two squares interpenetrate by
    more than :data:`PENETRATION` (0.5 mm: touching faces are contact, not
    collision; a helper and the module it carries touch, so they need no
    exemption); a body moving while it is not docking keeps ``clearance``
    (:data:`CLEARANCE`, 10 mm) from every docked module, or, inside that
    margin (backing out after a dock), comes no closer.  Sec. 4.2's
    ``d_ij >= w`` on centres alone is not enough: two squares at different
    headings overlap at centre distances up to w sqrt(2).

Motion model.  A route is piecewise linear in (x, y, theta) between its rows;
before its first row and after its last row the entity stands still.  Theta is
read literally, so a segment turns by ``wrap_angle(theta_1 - theta_0)``.

What the plan says and the checker does not believe.  A plan file is data a
user (or a bug) may have edited.  The checker takes from it only what it
checks: the topology, the floor, which physical module plays which role, the
groups, the schedule and the routes.  The bodies' side and the drive's limits
come from :class:`Limits` (SMORES-EP's by default, ``smores check
--module-width/--max-speed/--max-turn-rate``), the targets and the actions are
recomputed from the topology, and the clearance is an argument.

The collision test (swept squares with a proven bound, no time sampling) is
:mod:`.collisions`, on the geometry of :mod:`smores_cli.core.separation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from smores_cli.core import (
    SCHEDULES,
    SLACK,
    SMORES_EP,
    InputError,
    Kinematics,
    Plan,
    compose,
    id_key,
    lowest_separations,
    overlapping,
    relative,
    square_separation,
    wrap_angle,
)

from .collisions import closest_approach, near_segments, standing_since, usable_route

__all__ = [
    "CLEARANCE",
    "DOCK_TOLERANCE",
    "KINDS",
    "MARGIN_SLACK",
    "PENETRATION",
    "POSE_TOLERANCE",
    "TELEPORT_SECONDS",
    "Limits",
    "Violation",
    "check_plan",
    "closest_approach",
    "first_violation",
]

KINDS = ("route", "structure", "start", "end", "speed", "turn_rate", "heading", "schedule", "order", "collision")
"""Violation kinds, in the order :func:`check_plan` reports them."""

POSE_TOLERANCE = 1e-6
"""Metres (and radians) within which a route must start/end at a pose and stay docked."""

DOCK_TOLERANCE = 1e-3
"""Metres within which a module must be at its target at its scheduled ``docked`` time."""

TELEPORT_SECONDS = 1e-6
"""A segment this short (s) or shorter that moves at all is a teleport (or an instant turn)."""

_SPEED_SLACK = 1e-9  # relative slack on the speed and turn-rate limits

CARRY_TOLERANCE = 1e-3
"""Metres (and radians) within which a helper and the module it carries keep their relative pose."""


@dataclass(frozen=True)
class Limits:
    """The physical bodies a plan is checked against: never read from the plan.

    Defaults are SMORES-EP's as smores models them (the side of the examples'
    modules and the drive limits :class:`~smores_cli.core.model.Kinematics`
    plans with); ``smores check --module-width/--max-speed/--max-turn-rate``
    overrides them for other hardware.

    Attributes
    ----------
    module_width : float
        Side w of the square bodies, m.
    speed : float
        Fastest a module drives |v|, m/s (Eq. 4).
    turn_rate : float
        Fastest a module turns |omega|, rad/s (Eq. 4).
    slip : float
        Radians a segment's chord may lie off the heading (the non-holonomic
        constraint, read with this tolerance: 0.01 rad is 1 mm sideways per
        0.1 m driven).
    """

    module_width: float = SMORES_EP.width
    speed: float = Kinematics.speed
    turn_rate: float = Kinematics.turn_rate
    slip: float = 0.01


@dataclass(frozen=True)
class Violation:
    """One broken promise of a routed plan.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    message : str
        One sentence naming the modules, times (s) and distances (m).
    modules : tuple
        Ids of the modules and helpers involved.
    time : float or None
        When it happens, seconds from the start of the plan, if it has a time.
    """

    kind: str
    message: str
    modules: tuple
    time: float | None


def check_plan(plan: Plan, tolerance: float = 1e-6, clearance: float | None = None,
               limits: Limits | None = None) -> tuple:
    """Check a routed plan against the safety contract of Sec. 5.2-5.3.

    Parameters
    ----------
    plan : Plan
        A plan whose :attr:`~smores_cli.core.model.Plan.choreography` holds the routes.
    tolerance : float
        Slack in metres (seconds for times): on t = 0, on the speed and turn
        limits (metres or radians per segment), on the order of events, and
        on the separations in the collision test.  Pose comparisons use
        ``max(POSE_TOLERANCE, tolerance)``.
    clearance : float, optional
        Metres a moving body keeps from docked modules away from its own
        docking (default :data:`CLEARANCE`; 0 checks interpenetration only).
    limits : Limits, optional
        The bodies' side and the drive's limits (default ``Limits()``,
        SMORES-EP's); the plan's own ``module_width`` and ``kinematics`` are
        not trusted.

    Raises
    ------
    InputError
        ``clearance`` or a limit is not a finite number (field ``clearance``, ``module-width``, ``max-speed``,
        ``max-turn-rate``: ``smores check``'s options).

    Returns
    -------
    tuple of Violation
        Every violation found, ordered by kind as in :data:`KINDS` and, within
        a kind, by time (untimed ones first); empty if the plan is valid.
    """
    limits = Limits() if limits is None else limits
    for name, value in (("clearance", clearance), ("module-width", limits.module_width),
                        ("max-speed", limits.speed), ("max-turn-rate", limits.turn_rate)):
        if value is not None and not math.isfinite(value):  # NaN passes every comparison: nothing would fail
            raise InputError(f"{value} is not a finite number", field=name, expected="a finite number")
    if plan.choreography is None:
        return (Violation("route", "the plan has no routes", (), None),)
    ctx = _Context(plan, float(tolerance), CLEARANCE if clearance is None else float(clearance),
                   Limits() if limits is None else limits)
    found = []
    for check in (_check_routes, _check_structure, _check_start, _check_end, _check_kinematics, _check_heading,
                  _check_schedule, _check_order, _check_collisions):
        found += check(ctx)
    rank = {k: i for i, k in enumerate(KINDS)}
    indexed = sorted(enumerate(found), key=lambda iv: (rank[iv[1].kind], iv[1].time is not None,
                                                       iv[1].time or 0.0, iv[0]))
    return tuple(v for _, v in indexed)


def first_violation(plan: Plan, tolerance: float = 1e-6, clearance: float | None = None,
                    limits: Limits | None = None) -> Violation | None:
    """The first of :func:`check_plan`'s violations, or ``None`` for a valid plan."""
    found = check_plan(plan, tolerance, clearance, limits)
    return found[0] if found else None


# --------------------------------------------------------------------------- context


class _Context:
    """What every check needs: entities, labels, poses and the routes as arrays."""

    def __init__(self, plan: Plan, tolerance: float, clearance: float, limits: Limits):
        a = plan.assignment
        self.clearance = clearance
        self.limits = limits
        self.plan = plan
        self.choreography = plan.choreography
        self.kinematics = plan.choreography.kinematics
        self.tol = tolerance
        self.pose_tol = max(POSE_TOLERANCE, tolerance)
        self.width = float(limits.module_width)
        self.declared_width = a.unfolding.topology.module_width
        self.root = a.root_module
        self.floor = a.floor
        modules, helpers = a.floor.modules, a.floor.helpers
        self.modules = tuple(sorted(modules.ids, key=id_key))
        self.helpers = tuple(sorted(helpers.ids, key=id_key))
        self.ids = self.modules + self.helpers
        self.initial = {m: modules.pose(m) for m in modules.ids} | {h: helpers.pose(h) for h in helpers.ids}
        self.targets = _targets(a, self.width)
        self.labels = {m: f"module {m}" for m in modules.ids} | {h: f"helper {h}" for h in helpers.ids}
        self.actions = [(k, act) for k, g in enumerate(plan.groups) for act in g.actions]
        self.shaped, self.finite, self.usable = _parse_routes(self.ids, self.choreography.routes)
        self.scheduled = {}
        for s in self.choreography.schedule:
            self.scheduled.setdefault((s.module, s.to), []).append(s)

    def label(self, e) -> str:
        return self.labels.get(e, f"entity {e!r}")

    def entry(self, action):
        """The (first) scheduled entry of an action, or ``None``."""
        got = self.scheduled.get((action.module, action.to))
        return got[0] if got else None


def _targets(assignment, width: float) -> dict:
    """``module -> target pose``: Eq. 2 from the root module's pose on the floor, the unfolding laid out at
    the bodies' side ``width`` (m), each role played by the module the assignment gives it."""
    unfolding = assignment.unfolding
    local = replace(unfolding, topology=replace(unfolding.topology, module_width=width)).poses()
    world = compose(assignment.floor.modules.pose(assignment.root_module), local.array)
    return {assignment.mapping[v]: world[i] for i, v in enumerate(local.ids)}


def _parse_routes(ids, routes) -> tuple:
    """Routes of ``ids`` as float arrays: those shaped (k >= 1, 4), and which are finite and usable."""
    shaped, finite, usable = {}, set(), set()
    for e in ids:
        try:
            arr = np.asarray(routes[e], dtype=float) if e in routes else None
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 4:
            continue
        shaped[e] = arr
        if np.isfinite(arr).all():
            finite.add(e)
            if usable_route(arr):
                usable.add(e)
    return shaped, finite, usable


def _fmt_pose(p) -> str:
    return f"({p[0]:.4f} m, {p[1]:.4f} m, {p[2]:.4f} rad)"


def _fmt_time(value) -> str:
    return f"{value:.6g}" if isinstance(value, (int, float)) else repr(value)


def _pose_gap(p, q) -> tuple:
    """Centre distance (m) and heading difference (rad, wrapped) between two poses."""
    return float(math.hypot(p[0] - q[0], p[1] - q[1])), float(abs(wrap_angle(p[2] - q[2])))


# --------------------------------------------------------------------------- route, start, end


def _check_routes(ctx: _Context) -> list:
    """Every entity has a well-formed route starting at t = 0."""
    out = []
    routes = ctx.choreography.routes
    known = set(ctx.ids)
    for e in sorted((r for r in routes if r not in known), key=id_key):
        out.append(Violation("route", f"there is a route for {e!r}, which is no module or helper on the floor",
                             (e,), None))
    for e in ctx.ids:
        name = ctx.label(e)
        if e not in routes:
            out.append(Violation("route", f"{name} has no route", (e,), None))
        elif e not in ctx.shaped:
            shape = getattr(np.asarray(routes[e], dtype=object), "shape", None)
            out.append(Violation("route", f"the route of {name} has shape {shape}, not (k, 4) rows "
                                          "[t, x, y, theta] with k >= 1", (e,), None))
        else:
            out += _route_rows(ctx, e)
    return out


def _route_rows(ctx: _Context, e) -> list:
    """Finite rows, strictly increasing times, first row at t = 0."""
    arr, name = ctx.shaped[e], ctx.label(e)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if len(bad):
        i = int(bad[0])
        t = float(arr[i, 0]) if math.isfinite(arr[i, 0]) else None
        return [Violation("route", f"row {i} of the route of {name} holds a non-finite number", (e,), t)]
    out = []
    back = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if len(back):
        i = int(back[0]) + 1
        out.append(Violation("route", f"the route of {name} goes from t={arr[i - 1, 0]:.6g} s to "
                                      f"t={arr[i, 0]:.6g} s at row {i}: times must strictly increase",
                             (e,), float(arr[i, 0])))
    t0 = float(arr[0, 0])
    if abs(t0) > ctx.tol:
        out.append(Violation("route", f"the route of {name} starts at t={t0:.6g} s, not at t=0 s", (e,), t0))
    return out


def _check_structure(ctx: _Context) -> list:
    """The plan's bodies are the modules' side; its actions are the topology's connections (Eq. 2, Sec. 5.2)."""
    out = []
    if not math.isclose(ctx.declared_width, ctx.width, rel_tol=1e-9):
        out.append(Violation("structure", f"the plan is for modules of side {ctx.declared_width:g} m, but the "
                                          f"modules are {ctx.width:g} m (squares of that side are checked)", (), None))
    a = ctx.plan.assignment
    tree, f = a.unfolding.tree, a.mapping
    role = {m: v for v, m in f.items()}
    helpers = set(ctx.helpers)
    count = {}
    for _, act in ctx.actions:
        count[act.module] = count.get(act.module, 0) + 1
        v = role.get(act.module)
        said = f"({act.module}, {act.face.value}, {act.to}, {act.to_face.value})"
        if v is None or v == tree.root:
            what = "the root module" if v == tree.root else "no module of the topology"
            out.append(Violation("structure", f"the action {said} docks {what}", (act.module, act.to), None))
        else:
            want = (tree.face[v], f[tree.parent[v]], tree.parent_face[v])
            if (act.face, act.to, act.to_face) != want:
                out.append(Violation("structure", f"the action {said} is not the topology's connection of module "
                                                  f"{act.module}: its {want[0].value} face to the {want[2].value} "
                                                  f"face of module {want[1]}", (act.module, act.to), None))
        if act.helper is not None and act.helper not in helpers:
            out.append(Violation("structure", f"the action {said} declares helper {act.helper!r}, which is no "
                                              "helper on the floor", (act.module, act.helper), None))
    for m, k in count.items():
        if k > 1:
            out.append(Violation("structure", f"module {m} docks {k} times", (m,), None))
    in_place = _in_place(ctx)
    for v in tree.order[1:]:
        m = f[v]
        if m not in count and m not in in_place:
            gap = math.hypot(*(ctx.initial[m][:2] - ctx.targets[m][:2]))
            out.append(Violation("structure", f"the connection of module {m}'s {tree.face[v].value} face to the "
                                              f"{tree.parent_face[v].value} face of module {f[tree.parent[v]]} has "
                                              f"no action, and module {m} does not start docked there ({gap:.4g} m "
                                              "from its target)", (m, f[tree.parent[v]]), None))
    return out


def _in_place(ctx: _Context) -> set:
    """Modules that start docked: at their target (1 mm), hanging on the root through modules that do too
    (a reconfiguration's kept connections, Sec. 6.4)."""
    tree, f = ctx.plan.assignment.unfolding.tree, ctx.plan.assignment.mapping
    out = {f[tree.root]}
    for v in tree.order[1:]:
        m = f[v]
        dist, turn = _pose_gap(ctx.initial[m], ctx.targets[m])
        if f[tree.parent[v]] in out and dist <= DOCK_TOLERANCE and turn <= DOCK_TOLERANCE:
            out.add(m)
    return out


def _check_start(ctx: _Context) -> list:
    """Each route's first row is the entity's pose on the floor (Sec. 4.2); no two start squares intersect."""
    out = _pose_rule(ctx, ctx.ids, ctx.initial, 0, "start", "starts at {got} but stands at {want} on the floor")
    for a, b, depth in overlapping(ctx.floor, ctx.width):
        out.append(Violation("start", f"{ctx.label(a)} and {ctx.label(b)} overlap by {depth * 1000:.1f} mm at their "
                                      f"start poses (squares of side {ctx.width:g} m)", (a, b), 0.0))
    return out


def _check_end(ctx: _Context) -> list:
    """Each module's last row is its target pose (Sec. 5.1); helpers park anywhere."""
    return _pose_rule(ctx, ctx.modules, ctx.targets, -1, "end", "ends at {got}, not at its target {want}")


def _pose_rule(ctx: _Context, ids, wanted: dict, row_index: int, kind: str, phrase: str) -> list:
    """Row ``row_index`` of each route in ``ids`` must be the pose in ``wanted`` (within the pose tolerance)."""
    out = []
    for e in ids:
        if e not in ctx.shaped or e not in wanted:
            continue
        row, want = ctx.shaped[e][row_index], wanted[e]
        dist, turn = _pose_gap(row[1:], want)
        if not (dist <= ctx.pose_tol and turn <= ctx.pose_tol):
            said = phrase.format(got=_fmt_pose(row[1:]), want=_fmt_pose(want))
            out.append(Violation(kind, f"{ctx.label(e)} {said} ({dist:.4g} m, {turn:.4g} rad off)",
                                 (e,), float(row[0]) if math.isfinite(row[0]) else None))
    return out


# --------------------------------------------------------------------------- speed, turn rate


def _check_kinematics(ctx: _Context) -> list:
    """Segments within the modules' |v| <= speed and |omega| <= turn_rate (Eq. 4, Sec. 5.3.1)."""
    out = []
    k = ctx.limits
    for e in ctx.ids:
        if e not in ctx.finite or len(ctx.shaped[e]) < 2:
            continue
        arr = ctx.shaped[e]
        dt = np.diff(arr[:, 0])
        moved = np.hypot(np.diff(arr[:, 1]), np.diff(arr[:, 2]))
        turned = np.abs(wrap_angle(np.diff(arr[:, 3])))
        out += _limit(ctx, e, arr[:, 0], dt, moved, float(k.speed), "speed")
        out += _limit(ctx, e, arr[:, 0], dt, turned, float(k.turn_rate), "turn_rate")
    return out


def _limit(ctx: _Context, e, t, dt, amount, limit, kind) -> list:
    """Per entity: the first teleport (instant turn) and the first over-limit segment, with counts."""
    name = ctx.label(e)
    instant = (dt <= TELEPORT_SECONDS) & (amount > ctx.tol)
    slow_enough = amount <= limit * np.maximum(dt, 0.0) * (1 + _SPEED_SLACK) + ctx.tol
    over = (dt > TELEPORT_SECONDS) & ~slow_enough
    unit, verb = ("m", "moves") if kind == "speed" else ("rad", "turns")
    out = []
    if instant.any():
        idx = np.flatnonzero(instant)
        i = int(idx[0])
        what = "teleports" if kind == "speed" else "turns instantly by"
        out.append(Violation(kind, f"{name} {what} {amount[i]:.4g} {unit} at t={t[i]:.6g} s (in {dt[i]:.3g} s)"
                                   f"{_more(len(idx), 'such jump')}", (e,), float(t[i])))
    if over.any():
        idx = np.flatnonzero(over)
        i = int(idx[0])
        out.append(Violation(kind, f"{name} {verb} {amount[i]:.4g} {unit} in {dt[i]:.4g} s from t={t[i]:.6g} s "
                                   f"({amount[i] / dt[i]:.4g} {unit}/s, limit {limit:g} {unit}/s)"
                                   f"{_more(len(idx), 'segment')}", (e,), float(t[i])))
    return out


def _more(count: int, noun: str) -> str:
    return f" (and {count - 1} more {noun}{'s' if count > 2 else ''})" if count > 1 else ""


# --------------------------------------------------------------------------- heading


def _check_heading(ctx: _Context) -> list:
    """Each segment's chord along the heading half-way through its turn (the non-holonomic constraint, Eq. 4)."""
    out = []
    slip = float(ctx.limits.slip)
    carries = _carries(ctx)
    for e in ctx.ids:
        if e not in ctx.finite or len(ctx.shaped[e]) < 2:
            continue
        arr = ctx.shaped[e]
        dx, dy = np.diff(arr[:, 1]), np.diff(arr[:, 2])
        mid = arr[:-1, 3] + wrap_angle(np.diff(arr[:, 3])) / 2
        along = np.cos(mid) * dx + np.sin(mid) * dy
        side = np.abs(np.cos(mid) * dy - np.sin(mid) * dx)
        bad = np.flatnonzero(side > np.hypot(dx, dy) * math.sin(slip) + ctx.tol)
        bad = [int(i) for i in bad if not _carried(ctx, e, carries.get(e, ()), arr[i, 0], arr[i + 1, 0])]
        if bad:
            i = bad[0]
            off = math.atan2(side[i], abs(along[i]))
            out.append(Violation("heading", f"{ctx.label(e)} moves {side[i] * 1000:.2f} mm sideways from "
                                            f"t={arr[i, 0]:.6g} s to t={arr[i + 1, 0]:.6g} s ({off:.3g} rad off its "
                                            f"heading, limit {slip:g} rad): a differential drive moves only along "
                                            f"its heading{_more(len(bad), 'segment')}", (e,), float(arr[i, 0])))
    return out


def _carries(ctx: _Context) -> dict:
    """``module -> [(pickup, docked, helper)]`` for the actions whose declared helper is one on the floor."""
    out = {}
    helpers = set(ctx.helpers)
    for s in ctx.choreography.schedule:
        times = (s.pickup, s.docked)
        if s.helper in helpers and s.helper in ctx.usable and all(
                isinstance(t, (int, float)) and math.isfinite(t) for t in times):
            out.setdefault(s.module, []).append((float(s.pickup), float(s.docked), s.helper))
    return out


def _carried(ctx: _Context, module, carries, t0: float, t1: float) -> bool:
    """Whether a helper carries ``module`` from t0 to t1 (s): inside one of its ``carries``, the helper one
    module width from it at a constant relative pose (one rigid body) at every row of either route then."""
    route = ctx.shaped[module]
    for pickup, docked, helper in carries:
        if not (pickup - ctx.tol <= t0 and t1 <= docked + ctx.tol):
            continue
        other = ctx.shaped[helper]
        times = np.unique(np.concatenate([[pickup, t0, (t0 + t1) / 2, t1],
                                          other[(other[:, 0] > t0) & (other[:, 0] < t1), 0]]))
        rel = np.vstack([relative(b, o) for b, o in zip(_poses_at(route, times), _poses_at(other, times))])
        gap = np.hypot(rel[:, 0], rel[:, 1])
        drift = np.abs(rel - rel[0])
        drift[:, 2] = np.abs(wrap_angle(rel[:, 2] - rel[0, 2]))
        if (np.abs(gap - ctx.width) <= CARRY_TOLERANCE).all() and (drift <= CARRY_TOLERANCE).all():
            return True
    return False


def _poses_at(route: np.ndarray, times) -> np.ndarray:
    """``(k, 3)`` poses of a usable route at ``times`` (s), standing still outside its rows."""
    return np.column_stack([np.interp(times, route[:, 0], route[:, c]) for c in (1, 2, 3)])


# --------------------------------------------------------------------------- schedule


def _check_schedule(ctx: _Context) -> list:
    """One entry per action, ordered times, the makespan, docked modules at their targets."""
    ch = ctx.choreography
    out = []
    if ch.mode not in SCHEDULES:
        out.append(Violation("schedule", f"the choreography mode {ch.mode!r} is neither 'paper' nor 'pipelined'",
                             (), None))
    wanted = {(a.module, a.to): a for _, a in ctx.actions}
    for _, a in ctx.actions:
        got = ctx.scheduled.get((a.module, a.to), [])
        if len(got) != 1:
            what = "is not scheduled" if not got else f"is scheduled {len(got)} times"
            out.append(Violation("schedule", f"the action ({a.module}, {a.face.value}, {a.to}, {a.to_face.value}) "
                                             f"{what}", (a.module, a.to), None))
    for s in ch.schedule:
        action = wanted.get((s.module, s.to))
        if action is None:
            out.append(Violation("schedule", f"the schedule docks module {s.module} to module {s.to}, "
                                             "which is no action of the plan", (s.module, s.to), None))
        out += _entry_times(ctx, s, action)
    out += _makespan(ctx)
    return out


def _entry_times(ctx: _Context, s, action) -> list:
    """``start <= approach <= docked``, the helper, and the module at its target from ``docked`` on."""
    pair, tol = (s.module, s.to), ctx.tol
    times = (s.start, s.approach, s.docked)
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in times):
        return [Violation("schedule", f"module {s.module} docking to module {s.to} has non-finite times "
                                      f"{times}", pair, None)]
    out = []
    if s.start < -tol or s.start > s.approach + tol or s.approach > s.docked + tol:
        out.append(Violation("schedule", f"module {s.module} docking to module {s.to} starts at t={s.start:.3f} s, "
                                         f"approaches at t={s.approach:.3f} s and is docked at t={s.docked:.3f} s: "
                                         "expected 0 <= start <= approach <= docked", pair, float(s.start)))
    if s.helper is not None and s.pickup is not None:
        out += _helper_times(s, pair, tol)
    if action is not None and s.helper != action.helper:
        out.append(Violation("schedule", f"module {s.module} docking to module {s.to} is scheduled with helper "
                                         f"{s.helper} but the plan assigns helper {action.helper}",
                             pair, float(s.start)))
    if s.module in ctx.usable and s.module in ctx.targets:
        out += _stays_docked(ctx, s)
    return out


def _helper_times(s, pair, tol: float) -> list:
    """A helper picks the module up after the action starts and before it is docked, and releases it after."""
    release = s.release if s.release is not None else s.docked
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (s.pickup, release)):
        return [Violation("schedule", f"module {s.module} docking to module {s.to} has non-finite helper times "
                                      f"{(s.pickup, s.release)}", pair, None)]
    if s.start - tol <= s.pickup <= s.docked + tol and release >= s.docked - tol:
        return []
    return [Violation("schedule", f"helper {s.helper} picks module {s.module} up at t={s.pickup:.3f} s and releases "
                                  f"it at t={release:.3f} s: expected start ({s.start:.3f} s) <= pickup <= docked "
                                  f"({s.docked:.3f} s) <= release", pair, float(s.pickup))]


def _stays_docked(ctx: _Context, s) -> list:
    """At ``docked`` the module is at its target (1 mm) and every later row is on it."""
    route, target = ctx.shaped[s.module], ctx.targets[s.module][:2]
    name = ctx.label(s.module)
    gap = float(np.linalg.norm(_poses_at(route, [s.docked])[0, :2] - target))
    if gap > DOCK_TOLERANCE:
        return [Violation("schedule", f"{name} is {gap:.4f} m from its target at t={s.docked:.3f} s, when it is "
                                      f"scheduled to be docked to module {s.to}", (s.module, s.to), float(s.docked))]
    later = route[route[:, 0] > s.docked]
    off = np.hypot(later[:, 1] - target[0], later[:, 2] - target[1])
    bad = np.flatnonzero(off > ctx.pose_tol)
    if len(bad):
        i = int(bad[0])
        return [Violation("schedule", f"{name} leaves its target after docking at t={s.docked:.3f} s: at "
                                      f"t={later[i, 0]:.3f} s it is {off[i]:.4g} m away", (s.module, s.to),
                          float(later[i, 0]))]
    return []


def _makespan(ctx: _Context) -> list:
    """The makespan is the last ``docked`` time (0 without actions)."""
    ch = ctx.choreography
    docked = [s.docked for s in ch.schedule if isinstance(s.docked, (int, float)) and math.isfinite(s.docked)]
    expected = max(docked) if docked else 0.0
    if not (isinstance(ch.makespan, (int, float)) and abs(ch.makespan - expected) <= max(POSE_TOLERANCE, ctx.tol)):
        return [Violation("schedule", f"the makespan is {_fmt_time(ch.makespan)} s but the last module is docked at "
                                      f"t={expected:.6g} s", (), None)]
    return []


# --------------------------------------------------------------------------- order


def _check_order(ctx: _Context) -> list:
    """Parents before children, the root split, and group barriers in paper mode (Sec. 5.2)."""
    return _parents_first(ctx) + _root_split(ctx) + _group_barriers(ctx)


def _parents_first(ctx: _Context) -> list:
    """A module approaches only after the module it docks to is docked (the root is always in place)."""
    docked = {}
    for _, a in ctx.actions:
        s = ctx.entry(a)
        if s is not None:
            docked.setdefault(a.module, s.docked)
    out = []
    for _, a in ctx.actions:
        s = ctx.entry(a)
        if s is None or a.to == ctx.root or a.to not in docked:
            continue
        if s.approach < docked[a.to] - ctx.tol:
            out.append(Violation("order", f"module {a.module} starts its approach to module {a.to} at "
                                          f"t={s.approach:.3f} s, before module {a.to} is docked at "
                                          f"t={docked[a.to]:.3f} s (Sec. 5.2: a module docks only after its "
                                          "parent is in place)", (a.module, a.to), float(s.approach)))
    return out


def _root_split(ctx: _Context) -> list:
    """The root's LEFT/RIGHT docks end before any approach to its TOP/BOTTOM faces (Algorithm 2)."""
    sides, ends = [], []
    for _, a in ctx.actions:
        s = ctx.entry(a)
        if s is not None and a.to == ctx.root:
            (sides if a.to_face.is_side else ends).append((a, s))
    if not sides or not ends:
        return []
    last_a, last_s = max(sides, key=lambda p: p[1].docked)
    out = []
    for a, s in ends:
        if s.approach < last_s.docked - ctx.tol:
            out.append(Violation("order", f"module {a.module} starts its approach to the {a.to_face.value} face of "
                                          f"the root module {ctx.root} at t={s.approach:.3f} s, before module "
                                          f"{last_a.module} is docked to its {last_a.to_face.value} face at "
                                          f"t={last_s.docked:.3f} s (Sec. 5.2: the root's LEFT/RIGHT faces first)",
                                 (a.module, last_a.module, ctx.root), float(s.approach)))
    return out


def _group_barriers(ctx: _Context) -> list:
    """In ``"paper"`` mode every action of group k + 1 starts after all of group k is docked."""
    if ctx.choreography.mode != "paper":
        return []
    out = []
    previous = None  # (group number, last docked, module docked last)
    for k, g in enumerate(ctx.plan.groups):
        entries = [(a, ctx.entry(a)) for a in g.actions]
        entries = [(a, s) for a, s in entries if s is not None]
        if previous is not None:
            number, done, who = previous
            for a, s in entries:
                if s.start < done - ctx.tol:
                    out.append(Violation("order", f"module {a.module} of group {k + 1} starts at t={s.start:.3f} s, "
                                                  f"before group {number} is docked at t={done:.3f} s (module {who}; "
                                                  "paper mode runs groups one after another, Algorithm 2)",
                                         (a.module, who), float(s.start)))
        if entries:
            a, s = max(entries, key=lambda p: p[1].docked)
            previous = (k + 1, s.docked, a.module)
    return out


# --------------------------------------------------------------------------- collision


def _check_collisions(ctx: _Context) -> list:
    """The square bodies never interpenetrate, and moving bodies keep the clearance from the structure.

    Every module and helper is a square of side w at its pose.  At every
    instant any two squares are apart or touching (signed separation at least
    ``-PENETRATION``), a helper and the module it carries too (they touch
    face to face).  A body that moves while it is not docking (a module before
    it stands at its staging point, a floor helper outside its own action's
    span) keeps at least ``clearance`` from every
    docked module (the root and every module after its ``docked`` time), or,
    where it is already closer where its route segment starts (a helper
    backing out of a lane, a module that started next to one), comes no
    closer on that segment.  The
    test is the swept one of :func:`~smores_cli.core.separation.lowest_separations`: exact
    where bodies stand still, conservative within its resolution elsewhere.
    """
    ids = [e for e in ctx.ids if e in ctx.usable]
    w = ctx.width
    if len(ids) < 2 or not w > 0:
        return []
    events = _events(ctx)
    routes = [_with_rows(ctx.shaped[e], events.get(e, ())) for e in ids]
    margin = max(ctx.clearance, 0.0)
    seg = near_segments(routes, w * math.sqrt(2) + margin + ctx.tol, _fastest(routes), w)
    if not len(seg):
        return []
    thr = _thresholds(ctx, ids, seg)
    bad, sep, when, onset = lowest_separations(seg, w, thr)
    worst = {}
    for k, s_, t, t0 in zip(bad.tolist(), sep.tolist(), when.tolist(), onset.tolist()):
        pair = (int(seg.i[k]), int(seg.j[k]))
        old = worst.get(pair)
        clearance = bool(thr[k] > -PENETRATION - ctx.tol)
        first = t0 if old is None else min(old[3], t0)
        if old is None or s_ < old[0] - 1e-12 or (s_ <= old[0] + 1e-12 and t < old[1]):
            worst[pair] = (s_, t, clearance, first)
        else:
            worst[pair] = (*old[:3], first)
    out = []
    for (i, j), (s_, t, clearance, first) in worst.items():
        a, b = ids[i], ids[j]
        if s_ < -PENETRATION or (s_ < 0 and not clearance):
            what = f"overlap by {-s_ * 1000:.2f} mm at t={t:.3f} s (squares of side {w:g} m)"
        elif s_ <= 0:
            what = f"touch at t={t:.3f} s (clearance {ctx.clearance * 1000:g} mm)"
        else:
            what = f"come within {s_ * 1000:.2f} mm of each other at t={t:.3f} s (clearance {ctx.clearance * 1000:g} mm)"
        if first < t - 5e-4:
            what += f", from t={first:.3f} s"
        out.append(Violation("collision", f"{ctx.label(a)} and {ctx.label(b)} {what}", (a, b), float(first)))
    return out


PENETRATION = 5e-4
"""Metres two square bodies may interpenetrate (safety contract v2): contact, not collision."""

CLEARANCE = 0.01
"""Metres a moving body keeps from docked modules away from its own docking (``--clearance``)."""

MARGIN_SLACK = SLACK
"""Metres the clearance (and "no closer") rule is read with (0.05 mm): bodies sliding along exactly at the
margin pass, as the swept test decides within its resolution (:data:`~smores_cli.core.separation.RESOLUTION`)."""


def _fastest(routes) -> float:
    """The fastest centre speed over all routes, m/s (sizes the broad phase's windows)."""
    best = 0.0
    for r in routes:
        if len(r) > 1:
            v = np.hypot(np.diff(r[:, 1]), np.diff(r[:, 2])) / np.diff(r[:, 0])
            best = max(best, float(v.max()))
    return best if best > 0 else 1.0


def _events(ctx: _Context) -> dict:
    """``id -> times`` (s) at which an entity's role changes: its schedule times, its helper spans."""
    out = {}
    for s in ctx.choreography.schedule:
        for who, times in ((s.module, (s.start, s.approach, s.docked)),
                           (s.helper, (s.start, s.pickup, s.release, s.docked))):
            if who is not None:
                out.setdefault(who, []).extend(float(t) for t in times
                                               if isinstance(t, (int, float)) and math.isfinite(t))
    return out


def _with_rows(route: np.ndarray, times) -> np.ndarray:
    """The same motion with extra rows at ``times`` strictly inside the route (pieces split there)."""
    have = set(route[:, 0].tolist())
    extra = np.unique([t for t in times if route[0, 0] < t < route[-1, 0] and t not in have])
    if not len(extra):
        return route
    rows = np.column_stack([extra] + [np.interp(extra, route[:, 0], route[:, c]) for c in (1, 2, 3)])
    merged = np.vstack([route, rows])
    return merged[np.argsort(merged[:, 0], kind="stable")]


def _spans(ctx: _Context) -> tuple:
    """Per id: when it is docked (module or root), and its docking spans.

    Returns
    -------
    (docked, busy) : tuple of dict
        ``id -> time it is docked`` (the root: -inf), ``id -> [(t0, t1)]`` when a
        body is docking (a module from its arrival at its staging point, where
        it adjusts its pose and then approaches, on; a floor helper, for its own
        action, from its arrival where its approach starts, not before the
        action starts, to ``release``).
    """
    docked = {ctx.root: -math.inf}
    busy = {}
    kin = ctx.kinematics
    helpers = set(ctx.helpers)
    for s in ctx.choreography.schedule:
        times = [s.start, s.approach, s.docked, s.pickup, s.release]
        if not all(t is None or (isinstance(t, (int, float)) and math.isfinite(t)) for t in times):
            continue
        docked[s.module] = min(docked.get(s.module, math.inf), float(s.docked))
        if s.module in ctx.usable:
            busy.setdefault(s.module, []).append((standing_since(ctx.shaped[s.module], float(s.approach)), math.inf))
        if s.helper in helpers and s.pickup is not None and s.helper in ctx.usable:
            end = float(s.release) if s.release is not None else float(s.docked)
            ready = float(s.pickup) - float(kin.dock_time) - float(kin.cell) / float(kin.approach_speed)
            ready = max(standing_since(ctx.shaped[s.helper], ready), float(s.start))
            busy.setdefault(s.helper, []).append((ready, end))
    return docked, busy


def _separation_at_row(ctx: _Context, ids: list, seg, rows, a_moves) -> np.ndarray:
    """Separation of the two squares of pieces ``rows`` when the mover (a where ``a_moves``, else b) set
    out on the route segment the piece lies in: the "no closer" rule holds per route segment, however
    the pieces are split."""
    mover = np.where(a_moves, seg.i[rows], seg.j[rows])
    other = np.where(a_moves, seg.j[rows], seg.i[rows])
    t = np.empty(len(rows))
    for e in np.unique(mover):
        sel = mover == e
        r = ctx.shaped[ids[e]]
        k = np.clip(np.searchsorted(r[:, 0], seg.t0[rows][sel], side="right") - 1, 0, len(r) - 1)
        t[sel] = np.minimum(r[k, 0], seg.t0[rows][sel])
    poses = {}
    for role, who in (("mover", mover), ("other", other)):
        out = np.empty((len(rows), 3))
        for e in np.unique(who):
            sel = who == e
            r = ctx.shaped[ids[e]]
            out[sel] = np.column_stack([np.interp(t[sel], r[:, 0], r[:, c]) for c in (1, 2, 3)])
        poses[role] = out
    return square_separation(poses["mover"], poses["other"], ctx.width)


def _within(mid: np.ndarray, spans) -> np.ndarray:
    """Which of the times ``mid`` fall in one of ``spans`` [(t0, t1)] (closed)."""
    inside = np.zeros(len(mid), dtype=bool)
    for t0, t1 in spans:
        inside |= (mid >= t0 - 1e-9) & (mid <= t1 + 1e-9)
    return inside


def _thresholds(ctx: _Context, ids: list, seg) -> np.ndarray:
    """Least allowed separation per piece (m): -PENETRATION, or the clearance."""
    docked, busy = _spans(ctx)
    mid = (seg.t0 + seg.t1) / 2
    thr = np.full(len(seg), -PENETRATION - ctx.tol)
    moving = {}
    for side, (p0, p1) in (("a", (seg.a0, seg.a1)), ("b", (seg.b0, seg.b1))):
        moving[side] = (np.abs(p1 - p0) > 1e-12).any(axis=1)
    index = {"a": seg.i, "b": seg.j}
    if ctx.clearance > 0:
        state = {}
        docked_at = np.array([docked.get(e, math.inf) for e in ids])
        for side in ("a", "b"):
            who = index[side]
            is_docked = mid >= docked_at[who]
            is_busy = np.zeros(len(seg), dtype=bool)
            order = np.argsort(who, kind="stable")  # the pieces of each entity together, one pass
            for sel in np.split(order, np.flatnonzero(np.diff(who[order])) + 1) if len(who) else ():
                is_busy[sel] = _within(mid[sel], busy.get(ids[who[sel[0]]], ()))
            state[side] = (is_docked, moving[side] & ~is_busy & ~is_docked)
        need = np.flatnonzero((state["a"][1] & state["b"][0]) | (state["b"][1] & state["a"][0]))
        already = _separation_at_row(ctx, ids, seg, need, state["a"][1][need])
        thr[need] = np.maximum(np.minimum(ctx.clearance, already), -PENETRATION) - max(ctx.tol, MARGIN_SLACK)
    return thr
