"""Synthetic experiments: the twin's runs turned into experiment folders with exact truth.

- :func:`random_packing` (random sequential addition) and :func:`wall_layer` (a dense layer of
  beads against a side wall) make bead scenes for tests and for rungs without beads.
- :func:`continuum_experiment` / :func:`write_continuum_experiment`: the continuum rung for one
  tube and mixture -- the model's per-photograph I_s and profiles, rockrotate's verdict on them,
  and optionally photographs of wall layers that follow the model's profiles.
- :func:`tube_experiment`: the tube rung -- C's DEM engine in the closed tube, driven through
  the protocol by :func:`twin.protocol.run_schedule` from its settled (optionally poured)
  fill, which is photographed for the verdict's mixed level; photographed after every rock,
  checkpointed per photograph.
- The periodic rung (a short periodic slice of the tube, the paper's own DEM) lives in
  :mod:`twin.periodic` and writes its folders with the same :class:`FolderWriter`.
- :class:`FolderWriter` writes the DESIGN layout (``rock_rotate/{left,right}/step_NNN.jpg``,
  ``control/...``, ``experiment.toml``) plus label images, ``truth.csv`` and ``twin.toml`` from
  rendered photographs of any rung.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

from .errors import SimulationError
from .errors import check as _check
from .kernels._jit import JIT

# ---------------------------------------------------------------------------------------------
# Random sequential addition


@njit(**JIT)
def _rsa(candidates, radii, lo, hi, cell, grid_shape, capacity, heads, accepted):
    """Accept candidates in order unless they overlap an accepted sphere or leave the box.

    candidates: (K, 3) float64 centres [m]; radii: (K,) [m]; lo, hi: (3,) box corners [m];
    cell: cell edge >= largest diameter [m]; grid_shape: (3,) int64; capacity: slots per cell;
    heads: (cells, capacity) int64 work, filled with -1; accepted: (K,) bool output.
    Returns 0, or -1 if a cell overflowed.
    """
    nx, ny, nz = grid_shape[0], grid_shape[1], grid_shape[2]
    for k in range(candidates.shape[0]):
        accepted[k] = False
        px, py, pz, r = candidates[k, 0], candidates[k, 1], candidates[k, 2], radii[k]
        if (px - r < lo[0] or px + r > hi[0] or py - r < lo[1] or py + r > hi[1]
                or pz - r < lo[2] or pz + r > hi[2]):
            continue
        ix = min(nx - 1, int((px - lo[0]) / cell))
        iy = min(ny - 1, int((py - lo[1]) / cell))
        iz = min(nz - 1, int((pz - lo[2]) / cell))
        ok = True
        for jx in range(max(0, ix - 1), min(nx, ix + 2)):
            for jy in range(max(0, iy - 1), min(ny, iy + 2)):
                for jz in range(max(0, iz - 1), min(nz, iz + 2)):
                    c = (jx * ny + jy) * nz + jz
                    for s in range(capacity):
                        j = heads[c, s]
                        if j < 0:
                            break
                        dx = px - candidates[j, 0]
                        dy = py - candidates[j, 1]
                        dz = pz - candidates[j, 2]
                        reach = r + radii[j]
                        if dx * dx + dy * dy + dz * dz < reach * reach:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if not ok:
            continue
        c = (ix * ny + iy) * nz + iz
        placed = False
        for s in range(capacity):
            if heads[c, s] < 0:
                heads[c, s] = k
                placed = True
                break
        if not placed:
            return -1
        accepted[k] = True
    return 0


def random_packing(lo, hi, radii_choices, probabilities, *, attempts: int, rng,
                   touching: int | None = None, largest_first: bool = True) -> tuple:
    """Random sequential addition of spheres in the box ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : array_like of shape (3,)
        Box corners [m].
    radii_choices : array_like of shape (S,)
        Radius of each species [m].
    probabilities : callable or array_like of shape (S,)
        Species probabilities of a candidate; a callable gets the (K, 3) candidate centres and
        returns (K, S) probabilities (e.g. a concentration profile).
    attempts : int
        Number of candidates tried.
    rng : numpy.random.Generator
    touching : int, optional
        Axis (0, 1, 2) along which every candidate touches the box's ``lo`` face (a layer of
        beads against a wall); by default candidates fill the box.
    largest_first : bool, optional
        Try the candidates in order of decreasing radius (otherwise small beads fill the gaps
        first and few large ones fit).

    Returns
    -------
    positions : ndarray of shape (N, 3) [m]
    radii : ndarray of shape (N,) [m]
    species : ndarray of shape (N,), int64
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    # Tolerance so that a bead exactly as thick as the box still fits (round-off).
    slack = 1e-12 * float(np.max(np.abs(hi - lo)))
    lo, hi = lo - slack, hi + slack
    radii_choices = np.asarray(radii_choices, float)
    _check("attempts", attempts, attempts >= 1, ">= 1")
    _check("box", (lo.tolist(), hi.tolist()), bool(np.all(hi - lo > 2 * radii_choices.min())),
           "larger than the smallest bead")
    centres = lo + rng.random((attempts, 3)) * (hi - lo)
    p = probabilities(centres) if callable(probabilities) else np.broadcast_to(
        np.asarray(probabilities, float), (attempts, radii_choices.size))
    cumulative = np.cumsum(p, axis=1)
    species = (rng.random(attempts)[:, None] * cumulative[:, -1:] > cumulative).sum(axis=1)
    radii = radii_choices[species]
    if largest_first:
        order = np.argsort(-radii, kind="stable")
        centres, species, radii = centres[order], species[order], radii[order]
    if touching is not None:
        _check("touching", touching, touching in (0, 1, 2), "an axis 0, 1 or 2")
        centres[:, touching] = lo[touching] + radii
    cell = 2.0 * radii_choices.max()
    grid = np.maximum(1, np.floor((hi - lo) / cell)).astype(np.int64)
    cell = float(np.max((hi - lo) / grid))  # cells cover the box, each at least one diameter
    capacity = int(math.ceil(1.5 * (cell / radii_choices.min()) ** 3)) + 4
    heads = np.full((int(np.prod(grid)), capacity), -1, dtype=np.int64)
    accepted = np.zeros(attempts, dtype=bool)
    if _rsa(centres, radii, lo, hi, cell, grid, capacity, heads, accepted) < 0:
        raise SimulationError("random packing: a cell overflowed; this is a bug")
    return centres[accepted], radii[accepted], species[accepted].astype(np.int64)


