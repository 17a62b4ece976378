"""The docking choreography against the safety contract, checked by the independent checker."""

import dataclasses
import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smores_cli.core.errors import PlanningError
from smores_cli.core.model import Kinematics
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.io import documents as docs
from smores_cli.io.output import dumps
from smores_cli.planning import plan
from smores_cli.verify.checking import check_plan

from .conftest import TASKS, load_task


@pytest.fixture(scope="module")
def routed():
    return {(name, mode): plan(*load_task(name), routes=True, schedule=mode)
            for name in TASKS for mode in ("pipelined", "paper")}


@pytest.mark.parametrize("mode", ["pipelined", "paper"])
@pytest.mark.parametrize("name", TASKS)
def test_paper_tasks_meet_the_safety_contract(routed, name, mode):
    p = routed[(name, mode)]
    assert check_plan(p) == ()
    c = p.choreography
    assert c.mode == mode
    done = {s.module: s.docked for s in c.schedule}
    for s in c.schedule:
        assert s.start <= s.approach <= s.docked
        if s.to in done:  # children dock after their parents are in place
            assert s.approach >= done[s.to]
    assert c.makespan == pytest.approx(max(done.values()))
    for m in p.assignment.floor.modules.ids:  # routes run from the floor pose to the target pose
        assert c.routes[m][0, 1:] == pytest.approx(p.assignment.floor.modules.pose(m))
        assert c.routes[m][-1, 1:3] == pytest.approx(p.assignment.targets.pose(m)[:2])


@pytest.mark.parametrize("name", TASKS)
def test_pipelined_is_faster_than_the_paper_schedule(routed, name):
    assert routed[(name, "pipelined")].choreography.makespan < routed[(name, "paper")].choreography.makespan


def test_paper_schedule_runs_groups_one_after_another(routed):
    p = routed[("mobile-manipulator", "paper")]
    entry = {s.module: s for s in p.choreography.schedule}
    for g0, g1 in zip(p.groups[:-1], p.groups[1:]):
        assert min(entry[a.module].start for a in g1.actions) >= max(entry[a.module].docked for a in g0.actions)


def _at(route, t):
    return np.array([np.interp(t, route[:, 0], route[:, i]) for i in (1, 2)])


def test_rc_car_helper_pushes_home_then_releases(routed):
    p = routed[("rc-car", "pipelined")]
    w = p.assignment.unfolding.topology.module_width
    helped = [s for s in p.choreography.schedule if s.helper is not None]
    assert {s.module for s in helped} == {1, 3}
    for s in helped:
        assert s.start < s.pickup <= s.approach < s.docked < s.release
        h, m = p.choreography.routes[s.helper], p.choreography.routes[s.module]
        target = p.assignment.targets.pose(s.module)[:2]
        for t in np.linspace(s.pickup, s.release, 7):  # docked to each other: one module width apart
            assert np.linalg.norm(_at(h, t) - _at(m, t)) == pytest.approx(w, abs=1e-9)
        # the push is a straight move of one cell along the face normal, ending on the target
        assert np.linalg.norm(_at(m, s.approach) - target) == pytest.approx(p.choreography.kinematics.cell)
        assert np.allclose(_at(m, s.docked), target)
    first, second = sorted(helped, key=lambda s: s.pickup)
    assert second.pickup > first.release  # one helper helps sequentially (Sec. 6.3)


def test_routed_plans_are_byte_identical_and_round_trip(routed):
    p = routed[("rc-car", "pipelined")]
    again = plan(*load_task("rc-car"), routes=True)
    text = dumps(docs.plan_document(p))
    assert dumps(docs.plan_document(again)) == text
    back = docs.read_plan(json.loads(text))
    assert check_plan(back) == ()
    assert dumps(docs.plan_document(back)) == text


def test_kinematic_limits_set_the_times():
    slow = plan(*load_task("mobile-manipulator"), routes=True, kinematics=Kinematics(speed=0.025))
    fast = plan(*load_task("mobile-manipulator"), routes=True)
    assert slow.choreography.makespan > fast.choreography.makespan
    assert check_plan(slow) == ()


