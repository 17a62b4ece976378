"""Hostile files through the real console script (issue 16, "Files"): every case is one clear line.

Each case is a file a hostile (or careless) user could hand to a command:
numbers too large or too small for their field, an alias bomb, nesting
200,000 levels deep, a device instead of a file, counts in the billions, a
module a kilometre away, ids too long for the protocol, ids that clash, duplicate
JSON keys, a seed of 10^120, a NaN heading, a CSV with ``1e400``.  The
contract (``tests/test_cli.py``): exit 1, nothing on stdout, exactly one line
on stderr naming the file (and line and field where there is one), no
traceback, no output file, and no more time than a normal run (the
subprocess timeouts are hang guards only, far above the normal seconds).

All the invocations are launched at once by the module fixture, as in
``tests/test_cli.py``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import signal
import socket
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from .test_cli import ENV, EXAMPLES, PAIR, POSES, SMORES, Result, assert_error, assert_no_output_file, interruptible

HANG_GUARD = 600  # s: every case here takes seconds; this only stops a hang from stopping the suite

BOMB = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"{n}: &{n} [{', '.join([f'*{p}'] * 9)}]\n" for p, n in zip("abcdefgh", "bcdefghi"))
"""The billion laughs: 9^9 strings from 10 lines."""

DEEP_JSON = "[" * 200_000 + "]" * 200_000
DEEP_YAML = "modules: " + "[" * 200_000 + "]" * 200_000 + "\n"
HUGE = "1" + "0" * 400  # an integer too large for a float
LONG_ID = "m" * 100  # the protocol's ids are at most 64 bytes
EXPERIMENT_INSTANCE = "instances:\n  - {name: a, topology: t.yaml, poses: p.yaml}\n"


def run(args, folder: Path, stdin: str | None = None) -> Result:
    args = [str(a) for a in args]
    if args[0] == "emulate":
        return _emulate(args, folder)
    p = subprocess.run([str(SMORES), *args], check=False, cwd=folder, capture_output=True, env=ENV,
                       input=None if stdin is None else stdin.encode(), timeout=HANG_GUARD)
    return Result(p.returncode, p.stdout, p.stderr.decode("utf-8"), folder)


def _emulate(args: list, folder: Path) -> Result:
    """``smores emulate ARGS``, which serves until interrupted: stopped at once should its fleet file appear
    (the modules are up: the input was not refused), its exit code then replaced by ``"served"``."""
    fleet = folder / args[args.index("--fleet-out") + 1]
    proc = subprocess.Popen([str(SMORES), *args], cwd=folder, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, preexec_fn=interruptible)  # noqa: PLW1509 - SIGINT at its default
    deadline = time.monotonic() + HANG_GUARD
    while proc.poll() is None and not fleet.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    served = proc.poll() is None
    if served:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=HANG_GUARD)
    return Result("served" if served else proc.returncode, out, err.decode("utf-8"), folder)


def _write(folder: Path, files: dict) -> Path:
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text, encoding="utf-8")
    return folder


@dataclass(frozen=True)
class Bad:
    """``smores ARGS`` in a folder of ``files`` is one error line starting ``where: field:`` saying ``says``."""

    id: str
    args: tuple
    files: dict
    where: str
    field: str | None
    says: tuple = ()
    output: bool = True  # add ``-o out.json`` and check it is never created


def _poses_with(old: str, new: str) -> str:
    assert old in POSES
    return POSES.replace(old, new)


def _topology_with(extra: str) -> str:
    return PAIR + extra


PLAN_ARGS = ("plan", "t.yaml", "p.yaml", "--no-routes")

NUMBERS = [
    Bad("width-400-digits", ("validate", "t.yaml"), {"t.yaml": _topology_with(f"module_width: {HUGE}\n")},
        "t.yaml:5", "module_width", ("an integer of 401 digits is out of range", "from 0.001 to 10")),
    Bad("x-400-digits", PLAN_ARGS, {"t.yaml": PAIR, "p.yaml": _poses_with("x: 0.3", f"x: {HUGE}")},
        "p.yaml:3", "modules.b.x", ("an integer of 401 digits is out of range", "from -1000 to 1000")),
    Bad("x-1e300", PLAN_ARGS, {"t.yaml": PAIR, "p.yaml": _poses_with("x: 0.3", "x: 1.0e+300")},
        "p.yaml:3", "modules.b.x", ("1e+300 is out of range", "from -1000 to 1000")),
    Bad("width-1e-300", PLAN_ARGS, {"t.yaml": _topology_with("module_width: 1.0e-300\n"), "p.yaml": POSES},
        "t.yaml:5", "module_width", ("1e-300 is out of range", "from 0.001 to 10")),
    Bad("x-minus-2-63", PLAN_ARGS, {"t.yaml": PAIR, "p.yaml": _poses_with("x: 0.3", f"x: {-2**63}")},
        "p.yaml:3", "modules.b.x", (f"{-2**63} is out of range",)),
    Bad("heading-1e17", PLAN_ARGS, {"t.yaml": PAIR, "p.yaml": _poses_with("x: 0.3, y: 0.0, theta: 0.0",
                                                                          "x: 0.3, y: 0.0, theta: 1.0e+17")},
        "p.yaml:3", "modules.b.theta", ("1e+17 is out of range", "radians")),
    Bad("json-1e400", ("assign", "u.json", "--poses", "p.yaml"), {"p.yaml": POSES}, "u.json", "module_width",
        ("inf is not a finite number",)),  # u.json: an unfolded document with module_width 1e400
    Bad("json-1e400-unchecked-field", ("sequence", "plan.json"), {}, "plan.json", "assignment_cost",
        ("inf is not a finite number",)),
    Bad("far-module", ("plan", "t.yaml", "p.yaml"), {"t.yaml": PAIR, "p.yaml": _poses_with("x: 0.3", "x: 1000.0")},
        "p.yaml:3", "modules.b", ("the floor spans 1000.0 m", "1000 module widths (80 m)")),
]

SHAPES = [
    *[Bad(f"bomb-{cmd}", (cmd, "bomb.yaml"), {"bomb.yaml": BOMB}, "bomb.yaml:5", None, ("YAML aliases",), output=o)
      for cmd, o in (("validate", True), ("root", True), ("unfold", True))],
    Bad("bomb-assign-poses", ("assign", "u.json", "--poses", "bomb.yaml"), {"bomb.yaml": BOMB}, "bomb.yaml:5", None,
        ("YAML aliases",)),
    Bad("bomb-plan-topology", ("plan", "bomb.yaml", "p.yaml"), {"bomb.yaml": BOMB, "p.yaml": POSES}, "bomb.yaml:5",
        None, ("YAML aliases",)),
    Bad("bomb-plan-poses", ("plan", "t.yaml", "bomb.yaml"), {"bomb.yaml": BOMB, "t.yaml": PAIR}, "bomb.yaml:5", None,
        ("YAML aliases",)),
    Bad("bomb-generate-poses", ("generate", "poses", "bomb.yaml", "--spread", "1", "--min-gap", "0", "--seed", "0"),
        {"bomb.yaml": BOMB}, "bomb.yaml:5", None, ("YAML aliases",)),
    Bad("bomb-execute-fleet", ("execute", "plan.json", "--fleet", "bomb.yaml"), {"bomb.yaml": BOMB}, "bomb.yaml:5",
        None, ("YAML aliases",)),
    Bad("bomb-emulate", ("emulate", "bomb.yaml", "--fleet-out", "out.json"), {"bomb.yaml": BOMB}, "bomb.yaml:5",
        None, ("YAML aliases",), output=False),
    Bad("bomb-batch", ("batch", "bomb.yaml", "-o", "out"), {"bomb.yaml": BOMB}, "bomb.yaml:5", None,
        ("YAML aliases",), output=False),
    Bad("deep-json", ("summary", "deep.json"), {"deep.json": DEEP_JSON}, "deep.json", None,
        ("nests deeper than 64 levels",), output=False),
    Bad("deep-json-sequence", ("sequence", "deep.json"), {"deep.json": DEEP_JSON}, "deep.json", None,
        ("nests deeper than 64 levels",)),
    Bad("deep-yaml", ("validate", "deep.yaml"), {"deep.yaml": DEEP_YAML}, "deep.yaml:1", None, ("nesting",)),
    Bad("nested-65", ("validate", "t.yaml"), {"t.yaml": "modules: " + "[" * 65 + "]" * 65 + "\n"}, "t.yaml:1", None,
        ("nests deeper than 64 levels",)),
    Bad("device", ("validate", "/dev/zero"), {}, "/dev/zero", None, ("not a regular file",)),
    Bad("too-large", ("validate", "t.yaml"), {"t.yaml": PAIR + ("# padding\n" * (17 * 2**20 // 10))}, "t.yaml", None,
        ("larger than 16 MiB",)),
    Bad("batch-million-modules", ("batch", "e.yaml", "-o", "out"),
        {"e.yaml": "instances:\n  - {name: a, generate: {modules: 1000000}}\n"}, "e.yaml:2",
        "instances[0].generate.modules", ("1000000 is out of range", "from 1 to 10000"), output=False),
    Bad("batch-billion-seeds", ("batch", "e.yaml", "-o", "out"),
        {"e.yaml": "seeds: {count: 1000000000}\n" + EXPERIMENT_INSTANCE}, "e.yaml:1", "seeds.count",
        ("1000000000 is out of range",), output=False),
    Bad("batch-too-many-runs", ("batch", "e.yaml", "-o", "out"),
        {"e.yaml": "seeds: {count: 10000}\nmodes: [paper, pipelined]\n"
                   "instances:\n  - {name: a, generate: {modules: [1, 2, 3, 4, 5, 6]}}\n"}, "e.yaml:4",
        "instances[0]", ("more than 100000 runs",), output=False),
    Bad("batch-seed-10-120", ("batch", "e.yaml", "-o", "out"),
        {"e.yaml": f"seeds: [{10**120}]\n" + EXPERIMENT_INSTANCE}, "e.yaml:1", "seeds[0]",
        ("an integer of 121 digits is out of range", "from 0 to 4294967295"), output=False),
    Bad("batch-nul-in-a-path", ("batch", "e.yaml", "-o", "out"),  # a traceback (ValueError: embedded null byte)
        {"e.yaml": 'routes: false\ninstances:\n  - {name: a, topology: "a\\0b", poses: p.yaml}\n'}, "e.yaml:3",
        "instances[0].topology", ("'a\\x00b' is not allowed", "no NUL character"), output=False),
    Bad("batch-seeds-past-2-32", ("batch", "e.yaml", "-o", "out"),  # ran, with seeds the schema refuses one by one
        {"e.yaml": "seeds: {start: 4294967295, count: 2}\n" + EXPERIMENT_INSTANCE}, "e.yaml:1", "seeds.count",
        ("2 seeds from 4294967295 go past 4294967295", "at most 1 seeds"), output=False),
    Bad("batch-a-million-jobs", ("batch", "e.yaml", "-o", "out", "-j", "1000000"),  # one process per run started
        {"e.yaml": "seeds: {count: 3}\n" + EXPERIMENT_INSTANCE}, "--jobs", None,
        ("1000000 worker processes", "at most 256"), output=False),
    Bad("generated-floor-too-wide", ("generate", "poses", "t.yaml", "--spread", "100", "--min-gap", "0", "--seed", "0"),
        {"t.yaml": PAIR}, "spread", None, ("a floor 100 m wide", "at most 1000 module widths (80 m)")),
    Bad("slow-turns", ("plan", "t.yaml", "p.yaml", "--speed", "10", "--turn-rate", "0.01"),
        {"t.yaml": PAIR, "p.yaml": POSES}, "turn-rate", None, ("a quarter turn takes 15708 routing steps",
                                                               "at least 7.85 rad/s")),
    Bad("batch-slow-turns", ("batch", "e.yaml", "-o", "out"), {"e.yaml": "kinematics: {speed: 10}\n" + EXPERIMENT_INSTANCE},
        "e.yaml:1", "kinematics.turn_rate", ("a quarter turn takes 157 routing steps",), output=False),
]

IDS = [
    Bad("long-topology-id", ("validate", "t.yaml"), {"t.yaml": PAIR.replace("[0, 1]", f"[0, {LONG_ID}]")
                                                      .replace("b: 1,", f"b: {LONG_ID},")},
        "t.yaml:2", "modules[1]", ("is 100 bytes long", "1 to 64 bytes")),
    Bad("long-helper-id", PLAN_ARGS, {"t.yaml": PAIR, "p.yaml": POSES + f"helpers:\n  {LONG_ID}: {{x: 1, y: 1, theta: 0}}\n"},
        "p.yaml:5", f"helpers.{LONG_ID}", ("is 100 bytes long",)),
    Bad("long-fleet-id", ("execute", "plan.json", "--fleet", "f.yaml"),
        {"f.yaml": f"modules:\n  {LONG_ID}: {{host: 127.0.0.1, port: 9}}\nmocap: {{host: 127.0.0.1, port: 9}}\n"},
        "f.yaml:2", f"modules.{LONG_ID}", ("is 100 bytes long",)),
    Bad("long-plan-id", ("check", "long.json"), {}, "long.json", "initial.modules[0].id", ("is 100 bytes long",),
        output=False),  # long.json: the routed plan with a module renamed
    Bad("clash-plan", ("plan", "t.yaml", "p.yaml"),
        {"t.yaml": PAIR, "p.yaml": "modules:\n  6: {x: 0, y: 0, theta: 0}\n  '6': {x: 1, y: 0, theta: 0}\n"},
        "p.yaml:3", "modules.6", ("module id '6' clashes with module id 6",)),
    Bad("clash-emulate", ("emulate", "p.yaml", "--fleet-out", "out.json"),
        {"p.yaml": "modules:\n  6: {x: 0, y: 0, theta: 0}\n  '6': {x: 1, y: 0, theta: 0}\n"},
        "p.yaml:3", "modules.6", ("module id '6' clashes with module id 6",), output=False),
    Bad("json-duplicate-key", ("summary", "dup.json"), {}, "dup.json", None, ("key 'name' is given twice",),
        output=False),
]

EMULATOR_AND_PLOTS = [
    Bad("nan-heading-emulate", ("emulate", "p.yaml", "--fleet-out", "out.json"),
        {"p.yaml": _poses_with("theta: 0.0}\n  b", "theta: .nan}\n  b")}, "p.yaml:2", "modules.a.theta",
        ("nan is not a finite number",), output=False),
    Bad("emulate-base-port-past-65535", ("emulate", "p.yaml", "--fleet-out", "out.json", "--base-port", "65535"),
        {"p.yaml": POSES}, "--base-port", None, ("need ports up to 65537", "at most 65533 for 2 modules"),
        output=False),  # was a traceback (OverflowError of bind)
    Bad("emulate-loss-nan", ("emulate", "p.yaml", "--fleet-out", "out.json", "--loss", "nan"), {"p.yaml": POSES},
        "--loss", None, ("nan is not a finite number",), output=False),  # click's range let it through: a traceback
    Bad("emulate-latency-inf", ("emulate", "p.yaml", "--fleet-out", "out.json", "--latency", "inf"),
        {"p.yaml": POSES}, "--latency", None, ("inf is not a finite number",), output=False),  # no datagram arrived
    Bad("emulate-no-modules", ("emulate", "p.yaml", "--fleet-out", "out.json"), {"p.yaml": "modules: {}\n"},
        "p.yaml:1", "modules", ("a mapping has 0 entries", "at least 1"), output=False),  # a traceback (IndexError)
    Bad("emulate-unwritable-fleet-file", ("emulate", "p.yaml", "--fleet-out", "p.yaml/out.json"), {"p.yaml": POSES},
        "p.yaml/out.json", "--fleet-out", ("cannot write",), output=False),  # a traceback, modules up, no file
    Bad("simulate-pose-noise-nan", ("simulate", "plan.json", "--pose-noise", "nan"), {}, "--pose-noise", None,
        ("nan is not a finite number",)),  # a traceback (the report's JSON) after the whole run
    Bad("execute-max-time-nan", ("execute", "plan.json", "--fleet", "f.yaml", "--max-time", "nan"), {},
        "--max-time", None, ("nan is not a finite number",)),  # a run that never times out
    Bad("plan-speed-nan", ("plan", "t.yaml", "p.yaml", "--speed", "nan"), {"t.yaml": PAIR, "p.yaml": POSES},
        "--speed", None, ("nan is not a finite number",)),  # click's range let it through: a traceback in routing
    Bad("deploy-joint-speed-nan", ("deploy", "plan.json", "--joint-speed", "nan"), {}, "--joint-speed", None,
        ("nan is not a finite number",)),  # a traceback in the deploy planner
    Bad("check-clearance-nan", ("check", "plan.json", "--clearance", "nan"), {}, "--clearance", None,
        ("nan is not a finite number",)),  # every clearance held: the check vouched for any plan
    Bad("check-max-speed-nan", ("check", "plan.json", "--max-speed", "nan"), {}, "--max-speed", None,
        ("nan is not a finite number",)),  # every option of a number range is one type that refuses NaN
    Bad("csv-1e400", ("plot", "sub/r.csv", "--kind", "makespan", "-o", "out.png"), {}, "sub/r.csv:2", "makespan",
        ("inf is not a finite number",), output=False),
    Bad("csv-no-rows-names-its-path", ("plot", "sub/mine.csv", "-o", "out.png"), {}, "sub/mine.csv", None,
        ("nothing to plot",), output=False),
]

WALKER = EXAMPLES / "reconfigure-walker-to-arm"
RECONFIGURE = ("reconfigure", WALKER / "initial.yaml", WALKER / "goal.yaml", "--poses", "p.yaml")
CHAIN = "modules: [" + ", ".join(map(str, range(1500))) + "]\nconnections:\n" + "".join(
    f"  - {{a: {i}, face_a: T, b: {i + 1}, face_b: B}}\n" for i in range(1499))
"""1500 modules, each TOP on the next one's BOTTOM: with itself, (n - 1)^2 = 2,247,001 pairs of connections."""

