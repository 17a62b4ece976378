"""``smores execute``: a routed plan on real (or emulated) modules over UDP (the imperative shell).

Builds :class:`smores_cli.execution.link.udp_fleet.UdpFleet` from a fleet file (where each
module and the motion-capture stream listen, ``docs/protocol.md``), waits for
every module and its pose, and hands it to
:func:`smores_cli.execution.session.run_session`: the same executive and the same MCAP
channels as ``smores simulate``.  Whatever ends the run (success, a failed
action, a module that stops answering, lost poses, Ctrl-C), the modules get
the stop burst and the log is finalised.
"""

from __future__ import annotations

from smores_cli.core import InputError, id_key
from smores_cli.io import read_initial_connections

from ..executive import require_routes
from ..fleet import start_poses
from ..session import run_session

__all__ = ["execute_on_fleet"]


def execute_on_fleet(plan, plan_doc: dict, fleet_doc: dict, *, key: bytes | None = None, log_path=None,
                     max_time: float | None = None, progress=None, fleet_file: str | None = None) -> dict:
    """Run ``plan`` on the fleet of ``fleet_doc``; return its ``smores.report/1`` document (``world: "udp"``).

    ``plan``, ``plan_doc``, ``max_time`` (wall seconds), ``log_path`` and
    ``progress`` are those of :func:`~smores_cli.execution.session.run_session`.

    Parameters
    ----------
    fleet_doc : dict
        ``{"modules": {id: {"host", "port"}}, "mocap": {"host", "port"}}``.
    key : bytes, optional
        Shared key: every datagram is signed (HMAC-SHA256) and unsigned ones are refused.
    fleet_file : str, optional
        The fleet file's name, for error messages.

    Raises
    ------
    InputError
        If the fleet lacks a module or helper of the plan.
    ExecutionError
        If the fleet does not come up (modules silent, no poses).
    """
    from .udp_fleet import UdpFleet

    require_routes(plan)
    need = set(start_poses(plan))
    have = set(fleet_doc.get("modules", {}))
    missing = sorted(need - have, key=id_key)
    if missing:
        raise InputError(f"the fleet has no module {missing[0]!r} of the plan", file=fleet_file, field="modules",
                         expected=f"every module and helper of the plan ({len(need)})")
    width = plan.assignment.unfolding.topology.module_width
    initial, undock = read_initial_connections(plan_doc)  # a reconfiguration: the modules start connected
    with UdpFleet(fleet_doc, key=key, module_width=width) as fleet:
        return run_session(plan, plan_doc, fleet, world="udp", log_path=log_path, max_time=max_time,
                           progress=progress, initial=initial, undock=undock)
