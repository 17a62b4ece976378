"""The plan executive against the ideal fleet: docks happen, in order, on target; failures end, never hang."""

import math

import numpy as np
import pytest

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import connection_key
from smores_cli.execution.control import RouteCursor
from smores_cli.execution.executive import execute
from smores_cli.execution.fleet import start_poses
from smores_cli.execution.ideal_fleet import IdealFleet
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.planning import plan

from .conftest import TASKS, load_task


def _fleet(p, **kw):
    a = p.assignment
    return IdealFleet(start_poses(p), helpers=a.floor.helpers.ids, module_width=a.unfolding.topology.module_width, **kw)


def _targets(p):
    return {m: p.assignment.targets.pose(m) for m in p.assignment.targets.ids}


def _assert_assembled(p, outcome, fleet, tol=0.004):
    assert outcome.success, outcome.message
    want = {connection_key(a.module, a.face, a.to, a.to_face) for g in p.groups for a in g.actions}
    assert fleet.connections() == want
    truth = fleet.true_poses()
    for m, t in _targets(p).items():
        assert math.dist(truth[m][:2], t[:2]) < tol, m
        assert abs((truth[m][2] - t[2] + math.pi) % (2 * math.pi) - math.pi) < 0.03, m
    docked = {r.module: r.docked for r in outcome.actions}
    root = p.assignment.root_module
    for r in outcome.actions:  # children dock after their parents
        assert r.to == root or docked[r.to] <= r.docked


@pytest.fixture(scope="module")
def routed():
    return {name: plan(*load_task(name), routes=True) for name in TASKS}


@pytest.mark.parametrize("name", TASKS)
def test_paper_tasks_assemble_on_target(routed, name):
    p = routed[name]
    fleet = _fleet(p)
    outcome = execute(p, fleet)
    _assert_assembled(p, outcome, fleet)
    # closed loop on ideal hardware costs little over the plan
    assert outcome.makespan == pytest.approx(p.choreography.makespan, abs=3.0)
    assert all(r.retries == 0 and r.aligned is not None for r in outcome.actions)


@pytest.mark.parametrize("name", TASKS)
def test_paper_tasks_assemble_with_motion_capture_noise(routed, name):
    p = routed[name]
    fleet = _fleet(p, seed=3, pose_noise=0.002, heading_noise=0.01)
    _assert_assembled(p, execute(p, fleet), fleet, tol=0.008)


def test_a_random_tree_with_helpers_assembles():
    p = plan(random_topology(20, 4), random_floor(20, 4, helpers=2), routes=True)
    assert any(s.helper is not None for s in p.choreography.schedule)
    fleet = _fleet(p, seed=1, pose_noise=0.001, heading_noise=0.005)
    _assert_assembled(p, execute(p, fleet), fleet, tol=0.008)


def test_runs_are_deterministic_for_a_seed(routed):
    p = routed["rc-car"]
    runs = [execute(p, _fleet(p, seed=7, pose_noise=0.002, heading_noise=0.01)) for _ in range(2)]
    assert [vars(r) for r in runs[0].actions] == [vars(r) for r in runs[1].actions]
    assert runs[0].final_poses == runs[1].final_poses


class _DeadFace(IdealFleet):
    """One module's docking face never snaps."""

    def __init__(self, *args, dead, **kw):
        super().__init__(*args, **kw)
        self.dead = dead

    def set_connector(self, module, face, on):
        if (module, Face(face)) != self.dead:
            super().set_connector(module, face, on)


def test_a_dock_that_never_happens_is_retried_then_reported_failed(routed):
    p = routed["mobile-manipulator"]
    a = p.groups[-1].actions[0]
    base = _fleet(p)
    fleet = _DeadFace(base.true_poses(), module_width=base.width, dead=(a.module, a.face))
    outcome = execute(p, fleet, max_time=400)
    assert not outcome.success and "failed" in outcome.message and str(a.module) in outcome.message
    rec = next(r for r in outcome.actions if r.module == a.module)
    assert rec.outcome == "failed" and rec.retries == 4  # three retries, then the fourth miss fails it
    assert fleet.time() < 400  # it ends when the action fails, not at the time limit
    assert all(r.outcome == "docked" for r in outcome.actions if r.module != a.module)


def test_an_impossible_run_ends_at_the_time_limit(routed):
    p = routed["mobile-manipulator"]
    fleet = _fleet(p)
    outcome = execute(p, fleet, max_time=20.0)
    assert not outcome.success and "max-time" in outcome.message and fleet.time() <= 20.0 + 0.1


