"""I_s time series per trial and side, and their plateaus (equilibrium values).

A plateau starts where the series has reached equilibrium, found with the Marginal Standard
Error Rule (MSER, White 1997): the truncation ``d`` minimising ``sum_{k>=d} (x_k - m_d)^2 /
(n - d)^2`` — the squared standard error of the tail mean — over the first half of the
series. Its uncertainty accounts for correlation between successive steps with an AR(1)
effective sample size, ``n_eff = m (1 - rho) / (1 + rho)`` (Bayley & Hammersley 1946;
Thiebaux & Zwiers 1984), with the lag-1 autocorrelation rho bias-corrected for short windows
and clipped to [0, 0.95] (negative rho would claim more information than the steps hold),
Student-t intervals with Bartlett's degrees of freedom, and a systematic term for any
significant drift left inside the window (see :func:`detect_plateau`).

References
----------
White, K. P. (1997). An effective truncation heuristic for bias reduction in simulation
output. Simulation 69, 323-334.
Thiebaux, H. J. & Zwiers, F. W. (1984). The interpretation and estimation of effective sample
size. J. Climate Appl. Meteor. 23, 800-811.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from statistics import NormalDist

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .errors import RockrotateError

TRIALS = ("rock_rotate", "control")
SIDES = ("left", "right")
#: Lag-1 autocorrelation is clipped to this value so n_eff stays >= m / 39 [-].
MAX_AUTOCORRELATION = 0.95
#: A linear trend explaining at least this share of a plateau window's variance is real [-],
#: judged only on windows of at least TREND_MIN_STEPS steps: for m independent values
#: P(R^2 >= 0.9) is 5 % at m = 4 but 0.4 % at m = 6 (R^2 ~ Beta(1/2, (m - 2)/2)).
TREND_EXPLAINED = 0.9
TREND_MIN_STEPS = 6
#: Windows at least this long estimate their own lag-1 autocorrelation; shorter ones use the
#: experiment's pooled estimate (:func:`pooled_autocorrelation`) [-].
OWN_AUTOCORRELATION_STEPS = 20
TABLE_COLUMNS = ("trial", "side", "step", "intensity_of_segregation")


def t_quantile(p: float, dof: float) -> float:
    """Quantile of Student's t distribution [-], without scipy.

    Exact for dof < 3 (dof is floored to 1 or 2, which is conservative); for dof >= 3 the
    Cornish-Fisher expansion to fourth order in 1/dof (Abramowitz & Stegun 26.7.5), whose
    error (checked against scipy) is below 0.13 % at dof = 3 for p <= 0.975, 0.8 % for
    p = 0.995, and falls as dof^-5; it errs low by that much.
    """
    if not 0.0 < p < 1.0:
        raise RockrotateError(f"t quantile probability must be in (0, 1), got {p!r}")
    if not dof > 0:
        raise RockrotateError(f"degrees of freedom must be > 0, got {dof!r}")
    if math.isinf(dof):
        return NormalDist().inv_cdf(p)
    if dof < 2:
        return math.tan(math.pi * (p - 0.5))
    if dof < 3:
        return (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    z = NormalDist().inv_cdf(p)
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    return z + g1 / dof + g2 / dof**2 + g3 / dof**3 + g4 / dof**4


def lag1_autocorrelation(x: ArrayLike) -> float:
    """Bias-corrected lag-1 autocorrelation of a short series [-], clipped to [0, 0.95].

    The sample estimate r is biased low by about (1 + 4 rho) / m for m points (Kendall
    1954); the correction r + (1 + 4 r) / m is applied before clipping. A constant series
    has no measurable correlation and returns 0.
    """
    x = np.asarray(x, dtype=float)
    m = x.size
    dev = x - x.mean()
    denom = float(dev @ dev)
    if m < 3 or denom <= 0.0:
        return 0.0
    r = float(dev[:-1] @ dev[1:]) / denom
    r = r + (1.0 + 4.0 * r) / m
    return float(min(max(r, 0.0), MAX_AUTOCORRELATION))


def pooled_autocorrelation(windows: list) -> float:
    """One lag-1 autocorrelation from several short windows (e.g. an experiment's plateaus).

    Each window is centred on its own mean; the lag-1 products and the squares are summed
    over all windows, so 4 series of 5 steps give one estimate from 16 pairs instead of four
    from 4. The mean-removal bias is corrected with the harmonic mean window length m_h:
    r + (1 + 4 r) / m_h (Kendall 1954) for m_h >= 10, the exact white-noise part r + 1 / m_h
    for shorter windows; the result is clipped to [0, 0.95]. Pooling
    assumes the noise has the same step-to-step memory in every series: the same cameras,
    beads and protocol produce them.
    """
    num = den = 0.0
    inverse = []
    for w in windows:
        w = np.asarray(w, dtype=float)
        if w.size < 3:
            continue
        dev = w - w.mean()
        num += float(dev[:-1] @ dev[1:])
        den += float(dev @ dev)
        inverse.append(1.0 / w.size)
    if den <= 0.0 or not inverse:
        return 0.0
    r = num / den
    inv_m = float(np.mean(inverse))
    # Kendall's r + (1 + 4 r) / m is first order in 1/m and overshoots for m < 10 (at m = 4
    # it turns r = 0.12 into 0.46); there only the exact white-noise bias -1/m is removed.
    r += (1.0 + 4.0 * r) * inv_m if inv_m <= 0.1 else inv_m
    return float(min(max(r, 0.0), MAX_AUTOCORRELATION))


def mser_truncation(x: ArrayLike, *, max_fraction: float = 0.5, min_tail: int = 4) -> int:
    """Start index d of the plateau by MSER: argmin over d of var(x[d:]) / (n - d) [-].

    d ranges over 0 .. min(floor(max_fraction * n), n - min_tail); ties go to the earliest.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    d_max = min(int(math.floor(max_fraction * n)), n - min_tail)
    if d_max < 0:
        raise RockrotateError(f"series has {n} steps, need at least {min_tail}")
    # Suffix sums give every tail's variance in O(n).
    s1 = np.cumsum(x[::-1])[::-1]
    s2 = np.cumsum((x * x)[::-1])[::-1]
    d = np.arange(d_max + 1)
    m = n - d
    sse = s2[d] - s1[d] ** 2 / m
    # A constant tail has sse = 0 up to round-off of the suffix sums: call that exactly 0, so
    # round-off never moves the start later than the first constant step.
    sse = np.where(sse <= 1e-12 * s2[0], 0.0, sse)
    score = sse / m**2
    return int(np.flatnonzero(score <= score.min() * (1 + 1e-12))[0])


@dataclass(frozen=True, slots=True, kw_only=True)
class Plateau:
    """The equilibrium part of one I_s series.

    Attributes
    ----------
    start_step : int
        First step of the plateau (the series' own step numbers).
    start_index : int
        Its position in the series [-].
    steps : int
        Number of steps in the plateau m [-].
    total_steps : int
        Length of the whole series [-].
    mean : float
        Plateau value, the mean I_s over the plateau [-].
    std : float
        Sample standard deviation over the plateau [-].
    autocorrelation : float
        Bias-corrected, clipped lag-1 autocorrelation rho [-].
    effective_steps : float
        n_eff = m (1 - rho) / (1 + rho) [-].
    uncertainty : float
        Standard error of the plateau mean, sqrt(SSE / (m (n_eff - 1))) [-], which is
        std / sqrt(m) for independent steps and corrects the low bias of std otherwise;
        when the window still has a significant linear drift, the noise part comes from the
        detrended residuals and half the drift is added in quadrature.
    dof : float
        Degrees of freedom of that error [-]: Bartlett's m (1 - rho^2) / (1 + rho^2) - 1
        (>= 1), raised by Welch-Satterthwaite when a known systematic part dominates;
        infinite for a noise-free series.
    drift : float
        Fitted linear change of I_s across the plateau window, slope * (m - 1) [-].
    drift_uncertainty : float
        Its standard error from the detrended residuals, inflated for their AR(1)
        correlation [-].
    """

    start_step: int
    start_index: int
    steps: int
    total_steps: int
    mean: float
    std: float
    autocorrelation: float
    effective_steps: float
    uncertainty: float
    dof: float
    drift: float
    drift_uncertainty: float

    def to_dict(self) -> dict:
        """Plain-float dictionary for JSON; an infinite dof (noise-free series) is null."""
        out = asdict(self)
        if math.isinf(self.dof):
            out["dof"] = None
        return out


def detect_plateau(values: ArrayLike, steps: ArrayLike | None = None, *,
                   max_fraction: float = 0.5, min_steps: int = 4,
                   confidence: float = 0.95,
                   autocorrelation: float | None = None) -> Plateau:
    """Find the plateau of one I_s series and its autocorrelation-aware uncertainty.

    Parameters
    ----------
    values : array_like of shape (n,)
        I_s per step, in step order [-].
    steps : array_like of shape (n,), optional
        Step numbers (default 0 .. n-1).
    max_fraction : float, optional
        MSER searches the plateau start in the first ``max_fraction`` of the series.
    min_steps : int, optional
        Minimum plateau length; shorter series raise.
    confidence : float, optional
        Level of the test for a significant linear drift inside the plateau window [-].
    autocorrelation : float, optional
        Lag-1 autocorrelation to use instead of estimating it from this window (e.g. the
        pooled :func:`pooled_autocorrelation` of an experiment's series) [-].

    Returns
    -------
    Plateau

    Raises
    ------
    RockrotateError
        If the series has fewer than ``min_steps`` values or a non-finite value.
    """
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise RockrotateError(f"series must be 1-D, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise RockrotateError(f"series has a non-finite I_s at index "
                              f"{int(np.flatnonzero(~np.isfinite(x))[0])}")
    n = x.size
    if n < min_steps:
        raise RockrotateError(f"series has {n} steps, need at least {min_steps}")
    step_numbers = np.arange(n) if steps is None else np.asarray(steps)
    d = mser_truncation(x, max_fraction=max_fraction, min_tail=min_steps)
    d = _confirm_transient(x, d)
    tail = x[d:]
    m = tail.size
    mean = float(tail.mean())
    std = float(tail.std(ddof=1))
    # Linear drift across the window, with its error from the detrended residuals.
    t = np.arange(m, dtype=float) - (m - 1) / 2.0
    slope = float(t @ (tail - mean)) / float(t @ t)
    residual = tail - mean - slope * t
    rho_resid = (lag1_autocorrelation(residual) if autocorrelation is None
                 else float(autocorrelation))
    drift = slope * (m - 1)
    drift_se = math.sqrt(float(residual @ residual) / (m - 2) / float(t @ t)
                         * _inflation(rho_resid)) * (m - 1)
    dof_resid = _bartlett_dof(m, rho_resid, 2)
    # A trend is real when it is significant or explains >= 90 % of the window's variance.
    # The significance test takes m - 2 dof, not Bartlett's: the residuals of a smooth (e.g.
    # noise-free) relaxation are its curvature, not noise, and would leave ~1 dof; the AR(1)
    # inflation already widens drift_se for correlated noise. For 8 independent values
    # R^2 >= 0.9 has a chance of ~1e-3 (R^2 ~ Beta(1/2, (m - 2)/2)).
    total = float((tail - mean) @ (tail - mean))
    explained = 1.0 - float(residual @ residual) / total if total > 0 else 0.0
    trending = (abs(drift) > t_quantile(0.5 + confidence / 2, max(m - 2, 1)) * drift_se
                or (m >= TREND_MIN_STEPS and explained >= TREND_EXPLAINED))
    if not trending:
        rho = (lag1_autocorrelation(tail) if autocorrelation is None
               else float(autocorrelation))
        uncertainty, n_eff = _mean_error(tail - mean, rho)
        # MSER picks the start that makes the tail look calmest, so the window's own
        # scatter underestimates the noise (95 % intervals then cover ~89 % on noisy AR(1)
        # series). The second half of the series is a window chosen without looking at the
        # data: its scatter per step, if larger, is used instead (coverage back to ~95 %).
        half = x[n // 2:]
        if half.size >= 2 and d > 0:
            half_var = float(((half - half.mean()) ** 2).mean())
            window_var = float(((tail - mean) ** 2).mean())
            if half_var > window_var:
                uncertainty *= math.sqrt(half_var / window_var) if window_var > 0 else 1.0
        dof = _bartlett_dof(m, rho, 1)
    else:
        # A significant trend (a relaxation not quite finished, or a noise-free series) is not
        # noise: the noise error comes from the detrended residuals, and the remaining trend
        # adds a systematic error of half the drift (window mean vs. its latest value). The
        # systematic part is known exactly, so only the noise part limits the dof.
        rho = rho_resid
        noise_se, n_eff = _mean_error(residual, rho)
        uncertainty = math.hypot(noise_se, drift / 2.0)
        dof = math.inf if noise_se == 0.0 else dof_resid * (uncertainty / noise_se) ** 4
    return Plateau(start_step=int(step_numbers[d]), start_index=int(d), steps=int(m),
                   total_steps=int(n), mean=mean, std=std, autocorrelation=rho,
                   effective_steps=float(n_eff), uncertainty=float(uncertainty),
                   dof=float(dof), drift=drift, drift_uncertainty=drift_se)


def _confirm_transient(x: np.ndarray, d: int) -> int:
    """Keep MSER's start ``d`` only if the discarded head really differs from the tail.

    On a series with no transient MSER still drops the head whose removal happens to calm
    the tail, and that choice makes the tail's scatter an underestimate. The head is kept
    (``d = 0``) unless its mean differs from the tail's by more than twice the standard
    error of that difference (tail scatter, AR(1) inflation of the whole series' lag-1
    correlation); a real transient (the approach to equilibrium) passes easily.
    """
    if d == 0:
        return 0
    head, tail = x[:d], x[d:]
    scatter = float(tail.std(ddof=1)) if tail.size > 1 else 0.0
    if scatter == 0.0:
        return d if np.any(head != tail[0]) else 0
    se = scatter * math.sqrt((1.0 / head.size + 1.0 / tail.size)
                             * _inflation(lag1_autocorrelation(x)))
    return d if abs(float(head.mean()) - float(tail.mean())) > 2.0 * se else 0


def _inflation(rho: float) -> float:
    """Variance inflation (1 + rho) / (1 - rho) of the mean of AR(1) values [-]."""
    return (1.0 + rho) / (1.0 - rho)


def _mean_error(deviations: np.ndarray, rho: float) -> tuple[float, float]:
    """Standard error of a window mean from its deviations, and n_eff = m / inflation.

    E[sum dev^2] = m sigma^2 (1 - 1/n_eff) for AR(1) values, so the unbiased squared error
    of the mean is SSE / (m (n_eff - 1)) (= s^2 / m for independent steps). Below n_eff = 1.5
    the window holds about one independent value; the floor 0.5 keeps the error finite.
    """
    m = deviations.size
    n_eff = m / _inflation(rho)
    sse = float(deviations @ deviations)
    return math.sqrt(sse / (m * max(n_eff - 1.0, 0.5))), n_eff


def _bartlett_dof(m: int, rho: float, fitted: int) -> float:
    """Degrees of freedom of an AR(1) variance estimate, >= 1 [-].

    Bartlett (1946): the sample variance of m AR(1) values spreads like one from
    m (1 - rho^2) / (1 + rho^2) independent values; ``fitted`` parameters are spent.
    """
    return max(m * (1.0 - rho**2) / (1.0 + rho**2) - fitted, 1.0)


def check_table(table: pd.DataFrame) -> pd.DataFrame:
    """Validate a per-image table and return a copy with canonical dtypes, sorted by step.

    Required columns: trial (rock_rotate | control), side (left | right), step (int),
    intensity_of_segregation (finite float). Duplicate (trial, side, step) rows are an error.
    """
    if not isinstance(table, pd.DataFrame):
        table = pd.DataFrame(table)
    missing = [c for c in TABLE_COLUMNS if c not in table.columns]
    if missing:
        raise RockrotateError(f"I_s table lacks column {missing[0]!r}; needs "
                              f"{', '.join(TABLE_COLUMNS)}")
    out = table.copy()
    out["trial"] = out["trial"].astype(str)
    out["side"] = out["side"].astype(str)
    bad = sorted(set(out["trial"]) - set(TRIALS))
    if bad:
        raise RockrotateError(f"trial must be one of {TRIALS}, got {bad[0]!r}")
    bad = sorted(set(out["side"]) - set(SIDES))
    if bad:
        raise RockrotateError(f"side must be one of {SIDES}, got {bad[0]!r}")
    values = pd.to_numeric(out["intensity_of_segregation"], errors="coerce")
    if values.isna().any() or not np.all(np.isfinite(values)):
        row = int(np.flatnonzero(~np.isfinite(values.to_numpy(dtype=float)))[0])
        raise RockrotateError(f"intensity_of_segregation is not a finite number in row {row}: "
                              f"{table['intensity_of_segregation'].iloc[row]!r}")
    out["intensity_of_segregation"] = values.astype(float)
    out["step"] = pd.to_numeric(out["step"], errors="raise").astype(int)
    duplicated = out.duplicated(["trial", "side", "step"])
    if duplicated.any():
        row = out[duplicated].iloc[0]
        raise RockrotateError(f"duplicate step {row['step']} in {row['trial']}/{row['side']}")
    return out.sort_values(["trial", "side", "step"], kind="stable").reset_index(drop=True)


def split_series(table: pd.DataFrame) -> dict[tuple[str, str], pd.DataFrame]:
    """Per-image table -> {(trial, side): rows in step order}; only present pairs appear."""
    table = check_table(table)
    return {(trial, side): group.reset_index(drop=True)
            for (trial, side), group in table.groupby(["trial", "side"], sort=False)}
