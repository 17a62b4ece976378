"""Clearance moves: modules packed on their lattice step apart without touching, turning only when clear."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from smores_cli.core import tracks_clear
from smores_cli.core.errors import PlanningError
from smores_cli.core.model import Kinematics
from smores_cli.core.validation import validate
from smores_cli.experiments.generation import random_topology
from smores_cli.motion.clearance import clearance_moves, packed
from smores_cli.motion.primitives import min_distance

W = 0.08
KIN = Kinematics()


def _standing(x, y, theta=0.0):
    return np.array([[0.0, x, y, theta]])


def _turns(track):
    """``(t0, t1)`` of every stretch where the module turns in place."""
    out = []
    for a, b in itertools.pairwise(track):
        if abs(b[3] - a[3]) > 1e-9:
            assert np.allclose(a[1:3], b[1:3]), "a module only turns in place"
            out.append((a[0], b[0]))
    return out


def _assert_drives_along_heading(track):
    for a, b in itertools.pairwise(track):
        d = b[1:3] - a[1:3]
        if np.hypot(*d) > 1e-12:
            assert abs(a[3] - b[3]) < 1e-12, "the heading is held while driving"
            across = -math.sin(a[3]) * d[0] + math.cos(a[3]) * d[1]
            assert abs(across) < 1e-9, "a module drives along its heading (Eq. 4)"
            assert np.hypot(*d) / (b[0] - a[0]) <= KIN.speed * (1 + 1e-9)


def _packed_structure(n, seed, kept):
    """A random tree's unfolded modules (m_tau's frame), the first ``kept`` in BFS order staying in place."""
    u = validate(random_topology(n, seed))
    poses = u.poses()
    index = {v: i for i, v in enumerate(poses.ids)}
    order = list(u.tree.order)
    structure = np.array([poses.array[index[v]][:2] for v in order[:kept]]).reshape(-1, 2)
    starts = {v: tuple(poses.array[index[v]]) for v in order[kept:]}
    return starts, structure


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 30), st.integers(0, 10_000), st.integers(1, 4))
def test_packed_modules_step_apart_without_touching(n, seed, kept):
    starts, structure = _packed_structure(n, seed, min(kept, n - 1))
    tracks, t_end = clearance_moves(starts, structure, KIN, W)
    assert set(tracks) == set(packed(starts, structure, 2 * W))
    arrays = {e: tracks[e].array() if e in tracks else _standing(*starts[e]) for e in starts}
    fixed = [_standing(x, y) for x, y in structure]
    for e, arr in arrays.items():
        assert np.allclose(arr[0, 1:], starts[e]) and arr[0, 0] == 0.0
        _assert_drives_along_heading(arr)
        if e in tracks:
            assert arr[-1, 0] == pytest.approx(t_end)
    ids = sorted(arrays)
    for i, a in enumerate(ids):
        others = [arrays[b] for b in ids if b != a]
        for o in others[i:] + fixed:  # centres never closer than w
            assert min_distance(arrays[a], o)[0] >= W - 1e-9
        for t0, t1 in _turns(arrays[a]):  # a cube turning sweeps w / sqrt(2): nobody within w sqrt(2)
            for o in others + fixed:
                assert min_distance(arrays[a], o, t0, t1)[0] >= W * math.sqrt(2) - 1e-9
    ends = {e: arr[-1, 1:3] for e, arr in arrays.items()}
    for e in tracks:  # parked: 2 w from every other body, where they end and where the structure stands
        gaps = [np.hypot(*(ends[e] - p)) for b, p in ends.items() if b != e] + \
               [np.hypot(*(ends[e] - p)) for p in structure]
        assert min(gaps) >= 2 * W - 1e-9


def test_nothing_to_clear_on_a_spread_floor():
    starts = {0: (0.0, 0.0, 0.3), 1: (0.3, 0.0, 1.0), 2: (0.0, 0.3, -2.0)}
    assert clearance_moves(starts, np.zeros((0, 2)), KIN, W) == ({}, 0.0)


def test_a_module_walled_in_by_the_structure_is_named():
    """Module 9 stands in a pocket of the structure that stays: no clearance move lets it out."""
    structure = np.array([(W, 0.0), (-W, 0.0), (0.0, W), (0.0, -W)])
    with pytest.raises(PlanningError, match="module 9 is shut in"):
        clearance_moves({9: (0.0, 0.0, 0.0)}, structure, KIN, W)


def test_a_module_in_the_middle_waits_for_its_neighbours_then_leaves():
    """A plus of five touching modules: the middle one can neither drive (its axis is blocked both ways)
    nor turn (its neighbours touch it) until one of them has left."""
    starts = {0: (0.0, 0.0, 0.0), 1: (W, 0.0, 0.0), 2: (-W, 0.0, math.pi), 3: (0.0, W, math.pi / 2),
              4: (0.0, -W, -math.pi / 2)}
    tracks, _ = clearance_moves(starts, np.zeros((0, 2)), KIN, W)
    arr = {e: tb.array() for e, tb in tracks.items()}

    def first_motion(a):
        moving = np.any(np.abs(np.diff(a[:, 1:4], axis=0)) > 1e-12, axis=1)
        return a[np.argmax(moving), 0]

    assert first_motion(arr[0]) >= min(first_motion(arr[e]) for e in (1, 2, 3, 4)) + W / KIN.speed - 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 40), st.integers(0, 10_000), st.integers(1, 6))
@example(13, 3476, 3)  # a module stepped next to a kept module it had not touched (before the clearance rule)
def test_clearance_moves_come_no_closer_to_the_structure_within_the_clearance(n, seed, kept):
    """Safety contract v2's clearance: a module moving away from its docking keeps ``kin.clearance`` from
    every module in place, or, where it starts closer (touching its old neighbours), comes no closer
    (swept squares, as ``smores check`` reads it)."""
    starts, structure = _packed_structure(n, seed, min(kept, n - 1))
    tracks, _ = clearance_moves(starts, structure, KIN, W)
    for e, tb in tracks.items():
        for x, y in structure:
            assert tracks_clear(tb.array(), _standing(x, y), W, KIN.clearance, relaxed=True), (e, (x, y))