# ---------------------------------------------------------------------------------------------
# A dense layer of beads against a side wall


@njit(**JIT)
def _disc_cell(x, z, lo, cell, nx, nz):
    """Index ``ix * nz + iz`` of the 2-D hash cell holding the point (x, z), clamped."""
    ix = min(nx - 1, max(0, int((x - lo[0]) / cell)))
    iz = min(nz - 1, max(0, int((z - lo[1]) / cell)))
    return ix * nz + iz


@njit(**JIT)
def _fill_disc_cells(xz, lo, cell, nx, nz, head, nxt):
    """Linked lists of the beads in each 2-D hash cell: ``head[c]`` the first bead of cell c,
    ``nxt[i]`` the next bead after i (-1 ends a list). head: (nx * nz,), nxt: (N,) int64."""
    for c in range(nx * nz):
        head[c] = -1
    for i in range(xz.shape[0]):
        c = _disc_cell(xz[i, 0], xz[i, 1], lo, cell, nx, nz)
        nxt[i] = head[c]
        head[c] = i


@njit(**JIT)
def _relax_discs(xz, radii, lo, hi, cell, iterations, stop, head, nxt):
    """Push overlapping beads apart (Gauss-Seidel sweeps of pairwise overlap removal).

    Beads touching the wall with radii r_i, r_j are in contact when their projections are
    ``2 sqrt(r_i r_j)`` apart (3-D distance r_i + r_j, depths r_i and r_j), so a small bead may
    nestle into a large one's silhouette. Each overlapping pair moves apart symmetrically,
    at once; centres are clamped to the box.
    xz: (N, 2) float64 centres, modified in place [m]; radii: (N,); lo, hi: (2,) box [m];
    cell: >= largest diameter [m]; stop: end once no overlap exceeds this [m];
    head: (cells,) int64, nxt: (N,) int64 work. Returns the largest overlap of the last sweep
    [m].
    """
    n = xz.shape[0]
    nx = max(1, int((hi[0] - lo[0]) / cell))
    nz = max(1, int((hi[1] - lo[1]) / cell))
    worst = 0.0
    for _ in range(iterations):
        _fill_disc_cells(xz, lo, cell, nx, nz, head, nxt)
        worst = 0.0
        for i in range(n):
            home = _disc_cell(xz[i, 0], xz[i, 1], lo, cell, nx, nz)
            ix, iz = home // nz, home % nz
            for jx in range(max(0, ix - 1), min(nx, ix + 2)):
                for jz in range(max(0, iz - 1), min(nz, iz + 2)):
                    j = head[jx * nz + jz]
                    while j >= 0:
                        if j != i:
                            dx = xz[j, 0] - xz[i, 0]
                            dz = xz[j, 1] - xz[i, 1]
                            dist = math.sqrt(dx * dx + dz * dz)
                            overlap = 2.0 * math.sqrt(radii[i] * radii[j]) - dist
                            if overlap > 0.0:
                                worst = max(worst, overlap)
                                if dist == 0.0:
                                    dx, dz, dist = 1.0, 0.0, 1.0
                                push = 0.5 * overlap / dist
                                for a, d in ((0, dx), (1, dz)):
                                    xz[i, a] = min(hi[a] - radii[i],
                                                   max(lo[a] + radii[i], xz[i, a] - push * d))
                                    xz[j, a] = min(hi[a] - radii[j],
                                                   max(lo[a] + radii[j], xz[j, a] + push * d))
                        j = nxt[j]
        if worst <= stop:
            break
    return worst


