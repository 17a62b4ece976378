"""An ideal fleet: exact differential-drive kinematics (Eq. 4) and ideal EP-Face connectors.

A :class:`~smores_cli.execution.fleet.Fleet` without physics: every free module
integrates its commanded ``(v, omega)`` exactly; an energised face snaps to a
face of another module in its area of acceptance (Sec. 3: within 4 mm along
the normal, 7 mm across it, normals opposed within 10 degrees); a module
connected to the structure stands still; a module lifted by a helper's TOP
(Sec. 5.3.3) moves rigidly with the helper, and a helper holding a module
that has joined the structure cannot move until it lets go.  Bodies do not
collide: the plans' own safety (checked by :mod:`smores_cli.verify.checking`) is
what keeps them apart.

It is what the executive's tests and the UDP emulator run against; the
PyBullet world (:mod:`smores_cli.execution.sim.world`) adds contact physics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from smores_cli.core import (
    Face,
    compose,
    connection_key,
    id_key,
    mates,
    relative,
    wrap_angle,
)

from .fleet import MocapSample
from .joints import JointTracker

__all__ = ["IdealFleet", "mates"]  # mates, the area of acceptance (Sec. 3): smores_cli.core.geometry


def _mated(pose_a, face_a: Face, face_b: Face, width: float) -> np.ndarray:
    """The pose of a module whose ``face_b`` is mated exactly to ``face_a`` of a module at ``pose_a``."""
    na = pose_a[2] + face_a.angle
    th = float(wrap_angle(na + math.pi - face_b.angle))
    return np.array([pose_a[0] + width * math.cos(na), pose_a[1] + width * math.sin(na), th])


class IdealFleet:
    """Modules and helpers on an ideal floor.

    Parameters
    ----------
    poses : dict
        ``id -> (x, y, theta)`` at the start (m, rad), modules and helpers.
    helpers : iterable
        Ids of helping modules.
    module_width : float
        w, metres.
    connections : iterable
        ``(a, face_a, b, face_b)`` held at the start.
    seed, pose_noise, heading_noise
        Motion-capture noise (Gaussian, m and rad), reproducible per seed.
    max_speed, max_turn_rate : float
        Commands are clipped to these (m/s, rad/s).
    """

    def __init__(self, poses: dict, helpers=(), module_width: float = 0.08, connections=(), seed: int = 0,
                 pose_noise: float = 0.0, heading_noise: float = 0.0, max_speed: float = 0.2,
                 max_turn_rate: float = 3.0, mocap_hz: float = 100.0):
        self._ids = sorted(poses, key=id_key)
        self._index = {e: i for i, e in enumerate(self._ids)}
        # poses as one array (numpy over all bodies per substep); ``pose[e]`` is a view of e's row
        self._poses = np.array([poses[e] for e in self._ids], dtype=float).reshape(-1, 3)
        self.pose = {e: self._poses[i] for i, e in enumerate(self._ids)}
        self.helpers = set(helpers)
        self.width = module_width
        self._v = np.zeros(len(self._ids))  # commanded (v, omega) of every body, clipped
        self._omega = np.zeros(len(self._ids))
        self.on: set = set()  # energised (id, face)
        self.held: dict = {}  # connection key -> None
        for a, fa, b, fb in connections:
            self.held[connection_key(a, fa, b, fb)] = None
        self.carry: dict = {}  # lifted module -> (helper, its pose in the helper's frame)
        self._changed = 0  # counts the changes of ``held`` and ``carry``: what is worked out from them is cached
        self._frozen = self._faces_used = None
        self.rng = np.random.default_rng(seed)
        self.noise = (pose_noise, heading_noise)
        self.limits = (max_speed, max_turn_rate)
        self.t = 0.0
        self.mocap_period = 1.0 / mocap_hz
        self._next_mocap = 0.0
        self._seen = None  # (time, (n, 3) poses seen by the motion capture)
        self._samples: dict | None = None  # built from _seen when asked for
        self.joints = JointTracker(self._ids)  # PAN and TILT (and wheel angles when set): docs/joints.md
        self._sample()

    # -- Fleet --------------------------------------------------------------------------------------------
    def ids(self) -> list:
        return list(self._ids)

    def time(self) -> float:
        return self.t

    def mocap(self) -> dict:
        if self._samples is None:
            t, seen = self._seen
            self._samples = {e: MocapSample(e, t, float(x), float(y), float(th))
                             for e, (x, y, th) in zip(self._ids, seen.tolist())}
        return dict(self._samples)

    def drive(self, module, v: float, omega: float) -> None:
        vmax, wmax = self.limits
        i = self._index[module]
        self._v[i], self._omega[i] = max(-vmax, min(vmax, v)), max(-wmax, min(wmax, omega))

    def set_connector(self, module, face: Face, on: bool) -> None:
        key = (module, Face(face))
        if on:
            self.on.add(key)
            return
        self.on.discard(key)
        for c in [c for c in self.held if (c[0], c[1]) == key or (c[2], c[3]) == key]:
            other = (c[2], c[3]) if (c[0], c[1]) == key else (c[0], c[1])
            if other not in self.on:
                del self.held[c]
        self.carry = {m: hp for m, hp in self.carry.items() if self._holds(hp[0], m)}
        self._changed += 1

    def connections(self) -> set:
        return set(self.held)

    def set_joint(self, module, dof, angle: float) -> None:
        """Command a DOF's angle (rad): it turns there at :data:`~smores_cli.execution.joints.JOINT_SPEED`."""
        self.joints.command(module, dof, angle)

    def joint_angles(self) -> dict:
        """``id -> (left, right, pan, tilt)`` now, rad."""
        return {e: self.joints.angles(e) for e in self._ids}

    def step(self, dt: float) -> None:
        self.joints.step(dt)
        n = max(1, round(dt / 0.005))
        for _ in range(n):
            self._integrate(dt / n)
            self._snap()
            self.t += dt / n
            if self.t + 1e-12 >= self._next_mocap:
                self._sample()

    def stop(self) -> None:
        self._v[:] = 0.0
        self._omega[:] = 0.0

    @property
    def cmd(self) -> Mapping:
        """``id -> (v, omega)``, the commands held (m/s, rad/s, clipped): a read-only view."""
        return _Commands(self._index, self._v, self._omega)

    # -- ground truth (tests and logs only) -----------------------------------------------------------------
    def true_poses(self) -> dict:
        return {e: tuple(float(x) for x in p) for e, p in self.pose.items()}

    def lifted(self) -> set:
        return set(self.carry)

    # -- world ------------------------------------------------------------------------------------------------
    def _holds(self, helper, m) -> bool:
        return any({(c[0], c[1]), (c[2], c[3])} >= {(helper, Face.TOP)} and m in (c[0], c[2]) for c in self.held)

    def _is_lift(self, c) -> bool:
        return (c[0] in self.helpers and c[1] == Face.TOP) or (c[2] in self.helpers and c[3] == Face.TOP)

    def _in_structure(self, e) -> bool:
        """A module with a connection other than a helper's lift."""
        return e in self._roles()[0]

    def _roles(self) -> tuple:
        """``(joined, frozen, free rows)``: the modules in a structure, who cannot move (they and the helpers
        holding one of them), the rows of the bodies free to move; cached while the connections stand."""
        key = self._changed
        if self._frozen is None or self._frozen[0] != key:
            joined = {x for c in self.held if not self._is_lift(c) for x in (c[0], c[2])} - self.helpers
            frozen = joined | {h for m, (h, _) in self.carry.items() if m in joined}
            free = np.array([e not in self.carry and e not in frozen for e in self._ids], dtype=bool)
            self._frozen = (key, joined, frozen, np.flatnonzero(free))
        return self._frozen[1:]

    def _integrate(self, dt):
        """Exact Eq. 4 over ``dt`` seconds for every body free to move (one numpy pass): straight where
        omega = 0, else the arc; lifted modules then follow their helpers rigidly."""
        _, frozen, free = self._roles()
        p, v, om = self._poses[free], self._v[free], self._omega[free]
        moving = (v != 0.0) | (om != 0.0)
        if moving.any():
            p, v, om, rows = p[moving], v[moving], om[moving], free[moving]
            th0 = p[:, 2]
            th1 = th0 + om * dt
            arc = np.abs(om) >= 1e-12
            safe = np.where(arc, om, 1.0)
            dx = np.where(arc, v / safe * (np.sin(th1) - np.sin(th0)), v * np.cos(th0) * dt)
            dy = np.where(arc, -v / safe * (np.cos(th1) - np.cos(th0)), v * np.sin(th0) * dt)
            self._poses[rows, 0] += dx
            self._poses[rows, 1] += dy
            self._poses[rows, 2] = np.where(arc, th1, th0)
        for m, (h, local) in self.carry.items():
            if m not in frozen:
                self.pose[m][:] = compose(self.pose[h], local[None, :])[0]

    def _snap(self):
        free_faces = self.on - self._used() if self.on else ()
        if not free_faces:
            return
        used = None
        for e, face in sorted(free_faces, key=lambda k: (id_key(k[0]), k[1].value)):  # faces still free
            gap = np.hypot(*(self._poses[:, :2] - self.pose[e][:2]).T)
            for i in np.flatnonzero(gap <= 1.5 * self.width).tolist():
                o = self._ids[i]
                if o == e:
                    continue
                for of in Face:
                    key = connection_key(e, face, o, of)
                    used = self._used() if used is None else used
                    if key in self.held or (e, face) in used or (o, of) in used:
                        continue
                    if mates(self.pose[e], face, self.pose[o], of, self.width):
                        self.held[key] = None
                        self._changed += 1  # before _in_structure looks at the roles
                        used = None
                        if e in self.helpers and face == Face.TOP and not self._in_structure(o):
                            self.pose[o][:] = _mated(self.pose[e], face, of, self.width)  # lifted onto the helper
                            self.carry[o] = (e, relative(self.pose[e], self.pose[o][None, :])[0])
                            self._changed += 1  # and after the carry changed
                        else:  # the faces pull the energised module home
                            self.pose[e][:] = _mated(self.pose[o], of, face, self.width)

    def _used(self) -> set:
        """The faces in a connection (cached while the connections stand)."""
        if self._faces_used is None or self._faces_used[0] != self._changed:
            used = {(c[0], c[1]) for c in self.held} | {(c[2], c[3]) for c in self.held}
            self._faces_used = (self._changed, used)
        return self._faces_used[1]

    def _sample(self):
        """What the motion capture sees now: every pose with Gaussian noise (one draw of three per body, in
        id order), headings wrapped."""
        sp, sh = self.noise
        seen = self._poses.copy()
        if sp or sh:
            seen += self.rng.normal(0.0, 1.0, seen.shape) * (sp, sp, sh)
        seen[:, 2] = wrap_angle(seen[:, 2])
        self._seen, self._samples = (self.t, seen), None
        self._next_mocap = self.t + self.mocap_period


class _Commands(Mapping):
    """The commands of an :class:`IdealFleet` as ``id -> (v, omega)``, read from its arrays."""

    def __init__(self, index: dict, v: np.ndarray, omega: np.ndarray):
        self._index, self._v, self._omega = index, v, omega

    def __getitem__(self, module) -> tuple:
        i = self._index[module]
        return float(self._v[i]), float(self._omega[i])

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)