def test_a_plan_without_routes_is_refused():
    with pytest.raises(InputError, match="no routes"):
        execute(plan(*load_task("rc-car")), IdealFleet({}))


@pytest.mark.parametrize("name", ["mobile-manipulator", "rc-car"])
def test_modules_dock_to_the_structure_where_it_is_measured(routed, name):
    """A root 9 mm and 2 degrees off its planned pose (a structure pushed on the floor): every module,
    the helped ones too, docks to it where motion capture sees it, not where the plan put it."""
    p = routed[name]
    root = p.assignment.root_module
    dth, t = math.radians(2.0), (0.009, -0.004)
    poses = start_poses(p)
    x0, y0, th0 = poses[root]
    poses[root] = (x0 + t[0], y0 + t[1], th0 + dth)
    fleet = IdealFleet(poses, helpers=p.assignment.floor.helpers.ids,
                       module_width=p.assignment.unfolding.topology.module_width, seed=2, pose_noise=0.001,
                       heading_noise=0.005)
    outcome = execute(p, fleet)
    assert outcome.success, outcome.message
    truth = fleet.true_poses()
    c, s = math.cos(dth), math.sin(dth)
    for m, (x, y, th) in _targets(p).items():  # the plan's targets moved with the root
        want = (x0 + t[0] + c * (x - x0) - s * (y - y0), y0 + t[1] + s * (x - x0) + c * (y - y0))
        assert math.dist(truth[m][:2], want) < 0.004, m
        assert abs(math.remainder(truth[m][2] - th - dth, 2 * math.pi)) < 0.03, m


def ideal_run_log(name: str, path):
    """Plan the example ``name``, run it on the ideal fleet through :func:`run_session` with a log at ``path``
    (plan.json and report.json attached); its plan and report."""
    from smores_cli.execution import run_session
    from smores_cli.io.documents import plan_document

    p = plan(*load_task(name), routes=True)
    report = run_session(p, plan_document(p), _fleet(p), world="ideal", log_path=path)
    assert report["success"], report["message"]
    return p, report


@pytest.fixture(scope="module")
def rc_car_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("rc") / "run.mcap"
    p, report = ideal_run_log("rc-car", path)
    from smores_cli.io.runlog import read_run

    return p, report, read_run(path)


def _stretches(t, phase, which):
    """Runs of consecutive samples of phase ``which``: lists of their times."""
    out, last = [], None
    for ti, ph in zip(t, phase):
        if ph != which:
            last = None
            continue
        if last is None or ti - last > 0.5:
            out.append([])
        out[-1].append(ti)
        last = ti
    return out


def test_alignment_is_logged_at_the_control_rate_through_adjustment_and_approach(rc_car_log):
    """Every control tick (1/40 s) of every pose adjustment and approach has a sample: the adjustment from
    its first tick to the ``aligned`` event, the approach from the next tick to the tick before ``docked``
    (a helper's: to the tick before its ``pickup``)."""
    from smores_cli.execution.executive import CONTROL_HZ

    _, report, run = rc_car_log
    dt = 1.0 / CONTROL_HZ
    events = {(e["kind"], e["module"]): [] for e in run.events}
    for e in run.events:
        events[(e["kind"], e["module"])].append(e["t"])
    helper = "H"
    assert set(run.alignment) == {a["module"] for a in report["actions"]} | {helper}
    for m, a in run.alignment.items():
        t, phase = a[:, 0], run.alignment_phase[m]
        assert len(phase) == len(t) and set(phase) == {"adjust", "approach"}
        adjust, approach = _stretches(t, phase, "adjust"), _stretches(t, phase, "approach")
        for part in adjust + approach:
            assert np.allclose(np.diff(part), dt, atol=1e-6), (m, part[:3])  # 40 Hz, no tick missed
        aligned = events[("aligned", m)]
        assert [s[-1] for s in adjust] == pytest.approx(aligned, abs=1e-6)  # each adjustment ends aligned
        for s, end in zip(adjust, aligned):
            assert len(s) == round((end - s[0]) * CONTROL_HZ) + 1  # count = duration x 40 Hz + 1
        ends = events[("pickup", m)] if m == helper else events[("docked", m)]
        assert len(approach) == len(ends)
        for s, end in zip(approach, ends):
            assert end - dt - 1e-6 <= s[-1] <= end + 1e-6  # until the connection is there
            assert len(s) == round((s[-1] - s[0]) * CONTROL_HZ) + 1
        # the approach brings the module onto its goal: the offset along the approach ends within 4 mm
        last = a[phase == "approach"][-1]
        assert abs(last[1]) < 0.004 and abs(last[2]) < 0.004 and abs(last[3]) < 0.03, m



