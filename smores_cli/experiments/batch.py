"""``smores batch``'s engine: an experiment's runs on a local process pool or a Dask cluster (the imperative shell).

Each run (:class:`~smores_cli.experiments.experiment.RunSpec`) is executed on
a worker by the function :func:`run_batch` is given (the use case
:func:`smores_cli.experiment_runs.execute_run`: build the instance, plan it
with timing, perhaps simulate it with an MCAP log).  The worker writes
nothing; it returns the row and the files of the run, and only the client
writes, into ``<results>/<run id>/``:

``topology.yaml``, ``poses.yaml``
    The instance, so the run can be redone with plain ``smores plan``.
``plan.json``, ``report.json``, ``run.mcap``
    The plan; for simulations the report and the log.
``run.log``
    How to redo the run, where it ran, how it ended (with a traceback for an
    unexpected error).
``row.json``
    The run's identity (:meth:`~smores_cli.experiments.experiment.RunSpec.key`) and its
    ``results.csv`` row, written last.

A run's folder is written whole in a hidden temporary folder and renamed into
place, so a run counts as finished exactly when its ``row.json`` exists:
rerunning a batch skips those whose ``row.json`` matches the spec (resume),
and redoes the others.  Every exception of a run becomes a failed row (its
type and one-line message); a worker process that dies is a failed row too.
``results.csv`` (rows in the experiment's order) and ``summary.md`` are
written atomically once every run has its row; a batch with runs to do
removes those of an earlier batch first, so that a batch that fails
midway leaves whole run folders and no table that disagrees with them.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import socket
import sys
import tempfile
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from smores_cli.core import InputError, Kinematics, SmoresError
from smores_cli.io import dumps, write_text

from .experiment import RunSpec
from .results import COLUMNS, failed_row, results_csv, summary_markdown

__all__ = ["MAX_JOBS", "BatchResult", "Interrupted", "lost_run", "one_line", "redo_commands", "run_batch", "run_log"]

MAX_JOBS = 256
"""Worker processes of the local pool (``--jobs`` without ``--scheduler``): each is a Python with numpy and scipy
(about 100 MB), so ``-j 100000`` of a large experiment would start as many processes as it has runs."""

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

def one_line(exc: BaseException) -> str:
    """An exception as one line of text (a :class:`SmoresError` as the CLI would print it)."""
    text = exc.one_line() if isinstance(exc, SmoresError) else (str(exc) or type(exc).__name__)
    return " ".join(text.split())


def redo_commands(spec: RunSpec) -> list:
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


def run_log(spec: RunSpec, row: dict, detail: str | None) -> str:
    """The text of a run's ``run.log``: how to redo it, where it ran, how it ended, then ``detail`` (a traceback)."""
    lines = [f"smores batch: run {spec.run_id} of experiment {spec.experiment}",
             f"worker: {socket.gethostname()} pid {os.getpid()}",
             "redo it in this folder with:", *("  " + c for c in redo_commands(spec))]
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


def lost_run(spec: RunSpec, message: str) -> dict:
    """The outcome of a run whose worker was lost: a ``WorkerLost`` row and its ``run.log``."""
    row = failed_row(spec, "WorkerLost", message)
    return {"row": row, "files": {"run.log": run_log(spec, row, None)}}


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
        except Exception:  # noqa: BLE001, S110 - best effort while stopping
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
                            outcome = lost_run(spec, "the worker process running it died (killed, out of memory "
                                                  "or a crash in native code)")
                        else:
                            (isolate if fut in running else todo).append(spec)
                            continue
                    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
                        outcome = lost_run(spec, f"{type(exc).__name__}: {one_line(exc)}")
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
        from distributed.comm import get_address_host_port
    except ImportError:
        raise InputError("--scheduler needs dask.distributed, which is not installed", field="--scheduler",
                         expected="pip install 'smores[cluster]'") from None
    expected = "the address of a running dask scheduler, tcp://host:port"
    try:  # before a Client: one that fails on the address waits 20 s at exit to close, printing a traceback
        _, port = get_address_host_port(address)
    except ValueError as exc:
        raise InputError(f"{address!r} is not a scheduler address: {one_line(exc)}", field="--scheduler",
                         expected=expected) from None
    if not 1 <= port <= 65535:
        raise InputError(f"{address!r} is not a scheduler address: port {port} is not in 1..65535",
                         field="--scheduler", expected=expected)
    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {one_line(exc)}",
                         field="--scheduler", expected=expected) from None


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
                outcome = lost_run(spec, f"{type(exc).__name__}: {one_line(exc)}")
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
        with tempfile.NamedTemporaryFile(dir=out_dir, prefix=".smores-probe-", delete=True):
            pass
    except OSError as exc:
        raise InputError(f"cannot write the results folder: {exc.strerror or exc}", file=str(out_dir),
                         field="--output", expected="a writable folder") from None


def run_batch(experiment, out_dir, *, jobs: int | None = None, scheduler: str | None = None, retry_failed: bool = False,
              progress=None, fn) -> BatchResult:
    """Run an experiment's unfinished runs; write their folders, ``results.csv`` and ``summary.md``.

    Parameters
    ----------
    experiment : Experiment
        From :func:`smores_cli.experiments.experiment_file.load_experiment`.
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
        What runs one spec on a worker: ``fn(spec) -> {"row": dict, "files": dict}``
        (:func:`smores_cli.experiment_runs.execute_run`), never raising; a
        module-level function, so that it pickles for the pool and Dask.

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        The results folder cannot be written, the scheduler cannot be reached, ``jobs`` is more than
        :data:`MAX_JOBS` local processes.
    Interrupted
        On Ctrl-C; the finished runs keep their folders, no ``results.csv`` is written.
    """
    if scheduler is None and jobs is not None and jobs > MAX_JOBS:
        raise InputError(f"{jobs} worker processes on this machine", field="--jobs",
                         expected=f"at most {MAX_JOBS} (docs/formats.md, Limits), or --scheduler for a cluster")
    out = Path(out_dir)
    specs = list(experiment.runs)
    rows = {s.run_id: _finished(out, s, retry_failed) for s in specs}
    pending = [s for s in specs if rows[s.run_id] is None]
    skipped = len(specs) - len(pending)
    order = sorted(pending, key=lambda s: -(s.n or 0))  # the largest first: the pool's tail is short
    client = _connect(scheduler) if scheduler is not None else None
    try:
        _writable(out)
        if pending:  # results.csv and summary.md hold every run or are not there: the old ones go until then
            for stale in (out / "results.csv", out / "summary.md"):
                stale.unlink(missing_ok=True)
    except (InputError, OSError) as exc:
        if client is not None:
            client.close()
        if isinstance(exc, InputError):
            raise
        raise InputError(f"cannot replace the results: {exc.strerror or exc}", file=str(out), field="--output",
                         expected="a writable folder") from None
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

