"""An independent verifier of a routed plan: the safety contract of Sec. 5.2-5.3.

:func:`check_plan` re-derives, from the plan alone, everything a routed plan
promises, without calling any of the code that produced the routes (it uses
only the data model, the geometry helpers, numpy and scipy):

``route``
    every module and helper has a route: rows ``[t, x, y, theta]`` (s, m, m,
    rad), at least one, all finite, times strictly increasing from t = 0;
    no route for an unknown id.
``start``
    each route starts at the entity's pose on the floor (Sec. 4.2).
``end``
    each module's route ends at its target pose f^{-1}(m) (Sec. 5.1);
    helpers may park anywhere.
``speed``, ``turn_rate``
    no segment is faster than the differential-drive limits |v| and |omega|
    of Eq. 4 (Sec. 5.3.1); a displacement in (next to) no time is a
    *teleport*.
``schedule``
    exactly one :class:`~smores_cli.model.ScheduledAction` per assembly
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
    at every instant every two entities' centres are at least the module
    width w apart (Sec. 4.2: d_ij >= w), up to ``tolerance``; a helper and
    the module it carries (from the schedule's ``pickup`` to ``release``)
    are one body and exempt from each other.

Motion model.  A route is piecewise linear in (x, y, theta) between its rows;
before its first row and after its last row the entity stands still.  Theta is
read literally, so a segment turns by ``wrap_angle(theta_1 - theta_0)``.

Collision test.  For two piecewise-linear routes the relative position is
linear in t between the merged breakpoints of both, so the least squared
distance on each such interval is the minimum of a quadratic, found in closed
form: the test is exact, with no time sampling.  To scale to thousands of
entities the time axis is cut into windows; in each window every entity's
axis-aligned bounding box is computed, candidate pairs come from k-d trees on
the box centres (``scipy.spatial.cKDTree``, with radii from the box half
diagonals: still, moving and fast-moving entities are kept apart so a few
long boxes do not inflate every query), and only candidates whose boxes come
within w of each other get the exact test on that window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .geometry import wrap_angle
from .model import SCHEDULES, Plan, id_key

__all__ = [
    "KINDS",
    "POSE_TOLERANCE",
    "DOCK_TOLERANCE",
    "TELEPORT_SECONDS",
    "Violation",
    "check_plan",
    "first_violation",
    "closest_approach",
]

KINDS = ("route", "start", "end", "speed", "turn_rate", "schedule", "order", "collision")
"""Violation kinds, in the order :func:`check_plan` reports them."""

POSE_TOLERANCE = 1e-6
"""Metres (and radians) within which a route must start/end at a pose and stay docked."""

DOCK_TOLERANCE = 1e-3
"""Metres within which a module must be at its target at its scheduled ``docked`` time."""

TELEPORT_SECONDS = 1e-6
"""A segment this short (s) or shorter that moves at all is a teleport (or an instant turn)."""

_SPEED_SLACK = 1e-9  # relative slack on the speed and turn-rate limits
_MAX_WINDOWS = 512  # most time windows of the collision broad phase
_CHUNK = 200_000  # candidate (pair, window) items per exact-test batch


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


def check_plan(plan: Plan, tolerance: float = 1e-6) -> tuple:
    """Check a routed plan against the safety contract of Sec. 5.2-5.3.

    Parameters
    ----------
    plan : Plan
        A plan whose :attr:`~smores_cli.model.Plan.choreography` holds the routes.
    tolerance : float
        Slack in metres (seconds for times): on t = 0, on the speed and turn
        limits (metres or radians per segment), on the order of events, and
        on the module width in the collision test.  Pose comparisons use
        ``max(POSE_TOLERANCE, tolerance)``.

    Returns
    -------
    tuple of Violation
        Every violation found, ordered by kind as in :data:`KINDS` and, within
        a kind, by time (untimed ones first); empty if the plan is valid.
    """
    if plan.choreography is None:
        return (Violation("route", "the plan has no routes", (), None),)
    ctx = _Context(plan, float(tolerance))
    found = []
    for check in (_check_routes, _check_start, _check_end, _check_kinematics, _check_schedule,
                  _check_order, _check_collisions):
        found += check(ctx)
    rank = {k: i for i, k in enumerate(KINDS)}
    indexed = sorted(enumerate(found), key=lambda iv: (rank[iv[1].kind], iv[1].time is not None,
                                                       iv[1].time or 0.0, iv[0]))
    return tuple(v for _, v in indexed)


def first_violation(plan: Plan, tolerance: float = 1e-6) -> Violation | None:
    """The first of :func:`check_plan`'s violations, or ``None`` for a valid plan."""
    found = check_plan(plan, tolerance)
    return found[0] if found else None


