"""Assembly by disassembly: an order exists for open-lane trees, and every approach is clear."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from smores_cli.core.errors import PlanningError
from smores_cli.core.geometry import point_path_distance, relative
from smores_cli.core.model import Connection, Face, Topology
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.motion.assembly_order import docking_order
from smores_cli.motion.spacetime import Grid
from smores_cli.planning import plan


def _inputs(topology, helpers=2):
    """(plan, targets, grid) of a topology, with a grid reaching well beyond its targets."""
    p = plan(topology, random_floor(len(topology.modules), 1, helpers=helpers))
    a = p.assignment
    base = a.targets.pose(a.root_module)
    targets = {m: relative(base, a.targets.pose(m))[0] for m in a.floor.modules.ids}
    xy = np.array([t[:2] for t in targets.values()])
    lo, hi = np.floor(xy.min(axis=0) / 0.1).astype(int) - 8, np.ceil(xy.max(axis=0) / 0.1).astype(int) + 8
    return p, targets, Grid(0.1, tuple(lo), tuple(hi))


def _order(topology, helpers=2, keep_groups=False):
    p, targets, grid = _inputs(topology, helpers)
    actions = [act for g in p.groups for act in g.actions]
    result = docking_order(targets, p.groups, p.assignment.root_module, grid, 0.08, 0.1, keep_groups=keep_groups)
    return p, targets, actions, grid, result


def _assert_valid(p, targets, actions, grid, result):
    """The invariants of a docking order (see :class:`DockingOrder`)."""
    root = p.assignment.root_module
    parent = {act.module: act.to for act in actions}
    position = {m: i for i, m in enumerate(result.order)}
    assert len(result.order) == len(position) and set(position) == set(parent)
    assert set(result.lanes) == set(position) and set(result.before) == set(position)
    sides = [m for m in result.order if parent[m] == root and next(a for a in actions if a.module == m).to_face.is_side]
    ends = [m for m in result.order if parent[m] == root and m not in sides]
    if sides and ends:
        assert max(position[m] for m in sides) < min(position[m] for m in ends)  # the root's sides first
    ids = [root] + list(result.order)
    tree = cKDTree(np.array([targets[k][:2] for k in ids]))
    for m in result.order:
        lane = result.lanes[m]
        assert lane.module == m and lane.to == parent[m]
        assert (lane.helper_node is None) == (next(a for a in actions if a.module == m).helper is None)
        if parent[m] != root:
            assert position[parent[m]] < position[m]  # children dock after parents
            assert parent[m] in result.before[m]
        for k in result.before[m]:
            assert position.get(k, -1) < position[m]
        for path in lane.phases(grid, 0.08, 0.1):  # clear of the root and every module docked before m
            reach = float(np.linalg.norm(path - path[0], axis=1).max()) + 0.08
            near = [i for i in tree.query_ball_point(path[0], reach) if i <= position[m]]
            if near:
                pts = np.array([targets[ids[i]][:2] for i in near])
                assert point_path_distance(pts, path).min() >= 0.08 - 1e-9


@settings(max_examples=20)
@given(st.integers(2, 60), st.integers(0, 10_000))
def test_every_approach_is_clear_of_the_modules_placed_before(n, seed):
    _assert_valid(*_order(random_topology(n, seed)))


@pytest.mark.parametrize("n, seed", [(200, 0), (300, 1), (300, 2), (400, 3), (500, 4)])
def test_large_random_topologies_can_always_be_ordered(n, seed):
    # trees this large used to close rings round empty pockets and narrow channels, which walled
    # staging cells in; the generator now keeps its free cells joined to the outside by wide channels
    _assert_valid(*_order(random_topology(n, seed), helpers=max(2, n // 10)))


@pytest.mark.parametrize("n, seed", [(20, 0), (40, 1), (60, 2), (100, 3)])
def test_kept_groups_dock_whole_and_in_order(n, seed):
    p, targets, actions, grid, result = _order(random_topology(n, seed), keep_groups=True)
    _assert_valid(p, targets, actions, grid, result)
    group_of = {act.module: i for i, g in enumerate(p.groups) for act in g.actions}
    assert [group_of[m] for m in result.order] == sorted(group_of[m] for m in result.order)


def test_the_order_is_deterministic():
    topology = random_topology(150, 5)
    p, targets, grid = _inputs(topology, helpers=15)
    args = (targets, p.groups, p.assignment.root_module, grid, 0.08, 0.1)
    a, b = docking_order(*args), docking_order(*args)
    assert a.order == b.order and a.before == b.before
    for m in a.order:
        la, lb = a.lanes[m], b.lanes[m]
        assert (la.node, la.helper_node, la.to) == (lb.node, lb.helper_node, lb.to)
        assert np.array_equal(la.staging, lb.staging) and np.array_equal(la.target, lb.target)


def test_two_modules_facing_each_other_unconnected_cannot_be_assembled():
    # 2 at lattice (1, 1) docks to 1 below it; 7 at (1, 2) docks to 6 above it: they touch face to face
    # unconnected, each in the other's only approach lane (the case random trees avoid with open lanes)
    b = Face.BOTTOM
    t = Topology("facing", 0.08, tuple(range(8)), (
        Connection(1, b, 0, Face.TOP), Connection(2, b, 1, Face.LEFT),
        Connection(3, b, 0, Face.LEFT), Connection(4, b, 3, Face.TOP), Connection(5, b, 4, Face.TOP),
        Connection(6, b, 5, Face.RIGHT), Connection(7, b, 6, Face.RIGHT),
    ))
    # the error names the cycle: each module must dock before the next, which stands in its lane (or where
    # it turns) or docks to it
    with pytest.raises(PlanningError, match="no docking order exists: modules block each other's approaches in a "
                                            r"cycle: module \d+ before \d+ \(which .+ face.+\), back to module"):
        _order(t, helpers=1)


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 60), st.integers(0, 10_000))
def test_a_module_in_the_way_of_a_turn_docks_after_it_or_waits_for_it(n, seed):
    """A module in the way of another's turn on the spot at its staging point (a turning cube sweeps
    w/sqrt(2)) that docks later waits until the turning module is docked."""
    from smores_cli.motion.assembly_order import _Scene

    _p, targets, actions, grid, result = _order(random_topology(n, seed))
    scene = _Scene(targets, grid, 0.08, 0.1)
    act = {a.module: a for a in actions}
    position = {m: i for i, m in enumerate(result.order)}
    for m in result.order:
        for k in (scene.ids[i] for i in scene.approach(m, act[m]).turns):
            if position.get(k, -1) > position[m]:
                assert m in result.before[k], (m, k)
