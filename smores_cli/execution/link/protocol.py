"""The binary UDP protocol between the host, the modules and the tracker bridge (Sec. 3).

A central computer tracks every module with motion capture (VICON, 100 Hz)
and exchanges UDP datagrams with each module at ~40 Hz: wheel speeds, DOF
positions and EP-Face commands go out, acknowledgements and state come back.
This module is the codec of those datagrams ("smores UDP protocol, version
1"), and nothing else: no sockets, no clocks.  ``docs/protocol.md`` is the
specification; the layout, little-endian::

    magic "SM" | version u8 | type u8 | flags u8 | seq u32 | id length u8 | id
    | payload length u16 | payload | [HMAC-SHA256 tag, 32 bytes] | CRC-32 u32

:func:`encode` builds a datagram and raises :class:`ValueError` /
:class:`TypeError` on anything that cannot be sent (so whatever it returns,
:func:`decode` accepts); :func:`decode` parses one and raises
:class:`BadDatagram` -- and nothing else -- for any malformed bytes.
:class:`Inbox` is the receiving end: it decodes, filters by module id and
drops replays, counting every drop by reason.

Units: radians, rad/s, metres, seconds, volts.  Faces are
:class:`smores_cli.core.geometry.Face`, on the wire by :attr:`Face.quarter`
(TOP 0, LEFT 1, BOTTOM 2, RIGHT 3).
"""

from __future__ import annotations

import collections
import enum
import functools
import hashlib
import hmac
import math
import operator
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from smores_cli.core import FACE_QUARTER, Face, InputError

__all__ = [
    "DOF_NAMES",
    "FLAG_TAG",
    "MAGIC",
    "MAX_DATAGRAM",
    "MAX_ID_BYTES",
    "N_DOFS",
    "REASONS",
    "TAG_BYTES",
    "VERSION",
    "Ack",
    "BadDatagram",
    "Connector",
    "Datagram",
    "Dof",
    "Heartbeat",
    "Inbox",
    "Mocap",
    "MsgType",
    "PoseRecord",
    "State",
    "Wheel",
    "decode",
    "encode",
    "mocap_datagrams",
    "read_key",
]

VERSION = 1
MAGIC = b"SM"
MAX_DATAGRAM = 1400  # bytes: what a sender keeps a datagram within (one Ethernet frame, no IP fragmentation)
MAX_ID_BYTES = 64  # bytes: longest module id (UTF-8)
TAG_BYTES = 32  # HMAC-SHA256
FLAG_TAG = 0x01  # flags bit 0: an HMAC tag follows the payload; bits 1-7 reserved (sent 0, ignored)
N_DOFS = 4
DOF_NAMES = ("LEFT", "RIGHT", "PAN", "TILT")
"""The four DOFs of a SMORES-EP module by :class:`Dof` index / :attr:`State.dofs` position."""

REASONS = ("length", "magic", "version", "crc", "type", "module", "auth", "replay", "payload")
"""Every :attr:`BadDatagram.reason`, in the order a receiver checks them."""


class MsgType(enum.IntEnum):
    """The ``type`` byte of a datagram."""

    WHEEL = 1
    DOF = 2
    CONNECTOR = 3
    ACK = 4
    STATE = 5
    HEARTBEAT = 6
    MOCAP = 7


# -- messages ------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Wheel:
    """Host -> module, 40 Hz: speeds of the LEFT and RIGHT wheel DOFs (rad/s), held until the next one."""

    left: float
    right: float


@dataclass(frozen=True)
class Dof:
    """Host -> module: position command (rad) of DOF ``index`` (0..3, see :data:`DOF_NAMES`)."""

    index: int
    position: float


@dataclass(frozen=True)
class Connector:
    """Host -> module, acknowledged: energise (``on``) or release EP-Face ``face``."""

    face: Face
    on: bool

    def __post_init__(self):
        object.__setattr__(self, "face", Face(self.face))


@dataclass(frozen=True)
class Ack:
    """Module -> host: datagram ``seq`` of type ``kind`` was received and carried out (``ok``) or refused."""

    seq: int
    kind: MsgType
    ok: bool

    def __post_init__(self):
        object.__setattr__(self, "kind", MsgType(self.kind))


