"""The timed docking choreography of a plan: routes and schedule (Sec. 5.2-5.3, 6).

Every module's trajectory from where it stands to docked:

1. **Join the grid** (:mod:`smores_cli.motion.joining`).  The routing grid (cells of
   ``Kinematics.cell``, 10 cm in Sec. 6) is aligned with and centred on m_tau;
   each free module and helper drives a short collision-free leg to a node.
2. **Order the docks** (:mod:`smores_cli.motion.assembly_order`): an assembly order in
   which every staging node is reachable and every approach lane is open, the
   staging node of each action, and the lane-blocking dependencies.
3. **Route** each action in that order by prioritized planning (Silver 2005;
   Binder et al. 2019) on a space-time reservation table
   (:mod:`smores_cli.motion.spacetime`): the earliest window in which the action's
   footprint (the nodes its square-body manoeuvre keeps clear,
   :mod:`smores_cli.motion.footprints`) is free, its staging nodes can be entered and its helper can leave its
   parking node afterwards is found; the module (and its helper) are routed
   by A* to their staging nodes to arrive by then (a weighted A* guided by
   the distance around the structure where the Manhattan heuristic fails),
   and the footprint is held for the window.  Idle modules standing where a
   footprint falls, or in the way of a route, are first sent to parking nodes
   out of the build zone that no route crosses later (*push*; a module and
   its helper on each other's staging nodes: one steps aside); a route that
   cannot be found at the first window is tried at later ones (*wait*) before
   the plan fails with an error naming the module.
4. **Dock** (Sec. 5.3.2-5.3.3, :mod:`smores_cli.motion.staging`): staging node ->
   staging point one (to three) cells out along the face normal, turn to the target
   heading (the ideal outcome y' = theta' = 0 of the Eq. 6 pose adjustment),
   straight approach with the heading held at ``approach_speed``, and
   ``dock_time`` for the EP-Faces.  A LEFT/RIGHT dock is pushed home by the
   helper that can be there first; it drives to its point H while the module
   drives to S where their legs keep apart, and approaches the module once it
   stands turned at S.  Each approach (and each helper's way back) is held in
   two phases, all but its last :data:`~smores_cli.motion.staging.NEAR` and
   that last stretch, so what touches a docked square waits only for the end.

Schedules.  ``paper`` keeps Algorithm 2's groups: a group's modules leave for
their docks once the previous group is docked.  ``pipelined`` (the default)
lets every module travel early and dock as soon as its parent is in place.
Both keep the root's LEFT/RIGHT docks before its TOP/BOTTOM approaches.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from smores_cli.core import (
    SCHEDULES,
    Choreography,
    InputError,
    Kinematics,
    Plan,
    PlanningError,
    ScheduledAction,
    box_separation,
    compose,
    id_key,
    nearest_heading,
    relative,
    segment_gaps,
)

from .assembly_order import docking_order
from .footprints import NodePatterns, segment_box_distance
from .joining import axis_heading, axis_of, join_grid
from .spacetime import (
    Grid,
    Reservations,
    breadth_first,
    distance_field,
    flood_states,
    search,
    walled_in,
)
from .staging import NEAR, helper_points

__all__ = ["can_order", "choreograph"]

_MARGIN = 8  # grid cells beyond every start and target
_WEIGHT = 2.0  # weighted A* for the long way round (Pohl 1970)
_REACH_BUDGET = 64  # nodes a flood explores to prove a parking node walled in (the pockets seen hold 1 or 2)
_EFFORT = 8  # at most this many times the expansions for a module that keeps finding no route
_STAND = 400  # steps a leg may stand at its goal for its partner's (:meth:`_Planner.in_turn`)
_OTHERS = 4  # other helpers :meth:`_Planner.in_turn` tries when the action's helper finds no way
SIDE_CLEARANCE = 0.01  # m between the squares of two manoeuvres at the same time


class _Entity:
    """Where a module or helper stands on the grid and its track so far."""

    def __init__(self, node, axis, since, track):
        self.node, self.axis, self.since, self.track = node, axis, since, track


class _Planner:
    def __init__(self, plan: Plan, kin: Kinematics, mode: str, progress=None):
        a = plan.assignment
        self.plan, self.kin, self.mode, self.progress = plan, kin, mode, progress
        self.width = a.unfolding.topology.module_width
        self.tau = kin.cell / kin.speed
        self.turn_steps = max(1, math.ceil((math.pi / 2) / kin.turn_rate / self.tau - 1e-9))
        self.clearance = float(kin.clearance)
        self.root = a.root_module
        self.base = a.targets.pose(self.root)
        self.init = {m: relative(self.base, a.floor.modules.pose(m))[0] for m in a.floor.modules.ids}
        self.init.update({h: relative(self.base, a.floor.helpers.pose(h))[0] for h in a.floor.helpers.ids})
        self.target = {m: relative(self.base, a.targets.pose(m))[0] for m in a.floor.modules.ids}
        self.target[self.root] = np.zeros(3)
        self.helpers = sorted(a.floor.helpers.ids, key=id_key)
        self.actions = {act.module: act for g in plan.groups for act in g.actions}
        # modules without an action are in place from the start, like the root (a reconfiguration's kept part)
        self.in_place = {m for m in a.floor.modules.ids if m != self.root and m not in self.actions}
        self.group_of = {act.module: i for i, g in enumerate(plan.groups) for act in g.actions}
        pts = np.array([p[:2] for p in list(self.init.values()) + list(self.target.values())])
        lo = np.floor(pts.min(axis=0) / kin.cell).astype(int) - _MARGIN
        hi = np.ceil(pts.max(axis=0) / kin.cell).astype(int) + _MARGIN
        self.grid = Grid(kin.cell, tuple(lo), tuple(hi))
        self.fields = {}  # goal node -> distance field, for the current action's attempts
        self.legs = {}  # module -> seconds of its leg (and its helper's) from the staging node, for timeline
        self.patterns = NodePatterns(self.grid, self.width)  # node sets by shape and offset in the cell

    # -- set-up ---------------------------------------------------------------------------------------
    def prepare(self):
        grid, kin, w = self.grid, self.kin, self.width
        acts = [self.actions[m] for m in self.actions]
        if any(act.helper is not None for act in acts) and not self.helpers:
            need = next(act.module for act in acts if act.helper is not None)
            raise PlanningError(f"module {need!r} docks with a LEFT/RIGHT face and needs a helper, but the floor has "
                                "none", field="helpers", subject="poses")
        self.order = docking_order(self.target, self.plan.groups, self.root, grid, w, kin.cell,
                                   keep_groups=self.mode == "paper", clearance=self.clearance)
        self.phase_nodes, self.phase_turns, self.footprint = {}, {}, {}
        self.structure, self.structure_walls, self.structure_turns, regions = {}, {}, {}, {}
        helped = []
        for m, lane in self.order.lanes.items():
            regions[m] = lane.regions(grid, w, kin.cell)
            if lane.helper_node is not None:
                helped.append(m)
            self.phase_nodes[m] = [self.patterns.hold(x, 0.0) for x in regions[m]]
            self.phase_turns[m] = [self.patterns.turn(x, 0.0) for x in regions[m]]
            self.structure[m], self.structure_walls[m], self.structure_turns[m] = self.docked_nodes(lane.target)
            # where nobody may stand while it docks or once it is docked (nor stand idle where it could no
            # longer turn to leave)
            self.footprint[m] = set().union(*self.phase_nodes[m]) | self.structure[m] | self.structure_turns[m]
        self.zone = set().union(*self.footprint.values()) if self.footprint else set()
        # helped actions whose helper may go to H while the module goes to S: the two legs (and the module's
        # wait at S) keep apart; all tested in one batch, the module's part of action i as 2 i, the helper's
        # as 2 i + 1 (pairs across actions are dropped)
        legs = {2 * i + side: [regions[m][0] | regions[m][1]] if side == 0 else [regions[m][4]]
                for i, m in enumerate(helped) for side in (0, 1)}
        near = {u[0] // 2 for u, v in _conflicts(legs, SIDE_CLEARANCE) if u[0] // 2 == v[0] // 2}
        self.together = {m: i not in near for i, m in enumerate(helped)}
        tokens = _conflicts(regions, SIDE_CLEARANCE)
        base = grid.size
        for i, ((u, pu), (v, pv)) in enumerate(tokens):
            self.phase_nodes[u][pu].add(base + i)
            self.phase_nodes[v][pv].add(base + i)
        self.res = Reservations(grid.size, len(tokens), adjacent=[grid.neighbours(n) for n in range(grid.size)])
        root_nodes, root_walls, root_turns = self.docked_nodes(np.zeros(3))
        for m in self.in_place:
            held, walls, turns = self.docked_nodes(self.target[m])
            root_nodes, root_walls, root_turns = root_nodes | held, root_walls | walls, root_turns | turns
        self.res.add_structure(root_nodes, 0)
        self.res.add_walls(root_walls, 0)
        self.res.add_noturn(root_turns, 0)
        starts = {e: p for e, p in self.init.items() if e != self.root and e not in self.in_place}
        structure = [(0.0, 0.0)] + [tuple(self.target[m][:2]) for m in sorted(self.in_place, key=id_key)]
        tracks, nodes, t_join = join_grid(starts, grid, kin, w, root_nodes, structure=structure)
        self.k_join = math.ceil(t_join / self.tau - 1e-9)
        self.ent = {}
        for e in sorted(starts, key=id_key):
            tb = tracks[e]
            self.ent[e] = _Entity(nodes[e], axis_of(tb.pose[2]), self.k_join, tb)
            self.res.set_idle(e, nodes[e], self.k_join)
        final = [self.docked_nodes(t) for t in self.target.values()]
        free = _reachable(grid, *(set().union(*(f[i] for f in final)) for i in range(3)))
        for e in sorted(self.ent, key=id_key):
            if (self.ent[e].node, self.ent[e].axis) not in free:  # shut in by the finished structure
                self.evacuate(e, set())

    @functools.cached_property
    def built(self) -> set:
        """The nodes the finished structure holds (worked out when first needed: a fallback's)."""
        return set().union(*(self.docked_nodes(t)[0] for t in self.target.values()))

    def field_at(self, goals, k) -> list:
        """A :func:`distance_field` to ``goals`` (a node or nodes) around the structure in place at step ``k``
        and its walls."""
        res = self.res
        return distance_field(self.grid, goals, res.structure_at(k), res.walled_at(k))

    def docked_nodes(self, target) -> tuple:
        """(held nodes, walled edges, no-turn nodes) of a docked module at ``target``: where a grid module
        would come within the clearance of its square standing, driving, or turning in place."""
        return self.patterns.docked(target[0], target[1], self.clearance)

    # -- moving idle entities out of the way ------------------------------------------------------------
    def follow(self, e, path):
        """Append a grid path (states from :func:`search`, held by :meth:`hold_path`) to ``e``'s track."""
        ent = self.ent[e]
        first = ent.track.follow_steps(path, self.grid.xy, self.tau, self.kin.turn_rate)
        _, ent.node, ent.axis = path[-1]
        return first

    def evacuate(self, e, avoid: set, anywhere: bool = False) -> bool:
        """Send idle ``e`` to the nearest parking node out of the build zone it can reach; False if none.

        With ``anywhere`` the parking node may lie in the build zone, where the
        finished structure does not stand (the fallback for ``e`` shut in a pocket of
        the zone by what was planned since it went idle: a step aside out of
        ``avoid``, and another action may move it again later).

        The six nearest parking nodes are tried one by one (A*); failing that,
        one search heads for any of the 64 nearest, guided by the distance
        around the structure already in place, and failing that a weighted one
        (Pohl 1970) with four times the expansions: from deep inside a large
        build zone the way out is long, and every wait for somebody passing
        widens what an optimal search must expand.  A parking node that a
        flood from it shows walled in (structure and modules idle for good) is
        not searched for: such a search fails, but only after all its
        expansions (half the failed ones at 5000 modules), so the plan is the
        same.
        """
        res, grid = self.res, self.grid
        ent = self.ent[e]
        cands = []
        for v, _ in breadth_first(grid, ent.node, lambda v: v not in res.structure, walls=res.walls):
            d = res.idle.get(v)
            if v != ent.node and (v not in self.built if anywhere else v not in self.zone) and v not in avoid \
                    and (d is None or d[0] == e) \
                    and res.forever_free(v, ent.since, (e,)):  # nobody passes there later either
                cands.append(v)
                if len(cands) == 64:
                    break
        # a search for a node walled in by structure or idle modules fails, after all its expansions: a
        # flood from the node (out of a small pocket, cheaper than the search) proves it
        @functools.cache
        def shut(p):
            return walled_in(res.reach(grid, p, ent.since, e), ent.node, _REACH_BUDGET)

        paths = (search(res, grid, e, ent.node, ent.axis, ent.since, p,
                        lambda k, p=p: res.forever_free(p, k, (e,)), self.turn_steps, max_expansions=4000)
                 for p in cands[:6] if not shut(p))
        path = next((p for p in paths if p is not None), None)
        if path is None and cands and not all(map(shut, cands)):
            since = ent.since
            field = self.field_at(cands, since)
            if field[ent.node] >= 0:
                for cap, weight in ((30000, 1.0), (120000, _WEIGHT)):
                    path = search(res, grid, e, ent.node, ent.axis, since, frozenset(cands),
                                  lambda k, p: res.forever_free(p, k, (e,)), self.turn_steps, max_expansions=cap,
                                  field=field, weight=weight)
                    if path is not None:
                        break
        if path is None:
            return False
        self.hold_path(e, path, path[-1][0])
        self.follow(e, path)
        ent.since = path[-1][0]
        res.set_idle(e, ent.node, ent.since)
        return True

    def push_along(self, e, goal, owners) -> list:
        """Idle entities on a shortest static path from ``e`` to ``goal``: move them away (Push)."""
        res, grid = self.res, self.grid
        for u, prev in breadth_first(grid, self.ent[e].node, lambda v: v not in res.structure, walls=res.walls):
            if u == goal:
                break
        else:
            return []
        path = []
        while u is not None:
            path.append(u)
            u = prev[u]
        moved = []
        for u in path:
            d = res.idle.get(u)
            if d is not None and d[0] not in owners and self.evacuate(d[0], set(path)):
                moved.append(d[0])
        return moved

    # -- one action ---------------------------------------------------------------------------------------
    def timeline(self, m, helper, k, t_ready):
        """Step ranges in which each phase of an action may run if its window opens at step ``k``.

        Every turn may take from no time to its longest (a quarter turn to face
        the next point, a half turn to the target heading), so each phase gets
        ``[earliest start, latest end]``; the reservations cover every timing
        the manoeuvre can actually have.

        Returns
        -------
        (steps, k_struct, k_end) : (list of (int, int), int, int)
            Per phase its steps ``[k0, k1)``; the step from which the module is
            structure; the step at which the whole action is over.
        """
        kin, lane, grid, w, tau = self.kin, self.order.lanes[m], self.grid, self.width, self.tau
        c, om, v, va = kin.cell, kin.turn_rate, kin.speed, kin.approach_speed
        q, half = (math.pi / 2) / om, math.pi / om
        t0 = k * tau
        d = lane.stage  # the approach (and the helper's push) is d metres long
        if m not in self.legs:  # a lane's legs do not change: worked out once
            hleg = None
            if lane.helper_node is not None:
                h = helper_points(lane.target, lane.normal, w, c, d)[0]
                hleg = float(np.linalg.norm(grid.xy(lane.helper_node) - h)) / v
            self.legs[m] = float(np.linalg.norm(grid.xy(lane.node) - lane.staging)) / v, hleg
        leg, hleg = self.legs[m]
        s_lo, s_hi = t0 + leg, t0 + q + leg + half  # at S, turned to the target heading
        far = (d - NEAR) / va  # the approach up to NEAR short of the target
        if helper is None:
            dock_hi = max(s_hi, t_ready) + d / va + kin.dock_time
            # the wait at S until the approach may start, then the lane only from then on
            a_lo, a_hi = max(s_lo, t_ready), max(s_hi, t_ready)
            spans = [(t0, s_hi), (s_lo, a_hi), (a_lo, a_hi + far), (a_lo + far, dock_hi)]
            end_hi = dock_hi
        else:
            h0_lo, h0_hi = (t0, t0) if self.together[m] else (s_lo, s_hi)  # the helper leaves then
            at_h_lo, at_h_hi = h0_lo + hleg, h0_hi + q + hleg + half
            # it approaches the module once both stand turned, it at H and the module at S
            pick_lo = max(at_h_lo, s_lo) + c / va + kin.dock_time
            pick_hi = max(at_h_hi, s_hi) + c / va + kin.dock_time
            push_lo, push_hi = max(pick_lo, t_ready), max(pick_hi, t_ready)
            dock_lo = push_lo + d / va + kin.dock_time
            dock_hi = push_hi + d / va + kin.dock_time
            rel_lo, rel_hi = dock_lo + kin.dock_time, dock_hi + kin.dock_time
            end_hi = rel_hi + (c + d) / v + q + hleg + q / 2
            spans = [(t0, s_hi), (s_lo, push_hi), (push_lo, push_hi + far), (push_lo + far, dock_hi),
                     (t0, at_h_hi), (at_h_lo, rel_hi), (rel_lo, rel_hi + NEAR / v), (rel_lo, end_hi)]
        steps = [(math.floor(a / tau + 1e-9), math.ceil(b / tau - 1e-9)) for a, b in spans]
        return steps, math.ceil(dock_hi / tau - 1e-9), math.ceil(end_hi / tau - 1e-9)

    def window(self, m, helper, k_from, t_ready):
        """Earliest step >= k_from at which every phase of the action finds its nodes free."""
        res = self.res
        owners = (m,) if helper is None else (m, helper)
        phases = [sorted(n) for n in self.phase_nodes[m]]
        turns = [sorted(n) for n in self.phase_turns[m]]
        struct = sorted(self.structure[m])
        struct_turns = sorted(self.structure_turns[m])
        struct_walls = sorted(self.structure_walls[m])
        lane = self.order.lanes[m]
        arrive = [lane.node] if helper is None else [lane.node, lane.helper_node]  # entered just before k
        leave = self.turn_steps + 2  # the helper parks at its node after the action: time to turn and go
        k = k_from
        for _ in range(5000):
            steps, k_struct, k_end = self.timeline(m, helper, k, t_ready)
            bad = next((kk - k0 + k for nodes, (k0, k1) in zip(phases, steps)
                        for kk in [res.first_clash(nodes, k0, k1, owners)] if kk is not None), None)
            if bad is None:
                bad = next((kk - k0 + k for nodes, (k0, k1) in zip(turns, steps)
                            for kk in [res.first_clash(nodes, k0, k1, owners, turns=True)] if kk is not None), None)

            if bad is None:
                if all(res.open(g, k - 1, k, owners) for g in arrive) \
                        and (helper is None or res.open(lane.helper_node, k_end, k_end + leave, owners)) \
                        and all(res.forever_free(n, k_struct, owners) for n in struct) \
                        and all(res.never_turned(n, k_struct, owners) for n in struct_turns) \
                        and all(res.never_crossed(e, k_struct, owners) for e in struct_walls):
                    return k
                k += 1
            else:
                k = max(k + 1, bad + 1)  # the window must open later than the clash
        raise PlanningError(f"module {m!r} finds no free window to dock to {self.actions[m].to!r}", field="groups")

    def route_to(self, e, goal, k_w, effort=1):
        """A* for ``e`` to ``goal``, leaving just in time to be there by step ``k_w``.

        If A* with the Manhattan heuristic fails, a weighted search guided by
        the distance around the structure in place (kept for the action's
        further attempts).  If that finds no way either, one more A* leaves as
        early as ``e`` may: the way round can be open before the build zone
        gets busy, and ``e`` then waits at the goal (or close by) for the window;
        it may expand ``effort`` times as many states (an action that keeps
        finding no route asks for more).

        Returns the grid path (states of :func:`search`) arriving earliest, or
        ``None`` if somebody stands at the goal or no path is found.
        """
        res, ent = self.res, self.ent[e]
        d = res.idle.get(goal)
        if d is not None and d[0] != e:
            return None  # somebody stands there: push it first
        di, dj = self.grid.manhattan(ent.node, goal)
        est = di + dj + 2 * self.turn_steps + 2

        def accept(k):
            return k >= k_w or res.open(goal, k, k_w, (e,))

        def departure(field):  # just in time
            return max(ent.since, k_w - (est if field is None else field[ent.node] + est - di - dj))

        def attempt(cap, tries, field, weight=1.0):
            best = None
            k_dep = departure(field)
            for _ in range(tries):  # just in time; earlier by the delay met, if late
                k_open = res.opens(goal, k_dep, k_w, (e,))  # entering the goal holds it the step before
                path = search(res, self.grid, e, ent.node, ent.axis, k_dep, goal, accept, self.turn_steps,
                              max_expansions=cap, earliest=k_open + 1 if k_open > k_dep else 0, field=field,
                              weight=weight)
                if path is not None and (best is None or path[-1][0] < best[-1][0]):
                    best = path
                if path is None or best[-1][0] <= k_w:
                    break  # found in time, or not at all: leaving earlier will not find it
                earlier = max(ent.since, k_dep - (path[-1][0] - k_w + 2))
                if earlier == k_dep:
                    break
                k_dep = earlier
            return best

        field = self.fields.get(goal)
        if field is None:
            best = attempt(6000, 3, None)
            if best is not None:
                return best
            # the structure in place when it leaves at the latest is there all the way: a sharper field
            field = self.fields[goal] = self.field_at(goal, max(ent.since, k_w - est - di - dj))
        if field[ent.node] < 0:
            return None
        best = attempt(30000, 2, field, weight=_WEIGHT)
        if best is None and departure(field) > ent.since:
            # the way may be open only before the build zone gets busy: leave as early as it may, arrive
            # once the goal is free till k_w and wait there (A* waits at the start as long as the way allows)
            k_open = res.opens(goal, ent.since, k_w, (e,))
            best = search(res, self.grid, e, ent.node, ent.axis, ent.since, goal, accept, self.turn_steps,
                          max_expansions=30000 * effort, earliest=k_open + 1 if k_open > ent.since else 0, field=field)
        return best

    def dock(self, m):
        res, grid = self.res, self.grid
        self.fields = {}  # fields are kept for one action's attempts
        act, lane = self.actions[m], self.order.lanes[m]
        t_ready = max((self.docked[d] for d in self.order.before[m]), default=0.0)
        k_barrier = 0
        if self.mode == "paper" and self.group_of[m] > 0:
            prev = self.plan.groups[self.group_of[m] - 1].actions
            k_barrier = math.ceil(max(self.docked[x.module] for x in prev) / self.tau - 1e-9)
        helper = None

        def eta(h):
            di, dj = grid.manhattan(self.ent[h].node, lane.helper_node)
            return (max(self.ent[h].since, k_barrier) + di + dj, id_key(h))
        if act.helper is not None:
            helper = min(self.helpers, key=eta)
        owners = (m,) if helper is None else (m, helper)
        for node in sorted(n for n in self.footprint[m] if n < grid.size):
            d = res.idle.get(node)
            if d is not None and d[0] not in owners and not self.evacuate(d[0], self.footprint[m]) \
                    and not self.evacuate(d[0], self.footprint[m], anywhere=True):
                raise PlanningError(f"{d[0]!r} stands where module {m!r} docks to {act.to!r} and finds no way out "
                                    "of the build zone", field="groups")
        movers = [m] if helper is None else [m, helper]
        k_min = max([self.ent[e].since for e in movers] + [k_barrier])
        pre = self.timeline(m, helper, 0, 0.0)[1]
        k_from = max(k_min, math.floor(t_ready / self.tau) - pre + 1)
        pushed, flip, tried_flip, swapped, dropped, effort = 0, False, False, False, set(), 1
        k_first = k_from
        # a helper standing where the module docks must get out of the way first
        stuck_helper = helper is not None and self.ent[helper].node in self.footprint[m]
        for attempt in range(40):
            k_w = self.window(m, helper, k_from, t_ready)
            paths, held, problem = {}, [], None
            legs = list(zip(movers, (lane.node, lane.helper_node)))
            if flip or stuck_helper:
                legs.reverse()
            if len(legs) == 2 and self.res.idle_at.get(legs[1][0]) == legs[0][1]:
                legs.reverse()  # whoever stands at the other's goal leaves first
            for e, goal in legs:
                self.ent_since_floor(e, k_barrier)
                path = self.route_to(e, goal, k_w, effort)
                if path is None:
                    problem = ("blocked", e, goal)
                    break
                k_a = path[-1][0]
                if k_a > k_w and held and self.res.open(legs[0][1], k_w, k_a, (legs[0][0],)) \
                        and not _passes(path, legs[0][1], k_w, k_a) and self.window(m, helper, k_a, t_ready) == k_a:
                    # the partner is already there: it waits a little longer, the window opens on arrival
                    first, entries, idle, turned = held[0]
                    self.res.hold(legs[0][1], k_w, k_a, (first,))
                    held[0] = (first, entries + [(legs[0][1], k_w, k_a)], idle, turned)
                    k_w = k_a
                if k_a > k_w:
                    problem = ("late", k_a)
                    break
                paths[e] = path
                held.append(self.hold_path(e, path, k_w))
            if problem is None:
                break
            for entries in reversed(held):
                self.unhold(entries)
            if problem[0] == "late":
                k_from = problem[1]
                flip = not flip  # whoever came late routes first next time
                continue
            _, e, goal = problem
            d = self.res.idle.get(goal)
            if d is not None and d[0] in owners and d[0] != e and not swapped:
                swapped = True  # the partner stands at e's goal and e at the partner's: one steps aside
                if self.evacuate(d[0], self.footprint[m] | {goal}):
                    continue
            if helper is not None and not tried_flip:  # the partner may be standing in the way: it goes first
                tried_flip, flip = True, not flip
                continue
            if pushed < 3 and self.push_along(e, goal, owners):
                pushed += 1
                continue
            if e == helper and len(dropped) < 3:  # this helper cannot get there (shut in): the next one goes
                dropped.add(helper)
                rest = [h for h in self.helpers if h not in dropped]
                if rest:
                    helper = min(rest, key=eta)
                    owners, movers = (m, helper), [m, helper]
                    stuck_helper = self.ent[helper].node in self.footprint[m]
                    tried_flip, swapped = False, False
                    k_from = max(k_from, self.ent[helper].since, k_barrier)
                    continue
            k_from = k_w + 1 + 4 * attempt
            effort = min(2 * effort, _EFFORT)  # and a longer search for the way there
        else:
            found = None
            for h in ([] if helper is None else self.helpers_to_try(helper, lane.helper_node, k_first, eta)):
                found = self.in_turn(m, h, max(k_first, self.ent[h].since), t_ready, k_barrier)
                if found is not None:
                    helper = h
                    break
            if found is None:
                raise PlanningError(f"module {m!r} finds no collision-free route to dock to {act.to!r} "
                                    "(tried waiting, later windows, pushing idle modules aside and one leg "
                                    "after the other, also with other helpers)", field="groups")
            paths, k_w = found
        return self.commit(m, helper, paths, k_w, t_ready)

    def helpers_to_try(self, helper, node, k, eta) -> list:
        """The helpers :meth:`in_turn` tries for a helped action whose helper finds no way: ``helper`` first,
        then the :data:`_OTHERS` others nearest to the helper's ``node`` around the structure in place at step
        ``k`` (then by ``eta``; unreachable ones not at all).

        The helper that is free earliest can stand on the far side of a row of
        parked modules while others, busy a little longer, stand beside the
        node (the 2000-module tree of seed 2 in ``bench_routes.py``).
        """
        field = self.field_at(node, k)
        others = sorted(((field[self.ent[h].node], eta(h), h) for h in self.helpers
                         if h != helper and field[self.ent[h].node] >= 0), key=lambda x: x[:2])
        return [helper] + [h for _, _, h in others[:_OTHERS]]

    def in_turn(self, m, helper, k_from, t_ready, k_barrier):
        """The two legs of a helped action one after the other: ``(paths, k_w)``, or ``None``.

        The fallback when each leg makes the other late: in a lane one module
        wide the helper's way to its node can pass the module's staging node and
        the module's way can pass the helper's, so whichever is routed second
        arrives after the window.  Here one goes first and stands at its goal
        (held there, so the other's route goes round it) until the other has
        arrived; the window opens on that arrival.  The module first, then the
        helper first.
        """
        res, lane = self.res, self.order.lanes[m]
        legs = [(m, lane.node), (helper, lane.helper_node)]
        for (e1, g1), (e2, g2) in (legs, legs[::-1]):
            for e in (e1, e2):
                self.ent_since_floor(e, k_barrier)
            k_w = self.window(m, helper, k_from, t_ready)
            p1 = self.route_to(e1, g1, k_w, _EFFORT)
            if p1 is None:
                continue
            k_stand = max(k_w, p1[-1][0])  # it stands at g1 from its arrival as long as nobody else needs g1
            while k_stand < p1[-1][0] + _STAND and res.open(g1, k_stand, k_stand + 1, (e1,)):
                k_stand += 1
            first = self.hold_path(e1, p1, k_stand)
            p2 = self.route_to(e2, g2, max(k_w, p1[-1][0]), _EFFORT)
            k = None if p2 is None else self.window(m, helper, max(k_w, p1[-1][0], p2[-1][0]), t_ready)
            self.unhold(first)
            if k is None or k > k_stand or not res.open(g2, p2[-1][0], k, (e2,)) \
                    or not res.open(g1, p1[-1][0], k, (e1,)) or _passes(p1, g2, p2[-1][0], k):
                continue  # (the first leg was routed before the second stood at its goal: it must not pass it)
            self.hold_path(e1, p1, k)
            self.hold_path(e2, p2, k)
            return {e1: p1, e2: p2}, k
        return None

    def ent_since_floor(self, e, k):
        """An idle entity may not leave before step ``k`` (a group barrier): it stands at its node till then."""
        ent = self.ent[e]
        if ent.since < k:
            self.res.clear_idle(e, k)
            ent.since = k
            self.res.set_idle(e, ent.node, k)

    def hold_path(self, e, path, k_w):
        """Hold a grid path and the wait at its end till step ``k_w``; the mover leaves its idle node."""
        idle = self.res.clear_idle(e, path[0][0])
        entries = [] if idle is None else [(idle[0], idle[1], path[0][0])]
        turned = []
        for (k1, n1, a1), (k2, n2, a2) in itertools.pairwise(path):
            entries.append((n1, k1, k2))
            if n2 != n1:
                entries.append((n2, k1, k2))
            elif a2 != a1:
                turned.append((n1, k1, k2))
        entries.append((path[-1][1], path[-1][0], k_w))
        for n, k0, k1 in entries[1 if idle else 0:]:
            self.res.hold(n, k0, k1, (e,))
        for n, k0, k1 in turned:
            self.res.hold_turn(n, k0, k1, (e,))
        return e, entries, idle, turned

    def unhold(self, held):
        """Undo :meth:`hold_path`."""
        e, entries, idle, turned = held
        for n, k0, k1 in entries:
            self.res.release(n, k0, k1, e)
        for n, k0, k1 in turned:
            self.res.release_turn(n, k0, k1, e)
        if idle is not None:
            self.res.set_idle(e, idle[0], idle[1])

    def to_staging(self, m):
        """The module's leg from its staging node to S and its turn to the target heading (Eq. 6's outcome)."""
        kin, lane = self.kin, self.order.lanes[m]
        s, mb = lane.staging, self.ent[m].track
        mb.face_towards(s[0], s[1], kin.turn_rate)
        mb.drive_to(s[0], s[1], kin.speed)
        arrived = mb.t
        mb.turn_to(nearest_heading(mb.pose[2], lane.target[2]), kin.turn_rate)
        self.actual = [mb.t, arrived]  # when the leg ends (turned at S) and when the wait at S begins
        return mb

    def dock_alone(self, m, t_ready):
        """Tracks of a TOP/BOTTOM dock: to S, straight approach, dock.  Returns its times (s)."""
        kin, t = self.kin, self.order.lanes[m].target
        mb = self.to_staging(m)
        approach = max(mb.t, t_ready)
        mb.wait_until(approach)
        mb.drive_to(t[0], t[1], kin.approach_speed)
        docked = mb.t + kin.dock_time
        mb.wait_until(docked)
        leg_end, arrived = self.actual
        near = approach + (self.order.lanes[m].stage - NEAR) / kin.approach_speed
        self.actual = [(None, leg_end), (arrived, approach), (approach, near), (near, docked)]
        return approach, docked, docked, None, None

    def push_home(self, m, helper, t_ready):
        """Tracks of a LEFT/RIGHT dock (Sec. 5.3.3): the module to S; the helper to H, approach, dock to it,
        push it home, undock, back to its staging node.  Returns (approach, docked, end, pickup, release)."""
        kin, lane, w = self.kin, self.order.lanes[m], self.width
        t = lane.target
        mb = self.to_staging(m)
        hb = self.ent[helper].track
        hx, px, home = helper_points(t, lane.normal, w, kin.cell, lane.stage)
        if not self.together[m]:  # its leg would come near the module's: after the module is at S
            hb.wait_until(mb.t)
        hb.face_towards(hx[0], hx[1], kin.turn_rate)
        hb.drive_to(hx[0], hx[1], kin.speed)
        h_arrived = hb.t
        hb.turn_to(nearest_heading(hb.pose[2], math.atan2(-lane.normal[1], -lane.normal[0])), kin.turn_rate)
        h_leg_end = hb.t
        hb.wait_until(mb.t)  # the module stands turned at S before the helper approaches it
        hb.drive_to(px[0], px[1], kin.approach_speed)
        pickup = hb.t + kin.dock_time
        approach = max(pickup, t_ready)
        for b in (hb, mb):
            b.wait_until(approach)
        mb.drive_to(t[0], t[1], kin.approach_speed)
        hb.drive_to(home[0], home[1], kin.approach_speed)
        docked = mb.t + kin.dock_time
        mb.wait_until(docked)
        release = docked + kin.dock_time
        hb.wait_until(release)
        hb.drive_to(hx[0], hx[1], kin.speed)
        gx, gy = self.grid.xy(lane.helper_node)
        hb.face_towards(gx, gy, kin.turn_rate)
        hb.drive_to(gx, gy, kin.speed)
        hb.turn_to(axis_heading(hb.pose[2]), kin.turn_rate)
        leg_end, arrived = self.actual
        near = approach + (lane.stage - NEAR) / kin.approach_speed
        self.actual = [(None, leg_end), (arrived, approach), (approach, near), (near, docked), (None, h_leg_end),
                       (h_arrived, release), (release, release + NEAR / kin.speed), (release, hb.t)]
        return approach, docked, hb.t, pickup, release

    def commit(self, m, helper, paths, k_w, t_ready):
        """Write the action's tracks, hold its manoeuvre's nodes and its structure; its schedule entry."""
        res, tau = self.res, self.tau
        lane = self.order.lanes[m]
        owners = (m,) if helper is None else (m, helper)
        firsts = []
        for e in paths:  # their nodes are held already (hold_path)
            first = self.follow(e, paths[e])
            self.ent[e].track.wait_until(k_w * tau)
            firsts.append(k_w if first is None else first)
        start = min(firsts) * tau
        if helper is None:
            approach, docked, end, pickup, release = self.dock_alone(m, t_ready)
        else:
            approach, docked, end, pickup, release = self.push_home(m, helper, t_ready)
        bounds, k_struct, k_end = self.timeline(m, helper, k_w, t_ready)
        if math.ceil(docked / tau - 1e-9) > k_struct or math.ceil(end / tau - 1e-9) > k_end:
            raise AssertionError("manoeuvre outlasts its window")  # pragma: no cover - bounds are worst cases
        # hold what the manoeuvre actually takes (inside the worst-case spans the window was found for)
        steps = [(kb0 if a is None else max(kb0, math.floor(a / tau + 1e-9)), min(kb1, math.ceil(b / tau - 1e-9)))
                 for (a, b), (kb0, kb1) in zip(self.actual, bounds)]
        for nodes, turns, (k0, k1) in zip(self.phase_nodes[m], self.phase_turns[m], steps):
            for node in nodes:
                res.hold(node, k0, k1, owners, offgrid=True)
            for node in turns:
                res.forbid_turns(node, k0, k1, owners)
        # the docked square is structure from when it is actually docked if nobody else is near it from
        # then on, else from the worst case the window was found for
        k_dock = math.floor(docked / tau + 1e-9)  # the step in which it docks: structure from then on
        if not (all(res.forever_free(n, k_dock, owners) for n in self.structure[m])
                and all(res.never_turned(n, k_dock, owners) for n in self.structure_turns[m])
                and all(res.never_crossed(e, k_dock, owners) for e in self.structure_walls[m])):
            k_dock = k_struct
        res.add_structure(self.structure[m], k_dock)
        res.add_noturn(self.structure_turns[m], k_dock)
        res.add_walls(self.structure_walls[m], k_dock)
        self.ent[m].node = None
        if helper is not None:
            ent = self.ent[helper]
            ent.node, ent.axis = lane.helper_node, axis_of(ent.track.pose[2])
            k_back = math.ceil(end / tau - 1e-9)  # parked at its node: idle from then on
            ent.track.wait_until(k_back * tau)
            ent.since = k_back
            res.set_idle(helper, ent.node, k_back)
            k_last, k_end = k_end, k_back
            if not res.forever_free(ent.node, k_end, (helper,), offgrid=True) and not self.evacuate(helper, set()) \
                    and not self.park_later(helper, k_back, k_last, owners):
                raise PlanningError(f"helper {helper!r} finds nowhere to park after pushing {m!r} home",
                                    field="helpers")
        self.docked[m] = docked
        return ScheduledAction(m, self.actions[m].to, start, approach, docked, helper, pickup, release)

    def park_later(self, helper, k_back, k_last, owners) -> bool:
        """Evacuate a helper from its node once that node is free for it on the grid.

        Another manoeuvre may hold the helper's node when it is back there
        (manoeuvres are kept apart by their tokens, not by shared nodes), so
        that it cannot leave as a module on the grid yet.  Until its own
        action's worst-case end ``k_last`` (the span its window was found
        for) it may stand there as part of its manoeuvre: it does so up to
        the first step the node is free, and leaves from there.
        """
        res, ent = self.res, self.ent[helper]
        free = res.free_for(helper)
        k = next((k for k in range(k_back + 1, k_last + 1) if free(ent.node, k)), None)
        if k is None:
            return False
        res.hold(ent.node, k_back, k, owners, offgrid=True)
        ent.since = k
        res.set_idle(helper, ent.node, k)
        return self.evacuate(helper, set())

    # -- all of it ----------------------------------------------------------------------------------------
    def run(self) -> Choreography:
        self.prepare()
        self.docked = {self.root: 0.0} | {m: 0.0 for m in self.in_place}
        timing = {}
        for i, m in enumerate(self.order.order):
            timing[m] = self.dock(m)
            if self.progress is not None:
                self.progress(i + 1, len(self.order.order))
        a = self.plan.assignment
        routes = {e: self.world_route(e, np.zeros((1, 4)) if e == self.root or e in self.in_place
                                      else self.ent[e].track.array())
                  for e in list(a.floor.modules.ids) + list(a.floor.helpers.ids)}
        schedule = tuple(timing[act.module] for g in self.plan.groups for act in g.actions)
        makespan = max((s.docked for s in schedule), default=0.0)
        return Choreography(routes=routes, schedule=schedule, makespan=makespan, kinematics=self.kin,
                            mode=self.mode)

    def world_route(self, e, rows: np.ndarray) -> np.ndarray:
        """A track in m_tau's frame as world rows, pinned to the floor pose at the start and (modules) the
        target pose at the end; headings stay unwrapped."""
        a = self.plan.assignment
        out = np.column_stack([rows[:, 0], compose(self.base, rows[:, 1:4])])
        start = a.floor.modules.pose(e) if e in a.floor.modules.ids else a.floor.helpers.pose(e)
        out[:, 3] = rows[:, 3] + self.base[2]
        out[:, 3] += 2 * math.pi * round((start[2] - out[0, 3]) / (2 * math.pi))  # no spurious full turn at the start
        out[0, 1:] = start
        if e in a.targets.ids:
            target = a.targets.pose(e)
            out[-1, 1:3] = target[:2]
            out[-1, 3] = nearest_heading(out[-1, 3], target[2])
        return out


def _passes(path, node, k0, k1) -> bool:
    """Whether a grid path holds ``node`` in any step of ``[k0, k1)``."""
    for (ka, na, _), (kb, nb, _) in itertools.pairwise(path):
        if (na == node or nb == node) and ka < k1 and kb > k0:
            return True
    return path[-1][1] == node and path[-1][0] < k1


def _conflicts(regions: dict, gap: float) -> list:
    """Pairs ``((m, i), (k, j))`` of phases of two actions whose swept regions come within ``gap`` (m).

    Every region is cut into its primitives (rectangles, axis-aligned or at a
    heading, and the segments of its capsules); candidate pairs come from a
    k-d tree on their centres, and each is tested exactly: rectangle against
    rectangle (:func:`~smores_cli.core.separation.box_separation`), segment
    against rectangle (in the rectangle's frame), segment against segment.
    """
    boxes, caps = [], []
    for m in sorted(regions, key=id_key):
        for i, x in enumerate(regions[m]):
            boxes += [((m, i), (cx, cy, 0.0), (hx, hy)) for cx, cy, hx, hy in x.rects]
            boxes += [((m, i), (cx, cy, th), (hx, hy)) for cx, cy, hx, hy, th in x.turned]
            for pts, rho in x.capsules:
                segs = [(pts[0], pts[0])] if len(pts) == 1 else list(itertools.pairwise(pts))
                caps += [((m, i), a, b, rho) for a, b in segs]
    owner = [r[0] for r in boxes] + [c[0] for c in caps]
    if len(owner) < 2:
        return []
    bp = np.array([r[1] for r in boxes], dtype=float).reshape(-1, 3)
    bh = np.array([r[2] for r in boxes], dtype=float).reshape(-1, 2)
    ca = np.array([c[1] for c in caps], dtype=float).reshape(-1, 2)
    cb = np.array([c[2] for c in caps], dtype=float).reshape(-1, 2)
    cr = np.array([c[3] for c in caps], dtype=float)
    centre = np.vstack([bp[:, :2], (ca + cb) / 2])
    extent = np.concatenate([np.hypot(bh[:, 0], bh[:, 1]), np.linalg.norm(cb - ca, axis=1) / 2 + cr])
    pairs = cKDTree(centre).query_pairs(2 * float(extent.max()) + gap, output_type="ndarray")
    index = {}
    who = np.array([index.setdefault(o[0], len(index)) for o in owner])
    pairs = pairs[who[pairs[:, 0]] != who[pairs[:, 1]]]
    nb = len(boxes)
    i, j = pairs[:, 0], pairs[:, 1]
    sep = np.full(len(pairs), np.inf)
    bb = (i < nb) & (j < nb)
    sep[bb] = box_separation(bp[i[bb]], bh[i[bb]], bp[j[bb]], bh[j[bb]])
    cc = (i >= nb) & (j >= nb)
    ci, cj = i[cc] - nb, j[cc] - nb
    sep[cc] = segment_gaps(ca[ci], cb[ci], ca[cj], cb[cj]) - cr[ci] - cr[cj]
    mixed = ~bb & ~cc
    r_, c_ = np.minimum(i[mixed], j[mixed]), np.maximum(i[mixed], j[mixed]) - nb
    cos, sin = np.cos(bp[r_, 2]), np.sin(bp[r_, 2])
    a_local, b_local = (np.column_stack([cos * (x[c_, 0] - bp[r_, 0]) + sin * (x[c_, 1] - bp[r_, 1]),
                                         -sin * (x[c_, 0] - bp[r_, 0]) + cos * (x[c_, 1] - bp[r_, 1])])
                        for x in (ca, cb))
    sep[mixed] = segment_box_distance(a_local, b_local, np.zeros(2), bh[r_]) - cr[c_]
    found = set()
    for a, b in pairs[sep < gap]:
        u, v = owner[a], owner[b]
        found.add((u, v) if (id_key(u[0]), u[1]) <= (id_key(v[0]), v[1]) else (v, u))
    return sorted(found, key=lambda uv: (id_key(uv[0][0]), uv[0][1], id_key(uv[1][0]), uv[1][1]))


def _reachable(grid, held: set, walls: set, turns: set) -> set:
    """States ``(node, axis)`` from which a module can drive out to the grid's border past the finished
    structure: along its axis, off the ``held`` nodes and ``walls``, turning only off the ``turns`` nodes."""
    reached = set()
    flood_states(grid, [(n, a) for n in sorted(grid.border()) for a in (0, 1)], lambda n: n not in held, walls,
                 lambda n: n not in turns, reached)
    return reached


def can_order(plan: Plan, kinematics: Kinematics = Kinematics()) -> tuple:
    """``(True, None)`` if the sequenced plan's actions have a docking order with open approaches on the
    routing grid (:func:`~smores_cli.motion.assembly_order.docking_order`), else ``(False, reason)``."""
    planner = _Planner(plan, kinematics, "pipelined")
    try:
        docking_order(planner.target, plan.groups, planner.root, planner.grid, planner.width, kinematics.cell,
                      clearance=kinematics.clearance)
    except PlanningError as err:
        return False, err.message
    return True, None


def choreograph(plan: Plan, kinematics: Kinematics = Kinematics(), mode: str = "pipelined",
                progress=None) -> Plan:
    """Plan every module's route and the docking schedule (Sec. 5.2-5.3).

    Parameters
    ----------
    plan : Plan
        A sequenced plan (groups from Algorithm 2).
    kinematics : Kinematics
        Speed and turn-rate limits (m/s, rad/s), approach speed, dock time, grid cell.
    mode : {"pipelined", "paper"}
    progress : callable, optional
        ``progress(done, total)`` after each routed action.

    Returns
    -------
    Plan
        ``plan`` with its :class:`~smores_cli.core.model.Choreography`; each helped
        action names the helper that actually pushes it home (the one that can
        be there first), which may differ from Algorithm 2's round-robin pick.

    Raises
    ------
    PlanningError
        If no collision-free schedule is found; the message names the modules.
    """
    if mode not in SCHEDULES:
        raise InputError(f"unknown schedule {mode!r}", field="schedule", expected=" or ".join(SCHEDULES))
    width = plan.assignment.unfolding.topology.module_width
    if kinematics.cell < width:
        raise InputError(f"grid cell {kinematics.cell} m is smaller than the module width {width} m", field="cell",
                         expected=f"a cell of at least {width} m")
    if kinematics.approach_speed > kinematics.speed:
        raise InputError(f"approach speed {kinematics.approach_speed} m/s exceeds the speed limit "
                         f"{kinematics.speed} m/s", field="approach-speed",
                         expected=f"an approach speed of at most {kinematics.speed} m/s")
    chor = _Planner(plan, kinematics, mode, progress).run()
    helper_of = {s.module: s.helper for s in chor.schedule}
    groups = tuple(replace(g, actions=tuple(replace(act, helper=helper_of[act.module]) for act in g.actions))
                   for g in plan.groups)
    return replace(plan, groups=groups, choreography=chor)
