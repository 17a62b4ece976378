"""Docking geometry of one assembly action: staging point, approach lane, helper lane (Sec. 5.3).

All in m_tau's frame, metres.  For module m docking to parent p:

* ``T`` is m's target centre, ``n`` the unit normal of p's face (from p to m);
* the *staging point* is ``S = T + c n``, one cell out along the normal;
* the module reaches S from a *staging node* G of the routing grid (a short
  straight leg), turns to its target heading there (the pose adjustment of
  Eq. 6, planned as its ideal outcome y' = theta' = 0) and approaches straight
  along ``-n`` with the heading held, ``c`` metres at ``approach_speed``.

When m docks with a LEFT/RIGHT face (Sec. 5.3.3) it cannot drive along
``n``: it drives itself to S and turns there; a helper comes from its own
staging node G_h to ``H = T + (w + 2c) n``, approaches to ``T + (w + c) n``
(its TOP against m's outer face), docks, lifts m and pushes it the last cell
home, undocks and backs off to H.  So the module's own wheels do the long
travel and the helper only does the sideways push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Lane", "lane_points", "segment_distance"]


@dataclass(frozen=True)
class Lane:
    """Where one action docks from (metres, m_tau's frame).

    Attributes
    ----------
    module, to : ModuleId
        The docking module and its parent.
    target : ndarray (3,)
        Target pose ``[x, y, theta]``.
    normal : ndarray (2,)
        Unit normal of the parent's face, pointing at the target.
    staging : ndarray (2,)
        S = T + c n.
    node : int
        Staging node G (routing-grid node number).
    helper_node : int or None
        The helper's staging node G_h (helped actions only).
    """

    module: object
    to: object
    target: np.ndarray
    normal: np.ndarray
    staging: np.ndarray
    node: int
    helper_node: int | None = None

    def module_path(self, grid) -> np.ndarray:
        """The module's polyline G -> S -> T."""
        return np.array([grid.xy(self.node), self.staging, self.target[:2]])

    def helper_path(self, grid, width: float, cell: float) -> np.ndarray | None:
        """The helper's polyline G_h -> H -> T + w n, or ``None`` without a helper."""
        if self.helper_node is None:
            return None
        t, n = self.target[:2], self.normal
        return np.array([grid.xy(self.helper_node), t + (width + 2 * cell) * n, t + width * n])


def lane_points(target: np.ndarray, parent: np.ndarray, cell: float, width: float) -> tuple:
    """(normal, S, H) of an action: the face normal, staging point and helper staging point."""
    d = np.asarray(target[:2], dtype=float) - np.asarray(parent[:2], dtype=float)
    n = d / np.linalg.norm(d)
    t = np.asarray(target[:2], dtype=float)
    return n, t + cell * n, t + (width + 2 * cell) * n


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``p`` to segment ``ab`` (metres)."""
    ab = b - a
    L = float(ab @ ab)
    s = 0.0 if L == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L))
    return float(np.linalg.norm(p - (a + s * ab)))
