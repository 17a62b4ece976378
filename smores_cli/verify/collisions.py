"""The broad phase of the plan checker: which linear pieces of which pairs of routes come near.

A route is rows ``[t, x, y, theta]`` (s, m, m, rad), piecewise linear between
its rows and standing still before its first and after its last row.  Between
the merged breakpoints of two routes both poses are linear in time: these
*pieces* are what the swept square test of
:func:`smores_cli.core.separation.lowest_separations` decides.  To scale to
thousands of entities the time axis is cut into windows; in each window every
entity's axis-aligned bounding box is computed, candidate pairs come from k-d
trees on the box centres (``scipy.spatial.cKDTree``, with radii from the box
half diagonals: still, moving and fast-moving entities are kept apart so a few
long boxes do not inflate every query), and only candidates whose boxes come
within ``reach`` of each other get their pieces, each kept if its centres come
within ``reach`` (the least of a quadratic, exact).  :func:`closest_approach`
gives the exact least centre distance of two routes.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from smores_cli.core import Segments

__all__ = ["closest_approach", "near_segments", "standing_since", "usable_route"]

_MAX_WINDOWS = 512  # most time windows of the collision broad phase


def closest_approach(route_a, route_b) -> tuple:
    """Exact least centre distance between two piecewise-linear routes.

    Parameters
    ----------
    route_a, route_b : array_like, shape (k, 4)
        Rows ``[t, x, y, theta]`` (s, m, m, rad), finite, times strictly
        increasing; each entity stands still before its first and after its
        last row.

    Returns
    -------
    (distance, time) : tuple of float
        The least distance in metres and the earliest time (s) it is reached.

    Raises
    ------
    ValueError
        If a route is not a finite (k >= 1, 4) array with increasing times.
    """
    routes = [np.asarray(r, dtype=float) for r in (route_a, route_b)]
    if not all(usable_route(r) for r in routes):
        raise ValueError("routes must be finite (k >= 1, 4) arrays with strictly increasing times")
    lo = min(r[0, 0] for r in routes)
    hi = max(r[-1, 0] for r in routes)
    table = _RouteTable(routes, np.array([lo, hi]))
    ra, rb = table.rank_of(np.array([lo])), table.rank_of(np.array([hi]))
    dist, when, _ = _closest(table, np.array([0]), np.array([1]), ra, rb, 0.0)
    return float(dist[0]), float(when[0])


def standing_since(route: np.ndarray, t: float) -> float:
    """When an entity came to stand where it is at time ``t`` (s): the start of its turn in place there (the
    pose adjustment of Sec. 5.3.2 at a staging point), or ``t`` if it is moving then.

    ``route``: rows ``[t, x, y, theta]`` (s, m, m, rad), piecewise linear, standing still outside its rows.
    """
    at = np.array([np.interp(t, route[:, 0], route[:, c]) for c in (1, 2)])
    k = int(np.searchsorted(route[:, 0], t, side="right")) - 1
    since = t
    while k >= 0 and math.hypot(route[k, 1] - at[0], route[k, 2] - at[1]) <= 1e-6:
        since = float(route[k, 0])
        k -= 1
    return min(since, t)


def usable_route(arr: np.ndarray) -> bool:
    """A finite (k >= 1, 4) route with strictly increasing times."""
    return (arr.ndim == 2 and arr.shape[0] >= 1 and arr.shape[1] == 4 and bool(np.isfinite(arr).all())
            and bool((np.diff(arr[:, 0]) > 0).all()))


def _window_edges(lo: float, hi: float, speed: float, width: float) -> np.ndarray:
    """Window boundaries (s): about one module width of motion at full speed per window."""
    if not hi > lo:
        return np.array([lo, lo + 1.0])
    travel = (hi - lo) * speed if math.isfinite(speed) and speed > 0 else 64 * width
    count = int(min(max(math.ceil(travel / width), 1), _MAX_WINDOWS))
    return np.linspace(lo, hi, count + 1)


class _RouteTable:
    """Usable routes concatenated, with exact vectorised look-up of positions at known times.

    Every row time and every extra time (window edges) gets an integer rank in
    the sorted array :attr:`times`; the key ``entity * m + rank`` of the rows
    is then strictly increasing, so "the last row of entity e at or before
    time tau" is one integer ``searchsorted``, with no float tricks.
    """

    def __init__(self, routes, extra_times):
        counts = np.array([len(r) for r in routes], dtype=np.int64)
        rows = np.concatenate(routes)
        self.n = len(routes)
        self.offset = np.concatenate([[0], np.cumsum(counts)])
        self.t, self.x, self.y, self.th = (rows[:, c].copy() for c in range(4))
        self.times = np.unique(np.concatenate([self.t, np.asarray(extra_times, dtype=float)]))
        self.m = np.int64(len(self.times) + 1)
        self.entity = np.repeat(np.arange(self.n, dtype=np.int64), counts)
        self.rank = np.searchsorted(self.times, self.t).astype(np.int64)
        self.key = self.entity * self.m + self.rank

    def rank_of(self, t) -> np.ndarray:
        """Ranks of times that are in :attr:`times`."""
        return np.searchsorted(self.times, t).astype(np.int64)

    def position(self, entity, rank) -> tuple:
        """x, y (m) of ``entity`` at ``times[rank]``, standing still outside its rows."""
        k, k1, s = self._bracket(entity, rank)
        return self.x[k] + s * (self.x[k1] - self.x[k]), self.y[k] + s * (self.y[k1] - self.y[k])

    def pose(self, entity, rank) -> np.ndarray:
        """Poses ``(x, y, theta)`` (m, m, rad; shape (n, 3)) of ``entity`` at ``times[rank]``."""
        k, k1, s = self._bracket(entity, rank)
        return np.column_stack([c[k] + s * (c[k1] - c[k]) for c in (self.x, self.y, self.th)])

    def _bracket(self, entity, rank) -> tuple:
        """Rows k, k + 1 around ``times[rank]`` and the fraction s in [0, 1] between them."""
        k = np.searchsorted(self.key, entity * self.m + rank, side="right") - 1
        first, last = self.offset[entity], self.offset[entity + 1] - 1
        k = np.clip(k, first, last)
        k1 = np.minimum(k + 1, last)
        tau, t0 = self.times[rank], self.t[k]
        span = self.t[k1] - t0
        s = np.divide(tau - t0, span, out=np.zeros_like(tau), where=span > 0)
        np.clip(s, 0.0, 1.0, out=s)
        return k, k1, s


def _boxes(table: _RouteTable, edges: np.ndarray) -> tuple:
    """Axis-aligned bounding box of every entity in every window.

    Returns
    -------
    (cx, cy, hx, hy) : tuple of ndarray, shape (windows, entities)
        Box centres and half extents, metres.
    """
    n, count = table.n, len(edges) - 1
    e = np.repeat(np.arange(n, dtype=np.int64), count + 1)
    x, y = table.position(e, np.tile(table.rank_of(edges), n))
    x, y = x.reshape(n, count + 1), y.reshape(n, count + 1)
    lo_x, hi_x = np.minimum(x[:, :-1], x[:, 1:]), np.maximum(x[:, :-1], x[:, 1:])
    lo_y, hi_y = np.minimum(y[:, :-1], y[:, 1:]), np.maximum(y[:, :-1], y[:, 1:])
    window = np.searchsorted(edges, table.t, side="right") - 1
    inside = (window >= 0) & (window < count)
    cell = table.entity[inside] * count + window[inside]
    if len(cell):
        starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        where = cell[starts]
        for box, values, reduce in ((lo_x, table.x, np.minimum), (hi_x, table.x, np.maximum),
                                    (lo_y, table.y, np.minimum), (hi_y, table.y, np.maximum)):
            flat = box.reshape(-1)
            flat[where] = reduce(flat[where], reduce.reduceat(values[inside], starts))
    return tuple(np.ascontiguousarray(a.T) for a in
                 ((lo_x + hi_x) / 2, (lo_y + hi_y) / 2, (hi_x - lo_x) / 2, (hi_y - lo_y) / 2))


def _window_pairs(cx, cy, hx, hy, reach: float, cap: float) -> np.ndarray:
    """Pairs (i < j) of boxes that come within ``reach`` of each other in one window.

    Boxes are split by half diagonal rho into still (rho = 0), moving
    (rho <= cap) and fast (rho > cap) ones; k-d trees find the still and
    moving pairs with radius rho_max(a) + rho_max(b) + reach, fast boxes are
    tested against all, then the exact box-to-box gap filters them all.
    """
    rho = np.hypot(hx, hy)
    pts = np.column_stack([cx, cy])
    still, moving, fast = (np.flatnonzero(rho <= 0), np.flatnonzero((rho > 0) & (rho <= cap)),
                           np.flatnonzero(rho > cap))
    parts = _tree_pairs(pts, rho, (still, moving), reach)
    parts += _fast_pairs(cx, cy, hx, hy, rho, fast, reach, cap)
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(parts).astype(np.int64), axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    gx = np.maximum(np.abs(cx[i] - cx[j]) - hx[i] - hx[j], 0.0)
    gy = np.maximum(np.abs(cy[i] - cy[j]) - hy[i] - hy[j], 0.0)
    return pairs[gx * gx + gy * gy <= reach * reach]


def _tree_pairs(pts, rho, groups, reach: float) -> list:
    """Candidate pairs within and between groups of boxes, by k-d trees on their centres."""
    built = [(idx, cKDTree(pts[idx]), float(rho[idx].max())) for idx in groups if len(idx)]
    parts = []
    for n, (idx, tree, r) in enumerate(built):
        if len(idx) > 1:
            parts.append(idx[tree.query_pairs(2 * r + reach, output_type="ndarray")].reshape(-1, 2))
        for other, tree2, r2 in built[n + 1:]:
            near = tree.sparse_distance_matrix(tree2, r + r2 + reach, output_type="ndarray")
            parts.append(np.column_stack([idx[near["i"]], other[near["j"]]]))
    return parts


def _fast_pairs(cx, cy, hx, hy, rho, fast, reach: float, cap: float) -> list:
    """Pairs of each fast box with every other box, by brute force in chunks of ~10^6 tests."""
    parts = []
    if not len(fast):
        return parts
    for chunk in np.array_split(fast, len(fast) * len(cx) // 1_000_000 + 1):
        gx = np.abs(cx[chunk, None] - cx[None, :]) - hx[chunk, None] - hx[None, :]
        gy = np.abs(cy[chunk, None] - cy[None, :]) - hy[chunk, None] - hy[None, :]
        a, b = np.nonzero((gx <= reach) & (gy <= reach))
        a = chunk[a]
        keep = (a != b) & ((rho[b] <= cap) | (b > a))  # a fast-fast pair once
        parts.append(np.column_stack([a[keep], b[keep]]))
    return parts


def _ragged(starts, lengths) -> np.ndarray:
    """Concatenated ``arange(s, s + n)`` for every (s, n)."""
    total = int(lengths.sum())
    return np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(total, dtype=np.int64)


def _samples(table: _RouteTable, ei, ej, ra, rb) -> tuple:
    """Sample ranks of candidate pairs over their windows, sorted by candidate then time.

    The samples of candidate c are its window edges ``times[ra[c]]``,
    ``times[rb[c]]`` and the rows of both entities strictly between them:
    between consecutive samples both entities move linearly.

    Returns
    -------
    (cand, rank, start, end) : tuple of ndarray
        Candidate and time rank of every sample; ``start``/``end`` index the
        consecutive sample pairs of one candidate (the linear pieces).
    """
    m, count = table.m, len(ei)
    own = np.arange(count, dtype=np.int64)
    cand, rank = [own, own], [ra, rb]
    for e in (ei, ej):
        first = np.searchsorted(table.key, e * m + ra, side="right")
        n = np.maximum(np.searchsorted(table.key, e * m + rb, side="left") - first, 0)
        cand.append(np.repeat(own, n))
        rank.append(table.rank[_ragged(first, n)])
    cand, rank = np.concatenate(cand), np.concatenate(rank)
    order = np.argsort(cand * m + rank, kind="stable")
    cand, rank = cand[order], rank[order]
    start = np.flatnonzero(cand[1:] == cand[:-1])
    return cand, rank, start, start + 1


def _closest(table: _RouteTable, ei, ej, ra, rb, limit: float) -> tuple:
    """Exact least distance of entity pairs over time windows, and when it first drops below ``limit``.

    The samples of candidate c are its window edges ``times[ra[c]]``,
    ``times[rb[c]]`` and the rows of both entities strictly between them;
    between consecutive samples the relative position d(s) = d0 + s D,
    s in [0, 1], is linear, so |d|^2 is least at s* = clip(-d0.D / |D|^2) and
    first equals ``limit`` at the smaller root of |d0 + s D|^2 = limit^2.

    Returns
    -------
    (distance, time, onset) : tuple of ndarray, shape (candidates,)
        Least distance (m), the earliest time it is reached (s), and the first
        time the distance is below ``limit`` (s; NaN if never).
    """
    count = len(ei)
    cand, rank, start, end = _samples(table, ei, ej, ra, rb)
    xi, yi = table.position(ei[cand], rank)
    xj, yj = table.position(ej[cand], rank)
    dx, dy, tau = xi - xj, yi - yj, table.times[rank]
    ux, uy = dx[end] - dx[start], dy[end] - dy[start]
    a = ux * ux + uy * uy
    b = dx[start] * ux + dy[start] * uy
    s = np.clip(np.divide(-b, a, out=np.zeros_like(a), where=a > 0), 0.0, 1.0)
    least = (dx[start] + s * ux) ** 2 + (dy[start] + s * uy) ** 2
    t0, span = tau[start], tau[end] - tau[start]
    owner = cand[start]
    groups = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    best = np.minimum.reduceat(least, groups)
    is_best = np.flatnonzero(least <= best[owner])
    _, first_best = np.unique(owner[is_best], return_index=True)
    when = t0[is_best[first_best]] + s[is_best[first_best]] * span[is_best[first_best]]
    onset = np.full(count, np.nan)
    hit = np.flatnonzero(least < limit * limit)
    if len(hit):
        who, first_hit = np.unique(owner[hit], return_index=True)
        h = hit[first_hit]
        c = dx[start[h]] ** 2 + dy[start[h]] ** 2 - limit * limit
        disc = np.maximum(b[h] ** 2 - a[h] * c, 0.0)
        root = np.divide(-b[h] - np.sqrt(disc), a[h], out=np.zeros_like(c), where=a[h] > 0)
        root = np.where(c < 0, 0.0, np.clip(root, 0.0, 1.0))
        onset[who] = t0[h] + root * span[h]
    return np.sqrt(best), when, onset


# --------------------------------------------------------------------------- square bodies


def near_segments(routes, reach: float, speed: float, width: float) -> Segments:
    """Every linear piece of every pair of routes on which their centres come within ``reach``.

    Two squares of side w whose centres are D apart are at least ``D - w sqrt(2)``
    apart, so ``reach = w sqrt(2) + margin`` finds every piece on which their
    separation may drop below ``margin``.  Broad phase
    (time windows, k-d trees on the bounding boxes); the centre-distance filter
    per piece is exact (the least of a quadratic).

    Parameters
    ----------
    routes : list of ndarray, shape (k, 4)
        Usable routes (:func:`usable_route`).
    reach : float
        Centre distance, m.
    speed : float
        The fastest an entity moves, m/s (sizes the windows).
    width : float
        The module width w, m.
    """
    lo = min(r[0, 0] for r in routes)
    hi = max(r[-1, 0] for r in routes)
    edges = _window_edges(lo, hi, speed, width)
    table = _RouteTable(routes, edges)
    cx, cy, hx, hy = _boxes(table, edges)
    ranks = table.rank_of(edges)
    cap = max(width, speed * (edges[1] - edges[0]))
    parts = []
    items = [(np.full(len(p), k, dtype=np.int64), p[:, 0], p[:, 1])
             for k in range(len(edges) - 1)
             for p in (_window_pairs(cx[k], cy[k], hx[k], hy[k], reach, cap),) if len(p)]
    for n in range(0, len(items), 64):
        k_, ei, ej = (np.concatenate(c) for c in zip(*items[n:n + 64]))
        cand, rank, start, end = _samples(table, ei, ej, ranks[k_], ranks[k_ + 1])
        keep = rank[end] > rank[start]
        start, end = start[keep], end[keep]
        pa = table.pose(ei[cand], rank)
        pb = table.pose(ej[cand], rank)
        d0 = pa[start, :2] - pb[start, :2]
        dd = pa[end, :2] - pb[end, :2] - d0
        a = np.einsum("ij,ij->i", dd, dd)
        s = np.clip(np.divide(-np.einsum("ij,ij->i", d0, dd), a, out=np.zeros_like(a), where=a > 0), 0.0, 1.0)
        least = np.hypot(*(d0 + s[:, None] * dd).T)
        near = least < reach
        start, end, c = start[near], end[near], cand[start[near]]
        parts.append((ei[c], ej[c], table.times[rank[start]], table.times[rank[end]],
                      pa[start], pa[end], pb[start], pb[end]))
    if not parts:
        z, p = np.zeros(0), np.zeros((0, 3))
        return Segments(z.astype(np.int64), z.astype(np.int64), z, z, p, p, p, p)
    return Segments(*(np.concatenate(c) for c in zip(*parts)))
