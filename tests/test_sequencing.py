import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import Floor, Poses
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.planning import plan

from .conftest import load_task

T, B, L, R = Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT

# (m_i, c_i, m_j, c_j) groups from the captions of Fig. 8, Fig. 13 and Fig. 16 (physical ids)
PAPER_GROUPS = {
    "mobile-manipulator": [{(0, B, 1, L), (5, B, 1, R)}, {(2, B, 1, T), (6, T, 1, B)},
                           {(4, T, 6, B)}, {(3, T, 4, B)}],
    "holonomic-vehicle": [{(0, T, 1, L), (5, T, 1, R)}, {(4, T, 1, B), (8, T, 1, T)},
                          {(3, T, 8, B), (2, T, 5, B), (7, T, 4, B), (6, T, 0, B)}],
}


def _tuples(group):
    return {(a.module, a.face, a.to, a.to_face) for a in group.actions}


@pytest.mark.parametrize("name", sorted(PAPER_GROUPS))
def test_paper_action_groups_reproduced(name):
    p = plan(*load_task(name), routes=False)
    assert [_tuples(g) for g in p.groups] == PAPER_GROUPS[name]
    assert all(a.helper is None for g in p.groups for a in g.actions)


def test_rc_car_groups_and_helper():
    p = plan(*load_task("rc-car"), routes=False)
    # Fig. 16a: (1, R, 2, L) and (3, L, 2, R) through the one helping module; Fig. 16c lists the
    # published mapping's depth-2 group, ours swaps targets 4 and 6 (modules 7 and 4)
    assert _tuples(p.groups[0]) == {(1, R, 2, L), (3, L, 2, R)}
    assert [a.helper for a in p.groups[0].actions] == ["H", "H"]
    assert _tuples(p.groups[1]) == {(4, T, 1, B), (7, T, 3, B), (6, B, 3, T), (5, B, 1, T)}
    assert [g.depth for g in p.groups] == [1, 2]


def test_side_docking_without_helper_names_the_actions():
    topology, floor = load_task("rc-car")
    with pytest.raises(InputError) as info:
        plan(topology, Floor(floor.modules, Poses((), np.zeros((0, 3)))), routes=False)
    assert "(1, RIGHT, 2, LEFT)" in info.value.message and "(3, LEFT, 2, RIGHT)" in info.value.message
    assert info.value.field == "helpers"


@given(st.integers(1, 80), st.integers(0, 10_000), st.integers(1, 3))
def test_groups_respect_algorithm2_invariants(n, seed, helpers):
    p = plan(random_topology(n, seed), random_floor(n, seed, helpers=helpers), routes=False)
    tree, f = p.assignment.unfolding.tree, p.assignment.mapping
    m_tau = p.assignment.root_module
    placed = {m_tau}
    moved = []
    for k, g in enumerate(p.groups):
        assert g.actions, "empty groups are omitted"
        assert len({a.module for a in g.actions}) == len(g.actions)
        for a in g.actions:
            assert a.to in placed, "a module docks only to a module already in place"
            assert (a.helper is not None) == a.face.is_side
        placed |= {a.module for a in g.actions}
        moved += [a.module for a in g.actions]
        depths = {tree.depth[v] for v in tree.order if f[v] in {a.module for a in g.actions}}
        assert depths == {g.depth}
    assert sorted(moved, key=str) == sorted((m for m in f.values() if m != m_tau), key=str)
    assert [g.depth for g in p.groups] == sorted(g.depth for g in p.groups)
    # the root's LEFT/RIGHT docks come in a group before its TOP/BOTTOM docks
    root_groups = [g for g in p.groups if g.depth == 1]
    kinds = [{a.to_face.is_side for a in g.actions} for g in root_groups]
    assert all(len(k) == 1 for k in kinds)
    assert kinds in ([], [{True}], [{False}], [{True}, {False}])


def test_several_helpers_work_in_parallel():
    # a row of modules all docking LEFT faces to their parents' TOP, fanned out from a root
    topology = random_topology(40, 7)
    floor = random_floor(40, 7, helpers=3)
    p = plan(topology, floor, routes=False)
    for g in p.groups:
        used = [a.helper for a in g.actions if a.helper is not None]
        if len(used) >= 3:
            assert set(used) == {"H0", "H1", "H2"}
            counts = [used.count(h) for h in ("H0", "H1", "H2")]
            assert max(counts) - min(counts) <= 1
            break
    else:
        pytest.fail("no group with three or more side docks in the fixture")
