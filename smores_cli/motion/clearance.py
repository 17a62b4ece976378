"""Clearance moves: packed modules step apart on their own lattice before they join the routing grid.

After a reconfiguration's undocks (Sec. 6.4) the freed modules stand where
they were docked: on the structure's lattice, centres w apart, faces
touching, some of them surrounded by others or by the part of the structure
that stays.  None of them can turn in place or head for a node of the routing
grid until its neighbours have made room; the paper notes that such
reconfigurations need clearance moves.  This module plans them.

Model.  The lattice is ``o + w Z^2`` along the axes of m_tau's frame, ``o``
the centre of one of the packed modules; time is cut into steps of
``tau_l = w / v_max``.  A module on the lattice is at a node with its heading
along one of the two axes; in one step it waits or drives to the neighbour
along its axis (forwards or backwards, Eq. 4); a quarter turn in place takes
``ceil((pi/2) / omega_max / tau_l)`` steps.

Safety (the rule of :mod:`smores_cli.motion.spacetime` with cell ``w``).  During a
step a module holds the node it is at and, while driving, the node it drives
to; no two modules hold a node in the same step, so their centres stay at
least w apart (cubes side by side, the shells' relief between them).  A cube
turning in place sweeps a disc of radius ``w / sqrt(2)``: nobody may stand on
its four neighbours meanwhile (the diagonal ones, ``w sqrt(2)`` away, are
clear).  What is not on the lattice (a module on the floor at any heading, a
helper) closes every node within ``w sqrt(2)`` of it.

Clearance (safety contract v2).  A module moving away from its docking keeps
``kin.clearance`` from every module that stays docked or, where it starts
closer (its old neighbours, touching), comes no closer.  On the lattice the
separation of two squares ``d`` nodes apart (Chebyshev) is ``(d - 1) w``: a
module never drives onto a node within the clearance of a kept module unless
that brings it no nearer (sliding along a neighbour it touches, or moving
away).  A kept module off the lattice closes every node within
``w sqrt(2) + clearance`` of it.

Goal.  Each packed module parks where every other body (the structure, what
is off the lattice, the other packed modules where they stand or have
parked) is at least ``spacing`` away (2 w by default), and half a module
farther from the other packed modules' starts, so as to leave their ways out
open; from there it joins the routing grid like any module on the floor
(:mod:`smores_cli.motion.joining`).  Modules are planned one at a time by
prioritised planning (Silver 2005) with A* in space-time, the outermost
first, each to the first such place it reaches.  A module without a way out
yet is tried again once the others have theirs, since it may leave through
the places they vacate; a module still shut in goes first in a second
round.  Large blocks (tens of modules) can wall their middle in with modules
parked just outside: then the parking places are fixed ones outside the
packed modules' bounding box, ``ceil(spacing / w)`` nodes apart, filled from
the outermost ring in, so that nobody leaving later has to squeeze between
modules parked before it (slower, never walled in).

References
----------
Silver, D. (2005). Cooperative pathfinding.  AIIDE.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
from scipy.spatial import cKDTree

from smores_cli.core import PlanningError, id_key

from .primitives import TrackBuilder

__all__ = ["clearance_moves", "packed"]

_ON = 1e-6  # relative tolerance of "on the lattice" (positions in units of w, headings in rad)
_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def _aligned(theta: float) -> bool:
    return abs(math.remainder(theta, math.pi / 2)) < _ON


def packed(starts: dict, structure: np.ndarray, spacing: float) -> list:
    """The entities of ``starts`` with another start or a structure centre closer than ``spacing`` (m)."""
    ids = sorted(starts, key=id_key)
    if not ids:
        return []
    xy = np.array([starts[e][:2] for e in ids], dtype=float)
    pts = np.vstack([xy, np.asarray(structure, dtype=float).reshape(-1, 2)])
    kd = cKDTree(pts)
    counts = kd.query_ball_point(xy, r=spacing - 1e-9, return_length=True)
    return [e for e, c in zip(ids, counts) if c > 1]


class _Lattice:
    """Reservations on the lattice ``o + w Z^2``: who holds which node in which step."""

    def __init__(self, origin, width):
        self.o, self.w = np.asarray(origin, dtype=float), float(width)
        self.closed, self.no_turn = set(), set()  # static: nodes nobody may hold / turn on
        self.body = {}  # (node, k) -> owner
        self.sweep = {}  # (node, k) -> owner turning next to it
        self.forever = {}  # node -> (since, owner): parked, or standing at its start until planned
        self.last = {}  # node -> last step anyone holds or sweeps it
        self.horizon = 0  # after this step nothing but the forever holds changes
        self.inside = set()  # the nodes searched
        self.box = ((0, 0), (-1, -1))  # corners of the packed modules' bounding box: nobody parks inside
        self.guard = {}  # node -> docked lattice nodes whose clearance it lies within (see ``closer``)

    def xy(self, node) -> np.ndarray:
        return self.o + self.w * np.asarray(node, dtype=float)

    def node(self, x, y):
        """The node at ``(x, y)`` or None if it is off the lattice."""
        q = (np.array([x, y]) - self.o) / self.w
        r = np.round(q)
        return (int(r[0]), int(r[1])) if np.all(np.abs(q - r) < _ON) else None

    def _other(self, node, k, me) -> bool:
        """Somebody else stands on ``node`` during step ``k``."""
        if self.body.get((node, k), me) != me:
            return True
        f = self.forever.get(node)
        return f is not None and f[1] != me and k >= f[0]

    def free(self, node, k, me) -> bool:
        return node not in self.closed and not self._other(node, k, me) and self.sweep.get((node, k), me) == me

    def can_turn(self, node, k0, k1, me) -> bool:
        if node in self.no_turn:
            return False
        for k in range(k0, k1):
            if not self.free(node, k, me):
                return False
            for di, dj in _NEIGHBOURS:
                if self._other((node[0] + di, node[1] + dj), k, me):
                    return False
        return True

    def closer(self, node, to) -> bool:
        """Whether driving from ``node`` to its neighbour ``to`` comes closer to a docked module that ``to``
        lies within the clearance of (Chebyshev distance on the lattice: the squares' separation is
        ``(d - 1) w``), which safety contract v2 allows only up to the clearance."""
        for d in self.guard.get(to, ()):
            if max(abs(to[0] - d[0]), abs(to[1] - d[1])) < max(abs(node[0] - d[0]), abs(node[1] - d[1])):
                return True
        return False

    def hold(self, node, k, me, table=None):
        (self.body if table is None else table)[(node, k)] = me
        self.last[node] = max(self.last.get(node, -1), k)
        self.horizon = max(self.horizon, k + 1)


def clearance_moves(starts: dict, structure, kin, width: float, spacing: float | None = None) -> tuple:
    """Plan clearance moves for the packed entities of ``starts`` (see the module docstring).

    Parameters
    ----------
    starts : dict
        ``id -> (x, y, theta)`` in m_tau's frame (metres, rad): modules and helpers.
    structure : array_like, shape (k, 2)
        Centres of the modules in place (the root and what is kept), metres.
    kin : Kinematics
        ``speed`` (m/s) and ``turn_rate`` (rad/s) set the step and the turn.
    width : float
        w, metres.
    spacing : float, optional
        Least distance (m) from a parked module to every other body; default 2 w.

    Returns
    -------
    (tracks, t_end) : (dict, float)
        ``id -> TrackBuilder`` for every packed entity, ending parked at
        ``t_end`` (s); entities not packed stand still until then.  Empty and
        0.0 when nothing is packed.

    Raises
    ------
    PlanningError
        If a packed module is shut in with no way out.  Packed entities off
        the lattice (at other headings) are not moved: they stand as obstacles.
    """
    w = float(width)
    spacing = 2 * w if spacing is None else float(spacing)
    structure = np.asarray(structure, dtype=float).reshape(-1, 2)
    crowded = [e for e in packed(starts, structure, spacing) if _aligned(starts[e][2])]
    if not crowded:
        return {}, 0.0
    tau = w / kin.speed
    turn_steps = max(1, math.ceil((math.pi / 2) / kin.turn_rate / tau - 1e-9))
    lat = _Lattice(starts[crowded[0]][:2], w)
    agents = [e for e in crowded if lat.node(*starts[e][:2]) is not None]  # others stand where they are
    on_lattice, round_ = [], []  # bodies that never move during the clearance
    for e in sorted(starts, key=id_key):
        if e not in agents:
            n = lat.node(*starts[e][:2])
            (on_lattice.append(n) if n is not None and _aligned(starts[e][2]) else round_.append(starts[e][:2]))
    for p in structure:
        n = lat.node(*p)
        (on_lattice.append(n) if n is not None else round_.append(p))
    ij = np.array([lat.node(*starts[e][:2]) for e in agents])
    lat.box = (tuple(int(v) for v in ij.min(axis=0)), tuple(int(v) for v in ij.max(axis=0)))
    fixed = np.array([lat.xy(n) for n in on_lattice] + [np.asarray(p, dtype=float) for p in round_]).reshape(-1, 2)
    pitch = max(1, math.ceil(spacing / w - 1e-9))
    depth, slots = pitch, []
    while len(slots) < math.ceil(1.3 * len(agents)) + 4:  # rings of parking places until there is room for all
        slots += _ring(lat, depth, pitch)
        depth += 1
    lo, hi = ij.min(axis=0) - depth - 2, ij.max(axis=0) + depth + 2
    lat.inside = {(i, j) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1)}
    closed = set(on_lattice)
    if round_:
        kd = cKDTree(np.array(round_, dtype=float))
        for n in lat.inside:
            if kd.query_ball_point(lat.xy(n), w * math.sqrt(2) - 1e-9, return_length=True):
                closed.add(n)
    off = [p for p in structure if lat.node(*p) is None]  # docked at another heading: its clearance too
    if off:
        kd, starts_at = cKDTree(np.array(off, dtype=float)), {lat.node(*starts[e][:2]) for e in agents}
        for n in lat.inside - starts_at:
            if kd.query_ball_point(lat.xy(n), w * math.sqrt(2) + float(kin.clearance), return_length=True):
                closed.add(n)
    lat.closed = closed
    # the clearance of safety contract v2 (``kin.clearance`` from every module in place, or no closer where
    # a module starts closer, as its old neighbours do): nodes whose square lies within it of a docked one
    reach = 1 + math.floor(float(kin.clearance) / w + 1e-9)  # Chebyshev distances d with (d - 1) w <= clearance
    for p in structure:
        d = lat.node(*p)
        if d is None:
            continue
        for di in range(-reach, reach + 1):
            for dj in range(-reach, reach + 1):
                n = (d[0] + di, d[1] + dj)
                if n in lat.inside and n not in closed:
                    lat.guard.setdefault(n, []).append(d)
    lat.no_turn = set(closed) | {(i + di, j + dj) for i, j in on_lattice for di, dj in _NEIGHBOURS}
    if len(fixed):
        crowd = cKDTree(fixed).query_ball_point(np.array([lat.xy(n) for n in slots]), spacing - 1e-9,
                                               return_length=True)
        slots = [n for n, c in zip(slots, crowd) if not c]
    slots = [n for n in slots if n not in closed]
    node0 = {e: lat.node(*starts[e][:2]) for e in agents}
    centre = ij.mean(axis=0)
    order = sorted(agents, key=lambda e: (-round(float(np.hypot(*(np.array(node0[e]) - centre))), 9), id_key(e)))
    paths = None
    for near, tries in ((True, 2), (False, 4)):  # nearest places first, then rings from the outside in
        attempt = order
        for _ in range(tries):  # a module shut in by the others goes first next time
            paths, stuck = _plan(lat, attempt, node0, starts, slots, turn_steps, fixed, spacing, near)
            if paths is not None:
                break
            attempt = stuck + [e for e in attempt if e not in stuck]
        if paths is not None:
            break
    if paths is None:
        raise PlanningError(f"module {stuck[0]!r} is shut in: no clearance move lets it out of the packed "
                            "modules around it", field="modules", subject="poses")
    k_end = max(p[-1][2] for p in paths.values())
    tracks = {}
    for e in agents:
        tb = TrackBuilder(0.0, *starts[e])
        tb.follow_steps([(k, n, a) for n, a, k in paths[e]], lat.xy, tau, kin.turn_rate)
        tb.wait_until(k_end * tau)
        tracks[e] = tb
    return tracks, k_end * tau


def _ring(lat, depth: int, pitch: int) -> list:
    """Parking places ``depth`` nodes out of the packed modules' box, on the sub-lattice of ``pitch`` nodes."""
    (i0, j0), (i1, j1) = lat.box
    out = []
    for i in range(i0 - depth, i1 + depth + 1):
        for j in range(j0 - depth, j1 + depth + 1):
            if _depth(lat, (i, j)) == depth and (i - i0) % pitch == 0 and (j - j0) % pitch == 0:
                out.append((i, j))
    return out