def closest_approach(route_a, route_b) -> tuple:
    """Exact least centre distance between two piecewise-linear routes.

    Parameters
    ----------
    route_a, route_b : array_like, shape (k, 4)
        Rows ``[t, x, y, theta]`` (s, m, m, rad), finite, times strictly
        increasing; each entity stands still before its first and after its
        last row.

    Returns
    -------
    (distance, time) : tuple of float
        The least distance in metres and the earliest time (s) it is reached.

    Raises
    ------
    ValueError
        If a route is not a finite (k >= 1, 4) array with increasing times.
    """
    routes = [np.asarray(r, dtype=float) for r in (route_a, route_b)]
    if not all(_usable(r) for r in routes):
        raise ValueError("routes must be finite (k >= 1, 4) arrays with strictly increasing times")
    lo = min(r[0, 0] for r in routes)
    hi = max(r[-1, 0] for r in routes)
    table = _RouteTable(routes, np.array([lo, hi]))
    ra, rb = table.rank_of(np.array([lo])), table.rank_of(np.array([hi]))
    dist, when, _ = _closest(table, np.array([0]), np.array([1]), ra, rb, 0.0)
    return float(dist[0]), float(when[0])


# --------------------------------------------------------------------------- context


class _Context:
    """What every check needs: entities, labels, poses and the routes as arrays."""

    def __init__(self, plan: Plan, tolerance: float):
        a = plan.assignment
        self.plan = plan
        self.choreography = plan.choreography
        self.kinematics = plan.choreography.kinematics
        self.tol = tolerance
        self.pose_tol = max(POSE_TOLERANCE, tolerance)
        self.width = float(a.unfolding.topology.module_width)
        self.root = a.root_module
        modules, helpers = a.floor.modules, a.floor.helpers
        self.modules = tuple(sorted(modules.ids, key=id_key))
        self.helpers = tuple(sorted(helpers.ids, key=id_key))
        self.ids = self.modules + self.helpers
        self.initial = {m: modules.pose(m) for m in modules.ids} | {h: helpers.pose(h) for h in helpers.ids}
        self.targets = {m: a.targets.pose(m) for m in a.targets.ids}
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
            if _usable(arr):
                usable.add(e)
    return shaped, finite, usable


def _usable(arr: np.ndarray) -> bool:
    """A finite (k >= 1, 4) route with strictly increasing times."""
    return (arr.ndim == 2 and arr.shape[0] >= 1 and arr.shape[1] == 4 and bool(np.isfinite(arr).all())
            and bool((np.diff(arr[:, 0]) > 0).all()))


def _fmt_pose(p) -> str:
    return f"({p[0]:.4f} m, {p[1]:.4f} m, {p[2]:.4f} rad)"


def _fmt_time(value) -> str:
    return f"{value:.6g}" if isinstance(value, (int, float)) else repr(value)


def _pose_gap(p, q) -> tuple:
    """Centre distance (m) and heading difference (rad, wrapped) between two poses."""
    return float(math.hypot(p[0] - q[0], p[1] - q[1])), float(abs(wrap_angle(p[2] - q[2])))


def _position_at(route: np.ndarray, t: float) -> np.ndarray:
    """``[x, y]`` of a usable route at time t (s), standing still outside its rows."""
    return np.array([np.interp(t, route[:, 0], route[:, 1]), np.interp(t, route[:, 0], route[:, 2])])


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


