"""Faces and planar geometry of SMORES-EP modules (Sec. 4, Eq. 2, Fig. 5b, Fig. 6).

Conventions
-----------
Body frame of a module: x forward, y to the left, z up (electronics board up,
as the modules stand on the floor, Sec. 5.1).  The four EP-Face connectors
point along

====== ======= ============ ===============
face   short   normal       angle a(c) [rad]
====== ======= ============ ===============
TOP    T       +x           0
LEFT   L       +y           pi/2
BOTTOM B       -x           pi
RIGHT  R       -y           -pi/2
====== ======= ============ ===============

Derivation of the child's pose (Eq. 2).  Let a child module be joined by its
face c' to its parent's face c, modules of width w (metres).  The two faces
touch, so the child's centre lies one module width out along the parent's face
normal: ``o_ji = w (cos a(c), sin a(c))`` in the parent's frame.  The child's
face c' must point back at the parent, i.e. along a(c) + pi in the parent's
frame; since c' points along theta_ji + a(c') in that frame,
``theta_ji = a(c) + pi - a(c')``.  For TOP-TOP this gives
``p_ji = [w, 0, pi]``, the paper's Fig. 5b.  Eq. 2 then composes
``p_j = [[R(theta_i), 0], [0, 1]] p_ji + p_i``.

Every face angle is a multiple of pi/2, so an unfolded topology lives on the
integer lattice: headings are quarter turns ``k`` (theta = k pi/2) and centres
are integer cells ``(i, j)`` (metres = w * cell).  We unfold on that lattice,
which makes Definition 1's "unique location" test exact.
"""

from __future__ import annotations

import enum
import itertools
import math

import numpy as np

__all__ = [
    "ACCEPT_ANGLE",
    "ACCEPT_NORMAL",
    "ACCEPT_PARALLEL",
    "FACE_QUARTER",
    "QUARTER_DIR",
    "Face",
    "child_offset",
    "compose",
    "face_gap",
    "face_names",
    "fit_rigid",
    "frame_onto",
    "mates",
    "nearest_heading",
    "parse_face",
    "point_path_distance",
    "relative",
    "segment_gaps",
    "wrap_angle",
]


class Face(str, enum.Enum):
    """An EP-Face connector of a SMORES-EP module (Sec. 3)."""

    TOP = "TOP"
    BOTTOM = "BOTTOM"
    LEFT = "LEFT"
    RIGHT = "RIGHT"

    @property
    def angle(self) -> float:
        """Direction of the face normal in the body frame, radians."""
        return FACE_QUARTER[self] * math.pi / 2

    @property
    def quarter(self) -> int:
        """Direction of the face normal in quarter turns (0..3)."""
        return FACE_QUARTER[self]

    @property
    def opposite(self) -> Face:
        """The face on the other side of the module (LEFT <-> RIGHT, TOP <-> BOTTOM)."""
        return _OPPOSITE[self]

    @property
    def is_side(self) -> bool:
        """True for the wheel faces LEFT/RIGHT, which need a helper to dock (Sec. 5.3.3)."""
        return self in (Face.LEFT, Face.RIGHT)


FACE_QUARTER = {Face.TOP: 0, Face.LEFT: 1, Face.BOTTOM: 2, Face.RIGHT: 3}
_OPPOSITE = {Face.TOP: Face.BOTTOM, Face.BOTTOM: Face.TOP, Face.LEFT: Face.RIGHT, Face.RIGHT: Face.LEFT}
QUARTER_DIR = ((1, 0), (0, 1), (-1, 0), (0, -1))
"""Unit lattice step for a direction of ``k`` quarter turns."""

_ALIASES = {"T": Face.TOP, "B": Face.BOTTOM, "L": Face.LEFT, "R": Face.RIGHT}


def face_names() -> str:
    """Human list of accepted face spellings (for error messages)."""
    return "TOP, BOTTOM, LEFT, RIGHT or T, B, L, R"


def parse_face(text: str) -> Face:
    """Parse a face name, full or short, case-insensitive.

    Raises
    ------
    ValueError
        If ``text`` names no face.
    """
    key = str(text).strip().upper()
    if key in _ALIASES:
        return _ALIASES[key]
    return Face(key)


