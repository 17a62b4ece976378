"""The simulated world: PyBullet (the optional ``sim`` extra) and ``smores simulate``.

``world``
    :class:`PyBulletWorld`, a backend of :class:`smores_cli.execution.fleet.Fleet`
    (``docs/physical-model.md``).
``simulate``
    A routed plan in that world, logged to MCAP; then its deploy phase, if it has one.
``articulated``
    :class:`ArticulatedWorld`, modules with their four joints, gravity and breakable connectors, and
    :func:`deploy`, a deploy phase run in it (``docs/joints.md``, "Executed").

``from smores_cli.execution.sim import PyBulletWorld`` imports PyBullet only when the name is used.
"""

from smores_cli._exports import lazy_exports

_NAMES = {"PyBulletWorld": "world", "simulate": "simulate", "ArticulatedWorld": "articulated", "deploy": "articulated",
          "DeployOutcome": "articulated"}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
