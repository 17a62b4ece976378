"""Space-time routing on the square grid centred on the root module (Sec. 5.2, 6).

The grid has square cells of side ``cell`` (10 cm in Sec. 6), aligned with and
centred on m_tau; everything here works in m_tau's frame, node ``(i, j)``
at ``(i * cell, j * cell)`` metres.  Time is divided into synchronous steps of
``cell / speed`` seconds.  In one step a *grid agent* waits, drives to an
adjacent node along its heading axis (forwards or backwards, differential
drive, Eq. 4), or spends the step turning in place by a quarter turn.

Safety of grid agents among themselves: each reserves the node it leaves and
the node it reaches in every step, and no node is shared in a step.  Two
synchronous unit moves with disjoint end nodes stay at least one cell apart
(checked exhaustively in the tests), and ``cell >= module_width``, so grid
agents never come closer than w.

Everything that is not a grid move (joining the grid, the docking phase, a
placed module) is a *continuous piece*: it blocks, for the steps it lasts, the
nodes closer than w to its path and the grid edges whose segment passes closer
than w; two continuous pieces may overlap in space only if their exact
distance (:func:`smores_cli.motion.min_distance`) stays at least w.

Prioritized planning (Sec. 5.3.1, after Binder et al. 2019): agents are routed
one after another by space-time A* against the reservations of those before;
an agent that cannot be routed makes the caller try another order.
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict

import numpy as np

from .motion import min_distance

__all__ = ["Grid", "Reservations", "route_agent", "footprint"]


class Grid:
    """The routing grid in m_tau's frame.

    Parameters
    ----------
    cell : float
        Cell side, metres.
    """

    def __init__(self, cell: float):
        self.cell = cell

    def xy(self, node) -> tuple[float, float]:
        return node[0] * self.cell, node[1] * self.cell

    def nearest(self, x: float, y: float, rings: int = 1) -> list:
        """Nodes around ``(x, y)`` (the enclosing cell's corners and ``rings`` more), nearest first."""
        i0, j0 = math.floor(x / self.cell), math.floor(y / self.cell)
        nodes = [(i, j) for i in range(i0 - rings + 1, i0 + rings + 1) for j in range(j0 - rings + 1, j0 + rings + 1)]
        return sorted(nodes, key=lambda n: (math.hypot(n[0] * self.cell - x, n[1] * self.cell - y), n))


def _segment_distance(p, a, b):
    """Distances from points ``p`` (m, 2) to segments ``a``-``b`` (each (k, 2)): (m, k)."""
    ab = b - a
    ll = (ab * ab).sum(axis=1)
    t = ((p[:, None, :] - a[None]) * ab[None]).sum(axis=2) / np.where(ll > 0, ll, 1)
    t = np.clip(t, 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - closest, axis=2)


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def _segments_distance(a0, a1, b0, b1):
    """Distance between every segment a0-a1 (m, 2) and every segment b0-b1 (k, 2): (m, k)."""
    d = np.minimum(np.minimum(_segment_distance(a0, b0, b1), _segment_distance(a1, b0, b1)),
                   np.minimum(_segment_distance(b0, a0, a1).T, _segment_distance(b1, a0, a1).T))
    A0, A1, B0, B1 = a0[:, None], a1[:, None], b0[None], b1[None]
    crossing = ((_cross(A0, A1, B0) * _cross(A0, A1, B1)) < 0) & ((_cross(B0, B1, A0) * _cross(B0, B1, A1)) < 0)
    return np.where(crossing, 0.0, d)


def footprint(grid: Grid, points: np.ndarray, width: float) -> tuple[set, set]:
    """Nodes and edges a continuous piece blocks.

    Parameters
    ----------
    points : ndarray (k, 2)
        The polyline the piece's centre sweeps (m_tau frame, metres); one row for a point.
    width : float
        w, metres.

    Returns
    -------
    (nodes, edges) : tuple of set
        Nodes closer than ``width`` to the polyline, and edges (pairs of
        nodes, sorted) whose segment passes closer than ``width``.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    a, b = (pts[:-1], pts[1:]) if len(pts) > 1 else (pts, pts)
    c = grid.cell
    lo = np.floor((pts.min(axis=0) - width) / c).astype(int) - 1
    hi = np.ceil((pts.max(axis=0) + width) / c).astype(int) + 1
    ii, jj = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    nodes = np.column_stack([ii.ravel(), jj.ravel()])
    xy = nodes * c
    near = _segment_distance(xy, a, b).min(axis=1) < width
    blocked_nodes = {tuple(n) for n in nodes[near]}
    edges = set()
    for step in ((1, 0), (0, 1)):
        e1 = nodes + step
        d = _segments_distance(xy, e1 * c, a, b).min(axis=1)
        for n, m in zip(nodes[d < width], e1[d < width]):
            n, m = tuple(n), tuple(m)
            if n not in blocked_nodes and m not in blocked_nodes:
                edges.add((n, m))
    return blocked_nodes, edges


def _edge(a, b):
    return (a, b) if a <= b else (b, a)


class Reservations:
    """Who holds which node or edge at which step.

    Grid agents hold nodes (and the edge they drive along) per step,
    exclusively.  Continuous pieces hold their footprint for a span of steps
    and carry their track for exact checks against other continuous pieces.
    ``idle`` nodes are held by modules standing still until they are routed;
    ``placed`` pieces hold their footprint from a step on, forever.
    """

    def __init__(self, width: float):
        self.width = width
        self.nodes = {}  # (node, k) -> owner
        self.edges = {}  # (edge, k) -> owner
        self.cont_nodes = defaultdict(list)  # (node, k) -> [owner]
        self.cont_edges = defaultdict(list)  # (edge, k) -> [owner]
        self.tracks = {}  # continuous piece id -> (owner, track, k0, k1)
        self.idle = {}  # node -> (owner, xy)
        self.forever_nodes = {}  # node -> [(from_k, piece id)]
        self.forever_edges = {}  # edge -> [(from_k, piece id)]
        self.last_use = {}  # node or edge -> (last step held, owner) for grid holds and pieces

    def _used(self, key, k, owner):
        last = self.last_use.get(key)
        if last is None or last[0] < k:
            self.last_use[key] = (k, owner)

    def unused_from(self, keys, k, owner) -> bool:
        """True if no one else holds any of ``keys`` (nodes or edges) at step ``k`` or later."""
        for key in keys:
            last = self.last_use.get(key)
            if last is not None and last[0] >= k and last[1] != owner:
                return False
        return True

    # ----------------------------------------------------------------- grid agents
    def node_free(self, node, k, owner) -> bool:
        o = self.nodes.get((node, k))
        if o is not None and o != owner:
            return False
        idle = self.idle.get(node)
        if idle is not None and idle[0] != owner:
            return False
        if any(self.tracks[p][0] != owner for p in self.cont_nodes.get((node, k), ())):
            return False
        return not any(f <= k and self.tracks[p][0] != owner for f, p in self.forever_nodes.get(node, ()))

    def edge_free(self, a, b, k, owner) -> bool:
        e = _edge(a, b)
        o = self.edges.get((e, k))
        if o is not None and o != owner:
            return False
        if any(self.tracks[p][0] != owner for p in self.cont_edges.get((e, k), ())):
            return False
        return not any(f <= k and self.tracks[p][0] != owner for f, p in self.forever_edges.get(e, ()))

    def hold(self, owner, k, a, b=None):
        """Grid agent ``owner`` holds node ``a`` (and ``b`` and the edge a-b) during step ``k``."""
        self.nodes[(a, k)] = owner
        self._used(a, k, owner)
        if b is not None and b != a:
            self.nodes[(b, k)] = owner
            self.edges[(_edge(a, b), k)] = owner
            self._used(b, k, owner)
            self._used(_edge(a, b), k, owner)

    # ----------------------------------------------------------------- continuous pieces
    def piece_fits(self, owner, track, nodes, edges, k0, k1, step) -> bool:
        """Can a continuous piece with this footprint run during steps ``k0 .. k1-1``?"""
        w = self.width - 1e-9
        seen = set()
        for k in range(k0, k1):
            for n in nodes:
                o = self.nodes.get((n, k))
                if o is not None and o != owner:
                    return False
                seen.update(self.cont_nodes.get((n, k), ()))
            for e in edges:
                o = self.edges.get((e, k))
                if o is not None and o != owner:
                    return False
                seen.update(self.cont_edges.get((e, k), ()))
        for n in nodes:
            idle = self.idle.get(n)
            if idle is not None and idle[0] != owner:
                point = np.array([[0.0, idle[1][0], idle[1][1], 0.0]])
                if min_distance(track, point)[0] < w:
                    return False
            seen.update(p for f, p in self.forever_nodes.get(n, ()) if f < k1)
        for e in edges:
            seen.update(p for f, p in self.forever_edges.get(e, ()) if f < k1)
        t0, t1 = k0 * step, k1 * step
        for p in seen:
            other_owner, other, _, _ = self.tracks[p]
            if other_owner != owner and min_distance(track, other, t0, t1)[0] < w:
                return False
        return True

    def hold_piece(self, owner, track, nodes, edges, k0, k1, forever=False) -> int:
        """Record a continuous piece; with ``forever`` it holds its footprint from ``k0`` on."""
        pid = len(self.tracks)
        self.tracks[pid] = (owner, track, k0, k1)
        if forever:
            for n in nodes:
                self.forever_nodes.setdefault(n, []).append((k0, pid))
            for e in edges:
                self.forever_edges.setdefault(e, []).append((k0, pid))
            return pid
        for k in range(k0, k1):
            for n in nodes:
                self.cont_nodes[(n, k)].append(pid)
            for e in edges:
                self.cont_edges[(e, k)].append(pid)
        for key in (*nodes, *edges):
            self._used(key, k1 - 1, owner)
        return pid


_MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


def route_agent(res: Reservations, owner, start, axis: int, k0: int, goal, turn_steps: int,
                horizon: int, goal_until: int | None = None) -> list | None:
    """Space-time A* for one grid agent.

    Parameters
    ----------
    start : tuple
        Start node; the agent is there at step ``k0``.
    axis : int
        0 if its heading is along the grid's x axis, 1 along y.
    goal : tuple
        Goal node.
    turn_steps : int
        Steps a quarter turn takes.
    horizon : int
        Give up after this many steps beyond ``k0``.
    goal_until : int, optional
        Arrive early enough to wait at the goal until this step boundary, the
        goal free for every step of the wait; arrivals later than it fail.

    Returns
    -------
    list of (k, node, axis) or None
        The agent's state at successive step boundaries from ``k0`` to its
        arrival (a quarter turn jumps ``turn_steps`` boundaries); ``None`` if
        no route exists within the horizon.  During step k (from boundary k
        to k+1) it holds the node it is at and the node it drives to.
    """
    gi, gj = goal

    def h(node, ax):
        dx, dy = abs(node[0] - gi), abs(node[1] - gj)
        turns = 0
        if dx and dy:
            turns = 1
        elif (dx and ax == 1) or (dy and ax == 0):
            turns = 1
        return dx + dy + turns * turn_steps

    if not res.node_free(start, k0, owner):
        return None
    start_state = (start, axis, k0)
    frontier = [(h(start, axis), 0, start_state)]
    parent = {start_state: None}
    counter = 0
    while frontier:
        _, _, state = heapq.heappop(frontier)
        node, ax, k = state  # at ``node`` at the boundary between steps k-1 and k
        if goal_until is not None and k > goal_until:
            continue
        if node == goal and (goal_until is None or all(res.node_free(goal, q, owner) for q in range(k, goal_until))):
            path = []
            while state is not None:
                path.append(state)
                state = parent[state]
            return [(s[2], s[0], s[1]) for s in reversed(path)]
        if k - k0 > horizon:
            continue
        here = res.node_free(node, k, owner)
        succ = []
        if here:
            succ.append((node, ax, k + 1))
            for di, dj in _MOVES:
                if (di != 0) != (ax == 0):
                    continue
                nxt = (node[0] + di, node[1] + dj)
                if res.node_free(nxt, k, owner) and res.edge_free(node, nxt, k, owner):
                    succ.append((nxt, ax, k + 1))
            if all(res.node_free(node, k + s, owner) for s in range(1, turn_steps)):
                succ.append((node, 1 - ax, k + turn_steps))
        for s in succ:
            if s not in parent:
                parent[s] = state
                counter += 1
                heapq.heappush(frontier, (s[2] - k0 + h(s[0], s[1]), counter, s))
    return None
