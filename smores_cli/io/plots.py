"""Figures of a run log (``smores plot``): module paths, pose adjustment, assembly timeline.

Drawn on matplotlib's Agg canvas (``FigureCanvasAgg``: no display, no pyplot
state, whatever the session's default backend) and written
atomically (temporary file + rename).  The kinds follow the paper's figures
(Liu, Lin, Kim, Yim 2022):

``paths``
    Fig. 9/14/17: every module's x-y path; start circle with the id beside
    it, end footprint (a square of the module width turned to the final
    heading, with a tick towards the TOP face) with the id in it; coloured
    by docking time (``report.json``, else the plan's schedule) with a colour
    bar; helpers dashed grey.  Every module is labelled, the font shrinking
    beyond :data:`LABEL_LIMIT` modules; the legend has four entries whatever
    the count.
``alignment``
    Fig. 12: x', y' and theta' (three rows: the offsets apart) of each
    module in its goal frame against time, in two columns: (a) pose
    adjustment (Sec. 5.3.2, Eq. 6; Fig. 12a) and (b) the approach until the
    connection is confirmed (Sec. 5.3.3; Fig. 12b), time counted from the
    start of each (a retry starts again at 0) so the modules' dockings,
    minutes apart in the run, overlay.  The samples are the control loop's
    (40 Hz).  A helper's alignment to the module it lifts is drawn dashed
    grey and named in the legend; the title counts modules and helpers
    apart.
``timeline``
    A Gantt chart of the assembly actions from the ``report.json``
    attachment (or, without one, from the events, ``/smores/events``): the
    join (each module's first leg onto the routing grid, Sec. 5.3.1, from
    the ``plan.json`` routes), travel (start -> aligned), approach and dock
    (aligned -> docked), failures red; then a row per helper with its
    pickup -> release spans (the ``pickup`` and ``release`` events), each
    marked with the module carried.

With more than :data:`LABEL_LIMIT` modules the alignment legend and the
timeline's row labels are left out (the alignment colours then follow the
docking time, with a colour bar).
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
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from smores_cli.core import InputError, id_key

from .joint_plots import joint_figure
from .output import special_file
from .runlog import Run

__all__ = ["FAIL_COLOR", "FONT_SIZE", "KINDS", "LABEL_LIMIT", "RESULT_KINDS", "counted", "draw_run", "plot_run", "save_png"]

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
_JOIN_COLOR = "#a1d99b"
_CARRY_COLOR = "#756bb1"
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


# --------------------------------------------------------------------------- colour by docking time

def _docked_in(doc, key: str) -> dict:
    """``module -> docked`` (s) of the entries of ``doc[key]`` that have a docking time."""
    items = doc.get(key) if isinstance(doc, dict) else None
    if not isinstance(items, list):
        return {}
    return {i["module"]: float(i["docked"]) for i in items if isinstance(i, dict) and "module" in i
            and isinstance(i.get("docked"), (int, float)) and not isinstance(i.get("docked"), bool)}


def _dock_times(run: Run) -> tuple:
    """``(id -> docking time (s), what)``: measured (``report.json``), else planned (``plan.json``'s schedule),
    else ``({}, "")``; read from the attachments only (no messages)."""
    measured = _docked_in(run.attachments.get("report.json"), "actions")
    if measured:
        return measured, "docked at (s)"
    planned = _docked_in(run.attachments.get("plan.json"), "schedule")
    return (planned, "docked at, planned (s)") if planned else ({}, "")


def _time_colors(modules: list, times: dict):
    """Colours of ``modules`` by docking time (viridis; modules without one grey) and the mappable of the
    colour bar."""
    values = [times[m] for m in modules if m in times]
    norm = Normalize(min(values), max(max(values), min(values) + 1e-6))
    cmap = matplotlib.colormaps["viridis"]
    mappable = ScalarMappable(norm=norm, cmap=cmap)
    return {m: cmap(norm(times[m])) if m in times else _OPEN_COLOR for m in modules}, mappable


# --------------------------------------------------------------------------- paths

def _footprint(x: float, y: float, theta: float, w: float) -> np.ndarray:
    """Corners (4, 2) of a module's w x w square at (x, y) turned by theta; m."""
    c, s = math.cos(theta), math.sin(theta)
    half = w / 2
    local = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def _draw_path(ax, module, a: np.ndarray, color, helper: bool, w: float, size: float) -> None:
    """A path, its start circle numbered with the id, its end footprint with the id in it (``size`` pt)."""
    style = "--" if helper else "-"
    ax.plot(a[:, 1], a[:, 2], style, color=color, lw=(1.3 if size >= FONT_SIZE else 0.9) * (0.7 if helper else 1.0),
            alpha=0.7 if helper else 1.0, zorder=2)
    ax.plot(a[0, 1], a[0, 2], "o", ms=5 if size >= FONT_SIZE else 3.5, mfc="white", mec=color, mew=1.2, zorder=3)
    x, y, theta = a[-1, 1:4]
    if math.hypot(a[0, 1] - x, a[0, 2] - y) > w / 2:  # not one that stays put (the root)
        ax.annotate(str(module), (a[0, 1], a[0, 2]), xytext=(3, 3), textcoords="offset points",
                    fontsize=size * 0.85, color="0.2", zorder=5, gid="start-label")
    ax.add_patch(Polygon(_footprint(x, y, theta, w), closed=True, fc=color, ec="black", lw=0.6, alpha=0.55,
                         zorder=3))
    ax.plot([x, x + 0.5 * w * math.cos(theta)], [y, y + 0.5 * w * math.sin(theta)], color="black", lw=0.8,
            zorder=4)
    ax.text(x, y, str(module), ha="center", va="center", fontsize=size, color="black", zorder=5,
            gid="target-label", bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.6})


