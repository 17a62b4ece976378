"""The results of batch experiments as data: rows, ``results.csv`` and its summary (pure).

One row per run (:data:`COLUMNS`), made by :func:`make_row` from a
:class:`~smores_cli.experiments.experiment.RunSpec` and what the run
measured; :func:`results_csv` and :func:`parse_results_csv` write and read
the table (``smores plot results.csv`` reads it back), and
:func:`summary_markdown` condenses it to ``summary.md``.  Nothing here
touches files, processes or clocks.
"""

from __future__ import annotations

import csv
import io
import math
import statistics

from smores_cli.core import InputError

from .experiment import RunSpec

__all__ = [
    "COLUMNS",
    "TIMING_COLUMNS",
    "failed_row",
    "make_row",
    "parse_results_csv",
    "results_csv",
    "summary_markdown",
]

COLUMNS = ("run_id", "instance", "n", "helpers", "poses", "seed", "mode", "run", "pose_noise", "heading_noise",
           "success", "groups", "actions", "planned_makespan", "makespan", "docked", "retries",
           "planning_time", "wall_time", "realtime_factor", "error", "message")
"""The columns of ``results.csv``, one row per run:

``run_id``
    The run's folder under the results folder.
``instance``, ``n``, ``helpers``
    The instance's name, its number of modules and of helping modules.
``poses``
    ``file`` (the instance's poses file) or ``generated``.
``seed``
    Seed of the generated instance (topology and/or poses) and of the simulation's noise.
``mode``
    ``paper``, ``pipelined`` or ``unrouted`` (Algorithm 2's groups only).
``run``
    ``plan`` or ``simulate``.
``pose_noise``, ``heading_noise``
    Standard deviation of the motion-capture noise, m and rad (0 for plan runs).
``success``
    ``true`` when the plan was made and, for a simulation, the assembly equals the target.
``groups``, ``actions``
    Algorithm 2's groups and docking actions.
``planned_makespan``
    The routed plan's makespan, s (empty when unrouted).
``makespan``
    The run's makespan, s: simulated for simulate runs, planned for plan runs.
``docked``, ``retries``
    Simulation: actions docked, dock retries.
``planning_time``
    Seconds of planning (validate to route and check), wall clock of the worker.
``wall_time``
    Seconds of the whole run on its worker (instance, planning, simulation, documents).
``realtime_factor``
    Simulated seconds per wall second.
``error``, ``message``
    The error's type (e.g. ``PlanningError``) and its one-line message; for a
    simulation that ran, its report's message.
"""
TIMING_COLUMNS = ("planning_time", "wall_time", "realtime_factor")
"""Columns that measure the machine, not the result: they differ from run to run."""

_INTS = {"n", "helpers", "seed", "groups", "actions", "docked", "retries"}
_FLOATS = {"pose_noise", "heading_noise", "planned_makespan", "makespan", "planning_time", "wall_time",
           "realtime_factor"}


def make_row(spec: RunSpec, measured: dict) -> dict:
    """The ``results.csv`` row of a run: the spec's columns and what the run ``measured``.

    ``measured`` has any of the result columns of :data:`COLUMNS` (``n``,
    ``helpers``, ``success``, ``groups``, ..., ``message``); the rest are empty
    (``None``).  Values are JSON types.
    """
    row = dict.fromkeys(COLUMNS)
    row.update({"run_id": spec.run_id, "instance": spec.instance, "n": spec.n, "poses": spec.poses_kind,
                "seed": spec.seed, "mode": spec.mode, "run": spec.run, "pose_noise": spec.pose_noise,
                "heading_noise": spec.heading_noise, "success": False})
    row.update({k: v for k, v in measured.items() if k in row and k not in ("run_id", "instance", "seed", "mode",
                                                                             "run", "poses")})
    row["success"] = bool(row["success"])
    return row


def failed_row(spec: RunSpec, error: str, message: str, measured: dict | None = None) -> dict:
    """The row of a run that failed with ``error`` (a type name) and a one-line ``message``."""
    return make_row(spec, {**(measured or {}), "success": False, "error": error,
                           "message": " ".join(str(message).split())})


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(round(value, 6)) if math.isfinite(value) else ""
    return str(value)


