"""Synthetic experiments: the twin's runs turned into experiment folders with exact truth.

- :class:`ExperimentSpec` (one tube and mixture, its protocol and metadata), ``twin.toml`` and
  ``experiment.toml`` text, and :class:`FolderWriter`, which writes the DESIGN layout
  (``rock_rotate/{left,right}/step_NNN.jpg``, ``control/...``, ``experiment.toml``) plus label
  images, ``truth.csv`` and ``twin.toml`` from rendered photographs of any rung;
  :func:`concentration_profiles`, the near-wall and bulk profiles truth.csv holds.
- :func:`continuum_experiment` / :func:`write_continuum_experiment`: the continuum rung for one
  tube and mixture -- the model's per-photograph I_s and profiles, rockrotate's verdict on them,
  and optionally photographs of wall layers (:func:`twin.packing.wall_layer`) that follow the
  model's profiles.
- The DEM rungs write their folders with the same :class:`FolderWriter`: the periodic slice
  (the paper's own DEM) in :mod:`twin.periodic`, the whole closed tube in :mod:`twin.tube_rung`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import SimulationError
from .errors import check as _check
from .packing import wall_layer

# ---------------------------------------------------------------------------------------------
# Experiment specification, metadata and the folder writer

FIDELITIES = ("continuum", "periodic", "tube")
DEFAULT_ROCK_DEG = 30.0  # the paper's rock angle (Sec. IV) [deg]
_TILT_DEG = 60.0  # the protocol's tilt past repose before a turn [deg]
DEM_MISSING = "not available yet: needs the DEM engine"


@dataclass(frozen=True, slots=True, kw_only=True)
class ExperimentSpec:
    """One synthetic experiment, in the user-facing units of the CLI.

    Attributes
    ----------
    small_mm, large_mm : float
        Bead diameters d_1 < d_2 [mm]; colour A is the small bead.
    length_cm : float
        Tube length [cm].
    height_cm : float
        Flow height H [cm]; the tube's inner side equals it.
    concentration : float
        Input fraction of small beads by volume [-].
    rocks : int
        Rocks (photographs) per trial.
    fidelity : str
        ``continuum``, ``periodic`` or ``tube``.
    seed : int
        Seed of every random thing in the run.
    rock_deg : float
        Rock angle theta [deg] of the protocol (paper: about 30), in (0, 60): below the
        protocol's 60 degree tilt past repose. The DEM rungs flow at it; the continuum rung's
        legs do not depend on it (U cancels in t_f = L/U, Eq. 16).
    """

    small_mm: float
    large_mm: float
    length_cm: float
    height_cm: float = 1.8
    concentration: float = 0.5
    rocks: int = 12
    fidelity: str = "continuum"
    seed: int = 1
    rock_deg: float = DEFAULT_ROCK_DEG

    def __post_init__(self):
        for name in ("small_mm", "large_mm", "length_cm", "height_cm"):
            value = getattr(self, name)
            _check(name, value, isinstance(value, (int, float)) and math.isfinite(value)
                   and value > 0, "a number > 0")
        _check("small_mm", self.small_mm, self.small_mm < self.large_mm,
               f"smaller than large_mm = {self.large_mm:g}")
        _check("height_cm", self.height_cm, self.height_cm * 10 > self.large_mm,
               "larger than one large bead")
        _check("concentration", self.concentration, 0.0 < self.concentration < 1.0, "in (0, 1)")
        _check("rocks", self.rocks, isinstance(self.rocks, int) and self.rocks >= 1,
               "an integer >= 1")
        _check("fidelity", self.fidelity, self.fidelity in FIDELITIES, f"one of {FIDELITIES}")
        _check("seed", self.seed, isinstance(self.seed, int) and self.seed >= 0,
               "an integer >= 0")
        _check("rock_deg", self.rock_deg, isinstance(self.rock_deg, (int, float))
               and 0.0 < self.rock_deg < _TILT_DEG,
               f"in (0, {_TILT_DEG:g}) degrees (below the tilt past repose)")

    def protocol(self, trial: str = "rock_rotate", rocks: int | None = None):
        """The :class:`twin.protocol.Protocol` of one trial at the spec's rock angle."""
        from .protocol import Protocol

        return Protocol.from_deg(rock_angle_deg=self.rock_deg, tilt_angle_deg=_TILT_DEG,
                                 trial=trial, rocks=self.rocks if rocks is None else rocks)

    @property
    def name(self) -> str:
        """Folder-friendly name, e.g. ``d3-5_L46_H1.8`` (``_rock24`` if not at 30 degrees)."""
        return (f"d{self.small_mm:g}-{self.large_mm:g}_L{self.length_cm:g}_H{self.height_cm:g}"
                + ("" if self.concentration == 0.5 else f"_c{self.concentration:g}")
                + ("" if self.rock_deg == DEFAULT_ROCK_DEG else f"_rock{self.rock_deg:g}"))

    def case(self):
        """The continuum rung's case (SI)."""
        from .continuum import ContinuumCase
        from .units import CM, MM

        return ContinuumCase(small_diameter=self.small_mm * MM, large_diameter=self.large_mm * MM,
                             length=self.length_cm * CM, height=self.height_cm * CM,
                             concentration=self.concentration)

    def experiment_metadata(self) -> dict:
        """rockrotate's experiment metadata with f/f_c (Eq. 16, paper constants)."""
        from rockrotate.config import Experiment
        from rockrotate.pipeline import theory_metadata

        out = theory_metadata(Experiment.from_user(
            small_mm=self.small_mm, large_mm=self.large_mm, length_cm=self.length_cm,
            height_cm=self.height_cm, concentration=self.concentration, name=self.name))
        # The spec's own numbers, not their round trip through SI.
        out.update(small_mm=self.small_mm, large_mm=self.large_mm, length_cm=self.length_cm,
                   height_cm=self.height_cm, size_ratio=self.small_mm / self.large_mm)
        return out

    def to_dict(self) -> dict:
        """The fields (``ExperimentSpec(**spec.to_dict())`` rebuilds the spec). ``rock_deg``
        only when it is not the paper's 30 degrees: twin.toml's ``[protocol] rock_angle``
        always records the angle, and folders written before the option stay valid."""
        out = {name: getattr(self, name) for name in self.__slots__}
        if self.rock_deg == DEFAULT_ROCK_DEG:
            del out["rock_deg"]
        return out


