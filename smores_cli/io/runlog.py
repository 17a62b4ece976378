"""MCAP run logs: what ``smores simulate --log`` records, and the reader ``smores plot`` uses.

A run log is an `MCAP <https://mcap.dev>`_ file with JSON messages (message
encoding ``"json"``) described by JSON Schemas (schema encoding
``"jsonschema"``), so Foxglove opens it as is.  Times are seconds from the
start of the run; MCAP log and publish times are those seconds in
nanoseconds.  Units are metres, radians, seconds.

Topics
------
``/modules/<id>/pose``
    ``foxglove.PoseInFrame``: the module's pose in ``world``; z is half the
    module width (the cube's centre), orientation the heading about z.
``/tf``
    ``foxglove.FrameTransforms``: ``world -> module_<id>`` for every module.
``/scene``
    ``foxglove.SceneUpdate``: one cube entity ``module_<id>`` per module,
    coloured by role (free module, docked module, helper), with its id as a
    label.
``/events``
    ``foxglove.Log``: human-readable ``"<kind>: module <id> <message>"``, plus
    three extra string fields ``kind``, ``module`` and ``detail`` (Foxglove's
    ``Log`` schema does not forbid extra properties) so the reader gets them
    back exactly.
``/modules/<id>/cmd``
    ``smores.ModuleCommand`` (``schemas/smores.ModuleCommand.schema.json``).
``/modules/<id>/alignment``
    ``smores.Alignment`` (``schemas/smores.Alignment.schema.json``).

Attachments (``application/json``) hold documents such as ``plan.json`` and
``report.json``; the metadata record ``smores.run`` holds the module ids with
their types (a JSON list), the helper ids and the module width, so the reader
restores ids exactly (``3`` and ``"H0"``).

The schemas of the ``foxglove.*`` topics are smores' own copies, written
here as Python dicts (``FOXGLOVE_SCHEMAS``): the subset of Foxglove's schemas
that smores emits, with the same field names, types and titles.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from .. import __version__
from ..errors import InputError
from ..model import id_key
from .files import DEFAULT_MODULE_WIDTH
from .schemas import schema as smores_schema

__all__ = ["RunLog", "Run", "read_run", "FOXGLOVE_SCHEMAS", "SMORES_SCHEMAS", "RUN_METADATA", "pose_topic",
           "command_topic", "alignment_topic", "EVENTS_TOPIC", "TF_TOPIC", "SCENE_TOPIC"]

EVENTS_TOPIC = "/events"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
RUN_METADATA = "smores.run"
"""Name of the metadata record describing the run (ids and their types, helpers, module width)."""

WORLD = "world"
_NS = 1_000_000_000
_MAGIC = b"\x89MCAP0\r\n"
_ID_TEXT = re.compile(r"[A-Za-z0-9_.\-]+")
_INT_TEXT = re.compile(r"-?[0-9]+")
_KIND_TEXT = re.compile(r"[A-Za-z0-9_.\-]+")
_MODULE_TOPIC = re.compile(r"/modules/([^/]+)/(pose|cmd|alignment)")

# Scene colours (r, g, b, a): paper's Fig. 17 draws helpers blue.
_FREE_COLOR = {"r": 0.96, "g": 0.62, "b": 0.16, "a": 1.0}
_DOCKED_COLOR = {"r": 0.24, "g": 0.70, "b": 0.33, "a": 1.0}
_HELPER_COLOR = {"r": 0.20, "g": 0.44, "b": 0.86, "a": 1.0}
_LABEL_COLOR = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}


# --------------------------------------------------------------------------- schemas

def _time(title: str = "time") -> dict:
    return {"type": "object", "title": title,
            "properties": {"sec": {"type": "integer", **({"minimum": 0} if title == "time" else {})},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _object(title: str, props: dict, required=None) -> dict:
    return {"title": title, "type": "object", "properties": props, "required": list(required or props)}


def _numbers(title: str, names: str) -> dict:
    return _object(title, {n: {"type": "number"} for n in names})


_VECTOR3 = _numbers("foxglove.Vector3", "xyz")
_QUATERNION = _numbers("foxglove.Quaternion", "xyzw")
_COLOR = _numbers("foxglove.Color", "rgba")
_POSE = _object("foxglove.Pose", {"position": _VECTOR3, "orientation": _QUATERNION})
_UNUSED = {"type": "array", "items": {"type": "object", "properties": {}},
           "description": "not used by smores (always empty)"}


def _root(title: str, description: str, props: dict, required=None) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "description": description,
            **_object(title, props, required)}


_LOG_LEVEL = {"title": "foxglove.LogLevel", "description": "Log level",
              "oneOf": [{"title": name, "const": i} for i, name in
                        enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))]}

_ENTITY = _object("foxglove.SceneEntity", {
    "timestamp": _time(), "frame_id": {"type": "string"}, "id": {"type": "string"},
    "lifetime": _time("duration"), "frame_locked": {"type": "boolean"},
    "metadata": {"type": "array", "items": _object("foxglove.KeyValuePair",
                                                     {"key": {"type": "string"}, "value": {"type": "string"}})},
    "arrows": _UNUSED,
    "cubes": {"type": "array", "items": _object("foxglove.CubePrimitive",
                                                  {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})},
    "spheres": _UNUSED, "cylinders": _UNUSED, "lines": _UNUSED, "triangles": _UNUSED,
    "texts": {"type": "array", "items": _object("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "color": _COLOR, "text": {"type": "string"}})},
    "models": _UNUSED,
})

_DELETION = _object("foxglove.SceneEntityDeletion", {
    "timestamp": _time(),
    "type": {"title": "foxglove.SceneEntityDeletionType",
             "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
    "id": {"type": "string"},
})

FOXGLOVE_SCHEMAS = {
    "foxglove.PoseInFrame": _root(
        "foxglove.PoseInFrame", "A timestamped pose for an object or reference frame in 3D space",
        {"timestamp": _time(), "frame_id": {"type": "string"}, "pose": _POSE}),
    "foxglove.FrameTransforms": _root(
        "foxglove.FrameTransforms", "An array of FrameTransform messages",
        {"transforms": {"type": "array", "items": _object("foxglove.FrameTransform", {
            "timestamp": _time(), "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": _VECTOR3, "rotation": _QUATERNION})}}),
    "foxglove.SceneUpdate": _root(
        "foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene",
        {"deletions": {"type": "array", "items": _DELETION}, "entities": {"type": "array", "items": _ENTITY}}),
    "foxglove.Log": _root(
        "foxglove.Log", "A log message (smores adds the event kind, module id and detail as strings)",
        {"timestamp": _time(), "level": _LOG_LEVEL, "message": {"type": "string"}, "name": {"type": "string"},
         "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0},
         "kind": {"type": "string", "description": "smores event kind, e.g. docked"},
         "module": {"type": "string", "description": "module id as in the topic names; empty for none"},
         "detail": {"type": "string", "description": "the event's message as smores was given it"}},
        required=("timestamp", "level", "message", "name", "file", "line")),
}
"""JSON Schemas smores embeds for the ``foxglove.*`` topics (compatible with Foxglove's own)."""

SMORES_SCHEMAS = ("smores.ModuleCommand", "smores.Alignment")
"""smores' own message schemas, in ``schemas/<name>.schema.json``."""


def _schema_bytes(name: str) -> bytes:
    doc = FOXGLOVE_SCHEMAS[name] if name in FOXGLOVE_SCHEMAS else smores_schema(name)
    return json.dumps(doc, separators=(",", ":")).encode()


# --------------------------------------------------------------------------- encoding helpers

def pose_topic(module) -> str:
    """``/modules/<id>/pose``."""
    return f"/modules/{module}/pose"


def command_topic(module) -> str:
    """``/modules/<id>/cmd``."""
    return f"/modules/{module}/cmd"


def alignment_topic(module) -> str:
    """``/modules/<id>/alignment``."""
    return f"/modules/{module}/alignment"


def _normal_id(module):
    """numpy integers -> int; anything else unchanged."""
    return int(module) if isinstance(module, np.integer) else module


def _id_text(module) -> str:
    """The id as it appears in topic and frame names; rejects ids that cannot be one."""
    if isinstance(module, bool) or not isinstance(module, (int, str)):
        raise ValueError(f"module id {module!r} is not an int or a str")
    text = str(module)
    if not _ID_TEXT.fullmatch(text):
        raise ValueError(f"module id {module!r} cannot be a topic name (use letters, digits, _ . -)")
    return text


def _ns(t) -> int:
    """Seconds from the start of the run -> nanoseconds (MCAP log time)."""
    t = float(t)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"time {t!r} s is not a finite number of seconds >= 0")
    return int(round(t * 1e9))


