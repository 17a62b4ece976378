"""A bounded fuzz test of the loaders: the example files, mutated, through the ``smores`` command line.

Hypothesis mutates the files of ``examples/`` (numbers replaced by hostile
ones, ids by ones too long or clashing, lines deleted, repeated or swapped,
alias bombs, deep nesting, tags and stray bytes inserted, files cut short)
and the JSON documents smores writes from them, and runs the commands that
read them through the real entry point (:func:`smores_cli.cli.main`, in this
process, for speed).  Whatever the file, the command ends with exit code 0, 1
or 2, never a traceback, and a failure is at most one line on stderr
(issue 16).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smores_cli.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TASKS = ("mobile-manipulator", "holonomic-vehicle", "rc-car")

HOSTILE_NUMBERS = ["1e400", "1.0e+400", "-1.0e+300", "1.0e+300", "1" + "0" * 400, "1" + "0" * 5000, "-9223372036854775808",
                   "9223372036854775808", ".nan", "-.inf", ".inf", "NaN", "0", "-0.0", "1.0e-300", "1.0e+17",
                   "1000.0", "-999.9", "7", "''", "null", "true", "[]", "{}", "0x10", "1_000"]
HOSTILE_WORDS = ["m" * 100, ".nan", "''", "'0'", "\"1\"", "é" * 40, "null", "TOPP", "x: 1", "*nope", "&a 1", "!!binary AA==",
                 "!!python/object:os.system", "-", "[", "{"]
BOMB = "lol: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"l{n}: &{n} [{', '.join([f'*{p}'] * 9)}]\n" for p, n in zip("abcdefgh", "bcdefghi"))
HOSTILE_LINES = [BOMB, "[" * 100 + "]" * 100, "<<: *nope", "\t- tab", "%YAML 9.9", "---", "...", "? [a, b]\n: c",
                 "x: &anchor\n  - *anchor", "\x00", "\ufeff", "\ufffd"]

NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
WORD = re.compile(r"(?<=[\s\[{,:])[A-Za-z_][\w-]*")


@st.composite
def mutated(draw, text: str) -> str:
    """``text`` after one to three hostile edits."""
    for _ in range(draw(st.integers(1, 3))):
        lines = text.split("\n")
        kind = draw(st.sampled_from(["number", "word", "delete", "repeat", "swap", "insert", "cut", "bytes"]))
        if kind in ("number", "word"):
            spans = [m.span() for m in (NUMBER if kind == "number" else WORD).finditer(text)]
            if spans:
                a, b = draw(st.sampled_from(spans))
                new = draw(st.sampled_from(HOSTILE_NUMBERS if kind == "number" else HOSTILE_WORDS))
                text = text[:a] + new + text[b:]
        elif kind == "delete" and len(lines) > 1:
            del lines[draw(st.integers(0, len(lines) - 1))]
            text = "\n".join(lines)
        elif kind == "repeat":
            i = draw(st.integers(0, len(lines) - 1))
            text = "\n".join(lines[:i + 1] + lines[i:])
        elif kind == "swap" and len(lines) > 1:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
        elif kind == "insert":
            i = draw(st.integers(0, len(lines)))
            text = "\n".join(lines[:i] + [draw(st.sampled_from(HOSTILE_LINES))] + lines[i:])
        elif kind == "cut":
            text = text[:draw(st.integers(0, len(text)))]
        elif kind == "bytes":
            i = draw(st.integers(0, len(text)))
            text = text[:i] + draw(st.text(alphabet="{}[]:,&*!|>'\"#%@` \t\n-?0123456789.e", max_size=6)) + text[i:]
    return text


def _smores(folder: Path, files: dict, *args: str):
    """``smores ARGS`` through the console script's entry point, on ``files`` written to ``folder`` (the
    arguments that name one of them become its path): the click result."""
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    argv = [str(folder / a) if a in files else a for a in args]
    return CliRunner().invoke(main, argv, catch_exceptions=True)


def _assert_contract(result) -> None:
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"{type(result.exception).__name__}: {result.exception}")
    assert result.exit_code in (0, 1, 2), (result.exit_code, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    if result.exit_code == 1:
        assert result.stderr.count("\n") == 1 and result.stderr.startswith("smores: error: "), result.stderr


def _run_all(tmp_path, files: dict, commands) -> None:
    for args in commands:
        _assert_contract(_smores(tmp_path, files, *args))


def _example(task: str, name: str) -> str:
    return (EXAMPLES / task / name).read_text(encoding="utf-8")


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])


@pytest.mark.parametrize("task", TASKS)
@FUZZ
@given(data=st.data())
def test_mutated_topologies(tmp_path, task, data):
    topology = data.draw(mutated(_example(task, "topology.yaml")))
    _run_all(tmp_path, {"t.yaml": topology, "p.yaml": _example(task, "poses.yaml")},
             [("validate", "t.yaml"), ("root", "t.yaml"), ("plan", "t.yaml", "p.yaml", "--no-routes")])


@pytest.mark.parametrize("task", TASKS)
@FUZZ
@given(data=st.data())
def test_mutated_poses(tmp_path, task, data):
    poses = data.draw(mutated(_example(task, "poses.yaml")))
    _run_all(tmp_path, {"t.yaml": _example(task, "topology.yaml"), "p.yaml": poses},
             [("validate", "t.yaml", "--poses", "p.yaml"), ("plan", "t.yaml", "p.yaml", "--no-routes")])


@pytest.fixture(scope="module")
def unrouted_plan(tmp_path_factory):
    """The rc-car's plan without routes, as ``smores plan --no-routes`` writes it."""
    files = {"t.yaml": _example("rc-car", "topology.yaml"), "p.yaml": _example("rc-car", "poses.yaml")}
    result = _smores(tmp_path_factory.mktemp("plan"), files, "plan", "t.yaml", "p.yaml", "--no-routes")
    assert result.exit_code == 0, result.stderr
    return result.stdout


@FUZZ
@given(data=st.data())
def test_mutated_plan_documents(tmp_path, unrouted_plan, data):
    doc = data.draw(mutated(unrouted_plan))
    _run_all(tmp_path, {"plan.json": doc}, [("summary", "plan.json"), ("sequence", "plan.json")])


@FUZZ
@given(data=st.data())
def test_mutated_reconfigurations(tmp_path, data):
    folder = "reconfigure-walker-to-arm"
    initial = data.draw(mutated(_example(folder, "initial.yaml")))
    _run_all(tmp_path, {"i.yaml": initial, "g.yaml": _example(folder, "goal.yaml")},
             [("reconfigure", "i.yaml", "g.yaml")])



EXPERIMENT = """\
name: fuzz
routes: false
seeds: [0]
modes: [paper]
instances:
  - {name: mm, topology: t.yaml, poses: p.yaml}
  - {name: gen, generate: {modules: 4, shape: tree, spread: 1.0, min_gap: 0.05, helpers: 0}}
"""


@settings(FUZZ, max_examples=25)
@given(data=st.data())
def test_mutated_experiments(tmp_path, data):
    experiment = data.draw(mutated(EXPERIMENT))
    files = {"e.yaml": experiment, "t.yaml": _example("mobile-manipulator", "topology.yaml"),
             "p.yaml": _example("mobile-manipulator", "poses.yaml")}
    _run_all(tmp_path, files, [("batch", "e.yaml", "-o", str(tmp_path / "out"))])
