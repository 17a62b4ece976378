import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.io import documents as docs
from smores_cli.io.output import dumps
from smores_cli.planning import plan


def test_identical_inputs_give_byte_identical_plans(task):
    _, topology, floor = task
    assert dumps(docs.plan_document(plan(topology, floor))) == dumps(docs.plan_document(plan(topology, floor)))


@given(st.integers(1, 60), st.integers(0, 10_000))
def test_targets_form_the_unfolded_topology(n, seed):
    topology = random_topology(n, seed)
    p = plan(topology, random_floor(n, seed, helpers=1), routes=False)
    a = p.assignment
    w = topology.module_width
    # every connection ends up with its two module centres w apart, facing faces mating
    for c in topology.connections:
        pa, pb = a.targets.pose(a.mapping[c.a]), a.targets.pose(a.mapping[c.b])
        d = pb[:2] - pa[:2]
        assert np.linalg.norm(d) == pytest.approx(w)
        normal = pa[2] + c.face_a.angle
        assert d / w == pytest.approx([np.cos(normal), np.sin(normal)], abs=1e-9)
    # distinct targets, m_tau does not move
    spots = {tuple(np.round(a.targets.array[i, :2] / w * 1e6).astype(int)) for i in range(n)}
    assert len(spots) == n
    assert a.targets.pose(a.root_module) == pytest.approx(a.floor.modules.pose(a.root_module))
    assert a.cost >= 0


def test_single_module_plan_has_no_groups():
    topology = random_topology(1, 0)
    p = plan(topology, random_floor(1, 0))
    assert p.groups == () and p.assignment.cost == 0.0