@settings(max_examples=12, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(2, 14), st.integers(0, 10_000), st.sampled_from(["pipelined", "paper"]))
def test_random_trees_get_a_safe_plan_or_a_clear_refusal(n, seed, mode):
    sequenced = plan(random_topology(n, seed), random_floor(n, seed, helpers=2))
    try:
        p = plan(random_topology(n, seed), random_floor(n, seed, helpers=2), routes=True, schedule=mode)
    except PlanningError as err:
        # a refusal names the modules involved; it is never a plan that collides
        assert any(repr(m) in err.message for m in sequenced.assignment.floor.modules.ids) or "helper" in err.message
        return
    assert check_plan(p) == ()
    # the same actions; a helped action may be pushed home by another helper than Algorithm 2's pick
    plain = [[dataclasses.replace(a, helper=a.helper is not None) for a in g.actions] for g in p.groups]
    assert plain == [[dataclasses.replace(a, helper=a.helper is not None) for a in g.actions] for g in sequenced.groups]


def _reached(route, where, since):
    """The first row time from ``since`` (s) at which ``route`` stands at ``where``."""
    return next(t for t, *_ in route if t >= since and np.allclose(_at(route, t), where, atol=1e-9))


@pytest.mark.parametrize("n, seed", [(40, 0), (60, 3)])
def test_a_helper_approaches_only_a_module_standing_turned_at_its_staging_point(n, seed):
    # the helper may travel to H while the module travels to S (when their legs keep apart), but its
    # one-cell approach to the module starts only once the module stands still, turned, at S
    p = plan(random_topology(n, seed), random_floor(n, seed, helpers=n // 10), routes=True)
    kin = p.choreography.kinematics
    helped = [s for s in p.choreography.schedule if s.helper is not None]
    assert helped
    early = 0
    for s in helped:
        m, h = p.choreography.routes[s.module], p.choreography.routes[s.helper]
        begins = s.pickup - kin.dock_time - kin.cell / kin.approach_speed
        still = [np.interp(t, m[:, 0], m[:, c]) for t in (begins, s.pickup) for c in (1, 2, 3)]
        assert still[:3] == pytest.approx(still[3:], abs=1e-9)
        early += _reached(h, _at(h, begins), s.start) < _reached(m, _at(m, begins), s.start)
    assert early  # some helpers are at H before their module is at S


@pytest.mark.parametrize("mode", ["pipelined", "paper"])
@pytest.mark.parametrize("n, seed", [(60, 3), (100, 1), (150, 2)])
def test_larger_random_trees_with_many_helpers_are_routed_safely(n, seed, mode):
    # the generator keeps lanes open, pockets and narrow channels out: these must route, not be refused
    p = plan(random_topology(n, seed), random_floor(n, seed, helpers=n // 10), routes=True, schedule=mode)
    assert check_plan(p) == ()
    helpers = {s.helper for s in p.choreography.schedule if s.helper is not None}
    assert len(helpers) > 1  # several helpers work in parallel
    busy = sorted((s.pickup, s.release, s.helper) for s in p.choreography.schedule if s.helper is not None)
    assert any(a[2] != b[2] and b[0] < a[1] for a, b in itertools.pairwise(busy))  # overlapping in time


def test_a_broken_plan_is_never_returned(monkeypatch):
    # if the router ever produced a colliding plan, the built-in check refuses it
    import smores_cli.motion
    from smores_cli.motion import choreography

    original = choreography.choreograph

    def colliding(p, kin, mode, progress=None):
        routed = original(p, kin, mode, progress)
        routes = dict(routed.choreography.routes)
        a, b = list(routes)[:2]
        routes[a] = np.vstack([routes[a], [[routes[a][-1, 0] + 100, *routes[b][-1, 1:]]]])
        return dataclasses.replace(routed, choreography=dataclasses.replace(routed.choreography, routes=routes))

    monkeypatch.setattr(smores_cli.motion, "choreograph", colliding)  # the name the planning use case imports
    with pytest.raises(PlanningError, match="safety check"):
        plan(*load_task("holonomic-vehicle"), routes=True)


def test_progress_is_reported_once_per_action():
    calls = []
    p = plan(*load_task("rc-car"), routes=True, progress=lambda done, total: calls.append((done, total)))
    n = sum(len(g.actions) for g in p.groups)
    assert calls == [(i, n) for i in range(1, n + 1)]


@pytest.mark.parametrize("seed, fallback", [(1, "park_later"), (5, "in_turn"), (14, "evacuate")])
def test_thousand_module_trees_once_refused_now_plan_safely(monkeypatch, seed, fallback):
    """Three 1000-module random trees, one helper per ten (as ``bench_routes.py`` draws them), that were refused.
    Seed 1: "helper 'H91' finds nowhere to park after pushing 498 home" (another manoeuvre held its node in the
    step it was back; it now stands there as part of its own manoeuvre until the node is free).  Seed 5: the
    module's and the helper's legs of 362's dock cross in a lane one module wide, so whichever was routed second
    came late, forty times over (now one goes first and stands at its goal till the other is there).  Seed 14:
    "'H66' stands where module 469 docks to 272 and finds no way out of the build zone" (what was planned since
    it parked shut it in a pocket of the zone; it now steps aside within the zone, where no module docks).  The
    fallback is used, and the plan passes the independent checker."""
    from smores_cli.motion.choreography import _Planner

    used, inner = [], getattr(_Planner, fallback)

    def spy(self, *args, **kwargs):
        out = inner(self, *args, **kwargs)
        if fallback != "evacuate" or kwargs.get("anywhere"):
            used.append(out is not None and out is not False)
        return out

    monkeypatch.setattr(_Planner, fallback, spy)
    p = plan(random_topology(1000, seed), random_floor(1000, seed, helpers=100), routes=True)
    assert True in used
    assert check_plan(p) == ()


def test_the_helpers_tried_when_a_helper_finds_no_way_are_the_nearest_round_the_structure():
    """When the legs of a helped dock one after the other fail with its helper (the 2000-module random tree of seed
    2 in ``bench_routes.py``: the helper free earliest stood 87 steps away round the structure, past a row of
    parked helpers, while others stood three steps from the node), the planner tries them again with the other
    helpers nearest to the helper's node round the structure in place (breadth first here), at most four, the
    unreachable ones not at all."""
    from smores_cli.core.model import id_key
    from smores_cli.motion.choreography import _OTHERS, _Planner
    from smores_cli.motion.spacetime import breadth_first

    p = plan(random_topology(30, 3), random_floor(30, 3, helpers=8))
    planner = _Planner(p, Kinematics(), "pipelined")
    planner.prepare()
    res, grid = planner.res, planner.grid
    checked = 0
    for k in (0, 10**6):  # before anything is docked, and with the whole structure in place
        for m, lane in sorted(planner.order.lanes.items(), key=lambda x: id_key(x[0])):
            if lane.helper_node is None:
                continue
            first = planner.helpers[-1]
            tried = planner.helpers_to_try(first, lane.helper_node, k, lambda h: (0, id_key(h)))
            steps = {}
            for u, prev in breadth_first(grid, lane.helper_node, lambda v, k=k: res.structure.get(v, k + 1) > k,
                                         walls={e for e, s in res.walls.items() if s <= k}):
                steps[u] = 0 if prev[u] is None else steps[prev[u]] + 1
            want = sorted((h for h in planner.helpers if h != first and planner.ent[h].node in steps),
                          key=lambda h: (steps[planner.ent[h].node], id_key(h)))[:_OTHERS]
            assert tried == [first] + want, m
            checked += want != sorted(want, key=id_key)  # nearest first is not the id order
    assert checked