@njit(**JIT)
def _mark_overlaps(xz, radii, lo, hi, cell, tolerance, head, nxt, bad):
    """Mark beads to remove so that no kept pair overlaps by more than ``tolerance`` times the
    smaller radius (projected contact distance ``2 sqrt(r_i r_j)``); the later bead of a pair
    goes. bad: (N,) bool output. Returns the number marked."""
    n = xz.shape[0]
    nx = max(1, int((hi[0] - lo[0]) / cell))
    nz = max(1, int((hi[1] - lo[1]) / cell))
    _fill_disc_cells(xz, lo, cell, nx, nz, head, nxt)
    for i in range(n):
        bad[i] = False
    marked = 0
    for i in range(n):
        if bad[i]:
            continue
        home = _disc_cell(xz[i, 0], xz[i, 1], lo, cell, nx, nz)
        ix, iz = home // nz, home % nz
        for jx in range(max(0, ix - 1), min(nx, ix + 2)):
            for jz in range(max(0, iz - 1), min(nz, iz + 2)):
                j = head[jx * nz + jz]
                while j >= 0:
                    if j > i and not bad[j]:
                        dx = xz[j, 0] - xz[i, 0]
                        dz = xz[j, 1] - xz[i, 1]
                        excess = 2.0 * math.sqrt(radii[i] * radii[j]) - math.sqrt(dx * dx + dz * dz)
                        if excess > tolerance * min(radii[i], radii[j]):
                            bad[j] = True
                            marked += 1
                    j = nxt[j]
    return marked


