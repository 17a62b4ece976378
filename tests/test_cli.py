"""End-to-end tests of the ``smores`` console script, run as a real subprocess.

Contract for a user's mistake: exit code 1, stdout empty, stderr exactly one line
``smores: error: FILE[:LINE]: FIELD: what is wrong (expected ...)``, no
traceback, and no (partial) ``-o`` output file.  Usage errors exit 2.

Every invocation pays the interpreter's start-up (~0.4 s, numpy/scipy imports),
so all of them are launched at once on a thread pool by the module fixture
(:func:`jobs`); each test then waits for, and checks, its own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

SMORES = Path(sys.executable).parent / "smores"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TASKS = ("mobile-manipulator", "holonomic-vehicle", "rc-car")
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}  # short jobs: no BLAS thread pools


@dataclass(frozen=True)
class Result:
    rc: int
    raw: bytes  # stdout, byte for byte
    err: str
    folder: Path

    @property
    def out(self) -> str:
        return self.raw.decode("utf-8")


def interruptible():
    """``preexec_fn`` for a child that must see Ctrl-C: a job started in the background (``make test &``)
    inherits SIGINT ignored, and Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run(args, folder: Path, stdin: str | None = None) -> Result:
    """``smores ARGS`` in ``folder``."""
    p = subprocess.run([str(SMORES), *args], check=False, cwd=folder, input=None if stdin is None else stdin.encode(),
                       capture_output=True, env=ENV, timeout=1200)  # a hang guard only
    return Result(p.returncode, p.stdout, p.stderr.decode("utf-8"), folder)


def shell(command: str, folder: Path) -> Result:
    """A bash pipeline (``pipefail``: any stage failing fails it); ``smores`` is the console script, found first
    on ``PATH`` (the command line is run as written: paths that contain "smores" stay as they are)."""
    env = {**ENV, "PATH": os.pathsep.join([str(SMORES.parent), ENV.get("PATH", "")])}
    p = subprocess.run(["bash", "-c", "set -o pipefail; " + command], check=False, cwd=folder, capture_output=True,
                       env=env, timeout=1200)  # a hang guard only
    return Result(p.returncode, p.stdout, p.stderr.decode("utf-8"), folder)


def example(task: str, name: str) -> str:
    return (EXAMPLES / task / name).read_text(encoding="utf-8")


# --------------------------------------------------------------------------- inputs

PAIR = """\
name: pair
modules: [0, 1]
connections:
  - {a: 0, face_a: T, b: 1, face_b: B}
"""

POSES = """\
modules:
  a: {x: 0.0, y: 0.0, theta: 0.0}
  b: {x: 0.3, y: 0.0, theta: 0.0}
"""

# Four modules around a square: 0 -T/B- 1 -L/B- 2 -L/B- 3, and 3's LEFT meets 0's LEFT.
RING = """\
name: ring
modules: [0, 1, 2, 3]
connections:
  - {a: 0, face_a: T, b: 1, face_b: B}
  - {a: 1, face_a: L, b: 2, face_b: B}
  - {a: 2, face_a: L, b: 3, face_b: B}
  - {a: 3, face_a: L, b: 0, face_b: L}
"""

# The same square as a tree, plus a fifth module on 3's LEFT: it lands on module 0.
HOOK = """\
name: hook
modules: [0, 1, 2, 3, 4]
connections:
  - {a: 0, face_a: T, b: 1, face_b: B}
  - {a: 1, face_a: L, b: 2, face_b: B}
  - {a: 2, face_a: L, b: 3, face_b: B}
  - {a: 3, face_a: L, b: 4, face_b: B}
"""


def _rc_car_without_helpers() -> str:
    text = example("rc-car", "poses.yaml")
    assert "\nhelpers:" in text  # the example must declare one, or this case tests nothing
    return text.split("\nhelpers:")[0] + "\n"


@dataclass(frozen=True)
class Bad:
    """One bad input: run ``smores ARGS`` in a folder holding ``files``; expect one error line.

    ``where`` is what must follow ``smores: error: `` (``file:LINE`` or just
    ``file`` when no line applies); ``field`` must come right after it.
    """

    id: str
    args: tuple
    files: dict
    where: str
    field: str | None
    says: tuple = ()
    output: bool = False  # add ``-o out.json`` and check it is never created
    stdin: str | None = None