def _check_start(ctx: _Context) -> list:
    """Each route's first row is the entity's pose on the floor (Sec. 4.2)."""
    return _pose_rule(ctx, ctx.ids, ctx.initial, 0, "start", "starts at {got} but stands at {want} on the floor")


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
    """Segments within |v| <= speed and |omega| <= turn_rate (Eq. 4, Sec. 5.3.1)."""
    out = []
    k = ctx.kinematics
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
    if action is not None and s.helper != action.helper:
        out.append(Violation("schedule", f"module {s.module} docking to module {s.to} is scheduled with helper "
                                         f"{s.helper} but the plan assigns helper {action.helper}",
                             pair, float(s.start)))
    if s.module in ctx.usable and s.module in ctx.targets:
        out += _stays_docked(ctx, s)
    return out


def _stays_docked(ctx: _Context, s) -> list:
    """At ``docked`` the module is at its target (1 mm) and every later row is on it."""
    route, target = ctx.shaped[s.module], ctx.targets[s.module][:2]
    name = ctx.label(s.module)
    gap = float(np.linalg.norm(_position_at(route, s.docked) - target))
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
    """Every pair of centres at least w - tolerance apart at every instant (Sec. 4.2)."""
    ids = [e for e in ctx.ids if e in ctx.usable]
    w, tol = ctx.width, ctx.tol
    limit = w - tol
    if len(ids) < 2 or not limit > 0:
        return []
    routes = [ctx.shaped[e] for e in ids]
    lo = min(r[0, 0] for r in routes)
    hi = max(r[-1, 0] for r in routes)
    edges = _window_edges(lo, hi, float(ctx.kinematics.speed), w)
    table = _RouteTable(routes, edges)
    hits = _collisions(table, edges, limit, w + tol, max(w, float(ctx.kinematics.speed) * (edges[1] - edges[0])))
    carried = _carried(ctx)
    out = []
    for (i, j), (onset, dist, when) in hits.items():
        a, b = ids[i], ids[j]
        spans = carried.get(frozenset((a, b)))
        if spans:
            hit = _outside(ctx.shaped[a], ctx.shaped[b], spans, limit)
            if hit is None:
                continue
            onset, dist, when = hit
        out.append(Violation("collision", f"{ctx.label(a)} and {ctx.label(b)} come closer than the module width "
                                          f"{w:g} m from t={onset:.3f} s, down to {dist:.4f} m at t={when:.3f} s",
                             (a, b), float(onset)))
    return out


def _carried(ctx: _Context) -> dict:
    """``{module, helper} -> [(pickup, release)]``: while a helper carries a module the two are one body
    (docked, Sec. 5.3.3), exempt from the distance rule."""
    spans = {}
    for s in ctx.choreography.schedule:
        if s.helper is not None and s.pickup is not None and s.release is not None:
            spans.setdefault(frozenset((s.module, s.helper)), []).append((float(s.pickup), float(s.release)))
    return spans