def wall_layer(length: float, side: float, radii_choices, probabilities, *, rng,
               facing_wall: int = -1, coverage: float = 0.75, iterations: int = 1000,
               tolerance: float = 0.1):
    """A dense, disordered layer of beads touching the side wall ``y = facing_wall side/2``.

    Beads of the species' radii are drawn uniformly over the wall until their disc area is
    ``coverage`` times the wall's, then pushed apart until no pair comes closer than its contact
    distance (``2 sqrt(r_i r_j)`` in projection, see :func:`_relax_discs`) by more than
    ``tolerance`` times the smaller radius; beads still overlapping more are removed. Each bead
    touches the wall (centre depth = its radius).

    Parameters
    ----------
    length, side : float
        Tube length and inner side [m].
    radii_choices : array_like of shape (S,)
        Radius of each species [m].
    probabilities : callable or array_like of shape (S,)
        Species probabilities; a callable gets the (K, 3) tube-frame centres of the drawn beads
        and returns (K, S) (e.g. from a concentration profile across the height).
    rng : numpy.random.Generator
    facing_wall : int, optional
        -1 or +1.
    coverage : float, optional
        Target fraction of the wall covered by bead discs [-], in (0, 0.9].
    iterations : int, optional
        Relaxation sweeps.
    tolerance : float, optional
        Allowed remaining overlap, as a fraction of the smaller radius [-].

    Returns
    -------
    positions : ndarray of shape (N, 3) [m]; radii : (N,) [m]; species : (N,) int64
    """
    radii_choices = np.asarray(radii_choices, float)
    _check("coverage", coverage, 0.0 < coverage <= 0.9, "in (0, 0.9]")
    _check("facing_wall", facing_wall, facing_wall in (-1, 1), "-1 or +1")
    area = length * side
    # Enough draws to reach the coverage even if every bead were the smallest.
    count = int(coverage * area / (math.pi * float(radii_choices.min()) ** 2)) + 16
    xz = np.column_stack([rng.random(count) * length, (rng.random(count) - 0.5) * side])
    y = np.full(count, facing_wall * 0.5 * side)
    centres = np.column_stack([xz[:, 0], y, xz[:, 1]])
    p = probabilities(centres) if callable(probabilities) else np.broadcast_to(
        np.asarray(probabilities, float), (count, radii_choices.size))
    cumulative = np.cumsum(p, axis=1)
    species = (rng.random(count)[:, None] * cumulative[:, -1:] > cumulative).sum(axis=1)
    radii = radii_choices[species]
    keep = np.cumsum(math.pi * radii ** 2) <= coverage * area
    xz, radii, species = np.ascontiguousarray(xz[keep]), radii[keep], species[keep]
    lo, hi = np.array([0.0, -0.5 * side]), np.array([length, 0.5 * side])
    n = xz.shape[0]
    cell = 2.0 * float(radii_choices.max())
    cells = max(1, int(length / cell)) * max(1, int(side / cell))
    _relax_discs(xz, radii, lo, hi, cell, iterations,
                 0.5 * tolerance * float(radii_choices.min()), np.empty(cells, np.int64),
                 np.empty(n, np.int64))
    bad = np.zeros(n, dtype=bool)
    _mark_overlaps(xz, radii, lo, hi, cell, tolerance, np.empty(cells, np.int64),
                   np.empty(n, np.int64), bad)
    xz, radii, species = xz[~bad], radii[~bad], species[~bad]
    positions = np.column_stack([xz[:, 0], facing_wall * (0.5 * side - radii), xz[:, 1]])
    return positions, radii, species.astype(np.int64)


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
# The tube rung: the closed tube in C's DEM engine, driven through the protocol


#: Solid volume fraction of a settled bed of the mixture [-], for :attr:`TubeConfig.depth`.
BED_SOLID_FRACTION = 0.6
#: Default bed of the tube rung: poured to this fraction of the tube side [-]
#: (:attr:`TubeConfig.depth`). The paper fills its tubes partly with the 1:1 mixture, to a flow
#: height of about 1.8 cm, the tube's side, and the bed must still flow when rocked and fall
#: across the tube when turned: as deep as the tube allows with room to dilate, as the periodic
#: rung's bed (``PeriodicConfig.fill`` 0.8). 0.7 is as deep as the pours reliably reach for
#: Table I's pairs in the 1.8 cm tube (at 0.8 the settled bed, looser than
#: :data:`BED_SOLID_FRACTION` near the walls, leaves 2-27 beads of 3/4 mm and of some 3/5 mm
#: seeds unpoured). It covers the wall: rockrotate finds the tube and measures every photograph
#: (a one-packing bed, ~0.1 of the side, cannot be measured; a half-full one, whose empty top
#: misled rockrotate's tube finder before session 8, measures within 0.0014 now, see
#: benchmarks/README.md).
DEFAULT_DEPTH = 0.7
#: Pours before :func:`_poured_fill` gives up (Table I's pairs take 5-7 at DEFAULT_DEPTH).
MAX_POURS = 12
#: Random placements a pour tries at least, per species still to pour (:func:`_pour_beads`).
MIN_POUR_TRIES = 20000
#: Settled beads in contact overlap by up to this fraction of their radius when new beads
#: are placed around them (:func:`_pour_beads`) [-].
_CONTACT_OVERLAP = 0.05


