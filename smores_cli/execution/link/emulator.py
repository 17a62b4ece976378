"""Virtual SMORES-EP modules served over UDP: what ``smores emulate`` runs.

An :class:`Emulator` puts an :class:`~smores_cli.execution.ideal_fleet.IdealFleet` (exact
differential drive, ideal EP-Face connectors) behind the module protocol of
:mod:`smores_cli.execution.link.protocol`, so the host side (:class:`smores_cli.execution.link.udp_fleet.UdpFleet`)
can be run and tested without hardware, on loopback or across a network.

What a virtual module does.  Each module listens on its own UDP socket and
accepts, through a :class:`~smores_cli.execution.link.protocol.Inbox` that knows only its
own id (so garbage, replays and, with a key, unauthenticated datagrams are
dropped and counted, never raised):

* ``Wheel(left, right)`` (rad/s): turned back into body velocities with the
  inverse of :func:`smores_cli.execution.fleet.wheel_speeds` (``WHEEL_BASE``,
  ``WHEEL_RADIUS``) and applied with ``IdealFleet.drive``; it is answered
  at once with a ``State``.  A watchdog stops the module (``drive(0, 0)``)
  when no ``Wheel`` has arrived for :data:`WATCHDOG` (0.25 s);
* ``Connector(face, on)``: ``IdealFleet.set_connector``, answered with
  ``Ack(seq, CONNECTOR, True)`` to the sender (a retry, with its own new
  sequence number, is applied again - harmless - and acknowledged again);
* ``Dof(index, position)``: stored and reported in ``State.dofs``;
* ``Heartbeat``: only tells the module where the host is (it does not feed
  the watchdog).

Every accepted command is answered with a ``State`` (a Connector after its
``Ack``); a module also sends a ``State`` at least every
:data:`STATE_PERIOD` (25 ms) on its own clock, whatever it receives (the
host's liveness rule counts missed reports, ``docs/protocol.md``), and a
``Heartbeat`` every :data:`HEARTBEAT_PERIOD` (0.2 s) to the last address it
heard from.

``State.dofs`` is ``(LEFT, RIGHT, PAN, TILT)`` (``protocol.DOF_NAMES``) in radians
(indices as in ``Dof``): the two wheel angles are the commanded wheel speeds
(after the fleet's speed limits) integrated over emulator time - the wheels
turn as commanded even when the module is held in a structure - and a
``Dof`` command on index 0 or 1 sets (re-zeroes) that wheel's angle; PAN and
TILT turn toward the last position commanded at
:data:`~smores_cli.execution.joints.JOINT_SPEED` (TILT's command clipped to
+-90 deg; 0 at the start) and report where they are
(:class:`~smores_cli.execution.joints.JointTracker`).
``State.energised``/``connected`` are the module's energised faces and the
faces in ``IdealFleet.connections()``; ``battery`` is a constant
:data:`BATTERY` volts; ``last_seq`` is the highest sequence number accepted
from the host.

Sessions (``docs/protocol.md``, "Sequence numbers and replays").  The inbox
drops a datagram whose ``seq`` is not above the highest accepted for that
module, so a host that restarts (numbering from 1 again) would be locked
out.  A module therefore forgets the host's numbers after
:data:`SESSION_IDLE` (2 s) without an accepted datagram
(``Inbox(forget_after=...)``) - a new run of the host gets through within
2 s of the old one going quiet, or sooner once its numbers pass the old
ones - and, only without a key (nothing is authenticated anyway), as soon
as a datagram comes from a new address.  With a key a replay is refused
while a host is talking to the module; one replayed after 2 s of silence is
accepted once (UDP has no sessions to tell the two apart).  The
motion-capture socket keeps one inbox per subscriber address, dropped when
its subscription lapses, so several hosts can subscribe at once.

Motion capture.  One more socket: a ``Heartbeat`` there subscribes its sender
for :data:`SUBSCRIPTION` (2 s); every subscriber gets every module's pose
(``IdealFleet.mocap()``, ``t`` in emulator seconds) at ``rate_hz`` through
:func:`~smores_cli.execution.link.protocol.mocap_datagrams`.

Time and the network.  A background thread steps the world in real time:
``IdealFleet.step`` at ``rate_hz`` on a monotonic clock, tick ``k`` due at
``t0 + k / rate_hz`` (late ticks are caught up in one step, so emulator time
never drifts from wall time).  Every datagram in or out is lost with
probability ``loss`` (a :class:`numpy.random.Generator` seeded with ``seed``)
and delivered ``latency`` seconds late (one queue ordered by due time).
Senders number datagrams per destination from 1.

Ports: with ``base_port`` 0 every socket gets an ephemeral port (tests);
otherwise module ``i`` in :func:`~smores_cli.core.model.id_key` order listens on
``base_port + i`` and motion capture on ``base_port + n``.  The fleet
document :meth:`Emulator.start` returns (and :func:`serve` writes as
FLEET.yaml) tells the host where everything is; module ids keep their YAML
type (an int id is an int key).

Nothing here writes to stdout.
"""

