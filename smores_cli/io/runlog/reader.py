"""The MCAP run log's reader: :func:`read_run`, what ``smores plot`` and the tests read back.

:func:`read_run` reads the summary, metadata and attachments at once and each
kind of message (poses, commands, alignment samples, events) when it is
first used, from the chunks that hold its topics only: a figure of the paths
decompresses and decodes the pose chunks and no other (the writer puts one
schema's messages in a chunk).  The chunks are picked by the summary's chunk
indexes as the mcap reader's topic filter picks them, and read one at a time
into per-module arrays: mcap's ``iter_messages(log_time_order=False)`` would
queue every chosen chunk's messages before yielding the first (the whole log
in memory) and parse each record field by field.  A log without chunk
indexes is read whole with mcap's reader.  Every malformed file is one
:class:`~smores_cli.core.InputError`, never a traceback.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
from array import array
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream

from smores_cli.core import InputError, id_key

from ..files import DEFAULT_MODULE_WIDTH
from .records import (
    _INT_TEXT,
    _MAGIC,
    _MODULE_TOPIC,
    ALIGNMENT_PHASES,
    EVENTS_TOPIC,
    RUN_METADATA,
    SMORES_EVENTS_TOPIC,
)

__all__ = ["Run", "read_run"]

KINDS = ("pose", "cmd", "alignment", "events", "joints")
"""What :func:`read_run` reads on demand, each through its own topics."""


@dataclass(frozen=True)
class Run:
    """A run log read back by :func:`read_run`.

    Module ids are restored with their types: from the ``smores.run``
    metadata record when present, else an id that is all digits (optionally
    with a leading ``-``) becomes an int.  Per-module mappings are in id order
    (ints first).  Times are seconds from the start of the run (the log's
    wall-clock times less ``start_ns``).  ``poses``, ``commands``,
    ``alignment``, ``alignment_axis`` and ``events`` are read from the file
    when first used (read-only mappings and a sequence).

    Poses and commands are as logged: on change plus a keep-alive (see
    :mod:`.records`), so a value holds, or a pose moves in a straight line,
    between two samples.

    Attributes
    ----------
    poses : mapping
        ``id -> ndarray (n, 4)``: t (s), x (m), y (m), theta (rad, wrapped to [-pi, pi]).
    commands : mapping
        ``id -> ndarray (n, 5)``: t (s), v (m/s), omega (rad/s), left, right (wheel rad/s).
    alignment : mapping
        ``id -> ndarray (n, 4)``: t (s), x' (m), y' (m), theta' (rad), all of a
        module's samples in one array in time order (retries are gaps in t).
    joints : mapping
        ``id -> ndarray (n, 9)``: t (s), the LEFT, RIGHT, PAN, TILT angles (rad) and their torques (N m), of a
        deploy phase (empty without one).
    alignment_axis : mapping
        ``id -> "x" | "y"``: the controlled offset of each module's alignment
        (its latest sample's axis).
    alignment_phase : mapping
        ``id -> ndarray (n,)`` of str, one per row of ``alignment``:
        ``"adjust"`` (pose adjustment, Sec. 5.3.2) or ``"approach"`` (Sec.
        5.3.3); ``"adjust"`` for samples of logs written before the phase
        was stored.
    events : sequence of dict
        ``{t, level, kind, module, message}`` in time order; ``module`` is None
        for run-wide events, ``message`` the detail without kind and module.
    attachments : dict
        ``name -> parsed JSON`` (``bytes`` for attachments that are not JSON).
    metadata : dict
        ``name -> dict`` of str values, including ``smores.run``.
    topics : dict
        ``topic -> schema name``.
    ids : tuple
        Every module and helper id of the run.
    helpers : frozenset
        The helper ids.
    module_width : float
        Side of a module, m.
    start_ns : int
        The run's start, ns since the Unix epoch (0 for a log that does not say).
    end : float or None
        Time of the log's last message, s (from the summary's statistics; None without them).
    """

    poses: Mapping
    commands: Mapping
    alignment: Mapping
    alignment_axis: Mapping
    events: Sequence
    attachments: dict
    metadata: dict
    topics: dict
    alignment_phase: Mapping = field(default_factory=dict)
    ids: tuple = ()
    helpers: frozenset = field(default_factory=frozenset)
    module_width: float = DEFAULT_MODULE_WIDTH
    start_ns: int = 0
    end: float | None = None
    joints: Mapping = field(default_factory=dict)


def _corrupt(name: str, exc: Exception) -> InputError:
    if isinstance(exc, (KeyError, IndexError)):
        detail = f"reference to a missing record {exc}"
    else:
        detail = str(exc).strip() or type(exc).__name__
    return InputError(f"corrupt MCAP file ({detail})", file=name, expected="a run log written by smores simulate --log")


def _guarded(name: str, iterator):
    """Iterate an mcap reader iterator, turning mcap's own errors into :class:`InputError`."""
    iterator = iter(iterator)
    while True:
        try:
            item = next(iterator)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 -- any failure inside mcap means a damaged file
            raise _corrupt(name, exc) from None
        yield item


