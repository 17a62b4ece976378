"""Module mapping of a reconfiguration between two topologies (Sec. 6.4).

A reconfiguration turns the initial configuration G_i = (V_i, E_i) into the
goal G_g = (V_g, E_g) with the same number of modules.  The ids of G_i are the
physical modules; a *mapping* f: V_i -> V_g is a bijection saying which goal
role each physical module takes.  An initial connection
c = (a, face_a, b, face_b, orientation) is *kept* under f when G_g has a
connection whose two ends are exactly {(f(a), face_a), (f(b), face_b)}
(unordered) and, if both faces are BOTTOM, the same orientation (``None``
equals ``None`` only).  Every initial connection not kept is undocked, every
goal connection not kept is docked (Table 4), so the best f keeps the most
connections; for trees undocks = docks = n - 1 - kept.

Product graph.  Call a pair (u, v), u in V_i, v in V_g, a *node*, and join
(a, p) to (b, q) when an initial connection (a, fa, b, fb) and a goal
connection (p, fa, q, fb) have the same faces (and BOTTOM-BOTTOM
orientation).  Each such *edge* is one connection f keeps if f(a) = p and
f(b) = q; the kept connections of f are the edges among its n nodes.  Since a
face carries at most one connection, the edges at a node leave by distinct
faces, and the connected component of (u, v) is the *anchored overlap* of u
and v: the modules that can stay connected with u once u -> v, found by
following identical face pairs from u in G_i and from v in G_g at once.  When
both topologies are trees a component is a bijection between a subtree of G_i
and one of G_g (a closed walk in a tree backtracks, and so does its mirror),
so taking a whole component keeps all its edges.

Heuristic (:func:`greedy_mapping`).  Repeatedly take the best component
among nodes whose modules are both still unmapped (ties: the one holding the
first node in :func:`~smores_cli.core.model.id_key` order), map it, and split the
components it touched; for trees no component taken later gains an edge to
one taken earlier, since that edge's node was free when the earlier one was
taken and so belonged to it.  Unmatched modules are paired in id order.
"Best" is first the one keeping the most connections; the optimum, though,
is mostly many short pieces (kept = modules covered - pieces), and a large
overlap destroys many other candidates, so the greedy also runs with that
damage weighed in (:data:`GREEDY_DAMPINGS`, :func:`_overlap_pairs`), and the
best of the runs is kept.  Each run is followed by a local search that forces
pieces of anchored overlaps into f (:class:`_LocalSearch`).  How many
connections the best of the runs keeps against the optimum, and how long it
takes, is measured by ``bench/bench_mapping.py`` (``docs/performance.md``).
Everything is array-based or linear in the product graph, about
(n - 1)^2 / 8 edges for random trees.

Exact method (:func:`exact_mapping`).  A 0-1 program solved by HiGHS through
``scipy.optimize.milp``: binary x per node, y per edge,

    max sum y   s.t.  sum_v x[u, v] <= 1,  sum_u x[u, v] <= 1,
                      y[e] <= x[s(e)],  y[e] <= x[t(e)],
                      sum of y over the edges of one connection (of G_i, and of G_g) <= 1.

Only nodes on an edge get an x: a node on no edge keeps nothing, and any
partial matching extends to a bijection (here in id order), so the
assignment rows may be inequalities.  The heuristic runs first; if it
reaches the face-pair bound (for each unordered face pair and orientation,
the smaller of its counts in G_i and G_g) it is optimal outright, otherwise
the program is solved with ``sum y >= greedy + 1``, so that infeasibility
proves the heuristic optimal and HiGHS prunes as if it had that incumbent.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components

from .errors import InputError, PlanningError
from .geometry import FACE_QUARTER, Face
from .model import Topology, sorted_ids

__all__ = [
    "EXACT_LIMIT",
    "GREEDY_DAMPINGS",
    "MAX_PRODUCT_EDGES",
    "Mapping",
    "best_mapping",
    "exact_mapping",
    "face_pair_bound",
    "greedy_mapping",
    "kept_connections",
]

MAX_PRODUCT_EDGES = 2_000_000
"""Edges the product graph of a reconfiguration may have: pairs of an initial and a goal connection with the same
faces.  About (n - 1)^2 / 8 for random trees of n modules (125,000 at 1000), but (n - 1)^2 for two chains of
TOP-BOTTOM connections; the greedy mapping took 0.45 to 1.3 kB of memory an edge (two 1500-module chains:
2,247,001 edges, 1.0 GB, 4.4 s; a generated 2000-module snake with itself: 854,023 edges, 1.2 GB, 2.5 s), so
two 10,000-module chains would need some 45 GB.  Two million (at most about 2.5 GB and 10 s) admits random
trees of 4000 modules and two TOP-BOTTOM chains of 1415."""

EXACT_LIMIT = 70
"""Largest module count :func:`best_mapping` solves exactly.