from __future__ import annotations

import heapq
import itertools
import json
import math
import selectors
import signal
import socket
import sys
import threading
import time as wallclock
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

from smores_cli.core import Dof, ExecutionError, Face, InputError, id_key
from smores_cli.io import write_text

from ..fleet import WHEEL_BASE, WHEEL_RADIUS
from ..ideal_fleet import IdealFleet
from . import protocol

__all__ = [
    "BATTERY",
    "HEARTBEAT_PERIOD",
    "SESSION_IDLE",
    "STATE_PERIOD",
    "SUBSCRIPTION",
    "WATCHDOG",
    "Emulator",
    "serve",
]

WATCHDOG = 0.25  # s without a Wheel command before a module stops
STATE_PERIOD = 0.025  # s: a module reports its State at least this often to the last host it heard from
SUBSCRIPTION = 2.0  # s a Heartbeat keeps its sender subscribed to the motion-capture stream
HEARTBEAT_PERIOD = 0.2  # s between a module's Heartbeats to the last host it heard from
SESSION_IDLE = 2.0  # s without an accepted datagram after which a module forgets the host's sequence numbers
BATTERY = 7.4  # V: the (constant, nominal) battery voltage a virtual module reports
_MAX_SUBSCRIBERS = 64  # motion-capture inboxes kept (per sender address)
_BURST = 256  # datagrams read from one socket per pass, so one flooded socket cannot starve the clock
_RCVBUF = 1 << 20


class _Module:
    """One virtual module's link state (the physics is the fleet's)."""

    def __init__(self, module, sock, inbox):
        self.id = module
        self.name = str(module)
        self.sock = sock
        self.inbox = inbox
        self.host = None  # (ip, port) it last heard from
        self.last_wheel = None  # monotonic s of the last Wheel, None once the watchdog has stopped it
        self.last_state = -math.inf  # monotonic s of the last State sent
        self.last_heartbeat = -math.inf  # monotonic s of the last Heartbeat sent
        self.last_seq = 0
        self.dofs = [0.0, 0.0, 0.0, 0.0]
        self.silent = False
        self.hidden = False


