"""twin: a Numba DEM digital twin of the rock-and-rotate tube, its protocol and renderer."""
from rockrotate import __version__

__all__ = ["__version__"]