def require_fidelity(fidelity: str, *, available=("continuum",)) -> None:
    """Raise the one-line error for a rung not in ``available`` (callers list the rungs they
    run: continuum, periodic and tube are all wired up in the CLI)."""
    _check("fidelity", fidelity, fidelity in FIDELITIES, f"one of {FIDELITIES}")
    if fidelity not in available:
        raise SimulationError(f"--fidelity {fidelity}: {DEM_MISSING}")


def require_rock_angle(fidelity: str, rock_deg: float) -> None:
    """Refuse a rock angle other than the paper's at the continuum rung, whose legs do not
    depend on it (U cancels in t_f = L/U): it would change nothing but the folder's name."""
    if fidelity == "continuum" and rock_deg != DEFAULT_ROCK_DEG:
        raise SimulationError(f"--rock-deg {rock_deg:g}: the continuum rung has no rock angle "
                              "(its legs depend on L/H, not on U); use --fidelity periodic "
                              "or tube")


def toml_text(data: dict) -> str:
    """A small TOML writer: nested dicts become tables; str, bool, int, float, lists, None
    (written as the string "none", TOML having no null)."""
    def value(v):
        if v is None:
            return '"none"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            f = float(v)
            _check("TOML value", f, math.isfinite(f), "finite")
            return repr(f)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise SimulationError(f"cannot write {type(v).__name__} to TOML")

    lines: list[str] = []

    def table(prefix, d):
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if prefix and scalars or prefix and not d:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {value(v)}")
        if scalars:
            lines.append("")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", data)
    return "\n".join(lines).rstrip() + "\n"


def experiment_toml(spec: ExperimentSpec) -> str:
    """``experiment.toml`` for rockrotate: the keys it reads."""
    return toml_text({"small_mm": spec.small_mm, "large_mm": spec.large_mm,
                      "length_cm": spec.length_cm, "height_cm": spec.height_cm,
                      "concentration": spec.concentration, "name": spec.name})


def twin_toml(spec: ExperimentSpec, parameters: dict) -> str:
    """``twin.toml``: the spec, every parameter of the rung, the seed and the version."""
    from . import __version__

    return toml_text({"twin_version": __version__, "seed": spec.seed,
                      "experiment": spec.to_dict(), **parameters})


