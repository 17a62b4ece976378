"""``smores simulate``: a routed plan in the PyBullet world, logged to MCAP (the imperative shell).

Builds :class:`smores_cli.execution.sim.world.PyBulletWorld` from the plan's floor and
hands it to :func:`smores_cli.execution.session.run_session` (the executive, the MCAP
log with the plan and the report attached).
"""

from __future__ import annotations

from smores_cli.io import documents as docs

from ..executive import require_routes
from ..fleet import start_poses
from ..session import run_session

__all__ = ["simulate"]


def simulate(plan, plan_doc: dict, *, seed: int = 0, pose_noise: float = 0.0, heading_noise: float = 0.0,
             max_time: float | None = None, gui: bool = False, log_path=None, progress=None) -> dict:
    """Run ``plan`` in simulation; return its ``smores.report/1`` document.

    ``plan``, ``plan_doc``, ``max_time`` (simulated seconds), ``log_path`` and
    ``progress`` are those of :func:`~smores_cli.execution.session.run_session`.

    Parameters
    ----------
    seed : int
        Seed of the motion-capture noise.
    pose_noise, heading_noise : float
        Standard deviation of the motion-capture noise, metres and radians.
    gui : bool
        Open PyBullet's viewer (when a display exists).
    """
    from .world import PyBulletWorld

    require_routes(plan)  # before anything is built or written
    a = plan.assignment
    initial, undock = docs.read_initial_connections(plan_doc)  # a reconfiguration starts connected
    with PyBulletWorld(start_poses(plan), helpers=a.floor.helpers.ids, module_width=a.unfolding.topology.module_width,
                       connections=initial, seed=seed, pose_noise=pose_noise, heading_noise=heading_noise,
                       gui=gui) as world:
        meta = {"smores.simulate": {"seed": str(seed), "pose_noise": str(pose_noise),
                                    "heading_noise": str(heading_noise)}}
        return run_session(plan, plan_doc, world, world="pybullet", log_path=log_path, metadata=meta,
                           max_time=max_time, progress=progress, initial=initial, undock=undock)
