"""``smores batch``: run an experiment's runs on a local process pool or a Dask cluster (the imperative shell).

Each run (:class:`smores_cli.experiments.RunSpec`) is executed by
:func:`execute_run` on a worker: build the instance (from the shipped file
contents or by the generator), plan it with timing, perhaps simulate it with
an MCAP log.  The worker writes nothing; it returns the row and the files of
the run, and only the client writes, into ``<results>/<run id>/``:

``topology.yaml``, ``poses.yaml``
    The instance, so the run can be redone with plain ``smores plan``.
``plan.json``, ``report.json``, ``run.mcap``
    The plan; for simulations the report and the log.
``run.log``
    How to redo the run, where it ran, how it ended (with a traceback for an
    unexpected error).
``row.json``
    The run's identity (:meth:`~smores_cli.experiments.RunSpec.key`) and its
    ``results.csv`` row, written last.

A run's folder is written whole in a hidden temporary folder and renamed into
place, so a run counts as finished exactly when its ``row.json`` exists:
rerunning a batch skips those whose ``row.json`` matches the spec (resume),
and redoes the others.  Every exception of a run becomes a failed row (its
type and one-line message); a worker process that dies is a failed row too.
``results.csv`` (rows in the experiment's order) and ``summary.md`` are
written atomically once every run has its row.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from .errors import InputError, SmoresError
from .experiments import COLUMNS, RunSpec, auto_spread, failed_row, helpers_for, make_row, results_csv, \
    summary_markdown
from .io.output import dumps, write_text
from .model import Kinematics

__all__ = ["BatchResult", "Interrupted", "execute_run", "run_batch"]

_ROW = "row.json"
_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class BatchResult:
    """What a batch did.

    Attributes
    ----------
    rows : tuple of dict
        Every run's row, in the experiment's order.
    ran, skipped : int
        Runs executed now, and runs finished before (resumed).
    failed : tuple of dict
        The rows of the runs that failed (also those finished before).
    csv_path, summary_path : Path
        ``results.csv`` and ``summary.md``.
    """

    rows: tuple
    ran: int
    skipped: int
    failed: tuple
    csv_path: Path
    summary_path: Path


class Interrupted(Exception):
    """The batch was interrupted (Ctrl-C); ``done`` runs of ``total`` have their rows."""

    def __init__(self, done: int, total: int):
        super().__init__(f"interrupted with {done} of {total} runs finished")
        self.done, self.total = done, total


# --------------------------------------------------------------------------- one run (on a worker)

def _one_line(exc: BaseException) -> str:
    text = exc.one_line() if isinstance(exc, SmoresError) else (str(exc) or type(exc).__name__)
    return " ".join(text.split())


def _load(loader, disk: Path, display: str):
    """``loader(disk)`` with errors and source naming ``display`` instead of the temporary file."""
    try:
        value, source = loader(str(disk))
    except SmoresError as err:
        if err.file == str(disk):
            err.file = display
        raise
    return value, replace(source, file=display)


def _stage(text: str, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _instance(spec: RunSpec, tmp: Path, files: dict):
    """Build ``spec``'s instance in ``tmp``: its YAML texts go into ``files``; returns (topology, floor, sources).

    Both are read back from their YAML, as ``smores plan`` would read the copies in the run's folder.
    """
    from .io.files import load_poses, load_topology

    if spec.topology is not None:
        t = spec.topology
        if t.text is None:
            raise InputError(t.error or "cannot read the file")
        disk = _stage(t.text, tmp / "topology" / (t.folder or "instance"), Path(t.name).name)
        topology, tsrc = _load(load_topology, disk, t.name)
        # a topology without name: is named after its folder; the copy says so, to plan the same there
        files["topology.yaml"] = t.text if "name" in tsrc.lines else \
            yaml.safe_dump({"name": topology.name}, default_flow_style=False) + t.text
    else:
        from .generation import generate_topology
        from .io.instances import topology_yaml

        g = spec.generate
        made = generate_topology(g.n, spec.seed, shape=g.shape, lr_faces=g.lr_faces, module_width=g.module_width,
                                 cell=spec.kinematics.cell, name=f"{spec.instance}-n{g.n}-s{spec.seed}")
        files["topology.yaml"] = topology_yaml(made)
        disk = _stage(files["topology.yaml"], tmp / "topology" / spec.instance, "topology.yaml")
        topology, tsrc = _load(load_topology, disk, f"{spec.run_id}/topology.yaml")
    if spec.poses is not None:
        p = spec.poses
        if p.text is None:
            raise InputError(p.error or "cannot read the file")
        files["poses.yaml"] = p.text
        disk = _stage(p.text, tmp / "poses" / (p.folder or "instance"), Path(p.name).name)
        floor, psrc = _load(load_poses, disk, p.name)
    else:
        from .generation import generate_floor
        from .io.instances import poses_yaml

        f = spec.generate_poses
        n = len(topology.modules)
        spread = f.spread if f.spread is not None else auto_spread(n + helpers_for(n, f), topology.module_width,
                                                                 f.min_gap)
        made = generate_floor(topology, spread, f.min_gap, spec.seed, helpers=helpers_for(n, f))
        files["poses.yaml"] = poses_yaml(made)
        disk = _stage(files["poses.yaml"], tmp / "poses" / spec.instance, "poses.yaml")
        floor, psrc = _load(load_poses, disk, f"{spec.run_id}/poses.yaml")
    return topology, floor, {"topology": tsrc, "poses": psrc}


def _redo(spec: RunSpec) -> list:
    """The commands that redo ``spec`` in its run folder."""
    plan = ["smores plan topology.yaml poses.yaml"]
    plan.append("--no-routes" if not spec.routes else f"--schedule {spec.mode}")
    if spec.kinematics != Kinematics():
        k = spec.kinematics
        plan.append(f"--speed {k.speed!r} --turn-rate {k.turn_rate!r} --approach-speed {k.approach_speed!r} "
                    f"--dock-time {k.dock_time!r} --cell {k.cell!r}")
    out = [" ".join(plan) + " -o plan.json"]
    if spec.run == "simulate":
        sim = f"smores simulate plan.json --seed {spec.seed} --pose-noise {spec.pose_noise!r} " \
              f"--heading-noise {spec.heading_noise!r}"
        if spec.max_time is not None:
            sim += f" --max-time {spec.max_time!r}"
        out.append(sim + " --log run.mcap -o report.json")
    return out


def _log(spec: RunSpec, row: dict, detail: str | None) -> str:
    lines = [f"smores batch: run {spec.run_id} of experiment {spec.experiment}",
             f"worker: {socket.gethostname()} pid {os.getpid()}",
             "redo it in this folder with:", *("  " + c for c in _redo(spec))]
    if row["success"]:
        lines.append("outcome: success" + (f" ({row['message']})" if row.get("message") else ""))
    else:
        lines.append("outcome: failed: " + ": ".join(x for x in (row.get("error"), row.get("message")) if x))
    times = [f"{k} {row[k]:.3f} s" for k in ("planning_time", "wall_time") if row.get(k) is not None]
    if times:
        lines.append(", ".join(times))
    if detail:
        lines += ["", detail.rstrip()]
    return "\n".join(lines) + "\n"


def execute_run(spec: RunSpec) -> dict:
    """Run one spec; never raises an ``Exception`` (a failure is a failed row).

    Returns
    -------
    dict
        ``{"row": dict, "files": {name: str or bytes}}``: the ``results.csv``
        row (:func:`smores_cli.experiments.make_row`) and the run's files
        (``topology.yaml``, ``poses.yaml``, ``plan.json``, ``report.json``,
        ``run.mcap``, ``run.log``; those made before a failure).
    """
    from .io import documents as docs
    from .planning import plan as plan_core

    start = time.perf_counter()
    files: dict = {}
    measured: dict = {}
    detail = None
    with tempfile.TemporaryDirectory(prefix="smores-run-") as tmp_name:
        tmp = Path(tmp_name)
        try:
            topology, floor, sources = _instance(spec, tmp, files)
            measured.update(n=len(topology.modules), helpers=len(floor.helpers))
            t0 = time.perf_counter()
            try:
                plan = plan_core(topology, floor, False, routes=spec.routes,
                                 schedule=spec.mode if spec.routes else "pipelined", kinematics=spec.kinematics)
            except SmoresError as err:
                src = sources.get(err.subject)
                raise (src.locate(err) if src is not None and err.file is None else err) from None
            measured["planning_time"] = time.perf_counter() - t0
            doc = docs.plan_document(plan)
            files["plan.json"] = dumps(doc)
            measured.update(groups=len(plan.groups), actions=sum(len(g.actions) for g in plan.groups),
                            planned_makespan=doc.get("makespan"), makespan=doc.get("makespan"), success=True)
            if spec.run == "simulate":
                from .simulation import simulate

                log_path = tmp / "run.mcap"
                try:
                    report = simulate(plan, doc, seed=spec.seed, pose_noise=spec.pose_noise,
                                      heading_noise=spec.heading_noise, max_time=spec.max_time, gui=False,
                                      log_path=str(log_path))
                finally:
                    if log_path.exists():
                        files["run.mcap"] = log_path.read_bytes()
                files["report.json"] = dumps(report)
                acts = report.get("actions") or []
                measured.update(success=bool(report["success"]), makespan=report.get("makespan"),
                                docked=sum(a.get("outcome") == "docked" for a in acts),
                                retries=sum(int(a.get("retries") or 0) for a in acts),
                                realtime_factor=report.get("realtime_factor"), message=report.get("message"),
                                error=None if report["success"] else "SimulationFailed")
            measured["wall_time"] = time.perf_counter() - start
            row = make_row(spec, measured)
        except Exception as exc:  # noqa: BLE001 - every failure of a run is a row, never lost
            if not isinstance(exc, SmoresError):
                detail = traceback.format_exc()
            measured["wall_time"] = time.perf_counter() - start
            row = failed_row(spec, type(exc).__name__, _one_line(exc), measured)
    files["run.log"] = _log(spec, row, detail)
    return {"row": row, "files": files}


def _lost(spec: RunSpec, message: str) -> dict:
    row = failed_row(spec, "WorkerLost", message)
    return {"row": row, "files": {"run.log": _log(spec, row, None)}}


# --------------------------------------------------------------------------- engines

def _in_process(specs, fn):
    for spec in specs:
        yield spec, fn(spec)


def _worker_init():
    """A pool worker: nothing it prints reaches the batch's stdout."""
    try:
        os.dup2(2, 1)
    except OSError:  # pragma: no cover - no stderr
        pass
    sys.stdout = sys.stderr