def results_csv(rows) -> str:
    """``results.csv`` text: a header of :data:`COLUMNS`, then one line per row (``\\n`` line ends)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in COLUMNS])
    return out.getvalue()


def _typed(column: str, value: str, file: str, line: int):
    if value == "":
        return None
    try:
        if column in _INTS:
            return int(value)
        if column in _FLOATS:
            return float(value)
    except ValueError:
        raise InputError(f"{value!r} is not a number", file=file, line=line, field=column,
                         expected="results.csv written by smores batch") from None
    if column == "success":
        if value.lower() not in ("true", "false"):
            raise InputError(f"{value!r} is not true or false", file=file, line=line, field=column,
                             expected="results.csv written by smores batch")
        return value.lower() == "true"
    return value


_NEVER_EMPTY = frozenset({"instance", "mode", "success"})
"""Columns every row of smores batch has a value in (``n`` is empty for a file instance that failed to load)."""


def parse_results_csv(text: str, file: str, required=("instance", "n", "mode", "success")) -> list:
    """Rows of a ``results.csv`` text, typed (int, float, bool, ``None`` for empty).

    Raises
    ------
    InputError
        When a ``required`` column is missing (or empty in a row, but ``n``), or a value is not of its column's type.
    """
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    for column in required:
        if column not in header:
            raise InputError(f"no column {column!r}" if header else "the file is empty", file=file, line=1,
                             expected="results.csv written by smores batch")
    rows = []
    for row in reader:
        typed = {k: _typed(k, v or "", file, reader.line_num) for k, v in row.items() if k is not None}
        for column in _NEVER_EMPTY & set(required):
            if typed.get(column) is None:
                raise InputError("the value is empty", file=file, line=reader.line_num, field=column,
                                 expected="results.csv written by smores batch (a value in every row)")
        rows.append(typed)
    return rows


# --------------------------------------------------------------------------- summary

def _median(values) -> str:
    values = [v for v in values if v is not None]
    return f"{statistics.median(values):.1f}" if values else "-"


def _median_time(values) -> str:
    values = [v for v in values if v is not None]
    return f"{statistics.median(values):.3g}" if values else "-"


def _noise(row) -> str:
    pose, heading = row.get("pose_noise") or 0.0, row.get("heading_noise") or 0.0
    return "none" if not pose and not heading else f"{pose * 1000:g} mm, {heading:g} rad"


def summary_markdown(name: str, rows) -> str:
    """The Markdown summary of a batch: one line per instance, size, noise level and mode, then the failures.

    Each line counts the runs and successes and gives the median makespan
    (successful runs; simulated for simulations), planned makespan, planning
    time and wall time, seconds.
    """
    rows = list(rows)
    simulated = any(r.get("run") == "simulate" for r in rows)
    groups: dict = {}
    for r in rows:
        key = (r["instance"], r.get("n"), _noise(r) if simulated else "", r["mode"])
        groups.setdefault(key, []).append(r)
    ok = sum(bool(r["success"]) for r in rows)
    lines = [f"# {name}", "", f"{len(rows)} runs, {ok} succeeded, {len(rows) - ok} failed.", ""]
    head = ["instance", "modules", *(["noise"] if simulated else []), "mode", "runs", "succeeded",
            "median makespan s", "median planned makespan s", "median planning s", "median wall s"]
    lines += ["| " + " | ".join(head) + " |",
              "|" + "|".join("---" if h in ("instance", "noise", "mode") else "---:" for h in head) + "|"]
    for (instance, n, noise, mode), rs in groups.items():
        good = [r for r in rs if r["success"]]
        cells = [instance, "-" if n is None else str(n), *([noise] if simulated else []), mode, str(len(rs)),
                 str(len(good)), _median(r.get("makespan") for r in good),
                 _median(r.get("planned_makespan") for r in good),
                 _median_time(r.get("planning_time") for r in good), _median_time(r.get("wall_time") for r in rs)]
        lines.append("| " + " | ".join(cells) + " |")
    failed = [r for r in rows if not r["success"]]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- `{r['run_id']}`: " + ": ".join(x for x in (r.get("error"), r.get("message")) if x)
                  for r in failed]
    return "\n".join(lines) + "\n"
