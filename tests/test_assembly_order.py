"""Assembly by disassembly: an order exists for open-lane trees, and every approach is clear."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.assembly_order import docking_order
from smores_cli.errors import PlanningError
from smores_cli.generation import random_floor, random_topology
from smores_cli.geometry import point_path_distance, relative
from smores_cli.model import Connection, Face, Topology
from smores_cli.planning import plan
from smores_cli.spacetime import Grid


def _order(topology, helpers=2):
    p = plan(topology, random_floor(len(topology.modules), 1, helpers=helpers))
    a = p.assignment
    base = a.targets.pose(a.root_module)
    targets = {m: relative(base, a.targets.pose(m))[0] for m in a.floor.modules.ids}
    actions = [act for g in p.groups for act in g.actions]
    grid = Grid(0.1, (-60, -60), (60, 60))
    return p, targets, actions, grid, docking_order(targets, p.groups, a.root_module, grid, 0.08, 0.1)


@settings(max_examples=20)
@given(st.integers(2, 60), st.integers(0, 10_000))
def test_every_approach_is_clear_of_the_modules_placed_before(n, seed):
    p, targets, actions, grid, result = _order(random_topology(n, seed))
    parent = {act.module: act.to for act in actions}
    position = {m: i for i, m in enumerate(result.order)}
    assert sorted(result.order, key=str) == sorted(parent, key=str)
    root = p.assignment.root_module
    for m in result.order:
        if parent[m] != root:
            assert position[parent[m]] < position[m]  # children dock after parents
            assert parent[m] in result.before[m]
        paths = result.lanes[m].phases(grid, 0.08, 0.1)
        placed = [root] + list(result.order[:position[m]])
        pts = np.array([targets[k][:2] for k in placed])
        for path in paths:
            assert point_path_distance(pts, path).min() >= 0.08 - 1e-9
        for k in result.before[m]:
            assert position.get(k, -1) < position[m]


def test_two_modules_facing_each_other_unconnected_cannot_be_assembled():
    # 2 at lattice (1, 1) docks to 1 below it; 7 at (1, 2) docks to 6 above it: they touch face to face
    # unconnected, each in the other's only approach lane (the case random trees avoid with open lanes)
    b = Face.BOTTOM
    t = Topology("facing", 0.08, tuple(range(8)), (
        Connection(1, b, 0, Face.TOP), Connection(2, b, 1, Face.LEFT),
        Connection(3, b, 0, Face.LEFT), Connection(4, b, 3, Face.TOP), Connection(5, b, 4, Face.TOP),
        Connection(6, b, 5, Face.RIGHT), Connection(7, b, 6, Face.RIGHT),
    ))
    with pytest.raises(PlanningError, match="no docking order exists: modules .+, .+ cannot be approached"):
        _order(t, helpers=1)
