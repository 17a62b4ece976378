"""The ``smores`` command line: parse, load, call one core function, serialise, set the exit code.

Every JSON-emitting command writes to stdout or, with ``-o FILE``, atomically
to a file.  A user's mistake is one line on stderr and exit code 1; usage
errors exit 2 (click's default).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import click

from . import __version__
from .errors import InputError, SmoresError
from .io import documents as docs
from .io.files import load_fleet, load_json, load_poses, load_topology
from .io.output import dumps, write_text
from .io.summary import summary_text
from .model import SCHEDULES, Kinematics
from .planning import assign_checked, plan as plan_core, route_plan, sequence_plan
from .generation import SHAPES as _SHAPES, generate_floor as _generate_floor
from .generation import generate_topology as _generate_topology
from .io.instances import poses_yaml as _poses_yaml, topology_yaml as _topology_yaml
from .validation import check_structure as _check_structure
from .validation import overlapping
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
    _emit_text(dumps(doc), output)


def _emit_text(text: str, output):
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


def _warn_overlaps(floor, width, src):
    """One warning line per pair of cubes that intersect at their start poses (a likely typo in POSES)."""
    helpers = set(floor.helpers.ids)
    for a, b, depth in overlapping(floor, width):
        field = f"{'helpers' if b in helpers else 'modules'}.{b}"
        line = src.line_of(field)
        where = f"{src.file}:{line}" if line else src.file
        click.echo(f"smores: warning: {where}: {field}: {a!r} and {b!r} overlap by {depth * 1000:.1f} mm at their "
                   f"start poses (cubes of side {width} m at these headings need their centres farther apart)",
                   err=True)


def _warn_dropped(topology):
    for c in topology.dropped:
        click.echo(f"smores: warning: dropped loop-closing connection {c.a!r}.{c.face_a.value} - "
                   f"{c.b!r}.{c.face_b.value} (--spanning-tree)", err=True)


output_option = click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
                             help="Write the JSON here (atomically) instead of stdout.")
spanning_option = click.option("--spanning-tree", is_flag=True,
                               help="Drop connections that close loops (reported) instead of rejecting the topology.")
input_path = click.Path(dir_okay=False, allow_dash=True)
_KIN = Kinematics()
_SCHEDULE = click.option(
    "--schedule", type=click.Choice(SCHEDULES), default="pipelined", show_default=True,
    help="paper: Algorithm 2's groups one after another; pipelined: travel early, dock as soon as the parent is "
         "in place.")


def _routes_flag(default: bool):
    return click.option("--routes/--no-routes", default=default, show_default=True,
                        help="Also plan collision-free routes and the timed docking schedule (--no-routes: "
                             "Algorithm 2's groups only).")


_LIMITS = [
    click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=_KIN.speed, show_default=True,
                 help="Maximum linear speed, m/s."),
    click.option("--turn-rate", type=click.FloatRange(min=0, min_open=True), default=_KIN.turn_rate,
                 show_default=True, help="Maximum turn rate, rad/s."),
    click.option("--approach-speed", type=click.FloatRange(min=0, min_open=True), default=_KIN.approach_speed,
                 show_default=True, help="Speed of the final straight approach, m/s."),
    click.option("--dock-time", type=click.FloatRange(min=0), default=_KIN.dock_time, show_default=True,
                 help="Seconds from contact until docked."),
    click.option("--cell", type=click.FloatRange(min=0, min_open=True), default=_KIN.cell, show_default=True,
                 help="Routing grid cell, m (Sec. 6: 0.10)."),
]


class _Progress:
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
    def wrapper(*args, schedule, speed, turn_rate, approach_speed, dock_time, cell, routes=True, **kwargs):
        kin = Kinematics(speed=speed, turn_rate=turn_rate, approach_speed=approach_speed, dock_time=dock_time,
                         cell=cell)
        with _Progress("routing") as progress:
            return fn(*args, routing={"routes": routes, "schedule": schedule, "kinematics": kin,
                                      "progress": progress}, **kwargs)

    for opt in reversed([_SCHEDULE] + ([_routes_flag(default)] if flag else []) + _LIMITS):
        wrapper = opt(wrapper)
    return wrapper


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
        _warn_overlaps(floor, unfolding.topology.module_width, psrc)
    _warn_dropped(unfolding.topology)
    _emit(docs.validation_document(unfolding, floor), output)


@main.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def root(topology, spanning_tree, output):
    """Find the root module tau (Algorithm 1) and print CN^v(c) for every module and face."""
    _emit(docs.root_document(_validated(topology, spanning_tree)), output)


def _validated(topology, spanning_tree):
    top, src = load_topology(topology)
    unfolding = _core(validate_core, top, spanning_tree, sources={"topology": src})
    _warn_dropped(unfolding.topology)
    return unfolding


@main.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def unfold(topology, spanning_tree, output):
    """Unfold the topology onto the plane from its root (Eq. 2): smores.unfolded/1."""
    _emit(docs.unfolded_document(_validated(topology, spanning_tree)), output)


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
@routing_options(default=False)
@output_option
def sequence(assigned, routing, output):
    """Sequence docking actions in parallel groups (Algorithm 2), optionally route them: smores.plan/1."""
    doc, src = load_json(assigned, "assigned", formats=(docs.ASSIGNED, docs.PLAN))
    assignment = _core(docs.read_assignment, doc, sources={"topology": src})
    result = _core(sequence_plan, assignment, sources={"topology": src, "poses": src})
    if routing["routes"]:
        result = _core(route_plan, result, routing["schedule"], routing["kinematics"], routing["progress"],
                       sources={"topology": src})
    _emit(docs.plan_document(result), output)


@main.command()
@click.argument("document", metavar="ASSIGNED_OR_PLAN", type=input_path)
@routing_options(flag=False)
@output_option
def route(document, routing, output):
    """Add collision-free routes and the docking schedule to an assigned or sequenced document."""
    doc, src = load_json(document, "assigned", formats=(docs.ASSIGNED, docs.PLAN))
    if doc["format"] == docs.PLAN:
        sequenced = _core(docs.read_plan, doc, sources={"topology": src})
    else:
        sequenced = _core(sequence_plan, _core(docs.read_assignment, doc, sources={"topology": src}),
                          sources={"topology": src, "poses": src})
    sequenced = _core(route_plan, sequenced, routing["schedule"], routing["kinematics"], routing["progress"],
                      sources={"topology": src})
    _emit(docs.plan_document(sequenced), output)


@main.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@output_option
def check(plan_file, output):
    """Verify a routed plan: collisions, ordering, start and end poses, speed limits.

    Prints a smores.check/1 report; exits 1 and names the first violation on stderr if there is one.
    """
    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    from .checking import check_plan

    plan = _core(docs.read_plan, doc, sources={"topology": src})
    violations = check_plan(plan)
    _emit(docs.check_document(violations), output)
    if violations:
        v = violations[0]
        more = f" ({len(violations) - 1} more)" if len(violations) > 1 else ""
        click.echo(f"smores: error: {src.file}: {v.kind}: {v.message}{more}", err=True)
        sys.exit(1)


@main.command()
@click.argument("topology", type=input_path)
@click.argument("poses", type=input_path)
@spanning_option
@routing_options
@output_option
def plan(topology, poses, spanning_tree, routing, output):
    """Plan a self-assembly: validate, root, unfold, assign, sequence, route -> smores.plan/1."""
    top, tsrc = load_topology(topology)
    floor, psrc = load_poses(poses)
    result = _core(plan_core, top, floor, spanning_tree, sources={"topology": tsrc, "poses": psrc}, **routing)
    _warn_overlaps(floor, top.module_width, psrc)
    _warn_dropped(result.assignment.unfolding.topology)
    _emit(docs.plan_document(result), output)


@main.command()
@click.argument("initial", type=input_path)
@click.argument("goal", type=input_path)
@click.option("--poses", type=input_path, default=None,
              help="Where the initial structure stands (one module's pose under modules:) and the helpers; "
                   "with it the plan is routed and scheduled.")
@routing_options
@output_option
def reconfigure(initial, goal, poses, routing, output):
    """Plan a parallel reconfiguration INITIAL -> GOAL (Sec. 6.4) -> smores.plan/1 with its undocks.

    INITIAL's module ids are the physical ids; GOAL has as many modules.  The mapping keeps as many
    connections as it can; the rest are undocked first, then the goal is assembled in parallel
    (Algorithm 2) skipping the kept connections.
    """
    from .reconfiguration import reconfigure as reconfigure_core

    g_i, isrc = load_topology(initial)
    g_g, gsrc = load_topology(goal)
    for t, src in ((g_i, isrc), (g_g, gsrc)):  # each file's own errors name it
        _core(validate_core, t, sources={"topology": src})
    anchor, helpers, psrc = None, None, None
    if poses is not None:
        floor, psrc = load_poses(poses)
        if len(floor.modules) != 1 or floor.modules.ids[0] not in g_i.modules:
            raise InputError(f"expected the pose of one module of {isrc.file} under modules:, found "
                             f"{len(floor.modules)}", file=psrc.file, field="modules",
                             line=psrc.line_of("modules"), expected="one module of the initial topology")
        anchor, helpers = (floor.modules.ids[0], floor.modules.array[0]), floor.helpers
    sources = {"topology": isrc} | ({"poses": psrc} if psrc else {})
    routing = routing if poses is not None else {**routing, "routes": False}
    result = _core(reconfigure_core, g_i, g_g, anchor, helpers, sources=sources, **routing)
    _emit(docs.reconfiguration_document(result), output)


@main.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@click.option("--log", "log_path", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write the run to this MCAP file (Foxglove-readable).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the motion-capture noise.")
@click.option("--pose-noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Motion-capture position noise (standard deviation), m.")
@click.option("--heading-noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Motion-capture heading noise (standard deviation), rad.")
@click.option("--max-time", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Simulated seconds before the run stops as failed [default: 3 x the planned makespan + 120].")
@click.option("--gui", is_flag=True, help="Open PyBullet's viewer (needs a display).")
@output_option
def simulate(plan_file, log_path, seed, pose_noise, heading_noise, max_time, gui, output):
    """Run a routed plan in a PyBullet simulation; print a smores.report/1 report.

    Exits 0 only if every dock happened and the connections held equal the target topology's.
    """
    from .simulation import simulate as simulate_core

    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    plan = _core(docs.read_plan, doc, sources={"topology": src})
    with _Progress("simulating") as progress:
        report = _core(simulate_core, plan, doc, seed=seed, pose_noise=pose_noise, heading_noise=heading_noise,
                       max_time=max_time, gui=gui, log_path=log_path, progress=progress, sources={"topology": src})
    _emit(report, output)
    if not report["success"]:
        click.echo(f"smores: error: {src.file}: simulation failed: {report['message']}", err=True)
        sys.exit(1)


@main.command()
@click.argument("poses_file", metavar="[POSES]", type=input_path, required=False)
@click.option("--plan", "plan_file", type=input_path, default=None,
              help="Instead of POSES: the modules and helpers where this plan starts, holding a "
                   "reconfiguration's initial connections.")
@click.option("--fleet-out", required=True, type=click.Path(dir_okay=False, writable=True),
              help="Write the fleet file (where each module and the motion capture listen) once serving.")
@click.option("--bind", default="127.0.0.1", show_default=True, help="Address the virtual modules listen on.")
@click.option("--base-port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="Module i (in id order) on N + i, the motion capture on N + the count; 0: any free ports.")
@click.option("--loss", type=click.FloatRange(0, 1, max_open=True), default=0.0, show_default=True,
              help="Probability that a datagram in or out is lost.")
@click.option("--latency", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Delay of every datagram in or out, s.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the packet loss.")
@click.option("--state-out", type=click.Path(dir_okay=False, writable=True), default=None,
              help="On SIGINT/SIGTERM, write the final poses and connections here (JSON).")
@click.option("--key-file", type=input_path, default=None,
              help="Shared key: refuse commands that are not signed with it (HMAC-SHA256).")
@click.option("--module-width", type=click.FloatRange(min=0, min_open=True), default=0.08, show_default=True,
              help="Module width w, m (with --plan: the plan's).")
def emulate(poses_file, plan_file, fleet_out, bind, base_port, loss, latency, seed, state_out, key_file,
            module_width):
    """Stand in for the modules: one virtual module per id of POSES (or of --plan) over UDP, until SIGINT/SIGTERM.

    Differential-drive kinematics, ideal EP-Faces with the simulator's area of acceptance, the 250 ms
    wheel watchdog, and a motion-capture stream of their poses (docs/protocol.md).  With --plan the modules
    start where the plan has them and, for a reconfiguration (smores reconfigure), docked as its initial
    structure.
    """
    from .emulator import serve
    from .fleet import floor_poses
    from .protocol import read_key

    if (poses_file is None) == (plan_file is None):
        raise click.UsageError("give either POSES or --plan PLAN")
    connections = ()
    if plan_file is not None:
        doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
        plan = _core(docs.read_plan, doc, sources={"topology": src})
        floor = plan.assignment.floor
        connections, _ = docs.read_initial_connections(doc)
        module_width = plan.assignment.unfolding.topology.module_width
    else:
        floor, _ = load_poses(poses_file)
    poses = floor_poses(floor)
    key = read_key(key_file) if key_file else None
    serve(poses, floor.helpers.ids, fleet_out=fleet_out, state_out=state_out, bind=bind, base_port=base_port,
          loss=loss, latency=latency, seed=seed, key=key, module_width=module_width, connections=connections)


@main.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@click.option("--fleet", "fleet_file", required=True, type=input_path,
              help="The fleet file: modules: {id: {host, port}}, mocap: {host, port}.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write the run to this MCAP file (Foxglove-readable).")
@click.option("--key-file", type=input_path, default=None, help="Shared key: sign every datagram with it.")
@click.option("--max-time", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Seconds before the run stops as failed [default: 3 x the planned makespan + 120].")
@output_option
def execute(plan_file, fleet_file, log_path, key_file, max_time, output):
    """Run a routed plan on the modules of a fleet over UDP; print a smores.report/1 report.

    The same executive and log as smores simulate.  Exits 0 only if every dock happened and the
    connections held equal the target topology's; a module that stops answering or loses its
    motion-capture pose stops every module, ends the log and exits 1.
    """
    from .hardware import execute_on_fleet
    from .protocol import read_key

    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    plan = _core(docs.read_plan, doc, sources={"topology": src})
    fleet_doc, fsrc = load_fleet(fleet_file)
    key = read_key(key_file) if key_file else None
    with _Progress("executing") as progress:
        report = _core(execute_on_fleet, plan, doc, fleet_doc, key=key, log_path=log_path, max_time=max_time,
                       progress=progress, fleet_file=fsrc.file, sources={"topology": src})
    _emit(report, output)
    if not report["success"]:
        click.echo(f"smores: error: {fsrc.file}: execution failed: {report['message']}", err=True)
        sys.exit(1)


@main.command()
@click.argument("experiment_file", metavar="EXPERIMENT", type=input_path)
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local pool [default: 1, the runs run in this process]; with "
                   "--scheduler, the most runs on the cluster at a time [default: all].")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run on the Dask cluster whose scheduler listens here (tcp://host:port) instead of locally.")
@click.option("-o", "--output", type=click.Path(file_okay=False, writable=True), default=None,
              help="The results folder [default: results/<experiment name>/].")
@click.option("--retry-failed", is_flag=True, help="Also run again the runs that finished failed.")
def batch(experiment_file, jobs, scheduler, output, retry_failed):
    """Run an experiment: plans (and simulations) of its instances x seeds x noise levels x schedule modes.

    Every run's files land in RESULTS/<run id>/; then RESULTS/results.csv (one row per run) and
    RESULTS/summary.md.  Finished runs are skipped when the batch is run again (resume).  Exits 0
    when every run has its row, failed runs included (counted on stderr); 1 for a bad experiment
    file, results folder or scheduler; 130 when interrupted (rerun to resume).
    """
    from .batch import Interrupted, run_batch
    from .io.experiment_file import load_experiment

    experiment = load_experiment(experiment_file)
    out = output if output is not None else str(Path("results") / experiment.name)
    try:
        with _Progress(f"{experiment.name}: runs") as progress:
            result = run_batch(experiment, out, jobs=jobs, scheduler=scheduler, retry_failed=retry_failed,
                               progress=progress)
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


@main.command()
@click.argument("run_file", metavar="RUN.mcap|results.csv", type=click.Path(dir_okay=False))
@click.option("--kind", type=click.Choice(["paths", "alignment", "timeline", "scaling", "makespan"]), default=None,
              help="For a run log: paths, every module's path (Fig. 9/14/17, the default); alignment, pose "
                   "adjustment (Fig. 12); timeline, a Gantt chart of the actions.  For results.csv of smores "
                   "batch: makespan, per instance, paper vs pipelined schedule (the default); scaling, planning "
                   "time vs modules, log-log, with fitted slopes.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), required=True,
              help="The PNG to write (atomically).")
def plot(run_file, kind, output):
    """Plot a run logged by smores simulate or smores execute, or the results.csv of smores batch."""
    from .io.plots import RESULT_KINDS, plot_results, plot_run

    if Path(run_file).suffix.lower() == ".csv":
        from .experiments import parse_results_csv
        from .io.files import read_text

        kind = kind or "makespan"
        if kind not in RESULT_KINDS:
            raise InputError(f"--kind {kind} draws a run log (.mcap), not a results.csv", file=run_file,
                             field="--kind", expected="scaling or makespan for results.csv")
        text, name = read_text(run_file)
        plot_results(parse_results_csv(text, name), kind, output)
        return
    from .io.runlog import read_run

    kind = kind or "paths"
    if kind in RESULT_KINDS:
        raise InputError(f"--kind {kind} draws the results.csv of smores batch, not a run log", file=run_file,
                         field="--kind", expected="paths, alignment or timeline for a run log")
    plot_run(read_run(run_file), kind, output)


@main.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
def summary(plan_file):
    """Print a short human summary of a plan (text, not JSON)."""
    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    click.echo(summary_text(doc))


# --------------------------------------------------------------------------- smores generate (random instances)


_yaml_output_option = click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
                                   help="Write the YAML here (atomically) instead of stdout.")


@main.group()
def generate():
    """Write random valid instances as YAML: a target topology, or floor poses for one."""


@generate.command("topology")
@click.option("--modules", "n", type=click.IntRange(min=1), required=True, help="Number of modules N (ids 0..N-1).")
@click.option("--shape", type=click.Choice(_SHAPES), default="tree", show_default=True,
              help="tree: random; snake: a chain; star: up to 4 straight arms; grid-tree: a spanning tree of a "
                   "near-square block.")
@click.option("--lr-faces", is_flag=True,
              help="Let added modules mate with LEFT/RIGHT too (such docks need helpers when planning); "
                   "default TOP/BOTTOM only.")
@click.option("--module-width", type=click.FloatRange(min=0, min_open=True), default=0.08, show_default=True,
              help="Module width w, m.")
@click.option("--seed", type=click.IntRange(min=0), required=True, help="Seed: equal arguments, equal output.")
@_yaml_output_option
def generate_topology_command(n, shape, lr_faces, module_width, seed, output):
    """A random topology satisfying Definition 1, with open approach lanes, rooted (Algorithm 1) at module 0."""
    topology = _generate_topology(n, seed, shape=shape, lr_faces=lr_faces, module_width=module_width)
    how = (f"smores generate topology --modules {n} --shape {shape}{' --lr-faces' if lr_faces else ''} "
           f"--module-width {module_width!r} --seed {seed}")
    _emit_text(_topology_yaml(topology, header=f"Generated by: {how}"), output)


@generate.command("poses")
@click.argument("topology", type=input_path)
@click.option("--spread", type=click.FloatRange(min=0), required=True,
              help="Side of the square (centred on the origin) the centres are drawn in, m.")
@click.option("--min-gap", type=click.FloatRange(min=0), required=True,
              help="Least gap between the circles round two modules, m: centres w*sqrt(2) + this apart.")
@click.option("--seed", type=click.IntRange(min=0), required=True, help="Seed: equal arguments, equal output.")
@click.option("--helpers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Number of helping modules, ids H0, H1, ...")
@_yaml_output_option
def generate_poses_command(topology, spread, min_gap, seed, helpers, output):
    """Random floor poses for the modules of TOPOLOGY (and helpers), uniform in a square, kept apart."""
    top, src = load_topology(topology)
    top = _core(_check_structure, top, True, sources={"topology": src})
    floor = _generate_floor(top, spread, min_gap, seed, helpers)  # its errors are about the options, not the file
    how = " ".join(["smores generate poses", topology, f"--spread {spread!r}",
                    f"--min-gap {min_gap!r}", f"--seed {seed}", f"--helpers {helpers}"])
    _emit_text(_poses_yaml(floor, header=f"Generated by: {how}"), output)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
