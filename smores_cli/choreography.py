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

This module orders the actions; :mod:`smores_cli.docking` routes and docks one
module, :mod:`smores_cli.helping` the actions a helper carries.
"""

from __future__ import annotations

import math
from dataclasses import replace

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from .docking import Agent, Dock, axis_heading, axis_of, clear_zone, nearest_heading, route_and_dock
from .errors import InputError, PlanningError
from .geometry import compose, relative
from .helping import helper_sweep, pair_turn_rate, route_and_dock_helped
from .model import SCHEDULES, Choreography, Kinematics, Plan, ScheduledAction, id_key
from .motion import TrackBuilder, min_distance
from .routing import Grid, Reservations, footprint, footprint_of, polyline_distance

__all__ = ["MODES", "choreograph"]

MODES = SCHEDULES


def _join(res, grid, agents_init, root_nodes, root_track, kin, width, step):
    """Stage 1: every entity to its own grid node, collision-free, in two slots.

    First with the corners of the cell each stands in (short slots); if one
    cannot join that way, again with up to three rings of nodes (longer slots).
    """
    idle = dict(res.idle)
    try:
        return _join_within(res, grid, agents_init, root_nodes, root_track, kin, width, step, rings=1)
    except PlanningError:
        res.idle = idle
        return _join_within(res, grid, agents_init, root_nodes, root_track, kin, width, step, rings=3)


def _join_within(res, grid, agents_init, root_nodes, root_track, kin, width, step, rings):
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
                tb.turn_to(axis_heading(tb.pose[2]), kin.turn_rate)
                tb.wait_until(k_join * step)
                track = tb.array()
                others = [chosen[ids[j]] for j in near[idx] if ids[j] in chosen]
                if _apart(track, root_track, width) and all(_apart(track, o, width) for o in others):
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
        agents[e] = Agent(node=node, axis=axis_of(tb.pose[2]), free_from=k_join, track=tb)
        res.idle[node] = (e, grid.xy(node), 0)
    return agents, k_join


def _apart(a, b, width) -> bool:
    """Two tracks never closer than ``width`` (m)."""
    return min_distance(a, b)[0] >= width - 1e-9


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
                hit = [m for m in near if polyline_distance(lane, local_targets[m][:2]) < width - 1e-9]
                if any(m in ancestors for m in hit):
                    continue
                key = (len(hit), float(np.linalg.norm(g_xy - s)), node)
                if best is None or key < best[0]:
                    best = (key, node, lane, tuple(sorted(hit, key=id_key)))
            if best is None:
                raise PlanningError(f"no staging cell from which module {act.module!r} can approach {act.to!r} "
                                    "without passing through modules placed before it", field="groups")
            _, node, lane, blocks = best
            docks[act.module] = Dock(act.module, act.to, node, lane, t, blocks)
    return docks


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
    pair_turn_steps = max(1, math.ceil((math.pi / 2) / (pair_turn_rate(kin, width) * step) - 1e-9))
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
    agents, k_join = _join(res, grid, movers, root_nodes, root_track, kin, width, step)

    docks, deps = _docking_order(plan, local_target, grid, width, kin, m_tau)

    zone = set()
    helped = {act.module for g in plan.groups for act in g.actions if act.helper is not None}
    for d in docks.values():
        zone |= footprint(grid, d.lane, width)[0]
        if d.module in helped:
            zone |= footprint_of(grid, helper_sweep(d, grid, width), width)[0]
    clear_zone(res, grid, agents, zone, k_join, turn_steps, step)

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
                    timing[m] = route_and_dock(res, grid, ag, d, m, k_start, k_ready, kin, step, turn_steps,
                                                width) + (None, None)
                else:
                    timing[m] = route_and_dock_helped(res, grid, agents, d, act, k_start, k_ready, kin, step,
                                                       turn_steps, pair_turn_steps, width, zone)
                break
            except PlanningError:
                blocker = res.last_idle_blocker
                if attempt == len(attempts) - 1:
                    raise
                if blocker is not None and blocker in agents and blocker not in (m, act.helper):
                    # Push (Binder et al. 2019): the idle module in the way moves off this action's lane
                    lane = footprint_of(grid, [d.lane] + (helper_sweep(d, grid, width) if act.helper else []), width)[0]
                    clear_zone(res, grid, {blocker: agents[blocker]}, zone | lane, agents[blocker].free_from,
                                turn_steps, step, agents, strict=False)
        dock_end[m] = timing[m][3]

    routes = {e: _world_route(a, e, root_track if e == m_tau else agents[e].track.array(), base)
              for e in list(a.floor.modules.ids) + list(a.floor.helpers.ids)}
    schedule = []
    for g in plan.groups:
        for act in g.actions:
            start, approach, docked, _, pickup, release = timing[act.module]
            schedule.append(ScheduledAction(act.module, act.to, start, approach, docked, act.helper, pickup, release))
    makespan = max((s.docked for s in schedule), default=0.0)
    return replace(plan, choreography=Choreography(routes=routes, schedule=tuple(schedule), makespan=makespan,
                                                   kinematics=kin, mode=mode))


def _world_route(a, e, rows: np.ndarray, base: np.ndarray) -> np.ndarray:
    """A track planned in m_tau's frame as world-frame route rows, pinned exactly to the entity's floor
    pose at the start and (modules) its target pose at the end; headings stay unwrapped."""
    out = np.column_stack([rows[:, 0], compose(base, rows[:, 1:4])])
    out[:, 3] = rows[:, 3] + base[2]
    out[0, 1:] = a.floor.modules.pose(e) if e in a.floor.modules.ids else a.floor.helpers.pose(e)
    if e in a.targets.ids:
        target = a.targets.pose(e)
        out[-1, 1:3] = target[:2]
        out[-1, 3] = nearest_heading(out[-1, 3], target[2])
    return out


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
