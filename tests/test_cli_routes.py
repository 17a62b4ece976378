"""`smores plan` (routed by default), `smores route` and `smores check` through the real entry point."""

import json

import pytest

from .test_cli import EXAMPLES, run, shell


def example(task, name):
    return str(EXAMPLES / task / name)


@pytest.fixture(scope="module")
def routed_rc_car(tmp_path_factory):
    folder = tmp_path_factory.mktemp("routes")
    r = run(["plan", example("rc-car", "topology.yaml"), example("rc-car", "poses.yaml"), "-o", "plan.json"], folder)
    assert r.rc == 0, r.err
    return folder


def test_plan_routes_by_default(routed_rc_car):
    r = run(["plan", example("rc-car", "topology.yaml"), example("rc-car", "poses.yaml"), "--routes"],
            routed_rc_car)
    assert r.rc == 0 and r.err == "", r.err
    assert r.out == (routed_rc_car / "plan.json").read_text()
    assert "routes" in json.loads(r.out)
    r = run(["plan", example("rc-car", "topology.yaml"), example("rc-car", "poses.yaml"), "--no-routes"],
            routed_rc_car)
    assert r.rc == 0 and not {"routes", "schedule", "makespan"} & set(json.loads(r.out))


def test_routed_plan_checks_clean(routed_rc_car):
    r = run(["check", "plan.json"], routed_rc_car)
    assert r.rc == 0 and r.err == ""
    report = json.loads(r.out)
    assert report == {"format": "smores.check/1", "ok": True, "count": 0, "violations": []}
    doc = json.loads((routed_rc_car / "plan.json").read_text())
    assert set(doc) >= {"routes", "schedule", "makespan", "kinematics", "schedule_mode"}
    assert doc["makespan"] == max(s["docked"] for s in doc["schedule"])


def test_route_pipe_matches_plan(routed_rc_car):
    t, p = example("rc-car", "topology.yaml"), example("rc-car", "poses.yaml")
    r = shell(f"smores unfold {t} | smores assign - --poses {p} | smores route -", routed_rc_car)
    assert r.rc == 0, r.err
    assert r.out == (routed_rc_car / "plan.json").read_text()


def _broken(folder, name, edit):
    doc = json.loads((folder / "plan.json").read_text())
    edit(doc)
    (folder / name).write_text(json.dumps(doc))
    return run(["check", name], folder)


def _teleport(doc):
    rows = doc["routes"]["5"]
    rows.insert(2, [rows[1][0] + 1e-9, rows[1][1] + 0.5, rows[1][2], rows[1][3]])


def _collide(doc):
    a, b = doc["routes"]["5"], doc["routes"]["6"]
    a.append([a[-1][0] + 1000.0, b[-1][1], b[-1][2], a[-1][3]])


def _child_first(doc):
    by = {s["module"]: s for s in doc["schedule"]}
    child = next(s for s in doc["schedule"] if s["to"] in by)
    child["approach"] = by[child["to"]]["docked"] - 5.0
    child["start"] = min(child["start"], child["approach"])


def _overlap_start(doc):
    """Module 1 starts 9 cm from the root (module 2) turned by 45 degrees: the two squares intersect by 6.6 mm."""
    pose = next(m for m in doc["initial"]["modules"] if m["id"] == 1)
    pose.update(x=0.09, y=0.0, theta=0.7854)
    doc["routes"]["1"][0][1:] = [0.09, 0.0, 0.7854]


@pytest.mark.parametrize("edit,kind", [(_teleport, "speed"), (_collide, "collision"), (_child_first, "order"),
                                       (_overlap_start, "start")])
def test_check_rejects_broken_plans(routed_rc_car, edit, kind):
    r = _broken(routed_rc_car, f"broken-{kind}.json", edit)
    assert r.rc == 1
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"smores: error: broken-{kind}.json: ")
    report = json.loads(r.out)
    assert report["ok"] is False and kind in {v["kind"] for v in report["violations"]}
    if kind == "speed":
        assert any("teleport" in v["message"] for v in report["violations"])
    if kind == "start":
        assert any("module 1 and module 2 overlap by 6.6 mm" in v["message"] for v in report["violations"])


def test_check_needs_routes(tmp_path):
    r = run(["plan", example("mobile-manipulator", "topology.yaml"), example("mobile-manipulator", "poses.yaml"),
             "--no-routes", "-o", "p.json"], tmp_path)
    assert r.rc == 0
    r = run(["check", "p.json"], tmp_path)
    assert r.rc == 1 and "no routes" in r.err


@pytest.mark.parametrize("option, value, says", [("--approach-speed", "1", "exceeds the speed limit"),
                                                  ("--cell", "0.05", "smaller than the module width")])
def test_impossible_limits_are_one_clear_error(tmp_path, option, value, says):
    r = run(["plan", example("rc-car", "topology.yaml"), example("rc-car", "poses.yaml"), option, value,
             "-o", "out.json"], tmp_path)
    assert r.rc == 1 and r.out == "" and r.err.count("\n") == 1 and "Traceback" not in r.err
    assert r.err.startswith(f"smores: error: {option[2:]}: ") and says in r.err
    assert not (tmp_path / "out.json").exists()