Chosen with ``bench/bench_mapping.py`` (``docs/performance.md``): about the
largest size at which every random pair measured was proven optimal within
a couple of seconds on a 2-core machine.
"""


@dataclass(frozen=True)
class Mapping:
    """A module mapping f: V_i -> V_g of a reconfiguration (Sec. 6.4).

    Attributes
    ----------
    f : dict
        ``initial id -> goal id``, a bijection, in G_i's module file order.
    kept : tuple of Connection
        The initial connections kept under f, in G_i's connection file order;
        the others are undocked.
    exact : bool
        True when f is proven to keep the most connections.
    """

    f: dict
    kept: tuple
    exact: bool

    @property
    def inverse(self) -> dict:
        """f^{-1}: ``goal id -> initial id``, the mapping of the docking phase (Sec. 6.4)."""
        return {v: u for u, v in self.f.items()}


def _check_sizes(initial: Topology, goal: Topology) -> None:
    """The same modules in both: as many, and as wide (the goal's poses are laid out with its width)."""
    if len(initial.modules) != len(goal.modules):
        raise InputError(f"the initial topology has {len(initial.modules)} modules and the goal "
                         f"{len(goal.modules)}", field="modules",
                         expected="the same number of modules in both")
    if initial.module_width != goal.module_width:
        raise InputError(f"the initial topology's modules are {initial.module_width:g} m wide and the goal's "
                         f"{goal.module_width:g} m", field="module_width", subject="topology",
                         expected="the same module_width in both: one set of modules reconfigures")


def _orientation_key(c):
    """What must agree besides the faces: the orientation of a BOTTOM-BOTTOM connection."""
    return c.orientation if c.face_a is Face.BOTTOM and c.face_b is Face.BOTTOM else None


def _kept_one(c, f, ends) -> bool:
    match = ends.get((f[c.a], c.face_a))
    if match is None:
        return False
    other = match.b if (match.a, match.face_a) == (f[c.a], c.face_a) else match.a
    return (other, match.face_of(other)) == (f[c.b], c.face_b) and _orientation_key(match) == _orientation_key(c)


def _ends(topology: Topology) -> dict:
    """``(module, face) -> connection`` of a topology."""
    ends = {}
    for c in topology.connections:
        ends[(c.a, c.face_a)] = c
        ends[(c.b, c.face_b)] = c
    return ends


def kept_connections(initial: Topology, goal: Topology, f: dict) -> tuple:
    """The initial connections kept under f (Sec. 6.4).

    Parameters
    ----------
    initial, goal : Topology
        G_i and G_g, with the same number of modules.
    f : dict
        ``initial id -> goal id``, a bijection V_i -> V_g.

    Returns
    -------
    tuple of Connection
        Those c = (a, fa, b, fb, o) of G_i, in file order, for which G_g has a
        connection with ends {(f(a), fa), (f(b), fb)} and, if fa = fb = BOTTOM,
        orientation o.

    Raises
    ------
    InputError
        If the module counts differ (field ``modules``) or f is not a
        bijection V_i -> V_g (field ``f``).
    """
    _check_sizes(initial, goal)
    if set(f) != set(initial.modules) or set(f.values()) != set(goal.modules) or len(set(f.values())) != len(f):
        raise InputError("the mapping is not a bijection from the initial modules to the goal modules",
                         field="f", expected="every initial id mapped to a distinct goal id")
    ends = _ends(goal)
    return tuple(c for c in initial.connections if _kept_one(c, f, ends))


def _pair_type(c):
    return tuple(sorted((FACE_QUARTER[c.face_a], FACE_QUARTER[c.face_b]))), _orientation_key(c)


def face_pair_bound(initial: Topology, goal: Topology) -> int:
    """An upper bound on the connections any mapping keeps.

    A kept connection has the same unordered face pair (and BOTTOM-BOTTOM
    orientation) in G_i and G_g, so at most ``sum over pairs of
    min(count in E_i, count in E_g)`` are kept.
    """
    counts = {}
    for side, topology in enumerate((initial, goal)):
        for c in topology.connections:
            counts.setdefault(_pair_type(c), [0, 0])[side] += 1
    return sum(min(k) for k in counts.values())


class _Slices:
    """A list of lists stored flat: ``self[k]`` is ``flat[starts[k]:starts[k + 1]]`` as a list."""

    def __init__(self, flat: np.ndarray, starts: np.ndarray):
        self.flat, self.starts = flat.tolist(), starts.tolist()

    def __len__(self) -> int:
        return len(self.starts) - 1

    def __getitem__(self, k: int) -> list:
        return self.flat[self.starts[k]:self.starts[k + 1]]


class _Product:
    """The product graph of G_i and G_g (module docstring), over indices in id order.

    Attributes: ``n``; ``ids_i``, ``ids_g`` (sorted ids); ``nu``, ``nv``
    (module indices of each node, nodes sorted by (nu, nv)); ``src``, ``dst``
    (node indices of each edge); ``conn_i``, ``conn_g`` (connection index of
    each edge in G_i's and G_g's file order).
    """

    def __init__(self, initial: Topology, goal: Topology):
        self.ids_i, self.ids_g = sorted_ids(initial.modules), sorted_ids(goal.modules)
        n = self.n = len(self.ids_i)
        pos_i = {m: k for k, m in enumerate(self.ids_i)}
        pos_g = {m: k for k, m in enumerate(self.ids_g)}
        goal_by_key = {}
        for k, c in enumerate(goal.connections):
            o = _orientation_key(c)
            p, q = pos_g[c.a], pos_g[c.b]
            goal_by_key.setdefault((c.face_a, c.face_b, o), []).append((p, q, k))
            goal_by_key.setdefault((c.face_b, c.face_a, o), []).append((q, p, k))
        init_by_key = {}
        for k, c in enumerate(initial.connections):
            init_by_key.setdefault((c.face_a, c.face_b, _orientation_key(c)), []).append((pos_i[c.a], pos_i[c.b], k))
        edges = sum(len(rows) * len(goal_by_key.get(key, ())) for key, rows in init_by_key.items())
        if edges > MAX_PRODUCT_EDGES:  # refused before anything of that size is allocated
            raise InputError(f"the initial and goal topologies make {edges} pairs of an initial and a goal "
                             f"connection with the same faces (the mapping's product graph), more than "
                             f"{MAX_PRODUCT_EDGES}", field="connections", subject="topology",
                             expected=f"at most {MAX_PRODUCT_EDGES} such pairs (docs/formats.md, Limits): fewer "
                                      "modules, or faces more varied than one chain of TOP-BOTTOM connections")
        parts = []
        for key, rows in init_by_key.items():
            other = goal_by_key.get(key)
            if not other:
                continue
            a, b, ki = (np.array(col, dtype=np.int64) for col in zip(*rows))
            p, q, kg = (np.array(col, dtype=np.int64) for col in zip(*other))
            m = len(other)
            a, b, ki = np.repeat(a, m), np.repeat(b, m), np.repeat(ki, m)
            r = len(rows)
            p, q, kg = np.tile(p, r), np.tile(q, r), np.tile(kg, r)
            parts.append((a * n + p, b * n + q, ki, kg))
        if parts:
            s_code, t_code, self.conn_i, self.conn_g = (np.concatenate(col) for col in zip(*parts))
        else:
            s_code = t_code = self.conn_i = self.conn_g = np.zeros(0, dtype=np.int64)
        self.codes, inverse = np.unique(np.concatenate([s_code, t_code]), return_inverse=True)
        self.nu, self.nv = self.codes // max(n, 1), self.codes % max(n, 1)
        self.src, self.dst = inverse[:len(s_code)], inverse[len(s_code):]
        k = len(self.codes)
        rows, cols = np.concatenate([self.src, self.dst]), np.concatenate([self.dst, self.src])
        csr = csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(k, k))
        self.degree = np.diff(csr.indptr)
        self.adj = _Slices(csr.indices, csr.indptr)
        """``adj[x]``: neighbours of node x, ascending."""
        count, labels = connected_components(csr, directed=False) if k else (0, np.zeros(0, dtype=np.int32))
        self.labels = labels.astype(np.int64)
        order = np.argsort(self.labels, kind="stable")
        starts = np.searchsorted(self.labels[order], np.arange(count + 1))
        self.components = _Slices(order, starts)
        self.component_first = order[starts[:-1]]
        """``components[c]``: nodes of the c-th connected component, ascending."""
        self.component_edges = np.bincount(self.labels[self.src], minlength=count)

    @property
    def nodes(self) -> int:
        return len(self.codes)

    def complete(self, pairs) -> dict:
        """Extend a partial matching of index pairs to f (ids), the rest paired in id order."""
        f = dict(pairs)
        rest_v = iter(sorted(set(range(self.n)) - set(f.values())))
        for u in range(self.n):
            if u not in f:
                f[u] = next(rest_v)
        return f


