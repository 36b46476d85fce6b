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
phi = 1/2. A pixel classifier without sub-pixel modelling may be off by up to half a pixel
(delta = 0.5 px) -> 0.015 on clean images; the hard cases (blur of 1.5 px; 3 / 4 px beads,
where 1/r_a - 1/r_b = 0.083) allow delta = 0.7 px -> 0.03.

Besides the issue's list, ``HARD_CASES`` holds wall glare and a "combined" photograph
(several milder defects at once, Bayer demosaicing, sharpening, a small tilt), and
``VARIETY`` clean photographs unlike the default scene (backdrop, margins, sizes,
concentration, aspect ratio, colours), and ``NOISY_DARK`` two hard cases at once (black,
white or cream beads in a noisy or compressed photograph); all must meet the same gates.

The default run paints modest tubes (1600 x 400 clean, 1200 x 300 hard cases); the
``slow`` sweep repeats every gate over more seeds and every pattern. All the default
figures in one table: ``python tests/rockrotate/test_accuracy.py``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from rockrotate.painter import HARD_CASES, PATTERNS, TubeTruth

GRID = (4, 20)
CLEAN_TUBE = dict(length_px=1600, height_px=400)
HARD_TUBE = dict(length_px=1200, height_px=300)
CLEAN_SEEDS = (1, 2, 3)
SLOW_SEEDS = tuple(range(10, 20))

CLEAN_MEDIAN, CLEAN_MAX = 0.005, 0.01        # issue: clean images
HARD_MAX = 0.02                              # issue: each hard case
TILT_MAX = 0.02                              # issue: tilted vs level
FRACTION_CLEAN, FRACTION_HARD = 0.015, 0.03  # ours, derived in the module docstring
TILTS = sorted(name for name in HARD_CASES if name.startswith("tilt_"))
# two hard cases at once that pass alone: bead colours that hue cannot tell apart (or a dark
# one) in a noisy photograph, where noise spreads the dark colour's log chromaticity several
# times more than the light one's, or a compressed one, where one broad component can hold
# black and the voids; the same gates
NOISY_DARK = {f"{colours}+{defect}": {**HARD_CASES[colours], **HARD_CASES[defect]}
              for colours, defect in (("black_white", "noise_8"), ("white_black", "noise_8"),
                                      ("cream_black", "noise_8"), ("black_white", "jpeg_60"))}

# Clean photographs that differ from the default scene in ways a lab's pictures do: the
# clean gate (<= 0.01) holds for each.
VARIETY = {
    "light backdrop": dict(background="#c8c8c8"),
    "tube near the frame edge": dict(margin_px=12),
    "30 % small beads": dict(volume_fraction_a=0.3),
    "beads 5 and 8 px": dict(small_radius_px=5.0, large_radius_px=8.0),
    "beads 9 and 15 px": dict(small_radius_px=9.0, large_radius_px=15.0),
    "long thin tube": dict(length_px=2000, height_px=240),
    "yellow and purple": dict(colors=("#e0c020", "#7a2fb0")),
}


class Row(NamedTuple):
    """One painted tube measured: its truth, the measurement and the two errors."""

    name: str
    truth: TubeTruth
    result: object
    d_is: float
    d_fa: float


@pytest.fixture(scope="session")
def measure():
    """``rockrotate.measure_image`` (the tests error, not skip, while it does not exist)."""
    from rockrotate.measure import measure_image
    return measure_image


@pytest.fixture(scope="session")
def check(paint, measure):
    """``check(name, paint_kwargs)`` -> :class:`Row`, measured once per session."""
    cache: dict = {}

    def _check(name: str, kwargs: dict) -> Row:
        key = repr(sorted(kwargs.items()))
        if key not in cache:
            cache[key] = _row(name, paint(**kwargs), measure)
        return cache[key]

    return _check


def _row(name, painted, measure) -> Row:
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID)
    return Row(name, truth, result,
               abs(result.intensity_of_segregation - truth.intensity_of_segregation),
               abs(result.fraction_a - truth.fraction_a))


def _table(rows) -> str:
    lines = [f"{'case':<36} {'I_s true':>9} {'I_s meas':>9} {'|dI_s|':>8} "
             f"{'fa true':>8} {'|dfa|':>7} {'cells':>5}"]
    for row in rows:
        lines.append(f"{row.name:<36} {row.truth.intensity_of_segregation:9.4f} "
                     f"{row.result.intensity_of_segregation:9.4f} {row.d_is:8.4f} "
                     f"{row.truth.fraction_a:8.4f} {row.d_fa:7.4f} {row.result.cells_used:5d}")
    return "\n".join(lines)


