"""Read YAML keeping the line of every field, so errors can point at it."""

from __future__ import annotations

from dataclasses import dataclass, field

import yaml

from ..errors import InputError

__all__ = ["Source", "field_path", "parse_yaml"]

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present: 5x faster, same marks


def field_path(parent: str, key, in_list: bool) -> str:
    """Extend a field path: ``connections`` + 2 -> ``connections[2]``; ``modules`` + 0 -> ``modules.0``."""
    if in_list:
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


@dataclass(frozen=True)
class Source:
    """Where a document came from: its file name and the 1-based line of each field path."""

    file: str
    lines: dict = field(default_factory=dict)

    def line_of(self, field_name: str | None) -> int | None:
        """Line of ``field_name`` or of its nearest enclosing field that has one."""
        name = field_name or ""
        while name:
            if name in self.lines:
                return self.lines[name]
            cut = max(name.rfind("."), name.rfind("["))
            name = name[:cut] if cut > 0 else ""
        return None

    def locate(self, err):
        """``err`` with this file and the field's line filled in."""
        return err.located(file=self.file, line=self.line_of(err.field))


def parse_yaml(text: str, file: str):
    """Parse YAML text.

    Returns
    -------
    (data, Source)
        Plain Python data and the line of every field path.

    Raises
    ------
    InputError
        On a syntax error (with its line) or a key given twice.
    """
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        lines = {}
        data = None if node is None else _convert(loader, node, "", lines)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise InputError(f"YAML syntax error: {exc.problem or exc.context}", file=file,
                         line=mark.line + 1 if mark else None) from None
    except yaml.YAMLError as exc:
        raise InputError(f"YAML error: {exc}", file=file) from None
    finally:
        loader.dispose()
    return data, Source(file, lines)


def _convert(loader, node, path, lines):
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        out = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if isinstance(key, (list, dict)):
                raise InputError("a mapping key must be a scalar", file=None, line=key_node.start_mark.line + 1)
            sub = field_path(path, key, False)
            if key in out:
                raise yaml.constructor.ConstructorError(None, None, f"key {key!r} given twice", key_node.start_mark)
            lines[sub] = key_node.start_mark.line + 1
            out[key] = _convert(loader, value_node, sub, lines)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_convert(loader, item, field_path(path, i, True), lines) for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)
