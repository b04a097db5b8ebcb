"""Contact layer: terrains, contact points, and building plants for a robot description.

``terrain`` and ``points`` are numpy-only; ``plant`` and ``model`` import pydrake lazily.
``model`` evaluates the terms of the discrete contact dynamics (``ContactTerms``).
This layer never imports ``cimpc_drake.robots`` (robot specs are duck-typed).
"""

from cimpc_drake.contact.model import ContactModel, ContactTerms, PlantContactModel
from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact.terrain import Surface, Terrain

__all__ = [
    "BodyTorqueInput",
    "ContactModel",
    "ContactPoint",
    "ContactTerms",
    "PlantContactModel",
    "Surface",
    "Terrain",
]
