"""Motion controllers of a SMORES-EP module: route following, pose adjustment, approach (Sec. 5.3).

Pure functions from poses (m, rad) to body velocities ``(v, omega)`` (m/s,
rad/s) of the differential-drive model (Eq. 4); the executive
(:mod:`smores_cli.execution.executive`) calls them at 40 Hz with motion-capture poses.

* :func:`track` follows a timed route (Sec. 5.3.1): feed-forward of the
  route's own velocities plus feedback on the error in the body frame
  (Kanayama et al. 1990, with a heading gain that keeps reversing stable).
* :func:`adjust` is the pose adjustment of Sec. 5.3.2: Eq. 6 drives y' and
  theta' to zero (TOP/BOTTOM docks); its counterpart drives x' and theta' to
  zero (LEFT/RIGHT docks), from ``x_dot' = cos(theta') v``.
* The approach (Sec. 5.3.3) is :func:`track` on the route's straight last
  leg: the heading is held by the feedback.
* :func:`side_offset` moves the line a module aligns to away from docked
  modules beside its lane: targets next to each other touch (their centres
  are w apart), so a module sliding into its place past a docked neighbour
  has no clearance at all unless it keeps some inside the EP-Face's 7 mm
  area of acceptance (Sec. 3).

References
----------
Kanayama, Y., Kimura, Y., Miyazaki, F., Noguchi, T. (1990). A stable tracking
control method for an autonomous mobile robot.  ICRA.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from smores_cli.core import relative, wrap_angle

__all__ = [
    "Reference",
    "RouteCursor",
    "adjust",
    "adjust_clear",
    "aligned",
    "clip",
    "reference",
    "side_offset",
    "track",
]

K_ADJUST = (2.0, 1.0)  # Eq. 6: K = diag(2, 1) (1/s)
_STILL = 1e-9  # m, rad: consecutive route rows this close are a wait
_SIN_FLOOR = 0.05  # |sin theta'| used below this in Eq. 6's inverse (the law is singular at theta' = 0)


class Reference:
    """A route's pose and velocities at one time: ``x, y, theta`` (m, rad), ``v`` (m/s, signed), ``omega``."""

    __slots__ = ("omega", "theta", "v", "x", "y")

    def __init__(self, x, y, theta, v, omega):
        self.x, self.y, self.theta, self.v, self.omega = x, y, theta, v, omega


def reference(rows: np.ndarray, t: float) -> Reference:
    """Where a piecewise-linear route ``rows`` (n, 4: t, x, y, theta) is at time ``t`` (s), and how fast.

    Before the first row the route stands at its start, after the last at its end.
    """
    times = rows[:, 0]
    if t <= times[0] or len(rows) == 1:
        r = rows[0]
        return Reference(r[1], r[2], r[3], 0.0, 0.0)
    if t >= times[-1]:
        r = rows[-1]
        return Reference(r[1], r[2], r[3], 0.0, 0.0)
    i = int(np.searchsorted(times, t, side="right")) - 1
    a, b = rows[i], rows[i + 1]
    span = b[0] - a[0]
    if span <= 0:
        return Reference(b[1], b[2], b[3], 0.0, 0.0)
    s = (t - a[0]) / span
    x, y, th = a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]), a[3] + s * (b[3] - a[3])
    vx, vy = (b[1] - a[1]) / span, (b[2] - a[2]) / span
    return Reference(x, y, th, vx * math.cos(th) + vy * math.sin(th), (b[3] - a[3]) / span)


