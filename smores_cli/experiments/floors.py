"""Random floors: the free modules' (and helpers') start poses, for tests, benchmarks and ``smores generate poses``.

:func:`generate_floor` scatters the modules of a topology and the helpers
over a square of the floor centred on the origin, with a guaranteed gap
between the circles round any two modules (Sec. 4.2 asks d_ij > w; a square
module turning in place sweeps a circle of radius w/sqrt(2)), so that every
module can turn where it starts.  Coordinates are rounded to 10^-4 m (rad) so
that the YAML written is short and exact.  :func:`random_floor` is the
simpler draw the tests and benchmarks use.
"""

from __future__ import annotations

import math

import numpy as np

from smores_cli.core import Floor, InputError, Poses, Topology

__all__ = ["generate_floor", "min_spread", "random_floor"]

_DECIMALS = 4  # floor coordinates are multiples of 10^-4 m (rad)
_DRAWS, _PASSES = 2048, 50  # rejection sampling: draws for one centre before a pass counts as jammed; passes
_PACKING = 0.4  # area fraction of the gap discs generate_floor asks of the square (random packing jams at ~0.55)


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


def min_spread(count: int, min_gap: float, module_width: float = 0.08) -> float:
    """Side of the smallest square :func:`generate_floor` accepts for ``count`` centres, metres.

    Centres ``D = w sqrt(2) + min_gap`` apart have disjoint discs of radius
    D/2, which lie in the square grown by D/2 on every side.  Asking those
    discs to cover at most 40 % of it (random sequential packing jams near
    55 %, so rejection sampling stays quick) gives
    ``side = D (sqrt(count pi / (4 * 0.4)) - 1)``; 0 for a single centre.
    """
    if count <= 1:
        return 0.0
    d = module_width * math.sqrt(2) + min_gap
    return d * (math.sqrt(count * math.pi / (4 * _PACKING)) - 1)


def _scatter(rng: np.random.Generator, total: int, half: int, scale: int, d: float, limit: float):
    """One pass of rejection sampling: ``total`` centres on the grid ``k / scale``, ``|k| <= half``, with squared
    distances >= ``limit`` (a hash grid of cells ``d`` finds the near ones); ``None`` if one finds no room
    in :data:`_DRAWS` draws (a jammed pass: the caller starts again)."""
    grid, xy = {}, []
    for _ in range(total):
        for _ in range(_DRAWS // 64):
            batch = rng.integers(-half, half + 1, size=(64, 2)) / scale
            for x, y in batch:
                gi, gj = math.floor(x / d), math.floor(y / d)
                if all((x - xy[k][0]) ** 2 + (y - xy[k][1]) ** 2 >= limit
                       for a in (gi - 1, gi, gi + 1) for b in (gj - 1, gj, gj + 1) for k in grid.get((a, b), ())):
                    grid.setdefault((gi, gj), []).append(len(xy))
                    xy.append((float(x), float(y)))
                    break
            else:
                continue
            break
        else:
            return None
    return xy


def generate_floor(topology: Topology, spread: float, min_gap: float, seed: int, helpers: int = 0) -> Floor:
    """Random floor poses (Sec. 4.2) for the modules of ``topology`` and ``helpers`` helping modules.

    Centres are drawn uniformly in the square of side ``spread`` centred on
    the origin and headings uniformly in [-pi, pi), both on a 10^-4 grid (m,
    rad; what the YAML file holds), by rejection sampling: a centre closer
    than ``D = w sqrt(2) + min_gap`` to one already placed is drawn again.
    Two cubes of side w whose centres are w sqrt(2) apart cannot overlap
    whatever their headings, so the circles round the cubes keep ``min_gap``
    between them.  The gap is checked on the rounded coordinates.

    Parameters
    ----------
    topology : Topology
        Supplies the module ids (in its order) and the module width w, metres.
    spread : float
        Side of the square, metres (>= 0; at least :func:`min_spread`).
    min_gap : float
        Least gap between the circumscribed circles of two cubes, metres (>= 0).
    seed : int
        Seed of the generator (>= 0); equal arguments give equal floors.
    helpers : int
        Number of helping modules (Sec. 5.3.3), ids ``"H0" .. "H{helpers-1}"``.

    Returns
    -------
    Floor

    Raises
    ------
    InputError
        For a bad argument, a helper id the topology uses already, or a square
        too small for that many centres (naming ``spread`` and the minimum).
    """
    for label, value in (("spread", spread), ("min_gap", min_gap)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise InputError(f"{label} {value!r} is not a distance", field=label, expected="a number of metres >= 0")
    for label, value in (("seed", seed), ("helpers", helpers)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InputError(f"{label} {value!r} is not a whole number >= 0", field=label,
                             expected="a whole number >= 0")
    w = topology.module_width
    ids = tuple(topology.modules)
    names = tuple(f"H{k}" for k in range(helpers))
    taken = {str(m) for m in ids}
    for h in names:
        if h in taken:
            raise InputError(f"helper id {h!r} is a module id of the topology", field="helpers",
                             expected="module ids other than H0, H1, ...")
    total = len(ids) + len(names)
    d = w * math.sqrt(2) + min_gap
    need = min_spread(total, min_gap, w)

    def too_small(what: str) -> InputError:
        return InputError(f"{what} a {spread:g} m square for {total} modules and helpers with centres {d:.4f} m "
                          f"apart (w sqrt(2) + min_gap)", field="spread", expected=f"a spread of at least {need:.3f} m")

    if spread < need:
        raise too_small("too little room in")
    scale = 10 ** _DECIMALS
    if spread > 1e9:
        raise InputError(f"a spread of {spread:g} m is more than this floor grid holds", field="spread",
                         expected="at most 1e9 m")
    half = math.floor(spread / 2 * scale + 1e-6)
    if half / scale > spread / 2:
        half -= 1
    rng = np.random.default_rng(seed)
    for _ in range(_PASSES):
        xy = _scatter(rng, total, half, scale, d, (d * (1 + 1e-9)) ** 2)
        if xy is not None:
            break
    else:
        raise too_small(f"no room found ({_PASSES} tries) in")
    pi = math.floor(math.pi * scale)
    theta = rng.integers(-pi, pi + 1, size=total) / scale
    arr = np.column_stack([np.array(xy, dtype=float).reshape(total, 2), theta])  # on the 10^-4 grid already
    return Floor(modules=Poses(ids, arr[:len(ids)]), helpers=Poses(names, arr[len(ids):]))
