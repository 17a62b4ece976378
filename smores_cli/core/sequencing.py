"""Parallel assembly sequence, Algorithm 2 (Sec. 5.2, 5.3.3).

One group of assembly actions per depth d = 1 .. d(G): each target v at depth
d gives the action (f(v), c, f(parent), c'), where c is v's face mating with
its parent's face c'.  Actions of a group run in parallel, groups in order.
The group at depth 1 docks to the root, which is not fixed to the floor, so it
is split in two: first the actions onto the root's LEFT/RIGHT faces, then those
onto its TOP/BOTTOM faces (empty subgroups are omitted).

An action whose moving face c is LEFT or RIGHT cannot be aligned by driving
(those faces carry the wheels) and needs a helping module (Sec. 5.3.3,
Fig. 7): it is carried by helper m_H docked to the opposite face.  Within a
group such actions are spread round-robin over the declared helpers, so
several helpers work in parallel.
"""

from __future__ import annotations

from .errors import InputError
from .model import Action, Assignment, Group

__all__ = ["sequence"]


def sequence(assignment: Assignment, skip=frozenset(), require_helpers: bool = True) -> tuple:
    """Algorithm 2 with the root split and helper allocation.

    Parameters
    ----------
    assignment : Assignment
    skip : set
        Targets whose connection to their parent exists already (a reconfiguration's kept connections,
        Sec. 6.4): no action for them.
    require_helpers : bool
        Refuse LEFT/RIGHT docks without declared helpers; else they get ``helper=None``.

    Returns
    -------
    tuple of Group
        In execution order; a single-module target gives no group.

    Raises
    ------
    InputError
        If LEFT/RIGHT docking is needed and no helper is declared; names the actions.
    """
    tree = assignment.unfolding.tree
    f = assignment.mapping
    helpers = assignment.floor.helpers.ids
    by_depth = {}
    for v in tree.order[1:]:
        if v not in skip:
            by_depth.setdefault(tree.depth[v], []).append(v)
    batches = []
    for d in sorted(by_depth):
        targets = by_depth[d]
        if d == 1:
            sides = [v for v in targets if tree.parent_face[v].is_side]
            batches += [(d, sides), (d, [v for v in targets if not tree.parent_face[v].is_side])]
        else:
            batches.append((d, targets))
    needing = [v for v in tree.order[1:] if tree.face[v].is_side and v not in skip]
    if needing and not helpers and require_helpers:
        shown = ", ".join(f"({f[v]!r}, {tree.face[v].value}, {f[tree.parent[v]]!r}, {tree.parent_face[v].value})"
                          for v in needing[:5])
        more = f" and {len(needing) - 5} more" if len(needing) > 5 else ""
        raise InputError(f"actions {shown}{more} dock a LEFT/RIGHT face and need a helping module "
                         "(Sec. 5.3.3), but none is declared", field="helpers",
                         expected="at least one helper under 'helpers:' in the poses file", subject="poses")
    groups = []
    for d, targets in batches:
        if not targets:
            continue
        actions, k = [], 0
        for v in targets:
            helper = None
            if tree.face[v].is_side and helpers:
                helper, k = helpers[k % len(helpers)], k + 1
            actions.append(Action(module=f[v], face=tree.face[v], to=f[tree.parent[v]],
                                  to_face=tree.parent_face[v], helper=helper))
        groups.append(Group(depth=d, actions=tuple(actions)))
    return tuple(groups)