def _clean_cases(seeds):
    return [(f"clean {pattern} seed={seed}", dict(seed=seed, pattern=pattern, **CLEAN_TUBE))
            for seed in seeds for pattern in PATTERNS]


def _hard_case(case, seed=5, pattern="partial"):
    return f"{case} {pattern} seed={seed}", dict(seed=seed, pattern=pattern, **HARD_TUBE,
                                                 **HARD_CASES[case])


def _noisy_dark(case, seed=5, pattern="partial"):
    return f"{case} {pattern} seed={seed}", dict(seed=seed, pattern=pattern, **HARD_TUBE,
                                                 **NOISY_DARK[case])


def _variant(variant):
    return f"variant: {variant}", dict(seed=7, pattern="partial",
                                       **{**HARD_TUBE, **VARIETY[variant]})


def _assert_clean(rows):
    d_is = np.array([row.d_is for row in rows])
    d_fa = np.array([row.d_fa for row in rows])
    report = _table(rows)
    assert np.median(d_is) <= CLEAN_MEDIAN, f"median |dI_s| {np.median(d_is):.4f}\n{report}"
    assert d_is.max() <= CLEAN_MAX, f"max |dI_s| {d_is.max():.4f}\n{report}"
    assert d_fa.max() <= FRACTION_CLEAN, f"max |d fraction_a| {d_fa.max():.4f}\n{report}"


@pytest.fixture(scope="session")
def clean_rows(check):
    return [check(name, kwargs) for name, kwargs in _clean_cases(CLEAN_SEEDS)]


def test_clean_images_meet_the_issue_gates(clean_rows):
    _assert_clean(clean_rows)


def test_clean_images_use_every_cell_and_get_each_cell_right(clean_rows):
    # All 80 cells of a full tube hold beads, so all are useful, in the truth and measured.
    # Per cell: boundary offsets of 0.5 px move C_i by ~0.015 (module docstring) and a tube
    # edge found 2 px off moves a cell's content by 2/80 of its width: median |dC_i| <= 0.02.
    for row in clean_rows:
        assert row.result.cells_used == row.truth.cells_used == GRID[0] * GRID[1], row.name
        measured = np.asarray(row.result.concentrations, dtype=float).reshape(GRID)
        assert np.nanmedian(np.abs(measured - row.truth.concentrations)) <= 0.02, row.name


@pytest.mark.parametrize("case", sorted(HARD_CASES))
def test_each_hard_case_within_0_02(check, case):
    row = check(*_hard_case(case))
    assert row.d_is <= HARD_MAX, _table([row])
    assert row.d_fa <= FRACTION_HARD, _table([row])


@pytest.mark.parametrize("case", sorted(NOISY_DARK))
def test_dark_colours_in_a_noisy_photograph_within_0_02(check, case):
    row = check(*_noisy_dark(case))
    assert row.d_is <= HARD_MAX, _table([row])
    assert row.d_fa <= FRACTION_HARD, _table([row])


@pytest.mark.parametrize("case", TILTS)
def test_tilted_tube_gives_the_level_tube_i_s(paint, check, case):
    name, kwargs = _hard_case(case)
    level_kwargs = {k: v for k, v in kwargs.items() if k != "tilt_deg"}
    np.testing.assert_array_equal(paint(**kwargs).tube_labels,
                                  paint(**level_kwargs).tube_labels)     # the same scene
    tilted, level = check(name, kwargs), check("level partial seed=5", level_kwargs)
    d = abs(tilted.result.intensity_of_segregation - level.result.intensity_of_segregation)
    assert d <= TILT_MAX, _table([level, tilted])


@pytest.mark.parametrize("variant", sorted(VARIETY))
def test_clean_variants_meet_the_clean_max(check, variant):
    row = check(*_variant(variant))
    assert row.d_is <= CLEAN_MAX, _table([row])
    assert row.d_fa <= FRACTION_CLEAN, _table([row])


def test_given_roi_is_as_accurate_as_the_automatic_tube(paint, measure):
    painted = paint(seed=1, pattern="partial", **CLEAN_TUBE)
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID, roi=painted.roi)
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= CLEAN_MAX
    assert abs(result.fraction_a - truth.fraction_a) <= FRACTION_CLEAN


