"""The independent plan checker (``smores check``).

It sees only :mod:`smores_cli.core` (the model and geometry), never the
router in :mod:`smores_cli.motion`: a plan is recomputed and checked from its
own data, so a bug in the router cannot hide in the checker.  :func:`check_deployment` re-checks a deploy
phase (``smores deploy``) on its own samples, the same way.
"""

from smores_cli._exports import lazy_exports

_NAMES = {**dict.fromkeys(["CLEARANCE", "KINDS", "Limits", "PENETRATION", "Violation", "check_plan",
                           "first_violation"],
                          "checking"),
          **dict.fromkeys(["closest_approach", "near_segments", "standing_since"], "collisions"),
          **dict.fromkeys(["CHECK_STEP", "DEPLOY_KINDS", "DeployCheck", "DeployViolation", "check_deployment"],
                          "deploy_check")}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
