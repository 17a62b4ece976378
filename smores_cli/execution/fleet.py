"""The fleet interface: what the plan executive needs from the world (Sec. 3, 6).

The executive (:mod:`smores_cli.execution.executive`) runs a plan against a
:class:`Fleet`, and only against it: poses come in (a motion-capture feed),
wheel velocities and connector commands go out (and, in a deploy phase, DOF
positions: :mod:`smores_cli.execution.fleet_deploy`).  The PyBullet simulation
(:mod:`smores_cli.execution.sim.world`) and the UDP hardware link are two backends of
the same interface, so a plan that runs in one runs unchanged in the other.

Units: metres, radians, seconds; the world frame of the plan.  Faces are the
four EP-Faces of :class:`smores_cli.core.geometry.Face` (TOP +x, BOTTOM -x,
LEFT +y, RIGHT -y in the module's body frame).  A connection is reported as
``(a, face_a, b, face_b)`` with ``(a, face_a) <= (b, face_b)`` in
:func:`connection_key` order, so the same pair always reads the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from smores_cli.core import Face

__all__ = [
    "WHEEL_BASE",
    "WHEEL_RADIUS",
    "Fleet",
    "MocapSample",
    "WheelCommand",
    "floor_poses",
    "start_poses",
    "wheel_speeds",
]

WHEEL_BASE = 0.08  # m, distance between the LEFT and RIGHT wheel contact lines (the module width)
WHEEL_RADIUS = 0.025  # m, SMORES-EP's LEFT/RIGHT DOF wheels


@dataclass(frozen=True)
class MocapSample:
    """One motion-capture pose of one module: where the tracker saw it at ``t`` (s)."""

    module: object
    t: float
    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class WheelCommand:
    """Body velocities of one module (Eq. 4) and the wheel speeds that realise them.

    ``v`` m/s along the body x axis, ``omega`` rad/s about z; ``left``/``right``
    rad/s of the LEFT and RIGHT DOF wheels (see :func:`wheel_speeds`).
    """

    v: float
    omega: float
    left: float
    right: float


def wheel_speeds(v: float, omega: float, base: float = WHEEL_BASE, radius: float = WHEEL_RADIUS) -> WheelCommand:
    """Differential drive (Eq. 4): wheel speeds (rad/s) for body velocities ``v`` (m/s) and ``omega`` (rad/s)."""
    return WheelCommand(v, omega, (v - omega * base / 2) / radius, (v + omega * base / 2) / radius)


def start_poses(plan) -> dict:
    """``id -> (x, y, theta)`` of every module and helper on the plan's floor (m, rad): a fleet's start."""
    return floor_poses(plan.assignment.floor)


def floor_poses(floor) -> dict:
    """``id -> (x, y, theta)`` of every module and helper of a :class:`~smores_cli.core.model.Floor` (m, rad)."""
    poses = {m: tuple(float(v) for v in floor.modules.pose(m)) for m in floor.modules.ids}
    poses.update({h: tuple(float(v) for v in floor.helpers.pose(h)) for h in floor.helpers.ids})
    return poses


class Fleet(Protocol):
    """A fleet of modules and helpers the executive can drive.

    A backend advances its world only in :meth:`step`; between steps the
    executive reads poses and sends commands.  Nothing here blocks.
    """

    def ids(self) -> list:
        """Every module and helper id the fleet drives."""

    def time(self) -> float:
        """Seconds since the start of the run (simulated time in simulation, wall time on hardware)."""

    def mocap(self) -> dict:
        """``id -> MocapSample``: the latest pose the tracker reported for every id it sees."""

    def drive(self, module, v: float, omega: float) -> None:
        """Command body velocities (held until the next command; a backend may clip them to its limits)."""

    def set_connector(self, module, face: Face, on: bool) -> None:
        """Energise (``on``) or release an EP-Face; an energised face snaps to a face in its area of
        acceptance and a released one undocks."""

    def connections(self) -> set:
        """Connections the world holds now, each as :func:`connection_key`."""

    def set_joint(self, module, dof, angle: float) -> None:
        """Command a DOF (:class:`smores_cli.core.Dof`) to ``angle`` rad (a deploy phase; TILT within +-90 deg).
        Only a fleet that runs deploy phases needs it (the ideal and UDP fleets)."""

    def joint_angles(self) -> dict:
        """``id -> (left, right, pan, tilt)``: the DOF angles last reported, rad (with :meth:`set_joint`)."""

    def step(self, dt: float) -> None:
        """Let ``dt`` seconds pass (simulate them, or wait for them on hardware)."""

    def stop(self) -> None:
        """Stop every wheel now (also on errors and Ctrl-C)."""

