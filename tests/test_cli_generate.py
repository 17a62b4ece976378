"""``smores generate topology`` / ``smores generate poses`` through the real console script, and the YAML writers.

The invocations are launched at once on a thread pool by the module fixture
(:func:`jobs`), as in :mod:`tests.test_cli`; each test waits for its own.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.distance import pdist

from smores_cli.core.geometry import Face
from smores_cli.core.model import Connection, Floor, Poses, Topology
from smores_cli.core.validation import validate
from smores_cli.experiments.floors import generate_floor
from smores_cli.experiments.generation import SHAPES, generate_topology
from smores_cli.io.files import load_poses, load_topology
from smores_cli.io.instances import poses_yaml, topology_yaml
from tests.test_cli import assert_error, assert_no_output_file, run, shell

TOPOLOGY = ["generate", "topology", "--modules", "12", "--seed", "4"]
USAGE = {
    "modules-0": ["generate", "topology", "--modules", "0", "--seed", "1"],
    "unknown-shape": ["generate", "topology", "--modules", "5", "--seed", "1", "--shape", "blob"],
}


def _then(future, then):
    return lambda: then(future.result())


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Every invocation of this module, launched at once; ``jobs[name].result()`` waits for one.

    Each pays the interpreter's start-up, so there are few: the option checks
    themselves are click's, and the generators are tested in-process in
    tests/test_generation.py.
    """
    pool = ThreadPoolExecutor(max_workers=(os.cpu_count() or 2) + 2)
    futures = {}

    def submit(name, fn, *args):
        futures[name] = pool.submit(fn, *args)

    def folder(name):
        return tmp_path_factory.mktemp(name)

    # the whole way: generate both files, then plan them (routed, with helpers, verified by the checker)
    submit("pipeline", shell, "smores generate topology --modules 8 --shape grid-tree --lr-faces --seed 2 -o t.yaml"
                              " && smores generate poses t.yaml --spread 1.2 --min-gap 0.05 --seed 2 --helpers 2"
                              " -o p.yaml && smores plan t.yaml p.yaml -o plan.json", folder("pipeline"))
    submit("stdout", run, TOPOLOGY, folder("stdout"))
    submit("written", run, [*TOPOLOGY, "--shape", "tree", "-o", "sub/t.yaml"], folder("written"))
    submit("lr", run, [*TOPOLOGY, "--shape", "snake", "--lr-faces", "--module-width", "0.1"], folder("lr"))
    submit("poses-stdin", _then(futures["stdout"], lambda made: run(
        ["generate", "poses", "-", "--spread", "1.5", "--min-gap", "0.03", "--seed", "9", "--helpers", "3"],
        folder("poses-stdin"), made.out)))
    small = folder("small")
    (small / "t.yaml").write_text(topology_yaml(generate_topology(6, 0, "snake")), encoding="utf-8")
    submit("spread-too-small", run, ["generate", "poses", "t.yaml", "--spread", "0.2", "--min-gap", "0.05",
                                     "--seed", "1", "-o", "out.yaml"], small)
    dup = folder("dup")
    (dup / "t.yaml").write_text("modules:\n  - 0\n  - 1\n  - 1\n", encoding="utf-8")
    submit("duplicate-id", run, ["generate", "poses", "t.yaml", "--spread", "2", "--min-gap", "0.05", "--seed", "1",
                                 "-o", "out.yaml"], dup)
    usage = folder("usage")
    for name, args in USAGE.items():
        submit(f"usage:{name}", run, [*args, "-o", "out.yaml"], usage)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def _load(tmp_path: Path, text: str, kind: str):
    path = tmp_path / f"{kind}.yaml"
    path.write_text(text, encoding="utf-8")
    return (load_topology if kind == "topology" else load_poses)(str(path))[0]


# --------------------------------------------------------------------------- good paths


def test_generated_files_plan_with_routes_and_helpers(jobs):
    r = jobs["pipeline"].result()
    assert r.rc == 0 and r.err == "", r.err
    topology, _ = load_topology(str(r.folder / "t.yaml"))
    floor, _ = load_poses(str(r.folder / "p.yaml"))
    assert topology.modules == tuple(range(8)) and floor.helpers.ids == ("H0", "H1")
    plan = json.loads((r.folder / "plan.json").read_text(encoding="utf-8"))
    assert plan["routes"] and plan["root"]["target"] == 0
    assert len([a for g in plan["groups"] for a in g["actions"]]) == 7


def test_topology_goes_to_stdout_and_loads_back(jobs, tmp_path):
    r = jobs["stdout"].result()
    assert r.rc == 0 and r.err == "", r.err
    first = r.out.splitlines()[0]
    assert first.startswith("# ") and "--modules 12" in first and "--seed 4" in first  # says how it was made
    t = _load(tmp_path, r.out, "topology")
    assert t.modules == tuple(range(12)) and t.module_width == 0.08
    root = validate(t).tree
    assert not any(root.face[v].is_side for v in root.order[1:])  # without --lr-faces no dock needs a helper


