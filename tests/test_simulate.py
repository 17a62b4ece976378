"""`smores simulate` and `smores plot` through the real entry point: PyBullet, the executive, the MCAP log."""

import json
import math
import signal
import subprocess
import time

import numpy as np
import pytest
from click.testing import CliRunner

from smores_cli.cli import main
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.io import documents as docs
from smores_cli.io.output import dumps
from smores_cli.io.runlog import read_run
from smores_cli.planning import plan

from .test_cli import ENV, EXAMPLES, SMORES, TASKS, interruptible, run

WALL = {"wall_time", "realtime_factor"}


def _plan(folder, task):
    r = run(["plan", str(EXAMPLES / task / "topology.yaml"), str(EXAMPLES / task / "poses.yaml"), "-o", "plan.json"],
            folder)
    assert r.rc == 0, r.err
    return json.loads((folder / "plan.json").read_text())


def _final(run_log, module, samples=1):
    rows = run_log.poses[module][-samples:]
    return rows[:, 1].mean(), rows[:, 2].mean(), float(np.arctan2(np.sin(rows[:, 3]), np.cos(rows[:, 3])).mean())


def _assert_on_targets(plan_doc, run_log, tol):
    """The log's last motion-capture poses (not the report) against the plan's targets."""
    for m, t in plan_doc["targets"].items():
        module = int(m) if m.isdigit() else m
        x, y, th = _final(run_log, module, samples=20)
        assert math.hypot(x - t["x"], y - t["y"]) < tol, (m, x, y, t)
        assert abs(math.remainder(th - t["theta"], 2 * math.pi)) < 0.05, (m, th, t)


@pytest.mark.parametrize("task", TASKS)
def test_paper_tasks_assemble_in_simulation(tmp_path, task):
    plan_doc = _plan(tmp_path, task)
    r = run(["simulate", "plan.json", "--log", "run.mcap"], tmp_path)
    assert r.rc == 0, r.err
    report = json.loads(r.out)
    assert report["format"] == "smores.report/1" and report["success"] is True
    want = sorted((a["module"], a["face"], a["to"], a["to_face"]) for g in plan_doc["groups"] for a in g["actions"])
    got = sorted((c["a"], c["face_a"], c["b"], c["face_b"]) for c in report["connections"])
    assert len(got) == len(want) == len(plan_doc["topology"]["modules"]) - 1
    assert {frozenset([(a, fa), (b, fb)]) for a, fa, b, fb in want} == \
        {frozenset([(a, fa), (b, fb)]) for a, fa, b, fb in got}
    assert all(a["outcome"] == "docked" for a in report["actions"])
    assert report["makespan"] == pytest.approx(plan_doc["makespan"], abs=15.0)
    log = read_run(tmp_path / "run.mcap")
    _assert_on_targets(plan_doc, log, tol=0.006)
    assert json.loads(json.dumps(log.attachments["report.json"])) == report
    assert log.attachments["plan.json"]["format"] == "smores.plan/1"
    kinds = [e["kind"] for e in log.events]
    assert kinds.count("docked") == len(want) and "failure" not in kinds


def test_rc_car_assembles_with_motion_capture_noise_deterministically(tmp_path):
    plan_doc = _plan(tmp_path, "rc-car")
    args = ["simulate", "plan.json", "--seed", "3", "--pose-noise", "0.002", "--heading-noise", "0.01"]
    first = run(args + ["--log", "a.mcap"], tmp_path)
    second = run(args + ["--log", "b.mcap"], tmp_path)
    assert first.rc == 0 and second.rc == 0, first.err + second.err
    a, b = json.loads(first.out), json.loads(second.out)
    assert a["success"] and {k: v for k, v in a.items() if k not in WALL} == \
        {k: v for k, v in b.items() if k not in WALL}
    la, lb = read_run(tmp_path / "a.mcap"), read_run(tmp_path / "b.mcap")
    assert all(np.array_equal(la.poses[m], lb.poses[m]) for m in la.poses)
    _assert_on_targets(plan_doc, la, tol=0.01)
    spread = np.std(np.diff(la.poses["H"][:200, 1]))  # the helper stands still at first: only noise moves it
    assert 0.001 < spread < 0.005


