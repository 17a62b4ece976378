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
* **Table 1b**: where Table 1's pipelined makespans go: along the critical
  chain (:func:`chain_breakdown`: manoeuvres, waits for a module or a helper
  that could not be there yet, and waits with both able to be in place) and
  the helpers' time (:func:`helper_shares`), medians in %; ``--explain PLAN
  ...`` prints the same columns for routed plan files instead of any table.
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
from smores_cli.verify import standing_since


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


def _pickup_lead(kin: Kinematics) -> float:
    """Seconds from a helper setting out on its one-cell approach to a module until it holds it: the approach
    at ``approach_speed`` and the pickup's ``dock_time`` (as the checker counts it)."""
    return kin.cell / kin.approach_speed + kin.dock_time


def _pieces(route: np.ndarray, tol: float = 1e-9) -> tuple:
    """Row-to-row pieces of a route (rows ``[t, x, y, theta]``): ``(t0, t1, drives, turns)``, where the
    centre moves, and where only the heading does."""
    change = np.abs(np.diff(route[:, 1:], axis=0))
    drives = (change[:, :2] > tol).any(axis=1)
    return route[:-1, 0], route[1:, 0], drives, ~drives & (change[:, 2] > tol)


def _overlap(t0, t1, lo: float, hi: float) -> np.ndarray:
    """Seconds of each piece ``[t0, t1]`` inside ``[lo, hi]``."""
    return np.clip(np.minimum(t1, hi) - np.maximum(t0, lo), 0.0, None)


def standing(route: np.ndarray, lo: float, hi: float) -> float:
    """Seconds in ``[lo, hi]`` during which an entity neither drives nor turns (before its first row it
    stands)."""
    t0, t1, drives, turns = _pieces(route)
    return max(0.0, min(hi, route[0, 0]) - lo) + float(_overlap(t0, t1, lo, hi)[~drives & ~turns].sum())


def chain_breakdown(p, kin: Kinematics) -> dict:
    """Where a routed plan's makespan goes along its critical chain, seconds.

    The chain runs from the last dock to the root through each action's
    parent (``to``).  Each link, from the parent docked (``prev``; 0 at the
    root) to the child docked, splits into four parts that add up to it, so
    that over the chain they add up to the makespan:

    * ``manoeuvre``: from the start of the child's approach (a helped
      module's push) to its dock;
    * ``module_late`` / ``helper_late``: the part of the wait from ``prev`` to
      the approach that the child's module (helper) could not have spent
      there: the earliest it could have stood at its staging point (helper:
      at its own point; then the one-cell approach to the module and the
      pickup, ``cell / approach_speed + dock_time``, follow) had it not stood
      still on the way, counting from the plan's start (module) or from the
      helper's previous release (helper); charged to whichever of the two is
      later;
    * ``waiting``: the rest of that wait: both could have been in place, and
      the window opened later (lanes, other manoeuvres, just-in-time legs).

    Also ``links`` (the chain's length) and ``helped`` (its helped links).
    On the chain's first links ``module_late`` is mostly the drive from the
    floor, which the tight bound counts too.
    """
    ch, root = p.choreography, p.assignment.root_module
    by_module = {s.module: s for s in ch.schedule}
    parts = dict.fromkeys(("manoeuvre", "module_late", "helper_late", "waiting"), 0.0)
    parts["links"] = parts["helped"] = 0
    if not by_module:
        return parts
    pick = _pickup_lead(kin)
    m = max(by_module, key=lambda k: by_module[k].docked)
    while m in by_module and m != root:
        s = by_module[m]
        prev = by_module[s.to].docked if s.to in by_module else 0.0
        parts["manoeuvre"] += s.docked - s.approach
        wait = max(0.0, s.approach - prev)
        route = ch.routes[m]
        staged = standing_since(route, s.approach)
        arrive, who = staged - standing(route, route[0, 0], staged), "module_late"
        if s.helper is not None:
            hr = ch.routes[s.helper]
            at_h = standing_since(hr, s.pickup - pick)
            free = max((o.release for o in ch.schedule if o.helper == s.helper and o.release <= s.pickup - pick),
                       default=hr[0, 0])
            helper_at = at_h - standing(hr, free, at_h)
            if helper_at > arrive:
                who = "helper_late"
            arrive = max(arrive, helper_at) + pick
            parts["helped"] += 1
        late = min(wait, max(0.0, arrive - prev))
        parts[who] += late
        parts["waiting"] += wait - late
        parts["links"] += 1
        m = s.to
    return parts


