"""The MCAP run log's writer: :class:`RunLog`, what ``smores simulate --log`` and ``smores execute --log`` record.

The topics, schemas, encodings, times and the rule of what is not re-logged are those of :mod:`.records`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Self

from mcap.writer import CompressionType, Writer

from smores_cli import __version__
from smores_cli.core import id_key

from ..files import DEFAULT_MODULE_WIDTH
from ..output import special_file
from .records import (
    _DIGITS,
    _DOCKED_COLOR,
    _ENCODER,
    _FREE_COLOR,
    _HELPER_COLOR,
    _KIND_TEXT,
    _LABEL_COLOR,
    _NS,
    _QUATERNION_DIGITS,
    ALIGNMENT_PHASES,
    EVENTS_TOPIC,
    KEEPALIVE,
    PROFILE,
    RESOLUTION,
    RUN_METADATA,
    SCENE_TOPIC,
    SMORES_EVENTS_TOPIC,
    TF_TOPIC,
    WORLD,
    _floats,
    _id_text,
    _normal_id,
    _ns,
    _quaternion,
    _schema_bytes,
    _stamp,
)

__all__ = ["RunLog"]

CHUNK_SIZE = 4 << 20
"""Uncompressed bytes of one chunk (of one schema's messages) before it is compressed and written."""

# The high-rate messages as templates, without json.dumps' cost: positions and commands to _DIGITS (6)
# decimals, quaternion components to _QUATERNION_DIGITS (7), the module's half width by repr.
_POSE_JSON = ('{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"world","pose":{"position":{"x":%.6f,"y":%.6f,"z":%r},'
              '"orientation":{"x":0.0,"y":0.0,"z":%.7f,"w":%.7f}}}')
_TRANSFORM_JSON = ('{"timestamp":{"sec":%d,"nsec":%d},"parent_frame_id":"world","child_frame_id":"module_%s",'
                   '"translation":{"x":%.6f,"y":%.6f,"z":%r},"rotation":{"x":0.0,"y":0.0,"z":%.7f,"w":%.7f}}')
_COMMAND_JSON = '{"timestamp":{"sec":%d,"nsec":%d},"v":%.6f,"omega":%.6f,"left":%.6f,"right":%.6f}'
assert (_DIGITS, _QUATERNION_DIGITS) == (6, 7), "the templates' decimals"
_INF = math.inf


def _cube_entity(stamp: dict, text: str, role: str, state: str, pose: dict, w: float, color: dict,
                 label: dict) -> dict:
    """One module's ``/scene`` entity: its cube at ``pose`` and its id as a label at ``label``."""
    return {
        "timestamp": stamp, "frame_id": WORLD, "id": f"module_{text}",
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
        "metadata": [{"key": "role", "value": role}, {"key": "state", "value": state}],
        "arrows": [], "cubes": [{"pose": pose, "size": {"x": w, "y": w, "z": w}, "color": color}],
        "spheres": [], "cylinders": [], "lines": [], "triangles": [],
        "texts": [{"pose": label, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                   "color": _LABEL_COLOR, "text": text}],
        "models": [],
    }


def _rotation_quaternion(frame) -> dict:
    """The unit quaternion (x, y, z, w; w >= 0) of a 4x4 pose's rotation, to :data:`_QUATERNION_DIGITS`."""
    m = [[float(frame[i][j]) for j in range(3)] for i in range(3)]
    w = math.sqrt(max(0.0, 1.0 + m[0][0] + m[1][1] + m[2][2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0][0] - m[1][1] - m[2][2])) / 2, m[2][1] - m[1][2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0][0] + m[1][1] - m[2][2])) / 2, m[0][2] - m[2][0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0][0] - m[1][1] + m[2][2])) / 2, m[1][0] - m[0][1])
    return {k: round(v, _QUATERNION_DIGITS) for k, v in zip("xyzw", (x, y, z, w), strict=True)}


def _dumps(doc) -> bytes:
    return _ENCODER.encode(doc).encode()


