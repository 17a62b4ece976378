"""The routing grid's safety rule and the space-time A*."""

import itertools

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from smores_cli.core.geometry import point_path_distance
from smores_cli.motion.primitives import min_distance
from smores_cli.motion.spacetime import (
    Grid,
    Reservations,
    clearance_radius,
    distance_field,
    search,
    walled_in,
)

MOVES = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]


def test_synchronous_moves_without_shared_nodes_keep_one_cell_apart():
    # every pair of one-step grid moves (or waits) that share no node stays >= c apart (module docstring)
    c, tau = 0.10, 2.0
    for (ax, ay), (bx, by) in itertools.product(itertools.product(range(-2, 3), repeat=2), repeat=2):
        if (ax, ay) != (0, 0):
            continue
        for da, db in itertools.product(MOVES, MOVES):
            a0, a1 = (ax, ay), (ax + da[0], ay + da[1])
            b0, b1 = (bx, by), (bx + db[0], by + db[1])
            if {a0, a1} & {b0, b1}:
                continue
            ra = np.array([[0, a0[0] * c, a0[1] * c, 0], [tau, a1[0] * c, a1[1] * c, 0]])
            rb = np.array([[0, b0[0] * c, b0[1] * c, 0], [tau, b1[0] * c, b1[1] * c, 0]])
            assert min_distance(ra, rb)[0] >= c - 1e-12


def test_nodes_outside_the_clearance_radius_keep_edges_w_away():
    w, c = 0.08, 0.10
    r = clearance_radius(w, c)
    rng = np.random.default_rng(0)
    grid = Grid(c, (-5, -5), (5, 5))
    for q in rng.uniform(-0.3, 0.3, size=(200, 2)):
        held = grid.near_path(q[None, :], r)
        for n in range(grid.size):
            for axis in (0, 1):
                m = grid.step(n, axis, 1)
                if m is None or n in held or m in held:
                    continue
                d = point_path_distance(q[None, :], np.array([grid.xy(n), grid.xy(m)]))[0]
                assert d >= w - 1e-12


def test_search_waits_for_a_held_node_and_respects_structure():
    grid = Grid(0.1, (0, 0), (4, 0))
    res = Reservations(grid.size)
    start, goal = grid.node(0, 0), grid.node(4, 0)
    middle = grid.node(2, 0)
    res.hold(middle, 0, 6, ("other",))
    path = search(res, grid, "me", start, 0, 0, goal, lambda k: True, turn_steps=1)
    assert path[0] == (0, start, 0) and path[-1][1] == goal
    for (k1, n1, _), (k2, n2, _) in itertools.pairwise(path):
        for k in range(k1, k2):
            for n in {n1, n2}:
                assert res.free(n, k, "me")
    assert path[-1][0] >= 8  # it had to wait until the middle node was free
    res.add_structure([middle], 0)
    assert search(res, grid, "me", start, 0, 0, goal, lambda k: True, turn_steps=1, max_expansions=2000) is None


def test_idle_module_blocks_until_pushed():
    grid = Grid(0.1, (0, 0), (3, 0))
    res = Reservations(grid.size)
    res.set_idle("sleeper", grid.node(2, 0), 0)
    assert not res.free(grid.node(2, 0), 5, "me") and res.free(grid.node(2, 0), 5, "sleeper")
    node, since = res.clear_idle("sleeper", 4)
    assert (node, since) == (grid.node(2, 0), 0)
    assert not res.free(node, 3, "me") and res.free(node, 4, "me")
    assert res.forever_free(node, 4) and not res.forever_free(node, 3)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.integers(0, 2), st.integers(0, 3), st.integers(0, 40),
                          st.integers(0, 12), st.sampled_from(["a", "b", "c"])), max_size=30),
       st.integers(0, 50), st.sampled_from([(), ("a",), ("a", "b")]))
@example([(False, False, 0, 0, 0, 10, "a"), (False, False, 0, 0, 2, 2, "a")], 5, ())  # a hold within a hold
@example([(False, False, 0, 0, 0, 4, "a"), (False, False, 0, 0, 4, 4, "b"), (True, False, 0, 0, 0, 0, "a")], 1,
         ("b",))  # holds that follow on, one released
