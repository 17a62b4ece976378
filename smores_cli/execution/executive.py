"""The plan executive: runs a routed plan on a fleet, closed loop (Sec. 5.3, 6).

One executive for every world: it talks only to a :class:`~smores_cli.execution.fleet.Fleet`
(poses in from motion capture; body velocities and EP-Face commands out), so
the PyBullet simulation and the UDP hardware link run the same code.

How a plan runs.  A *plan clock* tau runs through the plan's schedule; every
module and helper follows its route at tau with :func:`~smores_cli.execution.control.track`
(40 Hz).  At the plan's checkpoints the clock stops while the modules
concerned act and everybody else stands still on their routes, so the plan's
collision-free timing is kept however long an action takes:

* *gate*: a dock waits until its dependencies (its parent, and for the root's
  TOP/BOTTOM children the root's LEFT/RIGHT children) are docked for real;
* *pose adjustment* (Sec. 5.3.2): at the staging point the module runs Eq. 6
  (``y'``, ``theta'``; TOP/BOTTOM docks) or its counterpart (``x'``,
  ``theta'``; LEFT/RIGHT docks, before its helper comes) until aligned; a
  helper aligns itself to the module it is to lift.  The laws steer by the
  motion-capture pose low-passed over the adjustment (:data:`ALIGN_FILTER`),
  the log keeps the measured offsets;
* *approach* (Sec. 5.3.3): the face is energised and the route's straight last
  leg is followed with the heading held;
* *the structure's frame*: a structure gets pushed a few millimetres on the
  floor as modules dock to it, so a module's last leg and goal are taken in
  the structure's measured frame (:func:`~smores_cli.core.geometry.fit_rigid` of
  the docked modules near its target, their motion-capture poses averaged
  while they stand), and moved sideways away from docked modules beside its
  lane (:func:`~smores_cli.execution.control.side_offset`, at most 4 mm, inside the
  area of acceptance); its helper's route moves with it;
* *confirm*: the connection must be reported by the connectors; if it is not
  there in time the module backs off to the staging point, re-aligns and
  approaches again, a bounded number of times, then the action fails.

A helped action (Sec. 5.3.3): the module aligns at its staging point, the
helper aligns and approaches with its TOP energised, docks to the module's
outer face (*pickup*), pushes it home (the module's face energised), and once
the module is docked releases its TOP (*release*) and backs off.

The result is a :class:`Outcome`; the caller logs through ``log`` (any object
with the methods of :class:`smores_cli.io.runlog.RunLog`, or ``None``).
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, field

import numpy as np

from smores_cli.core import (
    ExecutionError,
    Face,
    InputError,
    Plan,
    check_plan_inputs,
    compose,
    connection_key,
    fit_rigid,
    frame_onto,
    id_key,
)

from .control import (
    Reference,
    RouteCursor,
    adjust_clear,
    aligned,
    clip,
    reference,
    side_offset,
    track,
)
from .fleet import wheel_speeds

__all__ = ["CONTROL_HZ", "ActionRecord", "Outcome", "execute", "require_routes"]

CONTROL_HZ = 40.0  # command loop (Sec. 3: ~40 Hz UDP exchange)
POSE_LOG_HZ = 20.0  # /modules/<id>/pose and /tf
SCENE_LOG_HZ = 2.0  # /scene
ALIGN_TIMEOUT = 6.0  # s of pose adjustment before the action retries
ALIGN_GAINS = (2.0, 3.0)
"""Eq. 6's gains (k1, k2), 1/s, as the executive runs it: the paper's k1 = 2, and k2 = 3 for the paper's 1.

