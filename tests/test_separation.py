"""The square bodies' geometry (safety contract v2): signed separation and the swept test with its proof."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.core.separation import (
    RESOLUTION,
    Segments,
    box_separation,
    lowest_separations,
    point_speed,
    square_separation,
    tracks_clear,
)

W = 0.08
_DIRS = np.linspace(0.0, 2 * math.pi, 4000, endpoint=False)
_U = np.column_stack([np.cos(_DIRS), np.sin(_DIRS)])


def _corners(pose, half):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([(pose[0] + c * x - s * y, pose[1] + s * x + c * y)
                     for x, y in ((half[0], half[1]), (-half[0], half[1]), (-half[0], -half[1]), (half[0], -half[1]))])


def _support_separation(pa, ha, pb, hb):
    """The signed distance of the origin to A - B by its support function, max over unit u of -h(u), over
    the directions where it can be attained (the edge normals of both, and every corner of one to every
    corner of the other) and 4000 more: independent of the code under test."""
    a, b = _corners(pa, ha), _corners(pb, hb)
    normals = [(math.cos(t + k * math.pi / 2), math.sin(t + k * math.pi / 2)) for t in (pa[2], pb[2]) for k in range(4)]
    d = (b[:, None, :] - a[None, :, :]).reshape(-1, 2)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 1e-12]
    u = np.vstack([_U, normals, d / np.hypot(d[:, 0], d[:, 1])[:, None], -d / np.hypot(d[:, 0], d[:, 1])[:, None]])
    return float((-((u @ a.T).max(axis=1) + (-u @ b.T).max(axis=1))).max())


poses = st.tuples(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-4.0, 4.0))
halves = st.tuples(st.floats(0.005, 0.1), st.floats(0.005, 0.1))


@settings(max_examples=300, deadline=None)
@given(poses, halves, poses, halves)
def test_box_separation_is_the_signed_distance(pa, ha, pb, hb):
    got = float(box_separation(pa, ha, pb, hb))
    assert got == pytest.approx(_support_separation(pa, ha, pb, hb), abs=1e-9)


def test_two_squares_side_by_side():
    # touching faces: 0; 1 cm apart: 0.01; 1 cm into each other: -0.01 (the penetration depth)
    for dx, want in ((W, 0.0), (W + 0.01, 0.01), (W - 0.01, -0.01)):
        assert float(square_separation((0, 0, 0), (dx, 0, 0), W)) == pytest.approx(want, abs=1e-12)


def test_centres_w_apart_at_different_headings_overlap():
    # Sec. 4.2's d_ij >= w is not enough: at 45 degrees a corner reaches w / sqrt(2) out
    sep = float(square_separation((0, 0, 0), (W, 0, math.pi / 4), W))
    assert sep == pytest.approx(-(W / 2 + W / math.sqrt(2) - W), abs=1e-12)


def test_corner_to_corner_distance():
    assert float(square_separation((0, 0, 0), (0.1, 0.1, 0), W)) == pytest.approx(math.hypot(0.02, 0.02))


def _turn_in_place(centre, turns, other, duration=2.0):
    """One linear piece: a square at ``centre`` turning by ``turns`` rad next to one standing at ``other``."""
    a0 = np.array([[*centre, 0.0]])
    return Segments(np.array([0]), np.array([1]), np.array([0.0]), np.array([duration]), a0,
                    a0 + np.array([[0, 0, turns]]), np.array([other]), np.array([other]))


def test_turning_in_place_sweeps_its_circumcircle():
    # a square turning a quarter 0.09 m from a standing one: apart at both ends (1 cm), overlapping at 45
    # degrees by w / sqrt(2) + w / 2 - 0.09
    seg = _turn_in_place((0.0, 0.0), math.pi / 2, (0.09, 0.0, 0.0))
    idx, least, when, onset = lowest_separations(seg, W, 0.0)
    assert list(idx) == [0]
    assert least[0] == pytest.approx(0.09 - W / 2 - W / math.sqrt(2), abs=1e-4)
    assert when[0] == pytest.approx(1.0, abs=0.05)  # half way through the turn
    # onset: the corner reaches the face at 0.09 - w / 2 = 0.05 m, when cos(theta - pi/4) = 0.05 / (w / sqrt 2)
    theta = math.pi / 4 - math.acos(0.05 / (W / math.sqrt(2)))
    assert onset[0] == pytest.approx(2.0 * theta / (math.pi / 2), abs=1e-4)


def test_turning_clear_of_a_square_far_enough():
    seg = _turn_in_place((0.0, 0.0), math.pi / 2, (W / math.sqrt(2) + W / 2 + 0.001, 0.0, 0.0))
    assert len(lowest_separations(seg, W, 0.0)[0]) == 0


def test_parallel_pass_at_45_degrees_closer_than_the_squares_allow():
    # two squares at 45 degrees pass each other 0.1 m apart (> w, centres alone would pass): corners overlap
    a = np.array([[0.0, -0.5, 0.0, math.pi / 4], [10.0, 0.5, 0.0, math.pi / 4]])
    b = np.array([[0.0, 0.5, 0.1, math.pi / 4], [10.0, -0.5, 0.1, math.pi / 4]])
    assert not tracks_clear(a, b, W, -5e-4)
    apart = b + np.array([0, 0, W * math.sqrt(2) - 0.1 + 0.002, 0])
    assert tracks_clear(a, apart, W, 0.0)


def test_relaxed_threshold_lets_a_body_back_away():
    # starting face to face, one backs off: never closer than it started, so clear with the relaxed rule
    a = np.array([[0.0, 0.0, 0.0, 0.0]])
    b = np.array([[0.0, W, 0.0, 0.0], [5.0, W + 0.1, 0.0, 0.0]])
    assert not tracks_clear(a, b, W, 0.01)
    assert tracks_clear(a, b, W, 0.01, relaxed=True)


piece = st.tuples(poses, poses, poses, poses)


@settings(max_examples=150, deadline=None)
@given(piece, st.floats(-0.02, 0.03))
def test_the_swept_test_never_misses_and_never_invents(p, threshold):
    # dense sampling (20001 instants) against the branch and bound: every piece it clears stays above the
    # threshold at every sample (up to the motion between samples); every piece it flags has a value below
    # the threshold + resolution
    a0, a1, b0, b1 = (np.array([x]) for x in p)
    seg = Segments(np.array([0]), np.array([1]), np.array([0.0]), np.array([1.0]), a0, a1, b0, b1)
    idx, least, _, _ = lowest_separations(seg, W, threshold)
    u = np.linspace(0.0, 1.0, 20001)[:, None]
    sampled = square_separation(a0 + u * (a1 - a0), b0 + u * (b1 - b0), W).min()
    lip = point_speed(np.hypot(*(a1 - a0)[0, :2]), (a1 - a0)[0, 2], W) + \
        point_speed(np.hypot(*(b1 - b0)[0, :2]), (b1 - b0)[0, 2], W)
    between = float(lip) / 20000 / 2
    if len(idx):
        assert least[0] < threshold
        assert sampled < threshold + 2 * RESOLUTION + between
    else:
        assert sampled >= threshold - 1e-12
