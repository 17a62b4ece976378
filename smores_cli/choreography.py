"""The timed docking choreography of a plan: routes and schedule (Sec. 5.2-5.3, 6).

Every module's trajectory from where it stands to docked, in four stages:

1. **Join the grid.**  The routing grid (cells of ``Kinematics.cell``, 10 cm
   in Sec. 6) is aligned with and centred on m_tau.  Each free module (and
   helper) turns towards a nearby node, drives there and turns to a grid axis,
   in one of two time slots, so that no two join legs come closer than w.
2. **Clear the way.**  Modules standing where docking will happen (target
   spots, staging cells, approach lanes) move out first - the clearance moves
   the paper notes in Sec. 6.4.
3. **Navigate** to the staging node (Sec. 5.3.1) by prioritized space-time A*
   on the grid (:mod:`smores_cli.routing`).
4. **Dock** (Sec. 5.3.2-5.3.3): from the staging node drive to the staging
   point one cell out along the target face's normal, turn to the target
   heading (the pose adjustment that Eq. 6 performs in closed loop, planned
   here as its ideal outcome: y' = theta' = 0), then approach straight along
   the normal with the heading held, and wait ``dock_time`` for the EP-Faces.

Schedules.  ``paper`` runs Algorithm 2's groups one after another: a group's
modules start moving once the previous group has docked.  ``pipelined`` (the
default) lets every module travel as early as it can and dock as soon as its
parent is in place; both keep the rule that the root's LEFT/RIGHT docks finish
before its TOP/BOTTOM docks begin.  A target that lies in another action's
approach lane must be placed after it: such *blocking* pairs are extra
sequencing constraints; if they contradict the tree order the plan fails with
an error naming the modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from .errors import InputError, PlanningError
from .geometry import compose, relative
from .model import SCHEDULES, Choreography, Kinematics, Plan, ScheduledAction, id_key
from .motion import PairBuilder, TrackBuilder, min_distance
from .routing import (DIRS, Grid, Reservations, footprint, footprint_of, hold_pair, pair_footprint, route_agent,
                      route_pair)

__all__ = ["MODES", "choreograph"]

MODES = SCHEDULES


@dataclass
class _Agent:
    """Where an entity stands, idle, between its moves (mutable planning state)."""

    node: tuple
    axis: int
    free_from: int  # step from which it stands idle at ``node``
    track: TrackBuilder


@dataclass(frozen=True)
class _Dock:
    """Geometry of one docking action in m_tau's frame."""

    module: object
    to: object
    staging_node: tuple
    lane: np.ndarray  # (3, 2): staging node, staging point, target
    target: np.ndarray  # (3,) local target pose
    blocks: tuple  # modules whose targets lie in this lane (must dock later)


def _axis_heading(theta: float) -> float:
    return round(theta / (math.pi / 2)) * (math.pi / 2)


def _axis_of(theta: float) -> int:
    return int(round(theta / (math.pi / 2))) % 2


def _join(res, grid, agents_init, root_nodes, kin, width, step):
    """Stage 1: every entity to its own grid node, collision-free, in two slots.

    First with the corners of the cell each stands in (short slots); if one
    cannot join that way, again with up to three rings of nodes (longer slots).
    """
    idle = dict(res.idle)
    try:
        return _join_within(res, grid, agents_init, root_nodes, kin, width, step, rings=1)
    except PlanningError:
        res.idle = idle
        return _join_within(res, grid, agents_init, root_nodes, kin, width, step, rings=3)


def _join_within(res, grid, agents_init, root_nodes, kin, width, step, rings):
    r_max = grid.cell * math.sqrt(2) * rings
    slot_steps = math.ceil(((math.pi / 2 + math.pi / 4) / kin.turn_rate + r_max / kin.speed) / step - 1e-9)
    k_join = 2 * slot_steps
    ids = list(agents_init)
    xy = np.array([agents_init[e][:2] for e in ids]).reshape(-1, 2)
    near = cKDTree(xy).query_ball_point(xy, r=2 * r_max + width) if len(ids) else []
    chosen, taken, agents = {}, set(root_nodes), {}
    for idx, e in enumerate(ids):
        x, y, th = agents_init[e]
        best = None
        for ring in range(1, rings + 1):
            cands = sorted(((math.hypot(n[0] * grid.cell - x, n[1] * grid.cell - y), slot, n)
                            for n in grid.nearest(x, y, ring) for slot in (0, 1)))
            for _, slot, node in cands:
                if node in taken:
                    continue
                tb = TrackBuilder(0.0, x, y, th)
                tb.wait_until(slot * slot_steps * step)
                nx_, ny_ = grid.xy(node)
                tb.face_towards(nx_, ny_, kin.turn_rate)
                tb.drive_to(nx_, ny_, kin.speed)
                tb.turn_to(_axis_heading(tb.pose[2]), kin.turn_rate)
                tb.wait_until(k_join * step)
                track = tb.array()
                others = [chosen[ids[j]] for j in near[idx] if ids[j] in chosen]
                if res.piece_fits(e, track, set(), set(), 0, 0, step) and all(
                        _clear(track, o, width) for o in others) and _clear_of_root(track, res, width):
                    best = (node, tb, track)
                    break
            if best:
                break
        if best is None:
            raise PlanningError(f"module {e!r} cannot join the routing grid without coming closer than "
                                f"{width} m to another module", field="modules", subject="poses")
        node, tb, track = best
        chosen[e] = track
        taken.add(node)
        agents[e] = _Agent(node=node, axis=_axis_of(tb.pose[2]), free_from=k_join, track=tb)
        res.idle[node] = (e, grid.xy(node), 0)
    return agents, k_join


