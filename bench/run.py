"""``make bench``: every benchmark of ``bench/``, then each figure against the one recorded in the docs.

Runs the scripts in the order of ``docs/performance.md`` (their Markdown
tables stream to stdout as they come, progress to stderr), keeps each
script's tables in ``out/bench/<script>.md`` and then compares every number
with the same cell of the same table in ``docs/performance.md`` (a table is
the same when its header row is; a row is the same when its label cells are:
the first cell and any non-numeric cells right after it; the k-th row with a
label matches the k-th recorded one, over the tables with that header in
the order of the page).  It prints the ratio
new / recorded for every cell that changed by more than ``--flag`` (default
1.5x either way), so a 4x slowdown is seen the day it lands; with
``--strict`` it exits 1 if any did.  Which direction is worse depends on the
column (seconds: up is worse; real-time factor, per second: down is worse):
the report names the column.

Usage: ``python bench/run.py [--only NAME ...] [--compare-only] [--flag R] [--strict]``.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

__all__ = ["BENCHMARKS", "compare", "main", "numbers", "tables"]

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "bench"
DOCS = ROOT / "docs" / "performance.md"

BENCHMARKS = (
    ("startup", ["bench/bench_startup.py"]),
    ("plan", ["bench/bench_plan.py"]),
    ("solvers", ["bench/bench_solvers.py"]),
    ("routes", ["bench/bench_routes.py"]),
    ("sim", ["bench/bench_sim.py", "--log"]),
    ("sim-ideal", ["bench/bench_sim.py", "--log", "--engine", "ideal", "--sizes", "100,1000", "--window", "300"]),
    ("assemble", ["bench/bench_sim.py", "--assemble"]),
    ("protocol", ["bench/bench_protocol.py"]),
    ("execute", ["bench/bench_execute.py"]),
    ("mapping", ["bench/bench_mapping.py"]),
    ("reconfigure", ["bench/bench_reconfigure.py"]),
    ("log", ["bench/bench_log.py"]),
)
"""(name, script and arguments), in the order of ``docs/performance.md``."""

_NUMBER = re.compile(r"^[-+]?(\d[\d,]*\.?\d*|\.\d+)(e[-+]?\d+)?\s*(%|x|×|s|ms|MiB|MB)?$", re.IGNORECASE)


def _cells(line: str) -> list:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def tables(text: str) -> list:
    """Markdown tables of ``text`` as ``(header cells, [row cells, ...])``, in order."""
    out, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].lstrip().startswith("|") and i + 1 < len(lines) and set(lines[i + 1].strip()) <= set("|-: "):
            header, rows = _cells(lines[i]), []
            i += 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            out.append((header, rows))
        else:
            i += 1
    return out


def numbers(cell: str) -> float | None:
    """The number a table cell states (``1,234``, ``42%``, ``3.5 s``), or ``None``."""
    m = _NUMBER.match(cell.strip())
    return float(m.group(1).replace(",", "") + (m.group(2) or "")) if m else None


def _key(row: list) -> tuple:
    """The label cells of a row: the first, and the non-numeric cells right after it."""
    key = [row[0]]
    for c in row[1:]:
        if numbers(c) is not None or "/" in c:
            break
        key.append(c)
    return tuple(key)


def compare(new_text: str, recorded_text: str, flag: float = 1.5) -> list:
    """``(header, key, column, recorded, new, ratio)`` for every number of ``new_text``'s tables that differs
    from the same cell of ``recorded_text`` by ``flag`` times or more (either way)."""
    recorded = {}
    for header, rows in tables(recorded_text):
        old_rows = recorded.setdefault(tuple(header), {})
        for r in rows:  # the k-th row with a label, over the tables with this header in order
            old_rows.setdefault(_key(r), []).append(r)
    found = []
    seen = {}
    for header, rows in tables(new_text):
        old_rows = recorded.get(tuple(header))
        if old_rows is None:
            continue
        for row in rows:
            label = (tuple(header), _key(row))
            k = seen[label] = seen.get(label, -1) + 1
            same = old_rows.get(label[1], [])
            if k >= len(same):
                continue
            old = same[k]
            for column, a, b in zip(header, old, row):
                x, y = numbers(a), numbers(b)
                if x is None or y is None or x == y:
                    continue
                ratio = y / x if x else float("inf")
                if ratio >= flag or (ratio <= 1 / flag):
                    found.append((header[0], _key(row), column, a, b, ratio))
    return found


def _run(name: str, argv: list) -> str:
    """Run one benchmark, echoing its stdout as it comes; its stdout, also kept in ``out/bench/<name>.md``."""
    print(f"\n<!-- {' '.join(argv)} -->", flush=True)
    proc = subprocess.Popen([sys.executable, *argv], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stdout:
        sys.stdout.write(line)
        sys.stdout.flush()
        lines.append(line)
    if proc.wait() != 0:
        raise SystemExit(f"bench: {' '.join(argv)} failed with exit code {proc.returncode}")
    text = "".join(lines)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{name}.md").write_text(text)
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="run only these benchmarks (names as in BENCHMARKS)")
    parser.add_argument("--compare-only", action="store_true", help="compare out/bench/*.md without running")
    parser.add_argument("--flag", type=float, default=1.5, help="report cells changed by this ratio or more")
    parser.add_argument("--strict", action="store_true", help="exit 1 if any cell is flagged")
    args = parser.parse_args(argv)
    chosen = [(n, a) for n, a in BENCHMARKS if args.only is None or n in args.only]
    unknown = set(args.only or ()) - {n for n, _ in BENCHMARKS}
    if unknown:
        parser.error(f"unknown benchmarks {sorted(unknown)}; known: {[n for n, _ in BENCHMARKS]}")
    results = {}
    for name, script in chosen:
        path = OUT / f"{name}.md"
        results[name] = path.read_text() if args.compare_only and path.exists() else (
            None if args.compare_only else _run(name, script))
    recorded = DOCS.read_text()
    print(f"\n## Against docs/performance.md (cells changed {args.flag:g}x or more, new / recorded)\n")
    flagged = 0
    for name, text in results.items():
        if text is None:
            continue
        for table, key, column, old, new, ratio in compare(text, recorded, args.flag):
            flagged += 1
            print(f"- {name}: {' / '.join(key)}, {column}: {old} -> {new} ({ratio:.2f}x)")
    print("- nothing changed that much" if not flagged else f"\n{flagged} cells changed {args.flag:g}x or more")
    return 1 if flagged and args.strict else 0


if __name__ == "__main__":
    sys.exit(main())
