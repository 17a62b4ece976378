"""The MCAP run log's writer: :class:`RunLog`, what ``smores simulate --log`` and ``smores execute --log`` record.

The topics, schemas and encodings are those of :mod:`.records`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Self

from mcap.writer import Writer

from smores_cli import __version__
from smores_cli.core import id_key

from ..files import DEFAULT_MODULE_WIDTH
from ..output import special_file
from .records import (
    _DOCKED_COLOR,
    _ENCODER,
    _FREE_COLOR,
    _HELPER_COLOR,
    _KIND_TEXT,
    _LABEL_COLOR,
    _NS,
    EVENTS_TOPIC,
    RUN_METADATA,
    SCENE_TOPIC,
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
            self._writer = Writer(self._file)
            self._writer.start(profile="", library=f"smores {__version__}")
        except BaseException:
            self._file.close()
            if self._tmp is not None:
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
        self._last_ns = max(self._last_ns, ns)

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
                raise ValueError(f"metadata {name}: key {key!r} is not a string")  # noqa: TRY004 - as for bad values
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


# --------------------------------------------------------------------------- reader

