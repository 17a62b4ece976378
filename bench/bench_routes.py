"""Routing benchmark: makespan of the pipelined vs the paper schedule, and planning time with routes.

Run by ``make bench``.  For random valid instances (``smores_cli.generation``,
one helper per ten modules, at least two) it plans routes with both schedules and reports, per size: how
many instances were routed, the median makespan ratio pipelined / paper over
instances both schedules routed, the median makespan / lower bound (see
:func:`lower_bound`), and the median planning time (s, wall, in-process).
Failures are counted, not hidden.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from smores_cli.errors import PlanningError
from smores_cli.generation import random_floor, random_topology
from smores_cli.model import Kinematics
from smores_cli.planning import plan, route_plan


def lower_bound(p, kin: Kinematics) -> float:
    """A makespan no schedule can beat, seconds: along every dependency chain, each module drives straight to
    its target at ``speed`` (meanwhile its parent may still be docking), then approaches and docks after its
    parent: ``done(m) = max(done(parent), travel(m)) + cell / approach_speed + dock_time``, where ``travel``
    covers the straight-line distance less the one-cell approach.

    Summing the travel along a chain instead (the paper schedule's view) is not
    a bound for a pipelined schedule, whose modules travel at the same time:
    routed 1000-module plans finish in about 0.85 of that sum.
    """
    a = p.assignment
    done = {a.root_module: 0.0}
    for g in p.groups:  # Algorithm 2's groups come in depth order: parents first
        for act in g.actions:
            d = float(np.linalg.norm(a.floor.modules.pose(act.module)[:2] - a.targets.pose(act.module)[:2]))
            travel = max(0.0, d - kin.cell) / kin.speed  # to one cell short of the target
            done[act.module] = max(done[act.to], travel) + kin.cell / kin.approach_speed + kin.dock_time
    return max(done.values())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,20,40,60")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--helpers", type=int, default=None, help="helpers (default: one per 10 modules, >= 2)")
    args = parser.parse_args(argv)
    kin = Kinematics()
    print("| modules | routed pipelined | routed paper | median pipelined/paper | median makespan/LB (pipelined) "
          "| median plan s (pipelined) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n in (int(s) for s in args.sizes.split(",")):
        ok = {"pipelined": 0, "paper": 0}
        ratios, bounds, times = [], [], []
        for seed in range(args.seeds):
            print(f"n={n} seed={seed}", file=sys.stderr, flush=True)
            helpers = args.helpers if args.helpers is not None else max(2, -(-n // 10))
            sequenced = plan(random_topology(n, seed), random_floor(n, seed, helpers=helpers))
            spans = {}
            for mode in ("pipelined", "paper"):
                t0 = time.perf_counter()
                try:
                    routed = route_plan(sequenced, mode, kin)
                except PlanningError:
                    continue
                if mode == "pipelined":
                    times.append(time.perf_counter() - t0)
                    bounds.append(routed.choreography.makespan / lower_bound(routed, kin))
                ok[mode] += 1
                spans[mode] = routed.choreography.makespan
            if len(spans) == 2:
                ratios.append(spans["pipelined"] / spans["paper"])
        med = lambda xs: f"{statistics.median(xs):.2f}" if xs else "-"  # noqa: E731
        print(f"| {n} | {ok['pipelined']}/{args.seeds} | {ok['paper']}/{args.seeds} | {med(ratios)} | {med(bounds)} "
              f"| {med(times)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