def _paths(run: Run) -> Figure:
    ids = [m for m, a in run.poses.items() if len(a)]
    if not ids:
        raise _nothing("/modules/<id>/pose messages")
    modules = [m for m in ids if m not in run.helpers]
    times, what = _dock_times(run)
    mappable = None
    if any(m in times for m in modules):
        colors, mappable = _time_colors(modules, times)
    else:
        colors = dict(zip(modules, _colors(len(modules))))
    size = FONT_SIZE if len(ids) <= LABEL_LIMIT else max(4.0, FONT_SIZE * math.sqrt(LABEL_LIMIT / len(ids)))
    fig = Figure(figsize=(8, 7) if len(ids) <= LABEL_LIMIT else (11, 9.5), layout="constrained")
    ax = fig.add_subplot()
    for m in ids:
        helper = m in run.helpers
        _draw_path(ax, m, run.poses[m], _HELPER_COLOR if helper else colors[m], helper, run.module_width, size)
    handles = [Line2D([], [], color="0.3", lw=1.3, label="module path"),
               Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", label="start (id beside it)"),
               Line2D([], [], ls="", marker="s", mfc="0.6", mec="black", ms=8, label="end footprint (id in it)")]
    if any(m in run.helpers for m in ids):
        handles.insert(1, Line2D([], [], color=_HELPER_COLOR, ls="--", lw=1.3, label="helper path"))
    if mappable is not None and any(m not in times for m in modules):
        handles.append(Patch(color=_OPEN_COLOR, label="not docked in the run (root, in place)"))
    ax.legend(handles=handles, loc="best", fontsize=FONT_SIZE, framealpha=0.85)
    if mappable is not None:
        fig.colorbar(mappable, ax=ax, label=what, shrink=0.8, pad=0.01)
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
_COLUMNS = (("adjust", "(a) pose adjustment (Sec. 5.3.2, Eq. 6)",
             "time since the pose adjustment began (s)"),
            ("approach", "(b) approach and dock (Sec. 5.3.3)", "time since the approach began (s)"))
_ROWS = (("x\u2032 (m)", 1), ("y\u2032 (m)", 2), ("\u03b8\u2032 (rad)", 3))


def _phase_episodes(t: np.ndarray, phase: np.ndarray) -> list:
    """``(phase, slice)`` of each stretch of one phase without a gap (:func:`_episodes`): each adjustment,
    each approach, each retry's."""
    cuts = [0, *(np.nonzero(phase[1:] != phase[:-1])[0] + 1), len(t)]
    out = []
    for a, b in itertools.pairwise(cuts):
        out += [(str(phase[a]), slice(a + part.start, a + part.stop)) for part in _episodes(t[a:b])]
    return out


def _lifted(run: Run) -> dict:
    """``helper -> [modules it lifts]`` from the ``report.json`` attachment (empty without one)."""
    out: dict = {}
    for a in _report_actions(run) or []:
        if a["helper"] is not None:
            out.setdefault(a["helper"], []).append(a["module"])
    return out


