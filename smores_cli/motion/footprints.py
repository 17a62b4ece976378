"""Where the square bodies of moving and docked modules keep grid modules out (safety contract v2, Sec. 5.3).

The router moves modules on grid nodes with their headings along a grid axis
(their squares are then axis-aligned in m_tau's frame) or turns them in place
(a turning square sweeps the disc of radius ``R = w / sqrt(2)``).  Docked
modules are axis-aligned squares at their targets.  A docking manoeuvre off
the grid is a *region*: the union of axis-aligned rectangles (a square swept
along a grid axis, as on an approach lane), rectangles at a heading (a square
driven along its heading off the axes) and capsules (a polyline swept by a
disc of radius R: a turn in place, or any heading).

For a region X and a threshold ``g`` (m) two node sets follow, exactly:

``hold_nodes``
    nodes n where an axis-aligned square standing at n or driving along any
    of n's edges up to the edge's midpoint (the *plus* of n: two rectangles)
    comes closer to X than g.  A grid module driving from n to n' holds both
    nodes, and the two halves of its edge belong to the two pluses, so an
    edge whose two ends are free keeps g from X.
``turn_nodes``
    nodes where a module turning in place (its disc) comes closer to X than g.

Distances are signed (negative: penetration depth) for two rectangles, and
unsigned (0 when they meet) for a capsule, whose radius R > 0 then makes any
contact a conflict.

References
----------
Ericson, C. (2005). Real-Time Collision Detection, Sec. 5.1.  Morgan Kaufmann.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from smores_cli.core import box_separation

__all__ = ["NodePatterns", "Region", "hold_nodes", "leg_separation", "rect_gap", "region_separation", "segment_box_distance", "stand_nodes",
           "turn_nodes", "wall_edges"]


@dataclass(frozen=True)
class Region:
    """A union of axis-aligned rectangles and capsules, metres (m_tau's frame).

    Attributes
    ----------
    rects : tuple of (cx, cy, hx, hy)
        Centres and half extents.
    capsules : tuple of (ndarray (k, 2), float)
        Polylines and the radius swept around them.
    turned : tuple of (cx, cy, hx, hy, theta)
        Rectangles at a heading theta (rad): a square driven along its heading off the grid's axes.
    """

    rects: tuple = ()
    capsules: tuple = ()
    turned: tuple = ()

    @staticmethod
    def square(x: float, y: float, width: float) -> Region:
        """An axis-aligned square of side ``width`` at (x, y)."""
        return Region(rects=((float(x), float(y), width / 2, width / 2),))

    @staticmethod
    def lane(a, b, width: float) -> Region:
        """An axis-aligned square of side ``width`` driven straight from a to b along a grid axis."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        c, h = (a + b) / 2, np.abs(b - a) / 2 + width / 2
        return Region(rects=((float(c[0]), float(c[1]), float(h[0]), float(h[1])),))

    @staticmethod
    def leg(a, b, width: float) -> Region:
        """A square of side ``width`` that turns in place at a (to face b), drives straight to b with its
        heading along the leg, and turns in place at b: two discs of radius w / sqrt(2) and the rectangle
        swept between them."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        rho = width / math.sqrt(2)
        discs = ((a[None], rho), (b[None], rho))
        length = float(np.linalg.norm(b - a))
        if length < 1e-12:
            return Region(capsules=discs[:1])
        c = (a + b) / 2
        phi = math.atan2(b[1] - a[1], b[0] - a[0])
        return Region(capsules=discs, turned=((float(c[0]), float(c[1]), length / 2 + width / 2, width / 2, phi),))

    def anchor(self) -> tuple:
        """A point of the region (its first rectangle's centre or capsule's first point), metres."""
        if self.rects:
            return self.rects[0][0], self.rects[0][1]
        if self.capsules:
            return float(self.capsules[0][0][0, 0]), float(self.capsules[0][0][0, 1])
        return self.turned[0][0], self.turned[0][1]

    def shifted(self, dx: float, dy: float) -> Region:
        """The region translated by ``(dx, dy)`` metres."""
        d = np.array([dx, dy])
        return Region(tuple((cx + dx, cy + dy, hx, hy) for cx, cy, hx, hy in self.rects),
                      tuple((np.asarray(pts) + d, rho) for pts, rho in self.capsules),
                      tuple((cx + dx, cy + dy, hx, hy, th) for cx, cy, hx, hy, th in self.turned))

    def key(self) -> tuple:
        """A hashable description of the region's shape and place (to 1 nm)."""
        return (tuple(round(v, 9) for r in self.rects for v in r),
                tuple((tuple(np.round(np.asarray(pts, dtype=float), 9).ravel().tolist()), round(rho, 9))
                      for pts, rho in self.capsules),
                tuple(round(v, 9) for r in self.turned for v in r))

    def __or__(self, other: Region) -> Region:
        return Region(self.rects + other.rects, self.capsules + other.capsules, self.turned + other.turned)

    def bounds(self) -> tuple:
        """(lo, hi) corners of a box around the region, metres."""
        lo, hi = [], []
        for cx, cy, hx, hy in self.rects:
            lo.append((cx - hx, cy - hy))
            hi.append((cx + hx, cy + hy))
        for pts, rho in self.capsules:
            lo.append(pts.min(axis=0) - rho)
            hi.append(pts.max(axis=0) + rho)
        for cx, cy, hx, hy, _ in self.turned:
            lo.append((cx - hx - hy, cy - hx - hy))
            hi.append((cx + hx + hy, cy + hx + hy))
        return np.min(lo, axis=0), np.max(hi, axis=0)


def rect_gap(p, ph, q, qh) -> np.ndarray:
    """Signed separation of axis-aligned rectangles (centres p, q and half extents ph, qh; (n, 2)), metres."""
    p, ph, q, qh = (np.asarray(x, dtype=float) for x in (p, ph, q, qh))
    gx = np.abs(p[..., 0] - q[..., 0]) - ph[..., 0] - qh[..., 0]
    gy = np.abs(p[..., 1] - q[..., 1]) - ph[..., 1] - qh[..., 1]
    apart = np.hypot(np.maximum(gx, 0.0), np.maximum(gy, 0.0))
    return np.where((gx < 0) & (gy < 0), np.maximum(gx, gy), apart)


def segment_box_distance(a, b, q, qh) -> np.ndarray:
    """Distance (0 where they meet) of segments a-b from axis-aligned boxes (centres q, half extents qh), m.

    Disjoint, the two are closest at an end of the segment or at a corner of
    the box; they meet where the segment clips the box (Liang-Barsky).
    """
    a, b, q, qh = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, q, qh)))
    best = np.minimum(_point_box(a, q, qh), _point_box(b, q, qh))
    d = b - a
    ll = np.einsum("...i,...i->...", d, d)
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        corner = q + qh * np.array([sx, sy])
        s = np.clip(np.divide(np.einsum("...i,...i->...", corner - a, d), ll, out=np.zeros_like(ll), where=ll > 0),
                    0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(corner - (a + s[..., None] * d), axis=-1))
    lo, hi = np.zeros(best.shape), np.ones(best.shape)
    meet = np.ones(best.shape, dtype=bool)
    for k in (0, 1):
        q0, q1 = a[..., k] - (q[..., k] - qh[..., k]), (q[..., k] + qh[..., k]) - a[..., k]
        flat = np.abs(d[..., k]) < 1e-15
        meet &= ~flat | ((q0 >= 0) & (q1 >= 0))
        dk = np.where(flat, 1.0, d[..., k])
        t0, t1 = -q0 / dk, q1 / dk
        lo = np.where(flat, lo, np.maximum(lo, np.minimum(t0, t1)))
        hi = np.where(flat, hi, np.minimum(hi, np.maximum(t0, t1)))
    return np.where(meet & (lo <= hi), 0.0, best)


