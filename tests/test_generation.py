import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from smores_cli.generation import random_floor, random_topology
from smores_cli.validation import check_floor, validate


@given(st.integers(1, 300), st.integers(0, 10**6))
def test_random_topologies_satisfy_definition_1(n, seed):
    t = random_topology(n, seed)
    assert len(t.modules) == n and len(t.connections) == n - 1
    validate(t)  # raises if not a planar tree


@given(st.integers(1, 300), st.integers(0, 10**6), st.integers(0, 4))
def test_random_floors_keep_modules_apart(n, seed, helpers):
    t = random_topology(n, seed)
    f = random_floor(n, seed, helpers=helpers)
    xy = np.vstack([f.modules.array[:, :2], f.helpers.array[:, :2]])
    if len(xy) > 1:
        assert pdist(xy).min() >= t.module_width
    check_floor(f, t)


def test_generation_is_deterministic():
    assert random_topology(50, 3) == random_topology(50, 3)
    assert random_topology(50, 3) != random_topology(50, 4)
    assert np.array_equal(random_floor(50, 3).modules.array, random_floor(50, 3).modules.array)
