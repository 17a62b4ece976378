"""The experiment commands: ``generate topology``, ``generate poses`` and ``batch``.

``generate`` writes random valid instances in the input formats; ``batch``
runs an experiment file's plans (and simulations) on a local pool or a Dask
cluster into a results folder.  Each command imports what it runs on when it runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from smores_cli.experiments import SHAPES

from .common import MODULE_WIDTH, FilePath, Progress, call_core, emit_text, input_path, schema_range

__all__ = ["batch", "generate"]


@click.command()
@click.argument("experiment_file", metavar="EXPERIMENT", type=input_path)
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local pool [default: 1, the runs run in this process]; with "
                   "--scheduler, the most runs on the cluster at a time [default: all].")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run on the Dask cluster whose scheduler listens here (tcp://host:port) instead of locally.")
@click.option("-o", "--output", type=FilePath(file_okay=False, writable=True), default=None,
              help="The results folder [default: results/<experiment name>/].")
@click.option("--retry-failed", is_flag=True, help="Also run again the runs that finished failed.")
def batch(experiment_file, jobs, scheduler, output, retry_failed):
    """Run an experiment: plans (and simulations) of its instances x seeds x noise levels x schedule modes.

    Every run's files land in RESULTS/<run id>/; then RESULTS/results.csv (one row per run) and
    RESULTS/summary.md.  Finished runs are skipped when the batch is run again (resume).  Exits 0
    when every run has its row, failed runs included (counted on stderr); 1 for a bad experiment
    file, results folder or scheduler; 130 when interrupted (rerun to resume).
    """
    from smores_cli.experiment_runs import execute_run
    from smores_cli.experiments import Interrupted, load_experiment, run_batch

    experiment = load_experiment(experiment_file)
    out = output if output is not None else str(Path("results") / experiment.name)
    try:
        with Progress(f"{experiment.name}: runs") as progress:
            result = run_batch(experiment, out, jobs=jobs, scheduler=scheduler, retry_failed=retry_failed,
                               progress=progress, fn=execute_run)
    except Interrupted as exc:
        click.echo(f"smores: interrupted: {exc.done} of {exc.total} runs finished; run the same command to "
                   f"resume", err=True)
        sys.exit(130)
    for row in result.failed[:10]:
        why = ": ".join(x for x in (row.get("error"), row.get("message")) if x)
        click.echo(f"smores: warning: run {row['run_id']} failed: {why}", err=True)
    if len(result.failed) > 10:
        click.echo(f"smores: warning: {len(result.failed) - 10} more runs failed (see {result.csv_path})", err=True)
    ok = len(result.rows) - len(result.failed)
    click.echo(f"smores: {experiment.name}: {len(result.rows)} runs ({result.ran} run now, {result.skipped} "
               f"finished before), {ok} succeeded, {len(result.failed)} failed: {result.csv_path}", err=True)




_yaml_output_option = click.option("-o", "--output", type=FilePath(dir_okay=False, writable=True), default=None,
                                   help="Write the YAML here (atomically) instead of stdout.")


def _floor_range(*path: str):
    """The range of a generated floor's setting in ``schemas/experiment.schema.json``."""
    return schema_range("experiment", "$defs", "floor", "properties", *path)


@click.group()
def generate():
    """Write random valid instances as YAML: a target topology, or floor poses for one."""


@generate.command("topology")
@click.option("--modules", "n", type=schema_range("experiment", "$defs", "instance", "properties", "generate",
                                                  "properties", "modules", "oneOf", 0), required=True, help="Number of modules N (ids 0..N-1).")
@click.option("--shape", type=click.Choice(SHAPES), default="tree", show_default=True,
              help="tree: random; snake: a chain; star: up to 4 straight arms; grid-tree: a spanning tree of a "
                   "near-square block.")
@click.option("--lr-faces", is_flag=True,
              help="Let added modules mate with LEFT/RIGHT too (such docks need helpers when planning); "
                   "default TOP/BOTTOM only.")
@click.option("--module-width", type=MODULE_WIDTH, default=0.08, show_default=True,
              help="Module width w, m.")
@click.option("--seed", type=schema_range("experiment", "$defs", "seed"), required=True, help="Seed: equal arguments, equal output.")
@_yaml_output_option
def generate_topology_command(n, shape, lr_faces, module_width, seed, output):
    """A random topology satisfying Definition 1, with open approach lanes, rooted (Algorithm 1) at module 0."""
    from smores_cli.experiments import generate_topology
    from smores_cli.io import topology_yaml

    topology = generate_topology(n, seed, shape=shape, lr_faces=lr_faces, module_width=module_width)
    how = (f"smores generate topology --modules {n} --shape {shape}{' --lr-faces' if lr_faces else ''} "
           f"--module-width {module_width!r} --seed {seed}")
    emit_text(topology_yaml(topology, header=f"Generated by: {how}"), output)


@generate.command("poses")
@click.argument("topology", type=input_path)
@click.option("--spread", type=_floor_range("spread", "oneOf", 0), required=True,
              help="Side of the square (centred on the origin) the centres are drawn in, m.")
@click.option("--min-gap", type=_floor_range("min_gap"), required=True,
              help="Least gap between the circles round two modules, m: centres w*sqrt(2) + this apart.")
@click.option("--seed", type=schema_range("experiment", "$defs", "seed"), required=True, help="Seed: equal arguments, equal output.")
@click.option("--helpers", type=_floor_range("helpers"), default=0, show_default=True,
              help="Number of helping modules, ids H0, H1, ...")
@_yaml_output_option
def generate_poses_command(topology, spread, min_gap, seed, helpers, output):
    """Random floor poses for the modules of TOPOLOGY (and helpers), uniform in a square, kept apart."""
    from smores_cli.core import MAX_FLOOR_EXTENT, InputError, check_structure
    from smores_cli.experiments import generate_floor
    from smores_cli.io import load_topology, poses_yaml

    top, src = load_topology(topology)
    top = call_core(check_structure, top, True, sources={"topology": src})
    widest = MAX_FLOOR_EXTENT * top.module_width
    if spread > widest:
        raise InputError(f"a floor {spread:g} m wide could not be planned", field="spread",
                         expected=f"at most {MAX_FLOOR_EXTENT} module widths ({widest:g} m)")
    floor = generate_floor(top, spread, min_gap, seed, helpers)  # its errors are about the options, not the file
    how = " ".join(["smores generate poses", topology, f"--spread {spread!r}",
                    f"--min-gap {min_gap!r}", f"--seed {seed}", f"--helpers {helpers}"])
    emit_text(poses_yaml(floor, header=f"Generated by: {how}"), output)