def leg_separation(a, b, q, qh, width: float) -> np.ndarray:
    """Separation (m) of axis-aligned boxes (centres ``q`` (n, 2), half extents ``qh``) from legs a -> b
    ((k, 2) each, :meth:`Region.leg`), all against all: shape (k, n)."""
    a, b, q = (np.asarray(x, dtype=float) for x in (a, b, q))
    qh = np.broadcast_to(np.asarray(qh, dtype=float), q.shape)
    rho = width / math.sqrt(2)
    ends = np.minimum(_point_box(a[:, None, :], q[None], qh[None]), _point_box(b[:, None, :], q[None], qh[None])) - rho
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    mid = (a + b) / 2
    leg = np.column_stack([mid, np.arctan2(d[:, 1], d[:, 0])])
    half = np.column_stack([length / 2 + width / 2, np.full(len(a), width / 2)])
    boxes = np.column_stack([q, np.zeros(len(q))])
    body = box_separation(boxes[None], qh[None], leg[:, None, :], half[:, None, :])
    return np.where(length[:, None] > 1e-12, np.minimum(ends, body), ends)


def _point_box(x, q, qh) -> np.ndarray:
    return np.hypot(np.maximum(np.abs(x[..., 0] - q[..., 0]) - qh[..., 0], 0.0),
                    np.maximum(np.abs(x[..., 1] - q[..., 1]) - qh[..., 1], 0.0))


