"""Physical constants shared by every layer (one definition each)."""

__all__ = ["GRAVITY"]

#: standard gravity (m/s²), the magnitude of Drake's default gravity field (−z)
GRAVITY = 9.81
