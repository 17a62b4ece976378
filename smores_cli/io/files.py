"""Load the user's YAML files (topology, poses) and smores' JSON documents."""

from __future__ import annotations

import json
import math
import os
import stat
import sys
from pathlib import Path

import numpy as np

from smores_cli.core import Connection, Floor, InputError, JointAngles, Poses, Topology, check_id, parse_face

from .limits import MAX_DEPTH, MAX_DOCUMENT_BYTES, MAX_TEXT_BYTES, check_values, size_text
from .schemas import check
from .yaml_source import Source, field_path, parse_yaml, yaml_text

__all__ = ["DEFAULT_MODULE_WIDTH", "check_key_file", "load_fleet", "load_json", "load_poses", "load_topology",
           "read_text", "wrap_heading"]

DEFAULT_MODULE_WIDTH = 0.08
"""w, metres: an SMORES-EP module is an 80 mm cube (Sec. 3)."""


def read_text(path: str, limit: int = MAX_TEXT_BYTES, pipes: bool = True) -> tuple[str, str]:
    """Read a file, or standard input for ``-``; returns ``(text, display name)``.

    Parameters
    ----------
    path : str
        A regular file, a pipe, or ``-`` for standard input; devices (``/dev/zero``) are refused.
    limit : int
        The most bytes accepted (:data:`~smores_cli.io.limits.MAX_TEXT_BYTES`); only that much is ever read.
    pipes : bool
        Whether a named pipe (``<(command)``) is accepted; a path written in a file (an experiment's
        instances) must name a regular file, since a pipe nobody writes to would wait forever.

    Raises
    ------
    InputError
        Naming the file: missing, a folder or a device, longer than ``limit``, not UTF-8, unreadable.
    """
    name = "<stdin>" if path == "-" else path
    try:
        if path == "-":
            stream = getattr(sys.stdin, "buffer", None)
            if stream is None:  # a text stream (tests): already decoded
                text = sys.stdin.read(limit + 1)
                return _within(text, len(text.encode("utf-8")), limit, name), name
            return _decoded(_within(stream.read(limit + 1), None, limit, name), name), name
        _refuse_special(path, pipes, "a regular file" + (", a pipe or - for standard input" if pipes else ""))
        with open(path, "rb") as fh:
            return _decoded(_within(fh.read(limit + 1), None, limit, name), name), name
    except FileNotFoundError:
        raise InputError("no such file", file=name) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a file", file=name) from None
    except (OSError, ValueError) as exc:  # ValueError: a path with a NUL byte
        raise InputError(f"cannot read: {getattr(exc, 'strerror', None) or exc}", file=name) from None


def check_key_file(path: str, limit: int = 4096) -> None:
    """Refuse a key file that cannot be a key: a device or folder, or a regular file over ``limit`` bytes.

    Raises
    ------
    InputError
        Naming the file (a missing or unreadable one is left to the reader of the key).
    """
    try:
        info = _refuse_special(path, True, "a file holding the shared key")
    except (OSError, ValueError):
        return
    if stat.S_ISREG(info.st_mode) and info.st_size > limit:
        raise InputError(f"the key file is larger than {size_text(limit)}", file=path,
                         expected="a file holding the shared key")


def _refuse_special(path: str, pipes: bool, expected: str) -> os.stat_result:
    """``os.stat(path)`` of a regular file (or a named pipe, with ``pipes``); a folder or device is an error."""
    info = os.stat(path)
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(path)
    if not (stat.S_ISREG(info.st_mode) or (pipes and stat.S_ISFIFO(info.st_mode))):
        kinds = "a device or socket" if pipes else "a device, socket or pipe"
        raise InputError(f"not a regular file ({kinds})", file=path, expected=expected)
    return info


def _within(data, size: int | None, limit: int, name: str):
    """``data`` (read up to ``limit + 1`` bytes) when it is at most ``limit`` bytes long."""
    if (len(data) if size is None else size) > limit:
        raise InputError(f"the file is larger than {size_text(limit)}", file=name,
                         expected=f"at most {size_text(limit)} (docs/formats.md, Limits)")
    return data


