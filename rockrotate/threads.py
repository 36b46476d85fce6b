"""The process's worker threads for rockrotate's per-image work (OpenCV, NumPy and the Numba
kernels release the GIL): two, kept for the process, so no image pays for starting them.

Tasks given to :data:`POOL` must not wait on other tasks of the pool.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable

__all__ = ["POOL", "shared_map"]

WORKERS = 2
POOL = ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="rockrotate")


def shared_map(call: Callable, items: Iterable) -> list:
    """``[call(x) for x in items]`` on the pool's threads and the calling thread together.

    The calling thread takes tasks too, so the tasks get the workers that are free (one may
    be busy with another task, e.g. a count running ahead) without leaving its own core idle.
    Results in the order of ``items``; an exception of any task is raised here. Must not be
    called from a task of :data:`POOL`.
    """
    items = list(items)
    results = [None] * len(items)
    lock = threading.Lock()
    order = iter(range(len(items)))

    def drain():
        while True:
            with lock:
                n = next(order, None)
            if n is None:
                return
            results[n] = call(items[n])

    helpers = [POOL.submit(drain) for _ in range(min(WORKERS, len(items) - 1))]
    drain()
    for helper in helpers:
        # a helper still queued (its worker busy elsewhere) has nothing left to do
        if not helper.cancel():
            helper.result()
    return results
