import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from smores_cli.generation import closes_pocket, gap_cells, narrows_gap, random_floor, random_topology
from smores_cli.unfolding import unfold
from smores_cli.validation import check_floor, validate

_SIDES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def _pockets(cells) -> set:
    """Free lattice cells not joined to the far outside through free cells sharing sides (brute force)."""
    ij = np.array(sorted(cells))
    (i0, j0), (i1, j1) = ij.min(axis=0) - 1, ij.max(axis=0) + 1
    free = {(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)} - set(cells)
    queue = deque(c for c in free if c[0] in (i0, i1) or c[1] in (j0, j1))
    outside = set(queue)
    while queue:
        i, j = queue.popleft()
        for di, dj in _SIDES:
            q = (i + di, j + dj)
            if q in free and q not in outside:
                outside.add(q)
                queue.append(q)
    return free - outside


def _cells(topology) -> set:
    return {c[:2] for c in unfold(topology).cells.values()}


@given(st.integers(1, 300), st.integers(0, 10**6))
def test_random_topologies_satisfy_definition_1(n, seed):
    t = random_topology(n, seed)
    assert len(t.modules) == n and len(t.connections) == n - 1
    validate(t)  # raises if not a planar tree


@given(st.integers(1, 300), st.integers(0, 10**6), st.integers(0, 4))
def test_random_floors_keep_modules_apart(n, seed, helpers):
    """Centres at least w sqrt(2) apart: two cubes cannot overlap whatever their headings."""
    t = random_topology(n, seed)
    f = random_floor(n, seed, helpers=helpers)
    xy = np.vstack([f.modules.array[:, :2], f.helpers.array[:, :2]])
    if len(xy) > 1:
        assert pdist(xy).min() >= t.module_width * math.sqrt(2)
    check_floor(f, t)


def test_generation_is_deterministic():
    assert random_topology(50, 3) == random_topology(50, 3)
    assert random_topology(50, 3) != random_topology(50, 4)
    assert random_topology(1000, 3) == random_topology(1000, 3)
    assert np.array_equal(random_floor(50, 3).modules.array, random_floor(50, 3).modules.array)


@pytest.mark.parametrize("n, seed", [(500, 0), (1000, 1), (2000, 2)])
def test_large_random_topologies_grow_fully_and_enclose_no_pocket(n, seed):
    t = random_topology(n, seed)
    assert len(t.modules) == n and len(t.connections) == n - 1
    assert not _pockets(_cells(t))


@given(st.integers(2, 400), st.integers(0, 10**6))
def test_open_lane_topologies_enclose_no_pocket(n, seed):
    assert not _pockets(_cells(random_topology(n, seed)))


@given(st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 3)), min_size=1, max_size=120))
def test_closes_pocket_tells_exactly_when_free_cells_get_walled_in(steps):
    # grow a connected set, a random side neighbour of a random cell at a time, refusing pockets
    cells = [(0, 0)]
    for pick, side in steps:
        i, j = cells[pick % len(cells)]
        c = (i + _SIDES[side][0], j + _SIDES[side][1])
        if c in cells:
            continue
        walls_in = bool(_pockets(cells + [c]))
        assert closes_pocket(set(cells), c) == walls_in
        if not walls_in:
            cells.append(c)


def test_closes_pocket_on_small_cases():
    ring = {(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2)}  # a C round (1, 1), open at (0, 1)
    assert closes_pocket(ring, (0, 1))
    assert not closes_pocket(ring, (1, 1))  # fills the C
    assert not closes_pocket(ring, (-1, 0))
    assert not closes_pocket({(0, 0), (1, 0), (0, 1)}, (1, 1))  # fills a corner
    hook = {(0, 1), (0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (1, 3)}
    assert closes_pocket(hook, (0, 2))  # touches (1, 3) at a corner only: (1, 1) and (1, 2) are walled in


def test_narrows_gap_refuses_near_misses_only():
    gap = gap_cells(0.08, 0.10)
    assert gap == 3
    # a U: arms (0..8, 0) and (1..8, 4) joined by (8, 0..4), far from where the arms end
    u = {(i, 0) for i in range(9)} | {(8, j) for j in range(1, 5)} | {(i, 4) for i in range(1, 8)}
    assert narrows_gap(u, (1, 3), gap)  # would leave a channel of 2 cells, (1, 1) and (1, 2), to the lower arm
    assert not narrows_gap(u, (0, 4), gap)  # 3 cells from it
    assert not narrows_gap(u, (7, 3), gap)  # next to the joint: joined in the window
    assert not narrows_gap(u, (1, 5), gap)
