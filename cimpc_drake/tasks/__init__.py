"""Tasks: the shipped reference motions, one module per robot or task family.

A task module defines a motion's :class:`~cimpc_drake.planning.trajopt.MotionSpec`
(horizon, constraints, costs, solver schedule), its hand-written guess (built from
the public helpers of :mod:`cimpc_drake.planning.guesses`) and its task checks.
This room sits above ``planning`` and ``robots`` (it names robots; the generic
optimisers never do) and below ``systems`` and ``diagrams``.

    >>> from cimpc_drake.tasks import get_motion, load_reference
    >>> get_motion("hopper_forward").T
    92
"""

from .registry import get_motion, load_reference, motion_names, reference_path, references_dir, register_motion

__all__ = ["get_motion", "load_reference", "motion_names", "reference_path", "references_dir", "register_motion"]
