"""Consistency of the reconstructed Sec. 6.4 example (examples/reconfigure-walker-to-arm).

The paper gives the mapping f, Table 4 and the goal depths of the moved
modules, not the two topologies (Fig. 20 is a picture).  These tests check the
reconstruction against what the text states, straight from the definitions
(kept connection = same two (module, face) ends after relabelling by f; depth =
BFS distance from the goal root), independent of any mapping code.
"""

from __future__ import annotations

from collections import deque

import pytest

from smores_cli.core.geometry import Face
from smores_cli.core.validation import validate
from smores_cli.io.files import load_topology

from .conftest import EXAMPLES

FOLDER = EXAMPLES / "reconfigure-walker-to-arm"
T, B, L, R = Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT

# Sec. 6.4: f: V_i -> V_g (physical/initial id -> goal id)
F = {1: 1, 3: 8, 9: 5, 8: 3, 2: 9, 11: 4, 10: 2, 4: 6, 6: 10, 5: 7, 7: 11}
# Table 4, physical ids: (module, face, to, to_face)
UNDOCKS = [(5, T, 4, T), (7, T, 6, T), (4, L, 2, L), (6, R, 2, R)]
DOCKS = [(5, T, 8, B), (7, T, 6, B), (4, T, 10, B), (6, T, 2, B)]
# the text: "the depth of Module 4 and Module 5 in the goal configuration are both 2,
# the depth of Module 6 is 3, and the depth of Module 7 is 4"
STATED_DEPTHS = {4: 2, 5: 2, 6: 3, 7: 4}


def ends(a, fa, b, fb) -> frozenset:
    return frozenset({(a, fa), (b, fb)})


def edges(topology) -> set:
    return {ends(c.a, c.face_a, c.b, c.face_b) for c in topology.connections}


def relabel(edge: frozenset, mapping: dict) -> frozenset:
    return frozenset((mapping[m], face) for m, face in edge)


def bfs(topology, root) -> tuple[dict, dict]:
    """(depth, parent) of every module, BFS from ``root``."""
    adj = {m: [] for m in topology.modules}
    for c in topology.connections:
        adj[c.a].append(c.b)
        adj[c.b].append(c.a)
    depth, parent, queue = {root: 0}, {root: None}, deque([root])
    while queue:
        v = queue.popleft()
        for u in adj[v]:
            if u not in depth:
                depth[u], parent[u] = depth[v] + 1, v
                queue.append(u)
    return depth, parent


@pytest.fixture(scope="module")
def initial():
    return load_topology(str(FOLDER / "initial.yaml"))[0]


@pytest.fixture(scope="module")
def goal():
    return load_topology(str(FOLDER / "goal.yaml"))[0]


def test_the_paper_mapping_is_a_bijection_of_1_to_11():
    assert sorted(F) == list(range(1, 12)) and sorted(F.values()) == list(range(1, 12))


def test_both_are_valid_trees_of_eleven_modules(initial, goal):
    for t in (initial, goal):
        assert sorted(t.modules) == list(range(1, 12))
        assert len(t.connections) == 10
        u = validate(t)  # tree, faces used once, unfolds with unique centres (Definition 1)
        assert len({(i, j) for i, j, _ in u.cells.values()}) == 11


def test_undocked_initial_connections_are_exactly_table_4s_undocks(initial, goal):
    goal_edges = edges(goal)
    not_kept = {e for e in edges(initial) if relabel(e, F) not in goal_edges}
    assert not_kept == {ends(*u) for u in UNDOCKS}


def test_docked_goal_connections_are_exactly_table_4s_docks(initial, goal):
    inverse = {g: p for p, g in F.items()}
    initial_edges = edges(initial)
    new = {relabel(e, inverse) for e in edges(goal)} - initial_edges
    assert new == {ends(*d) for d in DOCKS}


def test_the_goal_is_the_kept_walker_plus_the_docks(initial, goal):
    undocked = {ends(*u) for u in UNDOCKS}
    expected = {relabel(e, F) for e in edges(initial) - undocked} | {relabel(ends(*d), F) for d in DOCKS}
    assert edges(goal) == expected


def test_stated_goal_depths_hold_for_physical_modules(goal):
    depth, _ = bfs(goal, F[1])  # tau_g = Module 1
    assert {m: depth[F[m]] for m in STATED_DEPTHS} == STATED_DEPTHS


def test_the_goal_id_reading_of_the_stated_depths_does_not_hold(goal):
    # physical 4 and 5 dock in the same parallel round, so goal ids 6 = f(4) and 7 = f(5) cannot be
    # at depths 3 and 4: the text speaks of physical modules
    depth, _ = bfs(goal, 1)
    assert {v: depth[v] for v in STATED_DEPTHS} != STATED_DEPTHS


def test_each_dock_joins_a_child_to_its_goal_parent_in_the_stated_order(goal):
    depth, parent = bfs(goal, F[1])
    inverse = {g: p for p, g in F.items()}
    for m, _, to, _ in DOCKS:
        assert inverse[parent[F[m]]] == to
    rounds = {}
    for m, *_ in DOCKS:
        rounds.setdefault(depth[F[m]], set()).add(m)
    # "first (5, T, 8, B) and (4, T, 10, B) in parallel, then (6, T, 2, B), finally (7, T, 6, B)"
    assert rounds == {2: {4, 5}, 3: {6}, 4: {7}}


def test_roots(initial, goal):
    # tau_g = Module 1 is Algorithm 1's centre of the goal
    assert validate(goal).root == 1
    # tau_i = Module 1 cannot be the centre of the walker: 2, 4, 5, 6, 7 hang together by the
    # undocked connections, 2 is not joined to 1 (it is at goal depth 2), so the branch of 1
    # holding them has at least 6 > 11/2 modules; Algorithm 1 picks the spine module 3
    _depth, parent = bfs(initial, 1)
    branch = {m for m in initial.modules if m != 1 and _top(parent, m) == _top(parent, 2)}
    assert {2, 4, 5, 6, 7} < branch and len(branch) > len(initial.modules) / 2
    assert validate(initial).root == 3


def _top(parent: dict, m):
    """The neighbour of the root on the path from the root to ``m``."""
    while parent[parent[m]] is not None:
        m = parent[m]
    return m
