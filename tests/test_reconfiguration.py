"""Parallel reconfiguration (Sec. 6.4): undock what the mapping does not keep, then assemble the goal."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.core.errors import InputError
from smores_cli.core.model import Connection, Topology, connection_key
from smores_cli.experiments.generation import random_topology
from smores_cli.io import documents as docs
from smores_cli.reconfiguration import reconfigure

from .test_cli import run


def apply_actions(connections, undock, groups) -> set:
    """The connections after running ``undock`` then the docks of ``groups`` on ``connections``.

    Every item is a :func:`~smores_cli.execution.fleet.connection_key`; raises ``ValueError`` when an undock
    names a connection that is not there or a dock uses a face that is taken (an inconsistent plan).
    """
    held = {connection_key(*c) for c in connections}
    for u in undock:
        key = connection_key(u.module, u.face, u.to, u.to_face)
        if key not in held:
            raise ValueError(f"undock of a connection that is not there: {key}")
        held.discard(key)
    for g in groups:
        for a in g.actions:
            used = {(k[0], k[1]) for k in held} | {(k[2], k[3]) for k in held}
            if (a.module, a.face) in used or (a.to, a.to_face) in used:
                raise ValueError(f"dock onto a face in use: {a}")
            held.add(connection_key(a.module, a.face, a.to, a.to_face))
    return held


def _goal_in_physical_ids(goal, f):
    inverse = {g: p for p, g in f.items()}
    return {connection_key(inverse[c.a], c.face_a, inverse[c.b], c.face_b) for c in goal.connections}


def _in_place(r, placed=None):
    """Physical modules joined to ``placed`` (the goal's root) by kept connections: in place with them."""
    kept_goal = {connection_key(r.mapping.f[c.a], c.face_a, r.mapping.f[c.b], c.face_b) for c in r.mapping.kept}
    inverse = {g: p for p, g in r.mapping.f.items()}
    tree = r.plan.assignment.unfolding.tree
    placed = set(placed or {r.plan.assignment.root_module})
    for v in tree.order[1:]:  # BFS order: parents first
        if connection_key(v, tree.face[v], tree.parent[v], tree.parent_face[v]) in kept_goal and \
                inverse[tree.parent[v]] in placed:
            placed.add(inverse[v])
    return placed, kept_goal


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 9), st.integers(0, 10_000), st.integers(0, 10_000))
def test_undocks_then_docks_turn_the_initial_topology_into_the_goal(n, s1, s2):
    initial, goal = random_topology(n, s1), random_topology(n, s2)
    r = reconfigure(initial, goal)
    f = r.mapping.f
    assert sorted(f) == sorted(initial.modules) and sorted(f.values()) == sorted(goal.modules)
    initial_keys = [(c.a, c.face_a, c.b, c.face_b) for c in initial.connections]
    assert apply_actions(initial_keys, r.undock, r.plan.groups) == _goal_in_physical_ids(goal, f)
    docks = [a for g in r.plan.groups for a in g.actions]
    kept = len(r.mapping.kept)
    assert len(r.undock) == len(docks) == n - 1 - kept  # each change is one undock and one dock
    # the modules that stay joined to the goal's root by kept connections are on their targets already
    a = r.plan.assignment
    placed, _ = _in_place(r)
    for m in placed:
        assert np.allclose(a.targets.pose(m), a.floor.modules.pose(m), atol=1e-9), m
    assert not placed & {x.module for x in docks}


def test_a_relabelled_copy_keeps_every_connection():
    initial = random_topology(8, 3)
    rename = {m: 100 + i for i, m in enumerate(reversed(initial.modules))}
    goal = Topology("copy", initial.module_width, tuple(rename[m] for m in initial.modules),
                    tuple(Connection(rename[c.a], c.face_a, rename[c.b], c.face_b, c.orientation)
                          for c in initial.connections))
    r = reconfigure(initial, goal)
    assert r.undock == () and r.plan.groups == () and len(r.mapping.kept) == 7
    a = r.plan.assignment
    for m in initial.modules:  # nothing moves
        assert np.allclose(a.targets.pose(m), a.floor.modules.pose(m), atol=1e-9)


