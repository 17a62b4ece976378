"""Figures of a run log (``smores plot``): module paths, pose adjustment, assembly timeline.

Drawn on matplotlib's Agg canvas (``FigureCanvasAgg``: no display, no pyplot
state, whatever the session's default backend) and written
atomically (temporary file + rename).  The kinds follow the paper's figures
(Liu, Lin, Kim, Yim 2022):

``paths``
    Fig. 9/14/17: every module's x-y path; start circle, end footprint
    (a square of the module width turned to the final heading, with a tick
    towards the TOP face); helpers dashed.
``alignment``
    Fig. 12: the controlled offset (y' for TOP/BOTTOM docking, x' for
    LEFT/RIGHT) and theta' against time during pose adjustment, time counted
    from the start of each adjustment (a retry starts again at 0) so the
    modules' adjustments, minutes apart in the run, overlay.
``timeline``
    A Gantt chart of the assembly actions from the ``report.json``
    attachment (or, without one, from the events, ``/smores/events``): travel
    (start -> aligned), approach and dock (aligned -> docked), failures red.

With more than :data:`LABEL_LIMIT` modules, per-module labels are left out.
"""

from __future__ import annotations

import itertools
import math
import os
import tempfile
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from smores_cli.core import InputError, id_key

from .joint_plots import joint_figure
from .output import special_file
from .runlog import Run

__all__ = ["FAIL_COLOR", "FONT_SIZE", "KINDS", "LABEL_LIMIT", "RESULT_KINDS", "counted", "plot_run", "save_png"]

KINDS = ("paths", "alignment", "timeline", "joints")
RESULT_KINDS = ("scaling", "makespan")
"""Figures of a ``results.csv`` of ``smores batch`` (:func:`smores_cli.io.result_plots.plot_results`)."""
LABEL_LIMIT = 30
"""Most modules a figure labels one by one."""

_DPI = 150
_HELPER_COLOR = "#555555"
_TRAVEL_COLOR = "#9ecae1"
_DOCK_COLOR = "#2b7bba"
FAIL_COLOR = "#d62728"
_OPEN_COLOR = "#bdbdbd"
FONT_SIZE = 9


# --------------------------------------------------------------------------- shared