def test_forever_free_is_no_other_holder_at_any_later_step(ops, k, owners):
    """Holds (busy or off-grid, in any order, overlapping) and releases of them, against the definition:
    no step from ``k`` to past every hold at which the node is held and none of ``owners`` among its holders."""
    res = Reservations(4, 1)
    held = []
    for release, offgrid, which, node, k0, length, owner in ops:
        if release and held and not held[which % len(held)][1]:
            n, _, a, b, o = held.pop(which % len(held))
            res.release(n, a, b, o[0])
        else:
            res.hold(node, k0, k0 + length, (owner,), offgrid=offgrid)
            held.append((node, offgrid, k0, k0 + length, (owner,)))
    size = res.size
    def taken(table, node):
        return any(table.get(kk * size + node) is not None
                   and not any(o in table[kk * size + node] for o in owners) for kk in range(k, 60))

    for node in range(4):
        assert res.forever_free(node, k, owners) == (not taken(res.busy, node))
        assert res.forever_free(node, k, owners, offgrid=True) == (not taken(res.busy, node)
                                                                   and not taken(res.offgrid, node))


def test_a_node_walled_in_by_idle_modules_is_out_of_reach_until_one_leaves():
    grid = Grid(0.1, (0, 0), (6, 6))
    res = Reservations(grid.size)
    pocket, start = grid.node(3, 3), grid.node(0, 0)
    for i, (di, dj) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
        res.set_idle(f"m{i}", grid.node(3 + di, 3 + dj), 2 if i else 7)  # m0 stands there from step 7 only
    assert walled_in(res.reach(grid, pocket, 7, "me"), start, 64)
    assert not walled_in(res.reach(grid, pocket, 6, "me"), start, 64)  # m0 is not there yet
    assert not walled_in(res.reach(grid, pocket, 7, "m1"), start, 64)  # m1 may drive off its node
    assert not walled_in(res.reach(grid, pocket, 7, "me"), start, 0)  # no budget: nothing proven
    res.clear_idle("m2", 9)
    assert not walled_in(res.reach(grid, pocket, 9, "me"), start, 64)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.0, 0.6), st.integers(0, 12))
def test_search_never_reaches_a_goal_proven_out_of_reach(seed, density, k0):
    """What :func:`walled_in` proves out of reach from a goal's side, :func:`search` from the start cannot reach:
    structure, idle modules and walls from any step, held steps, turns and a distance field included."""
    rng = np.random.default_rng(seed)
    grid = Grid(0.1, (0, 0), (5, 4))
    res = Reservations(grid.size, adjacent=[grid.neighbours(n) for n in range(grid.size)])
    for n in range(grid.size):
        r = rng.random()
        if r < density / 3:
            res.add_structure([n], int(rng.integers(0, 15)))
        elif r < 2 * density / 3:
            res.set_idle(f"i{n}", n, int(rng.integers(0, 15)))
        elif r < density:
            res.hold(n, int(rng.integers(0, 15)), int(rng.integers(15, 30)), ("other",))
    res.add_walls([(int(u), int(v)) for u, v in zip(*grid.edges()) if rng.random() < density / 3], 3)
    res.add_noturn([n for n in range(grid.size) if rng.random() < density / 4], 5)
    start, goal = (int(x) for x in rng.choice(grid.size, size=2, replace=False))
    # the reach is the flood over what does not stay blocked from k0 on, by the tables' own definitions
    stays = {n for n in range(grid.size) if res.structure.get(n, 99) <= k0
             or (n in res.idle and res.idle[n][1] <= k0)}
    walls = {e for e, since in res.walls.items() if since <= k0}
    flood = _bfs(grid, [goal], stays - {goal}, walls)
    assert set(res.reach(grid, goal, k0, "me")) == {n for n, d in enumerate(flood) if d >= 0}
    path = search(res, grid, "me", start, 0, k0, goal, lambda k: True, turn_steps=2, max_expansions=50000)
    walled = walled_in(res.reach(grid, goal, k0, "me"), start, grid.size)
    assert not (walled and path is not None)
    if not walled and all(n not in res.structure and n not in res.idle for n in (start, goal)):
        # with both ends passable the flood from the start side sees the goal too (the moves are symmetric)
        assert not walled_in(res.reach(grid, start, k0, "me"), goal, grid.size)


def test_a_smaller_clearance_radius_would_not_keep_edges_w_away():
    # a centre w from an edge's midpoint lies exactly r from both end nodes: r cannot be any smaller
    w, c = 0.08, 0.10
    a, b = np.array([0.0, 0.0]), np.array([c, 0.0])
    q = np.array([c / 2, w - 1e-6])
    assert point_path_distance(q[None, :], np.array([a, b]))[0] < w
    assert min(np.linalg.norm(q - a), np.linalg.norm(q - b)) == pytest.approx(clearance_radius(w, c), abs=1e-5)


