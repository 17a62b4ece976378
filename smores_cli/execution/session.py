"""One logged run of a plan on a fleet: the executive, the MCAP log, the report (the imperative shell).

``smores simulate`` (:mod:`smores_cli.execution.sim.simulate`, a PyBullet world) and
``smores execute`` (:mod:`smores_cli.execution.link.execute`, modules over UDP) differ only
in the fleet they build; both hand it here.

The log is opened before anything else happens (before the fleet comes up, when
:func:`run_session` is given ``start``) and is finalised whatever ends the run:
success, a failed action, a fleet that does not come up or stops answering,
Ctrl-C, or a bug.  Whatever escapes the executive is logged as a ``failure``
event, with a failed ``report.json`` attached, before it is raised on.
"""

from __future__ import annotations

import contextlib

from smores_cli.core import SmoresError
from smores_cli.io import documents as docs

from .executive import ActionRecord, Outcome, execute

__all__ = ["run_session"]


def run_session(plan, plan_doc: dict, fleet, *, world: str, log_path=None, metadata: dict | None = None,
                max_time: float | None = None, progress=None, initial=(), undock=(), start=None,
                then=None) -> dict:
    """Run ``plan`` on ``fleet`` with :func:`~smores_cli.execution.executive.execute`; return its ``smores.report/1``.

    Parameters
    ----------
    plan : Plan
        A routed plan.
    plan_doc : dict
        Its JSON document (attached to the log).
    fleet : Fleet
        The world: started, or brought up by ``start``.
    world : str
        The report's ``world`` (``"pybullet"``, ``"udp"``).
    log_path : path, optional
        Where to write the MCAP log (atomically, also after a failure or Ctrl-C).
    metadata : dict, optional
        ``name -> {key: str}`` metadata records of the log.
    max_time : float, optional
        World seconds after which the run stops as failed.
    progress : callable, optional
        ``progress(docked, total)``.
    initial, undock : iterable
        A reconfiguration's initial connections and those to release first
        (:func:`~smores_cli.execution.executive.execute`).
    start : callable, optional
        ``start()`` brings the fleet up once the log is open (e.g. ``UdpFleet.start``).
    then : callable, optional
        ``then(log, t)`` runs a next phase after a successful assembly (a deploy phase, logged from ``t``, the
        fleet's time); the dict it returns is added to the report.

    Raises
    ------
    ExecutionError, KeyboardInterrupt
        Whatever ``start`` raises (the fleet did not come up; Ctrl-C), once it is logged.
    """
    from smores_cli.io import RunLog

    a = plan.assignment
    width = a.unfolding.topology.module_width
    log = None if log_path is None else RunLog(log_path, list(fleet.ids()), width, helpers=a.floor.helpers.ids)
    with log if log is not None else contextlib.nullcontext():
        if log is not None:
            log.attach("plan.json", plan_doc)
            for name, values in (metadata or {}).items():
                log.metadata(name, values)
        try:
            if start is not None:
                start()
            outcome = execute(plan, fleet, log, max_time=max_time, progress=progress, initial=initial,
                              undock=undock)
        except BaseException as exc:
            if log is not None:
                _log_failure(log, plan, fleet, world, exc)
            raise
        report = docs.report_document(outcome, world)
        if then is not None and outcome.success:
            report.update(then(log, float(fleet.time())))
        if log is not None:
            log.attach("report.json", report)
    return report


def _log_failure(log, plan, fleet, world: str, exc: BaseException) -> None:
    """Log what stopped a run before or outside the executive's loop: a ``failure`` event and a failed report."""
    interrupted = isinstance(exc, KeyboardInterrupt)
    if interrupted:
        message = "interrupted (Ctrl-C)"
    elif isinstance(exc, SmoresError):
        message = exc.message
    else:
        message = f"{type(exc).__name__}: {exc}"
    try:
        t = max(0.0, float(fleet.time()))
    except Exception:  # noqa: BLE001 - a broken fleet must not keep the failure out of the log
        t = 0.0
    try:
        final = {e: (s.x, s.y, s.theta) for e, s in fleet.mocap().items()}
    except Exception:  # noqa: BLE001
        final = {}
    actions = [ActionRecord(x.module, x.to, x.helper) for g in plan.groups for x in g.actions]
    outcome = Outcome(success=False, makespan=None, connections=[], actions=actions, sim_time=t, wall_time=0.0,
                      message=message, interrupted=interrupted, final_poses=final)
    log.event(t, "failure", "failure: " + message, level=4 if interrupted or isinstance(exc, SmoresError) else 5)
    log.attach("report.json", docs.report_document(outcome, world))
