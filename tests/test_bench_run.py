"""bench/run.py, the regression guard of ``make bench``: tables parsed, cells matched, big changes flagged."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_run", ROOT / "bench" / "run.py")
run = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run)

RECORDED = """# Performance

| case | modules | wall s | real-time factor | result |
|---|---:|---:|---:|---|
| holonomic vehicle | 9 | 4.6 | 13.9 | assembled |
| random tree | 100 | 16.1 | 3.7 | window |

| modules | noise | assembled | retries |
|---:|---|---:|---:|
| 10 | none | 4/4 | 0 |
| 10 | 2 mm, 0.01 rad | 3/4 | 9 |
"""


def test_tables_and_numbers():
    (h1, r1), (_, r2) = run.tables(RECORDED)
    assert h1[0] == "case" and len(r1) == 2 and r2[1][1] == "2 mm, 0.01 rad"
    assert [run.numbers(c) for c in ("1,234", "42%", "3.5 s", "1e-3", "4/4", "none", "-")] == \
        [1234.0, 42.0, 3.5, 0.001, None, None, None]


def test_a_fourfold_slowdown_is_flagged_and_noise_is_not():
    new = RECORDED.replace("| 4.6 | 13.9 |", "| 18.4 | 3.5 |").replace("| 16.1 | 3.7 |", "| 17.0 | 3.5 |")
    found = run.compare(new, RECORDED)
    assert [(key, column, round(ratio, 2)) for _, key, column, _, _, ratio in found] == [
        (("holonomic vehicle",), "wall s", 4.0), (("holonomic vehicle",), "real-time factor", 0.25)]


def test_rows_are_matched_by_their_labels_and_tables_by_their_header():
    new = RECORDED.replace("| 10 | 2 mm, 0.01 rad | 3/4 | 9 |", "| 10 | 2 mm, 0.01 rad | 3/4 | 30 |")
    (hit,) = run.compare(new, RECORDED)
    assert hit[1] == ("10", "2 mm, 0.01 rad") and hit[2] == "retries" and hit[5] == 30 / 9
    other = new.replace("| modules | noise | assembled | retries |", "| modules | noise | assembled | tries |")
    assert run.compare(other, RECORDED) == []  # a table the docs do not have is not compared


def test_rows_with_the_same_label_match_in_order_within_and_across_tables_of_one_header():
    recorded = """| case | modules | wall s |
|---|---:|---:|
| random tree | 100 | 10.8 |
| random tree | 1000 | 71.2 |

| case | modules | wall s |
|---|---:|---:|
| random tree | 5000 | 400.0 |
"""
    assert run.compare(recorded, recorded) == []  # a page against itself changes nothing
    one_table = """| case | modules | wall s |
|---|---:|---:|
| random tree | 100 | 11.0 |
"""
    assert run.compare(one_table, recorded) == []  # the first recorded row, not the last
    slower = recorded.replace("| 1000 | 71.2 |", "| 1000 | 300.0 |")
    (hit,) = run.compare(slower, recorded)
    assert hit[2] == "wall s" and (hit[3], hit[4]) == ("71.2", "300.0")


def test_every_benchmark_script_exists():
    for _, argv in run.BENCHMARKS:
        assert (ROOT / argv[0]).is_file()