@pytest.mark.parametrize("seed, noise", [(2, ()), (5, ("--pose-noise", "0.002", "--heading-noise", "0.01"))])
def test_random_trees_with_helpers_assemble(tmp_path, seed, noise):
    """Random trees: modules slide into places between docked neighbours, helpers push LEFT/RIGHT docks."""
    p = plan(random_topology(10, seed), random_floor(10, seed, helpers=2), routes=True)
    assert any(s.helper is not None for s in p.choreography.schedule)
    (tmp_path / "plan.json").write_text(dumps(docs.plan_document(p)))
    r = run(["simulate", "plan.json", "--log", "run.mcap", "--seed", str(seed), *noise], tmp_path)
    assert r.rc == 0, r.err
    assert json.loads(r.out)["success"] is True
    _assert_on_targets(json.loads((tmp_path / "plan.json").read_text()), read_run(tmp_path / "run.mcap"), 0.01)


def test_a_failing_dock_is_reported_with_a_non_zero_exit(tmp_path, monkeypatch):
    plan_doc = _plan(tmp_path, "mobile-manipulator")
    last = plan_doc["groups"][-1]["actions"][0]
    from smores_cli.execution.sim import world

    original = world.PyBulletWorld.set_connector

    def dead(self, module, face, on):  # the last module's docking face is broken
        if not (module == last["module"] and str(getattr(face, "value", face)) == last["face"]):
            original(self, module, face, on)

    monkeypatch.setattr(world.PyBulletWorld, "set_connector", dead)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["simulate", "plan.json", "--log", "run.mcap"])
    assert result.exit_code == 1
    report = json.loads(result.stdout)
    assert report["success"] is False and str(last["module"]) in report["message"]
    failed = [a for a in report["actions"] if a["outcome"] != "docked"]
    assert [a["module"] for a in failed] == [last["module"]] and failed[0]["retries"] > 0
    events = read_run(tmp_path / "run.mcap").events
    assert any(e["kind"] == "retry" for e in events) and any(e["kind"] == "failure" for e in events)
    assert "simulation failed" in result.stderr


def test_the_time_limit_ends_a_run_that_cannot_finish(tmp_path):
    _plan(tmp_path, "holonomic-vehicle")
    r = run(["simulate", "plan.json", "--max-time", "5", "--log", "run.mcap"], tmp_path)
    assert r.rc == 1 and "max-time" in r.err and r.err.count("\n") == 1
    report = json.loads(r.out)
    assert report["success"] is False and report["sim_time"] <= 5.1
    assert read_run(tmp_path / "run.mcap").attachments["report.json"]["success"] is False


def test_plans_that_cannot_be_simulated_are_one_clear_error(tmp_path):
    (tmp_path / "notplan.json").write_text('{"format": "smores.assigned/1"}')
    (tmp_path / "future.json").write_text('{"format": "smores.plan/9"}')
    for name in ("notplan.json", "future.json", "missing.json"):
        r = run(["simulate", name], tmp_path)
        assert r.rc == 1 and r.out == "" and r.err.count("\n") == 1 and "Traceback" not in r.err, r.err
        assert name in r.err
    r = run(["plan", str(EXAMPLES / "rc-car" / "topology.yaml"), str(EXAMPLES / "rc-car" / "poses.yaml"),
             "--no-routes", "-o", "unrouted.json"], tmp_path)
    r = run(["simulate", "unrouted.json"], tmp_path)
    assert r.rc == 1 and "no routes" in r.err and "Traceback" not in r.err


@pytest.mark.parametrize("kind", ["paths", "alignment", "timeline"])
def test_plot_draws_a_logged_run(tmp_path, kind):
    _plan(tmp_path, "mobile-manipulator")
    assert run(["simulate", "plan.json", "--log", "run.mcap", "--pose-noise", "0.001"], tmp_path).rc == 0
    r = run(["plot", "run.mcap", "--kind", kind, "-o", f"{kind}.png"], tmp_path)
    assert r.rc == 0, r.err
    assert (tmp_path / f"{kind}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ctrl_c_stops_the_run_cleanly_and_still_finalises_the_log(tmp_path):
    _plan(tmp_path, "rc-car")
    proc = subprocess.Popen([str(SMORES), "simulate", "plan.json", "--log", "run.mcap"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, preexec_fn=interruptible)  # noqa: PLW1509 - SIGINT at its default in the child
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".run.mcap.*.tmp")) and time.monotonic() < deadline:
        time.sleep(0.05)  # the log is written to a temporary file until the run ends
    time.sleep(1.0)  # inside the run (the RC car's takes about 6 s here)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1
    report = json.loads(out)
    assert report["success"] is False and report["interrupted"] is True
    assert err.decode().count("\n") == 1 and "interrupted" in err.decode() and "Traceback" not in err.decode()
    log = read_run(tmp_path / "run.mcap")  # finalised: summary, attachments and all
    assert log.attachments["report.json"]["interrupted"] is True
    assert any(e["kind"] == "failure" and "interrupted" in e["message"] for e in log.events)
