"""The execution commands: ``simulate`` (PyBullet), ``emulate`` and ``execute`` (modules over UDP), ``plot``.

``simulate`` and ``execute`` run a routed plan through the same executive and
write the same ``smores.report/1`` and MCAP log; ``plot`` draws a run log, or
the ``results.csv`` of ``smores batch``.  Each command imports the loaders, the
worlds and the plots it uses (scipy, PyBullet, matplotlib) when it runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from smores_cli.core import ExecutionError, InputError, SmoresError

from .common import (
    MODULE_WIDTH,
    FilePath,
    FiniteRange,
    Progress,
    call_core,
    emit,
    input_path,
    output_option,
    schema_range,
)

__all__ = ["emulate", "execute", "plot", "simulate"]

SEED = schema_range("experiment", "$defs", "seed")
"""A seed option: 0 to 2^32 - 1, as an experiment's seeds (numpy refuses a negative one)."""
MAX_TIME = schema_range("experiment", "properties", "max_time")
"""``--max-time``: greater than 0 and at most a day (86,400 s), as an experiment's ``max_time``."""
POSE_NOISE, HEADING_NOISE = (schema_range("experiment", "properties", "noise", "items", "properties", k)
                             for k in ("pose", "heading"))
"""``--pose-noise`` (m) and ``--heading-noise`` (rad): 0 to 1, as an experiment's noise levels."""


def _key(key_file, read_key):
    """The shared key of ``--key-file`` (None without one); a device or a huge file is refused unread."""
    if key_file is None:
        return None
    from smores_cli.io import check_key_file

    check_key_file(key_file)
    return read_key(key_file)


@click.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@click.option("--log", "log_path", type=FilePath(dir_okay=False, writable=True), default=None,
              help="Write the run to this MCAP file (Foxglove-readable).")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the motion-capture noise.")
@click.option("--pose-noise", type=POSE_NOISE, default=0.0, show_default=True,
              help="Motion-capture position noise (standard deviation), m, at most 1.")
@click.option("--heading-noise", type=HEADING_NOISE, default=0.0, show_default=True,
              help="Motion-capture heading noise (standard deviation), rad, at most 1.")
@click.option("--max-time", type=MAX_TIME, default=None,
              help="Simulated seconds before the run stops as failed, at most a day [default: 3 x the planned "
                   "makespan + 120].")
@click.option("--gui", is_flag=True, help="Open PyBullet's viewer (needs a display).")
@click.option("--engine", type=click.Choice(["pybullet", "ideal"]), default="pybullet", show_default=True,
              help="pybullet: contact physics; ideal: exact Eq. 4 kinematics and ideal connectors, no contacts "
                   "(very large runs), through the same executive.")
@output_option
def simulate(plan_file, log_path, seed, pose_noise, heading_noise, max_time, gui, engine, output):
    """Run a routed plan in a simulation (PyBullet, or the ideal fleet); print a smores.report/1 report.

    Exits 0 only if every dock happened and the connections held equal the target topology's.
    """
    from smores_cli.execution import simulate as simulate_core
    from smores_cli.io import documents as docs
    from smores_cli.io import load_json

    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    plan = call_core(docs.read_plan, doc, sources={"topology": src})
    with Progress("simulating") as progress:
        report = call_core(simulate_core, plan, doc, seed=seed, pose_noise=pose_noise, heading_noise=heading_noise,
                       max_time=max_time, gui=gui, log_path=log_path, progress=progress, engine=engine,
                       sources={"topology": src})
    emit(report, output)
    if not report["success"]:
        click.echo(f"smores: error: {src.file}: simulation failed: {report['message']}", err=True)
        sys.exit(1)


@click.command()
@click.argument("poses_file", metavar="[POSES]", type=input_path, required=False)
@click.option("--plan", "plan_file", type=input_path, default=None,
              help="Instead of POSES: the modules and helpers where this plan starts, holding a "
                   "reconfiguration's initial connections.")
@click.option("--fleet-out", required=True, type=FilePath(dir_okay=False, writable=True),
              help="Write the fleet file (where each module and the motion capture listen) once serving.")