Every adjustment holds the plan clock for everybody, so its length adds up
over every dock.  With the paper's k2 the heading settled at 1/s and the
adjustments took 1 to 2 s each; on the twenty forty-module trees of
``bench_sim.py --assemble`` with 2 mm / 0.01 rad of noise k2 = 3 gives a
median executed makespan of 1.14 times the planned one, 0 retries (1.25, 5
retries with k2 = 1; 1.19, 1 with k2 = 2; 1.12, 0 with k2 = 4), all twenty assembled each time
(``docs/performance.md``, "Assembly in simulation").  The paper's gains stay
the default of :func:`~smores_cli.execution.control.adjust`.
"""
ALIGN_FILTER = 0.25  # per control period: weight of a new sample in the pose that pose adjustment steers by
SETTLE_RATE = 0.1  # per control period: weight of a new sample in a docked module's averaged pose
FRAME_RADIUS = 0.3  # m: docked modules whose targets lie this near a module's target give its structure frame
CONFIRM_WAIT = 2.0  # s past the planned dock before a dock counts as missed
RETRIES = 3
# An entity standing still where it should is left be (zero command) until its wait ends, looked at again
# every QUIET_RECHECK control periods (0.2 s: a nudged module goes back; its command is logged again)
QUIET_POSITION = 0.002  # m from its route's pose
QUIET_HEADING = 0.02  # rad
QUIET_RECHECK = 8
POSE_LOG_FULL = 10  # every 10th pose log (0.5 s) passes every pose on


@dataclass
class ActionRecord:
    """What happened to one assembly action (simulated or wall seconds from the start)."""

    module: object
    to: object
    helper: object = None
    start: float | None = None
    aligned: float | None = None
    docked: float | None = None
    outcome: str = "pending"
    retries: int = 0


@dataclass
class Outcome:
    """The run's result: ``success`` means every action docked and the world holds exactly the target's
    connections."""

    success: bool
    makespan: float | None
    connections: list
    actions: list
    sim_time: float
    wall_time: float
    message: str = ""
    interrupted: bool = False
    final_poses: dict = field(default_factory=dict)


def _low_pass(old, pose, weight: float) -> tuple:
    """``old`` (x, y, cos theta, sin theta, or ``None`` at the first sample) moved towards ``pose`` (x, y,
    theta) by ``weight``: an exponential average that keeps the heading's wrap-around out of it."""
    new = (pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2]))
    return new if old is None else tuple(o + weight * (n - o) for o, n in zip(old, new))


def _pose_of(v) -> tuple:
    """(x, y, theta) of a :func:`_low_pass` average."""
    return v[0], v[1], math.atan2(v[3], v[2])


def _lead(start, goal) -> float:
    """+1 if driving from ``start`` to ``goal`` (x, y, theta) is forwards along the goal's heading, else -1."""
    c, s = math.cos(goal[2]), math.sin(goal[2])
    return 1.0 if c * (goal[0] - start[0]) + s * (goal[1] - start[1]) >= 0 else -1.0


def require_routes(plan: Plan) -> None:
    """Raise :class:`InputError` unless ``plan`` has routes and a schedule to execute, naming only ids of its
    floor, whose poses pass the planner's rule (:func:`~smores_cli.core.check_plan_inputs`)."""
    if plan.choreography is None:
        raise InputError("the plan has no routes: run `smores plan` (routes are on by default) or "
                         "`smores route` first", field="routes", expected="a routed plan")
    check_plan_inputs(plan, routed=True)


class _Step:
    """A checkpoint of the plan clock: at plan time ``tau`` entity ``who`` does ``kind``."""

    __slots__ = ("action", "kind", "order", "tau", "who")

    def __init__(self, tau, order, kind, who, action):
        self.tau, self.order, self.kind, self.who, self.action = tau, order, kind, who, action