def _depth(lat, node) -> int:
    """Nodes from ``node`` out to the packed modules' box (Chebyshev), 0 inside it."""
    (i0, j0), (i1, j1) = lat.box
    return max(i0 - node[0], node[0] - i1, j0 - node[1], node[1] - j1, 0)


def _plan(lat, order, node0, starts, slots, turn_steps, fixed, spacing, near) -> tuple:
    """Prioritised planning in ``order`` on a cleared ``lat``: ``(paths, None)``, or ``(None, stuck)``.

    With ``near`` each module parks at the first node it reaches that is
    ``spacing`` from every body and from where the other packed modules stand
    or have parked, and half a module farther from their starts, so as to
    leave their ways out open.  Otherwise parking places are the ``slots``,
    filled from the outermost ring in, so that the modules leaving later never
    have to pass between parked ones (slower, but it does not wall anybody
    in).  A module with no way out is tried again after the others;
    ``stuck`` are those left when a whole round frees none.
    """
    lat.body, lat.sweep, lat.last, lat.horizon = {}, {}, {}, 0
    lat.forever = {node0[e]: (0, e) for e in order}
    free = list(slots)
    paths, queue = {}, list(order)
    while queue:
        left = []
        for e in queue:
            if near:
                attempts = [(lambda n, k, e=e: _clear(lat, n, k, e, fixed, spacing, node0), lambda n: 0)]
            else:
                ring = max(_depth(lat, n) for n in free)
                outer = {n for n in free if _depth(lat, n) == ring}
                low = min(_depth(lat, n) for n in free)
                anywhere = set(free)
                attempts = [(lambda n, k, outer=outer: n in outer and lat.last.get(n, -1) < k,
                             lambda n, ring=ring: max(0, ring - _depth(lat, n))),
                            # that ring is out of reach: anywhere free
                            (lambda n, k, anywhere=anywhere: n in anywhere and lat.last.get(n, -1) < k,
                             lambda n, low=low: max(0, low - _depth(lat, n)))]
            path = None
            for goal, h in attempts:
                path = _search(lat, e, node0[e], starts[e][2], goal, h, turn_steps)
                if path is not None:
                    break
            if path is None:
                left.append(e)
                continue
            _reserve(lat, e, path)
            if not near:
                free.remove(path[-1][0])
            paths[e] = path
        if len(left) == len(queue):
            return None, left
        queue = left
    return paths, None


