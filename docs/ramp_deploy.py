"""Append a hand-made deploy phase to a routed plan: every joint of the topology's ``joints:`` ramped linearly
from 0 (the flat posture) to its working angle over SECONDS, all at once (docs/joints.md, "Executed").

A stand-in for ``smores plan --deploy`` (which plans the order and timing) to run ``smores simulate`` on a
deploy phase.  Run from the repository root, in smores' venv::

    python docs/ramp_deploy.py PLAN.json TOPOLOGY.yaml SECONDS > PLAN-WITH-DEPLOY.json
"""

from __future__ import annotations

import json
import sys

from smores_cli.core import Dof
from smores_cli.io import load_topology


def main(plan_path: str, topology_path: str, seconds: str) -> None:
    with open(plan_path) as fh:
        plan = json.load(fh)
    topology, _ = load_topology(topology_path)
    duration = float(seconds)
    joints = dict(topology.joints)
    plan["deploy"] = {
        "format": "smores.deploy/1", "duration": duration,
        "trajectories": [{"module": m, "dof": d.key, "samples": [[0.0, 0.0], [duration, a.of(d)]]}
                         for m, a in joints.items() for d in Dof if a.of(d)],
        "working": {str(m): {d.key: a.of(d) for d in Dof} for m, a in joints.items()},
    }
    json.dump(plan, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
