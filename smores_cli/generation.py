"""Random valid instances: target topologies and floor poses, for tests and benchmarks.

Topologies are grown on the unfolding lattice (Sec. 5.1), so Definition 1
holds by construction: each new module attaches to a free face of a placed
module whose neighbouring cell is empty, with a random mating face.  With open
lanes (the default) a growth step is also refused if it would block an
approach lane, wall free cells in, or bring two parts of the structure that
meet only far away closer than a channel the routing grid can pass, so that
an assembly order with clear approaches exists (:mod:`smores_cli.assembly_order`).
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import QUARTER_DIR, Face, child_offset
from .model import Connection, Floor, Poses, Topology

__all__ = ["random_topology", "random_floor", "closes_pocket", "narrows_gap", "gap_cells"]

_FACES = (Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT)
# the eight lattice cells round a cell, anticlockwise from +i: side neighbours at even positions
_RING = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def closes_pocket(cells, cell: tuple) -> bool:
    """Whether a module on lattice ``cell`` would wall free cells in.

    Parameters
    ----------
    cells : set or dict
        Occupied lattice cells ``(i, j)``: connected, and without a pocket
        (every free cell is joined to the far outside by free cells sharing
        sides).
    cell : tuple
        A free cell next to one of them.

    Notes
    -----
    Two free side neighbours of ``cell`` are joined round it when the corner
    cell between them is free too.  If its free side neighbours fall into two
    or more such groups, a path of modules from a wall between two groups to
    the other wall closes a loop through ``cell`` with one group inside;
    otherwise the free cells stay joined round it.  O(1).
    """
    i, j = cell
    free = [(i + di, j + dj) not in cells for di, dj in _RING]
    joined = sum(free[k] and free[k + 1] and free[(k + 2) % 8] for k in (0, 2, 4, 6))
    return joined < 4 and sum(free[0::2]) - joined > 1


def narrows_gap(cells, cell: tuple, gap: int) -> bool:
    """Whether a module on lattice ``cell`` would come within ``gap`` cells of a part it does not join there.

    Parameters
    ----------
    cells : set or dict
        Occupied lattice cells ``(i, j)``.
    cell : tuple
        A free cell next to one of them.
    gap : int
        Free cells two parts of the structure must keep between them (see :func:`gap_cells`).

    Notes
    -----
    Every module within Chebyshev distance ``gap`` of ``cell`` must be joined
    to ``cell``'s side neighbours by modules (touching at sides or corners)
    in that window.  One that is not is a part of the structure that meets
    this one only far away: the two would leave a channel fewer than ``gap``
    cells wide between them.  O(gap^2).
    """
    i, j = cell
    box = {(a, b) for a in range(i - gap, i + gap + 1) for b in range(j - gap, j + gap + 1) if (a, b) in cells}
    seen = {(i + di, j + dj) for di, dj in _RING[0::2]} & box
    todo = list(seen)
    while todo:
        a, b = todo.pop()
        for di, dj in _RING:
            q = (a + di, b + dj)
            if q in box and q not in seen:
                seen.add(q)
                todo.append(q)
    return len(seen) < len(box)


def gap_cells(module_width: float, cell: float) -> int:
    """Free lattice cells a channel needs for a line of free routing-grid nodes along it, whatever its offset.

    A docked module holds the grid nodes closer than r = sqrt(w^2 + (c/2)^2)
    to its centre (:func:`smores_cli.spacetime.clearance_radius`); between
    walls ``(k + 1) w`` apart the free band is ``(k + 1) w - 2 r`` wide and
    holds a line of nodes wherever the grid lies if that exceeds c.  3 for
    w = 8 cm, c = 10 cm.
    """
    r = math.hypot(module_width, cell / 2)
    return math.floor((2 * r + cell) / module_width)


def random_topology(n: int, seed: int, module_width: float = 0.08, lr_faces: bool = True,
                    name: str | None = None, open_lanes: bool = True, cell: float = 0.10) -> Topology:
    """A random tree of ``n`` modules that unfolds onto the plane.

    Parameters
    ----------
    n : int
        Number of modules (>= 1).
    seed : int
        Seed of the generator; equal seeds give equal topologies.
    module_width : float
        w, metres.
    lr_faces : bool
        Allow LEFT/RIGHT as the mating face of the module added (grown from
        module 0).  The planner re-roots the tree at Algorithm 1's root, so
        with ``False`` helpers may still be needed on the path to module 0.
    open_lanes : bool
        Keep every approach lane open (default): for each connection, the
        lattice cells a docking module and its helper sweep beyond it on the
        way in (Sec. 5.3.2-5.3.3: one cell ``cell`` out along the normal, and
        for a LEFT/RIGHT dock the helper one module and two cells further)
        hold only modules of that side's own subtree.  Whichever module
        Algorithm 1 makes the root, a lane then holds only the docking
        module's descendants, which dock after it; so a straight approach
        exists for every action.  Without it, two modules may face each other
        unconnected and block each other's only approach.  Also refuse a
        module that would wall free cells in (:func:`closes_pocket`) or come
        closer than :func:`gap_cells` cells to a part of the structure it
        meets only far away (:func:`narrows_gap`): the staging nodes of the
        modules docking inside such a pocket or channel could not be reached
        on the routing grid.
    cell : float
        Routing-grid cell c, metres (sets the lane lengths).
    """
    rng = np.random.default_rng(seed)
    cells = {(0, 0): 0}
    state = [(0, 0, 0)]  # (i, j, k) per module
    parent_of = [None]
    used = [set()]
    conns = []
    rules = {}  # cell -> [(inside, a)]: its module must (not) lie in the growth subtree of a
    open_slots = [(0, f) for f in _FACES]
    child_faces = _FACES if lr_faces else (Face.TOP, Face.BOTTOM)

    def lane_cells(reach):
        return int(math.ceil((reach + module_width) / module_width - 1e-9)) - 1

    short, long_ = lane_cells(cell), lane_cells(module_width + 2 * cell)
    gap = gap_cells(module_width, cell)

    def within(q, a):  # q lies in a's growth subtree
        while q is not None:
            if q == a:
                return True
            q = parent_of[q]
        return False

    while len(state) < n and open_slots:
        idx = int(rng.integers(len(open_slots)))
        parent, face = open_slots[idx]
        open_slots[idx] = open_slots[-1]
        open_slots.pop()
        if face in used[parent]:
            continue
        child_face = child_faces[int(rng.integers(len(child_faces)))]
        di, dj, dk = child_offset(face, child_face)
        pi, pj, pk = state[parent]
        ci, cj = QUARTER_DIR[pk]
        cell_ij = (pi + ci * di - cj * dj, pj + cj * di + ci * dj)
        if cell_ij in cells:
            continue
        if open_lanes:
            ni, nj = cell_ij[0] - pi, cell_ij[1] - pj
            out = [(cell_ij[0] + s * ni, cell_ij[1] + s * nj)
                   for s in range(1, (long_ if child_face.is_side else short) + 1)]
            back = [(pi - s * ni, pj - s * nj) for s in range(1, (long_ if face.is_side else short) + 1)]
            if any(c in cells for c in out) or any(within(parent, a) != inside for inside, a in rules.get(cell_ij, ())):
                continue
            if closes_pocket(cells, cell_ij) or narrows_gap(cells, cell_ij, gap):
                continue
        child = len(state)
        cells[cell_ij] = child
        state.append((cell_ij[0], cell_ij[1], (pk + dk) % 4))
        parent_of.append(parent)
        used[parent].add(face)
        used.append({child_face})
        if open_lanes:
            for c in out:
                rules.setdefault(c, []).append((True, child))
            for c in back:
                rules.setdefault(c, []).append((False, child))
        conns.append(Connection(child, child_face, parent, face, 0 if face is child_face is Face.BOTTOM else None))
        open_slots += [(child, f) for f in _FACES if f is not child_face]
    return Topology(name=name or f"random-{n}-{seed}", module_width=module_width,
                    modules=tuple(range(len(state))), connections=tuple(conns))


def random_floor(n: int, seed: int, module_width: float = 0.08, gap: float = 0.05, helpers: int = 0,
                 density: float = 0.35) -> Floor:
    """Random poses for ``n`` modules (and ``helpers`` helpers) on the floor.

    Centres lie on a jittered square grid of pitch ``module_width + 2 * gap``
    (a random subset of its cells, filled to ``density``), jittered so that
    every pair is at least ``module_width * sqrt(2)`` apart: two cubes never
    overlap, whatever their headings (uniform in [-pi, pi)).
    """
    rng = np.random.default_rng(seed)
    total = n + helpers
    pitch = module_width + 2 * gap
    side = max(1, math.ceil(math.sqrt(total / density)))
    cells = rng.choice(side * side, size=total, replace=False)
    reach = 0.99 * max(0.0, min(gap, (pitch - module_width * math.sqrt(2)) / 2))  # room for the rounding
    jitter = rng.uniform(-reach, reach, size=(total, 2))
    xy = np.stack([cells % side, cells // side], axis=1) * pitch + jitter
    xy -= xy.mean(axis=0)
    theta = rng.uniform(-math.pi, math.pi, size=total)
    arr = np.column_stack([xy, theta]).round(4)
    return Floor(modules=Poses(tuple(range(n)), arr[:n]),
                 helpers=Poses(tuple(f"H{i}" for i in range(helpers)), arr[n:]))