class FolderWriter:
    """Writes rendered photographs of any rung into the DESIGN experiment-folder layout.

    ``EXP/{rock_rotate,control}/{left,right}/step_NNN.jpg`` (PNG without a JPEG round trip),
    the exact label images under ``EXP/truth/labels/...`` (PNG, 0/1/2), and on :meth:`finish`
    ``EXP/truth.csv`` (trial, side, step, intensity_of_segregation of the label image on the
    grid, fraction_a, plus any extra columns given per photograph), ``EXP/experiment.toml`` and
    ``EXP/twin.toml``. Every file is written atomically; a photograph already on disk with its
    truth row can be skipped by the caller (:meth:`has`).
    """

    def __init__(self, out, spec: ExperimentSpec, *, grid=(4, 20)):
        self.out = Path(out)
        self.spec = spec
        self.grid = tuple(grid)
        self.rows: list[dict] = []

    def image_path(self, trial: str, side: str, step: int, *, jpeg: bool = True) -> Path:
        return self.out / trial / side / f"step_{step:03d}.{'jpg' if jpeg else 'png'}"

    def label_path(self, trial: str, side: str, step: int) -> Path:
        return self.out / "truth" / "labels" / trial / side / f"step_{step:03d}.png"

    def has(self, trial: str, side: str, step: int) -> bool:
        return self.label_path(trial, side, step).exists()

    def add(self, trial: str, side: str, step: int, photo, extra: dict | None = None) -> dict:
        """Write one photograph and its label image; returns its truth row."""
        from rockrotate.grid import cell_counts
        from rockrotate.io.write import write_bytes, write_image
        from rockrotate.mixing import fraction_a, intensity_of_segregation

        if photo.encoded is not None:
            write_bytes(self.image_path(trial, side, step), photo.encoded)
        else:
            write_image(self.image_path(trial, side, step, jpeg=False), photo.image)
        write_image(self.label_path(trial, side, step), photo.labels)
        count_a, count_b = cell_counts(photo.labels, self.grid)
        row = dict(trial=trial, side=side, step=int(step),
                   intensity_of_segregation=intensity_of_segregation(count_a, count_b),
                   fraction_a=fraction_a(count_a, count_b), **(extra or {}))
        self.rows.append(row)
        return row

    def add_fill(self, photo) -> float:
        """Write the photograph of the mixed fill before the first rock (``EXP/fill/``, which
        ``rockrotate analyze`` measures for the verdict's mixed level) and its label image;
        returns the label image's I_s on the grid: the exact mixed level."""
        from rockrotate.grid import cell_counts
        from rockrotate.io.write import write_bytes, write_image
        from rockrotate.mixing import intensity_of_segregation

        if photo.encoded is not None:
            write_bytes(self.out / "fill" / "fill.jpg", photo.encoded)
        else:
            write_image(self.out / "fill" / "fill.png", photo.image)
        write_image(self.out / "truth" / "labels" / "fill" / "fill.png", photo.labels)
        return float(intensity_of_segregation(*cell_counts(photo.labels, self.grid)))

    def finish(self, parameters: dict, rows: list[dict] | None = None) -> pd.DataFrame:
        """Write truth.csv, experiment.toml and twin.toml; returns the truth table."""
        from rockrotate.io.write import write_csv, write_text

        table = pd.DataFrame.from_records(self.rows if rows is None else rows)
        table = table.sort_values(["trial", "side", "step"], kind="stable").reset_index(drop=True)
        write_csv(self.out / "truth.csv", table)
        write_text(self.out / "experiment.toml", experiment_toml(self.spec))
        write_text(self.out / "twin.toml", twin_toml(self.spec, parameters))
        return table


# ---------------------------------------------------------------------------------------------
# The continuum rung as an experiment


@dataclass(frozen=True)
class ContinuumExperiment:
    """Outcome of :func:`continuum_experiment`.

    Attributes
    ----------
    spec : ExperimentSpec
    table : DataFrame
        The per-photograph truth: trial, side, step, rock, intensity_of_segregation (the
        model's I_s on the photograph cells), wall_c_r*, bulk_c_r* (row profiles).
    profiles : ndarray of shape (2, rocks, N)
        c after each rock, trials in :data:`twin.protocol.TRIALS` order.
    verdict : rockrotate.classify.Verdict
        rockrotate's verdict on the model's own series.
    parameters : dict
        Every parameter (for twin.toml).
    """

    spec: ExperimentSpec
    table: pd.DataFrame
    profiles: np.ndarray
    verdict: object
    parameters: dict


