"""Docking LEFT/RIGHT faces with a helping module (Sec. 5.3.3, Fig. 7).

The helper drives to the module, docks its TOP to the face opposite the
docking face, lifts and carries it on the grid, swings it to face its parent,
pushes it home, undocks, and parks out of the way.
"""

from __future__ import annotations

import math

import numpy as np

from .docking import (Agent, axis_heading, axis_of, clear_zone, earliest, follow, heading_after, nearest_heading,
                      shift)
from .errors import PlanningError
from .motion import PairBuilder, TrackBuilder
from .routing import DIRS, footprint, footprint_of, hold_pair, pair_footprint, route_agent, route_pair

__all__ = ["pair_turn_rate", "route_and_dock_helped", "helper_sweep"]


def follow_pair(pb: PairBuilder, path, step, turn_steps, cell, res, owner):
    """Append a carried pair's grid path (from :func:`route_pair`) to its tracks and hold its footprint."""
    for (k, node, hd, _), (k2, node2, hd2, move) in zip(path[:-1], path[1:]):
        pb.wait_until(k * step)
        if move == "wait":
            hold_pair(res, owner, node, hd, "wait", k)
        elif move in ("forward", "backward"):
            hold_pair(res, owner, node, hd, move, k)
            pb.drive_to(node2[0] * cell, node2[1] * cell, cell / step)
        else:
            hold_pair(res, owner, node, hd, move, k, turn_steps)
            dh = math.pi / 2 if move == "turn+" else -math.pi / 2
            pb.turn_to(pb.helper.pose[2] + dh, (math.pi / 2) / (turn_steps * step))


def pair_heading_after(path, theta):
    for *_, move in path[1:]:
        if move in ("turn+", "turn-"):
            theta += math.pi / 2 if move == "turn+" else -math.pi / 2
    return theta


def sweep(tracks):
    return [tr[:, 1:3] for tr in tracks]


def pair_turn_rate(kin, width) -> float:
    """Turn rate of a helper carrying a module: the module, one width out, must not exceed ``speed``."""
    return min(kin.turn_rate, kin.speed / width)


