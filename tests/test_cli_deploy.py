"""``smores deploy``, ``smores plan --deploy`` and the deploy phase in ``smores summary``, through the real console
script (the contract of ``tests/test_cli.py``: a user's mistake is one stderr line, exit 1, no output file)."""

from __future__ import annotations

import json
import os
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from smores_cli.io import schemas
from smores_cli.io.yaml_source import Source

from .test_cli import EXAMPLES, assert_error, assert_no_output_file, shell

WALKER = EXAMPLES / "walker-standing"


def plan_cmd(name: str, *extra: str) -> str:
    return f"smores plan {EXAMPLES / name / 'topology.yaml'} {EXAMPLES / name / 'poses.yaml'} --no-routes " + " ".join(extra)


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Launch every invocation at once; ``jobs[name].result()`` waits."""
    pool = ThreadPoolExecutor(max_workers=(os.cpu_count() or 2) + 2)
    cases = {
        "deploy": plan_cmd("walker-standing", "-o plan.json") + " && smores deploy plan.json -o deploy.json"
                  " && smores deploy plan.json > stdout.json && smores deploy - < plan.json > stdin.json",
        "plan-deploy": plan_cmd("walker-standing", "--deploy -o plan.json") + " && smores summary plan.json",
        "plan-deploy-routed": f"smores plan {WALKER / 'topology.yaml'} {WALKER / 'poses.yaml'} --deploy "
                              "--joint-speed 0.25",
        "no-joints": plan_cmd("rc-car", "-o plan.json") + " && smores deploy plan.json -o out.json",
        "plan-no-joints": plan_cmd("rc-car", "--deploy -o out.json"),
        "pipeline": f"smores unfold {WALKER / 'topology.yaml'} | smores assign - --poses {WALKER / 'poses.yaml'} "
                    "| smores sequence - | smores deploy -",
        "overloaded": plan_cmd("overloaded-arm", "-o plan.json") + " && smores deploy plan.json -o out.json",
        "plan-overloaded": plan_cmd("overloaded-arm", "--deploy -o out.json"),
        "old-plan": plan_cmd("walker-standing", "-o new.json") + " && python -c 'import json, sys; "
                    "d = json.load(open(\"new.json\")); del d[\"topology\"][\"joints\"]; "
                    "json.dump(d, open(\"plan.json\", \"w\"))' && smores summary plan.json > summary.txt"
                    " && smores deploy plan.json -o out.json",
    }
    futures = {}
    for name, command in cases.items():
        folder = tmp_path_factory.mktemp(name)
        futures[name] = pool.submit(shell, command.replace("python -c", f"{sys.executable} -c"), folder)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def deploy_doc(text: str) -> dict:
    doc = json.loads(text)
    schemas.check(doc, "deploy", Source("<deploy>"))
    return doc


def test_deploy_writes_a_schema_valid_deployment_of_the_walker(jobs):
    r = jobs["deploy"].result()
    assert r.rc == 0 and r.err == "", r.err
    text = (r.folder / "deploy.json").read_text()
    doc = deploy_doc(text)
    assert doc["format"] == "smores.deploy/1" and doc["name"] == "walker-standing"
    assert doc["staging"] == "all at once" and doc["joint_speed"] == 0.5
    assert doc["duration"] == pytest.approx(1.5708 / 0.5)  # the hips turn a quarter turn at 0.5 rad/s, together
    assert [(t["module"], t["dof"]) for t in doc["trajectories"]] == [(m, "tilt") for m in (1, 2, 3, 4)]
    for t in doc["trajectories"]:
        assert t["samples"] == [[0.0, 0.0], [pytest.approx(3.1416), -1.5708]]
    assert doc["working"]["1"] == {"pan": 0.0, "tilt": -1.5708, "left": 0.0, "right": 0.0}
    check = doc["check"]
    assert check["ok"] is True and check["violations"] == [] and check["samples"] > 150
    assert check["peak_joint"]["torque"] < check["peak_joint"]["limit"] == 2.3
    # stdout, stdin and -o give the same bytes
    assert (r.folder / "stdout.json").read_text() == text == (r.folder / "stdin.json").read_text()


def test_plan_deploy_appends_the_phase_and_summary_shows_it(jobs):
    r = jobs["plan-deploy"].result()
    assert r.rc == 0, r.err
    plan = json.loads((r.folder / "plan.json").read_text())
    schemas.check(plan, "plan", Source("<plan>"))
    assert plan["topology"]["joints"]["4"]["tilt"] == -1.5708
    deploy = deploy_doc(json.dumps(plan["deploy"]))
    assert deploy["duration"] == pytest.approx(3.1416)
    assert "deploy: 3.14 s (all at once, joints at most 0.5 rad/s), joints moved: TILT of 1, TILT of 2, TILT of 3, " \
           "TILT of 4" in r.out
    assert "peak joint load: TILT of module" in r.out and "peak connector load: " in r.out


def test_the_working_pose_travels_through_the_piecewise_pipeline(jobs):
    r = jobs["pipeline"].result()
    assert r.rc == 0 and r.err == "", r.err
    doc = deploy_doc(r.out)
    assert doc["duration"] == pytest.approx(3.1416) and len(doc["trajectories"]) == 4


def test_a_routed_plan_with_a_slower_joint_speed(jobs):
    r = jobs["plan-deploy-routed"].result()
    assert r.rc == 0, r.err
    plan = json.loads(r.out)
    assert "routes" in plan and plan["deploy"]["joint_speed"] == 0.25
    assert plan["deploy"]["duration"] == pytest.approx(1.5708 / 0.25)


def test_a_plan_without_joints_has_nothing_to_deploy_to(jobs):
    r = jobs["no-joints"].result()
    assert_error(r, "plan.json", "topology.joints", "the topology has no working pose to deploy to")
    assert_no_output_file(r.folder)
    r = jobs["plan-no-joints"].result()
    assert_error(r, str(EXAMPLES / "rc-car" / "topology.yaml"), "joints", "no working pose to deploy to")
    assert_no_output_file(r.folder)


def test_an_overloaded_design_cannot_deploy(jobs):
    r = jobs["overloaded"].result()
    assert_error(r, "plan.json", "topology.joints", "no deploy motion: the working pose itself fails",
                 "bending 2.72 N m over the EP-Face's 1.8 N m")
    assert_no_output_file(r.folder)
    r = jobs["plan-overloaded"].result()
    line = assert_error(r, str(EXAMPLES / "overloaded-arm" / "topology.yaml") + ":20", "joints", "no deploy motion")
    assert "2.72 N m" in line
    assert_no_output_file(r.folder)


def test_an_old_plan_without_joints_still_loads(jobs):
    r = jobs["old-plan"].result()
    assert (r.folder / "summary.txt").read_text().startswith("plan 'walker-standing': 9 modules")
    assert_error(r, "plan.json", "topology.joints", "no working pose")
    assert_no_output_file(r.folder)
