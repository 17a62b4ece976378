"""Write topologies and floor poses as the user-facing YAML files (``examples/*/topology.yaml``, ``poses.yaml``).

The layout is the examples': top-level keys in block style, one flow mapping
per connection or pose.  Every key and value is rendered by PyYAML's safe
dumper in flow context, so ids and names are quoted exactly when they must be
(``'1'`` stays a string, ``1`` an integer) and floats are written with
``repr``: :func:`smores_cli.io.files.load_topology` and
:func:`~smores_cli.io.files.load_poses` read back exactly what was written.
"""

from __future__ import annotations

import yaml

from smores_cli.core import Floor, Poses, Topology

__all__ = ["poses_yaml", "topology_yaml"]


def _pair(key, value) -> str:
    """``key: value`` with both in YAML flow style (``{key: value}`` without its braces)."""
    text = yaml.safe_dump({key: value}, default_flow_style=True, sort_keys=False, width=float("inf"),
                          allow_unicode=True).rstrip("\n")
    return text[1:-1]


def _header(header: str | None) -> list:
    return [f"# {line}".rstrip() for line in header.splitlines()] if header else []


def topology_yaml(t: Topology, header: str | None = None) -> str:
    """A topology as YAML text (schema ``schemas/topology.schema.json``).

    Parameters
    ----------
    t : Topology
        Written with its name, module width (metres), modules and connections
        in order; faces by full name; ``orientation`` only where it is set.
        Dropped connections (``--spanning-tree``) are not written.
    header : str, optional
        Comment lines put first (e.g. how the file was generated).
    """
    lines = _header(header)
    lines += [_pair("name", str(t.name)), _pair("module_width", float(t.module_width)),
              _pair("modules", list(t.modules))]
    if not t.connections:
        lines.append("connections: []")
    else:
        lines.append("connections:")
        for c in t.connections:
            row = {"a": c.a, "face_a": c.face_a.value, "b": c.b, "face_b": c.face_b.value}
            if c.orientation is not None:
                row["orientation"] = int(c.orientation)
            lines.append("  - " + _pair("c", row)[len("c: "):])
    return "\n".join(lines) + "\n"


def _block(label: str, poses: Poses) -> list:
    if not len(poses):
        return [f"{label}: {{}}"]
    return [f"{label}:"] + ["  " + _pair(m, {"x": float(x), "y": float(y), "theta": float(th)})
                            for m, (x, y, th) in zip(poses.ids, poses.array)]


def poses_yaml(floor: Floor, header: str | None = None) -> str:
    """Floor poses as YAML text (schema ``schemas/poses.schema.json``): ``modules:`` then, if any, ``helpers:``.

    Parameters
    ----------
    floor : Floor
        Poses ``x, y`` (metres) and ``theta`` (radians), in id order as given.
    header : str, optional
        Comment lines put first.
    """
    lines = _header(header) + _block("modules", floor.modules)
    if len(floor.helpers):
        lines += _block("helpers", floor.helpers)
    return "\n".join(lines) + "\n"
