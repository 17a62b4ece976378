"""Planning benchmark: ``smores plan`` end to end on random instances of growing size.

Run as ``make bench``, i.e. ``.venv/bin/python bench/bench_plan.py``.

For each size n (``--sizes``) a random valid instance is generated with
:func:`smores_cli.experiments.generation.random_topology` and
:func:`smores_cli.experiments.generation.random_floor` (two helpers) and written, before
any timing starts, as the user-facing ``topology.yaml`` and ``poses.yaml`` in a
temporary directory.  Then:

* **plan wall s** - wall-clock seconds (``time.perf_counter``) of the real CLI,
  ``smores plan topology.yaml poses.yaml --no-routes -o plan.json`` (no routes:
  ``bench_routes.py`` measures those), run as a child process:
  interpreter start-up, imports, YAML parsing and schema checks, validation,
  root search, unfolding, assignment, sequencing and writing the JSON.  The
  CLI is run ``max(2, --repeat)`` times; the best (smallest) time is reported.
* **peak RSS MiB** - the child's peak resident set size, from ``os.wait4``
  (``ru_maxrss`` is KiB on Linux), in MiB (2**20 bytes); the largest over the runs.
* **assign s** - seconds of :func:`smores_cli.core.assignment.assign` alone, in this
  process, on the same instance already validated and unfolded (best of
  ``--repeat``).  The lazily imported solver module (POT) is imported before
  timing, so this is the algorithm's cost only; the CLI pays the import too.
* **groups** - number of parallel action groups in the plan (Algorithm 2).
* **deterministic** - ``yes`` if every CLI run wrote a byte-identical plan.
  Each run is a fresh interpreter with its own hash seed.

Progress goes to stderr; a Markdown table followed by the targets of the
planning targets (1000 modules <= 1.5 s; 5000 modules <= 20 s with <= 2 GiB
peak RSS, both wall time of ``smores plan``) goes to stdout and, with
``--out``, to a Markdown file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from smores_cli.core.assignment import assign
from smores_cli.core.model import Floor, Poses, Topology
from smores_cli.core.validation import validate
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology

HELPERS = 2
"""Helping modules on the floor (LEFT/RIGHT docks need one, Sec. 5.3.3)."""

TARGETS = (
    # (modules, max plan wall seconds, max peak RSS MiB or None)
    (1000, 1.5, None),
    (5000, 20.0, 2048.0),
)
"""The planning targets."""


@dataclass
class Result:
    """Measurements for one instance size."""

    modules: int
    wall_s: float
    rss_mib: float
    assign_s: float
    groups: int
    deterministic: bool


# --------------------------------------------------------------------------- instance files


def topology_document(topology: Topology) -> dict:
    """A topology in the user-facing YAML layout (``examples/*/topology.yaml``)."""
    connections = []
    for c in topology.connections:
        row = {"a": c.a, "face_a": c.face_a.value, "b": c.b, "face_b": c.face_b.value}
        if c.orientation is not None:
            row["orientation"] = int(c.orientation)
        connections.append(row)
    return {"name": topology.name, "module_width": float(topology.module_width),
            "modules": list(topology.modules), "connections": connections}


def _pose_block(poses: Poses) -> dict:
    return {m: {"x": float(x), "y": float(y), "theta": float(t)} for m, (x, y, t) in zip(poses.ids, poses.array)}


def poses_document(floor: Floor) -> dict:
    """Floor poses in the user-facing YAML layout (``examples/*/poses.yaml``)."""
    return {"modules": _pose_block(floor.modules), "helpers": _pose_block(floor.helpers)}


def write_yaml(doc: dict, path: Path) -> None:
    """Write ``doc`` with ``yaml.safe_dump`` (key order kept)."""
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")


# --------------------------------------------------------------------------- measuring


def smores_executable() -> str:
    """The ``smores`` entry point next to this interpreter (the venv's), else on PATH."""
    exe = Path(sys.executable).parent / "smores"
    if exe.exists():
        return str(exe)
    found = shutil.which("smores")
    if found is None:
        sys.exit("bench_plan: cannot find the smores executable (is the package installed?)")
    return found


class ChildFailed(SystemExit):
    """A benchmarked child exited non-zero (uncaught, it ends the benchmark with its message)."""


def run_cli(argv: list, stderr_path: Path) -> tuple[float, float]:
    """Run ``argv`` as a child; return ``(wall seconds, peak RSS MiB)``.

    The child's stderr goes to ``stderr_path`` (a pipe could fill up and stall it
    while we block in ``wait4``).  If it fails, its stderr is copied to ours and
    :class:`ChildFailed` is raised.
    """
    with open(stderr_path, "wb") as err:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)  # we reaped it; tell Popen
    if proc.returncode != 0:
        sys.stderr.write(stderr_path.read_text(encoding="utf-8", errors="replace"))
        raise ChildFailed(f"bench_plan: {' '.join(map(str, argv))} exited with {proc.returncode}")
    return wall, usage.ru_maxrss / 1024.0  # KiB -> MiB on Linux


