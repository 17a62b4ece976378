"""Load the user's YAML files (topology, poses) and smores' JSON documents."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import parse_face
from ..model import Connection, Floor, Poses, Topology
from .schemas import check
from .yaml_source import Source, parse_yaml

__all__ = ["DEFAULT_MODULE_WIDTH", "read_text", "load_topology", "load_poses", "load_json"]

DEFAULT_MODULE_WIDTH = 0.08
"""w, metres: an SMORES-EP module is an 80 mm cube (Sec. 3)."""


def read_text(path: str) -> tuple[str, str]:
    """Read a file, or standard input for ``-``; returns ``(text, display name)``."""
    if path == "-":
        return sys.stdin.read(), "<stdin>"
    try:
        return Path(path).read_text(encoding="utf-8"), path
    except FileNotFoundError:
        raise InputError("no such file", file=path) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a file", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", file=path) from None


def _load_yaml_file(path: str, schema_name: str):
    text, name = read_text(path)
    data, source = parse_yaml(text, name)
    check(data, schema_name, source)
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
    default_name = Path(source.file).parent.name if source.file != "<stdin>" else "topology"
    topology = Topology(
        name=str(data.get("name", default_name)),
        module_width=float(data.get("module_width", DEFAULT_MODULE_WIDTH)),
        modules=tuple(data["modules"]),
        connections=tuple(connections),
    )
    return topology, source


def _poses(block: dict, group: str, source: Source) -> Poses:
    ids, rows = [], []
    for m, p in (block or {}).items():
        if isinstance(m, bool) or not isinstance(m, (int, str)):
            raise source.locate(InputError(f"{m!r} is not a module id", field=f"{group}.{m}",
                                           expected="an integer or a string"))
        ids.append(m)
        rows.append([float(p["x"]), float(p["y"]), float(p["theta"])])
    return Poses(tuple(ids), np.array(rows, dtype=float).reshape(len(ids), 3))


def load_poses(path: str) -> tuple[Floor, Source]:
    """Parse and schema-check a poses YAML file (``modules:`` and optional ``helpers:``)."""
    data, source = _load_yaml_file(path, "poses")
    floor = Floor(modules=_poses(data["modules"], "modules", source),
                  helpers=_poses(data.get("helpers"), "helpers", source))
    return floor, source


def _reject_constant(name):
    raise ValueError(name)


def load_json(path: str, schema_name: str | None = None, formats: tuple = ()) -> tuple[dict, Source]:
    """Read a smores JSON document, check its ``format`` and schema."""
    text, name = read_text(path)
    source = Source(name)
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as exc:
        line = getattr(exc, "lineno", None)
        raise InputError(f"not valid JSON: {exc}", file=name, line=line) from None
    if not isinstance(doc, dict):
        raise InputError("not a smores document (a JSON object was expected)", file=name)
    if formats and doc.get("format") not in formats:
        raise InputError(f"format {doc.get('format')!r} is not one this command reads", file=name,
                         field="format", expected=" or ".join(formats))
    if schema_name:
        check(doc, schema_name, source)
    return doc, source