def topo(id, text, where, field, *says, output=True):
    return Bad(id, ("validate", "t.yaml"), {"t.yaml": text}, where, field, says, output)


def floor(id, text, where, field, *says, output=False):
    return Bad(id, ("plan", "t.yaml", "p.yaml"), {"t.yaml": PAIR, "p.yaml": text}, where, field, says, output)


BAD_TOPOLOGIES = [
    # YAML syntax: the line is the one with the mistake
    topo("syntax-extra-brace", PAIR.replace("face_b: B}", "face_b: B}}") + "name: later\n", "t.yaml:4", None,
         "YAML syntax error"),
    # an unclosed bracket is reported at the end of the stream by PyYAML; show where it opened
    topo("syntax-unclosed-list", "name: x\nmodules: [0, 1\n\n\n", "t.yaml:2", None, "YAML syntax error",
         "flow sequence"),
    topo("syntax-duplicate-key", PAIR + "name: twice\n", "t.yaml:5", "name", "given twice", "line 1"),
    topo("syntax-list-as-key", "modules: [0]\n[1, 2]: x\n", "t.yaml:2", None, "key must be a scalar"),
    # a mapping expected, a list given
    topo("list-instead-of-topology", "- 0\n- 1\n", "t.yaml:1", None, "a list", "expected a mapping"),
    topo("connection-is-a-list", PAIR + "  - [1, T, 0, B]\n", "t.yaml:5", "connections[1]", "a list",
         "expected a mapping"),
    topo("empty-file", "", "t.yaml", None, "empty", "expected a mapping"),
    topo("unknown-top-level-field", PAIR + "colour: red\n", "t.yaml:5", "colour", "unknown field 'colour'",
         "modules"),
    # model violations
    topo("unknown-face", PAIR + "  - {a: 1, face_a: TOPP, b: 0, face_b: T}\n", "t.yaml:5", "connections[1].face_a",
         "'TOPP'", "TOP, BOTTOM, LEFT, RIGHT"),
    topo("unknown-module", PAIR + "  - {a: 1, face_a: T, b: 7, face_b: B}\n", "t.yaml:5", "connections[1].b",
         "unknown module 7", "listed under modules"),
    topo("face-used-twice", "modules: [0, 1, 2]\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n"
         "  - {a: 0, face_a: TOP, b: 2, face_b: B}\n", "t.yaml:4", "connections[1].face_a",
         "face TOP of module 0", "connections[0]"),
    topo("self-connection", "modules: [0, 1]\nconnections:\n  - {a: 1, face_a: T, b: 1, face_b: B}\n",
         "t.yaml:3", "connections[0]", "module 1 is connected to itself"),
    topo("duplicate-module-id", "modules:\n  - 0\n  - 1\n  - 1\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n",
         "t.yaml:4", "modules[2]", "module id 1 is listed twice", "modules[1]"),
    topo("disconnected", "modules:\n  - 0\n  - 1\n  - 2\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n",
         "t.yaml:4", "modules[2]", "module 2 is not connected", "connected topology"),
    topo("cycle", RING, "t.yaml:7", "connections[3]", "closes a loop", "--spanning-tree"),
    topo("zero-width", PAIR + "module_width: 0\n", "t.yaml:5", "module_width", "0 is out of range", "greater than 0"),
    topo("negative-width", PAIR + "module_width: -0.08\n", "t.yaml:5", "module_width", "-0.08", "greater than 0"),
    topo("no-modules", "modules: []\n", "t.yaml:1", "modules", "no modules", "at least one module"),
    topo("bottom-bottom-orientation-1", "modules: [0, 1]\nconnections:\n"
         "  - {a: 0, face_a: B, b: 1, face_b: B, orientation: 1}\n", "t.yaml:3", "connections[0].orientation",
         "orientation 1", "expected orientation 0"),
    topo("two-modules-one-spot", HOOK, "t.yaml:7", "connections[3]", "modules 0 and 4", "Definition 1"),
    # a character YAML does not allow: its line and column, not PyYAML's position in the stream
    topo("nul-byte", PAIR.replace("face_b: B}", "face_b: B}\x00", 1), "t.yaml:4", None,
         "unacceptable character #x0000 at column 39", "expected printable characters"),
    # a key that is no module id is spelt as YAML spells it, in the field and the message
    topo("joints-null-key", PAIR + "joints:\n  null: {pan: 0}\n", "t.yaml:6", "joints.null",
         "null is not a module id"),
    Bad("missing-file", ("validate", "nope.yaml", "-o", "out.json"), {}, "nope.yaml", None, ("no such file",), True),
    Bad("stdin", ("unfold", "-"), {}, "<stdin>:5", "connections[1].face_b", ("'Q'",),
        stdin=PAIR + "  - {a: 1, face_a: T, b: 0, face_b: Q}\n"),
]