def continuum_experiment(spec: ExperimentSpec, config=None) -> ContinuumExperiment:
    """Run both trials of ``spec`` at the continuum rung and classify the model's series."""
    from rockrotate.classify import classify_series

    from .continuum import ContinuumConfig, config_dict, series_table, simulate

    config = config or ContinuumConfig()
    case = spec.case()
    profiles, intensity = simulate([case], rocks=spec.rocks, config=config)
    table = series_table(case, profiles[0], intensity[0], config=config)
    verdict = classify_series(table)
    parameters = {"continuum": config_dict(config), "protocol": protocol_parameters(spec)}
    return ContinuumExperiment(spec=spec, table=table, profiles=profiles[0], verdict=verdict,
                               parameters=parameters)


def protocol_parameters(spec: ExperimentSpec) -> dict:
    """The protocol's parameters (both trials share them) for twin.toml."""
    from dataclasses import asdict

    out = asdict(spec.protocol())
    out.pop("trial")
    return out


def dem_twin_toml(spec: ExperimentSpec, rung: str, config, bead, tube, camera) -> str:
    """``twin.toml`` of a DEM rung: the rung's config under ``rung`` (``tube_rung``,
    ``periodic_rung``), the bead material, the tube, the protocol and the camera."""
    from dataclasses import asdict

    parameters = {rung: asdict(config), "material": asdict(bead),
                  "tube": {k: list(v) if isinstance(v, tuple) else v
                           for k, v in asdict(tube).items()},
                  "protocol": protocol_parameters(spec), "camera": camera.to_dict()}
    return twin_toml(spec, parameters)


def finished_verdict(out: Path, toml: str) -> dict | None:
    """The verdict of an experiment already finished in ``out``, or None if it is not done.

    ``out/twin.toml`` marks a folder's experiment: a different one there is an error (one
    line, naming the folder); the same one with its verdict.json written is finished.
    """
    import json

    marker = Path(out) / "twin.toml"
    if not marker.exists():
        return None
    if marker.read_text(encoding="utf-8") != toml:
        raise SimulationError(f"{out}: holds a different experiment (its twin.toml differs); "
                              "choose another --out")
    verdict = Path(out) / "verdict.json"
    return json.loads(verdict.read_text(encoding="utf-8")) if verdict.exists() else None


def write_finished(out: Path, spec: ExperimentSpec, table: pd.DataFrame, verdict: dict,
                   toml: str) -> dict:
    """Write a finished experiment's truth.csv, experiment.toml and verdict.json, then
    ``twin.toml`` last (its presence marks the folder finished, :func:`finished_verdict`).

    Returns ``verdict``.
    """
    from rockrotate.io.write import write_csv, write_json, write_text

    out = Path(out)
    write_csv(out / "truth.csv", table)
    write_text(out / "experiment.toml", experiment_toml(spec))
    write_json(out / "verdict.json", verdict)
    write_text(out / "twin.toml", toml)
    return verdict


def write_continuum_experiment(spec: ExperimentSpec, out, *, config=None,
                               photographs: bool = False, camera=None, progress=None) -> dict:
    """Run the continuum rung and write EXP: truth.csv, twin.toml, verdict.json, experiment.toml.

    With ``photographs`` it also renders, for every photograph, a wall layer whose bead
    species follow the model's depth profile (:func:`render_profile`) into the DESIGN layout,
    so that ``rockrotate analyze EXP`` can read the folder; truth.csv's
    ``intensity_of_segregation`` and ``fraction_a`` are then those of the photographs' exact
    label images, and the model's own series is ``model_intensity_of_segregation``.
    Photographs already written (with their label image) are kept, so a killed run resumes
    where it stopped. ``twin.toml`` is written last: its presence with the
    same content marks the folder finished. A folder holding a different experiment is an
    error.

    Returns the verdict dictionary written to ``EXP/verdict.json``.
    """
    out = Path(out)
    result = continuum_experiment(spec, config)
    parameters = dict(result.parameters)
    if photographs:
        from .render import Camera

        camera = camera or Camera()
        parameters["camera"] = camera.to_dict()
    toml = twin_toml(spec, parameters)
    finished_verdict(out, toml)  # refuses a folder holding a different experiment
    verdict = {**result.verdict.to_dict(), "experiment": spec.experiment_metadata(),
               "source": "continuum model I_s series (same cell definition as photographs)"}
    table = result.table
    if photographs:
        table = _photographs(result, out, camera, progress)
    return write_finished(out, spec, table, verdict, toml)


