"""``smores execute``: a routed plan on real (or emulated) modules over UDP (the imperative shell).

Builds :class:`smores_cli.execution.link.udp_fleet.UdpFleet` from a fleet file (where each
module and the motion-capture stream listen, ``docs/protocol.md``), waits for
every module and its pose, and hands it to
:func:`smores_cli.execution.session.run_session`: the same executive and the same MCAP
channels as ``smores simulate``.  The log is opened before the fleet is
asked to come up, so whatever ends the run (success, a failed action, a
fleet that does not come up or falls silent while coming up, a module that
stops answering, lost poses, Ctrl-C), the modules get the stop burst and the
log is finalised with the failure in it.

Start-up has a budget of :data:`START_TIMEOUT` (4.5 s) counted from when
the command began, imports and file loading included, so that ``smores
execute`` has stopped the modules, finalised the log and exited within 5 s of
its launch when the fleet does not come up (it waits at least
:data:`~smores_cli.execution.link.udp_fleet.MIN_START_WAIT` once its socket
is open), and at once on a module that answered and fell silent.

A plan with a deploy phase (its ``deploy`` key) then stands up: every joint is commanded along its trajectory
through the fleet (``protocol.Dof``, :mod:`smores_cli.execution.fleet_deploy`) and the report gains whether
each reached its working angle.
"""

from __future__ import annotations

import os
import time

from smores_cli.core import InputError, id_key
from smores_cli.io import deploy_report_fields, read_deploy_phase, read_initial_connections

from ..executive import require_routes
from ..fleet import start_poses
from ..fleet_deploy import deploy_on_fleet
from ..session import run_session

__all__ = ["START_TIMEOUT", "execute_on_fleet", "fleet_for_plan", "process_started"]

START_TIMEOUT = 4.5  # s from the command's start until every module has answered and been seen (exit within 5 s)


def process_started() -> float | None:
    """``time.monotonic()`` when this process started (Linux ``/proc``), or ``None`` where that is unknown."""
    try:
        with open("/proc/self/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22, starttime: clock ticks after boot
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - started
    except (OSError, IndexError, ValueError, AttributeError):
        return None
    return time.monotonic() - age if age >= 0.0 else None


def fleet_for_plan(plan, fleet_doc: dict, fleet_file: str | None = None) -> tuple[dict, list]:
    """The part of a fleet document that runs ``plan``: its modules and helpers, keyed by the plan's ids.

    A fleet file's ids are matched to the plan's as on the wire: ``1`` and ``'1'`` are the same module.

    Returns
    -------
    (dict, list)
        The fleet document with only the plan's modules and helpers, and the ids of the others (id order).

    Raises
    ------
    InputError
        If the fleet lacks a module or helper of the plan (naming the first, and ``fleet_file``).
    """
    need = sorted(start_poses(plan), key=id_key)
    modules = fleet_doc.get("modules") or {}
    by_name = {str(m): m for m in modules}  # an id as the wire spells it -> as the fleet file does
    missing = [m for m in need if str(m) not in by_name]
    if missing:
        raise InputError(f"the fleet has no module {missing[0]!r} of the plan", file=fleet_file, field="modules",
                         expected=f"every module and helper of the plan ({len(need)})")
    used = {by_name[str(m)] for m in need}
    unused = sorted((m for m in modules if m not in used), key=id_key)
    return {**fleet_doc, "modules": {m: modules[by_name[str(m)]] for m in need}}, unused


def execute_on_fleet(plan, plan_doc: dict, fleet_doc: dict, *, key: bytes | None = None, log_path=None,
                     max_time: float | None = None, progress=None, fleet_file: str | None = None,
                     started: float | None = None, fleet_source=None, warn=None) -> dict:
    """Run ``plan`` on the fleet of ``fleet_doc``; return its ``smores.report/1`` document (``world: "udp"``).

    ``plan``, ``plan_doc``, ``max_time`` (wall seconds), ``log_path`` and
    ``progress`` are those of :func:`~smores_cli.execution.session.run_session`.

    Parameters
    ----------
    fleet_doc : dict
        ``{"modules": {id: {"host", "port"}}, "mocap": {"host", "port"}}``.
    key : bytes, optional
        Shared key: every datagram is signed (HMAC-SHA256) and unsigned ones are refused.
    fleet_file : str, optional
        The fleet file's name, for error messages.
    fleet_source : smores_cli.io.Source, optional
        Where the fleet document came from (:func:`smores_cli.io.load_fleet`): its errors (a host that does
        not resolve) name the file and the field's line; else ``fleet_file``.
    warn : callable, optional
        ``warn(text)``: told of the fleet's modules that are not in the plan (a lab's fleet file lists every
        robot; a plan uses some of them), which are neither waited for nor commanded.
    started : float, optional
        ``time.monotonic()`` when the command began: the fleet must be up :data:`START_TIMEOUT` after it.
        Default: when this process started if that is less than :data:`START_TIMEOUT` ago (a command-line
        run), else now (a caller in a long-lived process).

    Raises
    ------
    InputError
        If the fleet lacks a module or helper of the plan, or its document is malformed or names a host that
        does not resolve (naming the fleet file).
    ExecutionError
        If the fleet does not come up (modules silent, no poses), logged first.
    """
    from .udp_fleet import UdpFleet

    require_routes(plan)
    fleet_doc, unused = fleet_for_plan(plan, fleet_doc, fleet_file)
    if unused and warn is not None:
        warn(f"{len(unused)} module(s) of the fleet not in the plan left alone: "
             + ", ".join(map(str, unused[:5])) + (", ..." if len(unused) > 5 else ""))
    width = plan.assignment.unfolding.topology.module_width
    initial, undock = read_initial_connections(plan_doc, plan)  # a reconfiguration: the modules start connected
    if started is None:
        started = process_started()
        if started is None or time.monotonic() - started >= START_TIMEOUT:
            started = time.monotonic()
    phase = read_deploy_phase(plan_doc)
    try:
        fleet = UdpFleet(fleet_doc, key=key, module_width=width, start_timeout=START_TIMEOUT, start_since=started)
    except InputError as err:  # the fleet document's fault, not the plan's
        raise (fleet_source.locate(err) if fleet_source is not None else err.located(file=fleet_file)) from None

    def deploy(log, t0):  # the deploy phase through the fleet: DOF position commands (fleet_deploy)
        fields = deploy_report_fields(deploy_on_fleet(fleet, phase.trajectories, phase.duration, phase.working,
                                                      mapping=plan.assignment.mapping, log=log))
        fields["success"] = fields["deployed"]
        if not fields["deployed"]:
            fields["message"] = fields["deploy_message"]
        return fields

    try:
        report = run_session(plan, plan_doc, fleet, world="udp", log_path=log_path, max_time=max_time,
                             progress=progress, initial=initial, undock=undock, start=fleet.start,
                             then=None if phase is None else deploy)
        if phase is not None:
            report.setdefault("deployed", False)  # the assembly failed: no deploy
        return report
    finally:
        fleet.stop()
        fleet.close()
