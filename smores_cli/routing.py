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

__all__ = ["Grid", "Reservations", "route_agent", "route_pair", "footprint", "footprint_of", "polyline_distance",
           "DIRS"]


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


def polyline_distance(polyline: np.ndarray, point) -> float:
    """Distance (m) from ``point`` to the polyline through the rows of ``polyline`` (k >= 1, 2)."""
    pts = np.atleast_2d(np.asarray(polyline, dtype=float))
    a, b = (pts[:-1], pts[1:]) if len(pts) > 1 else (pts, pts)
    return float(_segment_distance(np.asarray(point, dtype=float).reshape(1, 2), a, b).min())


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def _segments_distance(a0, a1, b0, b1):
    """Distance between every segment a0-a1 (m, 2) and every segment b0-b1 (k, 2): (m, k)."""
    d = np.minimum(np.minimum(_segment_distance(a0, b0, b1), _segment_distance(a1, b0, b1)),
                   np.minimum(_segment_distance(b0, a0, a1).T, _segment_distance(b1, a0, a1).T))
    A0, A1, B0, B1 = a0[:, None], a1[:, None], b0[None], b1[None]
    crossing = ((_cross(A0, A1, B0) * _cross(A0, A1, B1)) < 0) & ((_cross(B0, B1, A0) * _cross(B0, B1, A1)) < 0)
    return np.where(crossing, 0.0, d)


def footprint_of(grid: Grid, polylines, width: float) -> tuple[set, set]:
    """Union of :func:`footprint` over several polylines."""
    nodes, edges = set(), set()
    for pts in polylines:
        n, e = footprint(grid, pts, width)
        nodes |= n
        edges |= e
    return nodes, edges - {e for e in edges if e[0] in nodes or e[1] in nodes}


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
    nodes = nodes.tolist()
    near = near.tolist()
    blocked_nodes = {tuple(n) for n, hit in zip(nodes, near) if hit}
    nodes = np.array(nodes, dtype=np.int64)
    edges = set()
    for step in ((1, 0), (0, 1)):
        e1 = nodes + step
        d = _segments_distance(xy, e1 * c, a, b).min(axis=1)
        for n, m in zip(nodes[d < width].tolist(), e1[d < width].tolist()):
            n, m = tuple(n), tuple(m)
            if n not in blocked_nodes and m not in blocked_nodes:
                edges.add((n, m))
    return blocked_nodes, edges


def _edge(a, b):
    return (a, b) if a <= b else (b, a)