def _clear(lat, node, k, me, fixed, spacing, origins) -> bool:
    """``me`` may park at ``node`` from step ``k`` on (see :func:`_plan` with ``near``)."""
    if lat.last.get(node, -1) >= k or node in lat.closed:
        return False
    p = lat.xy(node)
    if len(fixed) and np.min(np.hypot(fixed[:, 0] - p[0], fixed[:, 1] - p[1])) < spacing - 1e-9:
        return False
    r2 = (spacing / lat.w) ** 2 - 1e-9
    for n, (_, owner) in lat.forever.items():
        if owner != me and (n[0] - node[0]) ** 2 + (n[1] - node[1]) ** 2 < r2:
            return False
    far = (spacing / lat.w + 0.5) ** 2 - 1e-9
    for e, n in origins.items():
        if e != me and (n[0] - node[0]) ** 2 + (n[1] - node[1]) ** 2 < far:
            return False
    return True


def _axis(theta: float) -> int:
    return round(theta / (math.pi / 2)) % 2


def _search(lat, me, start, theta, goal, h, turn_steps):
    """Earliest path ``[(node, axis, k), ...]`` from ``start`` to a node where ``goal(node, k)`` holds, or
    None: A* in space-time, ``h(node)`` a lower bound on the steps left."""
    a0 = _axis(theta)
    horizon = lat.horizon + turn_steps + 1
    seen = set()
    h0 = h(start)
    heap = [(h0, h0, 0, 0, start, a0)]
    parent = {(start, a0, 0): None}
    tick = 0
    while heap:
        _, _, k, node, axis = heapq.heappop(heap)[1:]
        key = (node, axis, min(k, horizon))
        if key in seen:
            continue
        seen.add(key)
        if goal(node, k):
            out, s = [], (node, axis, k)
            while s is not None:
                out.append(s)
                s = parent[s]
            return out[::-1]
        steps = []
        if lat.free(node, k + 1, me):  # wait
            steps.append((node, axis, k + 1))
        d = (1, 0) if axis == 0 else (0, 1)
        for sign in (1, -1):  # drive along the axis
            m = (node[0] + sign * d[0], node[1] + sign * d[1])
            if m in lat.inside and lat.free(m, k, me) and lat.free(m, k + 1, me) and not lat.closer(node, m):
                steps.append((m, axis, k + 1))
        if lat.can_turn(node, k, k + turn_steps, me) and lat.free(node, k + turn_steps, me):
            steps.append((node, 1 - axis, k + turn_steps))
        for st in steps:
            if st not in parent and (st[0], st[1], min(st[2], horizon)) not in seen:
                parent[st] = (node, axis, k)
                tick += 1
                hn = h(st[0])
                heapq.heappush(heap, (st[2] + hn, hn, tick, st[2], st[0], st[1]))
    return None


def _reserve(lat, me, path):
    """Hold ``path`` for ``me`` and park it at its end for good."""
    for (n1, a1, k1), (n2, a2, k2) in itertools.pairwise(path):
        for k in range(k1, k2):
            lat.hold(n1, k, me)
            if n2 != n1:
                lat.hold(n2, k, me)
            elif a2 != a1:
                for di, dj in _NEIGHBOURS:
                    lat.hold((n1[0] + di, n1[1] + dj), k, me, lat.sweep)
    start = path[0][0]
    if lat.forever.get(start, (0, me))[1] == me:
        del lat.forever[start]
    end, _, k_end = path[-1]
    lat.forever[end] = (k_end, me)
