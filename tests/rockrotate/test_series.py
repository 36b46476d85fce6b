"""rockrotate.series: plateau start (MSER), autocorrelation-aware uncertainty, table checks."""
import numpy as np
import pandas as pd
import pytest
from _rr_synthetic import ar1_noise

from rockrotate.errors import RockrotateError
from rockrotate.series import (check_table, detect_plateau, lag1_autocorrelation,
                               mser_truncation, split_series, t_quantile)


def test_t_quantile_matches_tabulated_values():
    # Student-t table: t_{0.975} for dof 1, 2, 3, 5, 10, 30; the expansion errs low < 0.2 %.
    table = {1: 12.7062, 2: 4.3027, 3: 3.1824, 5: 2.5706, 10: 2.2281, 30: 2.0423}
    for dof, expected in table.items():
        assert t_quantile(0.975, dof) == pytest.approx(expected, rel=2e-3)
    assert t_quantile(0.975, np.inf) == pytest.approx(1.95996, rel=1e-5)


def test_mser_finds_end_of_a_noise_free_transient():
    # Linear ramp over steps 0..5, then constant: the tail from step 6 has zero variance.
    x = np.r_[np.linspace(0.05, 0.4, 6, endpoint=False), np.full(14, 0.4)]
    assert mser_truncation(x) == 6
    plateau = detect_plateau(x)
    assert plateau.mean == pytest.approx(0.4, abs=1e-15)
    assert plateau.uncertainty < 1e-15 and plateau.steps == 14


def test_constant_series_starts_at_zero():
    assert mser_truncation(np.full(10, 0.2)) == 0


def test_mser_start_after_a_noisy_transient(rng):
    # Step change of 30 noise sd at step 8: MSER must not start inside the transient part.
    x = np.r_[np.full(8, 0.1), np.full(22, 0.4)] + 0.01 * rng.standard_normal(30)
    assert 8 <= mser_truncation(x) <= 15  # at most the half-series search limit


def test_autocorrelation_estimate_for_ar1(rng):
    # 200 series of 400 steps, rho = 0.6: bias-corrected estimate within 0.03 (4 sigma of mean).
    estimates = [lag1_autocorrelation(ar1_noise(400, rng, noise=1.0, rho=0.6))
                 for _ in range(200)]
    assert np.mean(estimates) == pytest.approx(0.6, abs=0.03)
    assert lag1_autocorrelation(np.full(5, 3.0)) == 0.0


def test_interval_coverage_accounts_for_correlation(rng):
    # 400 AR(1) plateaus (rho = 0.6, 30 steps). The t-interval must cover the true mean
    # ~95 % of the time; it reaches 92.5 % here (rho is estimated from 30 steps, which biases
    # it low). Binomial sd at 400 draws is 1.3 %, so require >= 88 %. An iid
    # interval (rho ignored) covers only ~75 % here, so the test fails without the correction.
    covered = 0
    for _ in range(400):
        p = detect_plateau(0.3 + ar1_noise(30, rng, noise=0.02, rho=0.6), max_fraction=0.0)
        half = t_quantile(0.975, p.dof) * p.uncertainty
        covered += abs(p.mean - 0.3) <= half
    assert covered / 400 >= 0.88


def test_drift_of_a_ramp_is_measured():
    p = detect_plateau(np.linspace(0.1, 0.3, 11), max_fraction=0.0)
    assert p.drift == pytest.approx(0.2, rel=1e-12)


def test_too_short_and_non_finite_series_are_errors():
    with pytest.raises(RockrotateError, match="series has 3 steps, need at least 4"):
        detect_plateau([0.1, 0.2, 0.3])
    with pytest.raises(RockrotateError, match="non-finite I_s at index 2"):
        detect_plateau([0.1, 0.2, np.nan, 0.3, 0.3])


def test_table_checks_name_the_problem():
    good = pd.DataFrame({"trial": ["control"] * 2, "side": ["left"] * 2, "step": [1, 0],
                         "intensity_of_segregation": [0.2, 0.1]})
    assert list(check_table(good)["step"]) == [0, 1]
    assert list(good["step"]) == [1, 0]  # input not modified
    with pytest.raises(RockrotateError, match="lacks column 'step'"):
        check_table(good.drop(columns="step"))
    with pytest.raises(RockrotateError, match="trial must be one of"):
        check_table(good.assign(trial="rotate"))
    with pytest.raises(RockrotateError, match="duplicate step 0 in control/left"):
        check_table(good.assign(step=0))
    with pytest.raises(RockrotateError, match="not a finite number in row 1"):
        check_table(good.assign(intensity_of_segregation=[0.1, np.inf]))
    assert set(split_series(good)) == {("control", "left")}