@click.option("--bind", default="127.0.0.1", show_default=True, help="Address the virtual modules listen on.")
@click.option("--base-port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="Module i (in id order) on N + i, the motion capture on N + the count; 0: any free ports.")
@click.option("--loss", type=FiniteRange(0, 1, max_open=True), default=0.0, show_default=True,
              help="Probability that a datagram in or out is lost.")
@click.option("--latency", type=FiniteRange(min=0), default=0.0, show_default=True,
              help="Delay of every datagram in or out, s.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the packet loss.")
@click.option("--state-out", type=FilePath(dir_okay=False, writable=True), default=None,
              help="On SIGINT/SIGTERM, write the final poses and connections here (JSON).")
@click.option("--key-file", type=input_path, default=None,
              help="Shared key: refuse commands that are not signed with it (HMAC-SHA256).")
@click.option("--module-width", type=MODULE_WIDTH, default=0.08, show_default=True,
              help="Module width w, m (with --plan: the plan's).")
def emulate(poses_file, plan_file, fleet_out, bind, base_port, loss, latency, seed, state_out, key_file,
            module_width):
    """Stand in for the modules: one virtual module per id of POSES (or of --plan) over UDP, until SIGINT/SIGTERM.

    Differential-drive kinematics, ideal EP-Faces with the simulator's area of acceptance, the 250 ms
    wheel watchdog, and a motion-capture stream of their poses (docs/protocol.md).  With --plan the modules
    start where the plan has them and, for a reconfiguration (smores reconfigure), docked as its initial
    structure.
    """
    from smores_cli.core import check_poses
    from smores_cli.execution import floor_poses, read_key, serve
    from smores_cli.io import documents as docs
    from smores_cli.io import load_json, load_poses

    if (poses_file is None) == (plan_file is None):
        raise click.UsageError("give either POSES or --plan PLAN")
    connections = ()
    if plan_file is not None:
        doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
        plan = call_core(docs.read_plan, doc, sources={"topology": src})
        floor = plan.assignment.floor
        connections, _ = call_core(docs.read_initial_connections, doc, plan, sources={"topology": src})
        module_width = plan.assignment.unfolding.topology.module_width
    else:
        floor, src = load_poses(poses_file)
    call_core(check_poses, floor, module_width, sources={"poses": src})  # plan's rule: ids, spacing, overlaps
    poses = floor_poses(floor)
    key = _key(key_file, read_key)
    serve(poses, floor.helpers.ids, fleet_out=fleet_out, state_out=state_out, bind=bind, base_port=base_port,
          loss=loss, latency=latency, seed=seed, key=key, module_width=module_width, connections=connections)


@click.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@click.option("--fleet", "fleet_file", required=True, type=input_path,
              help="The fleet file: modules: {id: {host, port}}, mocap: {host, port}.")
@click.option("--log", "log_path", type=FilePath(dir_okay=False, writable=True), default=None,
              help="Write the run to this MCAP file (Foxglove-readable).")
@click.option("--key-file", type=input_path, default=None, help="Shared key: sign every datagram with it.")
@click.option("--max-time", type=MAX_TIME, default=None,
              help="Seconds before the run stops as failed, at most a day [default: 3 x the planned makespan "
                   "+ 120].")
@output_option
def execute(plan_file, fleet_file, log_path, key_file, max_time, output):
    """Run a routed plan on the modules of a fleet over UDP; print a smores.report/1 report.

    The same executive and log as smores simulate.  Exits 0 only if every dock happened and the
    connections held equal the target topology's; a module that stops answering or loses its
    motion-capture pose stops every module, ends the log and exits 1.
    """
    from smores_cli.execution import execute_on_fleet, read_key
    from smores_cli.io import documents as docs
    from smores_cli.io import load_fleet, load_json

    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    plan = call_core(docs.read_plan, doc, sources={"topology": src})
    fleet_doc, fsrc = load_fleet(fleet_file)
    key = _key(key_file, read_key)
    with Progress("executing") as progress:
        try:
            report = call_core(execute_on_fleet, plan, doc, fleet_doc, key=key, log_path=log_path, max_time=max_time,
                               progress=progress, fleet_file=fsrc.file, fleet_source=fsrc,
                               warn=lambda text: click.echo(f"smores: warning: {fsrc.file}: {text}", err=True),
                               sources={"topology": src})
        except ExecutionError as err:  # the fleet did not come up or stopped answering: the fleet file's
            raise (err if err.file not in (None, src.file) else ExecutionError(
                err.message, file=fsrc.file, field=err.field, expected=err.expected)) from None
    emit(report, output)
    if not report["success"]:
        click.echo(f"smores: error: {fsrc.file}: execution failed: {report['message']}", err=True)
        sys.exit(1)


@click.command()
@click.argument("run_file", metavar="RUN.mcap|results.csv", type=FilePath(dir_okay=False))
@click.option("--kind", type=click.Choice(["paths", "alignment", "timeline", "joints", "scaling", "makespan"]), default=None,
              help="For a run log: paths, every module's path (Fig. 9/14/17, the default); alignment, pose "
                   "adjustment and approach (Fig. 12); timeline, a Gantt chart of the join, the actions and "
                   "the helpers' pickups; joints, a deploy phase's joint angles and torques.  For results.csv of smores "
                   "batch: makespan, per instance, paper vs pipelined schedule (the default); scaling, planning "
                   "time vs modules, log-log, with fitted slopes.")
@click.option("-o", "--output", type=FilePath(dir_okay=False, writable=True), required=True,
              help="The PNG to write (atomically).")
def plot(run_file, kind, output):
    """Plot a run logged by smores simulate or smores execute, or the results.csv of smores batch."""
    from smores_cli.io import RESULT_KINDS, plot_results, plot_run

    try:
        if Path(run_file).suffix.lower() == ".csv":
            from smores_cli.experiments import parse_results_csv
            from smores_cli.io import read_text

            kind = kind or "makespan"
            if kind not in RESULT_KINDS:
                raise InputError(f"--kind {kind} draws a run log (.mcap), not a results.csv", file=run_file,
                                 field="--kind", expected="scaling or makespan for results.csv")
            text, name = read_text(run_file)
            plot_results(parse_results_csv(text, name), kind, output)
            return
        from smores_cli.io import read_run

        kind = kind or "paths"
        if kind in RESULT_KINDS:
            raise InputError(f"--kind {kind} draws the results.csv of smores batch, not a run log", file=run_file,
                             field="--kind", expected="paths, alignment, timeline or joints for a run log")
        plot_run(read_run(run_file), kind, output)
    except SmoresError as err:  # what the figure lacks is the input's fault: name the path given
        raise err.located(file=run_file) from None