@dataclass(frozen=True)
class State:
    """Module -> host: what a module reports after each command and at least every 25 ms (its own clock).

    Attributes
    ----------
    dofs : tuple of 4 float
        DOF positions (rad), in :data:`DOF_NAMES` order.
    energised, connected : frozenset of Face
        EP-Faces switched on, and faces mated to another module.
    battery : float
        Battery voltage (V).
    last_seq : int
        The highest host ``seq`` the module has accepted (0: none yet).
    """

    dofs: tuple
    energised: frozenset
    connected: frozenset
    battery: float
    last_seq: int

    def __post_init__(self):
        object.__setattr__(self, "dofs", tuple(self.dofs))
        object.__setattr__(self, "energised", frozenset(Face(f) for f in self.energised))
        object.__setattr__(self, "connected", frozenset(Face(f) for f in self.connected))


@dataclass(frozen=True)
class Heartbeat:
    """Either way, 5 Hz: sender's clock ``time`` (s).  Sent to the mocap port, it subscribes to the pose stream."""

    time: float


@dataclass(frozen=True)
class PoseRecord:
    """One tracked pose: ``module`` at ``(x, y, theta)`` (m, m, rad) in the world frame at time ``t`` (s)."""

    module: str
    x: float
    y: float
    theta: float
    t: float


@dataclass(frozen=True)
class Mocap:
    """Tracker bridge -> host, 100 Hz: a tuple of :class:`PoseRecord` (split with :func:`mocap_datagrams`)."""

    poses: tuple

    def __post_init__(self):
        object.__setattr__(self, "poses", tuple(self.poses))


@dataclass(frozen=True)
class Datagram:
    """A decoded datagram: the module end of the link (``""`` for mocap), the sender's ``seq`` and the message."""

    module: str
    seq: int
    body: object


