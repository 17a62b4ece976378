"""Motion: the routes and the docking choreography of Sec. 5.3 and 6 (navigate, adjust, approach).

``staging``
    Staging points and approach lanes beside each target face.
``primitives``
    Differential-drive motion (Eq. 4): tracks of drives and turns.
``footprints``
    Where the square bodies of docked modules and manoeuvres keep grid modules
    out (safety contract v2): held nodes, walled edges, no-turn nodes.
``spacetime``
    The routing grid (Sec. 6: 10 cm cells centred on m_tau), reservations and
    space-time search.
``clearance``, ``joining``
    Packed modules stepping apart; every module's way onto the grid.
``assembly_order``
    An order of docks in which every approach lane is open.
``choreography``
    The timed plan: routes, pose adjustments, approaches and helpers.
"""

from smores_cli._exports import lazy_exports

_NAMES = {"choreograph": "choreography", "can_order": "choreography"}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
