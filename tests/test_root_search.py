import networkx as nx
import pytest
from hypothesis import given

from smores_cli.core.geometry import Face
from smores_cli.core.model import Connection, Topology
from smores_cli.core.root_search import connector_counts, find_root
from smores_cli.core.validation import check_structure

from .conftest import load_task
from .strategies import trees


def _graph(t: Topology) -> nx.Graph:
    g = nx.Graph()
    g.add_nodes_from(t.modules)
    g.add_edges_from((c.a, c.b) for c in t.connections)
    return g


def test_fig4_three_modules_root_is_module_2():
    # Sec. 4.1: connect(1, 2) = {TOP, TOP}, connect(2, 3) = {RIGHT, LEFT}; "the root module is Module 2"
    t = Topology("fig4", 0.08, (1, 2, 3), (Connection(1, Face.TOP, 2, Face.TOP), Connection(2, Face.RIGHT, 3, Face.LEFT)))
    root, cn, _ = find_root(t)
    assert root == 2
    assert cn[2] == {Face.TOP: 1, Face.RIGHT: 1, Face.LEFT: 0, Face.BOTTOM: 0}
    assert cn[1][Face.TOP] == 2 and cn[3][Face.LEFT] == 2


@pytest.mark.parametrize("name", ["mobile-manipulator", "holonomic-vehicle", "rc-car"])
def test_paper_tasks_root_is_target_module_0(name):
    # Sec. 6.1-6.3: "the root module tau is computed as Module 0" in all three targets
    topology, _ = load_task(name)
    assert find_root(topology)[0] == 0


@given(trees(max_size=25))
def test_cn_counts_modules_behind_each_face(t):
    # CN^v(c): modules reached from v through face c, by brute force on the graph
    g = _graph(t)
    cn = connector_counts(t)
    for c in t.connections:
        h = g.copy()
        h.remove_edge(c.a, c.b)
        assert cn[c.a][c.face_a] == len(nx.node_connected_component(h, c.b))
        assert cn[c.b][c.face_b] == len(nx.node_connected_component(h, c.a))
    for v in t.modules:
        used = {c.face_of(v) for c in t.connections if v in (c.a, c.b)}
        assert all(cn[v][f] == 0 for f in Face if f not in used)
        assert sum(cn[v].values()) == len(t.modules) - 1


@given(trees(max_size=25))
def test_root_satisfies_eq1_and_is_a_tree_centroid(t):
    root, cn, tree = find_root(t)
    n = len(t.modules)
    assert all(2 * k <= n for k in cn[root].values())  # Eq. 1
    # in a tree the centroids are exactly the barycentres (min total distance)
    assert root in nx.barycenter(_graph(t))
    assert tree.root == root and tree.depth[root] == 0


def test_two_centroids_break_ties_towards_the_shallower_tree():
    # 0 - 1 - 2 - 3 with 4 hanging off 2: centroid 2 only (n = 5) ...
    # a chain of 4 has two centroids (1 and 2), equal heights: the smaller id wins
    chain = Topology("chain", 0.08, (3, 2, 1, 0), tuple(
        Connection(i, Face.TOP, i + 1, Face.BOTTOM) for i in range(3)))
    assert find_root(chain)[0] == 1
    # 6 modules: centroids 0 and 1 (each side 3); side of 1 is a chain (height 3), side of 0 a star
    star = Topology("star", 0.08, (0, 1, 2, 3, 4, 5), (
        Connection(0, Face.TOP, 1, Face.BOTTOM), Connection(2, Face.BOTTOM, 0, Face.LEFT),
        Connection(3, Face.BOTTOM, 0, Face.RIGHT), Connection(1, Face.TOP, 4, Face.BOTTOM),
        Connection(4, Face.TOP, 5, Face.BOTTOM)))
    root, cn, tree = find_root(star)
    assert sorted(v for v in star.modules if all(2 * k <= 6 for k in cn[v].values())) == [0, 1]
    assert root == 1 and tree.height == 2  # from 0 the height would be 3


@given(trees(max_size=15))
def test_root_does_not_depend_on_connection_file_order(t):
    reversed_t = Topology(t.name, t.module_width, t.modules, tuple(reversed(t.connections)))
    assert find_root(check_structure(t))[0] == find_root(check_structure(reversed_t))[0]
