"""The deploy phase's planner (:mod:`smores_cli.core.deployment`): hand-checked timings and loads, refusals that
name the joint, and every example's deployment re-checked by the independent checker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smores_cli.core import (
    JOINT_SPEED,
    STEP,
    Connection,
    Deployment,
    Dof,
    Face,
    JointAngles,
    ModuleModel,
    PlanningError,
    Topology,
    angles_at,
    moving_joints,
    plan_deployment,
    posture_problem,
    stagings,
    validate,
)
from smores_cli.io import load_topology
from smores_cli.verify import check_deployment

from .test_cli import EXAMPLES

W = 0.44 * 9.81  # a module's weight, N
WIDTH = 0.08

DEPLOYABLE = ("mobile-manipulator-working", "walker-standing", "holonomic-vehicle-working", "rc-car-working")


def chain(arm: int, tail: int, tilt: float) -> Topology:
    """Root 0 with ``arm`` modules in a line on its TOP (1, 2, ...) and ``tail`` on its BOTTOM; 0's TILT raises
    the arm by ``tilt`` rad."""
    conns, prev = [], (0, Face.TOP)
    for i in range(1, arm + 1):
        conns.append(Connection(i, Face.BOTTOM, prev[0], prev[1]))
        prev = (i, Face.TOP)
    prev = (0, Face.BOTTOM)
    for i in range(arm + 1, arm + tail + 1):
        conns.append(Connection(i, Face.TOP, prev[0], prev[1]))
        prev = (i, Face.BOTTOM)
    return Topology(name="chain", module_width=WIDTH, modules=tuple(range(arm + tail + 1)), connections=tuple(conns),
                    joints=((0, JointAngles(tilt=tilt)),))


def example(name: str):
    top, _ = load_topology(str(EXAMPLES / name / "topology.yaml"))
    return validate(top), dict(top.joints)


def test_raising_one_tilt_takes_angle_over_speed():
    u = validate(chain(1, 1, 0.6))
    assert u.root == 0
    d = plan_deployment(u, {0: JointAngles(tilt=0.6)})
    assert d.duration == pytest.approx(0.6 / JOINT_SPEED) == pytest.approx(1.2)
    assert list(d.trajectories) == [(0, Dof.TILT)]
    np.testing.assert_allclose(d.trajectories[(0, Dof.TILT)], [[0.0, 0.0], [1.2, 0.6]])
    assert d.staging == "all at once" and d.joint_speed == JOINT_SPEED
    assert angles_at(d, 0.6)[0].tilt == pytest.approx(0.3)
    assert angles_at(d, 5.0)[0].tilt == pytest.approx(0.6)  # held after the last row
    slow = plan_deployment(u, {0: JointAngles(tilt=0.6)}, joint_speed=0.25)
    assert slow.duration == pytest.approx(2.4)


def test_the_raised_module_weighs_on_the_tilt_as_a_hand_calculation():
    u = validate(chain(1, 1, 0.6))
    d = plan_deployment(u, {0: JointAngles(tilt=0.6)})
    report = check_deployment(u, d)
    assert report.ok, report.violations
    # lifted off the floor, module 1 (centre w from 0's axle) hangs on 0's TILT: W w cos(theta), largest as soon
    # as it is clear of the floor (its near edge rises w/2 theta: past the 1 mm contact tolerance by 0.03 rad)
    assert report.peak_joint.module == 0 and report.peak_joint.dof is Dof.TILT
    assert W * WIDTH * math.cos(0.03) <= report.peak_joint.torque <= W * WIDTH
    assert report.peak_joint_time <= 0.03 / JOINT_SPEED
    assert report.samples == math.ceil(0.6 / 0.01) + 1


def test_nothing_to_move_is_an_empty_deployment():
    u = validate(chain(1, 1, 0.0))
    for working in ({}, {0: JointAngles()}, {0: JointAngles(), 1: JointAngles()}):
        d = plan_deployment(u, working)
        assert d.trajectories == {} and d.duration == 0.0 and d.staging == ""
        assert all(a.is_zero for a in angles_at(d, 0.0).values())
        assert check_deployment(u, d).ok


def test_an_arm_too_heavy_to_lift_names_the_joint_its_torque_and_when():
    # four modules held out horizontally weigh on 0's TILT with W w (1 + 2 + 3 + 4) = 3.45 N m > 2.3 N m; raised
    # upright (the working pose) they weigh nothing on it, so only the motion fails.  The EP-Faces are made strong
    # enough here that the joint is the first limit.
    u = validate(chain(4, 4, math.pi / 2))
    strong = ModuleModel(connector_bending=100.0)
    assert posture_problem(u, {0: JointAngles(tilt=math.pi / 2)}, strong) is None
    with pytest.raises(PlanningError) as err:
        plan_deployment(u, {0: JointAngles(tilt=math.pi / 2)}, strong)
    msg = str(err.value)
    first = math.pi / 2 / math.ceil(math.pi / 2 / STEP)  # the first sample's angle
    torque = W * WIDTH * 10 * math.cos(first)
    assert f"TILT of module 0 at {first:.3f} rad" in msg
    assert f"TILT of module 0: {torque:.2f} N m over its limit 2.3 N m" in msg
    assert f"at t = {first / JOINT_SPEED:.2f} s" in msg
    assert err.value.field == "joints"


def test_an_overloaded_working_pose_is_refused_at_once():
    u, working = example("overloaded-arm")
    with pytest.raises(PlanningError, match="the working pose itself fails: connection 5.TOP-0.BOTTOM: bending "
                                            "2.72 N m over the EP-Face's 1.8 N m"):
        plan_deployment(u, working)


def test_the_walker_must_move_its_legs_together():
    u, working = example("walker-standing")
    one_leg = {1: JointAngles(tilt=-0.3)}  # one foot pushes the body up alone: it stands on that foot only
    assert "tips over" in posture_problem(u, one_leg)
    names = [name for name, _ in stagings(u, moving_joints(working))]
    # the hips are all at depth 1: one level, so the depth stagings are "all at once" and both one-at-a-time
    # orders are the same order
    assert names == ["all at once", "one at a time, distal first"]
    assert plan_deployment(u, working).staging == "all at once"


def test_stagings_of_a_chain_of_two_moving_joints():
    u, working = example("mobile-manipulator-working")
    joints = moving_joints(working)
    assert joints == ((4, Dof.TILT, 1.5708), (5, Dof.TILT, 0.7854))
    got = dict(stagings(u, joints))
    a, b = joints
    assert got == {"all at once": ((a, b),), "distal first": ((b,), (a,)), "proximal first": ((a,), (b,))}
    # the one-at-a-time stagings are the depth stagings here (one joint per depth), so they are dropped


@pytest.mark.parametrize("name", DEPLOYABLE)
def test_every_deployable_example_passes_the_independent_check(name):
    u, working = example(name)
    d = plan_deployment(u, working)
    report = check_deployment(u, d)
    assert report.ok, report.violations
    assert all(a.is_zero for a in angles_at(d, 0.0).values())
    end = angles_at(d, d.duration)
    for m, a in working.items():
        for dof in Dof:
            assert end[m].of(dof) == pytest.approx(a.of(dof), abs=1e-12)
    for rows in d.trajectories.values():
        assert tuple(rows[0]) == (0.0, 0.0) and (np.diff(rows[:, 0]) > 0).all()
        assert (np.abs(np.diff(rows[:, 1])) / np.diff(rows[:, 0]) <= JOINT_SPEED + 1e-12).all()
    assert d.duration == max(rows[-1, 0] for rows in d.trajectories.values())
    assert report.peak_joint.torque < report.peak_joint.limit


def test_a_deployment_is_a_frozen_value():
    d = Deployment({}, 0.0, {})
    with pytest.raises(AttributeError):
        d.duration = 1.0


def test_a_wheel_turning_a_bare_face_is_timed_but_moves_no_module():
    u = validate(chain(1, 1, 0.0))  # 0's LEFT face holds nothing
    d = plan_deployment(u, {0: JointAngles(left=100.0)})
    assert d.duration == pytest.approx(100.0 / JOINT_SPEED)
    report = check_deployment(u, d)
    assert report.ok and report.samples == 2  # the start and the end: the posture never changes


def test_when_all_at_once_overloads_a_later_staging_is_found():
    # the mobile manipulator's arm all at once weighs 0.87 N m on 4's TILT as it leaves the floor; raising the
    # gripper first (distal first) only 0.78 N m.  With TILTs that hold 0.82 N m only the second one passes.
    u, working = example("mobile-manipulator-working")
    weak = ModuleModel(tilt_torque=0.82)
    span = 1.5708 / JOINT_SPEED  # 4's quarter turn at the joint speed
    together = Deployment({(m, dof): np.array([[0.0, 0.0], [span, a]]) for m, dof, a in moving_joints(working)},
                          span, working)
    refused = check_deployment(u, together, weak)
    assert [v.kind for v in refused.violations] == ["load"]
    assert "TILT of module 4: 0.87 N m over its limit 0.82 N m" in refused.violations[0].message
    d = plan_deployment(u, working, weak)
    assert d.staging == "distal first"
    assert d.duration == pytest.approx((0.7854 + 1.5708) / JOINT_SPEED)
    np.testing.assert_allclose(d.trajectories[(5, Dof.TILT)], [[0.0, 0.0], [1.5708, 0.7854]])
    np.testing.assert_allclose(d.trajectories[(4, Dof.TILT)], [[0.0, 0.0], [1.5708, 0.0], [4.7124, 1.5708]])
    report = check_deployment(u, d, weak)
    assert report.ok and report.peak_joint.torque <= 0.82
