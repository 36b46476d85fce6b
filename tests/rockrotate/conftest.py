"""Painted-image fixtures for the rockrotate tests.

``paint`` is a session-scoped, caching front to :func:`rockrotate.painter.paint_tube`: the same
arguments give the same (read-only) :class:`PaintedTube`, painted once per session, so several
tests can share an expensive picture. The arrays are made read-only so that a test (or the
code under test) that writes into its input fails loudly instead of spoiling the cache.
"""
from __future__ import annotations

import pytest

from rockrotate.painter import PaintedTube, paint_tube

#: size used by most tests: big enough for 4x20 cells of ~20 beads, fast to paint
SMALL_TUBE = dict(length_px=1000, height_px=240)


@pytest.fixture(scope="session")
def small_tube() -> dict:
    """Tube size of most painter tests (``length_px``, ``height_px``)."""
    return dict(SMALL_TUBE)


def _frozen(painted: PaintedTube) -> PaintedTube:
    for array in (painted.image, painted.labels, painted.tube_labels, painted.corners_xy,
                  *painted.beads.values()):
        array.setflags(write=False)
    return painted


def _key(kwargs: dict):
    def norm(value):
        if isinstance(value, (list, tuple)):
            return tuple(norm(v) for v in value)
        return value
    return tuple(sorted((k, norm(v)) for k, v in kwargs.items()))


@pytest.fixture(scope="session")
def paint():
    """``paint(**kwargs)`` -> cached, read-only ``paint_tube(**kwargs)``."""
    cache: dict = {}

    def _paint(**kwargs) -> PaintedTube:
        key = _key(kwargs)
        if key not in cache:
            cache[key] = _frozen(paint_tube(**kwargs))
        return cache[key]

    return _paint


@pytest.fixture(scope="session")
def mixed_tube(paint) -> PaintedTube:
    """A clean, level, well-mixed tube (seed 1)."""
    return paint(seed=1, pattern="mixed", **SMALL_TUBE)


@pytest.fixture(scope="session")
def segregated_tube(paint) -> PaintedTube:
    """A clean, level tube with the small beads (A) at the bottom (seed 1)."""
    return paint(seed=1, pattern="segregated", **SMALL_TUBE)
