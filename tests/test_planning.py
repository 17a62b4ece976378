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


# ----------------------------------------------------------------------------- assemblable (smores validate)


def _facing():
    """Two branches whose tips touch face to face, unconnected, each in the other's only approach lane."""
    from smores_cli.core.model import Connection, Face, Topology

    b = Face.BOTTOM
    return Topology("facing", 0.08, tuple(range(8)), (
        Connection(1, b, 0, Face.TOP), Connection(2, b, 1, Face.LEFT),
        Connection(3, b, 0, Face.LEFT), Connection(4, b, 3, Face.TOP), Connection(5, b, 4, Face.TOP),
        Connection(6, b, 5, Face.RIGHT), Connection(7, b, 6, Face.RIGHT),
    ))


def test_published_designs_and_random_trees_are_assemblable():
    from smores_cli.core import validate
    from smores_cli.io import load_topology
    from smores_cli.planning import assemblable

    for name in ("mobile-manipulator", "holonomic-vehicle", "rc-car"):
        top, _ = load_topology(f"examples/{name}/topology.yaml")
        assert assemblable(validate(top)) == (True, None)
    for n, seed in ((20, 1), (80, 2)):
        assert assemblable(validate(random_topology(n, seed)))[0]


def test_a_blocking_cycle_is_named_with_its_faces():
    from smores_cli.core import validate
    from smores_cli.planning import assemblable

    ok, reason = assemblable(validate(_facing()))
    assert not ok
    assert "block each other's approaches in a cycle" in reason
    # every step names two modules and a face; the cycle closes on its first module
    first = reason.split("cycle: module ")[1].split(" ")[0]
    assert f"back to module {first}" in reason
    assert any(f"{face} face" in reason for face in ("TOP", "BOTTOM", "LEFT", "RIGHT"))


def test_validate_reports_assemblable_through_the_command_line(tmp_path):
    import json

    from smores_cli.io import topology_yaml
    from tests.test_cli import EXAMPLES, run

    r = run(["validate", str(EXAMPLES / "mobile-manipulator" / "topology.yaml")], tmp_path)
    assert r.rc == 0 and json.loads(r.out)["assemblable"] is True and r.err == ""
    (tmp_path / "facing.yaml").write_text(topology_yaml(_facing()))
    r = run(["validate", "facing.yaml"], tmp_path)
    doc = json.loads(r.out)
    assert r.rc == 0 and doc["valid"] is True and doc["assemblable"] is False
    assert "cycle" in doc["blocking"]
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smores: warning: facing.yaml: not assemblable: ")
