"""``python -m smores_cli``: the ``smores`` command line, for when the console script is not on the PATH."""

from smores_cli.cli import main

main(prog_name="smores")
