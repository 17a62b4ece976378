"""Articulated SMORES-EP modules in PyBullet, with gravity: the deploy phase, from the flat assembly to the working pose.

The assembly world (:mod:`.world`) is planar: one free cube a module, no
gravity, the floor implicit.  Standing a robot up needs the module's joints,
its weight and the floor, so the deploy phase runs in this second world
(``docs/joints.md``, "Executed"):

* every module is a PyBullet multibody: its body (the base,
  :data:`~smores_cli.core.SMORES_EP`'s mass less its four links of
  :data:`LINK_MASS`) and four revolute joints at the axes and pivots of
  :mod:`smores_cli.core.dofs` (Sec. 3): LEFT and RIGHT (+y through the face
  centres at ``(0, +-w/2, 0)``, the wheels), TILT (-y through the centre,
  limited to +-90 deg) carrying PAN (+x of the tilted carrier, at ``w/2``
  out), which carries the TOP face; BOTTOM is the body's.  A face frame of the
  model is a fixed frame on one link (:data:`_LINK_OF_FACE`,
  :func:`_face_in_link`);
* gravity (``SMORES_EP.gravity``) and a floor plane at z = 0, friction
  :data:`MU`; a module stands on its wheels, cylinders of radius ``w/2 +``
  :data:`WHEEL_PROTRUSION` about the axle that touch the floor only, and its
  shell is a cylinder about the axle :data:`SHELL_RELIEF` inside the cube
  (the hardware's body is rounded about the TILT axis, Fig. 1), which
  collides with the floor and with every module it is not connected to;
* every joint motor in position control, its force the model's torque limit
  (``setJointMotorControl2(..., POSITION_CONTROL, force=limit)``): a joint
  that cannot hold its load is held at the limit and gives way; a wheel whose
  face holds no connection and that is not commanded is free (it rolls);
* a connection is a fixed constraint (``createConstraint(JOINT_FIXED)``)
  that mates the two faces exactly (``T_a F(c) R_z(pi) = T_b F(c')``, as
  :func:`~smores_cli.core.forward_kinematics`); its force and moment on the
  parent (``getConstraintState``, world frame), low-passed over
  :data:`FORCE_TAU`, are resolved at the parent's face into pull (tension
  along the normal) and bending (the moment about an axis in the face) and
  the connection *breaks* (is removed, and reported) when either exceeds the
  EP-Face's limit (``SMORES_EP.connector_pull``, 90 N; ``connector_bending``,
  1.8 N m), the rule :mod:`smores_cli.core.statics` checks statically;
  connected modules do not collide with each other.

:func:`deploy` builds the assembled flat structure (every connection of the
topology made, the modules where the plan's targets put them, or at the
unfolding of Eq. 2), commands every joint along its trajectory at the control
rate, lets the structure settle and compares where the modules are with the
forward kinematics of the working pose.  Deterministic: DIRECT mode, bodies
in :func:`~smores_cli.core.id_key` order, no wall time in the physics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from smores_cli.core import (
    SMORES_EP,
    TILT_LIMIT,
    Dof,
    Face,
    ModuleModel,
    face_transform,
    forward_kinematics,
    id_key,
    joint_angles_at,
    mate_transform,
)

from .world import PyBulletWorld, p

__all__ = [
    "CONTROL_HZ",
    "FORCE_TAU",
    "LINK_MASS",
    "MU",
    "POSITION_TOLERANCE",
    "SETTLE_TIME",
    "ArticulatedWorld",
    "Breakage",
    "DeployOutcome",
    "deploy",
]

LINK_MASS = 0.05
"""kg of each of a module's four links; the body has the rest of the module's mass (with much lighter links
PyBullet's iterative solver lets the connector constraints sag by degrees under load)."""
PLATE = 0.002
"""m, half the thickness of the TOP face's plate (inside the shell)."""
WHEEL_WIDTH = 0.01
"""m, the LEFT and RIGHT wheels' width (inside the shell, under their faces)."""
WHEEL_PROTRUSION = 0.0015
"""m the wheels' rims stand out of the shell (radius w/2 + this): a module whose axle is level stands on its
wheels, as SMORES-EP does, and rolls on them."""
SHELL_RELIEF = 0.001
"""m each side of the shell's box lies inside the cube (neighbouring shells touch only when pressed)."""
MU = 0.7
"""Shell-floor friction (rubber tyres on a lab floor, as :mod:`.world`)."""
PHYSICS_HZ = 240.0
"""Physics steps per simulated second."""
CONTROL_HZ = 60.0
"""Joint position commands per simulated second (every fourth physics step)."""
LOG_HZ = 20.0
"""Joint states, frames and scene cubes logged per simulated second."""
SOLVER_ITERATIONS = 100
"""PyBullet's solver iterations per step: a chain of constraints and motors needs many."""
POSITION_GAIN, VELOCITY_GAIN = 0.3, 1.0
"""PyBullet's position-control gains (its motor is a velocity constraint with this error correction)."""
FORCE_TAU = 0.05
"""s, time constant of the low-pass filter on connector forces and joint torques (the solver's impulses are noisy
from step to step; a magnet lets go of a sustained pull, not of one step's spike)."""
CONSTRAINT_FORCE = 1e4
"""N, a connector constraint's force cap: far above any EP-Face limit (the break rule is :meth:`ArticulatedWorld.step`'s)."""
SETTLE_TIME = 2.0
"""Simulated seconds the structure rests, joints at their working angles, before it is measured."""
POSITION_TOLERANCE = 0.01
"""m: a deploy succeeds when every module ends within this of its forward-kinematics pose (issue 18)."""
SATURATION = 0.98
"""A joint whose filtered torque reaches this fraction of its limit is reported saturated."""

_BASE = -1
_LEFT, _RIGHT, _TILT, _PAN = 0, 1, 2, 3  # link (and joint) indices
_JOINT_OF_DOF = {Dof.LEFT: _LEFT, Dof.RIGHT: _RIGHT, Dof.TILT: _TILT, Dof.PAN: _PAN}
_LINK_OF_FACE = {Face.TOP: _PAN, Face.LEFT: _LEFT, Face.RIGHT: _RIGHT, Face.BOTTOM: _BASE}
_DOFS = (Dof.LEFT, Dof.RIGHT, Dof.PAN, Dof.TILT)  # the protocol's order
_JOINTS = [_JOINT_OF_DOF[d] for d in _DOFS]
_SHELLS, _WHEELS, _FLOOR = 1, 2, 4  # collision groups


def _face_in_link(face: Face, width: float) -> np.ndarray:
    """The frame of ``face`` in the frame of the link that carries it (4x4), at every joint angle.

    The links' frames are the body's at zero angles moved by their joints: LEFT's is
    ``T(0, w/2, 0) R_y(left)``, so its face, ``R_y(left) T(0, w/2, 0) R_z(pi/2)``, is ``R_z(pi/2)`` on it (a
    translation along y commutes with a turn about y); PAN's is ``R_y(-tilt) T(w/2, 0, 0) R_x(pan)``, TOP's frame
    itself; BOTTOM is on the body."""
    link = {Face.TOP: _translation(width / 2, 0, 0), Face.LEFT: _translation(0, width / 2, 0),
            Face.RIGHT: _translation(0, -width / 2, 0), Face.BOTTOM: np.eye(4)}[Face(face)]
    return np.linalg.inv(link) @ face_transform(face, width=width)


def _translation(x, y, z) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _quaternion(rot: np.ndarray) -> tuple:
    """PyBullet's (x, y, z, w) of a 3x3 rotation."""
    m = np.asarray(rot, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    return tuple(float(v) for v in q)


def _frame(position, orientation) -> np.ndarray:
    """4x4 from PyBullet's position and (x, y, z, w) quaternion."""
    out = np.eye(4)
    out[:3, :3] = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    out[:3, 3] = position
    return out


@dataclass(frozen=True)
class Breakage:
    """A connection that broke: its force over the EP-Face's limit at ``t`` s (N, N m; filtered)."""

    connection: object
    t: float
    pull: float
    bending: float


class ArticulatedWorld:
    """A topology's modules as articulated PyBullet multibodies on a floor, with gravity.

    Parameters
    ----------
    unfolding : Unfolding
        The topology, rooted; its connections are all made at the start.
    frames : Mapping, optional
        ``module -> 4x4`` body pose at the start (metres, world frame); default
        the flat posture (the unfolding of Eq. 2, the root at the origin).
    model : ModuleModel
        Masses, torque and connector limits, gravity.
    physics_hz : float
        Physics steps per simulated second.
    gui : bool
        Open PyBullet's viewer (needs a display).
    """

    def __init__(self, unfolding, frames: Mapping | None = None, model: ModuleModel = SMORES_EP,
                 physics_hz: float = PHYSICS_HZ, gui: bool = False):
        self.unfolding, self.model = unfolding, model
        topology = unfolding.topology
        self.width = w = float(topology.module_width)
        if frames is None:
            flat = forward_kinematics(unfolding, {})
            frames = {m: flat.frame(m) for m in flat.ids}
        self.ids = sorted(topology.modules, key=id_key)
        self.dt = 1.0 / float(physics_hz)
        self._t = 0.0
        self._client = c = PyBulletWorld._connect(gui)  # the same viewer rule as the assembly world
        p.setGravity(0, 0, -model.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSolverIterations=SOLVER_ITERATIONS,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        floor = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self._floor = p.createMultiBody(0, floor, physicsClientId=c)
        p.changeDynamics(self._floor, _BASE, lateralFriction=MU, physicsClientId=c)
        p.setCollisionFilterGroupMask(self._floor, _BASE, _FLOOR, _SHELLS | _WHEELS, physicsClientId=c)
        h = w / 2
        axle = p.getQuaternionFromEuler([math.pi / 2, 0, 0])  # a cylinder's own axis (z) along the axle (y)
        shell = p.createCollisionShape(p.GEOM_CYLINDER, radius=h - SHELL_RELIEF, height=2 * (h - SHELL_RELIEF),
                                       collisionFrameOrientation=axle, physicsClientId=c)
        left, right = (p.createCollisionShape(p.GEOM_CYLINDER, radius=h + WHEEL_PROTRUSION, height=WHEEL_WIDTH,
                                              collisionFramePosition=[0, -side * WHEEL_WIDTH / 2, 0],
                                              collisionFrameOrientation=axle, physicsClientId=c)
                       for side in (1, -1))
        top = p.createCollisionShape(p.GEOM_BOX, halfExtents=[PLATE, 0.6 * h, 0.6 * h],
                                     collisionFramePosition=[-PLATE, 0, 0], physicsClientId=c)
        inner = p.createCollisionShape(p.GEOM_BOX, halfExtents=[PLATE, PLATE, PLATE], physicsClientId=c)
        self.bodies = {}
        for m in self.ids:
            f = np.asarray(frames[m], dtype=float) + _translation(0, 0, WHEEL_PROTRUSION) - np.eye(4)  # on the wheels
            body = p.createMultiBody(
                baseMass=model.mass - 4 * LINK_MASS, baseCollisionShapeIndex=shell,
                basePosition=f[:3, 3].tolist(), baseOrientation=_quaternion(f[:3, :3]),
                linkMasses=[LINK_MASS] * 4, linkCollisionShapeIndices=[left, right, inner, top],
                linkVisualShapeIndices=[-1] * 4,
                linkPositions=[[0, h, 0], [0, -h, 0], [0, 0, 0], [h, 0, 0]], linkOrientations=[[0, 0, 0, 1]] * 4,
                linkInertialFramePositions=[[0, 0, 0]] * 4, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
                linkParentIndices=[0, 0, 0, _TILT + 1], linkJointTypes=[p.JOINT_REVOLUTE] * 4,
                linkJointAxis=[[0, 1, 0], [0, 1, 0], [0, -1, 0], [1, 0, 0]], physicsClientId=c)
            self.bodies[m] = body
            for link in (_BASE, _LEFT, _RIGHT, _TILT, _PAN):
                p.changeDynamics(body, link, lateralFriction=MU, linearDamping=0.0, angularDamping=0.0,
                                 physicsClientId=c)
            p.changeDynamics(body, _TILT, jointLowerLimit=-TILT_LIMIT, jointUpperLimit=TILT_LIMIT,
                             physicsClientId=c)
            for link in (_BASE, _TILT, _PAN):
                p.setCollisionFilterGroupMask(body, link, _SHELLS, _SHELLS | _FLOOR, physicsClientId=c)
            for link in (_LEFT, _RIGHT):  # the wheels' rims stand out: they touch the floor only
                p.setCollisionFilterGroupMask(body, link, _WHEELS, _FLOOR, physicsClientId=c)
        self.targets = {(m, d): 0.0 for m in self.ids for d in _DOFS}
        held = {(x, f) for conn in topology.connections for x, f in ((conn.a, conn.face_a), (conn.b, conn.face_b))}
        self.free = {(m, d) for m in self.ids for d in (Dof.LEFT, Dof.RIGHT) if (m, d.face) not in held}
        for m in self.ids:
            self._command(m)
        self.constraints = {}
        for conn in topology.connections:
            fa, fb = _face_in_link(conn.face_a, w), _face_in_link(conn.face_b, w)
            ra = fa[:3, :3] @ mate_transform()[:3, :3]
            cid = p.createConstraint(self.bodies[conn.a], _LINK_OF_FACE[conn.face_a], self.bodies[conn.b],
                                     _LINK_OF_FACE[conn.face_b], p.JOINT_FIXED, [0, 0, 0], fa[:3, 3].tolist(),
                                     fb[:3, 3].tolist(), _quaternion(ra), _quaternion(fb[:3, :3]),
                                     physicsClientId=c)
            p.changeConstraint(cid, maxForce=CONSTRAINT_FORCE, physicsClientId=c)
            self.constraints[conn] = cid
            for la in (_BASE, _LEFT, _RIGHT, _TILT, _PAN):
                for lb in (_BASE, _LEFT, _RIGHT, _TILT, _PAN):
                    p.setCollisionFilterPair(self.bodies[conn.a], self.bodies[conn.b], la, lb, 0, physicsClientId=c)
        self.broken: list[Breakage] = []
        self._force = {conn: np.zeros(2) for conn in self.constraints}  # filtered (pull, bending)
        self.peak_force = {conn: np.zeros(2) for conn in self.constraints}
        self._row = {m: i for i, m in enumerate(self.ids)}
        self._order = [self.bodies[m] for m in self.ids]
        self._torque = np.zeros((len(self.ids), len(_DOFS)))  # filtered, N m, rows in ids order, columns _DOFS
        self._peak = np.zeros_like(self._torque)

    # -- life cycle

    def close(self) -> None:
        """Disconnect from PyBullet; idempotent."""
        if self._client is not None:
            p.disconnect(physicsClientId=self._client)
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # -- commands and state

    def time(self) -> float:
        """Simulated seconds since the world was built."""
        return self._t

    def set_joint(self, module, dof: Dof, angle: float) -> None:
        """Command ``module``'s ``dof`` to ``angle`` (rad; TILT clipped to +-90 deg), held by its motor at its
        torque limit."""
        dof = Dof(dof)
        if dof is Dof.TILT:
            angle = min(max(float(angle), -TILT_LIMIT), TILT_LIMIT)
        self.free.discard((module, dof))  # commanded: its motor holds it
        self.targets[(module, dof)] = float(angle)
        self._command(module, dof)

    def _command(self, module, dof: Dof | None = None) -> None:
        for d in (dof,) if dof is not None else _DOFS:
            if (module, d) in self.free:  # a wheel on the floor: rolls freely
                p.setJointMotorControl2(self.bodies[module], _JOINT_OF_DOF[d], p.VELOCITY_CONTROL, targetVelocity=0.0,
                                        force=0.0, physicsClientId=self._client)
                continue
            p.setJointMotorControl2(self.bodies[module], _JOINT_OF_DOF[d], p.POSITION_CONTROL,
                                    targetPosition=self.targets[(module, d)], targetVelocity=0.0,
                                    force=self.model.torque_limit(d), positionGain=POSITION_GAIN,
                                    velocityGain=VELOCITY_GAIN, physicsClientId=self._client)

    def joint_state(self, module) -> dict:
        """``Dof -> (angle rad, filtered torque N m)`` of ``module``."""
        states = p.getJointStates(self.bodies[module], _JOINTS, physicsClientId=self._client)
        row = self._torque[self._row[module]]
        return {d: (float(states[i][0]), float(row[i])) for i, d in enumerate(_DOFS)}

    @property
    def peak_torque(self) -> dict:
        """``(module, Dof) -> N m``: the largest filtered torque each joint has held."""
        return {(m, d): float(self._peak[self._row[m], i]) for m in self.ids for i, d in enumerate(_DOFS)}

    def frames(self) -> dict:
        """``module -> 4x4`` body pose now (world frame, metres)."""
        return {m: _frame(*p.getBasePositionAndOrientation(b, physicsClientId=self._client))
                for m, b in self.bodies.items()}

    def connections(self) -> list:
        """The connections still held."""
        return list(self.constraints)

    def step(self) -> None:
        """One physics step; then filter the loads, record peaks and break overloaded connections."""
        c = self._client
        p.stepSimulation(physicsClientId=c)
        self._t += self.dt
        k = self.dt / (FORCE_TAU + self.dt)
        torque = np.abs([[s[3] for s in p.getJointStates(b, _JOINTS, physicsClientId=c)] for b in self._order])
        self._torque += k * (torque - self._torque)
        np.maximum(self._peak, self._torque, out=self._peak)
        for conn, cid in list(self.constraints.items()):
            load = self._face_load(conn, cid)
            f = self._force[conn] = self._force[conn] + k * (load - self._force[conn])
            self.peak_force[conn] = np.maximum(self.peak_force[conn], f)
            if f[0] > self.model.connector_pull or f[1] > self.model.connector_bending:
                p.removeConstraint(cid, physicsClientId=c)
                del self.constraints[conn]
                self.broken.append(Breakage(conn, self._t, float(f[0]), float(f[1])))

    def _face_load(self, conn, cid) -> np.ndarray:
        """(pull, bending) the constraint applies now at the parent's face (N, N m).

        ``getConstraintState`` gives the force and moment the constraint applies to the child, in the world
        frame; resolved in the frame of the parent's face (x its outward normal), the child is pulled away
        when the force on it is along +x (tension), and the bending is the moment's part in the face plane."""
        c = self._client
        state = np.asarray(p.getConstraintState(cid, physicsClientId=c), dtype=float)
        body, link = self.bodies[conn.a], _LINK_OF_FACE[conn.face_a]
        if link == _BASE:
            pose = p.getBasePositionAndOrientation(body, physicsClientId=c)
        else:
            pose = p.getLinkState(body, link, physicsClientId=c)[4:6]
        rot = _frame(*pose)[:3, :3] @ _face_in_link(conn.face_a, self.width)[:3, :3]
        force, moment = rot.T @ state[:3], rot.T @ state[3:6]
        return np.array([max(0.0, force[0]), math.hypot(moment[1], moment[2])])


@dataclass(frozen=True)
class DeployOutcome:
    """What a deploy phase did in the articulated world (:func:`deploy`).

    Attributes
    ----------
    deployed : bool
        Every connection held and every module ended within ``tolerance`` of its forward-kinematics pose.
    final_error : float
        m, the worst module centre's distance from the forward kinematics of the working pose, both seen from
        the root module: the simulated structure is moved rigidly so that its root's body pose is the
        kinematic root's (the whole robot is free to slide, turn and settle on the floor; its shape is what
        is measured).
    errors : Mapping
        ``module -> m``, every module's distance after the fit.
    peak_torque : Mapping
        ``Dof.key -> (peak, limit)`` N m: the largest filtered torque any module's joint of that kind held.
    saturated : tuple
        ``(module, Dof)`` whose torque reached :data:`SATURATION` of its limit.
    peak_connector_force, peak_connector_bending : tuple
        ``(peak, limit)``: the largest filtered pull (N) and bending moment (N m) on any connection.
    broken : tuple of Breakage
    duration : float
        s, the trajectories' length.
    sim_time, wall_time : float
        s of simulated and of wall-clock time (trajectories and settling).
    message : str
    tolerance : float
        m, the largest error of a successful deploy.
    frames : Mapping
        ``module -> 4x4``: where every module's body ended (world frame, m).
    """

    deployed: bool
    final_error: float
    errors: Mapping
    peak_torque: Mapping
    saturated: tuple
    peak_connector_force: tuple
    peak_connector_bending: tuple
    broken: tuple
    duration: float
    sim_time: float
    wall_time: float
    message: str = ""
    tolerance: float = POSITION_TOLERANCE
    frames: Mapping = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float | None:
        """Simulated seconds per wall-clock second."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else None


def _placement(source) -> tuple:
    """(unfolding, start frames, ``topology id -> id logged``) of a plan (at its targets) or an unfolding."""
    assignment = getattr(source, "assignment", None)
    unfolding = assignment.unfolding if assignment is not None else source
    flat = forward_kinematics(unfolding, {})
    if assignment is None:
        return unfolding, {m: flat.frame(m) for m in flat.ids}, {m: m for m in flat.ids}
    root = unfolding.root
    physical = assignment.mapping
    x, y, theta = (float(v) for v in assignment.targets.pose(physical[root]))
    place = np.eye(4)
    c, s = math.cos(theta), math.sin(theta)
    place[:2, :2] = [[c, -s], [s, c]]
    place[:2, 3] = (x, y)
    return unfolding, {m: place @ flat.frame(m) for m in flat.ids}, dict(physical)


def deploy(source, trajectories: Mapping, duration: float, working: Mapping | None = None, *,
           settle: float = SETTLE_TIME, tolerance: float = POSITION_TOLERANCE, model: ModuleModel = SMORES_EP,
           log=None, t0: float = 0.0, gui: bool = False) -> DeployOutcome:
    """Run a deploy phase in the articulated world: flat assembly to working pose, under gravity.

    Parameters
    ----------
    source : Plan or Unfolding
        A plan (the modules start at its targets, ids are the topology's, logged as the physical ones) or an
        unfolding (at Eq. 2's poses, the root at the origin).
    trajectories : Mapping
        ``(module, Dof) -> ndarray (k, 2)`` of ``(t s, angle rad)`` rows, piecewise linear from the deploy's
        start (a ``smores_cli.core.Deployment``'s ``trajectories``); joints not listed hold 0, the flat
        posture.  Each is commanded at :data:`CONTROL_HZ`, its last angle held after its last row.
    duration : float
        s the trajectories take.
    working : Mapping, optional
        ``module -> JointAngles``, the working pose the result is compared with; default the trajectories'
        last angles.
    settle : float
        s of rest after ``duration`` before the structure is measured.
    tolerance : float
        m, the largest module error of a successful deploy.
    log : RunLog, optional
        Joint states (``/modules/<id>/joints``), 3D frames (``/tf``) and cubes (``/scene``) at :data:`LOG_HZ`,
        at ``t0`` plus the deploy's time.
    """
    from smores_cli.core import JointAngles

    unfolding, frames, logged = _placement(source)
    if working is None:
        last: dict = {}
        for (m, d), rows in trajectories.items():
            last.setdefault(m, {})[Dof(d).key] = float(np.asarray(rows)[-1, 1])
        working = {m: JointAngles(**a) for m, a in last.items()}
    tracks = [(m, Dof(d), np.asarray(rows, dtype=float)) for (m, d), rows in trajectories.items()]
    unknown = sorted({m for m, _, _ in tracks} - set(unfolding.topology.modules), key=id_key)
    if unknown:
        raise ValueError(f"trajectories for modules not in the topology: {unknown}")
    wall = time.perf_counter()
    with ArticulatedWorld(unfolding, frames, model, gui=gui) as world:
        every = max(1, round(1.0 / (CONTROL_HZ * world.dt)))
        log_every = max(1, round(1.0 / (LOG_HZ * world.dt)))
        total = max(0, math.ceil((float(duration) + float(settle)) / world.dt - 1e-9))
        for i in range(total + 1):
            t = i * world.dt
            if i % every == 0:
                for (m, d), angle in joint_angles_at(trajectories, t).items():
                    world.set_joint(m, d, angle)
            if log is not None and (i % log_every == 0 or i == total):
                _log(log, t0 + t, world, logged)
            if i < total:
                world.step()
        sim_time = world.time()
        wall = time.perf_counter() - wall
        outcome = _measure(world, unfolding, working, tolerance, float(duration), sim_time, wall)
    if log is not None:
        for b in outcome.broken:
            conn = b.connection
            log.event(t0 + b.t, "broken", f"{logged[conn.a]}.{conn.face_a.value}-{logged[conn.b]}.{conn.face_b.value}:"
                      f" pull {b.pull:.1f} N, bending {b.bending:.2f} N m", level=4)
        log.event(t0 + sim_time, "deployed" if outcome.deployed else "failure", outcome.message,
                  level=2 if outcome.deployed else 4)
    return outcome


def _log(log, t: float, world: ArticulatedWorld, logged: Mapping) -> None:
    frames = world.frames()
    log.frames_3d(t, {logged[m]: f for m, f in frames.items()},
                  docked={logged[m] for c in world.connections() for m in (c.a, c.b)})
    for m in world.ids:
        state = world.joint_state(m)
        log.joints(t, logged[m], {d.key: state[d][0] for d in _DOFS}, {d.key: state[d][1] for d in _DOFS})


def _measure(world: ArticulatedWorld, unfolding, working: Mapping, tolerance: float, duration: float,
             sim_time: float, wall_time: float) -> DeployOutcome:
    """Compare the settled structure with the forward kinematics of ``working``; collect the peaks."""
    model = world.model
    expected = forward_kinematics(unfolding, working, model)
    frames = world.frames()
    align = expected.frame(unfolding.root) @ np.linalg.inv(frames[unfolding.root])
    got = np.array([(align @ frames[m])[:3, 3] for m in expected.ids])
    err = np.linalg.norm(got - expected.centres, axis=1)
    errors = {m: float(e) for m, e in zip(expected.ids, err, strict=True)}
    worst = float(err.max()) if len(err) else 0.0
    held = world.peak_torque
    peak = {}
    for d in _DOFS:
        peak[d.key] = (max(v for (_, dd), v in held.items() if dd is d), model.torque_limit(d))
    saturated = tuple(sorted(((m, d) for (m, d), v in held.items()
                              if v >= SATURATION * model.torque_limit(d)), key=lambda x: (id_key(x[0]), x[1].value)))
    forces = [f for f in world.peak_force.values()] + [np.array([b.pull, b.bending]) for b in world.broken]
    pull = max((float(f[0]) for f in forces), default=0.0)
    bending = max((float(f[1]) for f in forces), default=0.0)
    broken = tuple(world.broken)
    deployed = not broken and worst <= tolerance
    if deployed:
        message = f"deployed: every module within {worst * 1000:.1f} mm of its working pose"
    else:
        why = []
        if broken:
            why.append(f"{len(broken)} connection(s) broke")
        if saturated:
            m, d = saturated[0]
            why.append(f"the {d.value} of module {m} saturated at {held[(m, d)]:.2f} N m "
                       f"(limit {model.torque_limit(d)} N m)")
        worst_m = max(errors, key=errors.get) if errors else None
        why.append(f"module {worst_m} ended {worst * 1000:.1f} mm from its working pose "
                   f"(tolerance {tolerance * 1000:.0f} mm)")
        message = "not deployed: " + "; ".join(why)
    return DeployOutcome(deployed, worst, errors, peak, saturated, (pull, model.connector_pull),
                         (bending, model.connector_bending), broken, duration, sim_time, wall_time, message,
                         tolerance, frames)