def _open(path, name: str):
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise InputError("no such file", file=name) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a file", file=name) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=name) from None


def _check_framing(stream, name: str) -> None:
    """Leading and trailing MCAP magic: tells a non-MCAP file from a truncated one."""
    head = stream.read(len(_MAGIC))
    if head != _MAGIC:
        raise InputError("not an MCAP file", file=name, expected="an MCAP run log (smores simulate --log)")
    size = stream.seek(0, io.SEEK_END)
    stream.seek(size - len(_MAGIC) if size >= 2 * len(_MAGIC) else 0)
    if size < 2 * len(_MAGIC) or stream.read(len(_MAGIC)) != _MAGIC:
        raise InputError("truncated MCAP file: no footer (the writer did not finish)", file=name,
                         expected="a complete MCAP run log")
    stream.seek(0)


def _reader(stream, name: str):
    """An mcap reader of ``stream`` and the file's summary (None without one)."""
    _check_framing(stream, name)
    try:
        reader = make_reader(stream, validate_crcs=True)
        return reader, reader.get_summary()
    except Exception as exc:  # noqa: BLE001 -- see _guarded
        raise _corrupt(name, exc) from None


class _Ids:
    """Maps an id as written in topics back to the id the writer was given."""

    def __init__(self, record: dict | None, name: str):
        self.known: dict[str, object] = {}
        self.order: list = []
        self.helpers: frozenset = frozenset()
        if record is None:
            return
        try:
            ids = json.loads(record.get("ids", "[]"))
            helpers = json.loads(record.get("helpers", "[]"))
        except json.JSONDecodeError:
            raise InputError(f"metadata {RUN_METADATA}: ids are not a JSON list", file=name) from None
        self.order = [i for i in ids if isinstance(i, (int, str)) and not isinstance(i, bool)]
        self.known = {str(i): i for i in self.order}
        self.helpers = frozenset(self(str(h)) for h in helpers if isinstance(h, (int, str)))

    def __call__(self, text: str):
        if text in self.known:
            return self.known[text]
        if _INT_TEXT.fullmatch(text) and str(int(text)) == text:
            return int(text)
        return text


def _decode_pose(doc) -> tuple:
    """x, y and the quaternion's z and w (the heading is computed for all samples at once)."""
    p = doc["pose"]
    q = p["orientation"]
    return float(p["position"]["x"]), float(p["position"]["y"]), float(q["z"]), float(q["w"])


_POSE_TEMPLATE = re.compile(
    rb'\{"timestamp":\{"sec":[0-9]+,"nsec":[0-9]+\},"frame_id":"world","pose":\{"position":\{"x":([-0-9.e+]+),'
    rb'"y":([-0-9.e+]+),"z":[-0-9.e+]+\},"orientation":\{"x":0\.0,"y":0\.0,"z":([-0-9.e+]+),"w":([-0-9.e+]+)\}\}\}')
"""A pose exactly as :class:`RunLog` writes it, read without building the JSON document."""


def _decode_command(doc) -> tuple:
    return float(doc["v"]), float(doc["omega"]), float(doc["left"]), float(doc["right"])


_PHASE_CODE = {phase: float(i) for i, phase in enumerate(ALIGNMENT_PHASES)}


def _decode_alignment(doc) -> tuple:
    """x', y', theta', the phase's code (its index in ALIGNMENT_PHASES) and the axis."""
    return (float(doc["x"]), float(doc["y"]), float(doc["theta"]), _PHASE_CODE[doc.get("phase", "adjust")],
            str(doc["axis"]))


def _decode_joints(doc) -> tuple:
    a, q = doc["angle"], doc["torque"]
    return tuple(float(x[k]) for x in (a, q) for k in ("left", "right", "pan", "tilt"))


