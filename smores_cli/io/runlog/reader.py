"""The MCAP run log's reader: :func:`read_run`, what ``smores plot`` and the tests read back.

Every malformed file is one :class:`~smores_cli.core.InputError`, never a traceback.
"""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass, field

import numpy as np
from mcap.reader import make_reader

from smores_cli.core import InputError, id_key

from ..files import DEFAULT_MODULE_WIDTH
from .records import _INT_TEXT, _MAGIC, _MODULE_TOPIC, EVENTS_TOPIC, RUN_METADATA

__all__ = ["Run", "read_run"]

@dataclass(frozen=True)
class Run:
    """A run log read back by :func:`read_run`.

    Module ids are restored with their types: from the ``smores.run``
    metadata record when present, else an id that is all digits (optionally
    with a leading ``-``) becomes an int.  Per-module dicts are in id order
    (ints first).

    Attributes
    ----------
    poses : dict
        ``id -> ndarray (n, 4)``: t (s), x (m), y (m), theta (rad, wrapped to [-pi, pi]).
    commands : dict
        ``id -> ndarray (n, 5)``: t (s), v (m/s), omega (rad/s), left, right (wheel rad/s).
    alignment : dict
        ``id -> ndarray (n, 4)``: t (s), x' (m), y' (m), theta' (rad), all of a
        module's samples in one array in time order (retries are gaps in t).
    alignment_axis : dict
        ``id -> "x" | "y"``: the controlled offset of each module's alignment
        (its latest sample's axis).
    events : list of dict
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
    """

    poses: dict
    commands: dict
    alignment: dict
    alignment_axis: dict
    events: list
    attachments: dict
    metadata: dict
    topics: dict
    ids: tuple = ()
    helpers: frozenset = field(default_factory=frozenset)
    module_width: float = DEFAULT_MODULE_WIDTH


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


def _theta(q: dict) -> float:
    theta = 2.0 * math.atan2(q["z"], q["w"])
    return math.atan2(math.sin(theta), math.cos(theta))


def _decode_pose(doc) -> tuple:
    p = doc["pose"]
    return float(p["position"]["x"]), float(p["position"]["y"]), _theta(p["orientation"])


def _decode_command(doc) -> tuple:
    return float(doc["v"]), float(doc["omega"]), float(doc["left"]), float(doc["right"])


def _decode_alignment(doc) -> tuple:
    return float(doc["x"]), float(doc["y"]), float(doc["theta"]), str(doc["axis"])


_DECODERS = {"pose": _decode_pose, "cmd": _decode_command, "alignment": _decode_alignment}
_EVENT_LINE = re.compile(r"(?P<kind>[A-Za-z0-9_.\-]+): (?:module (?P<module>\S+)(?: |$))?(?P<rest>.*)", re.DOTALL)


def _decode_event(doc, t: float, ids: _Ids) -> dict:
    line = str(doc["message"])
    kind, text, detail = doc.get("kind"), doc.get("module"), doc.get("detail")
    if isinstance(kind, str) and isinstance(text, str) and isinstance(detail, str):
        message = detail
    elif isinstance(kind, str) and isinstance(text, str):
        prefix = f"{kind}: module {text}" if text else f"{kind}:"
        message = line[len(prefix):].lstrip(" ") if line.startswith(prefix) else line
    else:  # a log line from elsewhere: parse the "<kind>: module <id> ..." form back, if it is one
        match = _EVENT_LINE.fullmatch(line)
        kind, text, message = (match["kind"], match["module"] or "", match["rest"]) if match else ("", "", line)
    return {"t": t, "level": int(doc["level"]), "kind": kind, "module": ids(text) if text else None,
            "message": message}


class _Collector:
    """Accumulates decoded messages per topic, then builds the :class:`Run`."""

    def __init__(self, ids: _Ids, name: str):
        self.ids, self.name = ids, name
        self.rows = {"pose": {}, "cmd": {}, "alignment": {}}
        self.axis: dict = {}
        self.events: list = []

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        match = _MODULE_TOPIC.fullmatch(topic)
        if match is None and topic != EVENTS_TOPIC:
            return
        t = log_time / 1e9
        try:
            doc = json.loads(data)
            if match is None:
                self.events.append(_decode_event(doc, t, self.ids))
                return
            what = match[2]
            values = _DECODERS[what](doc)
        except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
            detail = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
            raise InputError(f"{topic}: message at t = {t:.3f} s is malformed ({detail})", file=self.name) from None
        module = self.ids(match[1])
        if what == "alignment":
            self.axis[module] = values[3]
            values = values[:3]
        self.rows[what].setdefault(module, []).append((t, *values))

    def _arrays(self, what: str, width: int) -> dict:
        rows = self.rows[what]
        out = {}
        for m in sorted(rows, key=id_key):
            a = np.asarray(rows[m], dtype=float).reshape(-1, width)
            out[m] = a[np.argsort(a[:, 0], kind="stable")]
        return out

    def run(self, attachments: dict, metadata: dict, topics: dict, module_width: float) -> Run:
        seen = set().union(*(r.keys() for r in self.rows.values()))
        ids = list(self.ids.order) + sorted((m for m in seen if m not in self.ids.known.values()), key=id_key)
        self.events.sort(key=lambda e: e["t"])
        return Run(poses=self._arrays("pose", 4), commands=self._arrays("cmd", 5),
                   alignment=self._arrays("alignment", 4), alignment_axis=dict(self.axis), events=self.events,
                   attachments=attachments, metadata=metadata, topics=topics, ids=tuple(ids),
                   helpers=self.ids.helpers, module_width=module_width)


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


def read_run(path) -> Run:
    """Read a run log written by :class:`RunLog` (or any MCAP with the same topics).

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
        on a smores topic is malformed.
    """
    name = str(path)
    with _open(path, name) as stream:
        _check_framing(stream, name)
        try:
            reader = make_reader(stream, validate_crcs=True)
            summary = reader.get_summary()
        except Exception as exc:  # noqa: BLE001 -- see _guarded
            raise _corrupt(name, exc) from None
        metadata = {m.name: dict(m.metadata) for m in _guarded(name, reader.iter_metadata())}
        attachments = {a.name: _attachment(a, name) for a in _guarded(name, reader.iter_attachments())}
        collector = _Collector(_Ids(metadata.get(RUN_METADATA), name), name)
        topics = {}
        if summary is not None:
            topics = {c.topic: (summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "")
                      for c in summary.channels.values()}
        # file order (chunk by chunk) is much faster than mcap's log-time merge; the collector sorts by time
        for schema, channel, message in _guarded(name, reader.iter_messages(log_time_order=False)):
            topics.setdefault(channel.topic, schema.name if schema is not None else "")
            collector.add(channel.topic, message.log_time, message.data)
    return collector.run(attachments, metadata, dict(sorted(topics.items())),
                         _module_width(metadata.get(RUN_METADATA)))
