"""The ``smores`` command line (a thin shell): parse, load, call one use case or core function, serialise,
set the exit code.

Every JSON-emitting command writes to stdout or, with ``-o FILE``, atomically
to a file.  A user's mistake is one line on stderr and exit code 1; usage
errors exit 2 (click's default).  The commands live in one module per group:
:mod:`~smores_cli.cli.planning_commands`,
:mod:`~smores_cli.cli.execution_commands` and
:mod:`~smores_cli.cli.experiment_commands`.
"""

from __future__ import annotations

import click

from smores_cli import __version__

from . import execution_commands, experiment_commands, planning_commands
from .common import SmoresGroup

__all__ = ["main"]


@click.group(cls=SmoresGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="smores")
def main():
    """Plan the parallel self-assembly of SMORES-EP modular robots.

    Liu, Lin, Kim, Yim, "SMORES-EP, a Modular Robot with Parallel
    Self-assembly", Autonomous Robots 2022.
    """


for _module in (planning_commands, execution_commands, experiment_commands):
    for _name in _module.__all__:
        main.add_command(getattr(_module, _name))