def route_and_dock_helped(res, grid, agents, d, act, k_start, k_ready, kin, step, turn_steps, pair_turn_steps,
                           width, zone):
    """Stages 3-4 for an action whose moving face is LEFT/RIGHT (Sec. 5.3.3, Fig. 7).

    The helper drives to a node beside the module, turns its TOP to the
    module's face opposite the docking face, docks, and backs off a little
    with the module lifted; it carries it on the grid to the staging spot,
    turns it to face its parent and pushes it home; then it undocks, backs
    away and parks on a free node.  Returns (start, approach, docked, docked
    step, pickup, release) in seconds (the docked step as an int).
    """
    m, hid = act.module, act.helper
    ma, ha = agents[m], agents[hid]
    pair = frozenset((m, hid))
    back = act.face.opposite
    k_h0 = max(k_start, ha.free_from)
    options = []
    for q in (0, 1, -1, 2):
        theta_m = ma.track.pose[2] + q * math.pi / 2
        k_u = int(round((theta_m + back.angle) / (math.pi / 2))) % 4
        pick = (ma.node[0] + DIRS[k_u][0], ma.node[1] + DIRS[k_u][1])
        if pick in res.forever_nodes or (pick in res.idle and res.idle[pick][0] != hid):
            continue
        options.append((q, theta_m, k_u, pick))
    for q, theta_m, k_u, pick in options:
        turn_m = abs(q) * turn_steps
        u = DIRS[k_u]
        shapes = {}

        def pickup_shape(h_theta):
            key = round(h_theta, 9)
            if key not in shapes:
                px, py = grid.xy(pick)
                mx, my = grid.xy(ma.node)
                hb, mb = TrackBuilder(0.0, px, py, h_theta), TrackBuilder(0.0, mx, my, theta_m)
                hb.turn_to(nearest_heading(h_theta, math.atan2(-u[1], -u[0])), kin.turn_rate)
                hb.drive_to(mx + width * u[0], my + width * u[1], kin.approach_speed)
                hb.wait_until(hb.t + kin.dock_time)
                mb.wait_until(hb.t)
                t_pick = hb.t
                PairBuilder(hb, mb, width).drive_to(px, py, kin.approach_speed)
                n_steps = math.ceil(hb.t / step - 1e-9)
                hb.wait_until(n_steps * step)
                mb.wait_until(n_steps * step)
                tracks = [hb.array(), mb.array()]
                shapes[key] = (tracks, footprint_of(grid, sweep(tracks), width), t_pick, n_steps)
            return shapes[key]

        h_path = [None]

        def reach(until):
            h = 400 if until is None else until - k_h0 + 1
            h_path[0] = route_agent(res, hid, ha.node, ha.axis, k_h0, pick, turn_steps, horizon=h, goal_until=until)
            return h_path[0]

        def fits(k):
            tracks, (nodes, edges), _, n_steps = pickup_shape(heading_after(h_path[0], ha.track.pose[2]))
            if k - turn_m < ma.free_from:
                return "later"
            return res.piece_conflict(pair, [shift(t, k * step) for t in tracks], nodes, edges, k, k + n_steps,
                                      step) or True

        found = earliest(reach, lambda k: res.node_free(pick, k, hid), fits, max(k_h0, ma.free_from + turn_m))
        if found is None:
            continue
        path, k_pick = found
        h_theta = heading_after(path, ha.track.pose[2])
        tracks, (p_nodes, p_edges), t_pick, n_pick = pickup_shape(h_theta)
        pickup_tracks = [shift(t, k_pick * step) for t in tracks]
        k_carry = k_pick + n_pick
        delivered = carry_and_deliver(res, grid, pair, hid, m, d, pick, (k_u + 2) % 4, k_carry, k_ready, kin, step,
                                       pair_turn_steps, width, zone, pickup_tracks[0][-1, 3], theta_m)
        if delivered is None:
            continue
        c_path, k_deliver, deliver, (d_nodes, d_edges), t_approach, t_docked, k_end, park = delivered
        # commit: the module waits (and turns), the helper drives over, picks it up, carries and delivers it
        del res.idle[ma.node]
        del res.idle[ha.node]
        for qk in range(ma.free_from, k_pick):
            res.hold(m, qk, ma.node)
        for qk in range(ha.free_from, k_h0):
            res.hold(hid, qk, ha.node)
        first_h = follow(ha.track, path, step, turn_steps, grid.cell, res, hid)
        for qk in range(path[-1][0], k_pick):
            res.hold(hid, qk, pick)
        ha.track.wait_until(k_pick * step)
        ma.track.wait_until((k_pick - turn_m) * step)
        if q:
            ma.track.turn_to(theta_m, (abs(q) * math.pi / 2) / (turn_m * step))
        ma.track.wait_until(k_pick * step)
        for tb, tr in zip((ha.track, ma.track), pickup_tracks):
            tb.extend(tr)
        res.hold_piece(pair, pickup_tracks, p_nodes, p_edges, k_pick, k_carry)
        live = PairBuilder(ha.track, ma.track, width)
        follow_pair(live, c_path, step, pair_turn_steps, grid.cell, res, pair)
        k_arrive, stage_node, stage_heading, _ = c_path[-1]
        hold_pair(res, pair, stage_node, stage_heading, "wait", k_arrive, k_deliver - k_arrive)
        live.wait_until(k_deliver * step)
        for tb, tr in zip((ha.track, ma.track), deliver):
            tb.extend(tr)
        res.hold_piece(pair, deliver, d_nodes, d_edges, k_deliver, k_end)
        k_docked = math.ceil(t_docked / step - 1e-9)
        placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
        res.hold_piece(m, deliver[1][-1:], placed_nodes, placed_edges, k_docked, k_docked, forever=True)
        res.idle[park] = (hid, grid.xy(park), k_end)
        agents[hid] = Agent(node=park, axis=axis_of(ha.track.pose[2]), free_from=k_end, track=ha.track)
        if park in zone:  # out of the way of the docks still to come
            clear_zone(res, grid, {hid: agents[hid]}, zone, k_end, turn_steps, step, agents, strict=False)
        start = first_h if first_h is not None else k_pick * step
        return start, t_approach, t_docked, k_docked, k_pick * step + t_pick, t_docked
    raise PlanningError(f"helper {hid!r} finds no collision-free way to carry module {m!r} to {d.to!r}",
                        field="groups")