def _bfs(grid, goals, blocked, walls=()):
    """Oracle: plain breadth-first distances on the 4-neighbour grid (not across ``walls``, pairs u < v)."""
    dist = {g: 0 for g in goals}
    frontier = list(goals)
    while frontier:
        nxt = []
        for u in frontier:
            i, j = grid.ij(u)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                v = grid.node(i + di, j + dj)
                if v is not None and v not in dist and v not in blocked and (min(u, v), max(u, v)) not in walls:
                    dist[v] = dist[u] + 1
                    nxt.append(v)
        frontier = nxt
    return [dist.get(n, -1) for n in range(grid.size)]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.0, 0.5), st.integers(1, 3))
def test_distance_field_is_breadth_first_around_blocked_nodes(seed, density, goals):
    rng = np.random.default_rng(seed)
    grid = Grid(0.1, (-3, -2), (6, 5))
    blocked = {n for n in range(grid.size) if rng.random() < density}
    seeds = {int(g) for g in rng.choice(grid.size, size=goals, replace=False)}
    goal = next(iter(seeds)) if goals == 1 else seeds
    assert distance_field(grid, goal, blocked) == _bfs(grid, sorted(seeds), blocked - seeds)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.0, 0.3), st.floats(0.0, 0.6))
def test_distance_field_does_not_cross_walls(seed, density, walled):
    rng = np.random.default_rng(seed)
    grid = Grid(0.1, (-2, -3), (4, 5))  # not square: rows and columns of edges are numbered apart
    blocked = {n for n in range(grid.size) if rng.random() < density}
    walls = {(int(u), int(v)) for u, v in zip(*grid.edges()) if rng.random() < walled}
    goal = int(rng.integers(grid.size))
    assert distance_field(grid, goal, blocked, walls) == _bfs(grid, [goal], blocked - {goal}, walls)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 30), st.integers(0, 12)), max_size=40),
       st.integers(0, 13))
def test_structure_and_walls_at_a_step_are_those_added_by_then(adds, k):
    """The arrays the distance fields read agree with the tables the search reads, also when a later add
    lowers the first step of a node or wall already there."""
    res = Reservations(40)
    for walls, node, since in adds:
        if walls:
            res.add_walls([(node, node + 1)], since)
        else:
            res.add_structure([node], since)
    assert set(res.structure_at(k).tolist()) == {n for n, s in res.structure.items() if s <= k}
    assert {tuple(e) for e in res.walled_at(k).tolist()} == {e for e, s in res.walls.items() if s <= k}


def _wall():
    """A 7 x 7 grid with a wall across the middle row, open at its right end."""
    grid = Grid(0.1, (0, 0), (6, 6))
    res = Reservations(grid.size)
    res.add_structure([grid.node(i, 3) for i in range(6)], 0)
    return grid, res


def test_a_distance_field_finds_the_way_round_a_wall_with_few_expansions():
    grid, res = _wall()
    start, goal = grid.node(0, 0), grid.node(0, 6)
    field = distance_field(grid, goal, [n for n in res.structure])
    assert field[start] == 6 + 6 + 6  # to the gap at i = 6, through it, back to i = 0
    path = search(res, grid, "me", start, 1, 0, goal, lambda k: True, turn_steps=1, field=field)
    assert path[-1][1] == goal and all(n not in res.structure for _, n, _ in path)
    # blind to the wall, the Manhattan heuristic runs out of expansions the guided search does not need
    assert search(res, grid, "me", start, 1, 0, goal, lambda k: True, turn_steps=1, max_expansions=40) is None
    assert search(res, grid, "me", start, 1, 0, goal, lambda k: True, turn_steps=1, max_expansions=40,
                  field=field, weight=2.0) is not None


def test_search_to_any_of_several_goals_takes_the_nearest_acceptable():
    grid = Grid(0.1, (0, 0), (8, 0))
    res = Reservations(grid.size)
    near, far = grid.node(2, 0), grid.node(7, 0)
    goals = frozenset({near, far})
    path = search(res, grid, "me", grid.node(4, 0), 0, 0, goals, lambda k, n: n != near, turn_steps=1,
                  field=distance_field(grid, goals, []))
    assert path[-1][1] == far and path[-1][0] == 3


def test_earliest_arrival_is_respected_without_exploring_every_wait():
    grid = Grid(0.1, (0, 0), (20, 20))
    res = Reservations(grid.size)
    start, goal = grid.node(0, 0), grid.node(5, 0)
    accept = lambda k: k >= 60
    path = search(res, grid, "me", start, 0, 0, goal, accept, turn_steps=1, earliest=60, max_expansions=400)
    assert path is not None and path[-1][0] == 60 and path[-1][1] == goal
    # the same search without the hint waits everywhere on the 21 x 21 grid first
    assert search(res, grid, "me", start, 0, 0, goal, accept, turn_steps=1, max_expansions=400) is None


