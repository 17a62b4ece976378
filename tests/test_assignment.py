import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from smores_cli.core import assignment as assignment_module
from smores_cli.core.assignment import assign, root_module, solve_assignment
from smores_cli.core.unfolding import unfold
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology

from .conftest import load_task

# f: V -> M as printed in Sec. 6.1 and 6.2
PAPER_MAPPING = {
    "mobile-manipulator": {0: 1, 1: 5, 2: 2, 3: 0, 4: 6, 5: 4, 6: 3},
    "holonomic-vehicle": {0: 1, 1: 0, 2: 8, 3: 5, 4: 4, 5: 6, 6: 3, 7: 2, 8: 7},
}
RC_CAR_PAPER_MAPPING = {0: 2, 1: 1, 2: 3, 3: 5, 4: 7, 5: 6, 6: 4}  # Sec. 6.3


def _cost_of(mapping, a):
    """Total centre distance of a mapping, from the unfolded target placed in m_tau's frame."""
    floor = a.floor.modules
    base = floor.pose(a.root_module)
    c, s = math.cos(base[2]), math.sin(base[2])
    total = 0.0
    for v, m in mapping.items():
        x, y, _ = a.unfolding.poses().pose(v)
        target = base[:2] + np.array([c * x - s * y, s * x + c * y])
        total += float(np.linalg.norm(floor.pose(m)[:2] - target))
    return total


@pytest.mark.parametrize("name,m_tau", [("mobile-manipulator", 1), ("holonomic-vehicle", 1), ("rc-car", 2)])
def test_eq3_root_module_is_nearest_the_centroid(name, m_tau):
    _, floor = load_task(name)
    assert root_module(floor.modules) == m_tau


@pytest.mark.parametrize("name", sorted(PAPER_MAPPING))
def test_paper_mappings_reproduced_exactly(name):
    topology, floor = load_task(name)
    a = assign(unfold(topology), floor)
    assert dict(a.mapping) == PAPER_MAPPING[name]
    assert a.cost == pytest.approx(_cost_of(PAPER_MAPPING[name], a))


def test_rc_car_finds_the_optimum_not_the_published_mapping():
    topology, floor = load_task("rc-car")
    a = assign(unfold(topology), floor)
    paper_cost = _cost_of(RC_CAR_PAPER_MAPPING, a)
    assert paper_cost == pytest.approx(1.6912, abs=5e-5)
    assert a.cost == pytest.approx(1.6703, abs=5e-5)
    assert a.cost <= paper_cost
    swapped = {**RC_CAR_PAPER_MAPPING, 4: RC_CAR_PAPER_MAPPING[6], 6: RC_CAR_PAPER_MAPPING[4]}
    assert dict(a.mapping) == swapped


def test_targets_place_the_unfolded_topology_in_m_tau_frame():
    topology, floor = load_task("mobile-manipulator")
    a = assign(unfold(topology), floor)
    assert a.targets.pose(a.root_module) == pytest.approx(floor.modules.pose(a.root_module))
    # target 3 sits on the root's LEFT face: +y of module 1's frame (theta = 0 at the origin)
    assert a.targets.pose(a.mapping[3])[:2] == pytest.approx([0.0, 0.08])


@given(st.integers(2, 7), st.integers(0, 10_000))
def test_assignment_is_optimal_against_brute_force(n, seed):
    topology, floor = random_topology(n, seed), random_floor(n, seed)
    a = assign(unfold(topology), floor)
    targets = [v for v in topology.modules if v != unfold(topology).root]
    others = [m for m in floor.modules.ids if m != a.root_module]
    best = min(_cost_of({**dict(zip(targets, perm)), unfold(topology).root: a.root_module}, a)
               for perm in itertools.permutations(others))
    assert a.cost == pytest.approx(best, abs=1e-9)
    assert sorted(a.mapping.values()) == sorted(floor.modules.ids)


@pytest.mark.parametrize("n", [50, 300])
def test_network_simplex_path_is_exact(monkeypatch, n):
    rng = np.random.default_rng(n)
    cost = np.linalg.norm(rng.uniform(-1, 1, (n, 1, 2)) - rng.uniform(-0.3, 0.3, (1, n, 2)), axis=2)
    r, c = linear_sum_assignment(cost)
    monkeypatch.setattr(assignment_module, "NETWORK_SIMPLEX_ABOVE", 0)
    col = solve_assignment(cost)
    assert sorted(col) == list(range(n))
    assert cost[np.arange(n), col].sum() == pytest.approx(cost[r, c].sum(), rel=1e-12)
