"""smores: plan and execute the parallel self-assembly of SMORES-EP modular robots.

Implements Liu, Lin, Kim and Yim, "SMORES-EP, a Modular Robot with Parallel
Self-assembly", Autonomous Robots (2022).  The planning core (validation,
root_search, unfolding, assignment, sequencing, planning) is pure; file I/O
lives in :mod:`smores_cli.io` and the command line in :mod:`smores_cli.cli`.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