def test_children_dock_after_their_parents_and_kept_connections_are_skipped():
    initial, goal = random_topology(12, 1), random_topology(12, 2)
    r = reconfigure(initial, goal)
    placed, kept_goal = _in_place(r)
    for g in r.plan.groups:
        for a in g.actions:
            assert connection_key(r.mapping.f[a.module], a.face, r.mapping.f[a.to], a.to_face) not in kept_goal
        assert all(a.to in placed for a in g.actions)  # a parent is in place when its children dock
        placed, _ = _in_place(r, placed | {a.module for a in g.actions})


def test_different_module_counts_are_refused():
    with pytest.raises(InputError, match="modules"):
        reconfigure(random_topology(5, 1), random_topology(6, 1))


def test_the_cli_writes_a_plan_with_its_undocks(tmp_path):
    (tmp_path / "a.yaml").write_text("name: a\nmodules: [1, 2, 3]\nconnections:\n"
                                     "  - {a: 2, face_a: BOTTOM, b: 1, face_b: TOP}\n"
                                     "  - {a: 3, face_a: BOTTOM, b: 2, face_b: TOP}\n")
    (tmp_path / "b.yaml").write_text("name: b\nmodules: [1, 2, 3]\nconnections:\n"
                                     "  - {a: 2, face_a: BOTTOM, b: 1, face_b: TOP}\n"
                                     "  - {a: 3, face_a: LEFT, b: 1, face_b: BOTTOM}\n")
    r = run(["reconfigure", "a.yaml", "b.yaml"], tmp_path)
    assert r.rc == 0, r.err
    doc = json.loads(r.out)
    assert doc["format"] == "smores.plan/1" and doc["kept"] == 1 and doc["mapping_exact"] is True
    assert len(doc["undock"]) == 1 and sum(len(g["actions"]) for g in doc["groups"]) == 1
    assert {json.dumps(c, sort_keys=True) for c in doc["initial_connections"]} == {
        json.dumps({"a": 2, "face_a": "BOTTOM", "b": 1, "face_b": "TOP"}, sort_keys=True),
        json.dumps({"a": 3, "face_a": "BOTTOM", "b": 2, "face_b": "TOP"}, sort_keys=True)}
    plan = docs.read_plan(doc)  # the document reads back as a plan
    assert plan.assignment.unfolding.topology.name == "b"
    # placed by one module's pose; bad inputs are one line naming the file
    (tmp_path / "p.yaml").write_text("modules:\n  2: {x: 1.0, y: 2.0, theta: 0.5}\n")
    r = run(["reconfigure", "a.yaml", "b.yaml", "--poses", "p.yaml"], tmp_path)
    assert r.rc == 1 and "helper" in r.err and "p.yaml" in r.err  # routed, the LEFT dock needs a helper
    r = run(["reconfigure", "a.yaml", "b.yaml", "--poses", "p.yaml", "--no-routes"], tmp_path)
    assert r.rc == 0, r.err
    two = next(m for m in json.loads(r.out)["initial"]["modules"] if m["id"] == 2)
    assert (two["x"], two["y"], two["theta"]) == pytest.approx((1.0, 2.0, 0.5))
    (tmp_path / "c.yaml").write_text("name: c\nmodules: [1, 2]\nconnections:\n"
                                     "  - {a: 2, face_a: BOTTOM, b: 1, face_b: TOP}\n")
    r = run(["reconfigure", "a.yaml", "c.yaml"], tmp_path)
    assert r.rc == 1 and r.err.count("\n") == 1 and "modules" in r.err
    (tmp_path / "d.yaml").write_text("name: d\nmodules: [1, 2, 3]\nconnections:\n"
                                     "  - {a: 2, face_a: BOTTOM, b: 1, face_b: TOP}\n"
                                     "  - {a: 3, face_a: BOTTOM, b: 1, face_b: TOP}\n")
    r = run(["reconfigure", "a.yaml", "d.yaml"], tmp_path)
    assert r.rc == 1 and "d.yaml" in r.err and r.err.count("\n") == 1


