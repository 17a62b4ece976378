"""Schema checks of plan documents: the routes' rows are tested in a plain loop, with the same outcome."""

import copy
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smores_cli.core.errors import InputError
from smores_cli.io import documents as docs
from smores_cli.io import schemas
from smores_cli.io.output import dumps
from smores_cli.io.yaml_source import Source
from smores_cli.planning import plan

from .conftest import load_task


@pytest.fixture(scope="module")
def plan_doc():
    """The rc-car's routed plan as ``smores plan`` writes it (through its JSON text)."""
    return json.loads(dumps(docs.plan_document(plan(*load_task("rc-car"), routes=True))))


def _outcome(doc, full: bool, monkeypatch):
    """(message, field, line, expected) of checking ``doc`` as a plan, or None if it passes; with ``full``,
    jsonschema reads every row."""
    with monkeypatch.context() as m:
        if full:
            m.setattr(schemas, "_without_rows", lambda data, name: None)
        try:
            schemas.check(doc, "plan", Source("plan.json"))
        except InputError as err:
            return str(err), err.field, err.line, err.expected
    return None


def test_a_routed_plan_passes_with_each_route_read_to_its_first_row_by_jsonschema(plan_doc):
    schemas.check(plan_doc, "plan", Source("plan.json"))
    light = schemas._without_rows(plan_doc, "plan")
    assert light is not None and light["routes"].keys() == plan_doc["routes"].keys()
    assert all(len(rows) == 1 for rows in light["routes"].values())
    assert {k: v for k, v in light.items() if k != "routes"} == {k: v for k, v in plan_doc.items() if k != "routes"}


_BAD = st.sampled_from([True, None, "1.5", [1.0], {"t": 1.0}])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_a_broken_row_is_reported_as_the_whole_schema_reports_it(plan_doc, monkeypatch, data):
    doc = copy.deepcopy(plan_doc)
    ids = sorted(doc["routes"])
    rid = data.draw(st.sampled_from(ids), label="route")
    rows = doc["routes"][rid]
    how = data.draw(st.sampled_from(["value", "short", "long", "row", "empty", "route"]), label="how")
    k = data.draw(st.integers(0, len(rows) - 1), label="row")
    if how == "value":
        rows[k][data.draw(st.integers(0, 3))] = data.draw(_BAD)
    elif how == "short":
        rows[k] = rows[k][:3]
    elif how == "long":
        rows[k] = rows[k] + [0.0]
    elif how == "row":
        rows[k] = data.draw(_BAD)
    elif how == "empty":
        doc["routes"][rid] = []
    else:
        doc["routes"][rid] = data.draw(_BAD)
    fast = _outcome(doc, False, monkeypatch)
    assert fast is not None
    assert fast == _outcome(doc, True, monkeypatch)


def test_an_error_outside_the_routes_is_reported_as_before(plan_doc, monkeypatch):
    doc = copy.deepcopy(plan_doc)
    doc["makespan"] = "long"
    assert _outcome(doc, False, monkeypatch) == _outcome(doc, True, monkeypatch) is not None
