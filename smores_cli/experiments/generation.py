"""Random valid target topologies, for tests, benchmarks and ``smores generate topology``.

Topologies are grown on the unfolding lattice (Sec. 5.1), so Definition 1
holds by construction: each new module attaches to a free face of a placed
module whose neighbouring cell is empty, with a random mating face.  With open
lanes (the default) a growth step is also refused if it would block an
approach lane, wall free cells in, or bring two parts of the structure that
meet only far away closer than a channel the routing grid can pass, so that
an assembly order with clear approaches exists (:mod:`smores_cli.motion.assembly_order`).

:func:`generate_topology` grows four shapes under those rules (a random tree,
a snake, a star, a compact block) with module 0 as the root Algorithm 1
finds; the floors to assemble them from are :mod:`.floors`.  ``smores
generate`` writes both as YAML (:mod:`smores_cli.io.instances`).
"""

from __future__ import annotations

import math

import numpy as np

from smores_cli.core import (
    FACE_QUARTER,
    QUARTER_DIR,
    Connection,
    Face,
    InputError,
    PlanningError,
    Topology,
    child_offset,
)

__all__ = [
    "SHAPES",
    "closes_pocket",
    "gap_cells",
    "generate_topology",
    "narrows_gap",
    "random_topology",
]

SHAPES = ("tree", "snake", "star", "grid-tree")
"""Shapes :func:`generate_topology` grows."""

