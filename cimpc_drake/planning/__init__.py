"""Planning: reference trajectories and the CI-MPC tracking optimiser (eqs. 31-37)."""

from .reference import Reference
from .tracking import Plan, TrackingCost, TrackingOptimizer, TrackingOptions

__all__ = ["Plan", "Reference", "TrackingCost", "TrackingOptimizer", "TrackingOptions"]