def _terminate(pool):
    """Stop a pool now: cancel what has not started, end the worker processes (ours)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        try:
            p.terminate()
        except Exception:  # noqa: BLE001 - best effort while stopping
            pass


class _SingleThreaded:
    """While in force, processes started get no BLAS thread pools (the workers share the cores)."""

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        for k in _THREAD_VARS:
            os.environ.setdefault(k, "1")

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _pool(specs, jobs: int, fn):
    """Runs on ``jobs`` worker processes (spawned).

    When a worker dies (killed, out of memory, a crash in native code), the
    runs that were running are run again, each in a process of its own, and
    the others in a new pool; a run that kills its own process is a failed row.
    """
    rank = {s.run_id: i for i, s in enumerate(specs)}
    todo, isolate = list(specs), []
    while todo or isolate:
        if isolate:
            batch, width = [isolate.pop(0)], 1
        else:
            batch, todo, width = todo, [], jobs
        pool = ProcessPoolExecutor(max_workers=width, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init)
        try:
            with _SingleThreaded():  # the pool starts its processes as work is submitted
                futures = {pool.submit(fn, s): s for s in batch}
            pending = set(futures)
            while pending:
                running = {f for f in pending if f.running()}
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: rank[futures[f].run_id]):
                    spec = futures[fut]
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        if width == 1:
                            outcome = _lost(spec, "the worker process running it died (killed, out of memory "
                                                  "or a crash in native code)")
                        else:
                            (isolate if fut in running else todo).append(spec)
                            continue
                    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
                        outcome = _lost(spec, f"{type(exc).__name__}: {_one_line(exc)}")
                    yield spec, outcome
        except BaseException:
            _terminate(pool)
            raise
        pool.shutdown(wait=True)
        todo.sort(key=lambda s: rank[s.run_id])


def _connect(address: str):
    """A Dask client of the scheduler at ``address``."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed, which is not installed", field="--scheduler",
                         expected="pip install 'smores[cluster]'") from None
    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {_one_line(exc)}",
                         field="--scheduler", expected="the address of a running dask scheduler, "
                                                       "tcp://host:port") from None


