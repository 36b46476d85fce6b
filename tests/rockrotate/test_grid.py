"""Cell edges, grid parsing and per-cell counts (exact integer arithmetic)."""
import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.grid import cell_counts, cell_edges, parse_grid


@pytest.mark.parametrize("n_px, n_cells", [(100, 4), (101, 4), (7, 7), (3872, 20), (5, 1)])
def test_cell_edges_cover_axis_with_near_equal_cells(n_px, n_cells):
    edges = cell_edges(n_px, n_cells)
    assert edges[0] == 0 and edges[-1] == n_px and len(edges) == n_cells + 1
    widths = np.diff(edges)
    # Rounded linspace: widths differ by at most one pixel and are never empty.
    assert widths.min() >= 1 and widths.max() - widths.min() <= 1
    np.testing.assert_array_equal(edges, np.round(np.linspace(0, n_px, n_cells + 1)).astype(int))


def test_more_cells_than_pixels_is_an_error():
    with pytest.raises(RockrotateError, match="larger than the region"):
        cell_edges(3, 4)


@pytest.mark.parametrize("text, expected", [("4x20", (4, 20)), (" 1X1 ", (1, 1)), ("10x3", (10, 3))])
def test_parse_grid(text, expected):
    assert parse_grid(text) == expected


@pytest.mark.parametrize("text", ["4", "4x", "x20", "0x20", "4x-2", "4*20", "ax b"])
def test_parse_grid_rejects_bad_text(text):
    with pytest.raises(RockrotateError, match="ROWSxCOLS"):
        parse_grid(text)


def test_cell_counts_equal_brute_force(rng):
    labels = rng.integers(0, 3, size=(37, 91))
    count_a, count_b = cell_counts(labels, grid=(4, 7))
    rows, cols = cell_edges(37, 4), cell_edges(91, 7)
    for i in range(4):
        for j in range(7):
            block = labels[rows[i]:rows[i + 1], cols[j]:cols[j + 1]]
            assert count_a[i, j] == np.sum(block == 1)
            assert count_b[i, j] == np.sum(block == 2)
    assert count_a.sum() + count_b.sum() == np.sum(labels > 0)


def test_cell_counts_does_not_modify_input(rng):
    labels = rng.integers(0, 3, size=(10, 10))
    before = labels.copy()
    cell_counts(labels, grid=(2, 2))
    np.testing.assert_array_equal(labels, before)
