"""MCAP run logs: what ``smores simulate --log`` records, and the reader ``smores plot`` uses.

A run log is an `MCAP <https://mcap.dev>`_ file (header profile ``x-smores``,
a custom profile as the MCAP specification asks custom ones to be named; zstd
chunk compression) with JSON messages (message encoding ``"json"``) described
by JSON Schemas (schema encoding ``"jsonschema"``), so Foxglove opens it as is.
Units are metres, radians, seconds.

Times
-----
MCAP log and publish times, and every message's ``timestamp``, are wall-clock:
the run's start as a Unix epoch time in nanoseconds (``start_ns`` in the
``smores.run`` metadata record) plus the run's simulated (or, on hardware,
elapsed) seconds, so Foxglove shows the date of the run.  The reader subtracts
``start_ns`` and gives seconds from the start of the run; a log without
``start_ns`` (written before it was stored) counts from 0.

Topics
------
``/modules/<id>/pose``
    ``foxglove.PoseInFrame``: the module's pose in ``world``; z is half the
    module width (the cube's centre), orientation the heading about z.
``/tf``
    ``foxglove.FrameTransforms``: ``world -> module_<id>`` for the modules
    that moved (every module at each keep-alive).
``/scene``
    ``foxglove.SceneUpdate``: one cube entity ``module_<id>`` per module,
    coloured by role (free module, docked module, helper), with its id as a
    label; entities that did not change are left out between keep-alives
    (Foxglove keeps an entity until it is replaced: lifetime 0).
``/events``
    ``foxglove.Log`` and its fields only: the human-readable line
    ``"<kind>: module <id> <message>"``.
``/smores/events``
    ``smores.Event`` (``schemas/smores.Event.schema.json``): the same event
    structured, ``kind``, ``module``, ``detail`` and ``level``, so the reader
    gets them back exactly.
``/modules/<id>/cmd``
    ``smores.ModuleCommand`` (``schemas/smores.ModuleCommand.schema.json``).
``/modules/<id>/alignment``
    ``smores.Alignment`` (``schemas/smores.Alignment.schema.json``), every
    sample at the control rate (40 Hz) while the module (or a helper, to the
    module it lifts) docks: its ``phase`` is ``adjust`` during pose adjustment
    and ``approach`` from the approach until the connection is confirmed.
``/modules/<id>/joints``
    ``smores.JointState`` (``schemas/smores.JointState.schema.json``): the
    module's four joint angles and motor torques in a deploy phase, every
    sample; ``/tf`` and ``/scene`` then carry full 3D poses
    (:meth:`RunLog.frames_3d`), so Foxglove shows the robot standing up.

What is not re-logged
---------------------
Poses, transforms, scene entities and commands are written when they change,
at every sample for one :data:`KEEPALIVE` second after their last change (the
value settling, at the full rate), and otherwise, unchanged, once per
:data:`KEEPALIVE` second (a keep-alive, so a plot or a seek never waits long
for a value).  A value has changed when it differs from the one last written
by at least its resolution (:data:`RESOLUTION`: 1e-6 m, rad, m/s, rad/s;
values are written rounded to it) or, for an entity, its colour (state)
changed.  When a change follows skipped samples, the last skipped sample is
written first, so the value held until the change is in the log at the time
it was last seen, and a line through the logged samples is the signal;
:meth:`RunLog.close` writes every channel's last sample.

Chunks hold the messages of one schema each (poses, commands, transforms,
scene, alignment, events), so a reader that wants some topics decompresses
only their chunks (the mcap reader's topic filter skips the others).

Attachments (``application/json``) hold documents such as ``plan.json`` and
``report.json``; the metadata record ``smores.run`` holds the module ids with
their types (a JSON list), the helper ids, the module width and ``start_ns``,
so the reader restores ids exactly (``3`` and ``"H0"``).

The schemas of the ``foxglove.*`` topics are smores' own copies, written
here as Python dicts (``FOXGLOVE_SCHEMAS``): the subset of Foxglove's schemas
that smores emits, with the same field names, types and titles.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np

from ..schemas import schema as smores_schema

__all__ = [
    "ALIGNMENT_PHASES",
    "EVENTS_TOPIC",
    "FOXGLOVE_SCHEMAS",
    "KEEPALIVE",
    "PROFILE",
    "RESOLUTION",
    "RUN_METADATA",
    "SCENE_TOPIC",
    "SMORES_EVENTS_TOPIC",
    "SMORES_SCHEMAS",
    "TF_TOPIC",
    "WORLD",
    "alignment_topic",
    "command_topic",
    "pose_topic",
]

EVENTS_TOPIC = "/events"
SMORES_EVENTS_TOPIC = "/smores/events"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
RUN_METADATA = "smores.run"
"""Name of the metadata record describing the run (ids and their types, helpers, module width, start_ns)."""
PROFILE = "x-smores"
"""The MCAP header profile: custom (JSON messages, JSON Schemas), ``x-`` prefixed as the MCAP specification asks."""
KEEPALIVE = 1.0
"""Seconds after which an unchanged pose, transform, scene entity or command is written again."""
RESOLUTION = 1e-6
"""Resolution of logged poses (m, rad) and commands (m/s, rad/s): smaller changes are not changes."""

ALIGNMENT_PHASES = ("adjust", "approach")
"""The ``phase`` of an alignment sample: pose adjustment (Sec. 5.3.2, Fig. 12a), then the approach (Fig. 12b).
A sample without one (logs written before it was stored) is ``"adjust"``."""

WORLD = "world"
_NS = 1_000_000_000
_MAGIC = b"\x89MCAP0\r\n"
_ID_TEXT = re.compile(r"[A-Za-z0-9_.\-]+")
_INT_TEXT = re.compile(r"-?[0-9]+")
_KIND_TEXT = re.compile(r"[A-Za-z0-9_.\-]+")
_MODULE_TOPIC = re.compile(r"/modules/([^/]+)/(pose|cmd|alignment|joints)")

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
        "foxglove.Log", "A log message",
        {"timestamp": _time(), "level": _LOG_LEVEL, "message": {"type": "string"}, "name": {"type": "string"},
         "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}),
}
"""JSON Schemas smores embeds for the ``foxglove.*`` topics (compatible with Foxglove's own)."""

SMORES_SCHEMAS = ("smores.ModuleCommand", "smores.Alignment", "smores.Event", "smores.JointState")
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
        raise ValueError(f"module id {module!r} is not an int or a str")  # noqa: TRY004 - one error for every bad id
    text = str(module)
    if not _ID_TEXT.fullmatch(text):
        raise ValueError(f"module id {module!r} cannot be a topic name (use letters, digits, _ . -)")
    return text


def _ns(t) -> int:
    """Seconds from the start of the run -> nanoseconds from the start (the log time less ``start_ns``)."""
    t = float(t)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"time {t!r} s is not a finite number of seconds >= 0")
    return round(t * 1e9)


def _stamp(ns: int) -> dict:
    sec, nsec = divmod(ns, _NS)
    return {"sec": sec, "nsec": nsec}


def _quaternion(theta: float) -> dict:
    """Rotation by ``theta`` (rad) about z (components to :data:`_QUATERNION_DIGITS` decimals)."""
    return {"x": 0.0, "y": 0.0, "z": round(math.sin(theta / 2), _QUATERNION_DIGITS),
            "w": round(math.cos(theta / 2), _QUATERNION_DIGITS)}


def _floats(topic: str, names: tuple, *values) -> tuple:
    """``values`` as finite floats (JSON has no NaN or infinity)."""
    out = tuple(map(float, values))
    if not all(map(math.isfinite, out)):
        key, value = next((k, v) for k, v in zip(names, out) if not math.isfinite(v))
        raise ValueError(f"{topic}: {key} = {value!r} is not finite (JSON has no NaN or infinity)")
    return out


_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
_DIGITS = 6
"""Decimals of logged positions (m) and commands (m/s, rad/s, wheel rad/s): :data:`RESOLUTION`."""
_QUATERNION_DIGITS = 7
"""Decimals of logged quaternion components: the heading to 2e-7 rad, finer than :data:`RESOLUTION`."""

