"""Bead packings made without the DEM: random sequential addition, and a layer against a wall.

- :func:`sequential_packing`: random sequential addition of spheres in a box (no overlap); its
  kernel :func:`_rsa` also places the tube rung's pours around a settled bed
  (:mod:`twin.tube_rung`).
- :func:`wall_layer`: a dense, disordered layer of beads touching a side wall, the beads the
  continuum rung photographs and the renderer's tests draw.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .errors import SimulationError
from .errors import check as _check
from .kernels._jit import JIT

__all__ = ["sequential_packing", "wall_layer"]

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


def sequential_packing(lo, hi, radii_choices, probabilities, *, attempts: int, rng,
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
