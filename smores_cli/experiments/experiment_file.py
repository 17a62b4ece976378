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

from smores_cli.core import InputError, Kinematics, SmoresError, check_kinematics
from smores_cli.io import check_values, field_path, parse_yaml, read_text, schemas

from .experiment import Experiment, Text, expand

__all__ = ["MAX_RUNS", "load_experiment"]

MAX_RUNS = 100_000
"""Runs an experiment may expand to (instances x sizes x seeds x noise levels x modes): one folder each."""


def _display(path: Path) -> str:
    """``path`` relative to the working folder when it lies below it, else absolute."""
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive
        return str(path)
    return rel if not rel.startswith("..") else str(path)


def _folder(path: Path) -> str:
    """The name of the folder ``path`` is in, symbolic links followed where they lead somewhere."""
    try:
        return path.resolve().parent.name
    except (OSError, RuntimeError, ValueError):  # RuntimeError: a symbolic link loop (Python < 3.13)
        return Path(os.path.abspath(path)).parent.name


def _read(path: Path) -> Text:
    name = _display(path)
    try:
        text, _ = read_text(str(path), pipes=False)
    except SmoresError as err:
        return Text(name=name, text=None, error=err.one_line(), folder=_folder(path))
    return Text(name=name, text=text, folder=_folder(path))


def _count(value, default: int) -> int:
    """Seeds of a ``seeds:`` value (a list or ``{start, count}``)."""
    if value is None:
        return default
    return int(value["count"]) if isinstance(value, dict) else len(value)


def _check_seed_ranges(data: dict, source) -> None:
    """Refuse a ``seeds: {start, count}`` whose last seed passes the largest seed (the schema bounds each)."""
    top = schemas.schema("experiment")["$defs"]["seed"]["maximum"]
    blocks = [("seeds", data.get("seeds"))] + [(f"instances[{i}].seeds", inst.get("seeds"))
                                               for i, inst in enumerate(data["instances"])]
    for field, value in blocks:
        if isinstance(value, dict):
            start, count = int(value.get("start", 0)), int(value["count"])
            if start + count - 1 > top:
                raise source.locate(InputError(
                    f"{count} seeds from {start} go past {top}, the last seed", field=f"{field}.count",
                    expected=f"at most {top - start + 1} seeds from {start} (seeds are 0 to {top})"))


def _check_run_count(data: dict, source) -> None:
    """Refuse, before expanding it, an experiment of more than :data:`MAX_RUNS` runs (naming the instance
    that goes past the limit)."""
    seeds = _count(data.get("seeds"), 1)
    simulate = data.get("run") == "simulate"
    noise = len(data.get("noise") or [{}]) if simulate else 1
    modes = len(data.get("modes") or ["pipelined"])
    total = 0
    for i, inst in enumerate(data["instances"]):
        sizes = (inst.get("generate") or {}).get("modules", 1)
        routed = inst.get("routes", data.get("routes", True)) is not False
        total += (len(sizes) if isinstance(sizes, list) else 1) * _count(inst.get("seeds"), seeds) * noise * \
            (modes if routed else 1)
        if total > MAX_RUNS:
            raise source.locate(InputError(f"the experiment has more than {MAX_RUNS} runs by this instance "
                                           f"({total} so far)", field=f"instances[{i}]",
                                           expected=f"at most {MAX_RUNS} runs: fewer seeds, sizes, noise levels "
                                                    "or modes"))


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
        For an unreadable or malformed experiment file, with the file, line and field; for an experiment
        of more than :data:`MAX_RUNS` runs.
    """
    text, name = read_text(path)
    data, source = parse_yaml(text, name)
    schemas.check(data, "experiment", source)
    check_values(data, source, field_path)
    _check_seed_ranges(data, source)
    _check_run_count(data, source)
    try:
        check_kinematics(Kinematics(**{k: float(v) for k, v in (data.get("kinematics") or {}).items()}))
    except InputError as err:
        raise source.locate(InputError(err.message, field=f"kinematics.{err.field}", expected=err.expected)) from None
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