def _clear(a, b, width) -> bool:
    return min_distance(a, b)[0] >= width - 1e-9


def _clear_of_root(track, res, width) -> bool:
    root_track = res.tracks[0][1][0]
    return _clear(track, root_track, width)


def _dock_geometry(plan, local_targets, grid, width, kin, forbidden=None) -> dict:
    """Staging node, approach lane and blocking targets of every action (Sec. 5.3).

    The lane is the polyline staging node -> staging point -> target.  Targets
    of other modules closer than w to it must be placed after this action
    (they *block* it); the staging node is chosen among nearby nodes to block
    as few as possible, and never so that an ancestor (placed before) or a
    module in ``forbidden[module]`` blocks it.
    """
    forbidden = forbidden or {}
    ids = list(local_targets)
    centres = np.array([local_targets[m][:2] for m in ids])
    tree = cKDTree(centres)
    parent = {act.module: act.to for g in plan.groups for act in g.actions}
    docks = {}
    for g in plan.groups:
        for act in g.actions:
            t = local_targets[act.module]
            p = local_targets[act.to]
            n = (t[:2] - p[:2]) / np.linalg.norm(t[:2] - p[:2])
            s = t[:2] + kin.cell * n
            ancestors, u = set(forbidden.get(act.module, ())), act.to
            while u is not None:
                ancestors.add(u)
                u = parent.get(u)
            best = None
            for node in grid.nearest(s[0], s[1], rings=3):
                g_xy = np.array(grid.xy(node))
                lane = np.array([g_xy, s, t[:2]])
                reach = float(np.linalg.norm(g_xy - s)) + kin.cell + width
                near = {ids[i] for i in tree.query_ball_point(s, reach)} - {act.module}
                hit = [m for m in near if _lane_distance(lane, local_targets[m][:2]) < width - 1e-9]
                if any(m in ancestors for m in hit):
                    continue
                key = (len(hit), float(np.linalg.norm(g_xy - s)), node)
                if best is None or key < best[0]:
                    best = (key, node, lane, tuple(sorted(hit, key=id_key)))
            if best is None:
                raise PlanningError(f"no staging cell from which module {act.module!r} can approach {act.to!r} "
                                    "without passing through modules placed before it", field="groups")
            _, node, lane, blocks = best
            docks[act.module] = _Dock(act.module, act.to, node, lane, t, blocks)
    return docks


def _lane_distance(lane, point) -> float:
    best = math.inf
    for a, b in zip(lane[:-1], lane[1:]):
        ab = b - a
        ll = float(ab @ ab)
        s = 0.0 if ll == 0 else min(1.0, max(0.0, float((point - a) @ ab) / ll))
        best = min(best, float(np.linalg.norm(point - (a + s * ab))))
    return best


def _dependencies(plan, docks, root_module) -> nx.DiGraph:
    """Edges u -> v: v may start its docking phase only once u is docked."""
    deps = nx.DiGraph()
    actions = [a for g in plan.groups for a in g.actions]
    deps.add_nodes_from(a.module for a in actions)
    root_sides = [a.module for a in actions if a.to == root_module and a.to_face.is_side]
    for a in actions:
        if a.to != root_module:
            deps.add_edge(a.to, a.module, why="parent")
        elif not a.to_face.is_side:
            for s in root_sides:
                deps.add_edge(s, a.module, why="root LEFT/RIGHT first")
        for b in docks[a.module].blocks:
            deps.add_edge(a.module, b, why="lane")
    return deps


