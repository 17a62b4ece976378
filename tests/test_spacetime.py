"""The routing grid's safety rule and the space-time A*."""

import itertools

import numpy as np
import pytest

from smores_cli.motion import min_distance
from smores_cli.geometry import point_path_distance
from smores_cli.spacetime import Grid, Reservations, clearance_radius, search

MOVES = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]


def test_synchronous_moves_without_shared_nodes_keep_one_cell_apart():
    # every pair of one-step grid moves (or waits) that share no node stays >= c apart (module docstring)
    c, tau = 0.10, 2.0
    for (ax, ay), (bx, by) in itertools.product(itertools.product(range(-2, 3), repeat=2), repeat=2):
        if (ax, ay) != (0, 0):
            continue
        for da, db in itertools.product(MOVES, MOVES):
            a0, a1 = (ax, ay), (ax + da[0], ay + da[1])
            b0, b1 = (bx, by), (bx + db[0], by + db[1])
            if {a0, a1} & {b0, b1}:
                continue
            ra = np.array([[0, a0[0] * c, a0[1] * c, 0], [tau, a1[0] * c, a1[1] * c, 0]])
            rb = np.array([[0, b0[0] * c, b0[1] * c, 0], [tau, b1[0] * c, b1[1] * c, 0]])
            assert min_distance(ra, rb)[0] >= c - 1e-12


def test_nodes_outside_the_clearance_radius_keep_edges_w_away():
    w, c = 0.08, 0.10
    r = clearance_radius(w, c)
    rng = np.random.default_rng(0)
    grid = Grid(c, (-5, -5), (5, 5))
    for q in rng.uniform(-0.3, 0.3, size=(200, 2)):
        held = grid.near_path(q[None, :], r)
        for n in range(grid.size):
            for axis in (0, 1):
                m = grid.step(n, axis, 1)
                if m is None or n in held or m in held:
                    continue
                d = point_path_distance(q[None, :], np.array([grid.xy(n), grid.xy(m)]))[0]
                assert d >= w - 1e-12


def test_search_waits_for_a_held_node_and_respects_structure():
    grid = Grid(0.1, (0, 0), (4, 0))
    res = Reservations(grid.size)
    start, goal = grid.node(0, 0), grid.node(4, 0)
    middle = grid.node(2, 0)
    res.hold(middle, 0, 6, ("other",))
    path = search(res, grid, "me", start, 0, 0, goal, lambda k: True, turn_steps=1)
    assert path[0] == (0, start, 0) and path[-1][1] == goal
    for (k1, n1, _), (k2, n2, _) in zip(path[:-1], path[1:]):
        for k in range(k1, k2):
            for n in {n1, n2}:
                assert res.free(n, k, "me")
    assert path[-1][0] >= 8  # it had to wait until the middle node was free
    res.add_structure([middle], 0)
    assert search(res, grid, "me", start, 0, 0, goal, lambda k: True, turn_steps=1, max_expansions=2000) is None


def test_idle_module_blocks_until_pushed():
    grid = Grid(0.1, (0, 0), (3, 0))
    res = Reservations(grid.size)
    res.set_idle("sleeper", grid.node(2, 0), 0)
    assert not res.free(grid.node(2, 0), 5, "me") and res.free(grid.node(2, 0), 5, "sleeper")
    node, since = res.clear_idle("sleeper", 4)
    assert (node, since) == (grid.node(2, 0), 0)
    assert not res.free(node, 3, "me") and res.free(node, 4, "me")
    assert res.forever_free(node, 4) and not res.forever_free(node, 3)


def test_a_smaller_clearance_radius_would_not_keep_edges_w_away():
    # a centre w from an edge's midpoint lies exactly r from both end nodes: r cannot be any smaller
    w, c = 0.08, 0.10
    a, b = np.array([0.0, 0.0]), np.array([c, 0.0])
    q = np.array([c / 2, w - 1e-6])
    assert point_path_distance(q[None, :], np.array([a, b]))[0] < w
    assert min(np.linalg.norm(q - a), np.linalg.norm(q - b)) == pytest.approx(clearance_radius(w, c), abs=1e-5)