RECONFIGURATIONS = [  # the floor of smores reconfigure --poses was not held to smores plan's rule
    Bad("reconfigure-helper-id-clash", RECONFIGURE, {"p.yaml": "modules:\n  3: {x: 0, y: 0, theta: 0}\nhelpers:\n"
                                                            "  '5': {x: 2, y: 0, theta: 0}\n"},
        "p.yaml:4", "helpers.5", ("helper id '5' clashes with module id 5",)),
    Bad("reconfigure-helper-far", RECONFIGURE, {"p.yaml": "modules:\n  3: {x: 0, y: 0, theta: 0}\nhelpers:\n"
                                                       "  H: {x: 900, y: 0, theta: 0}\n"},
        "p.yaml:4", "helpers.H", ("the floor spans 900.2 m", "1000 module widths (80 m)")),
    Bad("reconfigure-two-long-chains", ("reconfigure", "i.yaml", "g.yaml"), {"i.yaml": CHAIN, "g.yaml": CHAIN},
        "i.yaml:2", "connections", ("2247001 pairs", "more than 2000000")),  # mapped in 1 GB; 10,000: some 45 GB
    Bad("reconfigure-two-widths", ("reconfigure", "i.yaml", "g.yaml"),  # planned with the goal's width before
        {"i.yaml": "modules: [0, 1]\nmodule_width: 0.08\nconnections:\n  - {a: 0, face_a: T, b: 1, face_b: B}\n",
         "g.yaml": "modules: [0, 1]\nmodule_width: 0.1\nconnections:\n  - {a: 0, face_a: L, b: 1, face_b: B}\n"},
        "i.yaml:2", "module_width", ("0.08 m wide and the goal's 0.1 m", "the same module_width in both")),
]

