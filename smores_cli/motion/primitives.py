"""Piecewise-linear motions of module centres: building them and measuring clearances.

A track is an ``ndarray (k, 4)`` of rows ``[t, x, y, theta]`` (s, m, m, rad),
linear between rows; before its first row and after its last the module stands
still.  Motions are composed of the two primitives of a differential-drive
module (Eq. 4): turning in place and driving straight along the heading
(forwards or backwards).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["TrackBuilder", "min_distance", "turn_time"]


def turn_time(dtheta: float, turn_rate: float) -> float:
    """Seconds to turn in place by ``dtheta`` radians at ``turn_rate`` rad/s."""
    return abs(dtheta) / turn_rate


class TrackBuilder:
    """Append motion primitives to a track, keeping time and heading (unwrapped).

    Parameters
    ----------
    t, x, y, theta : float
        Start time (s), position (m) and heading (rad).
    """

    def __init__(self, t: float, x: float, y: float, theta: float):
        self.rows = [[float(t), float(x), float(y), float(theta)]]

    @property
    def t(self) -> float:
        return self.rows[-1][0]

    @property
    def pose(self) -> tuple:
        return tuple(self.rows[-1][1:])

    def _push(self, t, x, y, theta):
        last = self.rows[-1]
        if t < last[0] + 1e-12:
            if abs(x - last[1]) > 1e-12 or abs(y - last[2]) > 1e-12 or abs(theta - last[3]) > 1e-12:
                raise ValueError("instantaneous motion")
            return
        if len(self.rows) >= 2:  # merge a constant stretch with the one before it
            prev = self.rows[-2]
            if all(abs(a - b) <= 1e-12 for a, b in zip(prev[1:], last[1:])) and \
                    all(abs(a - b) <= 1e-12 for a, b in zip(last[1:], (x, y, theta))):
                last[0] = t
                return
        self.rows.append([float(t), float(x), float(y), float(theta)])

    def goto(self, t: float, x: float, y: float, theta: float):
        """Move linearly to pose ``(x, y, theta)``, arriving at time ``t`` (s)."""
        self._push(t, x, y, theta)

    def extend(self, rows):
        """Continue with the rows of a piece planned apart (its first row is where this track stands)."""
        for row in rows[1:]:
            self._push(*row)

    def wait_until(self, t: float):
        """Stand still until time ``t``."""
        _, x, y, th = self.rows[-1]
        self._push(max(t, self.t), x, y, th)

    def turn_to(self, theta: float, turn_rate: float):
        """Turn in place to heading ``theta`` (rad, unwrapped target)."""
        _, x, y, th = self.rows[-1]
        self._push(self.t + turn_time(theta - th, turn_rate), x, y, theta)

    def drive_to(self, x: float, y: float, speed: float):
        """Drive straight to ``(x, y)`` at ``speed`` m/s with the heading held."""
        _, x0, y0, th = self.rows[-1]
        self._push(self.t + math.hypot(x - x0, y - y0) / speed, x, y, th)

    def face_towards(self, x: float, y: float, turn_rate: float):
        """Turn so that driving to ``(x, y)`` is forwards or backwards, whichever turn is shorter."""
        _, x0, y0, th = self.rows[-1]
        if math.hypot(x - x0, y - y0) < 1e-12:
            return
        phi = math.atan2(y - y0, x - x0)
        d = (phi - th + math.pi / 2) % math.pi - math.pi / 2  # in [-pi/2, pi/2)
        self.turn_to(th + d, turn_rate)

    def follow_steps(self, steps, xy, tau: float, turn_rate: float):
        """Append a timed path on a grid or lattice: ``steps`` are ``(k, node, axis)`` states, step ``k``
        starting at ``k * tau`` (s); between two states the module drives to ``xy(node)`` (m) with its heading
        held, or turns a quarter in place (the shorter way, at ``turn_rate`` rad/s), or waits.  Ends standing
        at the last state's time.  Returns the first step in which it moves, or None."""
        first = None
        for (k1, n1, a1), (k2, n2, a2) in itertools.pairwise(steps):
            if n2 != n1:
                self.wait_until(k1 * tau)
                x, y = xy(n2)
                self.goto(k2 * tau, x, y, self.pose[2])
            elif a2 != a1:
                self.wait_until(k1 * tau)
                th = self.pose[2]
                self.turn_to(min((th + math.pi / 2, th - math.pi / 2), key=abs), turn_rate)
            else:
                continue
            first = k1 if first is None else first
        self.wait_until(steps[-1][0] * tau)
        return first

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float)


def _position(track: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, track[:, 0], track[:, 1]), np.interp(t, track[:, 0], track[:, 2])])


def min_distance(a: np.ndarray, b: np.ndarray, t0: float = -math.inf, t1: float = math.inf) -> tuple[float, float]:
    """Exact minimum centre distance between two tracks over ``[t0, t1]``.

    On each interval between the merged breakpoints both centres move
    linearly, so the squared distance is a quadratic in t minimised in
    closed form.

    Returns
    -------
    (distance, time) : tuple of float
        Metres, and the first time (s) it is attained.
    """
    times = np.union1d(a[:, 0], b[:, 0])
    lo = max(t0, min(a[0, 0], b[0, 0]))
    hi = min(t1, max(a[-1, 0], b[-1, 0]))
    hi = max(hi, lo)
    times = np.concatenate([[lo], times[(times > lo) & (times < hi)], [hi]])
    p = _position(a, times) - _position(b, times)
    if len(times) == 1:
        return float(np.linalg.norm(p[0])), float(times[0])
    d0, d1 = p[:-1], p[1:]
    v = d1 - d0
    vv = (v * v).sum(axis=1)
    s = np.where(vv > 0, np.clip(-(d0 * v).sum(axis=1) / np.where(vv > 0, vv, 1), 0, 1), 0)
    closest = d0 + s[:, None] * v
    dist = np.linalg.norm(closest, axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), float(times[i] + s[i] * (times[i + 1] - times[i]))
