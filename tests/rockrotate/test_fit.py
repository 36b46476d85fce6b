"""rockrotate.fit: K from classified experiments, identifiability, the Table I outcomes."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rockrotate import theory
from rockrotate.errors import RockrotateError
from rockrotate.fit import fit_k, fit_summary, read_summary

TABLE1 = Path(__file__).parents[1] / "data" / "table1" / "table1_outcomes.csv"
RATIOS = [(2, 5), (2, 4), (3, 5), (2, 3), (3, 4)]
LENGTHS = [46, 76, 130, 185, 246]


def x_of(length_cm, d_bar, c=0.5, height_cm=1.8):
    return 100 * height_cm / (length_cm * (1 - c) * (1 - d_bar))


def synthetic_summary(k_true, concentrations=(0.5,), height_cm=1.8, band=0.15):
    """Every Table I tube classified by Eq. 16 with K(c) = k_true(c); boundary when
    f/f_c is within +-band of 1."""
    rows = []
    for c in concentrations:
        for small, large in RATIOS:
            for length in LENGTHS:
                ratio = x_of(length, small / large, c, height_cm) / k_true(c)
                verdict = ("boundary" if abs(np.log(ratio)) < band else
                           "mixed" if ratio > 1 else "segregated")
                rows.append(dict(small_mm=small, large_mm=large, length_cm=length,
                                 height_cm=height_cm, concentration=c, verdict=verdict))
    return pd.DataFrame(rows)


def test_table1_fit_and_its_interval_by_hand():
    result = fit_summary(read_summary(TABLE1))
    # Bounds by hand: segregated 3/4 mm at 246 cm needs K > 180 / (246 * 0.5 * 0.25);
    # mixed 2/5 mm at 46 cm needs K < 180 / (46 * 0.5 * 0.6); the boundary 3/5 mm row at
    # 130 cm sits at f/f_c = 1 for K = 180 / (130 * 0.5 * 0.4).
    assert result.K_interval[0] == pytest.approx(180 / (246 * 0.125), rel=1e-12)
    assert result.K_interval[1] == pytest.approx(180 / (46 * 0.3), rel=1e-12)
    assert result.K == pytest.approx(180 / 26, rel=1e-12)
    assert result.misclassified == []
    assert result.beta is None and result.alpha is None
    assert "cannot be fitted separately" in result.note
    # The paper's K = 2.2 puts the 246 cm experiments on the mixed side (L_boundary = 409 cm
    # for d_bar = 0.6): all five are misclassified by the paper's curve.
    assert len(result.paper["misclassified"]) == 5
    assert {r["length_cm"] for r in result.paper["misclassified"]} == {246.0}


@pytest.mark.parametrize("k_true", [2.2, 6.0, 15.0])
def test_recovers_k_from_outcomes_it_generated(k_true):
    result = fit_summary(synthetic_summary(lambda c: k_true))
    assert result.misclassified == []
    lo, hi = result.K_interval
    assert (lo is None or lo < k_true) and (hi is None or k_true < hi)
    # Boundary rows lie within +-15 % in log f/f_c of the true curve, so K is within 15 %.
    assert abs(np.log(result.K / k_true)) < 0.15


def test_beta_alpha_identified_only_with_several_concentrations():
    k = lambda c: float(theory.model_constant(2.0, 10.0, c))  # noqa: E731  K = 9, 7, 5
    single = fit_summary(synthetic_summary(k))
    assert single.beta is None and single.alpha is None
    several = fit_summary(synthetic_summary(k, concentrations=(0.3, 0.5, 0.7)))
    assert several.beta is not None and several.alpha is not None
    # Each K_c is pinned within 15 % (the boundary band) of K_c <= 9; the slope over a
    # 1 - c span of 0.4 is then within 2 * 0.15 * 9 / 0.4 = 6.75 of alpha, the intercept
    # within 0.15 * 9 + 0.7 * 6.75.
    assert several.alpha == pytest.approx(10.0, abs=6.75)
    assert several.beta == pytest.approx(2.0, abs=0.15 * 9 + 0.7 * 6.75)
    for f in several.by_concentration:
        assert abs(np.log(f.K / k(f.concentration))) < 0.15
    assert "concentrations" in several.note


def test_overlapping_outcomes_minimise_misclassification():
    # Mixed at x = 10 and 4; segregated at x = 5 and 2: no K separates them all; the best
    # ranges misclassify one (K in (5, 10) or (2, 4)).
    fit = fit_k(np.array([10.0, 4.0, 5.0, 2.0]),
                np.array(["mixed", "mixed", "segregated", "segregated"]), concentration=0.5)
    assert fit.misclassified_count == 1 and fit.alternatives == 1


def test_unbounded_k_is_an_error_not_a_guess():
    summary = synthetic_summary(lambda c: 0.5)  # everything mixes
    assert set(summary["verdict"]) == {"mixed"}
    with pytest.raises(RockrotateError, match="cannot bound K at concentration 0.5: the "
                                              "experiments are all mixed"):
        fit_summary(summary)


def test_summary_checks(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("small_mm,large_mm,length_cm,height_cm,verdict\n2,5,46,1.8,mixed\n")
    with pytest.raises(RockrotateError, match="missing column 'concentration'"):
        read_summary(path)
    path.write_text("small_mm,large_mm,length_cm,height_cm,concentration,verdict,size_ratio\n"
                    "2,5,46,1.8,0.5,mixed,0.5\n")
    with pytest.raises(RockrotateError, match="row 1: size_ratio 0.5 disagrees"):
        read_summary(path)
    path.write_text("small_mm,large_mm,length_cm,height_cm,concentration,verdict\n"
                    "2,5,-46,1.8,0.5,mixed\n")
    with pytest.raises(RockrotateError, match="row 1: length_cm must be a number > 0"):
        read_summary(path)


def test_inconclusive_rows_are_ignored_and_listed():
    summary = pd.concat([synthetic_summary(lambda c: 6.0),
                         pd.DataFrame([dict(small_mm=2, large_mm=5, length_cm=100,
                                            height_cm=1.8, concentration=0.5,
                                            verdict="inconclusive")])], ignore_index=True)
    result = fit_summary(summary)
    assert result.ignored == [{"row": len(summary), "verdict": "inconclusive"}]


def test_failed_rows_without_metadata_do_not_stop_the_fit():
    # A batch summary row of a failed experiment may have no geometry at all.
    summary = pd.concat([synthetic_summary(lambda c: 6.0),
                         pd.DataFrame([dict(small_mm=np.nan, large_mm=np.nan,
                                            length_cm=np.nan, height_cm=np.nan,
                                            concentration=np.nan, verdict="failed")])],
                        ignore_index=True)
    result = fit_summary(summary)
    assert result.ignored == [{"row": len(summary), "verdict": "failed"}]
    assert result.misclassified == []
