"""Joint positions tracking their commands at a bounded speed (smores_cli.execution.joints)."""

from __future__ import annotations

import math

import pytest

from smores_cli.core import Dof
from smores_cli.execution.ideal_fleet import IdealFleet
from smores_cli.execution.joints import JointTracker


def test_a_joint_turns_toward_its_command_at_its_speed_and_stops_there():
    j = JointTracker([0, 1], speed=1.0)
    j.command(1, Dof.PAN, 0.3)
    j.step(0.1)
    assert j.angles(1) == pytest.approx((0.0, 0.0, 0.1, 0.0))
    j.step(1.0)
    assert j.angles(1) == pytest.approx((0.0, 0.0, 0.3, 0.0))  # no overshoot
    assert j.angles(0) == (0.0, 0.0, 0.0, 0.0)


def test_tilt_commands_are_clipped_to_90_degrees_and_nan_is_refused():
    j = JointTracker(["a"], speed=10.0)
    j.command("a", Dof.TILT, -3.0)
    j.step(1.0)
    assert j.angles("a")[3] == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError, match="not finite"):
        j.command("a", Dof.TILT, math.nan)


def test_the_ideal_fleet_reports_its_joints():
    fleet = IdealFleet({0: (0.0, 0.0, 0.0)})
    fleet.set_joint(0, Dof.TILT, 0.25)
    fleet.step(0.1)
    assert fleet.joint_angles()[0][3] == pytest.approx(0.1)
    fleet.step(1.0)
    assert fleet.joint_angles()[0] == pytest.approx((0.0, 0.0, 0.0, 0.25))
