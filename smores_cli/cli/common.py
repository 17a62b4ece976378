"""What every ``smores`` command shares: atomic output, warnings, common options, errors located in the input.

A :class:`~smores_cli.core.SmoresError` raised by a command becomes one line
on stderr, ``smores: error: FILE:LINE: FIELD: ... (expected ...)``, and exit
code 1 (:class:`~smores_cli.cli.SmoresGroup`); :func:`call_core` gives a core
error the file and YAML line of the input it blames.  Imported with the first
command module that runs, never by ``smores --help`` or ``--version``.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from pathlib import Path

import click

from smores_cli.core import SCHEDULES, InputError, Kinematics, SmoresError
from smores_cli.io import dumps, locate_error, schemas, write_text

__all__ = [
    "MODULE_WIDTH",
    "FilePath",
    "FiniteRange",
    "Progress",
    "call_core",
    "emit",
    "emit_text",
    "input_path",
    "output_option",
    "routing_options",
    "schema_range",
    "spanning_option",
    "warn_dropped",
]


def call_core(fn, *args, sources: dict, **kwargs):
    """Call a core function; give its errors the file and line of the input they blame."""
    try:
        return fn(*args, **kwargs)
    except SmoresError as err:
        raise locate_error(err, sources) from None


def emit(doc: dict, output):
    """Write a JSON document to stdout or atomically to ``output``."""
    emit_text(dumps(doc), output)


def emit_text(text: str, output):
    """Write ``text`` to stdout or atomically to ``output``; an unwritable path is an InputError."""
    try:
        write_text(text, output)
    except OSError as exc:
        if output in (None, "-"):
            raise
        detail, culprit = exc.strerror or str(exc), exc.filename
        if culprit is not None and not Path(culprit).name.startswith(f".{Path(output).name}."):  # not our temp file
            detail += f": {culprit}"
        raise InputError(f"cannot write: {detail}", file=output, expected="a writable file path") from None


def warn_dropped(topology):
    """One warning line per loop-closing connection that ``--spanning-tree`` dropped."""
    for c in topology.dropped:
        click.echo(f"smores: warning: dropped loop-closing connection {c.a!r}.{c.face_a.value} - "
                   f"{c.b!r}.{c.face_b.value} (--spanning-tree)", err=True)


class FilePath(click.Path):
    """click's :class:`~click.Path` whose refusals are a bad file like any other: one line, exit 1.

    A folder where a file goes (or a file where a folder goes), or an existing
    path that cannot be written, is an :class:`~smores_cli.core.InputError`
    naming the path and the option, as a missing or unreadable file is when it
    is read; not click's usage error (exit 2, four lines).
    """

    def convert(self, value, param, ctx):
        path = os.fsdecode(value)
        if not (self.allow_dash and path == "-"):
            field = None if param is None else (param.opts[-1] if isinstance(param, click.Option)
                                                 else param.human_readable_name)
            if not self.dir_okay and os.path.isdir(path):
                raise InputError("is a directory, not a file", file=path, field=field, expected="a file path")
            if not self.file_okay and os.path.exists(path) and not os.path.isdir(path):
                raise InputError("is a file, not a directory", file=path, field=field, expected="a directory path")
            try:
                return super().convert(value, param, ctx)
            except click.BadParameter as exc:
                raise InputError(exc.message, file=path, field=field) from None
        return super().convert(value, param, ctx)


output_option = click.option("-o", "--output", type=FilePath(dir_okay=False, writable=True), default=None,
                             help="Write the JSON here (atomically) instead of stdout.")
spanning_option = click.option("--spanning-tree", is_flag=True,
                               help="Drop connections that close loops (reported) instead of rejecting the topology.")
input_path = FilePath(dir_okay=False, allow_dash=True)


class FiniteRange(click.FloatRange):
    """click's :class:`~click.FloatRange` that also refuses NaN and infinities, as a bad value: one line, exit 1.

    click's ranges let NaN through (every comparison with it is false), and an
    infinity where the range has no bound; a value out of the range stays
    click's usage error (exit 2).
    """

    def convert(self, value, param, ctx):
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            raise InputError(f"{number} is not a finite number", expected="a finite number",
                             field=None if param is None else max(param.opts, key=len))
        return number


def schema_range(name: str, *path: str):
    """A click range type holding an option to the range of a field of schema ``name`` (``docs/formats.md``)."""
    node = schemas.schema(name)
    for key in path:
        node = node[key]
    lo = node.get("minimum", node.get("exclusiveMinimum"))
    kind = click.IntRange if node.get("type") == "integer" else FiniteRange
    return kind(lo, node.get("maximum"), min_open="exclusiveMinimum" in node)


MODULE_WIDTH = schema_range("topology", "properties", "module_width")
"""The module width of an option, m: the range of ``module_width`` in ``schemas/topology.schema.json``."""
_KIN = Kinematics()
_SCHEDULE = click.option(
    "--schedule", type=click.Choice(SCHEDULES), default="pipelined", show_default=True,
    help="paper: Algorithm 2's groups one after another; pipelined: travel early, dock as soon as the parent is "
         "in place.")


def _routes_flag(default: bool):
    return click.option("--routes/--no-routes", default=default, show_default=True,
                        help="Also plan collision-free routes and the timed docking schedule (--no-routes: "
                             "Algorithm 2's groups only).")


def _limit(name: str):
    return schema_range("experiment", "properties", "kinematics", "properties", name)


_LIMITS = [
    click.option("--speed", type=_limit("speed"), default=_KIN.speed, show_default=True,
                 help="Maximum linear speed, m/s."),
    click.option("--turn-rate", type=_limit("turn_rate"), default=_KIN.turn_rate,
                 show_default=True, help="Maximum turn rate, rad/s."),
    click.option("--approach-speed", type=_limit("approach_speed"), default=_KIN.approach_speed,
                 show_default=True, help="Speed of the final straight approach, m/s."),
    click.option("--dock-time", type=_limit("dock_time"), default=_KIN.dock_time, show_default=True,
                 help="Seconds from contact until docked."),
    click.option("--cell", type=_limit("cell"), default=_KIN.cell, show_default=True,
                 help="Routing grid cell, m (Sec. 6: 0.10)."),
]
CLEARANCE = click.option(
    "--clearance", type=FiniteRange(0.0, 0.1), default=_KIN.clearance, show_default=True,
    help="Metres a moving module keeps from docked modules away from its own docking (safety contract v2).")


class Progress:
    """``progress(done, total)`` for the router: a bar on stderr while routing, when stderr is a terminal."""

    def __init__(self, label: str):
        self.label, self.bar = label, None

    def __call__(self, done: int, total: int):
        if self.bar is None:
            if not sys.stderr.isatty():
                return
            self.bar = click.progressbar(length=total, label=self.label, file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(done - self.bar.pos)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)


def routing_options(fn=None, *, flag=True, default=True):
    """Add --schedule, the kinematic limits (Sec. 5.3.1) and, with ``flag``, --routes/--no-routes (on by
    ``default``); the command receives them as one ``routing`` dict, with a ``progress`` bar for the router."""
    if fn is None:
        return functools.partial(routing_options, flag=flag, default=default)

    @functools.wraps(fn)
    def wrapper(*args, schedule, speed, turn_rate, approach_speed, dock_time, cell, clearance, routes=True,
                **kwargs):
        from smores_cli.core import check_kinematics  # with the validation module's scipy, when a command runs

        kin = Kinematics(speed=speed, turn_rate=turn_rate, approach_speed=approach_speed, dock_time=dock_time,
                         cell=cell, clearance=clearance)
        try:
            check_kinematics(kin)
        except InputError as err:  # named as the planner names an impossible limit: the option's name
            raise InputError(err.message, field=err.field.replace("_", "-"), expected=err.expected) from None
        with Progress("routing") as progress:
            return fn(*args, routing={"routes": routes, "schedule": schedule, "kinematics": kin,
                                      "progress": progress}, **kwargs)

    for opt in reversed([_SCHEDULE] + ([_routes_flag(default)] if flag else []) + _LIMITS + [CLEARANCE]):
        wrapper = opt(wrapper)
    return wrapper