def _alignment(run: Run) -> Figure:
    ids = [m for m, a in run.alignment.items() if len(a)]
    if not ids:
        raise _nothing("/modules/<id>/alignment messages")
    modules = [m for m in ids if m not in run.helpers]
    helpers = [m for m in ids if m in run.helpers]
    label = len(ids) <= LABEL_LIMIT
    mappable = None
    times, what = _dock_times(run) if not label else ({}, "")
    if any(m in times for m in modules):
        colors, mappable = _time_colors(modules, times)
    else:
        colors = dict(zip(modules, _colors(len(modules))))
    colors.update({h: _HELPER_COLOR for h in helpers})
    phases = run.alignment_phase
    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axes = fig.subplots(3, 2, sharex="col", sharey="row")
    lifted = _lifted(run)
    drawn = set()
    for m in ids:
        a = run.alignment[m]
        phase = np.asarray(phases[m]) if m in phases else np.full(len(a), "adjust")
        helper = m in run.helpers
        name = f"helper {m}" + (f" (lifts {', '.join(map(str, lifted[m]))})" if lifted.get(m) else "") \
            if helper else str(m)
        for k, part in _phase_episodes(a[:, 0], phase):
            col = 0 if k == "adjust" else 1
            t = a[part, 0] - a[part, 0][0]
            style = {"color": colors[m], "lw": 0.9 if helper else 1.2, "ls": "--" if helper else "-",
                     "marker": "o" if len(t) < 30 else None, "ms": 2.5, "gid": "helper" if helper else "module"}
            first = label and m not in drawn  # one legend entry per module
            drawn.add(m)
            for row, (_, column) in enumerate(_ROWS):
                axes[row, col].plot(t, a[part, column], label=name if first and row == 0 else None, **style)
    for col, (_, title, xlabel) in enumerate(_COLUMNS):
        axes[0, col].set_title(title)
        axes[-1, col].set_xlabel(xlabel)
    for row, (ylabel, _) in enumerate(_ROWS):
        axes[row, 0].set_ylabel(ylabel)
    for ax in axes.flat:
        ax.axhline(0.0, color="0.4", lw=0.7, zorder=0)
        ax.grid(True, lw=0.4, alpha=0.5)
    if label:
        fig.legend(loc="outside right center", title="module", fontsize=FONT_SIZE, title_fontsize=FONT_SIZE,
                   ncols=1 if len(ids) <= 15 else 2)
    elif mappable is not None:
        fig.colorbar(mappable, ax=axes, label=what, shrink=0.6)
    controlled = sorted({_PRIME[run.alignment_axis.get(m, "y")] for m in modules}, reverse=True)
    note = f"; controlled: {' or '.join(controlled)} and \u03b8\u2032" if controlled else ""
    counts = counted(len(modules), "module") + (f", {counted(len(helpers), 'helper')} (dashed)" if helpers else "")
    fig.suptitle(_title("Pose adjustment and approach before docking", run) + f"\n{counts}{note}")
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


def _join_legs(run: Run) -> dict:
    """``id -> (start, end)`` of each entity's first leg onto the routing grid (Sec. 5.3.1; the clearance
    moves before it included), in run seconds; empty without a ``plan.json`` attachment with routes.

    The legs are the plan's: every entity's motion before the first action starts (the plan clock runs
    from 0 until then, held only by a reconfiguration's undocking, so the plan times are moved by the
    first ``start`` event's lateness when the log has one)."""
    plan = run.attachments.get("plan.json")
    if not isinstance(plan, dict) or not isinstance(plan.get("routes"), dict):
        return {}
    starts = [s["start"] for s in plan.get("schedule") or [] if isinstance(s, dict)
              and isinstance(s.get("start"), (int, float))]
    if not starts:
        return {}
    first = min(starts)
    measured = [e["t"] for e in run.events if e["kind"] == "start"]
    shift = min(measured) - first if measured else 0.0
    known = {str(m): m for m in run.ids}
    out = {}
    for text, rows in plan["routes"].items():
        try:
            r = np.asarray(rows, dtype=float).reshape(-1, 4)
        except (TypeError, ValueError):
            raise InputError(f"plan.json: routes[{text!r}] is not a list of [t, x, y, theta] rows") from None
        r = r[r[:, 0] <= first + 1e-9]
        moves = np.nonzero(np.any(np.abs(np.diff(r[:, 1:], axis=0)) > 1e-9, axis=1))[0]
        if len(moves):
            out[known.get(text, text)] = (float(r[moves[0], 0]) + shift, float(r[moves[-1] + 1, 0]) + shift)
    return out


