"""The ``smores`` command line: parse, load, call one core function, serialise, set the exit code.

Every JSON-emitting command writes to stdout or, with ``-o FILE``, atomically
to a file.  A user's mistake is one line on stderr and exit code 1; usage
errors exit 2 (click's default).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from . import __version__
from .errors import InputError, SmoresError
from .io import documents as docs
from .io.files import load_json, load_poses, load_topology
from .io.output import dumps, write_text
from .io.summary import summary_text
from .planning import assign_checked, plan as plan_core, sequence_plan
from .validation import validate as validate_core

__all__ = ["main"]


class _Cli(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SmoresError as err:
            click.echo("smores: error: " + " ".join(err.one_line().splitlines()), err=True)
            ctx.exit(1)


def _core(fn, *args, sources: dict, **kwargs):
    """Call a core function; give its errors the file and line of the input they blame."""
    try:
        return fn(*args, **kwargs)
    except SmoresError as err:
        src = sources.get(err.subject) or (next(iter(sources.values())) if len(sources) == 1 else None)
        raise (src.locate(err) if src is not None and err.file is None else err) from None


def _emit(doc: dict, output):
    try:
        write_text(dumps(doc), output)
    except OSError as exc:
        if output in (None, "-"):
            raise
        detail, culprit = exc.strerror or str(exc), exc.filename
        if culprit is not None and not Path(culprit).name.startswith(f".{Path(output).name}."):  # not our temp file
            detail += f": {culprit}"
        raise InputError(f"cannot write: {detail}", file=output, expected="a writable file path") from None


def _warn_dropped(topology):
    for c in topology.dropped:
        click.echo(f"smores: warning: dropped loop-closing connection {c.a!r}.{c.face_a.value} - "
                   f"{c.b!r}.{c.face_b.value} (--spanning-tree)", err=True)


output_option = click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
                             help="Write the JSON here (atomically) instead of stdout.")
spanning_option = click.option("--spanning-tree", is_flag=True,
                               help="Drop connections that close loops (reported) instead of rejecting the topology.")
input_path = click.Path(dir_okay=False, allow_dash=True)


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="smores")
def main():
    """Plan the parallel self-assembly of SMORES-EP modular robots.

    Liu, Lin, Kim, Yim, "SMORES-EP, a Modular Robot with Parallel
    Self-assembly", Autonomous Robots 2022.
    """


@main.command()
@click.argument("topology", type=input_path)
@click.option("--poses", type=input_path, default=None, help="Also check a poses file against the topology.")
@spanning_option
@output_option
def validate(topology, poses, spanning_tree, output):
    """Check a topology (tree, faces, Definition 1) and optionally a poses file."""
    top, src = load_topology(topology)
    if poses is None:
        unfolding = _core(validate_core, top, spanning_tree, sources={"topology": src})
        floor = None
    else:
        floor, psrc = load_poses(poses)
        unfolding = _core(plan_core, top, floor, spanning_tree, sources={"topology": src, "poses": psrc}).assignment.unfolding
    _warn_dropped(unfolding.topology)
    _emit(docs.validation_document(unfolding, floor), output)


@main.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def root(topology, spanning_tree, output):
    """Find the root module tau (Algorithm 1) and print CN^v(c) for every module and face."""
    top, src = load_topology(topology)
    unfolding = _core(validate_core, top, spanning_tree, sources={"topology": src})
    _emit(docs.root_document(unfolding), output)


@main.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def unfold(topology, spanning_tree, output):
    """Unfold the topology onto the plane from its root (Eq. 2): smores.unfolded/1."""
    top, src = load_topology(topology)
    unfolding = _core(validate_core, top, spanning_tree, sources={"topology": src})
    _warn_dropped(unfolding.topology)
    _emit(docs.unfolded_document(unfolding), output)


@main.command()
@click.argument("unfolded", type=input_path)
@click.option("--poses", type=input_path, required=True, help="Initial poses of the free modules (YAML).")
@output_option
def assign(unfolded, poses, output):
    """Assign each physical module a target (Eq. 3, Kuhn-Munkres): smores.assigned/1."""
    doc, dsrc = load_json(unfolded, "unfolded", formats=(docs.UNFOLDED,))
    floor, psrc = load_poses(poses)
    unfolding = _core(docs.read_unfolding, doc, sources={"topology": dsrc})
    assignment = _core(assign_checked, unfolding, floor, sources={"topology": dsrc, "poses": psrc})
    _emit(docs.assigned_document(assignment), output)


@main.command()
@click.argument("assigned", type=input_path)
@output_option
def sequence(assigned, output):
    """Sequence docking actions in parallel groups (Algorithm 2): smores.plan/1."""
    doc, src = load_json(assigned, "assigned", formats=(docs.ASSIGNED, docs.PLAN))
    assignment = _core(docs.read_assignment, doc, sources={"topology": src})
    plan = _core(sequence_plan, assignment, sources={"topology": src, "poses": src})
    _emit(docs.plan_document(plan), output)


@main.command()
@click.argument("topology", type=input_path)
@click.argument("poses", type=input_path)
@spanning_option
@output_option
def plan(topology, poses, spanning_tree, output):
    """Plan a self-assembly: validate, root, unfold, assign, sequence -> smores.plan/1."""
    top, tsrc = load_topology(topology)
    floor, psrc = load_poses(poses)
    result = _core(plan_core, top, floor, spanning_tree, sources={"topology": tsrc, "poses": psrc})
    _warn_dropped(result.assignment.unfolding.topology)
    _emit(docs.plan_document(result), output)


@main.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
def summary(plan_file):
    """Print a short human summary of a plan (text, not JSON)."""
    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    click.echo(summary_text(doc))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