def _docking_order(plan, local_targets, grid, width, kin, root_module):
    """Lanes and dependencies without a cycle: where lanes block each other in a ring, re-choose the
    staging cell of one of them so that it avoids the next (a few tries), else fail naming the modules."""
    forbidden = {}
    tried = set()
    for _ in range(40):
        docks = _dock_geometry(plan, local_targets, grid, width, kin, forbidden)
        deps = _dependencies(plan, docks, root_module)
        try:
            cycle = nx.find_cycle(deps)
        except nx.NetworkXNoCycle:
            return docks, deps
        lanes = [(u, v) for u, v in cycle if deps.edges[u, v]["why"] == "lane" and (u, v) not in tried]
        for u, v in lanes:
            tried.add((u, v))
            trial = {**forbidden, u: forbidden.get(u, set()) | {v}}
            try:
                _dock_geometry(plan, local_targets, grid, width, kin, trial)
            except PlanningError:
                continue
            forbidden = trial
            break
        else:
            names = ", ".join(repr(u) for u, _ in cycle)
            raise PlanningError(f"no docking order exists: modules {names} block each other's approach lanes "
                                "(each target lies in another's lane)", field="groups")
    raise PlanningError("no docking order found: approach lanes keep blocking each other", field="groups")


def _follow(track: TrackBuilder, path, step, turn_steps, cell, res, owner):
    """Append a grid path to a track and hold its nodes; returns the time the module first moved."""
    first_move = None
    for (k, node, ax), (k2, node2, ax2) in zip(path[:-1], path[1:]):
        track.wait_until(k * step)
        if node2 != node:
            res.hold(owner, k, node, node2)
            track.drive_to(node2[0] * cell, node2[1] * cell, cell / step)
        elif ax2 != ax:
            for q in range(k, k2):
                res.hold(owner, q, node)
            track.turn_to(track.pose[2] + math.pi / 2, (math.pi / 2) / (turn_steps * step))
        else:
            res.hold(owner, k, node)
            continue
        if first_move is None:
            first_move = k * step
    return first_move


def _heading_after(path, theta):
    for (_, node, ax), (_, node2, ax2) in zip(path[:-1], path[1:]):
        if node == node2 and ax != ax2:
            theta += math.pi / 2
    return theta


