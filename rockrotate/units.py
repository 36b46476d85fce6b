"""Unit constants: multiply a user-facing value to get SI (``length = length_cm * CM``)."""
import math

MM = 1e-3  # [m]
CM = 1e-2  # [m]
DEG = math.pi / 180.0  # [rad]
