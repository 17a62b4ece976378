"""Experiments: random instances, experiment files as data, and batches (``smores generate``, ``smores batch``).

``generation``, ``floors``
    Random valid topologies; random floors (start poses) for them.
``experiment``, ``experiment_file``
    An experiment expanded into its runs; the experiment file's loader.
``results``
    Rows, ``results.csv`` and ``summary.md``.
``batch``
    The engine: a local process pool or a Dask cluster, resumable results folders.
"""

from smores_cli._exports import lazy_exports

_NAMES = {
    **dict.fromkeys(["SHAPES", "generate_topology", "random_topology"], "generation"),
    **dict.fromkeys(["generate_floor", "random_floor", "min_spread"], "floors"),
    **dict.fromkeys(["RunSpec", "Experiment", "expand", "auto_spread", "helpers_for"], "experiment"),
    "load_experiment": "experiment_file",
    **dict.fromkeys(["COLUMNS", "make_row", "failed_row", "results_csv", "parse_results_csv", "summary_markdown"],
                    "results"),
    **dict.fromkeys(["BatchResult", "Interrupted", "run_batch", "run_log", "one_line", "lost_run"], "batch"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
