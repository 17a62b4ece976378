"""Load a ``smores batch`` experiment file (YAML, ``schemas/experiment.schema.json``).

Paths in the file are relative to its folder.  The instance files are read
here, once, and their contents shipped with every run
(:class:`smores_cli.experiments.experiment.Text`), so workers need only the package.  A
file that cannot be read is not an error of the experiment: the runs that
need it fail, each recorded as a row naming the file.
"""

from __future__ import annotations

import os
from pathlib import Path

from smores_cli.core import SmoresError
from smores_cli.io import parse_yaml, read_text, schemas

from .experiment import Experiment, Text, expand

__all__ = ["load_experiment"]


def _display(path: Path) -> str:
    """``path`` relative to the working folder when it lies below it, else absolute."""
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive
        return str(path)
    return rel if not rel.startswith("..") else str(path)


def _read(path: Path) -> Text:
    name = _display(path)
    try:
        text, _ = read_text(str(path))
    except SmoresError as err:
        return Text(name=name, text=None, error=err.one_line(), folder=path.resolve().parent.name)
    return Text(name=name, text=text, folder=path.resolve().parent.name)


def load_experiment(path: str) -> Experiment:
    """Parse, schema-check and expand an experiment file.

    Parameters
    ----------
    path : str
        The experiment YAML file.

    Returns
    -------
    Experiment
        Its runs, in order (:func:`smores_cli.experiments.experiment.expand`); its name
        defaults to the file's stem.

    Raises
    ------
    InputError
        For an unreadable or malformed experiment file, with the file, line and field.
    """
    text, name = read_text(path)
    data, source = parse_yaml(text, name)
    schemas.check(data, "experiment", source)
    base = Path(path).resolve().parent
    files = {}
    for i, inst in enumerate(data["instances"]):
        for key in ("topology", "poses"):
            if isinstance(inst.get(key), str):
                files[f"instances[{i}].{key}"] = _read(base / inst[key])
    try:
        return expand(data, Path(name).stem, files)
    except SmoresError as err:
        raise source.locate(err) from None
