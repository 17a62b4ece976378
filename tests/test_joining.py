"""Joining the grid: legs are pairwise clear and end on distinct nodes along a grid axis."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.core import tracks_clear
from smores_cli.core.model import Kinematics
from smores_cli.experiments.floors import random_floor
from smores_cli.motion.joining import join_grid
from smores_cli.motion.primitives import min_distance
from smores_cli.motion.spacetime import Grid


@settings(max_examples=15)
@given(st.integers(2, 40), st.integers(0, 10_000))
def test_join_legs_never_collide(n, seed):
    floor = random_floor(n, seed)
    starts = {m: floor.modules.pose(m) for m in floor.modules.ids}
    kin = Kinematics()
    grid = Grid(kin.cell, (-40, -40), (40, 40))
    tracks, nodes, t_end = join_grid(starts, grid, kin, 0.08, set())
    assert len(set(nodes.values())) == n
    arrays = {m: tb.array() for m, tb in tracks.items()}
    for m, arr in arrays.items():
        assert np.allclose(arr[0, 1:], starts[m]) and arr[-1, 0] == t_end
        assert np.allclose(arr[-1, 1:3], grid.xy(nodes[m]))
        assert abs(math.remainder(arr[-1, 3], math.pi / 2)) < 1e-9
    ids = list(arrays)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            assert min_distance(arrays[a], arrays[b])[0] >= 0.08 - 1e-9


def test_a_packed_block_of_touching_modules_leaves_outermost_first():
    """A reconfiguration's undocked modules touch (centres w apart): the one in the middle of a 3 x 3 block
    can only leave once its neighbours have; every leg still keeps w from every other."""
    grid = Grid(0.1, (-10, -10), (10, 10))
    starts = {i: (0.013 + 0.08 * (i % 3), 0.027 + 0.08 * (i // 3), 0.0) for i in range(9)}
    tracks, nodes, _t_end = join_grid(starts, grid, Kinematics(), 0.08, set())
    assert len(set(nodes.values())) == 9
    arrays = {e: tb.array() for e, tb in tracks.items()}
    for a in arrays:
        for b in arrays:
            if a < b:
                assert min_distance(arrays[a], arrays[b])[0] >= 0.08 - 1e-9
    moving = {e: arr[np.argmax(np.hypot(*(arr[:, 1:3] - arr[0, 1:3]).T) > 1e-9), 0] for e, arr in arrays.items()}
    assert moving[4] > min(v for e, v in moving.items() if e != 4)  # the middle one waits its turn


def test_a_module_crowded_out_in_id_order_joins_when_it_goes_first():
    """Three modules of a 1000-module random floor (``random_floor(1000, 2)``, in m_tau's frame): placed in id
    order, 221 and 657 take every node and slot near 607 ("module 607 cannot join the routing grid" before);
    placed again with 607 first, all three join, their legs clear of each other."""
    starts = {221: (-4.8598, 0.4238, 0.7419), 607: (-4.9372, 0.324, 2.3041), 657: (-5.0688, 0.1827, 1.0984)}
    grid = Grid(0.1, (-60, -10), (10, 10))
    tracks, nodes, _ = join_grid(starts, grid, Kinematics(), 0.08, set(), structure=[(0.0, 0.0)])
    assert set(nodes) == set(starts) and len(set(nodes.values())) == 3
    arrays = {e: tb.array() for e, tb in tracks.items()}
    for a, b in [(221, 607), (221, 657), (607, 657)]:
        assert tracks_clear(arrays[a], arrays[b], 0.08, -2.5e-4)
