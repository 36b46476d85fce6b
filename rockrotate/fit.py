"""Fit the model constant of Eq. 16 to classified experiments.

Eq. 16 gives f/f_c = x_i / K with K = beta + (1 - c) alpha and, for experiment i,
``x_i = 100 H / (L (1 - c)(1 - d_bar))`` — the K at which it would sit exactly on the
boundary. A *mixed* experiment says K < x_i, a *segregated* one K > x_i: each is a half-line
in K, and the fit is the range of K that misclassifies the fewest experiments. Inside it,
the estimate is the geometric mean of the *boundary* experiments' x (they sit at f/f_c ~ 1)
clipped to the range, or without boundary experiments the geometric centre of the range
(the widest margin in log f/f_c). The interval is that range.

At one concentration only K enters Eq. 16, so beta and alpha are not identifiable; they are
fitted (least squares of K_c = beta + (1 - c) alpha) only when several concentrations each
give their own K.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import theory
from .errors import RockrotateError

SUMMARY_COLUMNS = ("small_mm", "large_mm", "length_cm", "height_cm", "concentration", "verdict")
CLASSES = ("mixed", "segregated", "boundary")


def read_summary(path: str | Path) -> pd.DataFrame:
    """Read a SUMMARY.csv (one row per experiment) and check it.

    Columns at least small_mm, large_mm, length_cm, height_cm, concentration, verdict;
    size_ratio, if present, must agree with small_mm / large_mm within 0.01 (the paper
    rounds 2/3 to 0.66).
    """
    path = Path(path)
    try:
        frame = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise RockrotateError(f"{path}: cannot read summary ({e})") from None
    return check_summary(frame, source=str(path))


def check_summary(frame: pd.DataFrame, *, source: str = "summary") -> pd.DataFrame:
    """Validate a summary table; return a copy with size_ratio and x = K f/f_c added.

    Only rows with a verdict the fit uses (mixed, segregated, boundary) must have valid
    numbers; failed or inconclusive experiments may lack metadata and pass through.
    """
    missing = [c for c in SUMMARY_COLUMNS if c not in frame.columns]
    if missing:
        raise RockrotateError(f"{source}: missing column {missing[0]!r}; needs "
                              f"{', '.join(SUMMARY_COLUMNS)}")
    out = frame.copy()
    out["verdict"] = out["verdict"].astype(str).str.strip().str.lower()
    relevant = out["verdict"].isin(CLASSES).to_numpy()
    for column in SUMMARY_COLUMNS[:-1]:
        values = pd.to_numeric(out[column], errors="coerce")
        bad = ~(values.to_numpy(dtype=float) > 0) | ~np.isfinite(values.to_numpy(dtype=float))
        bad = bad & relevant
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise RockrotateError(f"{source}: row {row + 1}: {column} must be a number > 0, "
                                  f"got {frame[column].iloc[row]}")
        out[column] = values.astype(float)
    bad = ((out["concentration"] >= 1) | (out["small_mm"] >= out["large_mm"])).to_numpy()
    bad = bad & relevant
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        values = out.iloc[row][list(SUMMARY_COLUMNS)].to_dict()
        raise RockrotateError(f"{source}: row {row + 1}: need small_mm < large_mm and "
                              f"concentration < 1, got {values}")
    ratio = out["small_mm"] / out["large_mm"]
    if "size_ratio" in out.columns:
        given = pd.to_numeric(out["size_ratio"], errors="coerce")
        off = ~(np.abs(given - ratio) <= 0.01).to_numpy() & relevant & given.notna().to_numpy()
        if off.any():
            row = int(np.flatnonzero(off)[0])
            raise RockrotateError(f"{source}: row {row + 1}: size_ratio "
                                  f"{frame['size_ratio'].iloc[row]} disagrees with "
                                  f"small_mm/large_mm = {ratio.iloc[row]:.4f}")
    out["size_ratio"] = ratio
    out["x"] = boundary_constant(out)
    return out


def boundary_constant(frame: pd.DataFrame) -> np.ndarray:
    """x_i = 100 H / (L (1 - c)(1 - d_bar)) [-]: the K putting experiment i at f/f_c = 1.

    Eq. 16 with K = 1 (beta = 1, alpha = 0); only L/H enters, so cm for both is fine.
    """
    return theory.frequency_ratio(frame["length_cm"].to_numpy(), frame["height_cm"].to_numpy(),
                                  frame["size_ratio"].to_numpy(),
                                  frame["concentration"].to_numpy(), beta=1.0, alpha=0.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class KFit:
    """K fitted at one concentration: estimate, interval, and how it was chosen."""

    concentration: float
    K: float
    K_interval: tuple[float | None, float | None]
    misclassified_count: int
    alternatives: int
    n_mixed: int
    n_segregated: int
    n_boundary: int


def fit_k(x: np.ndarray, verdicts: np.ndarray, *, concentration: float) -> KFit:
    """Fit K at one concentration from x_i and verdicts (see the module docstring).

    Raises
    ------
    RockrotateError
        If the experiments do not bound K: no boundary experiment and only one class.
    """
    x = np.asarray(x, dtype=float)
    verdicts = np.asarray(verdicts, dtype=str)
    mixed, seg, bnd = (x[verdicts == v] for v in CLASSES)
    cuts = np.unique(np.r_[mixed, seg])
    edges = np.r_[0.0, cuts, np.inf]
    segments = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        # K strictly inside (lo, hi): mixed needs x > K, segregated needs x < K.
        wrong = int(np.sum(mixed <= lo) + np.sum(seg >= hi))
        segments.append((wrong, lo, hi))
    best = min(s[0] for s in segments)
    candidates = [s for s in segments if s[0] == best]
    if bnd.size:
        target = float(np.exp(np.mean(np.log(bnd))))

        def distance(s):
            lo, hi = s[1], s[2]
            return 0.0 if lo <= target <= hi else min(abs(math.log(target / lo)) if lo > 0
                                                       else math.inf,
                                                       abs(math.log(hi / target)))
        _, lo, hi = min(candidates, key=distance)
        k = float(min(max(target, lo), hi))
    else:
        finite = [s for s in candidates if s[1] > 0 and np.isfinite(s[2])]
        if not finite:
            which = "mixed" if mixed.size and not seg.size else (
                "segregated" if seg.size else "unclassified")
            raise RockrotateError(
                f"cannot bound K at concentration {concentration:g}: the experiments are all "
                f"{which} and none is boundary; add an experiment of the other outcome")
        _, lo, hi = max(finite, key=lambda s: math.log(s[2] / s[1]))
        k = float(math.sqrt(lo * hi))
    interval = (None if lo <= 0 else float(lo), None if math.isinf(hi) else float(hi))
    return KFit(concentration=float(concentration), K=k, K_interval=interval,
                misclassified_count=best, alternatives=len(candidates) - 1,
                n_mixed=int(mixed.size), n_segregated=int(seg.size), n_boundary=int(bnd.size))


@dataclass(frozen=True, slots=True, kw_only=True)
class FitResult:
    """Outcome of :func:`fit_summary`; ``to_dict`` gives the CLI's JSON.

    Attributes
    ----------
    K : float
        Fitted K = beta + (1 - c) alpha [-] (at the most represented concentration when
        there are several).
    K_interval : tuple
        Range of K with the fewest misclassifications; None on an open side [-].
    misclassified : list of dict
        Mixed/segregated experiments the fitted curve puts on the wrong side.
    beta, alpha : float or None
        Separate constants, only when several concentrations are present.
    note : str
        What was and was not identifiable.
    by_concentration : list of KFit
    boundary : list of dict
        Boundary experiments with their f/f_c under the fit (near 1 if the fit honours them).
    paper : dict
        The same checks for the paper's beta = 0.2, alpha = 4.
    ignored : list of dict
        Experiments not used (inconclusive or unknown verdicts).
    """

    K: float
    K_interval: tuple
    misclassified: list
    beta: float | None
    alpha: float | None
    note: str
    by_concentration: list
    boundary: list
    paper: dict
    ignored: list = field(default_factory=list)

    def k_at(self, concentration) -> np.ndarray:
        """Fitted K at a concentration [-] (the single K when beta, alpha are unknown)."""
        if self.beta is None:
            return np.full(np.shape(concentration), self.K, dtype=float)
        return theory.model_constant(self.beta, self.alpha, concentration)

    def to_dict(self) -> dict:
        return {"K": self.K, "K_interval": list(self.K_interval),
                "misclassified": self.misclassified, "beta": self.beta, "alpha": self.alpha,
                "note": self.note,
                "by_concentration": [{"concentration": f.concentration, "K": f.K,
                                      "K_interval": list(f.K_interval),
                                      "misclassified": f.misclassified_count,
                                      "equally_good_other_ranges": f.alternatives,
                                      "mixed": f.n_mixed, "segregated": f.n_segregated,
                                      "boundary": f.n_boundary}
                                     for f in self.by_concentration],
                "boundary": self.boundary, "paper": self.paper, "ignored": self.ignored}


def _describe(frame: pd.DataFrame, k: np.ndarray) -> list[dict]:
    rows = []
    for (index, row), k_i in zip(frame.iterrows(), k):
        ratio = float(row["x"] / k_i)
        rows.append({"row": int(index) + 1, "name": str(row.get("name", f"row {index + 1}")),
                     "size_ratio": float(row["size_ratio"]), "length_cm": float(row["length_cm"]),
                     "height_cm": float(row["height_cm"]),
                     "concentration": float(row["concentration"]), "verdict": row["verdict"],
                     "f_over_fc": ratio, "predicted": theory.predicted_outcome(ratio)})
    return rows


def _check_against(frame: pd.DataFrame, k: np.ndarray) -> tuple[list, list]:
    described = _describe(frame, k)
    wrong = [r for r in described if r["verdict"] in ("mixed", "segregated")
             and r["predicted"] != r["verdict"]]
    boundary = [r for r in described if r["verdict"] == "boundary"]
    return wrong, boundary


def fit_summary(summary: pd.DataFrame) -> FitResult:
    """Fit K (and beta, alpha when several concentrations are present) to a summary table.

    Parameters
    ----------
    summary : DataFrame
        One row per experiment with the :data:`SUMMARY_COLUMNS` (checked).

    Returns
    -------
    FitResult
    """
    frame = check_summary(summary)
    used = frame[frame["verdict"].isin(CLASSES)]
    ignored = [{"row": int(i) + 1, "verdict": v} for i, v in
               frame.loc[~frame["verdict"].isin(CLASSES), "verdict"].items()]
    if used.empty:
        raise RockrotateError("no experiment is mixed, segregated or boundary; nothing to fit")
    concentrations = sorted(used["concentration"].unique())
    fits = [fit_k(g["x"].to_numpy(), g["verdict"].to_numpy(), concentration=c)
            for c, g in used.groupby("concentration")]
    main = max(fits, key=lambda f: (f.n_mixed + f.n_segregated + f.n_boundary,
                                    -f.concentration))
    if len(fits) == 1:
        beta = alpha = None
        k_rows = np.full(len(used), main.K)
        k_paper = float(theory.model_constant(theory.PAPER_BETA, theory.PAPER_ALPHA,
                                              concentrations[0]))
        note = (f"all experiments are at c = {concentrations[0]:g}, where Eq. 16 depends on "
                f"beta and alpha only through K = beta + (1 - c) alpha; beta and alpha cannot be "
                f"fitted separately, so only K is reported (the paper's beta = "
                f"{theory.PAPER_BETA:g}, alpha = {theory.PAPER_ALPHA:g} give K = {k_paper:g})")
    else:
        one_minus_c = 1.0 - np.array([f.concentration for f in fits])
        design = np.c_[np.ones_like(one_minus_c), one_minus_c]
        (beta, alpha), *_ = np.linalg.lstsq(design, np.array([f.K for f in fits]), rcond=None)
        beta, alpha = float(beta), float(alpha)
        how = "exact through two points" if len(fits) == 2 else "residuals in by_concentration"
        k_rows = theory.model_constant(beta, alpha, used["concentration"].to_numpy())
        note = (f"{len(fits)} concentrations ({', '.join(f'{c:g}' for c in concentrations)}): "
                f"K fitted at each, then beta and alpha by least squares of K_c = beta + "
                f"(1 - c) alpha ({how}); "
                f"K and K_interval are those at c = {main.concentration:g}")
    if main.alternatives:
        note += (f"; {main.alternatives} other K range(s) misclassify equally few "
                 f"experiments")
    misclassified, boundary = _check_against(used, k_rows)
    k_paper = theory.model_constant(theory.PAPER_BETA, theory.PAPER_ALPHA,
                                    used["concentration"].to_numpy())
    paper_wrong, paper_boundary = _check_against(used, k_paper)
    paper = {"beta": theory.PAPER_BETA, "alpha": theory.PAPER_ALPHA,
             "misclassified": paper_wrong, "boundary": paper_boundary}
    return FitResult(K=main.K, K_interval=main.K_interval, misclassified=misclassified,
                     beta=beta, alpha=alpha, note=note, by_concentration=fits,
                     boundary=boundary, paper=paper, ignored=ignored)
