"""Module mapping of a reconfiguration (Sec. 6.4): kept connections, exact and greedy mappings."""

from __future__ import annotations

import itertools
import random

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from smores_cli.core.errors import InputError, PlanningError
from smores_cli.core.geometry import Face
from smores_cli.core.mapping import (
    Mapping,
    best_mapping,
    exact_mapping,
    face_pair_bound,
    greedy_mapping,
    kept_connections,
)
from smores_cli.core.model import Connection, Topology
from smores_cli.experiments.generation import random_topology

from .strategies import trees

T, B, L, R = Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT


def topo(modules, connections, name="t"):
    return Topology(name=name, module_width=0.08, modules=tuple(modules),
                    connections=tuple(Connection(*c) for c in connections))


def relabelled(topology: Topology, seed: int, prefix="g") -> Topology:
    """The same tree with fresh string ids (shuffled) and the connection list reversed and flipped."""
    ids = list(range(len(topology.modules)))
    random.Random(seed).shuffle(ids)
    new = {m: f"{prefix}{ids[i]}" for i, m in enumerate(topology.modules)}
    conns = [Connection(new[c.b], c.face_b, new[c.a], c.face_a, c.orientation) for c in reversed(topology.connections)]
    return Topology(name="relabelled", module_width=topology.module_width,
                    modules=tuple(sorted(new.values())), connections=tuple(conns))


# --- the definition, written out independently of the module ----------------------------------------------------

def kept_by_definition(initial, goal, f):
    """Initial connections c with a goal connection whose ends are {(f(a), fa), (f(b), fb)} (BOTTOM-BOTTOM: same orientation)."""
    out = []
    for c in initial.connections:
        ends = {(f[c.a], c.face_a), (f[c.b], c.face_b)}
        for g in goal.connections:
            if {(g.a, g.face_a), (g.b, g.face_b)} == ends and \
                    (not (c.face_a == c.face_b == B) or g.orientation == c.orientation):
                out.append(c)
                break
    return out


def brute_force(initial, goal) -> int:
    """Most connections kept over all n! bijections."""
    return max(len(kept_by_definition(initial, goal, dict(zip(initial.modules, perm))))
               for perm in itertools.permutations(goal.modules))


def largest_anchored_overlap(initial, goal) -> int:
    """max over (u, v) of the connections kept by following identical face pairs from u and v at once."""
    def ends(t):
        e = {}
        for c in t.connections:
            e[(c.a, c.face_a)] = (c.b, c.face_b, c)
            e[(c.b, c.face_b)] = (c.a, c.face_a, c)
        return e
    ei, eg = ends(initial), ends(goal)
    best = 0
    for u in initial.modules:
        for v in goal.modules:
            seen_u, seen_v, todo, edges = {u}, {v}, [(u, v)], 0
            while todo:
                x, y = todo.pop()
                for face in Face:
                    if (x, face) not in ei or (y, face) not in eg:
                        continue
                    x2, fx, cx = ei[(x, face)]
                    y2, fy, cy = eg[(y, face)]
                    if fx != fy or x2 in seen_u or y2 in seen_v:
                        continue
                    if face == fx == B and cx.orientation != cy.orientation:
                        continue
                    seen_u.add(x2)
                    seen_v.add(y2)
                    todo.append((x2, y2))
                    edges += 1
            best = max(best, edges)
    return best


def check_mapping(m: Mapping, initial, goal):
    assert isinstance(m, Mapping)
    assert tuple(m.f) == initial.modules
    assert sorted(map(str, m.f.values())) == sorted(map(str, goal.modules))
    assert len(set(m.f.values())) == len(goal.modules)
    assert list(m.kept) == kept_by_definition(initial, goal, m.f)


# --- kept_connections on hand-made cases -------------------------------------------------------------------------

def test_kept_simple_and_unordered_ends():
    gi = topo([0, 1, 2], [(1, T, 0, B), (2, L, 0, T)])
    gg = topo(["x", "y", "z"], [("x", B, "y", T), ("z", R, "x", T)])  # first written the other way round
    assert kept_connections(gi, gg, {0: "x", 1: "y", 2: "z"}) == (gi.connections[0],)