@dataclass(frozen=True, slots=True, kw_only=True)
class TubeConfig:
    """DEM settings of the tube rung.

    Attributes
    ----------
    youngs_modulus : float
        Bead E [Pa] (paper's Table II: 3e7; softer runs faster, at a cost to measure).
    restitution : float
        Normal coefficient of restitution of the beads [-].
    fill : float
        With ``depth`` None only: the fraction of the engine's packing sites the beads take,
        in (0, 1] (1:1 by volume): one packing of the whole tube, which settles to a bed
        about a tenth of the tube side deep at 0.5 (the engine's cubic sites hold one bead
        each), too shallow for rockrotate to measure (3/5 mm, 10 cm: I_s 0.43 off).
    depth : float or None
        Pour the fill (:func:`_poured_fill`): the beads whose solid volume fills ``depth``
        of the tube side at :data:`BED_SOLID_FRACTION`, at the spec's concentration, in
        (0, 1) (default :data:`DEFAULT_DEPTH`); None: one packing of ``fill`` of the sites.
    threads : int
        Engine threads.
    check_interval : float
        Simulated time between settle checks [s].
    """

    youngs_modulus: float = 3e7
    restitution: float = 0.5
    fill: float = 0.5
    depth: float | None = DEFAULT_DEPTH
    threads: int = 2
    check_interval: float = 0.02

    def __post_init__(self):
        _check("youngs_modulus", self.youngs_modulus, self.youngs_modulus > 0, "> 0 Pa")
        _check("restitution", self.restitution, 0 < self.restitution <= 1, "in (0, 1]")
        _check("fill", self.fill, 0 < self.fill <= 1, "in (0, 1]")
        if self.depth is not None:
            _check("depth", self.depth, isinstance(self.depth, (int, float))
                   and 0 < self.depth < 1, "None or in (0, 1)")
        _check("threads", self.threads, isinstance(self.threads, int) and self.threads >= 1,
               "an integer >= 1")
        _check("check_interval", self.check_interval, self.check_interval > 0, "> 0 s")


def require_tube_bed(fidelity: str, *, depth: float | None = None,
                     fill: float | None = None) -> None:
    """Refuse ``--depth`` (a poured bed) at any rung but the tube's, and ``--depth``
    together with the tube rung's ``--fill`` (one packing of the sites)."""
    if depth is not None and fidelity != "tube":
        raise SimulationError(f"--depth {depth:g}: only the tube rung pours its fill "
                              f"(--fidelity tube), not the {fidelity} rung")
    if depth is not None and fill is not None:
        raise SimulationError(f"--depth {depth:g} with --fill {fill:g}: the tube rung either "
                              "pours its bed to --depth or takes one packing of --fill of "
                              "its sites, not both")


def tube_bed(config: TubeConfig) -> str:
    """How ``config`` fills the tube, in words (for verdict.json's source)."""
    if config.depth is None:
        return f"one packing of {config.fill:g} of the sites"
    return f"bed poured to {config.depth:g} of the side"


def _tube_scene(spec: ExperimentSpec, tube, materials, fill: float, seed: int):
    """C's random packing of the tube at 1:1 by volume, ``fill`` of its sites (or fewer)."""
    from .scenes import random_packing as engine_packing

    ratio = spec.small_mm / spec.large_mm
    d_large = spec.large_mm * 1e-3
    pitch = 1.02 * d_large
    sites = (int(tube.length / pitch) * int(tube.side / pitch) ** 2)
    per_site = max(1, int(math.floor(pitch / (2.0 * 0.5 * ratio * d_large * 1.02)))) ** 3
    small_per_large = 1.0 / ratio ** 3
    n_large = max(1, int(fill * sites / (1.0 + small_per_large / per_site)))
    while True:
        try:
            return engine_packing(box=tube, n_large=n_large, size_ratio=ratio,
                                  large_diameter=d_large, materials=materials, seed=seed)
        except SimulationError:
            if n_large == 1:
                raise
            n_large = max(1, int(0.9 * n_large))


def _profiles(labels, positions, radii, species, *, side: float, facing_wall: int, rows: int):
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