_FACES = (Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT)
_FACE_OF_QUARTER = {q: f for f, q in FACE_QUARTER.items()}
# the eight lattice cells round a cell, anticlockwise from +i: side neighbours at even positions
_RING = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
_ATTEMPTS = 20  # fresh starts of a growth that ran out of room before n modules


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
    to its centre (:func:`smores_cli.motion.spacetime.clearance_radius`); between
    walls ``(k + 1) w`` apart the free band is ``(k + 1) w - 2 r`` wide and
    holds a line of nodes wherever the grid lies if that exceeds c.  3 for
    w = 8 cm, c = 10 cm.
    """
    r = math.hypot(module_width, cell / 2)
    return math.floor((2 * r + cell) / module_width)


def _turn_cells(reach: float, module_width: float, cell: float) -> tuple:
    """Steps out along the normal of the lattice cells beside a lane (one step to the side) that a square
    turning in place ``reach`` metres out from the module's centre sweeps into: its disc of radius
    w / sqrt(2), with a margin of 2 mm (:data:`smores_cli.motion.assembly_order.TURN_MARGIN`)."""
    rho = module_width / math.sqrt(2) + 0.002
    out = []
    for s in range(1, math.ceil((reach + rho) / module_width) + 1):
        along = max(abs(reach - s * module_width) - module_width / 2, 0.0)
        if math.hypot(along, module_width / 2) < rho:
            out.append(s)
    return tuple(out)


class _Stuck(Exception):
    """A growth that cannot place its next module."""


def _lane_cells(reach: float, module_width: float) -> int:
    """Lattice cells beyond a module that a straight leg of ``reach`` metres out from it sweeps."""
    return math.ceil((reach + module_width) / module_width - 1e-9) - 1


class _Lattice:
    """A tree of modules growing on the unfolding lattice from module 0 at cell (0, 0), heading 0.

    Holds the open-lane rules of :func:`random_topology` (see there) so that
    every shape is grown under the same ones.  ``cap``, when given, is the most
    modules one branch of module 0 may hold.
    """

    def __init__(self, module_width: float, cell: float, open_lanes: bool = True, cap: int | None = None):
        self.module_width = module_width
        self.open_lanes = open_lanes
        self.cap = cap
        self.cells = {(0, 0): 0}
        self.state = [(0, 0, 0)]  # (i, j, k) per module
        self.parent_of = [None]
        self.used = [set()]
        self.branch = [None]  # the child of module 0 each module descends from
        self.branch_size = {}
        self.conns = []
        self.rules = {}  # cell -> [(inside, a)]: its module must (not) lie in the growth subtree of a
        self.short = _lane_cells(cell, module_width)
        self.long = _lane_cells(module_width + 2 * cell, module_width)
        self.gap = gap_cells(module_width, cell)
        self.turn_short = _turn_cells(cell, module_width, cell)
        self.turn_long = _turn_cells(cell, module_width, cell) + _turn_cells(module_width + 2 * cell, module_width,
                                                                             cell)

    def __len__(self) -> int:
        return len(self.state)

    def direction(self, module: int, face: Face) -> tuple:
        """Lattice step from ``module`` out through ``face``."""
        return QUARTER_DIR[(self.state[module][2] + face.quarter) % 4]

    def face_towards(self, module: int, step: tuple) -> Face:
        """The face of ``module`` whose normal points along the lattice step ``step``."""
        return _FACE_OF_QUARTER[(QUARTER_DIR.index(step) - self.state[module][2]) % 4]

    def _within(self, q, a) -> bool:  # q lies in a's growth subtree
        while q is not None:
            if q == a:
                return True
            q = self.parent_of[q]
        return False

    def check(self, parent: int, face: Face, child_face: Face):
        """``(cell, out, back)`` of a new module on ``parent``'s ``face``, mating by ``child_face``, or ``None``
        if the rules refuse it."""
        if face in self.used[parent]:
            return None
        pi, pj, _ = self.state[parent]
        ni, nj = self.direction(parent, face)
        cell_ij = (pi + ni, pj + nj)
        if cell_ij in self.cells:
            return None
        if self.cap is not None and parent != 0 and self.branch_size[self.branch[parent]] >= self.cap:
            return None
        out, back = [], []
        if self.open_lanes:
            out = [(cell_ij[0] + s * ni, cell_ij[1] + s * nj)
                   for s in range(1, (self.long if child_face.is_side else self.short) + 1)]
            back = [(pi - s * ni, pj - s * nj) for s in range(1, (self.long if face.is_side else self.short) + 1)]
            # beside the lane: the cells the square turning at the staging point (and the helper's) reaches
            out += [(cell_ij[0] + s * ni + side * nj, cell_ij[1] + s * nj - side * ni)
                    for s in (self.turn_long if child_face.is_side else self.turn_short) for side in (-1, 1)]
            back += [(pi - s * ni + side * nj, pj - s * nj - side * ni)
                     for s in (self.turn_long if face.is_side else self.turn_short) for side in (-1, 1)]
            if any(c in self.cells for c in out):
                return None
            if any(self._within(parent, a) != inside for inside, a in self.rules.get(cell_ij, ())):
                return None
            if closes_pocket(self.cells, cell_ij) or narrows_gap(self.cells, cell_ij, self.gap):
                return None
        return cell_ij, out, back

    def attach(self, parent: int, face: Face, child_face: Face) -> int | None:
        """Add a module on ``parent``'s ``face`` mating by ``child_face``; its id, or ``None`` if refused."""
        checked = self.check(parent, face, child_face)
        if checked is None:
            return None
        cell_ij, out, back = checked
        child = len(self.state)
        self.cells[cell_ij] = child
        dk = child_offset(face, child_face)[2]
        self.state.append((cell_ij[0], cell_ij[1], (self.state[parent][2] + dk) % 4))
        self.parent_of.append(parent)
        self.used[parent].add(face)
        self.used.append({child_face})
        b = child if parent == 0 else self.branch[parent]
        self.branch.append(b)
        self.branch_size[b] = self.branch_size.get(b, 0) + 1
        for c in out:
            self.rules.setdefault(c, []).append((True, child))
        for c in back:
            self.rules.setdefault(c, []).append((False, child))
        self.conns.append(Connection(child, child_face, parent, face,
                                     0 if face is child_face is Face.BOTTOM else None))
        return child

    def topology(self, name: str) -> Topology:
        """The grown tree: modules ``0 .. len - 1``, connections in growth order (child first)."""
        return Topology(name=name, module_width=self.module_width, modules=tuple(range(len(self.state))),
                        connections=tuple(self.conns))


def _grow_random(lattice: _Lattice, n: int, rng: np.random.Generator, child_faces: tuple) -> None:
    """Attach modules on free faces drawn uniformly at random until ``n`` or no face is left."""
    open_slots = [(0, f) for f in _FACES]
    while len(lattice) < n and open_slots:
        idx = int(rng.integers(len(open_slots)))
        parent, face = open_slots[idx]
        open_slots[idx] = open_slots[-1]
        open_slots.pop()
        if face in lattice.used[parent]:
            continue
        child_face = child_faces[int(rng.integers(len(child_faces)))]
        child = lattice.attach(parent, face, child_face)
        if child is not None:
            open_slots += [(child, f) for f in _FACES if f is not child_face]