def child_offset(face: Face, child_face: Face) -> tuple[int, int, int]:
    """Lattice pose of a child in its parent's frame (Eq. 2's ``p_ji``).

    Parameters
    ----------
    face : Face
        The parent's face c the child is attached to.
    child_face : Face
        The child's mating face c'.

    Returns
    -------
    (di, dj, dk) : tuple of int
        Cell offset in module widths and heading offset in quarter turns;
        ``p_ji = [w*di, w*dj, dk*pi/2]``.
    """
    di, dj = QUARTER_DIR[face.quarter]
    dk = (face.quarter + 2 - child_face.quarter) % 4
    return di, dj, dk


def wrap_angle(theta):
    """Wrap an angle (radians, scalar or array) into [-pi, pi)."""
    return (np.asarray(theta) + math.pi) % (2 * math.pi) - math.pi


ACCEPT_NORMAL = 0.004
"""m: the gap along the face normal within which two EP-Faces snap together (Sec. 3, area of acceptance)."""
ACCEPT_PARALLEL = 0.007
"""m: the offset across the face within which two EP-Faces snap together (Sec. 3)."""
ACCEPT_ANGLE = math.radians(10.0)
"""rad: how far from opposed the two faces' normals may be for them to snap together (Sec. 3)."""


def face_gap(pose_a, face_a: Face, pose_b, face_b: Face, width: float) -> tuple:
    """How far ``face_b`` of a module at ``pose_b`` lies from mating ``face_a`` of one at ``pose_a``.

    Poses ``(x, y, theta)`` (m, m, rad) of squares of side ``width`` (m).

    Returns
    -------
    (gap, offset, angle) : tuple of float
        From the centre of face a to that of face b: along face a's outward normal and across it (m), and
        the angle of the two normals from opposed, in [-pi, pi) (rad).  Both faces mate in their area of
        acceptance when ``|gap| <= ACCEPT_NORMAL``, ``|offset| <= ACCEPT_PARALLEL`` and ``|angle| <=
        ACCEPT_ANGLE`` (:func:`mates`).
    """
    na, nb = pose_a[2] + face_a.angle, pose_b[2] + face_b.angle
    return (*_face_offsets(pose_a, na, pose_b, nb, width), float(wrap_angle(na - nb - math.pi)))


def _face_offsets(pose_a, na: float, pose_b, nb: float, width: float) -> tuple:
    """(gap, offset) of :func:`face_gap`, from the faces' outward normal angles ``na`` and ``nb``."""
    dx = pose_b[0] + width / 2 * math.cos(nb) - (pose_a[0] + width / 2 * math.cos(na))
    dy = pose_b[1] + width / 2 * math.sin(nb) - (pose_a[1] + width / 2 * math.sin(na))
    c, s = math.cos(na), math.sin(na)
    return c * dx + s * dy, -s * dx + c * dy


def mates(pose_a, face_a: Face, pose_b, face_b: Face, width: float) -> bool:
    """Whether two faces are in each other's area of acceptance (Sec. 3; :func:`face_gap`).  The normals are
    tested first: most faces a connector looks at face elsewhere."""
    na, nb = pose_a[2] + face_a.angle, pose_b[2] + face_b.angle
    if abs(float(wrap_angle(na - nb - math.pi))) > ACCEPT_ANGLE:
        return False
    gap, offset = _face_offsets(pose_a, na, pose_b, nb, width)
    return abs(gap) <= ACCEPT_NORMAL and abs(offset) <= ACCEPT_PARALLEL


