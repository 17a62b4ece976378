"""The limits of what smores reads, checked once at load (``docs/formats.md``, "Limits").

Whatever a file holds, reading it takes bounded time and memory: a file is
read only up to its size limit, a YAML document's aliases may not expand it
past :data:`MAX_ALIAS_NODES` nodes, no document nests deeper than
:data:`MAX_DEPTH`, and every number is finite and fits 64 bits
(:func:`check_values`).  The physical ranges of each field (module width,
coordinates, headings, counts, seeds) are in the JSON Schemas under
``schemas/``.
"""

from __future__ import annotations

import math

from smores_cli.core import InputError

__all__ = ["MAX_ALIAS_NODES", "MAX_DEPTH", "MAX_DOCUMENT_BYTES", "MAX_INT", "MAX_TEXT_BYTES", "check_values",
           "shown_number", "size_text"]

MAX_TEXT_BYTES = 16 * 2**20
"""Bytes of a YAML input (topology, poses, fleet, experiment) or of a ``results.csv``: 16 MiB (a topology of
10,000 modules is about 0.6 MB)."""

MAX_DOCUMENT_BYTES = 256 * 2**20
"""Bytes of a JSON document smores wrote (a routed plan of 5,000 modules is about 50 MB): 256 MiB."""

MAX_DEPTH = 64
"""Levels a YAML or JSON document may nest (smores' own formats use at most 6)."""

MAX_ALIAS_NODES = 10_000
"""Nodes that YAML aliases (``*name``, ``<<: *name``) may add to a document by repeating what they name."""

MAX_INT = 2**63 - 1
"""Largest magnitude of an integer anywhere in a file: a 64-bit signed integer."""


def size_text(n: int) -> str:
    """A byte count for messages: ``16 MiB``, ``2.5 KiB``."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


def shown_number(value) -> str:
    """A number as a message shows it: digits of a huge integer are counted, not printed."""
    if isinstance(value, int) and abs(value) > 10**20:
        return f"an integer of {len(str(abs(value)))} digits"
    return repr(value)


def _problem(value, depth: int) -> str | None:
    """What is wrong with one value at ``depth`` (None when nothing is)."""
    t = type(value)
    if t is float:
        return None if math.isfinite(value) else "nan"
    if t is int:
        return None if -MAX_INT <= value <= MAX_INT else "int"
    if (t is dict or t is list) and depth >= MAX_DEPTH:
        return "deep"
    return None


def _has_problem(data) -> bool:
    """Whether :func:`check_values` would refuse ``data``: one fast pass, no paths built."""
    if _problem(data, 0):
        return True
    stack = [(data, 1)] if type(data) in (dict, list) else []
    while stack:
        node, depth = stack.pop()
        if type(node) is dict:
            values = node.values()
            if any(type(k) is not str and _problem(k, depth) for k in node):
                return True
        else:
            values = node
        for v in values:
            t = type(v)
            if t is dict or t is list:
                if depth >= MAX_DEPTH:
                    return True
                stack.append((v, depth + 1))
            elif (t is float or t is int) and _problem(v, depth):
                return True
    return False


def check_values(data, source, path_of) -> None:
    """Check every number of parsed ``data`` (finite floats, integers within :data:`MAX_INT`) and its nesting.

    Parameters
    ----------
    data : object
        Plain data from YAML or JSON (dicts, lists, scalars).
    source : Source
        Where ``data`` came from, to name the file and line.
    path_of : callable
        ``path_of(parent, key, in_list) -> str``, the field-path builder of the errors
        (:func:`smores_cli.io.yaml_source.field_path`).

    Raises
    ------
    InputError
        Naming the field: a NaN or infinite number, an integer beyond 64 bits, nesting deeper than
        :data:`MAX_DEPTH`.
    """
    if not _has_problem(data):
        return
    stack = [(data, "", 0)]  # depth first, in document order, naming the first value at fault
    while stack:
        node, path, depth = stack.pop()
        problem = _problem(node, depth)
        field = path or None
        if problem == "deep":
            raise source.locate(InputError(f"the document nests deeper than {MAX_DEPTH} levels", field=field,
                                           expected=f"at most {MAX_DEPTH} levels"))
        if problem == "nan":
            raise source.locate(InputError(f"{node} is not a finite number", field=field, expected="a finite number"))
        if problem == "int":
            raise source.locate(InputError(f"{shown_number(node)} is too large", field=field,
                                           expected=f"an integer of at most 64 bits (|n| <= {MAX_INT})"))
        if isinstance(node, dict):
            children = [(k, path_of(path, k, False), depth + 1) for k in node if not isinstance(k, str)]
            children += [(v, path_of(path, k, False), depth + 1) for k, v in node.items()]
        elif isinstance(node, list):
            children = [(v, path_of(path, i, True), depth + 1) for i, v in enumerate(node)]
        else:
            continue
        stack.extend(reversed(children))
