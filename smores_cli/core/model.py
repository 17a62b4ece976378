"""The plain data model shared by every planning step.

Frozen dataclasses over tuples, dicts and numpy arrays; no I/O.  Module ids
keep the type they had in the YAML file (``int`` or ``str``); :func:`id_key`
orders mixed ids deterministically (integers first, then strings).

Vocabulary follows the paper: a *topology* G = (V, E) of *modules* joined by
*connections* between *faces* (Sec. 4.1); *target* ids are V, *physical* ids
are the modules M on the floor (Sec. 4.2); the *assignment* is f: V -> M
(Sec. 5.1); an *action* (m_i, c_i, m_j, c_j) docks face c_i of m_i to face c_j
of m_j, and actions of one *group* run in parallel (Algorithm 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .geometry import Face, compose

__all__ = [
    "SCHEDULES",
    "Action",
    "Assignment",
    "Choreography",
    "Connection",
    "Floor",
    "Group",
    "Kinematics",
    "ModuleId",
    "Plan",
    "Poses",
    "RootedTree",
    "ScheduledAction",
    "Topology",
    "Unfolding",
    "connection_key",
    "id_key",
    "sorted_ids",
]

SCHEDULES = ("pipelined", "paper")
"""Schedule modes of a choreography: Algorithm 2 as in the paper, or pipelined."""

ModuleId = int | str


def id_key(module: ModuleId):
    """Sort key for mixed int/str module ids: integers (numerically) first, then strings."""
    return (0, module, "") if isinstance(module, int) else (1, 0, str(module))


def sorted_ids(ids) -> tuple:
    """Module ids in :func:`id_key` order."""
    return tuple(sorted(ids, key=id_key))


def connection_key(a, face_a: Face, b, face_b: Face) -> tuple:
    """A connection in canonical order: the end with the smaller ``(id_key, face)`` first."""
    ends = sorted([(a, Face(face_a)), (b, Face(face_b))], key=lambda e: (id_key(e[0]), e[1].value))
    return ends[0][0], ends[0][1], ends[1][0], ends[1][1]


@dataclass(frozen=True)
class Connection:
    """An undirected face-to-face connection, the paper's connect(u, v) (Sec. 4.1).

    ``orientation`` only matters for BOTTOM-BOTTOM connections (Fig. 3); it is
    ``None`` when not given.
    """

    a: ModuleId
    face_a: Face
    b: ModuleId
    face_b: Face
    orientation: int | None = None

    def face_of(self, module: ModuleId) -> Face:
        """The face this connection uses on ``module``."""
        return self.face_a if module == self.a else self.face_b

    def other(self, module: ModuleId) -> ModuleId:
        """The module at the other end from ``module``."""
        return self.b if module == self.a else self.a


@dataclass(frozen=True)
class Topology:
    """A target kinematic topology G = (V, E) (Sec. 4.1).

    Attributes
    ----------
    name : str
    module_width : float
        w, the side of the cubic module, metres.
    modules : tuple of ModuleId
        V, in file order.
    connections : tuple of Connection
        E, in file order.
    dropped : tuple of Connection
        Connections removed to break loops (``--spanning-tree``), else empty.
    joints : tuple of (ModuleId, JointAngles)
        The working pose (the file's ``joints:``): joint angles of the modules
        that have any, in file order (:mod:`smores_cli.core.dofs`); empty when
        none is given.  Modules not listed keep every joint at 0.
    """

    name: str
    module_width: float
    modules: tuple
    connections: tuple
    dropped: tuple = ()
    joints: tuple = ()


@dataclass(frozen=True)
class Poses:
    """Planar poses of a set of modules.

    Attributes
    ----------
    ids : tuple of ModuleId
    array : ndarray, shape (n, 3)
        Rows ``[x, y, theta]`` in metres and radians, in ``ids`` order.
    """

    ids: tuple
    array: np.ndarray

    def __post_init__(self):
        arr = np.asarray(self.array, dtype=float).reshape(len(self.ids), 3)
        arr.setflags(write=False)
        object.__setattr__(self, "array", arr)
        object.__setattr__(self, "_index", {m: i for i, m in enumerate(self.ids)})

    def __len__(self) -> int:
        return len(self.ids)

    def index(self, module: ModuleId) -> int:
        """Row of ``module`` in :attr:`array`."""
        return self._index[module]

    def pose(self, module: ModuleId) -> np.ndarray:
        """``[x, y, theta]`` of ``module``."""
        return self.array[self._index[module]]


@dataclass(frozen=True)
class Floor:
    """Where the free modules stand before assembly (Sec. 4.2): the poses file.

    ``helpers`` are helping modules (Sec. 5.3.3, Fig. 7), never part of the target.
    """

    modules: Poses
    helpers: Poses


@dataclass(frozen=True)
class RootedTree:
    """A topology rooted at ``root`` (Sec. 5.2 notation).

    Attributes
    ----------
    root : ModuleId
    order : tuple of ModuleId
        Breadth-first order from the root (children in connection-file order).
    parent : dict
        ``v -> parent of v`` (``None`` for the root), the paper's \\tilde v^c.
    face : dict
        ``v -> c``, the face of v that mates with its parent.
    parent_face : dict
        ``v -> \\tilde c'``, the parent's face that v docks to.
    depth : dict
        ``v -> d(v)``, edges from v to the root.
    """

    root: ModuleId
    order: tuple
    parent: Mapping
    face: Mapping
    parent_face: Mapping
    depth: Mapping

    @property
    def height(self) -> int:
        """d(G): the depth of the deepest module."""
        return max(self.depth.values())


@dataclass(frozen=True)
class Unfolding:
    """A topology unfolded onto the plane from its root (Sec. 5.1, Eq. 2).

    Attributes
    ----------
    topology : Topology
    cn : dict
        ``v -> {face: CN^v(face)}`` (Eq. 1), every face listed.
    tree : RootedTree
        Rooted at the root found by Algorithm 1.
    cells : dict
        ``v -> (i, j, k)``: centre at ``w * (i, j)`` metres and heading
        ``k * pi/2`` in the root's frame.
    """

    topology: Topology
    cn: Mapping
    tree: RootedTree
    cells: Mapping

    @property
    def root(self) -> ModuleId:
        return self.tree.root

    def poses(self) -> Poses:
        """Unfolded poses \\bar p_v relative to the root (metres, radians), in BFS order."""
        w = self.topology.module_width
        ids = self.tree.order
        arr = np.array([[w * self.cells[v][0], w * self.cells[v][1], self.cells[v][2] * np.pi / 2] for v in ids])
        arr[:, 2] = np.where(arr[:, 2] >= np.pi, arr[:, 2] - 2 * np.pi, arr[:, 2])
        return Poses(ids, arr)

    def placed(self, root_pose) -> Poses:
        """World target poses of the roles (Eq. 2): the unfolded poses composed onto the pose
        ``(x, y, theta)`` (m, m, rad) of the module that takes the root's role; BFS order, the root first."""
        local = self.poses()
        return Poses(local.ids, compose(root_pose, local.array))


@dataclass(frozen=True)
class Assignment:
    """Task assignment f: V -> M (Sec. 5.1).

    Attributes
    ----------
    unfolding : Unfolding
    floor : Floor
    root_module : ModuleId
        m_tau, the physical module nearest the centroid (Eq. 3).
    mapping : dict
        ``target id -> physical id``.
    cost : float
        Sum of centre distances travelled, metres.
    targets : Poses
        Final world pose of every physical module.
    """

    unfolding: Unfolding
    floor: Floor
    root_module: ModuleId
    mapping: Mapping
    cost: float
    targets: Poses


@dataclass(frozen=True)
class Action:
    """Assembly action (m_i, c_i, m_j, c_j) with physical ids (Sec. 5.2).

    ``helper`` is the helping module that carries m_i when c_i is LEFT/RIGHT
    (Sec. 5.3.3), else ``None``.
    """

    module: ModuleId
    face: Face
    to: ModuleId
    to_face: Face
    helper: ModuleId | None = None


@dataclass(frozen=True)
class Group:
    """Actions that run in parallel; groups run in order (Algorithm 2)."""

    depth: int
    actions: tuple


@dataclass(frozen=True)
class Kinematics:
    """Limits of the differential-drive module model (Sec. 5.3.1, Eq. 4), in one place.

    Attributes
    ----------
    speed : float
        Maximum linear speed |v| while navigating, m/s.
    turn_rate : float
        Maximum turn rate |omega|, rad/s.
    approach_speed : float
        Linear speed of the final straight approach (Sec. 5.3.3), m/s.
    dock_time : float
        Seconds from contact until the EP-Faces are confirmed docked (Sec. 3).
    cell : float
        Side of the routing grid's square cells, metres (Sec. 6: 10 cm).
    clearance : float
        Metres a moving module keeps from docked modules away from its own
        docking (safety contract v2), so that motion-capture noise and a few
        millimetres of structure drift do not turn into contact.
    """

    speed: float = 0.05
    turn_rate: float = 1.0
    approach_speed: float = 0.02
    dock_time: float = 2.0
    cell: float = 0.10
    clearance: float = 0.01


@dataclass(frozen=True)
class ScheduledAction:
    """When an assembly action happens (seconds from the start of the plan).

    ``start``: the module (or its helper) starts moving for this action;
    ``approach``: its final straight approach begins; ``docked``: it is docked.
    For an action with a helper (Sec. 5.3.3), ``pickup`` is when the helper
    has docked to the module (lifting it, ready to push it home) and
    ``release`` when it undocks after the module is docked: in between the two
    move as one body, one module width apart.
    """

    module: ModuleId
    to: ModuleId
    start: float
    approach: float
    docked: float
    helper: ModuleId | None = None
    pickup: float | None = None
    release: float | None = None


@dataclass(frozen=True)
class Choreography:
    """Timed trajectories of every module and helper, and the docking schedule (Sec. 5.2-5.3).

    Attributes
    ----------
    routes : dict
        ``id -> ndarray (k, 4)`` of rows ``[t, x, y, theta]`` (s, m, m, rad),
        world frame, time-ordered, piecewise linear, from the initial pose to
        the target pose (helpers: to where they park).  Before its first row
        and after its last row an entity stands still.
    schedule : tuple of ScheduledAction
        One per assembly action, in group order.
    makespan : float
        The last ``docked`` time, seconds.
    kinematics : Kinematics
    mode : str
        ``"paper"`` (groups one after another) or ``"pipelined"``.
    """

    routes: Mapping
    schedule: tuple
    makespan: float
    kinematics: Kinematics
    mode: str


@dataclass(frozen=True)
class Plan:
    """An assignment, its parallel assembly sequence and, when routed, its choreography."""

    assignment: Assignment
    groups: tuple = field(default_factory=tuple)
    choreography: Choreography | None = None