def _colors(n: int) -> list:
    """n distinguishable colours (tab10, then tab20, then a sampled hsv wheel)."""
    if n <= 10:
        return [matplotlib.colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [matplotlib.colormaps["tab20"](i) for i in range(n)]
    return [matplotlib.colormaps["hsv"](i / n) for i in range(n)]


def counted(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _run_name(run: Run) -> str | None:
    for name in ("report.json", "plan.json"):
        doc = run.attachments.get(name)
        if isinstance(doc, dict) and isinstance(doc.get("name"), str):
            return doc["name"]
    return None


def _title(what: str, run: Run) -> str:
    name = _run_name(run)
    return f"{what}: {name}" if name else what


def _nothing(what: str) -> InputError:
    return InputError(f"nothing to plot: the log has no {what}", expected="a log written by smores simulate --log")


def _episodes(t: np.ndarray) -> list:
    """Slices of ``t`` between jumps of more than 10 median steps (each retry starts an episode)."""
    if len(t) < 3:
        return [slice(0, len(t))]
    dt = np.diff(t)
    cuts = [0, *(np.nonzero(dt > 10 * max(float(np.median(dt)), 1e-9))[0] + 1), len(t)]
    return [slice(a, b) for a, b in itertools.pairwise(cuts)]


# --------------------------------------------------------------------------- paths

def _footprint(x: float, y: float, theta: float, w: float) -> np.ndarray:
    """Corners (4, 2) of a module's w x w square at (x, y) turned by theta; m."""
    c, s = math.cos(theta), math.sin(theta)
    half = w / 2
    local = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def _draw_path(ax, module, a: np.ndarray, color, helper: bool, w: float, label: bool) -> None:
    style = "--" if helper else "-"
    ax.plot(a[:, 1], a[:, 2], style, color=color, lw=1.3, zorder=2)
    ax.plot(a[0, 1], a[0, 2], "o", ms=5, mfc="white", mec=color, mew=1.4, zorder=3)
    x, y, theta = a[-1, 1:4]
    ax.add_patch(Polygon(_footprint(x, y, theta, w), closed=True, fc=color, ec="black", lw=0.6, alpha=0.55,
                         zorder=3))
    ax.plot([x, x + 0.5 * w * math.cos(theta)], [y, y + 0.5 * w * math.sin(theta)], color="black", lw=0.8,
            zorder=4)
    if label:
        ax.annotate(str(module), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=FONT_SIZE,
                    color="black", zorder=5)


def _paths(run: Run) -> Figure:
    ids = [m for m, a in run.poses.items() if len(a)]
    if not ids:
        raise _nothing("/modules/<id>/pose messages")
    modules = [m for m in ids if m not in run.helpers]
    colors = dict(zip(modules, _colors(len(modules))))
    label = len(ids) <= LABEL_LIMIT
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot()
    for m in ids:
        helper = m in run.helpers
        _draw_path(ax, m, run.poses[m], _HELPER_COLOR if helper else colors[m], helper, run.module_width, label)
    handles = [Line2D([], [], color="0.3", lw=1.3, label="module path"),
               Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", label="start"),
               Line2D([], [], ls="", marker="s", mfc="0.6", mec="black", ms=8, label="end (footprint)")]
    if any(m in run.helpers for m in ids):
        handles.insert(1, Line2D([], [], color=_HELPER_COLOR, ls="--", lw=1.3, label="helper path"))
    ax.legend(handles=handles, loc="best", fontsize=FONT_SIZE, framealpha=0.85)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.06)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    helpers = len(ids) - len(modules)
    counts = counted(len(modules), "module") + (f", {counted(helpers, 'helper')}" if helpers else "")
    ax.set_title(_title(f"Module paths ({counts})", run))
    return fig


# --------------------------------------------------------------------------- alignment

_PRIME = {"x": "x\u2032", "y": "y\u2032"}


def _alignment(run: Run) -> Figure:
    ids = [m for m, a in run.alignment.items() if len(a)]
    if not ids:
        raise _nothing("/modules/<id>/alignment messages")
    axes = {m: run.alignment_axis.get(m, "y") for m in ids}
    mixed = len(set(axes.values())) > 1
    label = len(ids) <= LABEL_LIMIT
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_offset, ax_theta = fig.subplots(2, 1, sharex=True)
    for m, color in zip(ids, _colors(len(ids))):
        a = run.alignment[m]
        column = 2 if axes[m] == "y" else 1
        name = f"{m} ({_PRIME[axes[m]]})" if mixed else str(m)
        for k, part in enumerate(_episodes(a[:, 0])):
            t = a[part, 0] - a[part, 0][0]
            style = {"color": color, "lw": 1.2, "marker": "o" if len(t) < 30 else None, "ms": 2.5}  # dots if short
            ax_offset.plot(t, a[part, column], label=name if label and k == 0 else None, **style)
            ax_theta.plot(t, a[part, 3], **style)
    which = " or ".join(sorted({_PRIME[a] for a in axes.values()}, reverse=True))
    for ax in (ax_offset, ax_theta):
        ax.axhline(0.0, color="0.4", lw=0.7, zorder=0)
        ax.grid(True, lw=0.4, alpha=0.5)
    ax_offset.set_ylabel(f"{which} (m)")
    ax_theta.set_ylabel("\u03b8\u2032 (rad)")
    ax_theta.set_xlabel("time since the pose adjustment began (s)")
    ax_offset.set_title(f"controlled offset {which} in the goal frame")
    ax_theta.set_title("heading error \u03b8\u2032")
    if label:
        fig.legend(loc="outside right upper", title="module", fontsize=FONT_SIZE, title_fontsize=FONT_SIZE,
                   ncols=1 if len(ids) <= 15 else 2)
    fig.suptitle(_title(f"Pose adjustment before docking ({counted(len(ids), 'module')})", run))
    return fig


# --------------------------------------------------------------------------- timeline

def _time_or_none(value, where: str):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"report.json: {where} is {value!r}, not a time", expected="seconds or null")
    return float(value)