def region_separation(p, ph, region: Region) -> np.ndarray:
    """Least separation of axis-aligned rectangles (centres ``p``, half extents ``ph``; (n, 2)) from a region.

    Signed (negative: penetration) against the region's rectangles; against a
    capsule, the distance to its polyline less its radius.  Metres.
    """
    p = np.atleast_2d(np.asarray(p, dtype=float))
    ph = np.broadcast_to(np.asarray(ph, dtype=float), p.shape)
    best = np.full(len(p), np.inf)
    for cx, cy, hx, hy in region.rects:
        best = np.minimum(best, rect_gap(p, ph, np.array([cx, cy]), np.array([hx, hy])))
    for pts, rho in region.capsules:
        if len(pts) == 1:  # a disc: the distance of its centre
            best = np.minimum(best, _point_box(pts[0], p, ph) - rho)
            continue
        for a, b in itertools.pairwise(pts):
            best = np.minimum(best, segment_box_distance(a[None], b[None], p, ph) - rho)
    if region.turned:
        poses = np.column_stack([p, np.zeros(len(p))])
        for cx, cy, hx, hy, theta in region.turned:
            best = np.minimum(best, box_separation(poses, ph, np.array([cx, cy, theta]), np.array([hx, hy])))
    return best


def _candidates(grid, region: Region, reach: float) -> tuple:
    """Grid nodes within ``reach`` (m) of the region's box: ``(nodes, xy)``."""
    lo, hi = region.bounds()
    c = grid.cell
    ii = np.arange(math.floor((lo[0] - reach) / c), math.ceil((hi[0] + reach) / c) + 1)
    jj = np.arange(math.floor((lo[1] - reach) / c), math.ceil((hi[1] + reach) / c) + 1)
    ii, jj = np.meshgrid(ii, jj, indexing="ij")
    ij = np.column_stack([ii.ravel(), jj.ravel()])
    a, b = ij[:, 0] - grid.i0, ij[:, 1] - grid.j0
    keep = (a >= 0) & (a < grid.ni) & (b >= 0) & (b < grid.nj)
    return (a[keep] * grid.nj + b[keep]).tolist(), ij[keep] * c


def hold_nodes(grid, region: Region, width: float, gap: float) -> set:
    """Nodes whose plus (an axis-aligned square at the node or on its half edges) comes within ``gap`` of X."""
    c = grid.cell
    nodes, xy = _candidates(grid, region, width + c / 2 + max(gap, 0.0))
    if not nodes:
        return set()
    h, k = width / 2, len(nodes)
    # the plus's two bars (along x, along y) in one call: the first k rows and the last k
    sep = region_separation(np.vstack([xy, xy]), np.repeat([[h + c / 2, h], [h, h + c / 2]], k, axis=0), region)
    near = np.minimum(sep[:k], sep[k:]) < gap
    return {n for n, bad in zip(nodes, near) if bad}


def stand_nodes(grid, region: Region, width: float, gap: float) -> set:
    """Nodes where an axis-aligned square standing still comes within ``gap`` of X."""
    nodes, xy = _candidates(grid, region, width + max(gap, 0.0))
    if not nodes:
        return set()
    near = region_separation(xy, np.full(2, width / 2), region) < gap
    return {n for n, bad in zip(nodes, near) if bad}


def wall_edges(grid, region: Region, width: float, gap: float) -> set:
    """Edges ``(u, v)`` (u < v) along which an axis-aligned square driving comes within ``gap`` of X."""
    c = grid.cell
    nodes, xy = _candidates(grid, region, width + c + max(gap, 0.0))
    out = set()
    h = width / 2
    for axis, (di, dj) in enumerate(((1, 0), (0, 1))):
        half = np.array([h + c / 2, h]) if axis == 0 else np.array([h, h + c / 2])
        mid = xy + c / 2 * np.array([di, dj])
        near = region_separation(mid, half, region) < gap
        for n, (x, y), bad in zip(nodes, xy, near):
            if bad:
                i, j = round(x / c), round(y / c)
                m = grid.node(i + di, j + dj)
                if m is not None:
                    out.add((min(n, m), max(n, m)))
    return out