def carry_and_deliver(res, grid, pair, hid, m, d, pick, heading, k_carry, k_ready, kin, step, pair_turn_steps,
                       width, zone, h_theta, m_theta):
    """Route the carried pair to the staging spot; plan the push home and the helper's retreat.

    Returns (path, start step, [helper, module] tracks, footprint, approach s, docked s, end step, park node)
    or ``None``.
    """
    n = (d.lane[1] - d.target[:2]) / np.linalg.norm(d.lane[1] - d.target[:2])  # outward face normal
    helper_stage = d.lane[1] + width * n
    final_heading = math.atan2(-n[1], -n[0])
    stage_node = grid.nearest(*helper_stage, rings=1)[0]
    placed_nodes, placed_edges = footprint(grid, [d.target[:2]], width)
    rate = pair_turn_rate(kin, width)
    shapes = {}

    def deliver_shape(theta):
        key = round(theta, 9)
        if key in shapes:
            return shapes[key]
        sx, sy = grid.xy(stage_node)
        hb = TrackBuilder(0.0, sx, sy, theta)
        mb = TrackBuilder(0.0, sx + width * math.cos(theta), sy + width * math.sin(theta), m_theta + theta - h_theta)
        pb = PairBuilder(hb, mb, width)
        pb.face_towards(*helper_stage, rate)
        pb.drive_to(*helper_stage, kin.speed)
        pb.turn_to(nearest_heading(hb.pose[2], final_heading), rate)
        t_approach = hb.t
        pb.drive_to(*(d.target[:2] + width * n), kin.approach_speed)
        pb.wait_until(hb.t + kin.dock_time)
        t_docked = hb.t
        hb.drive_to(*(d.lane[1]), kin.approach_speed)  # undock and back off one cell from the face
        park = next((node for node in grid.nearest(*d.lane[1], rings=2)
                     if node not in res.idle and node not in res.forever_nodes), None)
        if park is None:
            shapes[key] = None
            return None
        hb.face_towards(*grid.xy(park), kin.turn_rate)
        hb.drive_to(*grid.xy(park), kin.speed)
        hb.turn_to(axis_heading(hb.pose[2]), kin.turn_rate)
        n_steps = math.ceil(hb.t / step - 1e-9)
        hb.wait_until(n_steps * step)
        mb.wait_until(n_steps * step)
        tracks = [hb.array(), mb.array()]
        shapes[key] = (tracks, footprint_of(grid, sweep(tracks), width), t_approach, t_docked, n_steps, park)
        return shapes[key]

    c_path = [None]

    def reach(until):
        h = 400 if until is None else until - k_carry + 1
        c_path[0] = route_pair(res, pair, pick, heading, k_carry, stage_node, pair_turn_steps, horizon=h,
                               goal_until=until)
        return c_path[0]

    def fits(k):
        shape = deliver_shape(pair_heading_after(c_path[0], h_theta))
        if shape is None:
            return "never"
        tracks, (nodes, edges), _, t_docked, n_steps, park = shape
        k_docked = k + math.ceil(t_docked / step - 1e-9)
        why = res.piece_conflict(pair, [shift(t, k * step) for t in tracks], nodes, edges, k, k + n_steps, step)
        if why:
            return why
        need = max(res.last_used_by_others(placed_nodes | placed_edges, m) + 1 - (k_docked - k),
                   res.last_used_by_others([park], hid) + 1 - n_steps)
        return True if need <= k else need

    def wait_ok(k):
        return pair_wait_free(res, pair, stage_node, c_path[0][-1][2], k)

    found = earliest(reach, wait_ok, fits, k_ready)
    if found is None:
        return None
    path, k = found
    tracks, fp, t_approach, t_docked, n_steps, park = deliver_shape(pair_heading_after(path, h_theta))
    return (path, k, [shift(t, k * step) for t in tracks], fp, k * step + t_approach, k * step + t_docked,
            k + n_steps, park)


def helper_sweep(d, grid, width) -> list:
    """Polylines covering where a helper delivering ``d`` and its load may go (stage 4 with a helper)."""
    n = (d.lane[1] - d.target[:2]) / np.linalg.norm(d.lane[1] - d.target[:2])
    helper_stage = d.lane[1] + width * n
    stage = np.array(grid.xy(grid.nearest(*helper_stage, rings=1)[0]))
    ring = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 25)]) * width
    return [np.array([stage, helper_stage, d.target[:2] + width * n]), stage + ring, helper_stage + ring]


def pair_wait_free(res, owner, node, heading, k):
    nodes, edges = pair_footprint(node, heading, "wait")
    return all(res.node_free(n, k, owner) for n in nodes) and all(res.edge_free(a, b, k, owner) for a, b in edges)