def choreograph(plan: Plan, kinematics: Kinematics = Kinematics(), mode: str = "pipelined") -> Plan:
    """Plan every module's route and the docking schedule (Sec. 5.2-5.3).

    Parameters
    ----------
    plan : Plan
        A sequenced plan (groups from Algorithm 2).
    kinematics : Kinematics
        Speed and turn-rate limits (m/s, rad/s), approach speed, dock time, grid cell.
    mode : {"pipelined", "paper"}

    Returns
    -------
    Plan
        ``plan`` with its :class:`~smores_cli.model.Choreography`.

    Raises
    ------
    PlanningError
        If no collision-free schedule is found; the message names the modules.
    """
    if mode not in MODES:
        raise InputError(f"unknown schedule {mode!r}", field="schedule", expected=" or ".join(MODES))
    a = plan.assignment
    width = a.unfolding.topology.module_width
    kin = kinematics
    if kin.cell < width:
        raise InputError(f"grid cell {kin.cell} m is smaller than the module width {width} m", field="cell",
                         expected=f"a cell of at least {width} m")
    step = kin.cell / kin.speed
    turn_steps = max(1, math.ceil((math.pi / 2) / (kin.turn_rate * step) - 1e-9))
    pair_turn_steps = max(1, math.ceil((math.pi / 2) / (_pair_turn_rate(kin, width) * step) - 1e-9))
    grid = Grid(kin.cell)
    res = Reservations(width)
    m_tau = a.root_module
    base = a.targets.pose(m_tau)
    local_init = {m: relative(base, a.floor.modules.pose(m))[0] for m in a.floor.modules.ids}
    local_init.update({h: relative(base, a.floor.helpers.pose(h))[0] for h in a.floor.helpers.ids})
    local_target = {m: relative(base, a.targets.pose(m))[0] for m in a.floor.modules.ids}

    root_track = np.array([[0.0, 0.0, 0.0, 0.0]])
    root_nodes, root_edges = footprint(grid, [[0.0, 0.0]], width)
    res.hold_piece(m_tau, root_track, root_nodes, root_edges, 0, 0, forever=True)

    movers = {e: p for e, p in local_init.items() if e != m_tau}
    agents, k_join = _join(res, grid, movers, root_nodes, kin, width, step)

    docks, deps = _docking_order(plan, local_target, grid, width, kin, m_tau)

    zone = set()
    helped = {act.module for g in plan.groups for act in g.actions if act.helper is not None}
    for d in docks.values():
        zone |= footprint(grid, d.lane, width)[0]
        if d.module in helped:
            zone |= footprint_of(grid, _helper_sweep(d, grid, width), width)[0]
    _clear_zone(res, grid, agents, zone, k_join, turn_steps, step)

    group_of = {act.module: i for i, g in enumerate(plan.groups) for act in g.actions}
    actions = {act.module: act for g in plan.groups for act in g.actions}
    order = _priority(plan, deps, docks, agents, grid, mode, group_of)
    dock_end = {m_tau: 0}
    timing = {}
    for m in order:
        d = docks[m]
        ag = agents[m]
        k_ready = max((dock_end[u] for u in deps.predecessors(m)), default=0)
        act = actions[m]
        k_free = ag.free_from if act.helper is None else max(ag.free_from, agents[act.helper].free_from)
        if mode == "paper":
            g = group_of[m]
            prev = [x for x, gi in group_of.items() if gi == g - 1]
            late = [x for x in prev if x not in dock_end]
            if late:
                raise PlanningError(f"the paper schedule cannot run group by group here: module {m!r} must dock "
                                    f"before module {late[0]!r} of the previous group (its approach lane crosses "
                                    "that target); use --schedule pipelined", field="groups")
            starts = [max(k_free, max((dock_end[x] for x in prev), default=k_join))]
        else:  # just in time: leave so as to arrive when the parent is in place; else wait for it
            travel = _travel_steps(agents, act, d, grid, turn_steps)
            starts = sorted({max(k_free, k_ready - travel), max(k_free, k_ready)})
        attempts = [(k, push) for push in range(3) for k in starts]
        for attempt, (k_start, _) in enumerate(attempts):
            res.last_idle_blocker = None
            try:
                if act.helper is None:
                    timing[m] = _route_and_dock(res, grid, ag, d, m, k_start, k_ready, kin, step, turn_steps,
                                                width) + (None, None)
                else:
                    timing[m] = _route_and_dock_helped(res, grid, agents, d, act, k_start, k_ready, kin, step,
                                                       turn_steps, pair_turn_steps, width, zone)
                break
            except PlanningError:
                blocker = res.last_idle_blocker
                if attempt == len(attempts) - 1:
                    raise
                if blocker is not None and blocker in agents and blocker not in (m, act.helper):
                    # Push (Binder et al. 2019): the idle module in the way moves off this action's lane
                    lane = footprint_of(grid, [d.lane] + (_helper_sweep(d, grid, width) if act.helper else []), width)[0]
                    _clear_zone(res, grid, {blocker: agents[blocker]}, zone | lane, agents[blocker].free_from,
                                turn_steps, step, agents, strict=False)
        dock_end[m] = timing[m][3]

    routes = {}
    for e in list(a.floor.modules.ids) + list(a.floor.helpers.ids):
        if e == m_tau:
            rows = np.array([[0.0, *local_init[e][:2], 0.0]])
        else:
            rows = agents[e].track.array()
        world = compose(base, rows[:, 1:4])
        world[:, 2] = rows[:, 2 + 1] + base[2]
        out = np.column_stack([rows[:, 0], world])
        pose0 = a.floor.modules.pose(e) if e in local_target else a.floor.helpers.pose(e)
        out[0, 1:] = pose0
        if e in local_target:
            tgt = a.targets.pose(e)
            out[-1, 1:3] = tgt[:2]
            out[-1, 3] = out[-1, 3] + ((tgt[2] - out[-1, 3] + math.pi) % (2 * math.pi) - math.pi)
        routes[e] = out
    schedule = []
    for g in plan.groups:
        for act in g.actions:
            start, approach, docked, _, pickup, release = timing[act.module]
            schedule.append(ScheduledAction(act.module, act.to, start, approach, docked, act.helper, pickup, release))
    makespan = max((s.docked for s in schedule), default=0.0)
    return replace(plan, choreography=Choreography(routes=routes, schedule=tuple(schedule), makespan=makespan,
                                                   kinematics=kin, mode=mode))


def _travel_steps(agents, act, d, grid, turn_steps) -> int:
    """A lower estimate of the steps from leaving to the start of the docking piece."""
    here = agents[act.module].node
    dist = abs(here[0] - d.staging_node[0]) + abs(here[1] - d.staging_node[1])
    if act.helper is not None:
        h = agents[act.helper].node
        dist += abs(h[0] - here[0]) + abs(h[1] - here[1]) + 4
    return dist + 2 * turn_steps


def _priority(plan, deps, docks, agents, grid, mode, group_of) -> list:
    """Routing order: dependencies first; then (paper) group, then nearer modules first."""
    def dist(m):
        return float(np.linalg.norm(np.array(grid.xy(agents[m].node)) - docks[m].lane[1]))

    if mode == "paper":
        key = lambda m: (group_of[m], dist(m), id_key(m))  # noqa: E731
    else:
        level = {}
        for m in nx.topological_sort(deps):
            level[m] = max((level[u] + 1 for u in deps.predecessors(m)), default=0)
        key = lambda m: (level[m], dist(m), id_key(m))  # noqa: E731
    return list(nx.lexicographical_topological_sort(deps, key=key))


