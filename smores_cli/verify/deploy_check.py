"""An independent check of a deploy phase (``smores deploy``, issue 18): re-sampled, not the planner's word.

:func:`check_deployment` re-derives from a :class:`~smores_cli.core.Deployment`
and the topology alone what the deploy phase promises, on its own samples
(uniform in time, no joint that moves modules turning more than
:data:`CHECK_STEP` between two, every trajectory row included), not the
planner's stages:

``trajectory``
    every row is finite, times strictly increase from ``(0, 0)`` (the flat
    angle), the last row is at the working angle, the last time of any
    trajectory is the duration; every joint whose working angle is not 0 has
    a trajectory;
``speed``
    no segment turns a joint faster than the limit given here (not the one
    the deployment declares);
``range``
    no TILT beyond +-90 deg (Sec. 3);
``collision``, ``floor``, ``stability``, ``load``
    at every sample, the structure on the floor with round housings
    (:func:`~smores_cli.core.working_pose`): no two unconnected modules
    interpenetrating, no module below the floor, the centre of mass strictly
    over the support polygon, every joint torque and EP-Face load within its
    limit.

It uses only :mod:`smores_cli.core`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smores_cli.core import (
    JOINT_SPEED,
    SMORES_EP,
    TILT_LIMIT,
    ConnectionLoad,
    Dof,
    JointLoad,
    angles_at,
    below_floor,
    housings,
    load_ratio,
    overload_text,
    working_pose,
)

__all__ = ["CHECK_STEP", "DEPLOY_KINDS", "DeployCheck", "DeployViolation", "check_deployment"]

CHECK_STEP = 0.01
"""Most joint motion between two of the checker's samples, rad (half the planner's step)."""

DEPLOY_KINDS = ("trajectory", "speed", "range", "collision", "floor", "stability", "load")


@dataclass(frozen=True)
class DeployViolation:
    """One broken promise of a deploy phase: its kind (:data:`DEPLOY_KINDS`), a sentence, when (s) if timed."""

    kind: str
    message: str
    time: float | None = None


@dataclass(frozen=True)
class DeployCheck:
    """What :func:`check_deployment` found.

    Attributes
    ----------
    violations : tuple of DeployViolation
        The first of each kind, in :data:`DEPLOY_KINDS` order.
    samples : int
        Instants checked.
    peak_joint : JointLoad or None
        The highest torque / limit over every sample (with the time in ``peak_joint_time``).
    peak_connection : ConnectionLoad or None
        The highest pull / limit or bending / limit over every sample.
    peak_joint_time, peak_connection_time : float or None
        s.
    least_margin : float
        The smallest stability margin, m (nan when the trajectories were not sampled).
    step : float
        Most joint motion between two samples, rad.
    """

    violations: tuple
    samples: int
    peak_joint: JointLoad | None
    peak_connection: ConnectionLoad | None
    peak_joint_time: float | None
    peak_connection_time: float | None
    least_margin: float
    step: float = CHECK_STEP

    @property
    def ok(self) -> bool:
        return not self.violations


def _trajectory_violations(deployment, joint_speed: float) -> list:
    out = []
    for (m, dof), rows in deployment.trajectories.items():
        dof = Dof(dof)
        name = f"{dof.value} of module {m!r}"
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 2 or len(rows) < 2 or not np.isfinite(rows).all():
            out.append(DeployViolation("trajectory", f"{name}: rows are not at least two finite (t, angle) pairs"))
            continue
        t, a = rows[:, 0], rows[:, 1]
        if t[0] != 0 or a[0] != 0:
            out.append(DeployViolation("trajectory", f"{name} starts at ({t[0]:g} s, {a[0]:g} rad), not at "
                                                     "(0, 0), the flat posture"))
        if (np.diff(t) <= 0).any():
            out.append(DeployViolation("trajectory", f"{name}: times do not strictly increase"))
            continue
        goal = deployment.working.get(m)
        goal = 0.0 if goal is None else goal.of(dof)
        if abs(a[-1] - goal) > 1e-9:
            out.append(DeployViolation("trajectory", f"{name} ends at {a[-1]:g} rad, not at its working angle "
                                                     f"{goal:g} rad", float(t[-1])))
        rate = np.abs(np.diff(a)) / np.diff(t)
        if rate.max() > joint_speed * (1 + 1e-9):
            i = int(rate.argmax())
            out.append(DeployViolation("speed", f"{name} turns at {rate[i]:.3f} rad/s from t = {t[i]:.2f} s, over "
                                                f"the limit {joint_speed:g} rad/s", float(t[i])))
        if dof is Dof.TILT and np.abs(a).max() > TILT_LIMIT + 1e-5:
            out.append(DeployViolation("range", f"{name} reaches {np.abs(a).max():.4f} rad, beyond +-90 deg"))
    for m, angles in deployment.working.items():
        for dof in Dof:
            if angles.of(dof) != 0 and (m, dof) not in deployment.trajectories:
                out.append(DeployViolation("trajectory", f"{dof.value} of module {m!r} has a working angle "
                                                         f"{angles.of(dof):g} rad but no trajectory"))
    last = max((float(np.asarray(r)[-1, 0]) for r in deployment.trajectories.values()), default=0.0)
    if abs(last - deployment.duration) > 1e-9:
        out.append(DeployViolation("trajectory", f"the duration is {deployment.duration:g} s but the last "
                                                 f"trajectory row is at {last:g} s"))
    return out


def _times(unfolding, deployment) -> np.ndarray:
    """Sample instants: uniform, no joint that moves modules (its face holds a connection) turning more than
    :data:`CHECK_STEP` apart, plus every row's time."""
    held = {(c.a, c.face_a) for c in unfolding.topology.connections} | {
        (c.b, c.face_b) for c in unfolding.topology.connections}
    rates = [np.abs(np.diff(r[:, 1])) / np.diff(r[:, 0]) for (m, d), r in deployment.trajectories.items()
             if (m, Dof(d).face) in held]
    fastest = max((float(x.max()) for x in rates if len(x)), default=0.0)
    n = max(1, math.ceil(deployment.duration * fastest / CHECK_STEP))
    rows = [r[:, 0] for r in deployment.trajectories.values()]
    return np.unique(np.concatenate([np.linspace(0.0, deployment.duration, n + 1), *rows]))


