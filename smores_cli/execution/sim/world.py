"""A PyBullet backend of :class:`smores_cli.execution.fleet.Fleet`: SMORES-EP modules on a floor (Sec. 3, 5.3.3).

The physical model, its numbers and why they were chosen are in
``docs/physical-model.md``; in short:

* every module (and helper) is one free 80 mm cube, 0.44 kg (a helper
  0.3 kg more); the floor is implicit: no gravity and no floor contacts
  (they would cost much of the step time and add nothing the drive model
  does not already say), a stiff servo holds every cube level at its height
  (roll/pitch inertia made huge besides), so modules stay upright;
* the differential drive (Eq. 4) is abstract: each physics step a force
  through the centre and a yaw torque servo the body velocity towards the
  commanded ``(v, omega)`` - first order with ``TAU_DRIVE`` along the
  heading and in yaw (a DC motor's torque grows with its speed error, so a
  driving module pushes an idle one), a stiff spring-damper (``TAU_SIDE``)
  on sideways motion (wheels do not slip sideways) - all bounded by the
  wheels' traction ``MU m g``;
* an EP-Face connection is a fixed constraint (``maxForce`` 90 N) posed so
  the two faces mate exactly; it forms when an energised face finds a face
  in its area of acceptance (4 mm along the normal, 7 mm across it, normals
  opposed within 10 degrees), it is released when neither face is energised
  any more, and it breaks when pulled more than ``BREAK_DISTANCE`` apart;
* a module held only by a helper's TOP is *lifted* (no floor contact: no
  drive, no friction); any other connection makes a module part of a
  structure, whose wheels are stopped (its commands are stored, not
  applied);
* motion capture samples the true poses at ``mocap_hz`` of simulated time,
  with Gaussian noise from a seeded :class:`numpy.random.Generator`.

Each physics step costs Python work only for the bodies that can move: a
body's velocity is its step's displacement over ``dt`` (one PyBullet read a
body, not two), a free module at rest that is commanded to stay so and has no
shell within Bullet's contact reach is *parked* (neither read nor driven; its
velocity set to exactly zero) until a command, a force, a connection or an
approaching shell wakes it, and the searches for faces to snap, connections
to break and parked modules to wake run only when the bodies have moved far
enough since the last one for it to find anything.

Everything is a function of the inputs: DIRECT mode, bodies created in
:func:`~smores_cli.core.model.id_key` order, no wall time, so the same inputs give
bit-identical poses.
"""

from __future__ import annotations

import itertools
import math
import os
import sys

import numpy as np

from smores_cli.core import ACCEPT_ANGLE, ACCEPT_NORMAL, ACCEPT_PARALLEL, Face, connection_key, id_key

from ..fleet import MocapSample


def _import_pybullet():
    """pybullet, imported with its C-level start-up banner kept off stderr (stderr carries one-line errors)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


p = _import_pybullet()

__all__ = [
    "ACCEPT_ANGLE",
    "ACCEPT_NORMAL",
    "ACCEPT_PARALLEL",
    "BREAK_ANGLE",
    "BREAK_DISTANCE",
    "CONNECTOR_FORCE",
    "EDGE_CHAMFER",
    "HELPER_COUNTERWEIGHT",
    "MODULE_MASS",
    "MU",
    "SHELL_RELIEF",
    "TAU_DRIVE",
    "TAU_SIDE",
    "PyBulletWorld",
]

MODULE_MASS = 0.44  # kg, one SMORES-EP module
HELPER_COUNTERWEIGHT = 0.30  # kg, the helper's extra mass on its BOTTOM face (Sec. 5.3.3, Fig. 7)
GRAVITY = 9.81  # m/s^2, only for the traction limit (the floor is implicit)
MU = 0.7  # wheel-floor friction coefficient (rubber tyres on a lab floor)
TAU_DRIVE = 0.02  # s, time constant of the wheel servo along the heading and in yaw
TAU_SIDE = 0.01  # s, 1/natural frequency of the (critically damped) no-side-slip servo; traction-limited
BODY_FRICTION = 0.3  # friction between module shells (plastic on plastic)
CONNECTOR_FORCE = 90.0  # N, what a pair of EP-Faces holds (Sec. 3)
BREAK_DISTANCE = 0.012  # m, face centres pulled this far apart: the magnets let go
BREAK_ANGLE = math.radians(20.0)  # rad, ... or twisted this far from opposed
SOLVER_ITERATIONS = 10  # PyBullet's solver iterations per step
EDGE_CHAMFER = 0.006  # m, 45-degree chamfer of the shell's four vertical edges (the real shell is rounded there)
COLLISION_MARGIN = 0.0002  # m, Bullet's skin round a convex hull (its default would eat the relief below)
SHELL_RELIEF = 0.001  # m, how far each side of the shell lies inside its face plane (the EP-Face plates stand out)

_FACES = (Face.TOP, Face.LEFT, Face.BOTTOM, Face.RIGHT)  # index = Face.quarter
_CUBE = -1  # a module is a single free body: its base
LEVEL_OMEGA = 30.0  # rad/s, natural frequency of the critically damped servo standing in for the floor
LEVEL_INERTIA = 1e3  # kg m^2, roll and pitch inertia: so large that nothing tips a module over
_COS_ACCEPT = math.cos(ACCEPT_ANGLE)
_COS_BREAK = math.cos(BREAK_ANGLE)
PARK_SPEED = 1e-7  # m/s: a free module slower than this, commanded no faster, may park (see _park)
PARK_TURN = 1e-6  # rad/s: ... and turning (and tilting) slower than this
PARK_EVERY = 24  # physics steps between two looks for modules to park
VERIFY_EVERY = 120  # physics steps between two checks that every parked module is where it was parked
WAKE_SLACK = 0.02  # m: a parked module wakes when a moving shell comes this close (Bullet's contact reach)
CONTACT_SLACK = 0.002  # m: ... and parks only this far from any other shell


def _chamfered_box(width: float, chamfer: float) -> list:
    """Vertices (m) of a cube of edge ``width`` whose vertical edges are cut at 45 degrees by ``chamfer``:
    an octagonal prism, used as a convex hull.  Two modules whose corners meet slide off each other
    instead of catching, as the real shell's rounded edges do."""
    h, k = width / 2, width / 2 - chamfer
    ring = [(h, k), (k, h), (-k, h), (-h, k), (-h, -k), (-k, -h), (k, -h), (h, -k)]
    return [[x, y, z] for z in (-h, h) for x, y in ring]