def test_face_swap_is_not_kept():
    gi = topo([0, 1], [(0, T, 1, B)])
    gg = topo(["x", "y"], [("x", T, "y", B)])
    assert kept_connections(gi, gg, {0: "x", 1: "y"}) == gi.connections
    # 0 -> y, 1 -> x would need goal ends {(y, T), (x, B)}: the goal has {(x, T), (y, B)}
    assert kept_connections(gi, gg, {0: "y", 1: "x"}) == ()


def test_bottom_bottom_orientation_must_agree():
    gi = topo([0, 1], [(0, B, 1, B, 0)])
    same = topo([5, 6], [(6, B, 5, B, 0)])
    other = topo([5, 6], [(5, B, 6, B, 1)])
    unset = topo([5, 6], [(5, B, 6, B, None)])
    f = {0: 5, 1: 6}
    assert kept_connections(gi, same, f) == gi.connections
    assert kept_connections(gi, other, f) == ()
    assert kept_connections(gi, unset, f) == ()
    assert kept_connections(topo([0, 1], [(0, B, 1, B, None)]), unset, f) != ()
    for m in (best_mapping(gi, other), exact_mapping(gi, other), greedy_mapping(gi, other)):
        assert m.kept == () and m.exact


def test_orientation_ignored_unless_bottom_bottom():
    gi = topo([0, 1], [(0, T, 1, B, None)])
    gg = topo([0, 1], [(0, T, 1, B, 2)])
    assert kept_connections(gi, gg, {0: 0, 1: 1}) == gi.connections


def test_kept_in_initial_file_order():
    gi = topo([0, 1, 2, 3], [(3, T, 0, L), (1, T, 0, B), (2, T, 0, R)])
    gg = topo([0, 1, 2, 3], [(1, T, 0, B), (2, T, 0, R), (3, T, 0, L)])
    assert kept_connections(gi, gg, {m: m for m in range(4)}) == gi.connections


def test_kept_rejects_a_non_bijection():
    gi = topo([0, 1], [(0, T, 1, B)])
    with pytest.raises(InputError) as err:
        kept_connections(gi, gi, {0: 0, 1: 0})
    assert err.value.field == "f"


@pytest.mark.parametrize("fn", [kept_connections, best_mapping, exact_mapping, greedy_mapping])
def test_different_module_counts(fn):
    gi = topo([0, 1], [(0, T, 1, B)])
    gg = topo([0, 1, 2], [(0, T, 1, B), (2, T, 1, T)])
    args = (gi, gg, {0: 0, 1: 1}) if fn is kept_connections else (gi, gg)
    with pytest.raises(InputError) as err:
        fn(*args)
    assert err.value.field == "modules"


# --- exact and greedy against brute force --------------------------------------------------------------------------

@settings(max_examples=40)
@given(st.integers(2, 7), st.integers(0, 10**6), st.integers(0, 10**6))
def test_exact_matches_brute_force_on_random_trees(n, s1, s2):
    gi, gg = random_topology(n, s1), random_topology(n, s2)
    assume(len(gi.modules) == len(gg.modules))
    exact, greedy = exact_mapping(gi, gg), greedy_mapping(gi, gg)
    check_mapping(exact, gi, gg)
    check_mapping(greedy, gi, gg)
    optimum = brute_force(gi, gg)
    assert exact.exact and len(exact.kept) == optimum
    assert largest_anchored_overlap(gi, gg) <= len(greedy.kept) <= optimum
    assert greedy.exact == (len(greedy.kept) == face_pair_bound(gi, gg))
    assert optimum <= face_pair_bound(gi, gg)


@pytest.mark.parametrize("s1, s2", [(0, 1), (2, 3), (4, 5), (6, 7)])
def test_exact_matches_brute_force_on_seven_modules(s1, s2):
    gi, gg = random_topology(7, s1), random_topology(7, s2)
    exact, greedy = exact_mapping(gi, gg), greedy_mapping(gi, gg)
    check_mapping(exact, gi, gg)
    assert len(exact.kept) == brute_force(gi, gg) >= len(greedy.kept)


