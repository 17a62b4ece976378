"""Node sets that keep grid modules' squares clear of docked modules and manoeuvres, checked by brute force."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.core.separation import square_separation
from smores_cli.motion.footprints import (
    NodePatterns,
    Region,
    hold_nodes,
    leg_separation,
    region_separation,
    segment_box_distance,
    stand_nodes,
    turn_nodes,
    wall_edges,
)
from smores_cli.motion.spacetime import Grid

W, C = 0.08, 0.10
GRID = Grid(C, (-8, -8), (8, 8))


def _box_samples(cx, cy, hx, hy, n=41):
    x, y = np.meshgrid(np.linspace(cx - hx, cx + hx, n), np.linspace(cy - hy, cy + hy, n))
    return np.column_stack([x.ravel(), y.ravel()])


def _gap_to_square(points, centre):
    """Distance of points to an axis-aligned square of side w (0 inside)."""
    d = np.maximum(np.abs(points - centre) - W / 2, 0.0)
    return np.hypot(d[:, 0], d[:, 1])


offsets = st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))


@settings(max_examples=40, deadline=None)
@given(offsets, st.sampled_from([0.0, 0.01]))
def test_docked_square_node_sets_match_brute_force(offset, gap):
    # a docked square: nodes where a square standing there comes within gap (exact for axis-aligned squares),
    # edges a square driving along comes within gap of, nodes where its turning disc does
    target = np.array(offset)
    square = Region.square(target[0], target[1], W)
    stand, walls, turns = (f(GRID, square, W, gap) for f in (stand_nodes, wall_edges, turn_nodes))
    for n in range(GRID.size):
        xy = GRID.xy(n)
        sep = float(square_separation((*xy, 0.0), (*target, 0.0), W))
        assert (n in stand) == (sep < gap)
        disc = float(np.hypot(*np.maximum(np.abs(xy - target) - W / 2, 0.0))) - W / math.sqrt(2)
        assert (n in turns) == (disc < gap)
    u, v = GRID.edges()
    for a, b in zip(u.tolist(), v.tolist()):
        path = np.linspace(GRID.xy(a), GRID.xy(b), 201)
        sep = square_separation(np.column_stack([path, np.zeros(201)]), (*target, 0.0), W).min()
        if (a, b) in walls:
            assert sep < gap + 1e-3  # within the sampling of the edge
        else:
            assert sep >= gap - 1e-12


def test_a_turn_one_cell_from_a_docked_square_is_refused():
    # the square one cell off a docked one leaves 2 cm between them, but turning it sweeps to 3.4 mm
    square = Region.square(0.0, 0.0, W)
    beside = GRID.node(1, 0)
    assert beside not in stand_nodes(GRID, square, W, 0.01)
    assert beside in turn_nodes(GRID, square, W, 0.01)
    assert beside not in turn_nodes(GRID, square, W, 0.0)


def test_hold_nodes_cover_every_half_edge():
    # hold_nodes (the plus of each node) against a manoeuvre: any square on a half edge of a free node is clear
    region = Region.leg(np.array([0.03, -0.02]), np.array([0.21, 0.11]), W)
    held = hold_nodes(GRID, region, W, 0.0)
    legs = np.linspace(np.array([0.03, -0.02]), np.array([0.21, 0.11]), 101)
    for n in range(GRID.size):
        if n in held:
            continue
        x, y = GRID.xy(n)
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            half = np.linspace((x, y), (x + dx * C / 2, y + dy * C / 2), 11)
            for p in half:
                # the leg's body at 101 instants, at its heading, and the turning discs at its ends
                phi = math.atan2(0.13, 0.18)
                body = square_separation((*p, 0.0), np.column_stack([legs, np.full(101, phi)]), W).min()
                disc = min(float(np.hypot(*np.maximum(np.abs(e - p) - W / 2, 0.0))) for e in (legs[0], legs[-1]))
                assert body >= -1e-9 and disc >= W / math.sqrt(2) - 1e-9


@settings(max_examples=60, deadline=None)
@given(offsets, offsets, offsets, st.floats(0.01, 0.1), st.floats(0.01, 0.1))
def test_segment_box_distance_matches_sampling(a, b, q, hx, hy):
    a, b, q = np.array(a), np.array(b), np.array(q)
    got = float(segment_box_distance(a, b, q, np.array([hx, hy])))
    pts = np.linspace(a, b, 2001)
    d = np.maximum(np.abs(pts - q) - np.array([hx, hy]), 0.0)
    sampled = float(np.hypot(d[:, 0], d[:, 1]).min())
    assert got <= sampled + 1e-12
    assert sampled - got <= np.linalg.norm(b - a) / 2000 + 1e-12


def test_leg_separation_agrees_with_the_region():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-0.2, 0.2, (5, 2)), rng.uniform(-0.2, 0.2, (5, 2))
    q = rng.uniform(-0.3, 0.3, (7, 2))
    table = leg_separation(a, b, q, np.full(2, W / 2), W)
    for i in range(5):
        want = region_separation(q, (W / 2, W / 2), Region.leg(a[i], b[i], W))
        assert table[i] == pytest.approx(want, abs=1e-12)


def test_lane_region_is_the_swept_rectangle():
    lane = Region.lane((0.0, 0.1), (0.0, 0.0), W)
    assert lane.rects == ((0.0, 0.05, W / 2, 0.05 + W / 2),)
    # a square touching the lane's side is at 0; one corner-on 1 cm off at 1 cm
    assert float(region_separation([(W, 0.05)], (W / 2, W / 2), lane)[0]) == pytest.approx(0.0)
    got = float(region_separation([(W + 0.01, 0.1 + W + 0.01)], (W / 2, W / 2), lane)[0])
    assert got == pytest.approx(math.hypot(0.01, 0.01))


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-0.75, 0.75), st.floats(-0.75, 0.75)), st.tuples(st.floats(-0.3, 0.3),
       st.floats(-0.3, 0.3)), st.sampled_from(["lane", "leg", "square", "union"]), st.floats(0.0, 0.012))
def test_node_patterns_equal_the_direct_node_sets(a, d, kind, gap):
    """Cached per offset in the cell and shifted back, the node sets are those of hold_nodes and turn_nodes
    on the routing grid itself, near its border too (nodes off the grid dropped)."""
    a = np.array(a)
    b = a + (np.array([d[0], 0.0]) if kind == "lane" else np.array(d))
    region = {"lane": lambda: Region.lane(a, b, W), "leg": lambda: Region.leg(a, b, W),
              "square": lambda: Region.square(a[0], a[1], W),
              "union": lambda: Region.leg(a, b, W) | Region.square(b[0], b[1], W)}[kind]()
    patterns = NodePatterns(GRID, W)
    for shift in (np.zeros(2), np.array([3 * C, -2 * C])):  # a second region a whole number of cells away
        moved = region.shifted(*shift)
        assert patterns.hold(moved, gap) == hold_nodes(GRID, moved, W, gap)
        assert patterns.turn(moved, gap) == turn_nodes(GRID, moved, W, gap)
    x, y = a + d
    square = Region.square(x, y, W)
    assert patterns.docked(x, y, gap) == (stand_nodes(GRID, square, W, gap), wall_edges(GRID, square, W, gap),
                                          turn_nodes(GRID, square, W, gap))