def test_output_file_is_written_atomically_with_the_same_bytes(jobs):
    r = jobs["written"].result()
    assert r.rc == 0 and r.raw == b"" and r.err == "", r.err
    assert (r.folder / "sub" / "t.yaml").read_bytes() == jobs["stdout"].result().raw  # --shape tree: the default
    assert not list((r.folder / "sub").glob(".t.yaml.*"))


def test_shape_lr_faces_and_module_width(jobs, tmp_path):
    r = jobs["lr"].result()
    assert r.rc == 0, r.err
    t = _load(tmp_path, r.out, "topology")
    assert t.module_width == 0.1
    degrees = [sum(m in (c.a, c.b) for c in t.connections) for m in t.modules]
    assert max(degrees) == 2  # a snake
    assert any(c.face_a.is_side for c in t.connections)  # 11 grown modules, a side face each with chance 1/2
    validate(t)


def test_poses_from_stdin_keep_the_gap_and_load_back(jobs, tmp_path):
    r = jobs["poses-stdin"].result()
    assert r.rc == 0 and r.err == "", r.err
    f = _load(tmp_path, r.out, "poses")
    assert f.modules.ids == tuple(range(12)) and f.helpers.ids == ("H0", "H1", "H2")
    xy = np.vstack([f.modules.array[:, :2], f.helpers.array[:, :2]])
    assert np.all(np.abs(xy) <= 0.75)
    assert pdist(xy).min() >= 0.08 * math.sqrt(2) + 0.03


# --------------------------------------------------------------------------- bad arguments


def test_too_small_a_spread_is_one_line_and_no_file(jobs):
    r = jobs["spread-too-small"].result()
    assert_error(r, "spread", None, "0.2 m square", "6 modules", "expected a spread of at least")
    assert_no_output_file(r.folder, "out.yaml")


def test_a_bad_topology_file_is_blamed_with_its_line(jobs):
    r = jobs["duplicate-id"].result()
    assert_error(r, "t.yaml:4", "modules[2]", "listed twice")
    assert_no_output_file(r.folder, "out.yaml")


@pytest.mark.parametrize("name", USAGE)
def test_usage_errors_exit_2(jobs, name):
    r = jobs[f"usage:{name}"].result()
    assert r.rc == 2, (r.rc, r.err)
    assert r.raw == b"" and "Traceback" not in r.err
    assert r.err.startswith("Usage: smores generate ")
    assert_no_output_file(r.folder, "out.yaml")


# --------------------------------------------------------------------------- the YAML writers


@pytest.mark.parametrize("shape", SHAPES)
def test_writers_round_trip_exactly(shape, tmp_path):
    t = generate_topology(15, 3, shape, True)
    f = generate_floor(t, 1.5, 0.01, 3, helpers=2)
    back = _load(tmp_path, topology_yaml(t, header="made\nby a test"), "topology")
    assert back == t
    floor = _load(tmp_path, poses_yaml(f), "poses")
    assert floor.modules.ids == f.modules.ids and floor.helpers.ids == f.helpers.ids
    assert np.array_equal(floor.modules.array, f.modules.array)
    assert np.array_equal(floor.helpers.array, f.helpers.array)


def test_writers_quote_what_must_be_quoted(tmp_path):
    ids = ("1", 1, "a,b", "yes", "x: y", "null")
    conns = tuple(Connection(ids[k], Face.BOTTOM, ids[k + 1], Face.BOTTOM if k == 0 else Face.TOP,
                             0 if k == 0 else None) for k in range(len(ids) - 1))
    t = Topology(name="it's: {odd}", module_width=0.08, modules=ids, connections=conns)
    text = topology_yaml(t)
    assert "  - {a: '1', face_a: BOTTOM, b: 1, face_b: BOTTOM, orientation: 0}" in text  # the examples' layout
    assert _load(tmp_path, text, "topology") == t
    rows = np.array([[0.1 * k, -0.0001 * k, 3.1415 - k] for k in range(len(ids))])
    floor = Floor(modules=Poses(ids, rows), helpers=Poses(("H 0",), np.array([[1e-4, 2.5, -3.1415]])))
    back = _load(tmp_path, poses_yaml(floor), "poses")
    assert back.modules.ids == ids and back.helpers.ids == ("H 0",)
    assert np.array_equal(back.modules.array, rows) and np.array_equal(back.helpers.array, floor.helpers.array)


def test_writers_handle_a_lone_module(tmp_path):
    t = generate_topology(1, 0)
    text = topology_yaml(t)
    assert yaml.safe_load(text)["connections"] == []
    assert _load(tmp_path, text, "topology") == t
    f = generate_floor(t, 0.0, 0.0, 0)
    assert poses_yaml(f).splitlines() == ["modules:", f"  0: {{x: 0.0, y: 0.0, theta: {float(f.modules.array[0, 2])!r}}}"]
