"""Unfold a target topology onto the plane, breadth first from the root (Sec. 5.1, Eq. 2).

Each child's pose follows from its parent's and the connection
(:func:`smores_cli.core.geometry.child_offset`); poses are kept on the integer
lattice (cells of one module width, quarter-turn headings) so Definition 1's
third condition, every centre at a unique location, is an exact test.
"""

from __future__ import annotations

from .errors import InputError
from .geometry import QUARTER_DIR, child_offset
from .model import Topology, Unfolding, id_key
from .root_search import adjacency, connector_counts, find_root, rooted_tree

__all__ = ["lattice_cells", "unfold"]


def lattice_cells(tree) -> dict:
    """Eq. 2 on the lattice: ``v -> (i, j, k)`` relative to the root ``(0, 0, 0)``.

    The child of v through v's face c with mating face c' sits at
    ``cell(v) + R(k_v) dir(c)`` with heading ``k_v + a(c) + pi - a(c')``.
    """
    cells = {tree.root: (0, 0, 0)}
    for v in tree.order[1:]:
        pi, pj, pk = cells[tree.parent[v]]
        di, dj, dk = child_offset(tree.parent_face[v], tree.face[v])
        ci, cj = QUARTER_DIR[pk]  # rotate (di, dj) by pk quarter turns
        cells[v] = (pi + ci * di - cj * dj, pj + cj * di + ci * dj, (pk + dk) % 4)
    return cells


def unfold(topology: Topology, root=None) -> Unfolding:
    """Find the root (Algorithm 1) and unfold the topology onto the plane (Eq. 2).

    Parameters
    ----------
    topology : Topology
        A tree (checked by :func:`smores_cli.core.validation.check_structure`).
    root : ModuleId, optional
        Unfold from this module instead of the root Algorithm 1 finds.

    Returns
    -------
    Unfolding

    Raises
    ------
    InputError
        If two modules unfold onto the same spot (Definition 1, condition 3).
    """
    adj = adjacency(topology)
    if root is None:
        root, cn, tree = find_root(topology, adj)
    else:
        cn, tree = connector_counts(topology, adj), rooted_tree(topology, root, adj)
    cells = lattice_cells(tree)
    seen = {}
    via = {frozenset((c.a, c.b)): i for i, c in enumerate(topology.connections)}
    for v in tree.order:
        spot = cells[v][:2]
        if spot in seen:
            a, b = sorted((seen[spot], v), key=id_key)
            w = topology.module_width
            raise InputError(
                f"modules {a!r} and {b!r} both unfold onto the spot "
                f"({spot[0] * w:.3f}, {spot[1] * w:.3f}) m from root {root!r}: "
                "the topology cannot be laid flat (Definition 1)",
                field=f"connections[{via[frozenset((tree.parent[v], v))]}]", subject="topology",
            )
        seen[spot] = v
    return Unfolding(topology=topology, cn=cn, tree=tree, cells=cells)
