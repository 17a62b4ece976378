"""One run of an experiment: build the instance, plan it, perhaps simulate it (a use case of ``smores batch``).

:func:`execute_run` is what :func:`smores_cli.experiments.run_batch` runs on
each worker (a process of the local pool or a Dask worker).  It is the same
work as ``smores plan`` (and ``smores simulate``) on the run's files, timed:
the instance is read back from its YAML exactly as those commands would read
the copies in the run's folder, so every run can be redone by hand.
"""

from __future__ import annotations

import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

import yaml

from smores_cli.core import InputError, SmoresError
from smores_cli.experiments import (
    RunSpec,
    auto_spread,
    failed_row,
    generate_floor,
    generate_topology,
    helpers_for,
    make_row,
    one_line,
    run_log,
)
from smores_cli.io import documents as docs
from smores_cli.io import dumps, load_poses, load_topology, locate_error, poses_yaml, topology_yaml
from smores_cli.planning import plan as plan_core

__all__ = ["execute_run"]


def _load(loader, disk: Path, display: str):
    """``loader(disk)`` with errors and source naming ``display`` instead of the temporary file."""
    try:
        value, source = loader(str(disk))
    except SmoresError as err:
        if err.file == str(disk):
            err.file = display
        raise
    return value, replace(source, file=display)


def _stage(text: str, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _instance(spec: RunSpec, tmp: Path, files: dict):
    """Build ``spec``'s instance in ``tmp``: its YAML texts go into ``files``; returns (topology, floor, sources).

    Both are read back from their YAML, as ``smores plan`` would read the copies in the run's folder.
    """
    if spec.topology is not None:
        t = spec.topology
        if t.text is None:
            raise InputError(t.error or "cannot read the file")
        disk = _stage(t.text, tmp / "topology" / (t.folder or "instance"), Path(t.name).name)
        topology, tsrc = _load(load_topology, disk, t.name)
        # a topology without name: is named after its folder; the copy says so, to plan the same there
        files["topology.yaml"] = t.text if "name" in tsrc.lines else \
            yaml.safe_dump({"name": topology.name}, default_flow_style=False) + t.text
    else:
        g = spec.generate
        made = generate_topology(g.n, spec.seed, shape=g.shape, lr_faces=g.lr_faces, module_width=g.module_width,
                                 cell=spec.kinematics.cell, name=f"{spec.instance}-n{g.n}-s{spec.seed}")
        files["topology.yaml"] = topology_yaml(made)
        disk = _stage(files["topology.yaml"], tmp / "topology" / spec.instance, "topology.yaml")
        topology, tsrc = _load(load_topology, disk, f"{spec.run_id}/topology.yaml")
    if spec.poses is not None:
        p = spec.poses
        if p.text is None:
            raise InputError(p.error or "cannot read the file")
        files["poses.yaml"] = p.text
        disk = _stage(p.text, tmp / "poses" / (p.folder or "instance"), Path(p.name).name)
        floor, psrc = _load(load_poses, disk, p.name)
    else:
        f = spec.generate_poses
        n = len(topology.modules)
        spread = f.spread if f.spread is not None else auto_spread(n + helpers_for(n, f), topology.module_width,
                                                                 f.min_gap)
        made = generate_floor(topology, spread, f.min_gap, spec.seed, helpers=helpers_for(n, f))
        files["poses.yaml"] = poses_yaml(made)
        disk = _stage(files["poses.yaml"], tmp / "poses" / spec.instance, "poses.yaml")
        floor, psrc = _load(load_poses, disk, f"{spec.run_id}/poses.yaml")
    return topology, floor, {"topology": tsrc, "poses": psrc}


def execute_run(spec: RunSpec) -> dict:
    """Run one spec; never raises an ``Exception`` (a failure is a failed row).

    Parameters
    ----------
    spec : RunSpec
        The run: its instance (file contents or generator settings), mode,
        kinematics and, for a simulation, seed, noise and time limit.

    Returns
    -------
    dict
        ``{"row": dict, "files": {name: str or bytes}}``: the ``results.csv``
        row (:func:`smores_cli.experiments.make_row`) and the run's files
        (``topology.yaml``, ``poses.yaml``, ``plan.json``, ``report.json``,
        ``run.mcap``, ``run.log``; those made before a failure).
    """
    start = time.perf_counter()
    files: dict = {}
    measured: dict = {}
    detail = None
    with tempfile.TemporaryDirectory(prefix="smores-run-") as tmp_name:
        tmp = Path(tmp_name)
        try:
            topology, floor, sources = _instance(spec, tmp, files)
            measured.update(n=len(topology.modules), helpers=len(floor.helpers))
            t0 = time.perf_counter()
            try:
                plan = plan_core(topology, floor, False, routes=spec.routes,
                                 schedule=spec.mode if spec.routes else "pipelined", kinematics=spec.kinematics)
            except SmoresError as err:
                raise locate_error(err, sources) from None
            measured["planning_time"] = time.perf_counter() - t0
            doc = docs.plan_document(plan)
            files["plan.json"] = dumps(doc)
            measured.update(groups=len(plan.groups), actions=sum(len(g.actions) for g in plan.groups),
                            planned_makespan=doc.get("makespan"), makespan=doc.get("makespan"), success=True)
            if spec.run == "simulate":
                from smores_cli.execution import simulate

                log_path = tmp / "run.mcap"
                try:
                    report = simulate(plan, doc, seed=spec.seed, pose_noise=spec.pose_noise,
                                      heading_noise=spec.heading_noise, max_time=spec.max_time, gui=False,
                                      log_path=str(log_path))
                finally:
                    if log_path.exists():
                        files["run.mcap"] = log_path.read_bytes()
                files["report.json"] = dumps(report)
                acts = report.get("actions") or []
                measured.update(success=bool(report["success"]), makespan=report.get("makespan"),
                                docked=sum(a.get("outcome") == "docked" for a in acts),
                                retries=sum(int(a.get("retries") or 0) for a in acts),
                                realtime_factor=report.get("realtime_factor"), message=report.get("message"),
                                error=None if report["success"] else "SimulationFailed")
            measured["wall_time"] = time.perf_counter() - start
            row = make_row(spec, measured)
        except Exception as exc:  # noqa: BLE001 - every failure of a run is a row, never lost
            if not isinstance(exc, SmoresError):
                detail = traceback.format_exc()
            measured["wall_time"] = time.perf_counter() - start
            row = failed_row(spec, type(exc).__name__, one_line(exc), measured)
    files["run.log"] = run_log(spec, row, detail)
    return {"row": row, "files": files}
