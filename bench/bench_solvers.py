"""Assignment solver benchmark: scipy's linear_sum_assignment against POT's network simplex.

Run by ``make bench``.  For each size n, a random instance from
:mod:`smores_cli.experiments.generation` is unfolded and placed as :func:`smores_cli.core.assignment.assign`
would place it, giving the (n-1) x (n-1) matrix of centre distances (metres)
of Sec. 5.1.  Both exact solvers run on the same matrix; the table reports
seconds of solver time alone and checks that the optima agree.  This is what
chose :data:`smores_cli.core.assignment.NETWORK_SIMPLEX_ABOVE`.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import ot
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from smores_cli.core.assignment import root_module
from smores_cli.core.geometry import compose
from smores_cli.core.unfolding import unfold
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology


def cost_matrix(n: int, seed: int) -> np.ndarray:
    """Distances between the n-1 free modules and the n-1 non-root targets (metres)."""
    unfolding, floor = unfold(random_topology(n, seed)), random_floor(n, seed)
    m_tau = root_module(floor.modules)
    world = compose(floor.modules.pose(m_tau), unfolding.poses().array)
    start = np.array([floor.modules.pose(m)[:2] for m in floor.modules.ids if m != m_tau])
    return cdist(start, world[1:, :2])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="500,1000,2000,5000")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    print("| modules | scipy LSA s | POT network simplex s | same optimum |")
    print("|--------:|------------:|----------------------:|:------------:|")
    for n in (int(s) for s in args.sizes.split(",")):
        print(f"n={n}: building costs", file=sys.stderr)
        cost = cost_matrix(n, args.seed)
        t0 = time.perf_counter()
        r, c = linear_sum_assignment(cost)
        t_lsa = time.perf_counter() - t0
        ones = np.ones(len(cost))
        t0 = time.perf_counter()
        flow = ot.emd(ones, ones, cost, numItermax=100 * len(cost) ** 2)
        t_ns = time.perf_counter() - t0
        same = abs(cost[r, c].sum() - float((flow * cost).sum())) <= 1e-9 * max(1.0, cost[r, c].sum())
        print(f"| {n} | {t_lsa:.3f} | {t_ns:.3f} | {'yes' if same else 'NO'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