@settings(max_examples=25)
@given(trees(min_size=2, max_size=7), st.data())
def test_exact_matches_brute_force_on_non_planar_trees(gi, data):
    gg = data.draw(trees(min_size=len(gi.modules), max_size=len(gi.modules)))
    exact, greedy = exact_mapping(gi, gg), best_mapping(gi, gg)
    check_mapping(exact, gi, gg)
    optimum = brute_force(gi, gg)
    assert len(exact.kept) == optimum == len(greedy.kept)  # best_mapping is exact at this size
    assert greedy.exact


@settings(max_examples=30)
@given(st.integers(2, 40), st.integers(0, 10**6))
def test_relabelled_goal_keeps_every_connection(n, seed):
    gi = random_topology(n, seed)
    gg = relabelled(gi, seed)
    for m in (exact_mapping(gi, gg), greedy_mapping(gi, gg), best_mapping(gi, gg)):
        check_mapping(m, gi, gg)
        assert len(m.kept) == len(gi.connections) == len(gi.modules) - 1
        assert m.exact


@settings(max_examples=10)
@given(st.integers(2, 7), st.integers(0, 10**6))
def test_relabelled_goal_brute_force(n, seed):
    gi = random_topology(n, seed)
    gg = relabelled(gi, seed)
    assert brute_force(gi, gg) == len(exact_mapping(gi, gg).kept) == len(gi.modules) - 1


@settings(max_examples=15)
@given(st.integers(10, 40), st.integers(0, 10**6))
def test_greedy_never_beats_exact_on_larger_trees(n, seed):
    gi, gg = random_topology(n, seed), random_topology(n, seed + 1)
    assume(len(gi.modules) == len(gg.modules))
    exact, greedy = exact_mapping(gi, gg), greedy_mapping(gi, gg)
    check_mapping(exact, gi, gg)
    check_mapping(greedy, gi, gg)
    assert largest_anchored_overlap(gi, gg) <= len(greedy.kept) <= len(exact.kept) <= face_pair_bound(gi, gg)


def test_loops_are_handled():
    """Validated topologies are trees, but a ring (and a goal of two 2-rings, whose overlaps are not injective) maps too."""
    ring = topo(range(4), [(0, T, 1, B), (1, T, 2, B), (2, T, 3, B), (3, T, 0, B)])
    rotated = topo("abcd", [("c", T, "d", B), ("d", T, "a", B), ("a", T, "b", B), ("b", T, "c", B)])
    two_rings = topo("abcd", [("a", T, "b", B), ("b", T, "a", B), ("c", T, "d", B), ("d", T, "c", B)])
    for goal, best in ((rotated, 4), (two_rings, 2)):
        exact, greedy = exact_mapping(ring, goal), greedy_mapping(ring, goal)
        check_mapping(exact, ring, goal)
        check_mapping(greedy, ring, goal)
        assert brute_force(ring, goal) == len(exact.kept) == len(greedy.kept) == best


# --- the paper's example ---------------------------------------------------------------------------------------------

