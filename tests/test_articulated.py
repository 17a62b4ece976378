"""The articulated world (smores_cli.execution.sim.articulated): deploy phases under gravity, against hand values.

Every run is PyBullet in DIRECT mode with a few simulated seconds; the expected
numbers are worked out by hand from docs/joints.md's model (w = 0.08 m,
m g = 0.44 kg x 9.81 = 4.316 N, TILT holds 2.3 N m) and the statics of
smores_cli.core, never taken from the simulation itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from smores_cli.core import (
    SMORES_EP,
    Connection,
    Dof,
    Face,
    JointAngles,
    Topology,
    forward_kinematics,
    unfold,
    validate,
    working_pose,
)
from smores_cli.execution import deploy
from smores_cli.io import load_topology, read_run

from .test_cli import EXAMPLES, run

W = 0.08
WHEEL = 0.0015  # m the wheels stand out of the shell: every module rides that much above Eq. 2's w/2


def _ramp(angles: dict, duration: float) -> dict:
    """Every non-zero joint of ``angles`` (``module -> JointAngles``) ramped linearly from 0 over ``duration``."""
    return {(m, d): np.array([[0.0, 0.0], [duration, a.of(d)]]) for m, a in angles.items() for d in Dof if a.of(d)}


def _example(name):
    topology, _ = load_topology(str(EXAMPLES / name / "topology.yaml"))
    return validate(topology), dict(topology.joints)


def _arm():
    """A two-module arm, 1's BOTTOM on 0's TOP, with 0 held on the floor by modules 2 and 3 on its LEFT and RIGHT
    (alone, a module on its wheels rolls over rather than lift a neighbour: it is a wheel itself)."""
    conns = (Connection(1, Face.BOTTOM, 0, Face.TOP), Connection(2, Face.BOTTOM, 0, Face.LEFT),
             Connection(3, Face.BOTTOM, 0, Face.RIGHT))
    return unfold(Topology("arm", W, (0, 1, 2, 3), conns), root=0)


def test_a_two_module_arm_raises_its_tilt_to_45_degrees():
    # 0 raises its TOP by 45 deg: by hand, 1's centre ends w (cos 45, 0, sin 45) from 0's, 56.6 mm up, and
    # 0's TILT holds m g w cos 45 = 0.244 N m.
    trajectories = {(0, Dof.TILT): np.array([[0.0, 0.0], [1.5, math.pi / 4]])}
    out = deploy(_arm(), trajectories, 1.5, {0: JointAngles(tilt=math.pi / 4)}, settle=1.0)
    assert out.deployed, out.message
    assert out.final_error < 0.01
    assert not out.broken and not out.saturated
    rise = out.frames[1][2, 3] - out.frames[0][2, 3]
    reach = math.hypot(out.frames[1][0, 3] - out.frames[0][0, 3], out.frames[1][1, 3] - out.frames[0][1, 3])
    assert rise == pytest.approx(W * math.sin(math.pi / 4), abs=0.005)
    assert reach == pytest.approx(W * math.cos(math.pi / 4), abs=0.005)
    peak, limit = out.peak_torque["tilt"]
    assert limit == SMORES_EP.tilt_torque
    assert 0.8 * SMORES_EP.weight * W * math.cos(math.pi / 4) < peak < limit
    assert out.sim_time == pytest.approx(2.5, abs=0.01)


def test_the_wrong_working_pose_is_not_deployed():
    # the same arm raised 45 deg but measured against -45 deg: 1 is then 2 w sin 45 = 113 mm off
    trajectories = {(0, Dof.TILT): np.array([[0.0, 0.0], [1.0, math.pi / 4]])}
    out = deploy(_arm(), trajectories, 1.0, {0: JointAngles(tilt=-math.pi / 4)}, settle=0.5)
    assert not out.deployed
    assert out.final_error == pytest.approx(2 * W * math.sin(math.pi / 4), abs=0.01)
    assert "module 1 ended" in out.message


def test_an_overloaded_arm_saturates_its_tilt_and_stays_down():
    # examples/overloaded-arm: 0 raises four modules 0.2 rad; by hand its TILT needs
    # m g w cos(0.2) (1 + 2 + 3 + 4) = 3.38 N m (the statics agree) against the 2.3 N m its motor holds.
    u, joints = _example("overloaded-arm")
    need = SMORES_EP.weight * W * math.cos(0.2) * 10
    assert need == pytest.approx(3.38, abs=0.01)
    assert any(j.module == 0 and j.dof is Dof.TILT and j.overloaded for j in working_pose(u).joint_loads)
    out = deploy(u, _ramp(joints, 1.5), 1.5, settle=0.5)
    assert not out.deployed
    assert (0, Dof.TILT) in out.saturated
    assert out.peak_torque["tilt"][0] == pytest.approx(SMORES_EP.tilt_torque, rel=0.02)
    assert "TILT of module 0 saturated" in out.message
    # the arm did not rise: its tip stays within a centimetre of the floor (a rise of 4 w sin 0.2 = 64 mm planned)
    assert out.frames[4][2, 3] - W / 2 - WHEEL < 0.01
    assert out.final_error > 0.03


def test_a_connector_over_its_bending_limit_breaks_and_is_reported():
    # The arm of the first test with EP-Faces that hold only 0.05 N m: held out at 45 deg, 1 bends the faces
    # between it and 0 by m g (w/2) cos 45 = 0.122 N m (by hand, about the face's centre), so the
    # connection breaks on the way up and 1 drops back to the floor; the outcome says so.
    weak = dataclasses.replace(SMORES_EP, connector_bending=0.05)
    trajectories = {(0, Dof.TILT): np.array([[0.0, 0.0], [1.5, math.pi / 4]])}
    out = deploy(_arm(), trajectories, 1.5, {0: JointAngles(tilt=math.pi / 4)}, settle=1.0, model=weak)
    assert not out.deployed
    assert (1, 0) in [(b.connection.a, b.connection.b) for b in out.broken]  # (the base's faces may go too)
    for b in out.broken:
        assert b.bending > 0.05 and 0 < b.t < 1.5
    assert f"{len(out.broken)} connection(s) broke" in out.message
    assert out.peak_connector_bending == (pytest.approx(max(b.bending for b in out.broken)), 0.05)
    assert out.frames[1][2, 3] < W / 2 + 0.01  # back on the floor


def test_the_walker_stands_up_on_its_four_feet():
    # examples/walker-standing, its joints ramped linearly from 0 over 4 s: every module within 1 cm of its
    # forward-kinematics pose, the body one module width up (validate's lift: 0.08 m), on the wheels.
    u, joints = _example("walker-standing")
    out = deploy(u, _ramp(joints, 4.0), 4.0, joints, settle=1.0)
    assert out.deployed, out.message
    assert max(out.errors.values()) < 0.01
    assert set(out.errors) == set(u.topology.modules)
    assert not out.broken
    assert out.frames[0][2, 3] == pytest.approx(W / 2 + W + WHEEL, abs=0.003)
    for foot in (5, 6, 7, 8):
        assert out.frames[foot][2, 3] == pytest.approx(W / 2 + WHEEL, abs=0.003)
    assert out.peak_torque["tilt"][0] < SMORES_EP.tilt_torque
    assert out.peak_connector_force[0] < SMORES_EP.connector_pull


def test_trajectories_for_unknown_modules_are_refused():
    u, _ = _example("walker-standing")
    with pytest.raises(ValueError, match="not in the topology"):
        deploy(u, {(42, Dof.TILT): np.array([[0.0, 0.0], [1.0, 0.5]])}, 1.0)


def test_the_flat_posture_rests_unloaded():
    # nothing commanded: the flat structure lies still on its wheels, every module where Eq. 2 has it
    u, _ = _example("walker-standing")
    out = deploy(u, {}, 0.0, {}, settle=0.5)
    assert out.deployed
    flat = forward_kinematics(u, {})
    for m in flat.ids:
        assert np.allclose(out.frames[m][:3, 3], flat.frame(m)[:3, 3] + [0, 0, WHEEL], atol=1e-3)
    assert out.peak_connector_force[0] < 1.0


# --------------------------------------------------------------------------- smores simulate, smores plot

def _deploy_entry(duration=3.0):
    return {"format": "smores.deploy/1", "name": "hand-made", "duration": duration, "joint_speed": 1.5708 / duration,
            "staging": "all at once",
            "trajectories": [{"module": 4, "dof": "tilt", "samples": [[0, 0], [duration, 1.5708]]},
                             {"module": 5, "dof": "tilt", "samples": [[0, 0], [duration, 0.7854]]}],
            "working": {"4": {"pan": 0, "tilt": 1.5708, "left": 0, "right": 0},
                        "5": {"pan": 0, "tilt": 0.7854, "left": 0, "right": 0}}}


def _plan(folder: Path) -> dict:
    task = EXAMPLES / "mobile-manipulator-working"
    r = run(["plan", str(task / "topology.yaml"), str(task / "poses.yaml"), "-o", "plan.json"], folder)
    assert r.rc == 0, r.err
    return json.loads((folder / "plan.json").read_text())


def test_simulate_runs_the_deploy_phase_after_the_assembly_and_plots_it(tmp_path):
    doc = _plan(tmp_path)
    doc["deploy"] = _deploy_entry()
    (tmp_path / "deploy.json").write_text(json.dumps(doc))
    r = run(["simulate", "deploy.json", "--log", "run.mcap"], tmp_path)
    assert r.rc == 0, r.err
    report = json.loads(r.out)
    assert report["success"] and report["deployed"] is True
    assert report["deploy_error_m"] < 0.01
    assert report["broken_connections"] == []
    tilt = report["peak_joint_torque"]["tilt"]
    assert tilt["limit"] == 2.3 and 0 < tilt["peak"] <= 2.3
    assert report["peak_connector_force"]["limit"] == 90.0
    assert report["deploy_duration"] == 3.0 and report["deploy_sim_time"] == pytest.approx(5.0, abs=0.01)
    assert report["deploy_realtime_factor"] > 0
    log = read_run(tmp_path / "run.mcap")
    assert log.topics["/modules/0/joints"] == "smores.JointState"
    physical = {int(t): int(p) for t, p in doc["assignment"].items()}  # target id -> module
    tilts = log.joints[physical[4]]
    assert tilts[-1, 4] == pytest.approx(1.5708, abs=0.02)  # t, left, right, pan, tilt, ...
    assert tilts[0, 0] == pytest.approx(report["sim_time"], abs=0.01)  # the deploy starts when the assembly ends
    assert log.attachments["report.json"]["deployed"] is True
    r = run(["plot", "run.mcap", "--kind", "joints", "-o", "joints.png"], tmp_path)
    assert r.rc == 0, r.err
    assert (tmp_path / "joints.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("example", ["walker-standing", "rc-car-working"])
def test_a_planned_deploy_phase_stands_the_robot_up_in_simulation(example, tmp_path):
    """``smores plan --deploy`` then ``smores simulate``: the planner's own deploy phase (not a hand-made
    ramp) runs after the assembly; every module ends within 1 cm of forward kinematics of the working pose,
    no connection breaks and no joint saturates."""
    task = EXAMPLES / example
    r = run(["plan", str(task / "topology.yaml"), str(task / "poses.yaml"), "--deploy", "-o", "plan.json"],
            tmp_path)
    assert r.rc == 0, r.err
    doc = json.loads((tmp_path / "plan.json").read_text())
    r = run(["simulate", "plan.json"], tmp_path)
    assert r.rc == 0, r.err
    report = json.loads(r.out)
    assert report["success"] and report["deployed"] is True
    assert report["deploy_error_m"] < 0.01
    assert report["broken_connections"] == [] and report["saturated_joints"] == []
    assert report["deploy_duration"] == pytest.approx(doc["deploy"]["duration"], abs=1e-6)


def test_a_bad_deploy_entry_is_one_clear_error(tmp_path):
    doc = _plan(tmp_path)
    doc["deploy"] = {**_deploy_entry(), "duration": -1}
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    r = run(["simulate", "bad.json"], tmp_path)
    assert r.rc == 1
    assert r.out == ""
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smores: error: bad.json") and "deploy.duration" in lines[0]


def test_plotting_joints_of_a_log_without_a_deploy_phase_is_one_clear_error(tmp_path):
    doc = _plan(tmp_path)
    (tmp_path / "plain.json").write_text(json.dumps(doc))
    r = run(["simulate", "plain.json", "--log", "plain.mcap"], tmp_path)
    assert r.rc == 0, r.err
    assert "deployed" not in json.loads(r.out)
    r = run(["plot", "plain.mcap", "--kind", "joints", "-o", "j.png"], tmp_path)
    assert r.rc == 1 and not (tmp_path / "j.png").exists()
    assert len(r.err.strip().splitlines()) == 1 and "no deploy phase" in r.err


def test_the_same_deploy_gives_the_same_poses_to_the_last_bit():
    trajectories = {(0, Dof.TILT): np.array([[0.0, 0.0], [0.5, math.pi / 6]])}
    a, b = (deploy(_arm(), trajectories, 0.5, settle=0.2) for _ in range(2))
    for m in a.frames:
        assert np.array_equal(a.frames[m], b.frames[m])
    assert a.peak_torque == b.peak_torque and a.final_error == b.final_error