def time_assignment(topology: Topology, floor: Floor, repeat: int) -> float:
    """Best-of-``repeat`` seconds of :func:`assign` on an already unfolded topology."""
    import ot  # noqa: F401  -- assign imports POT lazily for large n; keep the import out of the timing

    unfolding = validate(topology)
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        assign(unfolding, floor)
        best = min(best, time.perf_counter() - start)
    return best


def count_groups(plan_path: Path) -> int:
    """Number of parallel groups in a ``smores.plan/1`` document."""
    return len(json.loads(plan_path.read_text(encoding="utf-8"))["groups"])


def bench_size(n: int, seed: int, repeat: int, smores: str, workdir: Path) -> Result:
    """Generate, write and plan one instance of ``n`` modules."""
    topology = random_topology(n, seed)
    if len(topology.modules) != n:
        sys.exit(f"bench_plan: random_topology({n}, {seed}) grew only {len(topology.modules)} modules")
    floor = random_floor(n, seed, helpers=HELPERS)
    topo_path, poses_path = workdir / f"topology-{n}.yaml", workdir / f"poses-{n}.yaml"
    write_yaml(topology_document(topology), topo_path)
    write_yaml(poses_document(floor), poses_path)

    walls, rss, outputs = [], [], []
    for run in range(max(2, repeat)):
        out = workdir / f"plan-{n}-{run}.json"
        wall, peak = run_cli([smores, "plan", str(topo_path), str(poses_path), "--no-routes", "-o", str(out)],
                             workdir / f"stderr-{n}-{run}.txt")
        walls.append(wall)
        rss.append(peak)
        outputs.append(out.read_bytes())
        print(f"  n={n} run {run + 1}: {wall:.3f} s, {peak:.1f} MiB", file=sys.stderr, flush=True)
    deterministic = all(o == outputs[0] for o in outputs[1:])
    groups = count_groups(workdir / f"plan-{n}-0.json")

    assign_s = time_assignment(topology, floor, repeat)
    print(f"  n={n} assign: {assign_s:.3f} s", file=sys.stderr, flush=True)
    return Result(n, min(walls), max(rss), assign_s, groups, deterministic)


# --------------------------------------------------------------------------- report


def report(results: list, seed: int, repeat: int) -> str:
    """The Markdown table of ``results`` and the targets."""
    lines = [
        (f"seed {seed}, {HELPERS} helpers, best of {max(2, repeat)} CLI runs; "
        f"Python {platform.python_version()}, {os.cpu_count()} CPUs, {platform.machine()}"),
        "",
        "| modules | plan wall s | peak RSS MiB | assign s | groups | deterministic |",
        "|--------:|------------:|-------------:|---------:|-------:|:-------------:|",
    ]
    for r in results:
        lines.append(f"| {r.modules} | {r.wall_s:.3f} | {r.rss_mib:.1f} | {r.assign_s:.3f} | {r.groups} | "
                     f"{'yes' if r.deterministic else 'no'} |")
    lines += ["", "Targets:", ""]
    by_size = {r.modules: r for r in results}
    for n, max_wall, max_rss in TARGETS:
        goal = f"{n} modules <= {max_wall:g} s" + (f" with <= {max_rss / 1024:g} GiB" if max_rss else "")
        r = by_size.get(n)
        if r is None:
            lines.append(f"- {goal}: not measured")
            continue
        met = r.wall_s <= max_wall and (max_rss is None or r.rss_mib <= max_rss)
        got = f"{r.wall_s:.2f} s" + (f", {r.rss_mib:.0f} MiB" if max_rss else "")
        lines.append(f"- {goal}: {'met' if met else 'not met'} ({got})")
    return "\n".join(lines) + "\n"


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,1000,2000,5000",
                        help="comma-separated module counts (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random instances (default: %(default)s)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="timed runs per size; the CLI always runs at least twice (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="also write the Markdown report here")
    args = parser.parse_args(argv)
    try:
        args.sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if not args.sizes or min(args.sizes) < 1:
        parser.error("--sizes must list positive module counts")
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    smores = smores_executable()
    results = []
    with tempfile.TemporaryDirectory(prefix="smores-bench-") as tmp:
        for n in args.sizes:
            print(f"bench_plan: {n} modules ...", file=sys.stderr, flush=True)
            results.append(bench_size(n, args.seed, args.repeat, smores, Path(tmp)))
    text = report(results, args.seed, args.repeat)
    sys.stdout.write(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
        print(f"bench_plan: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
