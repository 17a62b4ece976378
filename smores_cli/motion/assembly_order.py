"""A docking order in which every approach is open: assembly by disassembly (Sec. 5.2, 6.4).

Algorithm 2 says which module docks to which, not whether its approach is
free: on a random tree a target can lie in another action's lane, or a
staging cell can be walled in by modules placed earlier.  Assembly planning
solves this by planning the *disassembly*: repeatedly remove a module that
could be the last to dock - a leaf of what is left (its children are gone),
not the root, whose staging node is reachable on the routing grid from outside
the remaining structure and whose path staging node -> staging point ->
target (and its helper's lane) is clear of every remaining module (legs as
swept squares keeping the clearance), and where it and its helper can turn
on the spot at their staging points: the disc a turning square sweeps
(radius w/sqrt(2)) clears every remaining module's square.  The staging
point is one cell out, or two or three where that is what clears the turn
(:data:`STAGES`); modules in the way of a turn that dock later wait for it.
The reverse of the removal sequence is an assembly order.  Removing a module
only frees space and turns parents into leaves, so a removable module stays
removable: the greedy removal finds an order whenever one exists (for this
static model of the structure; moving modules are the router's business).

Ties are broken to assemble shallow modules first (remove the deepest first),
which is Algorithm 2's level order where geometry allows.  The root's
LEFT/RIGHT children dock before its TOP/BOTTOM children (Sec. 5.2); in
``paper`` mode Algorithm 2's groups are kept whole and in order.

References
----------
Homem de Mello, L. S., Sanderson, A. C. (1990). AND/OR graph representation of
assembly plans.  IEEE Trans. Robotics and Automation 6(2).
"""

from __future__ import annotations

import heapq
from collections import Counter, defaultdict
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from smores_cli.core import PlanningError, id_key

from .footprints import NodePatterns, leg_separation
from .spacetime import flood_states
from .staging import Lane, lane_points

__all__ = ["DockingOrder", "docking_order"]

_EPS = 1e-9
TURN_MARGIN = 0.002
"""Metres a square turning at its staging point (the pose adjustment) keeps from docked squares."""
STAGES = (1, 2, 3)
"""How many grid cells out a module may stage (turn to its heading before the straight approach)."""


@dataclass(frozen=True)
class DockingOrder:
    """Result of :func:`docking_order`.

    Attributes
    ----------
    order : tuple
        Modules in assembly order (the root excluded).
    lanes : dict
        ``module -> Lane``.
    before : dict
        ``module -> tuple`` of modules that must be docked before it starts
        its approach: its parent, the root's LEFT/RIGHT children for the
        root's TOP/BOTTOM children, and every earlier module whose path
        passes within w of its target (lane blocking).
    """

    order: tuple
    lanes: dict
    before: dict