def check_deployment(unfolding, deployment, model=SMORES_EP, joint_speed: float = JOINT_SPEED) -> DeployCheck:
    """Check ``deployment`` of the topology ``unfolding`` (module docstring).

    Parameters
    ----------
    unfolding : Unfolding
        The topology, rooted as assembled.
    deployment : Deployment
    model : ModuleModel
        The modules' masses and limits.
    joint_speed : float
        The joints' speed limit, rad/s.

    Returns
    -------
    DeployCheck
    """
    found = _trajectory_violations(deployment, joint_speed)
    if found:
        return DeployCheck(tuple(found), 0, None, None, None, None, math.nan)
    times = _times(unfolding, deployment)
    peak_j = peak_c = None
    tj = tc = None
    least = math.inf
    for t in times:
        t = float(t)
        wp = working_pose(unfolding, angles_at(deployment, t), model, round_housings=True)
        for c in wp.collisions:
            found.append(DeployViolation("collision", f"modules {c.a!r} and {c.b!r} interpenetrate by "
                                                      f"{c.depth * 1000:.1f} mm at t = {t:.3f} s", t))
        for m, depth in below_floor(housings(wp.posture)):
            found.append(DeployViolation("floor", f"module {m!r} is {depth * 1000:.1f} mm below the floor at "
                                                  f"t = {t:.3f} s", t))
        least = min(least, wp.margin)
        if not wp.stable:
            found.append(DeployViolation("stability", f"the centre of mass is {-wp.margin * 1000:.1f} mm outside "
                                                      f"the support polygon at t = {t:.3f} s", t))
        for load in (*wp.joint_loads, *wp.connection_loads):
            if load.overloaded:
                found.append(DeployViolation("load", f"{overload_text(load)} at t = {t:.3f} s", t))
        for load in wp.joint_loads:
            if peak_j is None or load_ratio(load) > load_ratio(peak_j):
                peak_j, tj = load, t
        for load in wp.connection_loads:
            if peak_c is None or load_ratio(load) > load_ratio(peak_c):
                peak_c, tc = load, t
    first = {}
    for v in found:
        first.setdefault(v.kind, v)
    return DeployCheck(tuple(first[k] for k in DEPLOY_KINDS if k in first), len(times), peak_j, peak_c, tj, tc,
                       least)
