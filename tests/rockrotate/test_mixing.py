"""I_s (Eq. 13), fraction of A, Lacey index and the useful-cell rule: exact values."""
import math

import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.mixing import (concentrations, fraction_a, intensity_of_segregation, lacey_index,
                               useful_cells)


@pytest.mark.parametrize("n_cells", [1, 7, 40])
def test_fully_segregated_halves_have_exact_value(n_cells):
    # Half the cells pure A, half pure B: C_i in {0, 1}, C_avg = 1/2.
    count_a = np.r_[np.full(n_cells, 100), np.zeros(n_cells, int)]
    n = 2 * n_cells
    expected = 0.5 * math.sqrt(n / (n - 1))
    assert intensity_of_segregation(count_a, 100 - count_a) == pytest.approx(expected, rel=1e-12)


def test_uniform_mixture_and_one_colour_give_zero():
    assert intensity_of_segregation(np.full((4, 20), 30), np.full((4, 20), 70)) == 0.0
    assert intensity_of_segregation(np.full((4, 20), 30), np.zeros((4, 20))) == 0.0


def test_hand_computed_value_with_c_avg_over_whole_region():
    # Cells: (A, B) = (3, 1), (1, 1), (0, 4). C = 0.75, 0.5, 0; C_avg = 4/10.
    a, b = np.array([3, 1, 0]), np.array([1, 1, 4])
    expected = math.sqrt(((0.75 - 0.4) ** 2 + 0.1 ** 2 + 0.4 ** 2) / 2)
    assert intensity_of_segregation(a, b, min_bead_fraction=0) == pytest.approx(expected, 1e-12)
    assert fraction_a(a, b) == pytest.approx(0.4, rel=1e-15)


def test_fewer_than_two_useful_cells_is_an_error():
    with pytest.raises(RockrotateError, match="at least 2 useful cells, got 1"):
        intensity_of_segregation([30, 0, 0], [10, 0, 0])


def test_useful_cell_rule_uses_fraction_of_median():
    # Bead pixels per cell 100, 100, 100, 24, 25, 0: median of occupied cells = 100,
    # threshold 0.25 * 100 = 25 -> the 24-pixel cell and the empty cell are not useful.
    a = np.array([50, 50, 50, 24, 25, 0])
    b = np.array([50, 50, 50, 0, 0, 0])
    np.testing.assert_array_equal(useful_cells(a, b), [1, 1, 1, 0, 1, 0])
    np.testing.assert_array_equal(useful_cells(a, b, min_bead_fraction=0), [1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(useful_cells(a, b, min_bead_fraction=0, min_bead_pixels=25),
                                  [1, 1, 1, 0, 1, 0])
    c = concentrations(a, b, useful_cells(a, b))
    assert np.isnan(c[3]) and np.isnan(c[5]) and c[4] == 1.0 and c[0] == 0.5


def test_bad_parameters_are_errors():
    with pytest.raises(RockrotateError, match="min_bead_fraction"):
        useful_cells([1, 2], [1, 2], min_bead_fraction=1.5)
    with pytest.raises(RockrotateError, match="same shape"):
        intensity_of_segregation([1, 2], [1, 2, 3])
    with pytest.raises(RockrotateError, match="no bead pixels"):
        fraction_a([0, 0], [0, 0])
    with pytest.raises(RockrotateError, match=">= 0"):
        intensity_of_segregation([1, -2], [1, 2])


def test_lacey_index_limits():
    seg_a = np.r_[np.full(10, 100), np.zeros(10)]
    # Fully segregated: s^2 = 0.25 n/(n-1) exceeds s0^2 = 0.25 by the N-1 factor:
    # M = 1 - n/(n-1) = -1/19 for n = 20 cells.
    assert lacey_index(seg_a, 100 - seg_a) == pytest.approx(-1 / 19, rel=1e-12)
    assert lacey_index(np.full(8, 50), np.full(8, 50)) == 1.0
    assert lacey_index(np.full(8, 50), np.zeros(8)) == 1.0
    # With n particles per sample: M = (s0 - s2) / (s0 - s0/n); uniform mixture (s2 = 0)
    # -> n / (n - 1).
    assert lacey_index(np.full(8, 50), np.full(8, 50), particles_per_cell=5) == pytest.approx(1.25)