BAD = NUMBERS + SHAPES + IDS + EMULATOR_AND_PLOTS + RECONFIGURATIONS
assert len({b.id for b in BAD}) == len(BAD)

CSV_HEADER = ("run_id,instance,n,helpers,poses,seed,mode,run,pose_noise,heading_noise,success,groups,actions,"
              "planned_makespan,makespan,docked,retries,planning_time,wall_time,realtime_factor,error,message\n")


def _csv_files(folder: Path) -> None:
    row = "a/s0-paper,a,2,0,file,0,paper,plan,0.0,0.0,true,1,1,12.5,1e400,,,0.01,0.02,,,\n"
    _write(folder, {"sub/r.csv": CSV_HEADER + row, "sub/mine.csv": CSV_HEADER,
                    "sub/ok.csv": CSV_HEADER + row.replace("1e400", "12.5")})


def _plan_text(plan) -> str:
    made = plan.result()
    assert made.rc == 0, made.err
    return made.out


def _unfolded(folder: Path, width: str = "0.08") -> None:
    made = run(["unfold", "t.yaml"], _write(folder, {"t.yaml": PAIR}))
    assert made.rc == 0, made.err
    doc = made.out.replace('"module_width": 0.08', f'"module_width": {width}')
    (folder / "u.json").write_text(doc, encoding="utf-8")


