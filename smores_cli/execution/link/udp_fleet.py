"""The hardware link: a :class:`~smores_cli.execution.fleet.Fleet` over UDP (Sec. 3).

:class:`UdpFleet` is what ``smores execute`` drives on real SMORES-EP modules
(or on ``smores emulate``, :mod:`smores_cli.execution.link.emulator`): one host socket
exchanges the datagrams of :mod:`smores_cli.execution.link.protocol` with every module and
with the motion-capture bridge.

* **Commands.**  :meth:`UdpFleet.drive` is remembered and sent as
  ``Wheel(wheel_speeds(v, omega))`` (``WHEEL_BASE``, ``WHEEL_RADIUS``) to
  every module once per :meth:`UdpFleet.step` - and again within a step
  longer than a command period (``1 / command_hz``), so a module's 250 ms
  watchdog never fires while the host is alive.  Limits are the module's
  business: nothing is clipped here.
* **Connectors.**  :meth:`UdpFleet.set_connector` sends ``Connector`` at once
  and :meth:`step` resends it (every datagram with a new sequence number,
  so the module's replay filter lets it through) every 50 ms until the
  module's ``Ack`` for any of those numbers arrives; no ``Ack`` within
  ``ack_timeout`` (or a refusing one) is an :class:`ExecutionError`.  A new
  command for the same face supersedes a pending one.
* **State and poses.**  Modules answer every command with a ``State`` (and
  report at least every 25 ms); the host subscribes to the pose stream with
  a ``Heartbeat`` to the mocap port at 5 Hz (and sends one to every module
  too, as ``docs/protocol.md`` has it).  :meth:`mocap` gives the latest
  pose per module, stamped with the host's clock (:meth:`time`) at arrival.
* **Liveness** (``docs/protocol.md``, "Liveness").  A module sends a State
  at least every :data:`REPORT_PERIOD` (25 ms) on its own clock, so a
  silence of ``s`` seconds is ``s / REPORT_PERIOD`` reports missed in a
  row.  The host measures the loss rate ``p`` of each module's datagrams
  from the gaps in their sequence numbers (the last :data:`LOSS_WINDOW`),
  and :func:`silence_limit` gives the silence after which a live module
  would have lost all its reports with a chance below :data:`FALSE_ALARM`:
  never less than ``min_silence`` (0.2 s), never more than
  ``module_timeout`` (0.35 s, so a dead module stops the fleet within
  0.5 s).  :meth:`step` raises :class:`ExecutionError` when a module has
  been silent longer, or when its last pose is older than ``mocap_timeout``
  (only once the first one has arrived); :meth:`start` waits for the first
  of each, and fails at once on a module that answered and fell silent.
* **Connections** (:meth:`connections`) join what the modules report
  (``State.connected``) with where motion capture sees them: face ``f`` of
  module ``a`` is connected to the face of another module reporting it
  connected whose centre lies within :data:`MATE_DISTANCE` (1 cm) of ``f``'s
  centre (face centres at ``w/2`` along the body axes).
* **Garbage.**  Everything received goes through one
  :class:`~smores_cli.execution.link.protocol.Inbox`: malformed, unknown, unauthenticated
  (with a key), duplicated and reordered datagrams are dropped and counted
  (:attr:`stats`), never raised.

The fleet document (``FLEET.yaml``, written by ``smores emulate`` or by
hand for the hardware)::

    modules:
      1: {host: 192.168.1.21, port: 9000}
      H0: {host: 192.168.1.40, port: 9000}
    mocap: {host: 192.168.1.2, port: 9100}

Module ids keep their YAML type (``1`` is an int, ``"1"`` a string) and
travel as ``str(id)``, so ``1`` and ``"1"`` cannot both be in one fleet.
IPv4 only.  Nothing here writes to stdout.
"""

from __future__ import annotations

import math
import select
import socket
import time as wallclock
from collections import Counter, deque
from dataclasses import dataclass, field

from smores_cli.core import Dof, ExecutionError, Face, InputError, connection_key, id_key

from ..fleet import MocapSample, wheel_speeds
from . import protocol

