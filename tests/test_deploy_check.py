"""The independent check of a deploy phase (:mod:`smores_cli.verify.deploy_check`): it passes a sound motion and
rejects forged ones that collide, tip over, overload, or break the trajectories' own rules."""

from __future__ import annotations

import math

import numpy as np

from smores_cli.core import Deployment, Dof, JointAngles, validate
from smores_cli.io import load_topology
from smores_cli.verify import CHECK_STEP, DEPLOY_KINDS, check_deployment

from .test_cli import EXAMPLES
from .test_deployment import chain


def forged(moves: dict, duration: float) -> Deployment:
    """Every joint of ``moves`` (``(module, Dof) -> working angle``) straight from 0 to its angle in ``duration``."""
    trajectories = {k: np.array([[0.0, 0.0], [duration, a]]) for k, a in moves.items()}
    working = {}
    for (m, dof), a in moves.items():
        working[m] = JointAngles(**{**vars(working.get(m, JointAngles())), Dof(dof).key: a})
    return Deployment(trajectories, duration, working)


def kinds(report) -> set:
    return {v.kind for v in report.violations}


def test_a_sound_motion_passes_on_its_own_samples():
    u = validate(chain(1, 1, 0.6))
    report = check_deployment(u, forged({(0, Dof.TILT): 0.6}, 1.2))
    assert report.ok and report.violations == ()
    assert report.samples == math.ceil(0.6 / CHECK_STEP) + 1  # every 0.01 rad, both ends included
    assert report.least_margin > 0


def test_a_chain_folded_onto_itself_collides():
    # 0 up, 1 back, 2 down, 3 forward: module 4 comes down where 0 stands (tests/test_cli_joints.py's FOLDED)
    top = chain(4, 0, 0.0)
    u = validate(top)
    d = forged({(m, Dof.TILT): math.pi / 2 for m in range(4)}, math.pi)
    report = check_deployment(u, d)
    assert "collision" in kinds(report)
    v = next(v for v in report.violations if v.kind == "collision")
    assert "interpenetrate" in v.message and v.time is not None


def test_the_walker_on_one_leg_tips_over():
    top, _ = load_topology(str(EXAMPLES / "walker-standing" / "topology.yaml"))
    u = validate(top)
    report = check_deployment(u, forged({(1, Dof.TILT): -math.pi / 2}, math.pi))
    assert "stability" in kinds(report)
    assert "outside the support polygon" in next(v for v in report.violations if v.kind == "stability").message


def test_an_arm_lifted_through_the_horizontal_overloads():
    u = validate(chain(4, 4, math.pi / 2))
    report = check_deployment(u, forged({(0, Dof.TILT): math.pi / 2}, math.pi))
    assert kinds(report) == {"load"}
    assert report.peak_joint.module == 0 and report.peak_joint.torque > report.peak_joint.limit
    assert report.peak_connection.bending > report.peak_connection.bending_limit


def test_a_joint_faster_than_its_limit_is_caught_whatever_the_deployment_declares():
    u = validate(chain(1, 1, 0.6))
    d = forged({(0, Dof.TILT): 0.6}, 0.6)  # 1 rad/s, declared 0.5
    assert kinds(check_deployment(u, d)) == {"speed"}
    assert check_deployment(u, d, joint_speed=1.0).ok


def test_broken_trajectories_are_named():
    u = validate(chain(1, 1, 0.6))
    working = {0: JointAngles(tilt=0.6)}
    late_start = Deployment({(0, Dof.TILT): np.array([[0.5, 0.0], [1.7, 0.6]])}, 1.7, working)
    short = Deployment({(0, Dof.TILT): np.array([[0.0, 0.0], [1.0, 0.5]])}, 1.0, working)
    backwards = Deployment({(0, Dof.TILT): np.array([[0.0, 0.0], [1.2, 0.3], [1.2, 0.6]])}, 1.2, working)
    missing = Deployment({}, 0.0, working)
    wrong_duration = Deployment({(0, Dof.TILT): np.array([[0.0, 0.0], [1.2, 0.6]])}, 2.0, working)
    for d, says in ((late_start, "not at (0, 0)"), (short, "not at its working angle 0.6"),
                    (backwards, "do not strictly increase"), (missing, "no trajectory"),
                    (wrong_duration, "the duration is 2 s")):
        report = check_deployment(u, d)
        assert kinds(report) == {"trajectory"}, (says, report.violations)
        assert says in report.violations[0].message
        assert report.samples == 0


def test_a_tilt_beyond_ninety_degrees_is_out_of_range():
    u = validate(chain(1, 1, 0.0))
    d = Deployment({(0, Dof.TILT): np.array([[0.0, 0.0], [4.0, 2.0], [8.0, 0.0]])}, 8.0, {0: JointAngles()})
    assert "range" in kinds(check_deployment(u, d))
    assert set(DEPLOY_KINDS) >= kinds(check_deployment(u, d))
