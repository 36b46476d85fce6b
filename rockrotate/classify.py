"""Verdicts from I_s series: mixed, segregated, boundary or inconclusive (Sec. VI, statistical).

The paper calls an experiment *mixed* when the equilibrium I_s of the rock-and-rotate trial is
below that of the control, *segregated* when the two are indistinguishable, and *boundary*
when rock-and-rotate's left- and right-leaning images disagree (Fig. 4b). Here each rule is a
confidence interval on a difference of plateau values (see :mod:`rockrotate.series`), judged
against a practical margin measured in units of the control plateau (the segregated level):

1. every series must have a plateau of ``min_plateau_steps`` steps and must not still drift
   (except towards a wider gap — control rising, rock_rotate falling — when the verdict is
   mixed);
2. **boundary** if rock_rotate left - right is significant and at least ``boundary_margin``;
   inconclusive if it is at least the margin but not significant;
3. **mixed** if control - rock_rotate is significantly > 0 and at least ``relative_margin``;
4. **segregated** if the whole interval of control - rock_rotate lies inside
   +-``relative_margin`` (two one-sided tests) *and* the control segregated: control -
   ``mixed_level`` (the I_s of the mixed fill, when the rules are given one) is
   significantly > 0 and at least ``control_margin``; inconclusive otherwise. The paper's
   "segregated" is rock_rotate segregating as far as the control does, which presumes a
   control that segregated: two trials that both stayed near the mixed start are
   indistinguishable too. Without a mixed level the check is not made (the reasons say
   so): the photographs after the rocks cannot tell the two apart, since in a segregating
   tube the first rock already segregates;
5. otherwise **inconclusive**, with the reason.

Effect claims (drift, boundary, mixed) use ``VerdictRules.confidence`` (0.99) intervals and
the equivalence claim (segregated) ``equivalence_confidence`` (0.95); the defaults and their
measured error rates are documented in :class:`rockrotate.config.VerdictRules`. Plateau
windows shorter than 20 steps share the experiment's pooled lag-1 autocorrelation.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import pandas as pd

from .config import VerdictRules
from .series import (OWN_AUTOCORRELATION_STEPS, SIDES, TRIALS, Plateau, detect_plateau,
                     pooled_autocorrelation, split_series, t_quantile)

VERDICTS = ("mixed", "segregated", "boundary", "inconclusive")


@dataclass(frozen=True, slots=True, kw_only=True)
class Estimate:
    """A plateau value or a difference of them, with its standard error and dof [-]."""

    value: float
    uncertainty: float
    dof: float

    def interval(self, confidence: float) -> tuple[float, float]:
        """Two-sided Student-t interval at ``confidence``; exact value when the error is 0."""
        if self.uncertainty == 0.0:
            return (self.value, self.value)
        half = t_quantile(0.5 + confidence / 2.0, self.dof) * self.uncertainty
        return (self.value - half, self.value + half)


def _combine(estimates: list[Estimate], signs: list[float], weight: float = 1.0) -> Estimate:
    """sum(sign_i * x_i) * weight with independent errors; Welch-Satterthwaite dof."""
    value = weight * sum(s * e.value for s, e in zip(signs, estimates))
    var = [(weight * e.uncertainty) ** 2 for e in estimates]
    total = sum(var)
    if total == 0.0:
        return Estimate(value=value, uncertainty=0.0, dof=math.inf)
    dof = total**2 / sum(v**2 / e.dof for v, e in zip(var, estimates) if v > 0)
    return Estimate(value=value, uncertainty=math.sqrt(total), dof=dof)


def _mean(plateaus: list[Plateau]) -> Estimate:
    estimates = [Estimate(value=p.mean, uncertainty=p.uncertainty, dof=p.dof) for p in plateaus]
    return _combine(estimates, [1.0] * len(estimates), 1.0 / len(estimates))


def _difference(a: Estimate, b: Estimate) -> Estimate:
    return _combine([a, b], [1.0, -1.0])


@dataclass(frozen=True, slots=True, kw_only=True)
class Decision:
    """One statistical decision behind a verdict.

    Attributes
    ----------
    name : str
        ``equilibrium:<trial>/<side>``, ``boundary``, ``mixed`` or ``segregated``.
    quantity : str
        What was estimated, e.g. ``"control - rock_rotate"``.
    estimate, uncertainty, dof : float
        The difference [-], its standard error [-] and degrees of freedom [-].
    interval : tuple of float
        Its confidence interval [-].
    statistic : float
        The estimate in units of the reference level (control plateau) [-].
    statistic_interval : tuple of float
        The interval in the same units [-].
    threshold : float
        The margin the statistic is compared with [-].
    rule : str
        The rule, in words.
    passed : bool
        Whether the rule holds.
    """

    name: str
    quantity: str
    estimate: float
    uncertainty: float
    dof: float
    interval: tuple[float, float]
    statistic: float
    statistic_interval: tuple[float, float]
    threshold: float
    rule: str
    passed: bool

    def to_dict(self) -> dict:
        out = asdict(self)
        out["dof"] = None if math.isinf(self.dof) else self.dof  # null: infinite (exact)
        out["interval"] = list(self.interval)
        out["statistic_interval"] = list(self.statistic_interval)
        return out


@dataclass(frozen=True, slots=True, kw_only=True)
class Verdict:
    """The outcome of one experiment.

    Attributes
    ----------
    verdict : str
        One of ``mixed``, ``segregated``, ``boundary``, ``inconclusive``.
    reasons : tuple of str
        Why, in sentences a person can check against the figures.
    plateaus : dict
        ``{trial: {side: Plateau}}`` for every series that had one.
    excluded : dict
        ``{"trial/side": reason}`` for series that could not be used.
    decisions : tuple of Decision
        Every test made, in order, with its statistic and threshold.
    reference : float
        The control plateau level the margins are measured in [-].
    rules : VerdictRules
        The rules used.
    """

    verdict: str
    reasons: tuple[str, ...]
    plateaus: dict
    excluded: dict
    decisions: tuple[Decision, ...]
    reference: float | None
    rules: VerdictRules = field(default_factory=VerdictRules)

    def decision(self, name: str) -> Decision | None:
        """The decision called ``name``, or None if it was not reached."""
        return next((d for d in self.decisions if d.name == name), None)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (the core of ``verdict.json``)."""
        return {
            "verdict": self.verdict,
            "reasons": list(self.reasons),
            "plateaus": {trial: {side: p.to_dict() for side, p in sides.items()}
                         for trial, sides in self.plateaus.items()},
            "excluded": dict(self.excluded),
            "reference": self.reference,
            "decisions": [d.to_dict() for d in self.decisions],
            "rules": asdict(self.rules),
        }


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _statistic_text(d, conf: float) -> str:
    """'S% of the control level (C% CI LO% to HI%)' for a decision ``d``."""
    lo, hi = d.statistic_interval
    return f"{_pct(d.statistic)} of the control level ({_pct(conf)} CI {_pct(lo)} to {_pct(hi)})"


