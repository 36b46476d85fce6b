"""Unit constants for the twin (same values as ``rockrotate.units``)."""
from rockrotate.units import CM, DEG, MM

__all__ = ["MM", "CM", "DEG"]
