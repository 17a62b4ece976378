"""Rows, results.csv and the summary of a batch (pure)."""

from __future__ import annotations

import csv
import io

import pytest

from smores_cli.core.errors import InputError
from smores_cli.experiments.results import (
    COLUMNS,
    failed_row,
    make_row,
    parse_results_csv,
    results_csv,
    summary_markdown,
)

from .test_experiment import one_spec as _spec

CONTRACT = ("instance", "n", "seed", "mode", "success", "makespan", "planning_time", "wall_time")


def test_rows_have_the_contract_columns_and_failures_keep_their_message():
    row = make_row(_spec(), {"n": 2, "helpers": 0, "success": True, "makespan": 12.5, "planning_time": 0.25,
                             "wall_time": 0.5, "groups": 1, "actions": 1, "planned_makespan": 12.5})
    assert list(row) == list(COLUMNS)
    assert set(CONTRACT) <= set(row)
    assert (row["instance"], row["n"], row["seed"], row["mode"], row["success"], row["makespan"]) == \
        ("pair", 2, 0, "pipelined", True, 12.5)
    bad = failed_row(_spec(), "PlanningError", "no route\nfor module 3", {"n": 2})
    assert (bad["success"], bad["error"], bad["message"], bad["n"]) == (False, "PlanningError",
                                                                       "no route for module 3", 2)


def test_results_csv_round_trips_typed_values():
    rows = [make_row(_spec(), {"n": 2, "success": True, "makespan": 12.5, "planning_time": 0.25}),
            failed_row(_spec(), "InputError", 'p.yaml:3: modules.1: "quoted", with a comma')]
    text = results_csv(rows)
    raw = list(csv.reader(io.StringIO(text)))
    assert raw[0] == list(COLUMNS) and len(raw) == 3
    assert raw[1][COLUMNS.index("success")] == "true" and raw[2][COLUMNS.index("success")] == "false"
    back = parse_results_csv(text, "results.csv")
    assert back[0]["n"] == 2 and back[0]["makespan"] == 12.5 and back[0]["success"] is True
    assert back[0]["docked"] is None
    assert back[1]["message"] == 'p.yaml:3: modules.1: "quoted", with a comma'
    assert back[1]["success"] is False


def test_results_csv_without_a_needed_column_is_an_input_error():
    with pytest.raises(InputError) as err:
        parse_results_csv("instance,seed\nx,0\n", "r.csv")
    assert err.value.file == "r.csv" and "'n'" in err.value.message
    with pytest.raises(InputError, match="not a number"):
        parse_results_csv("instance,n,mode,success\nx,many,paper,true\n", "r.csv")


def test_summary_counts_successes_and_takes_medians_of_successful_runs():
    def row(seed, success, makespan, planning):
        return {**make_row(_spec(), {"n": 2, "success": success, "makespan": makespan, "planning_time": planning,
                                     "wall_time": 1.0}), "seed": seed, "run_id": f"pair/s{seed}-pipelined"}
    rows = [row(0, True, 10.0, 0.1), row(1, True, 20.0, 0.3), row(2, True, 60.0, 0.2),
            {**row(3, False, None, None), "error": "PlanningError", "message": "stuck"}]
    text = summary_markdown("demo", rows)
    assert text.startswith("# demo\n")
    assert "4 runs, 3 succeeded, 1 failed." in text
    assert "| pair | 2 | pipelined | 4 | 3 | 20.0 | - | 0.2 | 1 |" in text
    assert "- `pair/s3-pipelined`: PlanningError: stuck" in text