def _segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 2) to each segment ``starts[s] -> ends[s]`` (s, 2): an (s, n) array, metres.

    The arithmetic of :func:`smores_cli.core.geometry.point_path_distance`, for many segments at once.
    """
    ab = ends - starts
    length2 = np.einsum("ij,ij->i", ab, ab)
    rel = points[None, :, :] - starts[:, None, :]
    safe = np.where(length2 > 0, length2, 1.0)
    u = np.where(length2[:, None] > 0, np.clip(np.einsum("snk,sk->sn", rel, ab) / safe[:, None], 0.0, 1.0), 0.0)
    diff = rel - u[:, :, None] * ab[:, None, :]
    return np.sqrt(np.einsum("snk,snk->sn", diff, diff))


class _Approach:
    """What does not change about how one module can dock last (ranks index the sorted targets).

    Attributes
    ----------
    lane : tuple
        ``(module, to, target, normal, staging)``: the :class:`Lane` fields but the staging nodes.
    watch : list
        Grid nodes whose joining the outside may open a lane (the candidate staging nodes).
    fixed : tuple
        Per fixed path (S -> T, and the helper's T + w n -> H): ranks of the targets but the module's
        within w of it, in id order.
    turns : list
        Ranks of the targets in the way of the turns on the spot at S (and H), in id order.
    legs, helper_legs : list
        ``(G, ranks)`` per candidate staging node (``(G_h, ranks)`` per helper staging node, or
        ``[(None, ())]`` unhelped): the targets but the module's within w of the leg G -> S (G_h -> H).
    later, helper_later : list
        Per G (per G_h): the targets but the module and its parent within w of the phases through it
        (the phases through neither in ``later``), as sets of ranks.
    cost, helper_cost : list
        Per G (per G_h): the length of its leg, metres (0 unhelped).
    fine : ndarray (G, G_h) of bool
        Whether the two legs keep w from the other module (see :meth:`_Scene.approach`).
    """

    def __init__(self, lane, watch, fixed, turns, legs, helper_legs, later, helper_later, cost, helper_cost, fine):
        self.lane, self.watch, self.fixed, self.turns = lane, watch, fixed, turns
        self.legs, self.helper_legs = legs, helper_legs
        self.later, self.helper_later = later, helper_later
        self.cost, self.helper_cost, self.fine = cost, helper_cost, fine

    def best(self, open_legs: list, open_helper_legs: list):
        """``(G, G_h, later)`` of the best pair of open legs, or ``None``.

        Best: fewest other targets within w of its phases (they must dock
        later), then the shortest legs, then the smallest node numbers.
        """
        best = None
        for i in open_legs:
            g = self.legs[i][0]
            for j in open_helper_legs:
                if not self.fine[i, j]:
                    continue
                gh = self.helper_legs[j][0]
                later = self.later[i] | self.helper_later[j]
                key = (len(later), round(self.cost[i] + self.helper_cost[j], 9), g, -1 if gh is None else gh)
                if best is None or key < best[0]:
                    best = (key, g, gh, later)
        return None if best is None else (best[1], best[2], sorted(best[3]))


class _Scene:
    """The static geometry of :func:`docking_order`: targets, their k-d tree, the grid and the lanes.

    Parameters
    ----------
    targets : dict
        ``module -> ndarray (3,)``, metres and rad.
    grid : Grid
    width, cell : float
        Module width w and grid cell c, metres.
    """

    def __init__(self, targets: dict, grid, width: float, cell: float, clearance: float = 0.0):
        self.targets, self.grid, self.width, self.cell = targets, grid, width, cell
        self.clearance = clearance
        self.ids = sorted(targets, key=id_key)
        self.rank = {m: i for i, m in enumerate(self.ids)}
        self.pts = np.array([targets[m][:2] for m in self.ids], dtype=float).reshape(-1, 2)
        self.tree = cKDTree(self.pts)
        self.node_reach = 2.05 * cell  # staging nodes lie closer than this to S (to H for a helper)
        # every path of an action lies within w + (k + 1) c + node_reach of its target, what blocks it
        # within w more
        self.radius = 2 * width + (STAGES[-1] + 1) * cell + self.node_reach

    def close(self, centre, starts: list, ends: list, skip: int, oblique=()) -> list:
        """Per segment ``starts[i] -> ends[i]``: ranks of the targets (but ``skip``) in its way, in id order.

        A segment driven along the face normal (heading held, square axis-aligned) is in the way of the
        targets closer than w to it; a leg turned into, driven and turned out of (``oblique[i]``,
        :meth:`~smores_cli.motion.footprints.Region.leg`) of the targets whose squares come within the
        clearance of what it sweeps.
        """
        near = np.array(sorted(i for i in self.tree.query_ball_point(centre, self.radius + _EPS) if i != skip),
                        dtype=int)
        if not len(near):
            return [[] for _ in starts]
        d = _segment_distances(self.pts[near], np.array(starts, dtype=float), np.array(ends, dtype=float))
        out = [near[row].tolist() for row in d < self.width - _EPS]
        legs = [i for i in range(len(starts)) if i < len(oblique) and oblique[i]]
        if legs:
            # what a leg sweeps lies within w / sqrt(2) of its segment, a target's square within w / sqrt(2) of
            # its centre: only targets whose centre comes within sqrt(2) w + the clearance of a leg (and a
            # micrometre for rounding) can come within the clearance of it
            cols = np.flatnonzero((d[legs] < np.sqrt(2) * self.width + self.clearance + 1e-6).any(axis=0))
            gap = leg_separation([starts[i] for i in legs], [ends[i] for i in legs], self.pts[near[cols]],
                                 np.full(2, self.width / 2), self.width)
            for row, i in enumerate(legs):
                out[i] = near[cols[gap[row] < self.clearance - _EPS]].tolist()
        return out

    def turning(self, points: list, skip: int) -> list:
        """Ranks (but ``skip``) of the targets whose squares come within w/sqrt(2) of any of ``points``: in
        the way of a cube turning on the spot there.  Targets are squares on the lattice of m_tau's frame."""
        half, reach = self.width / 2, self.width / np.sqrt(2) + TURN_MARGIN - _EPS
        hit = set()
        for p in points:
            for i in self.tree.query_ball_point(p, reach + half * np.sqrt(2)):
                gap = np.maximum(np.abs(self.pts[i] - p) - half, 0.0)
                if i != skip and float(np.hypot(*gap)) < reach:
                    hit.add(i)
        return sorted(hit)

    def clear(self, points: list, starts: list, ends: list) -> np.ndarray:
        """(segments, points) bool: whether an axis-aligned square standing at each point stays clear of a
        square driving each segment as a leg (:meth:`~smores_cli.motion.footprints.Region.leg`)."""
        if not len(points) or not len(starts):
            return np.zeros((len(starts), len(points)), dtype=bool)
        return leg_separation(starts, ends, points, np.full(2, self.width / 2), self.width) >= -_EPS

    def approach(self, m, action, cells: int = 1) -> _Approach:
        """The candidate lanes of ``m`` docking to ``action.to`` from ``cells`` cells out, and what each
        passes near."""
        grid, width, cell = self.grid, self.width, self.cell
        t3 = self.targets[m]
        t = t3[:2]
        nrm, s, h = lane_points(t3, self.targets[action.to], cell, width, cells)
        g_cands = grid.near(s[0], s[1], self.node_reach)
        h_cands = grid.near(h[0], h[1], self.node_reach) if action.helper is not None else []
        gx = [grid.xy(g) for g in g_cands]
        hx = [grid.xy(gh) for gh in h_cands]
        home = t + width * nrm
        # S -> T, the legs G -> S; helped, also T + w n -> H and back, the legs G_h -> H and back
        starts, ends = [s] + gx, [t] + [s] * len(gx)
        if action.helper is not None:
            starts += [home, h] + hx + [h] * len(hx)
            ends += [h, home] + [h] * len(hx) + hx
        oblique = [False] + [True] * len(gx)
        if action.helper is not None:
            oblique += [False, False] + [True] * (2 * len(hx))
        near = self.close(t, starts, ends, self.rank[m], oblique)
        st, legs, rest = near[0], near[1:1 + len(gx)], near[1 + len(gx):]
        skip = {self.rank[action.to]}
        turns = self.turning([s] if action.helper is None else [s, h], self.rank[m])
        if action.helper is not None:
            fixed, common = (st, rest[0]), set(st) | set(rest[0]) | set(rest[1])
            helper_legs, h_later, h_cost, fine = self._helper_legs(h_cands, hx, rest[2:], s, t, h, gx, skip)
        else:
            fixed, common = (st,), set(st)
            helper_legs, h_later, h_cost = [(None, ())], [set()], [0.0]
            fine = np.ones((len(gx), 1), dtype=bool)
        return _Approach(lane=(m, action.to, np.asarray(t3, dtype=float), nrm, s),
                         watch=g_cands + h_cands, fixed=fixed, turns=turns, legs=list(zip(g_cands, map(tuple, legs))),
                         helper_legs=helper_legs, later=[(common | set(x)) - skip for x in legs],
                         helper_later=h_later, cost=[float(np.linalg.norm(x - s)) for x in gx],
                         helper_cost=h_cost, fine=fine)

    def _helper_legs(self, h_cands: list, hx: list, near: list, s, t, h, gx: list, skip: set) -> tuple:
        """``(helper_legs, helper_later, helper_cost, fine)`` of :class:`_Approach` for a helped action.

        ``hx``: where the candidate helper nodes ``h_cands`` are; ``near``: the targets near the legs
        G_h -> H, then near the same legs back; ``gx``: where the module's candidate nodes are.
        """
        to_h, from_h = near[:len(hx)], near[len(hx):]
        later = [(set(a) | set(b)) - skip for a, b in zip(to_h, from_h)]
        cost = [float(np.linalg.norm(x - h)) for x in hx]
        # the helper waits at G_h while the module drives its leg, and drives its own leg once the
        # module is at S: neither leg may come within w of the other module
        fine = self.clear(hx, gx, [s] * len(gx)) & self.clear([s, t], hx, [h] * len(hx)).all(axis=1)
        return list(zip(h_cands, map(tuple, to_h))), later, cost, fine


class _GroupFront:
    """The last of Algorithm 2's groups that still has modules in place (removal takes groups last first)."""

    def __init__(self, group_of: dict):
        self.group_of = group_of
        self.left = Counter(group_of.values())
        self.top = max(self.left, default=-1)

    def remove(self, m):
        self.left[self.group_of[m]] -= 1
        while self.top >= 0 and self.left[self.top] == 0:
            self.top -= 1


def docking_order(targets: dict, groups, root, grid, width: float, cell: float,
                  keep_groups: bool = False, clearance: float = 0.0) -> DockingOrder:
    """Assembly order, staging nodes and lane dependencies of a plan's actions.

    Parameters
    ----------
    targets : dict
        ``module -> ndarray (3,)`` target poses in m_tau's frame (metres, rad).
    groups : sequence of Group
        Algorithm 2's groups (an action's ``module`` docks to ``to``).
    root : ModuleId
        m_tau, in place from the start.
    grid : Grid
        The routing grid; it must reach at least a few cells beyond the targets.
    width, cell : float
        Module width w and grid cell c, metres.
    keep_groups : bool
        Keep Algorithm 2's groups whole and in order (the paper schedule).
    clearance : float
        Metres a module driving or turning off its approach lane keeps from
        docked modules' squares (safety contract v2).

    Raises
    ------
    PlanningError
        If no order exists; the message names modules that cannot be reached.

    Notes
    -----
    A module's candidate lanes, and the targets each passes within w of, are
    worked out once (:meth:`_Scene.approach`); a leaf that cannot dock last
    yet is looked at again only when a removal lets one of its candidate
    staging nodes join the outside or takes away a module near it, and one
    the order rules hold back when nothing else can be removed.  So each
    removal costs about as much as the modules near it.
    """
    peeling = _Peeling(targets, groups, root, grid, width, cell, keep_groups, clearance)
    order = peeling.run()
    return _result(order, peeling.act, root, peeling.root_sides, peeling.root_ends, peeling.found)


class _Peeling:
    """The assembly order found backwards: leaves that can dock last are removed one at a time.

    The state of :func:`docking_order`'s search: which targets are still in
    place (``alive``, by rank), the grid nodes they hold, the nodes joined to
    the outside, the candidate lanes worked out so far, and the heap of
    modules that can dock last now.
    """

    def __init__(self, targets, groups, root, grid, width: float, cell: float, keep_groups: bool,
                 clearance: float = 0.0):
        self.scene = scene = _Scene(targets, grid, width, cell, clearance)
        self.ids, self.rank = scene.ids, scene.rank
        self.targets, self.grid, self.root, self.keep_groups = targets, grid, root, keep_groups
        self.act = act = {a.module: a for g in groups for a in g.actions}
        self.depth = {a.module: g.depth for g in groups for a in g.actions}
        self.group_of = {a.module: i for i, g in enumerate(groups) for a in g.actions}
        self.root_sides = {m for m, a in act.items() if a.to == root and a.to_face.is_side}
        self.root_ends = {m for m, a in act.items() if a.to == root and not a.to_face.is_side}
        self.ends_left = len(self.root_ends)
        self.front = _GroupFront(self.group_of)
        self.alive = [True] * len(self.ids)  # by rank: still in place
        self.count = defaultdict(int)
        self.wall_count = defaultdict(int)
        self.walled: set = set()  # edges some target in place keeps modules off
        self.turn_count = defaultdict(int)  # node -> targets in place next to which nobody turns there
        self.holds, self.walls, self.turns = {}, {}, {}
        patterns = NodePatterns(grid, width)
        for m in self.ids:
            holds, walls, turns = patterns.docked(targets[m][0], targets[m][1], clearance)
            self.holds[m], self.walls[m], self.turns[m] = sorted(holds), sorted(walls), sorted(turns)
            for n in self.holds[m]:
                self.count[n] += 1
            for e in self.walls[m]:
                self.wall_count[e] += 1
                self.walled.add(e)
            for n in self.turns[m]:
                self.turn_count[n] += 1
        self.border = grid.border()
        # who can get where from outside: states (node, axis), a module drives along its axis and turns
        # only where no target in place is within reach of its disc
        self.reached: set = set()
        self.outside: set = set()  # nodes reached along either axis
        self.grow([(n, a) for n in sorted(self.border) for a in (0, 1)])
        self.approaches = {}  # (module, cells out) -> _Approach
        self.chosen = {}  # module -> cells out of the lane found
        self.heap = []
        self.found = {}
        self.pending = set()
        self.deferred = set()  # pending because allowed() said no (a rule, not geometry)
        self.interest = defaultdict(set)
        self.why = {}
        self.left = Counter(a.to for a in act.values())  # children not yet removed
        self.removed = []
        # a removed module frees the lanes it blocked: those of the modules within this of it
        self.reach = max(0.6 + 2 * cell, scene.radius + _EPS)

    def unheld(self, n) -> bool:
        return self.count[n] == 0

    def grow(self, seeds) -> list:
        """Reach more states (node, axis) from ``seeds``; return the nodes reached for the first time."""
        added = flood_states(self.grid, seeds, self.unheld, self.walled, lambda n: self.turn_count[n] == 0,
                             self.reached)
        new = list(dict.fromkeys(n for n, _ in added if n not in self.outside))
        self.outside.update(new)
        return new

    def lane_for(self, m):
        """``(Lane, later, None)`` if m can dock last now, else ``(None, blockers, nodes to watch)``.

        The staging point is one cell out if the lane is open there, else two
        or three (:data:`STAGES`): a lane is open when its fixed paths and the
        turns on the spot at S (and H) are clear of the targets in place, and a
        pair of staging nodes joined to the outside has clear legs.
        ``later``: the other targets its paths pass within w of (they must dock after it).
        """
        alive, ids, outside = self.alive, self.ids, self.outside
        blockers, watch = None, []
        for cells in STAGES:
            ap = self.approaches.get((m, cells))
            if ap is None:
                ap = self.approaches[(m, cells)] = self.scene.approach(m, self.act[m], cells)
            watch += ap.watch
            hit = [ids[k] for ks in ap.fixed for k in ks if alive[k]] + [ids[k] for k in ap.turns if alive[k]]
            if hit:
                blockers = hit if blockers is None else blockers
                continue
            legs = [i for i, (g, ks) in enumerate(ap.legs) if g in outside and not any(alive[k] for k in ks)]
            helper_legs = [j for j, (gh, ks) in enumerate(ap.helper_legs)
                           if gh is None or gh in outside and not any(alive[k] for k in ks)]
            best = ap.best(legs, helper_legs) if legs and helper_legs else None
            if best is None:
                blockers = [] if blockers is None else blockers
                continue
            g, gh, later = best
            self.chosen[m] = cells
            return Lane(*ap.lane, g, gh), [ids[k] for k in later], None
        return None, blockers or [], watch

    def allowed(self, m) -> bool:
        """The order rules: the root's LEFT/RIGHT docks before its TOP/BOTTOM ones (so, removed after
        them), and with ``keep_groups`` Algorithm 2's groups in order."""
        if m in self.root_sides and self.ends_left:
            return False
        return not self.keep_groups or self.group_of[m] == self.front.top

    def check(self, m) -> None:
        """Push m on the heap if it can dock last now, else remember it and the nodes that may free it."""
        self.pending.add(m)
        if not self.allowed(m):
            self.deferred.add(m)
            return
        self.deferred.discard(m)
        lane, detail, watch = self.lane_for(m)
        if lane is None:
            self.why[m] = detail
            for n in watch:
                self.interest[n].add(m)
            return
        self.pending.discard(m)
        self.found[m] = (lane, detail)
        self.push(m)

    def push(self, m) -> None:
        """On the heap of modules that can dock last now: the deepest, farthest out first."""
        radial = float(np.hypot(*self.targets[m][:2]))
        heapq.heappush(self.heap, (-self.depth[m], -round(radial, 9), -self.rank[m], m))

    def run(self) -> tuple:
        """Remove every module; return the docking order (the removals reversed)."""
        for m in self.act:
            if self.left[m] == 0:
                self.check(m)
        while len(self.removed) < len(self.act):
            if not self.heap:
                # geometry changes re-check whom they concern; only the rules' verdicts may have changed
                for m in sorted(self.deferred, key=id_key):
                    self.check(m)
                if not self.heap:
                    raise _no_order(self.pending, self.why, self.blocking_cycle())
            m = heapq.heappop(self.heap)[-1]
            if self.alive[self.rank[m]]:  # else removed already
                self.remove(m)
        return tuple(reversed(self.removed))

    def blocking_cycle(self) -> list:
        """A cycle of "must dock before" among the modules left, as ``[(a, b, why), ...]``, or ``[]``.

        ``a`` must dock before ``b`` when ``b`` stands in ``a``'s lane or where
        ``a`` turns at its staging point (``why = "lane"``; ``b`` may only dock
        after ``a``), or when ``b`` is ``a``'s child (``why = "child"``).
        """
        import networkx as nx  # only when no order exists: kept off every plan's start-up

        graph = nx.DiGraph()
        for m in self.pending:
            for b in self.why.get(m, ()):
                graph.add_edge(m, b, why="lane")
        for m in self.act:
            p = self.act[m].to
            if self.alive[self.rank[m]] and p in self.rank and self.alive[self.rank[p]] and p != self.root:
                graph.add_edge(p, m, why="child")
        try:
            cycle = nx.find_cycle(graph)
        except nx.NetworkXNoCycle:
            return []
        out = []
        for a, b in cycle:
            kind = graph.edges[a, b]["why"]
            act = self.act[b] if kind == "child" else self.act[a]
            out.append((a, b, kind, act.to_face.value, act.to))
        return out

    def remove(self, m) -> None:
        """Take m out (it docks last of those left) and re-check the modules whose lanes it may have freed."""
        alive, rank, ids, grid = self.alive, self.rank, self.ids, self.grid
        self.removed.append(m)
        alive[rank[m]] = False
        lane, later = self.found[m]  # what is in the way of its turns and docks later waits for them
        turns = self.approaches[(m, self.chosen[m])].turns
        self.found[m] = (lane, later + [ids[k] for k in turns if not alive[k] and ids[k] not in later])
        self.front.remove(m)
        self.ends_left -= m in self.root_ends
        seeds = []
        for n in self.holds[m]:
            self.count[n] -= 1
            if self.count[n] == 0:  # entered along an axis from a reached neighbour, or from the border
                seeds += [(n, a) for a in (0, 1) if n in self.border or any(
                    (v, a) in self.reached and (min(n, v), max(n, v)) not in self.walled
                    for v in grid.along[a][n] if v is not None)]
        for u, v in self.walls[m]:
            self.wall_count[(u, v)] -= 1
            if self.wall_count[(u, v)] == 0:
                self.walled.discard((u, v))
                a = 0 if v in grid.along[0][u] else 1
                seeds += [(v, a)] if (u, a) in self.reached else [(u, a)] if (v, a) in self.reached else []
        for n in self.turns[m]:
            self.turn_count[n] -= 1
            if self.turn_count[n] == 0:
                seeds += [(n, 1 - a) for a in (0, 1) if (n, a) in self.reached]
        recheck = set()
        for n in self.grow(seeds):
            recheck |= self.interest.pop(n, set())
        p = self.act[m].to
        if p != self.root and p in self.act:  # modules in place from the start (a reconfiguration) stay
            self.left[p] -= 1
            if self.left[p] == 0:
                recheck.add(p)
        near = self.scene.tree.query_ball_point(self.scene.pts[rank[m]], self.reach)
        recheck |= {ids[i] for i in near if ids[i] in self.pending}
        for k in sorted(recheck, key=id_key):
            if alive[rank[k]] and k not in self.found:
                self.check(k)


def _no_order(pending: set, why: dict, cycle: list) -> PlanningError:
    """The error naming the modules that block each other in a cycle (or, without one, up to five modules
    that cannot dock last, and what walls them in)."""
    if cycle:
        steps = [f"{a!r} before {b!r} (which docks to its {face} face)" if kind == "child" else
                 f"{a!r} before {b!r} (which stands in its lane to the {face} face of {to!r} or where it turns)"
                 for a, b, kind, face, to in cycle[:8]]
        more = f", ... ({len(cycle)} modules)" if len(cycle) > 8 else ""
        return PlanningError(f"no docking order exists: modules block each other's approaches in a cycle: module "
                             f"{', '.join(steps)}{more}, back to module {cycle[0][0]!r}; each must dock before "
                             "the next (Sec. 5.2)", field="groups")
    stuck = sorted(pending, key=id_key)[:5]
    walls = sorted({k for m in stuck for k in why.get(m, [])}, key=id_key)[:5]
    detail = (f"; their lanes are blocked by modules {', '.join(map(repr, walls))} that must dock first"
              if walls else "; their staging cells are walled in by the structure")
    return PlanningError(f"no docking order exists: modules {', '.join(map(repr, stuck))} cannot be "
                         f"approached{detail}", field="groups")


def _result(order: tuple, act: dict, root, root_sides: set, root_ends: set, found: dict) -> DockingOrder:
    """The :class:`DockingOrder` of an assembly order, with each module's docking prerequisites."""
    before = defaultdict(list)
    for m in order:
        a = act[m]
        if a.to != root:
            before[m].append(a.to)
        elif m in root_ends:
            before[m].extend(sorted(root_sides, key=id_key))
        for k in found[m][1]:
            before[k].append(m)
    return DockingOrder(order=order, lanes={m: found[m][0] for m in order},
                        before={m: tuple(dict.fromkeys(before[m])) for m in order})
