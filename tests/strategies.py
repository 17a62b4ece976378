"""Hypothesis strategies: random trees of SMORES-EP modules (not necessarily planar)."""

from __future__ import annotations

from hypothesis import strategies as st

from smores_cli.core.geometry import Face
from smores_cli.core.model import Connection, Topology

FACES = list(Face)


@st.composite
def trees(draw, min_size=1, max_size=12):
    """A random tree topology: each module i > 0 joins a free face of an earlier module.

    Faces are used at most once and BOTTOM-BOTTOM has orientation 0, but the
    tree may or may not unfold onto the plane (Definition 1).
    """
    n = draw(st.integers(min_size, max_size))
    free = {0: list(FACES)}
    conns = []
    for child in range(1, n):
        parents = [m for m, faces in free.items() if faces]
        parent = draw(st.sampled_from(parents))
        face = draw(st.sampled_from(free[parent]))
        child_face = draw(st.sampled_from(FACES))
        free[parent].remove(face)
        free[child] = [f for f in FACES if f is not child_face]
        orientation = 0 if face is child_face is Face.BOTTOM else None
        conns.append(Connection(child, child_face, parent, face, orientation))
    order = draw(st.permutations(conns))  # file order must not matter
    return Topology(name="hypothesis", module_width=0.08, modules=tuple(range(n)), connections=tuple(order))
