"""Execution: one plan executive, two worlds (Sec. 3 and 5.3).

``fleet``
    The small fleet interface the executive talks to (wheels, EP-Faces, poses).
``executive``, ``control``
    Route following, pose adjustment (Eq. 6), approach, helpers and retries.
``ideal_fleet``
    An exact fleet (Eq. 4, ideal EP-Faces) for tests and the emulator.
``session``
    One logged run: the executive, the MCAP log, the report (and a deploy phase after the assembly).
``joints``, ``fleet_deploy``
    DOF angles tracking their commands (the ideal fleet, the emulator); a deploy phase through a fleet.
``sim``
    The PyBullet world and ``smores simulate``.
``link``
    The UDP protocol, the UDP fleet, the emulator and ``smores execute``.
"""

from smores_cli._exports import lazy_exports

_NAMES = {
    "Fleet": "fleet", "floor_poses": "fleet", "start_poses": "fleet",
    "execute": "executive", "require_routes": "executive",
    "IdealFleet": "ideal_fleet",
    "run_session": "session",
    "deploy_on_fleet": "fleet_deploy", "JointTracker": "joints",
    "simulate": "sim.simulate",
    **dict.fromkeys(["ArticulatedWorld", "DeployOutcome", "deploy"], "sim.articulated"),
    "execute_on_fleet": "link.execute", "serve": "link.emulator", "read_key": "link.protocol",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
