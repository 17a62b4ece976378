"""An experiment expanded into its runs: order, ids, defaults, consistency, identity (pure)."""

from __future__ import annotations

import json

import pytest

from smores_cli.core.errors import InputError
from smores_cli.core.model import Kinematics
from smores_cli.experiments.experiment import FloorSettings, Text, TopologySettings, auto_spread, expand
from smores_cli.experiments.floors import generate_floor
from smores_cli.experiments.generation import generate_topology

TOPO = Text(name="t.yaml", text="modules: [0, 1]\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n")
POSES = Text(name="p.yaml", text="modules:\n  0: {x: 0.0, y: 0.0, theta: 0.0}\n  1: {x: 0.3, y: 0.0, theta: 0.0}\n")


def _files(n_instances: int) -> dict:
    out = {}
    for i in range(n_instances):
        out[f"instances[{i}].topology"] = TOPO
        out[f"instances[{i}].poses"] = POSES
    return out


def one_spec():
    return expand({"instances": [{"name": "pair", "topology": "t.yaml", "poses": "p.yaml"}]}, "e", _files(1)).runs[0]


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


@pytest.mark.parametrize("n, helpers", [(7, 0), (9, 1), (200, 20)])
def test_auto_spread_is_a_spread_the_generator_accepts(n, helpers):
    topology = generate_topology(n, 0)
    spread = auto_spread(n + helpers, topology.module_width, 0.05)
    assert spread >= 1.0
    floor = generate_floor(topology, spread, 0.05, 0, helpers=helpers)
    assert len(floor.modules) == n and len(floor.helpers) == helpers
