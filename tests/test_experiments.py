"""The pure core of ``smores batch``: expanding an experiment, run ids, rows, results.csv, the summary;
and the experiment file's loader (errors with file, line and field)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from smores_cli.errors import InputError
from smores_cli.experiments import (COLUMNS, FloorSettings, Text, TopologySettings, auto_spread, expand, failed_row,
                                    make_row, parse_results_csv, results_csv, summary_markdown)
from smores_cli.generation import generate_floor, generate_topology
from smores_cli.io.experiment_file import load_experiment
from smores_cli.model import Kinematics

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CONTRACT = ("instance", "n", "seed", "mode", "success", "makespan", "planning_time", "wall_time")

TOPO = Text(name="t.yaml", text="modules: [0, 1]\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n")
POSES = Text(name="p.yaml", text="modules:\n  0: {x: 0.0, y: 0.0, theta: 0.0}\n  1: {x: 0.3, y: 0.0, theta: 0.0}\n")


def _files(n_instances: int) -> dict:
    out = {}
    for i in range(n_instances):
        out[f"instances[{i}].topology"] = TOPO
        out[f"instances[{i}].poses"] = POSES
    return out


def test_runs_are_ordered_by_instance_size_seed_noise_mode_with_stable_ids():
    data = {"name": "x", "run": "simulate", "seeds": [0, 1], "modes": ["paper", "pipelined"],
            "noise": [{"pose": 0.0}, {"pose": 0.002, "heading": 0.01}],
            "instances": [{"name": "pair", "topology": "t.yaml", "poses": "p.yaml", "seeds": [7]},
                          {"name": "trees", "generate": {"modules": [10, 20], "helpers": 2}}]}
    exp = expand(data, "ignored", _files(1))
    assert exp.name == "x"
    assert [r.run_id for r in exp.runs] == [
        "pair/s7-paper-noise0", "pair/s7-pipelined-noise0", "pair/s7-paper-noise1", "pair/s7-pipelined-noise1",
        *[f"trees/n{n}-s{s}-{m}-noise{k}" for n in (10, 20) for s in (0, 1) for k in (0, 1)
          for m in ("paper", "pipelined")]]
    noisy = exp.runs[2]
    assert (noisy.pose_noise, noisy.heading_noise, noisy.noise) == (0.002, 0.01, 1)
    assert exp.runs[0].topology == TOPO and exp.runs[0].generate is None
    tree = exp.runs[4]
    assert tree.generate == TopologySettings(n=10) and tree.n == 10
    assert tree.generate_poses == FloorSettings(spread=None, min_gap=0.05, helpers=2)
    assert expand(data, "ignored", _files(1)) == exp  # deterministic


def test_defaults_plan_runs_seed_0_pipelined_and_the_file_stem_as_name():
    exp = expand({"instances": [{"name": "pair", "topology": "t.yaml", "poses": "p.yaml"}]}, "stem", _files(1))
    (run,) = exp.runs
    assert (exp.name, run.run_id, run.run, run.seed, run.mode, run.routes) == \
        ("stem", "pair/s0-pipelined", "plan", 0, "pipelined", True)
    assert run.kinematics == Kinematics()


def test_plan_runs_ignore_noise_and_the_top_level_helpers_is_a_default():
    data = {"noise": [{"pose": 0.01}, {"pose": 0.02}], "max_time": 60, "helpers": 3,
            "instances": [{"name": "a", "generate": {"modules": 5}},
                          {"name": "b", "generate": {"modules": 5, "helpers": 1}}]}
    a, b = expand(data, "e", {}).runs
    assert (a.run_id, a.pose_noise, a.max_time, a.generate_poses.helpers) == ("a/n5-s0-pipelined", 0.0, None, 3)
    assert b.generate_poses.helpers == 1


def test_unrouted_instances_run_once_per_seed_and_seed_ranges():
    data = {"modes": ["paper", "pipelined"], "seeds": {"start": 3, "count": 2},
            "instances": [{"name": "g", "routes": False, "generate": {"modules": 5}}]}
    assert [r.run_id for r in expand(data, "e", {}).runs] == ["g/n5-s3-unrouted", "g/n5-s4-unrouted"]
    assert not expand(data, "e", {}).runs[0].routes


@pytest.mark.parametrize("data, field, says", [
    ({"instances": [{"name": "a", "topology": "t.yaml", "poses": "p.yaml", "generate": {"modules": 3}}]},
     "instances[0]", "both 'topology' and 'generate'"),
    ({"instances": [{"name": "a"}]}, "instances[0]", "neither 'topology' nor 'generate'"),
    ({"instances": [{"name": "a", "topology": "t.yaml"}]}, "instances[0]", "neither 'poses' nor 'generate_poses'"),
    ({"instances": [{"name": "a", "generate": {"modules": 3}, "poses": "p.yaml"}]}, "instances[0].poses",
     "generate:"),
    ({"instances": [{"name": "a", "topology": "t.yaml", "poses": "p.yaml"},
                    {"name": "a", "topology": "t.yaml", "poses": "p.yaml"}]}, "instances[1].name", "given twice"),
    ({"run": "simulate", "routes": False, "instances": [{"name": "a", "generate": {"modules": 3}}]}, "routes",
     "needs a routed plan"),
])
def test_inconsistent_experiments_name_the_field(data, field, says):
    with pytest.raises(InputError) as err:
        expand(data, "e", _files(2))
    assert err.value.field == field and says in err.value.message


def test_key_is_json_and_changes_with_the_inputs_only():
    data = {"instances": [{"name": "pair", "topology": "t.yaml", "poses": "p.yaml"}]}
    (a,) = expand(data, "e", _files(1)).runs
    (b,) = expand(data, "e", _files(1)).runs
    changed = {**_files(1), "instances[0].poses": Text(name="p.yaml", text=POSES.text.replace("0.3", "0.4"))}
    (c,) = expand(data, "e", changed).runs
    assert json.loads(json.dumps(a.key())) == a.key() == b.key()
    assert c.key() != a.key()
    assert expand({**data, "modes": ["paper"]}, "e", _files(1)).runs[0].key() != a.key()


def _spec():
    return expand({"instances": [{"name": "pair", "topology": "t.yaml", "poses": "p.yaml"}]}, "e", _files(1)).runs[0]


def test_rows_have_the_contract_columns_and_failures_keep_their_message():
    row = make_row(_spec(), {"n": 2, "helpers": 0, "success": True, "makespan": 12.5, "planning_time": 0.25,
                             "wall_time": 0.5, "groups": 1, "actions": 1, "planned_makespan": 12.5})
    assert list(row) == list(COLUMNS)
    assert set(CONTRACT) <= set(row)
    assert (row["instance"], row["n"], row["seed"], row["mode"], row["success"], row["makespan"]) == \
        ("pair", 2, 0, "pipelined", True, 12.5)
    bad = failed_row(_spec(), "PlanningError", "no route\nfor module 3", {"n": 2})
    assert (bad["success"], bad["error"], bad["message"], bad["n"]) == (False, "PlanningError",
                                                                       "no route for module 3", 2)


def test_results_csv_round_trips_typed_values():
    rows = [make_row(_spec(), {"n": 2, "success": True, "makespan": 12.5, "planning_time": 0.25}),
            failed_row(_spec(), "InputError", 'p.yaml:3: modules.1: "quoted", with a comma')]
    text = results_csv(rows)
    raw = list(csv.reader(io.StringIO(text)))
    assert raw[0] == list(COLUMNS) and len(raw) == 3
    assert raw[1][COLUMNS.index("success")] == "true" and raw[2][COLUMNS.index("success")] == "false"
    back = parse_results_csv(text, "results.csv")
    assert back[0]["n"] == 2 and back[0]["makespan"] == 12.5 and back[0]["success"] is True
    assert back[0]["docked"] is None
    assert back[1]["message"] == 'p.yaml:3: modules.1: "quoted", with a comma'
    assert back[1]["success"] is False


def test_results_csv_without_a_needed_column_is_an_input_error():
    with pytest.raises(InputError) as err:
        parse_results_csv("instance,seed\nx,0\n", "r.csv")
    assert err.value.file == "r.csv" and "'n'" in err.value.message
    with pytest.raises(InputError, match="not a number"):
        parse_results_csv("instance,n,mode,success\nx,many,paper,true\n", "r.csv")


def test_summary_counts_successes_and_takes_medians_of_successful_runs():
    def row(seed, success, makespan, planning):
        return {**make_row(_spec(), {"n": 2, "success": success, "makespan": makespan, "planning_time": planning,
                                     "wall_time": 1.0}), "seed": seed, "run_id": f"pair/s{seed}-pipelined"}
    rows = [row(0, True, 10.0, 0.1), row(1, True, 20.0, 0.3), row(2, True, 60.0, 0.2),
            {**row(3, False, None, None), "error": "PlanningError", "message": "stuck"}]
    text = summary_markdown("demo", rows)
    assert text.startswith("# demo\n")
    assert "4 runs, 3 succeeded, 1 failed." in text
    assert "| pair | 2 | pipelined | 4 | 3 | 20.0 | - | 0.2 | 1 |" in text
    assert "- `pair/s3-pipelined`: PlanningError: stuck" in text


@pytest.mark.parametrize("n, helpers", [(7, 0), (9, 1), (200, 20)])
def test_auto_spread_is_a_spread_the_generator_accepts(n, helpers):
    topology = generate_topology(n, 0)
    spread = auto_spread(n + helpers, topology.module_width, 0.05)
    assert spread >= 1.0
    floor = generate_floor(topology, spread, 0.05, 0, helpers=helpers)
    assert len(floor.modules) == n and len(floor.helpers) == helpers


# --------------------------------------------------------------------------- the loader


def test_loader_resolves_paths_against_the_experiment_folder_and_ships_contents(tmp_path, monkeypatch):
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "e.yaml").write_text(
        "instances:\n"
        "  - {name: mm, topology: ../../examples/mobile-manipulator/topology.yaml,"
        " poses: ../../examples/mobile-manipulator/poses.yaml}\n".replace("../../examples", str(EXAMPLES)))
    monkeypatch.chdir(tmp_path)
    exp = load_experiment("exp/e.yaml")
    (run,) = exp.runs
    assert exp.name == "e"
    assert run.topology.text == (EXAMPLES / "mobile-manipulator" / "topology.yaml").read_text()
    assert run.topology.folder == "mobile-manipulator"
    assert run.poses.text == (EXAMPLES / "mobile-manipulator" / "poses.yaml").read_text()


def test_loader_relative_paths(tmp_path):
    (tmp_path / "inst").mkdir()
    (tmp_path / "inst" / "t.yaml").write_text(TOPO.text)
    (tmp_path / "e.yaml").write_text("instances:\n  - {name: a, topology: inst/t.yaml, poses: missing.yaml}\n")
    (run,) = load_experiment(str(tmp_path / "e.yaml")).runs
    assert run.topology.text == TOPO.text
    assert run.poses.text is None and "no such file" in run.poses.error  # a failed run, not a bad experiment


@pytest.mark.parametrize("text, where, says", [
    ("instances:\n  - {name: a, generate: {modules: 3}}\nmodes: [fast]\n", "e.yaml:3: modes[0]", "'fast'"),
    ("instances:\n  - {name: a, generate: {modules: 0}}\n", "e.yaml:2: instances[0].generate.modules", ""),
    ("instances:\n  - {name: a b, generate: {modules: 3}}\n", "e.yaml:2: instances[0].name", "a b"),
    ("colour: red\ninstances:\n  - {name: a, generate: {modules: 3}}\n", "e.yaml:1: colour", "unknown field"),
    ("instances:\n  - {name: a, generate: {modules: 3}}\n  - {name: a, generate: {modules: 4}}\n",
     "e.yaml:3: instances[1].name", "given twice"),
    ("instances:\n  - name: a\n    topology: t.yaml\n    generate: {modules: 3}\n", "e.yaml:2: instances[0]",
     "both"),
    ("instances: [\n", "e.yaml", "YAML syntax error"),
])
def test_bad_experiment_files_name_file_line_and_field(tmp_path, text, where, says):
    (tmp_path / "e.yaml").write_text(text)
    with pytest.raises(InputError) as err:
        load_experiment(str(tmp_path / "e.yaml"))
    line = err.value.one_line()
    assert line.startswith(str(tmp_path / "e.yaml")[: -len("e.yaml")] + where) and says in line
