"""``smores simulate``: a routed plan in a simulated world, logged to MCAP (the imperative shell).

Builds the world from the plan's floor, :class:`smores_cli.execution.sim.world.PyBulletWorld`
(``engine="pybullet"``, contact physics) or
:class:`smores_cli.execution.ideal_fleet.IdealFleet` (``engine="ideal"``: exact Eq. 4
kinematics and ideal EP-Face connectors, no contacts, for very large runs), and
hands it to :func:`smores_cli.execution.session.run_session` (the same executive, closed
loop, the MCAP log with the plan and the report attached).  A plan with a deploy phase (its
``deploy`` key) then stands up in the articulated world (:mod:`.articulated`), logged in the same
run; the report gains the deploy's fields (:func:`smores_cli.io.deploy_report_fields`) and
``success`` needs both phases.
"""

from __future__ import annotations

import contextlib

from smores_cli.io import deploy_report_fields, read_deploy_phase
from smores_cli.io import documents as docs

from ..executive import require_routes
from ..fleet import start_poses
from ..session import run_session

__all__ = ["ENGINES", "simulate"]

ENGINES = ("pybullet", "ideal")
"""Simulated worlds: PyBullet's contact physics, or the ideal fleet (exact kinematics, ideal connectors)."""


def simulate(plan, plan_doc: dict, *, seed: int = 0, pose_noise: float = 0.0, heading_noise: float = 0.0,
             max_time: float | None = None, gui: bool = False, log_path=None, progress=None,
             engine: str = "pybullet") -> dict:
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
        Open PyBullet's viewer (when a display exists; PyBullet only).
    engine : str
        One of :data:`ENGINES`; the report's ``world``.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r} is not one of {ENGINES}")
    require_routes(plan)  # before anything is built or written
    phase = read_deploy_phase(plan_doc)
    a = plan.assignment
    initial, undock = docs.read_initial_connections(plan_doc, plan)  # a reconfiguration starts connected
    kw = {"helpers": a.floor.helpers.ids, "module_width": a.unfolding.topology.module_width, "connections": initial,
          "seed": seed, "pose_noise": pose_noise, "heading_noise": heading_noise}
    if engine == "ideal":
        from ..ideal_fleet import IdealFleet

        world = contextlib.nullcontext(IdealFleet(start_poses(plan), **kw))
    else:
        from .world import PyBulletWorld

        world = PyBulletWorld(start_poses(plan), gui=gui, **kw)
    with world as fleet:
        meta = {"smores.simulate": {"engine": engine, "seed": str(seed), "pose_noise": str(pose_noise),
                                    "heading_noise": str(heading_noise)}}
        report = run_session(plan, plan_doc, fleet, world=engine, log_path=log_path, metadata=meta,
                             max_time=max_time, progress=progress, initial=initial, undock=undock,
                             then=None if phase is None else lambda log, t: _deploy(plan, phase, log, t, gui))
    if phase is not None:
        report.setdefault("deployed", False)  # the assembly failed: no deploy
    return report


def _deploy(plan, phase, log, t0: float, gui: bool) -> dict:
    """The deploy phase after the assembly: the articulated world, from the plan's targets; the report's fields."""
    from .articulated import deploy

    fields = deploy_report_fields(deploy(plan, phase.trajectories, phase.duration, phase.working or None, log=log,
                                         t0=t0, gui=gui))
    fields["success"] = fields["deployed"]
    if not fields["deployed"]:
        fields["message"] = fields["deploy_message"]
    return fields