def random_topology(n: int, seed: int, module_width: float = 0.08, lr_faces: bool = True,
                    name: str | None = None, open_lanes: bool = True, cell: float = 0.10) -> Topology:
    """A random tree of ``n`` modules that unfolds onto the plane.

    Parameters
    ----------
    n : int
        Number of modules (>= 1).  Fewer are returned if the growth runs out
        of free faces the rules allow (rare; :func:`generate_topology` retries).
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
    lattice = _Lattice(module_width, cell, open_lanes)
    _grow_random(lattice, n, np.random.default_rng(seed), _FACES if lr_faces else (Face.TOP, Face.BOTTOM))
    return lattice.topology(name or f"random-{n}-{seed}")


def _grow_arm(lattice: _Lattice, length: int, first_face: Face, rng: np.random.Generator, child_faces: tuple,
              bend: bool) -> None:
    """A chain of ``length`` modules out of module 0's ``first_face``.

    Its lattice direction d is the normal of that face.  Straight, every link
    continues along d; bending, each link goes along d or either way across
    it, at random (the way the last link went with probability 1/2, so the
    arm runs straight a while between bends), but never back against d: the
    arm stays in the half-plane beyond module 0, so two arms out of opposite
    faces never meet, and the step along d is always open (it enters a
    column no module holds yet).
    """
    d = lattice.direction(0, first_face)
    ways = (d, (-d[1], d[0]), (d[1], -d[0]))  # along d, and across it either way
    head, last = 0, 0
    for _ in range(length):
        if bend and head != 0:
            order = rng.choice(3, size=3, replace=False, p=np.where(np.arange(3) == last, 0.5, 0.25))
        else:
            order = [0]
        child = None
        for way in order:
            face = first_face if head == 0 else lattice.face_towards(head, ways[way])
            for k in rng.permutation(len(child_faces)):
                child = lattice.attach(head, face, child_faces[int(k)])
                if child is not None:
                    break
            if child is not None:
                head, last = child, int(way)
                break
        if child is None:
            raise _Stuck


def _grow_star(lattice: _Lattice, n: int, rng: np.random.Generator, child_faces: tuple, arms: int,
               bend: bool) -> None:
    """Module 0 and ``arms`` chains out of distinct faces of it, lengths differing by at most one.

    Two arms leave through opposite faces (TOP and BOTTOM, or LEFT and RIGHT,
    at random); more arms through faces drawn at random.
    """
    arms = min(arms, n - 1)
    if arms == 0:
        return
    if arms == 2:
        pair = ((Face.TOP, Face.BOTTOM), (Face.LEFT, Face.RIGHT))[int(rng.integers(2))]
        faces = pair if rng.integers(2) == 0 else pair[::-1]
    else:
        faces = tuple(_FACES[int(k)] for k in rng.permutation(4)[:arms])
    for a, face in enumerate(faces):
        _grow_arm(lattice, (n - 1) // arms + (1 if a < (n - 1) % arms else 0), face, rng, child_faces, bend)


def _block(n: int) -> tuple:
    """The near-square block of lattice cells a ``grid-tree`` of ``n`` modules fills: ``(i0, i1, j0, j1)``,
    ``ceil(sqrt n)`` cells along i and ``ceil(n / that)`` along j, module 0's cell (0, 0) at its centre."""
    a = math.ceil(math.sqrt(n))
    b = math.ceil(n / a)
    return -((a - 1) // 2), a // 2, -((b - 1) // 2), b // 2


def _slot_cell(lattice: _Lattice, parent: int, face: Face) -> tuple:
    """The lattice cell a module on ``parent``'s ``face`` would take."""
    i, j, _ = lattice.state[parent]
    di, dj = lattice.direction(parent, face)
    return i + di, j + dj


def _grow_compact(lattice: _Lattice, n: int, rng: np.random.Generator, child_faces: tuple) -> None:
    """Fill the block of :func:`_block` (then the cells round it) as densely as the rules allow.

    Greedy: each step takes, among every free face and mating face the rules
    accept, those whose new cell scores least - the Chebyshev distance outside
    the block first, then the squared distance from module 0 - and picks one
    of them at random.  A cell the rules refuse now is offered again later
    (another parent may reach it, or the structure round it may have changed).
    """
    i0, i1, j0, j1 = _block(n)

    def score(cell_ij):
        i, j = cell_ij
        outside = max(i0 - i, i - i1, j0 - j, j - j1, 0)
        return outside, i * i + j * j

    slots = {(0, f): score(_slot_cell(lattice, 0, f)) for f in _FACES}  # free face -> score of its cell
    while len(lattice) < n:
        levels = {}
        for slot, s in slots.items():
            levels.setdefault(s, []).append(slot)
        child = None
        for s in sorted(levels):
            options = [(p, f, cf) for p, f in levels[s] for cf in child_faces if lattice.check(p, f, cf) is not None]
            if options:
                p, f, cf = options[int(rng.integers(len(options)))]
                child = lattice.attach(p, f, cf)
                break
        if child is None:
            raise _Stuck
        slots = {slot: s for slot, s in slots.items()
                 if slot[1] not in lattice.used[slot[0]] and _slot_cell(lattice, *slot) not in lattice.cells}
        for f in _FACES:
            if f not in lattice.used[child] and _slot_cell(lattice, child, f) not in lattice.cells:
                slots[(child, f)] = score(_slot_cell(lattice, child, f))


def generate_topology(n: int, seed: int, shape: str = "tree", lr_faces: bool = False, module_width: float = 0.08,
                      cell: float = 0.10, name: str | None = None) -> Topology:
    """A random target topology of ``n`` modules that satisfies Definition 1 and can be routed.

    Every shape is grown on the unfolding lattice from module 0 under the
    open-lane rules of :func:`random_topology` (approach lanes of Sec.
    5.3.2-5.3.3 kept clear, no walled-in cells, no channel narrower than
    :func:`gap_cells`), so the modules unfold onto distinct cells (Definition
    1) and an assembly order with clear approaches exists.  No branch of
    module 0 holds half the modules or more, so module 0 is the root tau
    Algorithm 1 finds (for n = 2 by its tie-break, the smaller id): every
    docking action then moves the face a module was grown with, and without
    ``lr_faces`` no action needs a helping module (Sec. 5.3.3).

    Parameters
    ----------
    n : int
        Number of modules, >= 1; their ids are ``0 .. n-1``.
    seed : int
        Seed of the generator, >= 0; equal arguments give equal topologies.
    shape : {"tree", "snake", "star", "grid-tree"}
        ``tree``: grown as by :func:`random_topology`, a free face drawn
        uniformly at random at each step (but none joining a branch of
        module 0 that is full).  ``snake``: a chain (no module has more
        than two connections) of two arms out of opposite faces of module 0,
        each bending at random but never doubling back, so it unfolds
        without overlaps.  ``star``: module 0 with up to four straight arms
        out of its faces, their lengths as even as possible (no other module
        has more than two connections).  ``grid-tree``: a random spanning
        tree of a near-square block of ``ceil(sqrt n)`` by
        ``ceil(n / ceil(sqrt n))`` cells round module 0.  The lane rules
        cannot always fill such a block (a lane ending on a module of another
        branch is refused, and so is a module that walls a free cell in), so
        it is filled greedily, nearest cells first, as densely as the rules
        allow, and the modules left over go to the cells nearest round it:
        the most compact shape this greedy growth finds.
    lr_faces : bool
        Also let a grown module mate with its LEFT/RIGHT face (default: TOP or
        BOTTOM only).  Such docks need helpers when planning.
    module_width : float
        w, metres, > 0.
    cell : float
        Routing-grid cell c, metres (sets the lane lengths), > 0.
    name : str, optional
        Default ``"{shape}-{n}-{seed}"`` (``-lr`` appended with ``lr_faces``).

    Returns
    -------
    Topology

    Raises
    ------
    InputError
        For ``n < 1``, a negative seed, an unknown shape or a non-positive width or cell.
    PlanningError
        If the growth gets stuck in every one of its fresh starts (not seen in practice).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"cannot generate a topology of {n!r} modules", field="modules",
                         expected="a whole number of modules, at least 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{seed!r} is not a seed", field="seed", expected="a whole number >= 0")
    if shape not in SHAPES:
        raise InputError(f"unknown shape {shape!r}", field="shape", expected=" or ".join(SHAPES))
    for label, value in (("module_width", module_width), ("cell", cell)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"{label} {value!r} is not a positive number of metres", field=label,
                             expected="a positive number of metres")
    n, seed = int(n), int(seed)
    child_faces = _FACES if lr_faces else (Face.TOP, Face.BOTTOM)
    for attempt in range(_ATTEMPTS):
        rng = np.random.default_rng([seed, attempt])
        # arms have fixed lengths below n/2 (two arms: n/2 at most, and the tie goes to module 0)
        cap = max(1, (n - 1) // 2) if shape in ("tree", "grid-tree") else None
        lattice = _Lattice(float(module_width), float(cell), cap=cap)
        try:
            if shape == "tree":
                _grow_random(lattice, n, rng, child_faces)
            elif shape == "snake":
                _grow_star(lattice, n, rng, child_faces, arms=2, bend=True)
            elif shape == "star":
                _grow_star(lattice, n, rng, child_faces, arms=4, bend=False)
            else:
                _grow_compact(lattice, n, rng, child_faces)
        except _Stuck:
            continue
        if len(lattice) == n:
            return lattice.topology(name or f"{shape}-{n}-{seed}" + ("-lr" if lr_faces else ""))
    raise PlanningError(f"could not grow a {shape} of {n} modules under the open-lane rules in {_ATTEMPTS} "
                        "attempts", expected="fewer modules or another shape or seed")