def turn_nodes(grid, region: Region, width: float, gap: float) -> set:
    """Nodes where a module turning in place (disc of radius w / sqrt(2)) comes within ``gap`` of X."""
    rho = width / math.sqrt(2)
    nodes, xy = _candidates(grid, region, rho + max(gap, 0.0))
    if not nodes:
        return set()
    dist = region_separation(xy, np.zeros(2), region)  # a point: its distance (negative inside a rectangle)
    near = dist < rho + gap
    return {n for n, bad in zip(nodes, near) if bad}


class NodePatterns:
    """Node sets of many regions (:func:`hold_nodes`, :func:`turn_nodes`, a docked square's
    :func:`stand_nodes`, :func:`wall_edges` and :func:`turn_nodes`), each shape worked out once per offset
    in its cell.

    Regions that differ by whole cells hold the same pattern of nodes,
    shifted: targets lie on the w lattice and the grid has cells of c, so a
    large structure repeats a few dozen offsets.  Each region is moved to the
    cell of the origin, its node pattern computed there on a small grid (or
    taken from the cache) and moved back; nodes off the routing grid are
    dropped, as the functions themselves drop them.  A node whose distance is
    the threshold to within float rounding (1e-15 m) may fall either way.

    Parameters
    ----------
    grid : Grid
        The routing grid (:class:`smores_cli.motion.spacetime.Grid`).
    width : float
        Module width w, metres.
    """

    def __init__(self, grid, width: float):
        self.grid, self.width = grid, float(width)
        self._cache = {}

    def hold(self, region: Region, gap: float) -> set:
        """:func:`hold_nodes` of ``region`` (``gap`` in metres)."""
        return self._shift(self._pattern(region, hold_nodes, gap))

    def turn(self, region: Region, gap: float) -> set:
        """:func:`turn_nodes` of ``region``."""
        return self._shift(self._pattern(region, turn_nodes, gap))

    def docked(self, x: float, y: float, gap: float) -> tuple:
        """(stand nodes, wall edges ``(u, v)`` with u < v, turn nodes) of an axis-aligned square of side w
        docked at ``(x, y)``: where a grid module comes within ``gap`` of it standing, driving or turning."""
        square = Region.square(x, y, self.width)
        walls = set()
        pattern, (i0, j0) = self._pattern(square, wall_edges, gap, pairs=True)
        for u, v in pattern:
            nu, nv = self.grid.node(u[0] + i0, u[1] + j0), self.grid.node(v[0] + i0, v[1] + j0)
            if nu is not None and nv is not None:
                walls.add((min(nu, nv), max(nu, nv)))
        return (self._shift(self._pattern(square, stand_nodes, gap)), walls,
                self._shift(self._pattern(square, turn_nodes, gap)))

    def _shift(self, found) -> set:
        pattern, (i0, j0) = found
        grid = self.grid  # Grid.node of each, written out
        a0, b0, ni, nj = i0 - grid.i0, j0 - grid.j0, grid.ni, grid.nj
        return {(i + a0) * nj + j + b0 for i, j in pattern if 0 <= i + a0 < ni and 0 <= j + b0 < nj}

    def _pattern(self, region: Region, find, gap: float, pairs: bool = False):
        """``(pattern, (i0, j0))``: what ``find`` gives for ``region`` moved by ``-(i0, j0)`` cells, as
        lattice ``(i, j)`` (pairs of them for edges)."""
        grid, c = self.grid, self.grid.cell
        x, y = region.anchor()
        i0, j0 = math.floor(x / c), math.floor(y / c)
        local = region.shifted(-i0 * c, -j0 * c)
        key = (find.__name__, round(float(gap), 12), local.key())
        pattern = self._cache.get(key)
        if pattern is None:
            lo, hi = local.bounds()
            reach = self.width + c + max(gap, 0.0)  # at least what any of the searches reaches out
            small = type(grid)(c, (math.floor((lo[0] - reach) / c) - 1, math.floor((lo[1] - reach) / c) - 1),
                               (math.ceil((hi[0] + reach) / c) + 1, math.ceil((hi[1] + reach) / c) + 1))
            got = find(small, local, self.width, gap)
            pattern = self._cache[key] = ([(small.ij(u), small.ij(v)) for u, v in got] if pairs
                                          else [small.ij(n) for n in got])
        return pattern, (i0, j0)
