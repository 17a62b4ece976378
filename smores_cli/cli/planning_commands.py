"""The planning commands: ``validate``, ``root``, ``unfold``, ``assign``, ``sequence``, ``route``, ``plan``,
``check``, ``summary``, ``reconfigure`` (Sec. 4-5 and 6.4) and ``deploy`` (issue 18).

Each step of the pipeline reads the previous step's document (or the YAML
inputs) and writes its own, so the steps pipe into one another; ``plan`` runs
them all.
"""

from __future__ import annotations

import sys

import click

from smores_cli.core import JOINT_SPEED, SMORES_EP, InputError, Kinematics, check_plan_inputs, overload_text
from smores_cli.core import validate as validate_core
from smores_cli.io import documents as docs
from smores_cli.io import load_json, load_poses, load_topology, summary_text
from smores_cli.planning import assemblable, assign_checked, route_plan, sequence_plan
from smores_cli.planning import deploy as deploy_core
from smores_cli.planning import plan as plan_core

from .common import (
    CLEARANCE,
    FiniteRange,
    call_core,
    emit,
    input_path,
    output_option,
    routing_options,
    spanning_option,
    warn_dropped,
)

__all__ = ["assign", "check", "deploy", "plan", "reconfigure", "root", "route", "sequence", "summary", "unfold",
           "validate"]


@click.command()
@click.argument("topology", type=input_path)
@click.option("--poses", type=input_path, default=None, help="Also check a poses file against the topology.")
@spanning_option
@output_option
def validate(topology, poses, spanning_tree, output):
    """Check a topology (tree, faces, Definition 1) and optionally a poses file; report whether a docking
    order with open approaches exists (``assemblable``, and the blocking cycle if not)."""
    if poses is None:
        unfolding, floor = _validated(topology, spanning_tree), None
    else:
        top, src = load_topology(topology)
        floor, psrc = load_poses(poses)
        planned = call_core(plan_core, top, floor, spanning_tree, sources={"topology": src, "poses": psrc})
        unfolding = planned.assignment.unfolding
        warn_dropped(unfolding.topology)
    ok, reason = assemblable(unfolding)
    working = _working_pose(unfolding, topology)
    doc = docs.validation_document(unfolding, floor, working) | {"assemblable": ok}
    if not ok:
        doc["blocking"] = reason
        click.echo(f"smores: warning: {topology}: not assemblable: {reason}", err=True)
    emit(doc, output)
    over = working.overloads() if working is not None else []
    if over:
        shown = "; ".join(overload_text(x) for x in over[:3])
        more = f" ({len(over) - 3} more)" if len(over) > 3 else ""
        click.echo(f"smores: error: {topology}: joints: the working pose overloads {shown}{more} "
                   "(expected every load within its limit, docs/joints.md)", err=True)
        sys.exit(1)


def _working_pose(unfolding, topology):
    """The statics of the topology's working pose (``joints:``), its warnings on stderr; None without ``joints:``."""
    if not unfolding.topology.joints:
        return None
    from smores_cli.core import working_pose

    wp = working_pose(unfolding)
    for c in wp.collisions[:_SHOWN]:
        click.echo(f"smores: warning: {topology}: joints: modules {c.a!r} and {c.b!r} interpenetrate by "
                   f"{c.depth * 1000:.1f} mm in the working pose", err=True)
    if len(wp.collisions) > _SHOWN:
        click.echo(f"smores: warning: {topology}: joints: {len(wp.collisions) - _SHOWN} more pairs of modules "
                   "interpenetrate in the working pose (working_pose.collisions)", err=True)
    if not wp.stable:
        on = ", ".join(map(repr, wp.contacts[:_SHOWN])) + (
            f" and {len(wp.contacts) - _SHOWN} more" if len(wp.contacts) > _SHOWN else "")
        click.echo(f"smores: warning: {topology}: joints: the working pose is not statically stable: its centre "
                   f"of mass is {-wp.margin * 1000:.1f} mm outside the support polygon of modules {on} on the "
                   "floor", err=True)
    return wp


_SHOWN = 5
"""Collisions and floor contacts named on stderr at most; the document lists them all."""