def _same(a: tuple, b: tuple | None) -> bool:
    """Whether no value of ``a`` differs from ``b``'s by :data:`RESOLUTION` or more (``b`` None: no)."""
    if b is None:
        return False
    for u, v in zip(a, b):
        if abs(u - v) >= RESOLUTION:
            return False
    return True


def _time(t) -> int:
    """:func:`~.records._ns`, its checks on the fast path."""
    t = float(t)
    return round(t * 1e9) if 0.0 <= t < _INF else _ns(t)


class _Signal:
    """One signal (a module's pose or command channel, its transform or scene entity): what was last
    written on it, until when it is written at every sample (one keep-alive after its last change), and the
    last sample skipped since, the one a change writes first."""

    __slots__ = ("hot", "name", "ns", "seen", "seen_ns", "values")

    def __init__(self, name: str):
        self.name = name  # the topic (pose, cmd) or the id text (transform, entity)
        self.ns, self.values, self.hot = 0, None, 0  # nothing written yet
        self.seen, self.seen_ns = None, -1

    def held(self):
        """The last skipped sample ``(ns, values)``, if it is later than the last written one."""
        return (self.seen_ns, self.seen) if self.seen is not None and self.seen_ns > self.ns else None

    def due(self, ns: int, values: tuple, keep: int, now: bool = False) -> tuple:
        """The samples to write, oldest first: none while the value holds (within :data:`RESOLUTION`, for
        less than ``keep`` ns since it was last written and since ``keep`` ns after it last changed, unless
        ``now``), the current one, or after skipped samples of a changed value the last skipped one and the
        current one."""
        if _same(values, self.values):
            if not now and ns - self.ns < keep and ns >= self.hot:
                if ns > self.seen_ns:
                    self.seen, self.seen_ns = values, ns
                return ()
            held = None  # a keep-alive, or settling: the value it repeats is the held one
        else:
            held = self.held()
            if self.values is not None:
                self.hot = ns + keep  # settling: every sample for one keep-alive
        self.ns, self.values, self.seen, self.seen_ns = ns, values, None, -1
        return ((ns, values),) if held is None or held[0] >= ns else (held, (ns, values))


# --------------------------------------------------------------------------- writer

