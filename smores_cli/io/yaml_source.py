"""Read YAML keeping the line of every field, so errors can point at it."""

from __future__ import annotations

from dataclasses import dataclass, field

import yaml

from smores_cli.core import InputError

from .limits import MAX_ALIAS_NODES, MAX_DEPTH

__all__ = ["Source", "field_path", "locate_error", "parse_yaml", "yaml_text"]

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present: 5x faster, same marks


def field_path(parent: str, key, in_list: bool) -> str:
    """Extend a field path: ``connections`` + 2 -> ``connections[2]``; ``modules`` + 0 -> ``modules.0``; a key
    that is not a string is spelt as in YAML (``joints.null``, ``modules.true``)."""
    if in_list:
        return f"{parent}[{key}]"
    text = key if isinstance(key, str) else yaml_text(key)
    return f"{parent}.{text}" if parent else text


def yaml_text(value) -> str:
    """``value`` spelt as YAML writes it, for messages about a YAML file: ``null``, ``true``, ``1.5``, ``a``."""
    return yaml.safe_dump(value, default_flow_style=True, width=10**9).removesuffix("...\n").strip()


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


def locate_error(err, sources: dict):
    """``err`` with the file and YAML line of the input it blames, when it names neither.

    Parameters
    ----------
    err : SmoresError
        An error of the core; its ``subject`` (``"topology"``, ``"poses"``) says which input it is about.
    sources : dict
        ``subject -> Source`` of the inputs read; with a single source, that one is blamed whatever the subject.
    """
    src = sources.get(err.subject) or (next(iter(sources.values())) if len(sources) == 1 else None)
    return src.locate(err) if src is not None and err.file is None else err


def parse_yaml(text: str, file: str):
    """Parse YAML text.

    Returns
    -------
    (data, Source)
        Plain Python data and the line of every field path.

    Raises
    ------
    InputError
        On a syntax error (with its line), a key given twice, aliases that expand past
        :data:`~smores_cli.io.limits.MAX_ALIAS_NODES` nodes or nesting deeper than
        :data:`~smores_cli.io.limits.MAX_DEPTH` (its numbers are checked by
        :func:`~smores_cli.io.limits.check_values`, after the schema).
    """
    try:
        _check_shape(text)
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            lines = {}
            data = None if node is None else _convert(loader, node, "", lines)
        finally:
            loader.dispose()
    except InputError as err:
        raise err.located(file=file) from None
    except yaml.MarkedYAMLError as exc:
        raise _syntax_error(exc, text, file) from None
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow: PyYAML gives its position only
        raise InputError(f"YAML error: unacceptable character #x{exc.character:04x} at column "
                         f"{exc.position - text.rfind(chr(10), 0, exc.position)}", file=file,
                         line=text.count("\n", 0, exc.position) + 1,
                         expected="printable characters, tabs and line breaks") from None
    except yaml.YAMLError as exc:
        raise InputError(f"YAML error: {exc}", file=file) from None
    return data, Source(file, lines)