def _renamed_module(plan_text: str) -> str:
    """The plan with its first module's floor id too long for the protocol."""
    doc = json.loads(plan_text)
    doc["initial"]["modules"][0]["id"] = LONG_ID
    return json.dumps(doc)


# files made from the plan (the routed mobile-manipulator) or by smores itself, per case
DERIVED = {
    "json-1e400": lambda folder, plan: _unfolded(folder, "1e400"),
    "bomb-assign-poses": lambda folder, plan: _unfolded(folder),
    "json-1e400-unchecked-field": lambda folder, plan: _write(folder, {"plan.json": re.sub(
        r'"assignment_cost": [^,\n]+', '"assignment_cost": 1e400', _plan_text(plan), count=1)}),
    "bomb-execute-fleet": lambda folder, plan: _write(folder, {"plan.json": _plan_text(plan)}),
    "check-clearance-nan": lambda folder, plan: _write(folder, {"plan.json": _plan_text(plan)}),
    "check-max-speed-nan": lambda folder, plan: _write(folder, {"plan.json": _plan_text(plan)}),
    "long-fleet-id": lambda folder, plan: _write(folder, {"plan.json": _plan_text(plan)}),
    "long-plan-id": lambda folder, plan: _write(folder, {"long.json": _renamed_module(_plan_text(plan))}),
    "json-duplicate-key": lambda folder, plan: _write(folder, {"dup.json": _plan_text(plan).replace(
        '{\n  "format"', '{\n  "name": "x",\n  "format"', 1)}),
    "csv-1e400": lambda folder, plan: _csv_files(folder),
    "csv-no-rows-names-its-path": lambda folder, plan: _csv_files(folder),
}


def _bad(case: Bad, folder: Path, plan) -> Result:
    _write(folder, case.files)
    if case.id in DERIVED:
        DERIVED[case.id](folder, plan)
    args = case.args + (("-o", "out.json") if case.output and "-o" not in case.args else ())
    return run(args, folder)


