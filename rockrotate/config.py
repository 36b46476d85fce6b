"""Configuration: experiment metadata, verdict rules and analysis options (frozen dataclasses).

Lengths are SI [m] inside; user-facing constructors take ``_mm`` / ``_cm`` values.
"""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import RockrotateError
from .errors import check as _check
from .units import CM, MM

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

#: Keys an ``experiment.toml`` may hold (all optional), with their unit suffixes.
EXPERIMENT_KEYS = ("small_mm", "large_mm", "length_cm", "height_cm", "concentration", "name")


def _positive_or_none(name: str, value: float | None) -> None:
    if value is not None:
        _check(name, value, isinstance(value, (int, float)) and math.isfinite(value)
               and value > 0, "a finite number > 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class Experiment:
    """What was in the tube: bead sizes, tube length, flow height, concentration.

    Every geometric field may be unknown (``None``): images can be analysed without them,
    but the theory (f/f_c, Eq. 16) then cannot be evaluated and the output says so.

    Attributes
    ----------
    small, large : float or None
        Diameters d_1 < d_2 of the small (colour A) and large (colour B) beads [m].
    length : float or None
        Tube length L [m].
    height : float or None
        Flow height H [m] (about 1.8 cm in the paper).
    concentration : float
        Input fraction c of small beads by volume [-], in (0, 1); 1:1 mixtures give 0.5.
    name : str
        Label used in reports and summaries.
    """

    small: float | None = None
    large: float | None = None
    length: float | None = None
    height: float | None = None
    concentration: float = 0.5
    name: str = "experiment"

    def __post_init__(self):
        for key in ("small", "large", "length", "height"):
            _positive_or_none(key, getattr(self, key))
        c = self.concentration
        _check("concentration", c, isinstance(c, (int, float)) and 0.0 < c < 1.0, "in (0, 1)")
        if self.small is not None and self.large is not None:
            _check("small_mm", self.small / MM, self.small < self.large,
                   f"smaller than large_mm = {self.large / MM:g}")

    @classmethod
    def from_user(cls, *, small_mm: float | None = None, large_mm: float | None = None,
                  length_cm: float | None = None, height_cm: float | None = None,
                  concentration: float = 0.5, name: str = "experiment") -> "Experiment":
        """Build from user-facing units: bead diameters [mm], tube length and height [cm]."""
        def scaled(key, value, unit):
            if value is None:
                return None
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise RockrotateError(f"{key} must be a number, got {value!r}") from None
            _positive_or_none(key, value)
            return value * unit

        try:
            concentration = float(concentration)
        except (TypeError, ValueError):
            raise RockrotateError(f"concentration must be a number, got {concentration!r}") \
                from None
        return cls(small=scaled("small_mm", small_mm, MM), large=scaled("large_mm", large_mm, MM),
                   length=scaled("length_cm", length_cm, CM),
                   height=scaled("height_cm", height_cm, CM),
                   concentration=concentration, name=str(name))

    @classmethod
    def from_folder(cls, folder: str | Path, **overrides: Any) -> "Experiment":
        """Read ``folder/experiment.toml`` (optional) and apply non-None ``overrides``.

        Overrides use the user-facing keys of :data:`EXPERIMENT_KEYS`; the name defaults to
        the folder name.
        """
        folder = Path(folder)
        values: dict[str, Any] = {"name": folder.resolve().name}
        path = folder / "experiment.toml"
        if path.is_file():
            values.update(read_experiment_toml(path))
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls.from_user(**values)

    def to_user(self) -> dict[str, Any]:
        """User-facing metadata: small_mm, large_mm, length_cm, height_cm, concentration, name."""
        def unscaled(value, unit):
            # 12 significant digits undo the round-off of the unit conversion (1.8 cm, not
            # 1.8000000000000003 cm) and keep every digit a user can type.
            return None if value is None else float(f"{value / unit:.12g}")

        return {"name": self.name, "small_mm": unscaled(self.small, MM),
                "large_mm": unscaled(self.large, MM), "length_cm": unscaled(self.length, CM),
                "height_cm": unscaled(self.height, CM), "concentration": self.concentration}

    @property
    def size_ratio(self) -> float | None:
        """d_bar = d_1 / d_2 [-], or None when a diameter is unknown."""
        if self.small is None or self.large is None:
            return None
        return self.small / self.large

    @property
    def missing(self) -> tuple[str, ...]:
        """User-facing names of the fields the theory needs but that are unknown."""
        names = {"small": "small_mm", "large": "large_mm", "length": "length_cm",
                 "height": "height_cm"}
        return tuple(names[k] for k in names if getattr(self, k) is None)


def read_experiment_toml(path: str | Path) -> dict[str, Any]:
    """Parse an ``experiment.toml``; unknown keys are an error naming the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise RockrotateError(f"{path}: cannot read experiment metadata ({error})") from None
    data = data.get("experiment", data) if isinstance(data.get("experiment"), dict) else data
    unknown = sorted(set(data) - set(EXPERIMENT_KEYS))
    if unknown:
        raise RockrotateError(f"{path}: unknown key {unknown[0]!r}; expected some of "
                              f"{', '.join(EXPERIMENT_KEYS)}")
    return dict(data)


@dataclass(frozen=True, slots=True, kw_only=True)
class VerdictRules:
    """Statistical rules behind the verdict (Sec. VI made quantitative).

    All comparisons are of plateau (equilibrium) values, in units of the reference level
    ``max(control plateau, min_reference)`` so that the rules do not depend on the grid,
    the camera or which colour is called A (I_s is invariant under C -> 1 - C).

    Attributes
    ----------
    confidence : float
        Two-sided confidence level of the intervals behind effect claims — boundary, mixed,
        drift [-]. 0.99: up to three such claims are tested per experiment (Bonferroni for
        a family-wise 5 % is 0.983), and on very noisy synthetic experiments (noise sd
        0.15 on 15 steps) 0.95 still makes ~8 % confident wrong calls, 0.99 ~3 %.
    equivalence_confidence : float
        Level of the interval that must lie inside +-relative_margin for "segregated"
        (two one-sided tests at (1 - level) / 2 each) [-]. 0.95, i.e. 2.5 % per side, is
        already stricter than the usual 90 % TOST interval; failing it gives
        "inconclusive", not a wrong verdict.
    relative_margin : float
        Practical-significance margin delta [-]: rock_rotate is "clearly below" control when
        control - rock_rotate >= delta * reference and the difference is significant; the two
        are "indistinguishable" when the whole confidence interval of the difference lies
        inside +-delta * reference (two one-sided tests, TOST). 0.2 is a fifth of the
        segregated level. The paper calls any significant drop "mixed" (Sec. VI); the
        margin guards against small systematic differences between the two trials. It must
        stay well below the drop a mixed tube shows: a random mixture is not at I_s = 0
        but at a finite-cell floor that rises on finer grids (fewer beads per cell), so the
        drop shrinks from ~60-70 % on a 4 x 20 grid of our painted 3/5 mm tubes to ~35-50 %
        on small photographs or fine grids.
    boundary_margin : float
        Margin [-] for rock_rotate's left- and right-leaning plateaus to "disagree
        systematically" (boundary, Fig. 4b): |left - right| >= margin * reference and
        significant. 0.25, a quarter of the segregated level: in Fig. 4b one side is near
        the mixed level and the other near the segregated one, a disagreement of most of
        the segregated level, while the sides of a clear case agree within the noise.
    min_reference : float
        Floor of the reference level [-], so that a nearly unsegregated control does not
        turn tiny absolute differences into large relative ones. 0.02 is below any I_s a
        segregating 4 x 20 grid produces and above round-off.
    min_plateau_steps : int
        A plateau needs at least this many steps [-]; fewer give at most two degrees of
        freedom for the variance, and the series is too short to say.
    max_truncation_fraction : float
        The plateau start (MSER) is searched in the first this-fraction of a series [-]; 0.5
        is the usual MSER restriction (White 1997) that keeps the rule from picking a noisy
        short tail.
    max_drift : float
        A plateau whose fitted linear drift over its window exceeds ``max_drift *
        reference`` significantly has not equilibrated [-]; 0.25, the same scale as the
        decision margin, so a drift that could flip a decision makes it inconclusive.
    control_margin : float
        "Segregated" means rock_rotate segregates as far as the control does, which presumes
        that the control segregated: given ``mixed_level``, the control plateau must lie
        significantly (``confidence``) above it, by at least ``control_margin * reference``
        [-]; otherwise the verdict is inconclusive. 0.2, the ``relative_margin``: a control
        rises from the mixed start by the drop a mixed tube shows below the control (a
        random mixture's finite-cell floor lies ~35-70 % below the segregated level, see
        ``relative_margin``), so a control within a fifth of its own level of the mixed
        start has not shown that it segregated.
    mixed_level : float or None
        I_s of the well-mixed fill on the experiment's grid and camera [-], measured on a
        photograph of the tube before its first rock (the same cells and rules as every
        other photograph); taken as exact. None (default): whether the control segregated
        is not checked, and a "segregated" verdict says so. The photographs after the rocks
        cannot stand in for it: in a segregating tube the first rock already segregates
        (t_s < t_f), so a flat control series at the rock_rotate level looks the same
        whether both trials segregated in their first leg or neither ever did.
    """

    confidence: float = 0.99
    equivalence_confidence: float = 0.95
    relative_margin: float = 0.2
    boundary_margin: float = 0.25
    min_reference: float = 0.02
    min_plateau_steps: int = 4
    max_truncation_fraction: float = 0.5
    max_drift: float = 0.25
    control_margin: float = 0.2
    mixed_level: float | None = None

    def __post_init__(self):
        _check("confidence", self.confidence, 0.5 < self.confidence < 1.0, "in (0.5, 1)")
        _check("equivalence_confidence", self.equivalence_confidence,
               0.5 < self.equivalence_confidence < 1.0, "in (0.5, 1)")
        for key in ("relative_margin", "boundary_margin", "max_drift", "control_margin"):
            value = getattr(self, key)
            _check(key, value, 0.0 < value < 1.0, "in (0, 1)")
        _check("min_reference", self.min_reference, self.min_reference > 0.0, "> 0")
        if self.mixed_level is not None:
            _check("mixed_level", self.mixed_level,
                   isinstance(self.mixed_level, (int, float)) and 0.0 <= self.mixed_level
                   <= 1.0, "None or in [0, 1]")
        _check("min_plateau_steps", self.min_plateau_steps,
               isinstance(self.min_plateau_steps, int) and self.min_plateau_steps >= 3, ">= 3")
        _check("max_truncation_fraction", self.max_truncation_fraction,
               0.0 <= self.max_truncation_fraction < 1.0, "in [0, 1)")


@dataclass(frozen=True, slots=True, kw_only=True)
class AnalysisConfig:
    """Options of :func:`rockrotate.pipeline.analyze_experiment`.

    Attributes
    ----------
    grid : tuple of int
        (rows across the flow height, columns along the tube) of the I_s grid.
    colors : tuple or None
        Bead colours (A, B) passed to the colour calibration, or None to learn them.
    workers : int or None
        Worker processes for measuring images (None: all cores; 1: in-process).
    rules : VerdictRules
        Verdict rules.
    overrides : dict
        Experiment metadata overriding ``experiment.toml`` (user-facing keys).
    calibration_images : int
        Images used to calibrate the colour model, spread over every series [-].
    overlay_images : int
        Overlays shown in the report [-].
    progress : bool
        Show a tqdm progress bar on stderr.
    """

    grid: tuple[int, int] = (4, 20)
    colors: tuple | None = None
    workers: int | None = None
    rules: VerdictRules = field(default_factory=VerdictRules)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    calibration_images: int = 8
    overlay_images: int = 4
    progress: bool = True

    def __post_init__(self):
        grid = tuple(self.grid)
        _check("grid", self.grid, len(grid) == 2 and all(isinstance(g, int) and g >= 1
                                                          for g in grid), "(rows, cols) >= 1")
        object.__setattr__(self, "grid", grid)
        if self.workers is not None:
            _check("workers", self.workers, isinstance(self.workers, int) and self.workers >= 1,
                   ">= 1")
        _check("calibration_images", self.calibration_images, self.calibration_images >= 1,
               ">= 1")
        unknown = sorted(set(self.overrides) - set(EXPERIMENT_KEYS))
        _check("overrides", unknown, not unknown, f"some of {EXPERIMENT_KEYS}")
        object.__setattr__(self, "overrides", dict(self.overrides))


def to_dict(config: Any) -> dict[str, Any]:
    """``dataclasses.asdict`` for result metadata (tuples become lists in JSON)."""
    return asdict(config)


__all__ = ["Experiment", "VerdictRules", "AnalysisConfig", "read_experiment_toml", "to_dict",
           "EXPERIMENT_KEYS"]