def _decoded(data: bytes, name: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})", file=name,
                         expected="a UTF-8 text file") from None


def _load_yaml_file(path: str, schema_name: str):
    text, name = read_text(path)
    data, source = parse_yaml(text, name)
    check(data, schema_name, source)
    check_values(data, source, field_path)
    return data, source


def load_topology(path: str) -> tuple[Topology, Source]:
    """Parse and schema-check a topology YAML file (format in README)."""
    data, source = _load_yaml_file(path, "topology")
    connections = []
    for i, c in enumerate(data.get("connections") or []):
        faces = []
        for side in ("face_a", "face_b"):
            try:
                faces.append(parse_face(c[side]))
            except ValueError:  # schema already restricts the spelling; belt and braces
                raise source.locate(InputError(f"unknown face {c[side]!r}", field=f"connections[{i}].{side}",
                                               expected="TOP, BOTTOM, LEFT, RIGHT or T, B, L, R")) from None
        connections.append(Connection(c["a"], faces[0], c["b"], faces[1], c.get("orientation")))
    stem = Path(source.file).stem
    default_name = "topology" if source.file == "<stdin>" else (
        Path(source.file).resolve().parent.name if stem == "topology" else stem)
    topology = Topology(
        name=str(data.get("name", default_name)),
        module_width=float(data.get("module_width", DEFAULT_MODULE_WIDTH)),
        modules=tuple(data["modules"]),
        connections=tuple(connections),
        joints=_joints(data.get("joints"), data["modules"], source),
    )
    return topology, source


def _joints(block, modules, source: Source) -> tuple:
    """The working pose ``joints: {module: {pan, tilt, left, right}}`` as ``((module, JointAngles), ...)``; a key
    names the module whose id has the same text (``1`` and ``'1'`` alike); omitted angles are 0."""
    if not block:
        return ()
    by_text = {str(m): m for m in modules if isinstance(m, (int, str)) and not isinstance(m, bool)}
    out = []
    for key, angles in block.items():
        _module_key(key, "joints", source)
        out.append((by_text.get(str(key), key), JointAngles(**{k: float(v) for k, v in (angles or {}).items()})))
    return tuple(out)


def _module_key(key, parent: str, source: Source) -> str:
    """The field path of mapping key ``key`` under ``parent``, which must be a module id (an integer or a
    string; ``true``, ``null`` and ``1.5`` are refused, spelt as YAML spells them)."""
    field = field_path(parent, key, False)
    if isinstance(key, bool) or not isinstance(key, (int, str)):
        raise source.locate(InputError(f"{yaml_text(key)} is not a module id", field=field,
                                       expected="an integer or a string"))
    return field


def _poses(block: dict, group: str, source: Source) -> Poses:
    ids, rows = [], []
    for m, p in (block or {}).items():
        _module_key(m, group, source)
        ids.append(m)
        rows.append([float(p["x"]), float(p["y"]), wrap_heading(float(p["theta"]))])
    return Poses(tuple(ids), np.array(rows, dtype=float).reshape(len(ids), 3))