def _photographs(result: ContinuumExperiment, out: Path, camera, progress) -> pd.DataFrame:
    """Render (or reuse) every photograph of a continuum run; returns the extended table."""
    import cv2
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import fraction_a, intensity_of_segregation

    writer = FolderWriter(out, result.spec)
    label_is, label_fa = [], []
    rows = list(result.table.itertuples(index=False))
    for k, row in enumerate(rows):
        if writer.has(row.trial, row.side, row.step):
            labels = cv2.imread(str(writer.label_path(row.trial, row.side, row.step)),
                                cv2.IMREAD_UNCHANGED)
            counts = cell_counts(labels, writer.grid)
            truth = dict(intensity_of_segregation=intensity_of_segregation(*counts),
                         fraction_a=fraction_a(*counts))
        else:
            profile = result.profiles[0 if row.trial == "rock_rotate" else 1, row.rock]
            photo = render_profile(profile, result.spec, camera=camera,
                                   seed=result.spec.seed * 100003 + k, rock=row.rock,
                                   trial=row.trial)
            truth = writer.add(row.trial, row.side, row.step, photo)
        label_is.append(truth["intensity_of_segregation"])
        label_fa.append(truth["fraction_a"])
        if progress is not None:
            progress(1)
    # truth.csv keeps the meaning: intensity_of_segregation (and fraction_a) of the
    # photographs' exact label images; the model's own series is kept beside them.
    table = result.table.rename(columns={"intensity_of_segregation":
                                         "model_intensity_of_segregation"})
    return table.assign(intensity_of_segregation=label_is, fraction_a=label_fa)


def render_profile(profile, spec: ExperimentSpec, *, camera, seed: int, rock: int, trial: str):
    """Photograph of a wall layer whose species follow the depth profile ``profile`` (N,).

    The bead at image depth v (from the free surface, the top of the photograph) is small
    with the number probability that makes the wall's area fraction of small beads c(v):
    ``(c / r_A^2) / (c / r_A^2 + (1 - c) / r_B^2)``. A second, shadowed layer fills the gaps.
    """
    from .protocol import build_schedule
    from .render import render
    from .units import CM, MM

    rng = np.random.default_rng(seed)
    side = spec.height_cm * CM
    length = spec.length_cm * CM
    radii = np.array([spec.small_mm, spec.large_mm]) * 0.5 * MM
    phase = [p for p in build_schedule(spec.protocol(trial, rock + 1))
             if p.kind == "rock"][rock]
    wall = phase.facing_wall
    n = profile.shape[0]

    def probability(centres):
        depth = (0.5 * side + wall * centres[:, 2]) / side  # image row from the top, 0..1
        c = profile[np.clip((depth * n).astype(int), 0, n - 1)]
        weight_a, weight_b = c / radii[0] ** 2, (1 - c) / radii[1] ** 2
        p_a = weight_a / (weight_a + weight_b)
        return np.stack([p_a, 1 - p_a], axis=1)

    front = wall_layer(length, side, radii, probability, rng=rng, facing_wall=wall,
                       iterations=1500)
    back = wall_layer(length, side, radii, probability, rng=rng, facing_wall=wall,
                      iterations=300)
    back_positions = back[0].copy()
    back_positions[:, 1] -= wall * 2.0 * radii[1]  # one large diameter further from the wall
    positions = np.concatenate([front[0], back_positions])
    return render(positions, np.concatenate([front[1], back[1]]),
                  np.concatenate([front[2], back[2]]), length=length, side=side,
                  facing_wall=wall, camera=camera, tilt=phase.tilt_end, seed=seed)


# ---------------------------------------------------------------------------------------------
# truth.csv's concentration profiles (every DEM rung)


def concentration_profiles(labels, positions, radii, species, *, side: float, facing_wall: int,
                           rows: int):
    """Near-wall (label pixels) and bulk (bead volume) small-bead fraction per grid row band.

    A band without any bead (above a shallow pile) has no concentration: None, written as an
    empty field in truth.csv.
    """
    from rockrotate.grid import cell_edges

    height = labels.shape[0]
    edges = cell_edges(height, rows)
    wall = []
    for i in range(rows):
        band = labels[edges[i]:edges[i + 1]]
        beads = np.count_nonzero(band)
        wall.append(np.count_nonzero(band == 1) / beads if beads else None)
    depth = (0.5 * side + facing_wall * positions[:, 2]) / side  # from the photograph's top
    band_of = np.clip(np.searchsorted(edges / height, depth, side="right") - 1, 0, rows - 1)
    volume = radii ** 3
    bulk = []
    for i in range(rows):
        inside = band_of == i
        total = volume[inside].sum()
        bulk.append(float(volume[inside & (species == 0)].sum() / total) if total else None)
    return wall, bulk
