"""One module's way to its dock: waiting, routing, the docking piece (Sec. 5.3).

Shared by :mod:`smores_cli.choreography` (which orders the actions) and
:mod:`smores_cli.helping` (actions carried by a helper).  Everything is in
m_tau's frame, times in steps of ``cell / speed`` seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlanningError
from .geometry import wrap_angle
from .model import id_key
from .motion import TrackBuilder
from .routing import footprint, route_agent

__all__ = ["Agent", "Dock", "axis_heading", "axis_of", "follow", "heading_after", "nearest_heading", "earliest",
           "shift", "clear_zone", "free_nodes_near", "route_and_dock"]


@dataclass
class Agent:
    """Where an entity stands, idle, between its moves (mutable planning state)."""

    node: tuple
    axis: int
    free_from: int  # step from which it stands idle at ``node``
    track: TrackBuilder


@dataclass(frozen=True)
class Dock:
    """Geometry of one docking action in m_tau's frame."""

    module: object
    to: object
    staging_node: tuple
    lane: np.ndarray  # (3, 2): staging node, staging point, target
    target: np.ndarray  # (3,) local target pose
    blocks: tuple  # modules whose targets lie in this lane (must dock later)


def axis_heading(theta: float) -> float:
    return round(theta / (math.pi / 2)) * (math.pi / 2)


def axis_of(theta: float) -> int:
    return int(round(theta / (math.pi / 2))) % 2


def follow(track: TrackBuilder, path, step, turn_steps, cell, res, owner):
    """Append a grid path to a track and hold its nodes; returns the time the module first moved."""
    first_move = None
    for (k, node, ax), (k2, node2, ax2) in zip(path[:-1], path[1:]):
        track.wait_until(k * step)
        if node2 != node:
            res.hold(owner, k, node, node2)
            track.drive_to(node2[0] * cell, node2[1] * cell, cell / step)
        elif ax2 != ax:
            for q in range(k, k2):
                res.hold(owner, q, node)
            track.turn_to(track.pose[2] + math.pi / 2, (math.pi / 2) / (turn_steps * step))
        else:
            res.hold(owner, k, node)
            continue
        if first_move is None:
            first_move = k * step
    return first_move


def heading_after(path, theta):
    for (_, node, ax), (_, node2, ax2) in zip(path[:-1], path[1:]):
        if node == node2 and ax != ax2:
            theta += math.pi / 2
    return theta


def nearest_heading(theta, target):
    """The heading equal to ``target`` modulo 2 pi that is nearest ``theta`` (both rad)."""
    return theta + float(wrap_angle(target - theta))


def earliest(reach, wait_ok, fits, k_from: int, tries: int = 400, replans: int = 6):
    """Earliest step k >= k_from at which a timed piece can start, and the path that gets there.

    ``reach(until)`` routes to the piece's start node, arriving as early as
    possible (``until=None``) or in time to wait there until step ``until``;
    ``wait_ok(k)`` says whether the node is free at step k; ``fits(k)`` is
    ``True`` if the piece can start at step k, ``"never"`` if it cannot at
    any later step either, a step number to try from there, anything else to
    try the next step.  This is the *Wait* strategy of
    prioritized planning; a blocked wait triggers a new route (*Avoid*).
    """
    path = reach(None)
    if path is None:
        return None
    k = max(k_from, path[-1][0])
    verified = path[-1][0]
    for _ in range(tries):
        while path is not None and verified < k and wait_ok(verified):
            verified += 1
        if path is None or verified < k:
            if replans == 0:
                return None
            replans -= 1
            path = reach(k)
            if path is None:
                k += 1
                continue
            verified = k
        verdict = fits(k)
        if verdict is True:
            return path, k
        if verdict == "never":
            return None
        k = verdict if isinstance(verdict, int) and not isinstance(verdict, bool) and verdict > k else k + 1
    return None


def shift(track: np.ndarray, dt: float) -> np.ndarray:
    return track + np.array([dt, 0.0, 0.0, 0.0])