def _report_actions(run: Run) -> list | None:
    """Actions of the ``report.json`` attachment, or None when there is none; ``start`` is None for an action
    that never started (the run stopped first: ``--max-time``, a failure, Ctrl-C)."""
    report = run.attachments.get("report.json")
    if not isinstance(report, dict) or not isinstance(report.get("actions"), list):
        return None
    out = []
    for i, a in enumerate(report["actions"]):
        if not isinstance(a, dict) or "module" not in a:
            raise InputError(f"report.json: actions[{i}] has no module",
                             expected='{"module", "to", "helper", "start", "aligned", "docked", "outcome", "retries"}')
        out.append({"module": a["module"], "to": a.get("to"), "helper": a.get("helper"),
                    "start": _time_or_none(a.get("start"), f"actions[{i}].start"),
                    "aligned": _time_or_none(a.get("aligned"), f"actions[{i}].aligned"),
                    "docked": _time_or_none(a.get("docked"), f"actions[{i}].docked"),
                    "outcome": a.get("outcome") or ("docked" if a.get("docked") is not None else "failed"),
                    "retries": int(a.get("retries") or 0), "end": None})
    return out


def _event_actions(run: Run) -> list:
    """Actions rebuilt from ``start``/``aligned``/``docked``/``failure`` events."""
    out, current = [], {}
    for e in run.events:
        m, kind = e["module"], e["kind"]
        if m is None or kind not in ("start", "aligned", "docked", "failure"):
            continue
        if kind == "start":
            current[m] = {"module": m, "to": None, "helper": None, "start": e["t"], "aligned": None,
                          "docked": None, "outcome": "running", "retries": 0, "end": None}
            out.append(current[m])
            continue
        action = current.get(m)
        if action is None or action["outcome"] != "running":
            continue
        if kind == "aligned":
            action["aligned"] = e["t"]
        elif kind == "docked":
            action.update(docked=e["t"], outcome="docked")
        else:
            action.update(outcome="failed", end=e["t"])
    return out


def _run_end(run: Run, actions: list) -> float:
    # the log's last message time when its summary says (so the poses need not be read), else the last poses'
    times = [run.end] if run.end is not None else [a[-1, 0] for a in run.poses.values() if len(a)]
    times += [e["t"] for e in run.events]
    times += [a[k] for a in actions for k in ("start", "aligned", "docked", "end") if a[k] is not None]
    return max(times, default=0.0)


def _failure_time(run: Run, action: dict, run_end: float) -> float:
    """When an unfinished action stopped: its failure event, else the module's last pose, else the run's end."""
    if action["end"] is not None:
        return action["end"]
    after = action["aligned"] if action["aligned"] is not None else action["start"]
    for e in run.events:
        if e["kind"] == "failure" and e["module"] == action["module"] and e["t"] >= after:
            return e["t"]
    poses = run.poses.get(action["module"])
    if poses is not None and len(poses) and poses[-1, 0] > after:
        return float(poses[-1, 0])
    return run_end


def _segments(run: Run, action: dict, run_end: float) -> list:
    """``(start, end, colour)`` bars of one action."""
    start, aligned, docked = action["start"], action["aligned"], action["docked"]
    if action["outcome"] == "docked" and docked is not None:
        return [(start, aligned, _TRAVEL_COLOR), (aligned, docked, _DOCK_COLOR)] if aligned is not None \
            else [(start, docked, _DOCK_COLOR)]
    end = _failure_time(run, action, run_end)
    bad = FAIL_COLOR if action["outcome"] == "failed" else _OPEN_COLOR
    if aligned is None:
        return [(start, end, bad)]
    return [(start, aligned, _TRAVEL_COLOR), (aligned, max(end, aligned), bad)]


def _row_label(module, actions: list) -> str:
    a = actions[-1]
    text = str(module) if a["to"] is None else f"{module} \u2192 {a['to']}"
    return text + (f" (via {a['helper']})" if a["helper"] is not None else "")


