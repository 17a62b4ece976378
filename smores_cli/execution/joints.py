"""Joint positions that track their commands at a bounded speed: the DOFs of a fleet without physics (Sec. 3).

:class:`JointTracker` holds the four DOF angles (LEFT, RIGHT, PAN, TILT, the protocol's order) of every module
and moves each toward its commanded angle at no more than :data:`JOINT_SPEED`, with TILT's command clipped to
its +-90 deg (:data:`~smores_cli.core.TILT_LIMIT`), the limits of the articulated world
(:mod:`smores_cli.execution.sim.articulated`) without its torques.  The ideal fleet, and so ``smores emulate``,
report these angles.
"""

from __future__ import annotations

import numpy as np

from smores_cli.core import TILT_LIMIT, Dof

__all__ = ["DOF_ORDER", "JOINT_SPEED", "JointTracker"]

JOINT_SPEED = 1.0
"""rad/s: the fastest a DOF turns toward its command (assumed; SMORES-EP's joints turn about a radian a second)."""
DOF_ORDER = (Dof.LEFT, Dof.RIGHT, Dof.PAN, Dof.TILT)
"""Columns of :meth:`JointTracker.angles`: the protocol's DOF order (``protocol.DOF_NAMES``)."""
_COLUMN = {d: i for i, d in enumerate(DOF_ORDER)}


class JointTracker:
    """The four DOF angles of each of ``ids``, tracking their commands (rad, rad/s).

    Parameters
    ----------
    ids : iterable
        Module ids; every angle and command starts at 0, the flat posture.
    speed : float
        rad/s, the largest rate of any DOF.
    """

    def __init__(self, ids, speed: float = JOINT_SPEED):
        self._row = {m: i for i, m in enumerate(ids)}
        self._angle = np.zeros((len(self._row), len(DOF_ORDER)))
        self._target = np.zeros_like(self._angle)
        self.speed = float(speed)

    def command(self, module, dof: Dof, angle: float) -> None:
        """Command ``module``'s ``dof`` to ``angle`` (rad; TILT clipped to +-90 deg)."""
        dof = Dof(dof)
        angle = float(angle)
        if not np.isfinite(angle):
            raise ValueError(f"joint angle {angle!r} is not finite")
        if dof is Dof.TILT:
            angle = min(max(angle, -TILT_LIMIT), TILT_LIMIT)
        self._target[self._row[module], _COLUMN[dof]] = angle

    def reset(self, module, dof: Dof, angle: float) -> None:
        """Set ``module``'s ``dof`` to ``angle`` at once (a wheel's angle re-zeroed, or integrated from its speed)."""
        i, j = self._row[module], _COLUMN[Dof(dof)]
        self._angle[i, j] = self._target[i, j] = float(angle)

    def step(self, dt: float) -> None:
        """Let ``dt`` seconds pass: every angle moves toward its command by at most ``speed * dt``."""
        reach = self.speed * max(0.0, float(dt))
        self._angle += np.clip(self._target - self._angle, -reach, reach)

    def angles(self, module) -> tuple:
        """``(left, right, pan, tilt)`` of ``module`` now, rad."""
        return tuple(float(a) for a in self._angle[self._row[module]])
