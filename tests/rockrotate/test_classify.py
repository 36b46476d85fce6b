"""rockrotate.classify: synthetic experiments with known answers (Sec. VI rules)."""
import json

import numpy as np
import pytest
from _rr_synthetic import CASES, experiment_table

from rockrotate.classify import classify_series
from rockrotate.config import VerdictRules
from rockrotate.errors import RockrotateError


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_clear_cases_are_classified(case, seed):
    verdict = classify_series(experiment_table(CASES[case], seed=seed))
    assert verdict.verdict == case, verdict.reasons


@pytest.mark.parametrize("case", sorted(CASES))
def test_verdict_does_not_depend_on_the_i_s_scale(case):
    # A finer or coarser grid changes the I_s levels roughly proportionally; the rules are
    # relative to the control level, so scaling every I_s by 0.5 or 1.7 keeps the verdict.
    for scale in (0.5, 1.7):
        verdict = classify_series(experiment_table(CASES[case], seed=3, scale=scale))
        assert verdict.verdict == case


def test_noise_free_series_are_classified():
    # The continuum twin produces deterministic series: zero variance must not break the rules.
    for case, levels in CASES.items():
        assert classify_series(experiment_table(levels, noise=0.0)).verdict == case


def test_too_short_series_are_inconclusive_with_reason():
    verdict = classify_series(experiment_table(CASES["mixed"], n=3))
    assert verdict.verdict == "inconclusive"
    assert any("too short: 3 steps" in r for r in verdict.reasons)


def test_noisy_series_are_inconclusive_not_guessed():
    # Noise sd 0.15 (> the 0.3 difference / 2) on 15 steps: no rule can be established.
    for case, levels in CASES.items():
        for seed in range(3):
            verdict = classify_series(experiment_table(levels, noise=0.15, seed=seed))
            assert verdict.verdict in ("inconclusive", case), (case, seed, verdict.reasons)
    verdict = classify_series(experiment_table(CASES["segregated"], noise=0.15, seed=0))
    assert verdict.verdict == "inconclusive"
    assert any("too noisy" in r for r in verdict.reasons)


def test_false_mixed_rate_on_segregated_experiments_is_small():
    # 60 segregated experiments with moderate noise: each wrong 'mixed' or 'boundary' needs a
    # 95 % interval to miss by more than the margin; allow at most 2 (expected << 1).
    wrong = sum(classify_series(experiment_table(CASES["segregated"], noise=0.04, seed=s)
                                ).verdict in ("mixed", "boundary") for s in range(60))
    assert wrong <= 2


def test_drifting_series_is_inconclusive():
    # rock_rotate still rising linearly by 0.28 over 15 steps, towards control: no plateau,
    # and the drift could close the gap, so no verdict.
    table = experiment_table(CASES["mixed"], noise=0.005)
    rows = table["trial"].eq("rock_rotate")
    table.loc[rows, "intensity_of_segregation"] = 0.1 + 0.02 * table.loc[rows, "step"]
    verdict = classify_series(table)
    assert verdict.verdict == "inconclusive"
    assert any("has not reached a plateau" in r for r in verdict.reasons)


def test_missing_control_and_single_side():
    table = experiment_table(CASES["mixed"])
    verdict = classify_series(table[table["trial"] == "rock_rotate"])
    assert verdict.verdict == "inconclusive"
    assert "no control trial" in verdict.reasons
    one_side = classify_series(table[table["side"] == "left"])
    assert one_side.verdict == "mixed"
    assert any("boundary not assessed" in r for r in one_side.reasons)


def test_to_dict_is_json_with_statistics_and_thresholds():
    verdict = classify_series(experiment_table(CASES["boundary"]))
    out = json.loads(json.dumps(verdict.to_dict(), allow_nan=False))
    assert out["verdict"] == "boundary"
    decision = next(d for d in out["decisions"] if d["name"] == "boundary")
    assert decision["threshold"] == VerdictRules().boundary_margin
    assert abs(decision["statistic"]) >= decision["threshold"]
    assert set(out["plateaus"]) == {"rock_rotate", "control"}
    assert {"mean", "uncertainty", "start_step"} <= set(out["plateaus"]["control"]["left"])


def test_rules_are_configurable():
    # With a 90 % margin nothing is "clearly below", and a 74 % drop is not segregated either.
    levels = CASES["mixed"]
    verdict = classify_series(experiment_table(levels),
                              rules=VerdictRules(relative_margin=0.9, boundary_margin=0.9))
    assert verdict.verdict == "segregated"
    with pytest.raises(RockrotateError, match="relative_margin must be in"):
        VerdictRules(relative_margin=1.5)


def test_input_table_is_not_modified():
    table = experiment_table(CASES["mixed"])
    copy = table.copy()
    classify_series(table)
    assert table.equals(copy)
    assert np.isfinite(table["intensity_of_segregation"]).all()