__all__ = [
    "FALSE_ALARM",
    "HEARTBEAT_PERIOD",
    "LOSS_WINDOW",
    "MATE_DISTANCE",
    "MAX_SILENCE",
    "MIN_SILENCE",
    "MIN_START_WAIT",
    "REPORT_PERIOD",
    "RETRY_PERIOD",
    "STOP_BURST",
    "UdpFleet",
    "measured_loss",
    "silence_limit",
]

MATE_DISTANCE = 0.01  # m: two reported-connected faces whose centres are this close are one connection
RETRY_PERIOD = 0.05  # s between retransmissions of an unacknowledged Connector
HEARTBEAT_PERIOD = 0.2  # s between Heartbeats to the mocap port (a subscription lasts 2 s)
STOP_BURST = (5, 0.01)  # Wheel(0, 0) to every module this many times, this many seconds apart
REPORT_PERIOD = 0.025  # s: a module sends a State at least this often, on its own clock (docs/protocol.md)
MIN_SILENCE = 0.2  # s: the shortest silence that counts as a dead module, however clean the link
MAX_SILENCE = 0.35  # s: the longest (module_timeout): + latency, a step and the burst, a dead module stops all in 0.5 s
FALSE_ALARM = 1e-9  # the chance, per report, that the rule takes a live module for dead (when MAX_SILENCE allows)
MIN_START_WAIT = 0.5  # s start() waits for the fleet however late it is called after start_since
LOSS_WINDOW = 256  # sequence numbers of a module's latest datagrams over which its loss rate is measured
_RESYNC = 0.25  # s: a step this far behind its schedule starts a new one instead of catching up
_RCVBUF = 1 << 20


@dataclass
class _Pending:
    """A Connector command waiting for its Ack."""

    on: bool
    first: float  # monotonic s of the first transmission
    last: float = -math.inf  # of the latest
    seqs: set = field(default_factory=set)
    refused: bool = False


def measured_loss(seqs) -> float:
    """The loss rate of a sender's datagrams from the sequence numbers that arrived (strictly increasing).

    ``k`` numbers spanning ``n = last - first + 1`` mean ``n - k`` datagrams lost out of ``n``; the estimate
    is Laplace's ``(n - k + 1) / (n + 2)``, so a short record reads as a poor link (1/2 with none, 1/3 with
    one) and a long clean one tends to 0.
    """
    k = len(seqs)
    n = seqs[-1] - seqs[0] + 1 if k else 0
    return (n - k + 1) / (n + 2)


def silence_limit(loss: float, min_silence: float = MIN_SILENCE, max_silence: float = MAX_SILENCE) -> float:
    """Seconds without a State after which a module reporting every :data:`REPORT_PERIOD` counts as dead.

    ``k`` reports in a row are all lost with chance ``loss ** k`` (losses independent); the limit is the
    least ``k`` with ``loss ** k <= FALSE_ALARM``, times :data:`REPORT_PERIOD`, within
    ``[min_silence, max_silence]``.  At 30 % loss it is ``max_silence``: 0.35 s, 14 reports, a false alarm
    chance of ``0.3 ** 14 = 5e-8`` per report.
    """
    if loss <= 0.0:
        misses = 0
    elif loss >= 1.0:
        misses = math.inf
    else:
        misses = math.ceil(math.log(FALSE_ALARM) / math.log(loss) - 1e-9)
    return min(float(max_silence), max(float(min_silence), misses * REPORT_PERIOD))


def _where(doc, path: str):
    """``(host, port)`` of one fleet document entry; :class:`InputError` naming the field if malformed."""
    if not isinstance(doc, dict):
        raise InputError("not a mapping", field=path, expected="{host: ADDRESS, port: PORT}")
    host, port = doc.get("host"), doc.get("port")
    if not isinstance(host, str) or not host:
        raise InputError(f"bad host {host!r}", field=f"{path}.host", expected="an IPv4 address or host name")
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise InputError(f"bad port {port!r}", field=f"{path}.port", expected="an integer in 1..65535")
    return host, port


def _resolve(host: str, port: int, path: str):
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
    except (OSError, IndexError, ValueError) as exc:  # ValueError: UnicodeError of a name IDNA cannot encode
        raise InputError(f"cannot resolve {host!r}: {exc}", field=f"{path}.host",
                         expected="an IPv4 address or host name") from None


