"""Rung 1 of the twin: Eq. 7 across the flowing layer, 1-D in depth, one leg per rock.

Model
-----
Depth ``y`` runs from the free surface (``y = 0``) to the floor (``y = H``); ``c(y, t)`` is the
mass (= volume, equal densities) fraction of the small beads. Along a leg the layer flows with a
linear velocity profile, shear rate ``gamma_dot = 2 U / H``, for ``t_f = L / U`` (paper Sec. VII),
and ``c`` obeys Eq. 7 without the streamwise terms::

    dc/dt = d/dy (D dc/dy - J_s),    J_s = [K_T + (1 - c) K_S] (1 - d_bar) c (1 - c)   (Eq. 6)

with ``D = 0.01 R_1^2 gamma_dot`` (Savage), ``K_T = beta D / R_1`` and ``K_S = alpha D / R_1``
(Sec. III), zero flux through the free surface and the floor. ``J_s > 0`` carries small beads
down. In units of ``H`` and ``t_f`` the mean speed ``U`` cancels (as in Eq. 16)::

    dc/dt = d/dy (b dc/dy - a j(c)),   j = c (1 - c) (beta + alpha (1 - c)),
    a = 2 k (R_1 / H) (L / H) (1 - d_bar),   b = 2 k (R_1 / H)^2 (L / H),   k = 0.01.

``a`` is how far (in layer heights) a small bead in large ones sinks in one leg per unit of
``beta + alpha``; ``b`` is the diffusion number of a leg. The ratio ``a / b = (H / R_1)(1 - d_bar)``
is the layer's segregation Peclet number per unit of ``beta + alpha``.

rock_rotate inverts the profile (``y -> H - y``) between legs; control does not. The layer starts
uniform at the input concentration. The photograph after each leg sees the profile with the free
surface at the top of the image, so image row ``r`` (of ``rows_px``) covers depth
``[r, r + 1) H / rows_px``; cells are :func:`rockrotate.grid.cell_edges` of the default 4x20 grid
and I_s is :func:`rockrotate.mixing.intensity_of_segregation` of per-cell bead-pixel counts, the
same definition as for photographs. The profile is uniform along the tube, so near-wall and bulk
concentrations coincide at this rung.

Numerics: finite volumes, MUSCL (van Leer) with a monotone two-point segregation flux, central
diffusion, SSP-RK2 sub-stepped inside the monotone bound: mass conserved to round-off, c kept in
[0, 1], no oscillation at any Peclet number (see the kernel docstrings and the tests).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from numba import njit, prange

from .errors import SimulationError
from .errors import check as _check
from .kernels._jit import JIT, JIT_PARALLEL
from .protocol import TRIALS, Protocol, photographs

SAVAGE_DIFFUSION_FACTOR = 0.01  # D = k R_1^2 gamma_dot (paper Eq. 11, Savage 1993) [-]


@dataclass(frozen=True, slots=True, kw_only=True)
class ContinuumConfig:
    """Parameters of the continuum rung.

    Attributes
    ----------
    beta : float
        ``K_T R_1 / D`` [-] (paper's experimental fit 0.2).
    alpha : float
        ``K_S R_1 / D`` [-] (paper's experimental fit 4).
    diffusion_factor : float
        k in ``D = k R_1^2 gamma_dot`` [-] (Savage: 0.01).
    cells : int
        Finite volumes across the layer. 48 puts the Table I I_s series within 8e-4 of a
        288-cell solution (second-order convergence; far below the 0.02 of an image).
    cfl : float
        Fraction of the monotone time-step bound used by each Heun step, in (0, 0.5].
    px_per_mm : float
        Nominal camera scale [px/mm] that sets the pixel rows and columns the 4x20 (or ``grid``)
        cells are cut from, so cells match those of a photograph of the same tube.
    grid : tuple of int
        (rows, cols) of the cell grid, rows across the flow height.
    """

    beta: float = 0.2
    alpha: float = 4.0
    diffusion_factor: float = SAVAGE_DIFFUSION_FACTOR
    cells: int = 48
    cfl: float = 0.45
    px_per_mm: float = 5.0
    grid: tuple[int, int] = (4, 20)

    def __post_init__(self):
        _check("beta", self.beta, self.beta >= 0.0 and math.isfinite(self.beta), ">= 0")
        _check("alpha", self.alpha, self.alpha >= 0.0 and math.isfinite(self.alpha), ">= 0")
        _check("diffusion_factor", self.diffusion_factor,
               self.diffusion_factor > 0.0 and math.isfinite(self.diffusion_factor), "> 0")
        _check("cells", self.cells, isinstance(self.cells, int) and self.cells >= 4,
               "an integer >= 4")
        _check("cfl", self.cfl, 0.0 < self.cfl <= 0.5, "in (0, 0.5]")
        _check("px_per_mm", self.px_per_mm, self.px_per_mm > 0.0, "> 0")
        _check("grid", self.grid, len(self.grid) == 2 and min(self.grid) >= 1,
               "(rows, cols) with both >= 1")


# ---------------------------------------------------------------------------------------------
# Equations (SI)


def segregation_flux(c, *, size_ratio, k_t, k_s):
    """Segregation flux of the small beads, Eq. 6 [m s^-1], downward positive.

    ``J_s = [K_T + (1 - c) K_S] (1 - d_bar) c (1 - c)`` with c [-], size_ratio d_bar [-],
    k_t = K_T and k_s = K_S [m s^-1].
    """
    c = np.asarray(c, dtype=float)
    return (k_t + (1.0 - c) * k_s) * (1.0 - size_ratio) * c * (1.0 - c)


def diffusivity(small_radius, shear_rate, *, factor=SAVAGE_DIFFUSION_FACTOR):
    """Collisional diffusivity ``D = k R_1^2 gamma_dot`` [m^2 s^-1] (Sec. III, Savage)."""
    return factor * np.asarray(small_radius, float) ** 2 * np.asarray(shear_rate, float)


def layer_numbers(small_diameter, large_diameter, length, height, *,
                  factor=SAVAGE_DIFFUSION_FACTOR):
    """Dimensionless segregation and diffusion numbers (a, b) of one leg.

    Parameters
    ----------
    small_diameter, large_diameter : float or ndarray
        d_1, d_2 [m].
    length : float or ndarray
        Tube length L = leg length [m].
    height : float or ndarray
        Flow height H [m].
    factor : float, optional
        k in ``D = k R_1^2 gamma_dot`` [-].

    Returns
    -------
    a, b : ndarray
        ``a = 2 k (R_1/H)(L/H)(1 - d_bar)``, ``b = 2 k (R_1/H)^2 (L/H)`` [-] (module notes).
    """
    d1 = np.asarray(small_diameter, float)
    d2 = np.asarray(large_diameter, float)
    r1_h = 0.5 * d1 / np.asarray(height, float)
    l_h = np.asarray(length, float) / np.asarray(height, float)
    return 2.0 * factor * r1_h * l_h * (1.0 - d1 / d2), 2.0 * factor * r1_h ** 2 * l_h


# ---------------------------------------------------------------------------------------------
# Kernels (dimensionless: y in layer heights from the free surface, t in legs)


@njit(**JIT)
def van_leer(left, right):
    """Van Leer limited slope from the backward and forward differences; 0 at an extremum."""
    if left * right <= 0.0:
        return 0.0
    return 2.0 * left * right / (left + right)


@njit(**JIT)
def face_flux(c_left, c_right, beta, alpha):
    """Monotone two-point segregation flux ``cL (1 - cR)(beta + alpha (1 - cR))`` [-].

    Small beads from the face's upper side sink into the large-bead fraction of its lower side,
    whose concentration sets their speed. Consistent (``J(c, c) = j(c)``), nondecreasing in
    ``cL`` and nonincreasing in ``cR`` on [0, 1]; zero when ``cL = 0`` or ``cR = 1``.
    """
    free = 1.0 - c_right
    return c_left * free * (beta + alpha * free)


@njit(**JIT)
def rate(c, a, b, beta, alpha, slopes, out):
    """dc/dt of every cell into ``out`` (N,), zero flux at both walls; returns 0.

    c: (N,) float64 cell averages; a, b: segregation and diffusion numbers;
    slopes: (N,) float64 work space (limited slopes, 0 in the two wall cells).
    """
    n = c.shape[0]
    h = 1.0 / n
    slopes[0] = 0.0
    slopes[n - 1] = 0.0
    for i in range(1, n - 1):
        slopes[i] = van_leer(c[i] - c[i - 1], c[i + 1] - c[i])
    for i in range(n):
        out[i] = 0.0
    for i in range(n - 1):
        c_left = c[i] + 0.5 * slopes[i]
        c_right = c[i + 1] - 0.5 * slopes[i + 1]
        flux = (a * face_flux(c_left, c_right, beta, alpha) - b * (c[i + 1] - c[i]) / h) / h
        out[i] -= flux
        out[i + 1] += flux
    return 0


@njit(**JIT)
def stable_steps(n, a, b, beta, alpha, cfl):
    """Heun sub-steps per unit time inside the monotone bound.

    Forward Euler with the two-point flux is monotone while
    ``dt (a (2 beta + 3 alpha) / h + 2 b / h^2) <= 1`` (sum of the flux's partial-derivative
    bounds plus the diffusion bound, h = 1/n); ``cfl <= 0.5`` covers the MUSCL reconstruction.
    """
    h = 1.0 / n
    speed = a * (2.0 * beta + 3.0 * alpha) / h + 2.0 * b / (h * h)
    return max(1, int(math.ceil(speed / cfl)))


@njit(**JIT)
def advance(c, a, b, beta, alpha, t_end, steps, work):
    """Advance ``c`` (N,) in place by ``t_end`` in ``steps`` equal Heun (SSP-RK2) steps.

    work: (4, N) float64 scratch. Returns 0, or 1 if a value became non-finite.
    """
    n = c.shape[0]
    dt = t_end / steps
    stage, k1, k2, slopes = work[0], work[1], work[2], work[3]
    for _ in range(steps):
        rate(c, a, b, beta, alpha, slopes, k1)
        for i in range(n):
            stage[i] = c[i] + dt * k1[i]
        rate(stage, a, b, beta, alpha, slopes, k2)
        for i in range(n):
            c[i] = 0.5 * (c[i] + stage[i] + dt * k2[i])
    for i in range(n):
        if not math.isfinite(c[i]):
            return 1
    return 0


@njit(**JIT)
def run_case(c, a, b, beta, alpha, invert, cfl, profiles):
    """Run ``profiles.shape[0]`` legs of one case from ``c`` (N,), modified in place.

    After every leg but the last the profile is inverted (y -> 1 - y) if ``invert``.
    profiles: (legs, N) float64 output, the profile at the end of each leg.
    Returns 0, or 1 if a value became non-finite.
    """
    n = c.shape[0]
    work = np.empty((4, n))
    steps = stable_steps(n, a, b, beta, alpha, cfl)
    for leg in range(profiles.shape[0]):
        if advance(c, a, b, beta, alpha, 1.0, steps, work):
            return 1
        for i in range(n):
            profiles[leg, i] = c[i]
        if invert and leg + 1 < profiles.shape[0]:
            for i in range(n // 2):
                tmp = c[i]
                c[i] = c[n - 1 - i]
                c[n - 1 - i] = tmp
    return 0


@njit(**JIT_PARALLEL)
def run_cases(initial, a, b, beta, alpha, invert, cfl, profiles, status):
    """Run every case, in parallel over cases (each thread writes only its own case).

    initial: (M, N) float64; a, b, beta, alpha: (M,) float64; invert: (M,) bool;
    profiles: (M, legs, N) float64 output; status: (M,) int64 output (0, or 1 non-finite).
    Returns the number of failed cases.
    """
    for m in prange(initial.shape[0]):
        c = initial[m].copy()
        status[m] = run_case(c, a[m], b[m], beta[m], alpha[m], invert[m], cfl, profiles[m])
    failed = 0
    for m in range(initial.shape[0]):
        if status[m] != 0:
            failed += 1
    return failed


# ---------------------------------------------------------------------------------------------
# Python layer


def solve_legs(initial, a, b, *, legs, beta, alpha, invert, cfl=0.45):
    """Profiles after each leg for M cases (the validated wrapper around :func:`run_cases`).

    Parameters
    ----------
    initial : ndarray of shape (M, N) or (N,)
        Initial cell averages of c [-], in [0, 1].
    a, b : float or ndarray of shape (M,)
        Segregation and diffusion numbers of a leg [-] (:func:`layer_numbers`).
    legs : int
        Number of legs.
    beta, alpha : float or ndarray of shape (M,)
        Flux constants [-].
    invert : bool or ndarray of shape (M,)
        Invert the profile between legs (rock_rotate).
    cfl : float, optional
        Fraction of the monotone step bound, in (0, 0.5].

    Returns
    -------
    ndarray of shape (M, legs, N) (or (legs, N) for a 1-D ``initial``)
    """
    initial = np.asarray(initial, dtype=np.float64)
    single = initial.ndim == 1
    initial = np.ascontiguousarray(np.atleast_2d(initial))
    m, n = initial.shape
    _check("initial", initial.shape, n >= 4, "at least 4 cells")
    _check("initial", "out of range", np.all((initial >= 0) & (initial <= 1)), "in [0, 1]")
    _check("legs", legs, isinstance(legs, (int, np.integer)) and legs >= 1, "an integer >= 1")
    _check("cfl", cfl, 0.0 < cfl <= 0.5, "in (0, 0.5]")
    args = [np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (m,)))
            for v in (a, b, beta, alpha)]
    for name, v in zip(("a", "b", "beta", "alpha"), args):
        _check(name, v.tolist(), np.all(np.isfinite(v)) and np.all(v >= 0), "finite and >= 0")
    flip = np.ascontiguousarray(np.broadcast_to(np.asarray(invert, bool), (m,)))
    profiles = np.empty((m, int(legs), n))
    status = np.zeros(m, dtype=np.int64)
    if run_cases(initial, *args, flip, float(cfl), profiles, status):
        bad = int(np.flatnonzero(status)[0])
        raise SimulationError(f"continuum case {bad} became non-finite (a={args[0][bad]!r}, "
                              f"b={args[1][bad]!r})")
    return profiles[0] if single else profiles


def cell_concentrations(profiles, *, rows_px: int, rows: int):
    """Mean c over the pixel rows of each grid row, for profiles (..., N) [-] -> (..., rows).

    Rows are :func:`rockrotate.grid.cell_edges` ``(rows_px, rows)``; pixel row r covers depth
    ``[r, r + 1) / rows_px`` (layer heights); the piecewise-constant profile is integrated
    exactly over each row band.
    """
    from rockrotate.grid import cell_edges

    profiles = np.asarray(profiles, float)
    n = profiles.shape[-1]
    depth = cell_edges(rows_px, rows) / rows_px
    # Integral of c from the surface to each band edge: whole cells plus a part of one.
    position = depth * n
    whole = np.minimum(np.floor(position).astype(np.int64), n - 1)
    part = position - whole
    cumulative = np.concatenate([np.zeros(profiles.shape[:-1] + (1,)),
                                 np.cumsum(profiles, axis=-1)], axis=-1)
    at_edges = (cumulative[..., whole] + part * profiles[..., whole]) / n
    return np.diff(at_edges, axis=-1) / np.diff(depth)


def cell_counts_from_profile(profiles, *, rows_px: int, cols_px: int, grid=(4, 20)):
    """Bead-pixel counts (A, B) per cell of photographs of layers with depth profiles c [px].

    profiles: (..., N). Every pixel of the tube interior counts as a bead pixel, split between A
    and B by its row band's mean c (the profile is uniform along the tube); cells are
    :func:`rockrotate.grid.cell_edges` of the (rows_px, cols_px) interior. Returns two
    (..., rows, cols) float arrays for :func:`rockrotate.mixing.intensity_of_segregation`.
    """
    from rockrotate.grid import cell_edges

    rows, cols = grid
    c_rows = cell_concentrations(profiles, rows_px=rows_px, rows=rows)[..., :, None]
    area = np.outer(np.diff(cell_edges(rows_px, rows)), np.diff(cell_edges(cols_px, cols)))
    return c_rows * area, (1.0 - c_rows) * area


@dataclass(frozen=True, slots=True, kw_only=True)
class ContinuumCase:
    """One tube and mixture, SI units.

    Attributes
    ----------
    small_diameter, large_diameter : float
        d_1 < d_2 [m].
    length : float
        Tube length L [m] (one leg).
    height : float
        Flow height H [m].
    concentration : float
        Input fraction of small beads c_0 [-], in (0, 1).
    """

    small_diameter: float
    large_diameter: float
    length: float
    height: float
    concentration: float = 0.5

    def __post_init__(self):
        _check("small_diameter", self.small_diameter, self.small_diameter > 0, "> 0 m")
        _check("large_diameter", self.large_diameter,
               self.large_diameter > self.small_diameter, "> small_diameter")
        _check("length", self.length, self.length > 0, "> 0 m")
        _check("height", self.height, self.height > self.small_diameter, "> small_diameter")
        _check("concentration", self.concentration, 0.0 < self.concentration < 1.0, "in (0, 1)")

    @property
    def size_ratio(self) -> float:
        """d_bar = d_1 / d_2 [-]."""
        return self.small_diameter / self.large_diameter


def simulate(cases, *, rocks: int = 12, config: ContinuumConfig = ContinuumConfig()):
    """Both trials of every case: profiles after each rock and the I_s of each photograph.

    Parameters
    ----------
    cases : sequence of ContinuumCase
    rocks : int, optional
        Rocks (legs, photographs) per trial.
    config : ContinuumConfig, optional

    Returns
    -------
    profiles : ndarray of shape (M, 2, rocks, N)
        c after each rock [-], trials in :data:`twin.protocol.TRIALS` order, depth from the free
        surface.
    intensity : ndarray of shape (M, 2, rocks)
        I_s of the photograph after each rock [-].
    """
    cases = list(cases)
    _check("cases", len(cases), len(cases) >= 1, "at least one case")
    small = np.array([c.small_diameter for c in cases])
    large = np.array([c.large_diameter for c in cases])
    length = np.array([c.length for c in cases])
    height = np.array([c.height for c in cases])
    c0 = np.array([c.concentration for c in cases])
    a, b = layer_numbers(small, large, length, height, factor=config.diffusion_factor)
    n_trials = len(TRIALS)
    initial = np.repeat(c0, n_trials)[:, None] * np.ones(config.cells)
    invert = np.tile([t == "rock_rotate" for t in TRIALS], len(cases))
    profiles = solve_legs(initial, np.repeat(a, n_trials), np.repeat(b, n_trials), legs=rocks,
                          beta=config.beta, alpha=config.alpha, invert=invert, cfl=config.cfl)
    profiles = profiles.reshape(len(cases), n_trials, rocks, config.cells)
    intensity = np.empty(profiles.shape[:-1])
    for m, case in enumerate(cases):
        intensity[m] = photograph_intensity(profiles[m], case, config)
    return profiles, intensity


def _pixels(case: ContinuumCase, config: ContinuumConfig) -> tuple[int, int]:
    """Nominal photograph size (rows, cols) [px] of the tube interior at ``config.px_per_mm``."""
    rows_px = max(int(round(case.height * 1e3 * config.px_per_mm)), config.grid[0])
    cols_px = max(int(round(case.length * 1e3 * config.px_per_mm)), config.grid[1])
    return rows_px, cols_px


def photograph_intensity(profiles, case: ContinuumCase,
                         config: ContinuumConfig = ContinuumConfig()):
    """I_s [-] of the photograph of each profile (..., N) of one case -> (...).

    The photograph's per-cell bead-pixel counts are those of :func:`cell_counts_from_profile`:
    every pixel is a bead pixel, so every cell's total is its pixel area, the same for every
    profile. The useful cells are therefore chosen once, by
    :func:`rockrotate.mixing.useful_cells` on those areas, and Eq. 13 is evaluated for all
    profiles at once: ``C_i`` is the cell's row-band mean c and ``C_avg`` the area-weighted mean
    over the whole grid (:func:`rockrotate.mixing.fraction_a`), exactly as
    :func:`rockrotate.mixing.intensity_of_segregation` computes it per photograph.
    """
    from rockrotate.grid import cell_edges
    from rockrotate.mixing import useful_cells

    profiles = np.asarray(profiles, float)
    rows_px, cols_px = _pixels(case, config)
    rows, cols = config.grid
    area = np.outer(np.diff(cell_edges(rows_px, rows)), np.diff(cell_edges(cols_px, cols)))
    useful = useful_cells(area, np.zeros_like(area))
    n = int(useful.sum())
    _check("grid", config.grid, n >= 2, "at least 2 useful cells in the photograph")
    c_rows = cell_concentrations(profiles, rows_px=rows_px, rows=rows)  # (..., rows)
    c_cells = np.broadcast_to(c_rows[..., :, None], c_rows.shape + (cols,))
    c_avg = np.sum(c_cells * area, axis=(-2, -1)) / area.sum()
    deviation = np.where(useful, c_cells - c_avg[..., None, None], 0.0)
    return np.sqrt(np.sum(deviation ** 2, axis=(-2, -1)) / (n - 1))


def series_table(case: ContinuumCase, profiles, intensity, *,
                 config: ContinuumConfig = ContinuumConfig()) -> pd.DataFrame:
    """Tidy per-photograph table of one case: trial, side, step, I_s and row profiles.

    profiles: (2, rocks, N) and intensity: (2, rocks) from :func:`simulate` for this case.
    Columns: trial, side, step, rock, intensity_of_segregation, then ``wall_c_r{i}`` and
    ``bulk_c_r{i}`` (mean small-bead fraction of grid row i near the wall and in the bulk; equal
    at this rung). Steps count each side's photographs from 0 in the order taken.
    """
    rows_px, _ = _pixels(case, config)
    rocks = profiles.shape[1]
    records = []
    for t, trial in enumerate(TRIALS):
        c_rows = cell_concentrations(profiles[t], rows_px=rows_px, rows=config.grid[0])
        for shot in photographs(Protocol(trial=trial, rocks=rocks)):
            k = shot["rock"]
            row = dict(trial=trial, side=shot["side"], step=shot["step"], rock=k,
                       intensity_of_segregation=float(intensity[t, k]))
            for i, value in enumerate(c_rows[k]):
                row[f"wall_c_r{i}"] = float(value)
            for i, value in enumerate(c_rows[k]):
                row[f"bulk_c_r{i}"] = float(value)
            records.append(row)
    return pd.DataFrame.from_records(records)


def config_dict(config: ContinuumConfig) -> dict:
    """``asdict(config)`` with tuples as lists (for TOML/JSON metadata)."""
    out = asdict(config)
    out["grid"] = list(out["grid"])
    return out
