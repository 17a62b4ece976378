import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.core.geometry import (
    Face,
    child_offset,
    compose,
    face_gap,
    fit_rigid,
    frame_onto,
    mates,
    parse_face,
    relative,
    segment_gaps,
    wrap_angle,
)


def test_face_frames_follow_fig5b_conventions():
    # TOP +x, BOTTOM -x, LEFT +y, RIGHT -y (body frame, x forward)
    assert Face.TOP.angle == 0
    assert Face.LEFT.angle == pytest.approx(math.pi / 2)
    assert Face.BOTTOM.angle == pytest.approx(math.pi)
    assert wrap_angle(Face.RIGHT.angle) == pytest.approx(-math.pi / 2)


def test_top_top_child_pose_is_eq2_example():
    # Sec. 5.1: TOP of m_j attached to TOP of m_i gives p_ji = [w, 0, pi]
    di, dj, dk = child_offset(Face.TOP, Face.TOP)
    assert (di, dj) == (1, 0)
    assert dk * math.pi / 2 == pytest.approx(math.pi)


@pytest.mark.parametrize("face", list(Face))
@pytest.mark.parametrize("child_face", list(Face))
def test_mating_faces_point_at_each_other(face, child_face):
    di, dj, dk = child_offset(face, child_face)
    assert (di, dj) == (round(math.cos(face.angle)), round(math.sin(face.angle)))
    child_normal = dk * math.pi / 2 + child_face.angle  # in the parent's frame
    assert math.cos(child_normal) == pytest.approx(-di, abs=1e-12)
    assert math.sin(child_normal) == pytest.approx(-dj, abs=1e-12)


@pytest.mark.parametrize("text,face", [("T", Face.TOP), ("b", Face.BOTTOM), ("LEFT", Face.LEFT), ("right", Face.RIGHT)])
def test_parse_face_accepts_short_and_full_names(text, face):
    assert parse_face(text) is face


def test_parse_face_rejects_unknown():
    with pytest.raises(ValueError):
        parse_face("FRONT")


def test_opposite_faces():
    assert Face.LEFT.opposite is Face.RIGHT and Face.TOP.opposite is Face.BOTTOM
    assert Face.LEFT.is_side and Face.RIGHT.is_side and not Face.TOP.is_side and not Face.BOTTOM.is_side


finite = st.floats(-10, 10, allow_nan=False)


@given(finite, finite, finite, finite, finite, finite)
def test_relative_inverts_compose(bx, by, bt, x, y, t):
    base = np.array([bx, by, bt])
    local = np.array([[x, y, t]])
    back = relative(base, compose(base, local))
    assert back[0, :2] == pytest.approx(local[0, :2], abs=1e-9)
    assert math.cos(back[0, 2] - t) == pytest.approx(1.0, abs=1e-9)


@given(st.floats(-100, 100, allow_nan=False))
def test_wrap_angle_range(theta):
    w = float(wrap_angle(theta))
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(theta), abs=1e-9)


coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord)


@given(st.lists(st.tuples(point, point, point, point), min_size=1, max_size=6))
def test_segment_gaps_match_dense_sampling(quads):
    a, b, p, q = (np.array([x[k] for x in quads]) for k in range(4))
    gaps = segment_gaps(a, b, p, q)
    s = np.linspace(0.0, 1.0, 201)
    for n in range(len(quads)):
        u = a[n] + s[:, None] * (b[n] - a[n])
        v = p[n] + s[:, None] * (q[n] - p[n])
        sampled = np.linalg.norm(u[:, None, :] - v[None, :, :], axis=2).min()
        step = (np.linalg.norm(b[n] - a[n]) + np.linalg.norm(q[n] - p[n])) / 200
        assert gaps[n] <= sampled + 1e-9
        assert gaps[n] >= sampled - step - 1e-9


def test_crossing_segments_have_no_gap_and_parallel_ones_their_offset():
    gaps = segment_gaps([[0, 0], [0, 0]], [[1, 1], [1, 0]], [[0, 1], [0, 0.3]], [[1, 0], [1, 0.3]])
    assert gaps[0] == 0.0
    assert gaps[1] == pytest.approx(0.3)


@given(st.floats(-3, 3), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.integers(1, 6), st.integers(0, 10**6))
def test_fit_rigid_recovers_a_rigid_motion(dth, tx, ty, k, seed):
    rng = np.random.default_rng(seed)
    planned = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(-math.pi, math.pi, k)])
    c, s = math.cos(dth), math.sin(dth)
    moved = np.column_stack([c * planned[:, 0] - s * planned[:, 1] + tx, s * planned[:, 0] + c * planned[:, 1] + ty,
                             planned[:, 2] + dth + 2 * math.pi * rng.integers(-1, 2, k)])
    got = fit_rigid(planned, moved)
    assert abs(math.remainder(got[0] - dth, 2 * math.pi)) < 1e-9
    assert got[1:] == pytest.approx((tx, ty), abs=1e-9)


@given(st.tuples(*[st.floats(-2, 2)] * 3), st.tuples(*[st.floats(-2, 2)] * 3))
def test_frame_onto_takes_one_pose_onto_the_other(a, b):
    got = compose(frame_onto(a, b), np.array(a))[0]
    assert got[:2] == pytest.approx(b[:2], abs=1e-9) and abs(math.remainder(got[2] - b[2], 2 * math.pi)) < 1e-9


def test_face_gap_measures_from_face_a_along_its_normal():
    """Module a at the origin facing +x with TOP; b's BOTTOM faces it 3 mm out and 2 mm to the left of a's
    normal, turned 5 degrees: the gap, offset and angle read in a's face frame (Sec. 3)."""
    w = 0.08
    b = (w + 0.003, 0.002, math.radians(5.0))  # b's BOTTOM (angle pi in its frame) points back at a
    gap, offset, angle = face_gap((0.0, 0.0, 0.0), Face.TOP, b, Face.BOTTOM, w)
    # b's BOTTOM face centre: b's centre minus w/2 along its heading
    bx, by = b[0] - w / 2 * math.cos(b[2]), b[1] - w / 2 * math.sin(b[2])
    assert gap == pytest.approx(bx - w / 2) and offset == pytest.approx(by)
    assert angle == pytest.approx(-math.radians(5.0))
    assert mates((0.0, 0.0, 0.0), Face.TOP, b, Face.BOTTOM, w)
    assert not mates((0.0, 0.0, 0.0), Face.TOP, (w + 0.006, 0.0, 0.0), Face.BOTTOM, w)  # 6 mm: past 4 mm
    t = math.radians(12.0)  # b's BOTTOM face centred on a's TOP, but turned 12 degrees: past 10
    assert not mates((0.0, 0.0, 0.0), Face.TOP, (w / 2 + w / 2 * math.cos(t), w / 2 * math.sin(t), t), Face.BOTTOM, w)
    t = math.radians(8.0)  # the same at 8 degrees mates
    assert mates((0.0, 0.0, 0.0), Face.TOP, (w / 2 + w / 2 * math.cos(t), w / 2 * math.sin(t), t), Face.BOTTOM, w)
