"""Routed reconfiguration benchmark (Sec. 6.4): random tree pairs, clearance moves, routes, simulation.

For each size n, ``--pairs`` random pairs (``random_topology(n, s)`` as G_i,
``random_topology(n, s + 50)`` as G_g, s = 0, 1, ...; one helper 1.1 m off)
are planned with routes by :func:`smores_cli.reconfiguration.reconfigure`.
The undocked modules start packed where they were docked and step apart by
clearance moves (:mod:`smores_cli.motion.clearance`) before they join the routing
grid.  The table gives the pairs planned, the undocks (mean), planning wall
seconds (median), the length of the clearance phase (median, s: when the
last packed module has parked) and the planned makespan (median, s).  With
``--simulate`` every planned pair up to ``--sim-max`` modules also runs in
PyBullet: pairs assembled, and the median ratio of simulated to planned
makespan.

Markdown table on stdout, progress on stderr.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from smores_cli.core.errors import SmoresError
from smores_cli.core.model import Poses
from smores_cli.experiments.generation import random_topology
from smores_cli.motion import joining
from smores_cli.reconfiguration import reconfigure


def _clearance_spy():
    """Wrap :func:`smores_cli.motion.joining.clearance_moves` to record the end of each clearance phase (s)."""
    seen, inner = [], joining.clearance_moves

    def spy(*args, **kwargs):
        out = inner(*args, **kwargs)
        seen.append(out[1])
        return out

    joining.clearance_moves = spy
    return seen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 10, 20, 40, 80])
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--simulate", action="store_true")
    ap.add_argument("--sim-max", type=int, default=20)
    args = ap.parse_args(argv)
    helpers = Poses(("H",), np.array([[1.1, 0.0, 3.1416]]))
    seen = _clearance_spy()
    cols = "| modules | planned | undocks | planning (s) | clearance phase (s) | makespan (s) |"
    if args.simulate:
        cols += " simulated | simulated / planned |"
    print(cols)
    print("|" + "---:|" * (cols.count("|") - 1))
    for n in args.sizes:
        done, undocks, wall, clear, span, sims, ratio = 0, [], [], [], [], 0, []
        for s in range(args.pairs):
            print(f"n={n} pair {s}", file=sys.stderr, flush=True)
            a, b = random_topology(n, s), random_topology(n, s + 50)
            seen.clear()
            t0 = time.perf_counter()
            try:
                r = reconfigure(a, b, helpers=helpers, routes=True)
            except SmoresError as err:
                print(f"  refused: {err}", file=sys.stderr)
                continue
            wall.append(time.perf_counter() - t0)
            done += 1
            undocks.append(len(r.undock))
            clear.append(max([t for t in seen if t > 0], default=0.0))
            span.append(r.plan.choreography.makespan)
            if args.simulate and n <= args.sim_max:
                from smores_cli.execution.sim.simulate import simulate
                from smores_cli.io.documents import reconfiguration_document

                doc = reconfiguration_document(r)
                report = simulate(r.plan, doc)
                sims += bool(report["success"])
                if report["success"]:
                    ratio.append(report["makespan"] / r.plan.choreography.makespan)
        def med(xs, f="{:.1f}"):
            return (f.format(statistics.median(xs)) if xs else "-")
        row = (f"| {n} | {done}/{args.pairs} | {statistics.mean(undocks) if undocks else 0:.1f} | "
               f"{med(wall, '{:.2f}')} | {med(clear)} | {med(span)} |")
        if args.simulate:
            row += (f" {sims}/{done} | {med(ratio, '{:.2f}')} |" if n <= args.sim_max else " - | - |")
        print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
