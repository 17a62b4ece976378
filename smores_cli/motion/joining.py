"""Joining the routing grid: a collision-free first leg from where each module stands (Sec. 5.3.1).

Modules start anywhere on the floor.  Each one turns towards a grid node near
it, drives there and turns to the nearer grid axis.  Two modules (or
helpers) starting close together may not be able to do this at the same time,
so the legs run in a few *slots* of equal length: a module stands at its
start before its slot and at its node after it.  Nodes and slots are chosen
greedily (nearest node first, earliest slot first); every pair of legs is
checked as swept squares (:func:`smores_cli.core.separation.tracks_clear`:
no interpenetration, and the clearance from modules in place).  Modules that
touch (a reconfiguration's undocked ones) first step apart by clearance moves
(:mod:`smores_cli.motion.clearance`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from smores_cli.core import PlanningError, tracks_clear

from .clearance import clearance_moves, packed
from .primitives import TrackBuilder

__all__ = ["axis_heading", "axis_of", "join_grid"]

_PENETRATION = 2.5e-4  # m two moving squares may touch by: half the checker's allowance
_REORDERS = 8  # times the legs are placed again with the one that could not join first

def axis_heading(theta: float) -> float:
    """The heading along a grid axis nearest ``theta`` (rad, unwrapped)."""
    return round(theta / (math.pi / 2)) * (math.pi / 2)


def axis_of(theta: float) -> int:
    """0 if ``theta`` points along the grid's x axis (either way), 1 along y."""
    return round(theta / (math.pi / 2)) % 2


def join_grid(starts: dict, grid, kin, width: float, blocked: set, radius: float | None = None,
              max_slots: int = 4, structure=None) -> tuple:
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
        Start slots tried in the given order.  Modules packed together (a
        reconfiguration's undocked ones: closer than ``w sqrt(2)``, so that
        they cannot turn in place), or modules for which no slot works, first
        step apart by clearance moves on their lattice
        (:func:`smores_cli.motion.clearance.clearance_moves`, to 2 w from every other
        body, else 3 w), and all legs start after them, with up to twice as
        many slots.  If that fails too, the legs are placed again with
        the entity that could not join first (up to 8 times, up to twice as
        many slots).
    structure : array_like, shape (k, 2), optional
        Centres of the modules in place (metres): clearance moves keep off them.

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
    slot = (3 * math.pi / 4) / kin.turn_rate + radius / kin.speed
    structure = np.zeros((0, 2)) if structure is None else np.asarray(structure, dtype=float).reshape(-1, 2)
    # a cube turning in place sweeps w / sqrt(2): modules closer than w sqrt(2) (touching) step apart first
    tight = bool(packed(starts, structure, width * math.sqrt(2)))
    spacings = (2 * width, 3 * width, None) if tight else (None, 2 * width, 3 * width)
    stuck = None
    for spacing in spacings:
        prefix, t0 = clearance_moves(starts, structure, kin, width, spacing) if spacing else ({}, 0.0)
        if spacing and not prefix:
            continue
        parked = {e: (prefix[e].pose if e in prefix else starts[e]) for e in ids}
        joined, stuck = _slots(ids, parked, prefix, t0, structure, grid, kin, width, blocked, radius, slot,
                               range(1, (2 if spacing else 1) * max_slots + 1))
        if joined is not None:
            return joined
    # the legs are placed greedily in id order: one that finds every node and slot taken goes first next time
    order, tried = list(ids), set()
    while stuck not in tried and len(tried) < _REORDERS:
        tried.add(stuck)
        order = [stuck] + [e for e in order if e != stuck]
        joined, stuck = _slots(order, starts, {}, 0.0, structure, grid, kin, width, blocked, radius, slot,
                               range(1, 2 * max_slots + 1))
        if joined is not None:
            return joined
    raise PlanningError(f"module {stuck!r} cannot join the routing grid without coming closer than {width} m "
                        "to another module", field="modules", subject="poses")


def _slots(ids, starts, prefix, t0, structure, grid, kin, width, blocked, radius, slot, counts):
    """The first of ``counts`` slots that works: ``(joined, None)``, else ``(None, id)`` of one that cannot join.

    Legs keep the squares apart, and the clearance from the ``structure`` (centres, m) standing in place.
    """
    xy = np.array([starts[e][:2] for e in ids], dtype=float)
    kd = cKDTree(xy)
    near = kd.query_ball_point(xy, r=2 * radius + width)
    fixed = [[] for _ in ids]
    if len(structure):
        for idx, js in enumerate(cKDTree(structure).query_ball_point(xy, r=2 * radius + width)):
            fixed[idx] = [np.array([[0.0, structure[j][0], structure[j][1], 0.0]]) for j in sorted(js)]
    stuck = None
    for slots in counts:
        joined, stuck = _try(ids, starts, prefix, t0, kd, near, fixed, grid, kin, width, blocked, radius, slot,
                             slots)
        if joined is not None:
            return joined, None
    return None, stuck


def _try(ids, starts, prefix, t0, kd, near, fixed, grid, kin, width, blocked, radius, slot, slots):
    """``((tracks, nodes, t_end), None)`` with ``slots`` slots after ``t0`` (s), or ``(None, id)`` of the first
    that cannot join; an entity with a ``prefix`` track (clearance moves) starts where it ends."""
    t_end = t0 + slots * slot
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
                tb = _start(prefix.get(e), x, y, th)
                tb.wait_until(t0 + s * slot)
                gx, gy = grid.xy(node)
                tb.face_towards(gx, gy, kin.turn_rate)
                tb.drive_to(gx, gy, kin.speed)
                tb.turn_to(axis_heading(tb.pose[2]), kin.turn_rate)
                tb.wait_until(t_end)
                arr = tb.array()
                if all(tracks_clear(arr, o, width, -_PENETRATION) for o in others) and \
                        all(tracks_clear(arr, f, width, kin.clearance, relaxed=True) for f in fixed[idx]):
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


def _start(prefix, x, y, th) -> TrackBuilder:
    """A new track: a copy of ``prefix`` if given, else standing at ``(x, y, th)`` from t = 0."""
    if prefix is None:
        return TrackBuilder(0.0, x, y, th)
    tb = TrackBuilder(*prefix.rows[0])
    tb.extend(prefix.rows)
    return tb
