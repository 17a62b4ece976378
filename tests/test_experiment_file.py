"""The experiment file's loader: paths against its folder, contents shipped, errors with file, line and field."""

from __future__ import annotations

from pathlib import Path

import pytest

from smores_cli.core.errors import InputError
from smores_cli.experiments.experiment_file import load_experiment

from .test_experiment import TOPO

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_loader_resolves_paths_against_the_experiment_folder_and_ships_contents(tmp_path, monkeypatch):
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "e.yaml").write_text(
        "instances:\n"
        "  - {name: mm, topology: ../../examples/mobile-manipulator/topology.yaml,"
        " poses: ../../examples/mobile-manipulator/poses.yaml}\n".replace("../../examples", str(EXAMPLES)))
    monkeypatch.chdir(tmp_path)
    exp = load_experiment("exp/e.yaml")
    (run,) = exp.runs
    assert exp.name == "e"
    assert run.topology.text == (EXAMPLES / "mobile-manipulator" / "topology.yaml").read_text()
    assert run.topology.folder == "mobile-manipulator"
    assert run.poses.text == (EXAMPLES / "mobile-manipulator" / "poses.yaml").read_text()


def test_loader_relative_paths(tmp_path):
    (tmp_path / "inst").mkdir()
    (tmp_path / "inst" / "t.yaml").write_text(TOPO.text)
    (tmp_path / "e.yaml").write_text("instances:\n  - {name: a, topology: inst/t.yaml, poses: missing.yaml}\n")
    (run,) = load_experiment(str(tmp_path / "e.yaml")).runs
    assert run.topology.text == TOPO.text
    assert run.poses.text is None and "no such file" in run.poses.error  # a failed run, not a bad experiment


@pytest.mark.parametrize("text, where, says", [
    ("instances:\n  - {name: a, generate: {modules: 3}}\nmodes: [fast]\n", "e.yaml:3: modes[0]", "'fast'"),
    ("instances:\n  - {name: a, generate: {modules: 0}}\n", "e.yaml:2: instances[0].generate.modules", ""),
    ("instances:\n  - {name: a b, generate: {modules: 3}}\n", "e.yaml:2: instances[0].name", "a b"),
    ("colour: red\ninstances:\n  - {name: a, generate: {modules: 3}}\n", "e.yaml:1: colour", "unknown field"),
    ("instances:\n  - {name: a, generate: {modules: 3}}\n  - {name: a, generate: {modules: 4}}\n",
     "e.yaml:3: instances[1].name", "given twice"),
    ("instances:\n  - name: a\n    topology: t.yaml\n    generate: {modules: 3}\n", "e.yaml:2: instances[0]",
     "both"),
    ("instances: [\n", "e.yaml", "YAML syntax error"),
])
def test_bad_experiment_files_name_file_line_and_field(tmp_path, text, where, says):
    (tmp_path / "e.yaml").write_text(text)
    with pytest.raises(InputError) as err:
        load_experiment(str(tmp_path / "e.yaml"))
    line = err.value.one_line()
    assert line.startswith(str(tmp_path / "e.yaml")[: -len("e.yaml")] + where) and says in line