class _Runner:
    def __init__(self, plan: Plan, fleet, log, max_time: float, retries: int, progress, initial=(), undock=()):
        require_routes(plan)
        chor = plan.choreography
        self.plan, self.fleet, self.log, self.max_time, self.retries = plan, fleet, log, max_time, retries
        self.progress = progress
        self.kin = chor.kinematics
        self.width = plan.assignment.unfolding.topology.module_width
        self.routes = {e: np.asarray(r, dtype=float) for e, r in chor.routes.items()}
        self.cursors = {e: RouteCursor(r) for e, r in self.routes.items()}
        self.actions = {a.module: a for g in plan.groups for a in g.actions}
        self.sched = {s.module: s for s in chor.schedule}
        self.records = {m: ActionRecord(m, self.actions[m].to, self.sched[m].helper) for m in self.actions}
        a = plan.assignment
        root = a.root_module
        sides = {m for m, a in self.actions.items() if a.to == root and a.to_face.is_side}
        self.deps = {m: ({a.to} - {root}) | (sides if a.to == root and not a.to_face.is_side else set())
                     for m, a in self.actions.items()}
        self.in_place = in_place = {m for m in a.floor.modules.ids if m != root and m not in self.actions}
        self.docked: set = {root} | in_place
        self.structure: set = {root} | in_place
        self.undock = [connection_key(*c) for c in undock]
        self.kept = {connection_key(*c) for c in initial} - set(self.undock)
        self.undock_since = None
        self.poses: dict = {}  # the latest motion-capture poses
        self.settled: dict = {}  # structure entity -> averaged measured (x, y, cos theta, sin theta)
        self.targets = {m: np.asarray(a.targets.pose(m), dtype=float) for m in a.targets.ids}
        self.frame: dict = {}  # entity -> frame (x, y, theta) taking its planned route and goals to measured ones
        self.frames: dict = {}  # action module -> its frame
        self.busy: dict = {}  # entity -> local manoeuvre state while the clock is held
        self.approaching: dict = {}  # entity -> action module, from its energise until connected (logged)
        self.quiet: dict = {}  # entity -> plan time until which it stands still at zero command (see _command)
        self._logged_pose: dict = {}  # entity -> the pose last passed to the log
        self.failed: str | None = None
        self.tau = 0.0
        # at equal times (the plan makes a dependency's dock end when its dependent's approach begins)
        # docks are confirmed before gates are looked at
        steps = [_Step(0.0, -1, "undock", key[0], key) for key in self.undock] + list(self._checkpoints())
        self.steps = sorted(steps, key=lambda s: (round(s.tau, 6), s.order, id_key(s.who)))
        self.next_step = 0

    # -- the plan's checkpoints -----------------------------------------------------------------------
    def _checkpoints(self):
        kin = self.kin
        approach_time = kin.cell / kin.approach_speed
        for m, s in self.sched.items():
            yield _Step(s.start, 2, "start", m, m)
            if s.helper is None:
                yield _Step(s.approach, 3, "gate", m, m)
                yield _Step(s.approach, 4, "align", m, m)
                yield _Step(s.approach, 5, "energise", m, m)
                yield _Step(s.docked, 0, "confirm", m, m)
            else:
                h = s.helper
                h_approach = s.pickup - kin.dock_time - approach_time
                yield _Step(h_approach, 4, "align", m, m)
                yield _Step(h_approach, 4, "align-helper", h, m)
                yield _Step(h_approach, 5, "energise-helper", h, m)
                yield _Step(s.pickup, 0, "confirm-pickup", h, m)
                yield _Step(s.approach, 3, "gate", m, m)
                yield _Step(s.approach, 5, "energise", m, m)
                yield _Step(s.docked, 0, "confirm", m, m)
                yield _Step(s.release, 1, "release", h, m)

    def _goal(self, who, m):
        """The pose ``who`` aligns to for action ``m``: the module's target; a helper's end of approach
        (moved by the side-clearance shift)."""
        s = self.sched[m]
        if who == m:
            goal = self.routes[m][-1, 1:4].copy()
        else:
            r = reference(self.routes[who], s.pickup - self.kin.dock_time)
            goal = np.array([r.x, r.y, r.theta])
        return self._moved(who, goal)

    def _moved(self, who, pose):
        """``pose`` (x, y, theta) in ``who``'s current frame (unchanged outside a docking manoeuvre)."""
        f = self.frame.get(who)
        return np.asarray(pose, dtype=float) if f is None else compose(f, pose)[0]

    def _frame_of(self, m):
        """Action ``m``'s frame: planned -> measured structure, then the side clearance (see the module
        docstring).  Worked out at its first alignment, again when its gate opens."""
        if m not in self.frames:
            s, kin = self.sched[m], self.kin
            goal = self.routes[m][-1, 1:4]
            near = [k for k in self.settled if np.hypot(*(self.targets[k][:2] - goal[:2])) < FRAME_RADIUS]
            near = sorted(near or self.settled, key=id_key)
            measured = [self._settled_pose(k) for k in near]
            dth, tx, ty = fit_rigid([self.targets[k] for k in near], measured)
            frame = np.array([tx, ty, dth])
            g = compose(frame, goal)[0]
            t_align = s.approach if s.helper is None else s.pickup - kin.dock_time - kin.cell / kin.approach_speed
            st = reference(self.routes[m], t_align)
            stage = compose(frame, (st.x, st.y, st.theta))[0, :2]
            walls = [self._settled_pose(k) for k in sorted(self.settled, key=id_key)]
            axis = self._axis(m, m)
            off = side_offset(g, axis, stage, walls, self.width)
            lat = (-math.sin(g[2]), math.cos(g[2])) if axis == "y" else (math.cos(g[2]), math.sin(g[2]))
            frame[:2] += off * np.array(lat)
            self.frames[m] = frame
        return self.frames[m]

    def _frame_onto(self, m):
        """The frame that takes action ``m``'s module from where the plan stages it to where it is measured
        (a helper's approach, pickup and push are planned relative to that pose)."""
        s, kin = self.sched[m], self.kin
        st = reference(self.routes[m], s.pickup - kin.dock_time - kin.cell / kin.approach_speed)
        x, y, th = self.poses[m]
        return frame_onto((st.x, st.y, st.theta), (x, y, st.theta + math.remainder(th - st.theta, 2 * math.pi)))

    def _settled_pose(self, k):
        return _pose_of(self.settled[k])

    def _axis(self, who, m):
        return "x" if who == m and self.actions[m].face.is_side else "y"

    def _event(self, kind, who, message, level=2):
        if self.log is not None:
            self.log.event(self.fleet.time(), kind, message, module=who, level=level)

    def _reach(self, step):
        """Run a checkpoint; True when it is done (a manoeuvre it starts then holds the clock), False to
        look again next tick (a gate)."""
        kind, who, m = step.kind, step.who, step.action
        if kind == "undock":
            return self._undock(m)
        a, rec = self.actions[m], self.records[m]
        if kind == "start":
            rec.start = self.fleet.time()
            self._event("start", m, f"start: module {m} to {a.to} ({a.face.value}-{a.to_face.value})")
            return True
        if kind == "gate":
            if not self.deps[m] <= self.docked:
                return False
            self.frames.pop(m, None)  # the parent is in place now: look at the structure again
            if self.sched[m].helper is not None:
                self.frame[self.sched[m].helper] = self._frame_of(m)
            return True
        if kind in ("align", "align-helper"):
            self.frame[who] = self._frame_of(m)
            self.busy[who] = {"mode": "align", "m": m, "since": self.fleet.time(), "axis": self._axis(who, m),
                              "goal": self._goal(who, m), "ok": 0}
            return True
        if kind == "energise":
            self.fleet.set_connector(m, a.face, True)
            self.approaching[m] = m
            return True
        if kind == "energise-helper":
            self.fleet.set_connector(who, Face.TOP, True)
            self.approaching[who] = m
            self.frame[who] = self._frame_onto(m)  # the helper docks to the module where it stands
            return True
        if kind == "confirm-pickup":
            return self._confirm(who, m, connection_key(who, Face.TOP, m, a.face.opposite), "pickup")
        if kind == "confirm":
            return self._confirm(m, m, connection_key(m, a.face, a.to, a.to_face), "docked")
        if kind == "release":
            self.fleet.set_connector(who, Face.TOP, False)
            self.frame.pop(who, None)
            self._event("release", who, f"release: helper {who} lets go of module {m}")
            return True
        raise AssertionError(kind)  # pragma: no cover

    def _undock(self, key):
        """Release an initial connection (both faces); True once the world no longer holds it."""
        now = self.fleet.time()
        if self.undock_since is None:
            self.undock_since = now
            for a, fa, b, fb in self.undock:
                self.fleet.set_connector(a, fa, False)
                self.fleet.set_connector(b, fb, False)
                self._event("undock", a, f"undock: module {a} ({fa.value}) from {b} ({fb.value})")
        if key not in self.fleet.connections():
            return True
        if now - self.undock_since > CONFIRM_WAIT:
            self.failed = f"the connection {key[0]} {key[1].value} - {key[2]} {key[3].value} did not undock"
            self._event("failure", key[0], "failure: " + self.failed, level=4)
        return False

    def _confirm(self, who, m, key, what):
        if key in self.fleet.connections():
            self._connected(who, m, what)
            return True
        goal = self._goal(who, m)
        self.busy[who] = {"mode": "wait", "m": m, "since": self.fleet.time(), "key": key, "what": what,
                          "goal": goal, "sign": _lead(self._stage(who, m), goal)}
        return True

    def _stage(self, who, m):
        """Where ``who``'s approach for action ``m`` starts (x, y, theta), in its current frame: the module's
        staging point, or the helper's point one cell from the module."""
        s = self.sched[m]
        t_stage = s.pickup - self.kin.dock_time - self.kin.cell / self.kin.approach_speed if who != m \
            else s.approach
        r = reference(self.routes[who], t_stage)
        return self._moved(who, (r.x, r.y, r.theta))

    def _connected(self, who, m, what):
        rec = self.records[m]
        self.approaching.pop(who, None)
        if what == "docked":
            rec.docked, rec.outcome = self.fleet.time(), "docked"
            self.docked.add(m)
            self.structure.add(m)
            self.frame.pop(m, None)
            a = self.actions[m]
            self._event("docked", m, f"docked: module {m} to {a.to} ({a.face.value}-{a.to_face.value})")
            if self.progress is not None:
                self.progress(len(self.docked) - 1 - len(self.in_place), len(self.actions))
        else:
            self._event("pickup", who, f"pickup: helper {who} holds module {m}")

    # -- local manoeuvres while the clock is held -------------------------------------------------------
    def _local(self, who, st, pose):
        """Body velocities of a busy entity; ends its manoeuvre when done."""
        kin, now = self.kin, self.fleet.time()
        m = st["m"]
        if st["mode"] == "align":
            if self.log is not None:  # the log has the measured offsets (Fig. 12a), the law the filtered ones
                self.log.alignment(now, who, *aligned(pose, st["goal"], st["axis"])[1:], st["axis"], phase="adjust")
            pose = self._filtered(st, pose)
            done, xp, yp, thp = aligned(pose, st["goal"], st["axis"], tol_offset=0.003, tol_heading=0.02)
            st["ok"] = st["ok"] + 1 if done else 0
            off = yp if st["axis"] == "y" else xp
            if st["ok"] >= 3 or (now - st["since"] > ALIGN_TIMEOUT and abs(off) <= 0.006 and abs(thp) <= 0.05):
                # aligned (or, after the timeout, inside the 7 mm area of acceptance and a few degrees: good
                # enough)
                if who == m:
                    self.records[m].aligned = now
                self._event("aligned", who, f"aligned: {who} for module {m} (x'={xp:.4f} m, y'={yp:.4f} m, "
                                            f"theta'={thp:.4f} rad)")
                if st.get("then") == "again":
                    st.update(mode="again", since=now)
                else:
                    del self.busy[who]
                return 0.0, 0.0
            if now - st["since"] > ALIGN_TIMEOUT:
                return self._retry(who, m, "not aligned", again=st.get("then") == "again")
            v, om = adjust_clear(pose, st["goal"], st["axis"], kin.approach_speed, gains=ALIGN_GAINS)
            return clip(v, om, kin.approach_speed, kin.turn_rate)
        if st["mode"] in ("wait", "again"):
            self._log_approach(who, pose)
        if st["mode"] == "wait":
            if st["key"] in self.fleet.connections():
                self._connected(who, m, st["what"])
                del self.busy[who]
                return 0.0, 0.0
            if now - st["since"] > CONFIRM_WAIT:
                return self._retry(who, m, f"no {st['what']} connection")
            return self._approach_ref(who, st, pose, push=True)
        if st["mode"] == "back":
            ref = st["stage"]
            dist = math.hypot(pose[0] - ref[0], pose[1] - ref[1])
            if dist < 0.003 or now - st["since"] > 6.0 * self._span(st) / max(kin.cell, 1e-9):
                st.update(mode="align", since=now, ok=0, filtered=None)
                return 0.0, 0.0
            return clip(*track(pose, Reference(ref[0], ref[1], ref[2], 0.0, 0.0)), kin.approach_speed, kin.turn_rate)
        if st["mode"] == "again":
            if st["key"] in self.fleet.connections():
                self._connected(who, m, st["what"])
                del self.busy[who]
                return 0.0, 0.0
            if now - st["since"] > self._span(st) / kin.approach_speed + kin.dock_time + CONFIRM_WAIT:
                return self._retry(who, m, f"no {st['what']} connection")
            return self._approach_ref(who, st, pose)
        raise AssertionError(st["mode"])  # pragma: no cover

    @staticmethod
    def _filtered(st, pose):
        """The pose that pose adjustment steers by and tests (x, y, theta): the motion-capture samples since
        the adjustment began, low-passed with weight :data:`ALIGN_FILTER` (at 40 Hz a time constant of about
        0.1 s).

        Eq. 6 and its backing-away law turn a lateral offset of a few millimetres
        into a heading demand of up to 0.3 rad; fed raw samples with 2 mm of noise
        they chase the noise, flip between backing away and turning on the spot,
        and the heading never settles within the acceptance before the timeout.
        """
        st["filtered"] = _low_pass(st.get("filtered"), pose, ALIGN_FILTER)
        return _pose_of(st["filtered"])

    def _log_approach(self, who, pose):
        """Log ``who``'s pose in its goal frame while it approaches (Sec. 5.3.3, Fig. 12b), every control tick."""
        m = self.approaching.get(who)
        if self.log is not None and m is not None:
            axis = self._axis(who, m)
            _, xp, yp, thp = aligned(pose, self._goal(who, m), axis)
            self.log.alignment(self.fleet.time(), who, xp, yp, thp, axis, phase="approach")

    def _span(self, st) -> float:
        """Length of a manoeuvre's approach (m): from its staging point to its goal, at least one cell (the
        planner stages one to three cells out, Sec. 5.3)."""
        stage, goal = st["stage"], st["goal"]
        return max(self.kin.cell, math.hypot(goal[0] - stage[0], goal[1] - stage[1]))

    def _approach_ref(self, who, st, pose, push=False):
        """Keep pressing along the approach direction with the heading held (a slow push onto the face).

        The approach runs forwards (TOP leads) or backwards (BOTTOM leads):
        its sign is where the goal lies from the approach's start along the
        goal's heading, fixed for the manoeuvre (a noisy pose a millimetre past
        the goal must not turn the push round).  Once at its goal (which the
        motion capture puts a few millimetres off) it leans on, so that the
        faces come within the connectors' 4 mm."""
        kin = self.kin
        goal = st["goal"]
        sign = st.get("sign") or _lead(st["stage"] if st["mode"] == "again" else pose, goal)
        if st["mode"] == "again":
            start = st["stage"]
            frac = min(1.0, (self.fleet.time() - st["since"]) * kin.approach_speed / self._span(st))
            x = start[0] + frac * (goal[0] - start[0])
            y = start[1] + frac * (goal[1] - start[1])
            ref = Reference(x, y, goal[2], sign * kin.approach_speed if frac < 1 else 0.0, 0.0)
            push = push or frac >= 1
        else:
            ref = Reference(goal[0], goal[1], goal[2], 0.0, 0.0)
        v, om = track(pose, ref)
        if push:  # lean on the face: the connectors snap within 4 mm
            v = sign * max(sign * v, 0.2 * kin.approach_speed)
        return clip(v, om, kin.approach_speed, kin.turn_rate)

    def _retry(self, who, m, why, again=True):
        """Back off to the staging point and align again; then approach again (``again``, after a missed
        dock) or hand back to the plan clock (a first alignment that failed: the face is not energised yet
        and the route's approach follows)."""
        rec = self.records[m]
        rec.retries += 1
        if rec.retries > self.retries:
            rec.outcome = "failed"
            self.failed = f"action {m} -> {self.actions[m].to} failed: {why} after {self.retries} retries"
            self._event("failure", who, f"failure: module {m}: {why} after {self.retries} retries", level=4)
            self.busy.pop(who, None)
            return 0.0, 0.0
        self._event("retry", who, f"retry {rec.retries}: {who} for module {m}: {why}", level=3)
        a = self.actions[m]
        helper = who != m
        stage, goal = self._stage(who, m), self._goal(who, m)
        key = connection_key(who, Face.TOP, m, a.face.opposite) if helper else \
            connection_key(m, a.face, a.to, a.to_face)
        self.busy[who] = {"mode": "back", "m": m, "since": self.fleet.time(), "stage": stage,
                          "goal": goal, "axis": self._axis(who, m), "ok": 0, "key": key,
                          "what": "pickup" if helper else "docked", "then": "again" if again else None,
                          "sign": _lead(stage, goal)}
        return 0.0, 0.0

    # -- the loop -----------------------------------------------------------------------------------------
    def run(self) -> Outcome:
        fleet, dt = self.fleet, 1.0 / CONTROL_HZ
        ids = sorted(fleet.ids(), key=id_key)
        t_wall = wallclock.perf_counter()
        next_pose_log = next_scene_log = 0.0
        interrupted = False
        tick = pose_ticks = 0
        try:
            while True:
                now = fleet.time()
                poses = self.poses = {e: (s.x, s.y, s.theta) for e, s in fleet.mocap().items()}
                if self.log is not None and now >= next_pose_log - 1e-9:
                    # a quiet entity's pose is passed on when it changed, and every POSE_LOG_FULL-th time (the
                    # log's keep-alives); the log would skip it anyway, at a higher price
                    full, pose_ticks = pose_ticks % POSE_LOG_FULL == 0, pose_ticks + 1
                    quiet, logged = self.quiet, self._logged_pose
                    for e in ids:
                        q = poses.get(e)
                        if q is None or (not full and e in quiet and logged.get(e) == q):
                            continue
                        logged[e] = q
                        self.log.pose(now, e, *q)
                    self.log.transforms(now, poses)
                    next_pose_log = now + 1.0 / POSE_LOG_HZ
                if self.log is not None and now >= next_scene_log - 1e-9:
                    self.log.scene(now, poses, docked=set(self.structure))
                    next_scene_log = now + 1.0 / SCENE_LOG_HZ
                self._settle(poses)
                if self.failed is not None or self._finished():
                    break
                if now > self.max_time:
                    self.failed = f"the run did not finish within --max-time {self.max_time:g} s"
                    self._event("failure", None, "failure: " + self.failed, level=4)
                    break
                self._advance()
                tick += 1
                quiet, busy, approaching, frame = self.quiet, self.busy, self.approaching, self.frame
                for i, e in enumerate(ids):
                    until = quiet.get(e)
                    if until is not None:  # standing still at zero command since it came to rest: skip it
                        if (self.tau < until and (tick + i) % QUIET_RECHECK and e not in busy
                                and e not in approaching and e not in frame):
                            continue
                        del quiet[e]
                    v, om = self._command(e, poses.get(e))
                    fleet.drive(e, v, om)
                    if self.log is not None:
                        w = wheel_speeds(v, om)
                        self.log.command(now, e, v, om, w.left, w.right)
                fleet.step(dt)
        except KeyboardInterrupt:
            interrupted = True
            self.failed = "interrupted (Ctrl-C)"
            self._event("failure", None, "failure: interrupted", level=4)
        except ExecutionError as e:  # the fleet cannot go on (a module stopped answering, poses lost, ...)
            self.failed = e.message
            fleet.stop()  # the stop burst first, then the log
            self._event("failure", None, "failure: " + e.message, level=4)
        finally:
            fleet.stop()
        return self._outcome(wallclock.perf_counter() - t_wall, interrupted)

    def _settle(self, poses):
        """Average the measured poses of the structure's modules (they stand still: noise averages out)."""
        for e in self.structure:
            q = poses.get(e)
            if q is None:
                continue
            self.settled[e] = _low_pass(self.settled.get(e), q, SETTLE_RATE)

    def _finished(self) -> bool:
        done = len(self.docked) - 1 - len(self.in_place) == len(self.actions)
        return done and self.next_step >= len(self.steps) and not self.busy

    def _advance(self):
        """Move the plan clock one control period unless a checkpoint holds it."""
        if self.busy:
            return
        while self.next_step < len(self.steps) and round(self.steps[self.next_step].tau, 6) <= round(self.tau, 6):
            if not self._reach(self.steps[self.next_step]):
                return
            self.next_step += 1
            if self.busy:
                return
        target = self.tau + 1.0 / CONTROL_HZ
        if self.next_step < len(self.steps):
            target = min(target, self.steps[self.next_step].tau)
        self.tau = target

    def _command(self, e, pose):
        """``(v, omega)`` for ``e`` now; an entity that stands still where it should (docked, without a
        route, or waiting on its route within :data:`QUIET_POSITION` and :data:`QUIET_HEADING` of it) is
        commanded zero and put in ``quiet`` until its wait ends (the loop then leaves it be)."""
        if pose is None:
            return 0.0, 0.0
        if e in self.structure:
            self.quiet[e] = math.inf
            return 0.0, 0.0
        st = self.busy.get(e)
        if st is not None:
            return self._local(e, st, pose)
        if self.failed is not None:
            return 0.0, 0.0
        if e not in self.routes:
            self.quiet[e] = math.inf
            return 0.0, 0.0
        if e in self.approaching:
            self._log_approach(e, pose)
        cursor = self.cursors[e]
        ref = cursor.at(self.tau)
        if e in self.frame:
            ref.x, ref.y, ref.theta = self._moved(e, (ref.x, ref.y, ref.theta))  # v and omega unchanged
        elif (ref.v == 0.0 and ref.omega == 0.0 and e not in self.approaching
              and abs(ref.x - pose[0]) <= QUIET_POSITION and abs(ref.y - pose[1]) <= QUIET_POSITION
              and abs(math.remainder(ref.theta - pose[2], 2 * math.pi)) <= QUIET_HEADING):
            until = cursor.still_until(self.tau)
            if until > self.tau:
                self.quiet[e] = until
                return 0.0, 0.0
        v, om = track(pose, ref)
        return clip(v, om, self.kin.speed, self.kin.turn_rate)

    def _outcome(self, wall, interrupted) -> Outcome:
        held = self.fleet.connections()
        want = {connection_key(a.module, a.face, a.to, a.to_face) for a in self.actions.values()} | self.kept
        done = all(r.outcome == "docked" for r in self.records.values())
        success = self.failed is None and done and held == want
        message = self.failed or ("" if success else "the connections held at the end differ from the target's")
        docked = [r.docked for r in self.records.values() if r.docked is not None]
        return Outcome(
            success=success,
            makespan=max(docked) if done and docked else None,
            connections=[{"a": a, "face_a": fa.value, "b": b, "face_b": fb.value}
                         for a, fa, b, fb in sorted(held, key=lambda c: (id_key(c[0]), c[1].value, id_key(c[2])))],
            actions=[self.records[m] for g in self.plan.groups for m in (x.module for x in g.actions)],
            sim_time=self.fleet.time(), wall_time=wall, message=message, interrupted=interrupted,
            final_poses={e: (s.x, s.y, s.theta) for e, s in self.fleet.mocap().items()})


