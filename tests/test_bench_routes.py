"""bench/bench_routes.py, Table 2: a refused instance is a row of the table, not the end of the benchmark."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import bench_plan
    import bench_routes

    return bench_plan, bench_routes


def test_a_refused_plan_is_a_row_and_the_next_size_still_runs(bench, monkeypatch, capsys):
    bench_plan, bench_routes = bench
    calls = []

    def refuse(argv, stderr_path):
        calls.append(argv)
        raise bench_plan.ChildFailed(f"bench_plan: {argv[0]} exited with 1")

    monkeypatch.setattr(bench_plan, "run_cli", refuse)
    monkeypatch.setattr(bench_plan, "smores_executable", lambda: sys.executable)
    bench_routes.scaling([6, 8], seed=0, helpers=2)
    out, err = capsys.readouterr()
    assert len(calls) == 2
    assert "| 6 | 2 | refused | - | - | - | - |" in out
    assert "| 8 | 2 | refused | - | - | - | - |" in out
    assert "exited with 1" in err


def test_a_failed_child_ends_a_benchmark_that_does_not_catch_it(bench, tmp_path, capsys):
    bench_plan, _ = bench
    child = [sys.executable, "-c", "import sys; sys.stderr.write('no route'); sys.exit(3)"]
    with pytest.raises(SystemExit, match="exited with 3") as failed:
        bench_plan.run_cli(child, tmp_path / "stderr.txt")
    assert isinstance(failed.value, bench_plan.ChildFailed)
    assert "no route" in capsys.readouterr().err


def test_table_3_counts_routed_instances_and_names_the_refused_seeds(bench, monkeypatch, capsys):
    _, bench_routes = bench
    real_floor, real_plan = bench_routes.random_floor, bench_routes.plan
    refused = []

    def floor_of(n, seed, **kwargs):  # remember the floor of instance (6, 1), which the planner refuses
        f = real_floor(n, seed, **kwargs)
        if (n, seed) == (6, 1):
            refused.append(f)
        return f

    def plan_or_refuse(topology, floor, **kwargs):
        if any(floor is f for f in refused):
            raise bench_routes.PlanningError("module 3 finds no route")
        return real_plan(topology, floor, **kwargs)

    monkeypatch.setattr(bench_routes, "random_floor", floor_of)
    monkeypatch.setattr(bench_routes, "plan", plan_or_refuse)
    bench_routes.refusals([6, 8], seeds=3, helpers=2, jobs=1)
    out, err = capsys.readouterr()
    assert "| 6 | 3 | 2 | 1 |" in out
    assert "| 8 | 3 | 3 | - |" in out
    assert "n=6 seed=1: module 3 finds no route" in err


def _plan_of(schedule, routes, root="R", helpers=("H",)):
    """A routed plan as chain_breakdown and helper_shares read it."""
    from types import SimpleNamespace

    import numpy as np

    routes = {e: np.array(rows, dtype=float) for e, rows in routes.items()}
    choreography = SimpleNamespace(schedule=tuple(schedule), routes=routes,
                                   makespan=max(s.docked for s in schedule))
    assignment = SimpleNamespace(root_module=root, floor=SimpleNamespace(helpers=SimpleNamespace(ids=helpers)))
    return SimpleNamespace(choreography=choreography, assignment=assignment)


def _two_links(helper_busy: bool):
    """R <- A (alone) <- B (helped by H); C, off the chain, helped by H before B when ``helper_busy``.

    At the default limits the helper's one-cell approach and pickup take 5 + 2 s.
    A: stands 0-2 s, drives 2-6 s to its staging point, waits, approaches at 10 s, docked at 17 s.
    B: stands 0-20 s, drives 20-28 s, waits; pushed from 40 s, docked at 47 s.
    H: drives 20-30 s to its point (after C's release at 20 s, or idle before), turns 30-31 s, approaches
    33-38 s, picks B up 38-40 s, pushes 40-45 s, releases at 49 s.
    """
    from smores_cli.core.model import ScheduledAction

    schedule = [ScheduledAction("A", "R", 2.0, 10.0, 17.0),
                ScheduledAction("B", "A", 20.0, 40.0, 47.0, "H", 40.0, 49.0)]
    if helper_busy:
        schedule.append(ScheduledAction("C", "R", 1.0, 12.0, 18.0, "H", 12.0, 20.0))
    routes = {
        "A": [[0, 0, 0, 0], [2, 0, 0, 0], [6, 0.2, 0, 0], [10, 0.2, 0, 0], [15, 0.3, 0, 0], [17, 0.3, 0, 0]],
        "B": [[0, 1, 0, 0], [20, 1, 0, 0], [28, 0.6, 0, 0], [40, 0.6, 0, 0], [45, 0.5, 0, 0], [49, 0.5, 0, 0]],
        "H": [[0, 2, 0, 0], [20, 2, 0, 0], [30, 0.75, 0, 0], [31, 0.75, 0, 1], [33, 0.75, 0, 1], [38, 0.65, 0, 1],
              [40, 0.65, 0, 1], [45, 0.55, 0, 1], [49, 0.55, 0, 1]],
        "C": [[0, 3, 0, 0]],
    }
    return _plan_of(schedule, routes)


def test_the_chain_splits_into_manoeuvres_lateness_and_waiting(bench):
    _, bench_routes = bench
    kin = bench_routes.Kinematics()
    # A could have been at its point at 4 s (it stood 2 s on the way); it approached at 10 s: 4 s late,
    # 6 s waiting.  B could have been at its point at 8 s, H at 5 s (it stood 25 s on its way): pickup done
    # by 15 s, before A docked at 17 s: B waits 23 s ready.
    idle = bench_routes.chain_breakdown(_two_links(helper_busy=False), kin)
    assert idle == {"manoeuvre": 14.0, "module_late": 4.0, "helper_late": 0.0, "waiting": 29.0, "links": 2,
                    "helped": 1}
    # busy with C until 20 s, H reaches its point at 30 s, no earlier: the pickup is done at 37 s, 20 s after
    # A docked; 3 s of B's wait remain
    busy = bench_routes.chain_breakdown(_two_links(helper_busy=True), kin)
    assert busy == {"manoeuvre": 14.0, "module_late": 4.0, "helper_late": 20.0, "waiting": 9.0, "links": 2,
                    "helped": 1}


def test_helper_shares_split_helper_time(bench):
    _, bench_routes = bench
    shares = bench_routes.helper_shares(_two_links(helper_busy=True), bench_routes.Kinematics())
    # makespan 47 s; docks from the approach to the release: B 33-47 s (cut at the makespan), C 5-20 s
    expected = {"working": 29 / 47, "driving": 10 / 47, "turning": 1 / 47, "standing": 7 / 47}
    assert shares == pytest.approx(expected)


@pytest.mark.parametrize("n, seed", [(10, 0), (20, 1)])
def test_the_parts_of_a_routed_plan_add_up_to_its_makespan(bench, n, seed):
    _, bench_routes = bench
    kin = bench_routes.Kinematics()
    sequenced = bench_routes.plan(bench_routes.random_topology(n, seed),
                                  bench_routes.random_floor(n, seed, helpers=bench_routes.helpers_for(n)))
    routed = bench_routes.route_plan(sequenced, "pipelined", kin)
    parts = bench_routes.chain_breakdown(routed, kin)
    times = [parts[k] for k in ("manoeuvre", "module_late", "helper_late", "waiting")]
    assert min(times) >= 0.0
    # the links telescope to the makespan only if no child starts its approach before its parent docked
    assert sum(times) == pytest.approx(routed.choreography.makespan, abs=1e-6)
    # one link per action from the last dock down to the root
    by_module = {s.module: s for s in routed.choreography.schedule}
    m, depth = max(by_module, key=lambda k: by_module[k].docked), 0
    while m in by_module:
        m, depth = by_module[m].to, depth + 1
    assert parts["links"] == depth
    shares = bench_routes.helper_shares(routed, kin)
    assert all(v >= -1e-9 for v in shares.values()) and sum(shares.values()) == pytest.approx(1.0)


def test_explain_prints_a_row_per_plan_file(bench, tmp_path, capsys):
    _, bench_routes = bench
    from smores_cli.io import documents
    from smores_cli.io.output import dumps

    kin = bench_routes.Kinematics()
    routed = bench_routes.route_plan(bench_routes.plan(bench_routes.random_topology(10, 0),
                                                       bench_routes.random_floor(10, 0, helpers=2)), "pipelined", kin)
    path = tmp_path / "plan.json"
    path.write_text(dumps(documents.plan_document(routed)))
    assert bench_routes.main(["--explain", str(path)]) == 0
    row = capsys.readouterr().out.splitlines()[-1].split("|")[1:-1]
    by_module = {s.module: s for s in routed.choreography.schedule}  # the chain walked here, not by the bench
    m, links, helped = max(by_module, key=lambda k: by_module[k].docked), 0, 0
    while m in by_module:
        links, helped, m = links + 1, helped + (by_module[m].helper is not None), by_module[m].to
    assert row[0].strip() == "plan.json"
    assert row[1].strip() == f"{routed.choreography.makespan:.0f}"
    assert row[3].strip() == f"{links} ({helped})"
    assert sum(int(c) for c in row[4:8]) == pytest.approx(100, abs=2)  # the chain's parts, rounded
    assert sum(int(c) for c in row[8:12]) == pytest.approx(100, abs=2)  # the helpers' time, rounded


def test_explain_refuses_a_plan_without_routes_in_one_line(bench, tmp_path, capsys):
    _, bench_routes = bench
    from smores_cli.io import documents
    from smores_cli.io.output import dumps

    unrouted = bench_routes.plan(bench_routes.random_topology(6, 0), bench_routes.random_floor(6, 0, helpers=2))
    path = tmp_path / "unrouted.json"
    path.write_text(dumps(documents.plan_document(unrouted)))
    assert bench_routes.main(["--explain", str(path)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.strip() == f"bench_routes: {path}: not a routed plan (no routes: plan it with routes)"
    assert bench_routes.main(["--explain", str(tmp_path / "missing.json")]) == 1
    assert "missing.json" in capsys.readouterr().err
