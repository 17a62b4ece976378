"""smores plot: each kind draws a real, non-blank image of a run log, atomically."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from matplotlib.image import imread

from smores_cli.core.errors import InputError
from smores_cli.io.plots import KINDS, draw_run, plot_run
from smores_cli.io.runlog import RunLog, read_run
from tests.test_executive import ideal_run_log
from tests.test_runlog import with_a_broken_message, write_synthetic

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    write_synthetic(path)
    return read_run(path)


def _assert_image(path) -> None:
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    pixels = imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 200
    assert float(np.var(pixels[..., :3])) > 1e-3, "the image is blank"
    # something other than white, black and grey: the lines and bars are coloured
    rgb = pixels[..., :3]
    assert np.any(rgb.max(axis=-1) - rgb.min(axis=-1) > 0.2)


def _only(folder, name):
    assert [p.name for p in folder.iterdir()] == [name], "no temporary file is left behind"


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_writes_a_non_blank_png(run, tmp_path, kind):
    out = tmp_path / f"{kind}.png"
    plot_run(run, kind, out)
    _assert_image(out)
    _only(tmp_path, out.name)


def test_output_folder_is_created_and_str_paths_work(run, tmp_path):
    out = tmp_path / "figures" / "paths.png"
    plot_run(run, "paths", str(out))
    _assert_image(out)


def test_svg_by_suffix(run, tmp_path):
    out = tmp_path / "paths.svg"
    plot_run(run, "paths", out)
    assert out.read_text().lstrip().startswith("<?xml")


def test_timeline_falls_back_to_events_without_a_report(run, tmp_path):
    bare = dataclasses.replace(run, attachments={})
    out = tmp_path / "timeline.png"
    plot_run(bare, "timeline", out)
    _assert_image(out)


def test_timeline_without_report_or_events_is_an_input_error(run, tmp_path):
    bare = dataclasses.replace(run, attachments={}, events=[])
    with pytest.raises(InputError, match="nothing to plot"):
        plot_run(bare, "timeline", tmp_path / "t.png")
    assert list(tmp_path.iterdir()) == []


def test_unknown_kind_is_an_input_error_and_writes_nothing(run, tmp_path):
    with pytest.raises(InputError, match="unknown plot kind") as err:
        plot_run(run, "histogram", tmp_path / "x.png")
    assert "paths" in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_unknown_image_format_is_an_input_error_and_writes_nothing(run, tmp_path):
    with pytest.raises(InputError, match="cannot write"):
        plot_run(run, "paths", tmp_path / "x.docx")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["paths", "alignment"])
def test_empty_log_is_an_input_error(tmp_path, kind):
    path = tmp_path / "empty.mcap"
    RunLog(path, [1]).close()
    with pytest.raises(InputError, match="nothing to plot"):
        plot_run(read_run(path), kind, tmp_path / "x.png")


def test_existing_image_is_replaced(run, tmp_path):
    out = tmp_path / "paths.png"
    out.write_bytes(b"old")
    plot_run(run, "paths", out)
    _assert_image(out)
    _only(tmp_path, "paths.png")


@pytest.fixture(scope="module")
def big_run(tmp_path_factory):
    """40 modules and 2 helpers: more than the figures label one by one."""
    path = tmp_path_factory.mktemp("big") / "big.mcap"
    ids = list(range(40)) + ["H0", "H1"]
    actions = []
    with RunLog(path, ids, helpers=["H0", "H1"]) as log:
        for k, m in enumerate(ids):
            for i in range(30):
                t = i * 0.2
                log.pose(t, m, math.cos(k) * (2 - 0.05 * i), math.sin(k) * (2 - 0.05 * i), k + 0.1 * i)
            if isinstance(m, int):
                for i in range(10):
                    log.joints(6 + 0.1 * i, m, {"left": 0.0, "right": 0.0, "pan": 0.0, "tilt": 0.01 * i * k},
                               {"left": 0.0, "right": 0.0, "pan": 0.0, "tilt": 0.05 * i})
                    log.alignment(4 + 0.1 * i, m, 0.01 * k, 0.02 * math.exp(-i), 0.1 * math.exp(-i), "xy"[k % 2])
                actions.append({"module": m, "to": m + 1, "helper": None, "start": 0.1 * k, "aligned": 4.0,
                                "docked": 5.0 if k % 7 else None, "outcome": "docked" if k % 7 else "failed",
                                "retries": k % 3})
        log.attach("report.json", {"actions": actions})
    return read_run(path)


@pytest.mark.parametrize("kind", KINDS)
def test_many_modules_still_plot(big_run, tmp_path, kind):
    out = tmp_path / f"{kind}.png"
    plot_run(big_run, kind, out)
    _assert_image(out)


def test_alignment_with_a_retry_and_a_single_sample(tmp_path):
    path = tmp_path / "retry.mcap"
    with RunLog(path, [1, 2]) as log:
        for start in (3.0, 9.0):  # a retry: a second adjustment six seconds later
            for j in range(15):
                log.alignment(start + 0.05 * j, 1, 0.0, 0.01 * math.exp(-j / 4), 0.2 * math.exp(-j / 4), "y")
        log.alignment(5.0, 2, 0.002, 0.0, 0.01, "x")
    out = tmp_path / "alignment.png"
    plot_run(read_run(path), "alignment", out)
    _assert_image(out)


@pytest.mark.parametrize("kind, broken", [("paths", "/modules/2/cmd"), ("paths", "/smores/events"),
                                          ("alignment", "/modules/1/pose"), ("timeline", "/modules/1/pose"),
                                          ("timeline", "/modules/3/alignment")])
def test_a_figure_reads_only_the_messages_it_draws(tmp_path, kind, broken):
    """smores plot reads the log's messages a kind needs (the paths: poses; the timeline: the report and events),
    so a damaged channel it does not draw is not read."""
    path = tmp_path / "run.mcap"
    with_a_broken_message(path, broken)
    out = tmp_path / f"{kind}.png"
    plot_run(read_run(path), kind, out)
    _assert_image(out)
    what = {"/modules/2/cmd": "commands", "/smores/events": "events", "/modules/1/pose": "poses",
            "/modules/3/alignment": "alignment"}[broken]
    with pytest.raises(InputError, match=broken):
        getattr(read_run(path), what).__len__()


# --------------------------------------------------------------------------- the figures' content (artists)

@pytest.fixture(scope="module")
def rc_car(tmp_path_factory):
    """rc-car (6 actions, two of them helped by helper ``H``) run on the ideal fleet, logged."""
    path = tmp_path_factory.mktemp("rc") / "run.mcap"
    p, report = ideal_run_log("rc-car", path)
    return p, report, read_run(path)


def _bars(ax, gid):
    """(start, end) of the bars of ``ax`` drawn with ``gid``, in time order."""
    out = []
    for c in ax.collections:
        if c.get_gid() == gid:
            for path in c.get_paths():
                x = path.vertices[:, 0]
                out.append((float(x.min()), float(x.max())))
    return sorted(out)


def test_alignment_has_x_y_and_theta_apart_and_counts_no_helper(rc_car):
    _, report, run = rc_car
    fig = draw_run(run, "alignment")
    axes = np.array(fig.axes).reshape(3, 2)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == ["x\u2032 (m)", "y\u2032 (m)", "\u03b8\u2032 (rad)"]
    assert "pose adjustment" in axes[0, 0].get_title() and "approach" in axes[0, 1].get_title()
    modules = len(report["actions"])  # 6: the helper is not one of them
    assert modules == 6 and run.helpers == {"H"}
    assert f"{modules} modules, 1 helper" in fig._suptitle.get_text()
    # every sample is drawn once per row, in its phase's column; the helper's lines dashed
    for col, phase in enumerate(("adjust", "approach")):
        want = sum(int(np.sum(run.alignment_phase[m] == phase)) for m in run.alignment)
        for row in range(3):
            assert sum(len(line.get_xdata()) for line in axes[row, col].get_lines()
                       if line.get_gid() in ("module", "helper")) == want
    dashed = [line for ax in axes.flat for line in ax.get_lines() if line.get_gid() == "helper"]
    assert dashed and all(line.get_linestyle() == "--" for line in dashed)
    # x' and y' panels draw different values: module 1 docks a side face (x' controlled, y' the approach)
    x_adjust = {tuple(line.get_ydata()) for line in axes[0, 0].get_lines() if line.get_gid() == "module"}
    y_adjust = {tuple(line.get_ydata()) for line in axes[1, 0].get_lines() if line.get_gid() == "module"}
    assert x_adjust != y_adjust
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "helper H (lifts 1, 3)" in labels and len(labels) == modules + 1


def test_timeline_draws_the_join_legs_and_the_helpers_pickup_release(rc_car):
    p, report, run = rc_car
    ax = draw_run(run, "timeline").axes[0]
    first_start = min(e["t"] for e in run.events if e["kind"] == "start")
    planned_first = min(s.start for s in p.choreography.schedule)
    # who moves before the first action starts, by the routes sampled at 0 and at that time
    moving = 0
    for r in p.choreography.routes.values():
        at = [np.interp(planned_first, r[:, 0], r[:, k]) for k in (1, 2, 3)]
        moving += not np.allclose(at, r[0, 1:4], atol=1e-9)
    joins = _bars(ax, "join")
    assert moving > 0 and len(joins) == moving
    assert all(0.0 <= s < e <= first_start + 1e-6 for s, e in joins)
    helped = [a for a in report["actions"] if a["helper"] is not None]
    carries = _bars(ax, "carry")
    assert len(carries) == len(helped) == 2
    for (s, e), a in zip(carries, sorted(helped, key=lambda a: a["start"])):
        assert a["start"] < s < e and a["docked"] <= e + 1e-6  # picked up after it set off, let go once docked
    assert "helper H" in [t.get_text() for t in ax.get_yticklabels()]
    labels = [t.get_text() for t in ax.figure.legends[0].get_texts()]
    assert any("join" in t for t in labels) and any("pickup" in t for t in labels)


@pytest.fixture(scope="module")
def hundred(tmp_path_factory):
    """A 100-module, 2-helper plan's routes logged as poses (every route row), with its plan.json."""
    from smores_cli.experiments.floors import random_floor
    from smores_cli.experiments.generation import random_topology
    from smores_cli.io.documents import plan_document
    from smores_cli.planning import plan

    p = plan(random_topology(100, 1), random_floor(100, 1, helpers=2), routes=True)
    path = tmp_path_factory.mktemp("hundred") / "run.mcap"
    helpers = p.assignment.floor.helpers.ids
    ids = list(p.choreography.routes)
    with RunLog(path, ids, helpers=helpers) as log:
        for e, r in p.choreography.routes.items():
            for t, x, y, th in r:
                log.pose(t, e, x, y, th)
        log.attach("plan.json", plan_document(p))
    return p, read_run(path)


def test_paths_of_100_modules_label_every_target_and_start(hundred):
    p, run = hundred
    fig = draw_run(run, "paths")
    ax = fig.axes[0]
    texts = [t for t in ax.texts if t.get_gid() == "target-label"]
    assert sorted(t.get_text() for t in texts) == sorted(map(str, p.choreography.routes))  # 102: all
    for t in texts:  # each id where that module ends
        end = p.choreography.routes[run.ids[[str(i) for i in run.ids].index(t.get_text())]][-1]
        assert t.get_position() == pytest.approx((end[1], end[2]), abs=1e-6)  # logged to 1e-6 m
    starts = {t.get_text() for t in ax.texts if t.get_gid() == "start-label"}
    moved = {str(e) for e, r in p.choreography.routes.items() if math.dist(r[0, 1:3], r[-1, 1:3]) > 0.04}
    assert starts == moved and len(moved) >= 100
    assert len(fig.axes) == 2 and "docked" in fig.axes[1].get_ylabel()  # the colour bar: docking time
    assert len(ax.get_legend().get_texts()) <= 6  # the legend does not grow with the modules
    assert "100 modules, 2 helpers" in ax.get_title()