def test_a_pose_adjustment_that_takes_long_is_logged_whole_and_converges(tmp_path):
    """Module 3 of Task 1 is pushed 5 mm sideways and turned 0.1 rad as its pose adjustment begins: Eq. 6 then
    takes many control ticks, each one logged (40 Hz), y' and theta' brought inside the tolerance (3 mm, 0.02 rad)
    as in the paper's Fig. 12a."""
    from smores_cli.execution.executive import CONTROL_HZ
    from smores_cli.io.runlog import RunLog, read_run

    p = plan(*load_task("mobile-manipulator"), routes=True)
    fleet = _fleet(p)

    class Pushing(RunLog):
        pushed = False

        def alignment(self, t, module, x, y, theta, axis, phase="adjust"):
            super().alignment(t, module, x, y, theta, axis, phase)
            if module == 3 and phase == "adjust" and not self.pushed:
                pose = fleet.pose[3]
                pose[:] += (-0.005 * math.sin(pose[2]), 0.005 * math.cos(pose[2]), 0.1)
                self.pushed = True

    path = tmp_path / "run.mcap"
    with Pushing(path, fleet.ids(), helpers=p.assignment.floor.helpers.ids) as log:
        outcome = execute(p, fleet, log=log)
    assert outcome.success, outcome.message
    run = read_run(path)
    a = run.alignment[3][run.alignment_phase[3] == "adjust"]
    assert len(a) > CONTROL_HZ  # more than a second of adjustment, not 3 samples
    assert np.allclose(np.diff(a[:, 0]), 1.0 / CONTROL_HZ, atol=1e-6)
    assert abs(a[1, 2]) > 0.004 and abs(a[1, 3]) > 0.09  # pushed off ...
    assert abs(a[-1, 2]) <= 0.003 and abs(a[-1, 3]) <= 0.02  # ... and brought back by Eq. 6
    aligned = [e["t"] for e in run.events if e["kind"] == "aligned" and e["module"] == 3]
    assert aligned == [pytest.approx(a[-1, 0], abs=1e-6)]


def test_a_waiting_approach_leans_on_the_face_even_when_a_noisy_pose_puts_it_past_its_goal():
    """Seen in 100-module runs with 2 mm of motion-capture noise: a helper's pickup goal, worked out from
    one noisy pose of the module, fell a few millimetres short of contact; the push's direction was taken
    from the pose, so a sample 1 mm past the goal turned the push round and the helper dithered short of
    the connectors' 4 mm until its retries ran out.  The direction is now fixed by the approach (from its
    staging point), and after a re-approach reaches its goal it leans on as the first approach does."""
    from types import SimpleNamespace

    from smores_cli.core.model import Kinematics
    from smores_cli.execution.executive import _Runner

    kin = Kinematics()
    clock = SimpleNamespace(now=100.0)
    runner = SimpleNamespace(kin=kin, fleet=SimpleNamespace(time=lambda: clock.now))
    runner._span = lambda st: _Runner._span(runner, st)
    goal = np.array([0.5, 0.2, math.pi / 2])  # approached along +y, forwards
    stage = np.array([0.5, 0.1, math.pi / 2])
    past = (0.5, 0.201, math.pi / 2)  # measured 1 mm beyond the goal
    wait = {"mode": "wait", "goal": goal, "sign": 1.0}
    v, _ = _Runner._approach_ref(runner, "H0", wait, past, push=True)
    assert v == pytest.approx(0.2 * kin.approach_speed)  # still pressing forwards, at the lean speed
    again = {"mode": "again", "goal": goal, "stage": stage, "since": 0.0, "sign": 1.0}  # long since at goal
    v, _ = _Runner._approach_ref(runner, "H0", again, past)
    assert v == pytest.approx(0.2 * kin.approach_speed)
    backwards = {"mode": "wait", "goal": goal, "sign": -1.0}  # a BOTTOM-first approach leans backwards
    v, _ = _Runner._approach_ref(runner, "H0", backwards, (0.5, 0.199, math.pi / 2), push=True)
    assert v == pytest.approx(-0.2 * kin.approach_speed)