def test_nominal_colours_pin_a_and_b(paint, measure):
    # Named colours decide which is A, even against the size rule: call the large beads'
    # colour (blue) A, and every C_i becomes 1 - C_i: fraction_a flips, I_s is unchanged.
    painted = paint(seed=1, pattern="partial", **CLEAN_TUBE)
    truth = painted.truth(GRID)
    result = measure(painted.image, grid=GRID, colors=("#2f5fd0", "#d03a2f"))
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= CLEAN_MAX
    assert abs(result.fraction_a - (1.0 - truth.fraction_a)) <= FRACTION_CLEAN


def test_measurement_does_not_modify_its_input(paint, measure):
    # the fixture's arrays are read-only: an in-place write would raise
    painted = paint(seed=1, pattern="mixed", **CLEAN_TUBE)
    before = painted.image.copy()
    measure(painted.image, grid=GRID)
    np.testing.assert_array_equal(painted.image, before)


@pytest.mark.slow
def test_clean_sweep_over_more_seeds(check):
    _assert_clean([check(name, kwargs) for name, kwargs in _clean_cases(SLOW_SEEDS)])


#: Known failures of the slow sweep (seeds 10-12 x 4 patterns), measured 2026-12-13: the
#: ceilings (I_s, fraction_a) sit just above the measured errors, so a regression fails the
#: test outright (a strict xfail would hide it); between the ceilings and the gates it xfails,
#: and a case that meets the gates fails until its entry is removed.
KNOWN_SWEEP_FAILURES: dict = {}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(HARD_CASES))
def test_hard_case_sweep_over_seeds_and_patterns(check, case):
    rows = [check(*_hard_case(case, seed, pattern))
            for seed in SLOW_SEEDS[:3] for pattern in PATTERNS]
    d_is, d_fa = max(row.d_is for row in rows), max(row.d_fa for row in rows)
    if case in KNOWN_SWEEP_FAILURES:
        (ceiling_is, ceiling_fa), reason = KNOWN_SWEEP_FAILURES[case]
        assert d_is <= ceiling_is and d_fa <= ceiling_fa, (
            "known failure got worse\n" + _table(rows))
        assert d_is > HARD_MAX or d_fa > FRACTION_HARD, (
            f"{case} now meets the gates: remove it from KNOWN_SWEEP_FAILURES")
        pytest.xfail(f"{reason}; now {d_is:.4f} / {d_fa:.4f}")
    assert d_is <= HARD_MAX, _table(rows)
    assert d_fa <= FRACTION_HARD, _table(rows)


def accuracy_table(seeds=CLEAN_SEEDS) -> str:
    """Every default gate's figures as one table: ``python tests/rockrotate/test_accuracy.py``."""
    import time

    from rockrotate.measure import measure_image
    from rockrotate.painter import paint_tube

    rows, seconds, failed = [], [], []
    cases = (_clean_cases(seeds) + [_hard_case(case) for case in sorted(HARD_CASES)]
             + [_noisy_dark(case) for case in sorted(NOISY_DARK)]
             + [("level partial seed=5", dict(seed=5, pattern="partial", **HARD_TUBE))]
             + [_variant(variant) for variant in sorted(VARIETY)])
    for name, kwargs in cases:
        painted = paint_tube(**kwargs)
        start = time.perf_counter()
        try:
            rows.append(_row(name, painted, measure_image))
        except (ValueError, RuntimeError) as error:   # RockrotateError too: report, go on
            failed.append(f"FAILED {name}: {type(error).__name__}: {error}")
        seconds.append(time.perf_counter() - start)
    clean = [row.d_is for row in rows if row.name.startswith("clean")] or [np.inf]
    by_name = {row.name.split()[0]: row for row in rows}
    lines = [_table(rows), "",
             f"clean: median |dI_s| {np.median(clean):.4f} (<= {CLEAN_MEDIAN}), "
             f"max {np.max(clean):.4f} (<= {CLEAN_MAX})"]
    if "level" in by_name:
        for case in TILTS:
            if case in by_name:
                d = abs(by_name[case].result.intensity_of_segregation
                        - by_name["level"].result.intensity_of_segregation)
                lines.append(f"{case}: |I_s(tilted) - I_s(level)| {d:.4f} (<= {TILT_MAX})")
    lines.append(f"measure_image: {np.mean(seconds):.2f} s per image on average (this machine)")
    return "\n".join(lines + failed)


if __name__ == "__main__":
    print(accuracy_table())