def _clear_zone(res, grid, movers, zone, k_from, turn_steps, step, everyone=None, strict=True):
    """Stage 2: entities standing idle where docking will happen move to the nearest free node outside.

    ``movers`` are the entities to clear (updated in place, and in
    ``everyone`` when given); with ``strict`` an entity that cannot get out
    is an error, else it stays.
    """
    everyone = movers if everyone is None else everyone
    pending = sorted((e for e, ag in movers.items() if ag.node in zone), key=id_key)
    taken = {ag.node for ag in everyone.values()}
    while pending:
        stuck = []
        for e in pending:
            ag = movers[e]
            moved = False
            dests = _free_nodes_near(ag.node, zone, taken, res, e, limit=12)
            departures = [ag.free_from + d for d in (0, 2, 5, 10, 20, 40)]
            for dest, k0 in ((dest, k0) for k0 in departures for dest in dests):
                if not all(res.node_free(ag.node, q, e) for q in range(ag.free_from, k0 + 1)):
                    continue
                path = route_agent(res, e, ag.node, ag.axis, k0, dest, turn_steps, horizon=200)
                if path is None or not res.unused_from([dest], path[-1][0], e):
                    continue
                for q in range(ag.free_from, k0):
                    res.hold(e, q, ag.node)
                del res.idle[ag.node]
                _follow(ag.track, path, step, turn_steps, grid.cell, res, e)
                k_arr, node, axis = path[-1]
                taken.discard(ag.node)
                taken.add(dest)
                res.idle[dest] = (e, grid.xy(dest), k_arr)
                movers[e] = everyone[e] = _Agent(node=dest, axis=axis, free_from=k_arr, track=ag.track)
                moved = True
                break
            if not moved:
                stuck.append(e)
        if len(stuck) == len(pending):
            if not strict:
                return
            names = ", ".join(repr(e) for e in stuck[:8])
            raise PlanningError(f"modules {names} cannot get out of the way of the assembly (no free route)",
                                field="modules", subject="poses")
        pending = stuck


def _free_nodes_near(node, zone, taken, res, owner, limit):
    """Nearest nodes outside ``zone`` and not taken, by breadth-first rings."""
    found = []
    for r in range(1, 60):
        ring = [(node[0] + i, node[1] + j) for i in range(-r, r + 1) for j in range(-r, r + 1)
                if max(abs(i), abs(j)) == r]
        ring.sort(key=lambda n: ((n[0] - node[0]) ** 2 + (n[1] - node[1]) ** 2, n))
        for n in ring:
            if n not in zone and n not in taken and n not in res.forever_nodes and res.unused_from([n], 0, owner):
                found.append(n)
                if len(found) >= limit:
                    return found
    return found


def _earliest(reach, wait_ok, fits, k_from: int, tries: int = 400, replans: int = 6):
    """Earliest step k >= k_from at which a timed piece can start, and the path that gets there.

    ``reach(until)`` routes to the piece's start node, arriving as early as
    possible (``until=None``) or in time to wait there until step ``until``;
    ``wait_ok(k)`` says whether the node is free at step k; ``fits(k)`` is
    ``True`` if the piece can start at step k, ``"never"`` if it cannot at
    any later step either, anything else to try the next step.  This is the *Wait* strategy of
    prioritized planning; a blocked wait triggers a new route (*Avoid*).
    """
    path = reach(None)
    if path is None:
        return None
    k = max(k_from, path[-1][0])
    verified = path[-1][0]
    for _ in range(tries):
        while path is not None and verified < k and wait_ok(verified):
            verified += 1
        if path is None or verified < k:
            if replans == 0:
                return None
            replans -= 1
            path = reach(k)
            if path is None:
                k += 1
                continue
            verified = k
        verdict = fits(k)
        if verdict is True:
            return path, k
        if verdict == "never":
            return None
        k += 1
    return None


def _shift(track: np.ndarray, dt: float) -> np.ndarray:
    return track + np.array([dt, 0.0, 0.0, 0.0])


