"""The process's worker threads for rockrotate's per-image work (OpenCV, NumPy and the Numba
kernels release the GIL): two, kept for the process, so no image pays for starting them.

Tasks given to :data:`POOL` must not wait on other tasks of the pool.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

__all__ = ["POOL"]

POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="rockrotate")