MM = EXAMPLES / "mobile-manipulator"


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Launch every invocation of this module at once; ``jobs[name].result()`` waits for one."""
    pool = ThreadPoolExecutor(max_workers=(os.cpu_count() or 2) + 2)
    futures = {}
    plan = futures["plan"] = pool.submit(run, ["plan", MM / "topology.yaml", MM / "poses.yaml"], MM)
    for case in BAD:
        futures[case.id] = pool.submit(_bad, case, tmp_path_factory.mktemp(case.id), plan)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize("case", BAD, ids=[b.id for b in BAD])
def test_hostile_input_is_one_clear_line(jobs, case):
    r = jobs[case.id].result()
    assert_error(r, case.where, case.field, *case.says)
    if case.output:
        assert_no_output_file(r.folder)
    assert not list(r.folder.glob("out*")), "no output: no fleet file, image or results folder"


def test_the_same_id_rule_and_message_in_plan_and_emulate(jobs):
    plan, emulate = (jobs[k].result().err.split(": ", 3)[-1] for k in ("clash-plan", "clash-emulate"))
    assert plan == emulate


def test_headings_are_wrapped_at_load(tmp_path):
    poses = _poses_with("x: 0.3, y: 0.0, theta: 0.0", "x: 0.3, y: 0.0, theta: 7.5")
    r = run(["plan", "t.yaml", "p.yaml", "--no-routes"], _write(tmp_path, {"t.yaml": PAIR, "p.yaml": poses}))
    assert r.rc == 0, r.err
    theta = {m["id"]: m["theta"] for m in json.loads(r.raw)["initial"]["modules"]}["b"]
    assert -math.pi < theta <= math.pi and math.isclose(theta, 7.5 - 2 * math.pi)


@pytest.mark.parametrize("path", ["/dev/zero", "fifo"])
def test_a_device_or_pipe_in_an_experiment_fails_its_runs_not_the_machine(tmp_path, path):
    _write(tmp_path, {"e.yaml": f"routes: false\ninstances:\n  - {{name: a, topology: {path}, poses: p.yaml}}\n",
                      "p.yaml": POSES})
    os.mkfifo(tmp_path / "fifo")  # nobody writes to it: opening it would wait forever
    r = run(["batch", "e.yaml", "-o", "out"], tmp_path)
    assert r.rc == 0 and "Traceback" not in r.err, r.err
    [row] = list(csv.DictReader(io.StringIO((tmp_path / "out" / "results.csv").read_text())))
    assert row["success"] == "false" and path in row["message"] and "not a regular file" in row["message"]


def test_a_symbolic_link_loop_in_an_experiment_fails_its_run_not_the_batch(tmp_path):
    """Naming the run's folder resolved the link: a traceback (RuntimeError: Symlink loop)."""
    _write(tmp_path, {"e.yaml": "routes: false\ninstances:\n  - {name: a, topology: loop.yaml, poses: p.yaml}\n",
                      "p.yaml": POSES})
    os.symlink("loop.yaml", tmp_path / "loop.yaml")
    r = run(["batch", "e.yaml", "-o", "out"], tmp_path)
    assert r.rc == 0 and "Traceback" not in r.err, r.err
    [row] = list(csv.DictReader(io.StringIO((tmp_path / "out" / "results.csv").read_text())))
    assert row["success"] == "false" and "loop.yaml: cannot read" in row["message"], row


def test_a_failing_batch_leaves_whole_run_folders_and_no_stale_table(tmp_path):
    first = "routes: false\ninstances:\n  - {name: a, topology: t.yaml, poses: p.yaml}\n"
    _write(tmp_path, {"e.yaml": first, "t.yaml": PAIR, "p.yaml": POSES})
    r = run(["batch", "e.yaml", "-o", "out"], tmp_path)
    assert r.rc == 0, r.err
    assert (tmp_path / "out" / "results.csv").exists()
    (tmp_path / "e.yaml").write_text(first + "  - {name: b, topology: t.yaml, poses: p.yaml}\n")
    (tmp_path / "out" / "b").write_text("a file where run b's folder must go\n")
    r = run(["batch", "e.yaml", "-o", "out"], tmp_path)
    assert_error(r, "out/b/s0-unrouted", "--output", "cannot write the run's folder")
    out = tmp_path / "out"
    assert not (out / "results.csv").exists() and not (out / "summary.md").exists()
    assert (out / "a" / "s0-unrouted" / "row.json").exists()
    assert not [p for p in out.rglob(".*") if p.name.endswith(".tmp")], "no temporary folder is left"


def test_emulate_removes_its_fleet_file_when_it_stops(tmp_path):
    _write(tmp_path, {"p.yaml": POSES})
    proc = subprocess.Popen([str(SMORES), "emulate", "p.yaml", "--fleet-out", "fleet.yaml"], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=interruptible)  # noqa: PLW1509 - SIGINT at its default in the child
    try:
        deadline = time.monotonic() + HANG_GUARD
        while not (tmp_path / "fleet.yaml").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (tmp_path / "fleet.yaml").exists(), proc.communicate(timeout=10)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == 0, err
    assert not (tmp_path / "fleet.yaml").exists(), "a fleet file outlived its fleet"


def test_execute_names_the_fleet_file_when_the_fleet_is_not_up(jobs, tmp_path):
    plan = jobs["plan"].result()
    assert plan.rc == 0, plan.err
    doc = json.loads(plan.raw)
    ids = [m["id"] for m in doc["initial"]["modules"] + doc["initial"]["helpers"]]
    fleet = {"modules": {m: {"host": "127.0.0.1", "port": 9} for m in ids}, "mocap": {"host": "127.0.0.1", "port": 9}}
    _write(tmp_path, {"plan.json": plan.out, "fleet.yaml": yaml.safe_dump(fleet)})
    r = run(["execute", "plan.json", "--fleet", "fleet.yaml", "-o", "report.json"], tmp_path)
    assert_error(r, "fleet.yaml", None, "did not come up")


def test_timeline_of_a_run_cut_short_by_max_time(jobs, tmp_path):
    plan = jobs["plan"].result()
    assert plan.rc == 0, plan.err
    _write(tmp_path, {"plan.json": plan.out})
    sim = run(["simulate", "plan.json", "--max-time", "5", "--log", "run.mcap", "-o", "report.json"], tmp_path)
    assert sim.rc == 1 and "--max-time" in sim.err, sim.err
    assert any(a["start"] is None for a in json.loads((tmp_path / "report.json").read_text())["actions"])
    r = run(["plot", "run.mcap", "--kind", "timeline", "-o", "timeline.png"], tmp_path)
    assert r.rc == 0 and r.err == "", r.err
    assert (tmp_path / "timeline.png").read_bytes().startswith(b"\x89PNG")