class UdpFleet:
    """SMORES-EP modules and a motion-capture bridge on UDP (host side of :mod:`smores_cli.execution.link.protocol`).

    Parameters
    ----------
    fleet_doc : dict
        ``{"modules": {id: {"host", "port"}}, "mocap": {"host", "port"}}`` (FLEET.yaml).
    key : bytes, optional
        Shared key: datagrams are signed and only authenticated ones are accepted.
    module_width : float
        w, metres (face centres for :meth:`connections`).
    command_hz : float
        Rate at which Wheel commands go out at least (during :meth:`start` and within long steps), Hz.
    module_timeout : float
        The longest a module may go without a State before :meth:`step` fails, seconds; sooner on a clean
        link (:func:`silence_limit` of the module's measured loss rate).
    min_silence : float
        The shortest silence that fails a module, however clean its link, seconds.
    mocap_timeout : float
        Seconds without a pose of a module before :meth:`step` fails.
    ack_timeout : float
        Seconds a Connector command may wait for its Ack.
    start_timeout : float
        Seconds :meth:`start` waits for the first State and pose of every module.
    start_since : float, optional
        ``time.monotonic()`` from which ``start_timeout`` counts (e.g. when the command began); :meth:`start`
        then waits at least :data:`MIN_START_WAIT` all the same.  Default: from the call of :meth:`start`.
    bind : str
        Local address of the host socket (its port is ephemeral).

    Raises
    ------
    InputError
        The fleet document is malformed or names a host that does not resolve.
    """

    def __init__(self, fleet_doc: dict, key: bytes | None = None, module_width: float = 0.08,
                 command_hz: float = 40.0, module_timeout: float = MAX_SILENCE, mocap_timeout: float = 0.2,
                 ack_timeout: float = 1.0, start_timeout: float = 5.0, bind: str = "0.0.0.0",
                 min_silence: float = MIN_SILENCE, start_since: float | None = None):
        if not isinstance(fleet_doc, dict) or not isinstance(fleet_doc.get("modules"), dict) \
                or not fleet_doc["modules"]:
            raise InputError("the fleet document needs a non-empty modules mapping", field="modules",
                             expected="modules: {ID: {host: ADDRESS, port: PORT}}")
        if command_hz <= 0:
            raise ValueError(f"command_hz must be > 0, not {command_hz}")
        modules = fleet_doc["modules"]
        self._ids = sorted(modules, key=id_key)
        self._by_name = {}
        for m in self._ids:
            if not isinstance(m, (int, str)) or isinstance(m, bool):
                raise InputError(f"bad module id {m!r}", field="modules", expected="integer or string ids")
            if str(m) in self._by_name:
                raise InputError(f"module ids {self._by_name[str(m)]!r} and {m!r} are the same on the wire",
                                 field=f"modules.{m}", expected="ids distinct as strings")
            self._by_name[str(m)] = m
        self._addr = {m: _resolve(*_where(modules[m], f"modules.{m}"), f"modules.{m}") for m in self._ids}
        self._mocap_addr = _resolve(*_where(fleet_doc.get("mocap"), "mocap"), "mocap")
        self.key = key
        self.width = float(module_width)
        self.command_period = 1.0 / command_hz
        self.module_timeout = float(module_timeout)
        self.min_silence = min(float(min_silence), self.module_timeout)
        self.start_since = start_since
        self.mocap_timeout = float(mocap_timeout)
        self.ack_timeout = float(ack_timeout)
        self.start_timeout = float(start_timeout)
        self.bind = bind
        self._inbox = protocol.Inbox(set(self._by_name), key=key)
        self._dropped: Counter = Counter()  # host-side reasons on top of the inbox's
        self._seq: Counter = Counter()  # destination -> last seq sent
        self._cmd = {m: (0.0, 0.0) for m in self._ids}
        self._states: dict = {}  # id -> (State, monotonic arrival)
        self._heard = {m: deque(maxlen=LOSS_WINDOW) for m in self._ids}  # id -> latest seqs accepted from it
        self._poses: dict = {}  # id -> (x, y, theta, monotonic arrival)
        self._pending: dict = {}  # (id, Face) -> _Pending
        self._joints: dict = {}  # (id, DOF index) -> the PAN/TILT position last commanded, rad
        self._sock = None
        self._started = False
        self._t0 = wallclock.monotonic()
        self._last_end = None
        self._last_wheels = -math.inf
        self._last_heartbeat = -math.inf

    # -- Fleet --------------------------------------------------------------------------------------------
    def ids(self) -> list:
        """The fleet document's module ids, in id_key order."""
        return list(self._ids)

    def time(self) -> float:
        """Wall seconds (monotonic) since :meth:`start` finished (before that: since construction)."""
        return wallclock.monotonic() - self._t0

    def mocap(self) -> dict:
        """``id -> MocapSample``: the latest pose of every module seen, ``t`` = host time of arrival (s)."""
        return {m: MocapSample(m, t - self._t0, x, y, th) for m, (x, y, th, t) in self._poses.items()}

    def drive(self, module, v: float, omega: float) -> None:
        """Remember body velocities (m/s, rad/s) for ``module``; they go out with every step."""
        if module not in self._cmd:
            raise KeyError(module)
        v, omega = float(v), float(omega)
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"non-finite command ({v}, {omega}) for module {module}")
        self._cmd[module] = (v, omega)

    def set_connector(self, module, face: Face, on: bool) -> None:
        """Energise (``on``) or release an EP-Face: sent now, retried within :meth:`step` until acknowledged."""
        if module not in self._cmd:
            raise KeyError(module)
        face = Face(face)
        now = wallclock.monotonic()
        pending = self._pending[(module, face)] = _Pending(bool(on), now)
        if self._sock is not None:
            self._send_connector(module, face, pending, now)

    def set_joint(self, module, dof, angle: float) -> None:
        """Command a DOF's position (rad, ``protocol.Dof``): sent now and, for PAN and TILT, again with every step
        (a lost datagram is made good by the next); a wheel's (re-zeroing it) only now."""
        if module not in self._cmd:
            raise KeyError(module)
        index, angle = protocol.DOF_NAMES.index(Dof(dof).value), float(angle)
        if not math.isfinite(angle):
            raise ValueError(f"non-finite joint angle {angle} for module {module}")
        if index >= 2:
            self._joints[(module, index)] = angle
        if self._sock is not None:
            self._send(module, protocol.Dof(index, angle))

    def joint_angles(self) -> dict:
        """``id -> (left, right, pan, tilt)``: the DOF angles of every module's latest State, rad."""
        return {m: tuple(s.dofs) for m, (s, _) in self._states.items()}

    def connections(self) -> set:
        """Connections as :func:`~smores_cli.execution.fleet.connection_key`: reported faces, paired by motion capture."""
        ends = []  # (id, face, centre x, centre y)
        for m, (state, _) in self._states.items():
            pose = self._poses.get(m)
            if pose is None:
                continue
            for f in state.connected:
                a = pose[2] + f.angle
                ends.append((m, f, pose[0] + self.width / 2 * math.cos(a), pose[1] + self.width / 2 * math.sin(a)))
        out = set()
        for m, f, x, y in ends:
            best, partner = MATE_DISTANCE, None
            for o, g, xo, yo in ends:
                d = math.hypot(xo - x, yo - y)
                if o != m and d <= best:
                    best, partner = d, (o, g)
            if partner is not None:
                out.add(connection_key(m, f, *partner))
        return out

    def step(self, dt: float) -> None:
        """Send this period's commands, then receive until ``dt`` wall seconds after the previous step ended.

        Raises
        ------
        ExecutionError
            A module stopped reporting its State, motion capture lost a module, or a connector command
            was not acknowledged in time (or was refused).
        """
        if self._sock is None:
            raise ExecutionError("the UDP fleet is not started")
        now = wallclock.monotonic()
        self._send_wheels(now)
        self._chores(now)
        deadline = (self._last_end if self._last_end is not None else now) + max(0.0, float(dt))
        if now - deadline > _RESYNC:  # far behind (a stall): start a new schedule instead of racing to catch up
            deadline = now
        self._receive(deadline, resend=True)
        self._last_end = deadline
        self._check(wallclock.monotonic())

    def stop(self) -> None:
        """Stop every wheel now: ``Wheel(0, 0)`` to every module, 5 times 10 ms apart.  Never raises."""
        try:
            self._cmd = {m: (0.0, 0.0) for m in self._ids}
            if self._sock is None:
                return
            count, gap = STOP_BURST
            for i in range(count):
                for m in self._ids:
                    self._send(m, protocol.Wheel(0.0, 0.0))
                if i < count - 1:
                    wallclock.sleep(gap)
        except Exception:  # noqa: BLE001, S110 - stopping must not fail on top of whatever made us stop
            pass

    # -- life cycle ----------------------------------------------------------------------------------------
    def start(self) -> None:
        """Bind the host socket, subscribe to motion capture and wait for every module's first State and pose.

        Raises
        ------
        ExecutionError
            Not every module reported a State and was seen by motion capture within ``start_timeout`` (of
            ``start_since``), or one that did fell silent (the liveness rule of :meth:`step`).
        """
        if self._started:
            return
        if self._sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
                sock.bind((self.bind, 0))
                sock.setblocking(False)
            except OSError as exc:
                sock.close()
                raise ExecutionError(f"cannot open the host socket on {self.bind}: {exc.strerror or exc}") from None
            self._sock = sock
        now = wallclock.monotonic()
        if self.start_since is None:
            until = now + self.start_timeout
        else:
            until = max(self.start_since + self.start_timeout, now + MIN_START_WAIT)
        while True:
            now = wallclock.monotonic()
            if now - self._last_wheels >= self.command_period:
                self._send_wheels(now)
            self._chores(now)
            if all(m in self._states and m in self._poses for m in self._ids):
                break
            if now >= until:
                raise ExecutionError(self._silent_message())
            self._receive(min(until, now + self.command_period))
            self._check(wallclock.monotonic())  # a module that answered and fell silent: the fleet is not coming up
        self._t0 = self._last_end = wallclock.monotonic()
        self._started = True

    def close(self) -> None:
        """Close the host socket (after :meth:`stop`, if the modules were moving)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._started = False

    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.stop()
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.stop()
        self.close()
        return False

    # -- inspection ----------------------------------------------------------------------------------------
    @property
    def stats(self) -> dict:
        """``{"dropped": Counter(reason -> n), "accepted": n}`` of everything received."""
        return {"dropped": self._inbox.dropped + self._dropped, "accepted": self._inbox.accepted}

    def loss(self) -> dict:
        """``id -> float``: the measured loss rate of each module's datagrams (:func:`measured_loss`)."""
        return {m: measured_loss(self._heard[m]) for m in self._ids}

    def states(self) -> dict:
        """``id -> protocol.State``: the latest State of every module that reported one (battery, DOFs...)."""
        return {m: s for m, (s, _) in self._states.items()}

    # -- the link ------------------------------------------------------------------------------------------
    def _send(self, dest, body) -> None:
        """One datagram to module ``dest`` (or ``None``: the mocap port), numbered per destination."""
        if dest is None:
            name, addr = "", self._mocap_addr
        else:
            name, addr = str(dest), self._addr[dest]
        self._seq[dest] += 1
        data = protocol.encode(name, self._seq[dest], body, key=self.key)
        try:
            self._sock.sendto(data, addr)
        except OSError:  # e.g. network unreachable: the state timeouts will say which module is gone
            self._dropped["send-error"] += 1
        return self._seq[dest]

    def _send_wheels(self, now):
        for m in self._ids:
            w = wheel_speeds(*self._cmd[m])
            self._send(m, protocol.Wheel(w.left, w.right))
        for (m, index), angle in self._joints.items():
            self._send(m, protocol.Dof(index, angle))
        self._last_wheels = now

    def _send_connector(self, module, face, pending: _Pending, now):
        pending.seqs.add(self._send(module, protocol.Connector(face, pending.on)))
        pending.last = now

    def _chores(self, now):
        """Heartbeat to the mocap port when due, and connector retransmissions."""
        if now - self._last_heartbeat >= HEARTBEAT_PERIOD:
            beat = protocol.Heartbeat(now - self._t0)
            self._send(None, beat)
            for m in self._ids:
                self._send(m, beat)
            self._last_heartbeat = now
        for (m, face), p in list(self._pending.items()):
            if not p.refused and now - p.last >= RETRY_PERIOD and now - p.first <= self.ack_timeout:
                self._send_connector(m, face, p, now)

    def _receive(self, until: float, resend: bool = False):
        """Handle datagrams until monotonic ``until`` (chores meanwhile; with ``resend`` Wheels too)."""
        sock = self._sock
        while True:
            now = wallclock.monotonic()
            if now >= until:
                break
            wake = min(until, now + RETRY_PERIOD if self._pending else until, self._last_heartbeat + HEARTBEAT_PERIOD)
            if resend:
                wake = min(wake, self._last_wheels + self.command_period)
            readable, _, _ = select.select([sock], [], [], max(0.0, wake - now))
            if readable:
                self._drain()
            now = wallclock.monotonic()
            self._chores(now)
            if resend and now - self._last_wheels >= self.command_period and until - now > self.command_period / 2:
                self._send_wheels(now)
        self._drain()

    def _drain(self):
        while True:
            try:
                data, sender = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # an ICMP error surfaced on the socket: nothing to read
                return
            self._handle(data, sender, wallclock.monotonic())

    def _handle(self, data, sender, now):
        msg = self._inbox.accept(data, sender)
        if msg is None:
            return
        body = msg.body
        if isinstance(body, protocol.Mocap):
            for r in body.poses:
                m = self._by_name.get(r.module)
                if m is None:
                    self._dropped["unknown-pose"] += 1
                else:
                    self._poses[m] = (r.x, r.y, r.theta, now)
            return
        m = self._by_name.get(msg.module)
        if m is not None:
            self._heard[m].append(msg.seq)  # every datagram a module sends counts towards its loss rate
        if isinstance(body, protocol.Heartbeat):  # a module's (or the bridge's) sign of life: States say more
            pass
        elif m is None:
            self._dropped["unexpected"] += 1
        elif isinstance(body, protocol.State):
            self._states[m] = (body, now)
        elif isinstance(body, protocol.Ack):
            for (pm, face), p in list(self._pending.items()):
                if pm == m and body.kind == protocol.MsgType.CONNECTOR and body.seq in p.seqs:
                    if body.ok:
                        del self._pending[(pm, face)]
                    else:
                        p.refused = True
                    break
            else:
                self._dropped["stale-ack"] += 1
        else:
            self._dropped["unexpected"] += 1

    def _check(self, now):
        problems = []
        for (m, face), p in sorted(self._pending.items(), key=lambda i: (id_key(i[0][0]), i[0][1].value)):
            what = f"{'energise' if p.on else 'release'} its {face.value} face"
            if p.refused:
                problems.append(f"module {m} refused to {what}")
            elif now - p.first > self.ack_timeout:
                problems.append(f"module {m} did not acknowledge the command to {what} within "
                                f"{self.ack_timeout:g} s ({len(p.seqs)} tries)")
        silent = []
        for m in self._ids:
            if m not in self._states:
                continue
            silence, loss = now - self._states[m][1], measured_loss(self._heard[m])
            if silence > silence_limit(loss, self.min_silence, self.module_timeout):
                silent.append(f"module {m} stopped answering: no state report for {silence:.2f} s "
                              f"({int(silence / REPORT_PERIOD)} reports missed, {100 * loss:.0f} % of its "
                              f"datagrams lost)")
        lost = [f"motion capture lost module {m} for {now - self._poses[m][3]:.2f} s" for m in self._ids
                if m in self._poses and now - self._poses[m][3] > self.mocap_timeout]
        problems += _first_and_count(silent, "stopped answering") + _first_and_count(lost, "lost by motion capture")
        if problems:
            for key in [k for k, p in self._pending.items() if p.refused or now - p.first > self.ack_timeout]:
                del self._pending[key]  # reported once
            raise ExecutionError("; ".join(problems))

    def _silent_message(self) -> str:
        """Why :meth:`start` gave up: which modules never reported, which were never seen."""
        no_state = [str(m) for m in self._ids if m not in self._states]
        no_pose = [str(m) for m in self._ids if m not in self._poses]
        parts = []
        if no_state:
            parts.append(f"no state report from module{'s' if len(no_state) > 1 else ''} {', '.join(no_state)}")
        if no_pose:
            parts.append(f"no motion capture pose of module{'s' if len(no_pose) > 1 else ''} {', '.join(no_pose)}")
        return f"the fleet did not come up within {self.start_timeout:g} s: " + "; ".join(parts)


def _first_and_count(problems: list, what: str) -> list:
    """The first of several modules' problems in full, the others counted (a dead fleet is one line)."""
    if len(problems) <= 1:
        return problems
    return [problems[0], f"{len(problems) - 1} more module{'s' if len(problems) > 2 else ''} {what}"]
