"""Mixing indices from per-cell bead-pixel counts: I_s (Eq. 13), fraction of A, Lacey.

Useful-cell rule (one definition, used by every index here): a cell is *useful* when its bead
pixels ``A_i + B_i`` are at least ``min_bead_pixels`` and at least ``min_bead_fraction`` times the
median bead pixels of the cells that hold any bead pixel. Cells thinly covered by beads (the free
surface, a cell mostly outside the bed) are thereby left out, whatever the image resolution.
``min_bead_fraction=0`` with ``min_bead_pixels=1`` keeps every cell that holds a bead pixel.

References
----------
Paper Eq. 13: ``I_s = sqrt(sum_i (C_i - C_avg)^2 / (N - 1))``.
P. M. C. Lacey, J. Appl. Chem. 4, 257 (1954).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError

__all__ = ["useful_cells", "concentrations", "fraction_a", "intensity_of_segregation",
           "lacey_index", "MIN_BEAD_FRACTION"]

MIN_BEAD_FRACTION = 0.25  # default useful-cell threshold [-], fraction of the median cell


def _counts(count_a, count_b) -> tuple[NDArray, NDArray]:
    a = np.asarray(count_a, dtype=np.float64)
    b = np.asarray(count_b, dtype=np.float64)
    if a.shape != b.shape:
        raise RockrotateError(f"count_a and count_b must have the same shape, got {a.shape} "
                              f"and {b.shape}")
    if a.size and (not np.all(np.isfinite(a)) or not np.all(np.isfinite(b))
                   or a.min() < 0 or b.min() < 0):
        raise RockrotateError("pixel counts must be finite and >= 0")
    return a, b


def useful_cells(count_a, count_b, *, min_bead_fraction: float = MIN_BEAD_FRACTION,
                 min_bead_pixels: float = 1) -> NDArray[np.bool_]:
    """Which cells hold enough bead pixels to count (the module's useful-cell rule).

    Parameters
    ----------
    count_a, count_b : array_like of shape (R, C) or (N,)
        Pixels of bead colour A and B per cell [px].
    min_bead_fraction : float, optional
        Minimum bead pixels of a cell as a fraction of the median over cells that hold
        any bead pixels [-], in [0, 1].
    min_bead_pixels : float, optional
        Absolute minimum bead pixels of a useful cell [px], >= 1.

    Returns
    -------
    ndarray of bool, same shape as the counts
    """
    if not (0.0 <= min_bead_fraction <= 1.0):
        raise RockrotateError(f"min_bead_fraction must be in [0, 1], got {min_bead_fraction!r}")
    if not (min_bead_pixels >= 1):
        raise RockrotateError(f"min_bead_pixels must be >= 1, got {min_bead_pixels!r}")
    a, b = _counts(count_a, count_b)
    beads = a + b
    occupied = beads[beads > 0]
    if occupied.size == 0:
        return np.zeros(beads.shape, dtype=bool)
    threshold = max(float(min_bead_pixels), min_bead_fraction * float(np.median(occupied)))
    return beads >= threshold


def fraction_a(count_a, count_b) -> float:
    """Fraction of bead pixels that are colour A over the whole region [-].

    ``sum(A) / sum(A + B)``, the paper's sanity check against the input concentration.

    Raises
    ------
    RockrotateError
        If there are no bead pixels at all.
    """
    a, b = _counts(count_a, count_b)
    total = a.sum() + b.sum()
    if total <= 0:
        raise RockrotateError("no bead pixels in the region")
    return float(a.sum() / total)


def concentrations(count_a, count_b, useful=None) -> NDArray[np.float64]:
    """Per-cell concentration ``C_i = A_i / (A_i + B_i)`` [-]; NaN where a cell is not useful.

    ``useful`` (bool, same shape) defaults to every cell holding a bead pixel.
    """
    a, b = _counts(count_a, count_b)
    beads = a + b
    if useful is None:
        useful = beads > 0
    useful = np.asarray(useful, dtype=bool) & (beads > 0)
    out = np.full(a.shape, np.nan)
    out[useful] = a[useful] / beads[useful]
    return out


def _useful_c(count_a, count_b, min_bead_fraction, min_bead_pixels):
    useful = useful_cells(count_a, count_b, min_bead_fraction=min_bead_fraction,
                          min_bead_pixels=min_bead_pixels)
    n = int(useful.sum())
    if n < 2:
        raise RockrotateError(f"I_s needs at least 2 useful cells, got {n}")
    c = concentrations(count_a, count_b, useful)[useful]
    return c, fraction_a(count_a, count_b)


def intensity_of_segregation(count_a, count_b, *, min_bead_fraction: float = MIN_BEAD_FRACTION,
                             min_bead_pixels: float = 1) -> float:
    """Intensity of segregation I_s of one image (Eq. 13) [-].

    Parameters
    ----------
    count_a, count_b : array_like of shape (R, C) or (N,)
        Pixels of bead colour A and B in each cell [px].
    min_bead_fraction, min_bead_pixels : float, optional
        The useful-cell rule (see the module docstring and :func:`useful_cells`).

    Returns
    -------
    float
        ``sqrt(sum_i (C_i - C_avg)**2 / (N - 1))`` over the N useful cells, with
        ``C_i = A_i / (A_i + B_i)`` and ``C_avg = sum(A) / sum(A + B)`` over the whole region
        (:func:`fraction_a`). 0 for a uniform mixture (or one colour only), 0.5 sqrt(N/(N-1))
        for half the cells pure A and half pure B.

    Raises
    ------
    RockrotateError
        If the shapes differ or fewer than two cells are useful.
    """
    c, c_avg = _useful_c(count_a, count_b, min_bead_fraction, min_bead_pixels)
    return math.sqrt(float(np.sum((c - c_avg) ** 2)) / (c.size - 1))


def lacey_index(count_a, count_b, *, particles_per_cell: float | None = None,
                min_bead_fraction: float = MIN_BEAD_FRACTION, min_bead_pixels: float = 1) -> float:
    """Lacey mixing index ``M = (s0^2 - s^2) / (s0^2 - sR^2)`` [-].

    Lacey's (1954) form: ``s^2 = I_s^2`` is the variance of the useful cells' C_i about
    ``C_avg`` (Eq. 13, N - 1 denominator), ``s0^2 = C_avg (1 - C_avg)`` the variance of a fully
    segregated bed, and ``sR^2 = s0^2 / n`` that of a random mixture whose samples hold ``n``
    particles. M is 0 when fully segregated and 1 when randomly mixed.

    Parameters
    ----------
    count_a, count_b : array_like of shape (R, C) or (N,)
        Pixels of bead colour A and B in each cell [px].
    particles_per_cell : float, optional
        ``n``: *beads* (not pixels: neighbouring pixels of one bead are not independent) per
        cell, e.g. bead pixels per cell divided by the pixel area of one bead. ``None`` takes
        ``n`` as infinite (``sR^2 = 0``), so ``M = 1 - s^2 / s0^2``.
    min_bead_fraction, min_bead_pixels : float, optional
        The useful-cell rule (see :func:`useful_cells`).

    Returns
    -------
    float
        M; 1.0 when only one colour is present (s0 = 0: nothing to segregate).
    """
    if particles_per_cell is not None and not (particles_per_cell > 1):
        raise RockrotateError(f"particles_per_cell must be > 1, got {particles_per_cell!r}")
    c, c_avg = _useful_c(count_a, count_b, min_bead_fraction, min_bead_pixels)
    s2 = float(np.sum((c - c_avg) ** 2)) / (c.size - 1)
    s0 = c_avg * (1.0 - c_avg)
    if s0 <= 0.0:
        return 1.0
    sr = 0.0 if particles_per_cell is None else s0 / particles_per_cell
    return (s0 - s2) / (s0 - sr)