@pytest.mark.parametrize("command", ["validate", "plot"])
def test_an_output_that_is_a_pipe_or_device_is_written_not_replaced(tmp_path, command):
    """``-o /dev/null`` must not replace the device by a file (an atomic write's rename would): a named pipe
    stands in for it here."""
    _write(tmp_path, {"t.yaml": PAIR})
    _csv_files(tmp_path)
    fifo = tmp_path / "out-pipe"  # no suffix: a plot of it is a PNG
    os.mkfifo(fifo)
    got = {}
    reader = ThreadPoolExecutor(max_workers=1).submit(lambda: got.setdefault("data", fifo.read_bytes()))
    args = ["validate", "t.yaml"] if command == "validate" else ["plot", "sub/ok.csv", "--kind", "makespan"]
    try:
        r = run([*args, "-o", fifo], tmp_path)
    finally:
        if not reader.done():  # smores never opened it: let the reader see the end of the pipe
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.result(timeout=HANG_GUARD)
    assert r.rc == 0, r.err
    assert fifo.is_fifo(), "the pipe was replaced by a file"
    assert got["data"].startswith(b"{" if command == "validate" else b"\x89PNG")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out-pipe", "sub", "t.yaml"], "no temporary file left"


# --------------------------------------------------------------------------- plans edited by hand (fuzz audit)


def _edited(plan_text: str, edit) -> str:
    doc = json.loads(plan_text)
    edit(doc)
    return json.dumps(doc)


