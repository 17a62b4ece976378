"""The whole planning pipeline of Sec. 5 as one pure function.

``plan = sequence(assign(unfold(validate(topology)), floor))``; each step is
also a CLI subcommand so the pipeline can be run piecewise through files.
"""

from __future__ import annotations

from .assignment import assign
from .model import Floor, Plan, Topology, Unfolding
from .sequencing import sequence
from .validation import check_floor, validate

__all__ = ["plan", "assign_checked", "sequence_plan"]


def assign_checked(unfolding: Unfolding, floor: Floor):
    """Check the floor against the target, then assign (Sec. 5.1)."""
    check_floor(floor, unfolding.topology)
    return assign(unfolding, floor)


def sequence_plan(assignment) -> Plan:
    """Algorithm 2 on an assignment, as a :class:`Plan`."""
    return Plan(assignment=assignment, groups=sequence(assignment))


def plan(topology: Topology, floor: Floor, spanning_tree: bool = False) -> Plan:
    """Validate, find the root, unfold, assign and sequence (Sec. 4-5.2).

    Parameters
    ----------
    topology : Topology
        The target kinematic topology.
    floor : Floor
        Initial poses of the free modules and helpers (metres, radians).
    spanning_tree : bool
        Drop loop-closing connections instead of rejecting loops.

    Returns
    -------
    Plan
    """
    return sequence_plan(assign_checked(validate(topology, spanning_tree), floor))
