"""JSON Schemas (2020-12) of every smores file format, checked before semantic checks.

The schemas live in the repository's top-level ``schemas/`` folder.  jsonschema is
imported by the first :func:`check`, not with this module: the command line reads
its options' ranges from the schemas (:func:`schema`) without it.
"""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

from smores_cli.core import InputError

from .limits import shown_number
from .yaml_source import Source, field_path

__all__ = ["SCHEMA_DIR", "check", "schema"]

SCHEMA_DIR = Path(__file__).resolve().parents[2] / "schemas"


@cache
def schema(name: str) -> dict:
    """The schema ``schemas/<name>.schema.json``."""
    return json.loads((SCHEMA_DIR / f"{name}.schema.json").read_text())


@cache
def _validator(name: str):
    import jsonschema

    cls = jsonschema.validators.validator_for(schema(name))
    return cls(schema(name), format_checker=cls.FORMAT_CHECKER)


def _path_of(data, path) -> str:
    out, node = "", data
    for key in path:
        out = field_path(out, key, isinstance(node, list))
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            node = None
    return out


_TYPE_WORDS = {"object": "a mapping", "array": "a list", "number": "a number", "integer": "an integer",
               "string": "a string", "boolean": "true or false", "null": "null"}


def _shown(value) -> str:
    """A value as the user wrote it: YAML/JSON spelling for null and booleans, kinds for containers."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str) and len(value) > 80:
        return repr(value[:60] + "...") + f" ({len(value)} characters)"
    return shown_number(value)


_BOUND_WORDS = {"exclusiveMinimum": "greater than", "minimum": "at least", "maximum": "at most",
                "exclusiveMaximum": "less than"}


def _range(node: dict) -> str:
    """The range a schema node allows: ``from 0.001 to 10``, ``at least 0``, ``greater than 0 and at most 1``,
    ``greater than 0 (from 0.001 to 10)``."""
    if "minimum" in node and "maximum" in node:
        span = f"from {node['minimum']} to {node['maximum']}"
        return f"greater than {node['exclusiveMinimum']} ({span})" if "exclusiveMinimum" in node else span
    return " and ".join(f"{word} {node[k]}" for k, word in _BOUND_WORDS.items() if k in node)


def _explain(err) -> tuple[str, str | None]:
    v, inst = err.validator, err.instance
    shown = _shown(inst)
    desc = err.schema.get("description") if isinstance(err.schema, dict) else None
    if v == "type":
        want = err.validator_value
        want = [want] if isinstance(want, str) else list(want)
        return f"{shown} has the wrong type", " or ".join(_TYPE_WORDS.get(t, t) for t in want)
    if v == "enum":
        return f"{shown} is not allowed", desc or "one of " + ", ".join(map(_shown, err.validator_value))
    if v == "pattern":  # the description says what the pattern allows, in words
        return f"{shown} is not allowed", desc or f"text matching {err.validator_value}"
    if v == "const":
        return f"{shown} is not allowed", _shown(err.validator_value)
    if v == "required":
        missing = err.message.split("'")[1] if "'" in err.message else err.message
        return f"missing field {missing!r}", None
    if v == "additionalProperties":
        known = err.schema.get("properties", {})
        extra = [k for k in inst if k not in known] if isinstance(inst, dict) else []
        what = f"unknown field {extra[0]!r}" if extra else "unknown field(s)"
        return what, "only " + ", ".join(sorted(known))
    if v in _BOUND_WORDS:
        unit = f", {desc}" if desc else ""
        kind = "an integer" if err.schema.get("type") == "integer" else "a number"
        what = "is not a finite number" if isinstance(inst, float) and math.isinf(inst) else "is out of range"
        return f"{shown} {what}", f"{kind} {_range(err.schema)}{unit}"
    if v in ("minItems", "maxItems"):
        word = {"minItems": "at least", "maxItems": "at most"}[v]
        return f"{shown} has {len(inst)} item(s)", f"{word} {err.validator_value}"
    if v in ("minProperties", "maxProperties"):
        word = {"minProperties": "at least", "maxProperties": "at most"}[v]
        return f"{shown} has {len(inst)} entries", f"{word} {err.validator_value}"
    return err.message, desc


_ROUTE_BOUND = 1_000_000  # |t| s, |x| m, |y| m, |theta| rad of a route row: far beyond any plan, never overflowing
_ROUTES = {"type": "object", "additionalProperties": {"type": "array", "minItems": 1, "items": {
    "type": "array", "minItems": 4, "maxItems": 4,
    "items": {"type": "number", "minimum": -_ROUTE_BOUND, "maximum": _ROUTE_BOUND}}}}
"""The schema of a plan's ``routes`` (but its description) that :func:`_without_rows` tests by itself."""

_NUMBER = frozenset((int, float))  # what JSON numbers load as; bool is not a JSON number


def _without_rows(data, name: str):
    """``data`` with each route cut to its first row, if every row meets the schema's ``routes``, else None.

    jsonschema takes tens of microseconds a row (seconds for a 1000-module plan, a minute for 10,000
    modules); this is the same test of ``_ROUTES`` in a plain loop.  Used only where the schema's ``routes``
    is exactly ``_ROUTES`` and nothing else in it looks at the routes, so the rest is validated as before.
    """
    sub = schema(name).get("properties", {}).get("routes")
    if not isinstance(sub, dict) or {k: v for k, v in sub.items() if k != "description"} != _ROUTES \
            or not isinstance(data, dict) or type(data.get("routes")) is not dict:
        return None
    number, bound = _NUMBER, _ROUTE_BOUND
    for rows in data["routes"].values():
        if type(rows) is not list or not rows:
            return None
        for row in rows:
            if type(row) is not list or len(row) != 4 or type(row[0]) not in number or type(row[1]) not in number \
                    or type(row[2]) not in number or type(row[3]) not in number \
                    or not (-bound <= row[0] <= bound and -bound <= row[1] <= bound and -bound <= row[2] <= bound
                            and -bound <= row[3] <= bound):
                return None
    return {**data, "routes": {k: rows[:1] for k, rows in data["routes"].items()}}


def check(data, name: str, source: Source, within: str = "") -> None:
    """Validate ``data`` against schema ``name``; ``within`` is where ``data`` sits in its document (e.g.
    ``deploy`` for a plan's deploy phase), the prefix of the fields named.

    Raises
    ------
    InputError
        For the most relevant violation, with its field path and line.
    """
    import jsonschema.exceptions

    light = _without_rows(data, name)
    err = jsonschema.exceptions.best_match(_validator(name).iter_errors(data if light is None else light))
    if err is not None and light is not None:  # reported as the whole document reads
        err = jsonschema.exceptions.best_match(_validator(name).iter_errors(data))
    if err is None:
        return
    path = list(err.absolute_path)
    message, expected = _explain(err)
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        # point at the first unknown key itself, so its line is the one shown
        extra = [k for k in err.instance if k not in err.schema.get("properties", {})]
        path += extra[:1]
    field = _path_of(data, path) or None
    if within:
        field = f"{within}.{field}" if field else within
    line = None
    if not path:  # the whole document is at fault
        line = source.lines.get("")
        if err.validator == "type":
            message = "the file is empty" if data is None else f"the file holds {_shown(data)}"
    raise source.locate(InputError(message, field=field, line=line, expected=expected))
