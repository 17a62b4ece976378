import json

import jsonschema
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.core import Deployment, Dof, JointAngles
from smores_cli.core.validation import validate
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.io import documents as docs
from smores_cli.io import load_poses, load_topology
from smores_cli.io.output import dumps
from smores_cli.io.schemas import schema
from smores_cli.planning import plan

from .conftest import load_task
from .test_cli import EXAMPLES


def _check(doc, name):
    jsonschema.Draft202012Validator(schema(name)).validate(json.loads(dumps(doc)))


def test_plan_document_has_the_contract_keys(task):
    _name, topology, floor = task
    doc = docs.plan_document(plan(topology, floor))
    _check(doc, "plan")
    assert doc["format"] == "smores.plan/1" and doc["module_width"] == 0.08
    assert set(doc["root"]) == {"target", "module"} and doc["root"]["target"] == 0
    assert set(doc["assignment"]) == {str(v) for v in topology.modules}
    assert set(doc["targets"]) == {str(m) for m in floor.modules.ids}
    for g in doc["groups"]:
        for a in g["actions"]:
            assert set(a) == {"module", "face", "to", "to_face", "helper"}
            assert a["face"] in ("TOP", "BOTTOM", "LEFT", "RIGHT")


def test_ids_keep_their_yaml_type_as_values():
    doc = docs.plan_document(plan(*load_task("rc-car")))
    assert doc["root"] == {"target": 0, "module": 2}
    assert doc["assignment"]["0"] == 2 and isinstance(doc["assignment"]["0"], int)
    assert doc["groups"][0]["actions"][0]["helper"] == "H"


@given(st.integers(1, 40), st.integers(0, 1000))
def test_documents_round_trip_byte_identically(n, seed):
    p = plan(random_topology(n, seed), random_floor(n, seed, helpers=1), routes=False)
    text = dumps(docs.plan_document(p))
    again = dumps(docs.plan_document(docs.read_plan(json.loads(text))))
    assert again == text
    assigned = dumps(docs.assigned_document(docs.read_assignment(json.loads(dumps(docs.assigned_document(p.assignment))))))
    assert assigned == dumps(docs.assigned_document(p.assignment))


def test_every_emitted_document_matches_its_schema(task):
    _name, topology, floor = task
    u = validate(topology)
    _check(docs.unfolded_document(u), "unfolded")
    _check(docs.root_document(u), "root")
    _check(docs.validation_document(u, floor), "validation")
    p = plan(topology, floor)
    _check(docs.assigned_document(p.assignment), "assigned")


def test_schemas_are_valid_2020_12():
    for name in ("topology", "poses", "unfolded", "assigned", "plan", "root", "validation"):
        s = schema(name)
        assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        jsonschema.Draft202012Validator.check_schema(s)


def test_mixed_int_and_string_ids_survive_the_round_trip():
    import numpy as np

    from smores_cli.core.geometry import Face
    from smores_cli.core.model import Connection, Floor, Poses, Topology

    t = Topology("mixed", 0.08, (0, "arm"), (Connection("arm", Face.TOP, 0, Face.BOTTOM),))
    floor = Floor(Poses(("a", 7), np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])), Poses((), np.zeros((0, 3))))
    p = plan(t, floor)
    back = docs.read_plan(json.loads(dumps(docs.plan_document(p))))
    assert set(back.assignment.mapping) == {0, "arm"}
    assert set(back.assignment.mapping.values()) == {"a", 7}


def test_a_plan_carries_the_topology_joints_and_old_plans_load_without_them():
    top, _ = load_topology(str(EXAMPLES / "walker-standing" / "topology.yaml"))
    floor, _ = load_poses(str(EXAMPLES / "walker-standing" / "poses.yaml"))
    doc = json.loads(dumps(docs.plan_document(plan(top, floor))))
    _check(doc, "plan")
    assert doc["topology"]["joints"]["1"] == {"pan": 0.0, "tilt": -1.5708, "left": 0.0, "right": 0.0}
    back = docs.read_plan(doc).assignment.unfolding.topology
    assert dict(back.joints) == {m: JointAngles(tilt=-1.5708) for m in (1, 2, 3, 4)}
    del doc["topology"]["joints"]
    assert docs.read_plan(doc).assignment.unfolding.topology.joints == ()


def test_a_deployment_round_trips_through_its_document():
    d = Deployment({("a", Dof.TILT): np.array([[0.0, 0.0], [1.0, 0.5]]),
                    (2, Dof.PAN): np.array([[0.0, 0.0], [1.0, 0.0], [3.0, -1.0]])}, 3.0,
                   {"a": JointAngles(tilt=0.5), 2: JointAngles(pan=-1.0)}, 0.5, "one at a time, distal first")
    doc = json.loads(dumps(docs.deploy_document(d, "t")))
    _check(doc, "deploy")
    back = docs.read_deployment(doc)
    assert back.duration == 3.0 and back.staging == d.staging and back.joint_speed == 0.5
    assert back.working == d.working  # ids typed by the trajectories' ids: 2 stays an integer
    assert set(back.trajectories) == set(d.trajectories)
    for k, rows in d.trajectories.items():
        np.testing.assert_array_equal(back.trajectories[k], rows)
    assert dumps(docs.deploy_document(back, "t")) == dumps(doc)


def test_every_document_of_a_topology_with_joints_matches_its_schema():
    top, _ = load_topology(str(EXAMPLES / "walker-standing" / "topology.yaml"))
    floor, _ = load_poses(str(EXAMPLES / "walker-standing" / "poses.yaml"))
    p = plan(top, floor)
    for doc, name in ((docs.unfolded_document(p.assignment.unfolding), "unfolded"),
                      (docs.assigned_document(p.assignment), "assigned"), (docs.plan_document(p), "plan")):
        _check(doc, name)
        assert doc["topology"]["joints"]["2"]["tilt"] == -1.5708
        assert dict(docs.read_unfolding(doc).topology.joints) == dict(top.joints)