@click.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def root(topology, spanning_tree, output):
    """Find the root module tau (Algorithm 1) and print CN^v(c) for every module and face."""
    emit(docs.root_document(_validated(topology, spanning_tree)), output)


def _validated(topology, spanning_tree):
    """Load and validate a topology file (Definition 1); warn of the connections ``--spanning-tree`` dropped."""
    top, src = load_topology(topology)
    unfolding = call_core(validate_core, top, spanning_tree, sources={"topology": src})
    warn_dropped(unfolding.topology)
    return unfolding


@click.command()
@click.argument("topology", type=input_path)
@spanning_option
@output_option
def unfold(topology, spanning_tree, output):
    """Unfold the topology onto the plane from its root (Eq. 2): smores.unfolded/1."""
    emit(docs.unfolded_document(_validated(topology, spanning_tree)), output)


@click.command()
@click.argument("unfolded", type=input_path)
@click.option("--poses", type=input_path, required=True, help="Initial poses of the free modules (YAML).")
@output_option
def assign(unfolded, poses, output):
    """Assign each physical module a target (Eq. 3, Kuhn-Munkres): smores.assigned/1."""
    doc, dsrc = load_json(unfolded, "unfolded", formats=(docs.UNFOLDED,))
    floor, psrc = load_poses(poses)
    unfolding = call_core(docs.read_unfolding, doc, sources={"topology": dsrc})
    assignment = call_core(assign_checked, unfolding, floor, sources={"topology": dsrc, "poses": psrc})
    emit(docs.assigned_document(assignment), output)


@click.command()
@click.argument("assigned", type=input_path)
@routing_options(default=False)
@output_option
def sequence(assigned, routing, output):
    """Sequence docking actions in parallel groups (Algorithm 2), optionally route them: smores.plan/1."""
    doc, src = load_json(assigned, "assigned", formats=(docs.ASSIGNED, docs.PLAN))
    assignment = call_core(docs.read_assignment, doc, sources={"topology": src})
    result = call_core(sequence_plan, assignment, sources={"topology": src, "poses": src})
    if routing["routes"]:
        result = call_core(route_plan, result, routing["schedule"], routing["kinematics"], routing["progress"],
                           sources={"topology": src})
    emit(docs.plan_document(result), output)


@click.command()
@click.argument("document", metavar="ASSIGNED_OR_PLAN", type=input_path)
@routing_options(flag=False)
@output_option
def route(document, routing, output):
    """Add collision-free routes and the docking schedule to an assigned or sequenced document."""
    doc, src = load_json(document, "assigned", formats=(docs.ASSIGNED, docs.PLAN))
    if doc["format"] == docs.PLAN:
        sequenced = call_core(docs.read_plan, doc, sources={"topology": src})
    else:
        sequenced = call_core(sequence_plan, call_core(docs.read_assignment, doc, sources={"topology": src}),
                              sources={"topology": src, "poses": src})
    call_core(check_plan_inputs, sequenced, routed=False, sources={"topology": src})
    sequenced = call_core(route_plan, sequenced, routing["schedule"], routing["kinematics"], routing["progress"],
                          sources={"topology": src})
    emit(docs.plan_document(sequenced), output)


@click.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@CLEARANCE
@click.option("--module-width", type=FiniteRange(0.001, 10), default=SMORES_EP.width, show_default=True,
              help="Side of the modules' square bodies, m (SMORES-EP's by default); the plan's own "
                   "module_width is not trusted.")
@click.option("--max-speed", type=FiniteRange(0.0001, 10), default=Kinematics.speed, show_default=True,
              help="Fastest the modules drive, m/s (Eq. 4); the plan's declared kinematics are not trusted.")
@click.option("--max-turn-rate", type=FiniteRange(0.001, 100), default=Kinematics.turn_rate,
              show_default=True, help="Fastest the modules turn, rad/s (Eq. 4).")
