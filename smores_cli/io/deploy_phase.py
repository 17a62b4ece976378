"""The deploy phase a plan document may carry (its ``deploy`` key, a ``smores.deploy/1``), and what a report says
about it (issue 18).

``smores plan --deploy`` appends the deploy phase to a routed plan:

```json
"deploy": {"format": "smores.deploy/1", "duration": 3.0,
           "trajectories": [{"module": 1, "dof": "tilt", "samples": [[0.0, 0.0], [3.0, -1.5708]]}],
           "working": {"1": {"pan": 0.0, "tilt": -1.5708, "left": 0.0, "right": 0.0}}}
```

Module ids are the topology's (as its ``joints:``); samples are ``[t s from the deploy's start, angle rad]``,
piecewise linear, from ``t = 0``.  :func:`read_deploy_phase` is the one reader of that key here (one small
function, so that it can give way to the planner's own reader).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smores_cli.core import Dof, InputError, JointAngles

__all__ = ["DEPLOY", "DeployPhase", "deploy_report_fields", "read_deploy_phase"]

DEPLOY = "smores.deploy/1"


@dataclass(frozen=True)
class DeployPhase:
    """``trajectories``: ``(module, Dof) -> ndarray (k, 2)``; ``duration`` s; ``working``: ``module -> JointAngles``."""

    trajectories: dict
    duration: float
    working: dict


def _module(text, modules: dict, where: str):
    key = str(text)
    if key not in modules:
        raise InputError(f"module {text!r} is not in the plan's topology", field=where,
                         expected="a module id of the topology")
    return modules[key]


def read_deploy_phase(plan_doc: dict) -> DeployPhase | None:
    """The ``deploy`` entry of a ``smores.plan/1`` document, or None when it has none.

    Raises
    ------
    InputError
        Naming the field, for a malformed entry.
    """
    doc = plan_doc.get("deploy")
    if doc is None:
        return None
    if not isinstance(doc, dict) or doc.get("format") != DEPLOY:
        raise InputError("the deploy phase is not a smores.deploy/1 document", field="deploy.format",
                         expected=DEPLOY)
    modules = {str(m): m for m in plan_doc["topology"]["modules"]}
    duration = doc.get("duration")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 <= duration < math.inf:
        raise InputError(f"duration {duration!r} is not a number of seconds >= 0", field="deploy.duration",
                         expected="seconds")
    trajectories = {}
    for i, row in enumerate(doc.get("trajectories", [])):
        where = f"deploy.trajectories.{i}"
        try:
            module = _module(row["module"], modules, f"{where}.module")
            dof = Dof(str(row["dof"]).upper())
            samples = np.asarray(row["samples"], dtype=float).reshape(-1, 2)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"malformed trajectory ({exc})", field=where,
                             expected='{"module", "dof": left|right|pan|tilt, "samples": [[t, angle], ...]}') from None
        if not len(samples) or not np.all(np.isfinite(samples)) or np.any(np.diff(samples[:, 0]) < 0):
            raise InputError("samples are not finite [t, angle] rows in time order", field=f"{where}.samples",
                             expected="[[t s, angle rad], ...], t non-decreasing")
        trajectories[(module, dof)] = samples
    working = {}
    for key, angles in (doc.get("working") or {}).items():
        module = _module(key, modules, f"deploy.working.{key}")
        try:
            working[module] = JointAngles(**{k: float(v) for k, v in angles.items()})
        except (TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"malformed joint angles ({exc})", field=f"deploy.working.{key}",
                             expected="{pan, tilt, left, right} in rad") from None
    return DeployPhase(trajectories, float(duration), working)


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