class _Counting:
    """An ideal fleet that counts the drive commands per entity and nudges one module once."""

    def __init__(self, fleet, nudge=None):
        self.fleet, self.drives, self.nudge, self.seen = fleet, {}, nudge, {}

    def __getattr__(self, name):
        return getattr(self.fleet, name)

    def drive(self, module, v, omega):
        self.drives[module] = self.drives.get(module, 0) + 1
        self.fleet.drive(module, v, omega)

    def step(self, dt):
        self.fleet.step(dt)
        if self.nudge is not None:
            m, at, dx, look = self.nudge
            t = self.fleet.time()
            if abs(t - at) < 0.5 * dt:
                pose = self.fleet.pose[m]
                self.seen["before"] = tuple(pose)
                pose[:2] += dx * np.array([math.cos(pose[2]), math.sin(pose[2])])  # along its heading
            if abs(t - at - look) < 0.5 * dt:
                self.seen["after"] = tuple(self.fleet.pose[m])


def test_docked_and_waiting_modules_are_left_be_and_a_nudged_one_goes_back(routed):
    """A module that stands where its route waits gets no commands until it moves on, but a nudge off its
    place (6 mm forwards: a differential drive standing cannot go sideways) is seen within a fifth of a second
    and driven back."""
    p = routed["mobile-manipulator"]
    first_dock = min(s.docked for s in p.choreography.schedule)  # the plan clock runs with the fleet's till then
    root = p.assignment.root_module
    waits = [(m, t) for m, r in p.choreography.routes.items() if m != root for t in np.arange(0.5, first_dock - 3.0, 0.25)
             if RouteCursor(np.asarray(r, dtype=float)).still_until(t) > t + 3.0]
    assert waits
    m, at = waits[0]
    fleet = _Counting(_fleet(p), nudge=(m, at, 0.006, 2.0))
    outcome = execute(p, fleet)
    _assert_assembled(p, outcome, fleet.fleet)
    ticks = outcome.sim_time * 40
    assert fleet.drives[root] <= ticks / 8 + 2  # docked from the start: looked at every 8th period only
    before, after = fleet.seen["before"], fleet.seen["after"]
    assert math.dist(before[:2], after[:2]) < 0.002  # back on its place, within the quiet tolerance


def test_pose_adjustment_under_motion_capture_noise_settles_without_a_retry(tmp_path):
    """With the assembly benchmark's motion-capture noise (2 mm, 0.01 rad) every pose adjustment of a 20-module
    tree ends aligned within its timeout: the laws steer by a low-passed pose.  Fed the raw samples, the
    backing-away law chased the noise (a 3 mm offset asks for a 0.3 rad heading), the heading never settled and
    one adjustment of this run timed out ("not aligned") and retried.

    Every adjustment holds the plan clock for everybody, so each is kept short: none lasts longer than 1.3 s
    (Eq. 6 with the executive's heading gain k2 = 3: 0.75 s the longest here; with the paper's k2 = 1 the
    heading settles at 1/s and the longest adjustment of this run takes 1.68 s)."""
    from smores_cli.execution.executive import CONTROL_HZ
    from smores_cli.io.runlog import RunLog, read_run

    p = plan(random_topology(20, 0), random_floor(20, 0, helpers=4), routes=True)
    fleet = _fleet(p, seed=0, pose_noise=0.002, heading_noise=0.01)
    path = tmp_path / "run.mcap"
    with RunLog(path, fleet.ids(), helpers=p.assignment.floor.helpers.ids) as log:
        outcome = execute(p, fleet, log=log, max_time=3 * p.choreography.makespan + 120)
    _assert_assembled(p, outcome, fleet)
    run = read_run(path)
    assert [e for e in run.events if e["kind"] == "retry"] == []
    assert sum(e["kind"] == "aligned" for e in run.events) >= 20  # every module (and helper) adjusted
    longest = 0.0
    for m, a in run.alignment.items():
        t = a[run.alignment_phase[m] == "adjust", 0]
        for s in np.split(t, np.flatnonzero(np.diff(t) > 1.5 / CONTROL_HZ) + 1):  # one adjustment each
            if len(s):
                longest = max(longest, s[-1] - s[0])
    assert 0.5 < longest <= 1.3  # some adjustment has work to do; none holds everybody long
