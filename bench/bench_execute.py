"""Hardware-link benchmark: CPU per executive tick of `smores execute` with 100 modules over UDP.

Run by ``make bench``.  ``smores emulate`` serves a random 100-module floor
(one helper per ten modules) in its own process on loopback; in this process
the executive runs a routed plan of it on :class:`smores_cli.execution.link.udp_fleet.UdpFleet`
for ``--seconds`` of wall time at 40 Hz.  Reported: ticks, CPU seconds of this
process (the executive, the codec, the sockets; the emulator's CPU is its own)
per tick, and the share of the 25 ms period it uses.  Target:
<= 5 ms CPU per tick with 100 modules, so that 40 Hz holds.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from smores_cli.execution.executive import execute
from smores_cli.execution.link.udp_fleet import UdpFleet
from smores_cli.experiments.floors import random_floor
from smores_cli.experiments.generation import random_topology
from smores_cli.planning import plan

SMORES = Path(sys.executable).parent / "smores"


def _poses_yaml(floor) -> str:
    def block(poses):
        return {m: {"x": float(p[0]), "y": float(p[1]), "theta": float(p[2])} for m, p in zip(poses.ids, poses.array)}
    return yaml.safe_dump({"modules": block(floor.modules), "helpers": block(floor.helpers)})


class _Counting(UdpFleet):
    ticks = 0

    def step(self, dt):
        self.ticks += 1
        super().step(dt)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modules", type=int, default=100)
    parser.add_argument("--seconds", type=float, default=15.0, help="wall seconds of the run")
    args = parser.parse_args(argv)
    n = args.modules
    topology, floor = random_topology(n, 0), random_floor(n, 0, helpers=max(2, n // 10))
    print(f"bench_execute: planning {n} modules", file=sys.stderr, flush=True)
    p = plan(topology, floor, routes=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "poses.yaml").write_text(_poses_yaml(floor))
        emulate = subprocess.Popen([str(SMORES), "emulate", "poses.yaml", "--fleet-out", "fleet.yaml"], cwd=folder,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        try:
            while not (folder / "fleet.yaml").exists():
                time.sleep(0.05)
            doc = yaml.safe_load((folder / "fleet.yaml").read_text())
            with _Counting(doc, module_width=topology.module_width) as fleet:
                cpu0, wall0 = time.process_time(), time.perf_counter()
                outcome = execute(p, fleet, max_time=args.seconds)
                cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
                ticks = fleet.ticks
        finally:
            emulate.terminate()
            emulate.wait(timeout=10)
    per_tick = cpu / max(ticks, 1)
    print("| modules | wall s | ticks | ticks/s | CPU ms per tick | share of the 25 ms period |")
    print("|---:|---:|---:|---:|---:|---:|")
    print(f"| {n} | {wall:.1f} | {ticks} | {ticks / wall:.1f} | {1000 * per_tick:.2f} | {per_tick / 0.025:.0%} |")
    print(f"bench_execute: run ended: {outcome.message or 'assembled'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