def _set(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


OFF_THE_FLOOR = {  # id: (edit of the routed mobile-manipulator plan, field, what the line says)
    "route-missing": (lambda d: d["routes"].pop("3"), "routes", ("module 3 has no route",)),
    "no-schedule": (lambda d: d.pop("schedule"), "schedule", ("is not scheduled",)),
    "action-of-no-module": (lambda d: _set(d, ["groups", 0, "actions", 0, "module"], 99),
                            "groups[0].actions[0].module", ("99 is not a module of the floor",)),
    "action-id-of-another-type": (lambda d: _set(d, ["groups", 0, "actions", 0, "module"], "0"),
                                  "groups[0].actions[0].module", ("'0' is not a module", "1 and '1' differ")),
    "root-docks": (lambda d: d["groups"][0]["actions"][0].update(module=1, to=0), "groups[0].actions[0].module",
                   ("other than the root module",)),
    "scheduled-helper-off-the-floor": (lambda d: d["schedule"][0].update(helper="ZZ", pickup=1, release=2),
                                       "schedule[0]", ("with helper 'ZZ'",)),
    "helper-without-pickup": (lambda d: [d["groups"][0]["actions"][0].update(helper="H"),
                                         d["schedule"][0].update(helper="H"),
                                         d["initial"]["helpers"].append({"id": "H", "x": 1, "y": 1, "theta": 0}),
                                         d["routes"].__setitem__("H", [[0, 1, 1, 0]])],
                              "schedule[0]", ("no pickup and release",)),
    "far-start": (lambda d: _set(d, ["initial", "modules", 0, "x"], 900.0), "modules.0", ("the floor spans",)),
    "start-1e308": (lambda d: _set(d, ["initial", "modules", 0, "x"], 1.0e308), "initial.modules[0].x",
                    ("1e+308 is out of range", "from -1000 to 1000")),
    "helper-id-clash": (lambda d: d["initial"]["helpers"].append({"id": "1", "x": 1, "y": 1, "theta": 0}),
                        "helpers.1", ("helper id '1' clashes with module id 1",)),
}


@pytest.mark.parametrize("case", OFF_THE_FLOOR, ids=list(OFF_THE_FLOOR))
def test_simulating_a_plan_that_names_ids_off_its_floor_is_one_line(jobs, tmp_path, case):
    edit, field, says = OFF_THE_FLOOR[case]
    _write(tmp_path, {"plan.json": _edited(_plan_text(jobs["plan"]), edit)})
    r = run(["simulate", "plan.json", "--engine", "ideal", "--log", "run.mcap", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", field, *says)
    assert_no_output_file(tmp_path)
    assert not (tmp_path / "run.mcap").exists(), "refused before the log is opened"


@pytest.mark.parametrize("case", ["action-of-no-module", "far-start"])
def test_routing_a_plan_that_names_ids_off_its_floor_is_one_line(jobs, tmp_path, case):
    edit, field, says = OFF_THE_FLOOR[case]
    _write(tmp_path, {"plan.json": _edited(_plan_text(jobs["plan"]), edit)})
    r = run(["route", "plan.json", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", field, *says)
    assert_no_output_file(tmp_path)


def _first_turn_row(d):
    """The route and row index of the routed plan's first row whose heading differs from the row before."""
    for e, rows in d["routes"].items():
        for i in range(1, len(rows)):
            if rows[i][3] != rows[i - 1][3]:
                return e, i
    raise AssertionError("no route turns")


@pytest.mark.parametrize("case, says", [
    ("start-x-1e308", "1e+308 is out of range"),  # the check's k-d tree overflowed
    ("route-heading-1e9", "1000000000.0 is out of range"),  # swept at this heading the check never ended
    ("route-x-1e308", "1e+308 is out of range"),
])
def test_checking_a_plan_with_absurd_numbers_is_one_line(jobs, tmp_path, case, says):
    doc = json.loads(_plan_text(jobs["plan"]))
    if case == "start-x-1e308":
        doc["initial"]["modules"][0]["x"], field = 1.0e308, "initial.modules[0].x"
    else:
        e, i = _first_turn_row(doc)
        column = 3 if "heading" in case else 1
        doc["routes"][e][i][column], field = (1.0e9 if column == 3 else 1.0e308), f"routes.{e}[{i}][{column}]"
    _write(tmp_path, {"plan.json": json.dumps(doc)})
    r = run(["check", "plan.json", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", field, says, "from -1000")
    assert_no_output_file(tmp_path)


@pytest.mark.parametrize("x", [1.0e6, 1.0e308])
def test_routing_a_plan_with_a_target_moved_away_is_one_line(jobs, tmp_path, x):
    doc = json.loads(_plan_text(jobs["plan"]))
    moved = next(m for m in doc["targets"] if m != str(doc["root"]["module"]))
    doc["targets"][moved]["x"] = x  # the routing grid covered it: routing hung (1e6) or overflowed (1e308)
    _write(tmp_path, {"plan.json": json.dumps(doc)})
    r = run(["route", "plan.json", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", f"targets.{moved}", "is not where the unfolding puts it")
    assert_no_output_file(tmp_path)


def test_a_reconfiguration_with_an_unknown_face_is_one_line(tmp_path):
    walker = EXAMPLES / "reconfigure-walker-to-arm"
    _write(tmp_path, {"p.yaml": "modules:\n  3: {x: 0, y: 0, theta: 0}\n"})
    made = run(["reconfigure", walker / "initial.yaml", walker / "goal.yaml", "--poses", "p.yaml"], tmp_path)
    assert made.rc == 0, made.err
    _write(tmp_path, {"plan.json": _edited(made.out, lambda d: _set(d, ["undock", 0, "face"], "X"))})
    r = run(["simulate", "plan.json", "--engine", "ideal", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", "undock[0].face", "'X' is not a face", "TOP, BOTTOM, LEFT or RIGHT")
    assert_no_output_file(tmp_path)


def test_a_deploy_phase_of_a_module_off_the_topology_is_one_line(tmp_path):
    walker = EXAMPLES / "walker-standing"
    made = run(["plan", walker / "topology.yaml", walker / "poses.yaml", "--deploy"], tmp_path)
    assert made.rc == 0, made.err
    _write(tmp_path, {"plan.json": _edited(made.out, lambda d: _set(d, ["deploy", "trajectories", 0, "module"], 99))})
    r = run(["simulate", "plan.json", "--engine", "ideal", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", "deploy.trajectories[0].module", "99 is not a module of the topology")
    assert_no_output_file(tmp_path)


@pytest.mark.parametrize("field", ["duration", "trajectories[0].samples[1][0]"])
def test_a_deploy_phase_longer_than_a_day_is_one_line(tmp_path, field):
    walker = EXAMPLES / "walker-standing"
    made = run(["plan", walker / "topology.yaml", walker / "poses.yaml", "--deploy"], tmp_path)
    assert made.rc == 0, made.err

    def edit(d):
        if field == "duration":
            d["deploy"]["duration"] = 1.0e308  # simulate's deploy clock overflowed
        else:
            d["deploy"]["trajectories"][0]["samples"][1][0] = 1.0e308
    _write(tmp_path, {"plan.json": _edited(made.out, edit)})
    r = run(["simulate", "plan.json", "--engine", "ideal", "-o", "out.json"], tmp_path)
    assert_error(r, "plan.json", f"deploy.{field}", "1e+308 is out of range", "86400")
    assert_no_output_file(tmp_path)


@pytest.mark.parametrize("column", ["instance", "mode", "success"])
def test_a_results_row_without_its_instance_mode_or_success_is_one_line(tmp_path, column):
    cells = next(csv.reader(["a/s0-paper,a,2,0,file,0,paper,plan,0.0,0.0,true,1,1,12.5,12.5,,,0.01,0.02,,,"]))
    row = dict(zip(next(csv.reader([CSV_HEADER])), cells))
    row[column] = ""
    _write(tmp_path, {"r.csv": CSV_HEADER + ",".join(row.values()) + "\n"})
    r = run(["plot", "r.csv", "--kind", "makespan", "-o", "out.png"], tmp_path)
    assert_error(r, "r.csv:2", column, "the value is empty")
    assert not (tmp_path / "out.png").exists()


# --------------------------------------------------------------------------- fleet files (fuzz audit, part 2)


def _fleet_text(plan_text: str, first: str = "{host: 127.0.0.1, port: 9}", extra: str = "") -> str:
    """A fleet file of every module and helper of the plan, the first one's endpoint ``first`` (line 2)."""
    doc = json.loads(plan_text)
    ids = [m["id"] for m in doc["initial"]["modules"] + doc["initial"]["helpers"]]
    lines = [f"  {ids[0]}: {first}\n"] + [f"  {m}: {{host: 127.0.0.1, port: 9}}\n" for m in ids[1:]]
    return "modules:\n" + "".join(lines) + extra + "mocap: {host: 127.0.0.1, port: 9}\n"


@pytest.mark.parametrize("case, first, extra, field, says", [
    # a host name IDNA cannot encode (a label of 64 characters) was a traceback (UnicodeError)
    ("idna", "{host: " + "a" * 64 + ".com, port: 9}", "", "host", ("cannot resolve", "label empty or too long")),
    # these named the plan, not the fleet file
    ("ipv6", "{host: '::1', port: 9}", "", "host", ("cannot resolve '::1'", "an IPv4 address")),
    ("port-9.0", "{host: 127.0.0.1, port: 9.0}", "", "port", ("9.0 has the wrong type", "an integer")),
    ("id-clash", "{host: 127.0.0.1, port: 9}", "  '0': {host: 127.0.0.1, port: 9}\n", None,
     ("module id '0' clashes with module id 0",)),
])
def test_a_bad_fleet_file_is_one_line_naming_it(jobs, tmp_path, case, first, extra, field, says):
    plan = _plan_text(jobs["plan"])
    assert json.loads(plan)["initial"]["modules"][0]["id"] == 0
    _write(tmp_path, {"plan.json": plan, "f.yaml": _fleet_text(plan, first, extra)})
    r = run(["execute", "plan.json", "--fleet", "f.yaml", "--log", "run.mcap", "-o", "out.json"], tmp_path)
    if field is None:
        assert_error(r, "f.yaml:9", "modules.0", *says)
    else:
        assert_error(r, "f.yaml:2", f"modules.0.{field}", *says)
    assert_no_output_file(tmp_path)
    assert not (tmp_path / "run.mcap").exists(), "refused before the log is opened"


@pytest.mark.parametrize("command, option, value, says", [
    # numpy refuses a negative seed: a traceback once the run began
    (("emulate", "p.yaml", "--fleet-out", "fleet.yaml"), "--seed", "-1", "-1 is not in the range 0<=x<=4294967295"),
    (("simulate", "plan.json"), "--seed", "-1", "-1 is not in the range 0<=x<=4294967295"),
    # motion-capture noise of 1e308 m overflowed (RuntimeWarnings on stderr); an experiment's is at most 1
    (("simulate", "plan.json"), "--pose-noise", "1e308", "1e+308 is not in the range 0<=x<=1"),
    (("simulate", "plan.json"), "--heading-noise", "1e308", "1e+308 is not in the range 0<=x<=1"),
    (("execute", "plan.json", "--fleet", "f.yaml"), "--max-time", "1e308", "1e+308 is not in the range 0<x<=86400"),
])
def test_an_option_out_of_its_range_is_refused_by_click(tmp_path, command, option, value, says):
    r = run([*command, option, value], _write(tmp_path, {"p.yaml": POSES}))
    assert r.rc == 2 and "Traceback" not in r.err, r.err
    assert f"Invalid value for '{option}': {says}" in r.err, r.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


@pytest.mark.parametrize("address, says", [
    ("garbage", "missing port number"),  # a traceback of Client.__del__ after the line, 20 s later
    ("tcp://127.0.0.1:99999", "port 99999 is not in 1..65535"),
])
def test_a_scheduler_address_that_is_no_address_is_one_line(tmp_path, address, says):
    pytest.importorskip("distributed")
    _write(tmp_path, {"e.yaml": EXPERIMENT_INSTANCE})
    r = run(["batch", "e.yaml", "-o", "out", "--scheduler", address], tmp_path)
    assert_error(r, "--scheduler", None, f"{address!r} is not a scheduler address", says)
    assert not (tmp_path / "out").exists()


def test_emulate_serves_more_modules_than_select_can_watch(tmp_path):
    """1100 modules, one socket each: ``select()`` refuses descriptors past 1023, and the emulator stopped at once
    after writing its fleet file; the last module must answer a Wheel command."""
    from smores_cli.execution.link import protocol

    n = 1100
    _write(tmp_path, {"p.yaml": "modules:\n" + "".join(f"  m{i}: {{x: {0.2 * (i % 50):.1f}, y: {0.2 * (i // 50):.1f}, "
                                                        "theta: 0}\n" for i in range(n))})
    proc = subprocess.Popen([str(SMORES), "emulate", "p.yaml", "--fleet-out", "fleet.yaml"], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=interruptible)  # noqa: PLW1509 - SIGINT at its default in the child
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        deadline = time.monotonic() + HANG_GUARD
        while not (tmp_path / "fleet.yaml").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (tmp_path / "fleet.yaml").exists(), proc.communicate(timeout=10)
        last = max(yaml.safe_load((tmp_path / "fleet.yaml").read_text())["modules"].items(),
                   key=lambda kv: kv[1]["port"])
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.2)
        answered = False
        for seq in range(1, 51):  # 10 s at most
            sock.sendto(protocol.encode(str(last[0]), seq, protocol.Wheel(0.0, 0.0)), ("127.0.0.1", last[1]["port"]))
            try:
                reply = protocol.decode(sock.recvfrom(65535)[0])
            except TimeoutError:
                continue
            answered = isinstance(reply.body, protocol.State) and reply.module == str(last[0])
            if answered:
                break
        assert answered and proc.poll() is None, "the last module did not answer"
    finally:
        sock.close()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == 0 and "Traceback" not in err.decode(), err.decode()


# --------------------------------------------------------------------------- a reconfiguration's initial connections


@pytest.fixture(scope="module")
def reconfiguration(tmp_path_factory):
    """The routed walker-to-arm reconfiguration plan (module 3 at the origin), as text."""
    folder = _write(tmp_path_factory.mktemp("reconfiguration"), {"p.yaml": "modules:\n  3: {x: 0, y: 0, theta: 0}\n"})
    made = run([*RECONFIGURE, "-o", "plan.json"], folder)
    assert made.rc == 0, made.err
    return (folder / "plan.json").read_text(encoding="utf-8")


def _first_connection(**edit):
    return lambda cs: cs[0].update(edit)


INITIAL_CONNECTIONS = {  # id: (edit of initial_connections, [0] being 3 TOP - 1 BOTTOM; field, what the line says)
    "off-the-floor": (_first_connection(a=99), "initial_connections[0].a", "99 is not a module of the floor"),
    "id-of-another-type": (_first_connection(a="3"), "initial_connections[0].a", "'3' and 3 differ"),
    "to-itself": (_first_connection(b=3), "initial_connections[0]", "module 3 is connected to itself"),
    "faces-apart": (_first_connection(b=11), "initial_connections[0]",
                    "do not put face TOP of 3 against face BOTTOM of 11"),
    "a-face-twice": (lambda cs: cs.append(dict(cs[0])), "initial_connections[10].face_a",
                     "face TOP of module 3 is in two initial connections (also initial_connections[0])"),
}


@pytest.mark.parametrize("command", ["simulate", "emulate"])
@pytest.mark.parametrize("case", INITIAL_CONNECTIONS, ids=list(INITIAL_CONNECTIONS))
def test_initial_connections_the_floor_cannot_hold_are_one_line(reconfiguration, tmp_path, case, command):
    """PyBullet's world refused them with a traceback (KeyError, ValueError); the emulator started connected
    modules that are not there, or apart."""
    edit, field, says = INITIAL_CONNECTIONS[case]
    doc = json.loads(reconfiguration)
    assert doc["initial_connections"][0] == {"a": 3, "face_a": "TOP", "b": 1, "face_b": "BOTTOM"}
    assert len(doc["initial_connections"]) == 10
    edit(doc["initial_connections"])
    _write(tmp_path, {"plan.json": json.dumps(doc)})
    args = (["simulate", "plan.json", "-o", "out.json"] if command == "simulate"
            else ["emulate", "--plan", "plan.json", "--fleet-out", "out.json"])
    r = run(args, tmp_path)
    assert_error(r, "plan.json", field, says)
    assert_no_output_file(tmp_path)


def test_emulate_names_the_plan_of_a_bad_initial_connection(reconfiguration, tmp_path):
    doc = json.loads(reconfiguration)
    doc["initial_connections"][0]["face_a"] = "X"  # the line had no file
    _write(tmp_path, {"plan.json": json.dumps(doc)})
    r = run(["emulate", "--plan", "plan.json", "--fleet-out", "out.json"], tmp_path)
    assert_error(r, "plan.json", "initial_connections[0].face_a", "'X' is not a face")
    assert_no_output_file(tmp_path)