_DECODERS = {"pose": _decode_pose, "cmd": _decode_command, "alignment": _decode_alignment, "joints": _decode_joints}
_WIDTHS = {"pose": 5, "cmd": 5, "alignment": 5, "joints": 9}  # rows as collected: a pose's t, x, y, qz, qw
_EVENT_LINE = re.compile(r"(?P<kind>[A-Za-z0-9_.\-]+): (?:module (?P<module>\S+)(?: |$))?(?P<rest>.*)", re.DOTALL)


def _decode_line(doc, t: float, ids: _Ids) -> dict:
    """An event from a ``foxglove.Log`` line: its own fields if it has them (logs written before
    ``smores.Event``), else the ``"<kind>: module <id> ..."`` form parsed back, if it is one."""
    line = str(doc["message"])
    kind, text, detail = doc.get("kind"), doc.get("module"), doc.get("detail")
    if isinstance(kind, str) and isinstance(text, str) and isinstance(detail, str):
        message = detail
    elif isinstance(kind, str) and isinstance(text, str):
        prefix = f"{kind}: module {text}" if text else f"{kind}:"
        message = line[len(prefix):].lstrip(" ") if line.startswith(prefix) else line
    else:
        match = _EVENT_LINE.fullmatch(line)
        kind, text, message = (match["kind"], match["module"] or "", match["rest"]) if match else ("", "", line)
    return {"t": t, "level": int(doc["level"]), "kind": kind, "module": ids(text) if text else None,
            "message": message}


def _decode_event(doc, t: float, ids: _Ids) -> dict:
    """An event from a ``smores.Event``."""
    text = str(doc["module"])
    return {"t": t, "level": int(doc["level"]), "kind": str(doc["kind"]), "module": ids(text) if text else None,
            "message": str(doc["detail"])}


_FIELDS = {"pose": "poses", "cmd": "commands", "alignment": "alignment", "joints": "joints"}
"""The :class:`Run` field of each kind of module message."""
_KIND_OF = {"poses": "pose", "commands": "cmd", "alignment": "alignment", "alignment_axis": "alignment",
            "alignment_phase": "alignment", "events": "events", "joints": "joints"}
"""The kind of message each lazily read :class:`Run` field is made of."""


class _Collector:
    """Accumulates decoded messages of some kinds, streamed into per-module arrays."""

    def __init__(self, ids: _Ids, name: str, start_ns: int, kinds, event_topics=()):
        self.ids, self.name, self.start_ns = ids, name, start_ns
        self.kinds = frozenset(kinds)
        self.events: dict = {topic: [] for topic in event_topics} if "events" in self.kinds else {}
        self.rows: dict = {k: {} for k in _DECODERS if k in self.kinds}
        self.axis: dict = {}
        self.routes: dict = {}  # topic -> (kind, module, rows), "" for a topic not read

    def _route(self, topic: str) -> tuple:
        match = _MODULE_TOPIC.fullmatch(topic)
        if topic in self.events:
            route = ("events", None, self.events[topic])
        elif match is None or match[2] not in self.rows:
            route = ("", None, None)
        else:
            module = self.ids(match[1])
            rows = self.rows[match[2]].setdefault(module, array("d"))
            route = (match[2], module, rows)
        self.routes[topic] = route
        return route

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        what, module, rows = self.routes.get(topic) or self._route(topic)
        if not what:
            return
        t = (log_time - self.start_ns) / 1e9
        try:
            if what == "events":
                decode = _decode_event if topic == SMORES_EVENTS_TOPIC else _decode_line
                rows.append(decode(json.loads(data.decode()), t, self.ids))
                return
            fast = _POSE_TEMPLATE.fullmatch(data) if what == "pose" else None
            if fast is not None:
                values = (float(fast[1]), float(fast[2]), float(fast[3]), float(fast[4]))
            else:
                values = _DECODERS[what](json.loads(data.decode()))
        except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
            raise self._malformed(topic, t, exc) from None
        if what == "alignment":
            self.axis[module] = values[4]
            values = values[:4]
        rows.append(t)
        rows.extend(values)

    def _malformed(self, topic: str, t: float, exc: Exception) -> InputError:
        detail = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
        return InputError(f"{topic}: message at t = {t:.3f} s is malformed ({detail})", file=self.name)

    def _arrays(self, what: str) -> dict:
        rows = self.rows[what]
        out = {}
        for m in sorted(rows, key=id_key):
            a = np.frombuffer(rows[m], dtype=float).reshape(-1, _WIDTHS[what])
            if what == "pose":  # t, x, y, qz, qw -> t, x, y, theta in [-pi, pi]
                theta = 2.0 * np.arctan2(a[:, 3], a[:, 4])
                a = np.column_stack([a[:, :3], np.arctan2(np.sin(theta), np.cos(theta))])
            if len(a) > 1 and np.any(np.diff(a[:, 0]) < 0):
                a = a[np.argsort(a[:, 0], kind="stable")]
            out[m] = a
        return out

    def results(self) -> dict:
        """The :class:`Run` fields of the kinds read."""
        out = {_FIELDS[what]: self._arrays(what) for what in self.rows}
        if "alignment" in self.rows:  # t, x', y', theta', phase code -> the samples and their phases
            rows = out["alignment"]
            out["alignment"] = {m: a[:, :4] for m, a in rows.items()}
            out["alignment_phase"] = {m: np.asarray(ALIGNMENT_PHASES)[a[:, 4].astype(int)] for m, a in rows.items()}
            out["alignment_axis"] = dict(self.axis)
        if "events" in self.kinds:  # the structured events when the log has them, else the lines
            events = self.events.get(SMORES_EVENTS_TOPIC) or self.events.get(EVENTS_TOPIC) or []
            out["events"] = sorted(events, key=lambda e: e["t"])
        return out


