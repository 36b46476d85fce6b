"""Bed measurements on plain arrays: heights, packing, contacts and flow profiles.

Every function takes NumPy arrays in SI units (positions ``(N, 3)`` [m], radii ``(N,)`` [m],
velocities [m/s]) and never modifies them. The definitions are the ones of the DEM reference
scene (``/work/shared/bench/README.md``):

* percentiles are nearest-rank over particle centres, ``z_p = sorted(z)[ceil(p N) - 1]``;
* ``H_99 = z_99 + R``;
* ``phi_slab`` is the exact sphere volume inside the slab ``z in [5 d, z_90 - 5 d]`` over the slab
  volume (spherical-cap arithmetic; x and y periodic, so every sphere contributes its whole
  cross-section wherever it sits in x and y);
* the coordination number Z counts sphere-sphere contacts (centre distance < r_i + r_j),
  ``Z = 2 P / N``.

For steady chute flow, :func:`fit_bagnold_exponent` fits ``v(h) = v_slip + v_s (1 - (1 - h/H)^p)``,
the form of Silbert et al. (2001), for which Bagnold rheology gives p = 3/2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SimulationError

__all__ = [
    "percentile_nearest_rank",
    "h99",
    "sphere_volume_between",
    "phi_slab",
    "solid_fraction_profile",
    "contact_pairs",
    "coordination_number",
    "velocity_profile",
    "BagnoldFit",
    "fit_bagnold_exponent",
    "kinetic_energy",
]


def _vector(name, values):
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise SimulationError(f"{name} must be a non-empty 1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise SimulationError(f"{name} must be finite, got {array[~np.isfinite(array)][0]!r}")
    return array


def _positions(positions):
    array = np.asarray(positions, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] == 0:
        raise SimulationError(f"positions must have shape (N, 3), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise SimulationError("positions must be finite, got a NaN or Inf")
    return array


def _radii(radii, n):
    array = np.asarray(radii, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise SimulationError(f"radii must be a scalar or have shape ({n},), got {array.shape}")
    if not np.all(array > 0.0):
        raise SimulationError(f"radii must be > 0 m, got {array[~(array > 0.0)][0]!r}")
    return array


def percentile_nearest_rank(values, fraction):
    """Nearest-rank percentile: ``sorted(values)[ceil(fraction N) - 1]``.

    Parameters
    ----------
    values : array-like of shape (N,)
        Samples (e.g. centre heights [m]).
    fraction : float
        p in (0, 1] (0.99 for the 99th percentile).

    Returns
    -------
    float
        The smallest sample with at least ``fraction`` of all samples at or below it.
    """
    values = _vector("values", values)
    if not 0.0 < fraction <= 1.0:
        raise SimulationError(f"fraction must be in (0, 1], got {fraction!r}")
    # round() keeps 0.99 * 20000 = 19800 from becoming 19801 through binary round-off.
    rank = max(1, math.ceil(round(fraction * values.size, 9)))
    return float(np.partition(values, rank - 1)[rank - 1])


def h99(z, radius):
    """Bed height H_99 = z_99 + R [m].

    Parameters
    ----------
    z : array-like of shape (N,)
        Centre heights above the floor [m].
    radius : float or array-like of shape (N,)
        Sphere radius [m]; with one radius per sphere, that of the sphere at rank ``ceil(0.99 N)``.

    Returns
    -------
    float
        H_99 [m].
    """
    z = _vector("z", z)
    radii = _radii(radius, z.size)
    rank = max(1, math.ceil(round(0.99 * z.size, 9)))
    index = np.argsort(z, kind="stable")[rank - 1]
    return float(z[index] + radii[index])


def _volume_below(plane, centres, radii):
    """Volume [m^3] of each sphere below the height ``plane`` (spherical cap)."""
    t = np.clip(plane - (centres - radii), 0.0, 2.0 * radii)
    return math.pi * t * t * (3.0 * radii - t) / 3.0


def sphere_volume_between(z_low, z_high, centres, radii):
    """Volume of each sphere between the planes ``z_low`` and ``z_high`` [m^3].

    Parameters
    ----------
    z_low, z_high : float
        Slab bounds [m], ``z_low <= z_high``.
    centres : array-like of shape (N,)
        Sphere centre heights [m].
    radii : float or array-like of shape (N,)
        Sphere radii [m].

    Returns
    -------
    ndarray of shape (N,)
        Exact volumes by spherical-cap arithmetic, ``pi t^2 (3R - t) / 3`` for a cap of height t.
    """
    centres = _vector("centres", centres)
    radii = _radii(radii, centres.size)
    if not z_low <= z_high:
        raise SimulationError(f"z_low must be <= z_high, got {z_low!r} > {z_high!r}")
    return _volume_below(z_high, centres, radii) - _volume_below(z_low, centres, radii)


def _area(box):
    box = np.asarray(box, dtype=float)
    if box.ndim != 1 or box.size not in (2, 3) or not np.all(box[:2] > 0.0):
        raise SimulationError(f"box must be the lengths (Lx, Ly[, Lz]) > 0 m, got {box.tolist()!r}")
    return float(box[0] * box[1])


def phi_slab(positions, radii, box, *, floor=0.0, margin_diameters=5.0):
    """Solid fraction of the slab ``z in [floor + 5 d, z_90 - 5 d]`` [-].

    Parameters
    ----------
    positions : array-like of shape (N, 3)
        Sphere centres [m]; x and y are periodic, so they do not enter.
    radii : float or array-like of shape (N,)
        Sphere radii [m]; d is twice their mean.
    box : array-like (Lx, Ly[, Lz])
        Periodic box lengths [m]; only Lx Ly (the slab cross-section) is used.
    floor : float, optional
        Height of the floor [m] (the wall at z = 0 in the reference scene).
    margin_diameters : float, optional
        Distance kept from the floor and from z_90, in mean diameters d.

    Returns
    -------
    float
        Exact sphere volume inside the slab over ``Lx Ly (z_high - z_low)``.
    """
    positions = _positions(positions)
    radii = _radii(radii, positions.shape[0])
    area = _area(box)
    z = positions[:, 2]
    diameter = 2.0 * float(radii.mean())
    z_low = floor + margin_diameters * diameter
    z_high = percentile_nearest_rank(z, 0.90) - margin_diameters * diameter
    if not z_high > z_low:
        raise SimulationError(
            f"bed too shallow for phi_slab: slab [{z_low:.6g}, {z_high:.6g}] m is empty")
    volume = sphere_volume_between(z_low, z_high, z, radii).sum()
    return float(volume / (area * (z_high - z_low)))


def solid_fraction_profile(positions, radii, box, edges):
    """Solid fraction in each horizontal slab between consecutive ``edges`` [-].

    Parameters
    ----------
    positions : array-like of shape (N, 3)
        Sphere centres [m] (x, y periodic).
    radii : float or array-like of shape (N,)
        Sphere radii [m].
    box : array-like (Lx, Ly[, Lz])
        Periodic box lengths [m].
    edges : array-like of shape (B + 1,)
        Increasing slab bounds in z [m].

    Returns
    -------
    ndarray of shape (B,)
        Exact sphere volume in each slab over its volume.
    """
    positions = _positions(positions)
    radii = _radii(radii, positions.shape[0])
    area = _area(box)
    edges = _vector("edges", edges)
    if edges.size < 2 or not np.all(np.diff(edges) > 0.0):
        raise SimulationError(f"edges must be at least 2 increasing heights, got {edges.tolist()!r}")
    z = positions[:, 2]
    below = np.array([_volume_below(edge, z, radii).sum() for edge in edges])
    return np.diff(below) / (area * np.diff(edges))


def _periodic_flags(periodic):
    flags = tuple(bool(flag) for flag in periodic)
    if len(flags) != 3:
        raise SimulationError(f"periodic must have 3 flags (x, y, z), got {periodic!r}")
    return flags


def contact_pairs(positions, radii, box, *, periodic=(True, True, False)):
    """All sphere pairs that overlap (centre distance < r_i + r_j), by a cell list.

    Parameters
    ----------
    positions : array-like of shape (N, 3)
        Sphere centres [m]; periodic coordinates may lie anywhere (they are wrapped).
    radii : float or array-like of shape (N,)
        Sphere radii [m].
    box : array-like (Lx, Ly, Lz)
        Box lengths [m]; used along the periodic axes (origin at 0).
    periodic : tuple of 3 bool, optional
        Which axes are periodic (minimum image).

    Returns
    -------
    ndarray of shape (P, 2), int64
        Pairs ``(i, j)`` with ``i < j``, sorted.
    """
    positions = _positions(positions)
    n = positions.shape[0]
    radii = _radii(radii, n)
    flags = _periodic_flags(periodic)
    box = np.asarray(box, dtype=float)
    if box.shape != (3,) or not np.all(box > 0.0):
        raise SimulationError(f"box must be the lengths (Lx, Ly, Lz) > 0 m, got {box.tolist()!r}")
    cutoff = 2.0 * float(radii.max())
    wrapped = positions.copy()
    n_cells = np.ones(3, dtype=np.int64)
    origin = np.zeros(3)
    cell_size = np.zeros(3)
    for axis in range(3):
        if flags[axis]:
            if box[axis] < 2.0 * cutoff:
                raise SimulationError(f"box[{axis}] = {box[axis]!r} m is shorter than two "
                                      f"contact distances ({2.0 * cutoff!r} m)")
            wrapped[:, axis] = np.mod(wrapped[:, axis], box[axis])
            count = int(box[axis] // cutoff)
            n_cells[axis] = count if count >= 3 else 1
            cell_size[axis] = box[axis] / n_cells[axis]
        else:
            origin[axis] = wrapped[:, axis].min()
            extent = wrapped[:, axis].max() - origin[axis]
            n_cells[axis] = max(1, int(extent // cutoff) + 1)
            cell_size[axis] = cutoff
    index = np.minimum((wrapped - origin) // cell_size, n_cells - 1).astype(np.int64)
    flat = (index[:, 0] * n_cells[1] + index[:, 1]) * n_cells[2] + index[:, 2]
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(n_cells.prod() + 1))
    counts = np.diff(starts)
    offsets = [np.array([-1, 0, 1]) if n_cells[a] >= 3 or (not flags[a] and n_cells[a] > 1)
               else np.array([0]) for a in range(3)]
    found = []
    for dx in offsets[0]:
        for dy in offsets[1]:
            for dz in offsets[2]:
                neighbour = index + np.array([dx, dy, dz])
                valid = np.ones(n, dtype=bool)
                for axis in range(3):
                    if flags[axis]:
                        neighbour[:, axis] %= n_cells[axis]
                    else:
                        valid &= (neighbour[:, axis] >= 0) & (neighbour[:, axis] < n_cells[axis])
                cell = (neighbour[:, 0] * n_cells[1] + neighbour[:, 1]) * n_cells[2] + neighbour[:, 2]
                cell = np.where(valid, cell, 0)
                occupancy = np.where(valid, counts[cell], 0)
                for slot in range(int(occupancy.max(initial=0))):
                    i = np.nonzero(occupancy > slot)[0]
                    j = order[starts[cell[i]] + slot]
                    keep = i < j
                    i, j = i[keep], j[keep]
                    delta = wrapped[i] - wrapped[j]
                    for axis in range(3):
                        if flags[axis]:
                            delta[:, axis] -= box[axis] * np.round(delta[:, axis] / box[axis])
                    touching = np.einsum("ij,ij->i", delta, delta) < (radii[i] + radii[j]) ** 2
                    found.append(np.stack([i[touching], j[touching]], axis=1))
    pairs = np.concatenate(found) if found else np.zeros((0, 2), dtype=np.int64)
    pairs = np.unique(pairs.astype(np.int64), axis=0)  # a cell seen through two offsets counts once
    return pairs.reshape(-1, 2)


def coordination_number(positions, radii, box, *, periodic=(True, True, False), select=None):
    """Mean number of sphere-sphere contacts per sphere, Z [-].

    Parameters
    ----------
    positions, radii, box, periodic
        As for :func:`contact_pairs`.
    select : array-like of bool, shape (N,), optional
        Average only over these spheres (their contacts with any sphere count); default all.

    Returns
    -------
    float
        ``2 P / N`` for all spheres, or the mean contact count of the selected ones.
        Wall contacts are not counted.
    """
    positions = _positions(positions)
    pairs = contact_pairs(positions, radii, box, periodic=periodic)
    counts = np.bincount(pairs.ravel(), minlength=positions.shape[0])
    if select is None:
        return float(counts.mean())
    select = np.asarray(select, dtype=bool)
    if select.shape != (positions.shape[0],) or not select.any():
        raise SimulationError(f"select must be a boolean (N,) array with at least one True, "
                              f"got shape {select.shape}")
    return float(counts[select].mean())


def velocity_profile(heights, velocities, edges):
    """Mean velocity of the spheres whose centres fall in each height bin.

    Parameters
    ----------
    heights : array-like of shape (N,)
        Centre height above the base [m].
    velocities : array-like of shape (N,)
        One velocity component [m/s] (the downhill one for chute flow).
    edges : array-like of shape (B + 1,)
        Increasing bin edges [m]; a centre at an edge goes to the bin above it.

    Returns
    -------
    centres : ndarray of shape (B,)
        Bin mid-heights [m].
    mean : ndarray of shape (B,)
        Mean velocity per bin [m/s]; NaN where a bin is empty (see ``counts``).
    counts : ndarray of shape (B,), int64
        Spheres per bin.
    """
    heights = _vector("heights", heights)
    velocities = _vector("velocities", velocities)
    if velocities.shape != heights.shape:
        raise SimulationError(f"velocities must have shape {heights.shape}, got {velocities.shape}")
    edges = _vector("edges", edges)
    if edges.size < 2 or not np.all(np.diff(edges) > 0.0):
        raise SimulationError(f"edges must be at least 2 increasing heights, got {edges.tolist()!r}")
    which = np.searchsorted(edges, heights, side="right") - 1
    inside = (which >= 0) & (which < edges.size - 1)
    counts = np.bincount(which[inside], minlength=edges.size - 1).astype(np.int64)
    sums = np.bincount(which[inside], weights=velocities[inside], minlength=edges.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return 0.5 * (edges[:-1] + edges[1:]), mean, counts


@dataclass(frozen=True, slots=True)
class BagnoldFit:
    """Least-squares fit of ``v(h) = slip_velocity + surface_velocity (1 - (1 - h/H)^exponent)``.

    Attributes
    ----------
    exponent : float
        p [-] (3/2 for Bagnold rheology).
    surface_velocity : float
        v_s [m/s], the velocity gained from the base to the free surface.
    slip_velocity : float
        v(0) [m/s] (0 unless fitted).
    rms_residual : float
        Root-mean-square misfit [m/s].
    """

    exponent: float
    surface_velocity: float
    slip_velocity: float
    rms_residual: float


def _linear_fit(shape, velocities, with_slip):
    """Best amplitude (and slip) for one shape vector; returns (v_s, v_0, rms)."""
    if with_slip:
        design = np.stack([shape, np.ones_like(shape)], axis=1)
        (amplitude, slip), *_ = np.linalg.lstsq(design, velocities, rcond=None)
    else:
        amplitude, slip = float(shape @ velocities / (shape @ shape)), 0.0
    residual = velocities - (amplitude * shape + slip)
    return float(amplitude), float(slip), float(np.sqrt(np.mean(residual * residual)))


def fit_bagnold_exponent(heights, velocities, flow_height, *, with_slip=False,
                         exponent_range=(0.5, 4.0)):
    """Fit the exponent p of ``v(h) = v_0 + v_s (1 - (1 - h/H)^p)`` to a velocity profile.

    Parameters
    ----------
    heights : array-like of shape (B,)
        Heights above the base [m], in ``[0, flow_height]`` (bin centres of a profile).
    velocities : array-like of shape (B,)
        Mean downhill velocity at those heights [m/s].
    flow_height : float
        H [m], the height of the free surface above the base.
    with_slip : bool, optional
        Also fit a base slip velocity v_0 (otherwise v_0 = 0).
    exponent_range : tuple of 2 float, optional
        Search interval for p [-].

    Returns
    -------
    BagnoldFit
        For fixed p the amplitudes are linear least squares; p minimises the residual
        (grid search, then golden-section refinement to 1e-10).
    """
    heights = _vector("heights", heights)
    velocities = _vector("velocities", velocities)
    if velocities.shape != heights.shape:
        raise SimulationError(f"velocities must have shape {heights.shape}, got {velocities.shape}")
    if not flow_height > 0.0:
        raise SimulationError(f"flow_height must be > 0 m, got {flow_height!r}")
    if heights.min() < 0.0 or heights.max() > flow_height:
        raise SimulationError(f"heights must lie in [0, flow_height = {flow_height!r}] m, "
                              f"got [{heights.min()!r}, {heights.max()!r}]")
    if heights.size < (3 if with_slip else 2):
        raise SimulationError(f"need at least {3 if with_slip else 2} heights, got {heights.size}")
    low, high = (float(value) for value in exponent_range)
    if not 0.0 < low < high:
        raise SimulationError(f"exponent_range must be 0 < low < high, got {exponent_range!r}")
    depth = 1.0 - heights / flow_height

    def misfit(p):
        return _linear_fit(1.0 - depth ** p, velocities, with_slip)[2]

    grid = np.linspace(low, high, 351)
    best = int(np.argmin([misfit(p) for p in grid]))
    a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = misfit(c), misfit(d)
    while b - a > 1e-10:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = misfit(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = misfit(d)
    exponent = 0.5 * (a + b)
    amplitude, slip, rms = _linear_fit(1.0 - depth ** exponent, velocities, with_slip)
    return BagnoldFit(exponent=float(exponent), surface_velocity=amplitude, slip_velocity=slip,
                      rms_residual=rms)


def kinetic_energy(velocities, masses, *, angular_velocities=None, inertia=None):
    """Total kinetic energy [J]: translational, plus rotational when spins are given.

    Parameters
    ----------
    velocities : array-like of shape (N, 3)
        [m/s].
    masses : float or array-like of shape (N,)
        [kg].
    angular_velocities : array-like of shape (N, 3), optional
        [rad/s].
    inertia : float or array-like of shape (N,), optional
        Moments of inertia [kg m^2]; required with ``angular_velocities``.

    Returns
    -------
    float
        ``sum m v^2 / 2 (+ sum I w^2 / 2)``.
    """
    velocities = np.asarray(velocities, dtype=float)
    masses = np.broadcast_to(np.asarray(masses, dtype=float), velocities.shape[:1])
    energy = 0.5 * float(np.sum(masses * np.einsum("ij,ij->i", velocities, velocities)))
    if angular_velocities is not None:
        if inertia is None:
            raise SimulationError("inertia is required with angular_velocities, got None")
        omega = np.asarray(angular_velocities, dtype=float)
        moments = np.broadcast_to(np.asarray(inertia, dtype=float), omega.shape[:1])
        energy += 0.5 * float(np.sum(moments * np.einsum("ij,ij->i", omega, omega)))
    return energy
