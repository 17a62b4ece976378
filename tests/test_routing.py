import itertools

import numpy as np
import pytest

from smores_cli.routing import DIRS, Grid, Reservations, footprint, pair_footprint, route_agent

W, CELL = 0.08, 0.10


def test_disjoint_synchronous_unit_moves_stay_one_cell_apart():
    # the safety argument of the grid: agents whose {from, to} nodes are disjoint never come closer than a cell
    moves = [(0, 0)] + list(DIRS)
    s = np.linspace(0, 1, 101)[:, None]
    worst = np.inf
    for ma in moves:
        a0, a1 = np.zeros(2), np.array(ma, float)
        for b0 in itertools.product(range(-3, 4), repeat=2):
            for mb in moves:
                b0v = np.array(b0, float)
                b1 = b0v + mb
                if {tuple(a0), tuple(a1)} & {tuple(b0v), tuple(b1)}:
                    continue
                worst = min(worst, np.linalg.norm((a0 + s * ma) - (b0v + s * np.array(mb)), axis=1).min())
    assert worst == pytest.approx(1.0)


def _dist_to_polyline(p, pts):
    best = np.inf
    for a, b in zip(pts[:-1], pts[1:]):
        ab = b - a
        t = 0.0 if ab @ ab == 0 else np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
        best = min(best, np.linalg.norm(p - (a + t * ab)))
    return best


@pytest.mark.parametrize("pts", [[[0.013, 0.021]], [[0.0, 0.0], [0.18, 0.05]], [[0.05, -0.1], [0.05, 0.1], [-0.12, 0.1]]])
def test_footprint_is_exactly_the_nodes_closer_than_w(pts):
    pts = np.array(pts, float)
    poly = pts if len(pts) > 1 else np.vstack([pts, pts])
    nodes, edges = footprint(Grid(CELL), pts, W)
    for i in range(-6, 7):
        for j in range(-6, 7):
            d = _dist_to_polyline(np.array([i * CELL, j * CELL]), poly)
            assert ((i, j) in nodes) == (d < W), (i, j, d)
    # every edge passing closer than w is blocked, by its endpoints or itself
    dense = np.vstack([np.linspace(a, b, 100) for a, b in zip(poly[:-1], poly[1:])])
    for i in range(-6, 7):
        for j in range(-6, 7):
            for di, dj in ((1, 0), (0, 1)):
                a, b = (i, j), (i + di, j + dj)
                seg = np.array([[i * CELL, j * CELL], [(i + di) * CELL, (j + dj) * CELL]])
                close = min(_dist_to_polyline(p, seg) for p in dense) < W - 1e-3
                if close:
                    assert a in nodes or b in nodes or (a, b) in edges


def test_route_agent_goes_round_held_nodes():
    res = Reservations(W)
    for k in range(50):
        for j in range(-3, 4):
            res.hold("wall", k, (2, j))
    path = route_agent(res, "me", (0, 0), 0, 0, (4, 0), turn_steps=1, horizon=60)
    assert path is not None and path[-1][1] == (4, 0)
    visited = {node for _, node, _ in path}
    assert not any(node[0] == 2 and -3 <= node[1] <= 3 for node in visited)
    # every step is a wait, a unit move along the heading axis, or a quarter turn
    for (k, a, ax), (k2, b, ax2) in zip(path[:-1], path[1:]):
        if a != b:
            assert k2 == k + 1 and ax2 == ax and abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
            assert (a[1] == b[1]) == (ax == 0)


def test_route_agent_on_an_empty_grid_is_shortest():
    path = route_agent(Reservations(W), "me", (0, 0), 0, 0, (3, 2), turn_steps=1, horizon=40)
    assert path[-1][0] == 3 + 2 + 1  # five moves and one quarter turn


@pytest.mark.parametrize("move", ["wait", "forward", "backward", "turn+", "turn-"])
@pytest.mark.parametrize("h", range(4))
def test_pair_footprint_covers_the_carried_module_and_the_helper(move, h):
    x = (0, 0)
    d = np.array(DIRS[h], float)
    samples = []
    for s in np.linspace(0, 1, 91):
        if move in ("wait", "forward", "backward"):
            shift = {"wait": 0, "forward": s, "backward": -s}[move]
            helper = d * shift * CELL
            samples += [helper, helper + W * d]
        else:
            sign = 1 if move == "turn+" else -1
            angle = np.arctan2(d[1], d[0]) + sign * s * np.pi / 2
            samples += [np.zeros(2), W * np.array([np.cos(angle), np.sin(angle)])]
    nodes, _ = pair_footprint(x, h, move)
    for i in range(-3, 4):
        for j in range(-3, 4):
            p = np.array([i * CELL, j * CELL])
            if min(np.linalg.norm(p - q) for q in samples) < W:
                assert (i, j) in nodes