def test_the_walker_to_arm_example_reproduces_table_4(tmp_path):
    """Sec. 6.4: the paper's mapping keeps 6 connections; undock Table 4's four, then dock (5, T, 8, B) and
    (4, T, 10, B) in parallel, then (6, T, 2, B), then (7, T, 6, B)."""
    from .test_cli import EXAMPLES

    folder = EXAMPLES / "reconfigure-walker-to-arm"
    r = run(["reconfigure", str(folder / "initial.yaml"), str(folder / "goal.yaml")], tmp_path)
    assert r.rc == 0, r.err
    doc = json.loads(r.out)
    assert doc["kept"] == 6 and doc["mapping_exact"] is True
    assert {(u["module"], u["face"], u["to"], u["to_face"]) for u in doc["undock"]} == {
        (5, "TOP", 4, "TOP"), (7, "TOP", 6, "TOP"), (4, "LEFT", 2, "LEFT"), (6, "RIGHT", 2, "RIGHT")}
    assert [{(a["module"], a["face"], a["to"], a["to_face"]) for a in g["actions"]} for g in doc["groups"]] == [
        {(5, "TOP", 8, "BOTTOM"), (4, "TOP", 10, "BOTTOM")}, {(6, "TOP", 2, "BOTTOM")}, {(7, "TOP", 6, "BOTTOM")}]


def test_the_walker_to_arm_reconfiguration_routes_and_simulates(tmp_path):
    """With poses the plan is routed (and checked); in PyBullet the walker starts connected, undocks Table 4's
    four connections first, and ends as the vehicle with an arm, read back from the log."""
    from smores_cli.io.runlog import read_run

    from .test_cli import EXAMPLES
    from .test_simulate import _assert_on_targets

    folder = EXAMPLES / "reconfigure-walker-to-arm"
    (tmp_path / "p.yaml").write_text("modules:\n  3: {x: 0.2, y: -0.1, theta: 0.3}\n")
    r = run(["reconfigure", str(folder / "initial.yaml"), str(folder / "goal.yaml"), "--poses", "p.yaml",
             "-o", "plan.json"], tmp_path)
    assert r.rc == 0, r.err
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["kept"] == 6 and len(doc["undock"]) == 4 and doc["makespan"] > 0 and "routes" in doc
    assert run(["check", "plan.json"], tmp_path).rc == 0
    r = run(["simulate", "plan.json", "--log", "run.mcap", "--pose-noise", "0.001"], tmp_path)
    assert r.rc == 0, r.err
    report = json.loads(r.out)
    f = {int(p): g for p, g in doc["mapping"].items()}
    inverse = {g: p for p, g in f.items()}
    goal = {connection_key(inverse[c["a"]], c["face_a"], inverse[c["b"]], c["face_b"])
            for c in doc["topology"]["connections"]}
    assert {connection_key(c["a"], c["face_a"], c["b"], c["face_b"]) for c in report["connections"]} == goal
    log = read_run(tmp_path / "run.mcap")
    assert [e["kind"] for e in log.events].count("undock") == 4
    assert [e["kind"] for e in log.events].index("undock") < [e["kind"] for e in log.events].index("docked")
    _assert_on_targets(doc, log, 0.01)


@pytest.mark.parametrize("n, seeds", [(6, range(6)), (10, range(4)), (20, range(2))])
def test_routed_reconfigurations_of_random_trees_succeed(n, seeds):
    """Routed, every random pair plans: the undocked modules, packed where they were docked, step apart by
    clearance moves; every plan passed the safety check (route_plan) and still turns G_i into G_g."""
    from smores_cli.core.model import Poses

    for seed in seeds:
        initial, goal = random_topology(n, seed), random_topology(n, seed + 50)
        r = reconfigure(initial, goal, helpers=Poses(("H",), np.array([[0.8, 0.5, 3.0]])), routes=True)
        initial_keys = [(c.a, c.face_a, c.b, c.face_b) for c in initial.connections]
        assert apply_actions(initial_keys, r.undock, r.plan.groups) == _goal_in_physical_ids(goal, r.mapping.f)
        assert r.plan.choreography.makespan > 0
