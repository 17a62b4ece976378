"""smores plot: each kind draws a real, non-blank image of a run log, atomically."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from matplotlib.image import imread

from smores_cli.core.errors import InputError
from smores_cli.io.plots import KINDS, plot_run
from smores_cli.io.runlog import RunLog, read_run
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