def _carried(run: Run) -> dict:
    """``helper -> [(pickup, release, module)]`` from the ``pickup`` and ``release`` events (a pickup not
    released: until the run's end, ``release`` None)."""
    known = {str(m): m for m in run.ids}
    out: dict = {}
    for e in run.events:
        if e["kind"] not in ("pickup", "release") or e["module"] is None:
            continue
        words = e["message"].split()
        module = known.get(words[-1], words[-1]) if words else None
        spans = out.setdefault(e["module"], [])
        if e["kind"] == "pickup":
            spans.append([e["t"], None, module])
        elif spans and spans[-1][1] is None:
            spans[-1][1] = e["t"]
    return {h: [tuple(s) for s in spans] for h, spans in out.items()}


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
    joins, carried = _join_legs(run), _carried(run)
    helpers = sorted(set(carried) | {h for h in joins if h in run.helpers}
                     | {a["helper"] for a in actions if a["helper"] is not None}, key=id_key)
    for h in helpers:
        rows.setdefault(h, [])
    run_end = _run_end(run, actions)
    span = max(run_end - min((a["start"] for a in actions if a["start"] is not None), default=0.0), 1e-6)
    waiting = sum(a["start"] is None for a in actions)
    label = len(rows) <= LABEL_LIMIT
    height = 0.32 * len(rows) + 1.8 if label else 8.0
    fig = Figure(figsize=(10, max(3.2, height)), layout="constrained")
    ax = fig.add_subplot()
    for row, (module, row_actions) in enumerate(rows.items()):
        if module in joins:
            s, e = joins[module]
            ax.broken_barh([(s, max(e - s, span * 0.004))], (row - 0.38, 0.76), facecolors=_JOIN_COLOR,
                           edgecolor="none", gid="join")
        for s, e, m in carried.get(module, []):
            end = run_end if e is None else e
            ax.broken_barh([(s, max(end - s, span * 0.004))], (row - 0.3, 0.6), facecolors=_CARRY_COLOR,
                           edgecolor="none", gid="carry")
            if label:
                ax.annotate(str(m), (s + (end - s) / 2, row), ha="center", va="center", fontsize=FONT_SIZE - 1,
                            color="white")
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
        ax.set_yticks(range(len(rows)), [_row_label(m, acts) if acts else f"helper {m}" for m, acts in rows.items()],
                      fontsize=FONT_SIZE)
    else:
        ax.set_yticks([])
    modules = len(rows) - len(helpers)
    ax.set_ylabel("module" if label else counted(modules, "module")
                  + (f", then {counted(len(helpers), 'helper')}" if helpers else ""))
    ax.set_xlabel("time (s)")
    ax.grid(True, axis="x", lw=0.4, alpha=0.5)
    ax.set_axisbelow(True)
    ax.margins(x=0.08 if label else 0.02)
    handles = [Patch(color=_TRAVEL_COLOR, label="travel (start \u2192 aligned)"),
               Patch(color=_DOCK_COLOR, label="approach and dock (aligned \u2192 docked)"),
               Patch(color=FAIL_COLOR, label="failed")][: 3 if any(a["outcome"] == "failed" for a in actions) else 2]
    if any(a["outcome"] not in ("docked", "failed") and a["start"] is not None for a in actions):
        handles.append(Patch(color=_OPEN_COLOR, label="unfinished"))
    if joins:
        handles.insert(0, Patch(color=_JOIN_COLOR, label="join the grid (first leg)"))
    if any(carried.values()):
        handles.append(Patch(color=_CARRY_COLOR, label="helper: pickup \u2192 release"))
    if waiting == len(actions):  # nothing started: the run's span, from 0
        ax.set_xlim(0.0, max(run_end, 1.0))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4), fontsize=FONT_SIZE, frameon=False)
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


def draw_run(run: Run, kind: str) -> Figure:
    """The figure of one kind of a run (see the module docstring), not written anywhere.

    Raises
    ------
    InputError
        For an unknown kind, or when the log lacks what the kind draws.
    """
    draw = _DRAW.get(kind)
    if draw is None:
        raise InputError(f"unknown plot kind {kind!r}", field="--kind", expected=", ".join(KINDS))
    with matplotlib.rc_context({"font.size": FONT_SIZE + 1, "axes.titlesize": FONT_SIZE + 2}):
        return draw(run)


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
    fig = draw_run(run, kind)
    with matplotlib.rc_context({"font.size": FONT_SIZE + 1, "axes.titlesize": FONT_SIZE + 2}):
        save_png(fig, out_path)
