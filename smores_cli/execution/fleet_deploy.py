"""A deploy phase run through the fleet interface: DOF position commands over a fleet (``smores execute``).

Where the simulation stands the robot up in its articulated world (:mod:`smores_cli.execution.sim.articulated`),
a fleet of real or emulated modules is commanded through :meth:`~smores_cli.execution.fleet.Fleet.set_joint`:
every joint along its trajectory at :data:`CONTROL_HZ`, then held for :data:`SETTLE_TIME` while the modules
get there.  What comes back is what the modules report (their DOF angles, ``State.dofs``), so the outcome is
a joint-space one: the worst difference between a reported angle and its working angle, within
:data:`JOINT_TOLERANCE` for a successful deploy (the motion capture sees only the floor plane).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from smores_cli.core import Dof, id_key, joint_angles_at

from .joints import DOF_ORDER

__all__ = ["CONTROL_HZ", "JOINT_TOLERANCE", "SETTLE_TIME", "FleetDeployOutcome", "deploy_on_fleet"]

CONTROL_HZ = 40.0
"""DOF position commands per second (the protocol's command rate)."""
SETTLE_TIME = 1.0
"""s the joints are held at their working angles before they are read."""
JOINT_TOLERANCE = 0.02
"""rad: a deploy succeeds when every commanded joint reports its working angle within this."""
LOG_HZ = 20.0


@dataclass(frozen=True)
class FleetDeployOutcome:
    """What a deploy phase did on a fleet (:func:`deploy_on_fleet`).

    Attributes
    ----------
    deployed : bool
        Every commanded joint reported its working angle within ``JOINT_TOLERANCE``.
    joint_error : float
        rad, the worst ``|reported - working|`` over the commanded joints.
    errors : Mapping
        ``(module, Dof) -> rad``, topology ids.
    duration, sim_time, wall_time : float
        s: the trajectories' length; fleet seconds and wall seconds the phase took (settling included).
    message : str
    """

    deployed: bool
    joint_error: float
    errors: Mapping
    duration: float
    sim_time: float
    wall_time: float
    message: str

    @property
    def realtime_factor(self) -> float | None:
        return self.sim_time / self.wall_time if self.wall_time > 0 else None


def deploy_on_fleet(fleet, trajectories: Mapping, duration: float, working: Mapping | None = None, *,
                    mapping: Mapping | None = None, log=None, settle: float = SETTLE_TIME,
                    tolerance: float = JOINT_TOLERANCE) -> FleetDeployOutcome:
    """Command ``trajectories`` (``(module, Dof) -> ndarray (k, 2)`` of ``(t s, angle rad)``) on ``fleet``.

    Parameters
    ----------
    fleet : Fleet
        Started; it advances in :meth:`~smores_cli.execution.fleet.Fleet.step`.
    duration : float
        s the trajectories take.
    working : Mapping, optional
        ``module -> JointAngles``; default the trajectories' last angles.
    mapping : Mapping, optional
        ``topology id -> fleet id`` (a plan's assignment); default the same ids.
    log : RunLog, optional
        Joint states (``/modules/<id>/joints``, torques 0: not measured) at :data:`LOG_HZ`, at fleet time.
    """
    mapping = mapping or {}
    tracks = [(m, Dof(d), np.asarray(rows, dtype=float)) for (m, d), rows in trajectories.items()]
    goal = {(m, d): float(rows[-1, 1]) for m, d, rows in tracks}
    if working:
        goal = {(m, d): float(working[m].of(d)) if m in working else a for (m, d), a in goal.items()}
    t0, wall, dt = fleet.time(), time.perf_counter(), 1.0 / CONTROL_HZ
    steps = max(0, math.ceil((float(duration) + float(settle)) / dt - 1e-9))
    every = max(1, round(CONTROL_HZ / LOG_HZ))
    for i in range(steps + 1):
        t = i * dt
        for (m, d), angle in joint_angles_at(trajectories, t).items():
            fleet.set_joint(mapping.get(m, m), d, angle)
        if log is not None and (i % every == 0 or i == steps):
            _log(log, fleet)
        if i < steps:
            fleet.step(dt)
    reported = fleet.joint_angles()
    errors = {}
    for (m, d), a in sorted(goal.items(), key=lambda x: (id_key(x[0][0]), x[0][1].value)):
        angles = reported.get(mapping.get(m, m))
        errors[(m, d)] = math.inf if angles is None else abs(angles[DOF_ORDER.index(d)] - a)
    worst = max(errors.values(), default=0.0)
    deployed = worst <= tolerance
    if deployed:
        message = f"deployed: every joint within {math.degrees(worst):.2f} deg of its working angle"
    else:
        (m, d) = max(errors, key=errors.get)
        message = (f"not deployed: the {d.value} of module {m} reports {math.degrees(worst):.1f} deg from its "
                   f"working angle (tolerance {math.degrees(tolerance):.1f} deg)")
    return FleetDeployOutcome(deployed, worst, errors, float(duration), fleet.time() - t0,
                              time.perf_counter() - wall, message)


def _log(log, fleet) -> None:
    t = fleet.time()
    zero = dict.fromkeys(("left", "right", "pan", "tilt"), 0.0)
    for m, angles in fleet.joint_angles().items():
        log.joints(t, m, dict(zip(("left", "right", "pan", "tilt"), angles, strict=True)), zero)
