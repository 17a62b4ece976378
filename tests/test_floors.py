"""Random floors: modules kept apart, inside the square, deterministic; too small a square is one clear error."""

import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import Connection, Topology
from smores_cli.core.validation import check_floor
from smores_cli.experiments.floors import generate_floor, min_spread, random_floor
from smores_cli.experiments.generation import generate_topology, random_topology
from smores_cli.io.instances import poses_yaml


@given(st.integers(1, 300), st.integers(0, 10**6), st.integers(0, 4))
def test_random_floors_keep_modules_apart(n, seed, helpers):
    """Centres at least w sqrt(2) apart: two cubes cannot overlap whatever their headings."""
    t = random_topology(n, seed)
    f = random_floor(n, seed, helpers=helpers)
    xy = np.vstack([f.modules.array[:, :2], f.helpers.array[:, :2]])
    if len(xy) > 1:
        assert pdist(xy).min() >= t.module_width * math.sqrt(2)
    check_floor(f, t)

@given(st.integers(1, 40), st.integers(0, 10**6), st.integers(0, 4), st.floats(0, 0.1), st.floats(1, 3))
def test_generated_floors_keep_the_gap_inside_the_square(n, seed, helpers, gap, factor):
    t = generate_topology(n, seed % 1000, "tree")
    spread = factor * min_spread(n + helpers, gap)
    f = generate_floor(t, spread, gap, seed, helpers=helpers)
    assert f.modules.ids == t.modules and f.helpers.ids == tuple(f"H{k}" for k in range(helpers))
    arr = np.vstack([f.modules.array, f.helpers.array])
    assert np.all(np.abs(arr[:, :2]) <= spread / 2)
    assert np.all((arr[:, 2] >= -math.pi) & (arr[:, 2] < math.pi))
    assert np.array_equal(arr, arr.round(4))  # what the YAML file holds, nothing lost
    if len(arr) > 1:
        assert pdist(arr[:, :2]).min() >= t.module_width * math.sqrt(2) + gap
    check_floor(f, t)

def test_floor_coordinates_spread_over_the_square():
    t = generate_topology(40, 0, "tree")
    f = generate_floor(t, 3.0, 0.05, 0)
    xy = f.modules.array[:, :2]
    assert xy.min() < -1.0 and xy.max() > 1.0  # uniform over [-1.5, 1.5]^2, not huddled at the centre
    assert np.ptp(f.modules.array[:, 2]) > math.pi  # headings too

def test_too_small_a_square_names_spread_and_a_minimum_that_works():
    t = generate_topology(20, 0, "tree")
    d = t.module_width * math.sqrt(2) + 0.05
    with pytest.raises(InputError) as err:
        generate_floor(t, 0.1, 0.05, 0, helpers=2)  # its diagonal is shorter than d: room for one module only
    assert err.value.field == "spread"
    need = float(re.search(r"at least ([0-9.]+) m", err.value.expected).group(1))
    # no packing of 22 discs of diameter d in the square grown by d/2 beats the hexagonal density
    assert need >= d * math.sqrt(22 * math.sqrt(3) / 2) - d
    for seed in range(5):
        generate_floor(t, need + 0.001, 0.05, seed, helpers=2)

@pytest.mark.parametrize("count", [2, 3, 5, 12, 60])
def test_the_minimum_spread_is_enough(count):
    t = Topology("x", 0.08, tuple(range(count)), ())
    for seed in range(10):
        generate_floor(t, min_spread(count, 0.02), 0.02, seed)

def test_floor_arguments_are_checked():
    t = generate_topology(3, 0)
    for kw, field in (({"spread": -1.0}, "spread"), ({"spread": math.nan}, "spread"), ({"min_gap": -0.1}, "min_gap"),
                      ({"seed": -2}, "seed"), ({"helpers": -1}, "helpers")):
        with pytest.raises(InputError) as err:
            generate_floor(t, **({"spread": 2.0, "min_gap": 0.0, "seed": 0} | kw))
        assert err.value.field == field
    clash = Topology("clash", 0.08, ("H0", "m"), (Connection("H0", Face.TOP, "m", Face.BOTTOM),))
    with pytest.raises(InputError, match="H0"):
        generate_floor(clash, 2.0, 0.0, 0, helpers=1)

def test_generate_floor_is_deterministic_and_seeded():
    t = generate_topology(25, 1)
    assert poses_yaml(generate_floor(t, 2.0, 0.05, 7, 2)) == poses_yaml(generate_floor(t, 2.0, 0.05, 7, 2))
    assert not np.array_equal(generate_floor(t, 2.0, 0.05, 7).modules.array,
                              generate_floor(t, 2.0, 0.05, 8).modules.array)
