"""A docking order in which every approach is open: assembly by disassembly (Sec. 5.2, 6.4).

Algorithm 2 says which module docks to which, not whether its approach is
free: on a random tree a target can lie in another action's lane, or a
staging cell can be walled in by modules placed earlier.  Assembly planning
solves this by planning the *disassembly*: repeatedly remove a module that
could be the last to dock - a leaf of what is left (its children are gone),
not the root, whose staging node is reachable on the routing grid from outside
the remaining structure and whose path staging node -> staging point ->
target (and its helper's lane) keeps at least w from every remaining module.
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

from .errors import PlanningError
from .geometry import point_path_distance
from .model import id_key
from .spacetime import clearance_radius, flood
from .staging import Lane, lane_points

__all__ = ["DockingOrder", "docking_order"]

_EPS = 1e-9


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


def docking_order(targets: dict, groups, root, grid, width: float, cell: float,
                  keep_groups: bool = False) -> DockingOrder:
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

    Raises
    ------
    PlanningError
        If no order exists; the message names modules that cannot be reached.
    """
    r = clearance_radius(width, cell)
    ids = sorted(targets, key=id_key)
    rank = {m: i for i, m in enumerate(ids)}
    pts = np.array([targets[m][:2] for m in ids], dtype=float)
    tree = cKDTree(pts)
    act = {a.module: a for g in groups for a in g.actions}
    depth = {a.module: g.depth for g in groups for a in g.actions}
    group_of = {a.module: i for i, g in enumerate(groups) for a in g.actions}
    root_sides = {m for m, a in act.items() if a.to == root and a.to_face.is_side}
    root_ends = {m for m, a in act.items() if a.to == root and not a.to_face.is_side}

    remaining = {m: True for m in ids}
    count = defaultdict(int)
    holds = {}
    for m in ids:
        holds[m] = grid.near(targets[m][0], targets[m][1], r)
        for n in holds[m]:
            count[n] += 1
    border = grid.border()
    outside: set = set()

    def unheld(n):
        return count[n] == 0

    flood(grid, sorted(border), unheld, outside)

    def blockers(path: np.ndarray, exclude) -> list:
        """Modules (all targets) closer than w to the polyline, but those in ``exclude``."""
        found = set()
        for a, b in zip(path[:-1], path[1:]):
            near = [i for i in tree.query_ball_point((a + b) / 2, float(np.linalg.norm(b - a)) / 2 + width)
                    if ids[i] not in exclude]
            if near:
                d = point_path_distance(pts[near], np.array([a, b]))
                found.update(ids[i] for i, di in zip(near, d) if di < width - _EPS)
        return sorted(found, key=id_key)

    def remaining_blockers(path, exclude):
        return [k for k in blockers(path, exclude) if remaining[k]]

    def clear(p, path) -> bool:
        return point_path_distance(np.array([p]), path)[0] >= width - _EPS

    n_max = 2.05 * cell

    def lane_for(m):
        """``(Lane, later, None)`` if m can dock last now, else ``(None, blockers, nodes to watch)``.

        ``later``: the other targets its paths pass within w of (they must dock after it).
        """
        a = act[m]
        t = targets[m]
        nrm, s, h = lane_points(t, targets[a.to], cell, width)
        helped = a.helper is not None
        g_cands = grid.near(s[0], s[1], n_max)
        h_cands = grid.near(h[0], h[1], n_max) if helped else [None]
        watch = g_cands + [x for x in h_cands if x is not None]
        fixed = [np.array([s, t[:2]])] + ([np.array([t[:2] + width * nrm, h])] if helped else [])
        hit = [k for f in fixed for k in remaining_blockers(f, {m})]
        if hit:
            return None, hit, watch
        g_ok = [g for g in g_cands if g in outside and not remaining_blockers(np.array([grid.xy(g), s]), {m})]
        h_ok = [gh for gh in h_cands
                if gh is None or gh in outside and not remaining_blockers(np.array([grid.xy(gh), h]), {m})]
        best = None
        for g in g_ok:
            for gh in h_ok:
                cost = float(np.linalg.norm(grid.xy(g) - s))
                if gh is not None:
                    hleg = np.array([grid.xy(gh), h])
                    # the helper waits at G_h while the module drives its leg, and drives its own leg once
                    # the module is at S: neither leg may come within w of the other module
                    if not (clear(hleg[0], np.array([grid.xy(g), s])) and clear(s, hleg) and clear(t[:2], hleg)):
                        continue
                    cost += float(np.linalg.norm(hleg[0] - h))
                lane = Lane(m, a.to, np.asarray(t, dtype=float), nrm, s, g, gh)
                later = sorted({k for p in lane.phases(grid, width, cell) for k in blockers(p, {m, a.to})},
                               key=id_key)
                key = (len(later), round(cost, 9), g, -1 if gh is None else gh)
                if best is None or key < best[0]:
                    best = (key, lane, later)
        if best is None:
            return None, [], watch
        return best[1], best[2], None

    def allowed(m) -> bool:
        if m in root_sides and any(remaining[e] for e in root_ends):
            return False
        if keep_groups:
            return group_of[m] == max(group_of[k] for k in ids if remaining[k] and k != root)
        return True

    heap = []
    found = {}
    pending = set()
    interest = defaultdict(set)
    why = {}

    def check(m):
        """Push m on the heap if it can dock last now, else remember it and the nodes that may free it."""
        if not allowed(m):
            pending.add(m)
            return
        lane, detail, watch = lane_for(m)
        if lane is None:
            pending.add(m)
            why[m] = detail
            for n in watch:
                interest[n].add(m)
            return
        pending.discard(m)
        found[m] = (lane, detail)
        radial = float(np.hypot(*targets[m][:2]))
        heapq.heappush(heap, (-depth[m], -round(radial, 9), -rank[m], m))

    left = Counter(a.to for a in act.values())  # children not yet removed
    for m in act:
        if left[m] == 0:
            check(m)
    removed = []
    while len(removed) < len(act):
        if not heap:
            for m in sorted(pending, key=id_key):
                check(m)
            if not heap:
                stuck = sorted(pending, key=id_key)[:5]
                walls = sorted({k for m in stuck for k in why.get(m, [])}, key=id_key)[:5]
                detail = (f"; their lanes are blocked by modules {', '.join(map(repr, walls))} that must dock first"
                          if walls else "; their staging cells are walled in by the structure")
                raise PlanningError(f"no docking order exists: modules {', '.join(map(repr, stuck))} cannot be "
                                    f"approached{detail}", field="groups")
        _, _, _, m = heapq.heappop(heap)
        removed.append(m)
        remaining[m] = False
        freed = []
        for n in holds[m]:
            count[n] -= 1
            if count[n] == 0:
                freed.append(n)
        seeds = [n for n in freed if n in border or any(v in outside for v in grid.neighbours(n))]
        recheck = set()
        for n in flood(grid, seeds, unheld, outside):
            recheck |= interest.pop(n, set())
        p = act[m].to
        if p != root:
            left[p] -= 1
            if left[p] == 0:
                recheck.add(p)
        near = tree.query_ball_point(pts[rank[m]], 0.6 + 2 * cell)
        recheck |= {ids[i] for i in near if ids[i] in pending}
        for k in sorted(recheck, key=id_key):
            if remaining[k] and k not in found:
                check(k)
    order = tuple(reversed(removed))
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
