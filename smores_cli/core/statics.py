"""Statics of a posture: self-collision, the floor, static stability, and the load on every joint and connection.

What :func:`working_pose` finds for a topology's working pose (its ``joints:``),
in the root's frame (z up, the floor at z = 0):

*Placed on the floor.*  The posture (:func:`smores_cli.core.posture.forward_kinematics`)
is moved up or down as one rigid body, upright as it was assembled, until its
lowest corner touches the floor (:func:`settle`); ``lift`` is how far the root
rose from where it was docked (0 for the flat posture).  No module is then
below the floor; a module touches it where a corner of its box is within
:data:`CONTACT_TOLERANCE` of it.  (The posture is not rolled onto another side:
one that would tip is reported unstable, not re-balanced.)

*Self-collision.*  Every module is a cube of side w at its body pose; two
modules collide when their boxes interpenetrate by more than
:data:`COLLISION_TOLERANCE` (the separating axis theorem for oriented boxes,
15 axes, exact).  Directly connected modules are exempt: their faces are
joined, and the hardware's body is rounded about the TILT axis so that a
neighbour on a tilted TOP face clears it (Fig. 1), which a box cannot show.

*Stability.*  The centre of mass (each module's mass at its centre, Sec. 3 /
:mod:`smores_cli.core.dofs`) must lie over the support polygon, the convex hull
of the contact corners; the margin is its signed distance to the polygon's
boundary (positive inside), and the posture is stable when it is positive.

*Loads.*  The floor is a bed of identical compression-only springs under
the contact corners and the structure is rigid (a rigid body on a tensionless
Winkler foundation): the contact forces are the least-squares vertical forces
that balance the weight with none pulling (:func:`ground_reactions`; with
three or more contacts the structure is statically indeterminate, and this is
the assumption that settles it; it is exact when the contacts are one module's
four corners, as the load on the structure does not depend on how they share).
The structure is a tree, so cutting a connection splits it in two: the
connection carries the resultant of the external forces (weights and contact
forces) on either part, equal and opposite.  At the face it is split into
pull (tension along the face normal), shear, bending and torsion; a joint
carries the moment, about its axis, of everything beyond its face
(:func:`static_loads`).  Limits are :class:`~smores_cli.core.dofs.ModuleModel`'s:
pull and bending of an EP-Face pair, torque of each DOF.  When the posture is
not stable the contact forces are the unconstrained least-squares ones (some
pull on the floor), and where even those cannot balance it (contacts along a
line or at a point) the root holds the rest, so the loads are those of a
structure held where it stands: indicative only.

*Round housings* (``round_housings=True``, for the motion of ``smores deploy``,
:mod:`smores_cli.core.deployment`).  The module's LEFT and RIGHT faces are its
wheels (Sec. 3), about w across, and its housing is rounded about their axle:
a module that turns its body on its TILT, LEFT or RIGHT axle rolls on its
wheels rather than driving a corner into the floor or into a neighbour.  A
box cannot show it; :func:`housings` turns every module's box about its own
axle (through its centre, so the centre of mass does not move) by the least
angle that squares it with gravity, and the floor, contacts and collisions are
those of these boxes.  Loads and joint axes stay those of the true posture.
In poses whose modules are squared (every TILT a multiple of 90 deg) the two
models agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .dofs import DOF_OF_FACE, Dof, joint_axis
from .geometry import Face, point_path_distance
from .model import Connection, id_key
from .posture import Posture, forward_kinematics

__all__ = [
    "COLLISION_TOLERANCE",
    "CONTACT_TOLERANCE",
    "Collision",
    "ConnectionLoad",
    "JointLoad",
    "WorkingPose",
    "below_floor",
    "box_corners",
    "box_penetration",
    "clamp_at",
    "floor_contacts",
    "ground_reactions",
    "housings",
    "load_ratio",
    "overload_text",
    "self_collisions",
    "settle",
    "static_loads",
    "support_margin",
    "working_pose",
]

COLLISION_TOLERANCE = 0.5e-3
"""Metres two module boxes may interpenetrate before it counts as a collision (as the safety contract's 0.5 mm)."""

CONTACT_TOLERANCE = 1e-3
"""Metres above the floor within which a box corner touches it."""

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


@dataclass(frozen=True)
class Collision:
    """Two modules whose boxes interpenetrate by ``depth`` metres (along the axis of least overlap)."""

    a: object
    b: object
    depth: float


@dataclass(frozen=True)
class JointLoad:
    """The static torque on one DOF of one module against its limit (N m)."""

    module: object
    dof: Dof
    torque: float
    limit: float

    @property
    def overloaded(self) -> bool:
        return self.torque > self.limit * (1 + 1e-9)


@dataclass(frozen=True)
class ConnectionLoad:
    """The static load on one connection, at the face of its parent end (N, N m).

    ``pull`` is tension along the face normal (0 when the faces are pressed
    together), ``shear`` the force across the face, ``bending`` the moment
    about an axis in the face, ``torsion`` the moment about its normal.
    """

    connection: Connection
    pull: float
    shear: float
    bending: float
    torsion: float
    pull_limit: float
    bending_limit: float

    @property
    def overloaded(self) -> bool:
        return self.pull > self.pull_limit * (1 + 1e-9) or self.bending > self.bending_limit * (1 + 1e-9)


@dataclass(frozen=True)
class WorkingPose:
    """What a posture placed on the floor does under its own weight (:func:`working_pose`).

    Attributes
    ----------
    posture : Posture
        Placed on the floor (:func:`settle`).
    lift : float
        Metres the root rose from where it was docked.
    collisions : tuple of Collision
    contacts : tuple
        Modules touching the floor, in :func:`~smores_cli.core.model.id_key` order.
    centre_of_mass : ndarray, shape (3,)
    margin : float
        Signed distance of the centre of mass to the support polygon's boundary, metres (positive inside).
    support : ndarray, shape (k, 2)
        The support polygon's corners, counter-clockwise.
    reactions : dict
        ``module -> upward contact force on it``, N.
    joint_loads, connection_loads : tuple
        Every DOF whose face holds a connection; every connection.
    """

    posture: Posture
    lift: float
    collisions: tuple
    contacts: tuple
    centre_of_mass: np.ndarray
    margin: float
    support: np.ndarray
    reactions: Mapping
    joint_loads: tuple
    connection_loads: tuple

    @property
    def stable(self) -> bool:
        """The centre of mass lies strictly over the support polygon."""
        return self.margin > 1e-9

    def overloads(self) -> list:
        """Every joint and connection load over its limit, worst (load / limit) first."""
        over = [x for x in (*self.joint_loads, *self.connection_loads) if x.overloaded]
        return sorted(over, key=lambda x: -load_ratio(x))


def load_ratio(load) -> float:
    """A load over its limit: torque / limit for a joint, the larger of pull and bending over theirs for a
    connection."""
    if isinstance(load, JointLoad):
        return load.torque / load.limit
    return max(load.pull / load.pull_limit, load.bending / load.bending_limit)


def overload_text(load) -> str:
    """A load for a message: which joint or connection, the load and its limit."""
    if isinstance(load, JointLoad):
        return (f"{load.dof.value} of module {load.module!r}: {load.torque:.2f} N m over its limit "
                f"{load.limit:g} N m")
    c = load.connection
    what = f"connection {c.a!r}.{c.face_a.value}-{c.b!r}.{c.face_b.value}"
    if load.bending / load.bending_limit >= load.pull / load.pull_limit:
        return f"{what}: bending {load.bending:.2f} N m over the EP-Face's {load.bending_limit:g} N m"
    return f"{what}: pull {load.pull:.1f} N over the EP-Face's {load.pull_limit:g} N"


def box_corners(frames: np.ndarray, width: float) -> np.ndarray:
    """The 8 corners of each module's box, shape (n, 8, 3), from body poses ``frames`` (n, 4, 4)."""
    frames = np.asarray(frames, dtype=float).reshape(-1, 4, 4)
    local = _CORNERS * (width / 2)
    return np.einsum("nij,kj->nki", frames[:, :3, :3], local) + frames[:, None, :3, 3]


def box_penetration(a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    """How far cubes of side ``width`` at body poses ``a`` and ``b`` (each (4, 4) or (p, 4, 4)) interpenetrate.

    The separating axis theorem for two oriented boxes: the overlap of their
    projections on each of the 15 candidate axes (the 3 face normals of each,
    the 9 cross products of their edges); the least is the penetration depth
    when positive, and the boxes are apart (by at least its magnitude along
    that axis) when negative.

    Returns
    -------
    ndarray, shape (p,)
        Metres; > 0 interpenetrating, 0 touching, < 0 apart.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 4, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4, 4)
    ra, rb = a[:, :3, :3], b[:, :3, :3]
    t = b[:, :3, 3] - a[:, :3, 3]
    cross = np.cross(ra.transpose(0, 2, 1)[:, :, None, :], rb.transpose(0, 2, 1)[:, None, :, :]).reshape(-1, 9, 3)
    norm = np.linalg.norm(cross, axis=2)
    degenerate = norm < 1e-9  # parallel edges: that axis repeats a face normal
    cross = cross / np.where(degenerate, 1.0, norm)[:, :, None]
    axes = np.concatenate([ra.transpose(0, 2, 1), rb.transpose(0, 2, 1), cross], axis=1)  # (p, 15, 3)
    h = width / 2
    reach = h * (np.abs(axes @ ra).sum(axis=2) + np.abs(axes @ rb).sum(axis=2))
    overlap = reach - np.abs(np.einsum("pka,pa->pk", axes, t))
    overlap[:, 6:][degenerate] = np.inf
    return overlap.min(axis=1)


def self_collisions(posture: Posture, tolerance: float = COLLISION_TOLERANCE) -> list:
    """Pairs of modules, not directly connected, whose boxes interpenetrate by more than ``tolerance`` metres.

    Returns
    -------
    list of Collision
        In ``(id_key(a), id_key(b))`` order, ``a`` before ``b``.
    """
    from scipy.spatial import cKDTree

    w, ids = posture.width, posture.ids
    if len(ids) < 2:
        return []
    pairs = cKDTree(posture.centres).query_pairs(w * math.sqrt(3) + 1e-9, output_type="ndarray")
    joined = {frozenset((c.a, c.b)) for c in posture.unfolding.topology.connections}
    pairs = np.array([p for p in pairs if frozenset((ids[p[0]], ids[p[1]])) not in joined], dtype=int).reshape(-1, 2)
    if not len(pairs):
        return []
    depth = box_penetration(posture.frames[pairs[:, 0]], posture.frames[pairs[:, 1]], w)
    out = []
    for (i, j), d in zip(pairs, depth, strict=True):
        if d > tolerance:
            a, b = sorted((ids[i], ids[j]), key=id_key)
            out.append(Collision(a, b, float(d)))
    return sorted(out, key=lambda c: (id_key(c.a), id_key(c.b)))


def housings(posture: Posture) -> Posture:
    """The posture with every module's box turned about its own wheel axle (body y, through its centre) by the
    least angle that squares it with gravity (module docstring, *round housings*); centres do not move.

    The reference in the plane normal to the axle is the floor's normal projected on it (the world x axis when
    the axle is within about 6 deg of vertical); the box turns by the angle between its x axis and the
    reference, reduced to [-pi/4, pi/4) (a cube turned a quarter turn about an axis is the same cube).
    """
    frames = posture.frames.copy()
    rot = frames[:, :3, :3]
    axle = rot[:, :, 1]
    ref = np.tile(np.array([0.0, 0.0, 1.0]), (len(frames), 1))
    ref = ref - (ref * axle).sum(axis=1)[:, None] * axle
    steep = np.linalg.norm(ref, axis=1) < 0.1
    if steep.any():
        x = np.tile(np.array([1.0, 0.0, 0.0]), (int(steep.sum()), 1))
        ref[steep] = x - (x * axle[steep]).sum(axis=1)[:, None] * axle[steep]
    ref /= np.linalg.norm(ref, axis=1)[:, None]
    bx = rot[:, :, 0]
    phi = np.arctan2((np.cross(ref, bx) * axle).sum(axis=1), (ref * bx).sum(axis=1))
    phi = (phi + math.pi / 4) % (math.pi / 2) - math.pi / 4
    c, s = np.cos(-phi), np.sin(-phi)
    k = np.zeros((len(frames), 3, 3))  # the cross-product matrix of each axle: Rodrigues' rotation about it
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axle[:, 2], axle[:, 1], -axle[:, 0]
    k = k - k.transpose(0, 2, 1)
    turn = np.eye(3) + s[:, None, None] * k + (1 - c)[:, None, None] * (k @ k)
    frames[:, :3, :3] = turn @ rot
    return Posture(posture.unfolding, posture.angles, posture.ids, frames, posture.model)


def settle(posture: Posture) -> tuple[Posture, float]:
    """The posture moved up or down, upright, until its lowest box corner is on the floor; and how far it moved."""
    lowest = float(box_corners(posture.frames, posture.width)[:, :, 2].min())
    return posture.shifted(-lowest), 0.0 - lowest


def below_floor(posture: Posture, tolerance: float = CONTACT_TOLERANCE) -> list:
    """``(module, depth)`` of every module with a box corner more than ``tolerance`` below the floor (metres)."""
    low = box_corners(posture.frames, posture.width)[:, :, 2].min(axis=1)
    return [(m, float(-z)) for m, z in zip(posture.ids, low, strict=True) if z < -tolerance]


def floor_contacts(posture: Posture, tolerance: float = CONTACT_TOLERANCE) -> dict:
    """``module -> its box corners (k, 3) within ``tolerance`` of the floor``, for the modules that touch it."""
    corners = box_corners(posture.frames, posture.width)
    out = {}
    for m, pts in zip(posture.ids, corners, strict=True):
        touching = np.abs(pts[:, 2]) <= tolerance
        if touching.any():
            out[m] = pts[touching]
    return out


def support_margin(points: np.ndarray, centre: np.ndarray) -> tuple[float, np.ndarray]:
    """The signed distance of ``centre`` (x, y) to the convex hull of ``points`` (k, 2): positive inside.

    Returns
    -------
    (margin, polygon)
        Metres; the hull's corners counter-clockwise (a segment's two ends, or
        one point, when the points span no area; the margin is then at most 0).
    """
    pts = np.unique(np.round(np.asarray(points, dtype=float).reshape(-1, 2), 12), axis=0)
    c = np.asarray(centre, dtype=float)[:2]
    if len(pts) == 0:
        return -math.inf, pts
    spread = pts - pts.mean(axis=0)
    if len(pts) < 3 or np.linalg.svd(spread, compute_uv=False)[1] < 1e-9:
        if len(pts) == 1:
            return -float(np.linalg.norm(c - pts[0])), pts
        axis = np.linalg.svd(spread)[2][0]
        s = spread @ axis
        ends = pts[[s.argmin(), s.argmax()]]
        return -float(point_path_distance(c[None], ends)[0]), ends
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts)
    polygon = pts[hull.vertices]  # counter-clockwise in 2D
    inside = -(hull.equations[:, :2] @ c + hull.equations[:, 2])
    if inside.min() >= 0:
        return float(inside.min()), polygon
    return -float(point_path_distance(c[None], np.vstack([polygon, polygon[:1]]))[0]), polygon


def ground_reactions(points: np.ndarray, weight: float, centre: np.ndarray) -> np.ndarray:
    """Upward forces at contact ``points`` (k, 2) that carry ``weight`` N acting at ``centre`` (x, y).

    A rigid structure on identical compression-only springs: the least-squares
    forces ``f`` with ``sum f = weight`` and ``sum f p = weight centre``, none
    negative, i.e. ``f_k = max(0, l0 + l1 x_k + l2 y_k)`` (a plane pressed into
    the floor).  Found by Newton's method on the dual (three unknowns).  If the
    centre is not over the contacts' hull no such forces exist; the
    least-squares forces without the sign constraint are returned then.

    Returns
    -------
    ndarray, shape (k,)
        Newtons.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    c = np.asarray(centre, dtype=float)[:2]
    a = np.column_stack([np.ones(len(p)), p - c])  # (k, 3): equilibrium about the centre
    b = np.array([weight, 0.0, 0.0])
    lam = np.linalg.lstsq(a.T @ a, b, rcond=None)[0]  # the unconstrained least-squares forces a @ lam
    if support_margin(p, c)[0] <= 1e-9:
        return a @ lam

    def dual(x):
        return 0.5 * float(np.square(np.maximum(a @ x, 0.0)).sum()) - float(b @ x)

    for _ in range(200):
        f = np.maximum(a @ lam, 0.0)
        grad = a.T @ f - b
        if np.abs(grad).max() <= 1e-12 * max(weight, 1.0):
            break
        active = (a @ lam) > 0
        step = -np.linalg.lstsq(a[active].T @ a[active], grad, rcond=None)[0]
        g0, t = dual(lam), 1.0
        while dual(lam + t * step) > g0 + 1e-4 * t * float(grad @ step) and t > 1e-12:
            t /= 2
        lam = lam + t * step
    return np.maximum(a @ lam, 0.0)