def _pieces(adj: list, nodes: list):
    """Connected components of the subgraph of ``adj`` (lists of neighbours) induced by ``nodes``.

    Returns (edge count, node list) per component.
    """
    inside = set(nodes)
    seen, out = set(), []
    for x in nodes:
        if x in seen:
            continue
        seen.add(x)
        piece, todo, ends = [x], [x], 0
        while todo:
            s = todo.pop()
            for t in adj[s]:
                if t in inside:
                    ends += 1
                    if t not in seen:
                        seen.add(t)
                        piece.append(t)
                        todo.append(t)
        out.append((ends // 2, piece))
    return out


def _injective(adj: list, nu: list, nv: list, comp: list) -> list:
    """A connected injective part of a component from its first node (only needed when G_i or G_g has loops)."""
    inside = set(comp)
    first = min(comp)
    taken, seen_u, seen_v = [first], {nu[first]}, {nv[first]}
    todo, visited = [first], {first}
    while todo:
        s = todo.pop(0)
        for t in adj[s]:
            if t in inside and t not in visited:
                visited.add(t)
                if nu[t] not in seen_u and nv[t] not in seen_v:
                    seen_u.add(nu[t])
                    seen_v.add(nv[t])
                    taken.append(t)
                    todo.append(t)
    return taken


_REFRESH = 2000


def _overlap_pairs(prod: _Product, damping: float = 0.0) -> list:
    """Greedy anchored overlaps: index pairs (u, v), the best-scored component first (ties: first node).

    A component (or the part of one still free) with e edges scores
    ``e / (1 + damping * d / n)``, d being the edges of the product graph at
    the other nodes of its modules, which taking it destroys (counted in the
    whole product graph); ``damping = 0`` takes the one that keeps the most
    connections.  Scores are recomputed when a component is reached and
    found to have lost nodes.
    """
    adj, n = prod.adj, prod.n
    nu, nv = prod.nu.tolist(), prod.nv.tolist()
    edges = prod.component_edges.astype(float)
    if damping:
        deg = prod.degree.astype(float)
        lost = (np.bincount(prod.nu, weights=deg, minlength=n)[prod.nu]
                + np.bincount(prod.nv, weights=deg, minlength=n)[prod.nv] - 2 * deg) * (damping / max(n, 1))
        scores = edges / (1.0 + np.bincount(prod.labels, weights=lost, minlength=len(edges)))
        lost = lost.tolist()

        def score(e, comp):
            return e / (1.0 + sum(lost[x] for x in comp))
    else:
        scores = edges

        def score(e, comp):
            return float(e)

    # the components in score order, merged with a heap of the parts of those that lost nodes; every
    # _REFRESH steps the components left with fewer than two free nodes are dropped from the stream at once
    firsts = prod.component_first
    stream = np.lexsort((firsts, -scores))
    keys = list(zip((-scores).tolist(), firsts.tolist()))
    labels = prod.labels
    heap, parts = [], []
    used_u, used_v = [False] * n, [False] * n
    used_u_np, used_v_np = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    pairs, order, i, steps = [], stream.tolist(), 0, 0
    while i < len(order) or heap:
        steps += 1
        if steps % _REFRESH == 0 and i < len(order):
            free_nodes = ~(used_u_np[prod.nu] | used_v_np[prod.nv])
            alive = np.bincount(labels, weights=free_nodes, minlength=len(keys)) >= 2
            rest = stream[i:]
            stream = rest[alive[rest]]
            order, i = stream.tolist(), 0
            if not order:
                continue
        if heap and (i == len(order) or heap[0][:2] < keys[order[i]]):
            _, _, k = heapq.heappop(heap)
            comp, injective = parts[k]
            parts[k] = None
        else:
            comp, injective = prod.components[order[i]], False
            i += 1
        free = [x for x in comp if not (used_u[nu[x]] or used_v[nv[x]])]
        if len(free) < len(comp):
            if len(free) > 1:
                for e, piece in _pieces(adj, free):
                    if e:
                        heapq.heappush(heap, (-score(e, piece), min(piece), len(parts)))
                        parts.append((piece, injective))
            continue
        if not injective and (len({nu[x] for x in comp}) < len(comp) or len({nv[x] for x in comp}) < len(comp)):
            piece = _injective(adj, nu, nv, comp)
            inside = set(piece)
            edges = sum(t in inside for x in piece for t in adj[x]) // 2
            rest = _pieces(adj, [x for x in comp if x not in inside])
            for e, part, injective in [(edges, piece, True)] + [(e, part, False) for e, part in rest]:
                if e:
                    heapq.heappush(heap, (-score(e, part), min(part), len(parts)))
                    parts.append((part, injective))
            continue
        for x in comp:
            used_u[nu[x]] = used_v[nv[x]] = used_u_np[nu[x]] = used_v_np[nv[x]] = True
            pairs.append((nu[x], nv[x]))
    return pairs


class _LocalSearch:
    """Local improvement of f (indices): re-anchor pieces of anchored overlaps while that keeps more.

    A move forces a connected set Q of nodes (u, v) into f, u -> v, the
    module that had v taking u's old role (a sequence of swaps), and is kept
    if it keeps more connections.  A node not in f costs the connections kept
    now at u and at the module playing v; the moves tried are the connected
    pieces, in each component holding a node of cost 0 not in f, of the nodes
    of cost at most 1.
    """

    def __init__(self, initial: Topology, goal: Topology, prod: _Product):
        pos_i = {m: k for k, m in enumerate(prod.ids_i)}
        pos_g = {m: k for k, m in enumerate(prod.ids_g)}
        self.prod = prod
        self.conns = [(pos_i[c.a], FACE_QUARTER[c.face_a], pos_i[c.b], FACE_QUARTER[c.face_b], _orientation_key(c))
                      for c in initial.connections]
        self.of_module = [[] for _ in range(prod.n)]
        for k, (a, _, b, _, _) in enumerate(self.conns):
            self.of_module[a].append(k)
            if b != a:
                self.of_module[b].append(k)
        self.end = {}  # goal end (v, face) -> (other module, other face, orientation key)
        for c in goal.connections:
            p, q, o = pos_g[c.a], pos_g[c.b], _orientation_key(c)
            self.end[(p, FACE_QUARTER[c.face_a])] = (q, FACE_QUARTER[c.face_b], o)
            self.end[(q, FACE_QUARTER[c.face_b])] = (p, FACE_QUARTER[c.face_a], o)
        self.nu, self.nv = prod.nu.tolist(), prod.nv.tolist()

    def kept(self, k, f) -> bool:
        a, fa, b, fb, o = self.conns[k]
        return self.end.get((f[a], fa)) == (f[b], fb, o)

    def count(self, f) -> int:
        return sum(self.kept(k, f) for k in range(len(self.conns)))

    def _try(self, pairs, f, inv) -> bool:
        """Apply the move forcing ``pairs``; keep it if it keeps more connections."""
        undo, touched = [], set()
        for u, v in pairs:
            u2 = inv[v]
            if u2 == u:
                continue
            undo.append((u, u2))
            touched.update(self.of_module[u])
            touched.update(self.of_module[u2])
            f[u], f[u2] = v, f[u]
            inv[f[u]], inv[f[u2]] = u, u2
        if not undo:
            return False
        after = sum(self.kept(k, f) for k in touched)
        for u, u2 in reversed(undo):
            f[u], f[u2] = f[u2], f[u]
            inv[f[u]], inv[f[u2]] = u, u2
        if after <= sum(self.kept(k, f) for k in touched):
            return False
        for u, v in pairs:
            u2 = inv[v]
            f[u], f[u2] = v, f[u]
            inv[f[u]], inv[f[u2]] = u, u2
        return True

    def improve(self, f: list, max_passes: int = 10) -> list:
        prod, n = self.prod, self.prod.n
        if prod.nodes == 0:
            return f
        nu_a, nv_a = prod.nu, prod.nv
        labels = prod.labels
        for _ in range(max_passes):
            fa = np.array(f)
            inv = np.empty(n, dtype=np.int64)
            inv[fa] = np.arange(n)
            kd = np.zeros(n, dtype=np.int64)
            for k in range(len(self.conns)):
                if self.kept(k, f):
                    kd[self.conns[k][0]] += 1
                    kd[self.conns[k][2]] += 1
            inside = fa[nu_a] == nv_a
            cost = np.where(inside, 0, kd[nu_a] + kd[inv[nv_a]])
            seeds = np.unique(labels[(cost == 0) & ~inside]).tolist()
            cost, inv = cost.tolist(), inv.tolist()
            better = False
            for c in seeds:
                cheap = [x for x in prod.components[c] if cost[x] <= 1]
                for e, piece in _pieces(prod.adj, cheap):
                    if e and any(cost[x] == 0 and f[self.nu[x]] != self.nv[x] for x in piece) and \
                            self._try([(self.nu[x], self.nv[x]) for x in sorted(piece)], f, inv):
                        better = True
            if not better:
                break
        return f


def _result(initial: Topology, goal: Topology, prod: _Product, f_index: dict, exact: bool) -> Mapping:
    by_id = {prod.ids_i[u]: prod.ids_g[v] for u, v in f_index.items()}
    f = {m: by_id[m] for m in initial.modules}
    return Mapping(f=f, kept=kept_connections(initial, goal, f), exact=exact)


GREEDY_DAMPINGS = (0.0, 1.0, 3.0, 10.0)
"""Scoring rules of the greedy runs (:func:`_overlap_pairs`); the best result is kept."""


def _greedy(initial: Topology, goal: Topology, prod: _Product) -> dict:
    search = _LocalSearch(initial, goal, prod)
    best, best_kept = None, -1
    for damping in GREEDY_DAMPINGS:
        f_index = prod.complete(_overlap_pairs(prod, damping))
        f = search.improve([f_index[u] for u in range(prod.n)])
        kept = search.count(f)
        if kept > best_kept:
            best, best_kept = f, kept
    return dict(enumerate(best))


def greedy_mapping(initial: Topology, goal: Topology) -> Mapping:
    """The anchored-overlap heuristic (module docstring): deterministic (timed by ``bench/bench_mapping.py``).

    The greedy runs once per rule of :data:`GREEDY_DAMPINGS`, each followed by
    the local search; the first run keeping the most connections wins.

    Parameters
    ----------
    initial, goal : Topology
        G_i and G_g, with the same number of modules.

    Returns
    -------
    Mapping
        ``exact`` is True only when the face-pair bound (:func:`face_pair_bound`)
        proves it optimal.

    Raises
    ------
    InputError
        If the module counts differ (field ``modules``).
    """
    _check_sizes(initial, goal)
    prod = _Product(initial, goal)
    mapping = _result(initial, goal, prod, _greedy(initial, goal, prod), False)
    if len(mapping.kept) == face_pair_bound(initial, goal):
        return Mapping(mapping.f, mapping.kept, True)
    return mapping


def _milp(prod: _Product, n_conn_i: int, n_conn_g: int, at_least: int, time_limit: float):
    """Solve the 0-1 program with ``sum y >= at_least``: (status, index pairs or None)."""
    k, m, n = prod.nodes, len(prod.src), prod.n
    e = np.arange(m)
    blocks = [  # (rows, cols, values, row count, upper bound)
        (prod.nu, np.arange(k), np.ones(k), n, 1.0),
        (prod.nv, np.arange(k), np.ones(k), n, 1.0),
        (np.concatenate([e, e]), np.concatenate([k + e, prod.src]), np.concatenate([np.ones(m), -np.ones(m)]), m, 0.0),
        (np.concatenate([e, e]), np.concatenate([k + e, prod.dst]), np.concatenate([np.ones(m), -np.ones(m)]), m, 0.0),
        (prod.conn_i, k + e, np.ones(m), n_conn_i, 1.0),
        (prod.conn_g, k + e, np.ones(m), n_conn_g, 1.0),
        (np.zeros(m, dtype=np.int64), k + e, np.ones(m), 1, np.inf),
    ]
    rows, cols, vals, lower, upper, offset = [], [], [], [], [], 0
    for r, c, v, count, ub in blocks:
        rows.append(r + offset)
        cols.append(c)
        vals.append(v)
        lower.append(np.full(count, -np.inf))
        upper.append(np.full(count, ub))
        offset += count
    lower[-1][:] = at_least
    a = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(offset, k + m)).tocsr()
    cost = np.concatenate([np.zeros(k), -np.ones(m)])
    res = milp(cost, constraints=LinearConstraint(a, np.concatenate(lower), np.concatenate(upper)),
               integrality=np.ones(k + m), bounds=Bounds(0, 1),
               options={"time_limit": float(time_limit), "mip_rel_gap": 0.5 / max(m, 1)})
    if res.status != 0 or res.x is None:
        return res.status, None
    bound = getattr(res, "mip_dual_bound", None)
    if bound is not None and np.isfinite(bound) and -bound >= -res.fun + 1 - 1e-6:
        return 1, None  # stopped on the relative gap with room for one more connection: not proven
    chosen = np.flatnonzero(res.x[:k] > 0.5)
    return 0, list(zip(prod.nu[chosen].tolist(), prod.nv[chosen].tolist()))


def exact_mapping(initial: Topology, goal: Topology, time_limit: float = 10.0) -> Mapping:
    """A mapping proven to keep the most connections (0-1 program, module docstring).

    Parameters
    ----------
    initial, goal : Topology
        G_i and G_g, with the same number of modules.
    time_limit : float
        Seconds HiGHS may spend on the program.

    Returns
    -------
    Mapping
        With ``exact=True``.  When several mappings are optimal the one
        returned is deterministic (the heuristic's, if optimal, else HiGHS's).

    Raises
    ------
    InputError
        If the module counts differ (field ``modules``).
    PlanningError
        If optimality is not proven within ``time_limit``.
    """
    _check_sizes(initial, goal)
    prod = _Product(initial, goal)
    greedy = _result(initial, goal, prod, _greedy(initial, goal, prod), True)
    if len(greedy.kept) == face_pair_bound(initial, goal):
        return greedy
    status, pairs = _milp(prod, len(initial.connections), len(goal.connections), len(greedy.kept) + 1, time_limit)
    if status == 2:  # infeasible: nothing keeps more than the heuristic
        return greedy
    if pairs is None:
        raise PlanningError(f"the mapping program of {prod.n} modules was not solved to optimality in "
                            f"{time_limit:g} s (HiGHS status {status})", expected="a larger time limit")
    mapping = _result(initial, goal, prod, prod.complete(pairs), True)
    if len(mapping.kept) <= len(greedy.kept):  # cannot happen for an optimal 0-1 solution; never claim it exact
        raise PlanningError(f"the mapping program of {prod.n} modules returned an inconsistent solution")
    return mapping


def best_mapping(initial: Topology, goal: Topology, *, exact_limit: int = EXACT_LIMIT,
                 time_limit: float = 10.0) -> Mapping:
    """The mapping of a reconfiguration: exact up to ``exact_limit`` modules, else the heuristic.

    Parameters
    ----------
    initial, goal : Topology
        G_i and G_g, with the same number of modules.
    exact_limit : int
        Largest module count solved by :func:`exact_mapping`.
    time_limit : float
        Seconds the exact method may take; if it does not prove optimality
        in time the heuristic's mapping is returned (``exact`` False), never
        the solver's unproven incumbent, so that the result does not depend
        on how far the solver got.

    Returns
    -------
    Mapping

    Raises
    ------
    InputError
        If the module counts differ (field ``modules``).
    """
    _check_sizes(initial, goal)
    if len(initial.modules) <= exact_limit:
        try:
            return exact_mapping(initial, goal, time_limit=time_limit)
        except PlanningError:
            pass
    return greedy_mapping(initial, goal)
