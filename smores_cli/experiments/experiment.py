"""Batch experiments as data (``smores batch``): an experiment expanded into its runs (pure).

An experiment (``schemas/experiment.schema.json``, loaded by
:mod:`smores_cli.experiments.experiment_file`) is expanded into a deterministic,
ordered tuple of :class:`RunSpec`: instances in file order, then each
instance's sizes, seeds, noise levels and schedule modes.  A run's id names
its folder under the results folder, e.g. ``mobile-manipulator/s0-paper``,
``trees/n100-s3-pipelined`` or ``rc-car/s0-paper-noise1`` (simulations carry
the index of their noise level).

A spec carries everything a worker needs and nothing of the client's file
system: the contents of the instance's files (:class:`Text`) or the settings
to generate them.  :meth:`RunSpec.key` is its identity for resuming a batch
(file contents by their SHA-256).

Nothing here touches files, processes or clocks; :mod:`smores_cli.experiments.batch` is
the shell that runs the specs.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field

from smores_cli.core import InputError, Kinematics

from .floors import min_spread

__all__ = [
    "MODES",
    "RUNS",
    "UNROUTED",
    "Experiment",
    "FloorSettings",
    "RunSpec",
    "Text",
    "TopologySettings",
    "auto_spread",
    "expand",
    "helpers_for",
]

RUNS = ("plan", "simulate")
MODES = ("paper", "pipelined")
UNROUTED = "unrouted"
"""The mode of a run that plans Algorithm 2's groups only (``routes: false``)."""