def clamp_at(posture: Posture, module) -> dict:
    """The support that holds the whole structure by ``module`` alone (a clamp): ``{module: (force, moment)}``,
    the force (N) and moment about the origin (N m) that balance every module's weight."""
    weight = posture.model.weight
    force = np.array([0.0, 0.0, weight * len(posture.ids)])
    moment = -np.cross(posture.centres, np.array([0.0, 0.0, -weight])).sum(axis=0)
    return {module: (force, moment)}


def static_loads(posture: Posture, supports: Mapping) -> tuple[tuple, tuple]:
    """The load on every joint and connection of a posture under its weight and the given supports.

    Parameters
    ----------
    posture : Posture
    supports : Mapping
        ``module -> (force (3,), moment about the origin (3,))``: the external
        forces other than gravity acting on each module (N, N m), e.g. the
        floor's (:func:`working_pose`) or a clamp's (:func:`clamp_at`).

    Returns
    -------
    (joint_loads, connection_loads) : tuple of tuple
        A :class:`JointLoad` for every DOF whose face holds a connection (body
        outwards, modules breadth first) and a :class:`ConnectionLoad` for
        every connection (in the topology's order).
    """
    tree, model, w = posture.unfolding.tree, posture.model, posture.width
    n = len(posture.ids)
    force = np.zeros((n, 3))
    force[:, 2] = -model.weight
    moment = np.cross(posture.centres, force)
    for m, (f, mo) in supports.items():
        i = posture.index(m)
        force[i] += f
        moment[i] += mo
    total_f, total_m = force.sum(axis=0), moment.sum(axis=0)
    for v in reversed(posture.ids[1:]):  # subtree sums, leaves first
        i, j = posture.index(v), posture.index(tree.parent[v])
        force[j] += force[i]
        moment[j] += moment[i]

    def beyond(module, face):
        """Resultant (force, moment about the origin) of the external forces beyond ``module``'s ``face``."""
        if tree.parent[module] is not None and tree.face[module] is face:
            i = posture.index(module)
            return total_f - force[i], total_m - moment[i]
        child = children[(module, face)]
        i = posture.index(child)
        return force[i], moment[i]

    children = {(tree.parent[v], tree.parent_face[v]): v for v in posture.ids[1:]}
    joined = set(children) | {(v, tree.face[v]) for v in posture.ids[1:]}
    joints = []
    for m in posture.ids:
        frame, angles = posture.frame(m), posture.angles_of(m)
        for face in (Face.TOP, Face.LEFT, Face.RIGHT):
            if (m, face) not in joined:
                continue
            f, mo = beyond(m, face)
            for dof in DOF_OF_FACE[face]:
                point, axis = joint_axis(dof, angles, w)
                point, axis = frame[:3, :3] @ point + frame[:3, 3], frame[:3, :3] @ axis
                torque = abs(float(axis @ (mo - np.cross(point, f))))
                joints.append(JointLoad(m, dof, torque, model.torque_limit(dof)))
    connections = []
    for c in posture.unfolding.topology.connections:
        child = c.b if tree.parent.get(c.b) == c.a else c.a
        parent, parent_face = tree.parent[child], tree.parent_face[child]
        at = posture.face(parent, parent_face)
        normal, point = at[:3, 0], at[:3, 3]
        i = posture.index(child)
        f_on, m_on = -force[i], -(moment[i] - np.cross(point, force[i]))  # the parent's pull on the child's part
        axial, twist = float(f_on @ normal), float(m_on @ normal)
        connections.append(ConnectionLoad(
            c, pull=max(0.0, -axial), shear=float(np.linalg.norm(f_on - axial * normal)),
            bending=float(np.linalg.norm(m_on - twist * normal)), torsion=abs(twist),
            pull_limit=model.connector_pull, bending_limit=model.connector_bending))
    return tuple(joints), tuple(connections)


