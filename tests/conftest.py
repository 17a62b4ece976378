"""Shared fixtures: the paper's three tasks, and a deterministic hypothesis profile."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

from smores_cli.io.files import load_poses, load_topology

settings.register_profile("smores", derandomize=True, deadline=None, max_examples=60)
settings.load_profile("smores")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
TASKS = ("mobile-manipulator", "holonomic-vehicle", "rc-car")


def load_task(name: str):
    """(Topology, Floor) of an example folder."""
    topology, _ = load_topology(str(EXAMPLES / name / "topology.yaml"))
    floor, _ = load_poses(str(EXAMPLES / name / "poses.yaml"))
    return topology, floor


@pytest.fixture(params=TASKS)
def task(request):
    return (request.param, *load_task(request.param))
