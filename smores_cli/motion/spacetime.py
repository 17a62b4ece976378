"""Space-time reservations on the routing grid and single-agent A* over them (Sec. 5.3.1, 6).

The routing grid has square cells of side ``c`` (``Kinematics.cell``, 10 cm in
Sec. 6) in m_tau's frame, node ``(i, j)`` at ``(i c, j c)``.  Time is cut into
steps of ``tau = c / v_max``: the time a module needs to drive from a node to
its neighbour.  A module on the grid is at a node with its heading along one of
the two grid axes (it drives forwards or backwards along it, Eq. 4); in one step
it waits, or drives to a neighbour along its axis; a quarter turn in place
takes ``turn_steps`` steps.

Safety rule.  During step ``k`` (the time ``[k tau, (k+1) tau)``) a module
*holds* the node it is at and, while driving, the node it drives to.  Two
modules never hold the same node in the same step.  With ``c >= w`` this keeps
their centres at least ``c >= w`` apart: two centres that move synchronously
at the same speed between distinct pairs of grid nodes never come closer than
one cell (checked exhaustively over the neighbour offsets).

Squares, not points (safety contract v2).  A module on the grid is an
axis-aligned square of side w; turning in place it sweeps the disc of radius
w / sqrt(2).  Two squares at neighbouring nodes (c >= w apart) are disjoint;
two discs one cell apart are not, so a module turns at a node only while
nobody turns at it or at a neighbour (*turning* holds).  What is off the grid
(docked modules, manoeuvres) keeps modules away by exact node sets
(:mod:`smores_cli.motion.footprints`): the nodes it holds, and the nodes at
which nobody may turn (*no-turn* nodes).

Holders are *busy* (a step interval: a module on the grid), *off-grid* (a
step interval: a docking manoeuvre, or a virtual node standing for a pair of
manoeuvres that must not overlap in time), *idle* (a module standing at a node
from some step on, until it is given a route) or *structure* (a docked module,
forever from the step it is in place).  Off-grid holders and structure keep
modules on the grid away; among themselves they are kept apart by exact
geometry (virtual nodes and the docking order), not by shared nodes.

References
----------
Silver, D. (2005). Cooperative pathfinding.  AIIDE.
Binder, B., Beck, F., Konig, F., Bader, M. (2019). Multi robot route planning
(MRRP): extended spatial-temporal prioritized planning.  IROS.
Pohl, I. (1970). Heuristic search viewed as path finding in a graph.
Artificial Intelligence 1(3-4).
Wyllie, J. C. (1979). The complexity of parallel computations.  PhD thesis,
Cornell University (pointer jumping).
"""

from __future__ import annotations

import functools
import heapq
import math
from collections import deque

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from smores_cli.core import point_path_distance

__all__ = ["Grid", "Reservations", "breadth_first", "clearance_radius", "distance_field", "flood_states", "search",
           "walled_in"]


def clearance_radius(width: float, cell: float) -> float:
    """r = sqrt(w^2 + (c/2)^2), metres: a centre on an edge whose two end nodes lie outside r of a point is at
    least w from it (the centre-distance rule before the square footprints of :mod:`.footprints`; the
    random-tree generator sizes its channels with it)."""
    return math.sqrt(width * width + cell * cell / 4)


