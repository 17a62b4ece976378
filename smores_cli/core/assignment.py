"""Task assignment f: V -> M (Sec. 5.1, Eq. 3).

1. The root module m_tau is the physical module nearest the centroid o_c of all
   module centres (Eq. 3); ties go to the first in id order.
2. The unfolded target (poses relative to tau, Eq. 2) is placed in m_tau's body
   frame, so tau -> m_tau and every target v gets a world pose.
3. The cost of module m for target v is the Euclidean distance between m's
   centre and v's target centre (metres); f minimises the total cost, an
   assignment problem solved exactly (Kuhn-Munkres in the paper).

Solver.  ``scipy.optimize.linear_sum_assignment`` (shortest augmenting paths)
is exact but O(n^3) on these geometric costs.  Above
:data:`NETWORK_SIMPLEX_ABOVE` modules we use the exact network simplex of POT
(``ot.emd``, Bonneel et al. 2011) on the same dense cost matrix with unit
supplies, whose optimal basic solution is a permutation, and which scales far
better (``bench/bench_solvers.py``, ``docs/performance.md``).  Both are exact;
on ties each is deterministic.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from .errors import PlanningError
from .model import Assignment, Floor, Poses, Unfolding

__all__ = ["NETWORK_SIMPLEX_ABOVE", "assign", "root_module", "solve_assignment"]

NETWORK_SIMPLEX_ABOVE = 1200
"""Problem size (rows) above which the network simplex replaces scipy's solver."""


def root_module(modules: Poses):
    """Eq. 3: the module whose centre is nearest the centroid of all centres."""
    xy = modules.array[:, :2]
    centroid = xy.mean(axis=0)
    return modules.ids[int(np.argmin(np.linalg.norm(xy - centroid, axis=1)))]


def solve_assignment(cost: np.ndarray) -> np.ndarray:
    """Exact minimum-cost perfect assignment of a square cost matrix.

    Parameters
    ----------
    cost : ndarray, shape (n, n)
        ``cost[i, j]``: cost of row i taking column j.

    Returns
    -------
    ndarray of int, shape (n,)
        ``col[i]``, the column assigned to row i.
    """
    n = cost.shape[0]
    if n == 0:
        return np.zeros(0, dtype=int)
    if n <= NETWORK_SIMPLEX_ABOVE:
        rows, cols = linear_sum_assignment(cost)
        return cols[np.argsort(rows)]
    import ot  # imported lazily: ~0.9 s of import time small problems do not need

    ones = np.ones(n)
    flow, log = ot.emd(ones, ones, np.ascontiguousarray(cost, dtype=np.float64), numItermax=100 * n * n, log=True)
    rows, cols = np.nonzero(flow > 0.5)
    if log.get("result_code") != 1 or len(rows) != n or len(np.unique(cols)) != n:
        raise PlanningError(f"the network simplex did not return an optimal assignment ({log.get('warning')})")
    return cols[np.argsort(rows)]


def assign(unfolding: Unfolding, floor: Floor) -> Assignment:
    """Assign every physical module a role in the target (Sec. 5.1).

    Parameters
    ----------
    unfolding : Unfolding
        The target unfolded from its root tau.
    floor : Floor
        Initial poses; must already pass :func:`smores_cli.core.validation.check_floor`.

    Returns
    -------
    Assignment
        f: V -> M, its total cost (metres) and each module's world target pose.
    """
    modules = floor.modules
    m_tau = root_module(modules)
    placed = unfolding.placed(modules.pose(m_tau))  # BFS order, tau first
    world = placed.array
    others = [m for m in modules.ids if m != m_tau]
    start = np.array([modules.pose(m)[:2] for m in others]).reshape(-1, 2)
    cost = cdist(start, world[1:, :2]) if others else np.zeros((0, 0))
    col = solve_assignment(cost)
    mapping = {unfolding.root: m_tau}
    targets = {m_tau: world[0]}
    for i, m in enumerate(others):
        v = placed.ids[1 + col[i]]
        mapping[v] = m
        targets[m] = world[1 + col[i]]
    total = float(cost[np.arange(len(others)), col].sum()) if others else 0.0
    target_poses = Poses(modules.ids, np.array([targets[m] for m in modules.ids]))
    ordered = {v: mapping[v] for v in unfolding.topology.modules}
    return Assignment(unfolding=unfolding, floor=floor, root_module=m_tau, mapping=ordered,
                      cost=total, targets=target_poses)