class RouteCursor:
    """:func:`reference` of one route at non-decreasing times in amortised constant time (40 Hz loops).

    ``at(t)`` equals ``reference(rows, t)`` for any ``t``; going back in time costs a binary search.
    ``still_until(t)`` is how long the route stands where it is at ``t`` (a wait).
    """

    __slots__ = ("_i", "_still", "_t", "_th", "_x", "_y")

    def __init__(self, rows: np.ndarray):
        rows = np.asarray(rows, dtype=float)
        self._t, self._x, self._y, self._th = (rows[:, k].tolist() for k in range(4))
        self._i = 0
        # per segment i (rows i, i + 1): the time its wait ends (through the waits right after it), or None
        # where it moves; a wait at the end lasts for ever (the route then stands at its end)
        pose = rows[:, 1:4]
        waits = (np.abs(np.diff(pose, axis=0)) <= _STILL).all(axis=1).tolist()
        still, end = [None] * len(waits), math.inf
        for i in range(len(waits) - 1, -1, -1):
            end = end if waits[i] else None
            still[i] = end
            if end is None:
                end = self._t[i]
        self._still = still

    def still_until(self, t: float) -> float:
        """The time (s) until which the route stands still at its pose at ``t``; ``t`` itself where it moves
        at ``t`` (``inf`` once it has ended).  Before the first row it stands at its start."""
        times = self._t
        if t >= times[-1] or len(times) == 1:
            return math.inf
        if t < times[0]:
            return times[0] if self._still[0] is None else self._still[0]
        i = bisect.bisect_right(times, t) - 1
        end = self._still[i]
        return t if end is None else end

    def at(self, t: float) -> Reference:
        times, x, y, th = self._t, self._x, self._y, self._th
        if t <= times[0] or len(times) == 1:
            return Reference(x[0], y[0], th[0], 0.0, 0.0)
        if t >= times[-1]:
            return Reference(x[-1], y[-1], th[-1], 0.0, 0.0)
        i = self._i
        if times[i] > t:
            i = bisect.bisect_right(times, t) - 1
        while times[i + 1] <= t:
            i += 1
        self._i = i
        span = times[i + 1] - times[i]
        if span <= 0:
            return Reference(x[i + 1], y[i + 1], th[i + 1], 0.0, 0.0)
        s = (t - times[i]) / span
        dx, dy, dth = x[i + 1] - x[i], y[i + 1] - y[i], th[i + 1] - th[i]
        h = th[i] + s * dth
        return Reference(x[i] + s * dx, y[i] + s * dy, h, (dx * math.cos(h) + dy * math.sin(h)) / span, dth / span)


def clip(v: float, omega: float, max_speed: float, max_turn_rate: float) -> tuple:
    """``(v, omega)`` within the kinematic limits (m/s, rad/s)."""
    return max(-max_speed, min(max_speed, v)), max(-max_turn_rate, min(max_turn_rate, omega))


def track(pose, ref: Reference, gains=(3.0, 2000.0, 4.0)) -> tuple:
    """Body velocities that follow ``ref`` from ``pose`` (x, y, theta): route following and approach.

    ``v = v_r cos(e_theta) + k_x e_x``, ``omega = omega_r + v_r k_y e_y + k_theta sin(e_theta)``,
    with the errors in the body frame (Kanayama et al. 1990; the heading term
    does not scale with ``v_r``, so it also holds the heading when standing or
    reversing).  ``gains``: k_x (1/s), k_y (1/m^2), k_theta (1/s).
    """
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = ref.x - x, ref.y - y
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    eth = math.remainder(ref.theta - th, 2 * math.pi)
    kx, ky, kth = gains
    return ref.v * math.cos(eth) + kx * ex, ref.omega + ref.v * ky * ey + kth * math.sin(eth)


def adjust(pose, goal, axis: str, gains=K_ADJUST) -> tuple:
    """Pose adjustment (Sec. 5.3.2): body velocities that drive the pose relative to ``goal`` to the face's line.

    ``axis="y"`` (TOP/BOTTOM docks, Eq. 6): ``v = -k1 y' / sin(theta')``,
    ``omega = -k2 theta'``, so that ``y_dot' = -k1 y'``.  ``axis="x"``
    (LEFT/RIGHT docks): ``v = -k1 x' / cos(theta')``, ``omega = -k2 theta'``.
    ``goal``: the module's target pose (x, y, theta), the frame of x', y',
    theta'.  Eq. 6 is singular at theta' = 0; there ``|sin theta'|`` is
    floored at 0.05 and the limits clip ``v`` (the executive's job).
    """
    xp, yp, thp = relative(np.asarray(goal, dtype=float), np.asarray(pose, dtype=float))[0]
    k1, k2 = gains
    if axis == "y":
        s = math.sin(thp)
        s = math.copysign(max(abs(s), _SIN_FLOOR), s if s != 0 else 1.0)
        return -k1 * yp / s, -k2 * thp
    if axis == "x":
        return -k1 * xp / max(math.cos(thp), _SIN_FLOOR), -k2 * thp
    raise ValueError(f"axis must be 'x' or 'y', not {axis!r}")


