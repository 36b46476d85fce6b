"""Accuracy gates of the photograph -> I_s pipeline against the painter's exact truth.

The issue's targets, measured with ``rockrotate.measure_image(image, grid=(4, 20))`` in its
fully automatic mode (tube found, colours clustered, A = the smaller beads) against
``PaintedTube.truth((4, 20))``, which uses the same cells (``rockrotate.grid.cell_edges``)
and the same useful-cell rule and Eq. 13 (``rockrotate.mixing``):

- clean photographs over seeds and patterns: |dI_s| <= 0.005 median and <= 0.01 max;
- each hard case of the issue (``rockrotate.painter.HARD_CASES``): |dI_s| <= 0.02;
- a tube photographed tilted by +-30 / +-35 deg: |I_s(tilted) - I_s(level)| <= 0.02.

Fraction of A (not gated by the issue; the tolerance is ours): a segmentation whose bead
boundaries sit delta px off everywhere changes a disc's area by 2 delta / r, so fraction_a
moves by about phi (1 - phi) 2 delta (1/r_a - 1/r_b) = 0.03 delta for the 7 / 12 px beads at
phi = 1/2. Clean images: delta <= 0.3 px -> 0.01. Hard cases: delta <= 0.7 px (blur of 1.5 px,
3 px beads) -> 0.03.

The default run paints modest tubes (1600 x 400 clean, 1200 x 300 hard cases); the
``slow`` sweep repeats every gate over more seeds and every pattern.
"""
from __future__ import annotations

import numpy as np
import pytest

from rockrotate.painter import HARD_CASES, PATTERNS

GRID = (4, 20)
CLEAN_TUBE = dict(length_px=1600, height_px=400)
HARD_TUBE = dict(length_px=1200, height_px=300)
CLEAN_SEEDS = (1, 2, 3)
SLOW_SEEDS = tuple(range(10, 20))

CLEAN_MEDIAN, CLEAN_MAX = 0.005, 0.01        # issue: clean images
HARD_MAX = 0.02                              # issue: each hard case
TILT_MAX = 0.02                              # issue: tilted vs level
FRACTION_CLEAN, FRACTION_HARD = 0.01, 0.03   # ours, derived in the module docstring
TILTS = sorted(name for name in HARD_CASES if name.startswith("tilt_"))


@pytest.fixture(scope="session")
def measure():
    """``rockrotate.measure_image`` (the tests error, not skip, while it does not exist)."""
    from rockrotate.measure import measure_image
    return measure_image


def _errors(measure, painted):
    """(|dI_s|, |d fraction_a|, measured, truth) of one painted tube."""
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID)
    return (abs(result.intensity_of_segregation - truth.intensity_of_segregation),
            abs(result.fraction_a - truth.fraction_a), result, truth)


def _table(rows):
    lines = [f"{'case':<34} {'I_s true':>9} {'I_s meas':>9} {'|dI_s|':>8} {'|dfa|':>7}"]
    for name, (d_is, d_fa, result, truth) in rows:
        lines.append(f"{name:<34} {truth.intensity_of_segregation:9.4f} "
                     f"{result.intensity_of_segregation:9.4f} {d_is:8.4f} {d_fa:7.4f}")
    return "\n".join(lines)


def _clean_rows(paint, measure, seeds, patterns):
    return [(f"clean {pattern} seed={seed}",
             _errors(measure, paint(seed=seed, pattern=pattern, **CLEAN_TUBE)))
            for seed in seeds for pattern in patterns]


@pytest.fixture(scope="session")
def clean_rows(paint, measure):
    return _clean_rows(paint, measure, CLEAN_SEEDS, PATTERNS)


def _assert_clean(rows):
    d_is = np.array([row[1][0] for row in rows])
    d_fa = np.array([row[1][1] for row in rows])
    report = _table(rows)
    assert np.median(d_is) <= CLEAN_MEDIAN, f"median |dI_s| {np.median(d_is):.4f}\n{report}"
    assert d_is.max() <= CLEAN_MAX, f"max |dI_s| {d_is.max():.4f}\n{report}"
    assert d_fa.max() <= FRACTION_CLEAN, f"max |d fraction_a| {d_fa.max():.4f}\n{report}"


