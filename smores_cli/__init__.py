"""smores: plan and execute the parallel self-assembly of SMORES-EP modular robots.

Implements Liu, Lin, Kim and Yim, "SMORES-EP, a Modular Robot with Parallel
Self-assembly", Autonomous Robots (2022).  The package is built in layers
(the contract is in ``pyproject.toml`` and ``make test`` checks it):

``cli``
    The command line (a thin shell over the use cases).
``planning``, ``reconfiguration``, ``experiment_runs``
    The use cases: plan an assembly, a reconfiguration, one experiment run.
``execution``, ``experiments``
    The plan executive and its two worlds (``execution.sim``: PyBullet;
    ``execution.link``: modules over UDP); instance generation and batches.
``motion``, ``verify``, ``io``
    Routing and choreography (Sec. 5.3, 6); the independent plan checker,
    which sees only ``core``; files, documents, run logs and plots.
``core``
    The pure model and algorithms of Sec. 4-5 and 6.4.

Each wing names in its ``__init__`` what the others may use.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