def tube_experiment(spec: ExperimentSpec, out, *, tube_config: TubeConfig = TubeConfig(),
                    camera=None, progress=None) -> dict:
    """Both trials in the closed tube (DEM), photographed after every rock, into EXP.

    The fill (by default poured to :data:`DEFAULT_DEPTH` of the side, see
    :class:`TubeConfig`) first settles in the level, unturned tube (:func:`_settled_fill`,
    checkpointed as ``EXP/checkpoints/fill.npz``); its photograph from the unturned wall goes
    to ``EXP/fill/`` with its label image, whose I_s is the mixed level that "segregated" asks
    the control to rise above (``rockrotate.config.VerdictRules``). Each trial starts from
    that settled fill, runs :func:`twin.protocol.run_schedule` in C's engine and, after each
    rock, renders the camera-facing wall into the DESIGN layout with its label image
    (:class:`FolderWriter`) and checkpoints the run, so a killed run resumes after its last
    photograph. truth.csv holds per photograph the label image's I_s and the near-wall (label
    pixels) and bulk (bead volumes) small-bead fraction of every grid row; verdict.json is
    rockrotate's verdict on the label-image series with that mixed level (``mixed_level``)
    and how the fill settled (``fill``).

    Returns the verdict dictionary.
    """
    from rockrotate.classify import classify_series
    from rockrotate.config import VerdictRules
    from rockrotate.io.write import write_json

    from .config import Material, Tube
    from .engine import Simulation
    from .protocol import FACING_WALL_UNTURNED, TRIALS, ScheduleGravity, run_schedule
    from .render import Camera, render
    from .units import CM

    camera = camera or Camera(jpeg_quality=92, noise_sigma=2.0, seed=spec.seed)
    out = Path(out)
    tube = Tube(length=spec.length_cm * CM, side=spec.height_cm * CM)
    bead = Material(restitution=tube_config.restitution,
                    youngs_modulus=tube_config.youngs_modulus)
    toml = dem_twin_toml(spec, "tube_rung", tube_config, bead, tube, camera)
    finished = finished_verdict(out, toml)
    if finished is not None:
        return finished
    scene = _tube_scene(spec, tube, [bead, bead], tube_config.fill, spec.seed)
    writer = FolderWriter(out, spec)
    checkpoints = out / "checkpoints"
    fill_state, fill_record = _settled_fill(scene, spec, tube_config, checkpoints)
    filled = Simulation.load_checkpoint(fill_state,
                                        gravity=ScheduleGravity(spec.protocol().gravity))
    mobile = ~filled.frozen
    mixed_level = writer.add_fill(render(
        filled.positions[mobile], filled.radii[mobile], filled.species[mobile],
        length=tube.length, side=tube.side, facing_wall=FACING_WALL_UNTURNED, camera=camera,
        seed=camera.seed * 100003 - 1))
    del filled
    extra: dict[tuple, dict] = {}
    for trial in TRIALS:
        protocol = spec.protocol(trial)
        phases = protocol.schedule()
        gravity = ScheduleGravity(protocol.gravity)
        done = sorted(checkpoints.glob(f"{trial}_phase*.npz"))
        if done:
            sim = Simulation.load_checkpoint(done[-1], gravity=gravity)
            first = int(done[-1].stem.rsplit("phase", 1)[1]) + 1
        else:
            sim = Simulation.load_checkpoint(fill_state, gravity=gravity)
            first = 0
        mass = float(np.sum(sim.state.mass[sim.state.inv_mass > 0]))
        for index in range(first, len(phases)):
            phase = phases[index]
            run_schedule(sim, protocol, gravity, dt=sim.integration.dt, total_mass=mass,
                         check_interval=tube_config.check_interval, phases=[phase])
            if phase.side is None:
                continue
            mobile = ~sim.frozen
            positions, radii, species = sim.positions[mobile], sim.radii[mobile], \
                sim.species[mobile]
            photo = render(positions, radii, species, length=tube.length, side=tube.side,
                           facing_wall=phase.facing_wall, camera=camera, tilt=phase.tilt_end,
                           seed=camera.seed * 100003 + 2 * index + (trial == "control"))
            wall, bulk = _profiles(photo.labels, positions, radii, species, side=tube.side,
                                   facing_wall=phase.facing_wall, rows=writer.grid[0])
            extra[(trial, phase.side, phase.step)] = {
                **{f"wall_c_r{i}": v for i, v in enumerate(wall)},
                **{f"bulk_c_r{i}": v for i, v in enumerate(bulk)}, "rock": phase.rock}
            writer.add(trial, phase.side, phase.step, photo)
            write_json(checkpoints / f"{trial}_phase{index:03d}.json",
                       extra[(trial, phase.side, phase.step)])
            sim.save_checkpoint(checkpoints / f"{trial}_phase{index:03d}.npz")
            if progress is not None:
                progress(1)
    table = _truth_from_disk(writer, spec, checkpoints)
    verdict = {**classify_series(table, rules=VerdictRules(mixed_level=mixed_level)).to_dict(),
               "experiment": spec.experiment_metadata(), "mixed_level": mixed_level,
               "fill": fill_record,
               "source": "label images of the rendered photographs (tube rung, "
                         f"{tube_bed(tube_config)})"}
    return write_finished(out, spec, table, verdict, toml)


