"""The whole planning pipeline of Sec. 5 as pure functions.

``plan = route(sequence(assign(unfold(validate(topology)), floor)))``; each
step is also a CLI subcommand so the pipeline can be run piecewise through
files.  Routed plans are verified by the independent checker
(:mod:`smores_cli.verify.checking`) before they are returned: a plan that collides
is never produced; so are deploy phases (:func:`deploy`, by
:func:`smores_cli.verify.check_deployment`).
"""

from __future__ import annotations

import math

import numpy as np

from smores_cli.core import (
    JOINT_SPEED,
    SMORES_EP,
    Assignment,
    Floor,
    InputError,
    Kinematics,
    Plan,
    PlanningError,
    Poses,
    Topology,
    Unfolding,
    assign,
    check_floor,
    plan_deployment,
    sequence,
    validate,
)

__all__ = ["assemblable", "assign_checked", "deploy", "plan", "route_plan", "sequence_plan"]


def assemblable(unfolding: Unfolding, kinematics: Kinematics = Kinematics()) -> tuple:
    """Whether a docking order with open approaches exists for the target, whatever the floor (Sec. 5.2).

    Every module must be able to reach its staging point, turn there and
    approach its parent's face straight along the normal with the modules
    docked before it in place (:func:`smores_cli.motion.docking_order` on the
    unfolded target, the square bodies and the clearance of the safety
    contract); LEFT/RIGHT docks with a helper's lane too.  The floor only
    decides who goes where and when, not whether an order exists.

    Returns
    -------
    (ok, reason) : (bool, str or None)
        ``reason`` names the blocking cycle (which module must dock before
        which, across which face) when there is no order.
    """
    from smores_cli.motion import can_order

    ids = tuple(unfolding.topology.modules)
    w = unfolding.topology.module_width
    cells = np.array([unfolding.cells[v] for v in ids], dtype=float)
    poses = Poses(ids, np.column_stack([cells[:, :2] * w, cells[:, 2] * (np.pi / 2)]))
    far = Poses(("helper",), np.array([[0.0, -1e3 * w, 0.0]]))
    identity = Assignment(unfolding=unfolding, floor=Floor(poses, far), root_module=unfolding.root,
                          mapping={v: v for v in ids}, cost=0.0, targets=poses)
    return can_order(sequence_plan(identity), kinematics)


def assign_checked(unfolding: Unfolding, floor: Floor):
    """Check the floor against the target, then assign (Sec. 5.1)."""
    check_floor(floor, unfolding.topology)
    return assign(unfolding, floor)


def sequence_plan(assignment) -> Plan:
    """Algorithm 2 on an assignment, as a :class:`Plan`."""
    return Plan(assignment=assignment, groups=sequence(assignment))


def route_plan(sequenced: Plan, schedule: str = "pipelined", kinematics: Kinematics = Kinematics(),
               progress=None) -> Plan:
    """Routes and docking schedule for a sequenced plan (Sec. 5.2-5.3), verified.

    ``progress(done, total)``, if given, is called after each routed action.

    Raises
    ------
    PlanningError
        If no schedule is found, or (a bug) the routes fail the safety check.
    """
    # routing imports are kept off the plain planning path
    from smores_cli.motion import choreograph
    from smores_cli.verify import Limits, first_violation

    routed = choreograph(sequenced, kinematics, schedule, progress)
    limits = Limits(module_width=sequenced.assignment.unfolding.topology.module_width, speed=kinematics.speed,
                    turn_rate=kinematics.turn_rate)  # the planner's own inputs: the bodies it was asked to plan for
    violation = first_violation(routed, clearance=kinematics.clearance, limits=limits)
    if violation is not None:
        raise PlanningError(f"the planned routes fail the safety check ({violation.kind}): {violation.message}")
    return routed


def plan(topology: Topology, floor: Floor, spanning_tree: bool = False, routes: bool = False,
         schedule: str = "pipelined", kinematics: Kinematics = Kinematics(), progress=None) -> Plan:
    """Validate, find the root, unfold, assign, sequence and route (Sec. 4-5).

    Parameters
    ----------
    topology : Topology
        The target kinematic topology.
    floor : Floor
        Initial poses of the free modules and helpers (metres, radians).
    spanning_tree : bool
        Drop loop-closing connections instead of rejecting loops.
    routes : bool
        Also plan routes and the timed schedule (default ``False``: Algorithm 2's groups only).
    schedule : {"pipelined", "paper"}
    kinematics : Kinematics
        Module speed limits and grid cell.
    progress : callable, optional
        ``progress(done, total)`` while routing.

    Returns
    -------
    Plan
    """
    sequenced = sequence_plan(assign_checked(validate(topology, spanning_tree), floor))
    return route_plan(sequenced, schedule, kinematics, progress) if routes else sequenced


def deploy(unfolding: Unfolding, joint_speed: float = JOINT_SPEED, model=SMORES_EP, within: str = ""):
    """The deploy phase of an assembled topology: from the flat posture to its working pose (``joints:``),
    planned (:func:`smores_cli.core.plan_deployment`) and re-checked on other samples
    (:func:`smores_cli.verify.check_deployment`).

    Parameters
    ----------
    unfolding : Unfolding
        The topology as assembled (rooted as in its plan), with its ``joints``.
    joint_speed : float
        rad/s.
    model : ModuleModel
    within : str
        Where the topology sits in the input (``topology`` in a plan document), for error fields.

    Returns
    -------
    (Deployment, DeployCheck)

    Raises
    ------
    PlanningError
        When the topology has no working pose, no motion exists (naming the joint, load or contact), or (a bug)
        the motion fails the independent check.
    """
    from smores_cli.verify import check_deployment

    if not (math.isfinite(joint_speed) and joint_speed > 0):  # NaN passes every range, a command line's too
        raise InputError(f"{joint_speed} is not a positive finite number", field="joint-speed",
                         expected="a joint speed in rad/s")
    field = f"{within}.joints" if within else "joints"
    if not unfolding.topology.joints:
        raise PlanningError("the topology has no working pose to deploy to", field=field, subject="topology",
                            expected="joints: {module: {pan, tilt, left, right}} in the topology (docs/joints.md)")
    try:
        deployment = plan_deployment(unfolding, dict(unfolding.topology.joints), model, joint_speed)
    except PlanningError as err:
        raise PlanningError(err.message, field=field, expected=err.expected, subject="topology") from None
    check = check_deployment(unfolding, deployment, model, joint_speed)
    if not check.ok:
        v = check.violations[0]
        raise PlanningError(f"the planned deploy motion fails the independent check ({v.kind}): {v.message}",
                            field=field, subject="topology")
    return deployment, check