class Emulator:
    """Virtual SMORES-EP modules and a motion-capture stream on UDP sockets.

    Parameters
    ----------
    poses : dict
        ``id -> (x, y, theta)`` at the start (m, rad), modules and helpers.
    helpers : iterable
        Ids of helping modules (Sec. 5.3.3).
    module_width : float
        w, metres.
    bind : str
        Address every socket binds to (and that the fleet document gives the host); ``""`` is
        ``"0.0.0.0"``, every interface.
    base_port : int
        0: ephemeral ports; else module ``i`` (id_key order) on ``base_port + i``, motion capture on
        ``base_port + n``.
    loss : float
        Probability in [0, 1) that a datagram (either way) is lost.
    latency : float
        Seconds every datagram (either way) is delayed.
    seed : int
        Seed of the loss draws.
    key : bytes, optional
        Shared key: modules accept only authenticated datagrams, and sign what they send.
    rate_hz : float
        World step and motion-capture rate, Hz.
    connections : iterable
        ``(a, face_a, b, face_b)`` held at the start (a reconfiguration's initial structure, Sec. 6.4).
    """

    def __init__(self, poses: dict, helpers=(), module_width: float = 0.08, bind: str = "127.0.0.1",
                 base_port: int = 0, loss: float = 0.0, latency: float = 0.0, seed: int = 0, key: bytes | None = None,
                 rate_hz: float = 100.0, connections=()):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), not {loss}")
        if latency < 0.0:
            raise ValueError(f"latency must be >= 0 s, not {latency}")
        if rate_hz <= 0.0:
            raise ValueError(f"rate_hz must be > 0, not {rate_hz}")
        names = [str(m) for m in poses]
        if len(set(names)) != len(names):
            raise ValueError("module ids must stay distinct as strings (e.g. not both 1 and '1')")
        self.fleet = IdealFleet(poses, helpers=helpers, module_width=module_width, mocap_hz=rate_hz,
                                connections=connections)
        self.bind = bind or "0.0.0.0"  # "" is every interface to bind(); the fleet document names it so
        self.base_port = int(base_port)
        self.loss = float(loss)
        self.latency = float(latency)
        self.key = key
        self.period = 1.0 / rate_hz
        self._rng = np.random.default_rng(seed)
        self._ids = sorted(poses, key=id_key)
        self._modules: dict = {}
        self._by_sock: dict = {}
        self._mocap_sock = None
        self._mocap_inboxes: dict = {}  # (ip, port) -> Inbox, one per subscriber
        self._subscribers: dict = {}  # (ip, port) -> monotonic expiry
        self._seq: Counter = Counter()  # (socket name, destination) -> last sequence number sent
        self._queue: list = []  # (due, n, kind, ...): delayed datagrams, in and out
        self._order = itertools.count()
        self._dropped: Counter = Counter()  # emulator-side reasons (the inboxes count their own)
        self._received = 0
        self._sent = 0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._ticks = 0
        self._t0 = None
        self._doc = None
        self._state = None
        self.error = None  # an exception that ended the serving thread, if any

    # -- life cycle ----------------------------------------------------------------------------------------
    def start(self) -> dict:
        """Bind the sockets and start serving in a background thread.

        Returns
        -------
        dict
            The fleet document: ``{"modules": {id: {"host", "port"}}, "mocap": {"host", "port"}}``.

        Raises
        ------
        ExecutionError
            A socket cannot be bound (port in use, address not local).
        """
        if self._thread is not None:
            return self._doc
        n = len(self._ids)
        if self.base_port and self.base_port + n > 65535:  # module i on base + i, the motion capture on base + n
            raise InputError(f"{n} modules and the motion capture from port {self.base_port} need ports up to "
                             f"{self.base_port + n}", field="--base-port",
                             expected=f"at most {65535 - n} for {n} modules, or 0 (any free ports)")
        socks = []
        try:
            for i, m in enumerate(self._ids):
                sock = self._socket(0 if self.base_port == 0 else self.base_port + i)
                socks.append(sock)
                mod = _Module(m, sock, protocol.Inbox({str(m)}, key=self.key, forget_after=SESSION_IDLE))
                self._modules[m] = mod
                self._by_sock[sock] = mod
            self._mocap_sock = self._socket(0 if self.base_port == 0 else self.base_port + n)
            socks.append(self._mocap_sock)
        except ExecutionError:
            for s in socks:
                s.close()
            self._modules.clear()
            self._by_sock.clear()
            self._mocap_sock = None
            raise
        self._doc = {
            "modules": {m: {"host": self.bind, "port": self._modules[m].sock.getsockname()[1]} for m in self._ids},
            "mocap": {"host": self.bind, "port": self._mocap_sock.getsockname()[1]},
        }
        self._t0 = wallclock.monotonic()
        self._thread = threading.Thread(target=self._run, name="smores-emulator", daemon=True)
        self._thread.start()
        return self._doc

    def stop(self) -> dict:
        """Stop the thread, close the sockets; returns the state document.

        Returns
        -------
        dict
            ``{"poses": {id: {"x", "y", "theta"}}, "connections": [{"a", "face_a", "b", "face_b"}]}``
            (m, rad; faces as ``"TOP"``...; connections in id_key order).
        """
        if self._state is not None:
            return self._state
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for s in self._sockets():
            s.close()
        with self._lock:
            self._state = self.state()
        return self._state

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    @property
    def fleet_doc(self) -> dict | None:
        """The fleet document :meth:`start` returned (``None`` before)."""
        return self._doc

    @property
    def running(self) -> bool:
        """Whether the serving thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    # -- inspection and test hooks --------------------------------------------------------------------------
    def state(self) -> dict:
        """The state document now (see :meth:`stop`): true poses and held connections."""
        with self._lock:
            poses = self.fleet.true_poses()
            held = sorted(self.fleet.connections(), key=lambda c: (id_key(c[0]), c[1].value, id_key(c[2]),
                                                                   c[3].value))
        return {
            "poses": {m: {"x": p[0], "y": p[1], "theta": p[2]} for m, p in poses.items()},
            "connections": [{"a": a, "face_a": Face(fa).value, "b": b, "face_b": Face(fb).value}
                            for a, fa, b, fb in held],
        }

    @property
    def stats(self) -> dict:
        """``{"dropped": {reason: n}, "received": n, "sent": n}``: datagrams read from the sockets, datagrams
        written, and those dropped (simulated loss ``loss-in``/``loss-out``, the inboxes' reasons,
        ``unexpected`` message types, ``bad-value`` non-finite numbers or DOF indices out of range,
        ``error`` anything else that went wrong handling one)."""
        with self._lock:
            dropped = Counter(self._dropped)
            for mod in self._modules.values():
                dropped.update(mod.inbox.dropped)
            return {"dropped": dict(dropped), "received": self._received, "sent": self._sent}

    def time(self) -> float:
        """Emulator (world) time, seconds since :meth:`start`."""
        return self._ticks * self.period

    def silence(self, module, on: bool = True, *, answers: bool = True, mocap: bool = False) -> None:
        """Test hook: with ``answers`` ``module`` stops answering (no State, no Ack) while it still obeys
        commands; with ``mocap`` the tracker stops seeing it.  ``on=False`` undoes both."""
        with self._lock:
            if not self._modules:
                raise RuntimeError("silence() needs a started emulator")
            mod = self._modules[module]
            mod.silent = bool(on and answers)
            mod.hidden = bool(on and mocap)

    # -- the serving thread ---------------------------------------------------------------------------------
    def _socket(self, port: int) -> socket.socket:
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:  # e.g. too many open files: one socket per module
            raise ExecutionError(f"cannot open a UDP socket ({len(self._modules) + 1} so far): "
                                 f"{exc.strerror or exc}", expected="fewer modules, or a higher open-file limit "
                                 "(ulimit -n)") from None
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            s.bind((self.bind, port))
            s.setblocking(False)
        except OSError as exc:
            s.close()
            raise ExecutionError(f"cannot bind a UDP socket to {self.bind}:{port}: {exc.strerror or exc}") from None
        return s

    def _sockets(self) -> list:
        out = [mod.sock for mod in self._modules.values()]
        return out + ([self._mocap_sock] if self._mocap_sock is not None else [])

    def _run(self):
        selector = selectors.DefaultSelector()  # epoll where there is one: select() stops at descriptor 1023
        try:
            for sock in self._sockets():
                selector.register(sock, selectors.EVENT_READ)
            while not self._stop.is_set():
                now = wallclock.monotonic()
                wake = self._t0 + (self._ticks + 1) * self.period
                if self._queue:
                    wake = min(wake, self._queue[0][0])
                for key, _ in selector.select(max(0.0, min(wake - now, 0.05))):
                    self._read(key.fileobj)
                with self._lock:
                    self._flush(wallclock.monotonic())
                    now = wallclock.monotonic()
                    due = int((now - self._t0) / self.period)
                    if due > self._ticks:
                        self._tick(due, now)
        except Exception as exc:  # noqa: BLE001  # pragma: no cover - a bug, not a datagram: report it and stop serving
            self.error = exc
            print(f"smores emulate: the emulator stopped: {type(exc).__name__}: {exc}", file=sys.stderr)
        finally:
            selector.close()

    def _read(self, sock):
        for _ in range(_BURST):
            try:
                data, sender = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP error reported on the socket: nothing to read
                return
            with self._lock:
                self._received += 1
                if self.loss and self._rng.random() < self.loss:
                    self._dropped["loss-in"] += 1
                    continue
                if self.latency > 0.0:
                    heapq.heappush(self._queue, (wallclock.monotonic() + self.latency, next(self._order), "in",
                                                 sock, data, sender))
                else:
                    self._handle(sock, data, sender, wallclock.monotonic())

    def _flush(self, now):
        """Deliver the delayed datagrams that are due."""
        while self._queue and self._queue[0][0] <= now:
            _, _, kind, sock, data, addr = heapq.heappop(self._queue)
            if kind == "in":
                self._handle(sock, data, addr, now)
            else:
                self._write(sock, data, addr)

    def _emit(self, sock, data: bytes, addr):
        """Send ``data`` through the simulated network (loss, then latency)."""
        if self.loss and self._rng.random() < self.loss:
            self._dropped["loss-out"] += 1
            return
        if self.latency > 0.0:
            heapq.heappush(self._queue, (wallclock.monotonic() + self.latency, next(self._order), "out", sock, data,
                                         addr))
        else:
            self._write(sock, data, addr)

    def _write(self, sock, data, addr):
        try:
            sock.sendto(data, addr)
            self._sent += 1
        except OSError:
            self._dropped["send-error"] += 1

    def _send(self, mod: _Module, body, addr):
        if mod.silent:
            return
        seq = self._seq[(mod.name, addr)] = self._seq[(mod.name, addr)] + 1
        self._emit(mod.sock, protocol.encode(mod.name, seq, body, key=self.key), addr)

    def _handle(self, sock, data, sender, now):
        try:
            if sock is self._mocap_sock:
                self._heartbeat(data, sender, now)
                return
            mod = self._by_sock[sock]
            if self.key is None and mod.host is not None and sender != mod.host:
                mod.inbox.forget(mod.name)  # a new host: a new session (see the module docstring)
            msg = mod.inbox.accept(data, sender, now)
            if msg is None:
                return
            mod.last_seq = int(msg.seq)
            self._command(mod, msg, sender, now)
        except Exception:  # noqa: BLE001 - a datagram must never take the emulator down
            self._dropped["error"] += 1

    def _heartbeat(self, data, sender, now):
        inbox = self._mocap_inboxes.get(sender) or protocol.Inbox({""}, key=self.key)
        msg = inbox.accept(data, sender)
        self._dropped.update(inbox.dropped)
        inbox.dropped.clear()
        if msg is None:
            return
        if not isinstance(msg.body, protocol.Heartbeat):
            self._dropped["unexpected"] += 1
            return
        if sender not in self._mocap_inboxes:
            if len(self._mocap_inboxes) >= _MAX_SUBSCRIBERS:  # forget the longest-expired subscriber
                old = min(self._mocap_inboxes, key=lambda a: self._subscribers.get(a, -math.inf))
                del self._mocap_inboxes[old]
                self._subscribers.pop(old, None)
            self._mocap_inboxes[sender] = inbox
        self._subscribers[sender] = now + SUBSCRIPTION

    def _command(self, mod: _Module, msg, sender, now):
        body = msg.body
        if isinstance(body, protocol.Wheel):
            left, right = float(body.left), float(body.right)
            if not (math.isfinite(left) and math.isfinite(right)):
                self._dropped["bad-value"] += 1
                return
            mod.host = sender
            v = WHEEL_RADIUS * (left + right) / 2.0
            omega = WHEEL_RADIUS * (right - left) / WHEEL_BASE
            self.fleet.drive(mod.id, v, omega)
            mod.last_wheel = now
            self._report(mod, sender, now)
        elif isinstance(body, protocol.Connector):
            mod.host = sender
            self.fleet.set_connector(mod.id, Face(body.face), bool(body.on))
            self._send(mod, protocol.Ack(msg.seq, protocol.MsgType.CONNECTOR, True), sender)
            self._report(mod, sender, now)
        elif isinstance(body, protocol.Dof):
            index, position = int(body.index), float(body.position)
            if not (0 <= index < len(mod.dofs) and math.isfinite(position)):
                self._dropped["bad-value"] += 1
                return
            mod.host = sender
            if index < 2:  # a wheel: re-zeroed
                mod.dofs[index] = position
            else:  # PAN, TILT: turn there at the joints' speed, TILT within +-90 deg
                self.fleet.set_joint(mod.id, Dof(protocol.DOF_NAMES[index]), position)
            self._report(mod, sender, now)
        elif isinstance(body, protocol.Heartbeat):
            mod.host = sender
        else:
            self._dropped["unexpected"] += 1

    def _report(self, mod: _Module, addr, now):
        held = self.fleet.connections()
        connected = frozenset({Face(c[1]) for c in held if c[0] == mod.id} | {Face(c[3]) for c in held
                                                                               if c[2] == mod.id})
        energised = frozenset(Face(f) for e, f in self.fleet.on if e == mod.id)
        mod.dofs[2:] = self.fleet.joints.angles(mod.id)[2:]
        state = protocol.State(tuple(float(d) for d in mod.dofs), energised, connected, BATTERY, mod.last_seq)
        self._send(mod, state, addr)
        mod.last_state = now

    def _tick(self, due: int, now: float):
        """Step the world to tick ``due``, then run the watchdogs, the periodic States and motion capture."""
        dt = (due - self._ticks) * self.period
        self.fleet.step(dt)
        self._ticks = due
        for mod in self._modules.values():
            v, omega = self.fleet.cmd[mod.id]
            mod.dofs[0] += dt * (v - omega * WHEEL_BASE / 2) / WHEEL_RADIUS
            mod.dofs[1] += dt * (v + omega * WHEEL_BASE / 2) / WHEEL_RADIUS
            if mod.last_wheel is not None and now - mod.last_wheel > WATCHDOG:
                self.fleet.drive(mod.id, 0.0, 0.0)
                mod.last_wheel = None
            if mod.host is not None and now - mod.last_state > STATE_PERIOD - self.period:  # next tick: too late
                self._report(mod, mod.host, now)
            if mod.host is not None and now - mod.last_heartbeat >= HEARTBEAT_PERIOD:
                self._send(mod, protocol.Heartbeat(self.time()), mod.host)
                mod.last_heartbeat = now
        lapsed = [a for a, t in self._subscribers.items() if t <= now]
        for a in lapsed:
            del self._subscribers[a]
            self._mocap_inboxes.pop(a, None)
        if not self._subscribers:
            return
        samples = self.fleet.mocap()
        t = self.time()
        records = tuple(protocol.PoseRecord(str(m), samples[m].x, samples[m].y, samples[m].theta, t)
                        for m in self._ids if not self._modules[m].hidden)
        for addr in self._subscribers:
            seq0 = self._seq[("", addr)] + 1
            datagrams = protocol.mocap_datagrams(records, seq0, key=self.key)
            self._seq[("", addr)] += len(datagrams)
            for data in datagrams:
                self._emit(self._mocap_sock, data, addr)


def _remove_fleet_file(path, text: str | None) -> None:
    """Remove the fleet file this emulator wrote (and nobody replaced since): its fleet is no longer up."""
    if text is None:
        return
    try:
        if Path(path).read_text(encoding="utf-8") == text:
            Path(path).unlink()
    except OSError:  # gone already, or unreadable: not ours to touch
        pass


def serve(poses: dict, helpers=(), *, fleet_out, state_out=None, stop_event: threading.Event | None = None,
          **emulator_kw) -> dict:
    """Serve an :class:`Emulator` until SIGINT/SIGTERM (or ``stop_event``); what ``smores emulate`` runs.

    FLEET.yaml (``fleet_out``, the fleet document as YAML) is written atomically once every socket is bound
    and the modules are answering, so a host that waits for the file can connect at once; it is removed
    when serving stops, for whatever reason, so that no fleet file outlives its fleet.  On stop the
    state document is written to ``state_out`` (JSON, indent 2) if given.

    Parameters
    ----------
    poses : dict
        ``id -> (x, y, theta)`` (m, rad), modules and helpers.
    helpers : iterable
        Helper ids.
    fleet_out : str or path
        Where the fleet document goes.
    state_out : str or path, optional
        Where the final state document goes.
    stop_event : threading.Event, optional
        Set it to stop serving (tests; signals set it too).
    **emulator_kw
        :class:`Emulator` parameters (``bind``, ``base_port``, ``loss``, ``latency``, ``seed``, ``key``...).

    Returns
    -------
    dict
        The state document.
    """
    stop_event = stop_event if stop_event is not None else threading.Event()
    emulator = Emulator(poses, helpers, **emulator_kw)
    saved = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            saved[sig] = signal.signal(sig, lambda *_: stop_event.set())
    fleet_text = None
    try:
        doc = emulator.start()
        try:
            text = yaml.safe_dump(doc, sort_keys=False)
            _write(text, fleet_out, "--fleet-out")
            fleet_text = text
            ports = sorted(v["port"] for v in doc["modules"].values())
            print(f"smores emulate: {len(ports)} modules on {emulator.bind} ports {ports[0]}-{ports[-1]}, "
                  f"motion capture on port {doc['mocap']['port']}; fleet document in {fleet_out}; "
                  f"Ctrl-C to stop", file=sys.stderr)
            while not stop_event.wait(0.05):
                if not emulator.running:
                    raise ExecutionError(f"the emulator stopped: {emulator.error}")
        finally:
            state = emulator.stop()
    finally:
        _remove_fleet_file(fleet_out, fleet_text)
        for sig, handler in saved.items():
            signal.signal(sig, handler)
    if state_out is not None:
        _write(json.dumps(state, indent=2) + "\n", state_out, "--state-out")
    return state


def _write(text: str, path, option: str) -> None:
    """Write ``text`` to ``path`` atomically; a path that cannot be written is an :class:`InputError` naming it."""
    try:
        write_text(text, str(path))
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror or exc}", file=str(path), field=option,
                         expected="a writable file path") from None
