"""Simulation benchmark: headless real-time factor of `smores simulate` (PyBullet world + executive).

Run by ``make bench``.  For the holonomic vehicle (9 modules, Task 2) the whole
plan is simulated; for random trees of ``--sizes`` modules (one helper per
ten) the first ``--window`` simulated seconds.  Reported per case: simulated
seconds, wall seconds (executive + physics, in process, no log), and their
ratio, the real-time factor.  Targets (simulate issue): >= 20x with 9 modules,
>= 3x with 100 modules.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from smores_cli.executive import execute
from smores_cli.fleet import start_poses
from smores_cli.generation import random_floor, random_topology
from smores_cli.io.files import load_poses, load_topology
from smores_cli.planning import plan
from smores_cli.sim.world import PyBulletWorld

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def world_for(p) -> PyBulletWorld:
    a = p.assignment
    return PyBulletWorld(start_poses(p), helpers=a.floor.helpers.ids, module_width=a.unfolding.topology.module_width)


def run(name: str, p, max_time: float | None) -> str:
    with world_for(p) as world:
        t0 = time.perf_counter()
        outcome = execute(p, world, max_time=max_time)
        wall = time.perf_counter() - t0
    n = len(p.assignment.floor.modules.ids)
    done = "assembled" if outcome.success else ("window" if max_time else "FAILED: " + outcome.message)
    return f"| {name} | {n} | {outcome.sim_time:.1f} | {wall:.1f} | {outcome.sim_time / wall:.1f} | {done} |"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100", help="random tree sizes")
    parser.add_argument("--window", type=float, default=60.0, help="simulated seconds of each random tree")
    args = parser.parse_args(argv)
    print("| case | modules | simulated s | wall s | real-time factor | result |")
    print("|---|---:|---:|---:|---:|---|")
    top, _ = load_topology(str(EXAMPLES / "holonomic-vehicle" / "topology.yaml"))
    floor, _ = load_poses(str(EXAMPLES / "holonomic-vehicle" / "poses.yaml"))
    print(run("holonomic vehicle", plan(top, floor, routes=True), None), flush=True)
    for n in (int(s) for s in args.sizes.split(",") if s):
        print(f"bench_sim: n={n}", file=sys.stderr, flush=True)
        p = plan(random_topology(n, 0), random_floor(n, 0, helpers=max(2, -(-n // 10))), routes=True)
        print(run(f"random tree, first {args.window:g} s", p, args.window), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