def test_control_still_rising_does_not_block_a_clear_mixed_verdict():
    # Control climbs by 0.3 over its last steps but rock_rotate is already far below it: the
    # control's equilibrium can only be higher, so the verdict is mixed, with the reason.
    table = experiment_table(CASES["mixed"], noise=0.005)
    rows = table["trial"].eq("control")
    table.loc[rows, "intensity_of_segregation"] = 0.3 + 0.02 * table.loc[rows, "step"]
    verdict = classify_series(table)
    assert verdict.verdict == "mixed"
    assert any("only strengthens 'mixed'" in r for r in verdict.reasons)


def test_confident_wrong_calls_on_very_noisy_experiments_are_rare():
    # Noise sd 0.15 on 15 steps (levels 0.1-0.4): the answer is mostly "inconclusive".
    # Measured on 200 seeds per case: 1-4 % confident wrong verdicts (99 % effect intervals,
    # MSER start kept only for a real transient). 60 seeds x 3 cases expect ~5; allow 12
    # (about 3 binomial sd above).
    wrong = sum(classify_series(experiment_table(levels, noise=0.15, seed=s)).verdict
                not in (case, "inconclusive")
                for case, levels in CASES.items() for s in range(100, 160))
    assert wrong <= 12



def test_segregated_needs_a_control_that_segregated():
    # Both trials stay at the mixed start (0.35: one-bead cells read high even when mixed):
    # indistinguishable, but given the fill's I_s (0.34) neither has segregated.
    table = experiment_table((0.35, 0.35, 0.36, 0.36), start=0.35, noise=0.01)
    unchecked = classify_series(table)
    assert unchecked.verdict == "segregated"
    assert any("was not checked" in r for r in unchecked.reasons)
    assert unchecked.decision("control_segregated") is None
    verdict = classify_series(table, rules=VerdictRules(mixed_level=0.34))
    assert verdict.verdict == "inconclusive", verdict.reasons
    assert verdict.decision("segregated").passed
    rise = verdict.decision("control_segregated")
    assert not rise.passed and abs(rise.statistic) < VerdictRules().control_margin
    assert any("has not shown that it segregated" in r for r in verdict.reasons)


@pytest.mark.parametrize("level, expected", [(0.30, "segregated"), (0.34, "inconclusive")])
def test_control_must_rise_by_the_margin(level, expected):
    # Control 0.40 against a mixed fill of 0.30 (+25 % of its level, margin 20 %) or 0.34
    # (+15 %): with noise 0.005 both rises are significant; only the first reaches the margin.
    table = experiment_table((0.40, 0.40, 0.40, 0.40), start=0.30, noise=0.005)
    verdict = classify_series(table, rules=VerdictRules(mixed_level=level))
    assert verdict.verdict == expected, verdict.reasons
    rise = verdict.decision("control_segregated")
    assert rise.statistic_interval[0] > 0
    assert rise.statistic == pytest.approx((0.40 - level) / 0.40, abs=0.03)


def test_control_that_segregated_in_its_first_rock_stays_segregated():
    # A long tube segregates in its first rock (every photograph at the plateau): with the
    # fill's I_s (0.1) the control's rise is evident; a fill level as high as the control's
    # plateau is not, and the noise-free continuum series obeys the same rule exactly.
    table = experiment_table(CASES["segregated"], start=0.40, noise=0.01)
    verdict = classify_series(table, rules=VerdictRules(mixed_level=0.1))
    assert verdict.verdict == "segregated", verdict.reasons
    assert verdict.decision("control_segregated").statistic == pytest.approx(0.75, abs=0.03)
    assert any("mixed level 0.100" in r for r in verdict.reasons)
    assert classify_series(table, rules=VerdictRules(mixed_level=0.38)).verdict == \
        "inconclusive"
    exact = experiment_table(CASES["segregated"], noise=0.0)
    for level, expected in ((0.32, "segregated"), (0.33, "inconclusive")):
        # control plateau (0.40 + 0.41) / 2 = 0.405: 0.8 x 0.405 = 0.324 is the margin
        rules = VerdictRules(mixed_level=level)
        assert classify_series(exact, rules=rules).verdict == expected


def test_control_rule_settings_are_checked():
    for bad in ({"control_margin": 0.0}, {"mixed_level": 1.5}, {"mixed_level": float("nan")},
                {"mixed_level": "0.1"}):
        with pytest.raises(RockrotateError, match=f"{next(iter(bad))} must be"):
            VerdictRules(**bad)


def test_a_significant_split_below_the_boundary_margin_is_reported_as_such():
    # rock_rotate left 0.05 below right (12.5 % of the control level, half the 25 % margin),
    # with little noise: significant, but no boundary; the reason says so rather than "agree".
    split = classify_series(experiment_table((0.28, 0.33, 0.40, 0.40), noise=0.004))
    boundary = next(d for d in split.decisions if d.name == "boundary")
    assert boundary.statistic_interval[1] < 0 and not boundary.passed
    assert split.verdict == "mixed"
    assert any("differ significantly but by less than the boundary margin" in r
               for r in split.reasons)
    same = classify_series(experiment_table((0.10, 0.10, 0.40, 0.40), noise=0.004))
    assert any("rock_rotate series agree" in r for r in same.reasons)