class RunLog:
    """MCAP log of one run (schema encoding ``"jsonschema"``, message encoding ``"json"``, zstd chunks).

    The log is written to a temporary file next to ``path`` and renamed into
    place by :meth:`close`, so ``path`` never holds a half-written file.  Used
    as a context manager it closes (finalises and renames) on leaving the
    block, also when the block raises, including ``KeyboardInterrupt``: the
    log of an interrupted run is kept.  Schemas and channels are registered
    once, on first use.

    Times given to the methods are seconds from the start of the run; the log
    stores them as wall-clock times, ``start_ns`` plus those seconds.  Poses,
    transforms, scene entities and commands are written on change plus a
    keep-alive every ``keepalive`` seconds (the rule of :mod:`.records`), so
    calling them at the control rate costs no space while nothing moves.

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
    start_ns : int, optional
        The run's start, nanoseconds since the Unix epoch; the time the log is opened by default.
    keepalive : float, optional
        Seconds after which an unchanged value is written again (:data:`~.records.KEEPALIVE`, 1 s);
        0 writes every sample.

    Raises
    ------
    ValueError
        For a bad id, a negative or non-finite time, a non-finite value, a bad
        ``start_ns`` or ``keepalive``, or writing to a closed log.
    """

    def __init__(self, path, ids, module_width: float = DEFAULT_MODULE_WIDTH, *, helpers=(), start_ns=None,
                 keepalive: float = KEEPALIVE):
        self.path = Path(path)
        self.module_width = float(module_width)
        if not math.isfinite(self.module_width) or self.module_width <= 0:
            raise ValueError(f"module_width {module_width!r} m is not a positive number")
        if start_ns is None:
            start_ns = time.time_ns()
        if isinstance(start_ns, bool) or not isinstance(start_ns, int) or start_ns < 0:
            raise ValueError(f"start_ns {start_ns!r} is not a whole number of nanoseconds since the epoch")
        self.start_ns = start_ns
        if not (isinstance(keepalive, (int, float)) and math.isfinite(keepalive) and keepalive >= 0):
            raise ValueError(f"keepalive {keepalive!r} s is not a number of seconds >= 0")
        self._keep = round(keepalive * 1e9)
        self._ids: dict[str, object] = {}
        self._helpers: set[str] = set()
        self._texts: dict[tuple, str] = {}
        for module in ids:
            self._register_id(module)
        for module in helpers:
            self._helpers.add(self._register_id(module))
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._topics: dict[tuple, tuple[str, str]] = {}
        self._signals: dict[str, _Signal] = {}  # pose and cmd channels by topic
        self._poses: dict[tuple, _Signal] = {}  # the same by (type, id), for the fast path
        self._commands: dict[tuple, _Signal] = {}
        self._frames: dict[tuple, _Signal] = {}  # /tf, per (type, id)
        self._entities: dict[tuple, _Signal] = {}  # /scene, per (type, id)
        self._named: dict[tuple, _Signal] = {}  # every signal by (kind, name)
        self._tf_full = self._scene_full = None  # when every transform, every entity was last written
        self._batches: dict[str, list] = {}
        self._batch_bytes: dict[str, int] = {}
        self._last_ns = 0
        self._closed = False
        if special_file(self.path):  # /dev/null: written as it is, not replaced by a file
            self._tmp = None
            self._file = open(self.path, "wb", buffering=1 << 20)  # noqa: SIM115 - closed by close()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
            self._tmp = Path(tmp)
            self._file = os.fdopen(fd, "wb", buffering=1 << 20)
        try:
            if self._tmp is not None:
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(self._file.fileno(), 0o666 & ~umask)  # mkstemp makes 0600: a plain open()'s permissions
            # chunks are cut by _flush_batch, one schema each; the writer's own limit only backs that up
            self._writer = Writer(self._file, chunk_size=2 * CHUNK_SIZE, compression=CompressionType.ZSTD)
            self._writer.start(profile=PROFILE, library=f"smores {__version__}")
        except BaseException:
            self._file.close()
            if self._tmp is not None:
                self._tmp.unlink(missing_ok=True)
            raise

    # -- bookkeeping

    def _register_id(self, module) -> str:
        key = (type(module), module)
        text = self._texts.get(key)
        if text is not None:
            return text
        module = _normal_id(module)
        text = _id_text(module)
        known = self._ids.get(text, module)
        if type(known) is not type(module):
            raise ValueError(f"module ids {known!r} and {module!r} have the same topic name {text!r}")
        self._ids.setdefault(text, module)
        self._texts[key] = text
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

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"run log {self.path} is closed")

    def _write(self, topic: str, schema_name: str, ns: int, doc) -> None:
        """Add one message at ``ns`` from the start; ``doc`` is a JSON-able dict or its encoded bytes.

        Messages are batched per schema and a batch becomes one chunk, so a reader of some topics
        skips the chunks of the others."""
        data = doc if isinstance(doc, bytes) else _dumps(doc)
        channel = self._channel(topic, schema_name)
        batch = self._batches.get(schema_name)
        if batch is None:
            batch = self._batches[schema_name] = []
            self._batch_bytes[schema_name] = 0
        batch.append((channel, self.start_ns + ns, data))
        size = self._batch_bytes[schema_name] + len(data) + 40  # + the message record's own fields
        self._batch_bytes[schema_name] = size
        if size >= CHUNK_SIZE:
            self._flush_batch(schema_name)
        self._last_ns = max(self._last_ns, ns)

    def _flush_batch(self, schema_name: str) -> None:
        batch = self._batches.get(schema_name)
        if not batch:
            return
        self._batches[schema_name], self._batch_bytes[schema_name] = [], 0  # taken first: never added twice
        add = self._writer.add_message
        for channel, at, data in batch:
            add(channel, log_time=at, data=data, publish_time=at)
        self._writer.flush()  # one chunk

    def _signal(self, table: dict, module, kind: str) -> _Signal:
        """The signal of ``module`` of ``kind``: its ``pose``/``cmd`` channel (named by the topic), its ``tf``
        transform or ``scene`` entity (named by the id text); cached in ``table`` by (type, id), as the
        same id may come as an int and a numpy integer."""
        text = self._register_id(module)
        name = f"/modules/{text}/{kind}" if kind in ("pose", "cmd") else text
        signal = self._named.get((kind, name))
        if signal is None:
            signal = self._named[(kind, name)] = _Signal(name)
            if kind in ("pose", "cmd"):
                self._signals[name] = signal
        table[(module.__class__, module)] = signal
        return signal

    def _pose_bytes(self, ns: int, x: float, y: float, theta: float) -> bytes:
        sec, nsec = divmod(self.start_ns + ns, _NS)
        return (_POSE_JSON % (sec, nsec, x, y, self.module_width / 2, math.sin(theta / 2),
                              math.cos(theta / 2))).encode()

    def _command_bytes(self, ns: int, values: tuple) -> bytes:
        return (_COMMAND_JSON % (*divmod(self.start_ns + ns, _NS), *values)).encode()

    def _transform_text(self, ns: int, text: str, x: float, y: float, theta: float) -> str:
        sec, nsec = divmod(self.start_ns + ns, _NS)
        return _TRANSFORM_JSON % (sec, nsec, text, x, y, self.module_width / 2, math.sin(theta / 2),
                                  math.cos(theta / 2))

    def _write_transforms(self, by_time: dict) -> None:
        """One ``/tf`` message per time of ``{ns: [transform JSON text]}``, in time order."""
        for at in sorted(by_time):
            self._write(TF_TOPIC, "foxglove.FrameTransforms", at,
                        ('{"transforms":[' + ",".join(by_time[at]) + "]}").encode())

    def _pose_doc(self, x: float, y: float, theta: float) -> dict:
        return {"position": {"x": round(x, _DIGITS), "y": round(y, _DIGITS), "z": self.module_width / 2},
                "orientation": _quaternion(theta)}

    # -- messages

    def pose(self, t: float, module, x: float, y: float, theta: float) -> None:
        """Log a module's pose on ``/modules/<id>/pose`` (on change, see :mod:`.records`).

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
        if self._closed:
            self._check_open()
        signal = self._poses.get((module.__class__, module)) or self._signal(self._poses, module, "pose")
        values = (float(x), float(y), float(theta))
        if (values[0] + values[1] + values[2]) * 0.0 != 0.0:  # a NaN or an infinity, or an overflow
            values = _floats(signal.name, ("x", "y", "theta"), *values)
        ns = _time(t)
        last = signal.values
        if (last is not None and ns - signal.ns < self._keep and ns >= signal.hot
                and abs(values[0] - last[0]) < RESOLUTION
                and abs(values[1] - last[1]) < RESOLUTION and abs(values[2] - last[2]) < RESOLUTION):
            if ns > signal.seen_ns:  # unchanged: held (the fast path of _Signal.due)
                signal.seen, signal.seen_ns = values, ns
            return
        for at, row in signal.due(ns, values, self._keep):
            self._write(signal.name, "foxglove.PoseInFrame", at, self._pose_bytes(at, *row))

    def transforms(self, t: float, poses: dict) -> None:
        """Log ``world -> module_<id>`` transforms on ``/tf``: those that changed, every one at a keep-alive.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        poses : dict
            ``id -> (x, y, theta)`` in m, m, rad.
        """
        self._check_open()
        ns = _time(t)
        full = self._tf_full is None or ns - self._tf_full >= self._keep or ns < self._tf_full
        if full:
            self._tf_full = ns
        by_time: dict[int, list] = {}
        frames, keep = self._frames, self._keep
        for module, pose in poses.items():
            signal = frames.get((module.__class__, module)) or self._signal(frames, module, "tf")
            values = (float(pose[0]), float(pose[1]), float(pose[2]))
            if (values[0] + values[1] + values[2]) * 0.0 != 0.0:
                values = _floats(TF_TOPIC, ("x", "y", "theta"), *values)
            last = signal.values
            if (not full and last is not None and ns >= signal.hot and abs(values[0] - last[0]) < RESOLUTION
                    and abs(values[1] - last[1]) < RESOLUTION and abs(values[2] - last[2]) < RESOLUTION):
                if ns > signal.seen_ns:  # the fast path of _Signal.due
                    signal.seen, signal.seen_ns = values, ns
                continue
            for at, (x, y, theta) in signal.due(ns, values, keep, full):
                by_time.setdefault(at, []).append(self._transform_text(at, signal.name, x, y, theta))
        self._write_transforms(by_time)

    def scene(self, t: float, poses: dict, docked=frozenset()) -> None:
        """Log the 3D scene on ``/scene``: one cube per module, coloured free/docked/helper.

        Entities that did not move or change colour are left out but at a keep-alive (Foxglove keeps
        an entity until it is replaced).

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        poses : dict
            ``id -> (x, y, theta)`` in m, m, rad.
        docked : set, optional
            Ids of modules that are docked now (drawn green; free ones orange, helpers blue).
        """
        self._check_open()
        ns = _time(t)
        full = self._scene_full is None or ns - self._scene_full >= self._keep or ns < self._scene_full
        if full:
            self._scene_full = ns
        stamp = _stamp(self.start_ns + ns)
        w = self.module_width
        entities = []
        for module, pose in poses.items():
            signal = self._entities.get((module.__class__, module)) or self._signal(self._entities, module, "scene")
            text = signal.name
            x, y, theta = _floats(SCENE_TOPIC, ("x", "y", "theta"), *pose[:3])
            helper = text in self._helpers
            state = "docked" if module in docked else "free"
            if not signal.due(ns, (x, y, theta, float(state == "docked")), self._keep, full):
                continue  # an entity is drawn as last updated: no held sample before a change
            color = _HELPER_COLOR if helper else _DOCKED_COLOR if state == "docked" else _FREE_COLOR
            label = {"position": {"x": round(x, _DIGITS), "y": round(y, _DIGITS), "z": w + 0.02},
                     "orientation": _quaternion(0.0)}
            entities.append(_cube_entity(stamp, text, "helper" if helper else "module", state,
                                         self._pose_doc(x, y, theta), w, color, label))
        if entities:
            self._write(SCENE_TOPIC, "foxglove.SceneUpdate", ns, {"deletions": [], "entities": entities})

    def command(self, t: float, module, v: float, omega: float, left: float, right: float) -> None:
        """Log a module's drive command on ``/modules/<id>/cmd`` (``smores.ModuleCommand``; on change).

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
        if self._closed:
            self._check_open()
        signal = self._commands.get((module.__class__, module)) or self._signal(self._commands, module, "cmd")
        values = (float(v), float(omega), float(left), float(right))
        if (values[0] + values[1] + values[2] + values[3]) * 0.0 != 0.0:
            values = _floats(signal.name, ("v", "omega", "left", "right"), *values)
        ns = _time(t)
        last = signal.values
        if (last is not None and ns - signal.ns < self._keep and ns >= signal.hot
                and abs(values[0] - last[0]) < RESOLUTION
                and abs(values[1] - last[1]) < RESOLUTION and abs(values[2] - last[2]) < RESOLUTION
                and abs(values[3] - last[3]) < RESOLUTION):
            if ns > signal.seen_ns:  # the fast path of _Signal.due
                signal.seen, signal.seen_ns = values, ns
            return
        for at, row in signal.due(ns, values, self._keep):
            self._write(signal.name, "smores.ModuleCommand", at, self._command_bytes(at, row))

    def frames_3d(self, t: float, frames: dict, docked=frozenset()) -> None:
        """Log full 3D body poses (a deploy phase): ``/tf`` transforms and ``/scene`` cubes, every call.

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        frames : dict
            ``id -> 4x4`` homogeneous body pose in the world frame (m).
        docked : set, optional
            Ids drawn docked (green).
        """
        self._check_open()
        ns = _time(t)
        stamp = _stamp(self.start_ns + ns)
        w = self.module_width
        transforms, entities = [], []
        for module, frame in frames.items():
            text = self._register_id(module)
            x, y, z = _floats(TF_TOPIC, ("x", "y", "z"), *(float(v) for v in frame[0:3, 3]))
            q = _rotation_quaternion(frame)
            position = {"x": round(x, _DIGITS), "y": round(y, _DIGITS), "z": round(z, _DIGITS)}
            transforms.append({"timestamp": stamp, "parent_frame_id": WORLD, "child_frame_id": f"module_{text}",
                               "translation": position, "rotation": q})
            color = (_HELPER_COLOR if text in self._helpers else _DOCKED_COLOR if module in docked
                     else _FREE_COLOR)
            label = {"position": {**position, "z": round(z + w / 2 + 0.02, _DIGITS)}, "orientation": _quaternion(0.0)}
            entities.append(_cube_entity(stamp, text, "module", "docked" if module in docked else "free",
                                         {"position": position, "orientation": q}, w, color, label))
        if transforms:
            self._write(TF_TOPIC, "foxglove.FrameTransforms", ns, {"transforms": transforms})
            self._write(SCENE_TOPIC, "foxglove.SceneUpdate", ns, {"deletions": [], "entities": entities})

    def joints(self, t: float, module, angle: dict, torque: dict) -> None:
        """Log a module's joint state on ``/modules/<id>/joints`` (``smores.JointState``; every sample).

        Parameters
        ----------
        t : float
            Seconds from the start of the run.
        module : int or str
        angle, torque : dict
            ``{"left", "right", "pan", "tilt"} ->`` rad and N m.
        """
        self._check_open()
        topic, _ = self._module_topic(module, "joints")
        keys = ("left", "right", "pan", "tilt")
        a = _floats(topic, keys, *(angle[k] for k in keys))
        q = _floats(topic, keys, *(torque[k] for k in keys))
        ns = _time(t)
        self._write(topic, "smores.JointState", ns,
                    {"timestamp": _stamp(self.start_ns + ns), "angle": dict(zip(keys, a, strict=True)),
                     "torque": dict(zip(keys, q, strict=True))})

    def alignment(self, t: float, module, x: float, y: float, theta: float, axis: str,
                  phase: str = "adjust") -> None:
        """Log a docking sample on ``/modules/<id>/alignment`` (``smores.Alignment``; every sample).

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
        phase : {"adjust", "approach"}, optional
            ``"adjust"``: pose adjustment (Sec. 5.3.2, Eq. 6; Fig. 12a);
            ``"approach"``: the straight approach until the connection is
            confirmed (Sec. 5.3.3; Fig. 12b).
        """
        self._check_open()
        if axis not in ("x", "y"):
            raise ValueError(f"alignment axis {axis!r} is not 'x' or 'y'")
        if phase not in ALIGNMENT_PHASES:
            raise ValueError(f"alignment phase {phase!r} is not one of {', '.join(ALIGNMENT_PHASES)}")
        topic, _ = self._module_topic(module, "alignment")
        x, y, theta = _floats(topic, ("x", "y", "theta"), x, y, theta)
        ns = _time(t)
        self._write(topic, "smores.Alignment", ns,
                    {"timestamp": _stamp(self.start_ns + ns), "x": x, "y": y, "theta": theta, "axis": axis,
                     "phase": phase})

    def event(self, t: float, kind: str, message: str, module=None, level: int = 2) -> None:
        """Log an event: its line on ``/events`` (``foxglove.Log``), its fields on ``/smores/events`` (``smores.Event``).

        The log line reads ``"<kind>: module <id> <message>"`` (``"<kind>: <message>"``
        without a module), e.g. ``event(t, "docked", "to 8 (TOP-BOTTOM)", module=3)``
        logs ``"docked: module 3 to 8 (TOP-BOTTOM)"``; a message that already
        starts with the kind (``"docked: module 3 to 8 ..."``) is the line as
        it is.  ``kind``, ``module``, ``level`` and the message itself (``detail``)
        are the ``smores.Event``, so :func:`read_run` returns them exactly.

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
        self._check_open()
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
        stamp = _stamp(self.start_ns + ns)
        self._write(EVENTS_TOPIC, "foxglove.Log", ns,
                    {"timestamp": stamp, "level": level, "message": line, "name": "smores", "file": "", "line": 0})
        self._write(SMORES_EVENTS_TOPIC, "smores.Event", ns,
                    {"timestamp": stamp, "level": level, "kind": kind, "module": text, "detail": message})

    def attach(self, name: str, doc) -> None:
        """Attach a JSON document (``media_type`` ``application/json``), e.g. ``plan.json``, ``report.json``.

        Its log time is the latest message time so far; a later attachment of
        the same name replaces an earlier one for :func:`read_run`.
        """
        self._check_open()
        if not isinstance(name, str) or not name:
            raise ValueError(f"attachment name {name!r} is not a non-empty string")
        data = json.dumps(doc, indent=2, allow_nan=False).encode() + b"\n"
        self._writer.add_attachment(create_time=time.time_ns(), log_time=self.start_ns + self._last_ns, name=name,
                                    media_type="application/json", data=data)

    def metadata(self, name: str, data: dict) -> None:
        """Add an MCAP metadata record ``name`` (str keys; str values, others stored as their JSON text).

        ``smores.run`` is reserved: :meth:`close` writes it.
        """
        self._check_open()
        if not isinstance(name, str) or not name or name == RUN_METADATA:
            raise ValueError(f"metadata name {name!r} is empty or reserved")
        record = {}
        for key, value in data.items():
            if not isinstance(key, str):
                raise ValueError(f"metadata {name}: key {key!r} is not a string")  # noqa: TRY004 - as for bad values
            record[key] = value if isinstance(value, str) else json.dumps(value, allow_nan=False)
        self._writer.add_metadata(name, record)

    # -- life cycle

    def _run_record(self) -> dict:
        ids = sorted(self._ids.values(), key=id_key)
        helpers = sorted((self._ids[h] for h in self._helpers), key=id_key)
        return {"format": "smores.runlog/1", "ids": json.dumps(ids), "helpers": json.dumps(helpers),
                "module_width": repr(self.module_width), "start_ns": str(self.start_ns),
                "keepalive": repr(self._keep / 1e9), "smores": __version__}

    def _write_held(self) -> None:
        """Every signal's last skipped sample, so each channel ends at its last sample's time."""
        for topic, signal in self._signals.items():
            held = signal.held()
            if held is None:
                continue
            at, values = held
            if topic.endswith("/pose"):
                self._write(topic, "foxglove.PoseInFrame", at, self._pose_bytes(at, *values))
            else:
                self._write(topic, "smores.ModuleCommand", at, self._command_bytes(at, values))
        by_time: dict[int, list] = {}
        for (kind, _), signal in self._named.items():
            held = signal.held() if kind == "tf" else None
            if held is not None:
                by_time.setdefault(held[0], []).append(self._transform_text(held[0], signal.name, *held[1]))
        self._write_transforms(by_time)

    def close(self) -> None:
        """Write the held samples, finalise the MCAP (summary, indexes) and rename it to ``path``; idempotent.

        If finalising fails the temporary file is removed and the error raised.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._write_held()
            for schema_name in list(self._batches):
                self._flush_batch(schema_name)
            self._writer.add_metadata(RUN_METADATA, self._run_record())
            self._writer.finish()
            self._file.flush()
            if self._tmp is not None:
                os.fsync(self._file.fileno())
            self._file.close()
            if self._tmp is not None:
                os.replace(self._tmp, self.path)
        except BaseException:
            self._file.close()
            if self._tmp is not None:
                self._tmp.unlink(missing_ok=True)
            raise

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False
