"""``smores simulate``: a routed plan in the PyBullet world, logged to MCAP (the imperative shell).

Builds :class:`smores_cli.sim.world.PyBulletWorld` from the plan's floor,
runs :func:`smores_cli.executive.execute` on it, and logs the run with
:class:`smores_cli.io.runlog.RunLog` (the plan and the report attached).
"""

from __future__ import annotations

from .executive import execute, require_routes
from .fleet import start_poses
from .io import documents as docs

__all__ = ["simulate"]


def simulate(plan, plan_doc: dict, *, seed: int = 0, pose_noise: float = 0.0, heading_noise: float = 0.0,
             max_time: float | None = None, gui: bool = False, log_path=None, progress=None) -> dict:
    """Run ``plan`` in simulation; return its ``smores.report/1`` document.

    Parameters
    ----------
    plan : Plan
        A routed plan.
    plan_doc : dict
        Its JSON document (attached to the log).
    seed : int
        Seed of the motion-capture noise.
    pose_noise, heading_noise : float
        Standard deviation of the motion-capture noise, metres and radians.
    max_time : float, optional
        Simulated seconds after which the run stops as failed.
    gui : bool
        Open PyBullet's viewer (when a display exists).
    log_path : path, optional
        Where to write the MCAP log.
    progress : callable, optional
        ``progress(docked, total)``.
    """
    from .io.runlog import RunLog
    from .sim.world import PyBulletWorld

    require_routes(plan)  # before anything is built or written
    a = plan.assignment
    poses = start_poses(plan)
    width = a.unfolding.topology.module_width
    with PyBulletWorld(poses, helpers=a.floor.helpers.ids, module_width=width, seed=seed, pose_noise=pose_noise,
                       heading_noise=heading_noise, gui=gui) as world:
        if log_path is None:
            outcome = execute(plan, world, None, max_time=max_time, progress=progress)
            return docs.report_document(outcome, "pybullet")
        with RunLog(log_path, list(poses), width, helpers=a.floor.helpers.ids) as log:
            log.attach("plan.json", plan_doc)
            log.metadata("smores.simulate", {"seed": str(seed), "pose_noise": str(pose_noise),
                                             "heading_noise": str(heading_noise)})
            outcome = execute(plan, world, log, max_time=max_time, progress=progress)
            report = docs.report_document(outcome, "pybullet")
            log.attach("report.json", report)
    return report
