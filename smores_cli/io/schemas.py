"""JSON Schemas (2020-12) of every smores file format, checked before semantic checks.

The schemas live in the repository's top-level ``schemas/`` folder.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import jsonschema

from ..errors import InputError
from .yaml_source import Source, field_path

__all__ = ["SCHEMA_DIR", "schema", "check"]

SCHEMA_DIR = Path(__file__).resolve().parents[2] / "schemas"


@lru_cache(maxsize=None)
def schema(name: str) -> dict:
    """The schema ``schemas/<name>.schema.json``."""
    return json.loads((SCHEMA_DIR / f"{name}.schema.json").read_text())


@lru_cache(maxsize=None)
def _validator(name: str):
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


def _explain(err) -> tuple[str, str | None]:
    v, inst = err.validator, err.instance
    shown = repr(inst) if not isinstance(inst, (dict, list)) else type(inst).__name__.replace("dict", "a mapping").replace("list", "a list")
    if v == "type":
        want = err.validator_value
        want = " or ".join(want) if isinstance(want, list) else want
        want = {"object": "a mapping", "array": "a list"}.get(want, want)
        return f"{shown} has the wrong type", str(want)
    if v == "enum":
        return f"{shown} is not allowed", "one of " + ", ".join(map(str, err.validator_value))
    if v == "const":
        return f"{shown} is not allowed", repr(err.validator_value)
    if v == "required":
        missing = err.message.split("'")[1] if "'" in err.message else err.message
        return f"missing field {missing!r}", None
    if v == "additionalProperties":
        return err.message.replace("Additional properties are not allowed", "unknown field(s)"), \
            "only " + ", ".join(sorted(err.schema.get("properties", {})))
    if v in ("exclusiveMinimum", "minimum", "maximum", "exclusiveMaximum"):
        word = {"exclusiveMinimum": "greater than", "minimum": "at least", "maximum": "at most",
                "exclusiveMaximum": "less than"}[v]
        return f"{shown} is out of range", f"a number {word} {err.validator_value}"
    desc = err.schema.get("description") if isinstance(err.schema, dict) else None
    return err.message, desc


def check(data, name: str, source: Source) -> None:
    """Validate ``data`` against schema ``name``.

    Raises
    ------
    InputError
        For the most relevant violation, with its field path and line.
    """
    err = jsonschema.exceptions.best_match(_validator(name).iter_errors(data))
    if err is None:
        return
    path = list(err.absolute_path)
    field = _path_of(data, path) or None
    message, expected = _explain(err)
    raise source.locate(InputError(message, field=field, expected=expected))