def _moves(res, grid, owner, n, a, k, turn_steps):
    """The states one move takes a module at ``(n, a)`` in step ``k`` to, by the module docstring's rules as
    :meth:`Reservations.free` and :meth:`Reservations.turn_free_for` state them (``n`` free at ``k``): a
    wait, a drive along the axis (the node driven to is held this step too, no wall up), a quarter turn (the
    node free through it, nobody turning near, not a no-turn node by its end)."""
    free, turn_free = res.free_for(owner), res.turn_free_for(owner)
    out = [(k + 1, n, a)]
    for m in grid.along[a][n]:
        if m is not None and free(m, k) and res.walls.get((min(n, m), max(n, m)), k + 1) > k:
            out.append((k + 1, m, a))
    if res.noturn.get(n, k + turn_steps) >= k + turn_steps \
            and all(free(n, k + dk) for dk in range(1, turn_steps)) \
            and all(turn_free(n, k + dk) for dk in range(turn_steps)):
        out.append((k + turn_steps, n, 1 - a))
    return out


def _earliest_arrival(res, grid, owner, node, axis, k0, goal, accept, turn_steps, limit):
    """The oracle: the time-expanded graph swept step by step (every state reached at step k, then k + 1) by
    :func:`_moves`.  The first step at which the goal is reached and accepted, or None."""
    free = res.free_for(owner)
    reached = {k0: {(node, axis)}}
    for k in range(k0, limit + turn_steps + 1):
        for n, a in sorted(reached.pop(k, ())):
            if n == goal and accept(k):
                return k
            if k < limit and free(n, k):
                for k1, m, b in _moves(res, grid, owner, n, a, k, turn_steps):
                    reached.setdefault(k1, set()).add((m, b))
    return None


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.0, 0.7), st.integers(1, 3), st.integers(0, 30))
@example(seed=7398, density=0.1640625, turn_steps=2, k_w=5)  # a two-step turn whose second step is held
def test_search_arrives_as_early_as_the_time_expanded_graph_allows(seed, density, turn_steps, k_w):
    """Unweighted, :func:`search` is exact: its arrival is the earliest step at which any sequence of waits,
    drives and turns obeying the tables reaches the goal and is accepted (an exhaustive sweep of the
    time-expanded graph), and each of its moves obeys them, under holds on and off the grid (the module's
    own among them), structure, idle modules, walls, turns in place, manoeuvres forbidding turns and no-turn
    nodes, all from random steps."""
    rng = np.random.default_rng(seed)
    grid = Grid(0.1, (0, 0), (5, 4))
    res = Reservations(grid.size, adjacent=[grid.neighbours(n) for n in range(grid.size)])

    def span():
        k = int(rng.integers(0, 20))
        return k, k + int(rng.integers(1, 10))

    start, goal = (int(x) for x in rng.choice(grid.size, size=2, replace=False))
    for n in range(grid.size):
        for _ in range(int(rng.integers(0, 5))):
            r = rng.random()
            if r < density / 8:
                if n != start:  # the module stands there
                    res.add_structure([n], int(rng.integers(5, 40)))
            elif r < density / 4:
                if n != start:
                    res.set_idle(f"i{n}", n, int(rng.integers(5, 40)))
            elif r < density:
                res.hold(n, *span(), (("other",), ("me",), ("me", "other"))[int(rng.integers(0, 3))],
                         offgrid=bool(rng.random() < 0.3))
            elif r < density * 1.5:
                res.hold_turn(n, *span(), ("turner",))
            elif r < density * 1.8:
                res.forbid_turns(n, *span(), ("manoeuvre",))
    for u, v in zip(*grid.edges()):
        if rng.random() < density / 4:
            res.add_walls([(int(u), int(v))], int(rng.integers(0, 20)))
    for n in range(grid.size):
        if rng.random() < density / 3:
            res.add_noturn([n], int(rng.integers(0, 20)))
    k0, axis = int(rng.integers(0, 6)), int(rng.integers(0, 2))

    def accept(k):
        return k >= k_w or res.open(goal, k, k_w, ("me",))

    path = search(res, grid, "me", start, axis, k0, goal, accept, turn_steps, max_expansions=10**6, horizon=90)
    expected = _earliest_arrival(res, grid, "me", start, axis, k0, goal, accept, turn_steps, k0 + 90)
    assert (path and path[-1][0]) == expected
    if path is not None:
        assert path[0] == (k0, start, axis) and path[-1][1] == goal
        for (k1, n1, a1), later in itertools.pairwise(path):  # every move one the tables allow
            assert res.free(n1, k1, "me") and later in _moves(res, grid, "me", n1, a1, k1, turn_steps)
