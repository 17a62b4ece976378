"""The imperative shell's file side: YAML/JSON in, JSON out, schemas, run logs, plots.

``yaml_source``, ``schemas``, ``files``, ``limits``
    YAML with line numbers, the JSON Schemas, the loaders of the input files, the limits of what is read.
``documents``
    The JSON documents of every step (``smores.plan/1`` and friends), both ways.
``output``, ``instances``, ``summary``
    Atomic writes and canonical JSON; topologies and floors as YAML; the plan summary.
``runlog``, ``plots``, ``result_plots``
    The MCAP run log (Foxglove-readable); matplotlib figures of runs and of batches.

Imports only :mod:`smores_cli.core`; the core never imports this.
"""

from smores_cli._exports import lazy_exports

_NAMES = {
    **dict.fromkeys(["read_text", "load_topology", "load_poses", "load_json", "load_fleet", "DEFAULT_MODULE_WIDTH",
                     "check_key_file"], "files"),
    **dict.fromkeys(["dumps", "write_text"], "output"),
    **dict.fromkeys(["topology_yaml", "poses_yaml"], "instances"),
    "summary_text": "summary",
    "parse_yaml": "yaml_source", "locate_error": "yaml_source", "field_path": "yaml_source",
    **dict.fromkeys(["check_values", "MAX_TEXT_BYTES", "MAX_DOCUMENT_BYTES", "MAX_DEPTH", "MAX_ALIAS_NODES"],
                    "limits"),
    "read_initial_connections": "documents",
    **dict.fromkeys(["read_deploy_phase", "deploy_report_fields"], "deploy_phase"),
    **dict.fromkeys(["RunLog", "Run", "read_run"], "runlog"),
    "RESULT_KINDS": "plots", "plot_run": "plots", "plot_results": "result_plots",
}
_MODULES = ("documents", "schemas")
__all__ = sorted([*_NAMES, *_MODULES])
__getattr__, __dir__ = lazy_exports(__name__, _NAMES, _MODULES)
