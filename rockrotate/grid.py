"""Cells of the tube frame: the one cell definition, grid parsing, per-cell label counts.

A grid of ``rows x cols`` cells is laid over a tube-frame image of shape (H, W): rows across the
flow height, columns along the tube length. Cell boundaries are :func:`cell_edges` — the single
definition used by the measurement, the painter and the twin's truth — so that every part of the
project bins pixels identically.
"""
from __future__ import annotations

import re

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError

__all__ = ["cell_edges", "parse_grid", "cell_counts", "cell_index"]


def cell_edges(n_px: int, n_cells: int) -> NDArray[np.int64]:
    """Pixel boundaries of ``n_cells`` near-equal cells over ``n_px`` pixels.

    Parameters
    ----------
    n_px : int
        Length of the axis [px], >= 1.
    n_cells : int
        Number of cells along it, in [1, n_px].

    Returns
    -------
    ndarray of shape (n_cells + 1,), int
        ``round(linspace(0, n_px, n_cells + 1))``: cell ``k`` holds pixels
        ``edges[k] <= i < edges[k + 1]``; ``edges[0] == 0``, ``edges[-1] == n_px``.

    Raises
    ------
    RockrotateError
        If ``n_cells`` is not in [1, n_px].
    """
    n_px, n_cells = int(n_px), int(n_cells)
    if n_cells < 1:
        raise RockrotateError(f"number of cells must be >= 1, got {n_cells}")
    if n_cells > n_px:
        raise RockrotateError(f"grid of {n_cells} cells is larger than the region of {n_px} px")
    return np.round(np.linspace(0, n_px, n_cells + 1)).astype(np.int64)


_GRID = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def parse_grid(text: str) -> tuple[int, int]:
    """Parse ``"ROWSxCOLS"`` (e.g. ``"4x20"``) into ``(rows, cols)``, both >= 1.

    Raises
    ------
    RockrotateError
        If the text is not two positive integers joined by ``x``.
    """
    match = _GRID.match(str(text))
    if not match or int(match.group(1)) < 1 or int(match.group(2)) < 1:
        raise RockrotateError(f"grid must look like ROWSxCOLS with both >= 1 (e.g. 4x20), "
                              f"got {text!r}")
    return int(match.group(1)), int(match.group(2))


def cell_index(shape: tuple[int, int], grid: tuple[int, int]) -> tuple[NDArray, NDArray]:
    """Cell row of every image row and cell column of every image column.

    Parameters
    ----------
    shape : (H, W)
        Tube-frame image shape [px].
    grid : (rows, cols)
        Number of cells across the height and along the length.

    Returns
    -------
    row_cell : ndarray of shape (H,), int64
    col_cell : ndarray of shape (W,), int64
    """
    rows, cols = _check_grid(grid)
    row_edges = cell_edges(shape[0], rows)
    col_edges = cell_edges(shape[1], cols)
    row_cell = np.repeat(np.arange(rows, dtype=np.int64), np.diff(row_edges))
    col_cell = np.repeat(np.arange(cols, dtype=np.int64), np.diff(col_edges))
    return row_cell, col_cell


def cell_counts(labels, grid: tuple[int, int] = (4, 20)) -> tuple[NDArray, NDArray]:
    """Pixels of bead colour A and B in each cell of a tube-frame label image.

    Parameters
    ----------
    labels : ndarray of shape (H, W), int
        0 neither, 1 colour A (small beads), 2 colour B (large beads); other values count as 0.
    grid : (rows, cols)
        Cells across the flow height (rows) and along the tube length (cols).

    Returns
    -------
    count_a, count_b : ndarray of shape (rows, cols), int64
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise RockrotateError(f"labels must be a 2-D image, got shape {labels.shape}")
    rows, cols = _check_grid(grid)
    row_cell, col_cell = cell_index(labels.shape, (rows, cols))
    cell = (row_cell[:, None] * cols + col_cell[None, :]).ravel()
    flat = labels.ravel()
    count_a = np.bincount(cell, weights=(flat == 1), minlength=rows * cols)
    count_b = np.bincount(cell, weights=(flat == 2), minlength=rows * cols)
    return (count_a.astype(np.int64).reshape(rows, cols),
            count_b.astype(np.int64).reshape(rows, cols))


def _check_grid(grid) -> tuple[int, int]:
    try:
        rows, cols = (int(g) for g in grid)
    except (TypeError, ValueError):
        raise RockrotateError(f"grid must be (rows, cols), got {grid!r}") from None
    if rows < 1 or cols < 1:
        raise RockrotateError(f"grid must have rows, cols >= 1, got {grid!r}")
    return rows, cols
