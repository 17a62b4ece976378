import math
from collections import Counter, deque

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.core.unfolding import unfold
from smores_cli.core.validation import validate
from smores_cli.experiments.floors import generate_floor, random_floor
from smores_cli.experiments.generation import (
    SHAPES,
    closes_pocket,
    gap_cells,
    generate_topology,
    narrows_gap,
    random_topology,
)
from smores_cli.io.instances import topology_yaml
from smores_cli.planning import plan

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


# --------------------------------------------------------------------------- generate_topology, generate_floor


def _degrees(topology) -> Counter:
    deg = Counter({m: 0 for m in topology.modules})
    for c in topology.connections:
        deg[c.a] += 1
        deg[c.b] += 1
    return deg


def _subtree(topology, top, below) -> set:
    """Modules reached from ``below`` without passing ``top`` (the side of edge top-below that holds below)."""
    adj = {m: [] for m in topology.modules}
    for c in topology.connections:
        adj[c.a].append(c.b)
        adj[c.b].append(c.a)
    seen, todo = {below}, [below]
    while todo:
        for u in adj[todo.pop()]:
            if u != top and u not in seen:
                seen.add(u)
                todo.append(u)
    return seen


def _closed_lanes(topology, cell=0.10) -> list:
    """Connections whose approach lane (either way of docking) holds a module from the other side.

    Docking b onto a: b comes in along the normal a -> b, from ceil((c + w) / w) - 1 lattice cells beyond b
    (one routing cell out; a LEFT/RIGHT dock brings its helper one module and two cells out); those cells
    may only hold b's own side of the connection.  Likewise the other way round.
    """
    w = topology.module_width
    cells = {v: c[:2] for v, c in unfold(topology).cells.items()}
    at = {xy: v for v, xy in cells.items()}
    bad = []
    for c in topology.connections:
        for mover, face, fixed in ((c.a, c.face_a, c.b), (c.b, c.face_b, c.a)):
            reach = w + 2 * cell if face.is_side else cell
            steps = math.ceil((reach + w) / w - 1e-9) - 1
            (mi, mj), (fi, fj) = cells[mover], cells[fixed]
            side = _subtree(topology, fixed, mover)
            lane = [at.get((mi + s * (mi - fi), mj + s * (mj - fj))) for s in range(1, steps + 1)]
            if any(v is not None and v not in side for v in lane):
                bad.append((mover, fixed))
    return bad


SHAPE = st.sampled_from(SHAPES)


@given(st.integers(1, 40), st.integers(0, 10**6), SHAPE, st.booleans())
def test_generated_topologies_satisfy_definition_1_and_their_shape(n, seed, shape, lr_faces):
    t = generate_topology(n, seed, shape, lr_faces)
    assert t.modules == tuple(range(n)) and len(t.connections) == n - 1
    faces = [(c.a, c.face_a) for c in t.connections] + [(c.b, c.face_b) for c in t.connections]
    assert len(faces) == len(set(faces))  # each face used once
    u = validate(t)  # raises unless a connected tree that unfolds onto distinct cells
    deg = _degrees(t)
    if shape == "snake":
        assert max(deg.values()) <= 2
    if shape == "star":
        assert sum(d > 2 for d in deg.values()) <= 1
        arms = sorted(len(_subtree(t, 0, c.a if c.b == 0 else c.b)) for c in t.connections if 0 in (c.a, c.b))
        assert sum(arms) == n - 1 and (not arms or arms[-1] - arms[0] <= 1) and len(arms) <= 4
        assert all(deg[m] <= 2 for m in t.modules if m != 0)
    if not lr_faces:
        assert {c.face_a for c in t.connections} <= {Face.TOP, Face.BOTTOM}  # the grown modules' faces
        assert not any(u.tree.face[v].is_side for v in u.tree.order[1:])  # so no dock needs a helper
    assert not _closed_lanes(t)
    if n > 1:
        assert not _pockets(_cells(t))


def test_generated_topologies_are_rooted_at_module_0():
    """Algorithm 1 picks module 0, so the moving faces are the grown modules' (sizes chosen to give ties)."""
    for shape in SHAPES:
        for n in (2, 3, 4, 9, 16, 17, 30):
            for seed in range(3):
                assert validate(generate_topology(n, seed, shape, True)).root == 0, (shape, n, seed)


@pytest.mark.parametrize("n", [4, 9, 10, 17, 25, 31, 40])
def test_grid_trees_fill_a_near_square_block(n):
    a = math.ceil(math.sqrt(n))
    b = math.ceil(n / a)
    for seed in range(3):
        for lr_faces in (False, True):
            ij = np.array(sorted(_cells(generate_topology(n, seed, "grid-tree", lr_faces))))
            width, height = ij.max(axis=0) - ij.min(axis=0) + 1
            # compact, not solid: the cells beside every lane that a module turning at its staging point
            # sweeps stay free for it (safety contract v2), so the block has gaps and grows by a half
            side = 1.5 * max(a, b) + 1
            assert width <= side and height <= side, (seed, lr_faces, width, height)


def test_snakes_bend():
    t = generate_topology(40, 0, "snake")
    ij = np.array(sorted(_cells(t)))
    assert len(set(ij[:, 0])) > 1 and len(set(ij[:, 1])) > 1  # not all on one line


def test_generate_topology_is_deterministic_and_seeded():
    for shape in SHAPES:
        assert topology_yaml(generate_topology(30, 5, shape, True)) == topology_yaml(generate_topology(30, 5, shape, True))
        assert generate_topology(30, 5, shape, True).connections != generate_topology(30, 6, shape, True).connections


@pytest.mark.parametrize("kw, field", [({"n": 0}, "modules"), ({"n": -3}, "modules"), ({"seed": -1}, "seed"),
                                       ({"shape": "blob"}, "shape"), ({"module_width": 0.0}, "module_width")])
def test_generate_topology_rejects_bad_arguments(kw, field):
    args = {"n": 5, "seed": 1} | kw
    with pytest.raises(InputError) as err:
        generate_topology(**args)
    assert err.value.field == field


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("lr_faces", [False, True])
def test_generated_instances_plan_with_routes(shape, lr_faces):
    n, helpers = 9, (2 if lr_faces else 0)
    t = generate_topology(n, 11, shape, lr_faces)
    f = generate_floor(t, 1.2, 0.05, 11, helpers=helpers)
    p = plan(t, f, routes=True)  # verified by the independent checker before it is returned
    assert p.choreography is not None and p.assignment.unfolding.root == 0
    docks = [a for g in p.groups for a in g.actions]
    assert len(docks) == n - 1
    assert any(a.helper is not None for a in docks) == any(a.face.is_side for a in docks)
    if not lr_faces:
        assert all(a.helper is None for a in docks)