def _route_and_dock(res, grid, ag, d, m, k_start, k_ready, kin, step, turn_steps, width):
    """Stages 3-4 for one module; returns (start s, approach s, docked s, docked step)."""
    placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
    lane_nodes, lane_edges = footprint(grid, d.lane, width)
    horizon = 4 * (abs(ag.node[0] - d.staging_node[0]) + abs(ag.node[1] - d.staging_node[1])) + 120
    shapes = {}

    def reach(until):
        h = horizon if until is None else until - k_start + 1
        return route_agent(res, m, ag.node, ag.axis, k_start, d.staging_node, turn_steps, horizon=h,
                           goal_until=until)

    def phase_shape(theta):
        key = round(theta, 9)
        if key not in shapes:
            gx, gy = grid.xy(d.staging_node)
            tb = TrackBuilder(0.0, gx, gy, theta)
            sx, sy = d.lane[1]
            tb.face_towards(sx, sy, kin.turn_rate)
            tb.drive_to(sx, sy, kin.speed)
            tb.turn_to(_nearest_heading(tb.pose[2], d.target[2]), kin.turn_rate)
            t_approach = tb.t
            tb.drive_to(d.target[0], d.target[1], kin.approach_speed)
            tb.wait_until(tb.t + kin.dock_time)
            shapes[key] = (tb.array(), t_approach, tb.t, math.ceil(tb.t / step - 1e-9))
        return shapes[key]

    found_path = [None]

    def reach_tracked(until):
        found_path[0] = reach(until)
        return found_path[0]

    def fits(k):
        theta = _heading_after(found_path[0], ag.track.pose[2])
        shape, _, _, n_steps = phase_shape(theta)
        why = res.piece_conflict(m, _shift(shape, k * step), lane_nodes, lane_edges, k, k + n_steps, step)
        return why or res.unused_from(placed_nodes | placed_edges, k + n_steps, m)

    found = _earliest(reach_tracked, lambda k: res.node_free(d.staging_node, k, m), fits, k_ready)
    if found is None:
        raise PlanningError(f"module {m!r} finds no collision-free route to dock to {d.to!r} "
                            "(tried waiting and rerouting)", field="groups")
    path, k_dock = found
    shape, t_app, t_dock, n_steps = phase_shape(_heading_after(path, ag.track.pose[2]))
    phase = _shift(shape, k_dock * step)
    k_end = k_dock + n_steps
    del res.idle[ag.node]
    for q in range(ag.free_from, k_start):
        res.hold(m, q, ag.node)
    first = _follow(ag.track, path, step, turn_steps, grid.cell, res, m)
    for q in range(path[-1][0], k_dock):
        res.hold(m, q, d.staging_node)
    ag.track.wait_until(k_dock * step)
    for row in phase[1:]:
        ag.track._push(*row)
    res.hold_piece(m, phase, lane_nodes, lane_edges, k_dock, k_end)
    res.hold_piece(m, phase[-1:], placed_nodes, placed_edges, k_end, k_end, forever=True)
    start = first if first is not None else k_dock * step
    return start, k_dock * step + t_app, k_dock * step + t_dock, k_end


def _follow_pair(pb: PairBuilder, path, step, turn_steps, cell, res, owner):
    """Append a carried pair's grid path (from :func:`route_pair`) to its tracks and hold its footprint."""
    for (k, node, hd, _), (k2, node2, hd2, move) in zip(path[:-1], path[1:]):
        pb.wait_until(k * step)
        if move == "wait":
            hold_pair(res, owner, node, hd, "wait", k)
        elif move in ("forward", "backward"):
            hold_pair(res, owner, node, hd, move, k)
            pb.drive_to(node2[0] * cell, node2[1] * cell, cell / step)
        else:
            hold_pair(res, owner, node, hd, move, k, turn_steps)
            dh = math.pi / 2 if move == "turn+" else -math.pi / 2
            pb.turn_to(pb.helper.pose[2] + dh, (math.pi / 2) / (turn_steps * step))


def _pair_heading_after(path, theta):
    for *_, move in path[1:]:
        if move in ("turn+", "turn-"):
            theta += math.pi / 2 if move == "turn+" else -math.pi / 2
    return theta


def _nearest_heading(theta, target):
    return theta + ((target - theta + math.pi) % (2 * math.pi) - math.pi)


def _sweep(tracks):
    return [tr[:, 1:3] for tr in tracks]


def _pair_turn_rate(kin, width) -> float:
    """Turn rate of a helper carrying a module: the module, one width out, must not exceed ``speed``."""
    return min(kin.turn_rate, kin.speed / width)


