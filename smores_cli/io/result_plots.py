"""Figures of the ``results.csv`` of ``smores batch`` (``smores plot results.csv``): scaling and makespan.

``scaling``
    Planning time against the number of modules, log-log, the median per size
    with its least-squares slope, one series per schedule mode.
``makespan``
    Per instance, the makespan of every run by schedule (paper, pipelined),
    the median as a bar; failed runs marked.

Drawn and written as the run-log figures of :mod:`.plots` are (Agg canvas, atomic write).
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, NullFormatter

from smores_cli.core import InputError

from .plots import FAIL_COLOR, FONT_SIZE, RESULT_KINDS, counted, save_png

__all__ = ["plot_results"]


_MODE_ORDER = ("paper", "pipelined", "unrouted")
_MODE_COLORS = {"paper": "#d95f02", "pipelined": "#1b9e77", "unrouted": "#7570b3"}


def _modes(rows) -> list:
    seen = list(dict.fromkeys(r["mode"] for r in rows))
    return sorted(seen, key=lambda m: (_MODE_ORDER.index(m) if m in _MODE_ORDER else len(_MODE_ORDER), seen.index(m)))


def _mode_color(mode: str, k: int):
    return _MODE_COLORS.get(mode, matplotlib.colormaps["tab10"](k % 10))


def _failed_note(rows) -> str:
    failed = sum(not r["success"] for r in rows)
    return f", {failed} failed not shown" if failed else ""


def _scaling(rows, title) -> Figure:
    good = [r for r in rows if r["success"] and r.get("n") and (r.get("planning_time") or 0) > 0]
    if not good:
        raise InputError("nothing to plot: no successful run with a planning time",
                         expected="results.csv of smores batch with successful runs")
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    for k, mode in enumerate(_modes(good)):
        pts = [(float(r["n"]), float(r["planning_time"])) for r in good if r["mode"] == mode]
        n, t = np.array(pts).T
        color = _mode_color(mode, k)
        sizes = sorted(set(n))
        medians = [float(np.median(t[n == s])) for s in sizes]
        label = mode
        top = [s for s in sizes if s >= sizes[-1] / 10] if len(sizes) >= 2 else []
        fit = top if len(top) >= 2 else sizes
        if len(fit) >= 2:  # the largest decade of sizes: the growth rate, not start-up costs
            use = n >= fit[0]
            slope, _ = np.polyfit(np.log10(n[use]), np.log10(t[use]), 1)
            label = f"{mode}: slope {slope:.2f} for {fit[0]:g}\u2013{fit[-1]:g} modules"
        ax.plot(n, t, "o", color=color, alpha=0.35, ms=4, zorder=2)
        ax.plot(sizes, medians, "-o", color=color, lw=1.4, ms=5, label=label, zorder=3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    ax.set_xlabel("modules")
    ax.set_ylabel("planning time (s)")
    ax.legend(loc="upper left", fontsize=FONT_SIZE, title="median per size; log-log least-squares slope",
              title_fontsize=FONT_SIZE)
    ax.set_title((title or "Planning time") + f" ({counted(len(good), 'run')}{_failed_note(rows)})")
    return fig


def _makespan(rows, title) -> Figure:
    if not rows:
        raise InputError("nothing to plot: the file has no rows", expected="results.csv of smores batch")
    instances = list(dict.fromkeys(r["instance"] for r in rows))
    modes = _modes(rows)
    simulated = any(r.get("run") == "simulate" for r in rows)
    width = 0.8 / len(modes)
    fig = Figure(figsize=(min(16.0, max(6.0, 0.8 * len(instances) * len(modes) + 2)), 5.2), layout="constrained")
    ax = fig.add_subplot()
    top = max([r["makespan"] for r in rows if r["success"] and r.get("makespan") is not None] or [1.0])
    labelled = set()
    for k, mode in enumerate(modes):
        color = _mode_color(mode, k)
        for i, inst in enumerate(instances):
            rs = [r for r in rows if r["instance"] == inst and r["mode"] == mode]
            if not rs:
                continue
            x = i + (k - (len(modes) - 1) / 2) * width
            ok = [r["makespan"] for r in rs if r["success"] and r.get("makespan") is not None]
            if ok:
                ax.bar(x, float(np.median(ok)), width * 0.9, color=color, alpha=0.75, zorder=2,
                       label=None if mode in labelled else mode)
                labelled.add(mode)
                ax.plot([x] * len(ok), ok, "o", ms=3.5, mfc="white", mec="black", mew=0.7, zorder=4)
            planned = [r["planned_makespan"] for r in rs if r["success"] and r.get("planned_makespan") is not None]
            if simulated and planned:
                ax.plot([x - width * 0.4, x + width * 0.4], [float(np.median(planned))] * 2, color="black",
                        lw=1.6, zorder=5)
            failed = len(rs) - len(ok)
            if failed:
                ax.annotate(f"{failed} failed", (x, float(np.median(ok)) if ok else 0.0), xytext=(0, 3),
                            textcoords="offset points", ha="center", va="bottom", fontsize=FONT_SIZE - 1,
                            color=FAIL_COLOR, zorder=6)
    labels = [inst if len(inst) <= 30 else inst[:29] + "\u2026" for inst in instances]
    ax.set_xticks(range(len(instances)), labels, rotation=20 if len(instances) > 3 else 0,
                  ha="right" if len(instances) > 3 else "center", fontsize=FONT_SIZE)
    ax.set_ylim(0, top * 1.12)
    ax.set_ylabel("simulated makespan (s)" if simulated else "planned makespan (s)")
    ax.grid(True, axis="y", lw=0.4, alpha=0.5)
    ax.set_axisbelow(True)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], ls="", marker="o", mfc="white", mec="black", label="one run"))
    if simulated:
        handles.append(Line2D([], [], color="black", lw=1.6, label="planned (median)"))
    ax.legend(handles=handles, loc="upper left", fontsize=FONT_SIZE, title="schedule (bar: median)",
              title_fontsize=FONT_SIZE)
    ax.set_title((title or "Makespan per instance") + f" ({counted(len(rows), 'run')})")
    return fig


def _check_finite(rows) -> None:
    """Refuse a number that is not finite (``1e400`` reads as infinity): one line naming its row and column."""
    for i, row in enumerate(rows):
        for column, value in row.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise InputError(f"{value} is not a finite number", line=i + 2, field=column,
                                 expected="results.csv written by smores batch")


def plot_results(rows, kind: str, out_path, title: str | None = None) -> None:
    """Draw a figure of a batch's ``results.csv`` rows and write it to ``out_path``.

    Parameters
    ----------
    rows : list of dict
        Typed rows (:func:`smores_cli.experiments.experiment.parse_results_csv`).
    kind : {"scaling", "makespan"}
        ``scaling``: planning time (s) against modules, log-log, one series
        per mode with the least-squares slope of log time on log modules over
        its successful runs of the largest decade of sizes (n >= the largest
        / 10, or all sizes when that decade holds only one), where start-up
        costs no longer hide the growth rate (dots: runs; line: median per size).
        ``makespan``: the median makespan (s) per instance, one bar per
        schedule mode, every run as a dot, failures counted; for simulations
        the planned makespan as a black line.
    out_path : str or Path
        Image file; its suffix picks the format (``.png``, ``.pdf``, ``.svg``).
    title : str, optional
        The figure's title (default: what it shows).

    Raises
    ------
    InputError
        For an unknown kind or image format, a number that is not finite (its line, if each row is one
        line, and column), or nothing to plot.
    """
    draw = {"scaling": _scaling, "makespan": _makespan}.get(kind)
    if draw is None:
        raise InputError(f"unknown plot kind {kind!r} for results.csv", field="--kind",
                         expected=", ".join(RESULT_KINDS))
    rows = list(rows)
    _check_finite(rows)
    with matplotlib.rc_context({"font.size": FONT_SIZE + 1, "axes.titlesize": FONT_SIZE + 2}):
        fig = draw(rows, title)
        save_png(fig, out_path)