def _timeline(run: Run) -> Figure:
    actions = _report_actions(run)
    if actions is None:
        actions = _event_actions(run)
    if not actions:
        raise _nothing("report.json attachment and no start/aligned/docked/failure events")
    rows: dict = {}
    for a in sorted(actions, key=lambda a: (a["start"] is None, a["start"] or 0.0, id_key(a["module"]))):
        rows.setdefault(a["module"], []).append(a)
    run_end = _run_end(run, actions)
    span = max(run_end - min((a["start"] for a in actions if a["start"] is not None), default=0.0), 1e-6)
    waiting = sum(a["start"] is None for a in actions)
    label = len(rows) <= LABEL_LIMIT
    height = 0.32 * len(rows) + 1.8 if label else 8.0
    fig = Figure(figsize=(10, max(3.2, height)), layout="constrained")
    ax = fig.add_subplot()
    for row, (module, row_actions) in enumerate(rows.items()):
        for a in row_actions:
            if a["start"] is None:
                if label:
                    ax.annotate("not started", (0.0, row), xycoords=("axes fraction", "data"), xytext=(4, 0),
                                textcoords="offset points", va="center", fontsize=FONT_SIZE - 1, color="0.25")
                continue
            bars = [(s, max(e - s, span * 0.004), c) for s, e, c in _segments(run, a, run_end)]
            for s, width, c in bars:
                ax.broken_barh([(s, width)], (row - 0.38, 0.76), facecolors=c, edgecolor="none")
            notes = ([f"{a['retries']} retr{'y' if a['retries'] == 1 else 'ies'}"] if a["retries"] else []) + \
                (["failed"] if a["outcome"] == "failed" else []) + (["unfinished"] if a["outcome"] not in ("docked", "failed") else [])
            if notes and label:
                end = bars[-1][0] + bars[-1][1]
                ax.annotate(", ".join(notes), (end, row), xytext=(4, 0), textcoords="offset points", va="center",
                            fontsize=FONT_SIZE - 1, color=FAIL_COLOR if a["outcome"] == "failed" else "0.25")
    ax.set_ylim(len(rows) - 0.5, -0.5)
    if label:
        ax.set_yticks(range(len(rows)), [_row_label(m, acts) for m, acts in rows.items()], fontsize=FONT_SIZE)
    else:
        ax.set_yticks([])
    ax.set_ylabel("module" if label else f"{len(rows)} modules")
    ax.set_xlabel("time (s)")
    ax.grid(True, axis="x", lw=0.4, alpha=0.5)
    ax.set_axisbelow(True)
    ax.margins(x=0.08 if label else 0.02)
    handles = [Patch(color=_TRAVEL_COLOR, label="travel (start \u2192 aligned)"),
               Patch(color=_DOCK_COLOR, label="approach and dock (aligned \u2192 docked)"),
               Patch(color=FAIL_COLOR, label="failed")][: 3 if any(a["outcome"] == "failed" for a in actions) else 2]
    if any(a["outcome"] not in ("docked", "failed") and a["start"] is not None for a in actions):
        handles.append(Patch(color=_OPEN_COLOR, label="unfinished"))
    if waiting == len(actions):  # nothing started: the run's span, from 0
        ax.set_xlim(0.0, max(run_end, 1.0))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=FONT_SIZE, frameon=False)
    failed = sum(a["outcome"] == "failed" for a in actions)
    later = f", {waiting} not started" if waiting else ""
    ax.set_title(_title(f"Assembly timeline ({counted(len(actions), 'action')}, {failed} failed{later})", run))
    return fig


# --------------------------------------------------------------------------- output

_DRAW = {"paths": _paths, "alignment": _alignment, "timeline": _timeline, "joints": joint_figure}


def save_png(fig: Figure, out_path) -> None:
    """Write ``fig`` to ``out_path`` atomically (a device as it is); the format comes from the suffix (default
    PNG)."""
    path = Path(out_path)
    canvas = FigureCanvasAgg(fig)
    fmt = path.suffix[1:].lower() or "png"
    if fmt not in canvas.get_supported_filetypes():
        raise InputError(f"cannot write .{fmt} images", file=str(path), expected="a .png, .pdf or .svg file name")
    if special_file(path):  # /dev/null, /dev/stdout: written as they are
        with open(path, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=_DPI)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=_DPI)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plot_run(run: Run, kind: str, out_path) -> None:
    """Draw one figure of a run and write it to ``out_path``.

    Parameters
    ----------
    run : Run
        A log read by :func:`smores_cli.io.runlog.read_run`.
    kind : {"paths", "alignment", "timeline"}
        Which figure (see the module docstring).
    out_path : str or Path
        Image file; its suffix picks the format (``.png``, ``.pdf``, ``.svg``; PNG without one).

    Raises
    ------
    InputError
        For an unknown kind or image format, or when the log lacks what the kind draws.
    """
    draw = _DRAW.get(kind)
    if draw is None:
        raise InputError(f"unknown plot kind {kind!r}", field="--kind", expected=", ".join(KINDS))
    with matplotlib.rc_context({"font.size": FONT_SIZE + 1, "axes.titlesize": FONT_SIZE + 2}):
        fig = draw(run)
        save_png(fig, out_path)