def _route_and_dock_helped(res, grid, agents, d, act, k_start, k_ready, kin, step, turn_steps, pair_turn_steps,
                           width, zone):
    """Stages 3-4 for an action whose moving face is LEFT/RIGHT (Sec. 5.3.3, Fig. 7).

    The helper drives to a node beside the module, turns its TOP to the
    module's face opposite the docking face, docks, and backs off a little
    with the module lifted; it carries it on the grid to the staging spot,
    turns it to face its parent and pushes it home; then it undocks, backs
    away and parks on a free node.  Returns (start, approach, docked, docked
    step, pickup, release) in seconds (the docked step as an int).
    """
    m, hid = act.module, act.helper
    ma, ha = agents[m], agents[hid]
    pair = frozenset((m, hid))
    back = act.face.opposite
    k_h0 = max(k_start, ha.free_from)
    options = []
    for q in (0, 1, -1, 2):
        theta_m = ma.track.pose[2] + q * math.pi / 2
        k_u = int(round((theta_m + back.angle) / (math.pi / 2))) % 4
        pick = (ma.node[0] + DIRS[k_u][0], ma.node[1] + DIRS[k_u][1])
        if pick in res.forever_nodes or (pick in res.idle and res.idle[pick][0] != hid):
            continue
        options.append((q, theta_m, k_u, pick))
    for q, theta_m, k_u, pick in options:
        turn_m = abs(q) * turn_steps
        u = DIRS[k_u]
        shapes = {}

        def pickup_shape(h_theta):
            key = round(h_theta, 9)
            if key not in shapes:
                px, py = grid.xy(pick)
                mx, my = grid.xy(ma.node)
                hb, mb = TrackBuilder(0.0, px, py, h_theta), TrackBuilder(0.0, mx, my, theta_m)
                hb.turn_to(_nearest_heading(h_theta, math.atan2(-u[1], -u[0])), kin.turn_rate)
                hb.drive_to(mx + width * u[0], my + width * u[1], kin.approach_speed)
                hb.wait_until(hb.t + kin.dock_time)
                mb.wait_until(hb.t)
                t_pick = hb.t
                PairBuilder(hb, mb, width).drive_to(px, py, kin.approach_speed)
                n_steps = math.ceil(hb.t / step - 1e-9)
                hb.wait_until(n_steps * step)
                mb.wait_until(n_steps * step)
                tracks = [hb.array(), mb.array()]
                shapes[key] = (tracks, footprint_of(grid, _sweep(tracks), width), t_pick, n_steps)
            return shapes[key]

        h_path = [None]

        def reach(until):
            h = 400 if until is None else until - k_h0 + 1
            h_path[0] = route_agent(res, hid, ha.node, ha.axis, k_h0, pick, turn_steps, horizon=h, goal_until=until)
            return h_path[0]

        def fits(k):
            tracks, (nodes, edges), _, n_steps = pickup_shape(_heading_after(h_path[0], ha.track.pose[2]))
            if k - turn_m < ma.free_from:
                return "later"
            return res.piece_conflict(pair, [_shift(t, k * step) for t in tracks], nodes, edges, k, k + n_steps,
                                      step) or True

        found = _earliest(reach, lambda k: res.node_free(pick, k, hid), fits, max(k_h0, ma.free_from + turn_m))
        if found is None:
            continue
        path, k_pick = found
        h_theta = _heading_after(path, ha.track.pose[2])
        tracks, (p_nodes, p_edges), t_pick, n_pick = pickup_shape(h_theta)
        pickup_tracks = [_shift(t, k_pick * step) for t in tracks]
        k_carry = k_pick + n_pick
        delivered = _carry_and_deliver(res, grid, pair, hid, m, d, pick, (k_u + 2) % 4, k_carry, k_ready, kin, step,
                                       pair_turn_steps, width, zone, pickup_tracks[0][-1, 3], theta_m)
        if delivered is None:
            continue
        c_path, k_deliver, deliver, (d_nodes, d_edges), t_approach, t_docked, k_end, park = delivered
        # commit: the module waits (and turns), the helper drives over, picks it up, carries and delivers it
        del res.idle[ma.node]
        del res.idle[ha.node]
        for qk in range(ma.free_from, k_pick):
            res.hold(m, qk, ma.node)
        for qk in range(ha.free_from, k_h0):
            res.hold(hid, qk, ha.node)
        first_h = _follow(ha.track, path, step, turn_steps, grid.cell, res, hid)
        for qk in range(path[-1][0], k_pick):
            res.hold(hid, qk, pick)
        ha.track.wait_until(k_pick * step)
        ma.track.wait_until((k_pick - turn_m) * step)
        if q:
            ma.track.turn_to(theta_m, (abs(q) * math.pi / 2) / (turn_m * step))
        ma.track.wait_until(k_pick * step)
        for tb, tr in zip((ha.track, ma.track), pickup_tracks):
            for row in tr[1:]:
                tb._push(*row)
        res.hold_piece(pair, pickup_tracks, p_nodes, p_edges, k_pick, k_carry)
        live = PairBuilder(ha.track, ma.track, width)
        _follow_pair(live, c_path, step, pair_turn_steps, grid.cell, res, pair)
        k_arrive, stage_node, stage_heading, _ = c_path[-1]
        hold_pair(res, pair, stage_node, stage_heading, "wait", k_arrive, k_deliver - k_arrive)
        live.wait_until(k_deliver * step)
        for tb, tr in zip((ha.track, ma.track), deliver):
            for row in tr[1:]:
                tb._push(*row)
        res.hold_piece(pair, deliver, d_nodes, d_edges, k_deliver, k_end)
        k_docked = math.ceil(t_docked / step - 1e-9)
        placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
        res.hold_piece(m, deliver[1][-1:], placed_nodes, placed_edges, k_docked, k_docked, forever=True)
        res.idle[park] = (hid, grid.xy(park), k_end)
        agents[hid] = _Agent(node=park, axis=_axis_of(ha.track.pose[2]), free_from=k_end, track=ha.track)
        if park in zone:  # out of the way of the docks still to come
            _clear_zone(res, grid, {hid: agents[hid]}, zone, k_end, turn_steps, step, agents, strict=False)
        start = first_h if first_h is not None else k_pick * step
        return start, t_approach, t_docked, k_docked, k_pick * step + t_pick, t_docked
    raise PlanningError(f"helper {hid!r} finds no collision-free way to carry module {m!r} to {d.to!r}",
                        field="groups")


