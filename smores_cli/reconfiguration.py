"""Parallel reconfiguration between two topologies (Sec. 6.4).

A reconfiguration from an initial configuration G_i to a goal G_g (Liu et
al. 2019) is sped up by the assembly framework: with a mapping
f: V_i -> V_g (:mod:`smores_cli.core.mapping`, as many connections kept as
possible), every initial connection that is not kept is undocked first, so
that the modules concerned are free; then the goal is assembled in parallel
with Algorithm 2, the goal topology as target and f^-1 as the assignment,
skipping the connections that are kept.

Where things are.  The initial structure lies unfolded on the floor (Eq. 2
from its root, Algorithm 1), placed by an anchor pose of one of its modules
(the origin by default).  The module that plays the goal's root m_tau =
f^-1(tau_g) keeps its pose, and the goal is unfolded from it: the modules
joined to it by kept connections are then already on their targets (a kept
connection keeps its faces, so Eq. 2 places its two ends alike in both
unfoldings), and only undocked modules move.

References
----------
Liu, C., Whitzer, M., Yim, M. (2019). A distributed reconfiguration planning
algorithm for modular robots.  IEEE Robotics and Automation Letters 4(4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smores_cli.core import (
    Assignment,
    Face,
    Floor,
    Kinematics,
    Mapping,
    Plan,
    Poses,
    Topology,
    best_mapping,
    check_poses,
    compose,
    connection_key,
    frame_onto,
    id_key,
    sequence,
    validate,
)

__all__ = ["Reconfiguration", "Undock", "reconfigure"]


@dataclass(frozen=True)
class Undock:
    """Undocking action: ``module`` releases its ``face`` from ``to``'s ``to_face`` (physical ids)."""

    module: object
    face: Face
    to: object
    to_face: Face


@dataclass(frozen=True)
class Reconfiguration:
    """Result of :func:`reconfigure`.

    Attributes
    ----------
    initial : Topology
        G_i, physical ids.
    mapping : Mapping
        f: V_i -> V_g and the initial connections it keeps.
    undock : tuple of Undock
        The initial connections that are not kept, in G_i's file order: run first.
    plan : Plan
        The assembly of G_g: its assignment is f^-1 with targets placed on the
        structure (floor: the unfolded initial structure, and the helpers), its
        groups Algorithm 2's docks with the kept connections skipped.
    """

    initial: Topology
    mapping: Mapping
    undock: tuple
    plan: Plan


def reconfigure(initial: Topology, goal: Topology, anchor=None, helpers: Poses | None = None,
                exact_limit: int | None = None, routes: bool = False, schedule: str = "pipelined",
                kinematics: Kinematics = Kinematics(), progress=None) -> Reconfiguration:
    """Plan the parallel reconfiguration G_i -> G_g (Sec. 6.4), with routes if asked.

    With ``routes`` the docks are routed and scheduled like an assembly
    (:func:`smores_cli.planning.route_plan`): the modules joined to the goal's
    root by kept connections stand in place from the start; a kept connection
    elsewhere is undocked and docked again, since a sub-assembly cannot drive
    as one.

    Parameters
    ----------
    initial, goal : Topology
        G_i (its ids are the physical ids) and G_g, with as many modules.
    anchor : tuple, optional
        ``(module, (x, y, theta))``: where one module of the initial structure
        stands (m, rad); the structure lies unfolded around it.  Default: its
        root at the origin.
    helpers : Poses, optional
        Helping modules (Sec. 5.3.3) for LEFT/RIGHT docks (without any, such docks have no helper).
    exact_limit : int, optional
        Passed to :func:`smores_cli.core.mapping.best_mapping`.
    routes, schedule, kinematics, progress
        As for :func:`smores_cli.planning.plan`.

    Raises
    ------
    InputError
        If either topology is invalid or their module counts differ, if they pair more connections than
        :data:`~smores_cli.core.mapping.MAX_PRODUCT_EDGES`, or (routed, or with helpers) if the floor breaks
        :func:`~smores_cli.core.check_poses` (a helper id that is a module's, a floor wider than the limit).
    """
    u_i, u_g = validate(initial), validate(goal)
    kw = {} if exact_limit is None else {"exact_limit": exact_limit}
    m = best_mapping(u_i.topology, u_g.topology, **kw)
    start = _placed(u_i, anchor)
    inverse = {g: p for p, g in m.f.items()}
    root = inverse[u_g.root]
    local = u_g.poses()
    world = compose(start[root], local.array)
    targets = {inverse[v]: world[i] for i, v in enumerate(local.ids)}
    ids = tuple(sorted(start, key=id_key))
    cost = float(sum(np.hypot(*(targets[p][:2] - start[p][:2])) for p in ids))
    floor = Floor(modules=Poses(ids, np.array([start[p] for p in ids])),
                  helpers=helpers if helpers is not None else Poses((), np.zeros((0, 3))))
    if routes or len(floor.helpers):  # the floor a plan's rule holds (ids, extent, spacing): it is routed, or driven
        check_poses(floor, u_i.topology.module_width)
    assignment = Assignment(unfolding=u_g, floor=floor, root_module=root,
                            mapping={v: inverse[v] for v in u_g.topology.modules}, cost=cost,
                            targets=Poses(ids, np.array([targets[p] for p in ids])))
    kept = {connection_key(m.f[c.a], c.face_a, m.f[c.b], c.face_b) for c in m.kept}
    tree = u_g.tree
    skip = frozenset(v for v in tree.order[1:]
                     if connection_key(v, tree.face[v], tree.parent[v], tree.parent_face[v]) in kept)
    if routes:  # only what hangs on the root by kept connections stays: BFS order puts parents first
        in_place = {tree.root}
        for v in tree.order[1:]:
            if v in skip and tree.parent[v] in in_place:
                in_place.add(v)
        skip = frozenset(in_place - {tree.root})
        kept_set = {c for c in m.kept if m.f[c.a] in in_place and m.f[c.b] in in_place}
    else:
        kept_set = set(m.kept)
    groups = sequence(assignment, skip, require_helpers=routes)  # helpers matter once routed
    undock = tuple(Undock(c.a, c.face_a, c.b, c.face_b) for c in u_i.topology.connections if c not in kept_set)
    plan = Plan(assignment=assignment, groups=groups)
    if routes:
        from smores_cli.planning import route_plan  # routing imports are kept off the plain path

        plan = route_plan(plan, schedule, kinematics, progress)
    return Reconfiguration(initial=u_i.topology, mapping=m, undock=undock, plan=plan)


def _placed(u, anchor) -> dict:
    """``module -> (x, y, theta)``: the unfolded structure placed by ``anchor`` (see :func:`reconfigure`)."""
    local = u.poses()
    index = {v: i for i, v in enumerate(local.ids)}
    if anchor is None:
        base = np.zeros(3)
    else:
        module, pose = anchor
        base = frame_onto(local.array[index[module]], pose)  # puts ``module``'s unfolded pose at ``pose``
    world = compose(base, local.array)
    return {v: world[index[v]] for v in local.ids}

