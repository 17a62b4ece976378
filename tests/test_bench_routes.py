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