def _dask(specs, client, fn, limit: int | None):
    """Runs on a Dask cluster through ``client`` (closed at the end): each task is one run, the largest first;
    at most ``limit`` runs at a time when given."""
    from distributed import as_completed

    todo = iter(specs)
    futures = {}
    done = as_completed(loop=client.loop)

    def submit() -> None:
        spec = next(todo, None)
        if spec is not None:
            key = "smores-" + spec.run_id.replace("/", "-") + "-" + os.urandom(4).hex()
            fut = client.submit(fn, spec, pure=False, key=key, priority=spec.n or 0)
            futures[fut] = spec
            done.add(fut)

    try:
        for _ in range(len(specs) if limit is None else min(limit, len(specs))):
            submit()
        for fut in done:
            spec = futures.pop(fut)
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker (KilledWorker), a cancelled task
                outcome = _lost(spec, f"{type(exc).__name__}: {_one_line(exc)}")
            fut.release()
            submit()
            yield spec, outcome
    finally:
        client.close()


# --------------------------------------------------------------------------- the results folder

def _finished(out_dir: Path, spec: RunSpec, retry_failed: bool):
    """The row of ``spec``'s finished run in ``out_dir``, or None when it must run."""
    try:
        doc = json.loads((out_dir / spec.run_id / _ROW).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("spec") != spec.key():
        return None
    row = doc.get("row")
    if not isinstance(row, dict) or list(row) != list(COLUMNS):
        return None
    if retry_failed and not row.get("success"):
        return None
    return row


def _write(path: Path, data) -> None:
    with open(path, "wb") as fh:
        fh.write(data if isinstance(data, bytes) else data.encode("utf-8"))
        fh.flush()
        os.fsync(fh.fileno())


def _store(out_dir: Path, spec: RunSpec, outcome: dict) -> None:
    """Write a run's folder whole: a hidden temporary folder, ``row.json`` last, renamed into place."""
    final = out_dir / spec.run_id
    final.parent.mkdir(parents=True, exist_ok=True)
    for stale in final.parent.glob(f".{final.name}.*.tmp"):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        for name, data in outcome["files"].items():
            _write(tmp / name, data)
        doc = {"format": "smores.run/1", "spec": spec.key(), "row": outcome["row"]}
        _write(tmp / _ROW, dumps(doc))
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _writable(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out_dir, prefix=".smores-probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise InputError(f"cannot write the results folder: {exc.strerror or exc}", file=str(out_dir),
                         field="--output", expected="a writable folder") from None


def run_batch(experiment, out_dir, *, jobs: int | None = None, scheduler: str | None = None, retry_failed: bool = False,
              progress=None, fn=execute_run) -> BatchResult:
    """Run an experiment's unfinished runs; write their folders, ``results.csv`` and ``summary.md``.

    Parameters
    ----------
    experiment : Experiment
        From :func:`smores_cli.io.experiment_file.load_experiment`.
    out_dir : str or Path
        The results folder.
    jobs : int, optional
        Worker processes of the local pool (default 1: in this process); with
        ``scheduler``, the most runs on the cluster at a time (default: all).
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:port``): run there instead.
    retry_failed : bool
        Also run again the runs that finished failed.
    progress : callable, optional
        ``progress(done, total)`` at the start and after each run executed now.
    fn : callable
        What runs one spec (tests replace it).

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        The results folder cannot be written, the scheduler cannot be reached.
    Interrupted
        On Ctrl-C; the finished runs keep their folders, no ``results.csv`` is written.
    """
    out = Path(out_dir)
    specs = list(experiment.runs)
    rows = {s.run_id: _finished(out, s, retry_failed) for s in specs}
    pending = [s for s in specs if rows[s.run_id] is None]
    skipped = len(specs) - len(pending)
    order = sorted(pending, key=lambda s: -(s.n or 0))  # the largest first: the pool's tail is short
    client = _connect(scheduler) if scheduler is not None else None
    try:
        _writable(out)
    except InputError:
        if client is not None:
            client.close()
        raise
    if client is not None:
        engine = _dask(order, client, fn, jobs)
    elif (jobs or 1) > 1 and len(order) > 1:
        engine = _pool(order, jobs, fn)
    else:
        engine = _in_process(order, fn)
    done = 0
    if progress is not None and order:
        progress(0, len(order))
    try:
        for spec, outcome in engine:
            try:
                _store(out, spec, outcome)
            except OSError as exc:
                raise InputError(f"cannot write the run's folder: {exc.strerror or exc}",
                                 file=str(out / spec.run_id), field="--output", expected="a writable folder") \
                    from None
            rows[spec.run_id] = outcome["row"]
            done += 1
            if progress is not None:
                progress(done, len(order))
    except KeyboardInterrupt:
        raise Interrupted(skipped + done, len(specs)) from None
    finally:
        close = getattr(engine, "close", None)
        if close is not None:
            close()
        if client is not None:
            client.close()
    ordered = tuple(rows[s.run_id] for s in specs)
    csv_path, summary_path = out / "results.csv", out / "summary.md"
    try:
        write_text(results_csv(ordered), str(csv_path))
        write_text(summary_markdown(experiment.name, ordered), str(summary_path))
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror or exc}", file=str(csv_path), field="--output",
                         expected="a writable folder") from None
    return BatchResult(rows=ordered, ran=done, skipped=skipped, failed=tuple(r for r in ordered if not r["success"]),
                       csv_path=csv_path, summary_path=summary_path)