def working_pose(unfolding, angles: Mapping | None = None, model=None, round_housings: bool = False) -> WorkingPose:
    """Place a posture on the floor and find its collisions, contacts, stability and loads (module docstring).

    Parameters
    ----------
    unfolding : Unfolding
        A validated topology.
    angles : Mapping, optional
        ``module -> JointAngles``; default: the topology's ``joints``.
    model : ModuleModel, optional
        Default: :data:`~smores_cli.core.dofs.SMORES_EP`.
    round_housings : bool
        Floor, contacts and collisions of the :func:`housings` (the deploy motion's model) instead of the boxes.

    Returns
    -------
    WorkingPose
    """
    kwargs = {} if model is None else {"model": model}
    posture = forward_kinematics(unfolding, angles, **kwargs)
    shape, lift = settle(housings(posture) if round_housings else posture)
    posture = posture.shifted(lift) if round_housings else shape
    model = posture.model
    contacts = floor_contacts(shape)
    owners = [m for m, pts in contacts.items() for _ in pts]
    points = np.vstack(list(contacts.values()))
    com = posture.centres.mean(axis=0)
    margin, polygon = support_margin(points[:, :2], com[:2])
    forces = ground_reactions(points[:, :2], model.weight * len(posture.ids), com[:2])
    supports, reactions = {}, {}
    for m, p, f in zip(owners, points, forces, strict=True):
        fv = np.array([0.0, 0.0, f])
        sf, sm = supports.get(m, (np.zeros(3), np.zeros(3)))
        supports[m] = (sf + fv, sm + np.cross(p, fv))
        reactions[m] = reactions.get(m, 0.0) + float(f)
    if margin <= 1e-9:  # no floor forces balance it: whatever they leave, the root holds (unstable poses only)
        weight = np.array([0.0, 0.0, -model.weight])
        rest_f = -(weight * len(posture.ids) + sum((f for f, _ in supports.values()), np.zeros(3)))
        rest_m = -(np.cross(posture.centres, weight).sum(axis=0) + sum((m for _, m in supports.values()), np.zeros(3)))
        root = posture.ids[0]
        sf, sm = supports.get(root, (np.zeros(3), np.zeros(3)))
        supports[root] = (sf + rest_f, sm + rest_m)
    joint_loads, connection_loads = static_loads(posture, supports)
    return WorkingPose(posture, lift, tuple(self_collisions(shape)), tuple(sorted(contacts, key=id_key)), com,
                       margin, polygon, reactions, joint_loads, connection_loads)
