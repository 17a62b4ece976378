import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.motion.primitives import TrackBuilder, min_distance

coord = st.floats(-1, 1, allow_nan=False)


@given(st.lists(st.tuples(coord, coord), min_size=2, max_size=5), st.lists(st.tuples(coord, coord), min_size=2, max_size=5))
def test_min_distance_matches_dense_sampling(pa, pb):
    a = np.array([[i * 1.0, x, y, 0.0] for i, (x, y) in enumerate(pa)])
    b = np.array([[i * 0.7 + 0.3, x, y, 0.0] for i, (x, y) in enumerate(pb)])
    d, t = min_distance(a, b)
    ts = np.linspace(0, max(a[-1, 0], b[-1, 0]), 20001)
    pos = lambda r: np.column_stack([np.interp(ts, r[:, 0], r[:, 1]), np.interp(ts, r[:, 0], r[:, 2])])
    sampled = np.linalg.norm(pos(a) - pos(b), axis=1)
    assert d <= sampled.min() + 1e-12
    assert d >= sampled.min() - 1e-3  # sampling step bound
    here = np.linalg.norm(pos(a)[np.searchsorted(ts, t)] - pos(b)[np.searchsorted(ts, t)])
    assert here == pytest.approx(d, abs=1e-3)


def test_track_builder_respects_speed_and_turn_rate():
    tb = TrackBuilder(0.0, 0.0, 0.0, 0.3)
    tb.face_towards(1.0, 1.0, turn_rate=1.0)
    tb.drive_to(1.0, 1.0, speed=0.05)
    tb.turn_to(math.pi, turn_rate=1.0)
    rows = tb.array()
    dt = np.diff(rows[:, 0])
    assert (np.hypot(np.diff(rows[:, 1]), np.diff(rows[:, 2])) / dt <= 0.05 + 1e-12).all()
    assert (np.abs(np.diff(rows[:, 3])) / dt <= 1.0 + 1e-12).all()
    # driving happens along the heading axis (forwards or backwards): differential drive, Eq. 4
    heading = rows[1, 3]
    assert abs(math.sin(math.atan2(1, 1) - heading)) < 1e-12


def test_follow_steps_drives_turns_and_waits_on_the_step_clock():
    """(k, node, axis) states 0.5 s apart: wait a step, drive one cell with the heading held, turn a quarter
    the shorter way, then stand until the last state's time; the first move is reported."""
    tb = TrackBuilder(0.0, 0.0, 0.0, 0.1)
    steps = [(0, (0, 0), 0), (1, (0, 0), 0), (2, (1, 0), 0), (4, (1, 0), 1), (6, (1, 0), 1)]
    first = tb.follow_steps(steps, lambda n: (0.1 * n[0], 0.1 * n[1]), 0.5, math.pi)
    rows = tb.array()
    assert first == 1
    turned = 0.1 - math.pi / 2  # nearer zero than 0.1 + pi / 2
    assert np.allclose(rows, [[0.0, 0.0, 0.0, 0.1], [0.5, 0.0, 0.0, 0.1], [1.0, 0.1, 0.0, 0.1],
                              [1.5, 0.1, 0.0, turned], [3.0, 0.1, 0.0, turned]])