def clear_zone(res, grid, movers, zone, k_from, turn_steps, step, everyone=None, strict=True):
    """Stage 2: entities standing idle where docking will happen move to the nearest free node outside.

    ``movers`` are the entities to clear (updated in place, and in
    ``everyone`` when given); with ``strict`` an entity that cannot get out
    is an error, else it stays.
    """
    everyone = movers if everyone is None else everyone
    pending = sorted((e for e, ag in movers.items() if ag.node in zone), key=id_key)
    taken = {ag.node for ag in everyone.values()}
    while pending:
        stuck = []
        for e in pending:
            ag = movers[e]
            moved = False
            dests = free_nodes_near(ag.node, zone, taken, res, e, limit=12)
            departures = [ag.free_from + d for d in (0, 2, 5, 10, 20, 40)]
            for dest, k0 in ((dest, k0) for k0 in departures for dest in dests):
                if not all(res.node_free(ag.node, q, e) for q in range(ag.free_from, k0 + 1)):
                    continue
                path = route_agent(res, e, ag.node, ag.axis, k0, dest, turn_steps, horizon=200)
                if path is None or not res.unused_from([dest], path[-1][0], e):
                    continue
                for q in range(ag.free_from, k0):
                    res.hold(e, q, ag.node)
                del res.idle[ag.node]
                follow(ag.track, path, step, turn_steps, grid.cell, res, e)
                k_arr, node, axis = path[-1]
                taken.discard(ag.node)
                taken.add(dest)
                res.idle[dest] = (e, grid.xy(dest), k_arr)
                movers[e] = everyone[e] = Agent(node=dest, axis=axis, free_from=k_arr, track=ag.track)
                moved = True
                break
            if not moved:
                stuck.append(e)
        if len(stuck) == len(pending):
            if not strict:
                return
            names = ", ".join(repr(e) for e in stuck[:8])
            raise PlanningError(f"modules {names} cannot get out of the way of the assembly (no free route)",
                                field="modules", subject="poses")
        pending = stuck


def free_nodes_near(node, zone, taken, res, owner, limit):
    """Nearest nodes outside ``zone`` and not taken, by breadth-first rings."""
    found = []
    for r in range(1, 60):
        ring = [(node[0] + i, node[1] + j) for i in range(-r, r + 1) for j in range(-r, r + 1)
                if max(abs(i), abs(j)) == r]
        ring.sort(key=lambda n: ((n[0] - node[0]) ** 2 + (n[1] - node[1]) ** 2, n))
        for n in ring:
            if n not in zone and n not in taken and n not in res.forever_nodes and res.unused_from([n], 0, owner):
                found.append(n)
                if len(found) >= limit:
                    return found
    return found


def route_and_dock(res, grid, ag, d, m, k_start, k_ready, kin, step, turn_steps, width):
    """Stages 3-4 for one module; returns (start s, approach s, docked s, docked step)."""
    placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
    lane_nodes, lane_edges = footprint(grid, d.lane, width)
    horizon = 4 * (abs(ag.node[0] - d.staging_node[0]) + abs(ag.node[1] - d.staging_node[1])) + 120
    shapes = {}

    def reach(until):
        h = horizon if until is None else until - k_start + 1
        return route_agent(res, m, ag.node, ag.axis, k_start, d.staging_node, turn_steps, horizon=h,
                           goal_until=until)

    def phase_shape(theta):
        key = round(theta, 9)
        if key not in shapes:
            gx, gy = grid.xy(d.staging_node)
            tb = TrackBuilder(0.0, gx, gy, theta)
            sx, sy = d.lane[1]
            tb.face_towards(sx, sy, kin.turn_rate)
            tb.drive_to(sx, sy, kin.speed)
            tb.turn_to(nearest_heading(tb.pose[2], d.target[2]), kin.turn_rate)
            t_approach = tb.t
            tb.drive_to(d.target[0], d.target[1], kin.approach_speed)
            tb.wait_until(tb.t + kin.dock_time)
            shapes[key] = (tb.array(), t_approach, tb.t, math.ceil(tb.t / step - 1e-9))
        return shapes[key]

    found_path = [None]

    def reach_tracked(until):
        found_path[0] = reach(until)
        return found_path[0]

    def fits(k):
        theta = heading_after(found_path[0], ag.track.pose[2])
        shape, _, _, n_steps = phase_shape(theta)
        why = res.piece_conflict(m, shift(shape, k * step), lane_nodes, lane_edges, k, k + n_steps, step)
        if why:
            return why
        last = res.last_used_by_others(placed_nodes | placed_edges, m)
        return True if last < k + n_steps else last + 1 - n_steps

    found = earliest(reach_tracked, lambda k: res.node_free(d.staging_node, k, m), fits, k_ready)
    if found is None:
        raise PlanningError(f"module {m!r} finds no collision-free route to dock to {d.to!r} "
                            "(tried waiting and rerouting)", field="groups")
    path, k_dock = found
    shape, t_app, t_dock, n_steps = phase_shape(heading_after(path, ag.track.pose[2]))
    phase = shift(shape, k_dock * step)
    k_end = k_dock + n_steps
    del res.idle[ag.node]
    for q in range(ag.free_from, k_start):
        res.hold(m, q, ag.node)
    first = follow(ag.track, path, step, turn_steps, grid.cell, res, m)
    for q in range(path[-1][0], k_dock):
        res.hold(m, q, d.staging_node)
    ag.track.wait_until(k_dock * step)
    ag.track.extend(phase)
    res.hold_piece(m, phase, lane_nodes, lane_edges, k_dock, k_end)
    res.hold_piece(m, phase[-1:], placed_nodes, placed_edges, k_end, k_end, forever=True)
    start = first if first is not None else k_dock * step
    return start, k_dock * step + t_app, k_dock * step + t_dock, k_end
