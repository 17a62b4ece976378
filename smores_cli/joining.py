"""Joining the routing grid: a collision-free first leg from where each module stands (Sec. 5.3.1).

Modules start anywhere on the floor.  Each one turns towards a grid node near
it, drives there and turns to the nearer grid axis.  Two modules (or
helpers) starting close together may not be able to do this at the same time,
so the legs run in a few *slots* of equal length: a module stands at its
start before its slot and at its node after it.  Nodes and slots are chosen
greedily (nearest node first, earliest slot first); every pair of legs is
checked exactly with :func:`smores_cli.motion.min_distance`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from .errors import PlanningError
from .motion import TrackBuilder, min_distance

__all__ = ["join_grid", "axis_heading", "axis_of"]


def axis_heading(theta: float) -> float:
    """The heading along a grid axis nearest ``theta`` (rad, unwrapped)."""
    return round(theta / (math.pi / 2)) * (math.pi / 2)


def axis_of(theta: float) -> int:
    """0 if ``theta`` points along the grid's x axis (either way), 1 along y."""
    return int(round(theta / (math.pi / 2))) % 2


def join_grid(starts: dict, grid, kin, width: float, blocked: set, radius: float | None = None,
              max_slots: int = 4) -> tuple:
    """Give every entity a node and a timed first leg to it.

    Parameters
    ----------
    starts : dict
        ``id -> (x, y, theta)`` in m_tau's frame (metres, rad).
    grid : Grid
    kin : Kinematics
    width : float
        w, metres: the least centre distance.
    blocked : set
        Nodes no entity may join at (held by the root).
    radius : float, optional
        Farthest node considered, metres (default 2.5 cells).
    max_slots : int
        Start slots tried in the given order; if none works, entities are taken
        outermost first (from the centroid of the starts) with up to four times
        as many slots, so that modules packed together (a reconfiguration's
        undocked ones) leave one after another.

    Returns
    -------
    (tracks, nodes, t_end) : (dict, dict, float)
        ``id -> TrackBuilder`` ending at its node at ``t_end`` (s), ``id -> node``.

    Raises
    ------
    PlanningError
        If some entity has no free node and slot; the message names it.
    """
    radius = 2.5 * grid.cell if radius is None else radius
    ids = list(starts)
    if not ids:
        return {}, {}, 0.0
    xy = np.array([starts[e][:2] for e in ids], dtype=float)
    kd = cKDTree(xy)
    near = kd.query_ball_point(xy, r=2 * radius + width)
    slot = (3 * math.pi / 4) / kin.turn_rate + radius / kin.speed
    for slots in range(1, max_slots + 1):
        joined, stuck = _try(ids, starts, kd, near, grid, kin, width, blocked, radius, slot, slots)
        if joined is not None:
            return joined
    # packed starts (a reconfiguration's undocked modules touch): the outermost leave first, the others wait
    centre = xy.mean(axis=0)
    outer = sorted(range(len(ids)), key=lambda i: (-round(float(np.hypot(*(xy[i] - centre))), 9), i))
    order = [ids[i] for i in outer]
    kd2 = cKDTree(xy[outer])
    near2 = kd2.query_ball_point(xy[outer], r=2 * radius + width)
    for slots in range(max_slots + 1, 4 * max_slots + 1):
        joined, _ = _try(order, starts, kd2, near2, grid, kin, width, blocked, radius, slot, slots)
        if joined is not None:
            return joined
    raise PlanningError(f"module {stuck!r} cannot join the routing grid without coming closer than {width} m "
                        "to another module", field="modules", subject="poses")


def _try(ids, starts, kd, near, grid, kin, width, blocked, radius, slot, slots):
    """``((tracks, nodes, t_end), None)`` with ``slots`` slots, or ``(None, id)`` of the first that cannot join."""
    t_end = slots * slot
    taken = set(blocked)
    tracks, nodes, arrays = {}, {}, {}
    for idx, e in enumerate(ids):
        x, y, th = starts[e]
        others = [arrays[ids[j]] for j in near[idx] if ids[j] in arrays]
        best = None
        # nodes not within w of another entity's start first, so that nobody is shut in at its start
        cands = [n for n in grid.near(x, y, radius) if n not in taken]
        crowded = {n for n in cands if any(j != idx for j in kd.query_ball_point(grid.xy(n), width))}
        for node in [n for n in cands if n not in crowded] + [n for n in cands if n in crowded]:
            for s in range(slots):
                tb = TrackBuilder(0.0, x, y, th)
                tb.wait_until(s * slot)
                gx, gy = grid.xy(node)
                tb.face_towards(gx, gy, kin.turn_rate)
                tb.drive_to(gx, gy, kin.speed)
                tb.turn_to(axis_heading(tb.pose[2]), kin.turn_rate)
                tb.wait_until(t_end)
                arr = tb.array()
                if all(min_distance(arr, o)[0] >= width - 1e-9 for o in others):
                    best = (node, tb, arr)
                    break
            if best:
                break
        if best is None:
            return None, e
        node, tb, arr = best
        taken.add(node)
        tracks[e], nodes[e], arrays[e] = tb, node, arr
    return (tracks, nodes, t_end), None