def _mine(holder, owner) -> bool:
    """Is ``holder`` the planning ``owner`` (an id, or a frozenset of ids moving as one)?"""
    return holder == owner or (isinstance(owner, frozenset) and holder in owner) or (
        isinstance(holder, frozenset) and owner in holder)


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
        self.idle = {}  # node -> (owner, xy, from step): modules standing still there until routed
        self.forever_nodes = {}  # node -> [(from_k, piece id)]
        self.forever_edges = {}  # edge -> [(from_k, piece id)]
        self.last_use = {}  # node or edge -> (last step held, owner) for grid holds and pieces
        self.last_idle_blocker = None  # the idle entity that last made a piece impossible

    def _used(self, key, k, owner):
        last = self.last_use.get(key)
        if last is None or last[0] < k:
            self.last_use[key] = (k, owner)

    def last_used_by_others(self, keys, owner) -> int:
        """The last step anyone but ``owner`` holds any of ``keys`` (-1 if none)."""
        last = -1
        for key in keys:
            held = self.last_use.get(key)
            if held is not None and not _mine(held[1], owner):
                last = max(last, held[0])
        return last

    def unused_from(self, keys, k, owner) -> bool:
        """True if no one else holds any of ``keys`` (nodes or edges) at step ``k`` or later."""
        for key in keys:
            last = self.last_use.get(key)
            if last is not None and last[0] >= k and not _mine(last[1], owner):
                return False
        return True

    # ----------------------------------------------------------------- grid agents
    def node_free(self, node, k, owner) -> bool:
        o = self.nodes.get((node, k))
        if o is not None and not _mine(o, owner):
            return False
        idle = self.idle.get(node)
        if idle is not None and k >= idle[2] and not _mine(idle[0], owner):
            return False
        if any(not _mine(self.tracks[p][0], owner) for p in self.cont_nodes.get((node, k), ())):
            return False
        return not any(f <= k and not _mine(self.tracks[p][0], owner) for f, p in self.forever_nodes.get(node, ()))

    def edge_free(self, a, b, k, owner) -> bool:
        e = _edge(a, b)
        o = self.edges.get((e, k))
        if o is not None and not _mine(o, owner):
            return False
        if any(not _mine(self.tracks[p][0], owner) for p in self.cont_edges.get((e, k), ())):
            return False
        return not any(f <= k and not _mine(self.tracks[p][0], owner) for f, p in self.forever_edges.get(e, ()))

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
    def piece_fits(self, owner, tracks, nodes, edges, k0, k1, step) -> bool:
        """Can a continuous piece (one track, or a list moving together) run during steps ``k0 .. k1-1``?"""
        return self.piece_conflict(owner, tracks, nodes, edges, k0, k1, step) is None

    def piece_conflict(self, owner, tracks, nodes, edges, k0, k1, step):
        """Why a continuous piece cannot run during steps ``k0 .. k1-1``: ``None`` if it can,
        ``"later"`` if waiting may help, ``"never"`` if it meets something that will not move
        (an idle module or a placed one)."""
        tracks = tracks if isinstance(tracks, list) else [tracks]
        w = self.width - 1e-9
        for n in nodes:
            idle = self.idle.get(n)
            if idle is not None and k1 > idle[2] and not _mine(idle[0], owner):
                point = np.array([[0.0, idle[1][0], idle[1][1], 0.0]])
                if any(min_distance(tr, point, max(k0, idle[2]) * step, k1 * step)[0] < w for tr in tracks):
                    self.last_idle_blocker = idle[0]
                    return "never"
        forever = set()
        for n in nodes:
            forever.update(p for f, p in self.forever_nodes.get(n, ()) if f < k1)
        for e in edges:
            forever.update(p for f, p in self.forever_edges.get(e, ()) if f < k1)
        t0, t1 = k0 * step, k1 * step
        for p in forever:
            other_owner, others, f, _ = self.tracks[p]
            if not _mine(other_owner, owner) and any(
                    min_distance(tr, ot, max(t0, f * step), t1)[0] < w for tr in tracks for ot in others):
                return "never" if f <= k0 else "later"
        seen = set()
        for k in range(k0, k1):
            for n in nodes:
                o = self.nodes.get((n, k))
                if o is not None and not _mine(o, owner):
                    return "later"
                seen.update(self.cont_nodes.get((n, k), ()))
            for e in edges:
                o = self.edges.get((e, k))
                if o is not None and not _mine(o, owner):
                    return "later"
                seen.update(self.cont_edges.get((e, k), ()))
        for p in seen:
            other_owner, others, _, _ = self.tracks[p]
            if not _mine(other_owner, owner) and any(
                    min_distance(tr, ot, t0, t1)[0] < w for tr in tracks for ot in others):
                return "later"
        return None

    def hold_piece(self, owner, track, nodes, edges, k0, k1, forever=False) -> int:
        """Record a continuous piece; with ``forever`` it holds its footprint from ``k0`` on."""
        pid = len(self.tracks)
        self.tracks[pid] = (owner, track if isinstance(track, list) else [track], k0, k1)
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
MAX_EXPANSIONS = 40_000
"""Space-time states one A* search may expand before it gives up (bounds planning time)."""
BOX_MARGIN = 10
"""Cells a route may stray outside the box spanned by its start and goal."""


def _box(a, b):
    return (min(a[0], b[0]) - BOX_MARGIN, max(a[0], b[0]) + BOX_MARGIN,
            min(a[1], b[1]) - BOX_MARGIN, max(a[1], b[1]) + BOX_MARGIN)


def _inside(n, box) -> bool:
    return box[0] <= n[0] <= box[1] and box[2] <= n[1] <= box[3]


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
    box = _box(start, goal)
    expansions = 0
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
        expansions += 1
        if expansions > MAX_EXPANSIONS:
            return None
        here = res.node_free(node, k, owner)
        succ = []
        if here:
            succ.append((node, ax, k + 1))
            for di, dj in _MOVES:
                if (di != 0) != (ax == 0):
                    continue
                nxt = (node[0] + di, node[1] + dj)
                if _inside(nxt, box) and res.node_free(nxt, k, owner) and res.edge_free(node, nxt, k, owner):
                    succ.append((nxt, ax, k + 1))
            if all(res.node_free(node, k + s, owner) for s in range(1, turn_steps)):
                succ.append((node, 1 - ax, k + turn_steps))
        for s in succ:
            if s not in parent:
                parent[s] = state
                counter += 1
                heapq.heappush(frontier, (s[2] - k0 + h(s[0], s[1]), counter, s))
    return None


DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))
"""Grid directions by quarter turn."""