def execute(plan: Plan, fleet, log=None, max_time: float | None = None, retries: int = RETRIES,
            progress=None, initial=(), undock=()) -> Outcome:
    """Run a routed plan on ``fleet`` (Sec. 5.3) and report what happened.

    Parameters
    ----------
    plan : Plan
        A plan with its choreography (routes and schedule).
    fleet : Fleet
        The world: a simulation or the hardware link.
    log : RunLog, optional
        Where poses, commands, alignment and events go.
    max_time : float, optional
        Seconds of fleet time after which the run stops as failed (default:
        3 x the planned makespan + 120 s).
    retries : int
        Back-off, re-align and approach attempts per dock before it fails.
    progress : callable, optional
        ``progress(docked, total)`` after each dock.
    initial : iterable
        Connections (:func:`~smores_cli.execution.fleet.connection_key`) the world holds at the start: a
        reconfiguration's initial configuration (Sec. 6.4).  Modules without an action are in place.
    undock : iterable
        Those of ``initial`` to release first, before the plan clock starts.

    Returns
    -------
    Outcome
    """
    if max_time is None:
        chor = plan.choreography
        max_time = 3.0 * (chor.makespan if chor is not None else 0.0) + 120.0
    return _Runner(plan, fleet, log, max_time, retries, progress, initial, undock).run()