def compose(base: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Eq. 2: express poses given in ``base``'s frame in the world frame.

    Parameters
    ----------
    base : array, shape (3,)
        ``[x, y, theta]`` of the frame (metres, radians).
    local : array, shape (n, 3)
        Poses in that frame.

    Returns
    -------
    array, shape (n, 3)
        World poses, headings wrapped into [-pi, pi).
    """
    local = np.atleast_2d(np.asarray(local, dtype=float))
    c, s = math.cos(base[2]), math.sin(base[2])
    out = np.empty_like(local)
    out[:, 0] = base[0] + c * local[:, 0] - s * local[:, 1]
    out[:, 1] = base[1] + s * local[:, 0] + c * local[:, 1]
    out[:, 2] = wrap_angle(base[2] + local[:, 2])
    return out


def relative(base: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Inverse of :func:`compose`: world poses expressed in ``base``'s frame."""
    world = np.atleast_2d(np.asarray(world, dtype=float))
    c, s = math.cos(base[2]), math.sin(base[2])
    dx, dy = world[:, 0] - base[0], world[:, 1] - base[1]
    out = np.empty_like(world)
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    out[:, 2] = wrap_angle(world[:, 2] - base[2])
    return out


def nearest_heading(theta: float, target: float) -> float:
    """The heading equal to ``target`` modulo 2 pi nearest ``theta`` (both rad)."""
    return theta + float(wrap_angle(target - theta))


def point_path_distance(pts: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 2) to the polyline ``path`` (k, 2), metres."""
    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if len(path) == 1:
        return np.linalg.norm(pts - path[0], axis=1)
    best = np.full(len(pts), np.inf)
    for a, b in itertools.pairwise(path):
        ab = b - a
        L = float(ab @ ab)
        s = np.clip(((pts - a) @ ab) / L, 0.0, 1.0) if L > 0 else np.zeros(len(pts))
        best = np.minimum(best, np.linalg.norm(pts - (a + s[:, None] * ab), axis=1))
    return best


def segment_gaps(a: np.ndarray, b: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Least distance between segments ``a[i] b[i]`` and ``p[i] q[i]`` (arrays (n, 2), metres); 0 where they cross."""
    a, b, p, q = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, p, q))

    def orient(u, v, x):
        return (v[:, 0] - u[:, 0]) * (x[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (x[:, 0] - u[:, 0])

    def to_segment(x, u, v):
        uv = v - u
        ll = np.einsum("ij,ij->i", uv, uv)
        s = np.where(ll > 0, np.einsum("ij,ij->i", x - u, uv) / np.where(ll > 0, ll, 1.0), 0.0)
        return np.linalg.norm(x - (u + np.clip(s, 0.0, 1.0)[:, None] * uv), axis=1)

    cross = (orient(a, b, p) * orient(a, b, q) < 0) & (orient(p, q, a) * orient(p, q, b) < 0)
    d = np.minimum.reduce([to_segment(p, a, b), to_segment(q, a, b), to_segment(a, p, q), to_segment(b, p, q)])
    return np.where(cross, 0.0, d)


def fit_rigid(planned, measured) -> tuple:
    """The planar rigid motion that takes ``planned`` poses onto ``measured`` ones: ``(dtheta, tx, ty)``.

    ``measured ~ R(dtheta) planned + t`` (rad, m): ``dtheta`` is the circular
    mean of the heading differences, ``t`` the difference of the centroids
    after the rotation.  Used to express a plan in the frame of a structure
    that has been pushed a little on the floor (Sec. 6).

    Parameters
    ----------
    planned, measured : array_like (k, 3)
        Poses (x, y, theta), m and rad; k >= 1.
    """
    p = np.asarray(planned, dtype=float).reshape(-1, 3)
    q = np.asarray(measured, dtype=float).reshape(-1, 3)
    d = q[:, 2] - p[:, 2]
    dth = math.atan2(float(np.sin(d).mean()), float(np.cos(d).mean()))
    c, s = math.cos(dth), math.sin(dth)
    px, py = p[:, 0].mean(), p[:, 1].mean()
    return dth, float(q[:, 0].mean() - (c * px - s * py)), float(q[:, 1].mean() - (s * px + c * py))


def frame_onto(a, b) -> np.ndarray:
    """The frame ``F`` (x, y, theta) with ``compose(F, a) == b``: what takes pose ``a`` onto pose ``b``."""
    th = float(b[2]) - float(a[2])
    c, s = math.cos(th), math.sin(th)
    return np.array([b[0] - (c * a[0] - s * a[1]), b[1] - (s * a[0] + c * a[1]), th])