BAD_POSES = [
    floor("pose-count", "modules:\n  a: {x: 0.0, y: 0.0, theta: 0.0}\n", "p.yaml:1", "modules",
          "1 module pose given", "expected 2 module poses"),
    floor("not-a-number", POSES.replace("x: 0.3", 'x: "abc"'), "p.yaml:3", "modules.b.x", "'abc'", "a number",
          output=True),
    floor("nan", POSES.replace("x: 0.3", "x: .nan"), "p.yaml:3", "modules.b.x", "nan", "finite"),
    floor("inf", POSES.replace("x: 0.3, y: 0.0", "x: 0.3, y: -.inf"), "p.yaml:3", "modules.b.y", "-inf", "finite"),
    floor("helper-true-key", POSES + "helpers:\n  true: {x: 1, y: 1, theta: 0}\n", "p.yaml:5", "helpers.true",
          "true is not a module id"),
    floor("too-close", POSES.replace("x: 0.3", "x: 0.05"), "p.yaml:3", "modules.b", "'a' and 'b'", "0.05",
          "0.08 m apart", output=True),
]

JSON_DOCS = {"garbage.json": "{ this is not json\n", "bogus.json": '{\n  "format": "smores.bogus/1"\n}\n'}
BAD_DOCUMENTS = [
    Bad("sequence-not-json", ("sequence", "garbage.json", "-o", "out.json"), JSON_DOCS, "garbage.json:1", None,
        ("not valid JSON",), True),
    Bad("summary-not-json", ("summary", "garbage.json"), JSON_DOCS, "garbage.json:1", None, ("not valid JSON",)),
    Bad("sequence-unknown-format", ("sequence", "bogus.json"), JSON_DOCS, "bogus.json", "format",
        ("'smores.bogus/1'", "smores.assigned/1 or smores.plan/1")),
    Bad("summary-unknown-format", ("summary", "bogus.json"), JSON_DOCS, "bogus.json", "format",
        ("'smores.bogus/1'", "expected smores.plan/1")),
]

BAD = BAD_TOPOLOGIES + BAD_POSES + BAD_DOCUMENTS
assert len({b.id for b in BAD}) == len(BAD)


def _write(folder: Path, files: dict) -> Path:
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    return folder


def _bad(case: Bad, folder: Path) -> Result:
    _write(folder, case.files)
    args = case.args + (("-o", "out.json") if case.output and "-o" not in case.args else ())
    return run(args, folder, case.stdin)


def _after(future, then):
    """Run ``then(result)`` once ``future`` (submitted earlier, so never starved) is done."""
    return lambda: then(future.result())


