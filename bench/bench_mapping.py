"""Reconfiguration mapping benchmark (Sec. 6.4): the exact 0-1 program against the greedy heuristic.

For each size n, ``--pairs`` random pairs of trees (``random_topology(n, s)``
as G_i, ``random_topology(n, 10_000 + s)`` as G_g, pairs whose grown sizes
differ skipped) are mapped by :func:`smores_cli.core.mapping.exact_mapping` (up to
``--exact-max`` modules, ``--time-limit`` seconds each) and by
:func:`smores_cli.core.mapping.greedy_mapping`.  The table gives wall seconds
(median; the exact time includes the heuristic it starts from), the fraction
proven optimal within the time limit and within 2 s, the connections kept
(mean) and the heuristic's optimality gap ``(exact - greedy) / max(exact, 1)``
over the proven pairs (mean and max).  Larger sizes run the heuristic alone.
This is what chose :data:`smores_cli.core.mapping.EXACT_LIMIT`: the largest size
whose pairs were all proven within 2 s.

Markdown table on stdout, progress on stderr.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from smores_cli.core.errors import PlanningError
from smores_cli.core.mapping import exact_mapping, face_pair_bound, greedy_mapping
from smores_cli.experiments.generation import random_topology


def pairs_of(n: int, count: int):
    """Up to ``count`` random tree pairs of exactly n modules."""
    out, s = [], 0
    while len(out) < count and s < 20 * count:
        a, b = random_topology(n, s), random_topology(n, 10_000 + s)
        if len(a.modules) == len(b.modules) == n:
            out.append((a, b))
        s += 1
    return out


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="5,10,20,40,60,70,80,100,200,500,1000")
    parser.add_argument("--pairs", type=int, default=10)
    parser.add_argument("--exact-max", type=int, default=100, help="largest size solved exactly")
    parser.add_argument("--time-limit", type=float, default=30.0, help="seconds per exact solve")
    args = parser.parse_args(argv)
    print("| modules | pairs | exact s (median / max) | proven | proven <= 2 s | greedy s (median / max) "
          "| kept exact | kept greedy | face-pair bound | gap mean | gap max |")
    print("|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|")
    for n in (int(s) for s in args.sizes.split(",")):
        instances = pairs_of(n, args.pairs)
        t_exact, t_greedy, kept_e, kept_g, bounds, gaps, fast = [], [], [], [], [], [], 0
        for k, (a, b) in enumerate(instances):
            print(f"n={n}: pair {k + 1}/{len(instances)}", file=sys.stderr, flush=True)
            greedy, t = timed(greedy_mapping, a, b)
            t_greedy.append(t)
            kept_g.append(len(greedy.kept))
            bounds.append(face_pair_bound(a, b))
            if n > args.exact_max:
                continue
            try:
                exact, t = timed(exact_mapping, a, b, time_limit=args.time_limit)
            except PlanningError:
                t_exact.append(args.time_limit)
                continue
            t_exact.append(t)
            fast += t <= 2.0
            kept_e.append(len(exact.kept))
            gaps.append((len(exact.kept) - len(greedy.kept)) / max(len(exact.kept), 1))
        m = len(instances)
        if t_exact:
            exact_cols = (f"{statistics.median(t_exact):.3f} / {max(t_exact):.3f} | {len(kept_e)}/{m} | {fast}/{m}",
                          f"{statistics.mean(kept_e):.1f}" if kept_e else "-")
        else:
            exact_cols = ("- | - | -", "-")
        gap_cols = f"{statistics.mean(gaps):.3f} | {max(gaps):.3f}" if gaps else "- | -"
        print(f"| {n} | {m} | {exact_cols[0]} | {statistics.median(t_greedy):.3f} / {max(t_greedy):.3f} "
              f"| {exact_cols[1]} | {statistics.mean(kept_g):.1f} | {statistics.mean(bounds):.1f} | {gap_cols} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
