"""Contact layer: terrains, contact points, and building plants for a robot description.

``terrain`` and ``points`` are numpy-only; ``plant`` imports pydrake lazily.
This layer never imports ``cimpc_drake.robots`` (robot specs are duck-typed).
"""

from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact.terrain import Surface, Terrain

__all__ = ["BodyTorqueInput", "ContactPoint", "Surface", "Terrain"]
