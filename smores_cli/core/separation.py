"""Signed separation of two modules' square bodies: the geometry of the safety contract (Sec. 4.2, 5.3).

A SMORES-EP module seen from above is a square of side ``w`` centred on its
pose ``(x, y, theta)``.  For two such squares A and B the *signed separation*
is

* the Euclidean distance between them when they are disjoint (> 0), and
* minus their penetration depth when their interiors intersect (< 0): the
  length of the shortest translation that separates them,

0 when they touch.  Both cases are one formula, the signed distance of the
origin to the Minkowski difference ``M = A + (-B)``,
``s = max over unit u of (-h_M(u))`` with support function
``h_M(u) = h_A(u) + h_B(-u)``.  For convex polygons the penetration depth is
attained along an edge normal of one of them (the separating axis theorem,
exact here), and the distance of disjoint ones between a vertex of one and an
edge of the other: both are evaluated in closed form.

The same formula gives the bound that makes a swept test exact up to a
stated resolution: if no point of A moves by more than ``a`` and none of B by
more than ``b``, every support value changes by at most ``a`` (``b``), so
``s`` changes by at most ``a + b``.  A body whose pose is linear in time with
velocity ``v`` (m/s) and turn rate ``omega`` (rad/s) moves no point faster
than ``|v| + |omega| w / sqrt(2)`` (:func:`point_speed`).

References
----------
Ericson, C. (2005). Real-Time Collision Detection, Sec. 4.4 and 5.2.
Morgan Kaufmann.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RESOLUTION", "SLACK", "Segments", "box_separation", "lowest_separations", "point_speed", "square_separation",
           "tracks_clear"]

# Corners of the unit square (half side 1) in the body frame.
_CORNERS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def square_separation(a, b, width: float) -> np.ndarray:
    """Signed separation of squares of side ``width`` at poses ``a`` and ``b``.

    Parameters
    ----------
    a, b : array_like, shape (..., 3)
        Poses ``(x, y, theta)`` (m, m, rad), broadcast against each other.
    width : float
        Side of the squares w, metres.

    Returns
    -------
    ndarray, shape (...)
        Distance between the squares (m) where they are disjoint, minus the
        penetration depth (m) where their interiors intersect, 0 where they touch.
    """
    h = np.full(2, 0.5 * float(width))
    return box_separation(a, h, b, h)


def box_separation(a, ha, b, hb) -> np.ndarray:
    """Signed separation of rectangles at poses ``a`` and ``b`` with half extents ``ha`` and ``hb``.

    Parameters
    ----------
    a, b : array_like, shape (..., 3)
        Poses ``(x, y, theta)`` of the rectangles' centres and body x axes (m, m, rad).
    ha, hb : array_like, shape (..., 2)
        Half extents along the body x and y axes, metres.

    Returns
    -------
    ndarray, shape (...)
        As :func:`square_separation`.
    """
    a, ha, b, hb = (np.asarray(x, dtype=float) for x in (a, ha, b, hb))
    lead = np.broadcast_shapes(a.shape[:-1], ha.shape[:-1], b.shape[:-1], hb.shape[:-1])
    a, b = (np.broadcast_to(x, (*lead, 3)) for x in (a, b))
    ha, hb = (np.broadcast_to(x, (*lead, 2)) for x in (ha, hb))
    d = b[..., :2] - a[..., :2]
    ca, sa = np.cos(a[..., 2]), np.sin(a[..., 2])
    cb, sb = np.cos(b[..., 2]), np.sin(b[..., 2])
    # Penetration by the separating axis theorem: over the two axes of each rectangle,
    # overlap(u) = ha_x |u.a1| + ha_y |u.a2| + hb_x |u.b1| + hb_y |u.b2| - |u.d|.
    cc = np.abs(ca * cb + sa * sb)  # |cos(theta_b - theta_a)|
    ss = np.abs(sa * cb - ca * sb)  # |sin(theta_b - theta_a)|
    ax, ay, bx, by = ha[..., 0], ha[..., 1], hb[..., 0], hb[..., 1]
    spreads = (ax + bx * cc + by * ss, ay + bx * ss + by * cc, bx + ax * cc + ay * ss, by + ax * ss + ay * cc)
    axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))
    overlap = np.minimum.reduce([r - np.abs(d[..., 0] * c + d[..., 1] * s) for r, (c, s) in zip(spreads, axes)])
    # Distance of disjoint rectangles: each corner of one to the other rectangle, in its frame.
    gap = np.minimum(_corner_gap(d, ca, sa, ha, cb, sb, hb), _corner_gap(-d, cb, sb, hb, ca, sa, ha))
    return np.where(overlap > 0, -overlap, gap)


def _corner_gap(d, ca, sa, ha, cb, sb, hb) -> np.ndarray:
    """Least distance from B's corners to rectangle A (A at the origin, B's centre at ``d``), m."""
    best = None
    for ux, uy in _CORNERS:
        cx, cy = ux * hb[..., 0], uy * hb[..., 1]
        px = d[..., 0] + cb * cx - sb * cy
        py = d[..., 1] + sb * cx + cb * cy
        lx = np.maximum(np.abs(ca * px + sa * py) - ha[..., 0], 0.0)
        ly = np.maximum(np.abs(-sa * px + ca * py) - ha[..., 1], 0.0)
        g = np.hypot(lx, ly)
        best = g if best is None else np.minimum(best, g)
    return best


def point_speed(speed, turn_rate, width: float):
    """Fastest any point of a square body moves, m/s: ``|v| + |omega| w / sqrt(2)``.

    Parameters
    ----------
    speed : float or ndarray
        Speed of the centre |v|, m/s.
    turn_rate : float or ndarray
        Turn rate |omega|, rad/s.
    width : float
        Side of the square w, metres.
    """
    return np.abs(speed) + np.abs(turn_rate) * (float(width) / math.sqrt(2.0))


@dataclass(frozen=True)
class Segments:
    """Linear pieces of candidate pairs of routes: both entities' poses linear in time on each.

    Attributes
    ----------
    i, j : ndarray of int, shape (n,)
        Indices of the two routes (``i < j``).
    t0, t1 : ndarray, shape (n,)
        Start and end of the piece, seconds.
    a0, a1, b0, b1 : ndarray, shape (n, 3)
        Poses ``(x, y, theta)`` of entity i (a) and j (b) at t0 and t1 (m, m, rad).
    """

    i: np.ndarray
    j: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    a0: np.ndarray
    a1: np.ndarray
    b0: np.ndarray
    b1: np.ndarray

    def __len__(self) -> int:
        return len(self.i)


SLACK = 5e-5
"""Metres below a threshold that :func:`tracks_clear` still accepts (the plan checker reads its clearance
the same way)."""

RESOLUTION = 1e-5
"""Metres: the swept test's bound is refined until it is this tight (then it decides conservatively)."""


