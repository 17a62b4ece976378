"""Routing benchmark: makespan of the pipelined vs the paper schedule, and planning time with routes.

Run by ``make bench``.  Random valid instances come from
:mod:`smores_cli.experiments.generation`, with one helper per ten modules (at least two).

* **Table 1** (``--sizes``, ``--seeds`` instances each, in process): routes
  with both schedules; how many instances were routed (failures are counted,
  not hidden, and printed on stderr), the median makespan ratio pipelined /
  paper over instances both routed, the median makespan over
  :func:`tight_bound` (a true lower bound: the larger of the dependency-chain
  bound :func:`lower_bound` and the helper-workload bound
  :func:`helper_bound`) and over :func:`chain_sum` (the chain-sum formula, not
  a bound for pipelined schedules), and the median
  routing time (s, wall, :func:`smores_cli.planning.route_plan` incl. the
  safety check).
* **Table 2** (``--scale``): the real CLI ``smores plan`` (routed, pipelined)
  on one instance per size as a child process: wall seconds (start-up, YAML,
  planning, routing, check, JSON), peak RSS from ``os.wait4``, the makespan
  and its ratio to :func:`tight_bound`.
* **Table 3** (``--refusals``, ``--refusal-seeds`` instances each, in process,
  ``-j`` processes; not in ``make bench``): how many random instances
  ``smores_cli.planning.plan`` routes (pipelined) and which seeds it refuses,
  each refusal's message on stderr.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from smores_cli.core.errors import PlanningError
from smores_cli.core.model import Kinematics
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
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


def helper_bound(p, kin: Kinematics) -> float:
    """A second makespan no schedule can beat, seconds: the helpers' unavoidable work shared among them.

    Every LEFT/RIGHT dock (Sec. 5.3.3) takes its helper at least one cell of
    approach to the module (``cell / approach_speed``), ``dock_time`` to pick it
    up, one cell of push (``cell / approach_speed``), ``dock_time`` for the
    module's EP-Faces and ``dock_time`` to release it; a helper does one such
    dock at a time, so the helpers need at least the sum over all helped
    actions divided by their number.
    """
    helped = sum(1 for g in p.groups for a in g.actions if a.helper is not None)
    helpers = len(p.assignment.floor.helpers)
    if not helped or not helpers:
        return 0.0
    return helped * (2 * kin.cell / kin.approach_speed + 3 * kin.dock_time) / helpers


def tight_bound(p, kin: Kinematics) -> float:
    """The tight lower bound the targets are stated against: the larger of :func:`lower_bound` (the
    dependency chains) and :func:`helper_bound` (the helpers' workload), seconds."""
    return max(lower_bound(p, kin), helper_bound(p, kin))


def chain_sum(p, kin: Kinematics) -> float:
    """The chain-sum formula, seconds: the longest dependency chain of (straight-line travel + approach + dock).

    Not a bound for pipelined schedules (travel overlaps the parents' docking);
    reported next to :func:`lower_bound` for comparison.
    """
    a = p.assignment
    done = {a.root_module: 0.0}
    for g in p.groups:
        for act in g.actions:
            d = float(np.linalg.norm(a.floor.modules.pose(act.module)[:2] - a.targets.pose(act.module)[:2]))
            done[act.module] = done[act.to] + d / kin.speed + kin.cell / kin.approach_speed + kin.dock_time
    return max(done.values())


def helpers_for(n: int) -> int:
    return max(2, -(-n // 10))


def makespans(sizes, seeds: int, helpers, kin: Kinematics) -> None:
    """Table 1: both schedules on ``seeds`` random instances per size, in process."""
    print("| modules | routed pipelined | routed paper | median pipelined/paper | median makespan/tight LB "
          "| median makespan/chain sum | median plan s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    pooled = []
    for n in sizes:
        ok = {"pipelined": 0, "paper": 0}
        ratios, bounds, chains, times = [], [], [], []
        for seed in range(seeds):
            print(f"n={n} seed={seed}", file=sys.stderr, flush=True)
            sequenced = plan(random_topology(n, seed), random_floor(n, seed, helpers=helpers or helpers_for(n)))
            spans = {}
            for mode in ("pipelined", "paper"):
                t0 = time.perf_counter()
                try:
                    routed = route_plan(sequenced, mode, kin)
                except PlanningError as err:
                    print(f"  {mode}: {err}", file=sys.stderr, flush=True)
                    continue
                if mode == "pipelined":
                    times.append(time.perf_counter() - t0)
                    bounds.append(routed.choreography.makespan / tight_bound(routed, kin))
                    chains.append(routed.choreography.makespan / chain_sum(routed, kin))
                ok[mode] += 1
                spans[mode] = routed.choreography.makespan
            if len(spans) == 2:
                ratios.append(spans["pipelined"] / spans["paper"])
        pooled += ratios
        print(f"| {n} | {ok['pipelined']}/{seeds} | {ok['paper']}/{seeds} | {_median(ratios)} | {_median(bounds)} "
              f"| {_median(chains)} | {_median(times)} |", flush=True)
    print(f"\nAll sizes: median pipelined/paper {_median(pooled)} over {len(pooled)} instances.")


def _routes_or_refusal(job) -> tuple:
    """``(n, seed, None)`` if the instance is routed, else ``(n, seed, message)``."""
    n, seed, helpers = job
    print(f"refusals n={n} seed={seed}", file=sys.stderr, flush=True)
    try:
        plan(random_topology(n, seed), random_floor(n, seed, helpers=helpers or helpers_for(n)), routes=True)
    except PlanningError as err:
        return n, seed, str(err)
    return n, seed, None


def refusals(sizes, seeds: int, helpers, jobs: int) -> None:
    """Table 3: instances routed and seeds refused per size (``jobs`` processes)."""
    from concurrent.futures import ProcessPoolExecutor

    work = [(n, seed, helpers) for n in sizes for seed in range(seeds)]
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_routes_or_refusal, work))
    else:
        results = [_routes_or_refusal(job) for job in work]
    print("| modules | instances | routed | refused (seeds) |")
    print("|---:|---:|---:|---|")
    for n in sizes:
        mine = [(seed, msg) for m, seed, msg in results if m == n]
        refused = [seed for seed, msg in mine if msg is not None]
        for seed, msg in mine:
            if msg is not None:
                print(f"n={n} seed={seed}: {msg}", file=sys.stderr, flush=True)
        print(f"| {n} | {len(mine)} | {len(mine) - len(refused)} | {', '.join(map(str, refused)) or '-'} |",
              flush=True)


def _median(xs) -> str:
    return f"{statistics.median(xs):.2f}" if xs else "-"


def scaling(sizes, seed: int, helpers) -> None:
    """Table 2: the real CLI, ``smores plan`` (routed, pipelined) as a child process: wall s and peak RSS."""
    from bench_plan import (
        ChildFailed,
        poses_document,
        run_cli,
        smores_executable,
        topology_document,
        write_yaml,
    )

    smores = smores_executable()
    from smores_cli.io import documents

    print("| modules | helpers | smores plan wall s | peak RSS MiB | makespan s | makespan/tight LB | plan JSON MB |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for n in sizes:
            print(f"scaling n={n}", file=sys.stderr, flush=True)
            h = helpers or helpers_for(n)
            write_yaml(topology_document(random_topology(n, seed)), work / "t.yaml")
            write_yaml(poses_document(random_floor(n, seed, helpers=h)), work / "p.yaml")
            out = work / "plan.json"
            try:
                wall, rss = run_cli([smores, "plan", str(work / "t.yaml"), str(work / "p.yaml"), "-o", str(out)],
                                    work / "stderr.txt")
            except ChildFailed as failed:  # a refused instance is a result, not the end of the table
                print(failed, file=sys.stderr, flush=True)
                print(f"| {n} | {h} | refused | - | - | - | - |", flush=True)
                continue
            doc = json.loads(out.read_text())
            makespan = doc["makespan"]
            ratio = makespan / tight_bound(documents.read_plan(doc), Kinematics())
            print(f"| {n} | {h} | {wall:.1f} | {rss:.0f} | {makespan:.0f} | {ratio:.2f} | "
                  f"{out.stat().st_size / 1e6:.1f} |", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,20,40,60,100", help="table 1 sizes")
    parser.add_argument("--seeds", type=int, default=5, help="table 1 instances per size")
    parser.add_argument("--scale", default="100,300,1000", help="table 2 sizes ('' to skip)")
    parser.add_argument("--seed", type=int, default=0, help="table 2 instance seed")
    parser.add_argument("--helpers", type=int, default=None, help="helpers (default: one per 10 modules, >= 2)")
    parser.add_argument("--refusals", default="", help="table 3 sizes (default: none)")
    parser.add_argument("--refusal-seeds", type=int, default=30, help="table 3 instances per size")
    parser.add_argument("-j", "--jobs", type=int, default=1, help="table 3 processes")
    args = parser.parse_args(argv)
    makespans([int(s) for s in args.sizes.split(",") if s], args.seeds, args.helpers, Kinematics())
    if args.scale:
        print()
        scaling([int(s) for s in args.scale.split(",")], args.seed, args.helpers)
    if args.refusals:
        print()
        refusals([int(s) for s in args.refusals.split(",")], args.refusal_seeds, args.helpers, args.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
