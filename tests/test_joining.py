"""Joining the grid: legs are pairwise clear and end on distinct nodes along a grid axis."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from smores_cli.generation import random_floor
from smores_cli.joining import join_grid
from smores_cli.model import Kinematics
from smores_cli.motion import min_distance
from smores_cli.spacetime import Grid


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