def _attachment(record, name: str):
    if record.media_type == "application/json" or record.name.endswith(".json"):
        try:
            return json.loads(record.data)
        except (ValueError, UnicodeDecodeError):
            raise InputError(f"attachment {record.name!r} is not valid JSON", file=name) from None
    return bytes(record.data)


def _module_width(record: dict | None) -> float:
    try:
        width = float((record or {}).get("module_width", DEFAULT_MODULE_WIDTH))
    except ValueError:
        return DEFAULT_MODULE_WIDTH
    return width if math.isfinite(width) and width > 0 else DEFAULT_MODULE_WIDTH


def _start_ns(record: dict | None) -> int:
    """The run's start stamp of ``smores.run``; 0 for logs written before it was stored."""
    text = (record or {}).get("start_ns", "0")
    return int(text) if isinstance(text, str) and text.isdigit() else 0


_RECORD = struct.Struct("<BQ")  # opcode, length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time; then the data


def _scan(data: bytes, wanted: dict, add) -> None:
    """``add(topic, log_time, payload)`` for each message record of the ``wanted`` channels (id -> topic) in
    a chunk's decompressed records (MCAP: opcode u8, length u64, then a message's fields)."""
    pos, end, opcode_message = 0, len(data), Opcode.MESSAGE
    head, message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while pos < end:
        opcode, length = head(data, pos)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ValueError("a record runs past the end of its chunk")
        if opcode == opcode_message:
            if length < _MESSAGE.size:
                raise ValueError("a message record is too short")
            channel, _, log_time, _ = message(data, body)
            topic = wanted.get(channel)
            if topic is not None:
                add(topic, log_time, data[body + _MESSAGE.size:pos])


class _Source:
    """One run log's file: what it holds (topics, ids, start stamp), and its messages read by kind on demand."""

    def __init__(self, path, name: str, ids: _Ids, start_ns: int, summary):
        self.path = os.path.abspath(path)  # read later, perhaps from another working directory
        self.name, self.ids, self.start_ns, self.summary = name, ids, start_ns, summary
        self.topics = {}
        if summary is not None:
            self.topics = {c.topic: (summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "")
                           for c in summary.channels.values()}
        self.loaded: dict = {}  # Run field -> value
        self.kinds: set = set()  # the kinds read

    def _topics(self, kinds) -> set:
        """The topics of ``kinds``; events from the structured ``smores.Event`` channel when there is one."""
        out = set()
        if "events" in kinds:
            out.add(SMORES_EVENTS_TOPIC if SMORES_EVENTS_TOPIC in self.topics else EVENTS_TOPIC)
        for topic in self.topics:
            match = _MODULE_TOPIC.fullmatch(topic)
            if match is not None and match[2] in kinds:
                out.add(topic)
        return out

    def read(self, kinds, reader=None) -> None:
        """Read the messages of ``kinds`` (of :data:`KINDS`) in one pass: from the chunks of their topics,
        or with ``reader``, every message of the file (a file without chunk indexes; its topics collected)."""
        kinds = [k for k in kinds if k not in self.kinds]
        if not kinds:
            return
        if reader is None:
            topics = self._topics(kinds)
            collector = _Collector(self.ids, self.name, self.start_ns, kinds,
                                   topics & {SMORES_EVENTS_TOPIC, EVENTS_TOPIC})
            with _open(self.path, self.name) as stream:
                self._chunks(stream, topics, collector.add)
        else:
            collector = _Collector(self.ids, self.name, self.start_ns, kinds, (SMORES_EVENTS_TOPIC, EVENTS_TOPIC))
            for schema, channel, message in _guarded(self.name, reader.iter_messages(log_time_order=False)):
                self.topics.setdefault(channel.topic, schema.name if schema is not None else "")
                collector.add(channel.topic, message.log_time, message.data)
        self.loaded.update(collector.results())
        self.kinds.update(kinds)

    def _chunks(self, stream, topics: set, add) -> None:
        """Scan the chunks holding ``topics`` one by one, in file order (the collector sorts by time)."""
        wanted = {i: c.topic for i, c in self.summary.channels.items() if c.topic in topics}
        if not wanted:
            return
        for index in sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            offsets = index.message_index_offsets
            if offsets and not any(i in wanted for i in offsets):
                continue  # no message of these topics in this chunk
            try:
                stream.seek(index.chunk_start_offset + 1 + 8)  # past the chunk record's opcode and length
                chunk = Chunk.read(ReadDataStream(stream))
                records, size = get_chunk_data_stream(chunk, validate_crc=True)
                data = records.read(size)
                _scan(data, wanted, add)
            except InputError:
                raise
            except Exception as exc:  # noqa: BLE001 -- any failure reading a chunk means a damaged file
                raise _corrupt(self.name, exc) from None

    def get(self, key: str):
        """The :class:`Run` field ``key``, read now if it was not yet."""
        if key not in self.loaded:
            self.read([_KIND_OF[key]])
        return self.loaded[key]


