"""One logged run of a plan on a fleet: the executive, the MCAP log, the report (the imperative shell).

``smores simulate`` (:mod:`smores_cli.execution.sim.simulate`, a PyBullet world) and
``smores execute`` (:mod:`smores_cli.execution.link.execute`, modules over UDP) differ only
in the fleet they build; both hand it here.
"""

from __future__ import annotations

from smores_cli.io import documents as docs

from .executive import execute

__all__ = ["run_session"]


def run_session(plan, plan_doc: dict, fleet, *, world: str, log_path=None, metadata: dict | None = None,
                max_time: float | None = None, progress=None, initial=(), undock=()) -> dict:
    """Run ``plan`` on ``fleet`` with :func:`~smores_cli.execution.executive.execute`; return its ``smores.report/1``.

    Parameters
    ----------
    plan : Plan
        A routed plan.
    plan_doc : dict
        Its JSON document (attached to the log).
    fleet : Fleet
        The world, started.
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
    """
    from smores_cli.io import RunLog

    a = plan.assignment
    width = a.unfolding.topology.module_width
    if log_path is None:
        return docs.report_document(execute(plan, fleet, None, max_time=max_time, progress=progress,
                                            initial=initial, undock=undock), world)
    with RunLog(log_path, list(fleet.ids()), width, helpers=a.floor.helpers.ids) as log:
        log.attach("plan.json", plan_doc)
        for name, values in (metadata or {}).items():
            log.metadata(name, values)
        report = docs.report_document(execute(plan, fleet, log, max_time=max_time, progress=progress,
                                              initial=initial, undock=undock), world)
        log.attach("report.json", report)
    return report