class BadDatagram(Exception):
    """A datagram a receiver drops; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


# -- wire layout ---------------------------------------------------------------------------------------------------

_HEAD = struct.Struct("<2sBBBIB")  # magic, version, type, flags, seq, id length
_LEN = struct.Struct("<H")
_CRC = struct.Struct("<I")
_MIN = _HEAD.size + _LEN.size + _CRC.size  # 16: empty id, empty payload, no tag
_U32 = 0xFFFFFFFF

_WHEEL = struct.Struct("<2f")
_DOF = struct.Struct("<Bf")
_CONNECTOR = struct.Struct("<BB")
_ACK = struct.Struct("<IBB")
_STATE = struct.Struct("<4fBBfI")
_HEARTBEAT = struct.Struct("<d")
_COUNT = struct.Struct("<H")
_POSE = struct.Struct("<4d")

_FACE_OF = {q: f for f, q in FACE_QUARTER.items()}
_MASK_FACES = tuple(frozenset(_FACE_OF[q] for q in range(4) if m >> q & 1) for m in range(16))
_TYPES = {int(t): t for t in MsgType}
_EMPTY_ID = (MsgType.MOCAP, MsgType.HEARTBEAT)  # the only types whose module field may be ""


def _check_key(key):
    if key is not None and (not isinstance(key, (bytes, bytearray)) or not key):
        raise ValueError("key must be None or non-empty bytes")


def _finite(*values) -> bool:
    return all(map(math.isfinite, values))


def _mask(faces) -> int:
    return sum(1 << f.quarter for f in faces)


@functools.lru_cache(maxsize=4096)  # a fleet's few ids, encoded at 40 Hz each
def _id_bytes(text, what: str, allow_empty: bool) -> bytes:
    if not isinstance(text, str):
        raise TypeError(f"{what} must be str, not {type(text).__name__}")
    raw = text.encode("utf-8")
    if len(raw) > MAX_ID_BYTES or (not raw and not allow_empty):
        raise ValueError(f"{what} {text!r} must be {'0' if allow_empty else '1'}..{MAX_ID_BYTES} bytes of UTF-8")
    return raw


def _pack(s: struct.Struct, *values) -> bytes:
    try:
        return s.pack(*values)
    except (struct.error, OverflowError) as e:  # out of range for the field (u8/u32, f32 overflow)
        raise ValueError(f"cannot encode {values}: {e}") from None


def _floats(*values) -> tuple:
    out = tuple(float(v) for v in values)
    if not _finite(*out):
        raise ValueError(f"non-finite value in {out}")
    return out


def _enc_wheel(b: Wheel) -> bytes:
    return _pack(_WHEEL, *_floats(b.left, b.right))


def _enc_dof(b: Dof) -> bytes:
    index = operator.index(b.index)
    if not 0 <= index < N_DOFS:
        raise ValueError(f"DOF index {b.index} not in 0..{N_DOFS - 1}")
    return _pack(_DOF, index, *_floats(b.position))


def _enc_connector(b: Connector) -> bytes:
    return _CONNECTOR.pack(b.face.quarter, 1 if b.on else 0)


def _enc_ack(b: Ack) -> bytes:
    return _pack(_ACK, int(b.seq), int(b.kind), 1 if b.ok else 0)


def _enc_state(b: State) -> bytes:
    if len(b.dofs) != N_DOFS:
        raise ValueError(f"State.dofs needs {N_DOFS} values, got {len(b.dofs)}")
    return _pack(_STATE, *_floats(*b.dofs), _mask(b.energised), _mask(b.connected), *_floats(b.battery),
                 int(b.last_seq))


def _enc_heartbeat(b: Heartbeat) -> bytes:
    return _HEARTBEAT.pack(*_floats(b.time))


def _enc_pose(r: PoseRecord) -> bytes:
    if not isinstance(r, PoseRecord):
        raise TypeError(f"Mocap.poses holds PoseRecord, not {type(r).__name__}")
    raw = _id_bytes(r.module, "PoseRecord.module", allow_empty=False)
    return bytes((len(raw),)) + raw + _POSE.pack(*_floats(r.x, r.y, r.theta, r.t))


def _enc_mocap(b: Mocap) -> bytes:
    if len(b.poses) > 0xFFFF:
        raise ValueError(f"{len(b.poses)} poses in one Mocap (at most 65535; use mocap_datagrams)")
    return _COUNT.pack(len(b.poses)) + b"".join(_enc_pose(r) for r in b.poses)


_ENCODERS = {Wheel: (MsgType.WHEEL, _enc_wheel), Dof: (MsgType.DOF, _enc_dof),
             Connector: (MsgType.CONNECTOR, _enc_connector), Ack: (MsgType.ACK, _enc_ack),
             State: (MsgType.STATE, _enc_state), Heartbeat: (MsgType.HEARTBEAT, _enc_heartbeat),
             Mocap: (MsgType.MOCAP, _enc_mocap)}


def encode(module: str, seq: int, body, key: bytes | None = None) -> bytes:
    """One datagram carrying ``body``.

    Parameters
    ----------
    module : str
        The module end of the link: the destination of a host command, the
        sender of a module's reply; ``""`` for :class:`Mocap` (and allowed for
        a :class:`Heartbeat` to the mocap port).  At most 64 bytes of UTF-8.
    seq : int
        The sender's sequence number for this destination (1, 2, 3, ...; u32).
    body : Wheel, Dof, Connector, Ack, State, Heartbeat or Mocap
        The message.
    key : bytes, optional
        Shared secret; when given an HMAC-SHA256 tag is appended.

    Returns
    -------
    bytes
        The datagram, which :func:`decode` accepts.

    Raises
    ------
    TypeError
        ``body`` is not a message, or ids are not strings.
    ValueError
        A value does not fit the wire: non-finite or f32-overflowing float,
        out-of-range integer or DOF index, bad id, wrong number of DOFs.
    """
    _check_key(key)
    try:
        kind, enc = _ENCODERS[type(body)]
    except KeyError:
        raise TypeError(f"not a protocol message: {type(body).__name__}") from None
    mid = _id_bytes(module, "module id", allow_empty=kind in _EMPTY_ID)
    if kind is MsgType.MOCAP and mid:
        raise ValueError(f"a Mocap datagram's module field is \"\", not {module!r}")
    if not isinstance(seq, int) or not 0 <= seq <= _U32:
        raise ValueError(f"seq {seq!r} is not a u32")
    payload = enc(body)
    if len(payload) > 0xFFFF:
        raise ValueError(f"payload of {len(payload)} bytes (at most 65535)")
    head = b"".join((_HEAD.pack(MAGIC, VERSION, kind, FLAG_TAG if key else 0, seq, len(mid)), mid,
                     _LEN.pack(len(payload)), payload))
    if key:
        head += hmac.digest(key, head, hashlib.sha256)
    return head + _CRC.pack(zlib.crc32(head))


# -- decoding ------------------------------------------------------------------------------------------------------

def _dec_wheel(p: bytes) -> Wheel:
    if len(p) != _WHEEL.size:
        raise BadDatagram("payload", f"Wheel payload is {_WHEEL.size} bytes, got {len(p)}")
    left, right = _WHEEL.unpack(p)
    if not _finite(left, right):
        raise BadDatagram("payload", "non-finite wheel speed")
    return Wheel(left, right)


def _dec_dof(p: bytes) -> Dof:
    if len(p) != _DOF.size:
        raise BadDatagram("payload", f"Dof payload is {_DOF.size} bytes, got {len(p)}")
    index, position = _DOF.unpack(p)
    if index >= N_DOFS or not math.isfinite(position):
        raise BadDatagram("payload", f"bad DOF command {index}, {position}")
    return Dof(index, position)


def _dec_connector(p: bytes) -> Connector:
    if len(p) != _CONNECTOR.size:
        raise BadDatagram("payload", f"Connector payload is {_CONNECTOR.size} bytes, got {len(p)}")
    face, on = _CONNECTOR.unpack(p)
    if face not in _FACE_OF or on > 1:
        raise BadDatagram("payload", f"bad connector command face {face}, on {on}")
    return Connector(_FACE_OF[face], bool(on))


def _dec_ack(p: bytes) -> Ack:
    if len(p) != _ACK.size:
        raise BadDatagram("payload", f"Ack payload is {_ACK.size} bytes, got {len(p)}")
    seq, kind, ok = _ACK.unpack(p)
    if kind not in _TYPES or ok > 1:
        raise BadDatagram("payload", f"bad Ack type {kind}, ok {ok}")
    return Ack(seq, _TYPES[kind], bool(ok))


def _dec_state(p: bytes) -> State:
    if len(p) != _STATE.size:
        raise BadDatagram("payload", f"State payload is {_STATE.size} bytes, got {len(p)}")
    a, b, c, d, energised, connected, battery, last_seq = _STATE.unpack(p)
    if not _finite(a, b, c, d, battery) or (energised | connected) > 0x0F:
        raise BadDatagram("payload", "non-finite value or bad face mask in State")
    state = object.__new__(State)  # the fields are already what __post_init__ makes of them (hot path)
    for name, value in (("dofs", (a, b, c, d)), ("energised", _MASK_FACES[energised]),
                        ("connected", _MASK_FACES[connected]), ("battery", battery), ("last_seq", last_seq)):
        object.__setattr__(state, name, value)
    return state


def _dec_heartbeat(p: bytes) -> Heartbeat:
    if len(p) != _HEARTBEAT.size:
        raise BadDatagram("payload", f"Heartbeat payload is {_HEARTBEAT.size} bytes, got {len(p)}")
    (t,) = _HEARTBEAT.unpack(p)
    if not math.isfinite(t):
        raise BadDatagram("payload", "non-finite heartbeat time")
    return Heartbeat(t)


def _dec_mocap(p: bytes) -> Mocap:
    n = len(p)
    if n < _COUNT.size:
        raise BadDatagram("payload", "Mocap payload shorter than its count")
    (count,) = _COUNT.unpack_from(p)
    pos, poses = _COUNT.size, []
    for _ in range(count):
        if pos >= n:
            raise BadDatagram("payload", f"Mocap payload ends before record {len(poses)} of {count}")
        k = p[pos]
        end = pos + 1 + k + _POSE.size
        if not 1 <= k <= MAX_ID_BYTES or end > n:
            raise BadDatagram("payload", f"bad Mocap record {len(poses)}")
        try:
            name = p[pos + 1:pos + 1 + k].decode("utf-8")
        except UnicodeDecodeError:
            raise BadDatagram("payload", f"Mocap record {len(poses)} id is not UTF-8") from None
        x, y, theta, t = _POSE.unpack_from(p, pos + 1 + k)
        if not _finite(x, y, theta, t):
            raise BadDatagram("payload", f"non-finite pose in Mocap record {len(poses)}")
        poses.append(PoseRecord(name, x, y, theta, t))
        pos = end
    if pos != n:
        raise BadDatagram("payload", f"{n - pos} bytes after the last Mocap record")
    return Mocap(tuple(poses))


_DECODERS = {MsgType.WHEEL: _dec_wheel, MsgType.DOF: _dec_dof, MsgType.CONNECTOR: _dec_connector,
             MsgType.ACK: _dec_ack, MsgType.STATE: _dec_state, MsgType.HEARTBEAT: _dec_heartbeat,
             MsgType.MOCAP: _dec_mocap}


def decode(data: bytes, key: bytes | None = None) -> Datagram:
    """Parse one datagram.

    Checks, in order: length, magic, version, CRC, authentication (only
    with a ``key``), type, module id, payload.

    Parameters
    ----------
    data : bytes-like
        The datagram as received.
    key : bytes, optional
        Shared secret: the datagram must carry a valid HMAC-SHA256 tag.
        Without a key a tag, if present, is skipped unchecked.

    Returns
    -------
    Datagram

    Raises
    ------
    BadDatagram
        For any malformed datagram, and nothing else for any bytes;
        ``reason`` names the first check that failed (see :data:`REASONS`,
        never ``"replay"``, which is :class:`Inbox`'s).
    """
    _check_key(key)
    if not isinstance(data, bytes):
        data = memoryview(data).tobytes()
    n = len(data)
    if n < _MIN:
        raise BadDatagram("length", f"{n} bytes, shorter than the smallest datagram ({_MIN})")
    magic, version, kind, flags, seq, idlen = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise BadDatagram("magic", f"starts with {magic!r}")
    if version != VERSION:
        raise BadDatagram("version", f"version {version}, this receiver speaks {VERSION}")
    tagged = flags & FLAG_TAG
    at = _HEAD.size + idlen  # payload length field
    if n < at + _LEN.size + _CRC.size:
        raise BadDatagram("length", f"{n} bytes, too short for a {idlen}-byte id")
    (plen,) = _LEN.unpack_from(data, at)
    end = at + _LEN.size + plen  # end of payload
    if n != end + (TAG_BYTES if tagged else 0) + _CRC.size:
        raise BadDatagram("length", f"{n} bytes, the header says {end + (TAG_BYTES if tagged else 0) + _CRC.size}")
    if zlib.crc32(memoryview(data)[:-_CRC.size]) != _CRC.unpack_from(data, n - _CRC.size)[0]:
        raise BadDatagram("crc", "checksum mismatch")
    if key is not None:
        if not tagged:
            raise BadDatagram("auth", "no HMAC tag")
        if not hmac.compare_digest(hmac.digest(key, memoryview(data)[:end], hashlib.sha256),
                                   data[end:end + TAG_BYTES]):
            raise BadDatagram("auth", "wrong HMAC tag")
    mtype = _TYPES.get(kind)
    if mtype is None:
        raise BadDatagram("type", f"unknown type {kind}")
    if idlen > MAX_ID_BYTES:
        raise BadDatagram("module", f"module id of {idlen} bytes (at most {MAX_ID_BYTES})")
    try:
        module = data[_HEAD.size:at].decode("utf-8")
    except UnicodeDecodeError:
        raise BadDatagram("module", "module id is not UTF-8") from None
    if (module != "") if mtype is MsgType.MOCAP else (module == "" and mtype not in _EMPTY_ID):
        raise BadDatagram("module", f"module id {module!r} for a {mtype.name} datagram")
    try:
        body = _DECODERS[mtype](data[at + _LEN.size:end])
    except BadDatagram:
        raise
    except Exception as e:  # noqa: BLE001  # pragma: no cover - defensive: every decoder checks its input
        raise BadDatagram("payload", repr(e)) from None
    return Datagram(module, seq, body)


# -- helpers -------------------------------------------------------------------------------------------------------

def mocap_datagrams(records, seq0: int, key: bytes | None = None, max_size: int = MAX_DATAGRAM) -> list[bytes]:
    """Pose records as Mocap datagrams of at most ``max_size`` bytes each.

    Parameters
    ----------
    records : iterable of PoseRecord
        The poses, kept in order across the datagrams.
    seq0 : int
        ``seq`` of the first datagram; the others follow 1 by 1, so the next
        free number is ``seq0 + len(result)``.
    key : bytes, optional
        Shared secret, as for :func:`encode`.
    max_size : int
        Largest datagram, bytes (default :data:`MAX_DATAGRAM`, 1400).

    Returns
    -------
    list of bytes
        At least one datagram (with no poses when ``records`` is empty: the
        stream stays alive while the tracker sees nothing), module field ``""``.
    """
    _check_key(key)
    overhead = _MIN + _COUNT.size + (TAG_BYTES if key else 0)
    biggest = 1 + MAX_ID_BYTES + _POSE.size
    if max_size < overhead + biggest:
        raise ValueError(f"max_size {max_size} cannot hold one record (needs {overhead + biggest})")
    groups, group, size = [], [], overhead
    for r in records:
        if not isinstance(r, PoseRecord):
            raise TypeError(f"records hold PoseRecord, not {type(r).__name__}")
        rsize = 1 + len(r.module.encode("utf-8")) + _POSE.size
        if group and (size + rsize > max_size or len(group) == 0xFFFF):
            groups.append(group)
            group, size = [], overhead
        group.append(r)
        size += rsize
    groups.append(group)
    return [encode("", seq0 + i, Mocap(tuple(g)), key) for i, g in enumerate(groups)]


class Inbox:
    """The receiving end of a socket: decode, filter by module, drop replays, count drops.

    Parameters
    ----------
    modules : set of str, optional
        Module ids accepted (``None``: any); mocap datagrams (module ``""``)
        are always accepted.
    key : bytes, optional
        Shared secret: only datagrams with a valid tag are accepted.
    forget_after : float, optional
        Seconds (on the clock passed as :meth:`accept`'s ``now``) after the
        last datagram accepted for a module field when its ``seq`` is
        forgotten, so a sender that restarted at 1 gets through again
        (``None``: never).

    Attributes
    ----------
    dropped : collections.Counter
        ``reason -> number of datagrams dropped`` (see :data:`REASONS`).
    accepted : int
        Number of datagrams accepted.
    senders : dict
        ``module -> sender`` of the last datagram accepted for that module
        field (whatever ``sender`` :meth:`accept` was given, e.g. an address).

    Notes
    -----
    Replay protection keeps, per module field, the highest ``seq`` accepted;
    a datagram at or below it is dropped as ``"replay"`` (so are duplicates
    and datagrams overtaken by newer ones).  A sender that restarts at 1 is
    therefore dropped until the receiver forgets it: :meth:`forget`, or
    ``forget_after`` seconds without an accepted datagram from it.
    """

    def __init__(self, modules=None, key: bytes | None = None, *, forget_after: float | None = None):
        _check_key(key)
        self.modules = None if modules is None else frozenset(modules)
        self.key = key
        self.forget_after = forget_after
        self.dropped = collections.Counter()
        self.accepted = 0
        self.senders = {}
        self._last = {}
        self._when = {}

    def accept(self, data: bytes, sender=None, now: float | None = None) -> Datagram | None:
        """The datagram in ``data``, or ``None`` when it is dropped (counted in :attr:`dropped`).

        ``sender`` (e.g. the source address) is recorded in :attr:`senders`;
        ``now`` (s, any monotonic clock) is needed only for ``forget_after``.
        """
        try:
            d = decode(data, self.key)
        except BadDatagram as e:
            self.dropped[e.reason] += 1
            return None
        if d.module and self.modules is not None and d.module not in self.modules:
            self.dropped["module"] += 1
            return None
        if d.seq <= self._last.get(d.module, 0) and not (
                self.forget_after is not None and now is not None and d.module in self._when
                and now - self._when[d.module] > self.forget_after):
            self.dropped["replay"] += 1
            return None
        self._last[d.module] = d.seq
        if now is not None:
            self._when[d.module] = now
        self.senders[d.module] = sender
        self.accepted += 1
        return d

    def last_seq(self, module: str) -> int:
        """The highest ``seq`` accepted for ``module`` (0: none yet)."""
        return self._last.get(module, 0)

    def forget(self, module: str | None = None) -> None:
        """Forget the highest ``seq`` of ``module`` (of every module when ``None``), e.g. after it restarted."""
        if module is None:
            self._last.clear()
            self._when.clear()
        else:
            self._last.pop(module, None)
            self._when.pop(module, None)


def read_key(path) -> bytes:
    """The shared key in file ``path``: its raw bytes, surrounding whitespace stripped.

    Raises
    ------
    InputError
        The file is missing, unreadable or (after stripping) empty.
    """
    try:
        key = Path(path).read_bytes().strip()
    except OSError as e:
        raise InputError(f"cannot read the key file: {e.strerror or e}", file=str(path),
                         expected="a file holding the shared key") from None
    if not key:
        raise InputError("the key file is empty", file=str(path), expected="a file holding the shared key")
    return key