def _add(a, d, s=1):
    return (a[0] + s * d[0], a[1] + s * d[1])


def pair_footprint(x, h, move):
    """Nodes and edges a helper at node ``x`` carrying a module ahead along direction ``h`` holds for one move.

    ``move`` is ``"wait"``, ``"forward"``, ``"backward"``, or ``"turn+"`` /
    ``"turn-"`` (a quarter turn of the helper in place, the carried module
    swinging round it at one module width).
    """
    d = DIRS[h]
    ahead = _add(x, d)
    if move == "wait":
        return (x, ahead), ((x, ahead),)
    if move == "forward":
        far = _add(x, d, 2)
        return (x, ahead, far), ((x, ahead), (ahead, far))
    if move == "backward":
        back = _add(x, d, -1)
        return (back, x, ahead), ((back, x), (x, ahead))
    d2 = DIRS[(h + (1 if move == "turn+" else -1)) % 4]
    side, corner = _add(x, d2), _add(ahead, d2)
    return (x, ahead, side, corner), ((x, ahead), (x, side), (ahead, corner), (side, corner))


def _pair_free(res, owner, x, h, move, k, steps=1):
    nodes, edges = pair_footprint(x, h, move)
    return all(res.node_free(n, q, owner) for q in range(k, k + steps) for n in nodes) and all(
        res.edge_free(a, b, q, owner) for q in range(k, k + steps) for a, b in edges)


def hold_pair(res, owner, x, h, move, k, steps=1):
    """Hold a pair move's footprint for ``steps`` steps from ``k``."""
    nodes, edges = pair_footprint(x, h, move)
    for q in range(k, k + steps):
        for n in nodes:
            res.nodes[(n, q)] = owner
            res._used(n, q, owner)
        for a, b in edges:
            res.edges[(_edge(a, b), q)] = owner
            res._used(_edge(a, b), q, owner)


def route_pair(res: Reservations, owner, start, heading: int, k0: int, goal, turn_steps: int, horizon: int,
               goal_until: int | None = None) -> list | None:
    """Space-time A* for a helper carrying a module (Sec. 5.3.3, Fig. 7).

    The helper stands on a node with heading ``DIRS[heading]``; the carried
    module hangs one module width ahead of it.  The pair drives along the
    helper's heading, or turns a quarter turn about the helper's centre.

    Returns
    -------
    list of (k, node, heading, move) or None
        States at successive step boundaries (``move`` is how the pair got
        there, ``None`` for the first), or ``None`` within the horizon.
    """
    gi, gj = goal

    def est(node, hd):
        dx, dy = goal[0] - node[0], goal[1] - node[1]
        if dx and dy:
            return abs(dx) + abs(dy) + turn_steps
        if (dx and DIRS[hd][0] == 0) or (dy and DIRS[hd][1] == 0):
            return abs(dx) + abs(dy) + turn_steps
        return abs(dx) + abs(dy)

    if not _pair_free(res, owner, start, heading, "wait", k0):
        return None
    box = _box(start, goal)
    expansions = 0
    first = (start, heading, k0)
    parent = {first: (None, None)}
    frontier = [(est(start, heading), 0, first)]
    counter = 0
    while frontier:
        _, _, state = heapq.heappop(frontier)
        node, hd, k = state
        if goal_until is not None and k > goal_until:
            continue
        if node == goal and (goal_until is None or _pair_free(res, owner, node, hd, "wait", k, goal_until - k)):
            out = []
            while state is not None:
                prev, move = parent[state]
                out.append((state[2], state[0], state[1], move))
                state = prev
            return list(reversed(out))
        if k - k0 > horizon or not _inside(node, box):
            continue
        expansions += 1
        if expansions > MAX_EXPANSIONS:
            return None
        succ = []
        if _pair_free(res, owner, node, hd, "wait", k):
            succ.append(((node, hd, k + 1), "wait"))
        if _pair_free(res, owner, node, hd, "forward", k):
            succ.append(((_add(node, DIRS[hd]), hd, k + 1), "forward"))
        if _pair_free(res, owner, node, hd, "backward", k):
            succ.append(((_add(node, DIRS[hd], -1), hd, k + 1), "backward"))
        for turn, dh in (("turn+", 1), ("turn-", -1)):
            if _pair_free(res, owner, node, hd, turn, k, turn_steps):
                succ.append(((node, (hd + dh) % 4, k + turn_steps), turn))
        for s, move in succ:
            if s not in parent:
                parent[s] = (state, move)
                counter += 1
                heapq.heappush(frontier, (s[2] - k0 + est(s[0], s[1]), counter, s))
    return None