def test_sec_6_4_walker_to_vehicle():
    """Sec. 6.4, Table 4: eleven modules, four undocks and four docks under the paper's mapping.

    Fig. 20 is not in the text, so the two graphs are a reconstruction that
    agrees with everything the text gives: the mapping, the four undock and
    four dock actions of Table 4 (physical ids), the roots tau_i = tau_g = 1 and
    the goal depths of modules 4 and 5 (2), 6 (3) and 7 (4).  The six kept
    connections join 1, 2, 3, 8, 9, 10 and 11.
    """
    kept = [(8, T, 1, L), (10, T, 1, R), (3, T, 1, T), (2, T, 3, B), (9, T, 8, L), (11, T, 10, L)]
    undock = [(5, T, 4, T), (7, T, 6, T), (4, L, 2, L), (6, R, 2, R)]
    dock = [(5, T, 8, B), (7, T, 6, B), (4, T, 10, B), (6, T, 2, B)]
    paper = {1: 1, 3: 8, 9: 5, 8: 3, 2: 9, 11: 4, 10: 2, 4: 6, 6: 10, 5: 7, 7: 11}
    gi = topo(range(1, 12), kept + undock, "walker")
    gg = topo(range(1, 12), [(paper[a], fa, paper[b], fb) for a, fa, b, fb in kept + dock], "vehicle")

    # the goal depths the text gives, in physical ids through f^-1
    inverse = {v: u for u, v in paper.items()}
    depth, frontier = {1: 0}, [1]
    while frontier:
        v = frontier.pop(0)
        for c in gg.connections:
            for x, y in ((c.a, c.b), (c.b, c.a)):
                if x == v and y not in depth:
                    depth[y] = depth[v] + 1
                    frontier.append(y)
    assert {m: depth[paper[m]] for m in (4, 5, 6, 7)} == {4: 2, 5: 2, 6: 3, 7: 4}

    under_paper = kept_connections(gi, gg, paper)
    assert under_paper == tuple(Connection(*c) for c in kept)
    assert [(c.a, c.face_a, c.b, c.face_b) for c in gi.connections if c not in under_paper] == undock
    kept_goal = {frozenset({(paper[c.a], c.face_a), (paper[c.b], c.face_b)}) for c in under_paper}
    docks = [(inverse[c.a], c.face_a, inverse[c.b], c.face_b) for c in gg.connections
             if frozenset({(c.a, c.face_a), (c.b, c.face_b)}) not in kept_goal]
    assert docks == dock

    best = best_mapping(gi, gg)
    assert best.exact and len(best.kept) == len(kept) == face_pair_bound(gi, gg)
    # the kept part is mapped as in the paper (modules 4-7 keep nothing: any roles among 6, 7, 10, 11 do)
    assert {m: best.f[m] for m in (1, 2, 3, 8, 9, 10, 11)} == {m: paper[m] for m in (1, 2, 3, 8, 9, 10, 11)}
    assert {best.f[m] for m in (4, 5, 6, 7)} == {6, 7, 10, 11}
    assert best.inverse[best.f[5]] == 5


# --- limits and determinism ------------------------------------------------------------------------------------------

def hard_pair():
    """A pair the heuristic does not prove optimal (it is 3 short of the face-pair bound at least)."""
    for s in range(50):
        gi, gg = random_topology(40, s), random_topology(40, 500 + s)
        greedy = greedy_mapping(gi, gg)
        if not greedy.exact and len(exact_mapping(gi, gg).kept) > len(greedy.kept):
            return gi, gg, greedy
    pytest.skip("no pair where the program beats the heuristic")


def test_time_limit_and_fallback():
    gi, gg, greedy = hard_pair()
    with pytest.raises(PlanningError):
        exact_mapping(gi, gg, time_limit=0.0)
    fallback = best_mapping(gi, gg, time_limit=0.0)
    assert fallback == greedy and not fallback.exact
    assert best_mapping(gi, gg, exact_limit=39) == greedy
    exact = best_mapping(gi, gg)
    assert exact.exact and len(exact.kept) > len(greedy.kept)


def test_deterministic():
    for n, seed in ((12, 3), (40, 7), (300, 1)):
        runs = [(best_mapping(random_topology(n, seed), random_topology(n, seed + 99)),
                 greedy_mapping(random_topology(n, seed), random_topology(n, seed + 99))) for _ in range(2)]
        assert runs[0] == runs[1]
        assert list(runs[0][0].f.items()) == list(runs[1][0].f.items())


def test_mixed_id_types_and_trivial_sizes():
    gi = topo([0, "a", 2], [("a", T, 0, B), (2, T, "a", B)])
    gg = topo(["z", 1, "y"], [(1, T, "z", B), ("y", T, 1, B)])
    m = best_mapping(gi, gg)
    assert m.f == {0: "z", "a": 1, 2: "y"} and len(m.kept) == 2 and m.exact
    single = topo([7], [])
    assert best_mapping(single, topo(["q"], [])) == Mapping({7: "q"}, (), True)
    empty = topo([], [])
    assert greedy_mapping(empty, empty) == Mapping({}, (), True)


def test_greedy_is_fast_on_a_thousand_modules():
    import time
    gi, gg = random_topology(1000, 1), random_topology(1000, 2)
    t0 = time.perf_counter()
    m = greedy_mapping(gi, gg)
    assert time.perf_counter() - t0 < 5.0
    assert len(m.kept) <= face_pair_bound(gi, gg)
    assert len(m.kept) > 0.5 * (len(gi.modules) - 1)