def _settled_fill(scene, spec: ExperimentSpec, tube_config: TubeConfig, checkpoints: Path):
    """The fill settled in the level, unturned tube: (checkpoint path, settle record).

    ``scene``'s packing (or, with :attr:`TubeConfig.depth`, the poured fill of
    :func:`_poured_fill`) falls under gravity -z until the protocol's kinetic-energy criterion
    holds (or its time cap ends the settle: ``settled`` False), as
    :func:`twin.protocol.run_schedule` settles a rock. The state goes to
    ``checkpoints/fill.npz`` and the record (``settled``, ``time`` [s] of settling,
    ``kinetic_energy_per_mass`` [J kg^-1], ``pours``, ``beads``) to ``checkpoints/fill.json``;
    both are reused when present, so every trial, and every resumed run, starts from the same
    settled fill.
    """
    import json

    from rockrotate.io.write import write_json

    state, record_path = checkpoints / "fill.npz", checkpoints / "fill.json"
    if state.is_file() and record_path.is_file():
        return state, json.loads(record_path.read_text(encoding="utf-8"))
    if tube_config.depth is None:
        sim, run = _settle_level(scene, scene.positions, scene.radii, scene.species, spec,
                                 tube_config)
        runs = [run]
    else:
        sim, runs = _poured_fill(scene, spec, tube_config)
    record = {"settled": runs[-1].settled, "time": sum(r.end - r.start for r in runs),
              "kinetic_energy_per_mass": runs[-1].kinetic_energy_per_mass,
              "pours": len(runs), "beads": int(sim.n)}
    sim.save_checkpoint(state)
    write_json(record_path, record)
    return state, record


def _settle_level(scene, positions, radii, species, spec: ExperimentSpec,
                  tube_config: TubeConfig):
    """The engine on these beads in ``scene``'s tube, run in the level, unturned tube until
    the protocol's settle criterion holds: (Simulation, :class:`twin.protocol.PhaseRun`)."""
    from .engine import Simulation
    from .protocol import FACING_WALL_UNTURNED, Phase, ScheduleGravity, run_schedule

    protocol = spec.protocol()
    gravity = ScheduleGravity(protocol.gravity)
    sim = Simulation(positions, radii, materials=scene.materials, box=scene.box,
                     species=species,
                     integration=replace(scene.integration, threads=tube_config.threads),
                     gravity=gravity)
    level = Phase(kind="fill", rock=0, tilt_start=0.0, tilt_end=0.0, turn_start=0.0,
                  turn_end=0.0, duration=0.0, settle=True, side=None, step=None,
                  facing_wall=FACING_WALL_UNTURNED)
    mass = float(np.sum(sim.state.mass[sim.state.inv_mass > 0]))
    (run,) = run_schedule(sim, protocol, gravity, dt=sim.integration.dt, total_mass=mass,
                          check_interval=tube_config.check_interval, phases=[level])
    return sim, run


def _poured_fill(scene, spec: ExperimentSpec, tube_config: TubeConfig):
    """Pour the fill of :attr:`TubeConfig.depth` into the level tube: (Simulation, settles).

    The bead counts are those whose solid volume fills ``depth`` of the tube side at
    :data:`BED_SOLID_FRACTION` at the spec's concentration
    (:func:`twin.periodic.bead_counts`). Each pour places as many of the beads still to pour
    as fit, in the same proportion of both species (so every pour is the 1:1 mixture), by
    random sequential addition in the tube around the beads already settled
    (:func:`_pour_beads`), and settles them (:func:`_settle_level`). Seeded by the spec.
    Raises SimulationError if :data:`MAX_POURS` pours do not take them all.
    """
    from .periodic import bead_counts
    from .units import MM

    box = scene.box
    lo, hi = np.array(box.lo, float), np.array(box.hi, float)
    volume = BED_SOLID_FRACTION * tube_config.depth * np.prod(hi - lo)
    counts = np.array(bead_counts(small_diameter=spec.small_mm * MM,
                                  large_diameter=spec.large_mm * MM,
                                  concentration=spec.concentration, volume=volume))
    radii_of = np.array([0.5 * spec.small_mm * MM, 0.5 * spec.large_mm * MM])
    rng = np.random.default_rng(spec.seed)
    positions, species = np.zeros((0, 3)), np.zeros(0, np.int64)
    left, runs = counts.copy(), []
    while left.sum() > 0:
        if len(runs) == MAX_POURS:
            raise SimulationError(
                f"tube_rung.depth = {tube_config.depth:g}: {int(left.sum())} beads of "
                f"{int(counts.sum())} still to pour after {MAX_POURS} pours; lower depth")
        x, s = _pour_beads(positions, radii_of[species], left, radii_of, lo, hi, rng)
        positions, species = np.concatenate([positions, x]), np.concatenate([species, s])
        left -= np.bincount(s, minlength=2)
        sim, run = _settle_level(scene, positions, radii_of[species], species, spec,
                                 tube_config)
        runs.append(run)
        positions, species = sim.positions, sim.species
    return sim, runs