def _clip(route: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """The part of a route between t0 and t1 (standing still outside its rows), as rows."""
    inner = route[(route[:, 0] > t0) & (route[:, 0] < t1)]
    ends = [_sample(route, t) for t in (t0, t1)]
    return np.vstack([ends[0], inner, ends[1]]) if t1 > t0 else ends[0][None]


def _sample(route: np.ndarray, t: float) -> np.ndarray:
    return np.array([t, *(np.interp(t, route[:, 0], route[:, c]) for c in (1, 2, 3))])


def _outside(ra: np.ndarray, rb: np.ndarray, spans, limit: float):
    """Least distance of two routes outside the carried ``spans``: (onset, distance, time) if below ``limit``."""
    lo = min(ra[0, 0], rb[0, 0]) - 1.0
    hi = max(ra[-1, 0], rb[-1, 0]) + 1.0
    cuts, t = [], lo
    for p, r in sorted(spans):
        cuts.append((t, p))
        t = max(t, r)
    cuts.append((t, hi))
    for t0, t1 in cuts:
        if t1 - t0 <= 1e-9:
            continue
        dist, when = closest_approach(_clip(ra, t0, t1), _clip(rb, t0, t1))
        if dist < limit:
            return when, dist, when
    return None


def _window_edges(lo: float, hi: float, speed: float, width: float) -> np.ndarray:
    """Window boundaries (s): about one module width of motion at full speed per window."""
    if not hi > lo:
        return np.array([lo, lo + 1.0])
    travel = (hi - lo) * speed if math.isfinite(speed) and speed > 0 else 64 * width
    count = int(min(max(math.ceil(travel / width), 1), _MAX_WINDOWS))
    return np.linspace(lo, hi, count + 1)


class _RouteTable:
    """Usable routes concatenated, with exact vectorised look-up of positions at known times.

    Every row time and every extra time (window edges) gets an integer rank in
    the sorted array :attr:`times`; the key ``entity * m + rank`` of the rows
    is then strictly increasing, so "the last row of entity e at or before
    time tau" is one integer ``searchsorted``, with no float tricks.
    """

    def __init__(self, routes, extra_times):
        counts = np.array([len(r) for r in routes], dtype=np.int64)
        rows = np.concatenate(routes)
        self.n = len(routes)
        self.offset = np.concatenate([[0], np.cumsum(counts)])
        self.t, self.x, self.y = rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy()
        self.times = np.unique(np.concatenate([self.t, np.asarray(extra_times, dtype=float)]))
        self.m = np.int64(len(self.times) + 1)
        self.entity = np.repeat(np.arange(self.n, dtype=np.int64), counts)
        self.rank = np.searchsorted(self.times, self.t).astype(np.int64)
        self.key = self.entity * self.m + self.rank

    def rank_of(self, t) -> np.ndarray:
        """Ranks of times that are in :attr:`times`."""
        return np.searchsorted(self.times, t).astype(np.int64)

    def position(self, entity, rank) -> tuple:
        """x, y (m) of ``entity`` at ``times[rank]``, standing still outside its rows."""
        k = np.searchsorted(self.key, entity * self.m + rank, side="right") - 1
        first, last = self.offset[entity], self.offset[entity + 1] - 1
        k = np.clip(k, first, last)
        k1 = np.minimum(k + 1, last)
        tau, t0 = self.times[rank], self.t[k]
        span = self.t[k1] - t0
        s = np.divide(tau - t0, span, out=np.zeros_like(tau), where=span > 0)
        np.clip(s, 0.0, 1.0, out=s)
        return self.x[k] + s * (self.x[k1] - self.x[k]), self.y[k] + s * (self.y[k1] - self.y[k])


def _boxes(table: _RouteTable, edges: np.ndarray) -> tuple:
    """Axis-aligned bounding box of every entity in every window.

    Returns
    -------
    (cx, cy, hx, hy) : tuple of ndarray, shape (windows, entities)
        Box centres and half extents, metres.
    """
    n, count = table.n, len(edges) - 1
    e = np.repeat(np.arange(n, dtype=np.int64), count + 1)
    x, y = table.position(e, np.tile(table.rank_of(edges), n))
    x, y = x.reshape(n, count + 1), y.reshape(n, count + 1)
    lo_x, hi_x = np.minimum(x[:, :-1], x[:, 1:]), np.maximum(x[:, :-1], x[:, 1:])
    lo_y, hi_y = np.minimum(y[:, :-1], y[:, 1:]), np.maximum(y[:, :-1], y[:, 1:])
    window = np.searchsorted(edges, table.t, side="right") - 1
    inside = (window >= 0) & (window < count)
    cell = table.entity[inside] * count + window[inside]
    if len(cell):
        starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        where = cell[starts]
        for box, values, reduce in ((lo_x, table.x, np.minimum), (hi_x, table.x, np.maximum),
                                    (lo_y, table.y, np.minimum), (hi_y, table.y, np.maximum)):
            flat = box.reshape(-1)
            flat[where] = reduce(flat[where], reduce.reduceat(values[inside], starts))
    return tuple(np.ascontiguousarray(a.T) for a in
                 ((lo_x + hi_x) / 2, (lo_y + hi_y) / 2, (hi_x - lo_x) / 2, (hi_y - lo_y) / 2))


def _window_pairs(cx, cy, hx, hy, reach: float, cap: float) -> np.ndarray:
    """Pairs (i < j) of boxes that come within ``reach`` of each other in one window.

    Boxes are split by half diagonal rho into still (rho = 0), moving
    (rho <= cap) and fast (rho > cap) ones; k-d trees find the still and
    moving pairs with radius rho_max(a) + rho_max(b) + reach, fast boxes are
    tested against all, then the exact box-to-box gap filters them all.
    """
    rho = np.hypot(hx, hy)
    pts = np.column_stack([cx, cy])
    still, moving, fast = (np.flatnonzero(rho <= 0), np.flatnonzero((rho > 0) & (rho <= cap)),
                           np.flatnonzero(rho > cap))
    parts = _tree_pairs(pts, rho, (still, moving), reach)
    parts += _fast_pairs(cx, cy, hx, hy, rho, fast, reach, cap)
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(parts).astype(np.int64), axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    gx = np.maximum(np.abs(cx[i] - cx[j]) - hx[i] - hx[j], 0.0)
    gy = np.maximum(np.abs(cy[i] - cy[j]) - hy[i] - hy[j], 0.0)
    return pairs[gx * gx + gy * gy <= reach * reach]


def _tree_pairs(pts, rho, groups, reach: float) -> list:
    """Candidate pairs within and between groups of boxes, by k-d trees on their centres."""
    built = [(idx, cKDTree(pts[idx]), float(rho[idx].max())) for idx in groups if len(idx)]
    parts = []
    for n, (idx, tree, r) in enumerate(built):
        if len(idx) > 1:
            parts.append(idx[tree.query_pairs(2 * r + reach, output_type="ndarray")].reshape(-1, 2))
        for other, tree2, r2 in built[n + 1:]:
            near = tree.sparse_distance_matrix(tree2, r + r2 + reach, output_type="ndarray")
            parts.append(np.column_stack([idx[near["i"]], other[near["j"]]]))
    return parts


def _fast_pairs(cx, cy, hx, hy, rho, fast, reach: float, cap: float) -> list:
    """Pairs of each fast box with every other box, by brute force in chunks of ~10^6 tests."""
    parts = []
    if not len(fast):
        return parts
    for chunk in np.array_split(fast, len(fast) * len(cx) // 1_000_000 + 1):
        gx = np.abs(cx[chunk, None] - cx[None, :]) - hx[chunk, None] - hx[None, :]
        gy = np.abs(cy[chunk, None] - cy[None, :]) - hy[chunk, None] - hy[None, :]
        a, b = np.nonzero((gx <= reach) & (gy <= reach))
        a = chunk[a]
        keep = (a != b) & ((rho[b] <= cap) | (b > a))  # a fast-fast pair once
        parts.append(np.column_stack([a[keep], b[keep]]))
    return parts


def _collisions(table: _RouteTable, edges, limit: float, reach: float, cap: float) -> dict:
    """Broad phase per window, exact test per candidate.

    A pair of entities both standing still for a whole window is at a
    constant distance there, tested directly; the others are batched for
    :func:`_closest`.

    Returns
    -------
    dict
        ``(i, j) -> (onset, least distance, its time)`` for every pair of
        table entities whose distance drops below ``limit`` (s, m, s), in
        order of onset.
    """
    cx, cy, hx, hy = _boxes(table, edges)
    ranks = table.rank_of(edges)
    found = {}
    batch, size = [], 0
    last = len(edges) - 2
    for k in range(last + 1):
        pairs = _window_pairs(cx[k], cy[k], hx[k], hy[k], reach, cap)
        still = (hx[k] == 0) & (hy[k] == 0)
        both = still[pairs[:, 0]] & still[pairs[:, 1]]
        i, j = pairs[both, 0], pairs[both, 1]
        gap = np.hypot(cx[k][i] - cx[k][j], cy[k][i] - cy[k][j])
        close = gap < limit
        _record(found, i[close], j[close], np.full(close.sum(), edges[k]), gap[close], np.full(close.sum(), edges[k]))
        moving = pairs[~both]
        if len(moving):
            batch.append((np.full(len(moving), k, dtype=np.int64), moving[:, 0], moving[:, 1]))
            size += len(moving)
        if batch and (size >= _CHUNK or k == last):
            k_, i, j = (np.concatenate(c) for c in zip(*batch))
            dist, when, onset = _closest(table, i, j, ranks[k_], ranks[k_ + 1], limit)
            hit = ~np.isnan(onset)
            _record(found, i[hit], j[hit], onset[hit], dist[hit], when[hit])
            batch, size = [], 0
    return dict(sorted(found.items(), key=lambda kv: kv[1][0]))


def _record(found: dict, i, j, onset, dist, when) -> None:
    """Merge hits into ``found``: the earliest onset and the least distance (with its time) per pair."""
    for pair, hit in zip(zip(i.tolist(), j.tolist()), zip(onset.tolist(), dist.tolist(), when.tolist())):
        old = found.get(pair)
        found[pair] = hit if old is None else (min(old[0], hit[0]), *min(old[1:], hit[1:]))


def _ragged(starts, lengths) -> np.ndarray:
    """Concatenated ``arange(s, s + n)`` for every (s, n)."""
    total = int(lengths.sum())
    return np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(total, dtype=np.int64)


def _closest(table: _RouteTable, ei, ej, ra, rb, limit: float) -> tuple:
    """Exact least distance of entity pairs over time windows, and when it first drops below ``limit``.

    The samples of candidate c are its window edges ``times[ra[c]]``,
    ``times[rb[c]]`` and the rows of both entities strictly between them;
    between consecutive samples the relative position d(s) = d0 + s D,
    s in [0, 1], is linear, so |d|^2 is least at s* = clip(-d0.D / |D|^2) and
    first equals ``limit`` at the smaller root of |d0 + s D|^2 = limit^2.

    Returns
    -------
    (distance, time, onset) : tuple of ndarray, shape (candidates,)
        Least distance (m), the earliest time it is reached (s), and the first
        time the distance is below ``limit`` (s; NaN if never).
    """
    m, count = table.m, len(ei)
    own = np.arange(count, dtype=np.int64)
    cand, rank = [own, own], [ra, rb]
    for e in (ei, ej):
        first = np.searchsorted(table.key, e * m + ra, side="right")
        n = np.maximum(np.searchsorted(table.key, e * m + rb, side="left") - first, 0)
        cand.append(np.repeat(own, n))
        rank.append(table.rank[_ragged(first, n)])
    cand, rank = np.concatenate(cand), np.concatenate(rank)
    order = np.argsort(cand * m + rank, kind="stable")
    cand, rank = cand[order], rank[order]
    xi, yi = table.position(ei[cand], rank)
    xj, yj = table.position(ej[cand], rank)
    dx, dy, tau = xi - xj, yi - yj, table.times[rank]
    start = np.flatnonzero(cand[1:] == cand[:-1])
    end = start + 1
    ux, uy = dx[end] - dx[start], dy[end] - dy[start]
    a = ux * ux + uy * uy
    b = dx[start] * ux + dy[start] * uy
    s = np.clip(np.divide(-b, a, out=np.zeros_like(a), where=a > 0), 0.0, 1.0)
    least = (dx[start] + s * ux) ** 2 + (dy[start] + s * uy) ** 2
    t0, span = tau[start], tau[end] - tau[start]
    owner = cand[start]
    groups = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    best = np.minimum.reduceat(least, groups)
    is_best = np.flatnonzero(least <= best[owner])
    _, first_best = np.unique(owner[is_best], return_index=True)
    when = t0[is_best[first_best]] + s[is_best[first_best]] * span[is_best[first_best]]
    onset = np.full(count, np.nan)
    hit = np.flatnonzero(least < limit * limit)
    if len(hit):
        who, first_hit = np.unique(owner[hit], return_index=True)
        h = hit[first_hit]
        c = dx[start[h]] ** 2 + dy[start[h]] ** 2 - limit * limit
        disc = np.maximum(b[h] ** 2 - a[h] * c, 0.0)
        root = np.divide(-b[h] - np.sqrt(disc), a[h], out=np.zeros_like(c), where=a[h] > 0)
        root = np.where(c < 0, 0.0, np.clip(root, 0.0, 1.0))
        onset[who] = t0[h] + root * span[h]
    return np.sqrt(best), when, onset
