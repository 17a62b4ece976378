"""Simulation benchmark: headless real-time factor of `smores simulate` (PyBullet world + executive).

Run by ``make bench``.  For the holonomic vehicle (9 modules, Task 2) the whole
plan is simulated; for random trees of ``--sizes`` modules (one helper per
ten) the first ``--window`` simulated seconds, each as ``smores simulate`` runs
it (in process, headless; no log, or with ``--log`` the MCAP log written to a
temporary file).  Reported per case: simulated seconds, wall seconds (from
building the world to closing it and the log: physics, executive, log), and
their ratio, the real-time factor.  Targets (issue 17, with the log on):
>= 30x with 9 modules, >= 10x with 100 modules.  ``--window 0`` runs the
random trees to the end.  ``--engine ideal`` runs the same cases in the ideal
fleet (exact Eq. 4 kinematics, ideal connectors; ``smores simulate --engine
ideal``) instead of PyBullet; issue 17's target for it: >= 1x at 10,000 modules.

``--assemble`` instead runs random trees of ``--assemble-sizes`` modules (one
helper per five, ``--seeds`` instances each) to the end, without and with
motion-capture noise (2 mm, 0.01 rad), two at a time, and reports how many
assemble, the median ratio of simulated to planned makespan, the retries and
the median real-time factor and wall seconds (from building the world to the end, planning excluded).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from smores_cli.execution.executive import execute
from smores_cli.execution.fleet import start_poses
from smores_cli.execution.sim.simulate import ENGINES, simulate
from smores_cli.execution.sim.world import PyBulletWorld
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.io.documents import plan_document
from smores_cli.io.files import load_poses, load_topology
from smores_cli.planning import plan

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run(name: str, p, max_time: float | None, log: bool = False, engine: str = "pybullet") -> str:
    """One case as ``smores simulate`` runs it (``log``: with its MCAP log; ``engine``: its world), as a table row."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        report = simulate(p, plan_document(p), max_time=max_time, log_path=f"{tmp}/run.mcap" if log else None,
                          engine=engine)
        wall = time.perf_counter() - t0
    n = len(p.assignment.floor.modules.ids)
    done = "assembled" if report["success"] else ("window" if max_time else "FAILED: " + report["message"])
    sim = report["sim_time"]
    return f"| {name} | {n} | {sim:.1f} | {wall:.1f} | {sim / wall:.1f} | {done} |"


NOISE = {"none": (0.0, 0.0), "2 mm, 0.01 rad": (0.002, 0.01)}


def assemble_one(job: tuple) -> tuple:
    """One random tree simulated to the end: ``(n, noise, success, makespan/planned, retries, rtf, wall s)``."""
    n, seed, noise = job
    p = plan(random_topology(n, seed), random_floor(n, seed, helpers=max(1, n // 5)), routes=True)
    a = p.assignment
    pose_noise, heading_noise = NOISE[noise]
    with PyBulletWorld(start_poses(p), helpers=a.floor.helpers.ids, module_width=a.unfolding.topology.module_width,
                       seed=seed, pose_noise=pose_noise, heading_noise=heading_noise) as world:
        t0 = time.perf_counter()
        outcome = execute(p, world, max_time=3 * p.choreography.makespan + 120)
        wall = time.perf_counter() - t0
    ratio = outcome.makespan / p.choreography.makespan if outcome.success else None
    return n, noise, outcome.success, ratio, sum(r.retries for r in outcome.actions), outcome.sim_time / wall, wall


def assemble(sizes: list, seeds: int, jobs: int, noises=tuple(NOISE)) -> None:
    print("| modules | noise | assembled | median makespan / planned | retries | median real-time factor "
          "| median wall s |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    work = [(n, seed, noise) for n in sizes for noise in noises for seed in range(seeds)]
    with ProcessPoolExecutor(jobs) as pool:
        rows = []
        for row in pool.map(assemble_one, work):
            rows.append(row)
            print(f"bench_sim: {len(rows)}/{len(work)}: n={row[0]}, {row[1]}: "
                  f"{'assembled' if row[2] else 'FAILED'}, {row[4]} retries", file=sys.stderr, flush=True)
    for n in sizes:
        for noise in noises:
            got = [r for r in rows if r[0] == n and r[1] == noise]
            ok = [r for r in got if r[2]]
            ratio = f"{statistics.median(r[3] for r in ok):.2f}" if ok else "-"
            print(f"| {n} | {noise} | {len(ok)}/{len(got)} | {ratio} | {sum(r[4] for r in got)} | "
                  f"{statistics.median(r[5] for r in got):.1f} | {statistics.median(r[6] for r in got):.0f} |",
                  flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100", help="random tree sizes")
    parser.add_argument("--window", type=float, default=60.0,
                        help="simulated seconds of each random tree (0: to the end)")
    parser.add_argument("--assemble", action="store_true", help="run random trees to the end instead")
    parser.add_argument("--assemble-sizes", default="10,20,40", help="random tree sizes for --assemble")
    parser.add_argument("--seeds", type=int, default=4, help="instances per size for --assemble")
    parser.add_argument("-j", "--jobs", type=int, default=2, help="simulations at a time for --assemble")
    parser.add_argument("--noise", choices=("both", *NOISE), default="both",
                        help="motion-capture noise for --assemble: both settings, or one")
    parser.add_argument("--log", action="store_true", help="with the MCAP log (to a temporary file)")
    parser.add_argument("--engine", choices=ENGINES, default="pybullet",
                        help="the simulated world, as smores simulate --engine (not with --assemble)")
    args = parser.parse_args(argv)
    if args.assemble:
        noises = tuple(NOISE) if args.noise == "both" else (args.noise,)
        assemble([int(s) for s in args.assemble_sizes.split(",") if s], args.seeds, args.jobs, noises)
        return 0
    print("| case | modules | simulated s | wall s | real-time factor | result |")
    print("|---|---:|---:|---:|---:|---|")
    top, _ = load_topology(str(EXAMPLES / "holonomic-vehicle" / "topology.yaml"))
    floor, _ = load_poses(str(EXAMPLES / "holonomic-vehicle" / "poses.yaml"))
    ideal = " (ideal)" if args.engine == "ideal" else ""
    print(run(f"holonomic vehicle{ideal}", plan(top, floor, routes=True), None, args.log, args.engine), flush=True)
    for n in (int(s) for s in args.sizes.split(",") if s):
        print(f"bench_sim: n={n}", file=sys.stderr, flush=True)
        p = plan(random_topology(n, 0), random_floor(n, 0, helpers=max(2, -(-n // 10))), routes=True)
        case = f"random tree, first {args.window:g} s" if args.window else "random tree, to the end"
        print(run(case + ideal, p, args.window or None, args.log, args.engine), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