@dataclass(frozen=True)
class Text:
    """A file shipped with a run.

    Attributes
    ----------
    name : str
        How errors name it (the path as the experiment's folder resolves it).
    text : str or None
        Its contents; ``None`` when it could not be read.
    error : str or None
        Why it could not be read (one line), else ``None``.
    folder : str
        The name of the folder it is in (a topology without ``name:`` is named after it).
    """

    name: str
    text: str | None
    error: str | None = None
    folder: str = ""

    def digest(self) -> str:
        """SHA-256 of the contents (of the error when unreadable)."""
        data = self.text if self.text is not None else "unreadable: " + (self.error or "")
        return hashlib.sha256(data.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class TopologySettings:
    """How to generate a topology (:func:`smores_cli.experiments.generation.generate_topology`).

    Attributes
    ----------
    n : int
        Modules.
    shape : str
        ``tree``, ``snake``, ``star`` or ``grid-tree``.
    lr_faces : bool
        Allow LEFT/RIGHT mating faces.
    module_width : float
        w, metres.
    """

    n: int
    shape: str = "tree"
    lr_faces: bool = False
    module_width: float = 0.08


@dataclass(frozen=True)
class FloorSettings:
    """How to generate the poses (:func:`smores_cli.experiments.generation.generate_floor`).

    Attributes
    ----------
    spread : float or None
        How far the poses spread, metres; ``None`` for :func:`auto_spread`.
    min_gap : float
        Least free space between two footprints, metres.
    helpers : int
        Helping modules, at least.
    helpers_per : int or None
        One helper per this many modules (rounded up), when given.
    """

    spread: float | None
    min_gap: float = 0.05
    helpers: int = 0
    helpers_per: int | None = None


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: build the instance, plan it, perhaps simulate it.

    Attributes
    ----------
    experiment : str
        The experiment's name.
    run_id : str
        The run's folder under the results folder (``/``-separated, file-name safe).
    instance : str
        The instance's name.
    seed : int
        Seed of the generated instance and of the simulation's noise.
    mode : str
        ``paper``, ``pipelined`` or ``unrouted``.
    run : str
        ``plan`` or ``simulate``.
    noise : int
        Index of the noise level in the experiment.
    pose_noise, heading_noise : float
        Motion-capture noise (standard deviation), metres and radians.
    topology, poses : Text or None
        The instance's files, when it has them.
    generate : TopologySettings or None
        The generated topology's settings.
    generate_poses : FloorSettings or None
        The generated poses' settings.
    kinematics : Kinematics
        Speed limits and routing cell.
    max_time : float or None
        Simulated seconds before a simulation stops as failed.
    """

    experiment: str
    run_id: str
    instance: str
    seed: int
    mode: str
    run: str = "plan"
    noise: int = 0
    pose_noise: float = 0.0
    heading_noise: float = 0.0
    topology: Text | None = None
    poses: Text | None = None
    generate: TopologySettings | None = None
    generate_poses: FloorSettings | None = None
    kinematics: Kinematics = field(default_factory=Kinematics)
    max_time: float | None = None

    @property
    def routes(self) -> bool:
        """Whether the plan is routed and scheduled."""
        return self.mode != UNROUTED

    @property
    def n(self) -> int | None:
        """Modules, when known before the run (generated topologies)."""
        return self.generate.n if self.generate is not None else None

    @property
    def poses_kind(self) -> str:
        """``file`` or ``generated``."""
        return "file" if self.poses is not None else "generated"

    def key(self) -> dict:
        """What makes this run this run (JSON): equal keys give equal results (timing apart)."""
        return {
            "format": "smores.run/1", "run_id": self.run_id, "run": self.run, "mode": self.mode,
            "seed": self.seed, "pose_noise": self.pose_noise, "heading_noise": self.heading_noise,
            "max_time": self.max_time, "kinematics": asdict(self.kinematics),
            "topology": self.topology.digest() if self.topology is not None else asdict(self.generate),
            "poses": self.poses.digest() if self.poses is not None else asdict(self.generate_poses),
        }


@dataclass(frozen=True)
class Experiment:
    """An experiment: its name and its runs in order."""

    name: str
    run: str
    runs: tuple


def helpers_for(n: int, floor: FloorSettings) -> int:
    """Helping modules of a generated floor with ``n`` modules: ``max(helpers, ceil(n / helpers_per))``."""
    per = 0 if floor.helpers_per is None else -(-n // floor.helpers_per)
    return max(floor.helpers, per)


def auto_spread(count: int, module_width: float, min_gap: float) -> float:
    """``spread: auto``: the side of the square the poses of ``count`` modules and helpers are drawn in, metres.

    1.4 times the smallest side :func:`smores_cli.experiments.generation.generate_floor`
    accepts (:func:`~smores_cli.experiments.generation.min_spread`: the centres' discs
    then cover about a fifth of the square), and at least 1 m, about the
    square the paper's tasks start in (Tables 1-3); rounded to millimetres.
    """
    return round(max(1.0, 1.4 * min_spread(count, min_gap, module_width)), 3)


# --------------------------------------------------------------------------- expanding

def _seeds(value, default) -> tuple:
    if value is None:
        return default
    if isinstance(value, dict):
        start = int(value.get("start", 0))
        return tuple(range(start, start + int(value["count"])))
    return tuple(int(s) for s in value)


def _floor(block: dict, helpers: int) -> FloorSettings:
    spread = block.get("spread", "auto")
    return FloorSettings(spread=None if spread == "auto" else float(spread),
                         min_gap=float(block.get("min_gap", 0.05)), helpers=int(block.get("helpers", helpers)),
                         helpers_per=None if block.get("helpers_per") is None else int(block["helpers_per"]))


def _has(block: dict, key: str) -> bool:
    return block.get(key) is not None


def _instance_sources(i: int, inst: dict, files: dict, helpers: int) -> list:
    """``[(instance name, topology Text | TopologySettings, poses Text | FloorSettings)]`` of one instance."""
    where = f"instances[{i}]"
    given = [k for k in ("topology", "generate") if _has(inst, k)]
    if len(given) != 1:
        what = "both 'topology' and 'generate'" if given else "neither 'topology' nor 'generate'"
        raise InputError(f"instance {inst['name']!r} has {what}", field=where,
                         expected="a topology file (topology:) or generator settings (generate:)")
    if given == ["generate"]:
        for k in ("poses", "generate_poses"):
            if _has(inst, k):
                raise InputError(f"a generated instance takes its poses' settings in generate:, not {k}:",
                                 field=f"{where}.{k}", expected="spread, min_gap, helpers under generate:")
        gen = inst["generate"]
        sizes = gen["modules"] if isinstance(gen["modules"], list) else [gen["modules"]]
        topo = {"shape": str(gen.get("shape", "tree")), "lr_faces": bool(gen.get("lr_faces", False)),
                    "module_width": float(gen.get("module_width", 0.08))}
        floor = _floor(gen, helpers)
        return [(int(n), TopologySettings(n=int(n), **topo), floor) for n in sizes]
    poses = [k for k in ("poses", "generate_poses") if _has(inst, k)]
    if len(poses) != 1:
        what = "both 'poses' and 'generate_poses'" if poses else "neither 'poses' nor 'generate_poses'"
        raise InputError(f"instance {inst['name']!r} has {what}", field=where,
                         expected="a poses file (poses:) or settings to generate them (generate_poses:)")
    topology = files[f"{where}.topology"]
    floor = files[f"{where}.poses"] if poses == ["poses"] else _floor(inst["generate_poses"], helpers)
    return [(None, topology, floor)]


def expand(data: dict, name: str, files: dict) -> Experiment:
    """Expand a schema-checked experiment into its runs.

    Parameters
    ----------
    data : dict
        The experiment file's contents (``schemas/experiment.schema.json``).
    name : str
        The experiment's name when ``data`` has none.
    files : dict
        ``{"instances[i].topology": Text, "instances[i].poses": Text}`` for
        every file the instances name.

    Returns
    -------
    Experiment
        Runs ordered by instance, size, seed, noise level, mode.

    Raises
    ------
    InputError
        With the field at fault: an instance with both or neither of a
        topology and generator settings, a name given twice, a simulation of
        unrouted plans.

    Notes
    -----
    Plan runs ignore ``noise`` and ``max_time``; unrouted instances ignore
    ``modes`` (their runs have mode ``unrouted``).  The top-level ``helpers``
    is the default of generated poses' ``helpers``.
    """
    run = data.get("run", "plan")
    if run not in RUNS:
        raise InputError(f"{run!r} is not allowed", field="run", expected="plan or simulate")
    seeds = _seeds(data.get("seeds"), (0,))
    modes = tuple(data.get("modes") or ("pipelined",))
    noise = tuple((float(z.get("pose", 0.0)), float(z.get("heading", 0.0))) for z in data.get("noise") or [{}])
    kin = Kinematics(**{k: float(v) for k, v in (data.get("kinematics") or {}).items()})
    max_time = None if data.get("max_time") is None or run == "plan" else float(data["max_time"])
    experiment = str(data.get("name", name))
    names, runs = {}, []
    for i, inst in enumerate(data["instances"]):
        where = f"instances[{i}]"
        label = str(inst["name"])
        if label in names:
            raise InputError(f"instance name {label!r} is given twice (also instances[{names[label]}])",
                             field=f"{where}.name", expected="a name per instance")
        names[label] = i
        routes = bool(inst.get("routes", data.get("routes", True)))
        if run == "simulate" and not routes:
            raise InputError("a simulation needs a routed plan", field=f"{where}.routes" if "routes" in inst
                             else "routes", expected="routes: true with run: simulate")
        inst_modes = modes if routes else (UNROUTED,)
        inst_noise = noise if run == "simulate" else ((0.0, 0.0),)
        for n, topology, floor in _instance_sources(i, inst, files, int(data.get("helpers", 0))):
            for seed in _seeds(inst.get("seeds"), seeds):
                for k, (pose, heading) in enumerate(inst_noise):
                    for mode in inst_modes:
                        stem = (f"n{n}-" if n is not None else "") + f"s{seed}-{mode}"
                        run_id = f"{label}/{stem}" + (f"-noise{k}" if run == "simulate" else "")
                        runs.append(RunSpec(
                            experiment=experiment, run_id=run_id, instance=label, seed=seed, mode=mode, run=run,
                            noise=k, pose_noise=pose, heading_noise=heading,
                            topology=topology if isinstance(topology, Text) else None,
                            poses=floor if isinstance(floor, Text) else None,
                            generate=topology if isinstance(topology, TopologySettings) else None,
                            generate_poses=floor if isinstance(floor, FloorSettings) else None,
                            kinematics=kin, max_time=max_time))
    return Experiment(name=experiment, run=run, runs=tuple(runs))