def _assign_a_plan(folder: Path):
    """``smores assign`` fed a smores.plan/1 document (it reads smores.unfolded/1 only)."""
    def then(made: Result) -> Result:
        assert made.rc == 0, made.err
        _write(folder, {"plan.json": made.out, "p.yaml": example("mobile-manipulator", "poses.yaml")})
        return run(["assign", "plan.json", "--poses", "p.yaml", "-o", "out.json"], folder)
    return then


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Launch every invocation of this module at once; ``jobs[name].result()`` waits for one."""
    def folder(name):
        return tmp_path_factory.mktemp(name)

    pool = ThreadPoolExecutor(max_workers=(os.cpu_count() or 2) + 2)
    futures = {}

    def submit(name, fn, *args):
        futures[name] = pool.submit(fn, *args)

    for task in TASKS:  # the slow ones first
        submit(f"pipe:{task}", shell, "smores unfold topology.yaml | smores assign - --poses poses.yaml "
                                      "| smores sequence -", EXAMPLES / task)
        submit(f"plan:{task}", run, ["plan", "topology.yaml", "poses.yaml", "--no-routes"], EXAMPLES / task)
    plan_rc = futures["plan:rc-car"]
    submit("resequence", _after(plan_rc, lambda made: run(["sequence", "-"], folder("resequence"), made.out)))
    submit("assign-a-plan", _after(futures["plan:mobile-manipulator"], _assign_a_plan(folder("assign-a-plan"))))
    for case in BAD:
        submit(case.id, _bad, case, folder(case.id))
    submit("no-helper", run, ["plan", "t.yaml", "p.yaml", "-o", "out.json"],
           _write(folder("no-helper"), {"t.yaml": example("rc-car", "topology.yaml"),
                                        "p.yaml": _rc_car_without_helpers()}))
    submit("spanning-tree", run, ["validate", "t.yaml", "--spanning-tree"], _write(folder("spanning"), {"t.yaml": RING}))
    one = _write(folder("single"), {"t.yaml": "modules: [solo]\n", "p.yaml": "modules:\n  m: {x: 1, y: 2, theta: 0}\n"})
    submit("single-validate", run, ["validate", "t.yaml"], one)
    submit("single-plan", run, ["plan", "t.yaml", "p.yaml"], one)
    usage = _write(folder("usage"), {"t.yaml": PAIR, "p.yaml": POSES})
    submit("usage:unknown-option", run, ["validate", "t.yaml", "--bogus", "-o", "out.json"], usage)
    submit("usage:missing-argument", run, ["plan", "t.yaml", "-o", "out.json"], usage)
    submit("unwritable-output", run, ["validate", "t.yaml", "-o", "t.yaml/out.json"],
           _write(folder("unwritable"), {"t.yaml": PAIR}))
    kinds = _write(folder("path-kinds"), {"t.yaml": PAIR, "p.yaml": POSES, "a-file": ""})
    (kinds / "a-dir").mkdir()
    for name, args in PATH_KINDS.items():
        submit(f"path-kind:{name}", run, args, kinds)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def assert_error(r: Result, where: str, field: str | None, *says: str) -> str:
    """``r`` is one user error: exit 1, one stderr line at ``where: field:``, nothing on stdout."""
    assert "Traceback" not in r.err, r.err
    assert r.rc == 1, (r.rc, r.err)
    assert r.raw == b""
    assert r.err.endswith("\n") and r.err.count("\n") == 1, r.err
    line = r.err.rstrip("\n")
    head = f"smores: error: {where}: " + (f"{field}: " if field else "")
    assert line.startswith(head), f"{line!r} does not start with {head!r}"
    if field is None:  # no field claimed: the next thing must be the message, not another path
        assert not line[len(head):].split(" ")[0].endswith(":"), line
    for s in says:
        assert s in line, f"{s!r} not in {line!r}"
    return line


def assert_no_output_file(folder: Path, name: str = "out.json"):
    assert not (folder / name).exists()
    assert not list(folder.glob(f".{name}.*")), "a temporary file was left behind"


# --------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("case", BAD, ids=[b.id for b in BAD])
def test_bad_input_is_one_clear_line(jobs, case):
    r = jobs[case.id].result()
    assert_error(r, case.where, case.field, *case.says)
    if case.output:
        assert_no_output_file(r.folder)


def test_side_docking_without_a_helper_names_the_actions(jobs):
    r = jobs["no-helper"].result()
    line = assert_error(r, "p.yaml", "helpers", "LEFT/RIGHT", "expected at least one helper")
    assert_no_output_file(r.folder)
    # the actions that need a helper are exactly those the full rc-car plan gives a helper
    plan = json.loads(jobs["plan:rc-car"].result().raw)
    helped = [a for g in plan["groups"] for a in g["actions"] if a["helper"] is not None]
    assert helped, "the rc-car example should need a helper"
    for a in helped:
        assert f"({a['module']!r}, {a['face']}, {a['to']!r}, {a['to_face']})" in line


def test_assign_rejects_a_plan_document(jobs):
    r = jobs["assign-a-plan"].result()
    assert_error(r, "plan.json", "format", "'smores.plan/1'", "expected smores.unfolded/1")
    assert_no_output_file(r.folder)


def test_unwritable_output_is_an_error_not_a_traceback(jobs):
    r = jobs["unwritable-output"].result()
    assert_error(r, "t.yaml/out.json", None, "cannot write", "t.yaml")


PATH_KINDS = {  # a path of the wrong kind, as an argument or option: (where, field, what it says)
    "input-folder": ["validate", "a-dir"],
    "poses-folder": ["plan", "t.yaml", "a-dir"],
    "output-folder": ["validate", "t.yaml", "-o", "a-dir"],
    "log-folder": ["simulate", "t.yaml", "--log", "a-dir"],
    "run-folder": ["plot", "a-dir", "-o", "out.png"],
    "results-file": ["batch", "t.yaml", "-o", "a-file"],
}
PATH_SAYS = {
    "input-folder": ("a-dir", "TOPOLOGY", "is a directory, not a file"),
    "poses-folder": ("a-dir", "POSES", "is a directory, not a file"),
    "output-folder": ("a-dir", "--output", "is a directory, not a file"),
    "log-folder": ("a-dir", "--log", "is a directory, not a file"),
    "run-folder": ("a-dir", "RUN.mcap|results.csv", "is a directory, not a file"),
    "results-file": ("a-file", "--output", "is a file, not a directory"),
}


@pytest.mark.parametrize("name", PATH_KINDS)
def test_a_path_of_the_wrong_kind_is_a_bad_file_not_a_usage_error(jobs, name):
    """A folder where a file goes (or a file where the results folder goes) is one line and exit 1, like a
    missing file, before anything is read or written."""
    r = jobs[f"path-kind:{name}"].result()
    where, field, says = PATH_SAYS[name]
    assert_error(r, where, field, says)
    assert sorted(p.name for p in r.folder.iterdir()) == ["a-dir", "a-file", "p.yaml", "t.yaml"]
    assert not any((r.folder / "a-dir").iterdir())


@pytest.mark.parametrize("name, says", [
    ("usage:unknown-option", ("No such option", "--bogus")),
    ("usage:missing-argument", ("Missing argument", "POSES")),
])
def test_usage_errors_exit_2(jobs, name, says):
    r = jobs[name].result()
    assert r.rc == 2, (r.rc, r.err)
    assert r.raw == b""
    assert "Traceback" not in r.err
    assert r.err.startswith("Usage: smores ")
    assert all(s in r.err for s in says), r.err
    assert_no_output_file(r.folder)


# --------------------------------------------------------------------------- good paths


def test_spanning_tree_drops_the_loop_and_warns(jobs):
    r = jobs["spanning-tree"].result()
    assert r.rc == 0, r.err
    doc = json.loads(r.raw)
    assert doc["valid"] is True and doc["connections"] == 3
    assert doc["dropped_connections"] == [{"a": 3, "face_a": "LEFT", "b": 0, "face_b": "LEFT"}]
    warnings = r.err.splitlines()
    assert len(warnings) == 1 and warnings[0].startswith("smores: warning: "), r.err
    assert "3.LEFT - 0.LEFT" in warnings[0]


def test_single_module_is_valid_and_needs_no_actions(jobs):
    v = jobs["single-validate"].result()
    assert v.rc == 0 and v.err == "", v.err
    doc = json.loads(v.raw)
    assert (doc["valid"], doc["modules"], doc["connections"], doc["root"]) == (True, 1, 0, "solo")
    p = jobs["single-plan"].result()
    assert p.rc == 0 and p.err == "", p.err
    plan = json.loads(p.raw)
    assert plan["groups"] == []
    assert plan["assignment"] == {"solo": "m"}


@pytest.mark.parametrize("task", TASKS)
def test_plan_on_each_example(jobs, task):
    r = jobs[f"plan:{task}"].result()
    assert r.rc == 0 and r.err == "", r.err
    doc = json.loads(r.raw)
    assert doc["format"] == "smores.plan/1" and doc["name"] == task
    n = example(task, "topology.yaml").split("modules: [", 1)[1].split("]", 1)[0].count(",") + 1
    assert len(doc["topology"]["modules"]) == len(doc["assignment"]) == n
    assert doc["groups"] and all(g["actions"] for g in doc["groups"])
    acted = [a["module"] for g in doc["groups"] for a in g["actions"]]
    assert sorted(acted + [doc["root"]["module"]]) == sorted(m["id"] for m in doc["initial"]["modules"])


@pytest.mark.parametrize("task", TASKS)
def test_piecewise_pipe_equals_plan(jobs, task):
    piped = jobs[f"pipe:{task}"].result()
    assert piped.rc == 0 and piped.err == "", piped.err
    whole = jobs[f"plan:{task}"].result()
    assert whole.rc == 0
    assert piped.raw and piped.raw == whole.raw


def test_sequence_rereads_a_plan(jobs):
    r = jobs["resequence"].result()
    assert r.rc == 0 and r.err == "", r.err
    assert r.raw and r.raw == jobs["plan:rc-car"].result().raw
