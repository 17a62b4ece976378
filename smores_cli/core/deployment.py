"""The deploy phase: joint trajectories from the flat assembly (Eq. 2) to the working pose (issue 18).

The paper assembles every target flat on the floor and then shows the robot
working; it requires targets to respect "the connector and actuator
limitations when lifting many modules" (Sec. 4.1).  :func:`plan_deployment`
orders and times the joint motions from the all-zero posture to the
topology's ``joints:`` so that, at every sampled instant, the structure placed
on the floor (:func:`smores_cli.core.statics.working_pose` with round
housings: a module turning on its axle rolls on its wheels) is

* statically stable (centre of mass strictly over the support polygon),
* free of self-collision (no two unconnected modules' boxes interpenetrate by
  more than :data:`~smores_cli.core.statics.COLLISION_TOLERANCE`) and above
  the floor,
* within every joint's torque and every EP-Face's pull and bending limit
  (:class:`~smores_cli.core.dofs.ModuleModel`).

*Strategy.*  The moving joints (those whose working angle is not 0) are
grouped into stages run one after another; within a stage every joint moves
linearly from 0 to its working angle, all starting and ending together, so
that the one with the longest way moves at the joint speed limit
(:data:`JOINT_SPEED`, 0.5 rad/s, an assumption: about 5 rpm, slower than the
hardware's wheels so that the motion stays quasi-static).  The stagings tried,
shortest first (:func:`stagings`): all joints at once; by depth in the tree,
the deepest (distal) modules' joints first; by depth, proximal first; one
joint at a time, distal first; one at a time, proximal first.  The first
staging whose every sample passes is the deployment.  Samples are taken so
that no joint moves more than :data:`STEP` (0.02 rad, 1.1 deg) between two
of them, at the start and end of every stage included (a joint whose face
holds no connection turns a bare face and moves no module: it sets no step).

The statics are quasi-static (no inertia) and the floor is flat; the plan is
re-checked by :func:`smores_cli.verify.check_deployment`, on its own samples.
Frozen dataclasses and numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .dofs import SMORES_EP, Dof, JointAngles, ModuleModel
from .errors import PlanningError
from .model import id_key
from .statics import overload_text, working_pose

__all__ = ["JOINT_SPEED", "STEP", "Deployment", "angles_at", "joint_angles_at", "moving_joints", "plan_deployment",
           "posture_problem", "stagings"]

JOINT_SPEED = 0.5
"""Default joint speed limit, rad/s (every DOF; an assumption, module docstring)."""

STEP = 0.02
"""Most joint motion between two checked samples, rad (1.1 deg)."""

_DOFS = (Dof.TILT, Dof.PAN, Dof.LEFT, Dof.RIGHT)


@dataclass(frozen=True)
class Deployment:
    """A deploy phase (smores.deploy/1 in memory): joint trajectories from the flat posture to the working pose.

    Attributes
    ----------
    trajectories : Mapping
        ``(module id, Dof) -> ndarray (k, 2)``: rows ``(t, angle)``, t in seconds from the deploy's start,
        increasing, angles in radians, piecewise linear; the first row is ``(0, 0)`` (the flat angle), the
        last at the working angle, held after it.  Only joints that move.
    duration : float
        s, the last time of any trajectory (0 when nothing moves).
    working : Mapping
        ``module id -> JointAngles``: the working pose.
    joint_speed : float
        The joint speed limit the motion was timed with, rad/s.
    staging : str
        Which staging of :func:`stagings` it is ('' when nothing moves).
    """

    trajectories: Mapping
    duration: float
    working: Mapping
    joint_speed: float = JOINT_SPEED
    staging: str = ""


def angles_at(deployment: Deployment, t: float) -> dict:
    """Every module's joint angles at ``t`` seconds of the deploy (linear between rows, held after the last).

    Returns
    -------
    dict
        ``module -> JointAngles`` for the modules of ``working`` and of the trajectories.
    """
    values = {m: {} for m in deployment.working}
    for (m, dof), angle in joint_angles_at(deployment.trajectories, t).items():
        values.setdefault(m, {})[dof.key] = angle
    return {m: JointAngles(**v) for m, v in values.items()}


def joint_angles_at(trajectories, t: float) -> dict:
    """``(module, Dof) -> angle`` (rad) of every trajectory at ``t`` seconds of the deploy (linear between
    rows, held after the last): what a fleet or a simulated world commands at ``t``."""
    return {(m, Dof(dof)): float(np.interp(t, rows[:, 0], rows[:, 1]))
            for (m, dof), rows in ((k, np.asarray(r, dtype=float)) for k, r in trajectories.items())}


def moving_joints(working: Mapping) -> tuple:
    """``((module, Dof, working angle), ...)`` of every joint whose working angle is not 0, modules in
    :func:`~smores_cli.core.model.id_key` order, DOFs TILT, PAN, LEFT, RIGHT."""
    return tuple((m, d, float(working[m].of(d))) for m in sorted(working, key=id_key) for d in _DOFS
                 if working[m].of(d) != 0)


def stagings(unfolding, joints: tuple) -> list:
    """The candidate stagings of ``joints`` (:func:`moving_joints`), as ``[(name, stages)]``, the shortest first;
    a stage is a tuple of joints that move together.  Duplicates (the same stages) are dropped."""
    depth = unfolding.tree.depth
    levels = sorted({depth[m] for m, _, _ in joints})
    by_level = [tuple(j for j in joints if depth[j[0]] == lv) for lv in levels]
    distal = sorted(joints, key=lambda j: -depth[j[0]])
    proximal = sorted(joints, key=lambda j: depth[j[0]])
    out, seen = [], set()
    for name, stages in (("all at once", (joints,)), ("distal first", tuple(reversed(by_level))),
                         ("proximal first", tuple(by_level)), ("one at a time, distal first", tuple((j,) for j in distal)),
                         ("one at a time, proximal first", tuple((j,) for j in proximal))):
        if stages not in seen:
            seen.add(stages)
            out.append((name, stages))
    return out


def _joint_name(module, dof) -> str:
    return f"{Dof(dof).value} of module {module!r}"


def posture_problem(unfolding, angles: Mapping, model: ModuleModel = SMORES_EP) -> str | None:
    """What keeps the structure at joint ``angles`` from standing within its limits (module docstring), or None.

    The first of: a self-collision (the pair and depth), instability (how far the centre of mass is outside the
    support polygon), an overload (the worst, load against limit).
    """
    wp = working_pose(unfolding, angles, model, round_housings=True)
    if wp.collisions:
        c = wp.collisions[0]
        return f"modules {c.a!r} and {c.b!r} interpenetrate by {c.depth * 1000:.1f} mm"
    if not wp.stable:
        on = ", ".join(map(repr, wp.contacts))
        return (f"the centre of mass is {-wp.margin * 1000:.1f} mm outside the support polygon of modules {on} "
                "on the floor (it tips over)")
    over = wp.overloads()
    if over:
        return overload_text(over[0])
    return None


def _timed(stages: tuple, speed: float) -> tuple[list, float]:
    """``[(start, end, stage)]`` and the total duration, s: each stage as long as its longest way at ``speed``."""
    out, t = [], 0.0
    for stage in stages:
        span = max(abs(a) for _, _, a in stage) / speed
        out.append((t, t + span, stage))
        t += span
    return out, t


def _deployment(timed: list, duration: float, working: Mapping, speed: float, name: str) -> Deployment:
    trajectories = {}
    for start, end, stage in timed:
        for m, dof, angle in stage:
            rows = [(0.0, 0.0)] + ([(start, 0.0)] if start > 0 else []) + [(end, angle)]
            trajectories[(m, dof)] = np.array(rows, dtype=float)
    return Deployment(trajectories, duration, dict(working), speed, name)


def _moves_modules(unfolding, module, dof) -> bool:
    """Whether ``dof`` of ``module`` moves modules: its face holds a connection (else it turns a bare face)."""
    face = Dof(dof).face
    return any((c.a == module and c.face_a is face) or (c.b == module and c.face_b is face)
               for c in unfolding.topology.connections)


def _first_problem(unfolding, deployment: Deployment, timed: list, model, step: float):
    """``(t, message)`` of the first sample of ``deployment`` that fails, or None; samples no more than ``step``
    rad of any joint that moves modules apart (a joint turning a bare face changes no posture), every stage's
    end included."""
    for start, end, stage in timed:
        way = max((abs(a) for m, d, a in stage if _moves_modules(unfolding, m, d)), default=0.0)
        n = max(1, math.ceil(way / step))
        for i in range(1, n + 1):
            t = start + (end - start) * i / n
            angles = angles_at(deployment, t)
            problem = posture_problem(unfolding, angles, model)
            if problem is not None:
                moving = ", ".join(f"{_joint_name(m, d)} at {angles[m].of(d):.3f} rad" for m, d, _ in stage)
                return t, f"at t = {t:.2f} s ({moving}): {problem}"
    return None


def plan_deployment(unfolding, working_angles: Mapping, model: ModuleModel = SMORES_EP,
                    joint_speed: float = JOINT_SPEED, step: float = STEP) -> Deployment:
    """Order and time the joint motions from the flat posture to ``working_angles`` (module docstring).

    Parameters
    ----------
    unfolding : Unfolding
        The validated topology, rooted as it was assembled.
    working_angles : Mapping
        ``module -> JointAngles``, radians (the topology's ``joints``).
    model : ModuleModel
    joint_speed : float
        Fastest any joint turns, rad/s.
    step : float
        Most joint motion between two checked samples, rad.

    Returns
    -------
    Deployment
        Empty, of duration 0, when every working angle is 0.

    Raises
    ------
    PlanningError
        When the working pose itself, or every staging tried, fails: names the joint, load and limit, the pair
        of modules that collide, or the support the structure tips off, and when.
    """
    working = dict(working_angles)
    joints = moving_joints(working)
    if not joints:
        return Deployment({}, 0.0, working, joint_speed, "")
    final = posture_problem(unfolding, working, model)
    if final is not None:
        raise PlanningError(f"no deploy motion: the working pose itself fails: {final}", field="joints",
                            expected="a working pose within the limits (docs/joints.md)")
    best = None
    tried = stagings(unfolding, joints)
    for name, stages in tried:
        timed, duration = _timed(stages, joint_speed)
        deployment = _deployment(timed, duration, working, joint_speed, name)
        failure = _first_problem(unfolding, deployment, timed, model, step)
        if failure is None:
            return deployment
        progress = failure[0] / duration
        if best is None or progress > best[0]:
            best = (progress, name, failure[1])
    _, name, message = best
    raise PlanningError(f"no deploy motion found ({len(tried)} stagings tried); the one that gets furthest, "
                        f"{name}, fails {message}", field="joints",
                        expected="a motion that keeps every sample stable, collision-free and within the limits "
                                 "(docs/joints.md)")