def _check_shape(text: str) -> None:
    """Refuse, from the event stream alone (no recursion, nothing expanded), a document nested deeper than
    :data:`MAX_DEPTH`, whose aliases would add more than :data:`MAX_ALIAS_NODES` nodes ("billion laughs"),
    or with an alias inside what it names (a loop)."""
    loader = _Loader(text)
    try:
        sizes = {}  # anchor -> nodes of what it names, its own aliases expanded
        open_anchors = {}  # anchor -> how many of the open collections it names (an alias to one is a loop)
        stack = []  # [anchor, nodes] of the open collections
        added = 0
        while loader.check_event():
            event = loader.get_event()
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                if len(stack) >= MAX_DEPTH:
                    raise InputError(f"the document nests deeper than {MAX_DEPTH} levels",
                                     line=event.start_mark.line + 1, expected=f"at most {MAX_DEPTH} levels")
                stack.append([event.anchor, 1])
                if event.anchor is not None:
                    open_anchors[event.anchor] = open_anchors.get(event.anchor, 0) + 1
                continue
            if isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                anchor, nodes = stack.pop()
                if anchor is not None:
                    open_anchors[anchor] -= 1
            elif isinstance(event, yaml.ScalarEvent):
                anchor, nodes = event.anchor, 1
            elif isinstance(event, yaml.AliasEvent):
                if open_anchors.get(event.anchor):
                    raise InputError(f"YAML alias *{event.anchor} is inside what it names: the document would "
                                     "be infinite", line=event.start_mark.line + 1,
                                     expected="aliases of what is already complete")
                anchor, nodes = None, sizes.get(event.anchor, 1)
                added += nodes
                if added > MAX_ALIAS_NODES:
                    raise InputError(f"YAML aliases expand the document by more than {MAX_ALIAS_NODES} nodes "
                                     f"(*{event.anchor} here)", line=event.start_mark.line + 1,
                                     expected=f"aliases that add at most {MAX_ALIAS_NODES} nodes")
            else:
                continue
            if anchor is not None:
                sizes[anchor] = nodes
            if stack:
                stack[-1][1] += nodes
    finally:
        loader.dispose()


def _syntax_error(exc, text: str, file: str) -> InputError:
    """One line for a PyYAML error: the problem, what was being parsed, and the most useful line.

    PyYAML reports an unclosed bracket or quote at the end of the stream (often
    a line past the last one); the line where the construct started is then
    the one to show.
    """
    problem, context = exc.problem, exc.context
    pmark, cmark = exc.problem_mark, exc.context_mark
    mark = pmark or cmark
    if pmark is not None and cmark is not None and _only_blank_after(text, pmark):
        mark = cmark
    if context and problem:
        where = f" (line {cmark.line + 1})" if cmark is not None and cmark.line != mark.line else ""
        message = f"{context}{where}: {problem}"
    else:
        message = problem or context or str(exc)
    return InputError(f"YAML syntax error: {message}", file=file, line=mark.line + 1 if mark else None)


def _only_blank_after(text: str, mark) -> bool:
    """True when nothing but white space follows ``mark`` (line/column based, loader independent)."""
    rows = text.split("\n")
    if mark.line >= len(rows):
        return True
    return not (rows[mark.line][mark.column:] + "".join(rows[mark.line + 1:])).strip()


_PLAIN_TAGS = {yaml.MappingNode: "tag:yaml.org,2002:map", yaml.SequenceNode: "tag:yaml.org,2002:seq"}


def _convert(loader, node, path, lines):
    lines.setdefault(path, node.start_mark.line + 1)
    plain = _PLAIN_TAGS.get(type(node))
    if plain is not None and node.tag != plain:
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        raise InputError(f"YAML tag {tag} is not supported here", field=path or None,
                         line=node.start_mark.line + 1, expected="a plain mapping or list")
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        out = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if isinstance(key, (list, dict)):
                raise InputError("a mapping key must be a scalar, not a list or mapping", field=path or None,
                                 line=key_node.start_mark.line + 1, expected="a plain key such as a module id")
            sub = field_path(path, key, False)
            if key in out:  # also 1 and true, 0 and -0.0: equal keys of a Python dict
                other = next((k for k in out if k is key or k == key), key)  # a NaN is only itself
                also = lines.get(field_path(path, other, False))
                what = "is given twice" if repr(other) == repr(key) else f"is the same key as {other!r}"
                raise InputError(f"key {key!r} {what} (also line {also})", field=sub,
                                 line=key_node.start_mark.line + 1, expected="each key once")
            lines[sub] = key_node.start_mark.line + 1
            out[key] = _convert(loader, value_node, sub, lines)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_convert(loader, item, field_path(path, i, True), lines) for i, item in enumerate(node.value)]
    try:
        return loader.construct_object(node, deep=True)
    except ValueError:  # an integer of thousands of digits (Python's int-to-str limit)
        raise InputError(f"an integer of {len(node.value)} digits is too large", field=path or None,
                         line=node.start_mark.line + 1, expected="an integer of at most 64 bits") from None
