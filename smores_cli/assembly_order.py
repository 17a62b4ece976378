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
from collections import defaultdict, deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import PlanningError
from .model import id_key
from .spacetime import clearance_radius
from .staging import Lane, lane_points, segment_distance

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


def docking_order(targets: dict, actions: list, root, grid, width: float, cell: float,
                  group_of: dict | None = None) -> DockingOrder:
    """Assembly order, staging nodes and lane dependencies of a plan's actions.

    Parameters
    ----------
    targets : dict
        ``module -> ndarray (3,)`` target poses in m_tau's frame (metres, rad).
    actions : list of Action
        Algorithm 2's actions (``module`` docks to ``to``).
    root : ModuleId
        m_tau, in place from the start.
    grid : Grid
        The routing grid; it must reach at least a few cells beyond the targets.
    width, cell : float
        Module width w and grid cell c, metres.
    group_of : dict, optional
        ``module -> group index``: keep Algorithm 2's groups whole and in order
        (the paper schedule).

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
    act = {a.module: a for a in actions}
    children = defaultdict(set)
    for a in actions:
        children[a.to].add(a.module)
    depth = {root: 0}
    for m in _topological(actions, root):
        depth[m] = depth[act[m].to] + 1
    root_sides = {a.module for a in actions if a.to == root and a.to_face.is_side}
    root_ends = {a.module for a in actions if a.to == root and not a.to_face.is_side}

    remaining = {m: True for m in ids}
    count = defaultdict(int)
    holds = {}
    for m in ids:
        holds[m] = grid.near(targets[m][0], targets[m][1], r)
        for n in holds[m]:
            count[n] += 1
    outside: set = set()
    border = [grid.node(i, j) for i in range(grid.i0, grid.i0 + grid.ni) for j in (grid.j0, grid.j0 + grid.nj - 1)]
    border += [grid.node(i, j) for j in range(grid.j0, grid.j0 + grid.nj) for i in (grid.i0, grid.i0 + grid.ni - 1)]
    border = {n for n in border if n is not None}
    _flood(grid, count, outside, sorted(border))

    def blockers(path: np.ndarray, exclude) -> list:
        found = []
        for a, b in zip(path[:-1], path[1:]):
            mid = (a + b) / 2
            for i in tree.query_ball_point(mid, float(np.linalg.norm(b - a)) / 2 + width):
                m = ids[i]
                if m not in exclude and segment_distance(pts[i], a, b) < width - _EPS:
                    found.append(m)
        return sorted(set(found), key=id_key)

    def remaining_blockers(path, exclude):
        return [k for k in blockers(path, exclude) if remaining[k]]

    n_max = 2.05 * cell

    def lane_for(m):
        """(Lane, key) for removing m now, or (None, why, nodes) if m cannot be last."""
        a = act[m]
        t = targets[m]
        nrm, s, h = lane_points(t, targets[a.to], cell, width)
        helped = a.helper is not None
        fixed = [np.array([s, t[:2]])]
        if helped:
            fixed.append(np.array([t[:2] + width * nrm, h]))
        hit = [k for f in fixed for k in remaining_blockers(f, {m})]
        g_cands = grid.near(s[0], s[1], n_max)
        h_cands = grid.near(h[0], h[1], n_max) if helped else [None]
        if hit:
            return None, hit, g_cands + [x for x in h_cands if x is not None]
        g_ok = []
        for g in g_cands:
            if g not in outside:
                continue
            leg = np.array([grid.xy(g), s])
            if remaining_blockers(leg, {m}):
                continue
            g_ok.append((g, leg))
        best = None
        for g, leg in g_ok:
            for gh in h_cands:
                cost = float(np.linalg.norm(leg[0] - s))
                paths = [np.array([leg[0], s, t[:2]])]
                if gh is not None:
                    hleg = np.array([grid.xy(gh), h])
                    if gh not in outside or remaining_blockers(hleg, {m}):
                        continue
                    if segment_distance(hleg[0], leg[0], s) < width - _EPS \
                            or segment_distance(s, hleg[0], h) < width - _EPS \
                            or segment_distance(t[:2], hleg[0], h) < width - _EPS:
                        continue
                    cost += float(np.linalg.norm(hleg[0] - h))
                    paths.append(np.array([hleg[0], h, t[:2] + width * nrm]))
                later = sorted({k for p in paths for k in blockers(p, {m, a.to})}, key=id_key)
                key = (len(later), round(cost, 9), g, -1 if gh is None else gh)
                if best is None or key < best[0]:
                    best = (key, Lane(m, a.to, np.asarray(t, dtype=float), nrm, s, g, gh), later)
        if best is None:
            return None, [], g_cands + [x for x in h_cands if x is not None]
        return best[1], best[2]

    def allowed(m) -> bool:
        if m in root_sides and any(remaining[e] for e in root_ends):
            return False
        if group_of is not None:
            top = max(group_of[k] for k in ids if remaining[k] and k != root)
            return group_of[m] == top
        return True

    heap = []
    found = {}
    pending = set()
    interest = defaultdict(set)
    why = {}

    def check(m):
        if m in found or not allowed(m):
            pending.add(m)
            return
        result = lane_for(m)
        if result[0] is None:
            pending.add(m)
            why[m] = result[1]
            for n in result[2]:
                interest[n].add(m)
            return
        pending.discard(m)
        found[m] = result
        radial = float(np.hypot(*targets[m][:2]))
        heapq.heappush(heap, (-depth[m], -round(radial, 9), -rank[m], m))

    left = {m: len(children[m]) for m in ids}
    for m in ids:
        if m != root and left[m] == 0:
            check(m)
    removed = []
    total = len(ids) - 1
    while len(removed) < total:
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
        pending.discard(m)
        freed = []
        for n in holds[m]:
            count[n] -= 1
            if count[n] == 0:
                freed.append(n)
        fresh = _flood(grid, count, outside, [n for n in freed if _touches(grid, n, outside, border)])
        recheck = set()
        p = act[m].to
        if p != root:
            left[p] -= 1
            if left[p] == 0:
                recheck.add(p)
        for n in fresh:
            recheck |= interest.pop(n, set())
        near = tree.query_ball_point(pts[rank[m]], 0.6 + 2 * cell)
        recheck |= {ids[i] for i in near if ids[i] in pending}
        for k in sorted(recheck, key=id_key):
            if remaining[k] and k not in found:
                check(k)
    order = tuple(reversed(removed))
    lanes = {m: found[m][0] for m in order}
    before = defaultdict(list)
    for m in order:
        a = act[m]
        if a.to != root:
            before[m].append(a.to)
        elif m in root_ends:
            before[m].extend(sorted(root_sides, key=id_key))
        for k in found[m][1]:
            before[k].append(m)
    return DockingOrder(order=order, lanes=lanes,
                        before={m: tuple(dict.fromkeys(before[m])) for m in order})


def _topological(actions, root) -> list:
    kids = defaultdict(list)
    for a in actions:
        kids[a.to].append(a.module)
    out, queue = [], deque([root])
    while queue:
        u = queue.popleft()
        for v in sorted(kids[u], key=id_key):
            out.append(v)
            queue.append(v)
    return out


def _touches(grid, n, outside, border) -> bool:
    if n in border:
        return True
    for axis in (0, 1):
        for sign in (1, -1):
            m = grid.step(n, axis, sign)
            if m is None or m in outside:
                return True
    return False


def _flood(grid, count, outside: set, seeds) -> list:
    """Grow ``outside`` over unheld nodes from ``seeds``; return the nodes added."""
    added = []
    queue = deque()
    for s in seeds:
        if s not in outside and count[s] == 0:
            outside.add(s)
            added.append(s)
            queue.append(s)
    while queue:
        u = queue.popleft()
        for axis in (0, 1):
            for sign in (1, -1):
                v = grid.step(u, axis, sign)
                if v is not None and v not in outside and count[v] == 0:
                    outside.add(v)
                    added.append(v)
                    queue.append(v)
    return added