def _decide(name, quantity, diff: Estimate, reference, margin, rule, passed_fn, confidence):
    lo, hi = diff.interval(confidence)
    stat, slo, shi = diff.value / reference, lo / reference, hi / reference
    return Decision(name=name, quantity=quantity, estimate=diff.value,
                    uncertainty=diff.uncertainty, dof=diff.dof, interval=(lo, hi),
                    statistic=stat, statistic_interval=(slo, shi), threshold=margin, rule=rule,
                    passed=bool(passed_fn(stat, slo, shi)))


def classify_series(table: pd.DataFrame, *, rules: VerdictRules | None = None) -> Verdict:
    """Classify one experiment from its per-image I_s table (Sec. VI).

    Parameters
    ----------
    table : DataFrame
        Columns trial (``rock_rotate`` | ``control``), side (``left`` | ``right``), step
        (int) and intensity_of_segregation [-]; other columns are ignored. Not modified.
    rules : VerdictRules, optional
        Thresholds and confidence; defaults are justified in :class:`VerdictRules`.

    Returns
    -------
    Verdict
        ``.verdict`` in {mixed, segregated, boundary, inconclusive}, the plateau of every
        series, each decision's statistic and threshold, and the reasons.

    Raises
    ------
    RockrotateError
        If the table is malformed (missing columns, unknown trial/side, non-finite I_s).
    """
    rules = rules or VerdictRules()
    conf = rules.confidence
    series = split_series(table)
    plateaus: dict[str, dict[str, Plateau]] = {}
    excluded: dict[str, str] = {}
    reasons: list[str] = []
    decisions: list[Decision] = []

    for (trial, side), rows in series.items():
        n = len(rows)
        if n < rules.min_plateau_steps:
            excluded[f"{trial}/{side}"] = (f"too short: {n} steps, a plateau needs at least "
                                           f"{rules.min_plateau_steps}")
            continue
        plateaus.setdefault(trial, {})[side] = detect_plateau(
            rows["intensity_of_segregation"].to_numpy(), rows["step"].to_numpy(),
            max_fraction=rules.max_truncation_fraction, min_steps=rules.min_plateau_steps,
            confidence=conf)
    plateaus = {t: {s: plateaus[t][s] for s in SIDES if s in plateaus[t]}
                for t in TRIALS if t in plateaus}
    # Short windows cannot estimate their own step-to-step correlation: they share the
    # experiment's pooled estimate (series.pooled_autocorrelation).
    windows = {(t, s): series[(t, s)]["intensity_of_segregation"].to_numpy()[p.start_index:]
               for t, sides in plateaus.items() for s, p in sides.items()}
    pooled = pooled_autocorrelation(list(windows.values()))
    for (trial, side), window in windows.items():
        if window.size < OWN_AUTOCORRELATION_STEPS:
            rows = series[(trial, side)]
            plateaus[trial][side] = detect_plateau(
                rows["intensity_of_segregation"].to_numpy(), rows["step"].to_numpy(),
                max_fraction=rules.max_truncation_fraction,
                min_steps=rules.min_plateau_steps, confidence=conf, autocorrelation=pooled)

    def result(verdict, reference=None):
        return Verdict(verdict=verdict, reasons=tuple(reasons), plateaus=plateaus,
                       excluded=excluded, decisions=tuple(decisions), reference=reference,
                       rules=rules)

    reasons.extend(f"{key} {why}" for key, why in excluded.items())
    for trial in TRIALS:
        if trial not in plateaus:
            present = any(t == trial for t, _ in series)
            reasons.append(f"no usable {trial} series" if present else f"no {trial} trial")
    if len(plateaus) < 2:
        reasons.append("a verdict needs a plateau for both rock_rotate and control")
        return result("inconclusive")

    control = _mean(list(plateaus["control"].values()))
    reference = max(control.value, rules.min_reference)

    # 1. Equilibrium: a plateau that still drifts by more than the margin is not one. The
    # one exception: control still rising or rock_rotate still falling can only widen a gap
    # already found, so a "mixed" verdict stands (any other verdict would not).
    drifting = []
    widening = True
    for trial, sides in plateaus.items():
        for side, p in sides.items():
            drift = Estimate(value=p.drift, uncertainty=p.drift_uncertainty, dof=p.dof)
            d = _decide(f"equilibrium:{trial}/{side}", f"drift of {trial}/{side} over its "
                        "plateau", drift, reference, rules.max_drift,
                        "equilibrated unless |drift| exceeds the threshold significantly",
                        lambda s, lo, hi: not (lo > rules.max_drift or hi < -rules.max_drift),
                        conf)
            decisions.append(d)
            if not d.passed:
                widening &= (d.estimate > 0) == (trial == "control")
                drifting.append(f"{trial}/{side} has not reached a plateau: it drifts by "
                                f"{d.estimate:+.3f} ({_pct(d.statistic)} of the control level, "
                                f"threshold {_pct(rules.max_drift)}) over its last "
                                f"{p.steps} steps")
    if drifting and not widening:
        reasons.extend(drifting)
        return result("inconclusive", reference)
    if drifting:
        pending = list(drifting)

        def result(verdict, reference=None, _final=result):  # noqa: F811
            if verdict == "mixed":
                reasons.extend(f"{r}, towards a wider gap, which only strengthens 'mixed'"
                               for r in pending)
                return _final(verdict, reference)
            reasons.extend(pending)
            return _final("inconclusive", reference)

    # 2. Boundary: rock_rotate's left- and right-leaning plateaus disagree systematically.
    rock = plateaus["rock_rotate"]
    margin_b = rules.boundary_margin
    if all(s in rock for s in SIDES):
        left, right = (_mean([rock[s]]) for s in SIDES)
        d = _decide("boundary", "rock_rotate left - rock_rotate right", _difference(left, right),
                    reference, margin_b, "boundary when the interval excludes 0 and "
                    "|statistic| >= threshold",
                    lambda s, lo, hi: (lo > 0 or hi < 0) and abs(s) >= margin_b, conf)
        decisions.append(d)
        text = (f"rock_rotate left {left.value:.3f} vs right {right.value:.3f}: difference "
                f"{_statistic_text(d, conf)}, control level {reference:.3f}, boundary margin "
                f"{_pct(margin_b)}")
        if d.passed:
            reasons.append(f"left- and right-leaning rock_rotate series disagree: {text}")
            return result("boundary", reference)
        if abs(d.statistic) >= margin_b:
            reasons.append(f"left and right differ by more than the margin but not "
                           f"significantly (too noisy): {text}")
            return result("inconclusive", reference)
        lo, hi = d.statistic_interval
        if lo > 0 or hi < 0:
            reasons.append(f"left- and right-leaning rock_rotate series differ significantly "
                           f"but by less than the boundary margin: {text}")
        else:
            reasons.append(f"left- and right-leaning rock_rotate series agree: {text}")
    else:
        reasons.append("boundary not assessed: rock_rotate has only the "
                       f"{next(iter(rock))} side")

    # 3-4. Mixed / segregated: control - rock_rotate, over the sides both trials have.
    common = [s for s in SIDES if s in rock and s in plateaus["control"]]
    sides_r = common or list(rock)
    sides_c = common or list(plateaus["control"])
    rr = _mean([rock[s] for s in sides_r])
    ctrl = _mean([plateaus["control"][s] for s in sides_c])
    diff = _difference(ctrl, rr)
    margin = rules.relative_margin
    mixed = _decide("mixed", "control - rock_rotate", diff, reference, margin,
                    "mixed when the interval is above 0 and statistic >= threshold",
                    lambda s, lo, hi: lo > 0 and s >= margin, conf)
    decisions.append(mixed)
    text = (f"rock_rotate plateau {rr.value:.3f} +- {rr.uncertainty:.3f}, control "
            f"{ctrl.value:.3f} +- {ctrl.uncertainty:.3f} ({'+'.join(sides_r)}): control - "
            f"rock_rotate = {_statistic_text(mixed, conf)}, margin {_pct(margin)}")
    if mixed.passed:
        reasons.append(f"rock_rotate is clearly below control: {text}")
        return result("mixed", reference)
    conf_eq = rules.equivalence_confidence
    segregated = _decide("segregated", "control - rock_rotate", diff, reference, margin,
                         "segregated when the whole interval lies within +-threshold",
                         lambda s, lo, hi: -margin < lo and hi < margin, conf_eq)
    decisions.append(segregated)
    if segregated.passed:
        reasons.append(f"rock_rotate and control are indistinguishable: {text}; the "
                       f"{_pct(conf_eq)} interval {_pct(segregated.statistic_interval[0])} to "
                       f"{_pct(segregated.statistic_interval[1])} lies within "
                       f"+-{_pct(margin)}")
        # A control that never left the mixed start is "indistinguishable" too: with a
        # mixed level, the verdict needs evidence that the control segregated.
        if rules.mixed_level is None:
            reasons.append("whether the control segregated was not checked (the rules have "
                           "no mixed_level, the I_s of the mixed fill)")
            return result("segregated", reference)
        level = float(rules.mixed_level)
        margin_c = rules.control_margin
        start = Estimate(value=level, uncertainty=0.0, dof=math.inf)
        rise = _decide("control_segregated", "control - mixed level", _difference(ctrl, start),
                       reference, margin_c, "control segregated when the interval is above 0 "
                       "and statistic >= threshold", lambda s, lo, hi: lo > 0 and s >= margin_c,
                       conf)
        decisions.append(rise)
        text = (f"control {ctrl.value:.3f} +- {ctrl.uncertainty:.3f} against the mixed level "
                f"{level:.3f}: control - mixed = {_statistic_text(rise, conf)}, margin "
                f"{_pct(margin_c)}")
        if rise.passed:
            reasons.append(f"the control segregated: {text}")
            return result("segregated", reference)
        reasons.append(f"but the control has not shown that it segregated, so 'both "
                       f"segregated' cannot be told from 'neither did': {text}")
        return result("inconclusive", reference)
    if mixed.statistic_interval[1] < -margin:
        reasons.append(f"rock_rotate is clearly above control, which the rules do not "
                       f"cover: {text}")
    else:
        reasons.append(f"too noisy to tell mixed from segregated: {text}")
    return result("inconclusive", reference)


__all__ = ["classify_series", "Verdict", "Decision", "VERDICTS"]
