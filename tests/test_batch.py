"""``smores batch`` and ``smores plot results.csv`` through the real console script, and the engines.

Plan-only runs (and one tiny simulation) keep this module fast.  What a
batch re-executes is told by the files in the run folders (a folder written
again is a new folder: new inode), not by the batch's own counters.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from smores_cli.experiment_runs import execute_run
from smores_cli.experiments.batch import run_batch
from smores_cli.experiments.experiment_file import load_experiment

SMORES = Path(sys.executable).parent / "smores"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
CONTRACT = ("instance", "n", "seed", "mode", "success", "makespan", "planning_time", "wall_time")
TIMING = ("planning_time", "wall_time", "realtime_factor")

EXPERIMENT = f"""\
name: small
run: plan
modes: [paper, pipelined]
seeds: [0, 1]
instances:
  - name: mm
    topology: {EXAMPLES}/mobile-manipulator/topology.yaml
    poses: {EXAMPLES}/mobile-manipulator/poses.yaml
    seeds: [0]
  - name: rc-no-helper
    topology: {EXAMPLES}/rc-car/topology.yaml
    generate_poses: {{spread: 0.9, min_gap: 0.05, helpers: 0}}
    seeds: [0]
  - name: trees
    generate: {{modules: [8, 12], shape: tree, spread: auto, min_gap: 0.05, helpers: 2}}
"""
RUN_IDS = ["mm/s0-paper", "mm/s0-pipelined", "rc-no-helper/s0-paper", "rc-no-helper/s0-pipelined",
           *[f"trees/n{n}-s{s}-{m}" for n in (8, 12) for s in (0, 1) for m in ("paper", "pipelined")]]


def smores(*args, cwd: Path, timeout: float = 1200) -> subprocess.CompletedProcess:
    return subprocess.run([str(SMORES), *map(str, args)], check=False, cwd=cwd, capture_output=True, text=True, env=ENV,
                          timeout=timeout)


def rows_of(path: Path) -> list:
    return list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))


def untimed(rows) -> list:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def _copy_of(first, tmp_path) -> tuple:
    """``(folder, out)``: the first batch's folder and a copy of its results in ``tmp_path / "out"``."""
    folder, _ = first
    out = tmp_path / "out"
    subprocess.run(["cp", "-a", str(folder / "out"), str(out)], check=True)
    return folder, out


