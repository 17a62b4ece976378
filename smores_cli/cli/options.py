"""Checks of option values that click's types leave to the command: one error line each, as for a file."""

from __future__ import annotations

import math

from smores_cli.core import InputError

__all__ = ["finite"]


def finite(ctx, param, value):
    """A click callback refusing NaN and infinities: click's number ranges let NaN through (every comparison
    with it is false) and an infinity where a range has no bound."""
    if value is not None and not math.isfinite(value):
        raise InputError(f"{value} is not a finite number", field=max(param.opts, key=len),
                         expected="a finite number")
    return value