def wrap_heading(theta: float) -> float:
    """A heading wrapped to (-pi, pi], radians (exactly: ``math.remainder``)."""
    wrapped = math.remainder(theta, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def load_poses(path: str) -> tuple[Floor, Source]:
    """Parse and schema-check a poses YAML file (``modules:`` and optional ``helpers:``); headings are wrapped
    to (-pi, pi] (:func:`wrap_heading`)."""
    data, source = _load_yaml_file(path, "poses")
    floor = Floor(modules=_poses(data["modules"], "modules", source),
                  helpers=_poses(data.get("helpers"), "helpers", source))
    return floor, source


class _NonFiniteNumber(ValueError):
    pass


def _reject_constant(name):
    raise _NonFiniteNumber(name)


class _DuplicateKey(ValueError):
    pass


def _unique_keys(pairs):
    """A JSON object as a dict, refusing a key given twice (as the YAML loader does)."""
    out = dict(pairs)
    if len(out) != len(pairs):
        seen = set()
        for key, _ in pairs:
            if key in seen:
                raise _DuplicateKey(key)
            seen.add(key)
    return out


_SCHEMA_OF_FORMAT = {"smores.unfolded/1": "unfolded", "smores.assigned/1": "assigned", "smores.plan/1": "plan",
                     "smores.deploy/1": "deploy"}
"""The schema of each document format, so a command that reads several formats checks each by its own."""


def load_fleet(path: str) -> tuple[dict, Source]:
    """Parse and schema-check a fleet YAML file (``modules: {id: {host, port}}``, ``mocap: {host, port}``); ids
    as in a poses file: integers or strings (:func:`smores_cli.core.check_id`), ``1`` and ``'1'`` the same id on
    the wire; ports are integers (the schema lets ``9.0`` through)."""
    data, source = _load_yaml_file(path, "fleet")
    names = {}
    for m, where in data["modules"].items():
        field = _module_key(m, "modules", source)
        try:
            check_id(m, field, "fleet")
            if str(m) in names:
                raise InputError(f"module id {m!r} clashes with module id {names[str(m)]!r}", field=field,
                                 expected="distinct ids (1 and '1' count as the same)")
            names[str(m)] = m
        except InputError as err:
            raise source.locate(err) from None
        _integer_port(where, f"{field}.port", source)
    _integer_port(data["mocap"], "mocap.port", source)
    return data, source


def _integer_port(endpoint: dict, field: str, source: Source) -> None:
    port = endpoint["port"]
    if not isinstance(port, int):  # 9.0: an integer to JSON Schema, not to a socket
        raise source.locate(InputError(f"{port!r} has the wrong type", field=field, expected="an integer"))


def load_json(path: str, schema_name: str | None = None, formats: tuple = ()) -> tuple[dict, Source]:
    """Read a smores JSON document, check its ``format`` and schema."""
    text, name = read_text(path, MAX_DOCUMENT_BYTES)
    source = Source(name)
    try:
        doc = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} (column {exc.colno})", file=name, line=exc.lineno,
                         expected="a smores JSON document") from None
    except _NonFiniteNumber as exc:
        raise InputError(f"not valid JSON: {exc} is not a JSON number", file=name,
                         expected="finite numbers only") from None
    except _DuplicateKey as exc:
        raise InputError(f"key {exc.args[0]!r} is given twice in one object", file=name, expected="each key once") from None
    except RecursionError:
        raise InputError(f"the document nests deeper than {MAX_DEPTH} levels", file=name,
                         expected=f"at most {MAX_DEPTH} levels") from None
    except ValueError as exc:  # an integer too long to convert (Python's int-to-str limit)
        why = "an integer of thousands of digits" if "digits" in str(exc) else str(exc)
        raise InputError(f"not valid JSON: {why}", file=name, expected="integers of at most 64 bits") from None
    check_values(doc, source, field_path)
    if not isinstance(doc, dict):
        kind = {list: "a JSON array", str: "a JSON string", bool: "a JSON boolean", type(None): "JSON null"}
        raise InputError(f"the file holds {kind.get(type(doc), 'a JSON number')}, not a smores document", file=name,
                         expected="a JSON object with a 'format' field")
    if formats and doc.get("format") not in formats:
        what = f"{doc['format']!r} is not a format this command reads" if "format" in doc else "missing field 'format'"
        raise InputError(what, file=name, field="format", expected=" or ".join(formats))
    if schema_name:
        check(doc, _SCHEMA_OF_FORMAT.get(doc.get("format"), schema_name) if formats else schema_name, source)
        if isinstance(doc.get("deploy"), dict) and doc.get("format") == "smores.plan/1":  # a plan's deploy phase
            check(doc["deploy"], "deploy", source, within="deploy")
    return doc, source