class PyBulletWorld:
    """SMORES-EP modules and helpers in PyBullet, driven through the :class:`~smores_cli.execution.fleet.Fleet` interface.

    Parameters
    ----------
    poses : dict
        ``id -> (x, y, theta)`` at the start (world frame, m and rad), every module and helper.
    helpers : iterable
        Ids (keys of ``poses``) that are helping modules (Sec. 5.3.3, Fig. 7).
    module_width : float
        w, the cube's edge (m); face centres are ``w/2`` out along the body axes.
    connections : iterable
        ``(a, face_a, b, face_b)`` that exist at the start; the poses must put the
        two faces in each other's area of acceptance (they are then snapped exactly).
        Neither face counts as energised: a release on either face undocks them.
    seed : int
        Seed of the motion-capture noise.
    pose_noise, heading_noise : float
        Standard deviation of the motion-capture noise (m per axis, rad).
    gui : bool
        Open PyBullet's viewer if a display exists (``$DISPLAY``); else warn on stderr and run headless.
    physics_hz : float
        Physics steps per simulated second.
    mocap_hz : float
        Motion-capture samples per simulated second.
    max_speed, max_turn_rate : float
        :meth:`drive` clips ``|v|`` (m/s) and ``|omega|`` (rad/s) to these.
    """

    def __init__(self, poses: dict, helpers=(), module_width: float = 0.08, connections=(), seed: int = 0,
                 pose_noise: float = 0.0, heading_noise: float = 0.0, gui: bool = False,
                 physics_hz: float = 240, mocap_hz: float = 100, max_speed: float = 0.2,
                 max_turn_rate: float = 3.0):
        if not poses:
            raise ValueError("PyBulletWorld needs at least one module")
        if module_width <= 0 or physics_hz <= 0 or mocap_hz <= 0:
            raise ValueError("module_width, physics_hz and mocap_hz must be positive")
        if pose_noise < 0 or heading_noise < 0 or max_speed < 0 or max_turn_rate < 0:
            raise ValueError("noise levels and speed limits must not be negative")
        self._ids = sorted(poses, key=id_key)
        self._index = {e: i for i, e in enumerate(self._ids)}
        helpers = list(helpers)
        unknown = [h for h in helpers if h not in self._index]
        if unknown:
            raise ValueError(f"helpers not in poses: {unknown}")
        n = len(self._ids)
        self._n = n
        self._w = float(module_width)
        self._hz = float(physics_hz)
        self._dt = 1.0 / self._hz
        self._limits = (float(max_speed), float(max_turn_rate))
        self._helper = np.zeros(n, dtype=bool)
        self._helper[[self._index[h] for h in helpers]] = True
        self._mass = np.where(self._helper, MODULE_MASS + HELPER_COUNTERWEIGHT, MODULE_MASS)
        self._inertia = self._mass * self._w ** 2 / 6.0  # solid cube about its vertical axis
        # servo time constants no shorter than two physics steps (explicit forces stay stable at low rates)
        self._tau_drive = max(TAU_DRIVE, 2 * self._dt)
        self._omega_side = min(1.0 / TAU_SIDE, 0.5 / self._dt)
        self._slip_max = MU * GRAVITY / self._omega_side ** 2  # m
        self._slip = np.zeros(n)  # sideways displacement of each module's wheels, m
        level = min(LEVEL_OMEGA, 0.25 / self._dt)
        self._gain_z, self._gain_vz = self._mass * level ** 2, self._mass * 2 * level
        self._gain_tilt, self._gain_rate = LEVEL_INERTIA * level ** 2, LEVEL_INERTIA * 2 * level

        self._client = self._connect(gui)
        c = self._client
        p.setPhysicsEngineParameter(fixedTimeStep=self._dt, numSolverIterations=SOLVER_ITERATIONS,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        p.setGravity(0, 0, 0, physicsClientId=c)
        self._bodies = self._build(poses)

        self._cmds = [(0.0, 0.0)] * n  # commanded (v, omega), clipped
        self._ext = np.zeros((n, 3))  # external force x, y (N) and torque (N m) held by apply_force
        self._has_ext = False
        self._cmd_dirty = True
        self._on: set = set()  # energised faces, (index, quarter)
        self._held: dict = {}  # connection key -> (i, qa, j, qb, constraint id)
        self._face_link: dict = {}  # (index, quarter) -> connection key
        self._pending: list = []  # energised faces without a connection, in a fixed order
        self._links = np.zeros((0, 4), dtype=int)  # held connections as rows (i, qa, j, qb)
        self._link_keys: list = []
        self._k = 0  # physics steps done
        self._target = 0.0  # simulated seconds asked for by step()
        self._q = np.zeros((n, 6))  # x, y, theta, vx, vy, omega
        self._zv = np.zeros((n, 6))
        # parking (see _park): the awake bodies are read and driven each physics step, the parked ones not
        self._awake = np.ones(n, dtype=bool)
        self._moved = True  # the awake set changed: subsets of the per-body arrays to rebuild
        self._sub = None
        self._q_sub = None  # the awake rows of _q as _read left them (None: gather from _q)
        r = math.hypot(self._w / 2 - SHELL_RELIEF, self._w / 2 - SHELL_RELIEF - EDGE_CHAMFER) + COLLISION_MARGIN
        self._wake_reach = (2 * r + WAKE_SLACK) ** 2  # squared centre distances
        self._contact_reach = (2 * r + CONTACT_SLACK) ** 2
        self._level_row = np.array([self._w / 2, 0.0, 0.0])  # z, qx, qy of a body standing level
        # a body whose centre is this far (squared) from where a face's mate would stand may be that mate
        self._reach = (ACCEPT_NORMAL + ACCEPT_PARALLEL + self._w * math.sin(ACCEPT_ANGLE / 2) + 1e-3) ** 2
        self._resubset()
        self._read(initial=True)
        self._roles()
        for a, fa, b, fb in connections:
            self._initial_connection(a, fa, b, fb)

        self._rng = np.random.default_rng(seed)
        self._noise = (float(pose_noise), float(heading_noise))
        self._mocap_hz = float(mocap_hz)
        self._next_mocap = 0.0
        self._frame = None
        self._samples = None
        self._sample()

    # -- construction ---------------------------------------------------------------------------------------
    @staticmethod
    def _connect(gui: bool) -> int:
        if gui:
            if os.environ.get("DISPLAY"):
                client = p.connect(p.GUI)
                if client >= 0:
                    p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
                    return client
                print("smores: could not open the PyBullet viewer; running headless", file=sys.stderr)
            else:
                print("smores: no display ($DISPLAY unset); running the simulation headless", file=sys.stderr)
        client = p.connect(p.DIRECT)
        if client < 0:  # pragma: no cover
            raise RuntimeError("could not start PyBullet")
        return client

    def _build(self, poses) -> list:
        """One free cube per module, created in id order (determinism); colours only with the viewer."""
        c, w = self._client, self._w
        gui = p.getConnectionInfo(c).get("connectionMethod") == p.GUI
        shell = _chamfered_box(w - 2 * SHELL_RELIEF, EDGE_CHAMFER)
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=shell, physicsClientId=c)
        visuals = {}
        if gui:
            for helper, rgba in ((False, [0.55, 0.6, 0.7, 1]), (True, [0.95, 0.55, 0.15, 1])):
                visuals[helper] = p.createVisualShapeArray(
                    [p.GEOM_BOX, p.GEOM_BOX], halfExtents=[[w / 2] * 3, [0.004, w / 4, w / 4]],
                    visualFramePositions=[[0, 0, 0], [w / 2, 0, 0]],
                    rgbaColors=[rgba, [0.1, 0.1, 0.1, 1]], physicsClientId=c)
            floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[5, 5, 0.001], rgbaColor=[0.9, 0.9, 0.88, 1],
                                        physicsClientId=c)
            xy = np.array([v[:2] for v in poses.values()], dtype=float)
            cx, cy = xy.mean(axis=0)
            p.createMultiBody(0, -1, floor, [cx, cy, -0.001], physicsClientId=c)
            p.resetDebugVisualizerCamera(1.2, 0, -60, [cx, cy, 0], physicsClientId=c)
        bodies = []
        for i, e in enumerate(self._ids):
            x, y, th = (float(v) for v in poses[e])
            body = p.createMultiBody(
                baseMass=float(self._mass[i]), baseCollisionShapeIndex=shape,
                baseVisualShapeIndex=visuals.get(bool(self._helper[i]), -1), basePosition=[x, y, w / 2],
                baseOrientation=p.getQuaternionFromEuler([0, 0, th]), physicsClientId=c)
            p.changeDynamics(body, -1, lateralFriction=BODY_FRICTION, restitution=0.0, linearDamping=0.0,
                             collisionMargin=COLLISION_MARGIN,
                             angularDamping=0.0, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                             localInertiaDiagonal=[LEVEL_INERTIA, LEVEL_INERTIA, float(self._inertia[i])],
                             physicsClientId=c)
            bodies.append(body)
        return bodies

    def _initial_connection(self, a, fa, b, fb):
        i, j = self._idx(a), self._idx(b)
        qa, qb = Face(fa).quarter, Face(fb).quarter
        if i == j:
            raise ValueError(f"initial connection {a} {Face(fa).value} - {b} {Face(fb).value}: a module to itself")
        for k, q in ((i, qa), (j, qb)):
            if (k, q) in self._face_link:
                raise ValueError(f"initial connections use face {self._ids[k]} {_FACES[q].value} twice")
        gap, offset, cos_normals = self._mating(i, qa, j, qb)
        if abs(gap) > ACCEPT_NORMAL or offset > ACCEPT_PARALLEL or cos_normals > -_COS_ACCEPT:
            raise ValueError(f"initial connection {a} {Face(fa).value} - {b} {Face(fb).value}: the poses do not "
                             f"put the faces together (gap {gap * 1000:.1f} mm, offset {offset * 1000:.1f} mm)")
        self._connect_faces(i, qa, j, qb)

    # -- Fleet ------------------------------------------------------------------------------------------------
    def ids(self) -> list:
        """Every module and helper id, in :func:`~smores_cli.core.model.id_key` order."""
        return list(self._ids)

    def time(self) -> float:
        """Simulated seconds since the start."""
        return self._k / self._hz

    def mocap(self) -> dict:
        """``id -> MocapSample``, the latest motion-capture sample of every module and helper."""
        if self._samples is None:
            t, x, y, th = self._frame
            ids = self._ids
            self._samples = dict(zip(ids, map(MocapSample, ids, itertools.repeat(t), x.tolist(), y.tolist(),
                                              th.tolist())))
        return dict(self._samples)

    def drive(self, module, v: float, omega: float) -> None:
        """Command body velocities (m/s, rad/s), clipped to ``max_speed`` / ``max_turn_rate``; held until
        the next command.  Applied only while the module is free (see :meth:`lifted` and the docs)."""
        try:
            i = self._index[module]
        except KeyError:
            raise KeyError(f"unknown module {module!r}") from None
        vmax, wmax = self._limits
        cmd = (min(vmax, max(-vmax, float(v))), min(wmax, max(-wmax, float(omega))))
        if cmd != self._cmds[i]:
            self._cmds[i] = cmd
            self._cmd_dirty = True

    def set_connector(self, module, face: Face, on: bool) -> None:
        """Energise or release an EP-Face.  An energised face snaps, during the following physics steps, to
        a face in its area of acceptance; releasing undocks the face's connection unless the other face of
        it is still energised."""
        i, q = self._idx(module), Face(face).quarter
        if on:
            self._on.add((i, q))
        else:
            self._on.discard((i, q))
            key = self._face_link.get((i, q))
            if key is not None:
                a, qa, b, qb, _ = self._held[key]
                other = (b, qb) if (a, qa) == (i, q) else (a, qa)
                if other not in self._on:
                    self._disconnect(key)
        self._refresh_pending()

    def connections(self) -> set:
        """Every connection held now, as :func:`~smores_cli.execution.fleet.connection_key`."""
        return set(self._held)

    def step(self, dt: float) -> None:
        """Simulate ``dt`` seconds: ``round(dt * physics_hz)`` physics steps (the rounding remainder is
        carried over, so many short steps add up to the right time)."""
        if dt < 0:
            raise ValueError(f"step: dt must not be negative, got {dt}")
        self._target += float(dt)
        for _ in range(round(self._target * self._hz) - self._k):
            self._substep()

    def stop(self) -> None:
        """Set every command to zero."""
        self._cmds = [(0.0, 0.0)] * self._n
        self._cmd_dirty = True

    # -- beyond the Fleet protocol (ground truth for logs and tests; the executive must not use it) -----------
    def true_poses(self) -> dict:
        """``id -> (x, y, theta)``, the exact poses now (theta in [-pi, pi))."""
        th = (self._q[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return {e: (float(self._q[i, 0]), float(self._q[i, 1]), float(th[i])) for i, e in enumerate(self._ids)}

    def lifted(self) -> set:
        """Ids of the modules a helper's TOP holds off the floor now."""
        return {self._ids[i] for i in np.flatnonzero(self._lifted)}

    def energised(self) -> set:
        """``(id, Face)`` of every energised EP-Face."""
        return {(self._ids[i], _FACES[q]) for i, q in self._on}

    def apply_force(self, module, fx: float, fy: float, torque: float = 0.0) -> None:
        """Push a module with an external force (N, world frame, through its centre) and yaw torque (N m),
        held until changed (``apply_force(id, 0, 0)`` clears it).  A disturbance for tests and experiments."""
        i = self._idx(module)
        self._ext[i] = (float(fx), float(fy), float(torque))
        self._has_ext = bool(self._ext.any())
        self._cmd_dirty = True
        if self._ext[i].any() and not self._awake[i]:
            self._wake([i])

    def close(self) -> None:
        """Disconnect from PyBullet (idempotent)."""
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            finally:
                self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):  # pragma: no cover - best effort
        try:
            if getattr(self, "_client", None) is not None and p.isConnected(self._client):
                p.disconnect(physicsClientId=self._client)
        except Exception:  # noqa: BLE001, S110 - a finaliser must not raise
            pass

    # -- the world --------------------------------------------------------------------------------------------
    def _idx(self, module) -> int:
        try:
            return self._index[module]
        except KeyError:
            raise KeyError(f"unknown module {module!r}") from None

    def _substep(self):
        self._apply_drive()
        p.stepSimulation(physicsClientId=self._client)
        self._k += 1
        self._read()
        if self._moved:
            self._resubset()
        # how far the awake bodies moved this step: each by |v| dt (positions advance by the new velocities,
        # see _read), turned by |omega| dt; bounds that let the checks below skip the steps they cannot act in
        vx, vy, wz = np.abs(self._q_sub[:, 3:6]).max(axis=0, initial=0.0).tolist()
        move, turn = math.hypot(vx, vy) * self._dt + 1e-12, wz * self._dt + 1e-12
        if self._n_parked:
            self._clear_wake -= move
            if self._clear_wake < 0:
                self._wake_near()
            if self._k % VERIFY_EVERY == 0:
                self._verify_parked()
        if self._held:
            self._clear_break -= 2 * move + turn * self._w
            self._clear_twist -= 2 * turn
            if self._clear_break < 0 or self._clear_twist < 0:
                self._check_breaks()
        if self._pending:
            self._clear_connect -= 2 * move + turn * self._w
            if self._clear_connect < 0:
                self._try_connect()
        if self._k % PARK_EVERY == 0:
            self._park()
        if self._k >= self._mocap_k:
            self._sample()

    def _resubset(self):
        """The awake bodies' slices of the per-body arrays (after a wake, a park or a change of roles)."""
        awake = np.flatnonzero(self._awake)
        self._n_parked = self._n - len(awake)
        sel = slice(None) if not self._n_parked else awake
        self._sel = sel
        self._act = awake
        self._act_bodies = [self._bodies[i] for i in awake.tolist()]
        if hasattr(self, "_gain_fwd"):
            self._sub = tuple(a[sel] for a in (self._gain_fwd, self._gain_side, self._gain_slip, self._gain_yaw,
                                               self._traction, self._yaw_limit))
        self._positions = self._xyz[sel].tolist() if hasattr(self, "_xyz") else None
        self._parked_idx = np.flatnonzero(~self._awake)
        self._q_sub = self._q[sel]
        zv = self._zv[sel]
        self._level = not (zv[:, 1:].any() or (zv[:, 0] != self._w / 2).any())
        self._cmd_dirty = True
        self._moved = False
        # the next physics step looks again for shells near parked modules, faces to snap, links to break
        self._clear_wake = self._clear_connect = self._clear_break = self._clear_twist = -1.0

    def _read(self, initial: bool = False):
        """Poses of every awake body (one PyBullet call per body) and their velocities.

        Bullet advances a body's position by the velocity it has after the step (semi-implicit Euler, also
        under contacts and constraints), so each velocity is the step's displacement over ``dt``: the same,
        to rounding (1e-14 m/s), as ``getBaseVelocity``'s, at half the calls.  Roll and pitch rates follow
        from how the body's z axis moved.  ``initial``: the bodies were just made, at rest.
        """
        c, pose = self._client, p.getBasePositionAndOrientation
        rows = [pose(b, c) for b in self._act_bodies]  # positional: faster than keywords
        k = len(rows)
        if not k:
            return
        self._positions = [r[0] for r in rows]
        chain = itertools.chain.from_iterable
        a = np.fromiter(chain(chain(rows)), float, 7 * k).reshape(k, 7)  # x y z, qx qy qz qw
        # standing level at w/2 (as every body mostly does): the floor servo's state is zero but the height
        level = not (a[:, 2:5] != self._level_row).any()
        q = np.empty((k, 6))  # x, y, theta, vx, vy, omega
        q[:, :2] = a[:, :2]
        if level:
            q[:, 2] = 2 * np.arctan2(a[:, 5], a[:, 6])  # about z only: q = (0, 0, sin theta/2, cos theta/2)
        else:
            qx, qy, qz, qw = a[:, 3], a[:, 4], a[:, 5], a[:, 6]
            q[:, 2] = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        sel, parked = self._sel, self._n_parked
        if initial:
            q[:, 3:] = 0.0
        else:
            d = q[:, :3] - (self._q[sel, :3] if parked else self._q[:, :3])
            turned = d[:, 2]
            if turned.max() > math.pi or turned.min() < -math.pi:  # theta went round
                turned -= (2 * math.pi) * np.round(turned / (2 * math.pi))
            q[:, 3:] = d * self._hz
        if not (level and self._level):
            qx, qy, qz, qw = a[:, 3], a[:, 4], a[:, 5], a[:, 6]
            # height, vertical velocity, the body z axis' x/y components, roll/pitch rates
            zv = np.zeros((k, 6))
            zv[:, 0] = a[:, 2]
            zv[:, 2] = 2 * (qx * qz + qw * qy)
            zv[:, 3] = 2 * (qy * qz - qw * qx)
            if not initial:
                d = (zv[:, :4] - self._zv[sel, :4]) * self._hz  # dz, -, d ax, d ay  per second
                zv[:, 1] = d[:, 0]
                zv[:, 4] = q[:, 5] * zv[:, 2] - d[:, 3]  # omega_x = omega_z a_x - d a_y / dt  (z axis ~ up)
                zv[:, 5] = q[:, 5] * zv[:, 3] + d[:, 2]  # omega_y = omega_z a_y + d a_x / dt
            self._zv[sel] = zv
            self._level = level and not zv[:, (1, 4, 5)].any()
        if parked:
            self._q[sel] = q
            self._xyz[sel] = a[:, :3]
        else:
            self._q, self._xyz = q, a[:, :3]
        self._q_sub = q

    def _apply_drive(self):
        """The wheels (Eq. 4, abstract): force and torque through the centre servoing the body velocity
        towards the command, bounded by traction; and the floor, a stiff servo holding the height.
        Only the awake bodies (a parked one is at rest and commanded to stay so)."""
        if self._cmd_dirty:
            cmd = np.array(self._cmds)
            self._v_eff = cmd[:, 0] * self._free
            self._w_eff = cmd[:, 1] * self._free
            if self._n_parked:
                k = self._parked_idx
                go = k[(np.abs(self._v_eff[k]) > PARK_SPEED) | (np.abs(self._w_eff[k]) > PARK_TURN)]
                if len(go):
                    self._wake(go)
            if self._moved:
                self._resubset()
            self._v_sub, self._w_sub = self._v_eff[self._sel], self._w_eff[self._sel]
            self._ext_sub = self._ext[self._sel] if self._has_ext else None
            self._cmd_dirty = False
        sel = self._sel
        gain_fwd, gain_side, gain_slip, gain_yaw, traction, yaw_limit = self._sub
        q = self._q_sub
        k = len(q)
        heading = np.exp(1j * q[:, 2])  # planar vectors as complex numbers: x + iy
        body = q[:, 3:5].view(complex)[:, 0] * heading.conj()  # the velocity in the body frame
        f_fwd = gain_fwd * (self._v_sub - body.real)
        # no side slip: a stiff spring-damper on the sideways displacement of the wheels (anti-windup: the
        # spring alone never asks for more than the traction, so sliding leaves at most SLIP_MAX behind)
        slip_v = body.imag
        slip = np.minimum(np.maximum(self._slip[sel] + slip_v * self._dt, -self._slip_max), self._slip_max)
        self._slip[sel] = slip
        f = f_fwd - 1j * (gain_side * slip_v + gain_slip * slip)  # forward + i sideways
        scale = np.minimum(1.0, traction / np.maximum(np.abs(f), 1e-12))
        force = np.zeros((k, 3))
        force[:, :2].view(complex)[:, 0] = f * heading * scale
        torque = np.zeros((k, 3))
        if not self._level:  # the floor: hold the height, turn the body's z axis (ax, ay, 1) back up
            zv = self._zv[sel]
            force[:, 2] = self._gain_z[sel] * (self._w / 2 - zv[:, 0]) - self._gain_vz[sel] * zv[:, 1]
            torque[:, 0] = self._gain_tilt * zv[:, 3] - self._gain_rate * zv[:, 4]
            torque[:, 1] = -self._gain_tilt * zv[:, 2] - self._gain_rate * zv[:, 5]
        torque[:, 2] = np.minimum(np.maximum(gain_yaw * (self._w_sub - q[:, 5]), -yaw_limit), yaw_limit)
        if self._ext_sub is not None:
            force[:, :2] += self._ext_sub[:, :2]
            torque[:, 2] += self._ext_sub[:, 2]
        c = self._client
        push, turn, world = p.applyExternalForce, p.applyExternalTorque, p.WORLD_FRAME
        for body, f, t, at in zip(self._act_bodies, force.tolist(), torque.tolist(), self._positions):
            push(body, -1, f, at, world, c)
            turn(body, -1, t, world, c)

    # -- parking ------------------------------------------------------------------------------------------------
    # A free module that stands still, is commanded to stand still and has no other shell near it would stay
    # where it is: the forces of its drive servo vanish with its velocity, and nothing touches it.  It is
    # *parked*: its velocity is set to exactly zero and it is no longer read or driven each physics step,
    # until a command, an external force, a connection or an awake shell within Bullet's contact reach
    # (WAKE_SLACK) wakes it.  Every VERIFY_EVERY steps the parked modules' poses are read back; one that
    # moved after all wakes.

    def _park(self):
        """Park the free awake modules that are at rest, commanded to stay so and clear of every other shell."""
        a = self._act
        q, zv = self._q[a], self._zv[a]
        rest = ((np.abs(q[:, 3:5]).max(axis=1) < PARK_SPEED) & (np.abs(q[:, 5]) < PARK_TURN)
                & (np.abs(zv[:, 1]) < PARK_SPEED) & (np.abs(zv[:, 4:6]).max(axis=1) < PARK_TURN)
                & (np.abs(self._v_eff[a]) <= PARK_SPEED) & (np.abs(self._w_eff[a]) <= PARK_TURN)
                & self._alone[a] & ~self._ext[a].any(axis=1))
        if not rest.any():
            return
        cand, stay = a[rest], a[~rest]
        xy = self._q[:, :2]
        d2 = ((xy[cand, None, :] - xy[None, :, :]) ** 2).sum(axis=2)  # candidates x every body
        d2[np.arange(len(cand)), cand] = np.inf
        ok = d2[:, stay].min(axis=1, initial=np.inf) >= self._wake_reach
        # clear of every other shell: pairs whose discs overlap are looked at as the octagons they are
        ci, cj = np.nonzero(d2 < self._contact_reach)
        touching = ci[self._shell_gap(cand[ci], cj) < CONTACT_SLACK]
        ok[touching] = False
        cand = cand[ok]
        if not len(cand):
            return
        c, zero = self._client, [0.0, 0.0, 0.0]
        # at rest, exactly (not asleep in Bullet: a multibody woken up skips its next step)
        for i in cand.tolist():
            p.resetBaseVelocity(self._bodies[i], zero, zero, physicsClientId=c)
        self._q[cand, 3:] = 0.0
        self._zv[cand, 1] = 0.0
        self._zv[cand, 4:] = 0.0
        self._awake[cand] = False
        self._resubset()

    def _shell_gap(self, i, j):
        """Lower bounds (m) of the distances between the shells of bodies ``i`` and ``j`` (index arrays):
        the gap between the two octagons projected on the line through their centres."""
        d = self._q[j, :2] - self._q[i, :2]
        dist = np.hypot(d[:, 0], d[:, 1])
        u = d / np.maximum(dist, 1e-12)[:, None]
        half = self._w / 2 - SHELL_RELIEF
        cut = half - EDGE_CHAMFER
        reach = []
        for body in (i, j):  # each shell's support along u (the octagon is symmetric: +-u alike)
            c, s = np.cos(self._q[body, 2]), np.sin(self._q[body, 2])
            a, b = np.abs(u[:, 0] * c + u[:, 1] * s), np.abs(u[:, 1] * c - u[:, 0] * s)
            reach.append(np.maximum(half * a + cut * b, cut * a + half * b) + COLLISION_MARGIN)
        return dist - reach[0] - reach[1]

    def _wake(self, idx):
        """Drive and read these parked bodies again from the next physics step (their state is exact)."""
        self._awake[idx] = True
        self._moved = True
        self._cmd_dirty = True

    def _wake_near(self):
        """Wake the parked modules that an awake shell comes within reach of; how far the awake bodies may
        move before this must be looked at again (``_clear_wake``, m)."""
        k, a = self._parked_idx, self._act
        if not len(a):
            self._clear_wake = math.inf
            return
        xy = self._q[:, :2]
        d2 = ((xy[k, None, :] - xy[None, a, :]) ** 2).sum(axis=2)
        near = (d2 < self._wake_reach).any(axis=1)
        if near.any():
            self._wake(k[near])
            self._resubset()  # looks again after the next physics step
        else:
            self._clear_wake = math.sqrt(float(d2.min())) - math.sqrt(self._wake_reach)

    def _verify_parked(self):
        """Wake any parked module whose body moved after all (a safety net: none should)."""
        k = self._parked_idx
        c, pose = self._client, p.getBasePositionAndOrientation
        xyz = np.array([pose(self._bodies[i], c)[0] for i in k.tolist()]).reshape(-1, 3)
        moved = k[np.abs(xyz - self._xyz[k]).max(axis=1) > 1e-9]
        if len(moved):
            self._wake(moved)
            self._resubset()

    def _roles(self):
        """Who drives, who is lifted, who is part of a structure; effective masses of driving helpers."""
        n = self._n
        degree = np.zeros(n, dtype=int)
        for i, _, j, _, _ in self._held.values():
            degree[i] += 1
            degree[j] += 1
        lifted = np.zeros(n, dtype=bool)
        carrier = np.zeros(n, dtype=bool)
        m_eff = self._mass.copy()
        i_eff = self._inertia.copy()
        for i, qi, j, qj, _ in self._held.values():
            for h, qh, m in ((i, qi, j), (j, qj, i)):
                if (self._helper[h] and qh == Face.TOP.quarter and degree[h] == 1
                        and not self._helper[m] and degree[m] == 1):
                    lifted[m] = carrier[h] = True
                    m_eff[h] += self._mass[m]
                    i_eff[h] += self._inertia[m] + self._mass[m] * self._w ** 2
        self._lifted = lifted
        self._free = ((degree == 0) | carrier).astype(float)  # 1.0 where the commands drive the wheels
        self._cmd_dirty = True
        grounded = ~lifted  # a lifted module's wheels are off the floor: no drive, no friction
        self._slip[lifted] = 0.0
        self._gain_fwd = grounded * m_eff / self._tau_drive
        self._gain_side = grounded * m_eff * 2 * self._omega_side
        self._gain_slip = grounded * m_eff * self._omega_side ** 2
        self._gain_yaw = grounded * i_eff / self._tau_drive
        self._traction = grounded * MU * m_eff * GRAVITY
        self._yaw_limit = self._traction * self._w / 2
        self._alone = degree == 0  # free of connections: may park
        self._resubset()

    def _refresh_pending(self):
        self._pending = sorted(f for f in self._on if f not in self._face_link)
        self._clear_connect = -1.0

    def _face_frames(self, idx, quarters):
        """Face centres (k, 2) and outward unit normals (k, 2) of faces ``quarters`` of bodies ``idx``."""
        q = self._q[idx]
        ang = q[:, 2] + np.asarray(quarters) * (math.pi / 2)
        normal = np.empty((len(q), 2))
        normal[:, 0], normal[:, 1] = np.cos(ang), np.sin(ang)
        return q[:, :2] + normal * (self._w / 2), normal

    def _mating(self, i, qa, j, qb):
        """Gap along a's normal (m, 0 = touching), offset across it (m), cosine between the two normals."""
        h = self._w / 2
        xa, ya, ta = self._q[i, :3].tolist()
        xb, yb, tb = self._q[j, :3].tolist()
        ta, tb = ta + qa * (math.pi / 2), tb + qb * (math.pi / 2)
        nax, nay, nbx, nby = math.cos(ta), math.sin(ta), math.cos(tb), math.sin(tb)
        dx, dy = (xb + nbx * h) - (xa + nax * h), (yb + nby * h) - (ya + nay * h)  # face centre to face centre
        return dx * nax + dy * nay, abs(dx * nay - dy * nax), nax * nbx + nay * nby

    def _try_connect(self):
        """Snap every energised, unconnected face to the best face in its area of acceptance; how far the
        bodies may move before a face could come within reach of another body (``_clear_connect``, m)."""
        pending = self._pending
        idx = np.array([i for i, _ in pending])
        ca, na = self._face_frames(idx, [qa for _, qa in pending])
        probe = ca + na * (self._w / 2)  # where the centre of a body mated to the face would be
        d2 = ((probe[:, None, :] - self._q[None, :, :2]) ** 2).sum(axis=2)  # pending faces x bodies
        d2[np.arange(len(pending)), idx] = np.inf
        near = d2 <= self._reach
        changed = False
        for f in np.flatnonzero(near.any(axis=1)).tolist():
            i, qa = pending[f]
            if (i, qa) in self._face_link:
                continue
            best = None
            th = self._q[:, 2]
            for j in np.flatnonzero(near[f]).tolist():
                # the face of j that looks back at i
                qb = round((float(th[i]) + qa * math.pi / 2 + math.pi - float(th[j])) / (math.pi / 2)) % 4
                if (j, qb) in self._face_link:
                    continue
                gap, offset, cos_normals = self._mating(i, qa, j, qb)
                if abs(gap) <= ACCEPT_NORMAL and offset <= ACCEPT_PARALLEL and cos_normals <= -_COS_ACCEPT:
                    score = abs(gap) + offset
                    if best is None or score < best[0]:
                        best = (score, j, qb)
            if best is not None:
                self._connect_faces(i, qa, best[1], best[2])
                changed = True
        if changed:
            self._refresh_pending()
        else:
            self._clear_connect = math.sqrt(float(d2.min())) - math.sqrt(self._reach)

    def _connect_faces(self, i, qa, j, qb):
        """A fixed constraint posing the two faces mated exactly, held with at most CONNECTOR_FORCE."""
        c, h = self._client, self._w / 2
        a_ang, b_ang = qa * math.pi / 2, qb * math.pi / 2
        phi = a_ang + math.pi - b_ang  # theta_j - theta_i when mated (Eq. 2)
        cid = p.createConstraint(
            self._bodies[i], _CUBE, self._bodies[j], _CUBE, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=[h * math.cos(a_ang), h * math.sin(a_ang), 0],
            childFramePosition=[h * math.cos(b_ang), h * math.sin(b_ang), 0],
            parentFrameOrientation=[0, 0, 0, 1],
            childFrameOrientation=p.getQuaternionFromEuler([0, 0, -phi]), physicsClientId=c)
        p.changeConstraint(cid, maxForce=CONNECTOR_FORCE, physicsClientId=c)
        p.setCollisionFilterPair(self._bodies[i], self._bodies[j], _CUBE, _CUBE, 0, physicsClientId=c)
        if not (self._awake[i] and self._awake[j]):
            self._wake([i, j])
        key = connection_key(self._ids[i], _FACES[qa], self._ids[j], _FACES[qb])
        self._held[key] = (i, qa, j, qb, cid)
        self._face_link[(i, qa)] = self._face_link[(j, qb)] = key
        self._links_changed()

    def _disconnect(self, key):
        i, qa, j, qb, cid = self._held.pop(key)
        c = self._client
        p.removeConstraint(cid, physicsClientId=c)
        p.setCollisionFilterPair(self._bodies[i], self._bodies[j], _CUBE, _CUBE, 1, physicsClientId=c)
        del self._face_link[(i, qa)]
        del self._face_link[(j, qb)]
        self._links_changed()

    def _links_changed(self):
        self._link_keys = list(self._held)
        self._links = np.array([v[:4] for v in self._held.values()], dtype=int).reshape(-1, 4)
        self._roles()
        self._refresh_pending()

    def _check_breaks(self):
        """Connections pulled (more than CONNECTOR_FORCE) out of their mating pose let go (looked at only
        when the bodies may have moved far enough since the last look: ``_clear_break``, ``_clear_twist``)."""
        links = self._links
        ca, na = self._face_frames(links[:, 0], links[:, 1])
        cb, nb = self._face_frames(links[:, 2], links[:, 3])
        apart = np.hypot(*(cb - ca).T)
        cos_normals = (na * nb).sum(axis=1)
        broken = np.flatnonzero((apart > BREAK_DISTANCE) | (cos_normals > -_COS_BREAK))
        for key in [self._link_keys[k] for k in broken.tolist()]:  # _disconnect rebuilds _link_keys
            self._disconnect(key)
        if not len(broken):  # how far the faces may still move apart, and twist, before one could break
            self._clear_break = BREAK_DISTANCE - float(apart.max())
            self._clear_twist = BREAK_ANGLE - math.acos(max(-1.0, min(1.0, -float(cos_normals.max()))))

    def _sample(self):
        """One motion-capture frame of every body (MocapSample objects are made when asked for)."""
        t = self.time()
        q = self._q
        x, y, th = q[:, 0].copy(), q[:, 1].copy(), q[:, 2].copy()
        sp, sh = self._noise
        if sp > 0:
            noise = self._rng.normal(0.0, sp, (self._n, 2))
            x += noise[:, 0]
            y += noise[:, 1]
        if sh > 0:
            th += self._rng.normal(0.0, sh, self._n)
        th = (th + math.pi) % (2 * math.pi) - math.pi
        self._frame = (t, x, y, th)
        self._samples = None
        self._next_mocap = (math.floor(t * self._mocap_hz + 1e-6) + 1) / self._mocap_hz
        # the first physics step k with k / physics_hz >= next_mocap - 1e-9
        due, k = self._next_mocap - 1e-9, math.ceil((self._next_mocap - 1e-9) * self._hz)
        while (k - 1) / self._hz >= due:
            k -= 1
        while k / self._hz < due:
            k += 1
        self._mocap_k = k