def adjust_clear(pose, goal, axis: str, speed: float, tol_offset: float = 0.003, gains=K_ADJUST) -> tuple:
    """Pose adjustment that never drifts onto the face it docks to: Eq. 6, or backing away.

    Eq. 6 leaves x' free (Sec. 5.3.2: it "may diverge possibly resulting in
    collision"), and with the speed limit it stalls once theta' has decayed
    while y' is still off.  So while y' is off the module backs away along
    its lane at ``speed`` (m/s), steering to the heading that gives Eq. 6's
    ``y_dot' = -k1 y'`` (``sin(theta_d') = -k1 y' / v``, at most 0.3 rad) with
    ``omega = -k2 (theta' - theta_d')``; with y' inside ``tol_offset`` it
    turns on the spot, ``omega = -k2 theta'``.  ``axis="x"`` (LEFT/RIGHT
    docks) drifts along the face, not onto it, and is plain :func:`adjust`.
    """
    v, om = adjust(pose, goal, axis, gains)
    if axis != "y":
        return v, om
    xp, yp, thp = relative(np.asarray(goal, dtype=float), np.asarray(pose, dtype=float))[0]
    k1, k2 = gains
    if abs(yp) <= tol_offset:
        return 0.0, -k2 * thp
    # back away along the lane, steering y' out (Eq. 6 itself stalls once theta' -> 0 with y' still off:
    # at theta' = 0 it asks for an unbounded v)
    back = math.copysign(speed, xp if xp else -1.0)
    theta_d = math.asin(max(-0.3, min(0.3, -k1 * yp / back)))
    return back, -k2 * float(wrap_angle(thp - theta_d))


def aligned(pose, goal, axis: str, tol_offset: float = 0.002, tol_heading: float = 0.015) -> tuple:
    """``(done, x', y', theta')``: whether the controlled offset (m) and heading (rad) are within tolerance."""
    xp, yp, thp = relative(np.asarray(goal, dtype=float), np.asarray(pose, dtype=float))[0]
    off = yp if axis == "y" else xp
    return abs(off) <= tol_offset and abs(thp) <= tol_heading, float(xp), float(yp), float(thp)


def side_offset(goal, axis: str, stage, neighbours, width: float, margin: float = 0.0015,
                limit: float = 0.004) -> float:
    """Lateral offset (m) of the line to align to, keeping ``margin`` from docked modules beside the lane.

    Parameters
    ----------
    goal : array_like (3,)
        The module's target pose (x, y, theta), world frame, m and rad.
    axis : {"y", "x"}
        The lateral axis of pose adjustment in the goal's frame (``"y"``:
        TOP/BOTTOM docks approach along x'; ``"x"``: LEFT/RIGHT docks along y').
    stage : array_like (2,)
        Where the approach starts (x, y), world frame, m.
    neighbours : array_like (k, 3)
        Measured poses of docked modules (world frame); those beside the
        lane (laterally between w/2 and 3w/2 from it, overlapping what the
        module sweeps from ``stage`` to ``goal`` along it) are walls.
    width : float
        Module width w, m.
    margin : float
        Clearance to keep from each wall, m.
    limit : float
        Largest offset, m (well inside the 7 mm area of acceptance, Sec. 3).

    Returns
    -------
    float
        The offset along the lateral axis, m: 0 with no wall, away from a
        wall on one side, midway between walls on both sides.

    Notes
    -----
    A wall turned by ``d`` from the goal's axes reaches ``(w/2)(|cos d| + |sin d|)``
    towards the lane; the module keeps ``w/2`` plus that plus ``margin`` from it.
    """
    g = np.asarray(goal, dtype=float)
    nb = np.asarray(neighbours, dtype=float).reshape(-1, 3)
    if not len(nb):
        return 0.0
    lat = 1 if axis == "y" else 0
    rel = relative(g, nb)  # (k, 3): x', y', theta' of each neighbour in the goal's frame
    st = relative(g, np.array([stage[0], stage[1], g[2]], dtype=float))[0]
    lo_run, hi_run = sorted((0.0, float(st[1 - lat])))
    along, side = rel[:, 1 - lat], rel[:, lat]
    gap_along = np.abs(along - np.clip(along, lo_run, hi_run))
    turn = np.abs(np.remainder(rel[:, 2] + math.pi / 4, math.pi / 2) - math.pi / 4)
    reach = width / 2 * (1.0 + np.abs(np.cos(turn)) + np.abs(np.sin(turn))) + margin
    wall = (gap_along < width - 1e-3) & (np.abs(side) > width / 2) & (np.abs(side) < 1.5 * width)
    lo = max([-limit] + (side[wall & (side < 0)] + reach[wall & (side < 0)]).tolist())
    hi = min([limit] + (side[wall & (side > 0)] - reach[wall & (side > 0)]).tolist())
    off = min(max(0.0, lo), hi) if lo <= hi else (lo + hi) / 2
    return float(min(max(off, -limit), limit))
