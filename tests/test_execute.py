"""`smores execute` against `smores emulate` on loopback: the same executive over UDP, and its safety rules."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from smores_cli.cli import main
from smores_cli.core.errors import ExecutionError
from smores_cli.core.geometry import Face
from smores_cli.core.model import connection_key
from smores_cli.execution.fleet import start_poses
from smores_cli.execution.link import protocol
from smores_cli.execution.link.emulator import Emulator
from smores_cli.execution.link.execute import execute_on_fleet
from smores_cli.io import documents as docs
from smores_cli.io.runlog import read_run

from .test_cli import ENV, EXAMPLES, SMORES, interruptible, run

PAIR_TOPOLOGY = "name: pair\nmodules: [0, 1]\nconnections:\n  - {a: 1, face_a: BOTTOM, b: 0, face_b: TOP}\n"
PAIR_POSES = "modules:\n  0: {x: 0.0, y: 0.0, theta: 0.0}\n  1: {x: 0.25, y: 0.1, theta: 0.0}\n"
KEY = b"a shared key for the test fleet"


def _wanted(plan_doc):
    return {connection_key(a["module"], Face(a["face"]), a["to"], Face(a["to_face"]))
            for g in plan_doc["groups"] for a in g["actions"]}


def _held(report_or_state):
    return {connection_key(c["a"], Face(c["face_a"]), c["b"], Face(c["face_b"])) for c in report_or_state["connections"]}


def _pair(tmp_path):
    (tmp_path / "t.yaml").write_text(PAIR_TOPOLOGY)
    (tmp_path / "p.yaml").write_text(PAIR_POSES)
    r = run(["plan", "t.yaml", "p.yaml", "-o", "plan.json"], tmp_path)
    assert r.rc == 0, r.err
    doc = json.loads((tmp_path / "plan.json").read_text())
    return docs.read_plan(doc), doc


def _emulator(plan, **kw):
    a = plan.assignment
    emu = Emulator(start_poses(plan), helpers=a.floor.helpers.ids, module_width=a.unfolding.topology.module_width,
                   **kw)
    emu.start()
    return emu


def _wait_for(path, seconds=30.0):
    deadline = time.monotonic() + seconds
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def test_the_mobile_manipulator_assembles_through_loss_and_latency(tmp_path):
    """30 % of the datagrams lost and 20 ms latency, both ways: the paper's Task 1 still assembles (7 modules
    for a minute: a liveness rule that took 0.3 s without an answer for death failed such runs every time)."""
    task = EXAMPLES / "mobile-manipulator"
    assert run(["plan", str(task / "topology.yaml"), str(task / "poses.yaml"), "-o", "plan.json"], tmp_path).rc == 0
    emulate = subprocess.Popen([str(SMORES), "emulate", str(task / "poses.yaml"), "--fleet-out", "fleet.yaml",
                                "--state-out", "state.json", "--loss", "0.3", "--latency", "0.02", "--seed", "4"],
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    try:
        _wait_for(tmp_path / "fleet.yaml")
        r = run(["execute", "plan.json", "--fleet", "fleet.yaml", "--log", "run.mcap"], tmp_path)
    finally:
        emulate.send_signal(signal.SIGINT)
        out, _err = emulate.communicate(timeout=120)
    assert r.rc == 0, r.err
    assert emulate.returncode == 0 and out == b""
    plan_doc = json.loads((tmp_path / "plan.json").read_text())
    report = json.loads(r.out)
    assert report["format"] == "smores.report/1" and report["world"] == "udp" and report["success"] is True
    assert _held(report) == _wanted(plan_doc)
    state = json.loads((tmp_path / "state.json").read_text())  # what the modules themselves hold
    assert _held(state) == _wanted(plan_doc)
    for m, t in plan_doc["targets"].items():
        assert np.hypot(state["poses"][m]["x"] - t["x"], state["poses"][m]["y"] - t["y"]) < 0.008, m
    log = read_run(tmp_path / "run.mcap")  # the same channels as smores simulate
    assert set(log.poses) == set(start_poses(docs.read_plan(plan_doc)))
    assert [e["kind"] for e in log.events].count("docked") == len(_wanted(plan_doc))
    assert log.attachments["report.json"]["success"] is True


def test_garbage_unsigned_and_replayed_datagrams_change_nothing(tmp_path):
    """With a key: 2000 garbage datagrams, unsigned commands and a replayed signed one at the modules' ports
    during a run are all dropped; the pair still docks, on target."""
    plan, doc = _pair(tmp_path)
    emu = _emulator(plan, key=KEY)
    ports = [(v["host"], v["port"]) for v in emu.fleet_doc["modules"].values()]
    port_1 = (emu.fleet_doc["modules"][1]["host"], emu.fleet_doc["modules"][1]["port"])
    rng = np.random.default_rng(7)
    sent = []

    def blast():
        import socket

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            time.sleep(1.0)
            for i in range(2000):
                kind = i % 4
                if kind == 0:
                    data = rng.bytes(int(rng.integers(0, 80)))
                elif kind == 1:  # a valid-looking, unsigned command to drive off at full speed
                    data = protocol.encode("1", 10**6 + i, protocol.Wheel(8.0, 8.0))
                elif kind == 2:  # signed, but replaying an early sequence number
                    data = protocol.encode("1", 1, protocol.Wheel(8.0, -8.0), key=KEY)
                else:  # a signed datagram with one bit flipped
                    raw = bytearray(protocol.encode("1", 10**6 + i, protocol.Wheel(8.0, 8.0), key=KEY))
                    raw[int(rng.integers(0, len(raw)))] ^= 1 << int(rng.integers(0, 8))
                    data = bytes(raw)
                s.sendto(data, ports[i % len(ports)] if kind == 0 else port_1)
                sent.append(len(data))
                if i % 100 == 0:
                    time.sleep(0.05)

    thread = threading.Thread(target=blast)
    try:
        thread.start()
        report = execute_on_fleet(plan, doc, emu.fleet_doc, key=KEY, log_path=tmp_path / "run.mcap")
        thread.join()
    finally:
        state = emu.stop()
    assert len(sent) == 2000
    assert report["success"] is True, report["message"]
    assert _held(report) == _held(state) == _wanted(doc)
    dropped = emu.stats["dropped"]
    assert sum(dropped.values()) >= 2000 and dropped.get("auth", 0) >= 500 and dropped.get("replay", 0) >= 1
    t = doc["targets"]["1"]
    assert np.hypot(state["poses"][1]["x"] - t["x"], state["poses"][1]["y"] - t["y"]) < 0.006


@pytest.mark.parametrize("what", ["answers", "mocap"])
def test_a_module_that_goes_silent_stops_the_fleet_fast(tmp_path, what):
    """A module that stops answering (or that motion capture loses) for more than 0.2-0.35 s: every module
    is stopped (the stop burst), the failure logged, the log finalised."""
    plan, doc = _pair(tmp_path)
    emu = _emulator(plan)
    result = {}

    def host():
        result["report"] = execute_on_fleet(plan, doc, emu.fleet_doc, log_path=tmp_path / "run.mcap")
        result["done"] = time.monotonic()

    thread = threading.Thread(target=host)
    try:
        thread.start()
        deadline = time.monotonic() + 60  # a hang guard
        while not any(abs(v) > 0 for v, _ in emu.fleet.cmd.values()):  # module 1 is on its way
            assert time.monotonic() < deadline and thread.is_alive()
            time.sleep(0.01)
        emu.silence(1, answers=what == "answers", mocap=what == "mocap")
        thread.join(timeout=60)  # a hang guard
        assert not thread.is_alive()
        assert all(c == (0.0, 0.0) for c in emu.fleet.cmd.values())  # the burst (test_udp_fleet: not the watchdog)
    finally:
        emu.stop()
    report = result["report"]
    assert report["success"] is False
    assert ("stopped answering" if what == "answers" else "motion capture lost") in report["message"]
    assert "module 1" in report["message"]
    log = read_run(tmp_path / "run.mcap")
    assert any(e["kind"] == "failure" and "module 1" in e["message"] for e in log.events)
    assert log.attachments["report.json"]["success"] is False


def test_a_fleet_killed_as_execute_starts_leaves_a_log_with_the_failure(tmp_path):
    """The emulator killed (SIGKILL) as `smores execute` starts, before the fleet has answered: execute gives
    up at the end of its start-up budget (4.5 s from its launch, so that it exits within 5 s) with one line
    and exit 1, and the MCAP log is there, finalised and readable, with the plan, the failure and a failed
    report."""
    _pair(tmp_path)
    emulate = subprocess.Popen([str(SMORES), "emulate", "p.yaml", "--fleet-out", "fleet.yaml"], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    try:
        _wait_for(tmp_path / "fleet.yaml")
        proc = subprocess.Popen([str(SMORES), "execute", "plan.json", "--fleet", "fleet.yaml", "--log", "run.mcap"],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
        emulate.kill()  # the fleet dies while execute is still starting
        emulate.communicate(timeout=120)
        out, err = proc.communicate(timeout=120)  # a hang guard
    finally:
        if emulate.poll() is None:
            emulate.kill()
            emulate.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 1 and out == b""
    assert err.startswith("smores: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert "the fleet did not come up within 4.5 s" in err
    log = read_run(tmp_path / "run.mcap")
    failures = [e for e in log.events if e["kind"] == "failure"]
    assert len(failures) == 1 and "did not come up" in failures[0]["message"]
    assert log.attachments["plan.json"] == json.loads((tmp_path / "plan.json").read_text())
    report = log.attachments["report.json"]
    assert report["success"] is False and "did not come up" in report["message"] and report["world"] == "udp"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_a_fleet_that_answers_then_dies_during_start_up_fails_at_once_and_is_logged(tmp_path):
    """Module 0 answers, module 1 is not seen yet, then the whole fleet dies: start-up fails on module 0's
    silence (the liveness rule), not by waiting out its timeout, and the log has the failure."""
    plan, doc = _pair(tmp_path)
    emu = _emulator(plan)
    emu.silence(1, answers=False, mocap=True)  # start-up waits for module 1's pose
    result = {}

    def host():
        try:
            execute_on_fleet(plan, doc, emu.fleet_doc, log_path=tmp_path / "run.mcap", started=time.monotonic())
        except ExecutionError as exc:
            result["error"] = exc.message

    thread = threading.Thread(target=host)
    try:
        thread.start()
        deadline = time.monotonic() + 60  # a hang guard
        while emu._modules[0].last_state == -math.inf:  # module 0 has answered
            assert time.monotonic() < deadline and thread.is_alive()
            time.sleep(0.01)
    finally:
        emu.stop()  # the fleet dies
        thread.join(timeout=60)  # a hang guard
    assert not thread.is_alive()
    assert re.match(r"(module 0 stopped answering|motion capture lost module 0)", result["error"]), result
    log = read_run(tmp_path / "run.mcap")
    assert [e["message"] for e in log.events if e["kind"] == "failure"] == ["failure: " + result["error"]]
    assert log.attachments["report.json"]["success"] is False


def test_execute_through_the_cli_reports_failures_in_one_line(tmp_path):
    plan, _doc = _pair(tmp_path)
    emu = _emulator(plan, key=KEY)
    try:
        (tmp_path / "fleet.yaml").write_text(yaml.safe_dump(emu.fleet_doc))
        (tmp_path / "bad-key").write_text("not the fleet's key\n")
        result = CliRunner().invoke(main, ["execute", str(tmp_path / "plan.json"), "--fleet",
                                           str(tmp_path / "fleet.yaml"), "--key-file", str(tmp_path / "bad-key")])
    finally:
        emu.stop()
    assert result.exit_code == 1 and result.stdout == ""
    assert result.stderr.startswith("smores: error: ") and result.stderr.count("\n") == 1
    assert "did not come up" in result.stderr
    (tmp_path / "short.yaml").write_text("modules: {0: {host: 127.0.0.1, port: 9}}\nmocap: {host: 127.0.0.1, port: 9}\n")
    r = run(["execute", "plan.json", "--fleet", "short.yaml"], tmp_path)
    assert r.rc == 1 and "short.yaml" in r.err and "no module 1" in r.err and r.err.count("\n") == 1
    (tmp_path / "broken.yaml").write_text("modules: {0: {host: 127.0.0.1, port: 99999}}\nmocap: {host: h, port: 9}\n")
    r = run(["execute", "plan.json", "--fleet", "broken.yaml"], tmp_path)
    assert r.rc == 1 and "broken.yaml:1" in r.err and "port" in r.err and "Traceback" not in r.err


def test_a_lab_fleet_file_runs_the_plan_on_its_modules_and_leaves_the_others_alone(tmp_path):
    """A lab's fleet file lists every robot, ids spelt as strings, one whose host does not resolve today: the
    plan's two modules assemble, the others are neither waited for nor resolved, and one warning names them
    (before, a fleet keyed '0' for module 0 had "no module 0" and an extra robot "did not come up")."""
    plan, doc = _pair(tmp_path)
    emu = _emulator(plan)
    try:
        fleet = {"modules": {str(m): where for m, where in emu.fleet_doc["modules"].items()},
                 "mocap": emu.fleet_doc["mocap"]}
        fleet["modules"]["7"] = {"host": "no-such-robot.invalid", "port": 7000}
        fleet["modules"]["H2"] = {"host": "127.0.0.1", "port": 9}
        (tmp_path / "lab.yaml").write_text(yaml.safe_dump(fleet))
        r = run(["execute", "plan.json", "--fleet", "lab.yaml"], tmp_path)
    finally:
        state = emu.stop()
    assert r.rc == 0, r.err
    report = json.loads(r.out)
    assert report["success"] is True and _held(report) == _held(state) == _wanted(doc)
    warnings = [line for line in r.err.splitlines() if line.startswith("smores: warning: ")]
    assert len(warnings) == 1 and "lab.yaml" in warnings[0] and "7, H2" in warnings[0], r.err
    assert "Traceback" not in r.err


def test_ctrl_c_stops_every_module_and_finalises_the_log(tmp_path):
    plan, _doc = _pair(tmp_path)
    emu = _emulator(plan)
    try:
        (tmp_path / "fleet.yaml").write_text(yaml.safe_dump(emu.fleet_doc))
        proc = subprocess.Popen([str(SMORES), "execute", "plan.json", "--fleet", "fleet.yaml", "--log", "run.mcap"],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, preexec_fn=interruptible)  # noqa: PLW1509 - SIGINT at its default in the child
        deadline = time.monotonic() + 30
        while not any(abs(v) > 0 for v, _ in emu.fleet.cmd.values()):
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        assert all(c == (0.0, 0.0) for c in emu.fleet.cmd.values())
    finally:
        emu.stop()
    assert proc.returncode == 1
    report = json.loads(out)
    assert report["interrupted"] is True and report["success"] is False
    assert err.decode().count("\n") == 1 and "Traceback" not in err.decode()
    assert read_run(tmp_path / "run.mcap").attachments["report.json"]["interrupted"] is True


def test_a_reconfiguration_starts_docked_on_the_emulator_and_undocks_over_udp(tmp_path):
    """`smores emulate --plan` holds a reconfiguration's initial connections; `smores execute` releases the ones
    that must change first (Sec. 6.4), over UDP, and keeps the others."""
    walker = EXAMPLES / "reconfigure-walker-to-arm"
    (tmp_path / "anchor.yaml").write_text("modules:\n  1: {x: 0.0, y: 0.0, theta: 0.0}\n"
                                          "helpers:\n  H: {x: 0.0, y: 0.9, theta: 0.0}\n")
    r = run(["reconfigure", str(walker / "initial.yaml"), str(walker / "goal.yaml"), "--poses", "anchor.yaml",
             "-o", "plan.json"], tmp_path)
    assert r.rc == 0, r.err
    plan_doc = json.loads((tmp_path / "plan.json").read_text())
    initial, undock = docs.read_initial_connections(plan_doc)
    assert undock and len(undock) < len(initial)
    emulate = subprocess.Popen([str(SMORES), "emulate", "--plan", "plan.json", "--fleet-out", "fleet.yaml",
                                "--state-out", "state.json"], cwd=tmp_path, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, env=ENV)
    try:
        _wait_for(tmp_path / "fleet.yaml")
        r = run(["execute", "plan.json", "--fleet", "fleet.yaml", "--log", "run.mcap", "--max-time", "3"], tmp_path)
    finally:
        emulate.send_signal(signal.SIGINT)
        emulate.communicate(timeout=120)
    assert r.rc == 1 and "3" in r.err  # stopped by --max-time long before the goal is assembled
    log = read_run(tmp_path / "run.mcap")
    assert sorted(e["module"] for e in log.events if e["kind"] == "undock") == \
        sorted(connection_key(*c)[0] for c in undock)
    held = _held(json.loads((tmp_path / "state.json").read_text()))
    assert held == {connection_key(*c) for c in initial} - {connection_key(*c) for c in undock}


def test_emulate_takes_poses_or_a_plan_not_both(tmp_path):
    (tmp_path / "p.yaml").write_text(PAIR_POSES)
    for args in (["emulate", "--fleet-out", "f.yaml"],
                 ["emulate", "p.yaml", "--plan", "p.yaml", "--fleet-out", "f.yaml"]):
        r = run(args, tmp_path)
        assert r.rc == 2 and "either POSES or --plan" in r.err
        assert not (tmp_path / "f.yaml").exists()


def test_execute_runs_a_deploy_phase_through_dof_commands_and_the_emulator_tracks_them(tmp_path):
    """The pair assembles, then 0's TILT is ramped to 60 deg over 1 s and 1's PAN to 0.5 rad over 0.2 s
    (faster than the joints turn: the emulator gets there at JOINT_SPEED, 1 rad/s, 0.5 s) and 1's TILT is
    commanded past its 90 deg (clipped): every joint reports its working angle within 0.02 rad."""
    from smores_cli.execution.joints import JOINT_SPEED

    plan, doc = _pair(tmp_path)
    doc["deploy"] = {"format": "smores.deploy/1", "name": "pair", "duration": 1.0, "joint_speed": 2.5,
                     "staging": "all at once",
                     "trajectories": [{"module": 0, "dof": "tilt", "samples": [[0, 0], [1.0, math.pi / 3]]},
                                      {"module": 1, "dof": "pan", "samples": [[0, 0], [0.2, 0.5]]},
                                      {"module": 1, "dof": "tilt", "samples": [[0, 0], [1.0, -2.0]]}],
                     "working": {"0": {"pan": 0.0, "tilt": math.pi / 3, "left": 0.0, "right": 0.0},
                                 "1": {"pan": 0.5, "tilt": -math.pi / 2, "left": 0.0, "right": 0.0}}}
    emu = _emulator(plan)
    try:
        report = execute_on_fleet(plan, doc, emu.fleet_doc, log_path=tmp_path / "run.mcap")
    finally:
        emu.stop()
    assert report["success"] is True and report["deployed"] is True, report["message"]
    assert report["deploy_joint_error_rad"] < 0.02
    assert report["deploy_duration"] == 1.0 and report["deploy_sim_time"] > 1.0  # 1 s and the settling
    physical = {int(t): m for t, m in doc["assignment"].items()}
    joints = read_run(tmp_path / "run.mcap").joints
    pan = joints[physical[1]]  # t, left, right, pan, tilt, ...
    start = pan[0, 0]
    reached = pan[np.argmax(pan[:, 3] >= 0.5 - 1e-3), 0] - start
    assert reached == pytest.approx(0.5 / JOINT_SPEED, abs=0.15)  # rate-limited, not a jump
    # nowhere faster than the joints turn, over any stretch of the log: a report's receive time may lag its
    # reading by up to ``lag`` s under load (the suite's other worker, another job); angles are 0.01 rad steps
    lag, t, angle = 0.1, pan[:, 0], pan[:, 3]
    i, j = np.triu_indices(len(t), 1)  # every report i and a later one j
    assert np.all(angle[j] - angle[i] <= JOINT_SPEED * (t[j] - t[i] + lag) + 0.01)
    assert np.abs(joints[physical[1]][:, 4]).max() <= math.pi / 2 + 1e-6  # TILT within +-90 deg
    assert joints[physical[0]][-1, 4] == pytest.approx(math.pi / 3, abs=0.02)