def helper_shares(p, kin: Kinematics) -> dict:
    """How the helpers spend the makespan: fractions of (helpers x makespan).

    ``working``: in their docks, from the one-cell approach to the module to
    the release; outside them ``driving`` (the centre moves), ``turning`` (in
    place) and ``standing``.  Time after a helper's last row counts as standing.
    """
    ch = p.choreography
    helpers = sorted(p.assignment.floor.helpers.ids, key=str)
    end = ch.makespan
    if not helpers or end <= 0:
        return dict.fromkeys(("working", "driving", "turning", "standing"), 0.0)
    pick = _pickup_lead(kin)
    totals = dict.fromkeys(("working", "driving", "turning"), 0.0)
    for h in helpers:
        work = [(s.pickup - pick, s.release) for s in ch.schedule if s.helper == h]
        t0, t1, drives, turns = _pieces(ch.routes[h])
        outside = _overlap(t0, t1, 0.0, end) - sum((_overlap(t0, t1, max(a, 0.0), min(b, end)) for a, b in work),
                                                       np.zeros(len(t0)))
        totals["driving"] += float(outside[drives].sum())
        totals["turning"] += float(outside[turns].sum())
        totals["working"] += sum(min(b, end) - a for a, b in work)
    span = len(helpers) * end
    shares = {k: v / span for k, v in totals.items()}
    shares["standing"] = 1.0 - sum(shares.values())
    return shares


def helpers_for(n: int) -> int:
    return max(2, -(-n // 10))


def makespans(sizes, seeds: int, helpers, kin: Kinematics) -> None:
    """Table 1: both schedules on ``seeds`` random instances per size, in process."""
    print("| modules | routed pipelined | routed paper | median pipelined/paper | median makespan/tight LB "
          "| median makespan/chain sum | median plan s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    pooled, explained = [], []
    for n in sizes:
        ok = {"pipelined": 0, "paper": 0}
        ratios, bounds, chains, times, where = [], [], [], [], []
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
                    where.append((routed.choreography.makespan, chain_breakdown(routed, kin),
                                  helper_shares(routed, kin)))
                ok[mode] += 1
                spans[mode] = routed.choreography.makespan
            if len(spans) == 2:
                ratios.append(spans["pipelined"] / spans["paper"])
        pooled += ratios
        explained.append((n, where))
        print(f"| {n} | {ok['pipelined']}/{seeds} | {ok['paper']}/{seeds} | {_median(ratios)} | {_median(bounds)} "
              f"| {_median(chains)} | {_median(times)} |", flush=True)
    print(f"\nAll sizes: median pipelined/paper {_median(pooled)} over {len(pooled)} instances.")
    print()
    breakdowns(explained)


def breakdowns(explained) -> None:
    """Table 1b: where the pipelined makespans of Table 1 go (:func:`chain_breakdown`, :func:`helper_shares`),
    medians over each size's instances, in % of the makespan (chain) and of helpers x makespan (helpers)."""
    chain = ("manoeuvre", "module_late", "helper_late", "waiting")
    print("| modules | chain links (helped) | in manoeuvres % | module not there % | helper not there % | waiting % "
          "| helpers working % | driving % | turning % | standing % |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, where in explained:
        if not where:
            print(f"| {n} |" + " - |" * 9, flush=True)
            continue
        links = statistics.median(b["links"] for _, b, _ in where)
        helped = statistics.median(b["helped"] for _, b, _ in where)
        cells = [_percent([b[k] / span for span, b, _ in where]) for k in chain]
        cells += [_percent([h[k] for _, _, h in where]) for k in ("working", "driving", "turning", "standing")]
        print(f"| {n} | {links:g} ({helped:g}) | " + " | ".join(cells) + " |", flush=True)


def _percent(xs) -> str:
    return f"{100 * statistics.median(xs):.0f}"


def explain(paths) -> int:
    """Table 1b's columns for routed plan files (``smores plan`` output, read with the kinematics each was
    planned for), one row each; 1 and a line on stderr for a file that is not a routed plan."""
    from smores_cli.core.errors import SmoresError
    from smores_cli.io import documents, load_json

    plans = []
    for path in paths:
        try:
            doc, _ = load_json(path, "plan", formats=(documents.PLAN,))
            p = documents.read_plan(doc)
        except SmoresError as err:
            print(f"bench_routes: {err}", file=sys.stderr)
            return 1
        if p.choreography is None:
            print(f"bench_routes: {path}: not a routed plan (no routes: plan it with routes)", file=sys.stderr)
            return 1
        plans.append((path, p))
    print("| plan | makespan s | makespan/tight LB | chain links (helped) | in manoeuvres % | module not there % "
          "| helper not there % | waiting % | helpers working % | driving % | turning % | standing % |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for path, p in plans:
        kin = p.choreography.kinematics  # the limits the plan was made for
        span, bound = p.choreography.makespan, tight_bound(p, kin)
        if not span > 0 or not bound > 0:
            print(f"| {Path(path).name} | {span:.0f} |" + " - |" * 10, flush=True)  # nothing to dock
            continue
        b, h = chain_breakdown(p, kin), helper_shares(p, kin)
        cells = [f"{100 * b[k] / span:.0f}" for k in ("manoeuvre", "module_late", "helper_late", "waiting")]
        cells += [f"{100 * h[k]:.0f}" for k in ("working", "driving", "turning", "standing")]
        print(f"| {Path(path).name} | {span:.0f} | {span / bound:.2f} | {b['links']} ({b['helped']}) | "
              + " | ".join(cells) + " |", flush=True)
    return 0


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
    parser.add_argument("--explain", nargs="+", metavar="PLAN", help="only Table 1b's columns for these routed "
                        "plan files (smores plan output)")
    args = parser.parse_args(argv)
    if args.explain:
        return explain(args.explain)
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