def _stamp(ns: int) -> dict:
    sec, nsec = divmod(ns, _NS)
    return {"sec": sec, "nsec": nsec}


def _quaternion(theta: float) -> dict:
    """Rotation by ``theta`` (rad) about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _floats(topic: str, names: tuple, *values) -> tuple:
    """``values`` as finite floats (JSON has no NaN or infinity)."""
    out = tuple(map(float, values))
    if not all(map(math.isfinite, out)):
        key, value = next((k, v) for k, v in zip(names, out) if not math.isfinite(v))
        raise ValueError(f"{topic}: {key} = {value!r} is not finite (JSON has no NaN or infinity)")
    return out


_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)

# The two high-rate messages as templates: the bytes json.dumps would write (floats by repr), without its cost.
_POSE_JSON = ('{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"world","pose":{"position":{"x":%r,"y":%r,"z":%r},'
              '"orientation":{"x":0.0,"y":0.0,"z":%r,"w":%r}}}')
_COMMAND_JSON = '{"timestamp":{"sec":%d,"nsec":%d},"v":%r,"omega":%r,"left":%r,"right":%r}'


def _dumps(doc) -> bytes:
    return _ENCODER.encode(doc).encode()


# --------------------------------------------------------------------------- writer

class RunLog:
    """MCAP log of one run (schema encoding ``"jsonschema"``, message encoding ``"json"``).

    The log is written to a temporary file next to ``path`` and renamed into
    place by :meth:`close`, so ``path`` never holds a half-written file.  Used
    as a context manager it closes (finalises and renames) on leaving the
    block, also when the block raises, including ``KeyboardInterrupt``: the
    log of an interrupted run is kept.  Schemas and channels are registered
    once, on first use.

    Parameters
    ----------
    path : str or Path
        Where the finished log goes (parent folders are created).
    ids : iterable of int or str
        Module and helper ids.  Ids logged later that are not in ``ids`` are
        added to the list.  An id must be a non-bool int or a str of letters,
        digits, ``_``, ``.`` and ``-``; ``3`` and ``"3"`` cannot both be used.
    module_width : float, optional
        Side of a module's cube, m (SMORES-EP: 0.08).
    helpers : iterable of int or str, optional
        Which ids are helpers (drawn in their own colour; added to ``ids``).

    Raises
    ------
    ValueError
        For a bad id, a negative or non-finite time, a non-finite value, or
        writing to a closed log.
    """

    def __init__(self, path, ids, module_width: float = DEFAULT_MODULE_WIDTH, *, helpers=()):
        self.path = Path(path)
        self.module_width = float(module_width)
        if not math.isfinite(self.module_width) or self.module_width <= 0:
            raise ValueError(f"module_width {module_width!r} m is not a positive number")
        self._ids: dict[str, object] = {}
        self._helpers: set[str] = set()
        for module in ids:
            self._register_id(module)
        for module in helpers:
            self._helpers.add(self._register_id(module))
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._topics: dict[tuple, tuple[str, str]] = {}
        self._last_ns = 0
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        self._tmp = Path(tmp)
        self._file = os.fdopen(fd, "wb", buffering=1 << 20)
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the log a plain open()'s permissions
            self._writer = Writer(self._file)
            self._writer.start(profile="", library=f"smores {__version__}")
        except BaseException:
            self._file.close()
            self._tmp.unlink(missing_ok=True)
            raise

    # -- bookkeeping

    def _register_id(self, module) -> str:
        module = _normal_id(module)
        text = _id_text(module)
        known = self._ids.get(text, module)
        if type(known) is not type(module):
            raise ValueError(f"module ids {known!r} and {module!r} have the same topic name {text!r}")
        self._ids.setdefault(text, module)
        return text

    def _channel(self, topic: str, schema_name: str) -> int:
        channel = self._channel_ids.get(topic)
        if channel is None:
            schema = self._schema_ids.get(schema_name)
            if schema is None:
                schema = self._writer.register_schema(schema_name, "jsonschema", _schema_bytes(schema_name))
                self._schema_ids[schema_name] = schema
            channel = self._writer.register_channel(topic, "json", schema)
            self._channel_ids[topic] = channel
        return channel

    def _module_topic(self, module, what: str) -> tuple[str, str]:
        """(topic, id text) for a module's ``pose``/``cmd``/``alignment`` topic, cached."""
        key = (type(module), module, what)
        found = self._topics.get(key)
        if found is None:
            text = self._register_id(module)
            found = self._topics[key] = (f"/modules/{text}/{what}", text)
        return found

    def _write(self, topic: str, schema_name: str, ns: int, doc) -> None:
        """Add one message; ``doc`` is a JSON-able dict or its encoded bytes."""
        if self._closed:
            raise ValueError(f"run log {self.path} is closed")
        data = doc if isinstance(doc, bytes) else _dumps(doc)
        self._writer.add_message(self._channel(topic, schema_name), log_time=ns, data=data, publish_time=ns)
        if ns > self._last_ns:
            self._last_ns = ns

    def _pose_doc(self, x: float, y: float, theta: float) -> dict:
        return {"position": {"x": x, "y": y, "z": self.module_width / 2}, "orientation": _quaternion(theta)}

    # -- messages

    def pose(self, t: float, module, x: float, y: float, theta: float) -> None:
        """Log a module's pose on ``/modules/<id>/pose``.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        module : int or str
            Module or helper id.
        x, y : float
            Position of the module's centre in the world frame, m.
        theta : float
            Heading (body x axis, the TOP face) from world x, counter-clockwise, rad.
        """
        topic, _ = self._module_topic(module, "pose")
        x, y, theta = _floats(topic, ("x", "y", "theta"), x, y, theta)
        ns = _ns(t)
        sec, nsec = divmod(ns, _NS)
        data = _POSE_JSON % (sec, nsec, x, y, self.module_width / 2, math.sin(theta / 2), math.cos(theta / 2))
        self._write(topic, "foxglove.PoseInFrame", ns, data.encode())

    def transforms(self, t: float, poses: dict) -> None:
        """Log ``world -> module_<id>`` transforms of every module on ``/tf``.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        poses : dict
            ``id -> (x, y, theta)`` in m, m, rad.
        """
        ns = _ns(t)
        stamp = _stamp(ns)
        out = []
        for module, pose in poses.items():
            text = self._register_id(module)
            x, y, theta = _floats(TF_TOPIC, ("x", "y", "theta"), *pose[:3])
            out.append({"timestamp": stamp, "parent_frame_id": WORLD, "child_frame_id": f"module_{text}",
                        "translation": {"x": x, "y": y, "z": self.module_width / 2},
                        "rotation": _quaternion(theta)})
        self._write(TF_TOPIC, "foxglove.FrameTransforms", ns, {"transforms": out})

    def scene(self, t: float, poses: dict, docked=frozenset()) -> None:
        """Log the 3D scene on ``/scene``: one cube per module, coloured free/docked/helper.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        poses : dict
            ``id -> (x, y, theta)`` in m, m, rad.
        docked : set, optional
            Ids of modules that are docked now (drawn green; free ones orange, helpers blue).
        """
        ns = _ns(t)
        stamp = _stamp(ns)
        w = self.module_width
        entities = []
        for module, pose in poses.items():
            text = self._register_id(module)
            x, y, theta = _floats(SCENE_TOPIC, ("x", "y", "theta"), *pose[:3])
            helper = text in self._helpers
            state = "docked" if module in docked else "free"
            color = _HELPER_COLOR if helper else _DOCKED_COLOR if state == "docked" else _FREE_COLOR
            label = {"position": {"x": x, "y": y, "z": w + 0.02}, "orientation": _quaternion(0.0)}
            entities.append({
                "timestamp": stamp, "frame_id": WORLD, "id": f"module_{text}",
                "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                "metadata": [{"key": "role", "value": "helper" if helper else "module"},
                             {"key": "state", "value": state}],
                "arrows": [], "cubes": [{"pose": self._pose_doc(x, y, theta),
                                         "size": {"x": w, "y": w, "z": w}, "color": color}],
                "spheres": [], "cylinders": [], "lines": [], "triangles": [],
                "texts": [{"pose": label, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                           "color": _LABEL_COLOR, "text": text}],
                "models": [],
            })
        self._write(SCENE_TOPIC, "foxglove.SceneUpdate", ns, {"deletions": [], "entities": entities})

    def command(self, t: float, module, v: float, omega: float, left: float, right: float) -> None:
        """Log a module's drive command on ``/modules/<id>/cmd`` (``smores.ModuleCommand``).

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        module : int or str
            Module or helper id.
        v : float
            Forward speed, m/s.
        omega : float
            Turn rate, counter-clockwise, rad/s.
        left, right : float
            LEFT and RIGHT DOF wheel speeds, rad/s.
        """
        topic, _ = self._module_topic(module, "cmd")
        values = _floats(topic, ("v", "omega", "left", "right"), v, omega, left, right)
        ns = _ns(t)
        self._write(topic, "smores.ModuleCommand", ns, (_COMMAND_JSON % (*divmod(ns, _NS), *values)).encode())

    def alignment(self, t: float, module, x: float, y: float, theta: float, axis: str) -> None:
        """Log a pose-adjustment sample on ``/modules/<id>/alignment`` (``smores.Alignment``).

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        module : int or str
            The docking module.
        x, y : float
            x' and y', the module's position in the body frame of its goal pose, m.
        theta : float
            theta', its heading relative to the goal heading, rad.
        axis : {"y", "x"}
            ``"y"`` when docking a TOP/BOTTOM face (y' and theta' are controlled),
            ``"x"`` for LEFT/RIGHT (x' and theta').
        """
        if axis not in ("x", "y"):
            raise ValueError(f"alignment axis {axis!r} is not 'x' or 'y'")
        topic, _ = self._module_topic(module, "alignment")
        x, y, theta = _floats(topic, ("x", "y", "theta"), x, y, theta)
        ns = _ns(t)
        self._write(topic, "smores.Alignment", ns,
                    {"timestamp": _stamp(ns), "x": x, "y": y, "theta": theta, "axis": axis})

    def event(self, t: float, kind: str, message: str, module=None, level: int = 2) -> None:
        """Log an event on ``/events`` (``foxglove.Log``).

        The log line reads ``"<kind>: module <id> <message>"`` (``"<kind>: <message>"``
        without a module), e.g. ``event(t, "docked", "to 8 (TOP-BOTTOM)", module=3)``
        logs ``"docked: module 3 to 8 (TOP-BOTTOM)"``; a message that already
        starts with the kind (``"docked: module 3 to 8 ..."``) is the line as
        it is.  ``kind``, ``module`` and the message itself (``detail``) are
        also stored as fields of their own, so :func:`read_run` returns them exactly.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        kind : str
            What happened, one word: ``start``, ``aligned``, ``docked``, ``failure``, ...
        message : str
            Details (best without the kind and module, which the line adds).
        module : int or str, optional
            The module concerned.
        level : int, optional
            Foxglove log level: 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL.
        """
        if not isinstance(kind, str) or not _KIND_TEXT.fullmatch(kind):
            raise ValueError(f"event kind {kind!r} is not one word (letters, digits, _ . -)")
        if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 5:
            raise ValueError(f"log level {level!r} is not an int in 0..5")
        message = str(message)
        text = "" if module is None else self._register_id(module)
        if message.startswith(kind):
            line = message
        else:
            line = (f"{kind}: module {text} {message}" if module is not None else f"{kind}: {message}").rstrip()
        ns = _ns(t)
        self._write(EVENTS_TOPIC, "foxglove.Log", ns,
                    {"timestamp": _stamp(ns), "level": level, "message": line, "name": "smores", "file": "",
                     "line": 0, "kind": kind, "module": text, "detail": message})

    def attach(self, name: str, doc) -> None:
        """Attach a JSON document (``media_type`` ``application/json``), e.g. ``plan.json``, ``report.json``.

        Its log time is the latest message time so far; a later attachment of
        the same name replaces an earlier one for :func:`read_run`.
        """
        if self._closed:
            raise ValueError(f"run log {self.path} is closed")
        if not isinstance(name, str) or not name:
            raise ValueError(f"attachment name {name!r} is not a non-empty string")
        data = json.dumps(doc, indent=2, allow_nan=False).encode() + b"\n"
        self._writer.add_attachment(create_time=time.time_ns(), log_time=self._last_ns, name=name,
                                    media_type="application/json", data=data)

    def metadata(self, name: str, data: dict) -> None:
        """Add an MCAP metadata record ``name`` (str keys; str values, others stored as their JSON text).

        ``smores.run`` is reserved: :meth:`close` writes it.
        """
        if self._closed:
            raise ValueError(f"run log {self.path} is closed")
        if not isinstance(name, str) or not name or name == RUN_METADATA:
            raise ValueError(f"metadata name {name!r} is empty or reserved")
        record = {}
        for key, value in data.items():
            if not isinstance(key, str):
                raise ValueError(f"metadata {name}: key {key!r} is not a string")
            record[key] = value if isinstance(value, str) else json.dumps(value, allow_nan=False)
        self._writer.add_metadata(name, record)

    # -- life cycle

    def _run_record(self) -> dict:
        ids = sorted(self._ids.values(), key=id_key)
        helpers = sorted((self._ids[h] for h in self._helpers), key=id_key)
        return {"format": "smores.runlog/1", "ids": json.dumps(ids), "helpers": json.dumps(helpers),
                "module_width": repr(self.module_width), "smores": __version__}

    def close(self) -> None:
        """Finalise the MCAP (summary, indexes) and rename it to ``path``; idempotent.

        If finalising fails the temporary file is removed and the error raised.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.add_metadata(RUN_METADATA, self._run_record())
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self._tmp, self.path)
        except BaseException:
            self._file.close()
            self._tmp.unlink(missing_ok=True)
            raise

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def __enter__(self) -> "RunLog":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False


# --------------------------------------------------------------------------- reader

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
_EVENT_LINE = re.compile(r"(?P<kind>[A-Za-z0-9_.\-]+): (?:module (?P<module>\S+)(?: |$))?(?P<rest>.*)", re.S)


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