class _Lazy:
    """A :class:`Run` field read from the log when first used (:meth:`_Source.get`)."""

    __slots__ = ("_key", "_source", "_value")

    def __init__(self, source: _Source, key: str):
        self._source, self._key, self._value = source, key, None

    def _get(self):
        if self._value is None:
            self._value = self._source.get(self._key)
        return self._value

    def __repr__(self) -> str:
        return repr(self._get())

    def __getitem__(self, key):
        return self._get()[key]

    def __len__(self) -> int:
        return len(self._get())


class _LazyMapping(_Lazy, Mapping):
    """A read-only ``dict`` of the run log, read on first use."""

    __slots__ = ()

    def __iter__(self):
        return iter(self._get())


class _LazySequence(_Lazy, Sequence):
    """A read-only ``list`` of the run log, read on first use."""

    __slots__ = ()

    def __eq__(self, other) -> bool:
        return list(self._get()) == list(other) if isinstance(other, Sequence) else NotImplemented

    __hash__ = None


def read_run(path) -> Run:
    """Read a run log written by :class:`RunLog` (or any MCAP with the same topics).

    The summary, metadata and attachments are read now; poses, commands,
    alignment samples and events each when first used (a log without a
    summary, which cannot be read by topic, is read whole now).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.

    Returns
    -------
    Run
        Poses, commands, alignment samples, events, attachments and metadata.

    Raises
    ------
    InputError
        The file is missing, is not MCAP, is truncated or damaged, or a message
        on a smores topic is malformed (raised where the messages are first used).
    """
    name = str(path)
    with _open(path, name) as stream:
        reader, summary = _reader(stream, name)
        metadata = {m.name: dict(m.metadata) for m in _guarded(name, reader.iter_metadata())}
        attachments = {a.name: _attachment(a, name) for a in _guarded(name, reader.iter_attachments())}
        record = metadata.get(RUN_METADATA)
        ids = _Ids(record, name)
        source = _Source(path, name, ids, _start_ns(record), summary)
        if summary is None or not summary.chunk_indexes:  # no index to read by topic: one pass now
            source.read(KINDS, reader)
    seen = {ids(m[1]) for m in map(_MODULE_TOPIC.fullmatch, source.topics) if m is not None}
    order = list(ids.order) + sorted((m for m in seen if m not in ids.known.values()), key=id_key)
    lazy = {key: _LazyMapping(source, key)
            for key in ("poses", "commands", "alignment", "alignment_axis", "alignment_phase", "joints")}
    stats = summary.statistics if summary is not None else None
    end = (stats.message_end_time - source.start_ns) / 1e9 if stats is not None and stats.message_count else None
    return Run(**lazy, events=_LazySequence(source, "events"), attachments=attachments, metadata=metadata,
               topics=dict(sorted(source.topics.items())), ids=tuple(order), helpers=ids.helpers,
               module_width=_module_width(record), start_ns=source.start_ns, end=end)