def _pour_beads(bed, bed_radii, left, radii_of, lo, hi, rng, attempts_per_bead: int = 40):
    """One pour: new beads placed at random in the box ``[lo, hi]`` around the settled
    ``bed`` (centres [m], radii [m]), none overlapping the bed, each other or the walls.

    Random sequential addition (large beads tried first, :data:`MIN_POUR_TRIES` tries of each
    species at least); of the beads that fit, the same fraction of each species' ``left``
    count is kept, rounded up. Returns (centres (K, 3) [m], species
    (K,) int64), species 0 small, 1 large.
    """
    # At least MIN_POUR_TRIES tries of each species still to pour: the last few large beads
    # fit only in the rare pockets of a deep bed's surface.
    tries = np.where(left > 0, np.maximum(attempts_per_bead * left, MIN_POUR_TRIES), 0)
    species = np.repeat(np.array([1, 0]), [tries[1], tries[0]])
    centres = lo + rng.random((species.size, 3)) * (hi - lo)
    # The bed's beads, shrunk by their contact overlaps, are accepted first; the new beads,
    # grown by the largest such shrink, clear them (and each other) at their full radii.
    margin = _CONTACT_OVERLAP * radii_of.max()
    all_centres = np.concatenate([bed, centres])
    all_radii = np.concatenate([(1.0 - _CONTACT_OVERLAP) * bed_radii,
                                radii_of[species] + margin])
    cell = 2.0 * float(all_radii.max())
    grid = np.maximum(1, np.floor((hi - lo) / cell)).astype(np.int64)
    cell = float(np.max((hi - lo) / grid))
    capacity = int(math.ceil(1.5 * (cell / all_radii.min()) ** 3)) + 4
    heads = np.full((int(np.prod(grid)), capacity), -1, dtype=np.int64)
    accepted = np.zeros(all_radii.size, dtype=bool)
    if _rsa(all_centres, all_radii, lo, hi, cell, grid, capacity, heads, accepted) < 0:
        raise SimulationError("tube pour: a cell overflowed; this is a bug")
    if not accepted[:len(bed)].all():
        raise SimulationError(f"tube pour: the settled bed overlaps itself or a wall by more "
                              f"than {_CONTACT_OVERLAP:g} of a radius; raise youngs_modulus "
                              "or lower depth")
    new = accepted[len(bed):]
    fits = np.array([np.count_nonzero(new & (species == k)) for k in (0, 1)])
    fraction = min(1.0, float(np.min(fits[left > 0] / left[left > 0])))
    # Rounded up: each species that fits gives at least one bead, so the few large beads
    # are not the last left over, to be poured into a gap above a deep bed they cannot fit.
    keep = np.ceil(fraction * left - 1e-9).astype(np.int64)
    if keep.sum() == 0:
        keep = np.minimum(fits, left)
    chosen = np.concatenate([np.flatnonzero(new & (species == k))[:keep[k]] for k in (0, 1)])
    chosen = rng.permutation(chosen)  # no large-first order in the engine's input
    return centres[chosen], species[chosen].astype(np.int64)


def _truth_from_disk(writer: FolderWriter, spec: ExperimentSpec,
                     checkpoints: Path) -> pd.DataFrame:
    """truth.csv rows from the label images and profile records on disk (resume-safe)."""
    import json

    import cv2
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import fraction_a, intensity_of_segregation

    from .protocol import TRIALS

    rows = []
    for trial in TRIALS:
        for index, phase in enumerate(spec.protocol(trial).schedule()):
            if phase.side is None:
                continue
            labels = cv2.imread(str(writer.label_path(trial, phase.side, phase.step)),
                                cv2.IMREAD_UNCHANGED)
            counts = cell_counts(labels, writer.grid)
            record = json.loads((checkpoints / f"{trial}_phase{index:03d}.json").read_text())
            rows.append(dict(trial=trial, side=phase.side, step=phase.step,
                             intensity_of_segregation=intensity_of_segregation(*counts),
                             fraction_a=fraction_a(*counts), **record))
    return pd.DataFrame.from_records(rows)