class Grid:
    """A bounded rectangle of routing-grid nodes, numbered ``(i - i0) * nj + (j - j0)``.

    Parameters
    ----------
    cell : float
        Side of a cell, metres.
    lo, hi : tuple of int
        Smallest and largest ``(i, j)`` inside the grid.
    """

    def __init__(self, cell: float, lo: tuple, hi: tuple):
        self.cell = float(cell)
        self.i0, self.j0 = int(lo[0]), int(lo[1])
        self.ni, self.nj = int(hi[0]) - self.i0 + 1, int(hi[1]) - self.j0 + 1
        self.size = self.ni * self.nj

    @functools.cached_property
    def along(self) -> tuple:
        """``along[axis][node]``: the neighbours one cell either way along that axis (``None`` off the grid);
        built on first use (the small grids of :class:`~smores_cli.motion.footprints.NodePatterns` need none)."""
        ni, nj = self.ni, self.nj
        return ([(n + nj if n // nj + 1 < ni else None, n - nj if n >= nj else None) for n in range(self.size)],
                [(n + 1 if n % nj + 1 < nj else None, n - 1 if n % nj else None) for n in range(self.size)])

    def edges(self) -> tuple:
        """``(u, v)``: int arrays of every pair of neighbouring nodes, each pair once."""
        if not hasattr(self, "_edges"):
            ids = np.arange(self.size).reshape(self.ni, self.nj)
            u = np.concatenate([ids[:-1, :].ravel(), ids[:, :-1].ravel()])
            v = np.concatenate([ids[1:, :].ravel(), ids[:, 1:].ravel()])
            self._edges = (u, v)
        return self._edges

    def edge_index(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Index in :meth:`edges` of each pair of neighbouring nodes ``u < v`` (int arrays)."""
        nj = self.nj
        return np.where(v - u == nj, u, (self.ni - 1) * nj + (u // nj) * (nj - 1) + u % nj)

    @functools.cached_property
    def arcs(self) -> tuple:
        """``(tail, head, edge)``: every pair of neighbouring nodes both ways, sorted by tail (then head), as a
        CSR graph's rows are, and the index of the pair in :meth:`edges` (int arrays)."""
        u, v = self.edges()
        tail, head = np.concatenate([u, v]), np.concatenate([v, u])
        order = np.lexsort((head, tail))
        return tail[order], head[order], order % len(u)

    def node(self, i: int, j: int) -> int | None:
        """The node at lattice ``(i, j)``, or ``None`` outside the grid."""
        a, b = i - self.i0, j - self.j0
        if 0 <= a < self.ni and 0 <= b < self.nj:
            return a * self.nj + b
        return None

    def ij(self, node: int) -> tuple:
        a, b = divmod(node, self.nj)
        return a + self.i0, b + self.j0

    def xy(self, node: int) -> np.ndarray:
        """Centre of a node, metres (m_tau's frame)."""
        i, j = self.ij(node)
        return np.array([i * self.cell, j * self.cell])

    def step(self, node: int, axis: int, sign: int) -> int | None:
        """The neighbour one cell along ``axis`` (0: x, 1: y) in direction ``sign``."""
        return self.along[axis][node][0 if sign > 0 else 1]

    def neighbours(self, node: int) -> list:
        """The (up to four) nodes one cell away."""
        return [m for axis in (0, 1) for m in self.along[axis][node] if m is not None]

    def border(self) -> set:
        """Nodes on the edge of the grid."""
        return {n for n in range(self.size) if len(self.neighbours(n)) < 4}

    def near(self, x: float, y: float, radius: float) -> list:
        """Nodes closer than ``radius`` to ``(x, y)``, nearest first (ties by number)."""
        c = self.cell
        out = []
        for i in range(math.floor((x - radius) / c), math.ceil((x + radius) / c) + 1):
            for j in range(math.floor((y - radius) / c), math.ceil((y + radius) / c) + 1):
                d = math.hypot(i * c - x, j * c - y)
                n = self.node(i, j)
                if d < radius and n is not None:
                    out.append((d, n))
        out.sort()
        return [n for _, n in out]

    def near_path(self, points: np.ndarray, radius: float) -> set:
        """Nodes closer than ``radius`` to a polyline through ``points`` (k, 2), metres."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        c = self.cell
        lo = points.min(axis=0) - radius
        hi = points.max(axis=0) + radius
        ii, jj = np.meshgrid(np.arange(math.floor(lo[0] / c), math.ceil(hi[0] / c) + 1),
                             np.arange(math.floor(lo[1] / c), math.ceil(hi[1] / c) + 1), indexing="ij")
        cand = np.column_stack([ii.ravel(), jj.ravel()])
        d = point_path_distance(cand * c, points)
        out = set()
        for (i, j) in cand[d < radius - 1e-12]:
            n = self.node(int(i), int(j))
            if n is not None:
                out.add(n)
        return out

    def manhattan(self, a: int, b: int) -> tuple:
        ai, aj = divmod(a, self.nj)
        bi, bj = divmod(b, self.nj)
        return abs(ai - bi), abs(aj - bj)


def flood_states(grid: Grid, seeds, passable, walled, turnable, reached: set) -> list:
    """Grow ``reached``, a set of states ``(node, axis)``, from ``seeds``: a module drives along its axis to
    a ``passable`` neighbour not across a ``walled`` edge (pairs u < v), and turns where ``turnable(node)``.

    Returns the states added, in order.
    """
    queue = deque(st for st in dict.fromkeys(seeds) if st not in reached and passable(st[0]))
    reached.update(queue)
    added = list(queue)
    along = grid.along
    while queue:
        n, a = queue.popleft()
        for m in along[a][n]:
            if m is not None and passable(m) and ((n, m) if n < m else (m, n)) not in walled:
                st = (m, a)
                if st not in reached:
                    reached.add(st)
                    queue.append(st)
                    added.append(st)
        if turnable(n):
            st = (n, 1 - a)
            if st not in reached:
                reached.add(st)
                queue.append(st)
                added.append(st)
    return added


def breadth_first(grid: Grid, start: int, passable, walls=None, at: float = math.inf):
    """Nodes reachable from ``start`` over ``passable`` nodes, nearest first, not across ``walls`` (a dict
    of edges ``(u, v)``, u < v, to the step they go up: those up at step ``at``, by default any).

    Yields ``(node, prev)``: ``prev`` maps every node seen so far to the one it
    was reached from (``start`` to ``None``), so a path can be read back.
    """
    prev, queue = {start: None}, deque([start])
    along_x, along_y = grid.along
    while queue:
        u = queue.popleft()
        yield u, prev
        for v in (*along_x[u], *along_y[u]):  # Grid.neighbours, in its order
            if v is not None and v not in prev and passable(v) \
                    and not (walls and (e := (u, v) if u < v else (v, u)) in walls and walls[e] <= at):
                prev[v] = u
                queue.append(v)


def distance_field(grid: Grid, goals, blocked, walls=()) -> list:
    """Steps from every node to the nearest of ``goals`` (a node or nodes) avoiding the ``blocked`` nodes
    and not across ``walls`` (pairs u < v) (breadth first, scipy's csgraph); -1 where none can be reached.
    ``blocked`` is an iterable of nodes or an int array, ``walls`` a collection of pairs or an int array of
    shape (n, 2) (:meth:`Reservations.structure_at`, :meth:`Reservations.walled_at`).

    With ``blocked`` holding only what stays blocked for the rest of a search
    (structure already in place), the field is an admissible heuristic for
    :func:`search` and its unreachable nodes can be pruned.
    """
    seeds = [goals] if isinstance(goals, int) else sorted(goals)
    size = grid.size
    ok = np.ones(size, dtype=bool)
    ok[blocked if isinstance(blocked, np.ndarray) else np.fromiter(blocked, dtype=np.intp)] = False
    ok[seeds] = True
    tail, head, edge = grid.arcs  # both ways and sorted by tail: the CSR rows are built, not sorted, per field
    keep = ok[tail] & ok[head]
    if len(walls):
        wall = walls if isinstance(walls, np.ndarray) else np.array(list(walls), dtype=np.int64).reshape(-1, 2)
        open_ = np.ones(len(grid.edges()[0]), dtype=bool)
        open_[grid.edge_index(wall[:, 0], wall[:, 1])] = False
        keep &= open_[edge]
    # one node more, numbered size, with an arc to every seed: the tree of a breadth-first search from it
    indptr = np.zeros(size + 2, dtype=np.int64)
    np.cumsum(np.bincount(tail[keep], minlength=size), out=indptr[1:size + 1])
    indptr[size + 1] = indptr[size] + len(seeds)
    heads = np.concatenate([head[keep], np.asarray(seeds, dtype=head.dtype)])
    graph = csr_matrix((np.ones(len(heads)), heads, indptr), shape=(size + 1, size + 1))
    _, pred = breadth_first_order(graph, size, directed=True, return_predecessors=True)
    # a node's depth in that tree is its steps to the nearest seed, plus one: by pointer jumping (Wyllie
    # 1979), log2 of the deepest depth rounds; nodes not reached (and the extra node) keep depth 0
    up = np.where(pred >= 0, pred, np.arange(size + 1))
    depth = (pred >= 0).astype(np.int64)
    while True:
        depth += depth[up]
        nxt = up[up]
        if np.array_equal(nxt, up):
            break
        up = nxt
    return (depth[:size] - 1).tolist()


class Reservations:
    """Who holds which node when (steps of ``tau``); see the module docstring.

    Parameters
    ----------
    nodes : int
        Number of grid nodes (``Grid.size``).
    virtual : int
        Number of *virtual* nodes, numbered from ``nodes`` on: shared tokens
        that keep two manoeuvres apart in time.
    """

    def __init__(self, nodes: int, virtual: int = 0, adjacent=None):
        self.nodes = nodes
        self.size = nodes + virtual
        # turning in place sweeps a disc of radius w / sqrt(2): two such discs one cell apart overlap
        # (adjacency is symmetric: the grid's neighbours)
        self.adjacent = adjacent if adjacent is not None else [[] for _ in range(nodes)]
        self.turning: dict = {}    # k * size + node -> owners turning in place at node (on the grid)
        self.turn_near: dict = {}  # k * size + node -> how many of it and its adjacent nodes have turning owners
        self.last_turn: dict = {}  # node -> last turning step
        self.offturn: dict = {}    # k * size + node -> owners of manoeuvres near which nobody else may turn
        self.noturn: dict = {}     # node -> first step from which nobody may turn there (next to structure)
        self.walls: dict = {}      # (u, v), u < v -> first step from which nobody drives between u and v
        self.busy: dict = {}       # k * size + node -> tuple of owners (modules on the grid)
        self.offgrid: dict = {}    # the same for docking manoeuvres (off the grid) and virtual nodes
        self.last: dict = {}       # node -> last busy step
        # node -> [k0, k1) step spans ever held busy (off-grid), merged where they follow on; a span stays
        # after a release: every step a holder may have is in one (what :meth:`forever_free` scans)
        self.spans: dict = {}
        self.spans_off: dict = {}
        self.idle: dict = {}       # node -> (owner, since)
        self.idle_at: dict = {}    # owner -> node
        self.structure: dict = {}  # node -> first step it is held for ever
        # every lowering of a wall's or a structure node's first step, in order: (u, v, since), (node, since)
        self._wall_log, self._structure_log = _SinceLog(3), _SinceLog(2)

    def free(self, node: int, k: int, owner) -> bool:
        """Whether ``owner`` may hold ``node`` (on the grid) during step ``k``."""
        return self.free_for(owner)(node, k)

    def free_for(self, owner):
        """``free(node, k)``: :meth:`free` for one owner, as a fast closure for searches."""
        size = self.size
        busy, offgrid, structure, idle = self.busy.get, self.offgrid.get, self.structure.get, self.idle.get

        def free(node: int, k: int) -> bool:
            key = k * size + node
            v = busy(key)
            if v is not None and owner not in v:
                return False
            v = offgrid(key)
            if v is not None and owner not in v:
                return False
            s = structure(node)
            if s is not None and s <= k:
                return False
            d = idle(node)
            return d is None or d[0] == owner or d[1] > k
        return free

    def turn_free_for(self, owner):
        """``turn_free(node, k)``: whether ``owner`` may turn in place at ``node`` during step ``k``.

        Nobody else turns at the node or one cell from it, no manoeuvre near it
        forbids turns then, and no structure is within reach of the disc.
        """
        size = self.size
        turning, offturn, noturn, adjacent = self.turning.get, self.offturn.get, self.noturn.get, self.adjacent

        def turn_free(node: int, k: int) -> bool:
            s = noturn(node)
            if s is not None and s <= k:
                return False
            key = k * size + node
            v = offturn(key)
            if v is not None and owner not in v:
                return False
            v = turning(key)
            if v is not None and owner not in v:
                return False
            for m in adjacent[node]:
                v = turning(k * size + m)
                if v is not None and owner not in v:
                    return False
            return True
        return turn_free

    def hold_turn(self, node: int, k0: int, k1: int, owners: tuple):
        """``owners`` turn in place at ``node`` during steps ``[k0, k1)``."""
        for k in range(k0, k1):
            key = k * self.size + node
            v = self.turning.get(key)
            self.turning[key] = owners if v is None else tuple(dict.fromkeys(v + owners))
            if v is None:
                self._count_near(k, node, 1)
        if k1 > k0 and self.last_turn.get(node, -1) < k1 - 1:
            self.last_turn[node] = k1 - 1

    def release_turn(self, node: int, k0: int, k1: int, owner):
        """Undo ``owner``'s :meth:`hold_turn`."""
        for k in range(k0, k1):
            key = k * self.size + node
            v = self.turning.get(key)
            if v is not None:
                rest = tuple(o for o in v if o != owner)
                if rest:
                    self.turning[key] = rest
                else:
                    del self.turning[key]
                    self._count_near(k, node, -1)

    def _count_near(self, k: int, node: int, change: int):
        """Keep :attr:`turn_near` when ``node`` gains (+1) or loses (-1) its turning owners at step ``k``."""
        near = self.turn_near
        for m in (node, *self.adjacent[node]):
            key = k * self.size + m
            c = near.get(key, 0) + change
            if c:
                near[key] = c
            else:
                del near[key]

    def turn_clash(self, node: int, k0: int, k1: int, owners) -> int | None:
        """First step in ``[k0, k1)`` at which somebody but ``owners`` turns at ``node`` (a manoeuvre's
        no-turn node), else ``None``."""
        return self._taken(self.turning, node, k0, k1, owners)

    def forbid_turns(self, node: int, k0: int, k1: int, owners: tuple):
        """Nobody but ``owners`` may turn at ``node`` during steps ``[k0, k1)`` (a manoeuvre passes near)."""
        for k in range(k0, k1):
            key = k * self.size + node
            v = self.offturn.get(key)
            self.offturn[key] = owners if v is None else tuple(dict.fromkeys(v + owners))

    def never_turned(self, node: int, k: int, owners=()) -> bool:
        """Nobody but ``owners`` turns at ``node`` at step ``k`` or later."""
        return self._taken(self.turning, node, k, self.last_turn.get(node, -1) + 1, owners) is None

    def add_walls(self, edges, since: int):
        """From step ``since`` on nobody drives along ``edges`` (pairs u < v: a docked square is in reach)."""
        log = self._wall_log
        for e in edges:
            if self.walls.get(e, math.inf) > since:
                self.walls[e] = since
                log.add((*e, since))

    def walled_at(self, k: int) -> np.ndarray:
        """The edges walled off at step ``k``: an int array of shape (n, 2), each row a pair u < v (a pair may
        repeat)."""
        return self._wall_log.at(k)

    def structure_at(self, k: int) -> np.ndarray:
        """The nodes held for ever from step ``k`` or before (int array; a node may repeat)."""
        return self._structure_log.at(k)[:, 0]

    def never_crossed(self, edge, k: int, owners=()) -> bool:
        """Nobody but ``owners`` drives along ``edge`` (holds both its nodes in one step) at step ``k`` or later."""
        u, v = edge
        size = self.size
        for kk in range(k, min(self.last.get(u, -1), self.last.get(v, -1)) + 1):
            a, b = self.busy.get(kk * size + u), self.busy.get(kk * size + v)
            if a is not None and b is not None and any(o in b and o not in owners for o in a):
                return False
        return True

    def add_noturn(self, nodes, since: int):
        """From step ``since`` on nobody turns at ``nodes`` (a docked module's square is within reach)."""
        for n in nodes:
            if self.noturn.get(n, math.inf) > since:
                self.noturn[n] = since

    def _taken(self, table: dict, node: int, k0: int, k1: int, owners) -> int | None:
        """First step in ``[k0, k1)`` at which somebody but ``owners`` holds ``node`` in ``table``."""
        size, get = self.size, table.get
        for key in range(k0 * size + node, k1 * size + node, size):
            v = get(key)
            if v is not None:
                for o in owners:
                    if o in v:
                        break
                else:
                    return (key - node) // size
        return None

    def _held_after(self, table: dict, spans: dict, node: int, k: int, owners) -> bool:
        """Whether somebody but ``owners`` holds ``node`` in ``table`` at step ``k`` or later (:meth:`_taken`
        over the steps of the node's spans only, not every step up to its last)."""
        taken = self._taken
        for k0, k1 in spans.get(node, ()):
            if k1 > k and taken(table, node, max(k0, k), k1, owners) is not None:
                return True
        return False

    def first_clash(self, nodes, k0: int, k1: int, owners, turns: bool = False) -> int | None:
        """:meth:`clash` (with ``turns``, :meth:`turn_clash`) of each of ``nodes`` in turn: the step of the
        first that clashes, else ``None``."""
        taken, grid_nodes = self._taken, self.nodes
        for node in nodes:
            table = self.turning if turns else self.busy if node < grid_nodes else self.offgrid
            k = taken(table, node, k0, k1, owners)
            if k is not None:
                return k
        return None

    def open(self, node: int, k0: int, k1: int, owners) -> bool:
        """No busy, off-grid or idle holder but ``owners`` on ``node`` in steps ``[k0, k1)`` (structure ignored)."""
        if self._taken(self.busy, node, k0, k1, owners) is not None \
                or self._taken(self.offgrid, node, k0, k1, owners) is not None:
            return False
        d = self.idle.get(node)
        return d is None or d[0] in owners or d[1] >= k1

    def opens(self, node: int, k0: int, k1: int, owners) -> int:
        """Earliest step ``k`` in ``[k0, k1]`` from which ``node`` is :meth:`open` till ``k1``."""
        size = self.size
        for k in range(k1 - 1, k0 - 1, -1):
            for table in (self.busy, self.offgrid):
                v = table.get(k * size + node)
                if v is not None and not any(o in v for o in owners):
                    return k + 1
        return k0

    def clash(self, node: int, k0: int, k1: int, owners) -> int | None:
        """First step in ``[k0, k1)`` at which a manoeuvre of ``owners`` may not hold ``node``.

        A grid node clashes with modules on the grid; a virtual node with the
        other manoeuvre it stands for.
        """
        return self._taken(self.busy if node < self.nodes else self.offgrid, node, k0, k1, owners)

    def hold(self, node: int, k0: int, k1: int, owners: tuple, offgrid: bool = False):
        """``owners`` hold ``node`` during steps ``[k0, k1)`` (on the grid, or by a manoeuvre off it)."""
        size = self.size
        table = self.offgrid if offgrid else self.busy
        get = table.get
        for key in range(k0 * size + node, k1 * size + node, size):
            v = get(key)
            table[key] = owners if v is None else tuple(dict.fromkeys(v + owners))
        if k1 > k0:
            if not offgrid and self.last.get(node, -1) < k1 - 1:
                self.last[node] = k1 - 1
            spans = (self.spans_off if offgrid else self.spans).setdefault(node, [])
            if spans and spans[-1][0] <= k0 <= spans[-1][1]:
                if k1 > spans[-1][1]:
                    spans[-1] = (spans[-1][0], k1)
            else:
                spans.append((k0, k1))

    def release(self, node: int, k0: int, k1: int, owner):
        """Undo ``owner``'s grid hold of ``node`` in steps ``[k0, k1)``."""
        size, busy = self.size, self.busy
        for key in range(k0 * size + node, k1 * size + node, size):
            v = busy.get(key)
            if v is not None:
                rest = tuple(o for o in v if o != owner)
                if rest:
                    busy[key] = rest
                else:
                    del busy[key]

    def forever_free(self, node: int, k: int, owners=(), offgrid: bool = False) -> bool:
        """Nobody but ``owners`` holds ``node`` on the grid at step ``k`` or later (busy or idle; with
        ``offgrid``, no manoeuvre of others either)."""
        if self._held_after(self.busy, self.spans, node, k, owners) \
                or offgrid and self._held_after(self.offgrid, self.spans_off, node, k, owners):
            return False
        d = self.idle.get(node)
        return d is None or d[0] in owners

    def set_idle(self, owner, node: int, since: int):
        self.idle[node] = (owner, since)
        self.idle_at[owner] = node

    def clear_idle(self, owner, until: int) -> tuple | None:
        """End ``owner``'s idle stand at step ``until`` (it held its node busy till then); return (node, since)."""
        node = self.idle_at.pop(owner, None)
        if node is None:
            return None
        _, since = self.idle.pop(node)
        self.hold(node, since, until, (owner,))
        return node, since

    def reach(self, grid: Grid, start: int, k: int, owner):
        """Nodes a module ``owner`` at ``start`` may ever drive to from step ``k`` on, nearest first.

        Only what blocks it for good is kept out: structure in place at ``k``,
        others standing idle since ``k`` or before, walls up at ``k`` (all stay
        so).  Held steps, turns and headings are ignored, so this is a superset
        of the nodes :func:`search` from step ``k`` can enter: a goal it never
        yields is one that search cannot reach (:func:`walled_in`).
        """
        structure, idle = self.structure.get, self.idle.get

        def passable(v):
            d = idle(v)
            return structure(v, math.inf) > k and (d is None or d[0] == owner or d[1] > k)

        return (v for v, _ in breadth_first(grid, start, passable, self.walls, at=k))

    def add_structure(self, nodes, since: int):
        log = self._structure_log
        for n in nodes:
            if self.structure.get(n, math.inf) > since:
                self.structure[n] = since
                log.add((n, since))


def walled_in(nodes, goal: int, budget: int) -> bool:
    """Whether ``nodes`` (:meth:`Reservations.reach`, read lazily) run out within ``budget`` nodes without
    ``goal``: proof that ``goal`` cannot be reached.  False also when the budget runs out first, so the
    test costs at most ``budget`` steps of a breadth-first search, less than the A* search it may save."""
    for i, v in enumerate(nodes):
        if v == goal or i >= budget:
            return False
    return True


class _SinceLog:
    """Rows ``(*item, since)`` added in order, read back as an int array of the items with ``since <= k``
    (:meth:`Reservations.walled_at`, :meth:`Reservations.structure_at`: the distance fields' inputs without
    a pass over every wall and structure node in Python)."""

    def __init__(self, width: int):
        self.pending: list = []  # rows added since the last read
        self.array = np.zeros((0, width), dtype=np.int64)

    def add(self, row: tuple):
        self.pending.append(row)

    def at(self, k: int) -> np.ndarray:
        if self.pending:
            self.array = np.vstack([self.array, np.array(self.pending, dtype=np.int64)])
            self.pending = []
        return self.array[self.array[:, -1] <= k, :-1]


def search(res: Reservations, grid: Grid, owner, node: int, axis: int, k0: int, goal: int, accept,
           turn_steps: int, max_expansions: int = 20000, horizon: int | None = None, earliest: int = 0,
           field=None, weight: float = 1.0):
    """Earliest timed grid path from ``(node, axis)`` at step ``k0`` to ``goal`` (A*, Silver 2005).

    Parameters
    ----------
    goal : int or set of int
        The node to reach, or nodes any of which will do (then ``field`` is
        required and guides the search).
    accept : callable
        ``accept(k)`` (``accept(k, node)`` for a set of goals): whether
        arriving at the goal at step ``k`` will do (for instance: it can wait
        there until its manoeuvre starts).
    turn_steps : int
        Steps of a quarter turn in place.
    earliest : int
        A step before which no arrival is accepted: the heuristic counts the
        wait for it, so the search does not explore every way to wait.
    field : list of int, optional
        A :func:`distance_field` to ``goal`` around obstacles that stay: a
        sharper heuristic than the Manhattan distance, and nodes it cannot
        reach are not entered.
    weight : float
        Weighted A* (Pohl 1970): priority ``k + weight * h``.  Above 1 the
        search expands far fewer states and the arrival may be up to
        ``weight`` times the earliest.

    Returns
    -------
    list of (k, node, axis) or None
        The states from ``k0`` to the arrival, one per move (a wait is a move);
        ``None`` if none is found within ``max_expansions`` expansions.

    Notes
    -----
    The tests of :meth:`Reservations.free_for` and :meth:`Reservations.turn_free_for` are written out in the
    loop (the same tests on the same tables, as membership tests since most keys are absent; pure, so their
    order does not matter); a successor already reached is skipped before they are made; the heuristic of a
    ``(node, axis)`` is computed once per search; the heap holds ints that order as the tuples
    ``(k + weight * h, h, push count)`` (exactly: the priority is scaled by the denominator of ``weight``;
    ``h >= -1``, as a :func:`distance_field` gives).  The expansions, and so the path returned, are those of
    the plain A* with these tests.
    """
    nj, size, rsize = grid.nj, grid.size, res.size
    # the tables themselves: ``key in table`` is cheaper than ``table.get(key)`` where most keys are absent
    busy, offgrid, structure, idle = res.busy, res.offgrid, res.structure, res.idle
    turning, offturn, noturn, adjacent = res.turning, res.offturn, res.noturn, res.adjacent
    turn_near, walls = res.turn_near, res.walls
    free = res.free_for(owner)  # for the further steps of a turn (turn_steps > 1)
    single = isinstance(goal, int)
    gi, gj = divmod(goal, nj) if single else (None, None)
    dist = {}  # a * size + node -> steps to the goal (the heuristic h but for the wait for ``earliest``)

    def dist_to(n, a):
        if not single:
            d = field[n]
        else:
            ci, cj = divmod(n, nj)
            di, dj = abs(ci - gi), abs(cj - gj)
            d = di + dj + turn_steps if (di and (dj or a == 1)) or (dj and a == 0) else di + dj
            if field is not None and field[n] > d:
                d = field[n]
        dist[a * size + n] = d
        return d

    h0 = dist_to(node, axis)
    if k0 + h0 < earliest:
        h0 = earliest - k0
    limit = k0 + (horizon if horizon is not None else 6 * h0 + 400)
    # a state (node, axis, step) is the int (2 * step + axis) * size + node: cheaper to hash than a tuple
    start = (2 * k0 + axis) * size + node
    # heap entries: priority k * q + p * h (weight = p / q), h + 1 and the push count, in bits from 64, 32, 0 up
    p, q = float(weight).as_integer_ratio()
    heap = [((k0 * q + p * h0) << 64) | ((h0 + 1) << 32)]
    states = [start]  # by push count
    parent = {start: None}
    count = 0
    expansions = 0
    pop, push, along = heapq.heappop, heapq.heappush, grid.along
    turn_wait = range(1, turn_steps)  # steps of a turn after the first, when the node must stay free too
    turn_all = range(turn_steps)  # and every step of it clear of other turns and of structure near the disc
    while heap:
        state = states[pop(heap) & 0xFFFFFFFF]  # the state pushed count-th
        ka, n = divmod(state, size)
        k, a = ka >> 1, ka & 1
        if (n == goal and accept(k)) if single else (n in goal and accept(k, n)):
            path = []
            while state is not None:
                ka, n = divmod(state, size)
                path.append((ka >> 1, n, ka & 1))
                state = parent[state]
            return path[::-1]
        expansions += 1
        if expansions > max_expansions:
            return None
        if k >= limit:
            continue
        kr = k * rsize
        # free(n, k): no other module on the grid or manoeuvre holds the node, no structure, nobody idle there
        v = kr + n
        if v in busy and owner not in busy[v] or v in offgrid and owner not in offgrid[v] \
                or n in structure and structure[n] <= k:
            continue
        if n in idle:
            v = idle[n]
            if v[0] != owner and v[1] <= k:
                continue
        k1 = k + 1
        base = (2 * k1 + a) * size
        # successors, pushed in this order (it breaks ties): wait, drive along the axis, turn
        st = base + n
        if st not in parent:
            parent[st] = state
            hs = dist.get(a * size + n)
            if hs is None:
                hs = dist_to(n, a)
            if k1 + hs < earliest:
                hs = earliest - k1
            count += 1
            states.append(st)
            push(heap, ((k1 * q + p * hs) << 64) | ((hs + 1) << 32) | count)
        for m in along[a][n]:  # drive to a neighbour along the axis: free(m, k), not walled off, reachable
            if m is None or base + m in parent or (field is not None and field[m] < 0):
                continue
            v = kr + m
            if v in busy and owner not in busy[v] or v in offgrid and owner not in offgrid[v] \
                    or m in structure and structure[m] <= k:
                continue
            if m in idle:
                v = idle[m]
                if v[0] != owner and v[1] <= k:
                    continue
            v = (n, m) if n < m else (m, n)
            if v in walls and walls[v] <= k:
                continue
            st = base + m
            parent[st] = state
            hs = dist.get(a * size + m)
            if hs is None:
                hs = dist_to(m, a)
            if k1 + hs < earliest:
                hs = earliest - k1
            count += 1
            states.append(st)
            push(heap, ((k1 * q + p * hs) << 64) | ((hs + 1) << 32) | count)
        kt = k + turn_steps
        st = (2 * kt + 1 - a) * size + n
        if st in parent or (turn_steps > 1 and not all(free(n, k + dk) for dk in turn_wait)):
            continue
        # turn_free(n, k + dk) for every step of the turn
        if n in noturn and noturn[n] <= kt - 1:
            continue
        turnable = True
        for dk in turn_all:
            kk = (k + dk) * rsize
            v = kk + n
            if v in offturn and owner not in offturn[v]:
                turnable = False
                break
            if v not in turn_near:  # nobody turns at the node or next to it
                continue
            if v in turning and owner not in turning[v]:
                turnable = False
                break
            for m in adjacent[n]:
                v = kk + m
                if v in turning and owner not in turning[v]:
                    turnable = False
                    break
            if not turnable:
                break
        if turnable:
            parent[st] = state
            hs = dist.get((1 - a) * size + n)
            if hs is None:
                hs = dist_to(n, 1 - a)
            if kt + hs < earliest:
                hs = earliest - kt
            count += 1
            states.append(st)
            push(heap, ((kt * q + p * hs) << 64) | ((hs + 1) << 32) | count)
    return None
