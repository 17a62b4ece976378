"""The deploy phase a plan document may carry (its ``deploy`` key, a ``smores.deploy/1``), and what a report says
about it (issue 18).

``smores plan --deploy`` appends the deploy phase to a routed plan:

```json
"deploy": {"format": "smores.deploy/1", "name": "arm", "duration": 3.0, "joint_speed": 0.5, "staging": "all at once",
           "trajectories": [{"module": 1, "dof": "tilt", "samples": [[0.0, 0.0], [3.0, -1.5708]]}],
           "working": {"1": {"pan": 0.0, "tilt": -1.5708, "left": 0.0, "right": 0.0}}}
```

Module ids are the topology's (as its ``joints:``); samples are ``[t s from the deploy's start, angle rad]``,
piecewise linear, from ``t = 0`` (the format: ``schemas/deploy.schema.json``, docs/formats.md).
"""

from __future__ import annotations

import math

from smores_cli.core import Deployment

__all__ = ["deploy_report_fields", "read_deploy_phase"]


def read_deploy_phase(plan_doc: dict) -> Deployment | None:
    """The ``deploy`` entry of a ``smores.plan/1`` document as a :class:`~smores_cli.core.Deployment`, or None
    when it has none (read by :func:`smores_cli.io.documents.read_deployment`, schema-checked, ids typed by the
    plan's topology).

    Raises
    ------
    InputError
        Naming the field under ``deploy.``, for a malformed entry.
    """
    doc = plan_doc.get("deploy")
    if doc is None:
        return None
    from .documents import read_deployment

    return read_deployment(doc, tuple(plan_doc["topology"]["modules"]), field="deploy")


def deploy_report_fields(outcome) -> dict:
    """What a ``smores.report/1`` gains from a deploy phase's outcome: N, N m, m, rad, s.

    ``outcome`` is a ``DeployOutcome`` of the articulated world (``smores simulate``: the pose error, the peak
    loads) or a ``FleetDeployOutcome`` (``smores execute``: the joint angles the modules report).
    """
    def r(x):
        return round(float(x), 6)
    rtf = outcome.realtime_factor
    out = {"deployed": bool(outcome.deployed), "deploy_message": outcome.message}
    if hasattr(outcome, "peak_torque"):
        out.update({
            "deploy_error_m": r(outcome.final_error),
            "peak_joint_torque": {k: {"peak": r(v), "limit": r(lim)} for k, (v, lim) in outcome.peak_torque.items()},
            "saturated_joints": [{"module": m, "dof": d.value} for m, d in outcome.saturated],
            "peak_connector_force": {"peak": r(outcome.peak_connector_force[0]),
                                     "limit": r(outcome.peak_connector_force[1])},
            "peak_connector_bending": {"peak": r(outcome.peak_connector_bending[0]),
                                       "limit": r(outcome.peak_connector_bending[1])},
            "broken_connections": [{"a": b.connection.a, "face_a": b.connection.face_a.value, "b": b.connection.b,
                                    "face_b": b.connection.face_b.value, "t": r(b.t), "pull": r(b.pull),
                                    "bending": r(b.bending)} for b in outcome.broken],
        })
    else:
        out["deploy_joint_error_rad"] = r(outcome.joint_error) if math.isfinite(outcome.joint_error) else None
    out.update({
        "deploy_duration": r(outcome.duration),
        "deploy_sim_time": r(outcome.sim_time),
        "deploy_wall_time": round(outcome.wall_time, 3),
        "deploy_realtime_factor": None if rtf is None else round(rtf, 2),
    })
    return out