@output_option
def check(plan_file, clearance, module_width, max_speed, max_turn_rate, output):
    """Verify a routed plan against the topology and the modules' physical limits, not the plan's word:
    square bodies that never interpenetrate and keep the clearance, the topology's actions and faces,
    targets by Eq. 2, ordering, start and end poses, speed limits, motion along the heading.

    Prints a smores.check/1 report; exits 1 and names the first violation on stderr if there is one.
    """
    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    from smores_cli.verify import Limits, check_plan

    plan = call_core(docs.read_plan, doc, sources={"topology": src})
    limits = Limits(module_width=module_width, speed=max_speed, turn_rate=max_turn_rate)
    violations = check_plan(plan, clearance=clearance, limits=limits)
    emit(docs.check_document(violations), output)
    if violations:
        v = violations[0]
        more = f" ({len(violations) - 1} more)" if len(violations) > 1 else ""
        marker, hint = _CHECK_HINTS.get(v.kind, (None, ""))
        hint = hint if marker is not None and marker in v.message else ""
        click.echo(f"smores: error: {src.file}: {v.kind}: {v.message}{more}{hint}", err=True)
        sys.exit(1)


_CHECK_HINTS = {"speed": ("limit", "; other modules' limit: --max-speed"),
                "turn_rate": ("limit", "; other modules' limit: --max-turn-rate"),
                "structure": ("modules of side", "; other modules' side: --module-width")}
"""kind -> (what the message says, the option that states other hardware) for the first violation's line."""


_JOINT_SPEED = click.option("--joint-speed", type=FiniteRange(0.01, 10.0), default=JOINT_SPEED,
                            show_default=True, help="Fastest any joint turns in the deploy phase, rad/s.")


@click.command()
@click.argument("topology", type=input_path)
@click.argument("poses", type=input_path)
@spanning_option
@routing_options
@click.option("--deploy", "with_deploy", is_flag=True,
              help="Also plan the deploy phase to the topology's working pose (joints:), as smores deploy does, "
                   "under the plan's deploy key.")
@_JOINT_SPEED
@output_option
def plan(topology, poses, spanning_tree, routing, with_deploy, joint_speed, output):
    """Plan a self-assembly: validate, root, unfold, assign, sequence, route -> smores.plan/1."""
    top, tsrc = load_topology(topology)
    floor, psrc = load_poses(poses)
    sources = {"topology": tsrc, "poses": psrc}
    result = call_core(plan_core, top, floor, spanning_tree, sources=sources, **routing)
    unfolding = result.assignment.unfolding
    warn_dropped(unfolding.topology)
    doc = docs.plan_document(result)
    if with_deploy:
        deployment, check = call_core(deploy_core, unfolding, joint_speed, sources=sources)
        doc["deploy"] = docs.deploy_document(deployment, unfolding.topology.name, check)
    emit(doc, output)


@click.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
@_JOINT_SPEED
@output_option
def deploy(plan_file, joint_speed, output):
    """Plan the deploy phase of an assembly plan: the joint motions from the flat structure to the topology's
    working pose (joints:), each instant statically stable, collision-free and within every torque and force
    limit (docs/joints.md) -> smores.deploy/1.  PLAN is a smores.plan/1 file or -."""
    doc, src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    unfolding = call_core(docs.read_unfolding, doc, sources={"topology": src})
    deployment, check = call_core(deploy_core, unfolding, joint_speed, within="topology", sources={"topology": src})
    emit(docs.deploy_document(deployment, unfolding.topology.name, check), output)


@click.command()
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
    from smores_cli.reconfiguration import reconfigure as reconfigure_core

    g_i, isrc = load_topology(initial)
    g_g, gsrc = load_topology(goal)
    for t, src in ((g_i, isrc), (g_g, gsrc)):  # each file's own errors name it
        call_core(validate_core, t, sources={"topology": src})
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
    result = call_core(reconfigure_core, g_i, g_g, anchor, helpers, sources=sources, **routing)
    emit(docs.reconfiguration_document(result), output)


@click.command()
@click.argument("plan_file", metavar="PLAN", type=input_path)
def summary(plan_file):
    """Print a short human summary of a plan (text, not JSON)."""
    doc, _src = load_json(plan_file, "plan", formats=(docs.PLAN,))
    click.echo(summary_text(doc))