def _carry_and_deliver(res, grid, pair, hid, m, d, pick, heading, k_carry, k_ready, kin, step, pair_turn_steps,
                       width, zone, h_theta, m_theta):
    """Route the carried pair to the staging spot; plan the push home and the helper's retreat.

    Returns (path, start step, [helper, module] tracks, footprint, approach s, docked s, end step, park node)
    or ``None``.
    """
    n = (d.lane[1] - d.target[:2]) / np.linalg.norm(d.lane[1] - d.target[:2])  # outward face normal
    helper_stage = d.lane[1] + width * n
    final_heading = math.atan2(-n[1], -n[0])
    stage_node = grid.nearest(*helper_stage, rings=1)[0]
    placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
    rate = _pair_turn_rate(kin, width)
    shapes = {}

    def deliver_shape(theta):
        key = round(theta, 9)
        if key in shapes:
            return shapes[key]
        sx, sy = grid.xy(stage_node)
        hb = TrackBuilder(0.0, sx, sy, theta)
        mb = TrackBuilder(0.0, sx + width * math.cos(theta), sy + width * math.sin(theta), m_theta + theta - h_theta)
        pb = PairBuilder(hb, mb, width)
        pb.face_towards(*helper_stage, rate)
        pb.drive_to(*helper_stage, kin.speed)
        pb.turn_to(_nearest_heading(hb.pose[2], final_heading), rate)
        t_approach = hb.t
        pb.drive_to(*(d.target[:2] + width * n), kin.approach_speed)
        pb.wait_until(hb.t + kin.dock_time)
        t_docked = hb.t
        hb.drive_to(*(d.lane[1]), kin.approach_speed)  # undock and back off one cell from the face
        park = next((node for node in grid.nearest(*d.lane[1], rings=2)
                     if node not in res.idle and node not in res.forever_nodes), None)
        if park is None:
            shapes[key] = None
            return None
        hb.face_towards(*grid.xy(park), kin.turn_rate)
        hb.drive_to(*grid.xy(park), kin.speed)
        hb.turn_to(_axis_heading(hb.pose[2]), kin.turn_rate)
        n_steps = math.ceil(hb.t / step - 1e-9)
        hb.wait_until(n_steps * step)
        mb.wait_until(n_steps * step)
        tracks = [hb.array(), mb.array()]
        shapes[key] = (tracks, footprint_of(grid, _sweep(tracks), width), t_approach, t_docked, n_steps, park)
        return shapes[key]

    c_path = [None]

    def reach(until):
        h = 400 if until is None else until - k_carry + 1
        c_path[0] = route_pair(res, pair, pick, heading, k_carry, stage_node, pair_turn_steps, horizon=h,
                               goal_until=until)
        return c_path[0]

    def fits(k):
        shape = deliver_shape(_pair_heading_after(c_path[0], h_theta))
        if shape is None:
            return "never"
        tracks, (nodes, edges), _, t_docked, n_steps, park = shape
        k_docked = k + math.ceil(t_docked / step - 1e-9)
        why = res.piece_conflict(pair, [_shift(t, k * step) for t in tracks], nodes, edges, k, k + n_steps, step)
        return why or (res.unused_from(placed_nodes | placed_edges, k_docked, m)
                       and res.unused_from([park], k + n_steps, hid))

    def wait_ok(k):
        return _pair_wait_free(res, pair, stage_node, c_path[0][-1][2], k)

    found = _earliest(reach, wait_ok, fits, k_ready)
    if found is None:
        return None
    path, k = found
    tracks, fp, t_approach, t_docked, n_steps, park = deliver_shape(_pair_heading_after(path, h_theta))
    return (path, k, [_shift(t, k * step) for t in tracks], fp, k * step + t_approach, k * step + t_docked,
            k + n_steps, park)


def _helper_sweep(d, grid, width) -> list:
    """Polylines covering where a helper delivering ``d`` and its load may go (stage 4 with a helper)."""
    n = (d.lane[1] - d.target[:2]) / np.linalg.norm(d.lane[1] - d.target[:2])
    helper_stage = d.lane[1] + width * n
    stage = np.array(grid.xy(grid.nearest(*helper_stage, rings=1)[0]))
    ring = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 25)]) * width
    return [np.array([stage, helper_stage, d.target[:2] + width * n]), stage + ring, helper_stage + ring]


def _pair_wait_free(res, owner, node, heading, k):
    nodes, edges = pair_footprint(node, heading, "wait")
    return all(res.node_free(n, k, owner) for n in nodes) and all(res.edge_free(a, b, k, owner) for a, b in edges)
