"""The ``smores`` command line (a thin shell): parse, load, call one use case or core function, serialise,
set the exit code.

Every JSON-emitting command writes to stdout or, with ``-o FILE``, atomically
to a file.  A user's mistake is one line on stderr and exit code 1; usage
errors exit 2 (click's default).  The commands live in one module per group:
:mod:`~smores_cli.cli.planning_commands`,
:mod:`~smores_cli.cli.execution_commands` and
:mod:`~smores_cli.cli.experiment_commands`.

Only the command that runs is imported (with numpy, scipy, jsonschema and the
rest of what it needs): ``smores --version`` imports none of them, and
``smores --help`` lists the commands from their modules' source without
importing them.
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util

import click

from smores_cli import __version__

__all__ = ["COMMANDS", "SmoresGroup", "main"]

COMMANDS = {
    **dict.fromkeys(["assign", "check", "deploy", "plan", "reconfigure", "root", "route", "sequence", "summary",
                     "unfold", "validate"], "planning_commands"),
    **dict.fromkeys(["emulate", "execute", "plot", "simulate"], "execution_commands"),
    **dict.fromkeys(["batch", "generate"], "experiment_commands"),
}
"""``command name -> the module of this package that defines it`` (as the function of that name, in its
``__all__``)."""


class SmoresGroup(click.Group):
    """The ``smores`` group: loads a command from its module on first use (:data:`COMMANDS`); a
    :class:`~smores_cli.core.SmoresError` is one line on stderr and exit 1, never a traceback."""

    def list_commands(self, ctx):
        return sorted(set(self.commands) | set(COMMANDS))

    def get_command(self, ctx, cmd_name):
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            module = importlib.import_module(f"{__name__}.{COMMANDS[cmd_name]}")
            self.add_command(getattr(module, cmd_name))
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx, formatter):
        """Click's command list, each command's line from its help text read from its module's source
        (:func:`_help_texts`) unless the command is loaded already or its source cannot be read."""
        listed = []
        for name in self.list_commands(ctx):
            help_text = None if name in self.commands else _help_texts(COMMANDS[name]).get(name)
            listed.append(click.Command(name, help=help_text) if help_text is not None
                          else self.get_command(ctx, name))
        click.Group.format_commands(click.Group(commands=listed), ctx, formatter)

    def invoke(self, ctx):
        from smores_cli.core import SmoresError

        try:
            return super().invoke(ctx)
        except SmoresError as err:
            click.echo("smores: error: " + " ".join(err.one_line().splitlines()), err=True)
            ctx.exit(1)


@functools.cache
def _help_texts(module: str) -> dict:
    """``function name -> docstring`` of the top-level functions of command module ``module``, parsed from its
    source (``{}`` when there is none to read); only those decorated with the bare name's ``click.command``
    or ``click.group`` without a ``help`` or ``short_help`` of their own."""
    spec = importlib.util.find_spec(f"{__name__}.{module}")
    if spec is None or spec.loader is None or not str(spec.origin).endswith(".py"):
        return {}
    try:
        source = spec.loader.get_source(spec.name)
    except (ImportError, OSError):
        return {}
    out = {}
    for node in ast.parse(source or "").body:
        if isinstance(node, ast.FunctionDef) and any(_plain_command(d) for d in node.decorator_list):
            out[node.name] = ast.get_docstring(node)
    return out


def _plain_command(decorator) -> bool:
    """Whether ``decorator`` is ``@click.command()`` or ``@click.group()`` with no name or help of its own."""
    return (isinstance(decorator, ast.Call) and isinstance(decorator.func, ast.Attribute)
            and isinstance(decorator.func.value, ast.Name) and decorator.func.value.id == "click"
            and decorator.func.attr in ("command", "group") and not decorator.args
            and not any(k.arg in ("name", "help", "short_help", "hidden", "deprecated", "cls")
                        for k in decorator.keywords))


@click.group(cls=SmoresGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="smores")
def main():
    """Plan the parallel self-assembly of SMORES-EP modular robots.

    Liu, Lin, Kim, Yim, "SMORES-EP, a Modular Robot with Parallel
    Self-assembly", Autonomous Robots 2022.
    """
