"""Simulation backends of :class:`smores_cli.fleet.Fleet` (PyBullet, the optional ``sim`` extra).

``from smores_cli.sim import PyBulletWorld`` imports PyBullet only when the name is used.
"""

__all__ = ["PyBulletWorld"]


def __getattr__(name):
    if name == "PyBulletWorld":
        from .world import PyBulletWorld

        return PyBulletWorld
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