def lowest_separations(seg: Segments, width: float, threshold, resolution: float = RESOLUTION) -> tuple:
    """The pieces on which two moving squares come closer than ``threshold``, decided with a proven bound.

    On a piece both poses are linear in time, so no point of a body moves
    farther than ``|dxy| + |dtheta| w / sqrt(2)`` over it
    (:func:`point_speed`) and the signed separation
    s of the two squares (:func:`square_separation`)
    is Lipschitz in the piece parameter u in [0, 1] with the sum ``L`` of both
    bodies' bounds.  On a sub-interval [u0, u1] with end values s0, s1 the least
    separation is therefore at least ``(s0 + s1) / 2 - L (u1 - u0) / 2``.
    Branch and bound: a sub-interval is cleared when that bound is at least the
    threshold, a piece violates when a sampled value is below it, and otherwise
    the sub-interval is halved.  Once ``L (u1 - u0) / 2 <= resolution`` an
    undecided sub-interval counts as a violation (conservative: a piece is
    cleared only when proven; at worst a piece whose true least separation is
    within ``resolution`` above the threshold is reported).  A piece on which
    neither body moves is decided by one evaluation, exactly.

    Parameters
    ----------
    seg : Segments
        The pieces (:func:`smores_cli.verify.collisions.near_segments`, or any linear pieces).
    width : float
        Side of the squares w, metres.
    threshold : float or ndarray, shape (n,)
        Least allowed separation per piece, metres (negative: a penetration depth allowed).
    resolution : float
        Metres, see above.

    Returns
    -------
    (index, separation, time, onset) : tuple of ndarray
        The violating pieces (indices into ``seg``), the least separation found
        on each (m; a sampled value, or the bound where undecided), when (s),
        and when it first drops below the threshold (s; to the first of 65
        samples below it, refined by bisection).
    """
    bad, worst, at, value = _branch_and_bound(seg, width, threshold, resolution)
    thr = np.broadcast_to(np.asarray(threshold, dtype=float), (len(seg),))
    # For the report only: the deepest of 65 samples on each violating piece, if deeper than the one found.
    u = np.linspace(0.0, 1.0, 65)
    rep = np.repeat(bad, len(u))
    dense = value(rep, np.tile(u, len(bad))).reshape(len(bad), len(u))
    deeper = dense.min(axis=1) < worst[bad]
    worst[bad[deeper]] = dense[deeper].min(axis=1)
    at[bad[deeper]] = u[dense[deeper].argmin(axis=1)]
    # then a ternary search round the deepest sample, one sample spacing either way
    lo, hi = np.maximum(at[bad] - u[1], 0.0), np.minimum(at[bad] + u[1], 1.0)
    for _ in range(40):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = value(bad, m1) < value(bad, m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    mid = (lo + hi) / 2
    found = value(bad, mid)
    deeper = found < worst[bad] - 1e-12
    worst[bad[deeper]], at[bad[deeper]] = found[deeper], mid[deeper]
    # and the onset: bisect between the last sample at or above the threshold and the first one below
    below = dense < thr[bad][:, None]
    first = np.where(below.any(axis=1), below.argmax(axis=1), np.searchsorted(u, at[bad]))
    hi = np.where(below.any(axis=1), u[first], at[bad])
    lo = np.where(first > 0, u[np.maximum(first - 1, 0)], 0.0)
    hi = np.where(first > 0, hi, 0.0)
    for _ in range(30):
        mid = (lo + hi) / 2
        under = value(bad, mid) < thr[bad]
        hi, lo = np.where(under, mid, hi), np.where(under, lo, mid)
    span = seg.t1[bad] - seg.t0[bad]
    return bad, worst[bad], seg.t0[bad] + at[bad] * span, seg.t0[bad] + hi * span


def _branch_and_bound(seg: Segments, width: float, threshold, resolution: float = RESOLUTION,
                      first: bool = False) -> tuple:
    """The branch and bound of :func:`lowest_separations`: which pieces come closer than ``threshold``.

    Returns
    -------
    (bad, worst, at, value) : tuple
        Indices of the violating pieces; per piece the least separation found (m, ``inf`` where cleared)
        and where (piece parameter u in [0, 1]); ``value(idx, u)``, the separation of pieces ``idx`` at
        ``u``.  With ``first``, it stops at the first violation found: ``bad`` is then non-empty exactly
        when it would be without (the other values are not the full result).
    """
    n = len(seg)
    thr = np.broadcast_to(np.asarray(threshold, dtype=float), (n,))
    da, db = seg.a1 - seg.a0, seg.b1 - seg.b0
    lip = point_speed(np.hypot(da[:, 0], da[:, 1]), da[:, 2], width) + \
        point_speed(np.hypot(db[:, 0], db[:, 1]), db[:, 2], width)

    def value(idx, u):
        return square_separation(seg.a0[idx] + u[:, None] * da[idx], seg.b0[idx] + u[:, None] * db[idx], width)

    idx = np.arange(n)
    u0, u1 = np.zeros(n), np.ones(n)
    s0 = value(idx, u0)
    s1 = s0.copy()  # a piece on which neither body moves has one value (most pieces: bodies standing by)
    moves = np.flatnonzero(lip > 0)
    s1[moves] = value(moves, u1[moves])
    worst = np.full(n, np.inf)
    at = np.zeros(n)
    while len(idx):
        low = np.minimum(s0, s1)
        hit = low < thr[idx]
        pick = np.where(s0 <= s1, u0, u1)
        better = hit & (low < worst[idx])
        worst[idx[better]], at[idx[better]] = low[better], pick[better]
        slack = lip[idx] * (u1 - u0) / 2
        bound = (s0 + s1) / 2 - slack
        open_ = ~hit & (bound < thr[idx])
        stuck = open_ & (slack <= resolution)
        worst[idx[stuck]] = np.minimum(worst[idx[stuck]], bound[stuck])
        at[idx[stuck]] = (u0[stuck] + u1[stuck]) / 2
        if first and (better.any() or stuck.any()):
            break
        split = open_ & ~stuck & np.isinf(worst[idx])  # a piece already found violating needs no more splits
        idx, u0, u1, s0, s1 = idx[split], u0[split], u1[split], s0[split], s1[split]
        mid = (u0 + u1) / 2
        sm = value(idx, mid)
        idx, u0, u1, s0, s1 = (np.concatenate(p) for p in ((idx, idx), (u0, mid), (mid, u1), (s0, sm), (sm, s1)))
    return np.flatnonzero(np.isfinite(worst)), worst, at, value


def _track_pieces(a: np.ndarray, b: np.ndarray) -> Segments:
    """The linear pieces of two tracks (rows ``[t, x, y, theta]``) over their merged row times.

    Each entity stands still before its first and after its last row.
    """
    times = np.union1d(a[:, 0], b[:, 0])
    if len(times) == 1:
        times = np.array([times[0], times[0] + 1.0])
    pa = np.column_stack([np.interp(times, a[:, 0], a[:, c]) for c in (1, 2, 3)])
    pb = np.column_stack([np.interp(times, b[:, 0], b[:, c]) for c in (1, 2, 3)])
    zero = np.zeros(len(times) - 1, dtype=np.int64)
    return Segments(zero, zero + 1, times[:-1], times[1:], pa[:-1], pa[1:], pb[:-1], pb[1:])


def tracks_clear(a: np.ndarray, b: np.ndarray, width: float, threshold: float, relaxed: bool = False) -> bool:
    """Whether two tracks' squares keep at least ``threshold`` apart at every instant (proven, as
    :func:`lowest_separations`).

    With ``relaxed``, a piece that starts closer than ``threshold`` need only come no closer (a module
    backing away from one it touches).  Thresholds are read with :data:`SLACK`, so that bodies sliding
    along exactly at a threshold pass.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    reach = width * math.sqrt(2) + max(float(threshold), 0.0) + 1e-9
    # every centre stays inside the box of its track's rows: boxes farther apart than reach (and a micrometre
    # for rounding) leave no piece near, as the test below would find
    xy_a, xy_b = a[:, 1:3], b[:, 1:3]
    gap = np.maximum(np.maximum(xy_a.min(axis=0) - xy_b.max(axis=0), xy_b.min(axis=0) - xy_a.max(axis=0)), 0.0)
    if math.hypot(gap[0], gap[1]) >= reach + 1e-6:
        return True
    seg = _track_pieces(a, b)
    # centres farther apart than the two squares' circumradii and the threshold: clear, no swept test
    d0, dd = seg.a0[:, :2] - seg.b0[:, :2], (seg.a1[:, :2] - seg.b1[:, :2]) - (seg.a0[:, :2] - seg.b0[:, :2])
    ll = np.einsum("ij,ij->i", dd, dd)
    u = np.clip(np.divide(-np.einsum("ij,ij->i", d0, dd), ll, out=np.zeros_like(ll), where=ll > 0), 0.0, 1.0)
    near = np.hypot(*(d0 + u[:, None] * dd).T) < reach
    if not near.any():
        return True
    seg = Segments(*(getattr(seg, f)[near] for f in ("i", "j", "t0", "t1", "a0", "a1", "b0", "b1")))
    thr = np.full(len(seg), float(threshold))
    if relaxed:
        thr = np.minimum(thr, square_separation(seg.a0, seg.b0, width))
    return len(_branch_and_bound(seg, width, thr - SLACK, first=True)[0]) == 0