def stamps(folder: Path) -> dict:
    """(inode, mtime) of every run's row.json and plan.json: what a rerun would replace."""
    out = {}
    for p in sorted(folder.glob("*/*/row.json")) + sorted(folder.glob("*/*/plan.json")):
        st = p.stat()
        out[str(p.relative_to(folder))] = (st.st_ino, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """One batch of EXPERIMENT, in process pool-less mode (-j 1), through the CLI."""
    folder = tmp_path_factory.mktemp("batch")
    (folder / "small.yaml").write_text(EXPERIMENT)
    r = smores("batch", "small.yaml", "-o", "out", cwd=folder)
    return folder, r


def test_batch_writes_one_row_per_run_with_the_contract_columns(first):
    folder, r = first
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    rows = rows_of(folder / "out" / "results.csv")
    assert [row["run_id"] for row in rows] == RUN_IDS
    assert set(CONTRACT) <= set(rows[0])
    by_id = {row["run_id"]: row for row in rows}
    mm = by_id["mm/s0-pipelined"]
    assert (mm["instance"], mm["n"], mm["seed"], mm["mode"], mm["success"]) == ("mm", "7", "0", "pipelined", "true")
    plan = json.loads((folder / "out" / "mm" / "s0-pipelined" / "plan.json").read_text())
    assert float(mm["makespan"]) == pytest.approx(plan["makespan"], abs=1e-6)
    assert plan["schedule_mode"] == "pipelined"
    assert json.loads((folder / "out" / "mm" / "s0-paper" / "plan.json").read_text())["schedule_mode"] == "paper"
    assert float(mm["planning_time"]) > 0 and float(mm["wall_time"]) >= float(mm["planning_time"])
    trees = [row for row in rows if row["instance"] == "trees"]
    assert [row["n"] for row in trees] == ["8"] * 4 + ["12"] * 4
    assert all(row["success"] == "true" and row["helpers"] == "2" for row in trees)
    summary = (folder / "out" / "summary.md").read_text()
    assert "12 runs, 10 succeeded, 2 failed." in summary and "| trees | 12 | paper | 2 | 2 |" in summary


def test_a_failed_run_is_a_row_with_its_error_and_the_batch_exits_0(first):
    folder, r = first
    rows = {row["run_id"]: row for row in rows_of(folder / "out" / "results.csv")}
    for mode in ("paper", "pipelined"):
        bad = rows[f"rc-no-helper/s0-{mode}"]
        assert bad["success"] == "false" and bad["error"] == "InputError"
        assert "helping module" in bad["message"] and f"rc-no-helper/s0-{mode}/poses.yaml" in bad["message"]
        run = folder / "out" / "rc-no-helper" / f"s0-{mode}"
        assert not (run / "plan.json").exists() and (run / "poses.yaml").exists()
        assert "helping module" in (run / "run.log").read_text()
    assert r.returncode == 0
    assert "smores: warning: run rc-no-helper/s0-paper failed: InputError:" in r.stderr
    assert "12 runs" in r.stderr.splitlines()[-1] and "2 failed" in r.stderr.splitlines()[-1]


def test_each_run_folder_redoes_with_plain_smores_plan(first):
    folder, _ = first
    run = folder / "out" / "trees" / "n12-s1-paper"
    r = smores("plan", "topology.yaml", "poses.yaml", "--schedule", "paper", "-o", str(folder / "redo.json"),
               cwd=run)
    assert r.returncode == 0, r.stderr
    assert (folder / "redo.json").read_bytes() == (run / "plan.json").read_bytes()
    assert "smores plan topology.yaml poses.yaml --schedule paper -o plan.json" in (run / "run.log").read_text()


def test_resume_reruns_only_the_unfinished_runs(first, tmp_path):
    folder, out = _copy_of(first, tmp_path)
    (tmp_path / "small.yaml").write_text(EXPERIMENT)
    before = stamps(out)
    gone = ["trees/n8-s1-paper", "mm/s0-pipelined", "rc-no-helper/s0-paper"]
    for run_id in gone:
        (out / run_id / "row.json").unlink()
    (out / "results.csv").unlink()
    time.sleep(0.01)
    r = smores("batch", "small.yaml", "-o", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = stamps(out)
    rewritten = {k for k in after if after[k] != before.get(k)}
    expected = {f"{g}/row.json" for g in gone} | {f"{g}/plan.json" for g in gone if not g.startswith("rc-")}
    assert rewritten == expected
    assert untimed(rows_of(out / "results.csv")) == untimed(rows_of(folder / "out" / "results.csv"))
    # nothing left to do: a third run re-executes nothing
    again = smores("batch", "small.yaml", "-o", "out", cwd=tmp_path)
    assert again.returncode == 0 and stamps(out) == after


def test_retry_failed_redoes_the_failed_runs_only(first, tmp_path):
    _folder, out = _copy_of(first, tmp_path)
    (tmp_path / "small.yaml").write_text(EXPERIMENT)
    before = stamps(out)
    assert smores("batch", "small.yaml", "-o", "out", "--retry-failed", cwd=tmp_path).returncode == 0
    after = stamps(out)
    assert {k for k in after if after[k] != before.get(k)} == {"rc-no-helper/s0-paper/row.json",
                                                                 "rc-no-helper/s0-pipelined/row.json"}


def test_a_changed_input_reruns_its_runs(first, tmp_path):
    _folder, out = _copy_of(first, tmp_path)
    before = stamps(out)
    (tmp_path / "small.yaml").write_text(EXPERIMENT.replace("helpers: 2}", "helpers: 3}"))
    assert smores("batch", "small.yaml", "-o", "out", cwd=tmp_path).returncode == 0
    after = stamps(out)
    rewritten = {k.rsplit("/", 1)[0] for k in after if after[k] != before.get(k)}
    assert rewritten == {run_id for run_id in RUN_IDS if run_id.startswith("trees/")}
    assert {row["helpers"] for row in rows_of(out / "results.csv") if row["instance"] == "trees"} == {"3"}


def test_interrupted_batch_resumes(tmp_path):
    (tmp_path / "big.yaml").write_text(
        "run: plan\nseeds: {count: 5}\ninstances:\n  - {name: t, generate: {modules: 200, helpers: 20}}\n")
    p = subprocess.Popen([str(SMORES), "batch", "big.yaml", "-o", "out"], cwd=tmp_path, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # noqa: PLW1509 - SIGINT at its default in the child
    deadline = time.monotonic() + 60
    def finished_runs():  # pathlib's * also matches the hidden folder a run is built in before its rename
        return [f for f in (tmp_path / "out").glob("t/*/row.json") if not f.parent.name.startswith(".")]

    while not finished_runs() and time.monotonic() < deadline:
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=600)
    finished = stamps(tmp_path / "out")
    assert p.returncode == 130, err
    assert out == "" and err.strip().splitlines()[-1].startswith("smores: interrupted: ")
    assert not (tmp_path / "out" / "results.csv").exists()
    done = {k for k in finished if k.endswith("row.json")}
    assert 1 <= len(done) < 5
    r = smores("batch", "big.yaml", "-o", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = stamps(tmp_path / "out")
    assert all(after[k] == finished[k] for k in finished if k.rsplit("/", 1)[0] + "/row.json" in done)
    assert len([k for k in after if k.endswith("row.json")]) == 5
    assert [row["run_id"] for row in rows_of(tmp_path / "out" / "results.csv")] == [f"t/n200-s{s}-pipelined"
                                                                                    for s in range(5)]


def test_unreadable_instance_files_fail_their_runs_only(tmp_path):
    (tmp_path / "broken.yaml").write_text("modules: [0, 1\n")
    (tmp_path / "e.yaml").write_text(
        "instances:\n"
        "  - {name: broken, topology: broken.yaml, poses: " + f"{EXAMPLES}/mobile-manipulator/poses.yaml" + "}\n"
        "  - {name: missing, topology: nope.yaml, generate_poses: {spread: 1.0}}\n"
        "  - {name: fine, generate: {modules: 5}}\n")
    r = smores("batch", "e.yaml", "-o", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {row["instance"]: row for row in rows_of(tmp_path / "out" / "results.csv")}
    assert rows["broken"]["success"] == "false" and rows["broken"]["error"] == "InputError"
    assert rows["broken"]["message"].startswith("broken.yaml:1") and "YAML syntax error" in rows["broken"]["message"]
    assert rows["missing"]["success"] == "false" and "nope.yaml: no such file" in rows["missing"]["message"]
    assert rows["fine"]["success"] == "true"


@pytest.mark.parametrize("text, says", [
    ("instances:\n  - {name: a, generate: {modules: 3}}\nmodes: [fast]\n", "bad.yaml:3: modes[0]: 'fast'"),
    ("run: simulate\nroutes: false\ninstances:\n  - {name: a, generate: {modules: 3}}\n",
     "bad.yaml:2: routes: a simulation needs a routed plan"),
])
def test_bad_experiment_file_is_one_line_and_exit_1(tmp_path, text, says):
    (tmp_path / "bad.yaml").write_text(text)
    r = smores("batch", "bad.yaml", "-o", "out", cwd=tmp_path)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("smores: error: " + says), r.stderr
    assert not (tmp_path / "out").exists()


def test_local_pool_and_dask_cluster_give_identical_results(first, tmp_path):
    from distributed import LocalCluster

    folder, _ = first
    (tmp_path / "small.yaml").write_text(EXPERIMENT)
    pool = smores("batch", "small.yaml", "-j", "2", "-o", "pool", cwd=tmp_path)
    assert pool.returncode == 0, pool.stderr
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        dask = smores("batch", "small.yaml", "--scheduler", cluster.scheduler_address, "-o", "dask", cwd=tmp_path)
    assert dask.returncode == 0, dask.stderr
    reference = untimed(rows_of(folder / "out" / "results.csv"))
    assert untimed(rows_of(tmp_path / "pool" / "results.csv")) == reference
    assert untimed(rows_of(tmp_path / "dask" / "results.csv")) == reference
    plans = sorted(p.relative_to(folder / "out") for p in (folder / "out").glob("*/*/plan.json"))
    assert len(plans) == 10
    for rel in plans:
        want = (folder / "out" / rel).read_bytes()
        assert (tmp_path / "pool" / rel).read_bytes() == want
        assert (tmp_path / "dask" / rel).read_bytes() == want


def _timed_run(spec):
    """A run that takes at least 0.4 s and records when it ran (wall clock, s) in its folder."""
    start = time.time()
    outcome = execute_run(spec)
    time.sleep(max(0.0, 0.4 - (time.time() - start)))
    outcome["files"]["when.txt"] = f"{start} {time.time()}\n"
    return outcome


def test_jobs_caps_the_runs_in_flight_on_a_cluster(tmp_path):
    from distributed import LocalCluster

    (tmp_path / "e.yaml").write_text("seeds: {count: 4}\ninstances:\n  - {name: t, generate: {modules: 4}}\n")
    experiment = load_experiment(str(tmp_path / "e.yaml"))

    def overlaps(folder: Path) -> int:
        spans = sorted(tuple(map(float, p.read_text().split())) for p in folder.glob("t/*/when.txt"))
        assert len(spans) == 4
        return sum(b[0] < a[1] for a, b in itertools.pairwise(spans))

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        run_batch(experiment, tmp_path / "capped", jobs=1, scheduler=cluster.scheduler_address, fn=_timed_run)
        run_batch(experiment, tmp_path / "free", scheduler=cluster.scheduler_address, fn=_timed_run)
    assert overlaps(tmp_path / "capped") == 0
    assert overlaps(tmp_path / "free") >= 1


def _die_on_n12_s0_paper(spec):
    """A run that kills its worker process (as a crash in native code would)."""
    if spec.run_id == "trees/n12-s0-paper":
        os._exit(3)
    return execute_run(spec)


def test_a_worker_that_dies_is_a_failed_row_and_the_other_runs_finish(first, tmp_path):
    folder, _ = first
    (tmp_path / "small.yaml").write_text(EXPERIMENT)
    result = run_batch(load_experiment(str(tmp_path / "small.yaml")), tmp_path / "out", jobs=2,
                       fn=_die_on_n12_s0_paper)
    rows = {row["run_id"]: row for row in result.rows}
    assert list(rows) == RUN_IDS
    dead = rows["trees/n12-s0-paper"]
    assert dead["success"] is False and dead["error"] == "WorkerLost" and "died" in dead["message"]
    reference = {row["run_id"]: row for row in untimed(rows_of(folder / "out" / "results.csv"))}
    for run_id in RUN_IDS:
        if run_id != "trees/n12-s0-paper":
            assert rows_of_csv_line(result.csv_path, run_id) == reference[run_id]


def rows_of_csv_line(path: Path, run_id: str) -> dict:
    (row,) = [r for r in untimed(rows_of(path)) if r["run_id"] == run_id]
    return row


def test_a_tiny_simulation_writes_report_and_log(tmp_path):
    (tmp_path / "t.yaml").write_text("name: pair\nmodules: [0, 1]\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n")
    (tmp_path / "p.yaml").write_text("modules:\n  a: {x: 0.0, y: 0.0, theta: 0.0}\n  b: {x: 0.3, y: 0.0, theta: 0.0}\n")
    (tmp_path / "sim.yaml").write_text("run: simulate\nmax_time: 120\n"
                                       "instances:\n  - {name: pair, topology: t.yaml, poses: p.yaml}\n")
    r = smores("batch", "sim.yaml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run = tmp_path / "results" / "sim" / "pair" / "s0-pipelined-noise0"
    (row,) = rows_of(tmp_path / "results" / "sim" / "results.csv")
    report = json.loads((run / "report.json").read_text())
    plan = json.loads((run / "plan.json").read_text())
    assert (run / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert row["success"] == "true" and report["success"] is True
    assert float(row["makespan"]) == pytest.approx(report["makespan"], abs=1e-6)
    assert float(row["planned_makespan"]) == pytest.approx(plan["makespan"], abs=1e-6)
    assert row["docked"] == "1" and row["run"] == "simulate"


def test_plot_draws_results_csv(first, tmp_path):
    from matplotlib.image import imread

    folder, _ = first
    for kind in ("scaling", "makespan"):
        r = smores("plot", folder / "out" / "results.csv", "--kind", kind, "-o", tmp_path / f"{kind}.png",
                   cwd=tmp_path)
        assert r.returncode == 0 and r.stdout == "", r.stderr
        image = imread(tmp_path / f"{kind}.png")
        assert image.shape[0] > 300 and image.std() > 0.05  # drawn, not blank
    wrong = smores("plot", folder / "out" / "results.csv", "--kind", "paths", "-o", tmp_path / "x.png",
                   cwd=tmp_path)
    assert wrong.returncode == 1 and wrong.stderr.count("\n") == 1 and "--kind" in wrong.stderr
    assert not (tmp_path / "x.png").exists()