def test_clean_images_meet_the_issue_gates(clean_rows):
    _assert_clean(clean_rows)


def test_clean_images_use_every_cell_and_get_each_cell_right(clean_rows):
    # All 80 cells of a full tube hold beads, so all are useful, in the truth and measured.
    # Per cell: boundary offsets of 0.3 px move C_i by ~0.01 (module docstring) and a tube
    # edge found 2 px off moves a cell's content by 2/80 of its width; median |dC_i| <= 0.02.
    for name, (_, _, result, truth) in clean_rows:
        assert result.cells_used == truth.cells_used == GRID[0] * GRID[1], name
        measured = np.asarray(result.concentrations, dtype=float).reshape(GRID)
        assert np.nanmedian(np.abs(measured - truth.concentrations)) <= 0.02, name


@pytest.mark.parametrize("case", sorted(HARD_CASES))
def test_each_hard_case_within_0_02(paint, measure, case):
    painted = paint(seed=5, pattern="partial", **HARD_TUBE, **HARD_CASES[case])
    d_is, d_fa, result, truth = _errors(measure, painted)
    report = _table([(case, (d_is, d_fa, result, truth))])
    assert d_is <= HARD_MAX, report
    assert d_fa <= FRACTION_HARD, report


@pytest.mark.parametrize("case", TILTS)
def test_tilted_tube_gives_the_level_tube_i_s(paint, measure, case):
    level = paint(seed=5, pattern="segregated", **HARD_TUBE)
    tilted = paint(seed=5, pattern="segregated", **HARD_TUBE, **HARD_CASES[case])
    np.testing.assert_array_equal(tilted.tube_labels, level.tube_labels)   # same scene
    i_level = measure(level.image, grid=GRID).intensity_of_segregation
    i_tilted = measure(tilted.image, grid=GRID).intensity_of_segregation
    assert abs(i_tilted - i_level) <= TILT_MAX, (case, i_level, i_tilted)


def test_given_roi_is_as_accurate_as_the_automatic_tube(paint, measure):
    painted = paint(seed=1, pattern="partial", **CLEAN_TUBE)
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID, roi=painted.roi)
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= CLEAN_MAX
    assert abs(result.fraction_a - truth.fraction_a) <= FRACTION_CLEAN


def test_nominal_colours_pin_a_and_b(paint, measure):
    # Named colours decide which is A, even against the size rule: call the large beads'
    # colour (blue) A, and every C_i becomes 1 - C_i: fraction_a flips, I_s is unchanged.
    painted = paint(seed=2, pattern="partial", **HARD_TUBE)
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID, colors=("#2f5fd0", "#d03a2f"))
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= CLEAN_MAX
    assert abs(result.fraction_a - (1.0 - truth.fraction_a)) <= FRACTION_CLEAN


def test_measurement_does_not_modify_its_input(paint, measure):
    # the fixture's arrays are read-only: an in-place write would raise
    painted = paint(seed=1, pattern="mixed", **HARD_TUBE)
    before = painted.image.copy()
    measure(painted.image, grid=GRID)
    np.testing.assert_array_equal(painted.image, before)


@pytest.mark.slow
def test_clean_sweep_over_more_seeds(paint, measure):
    _assert_clean(_clean_rows(paint, measure, SLOW_SEEDS, PATTERNS))


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(HARD_CASES))
def test_hard_case_sweep_over_seeds_and_patterns(paint, measure, case):
    rows = [(f"{case} {pattern} seed={seed}",
             _errors(measure, paint(seed=seed, pattern=pattern, **HARD_TUBE,
                                    **HARD_CASES[case])))
            for seed in SLOW_SEEDS[:3] for pattern in PATTERNS]
    worst = max(row[1][0] for row in rows)
    assert worst <= HARD_MAX, _table(rows)
    assert max(row[1][1] for row in rows) <= FRACTION_HARD, _table(rows)
