"""Counting-sort cell list, half Verlet list with skin, history attachment, cell-order re-sort.

The cell edge is at least the largest diameter plus the skin, so all candidate pairs lie
in the 27 neighbouring cells. A periodic axis needs at least 3 cells (checked by the
engine) so that no cell is visited twice. The half list holds, for each row i, the j > i
with |x_i - x_j| < R_i + R_j + skin (minimum image), in a fixed order: it depends only on
the positions, never on the thread count.
"""
import math

from numba import njit

from ._jit import JIT
from .contact import JIT_INLINE, OK, OVERFLOW, min_image, twins


@njit(**JIT)
def wrap_positions(positions, lo, box_len, periodic):
    """Map coordinates on periodic axes into [lo, lo + L) in place."""
    for i in range(positions.shape[0]):
        for a in range(3):
            if periodic[a]:
                x = positions[i, a]
                if x < lo[a] or x >= lo[a] + box_len[a]:
                    x -= box_len[a] * math.floor((x - lo[a]) / box_len[a])
                    if x >= lo[a] + box_len[a]:  # round-off at the upper edge
                        x = lo[a]
                    positions[i, a] = x


@njit(**JIT_INLINE)
def _cell_coord(x, lo, inv_cell, nc):
    c = int(math.floor((x - lo) * inv_cell))
    if c < 0:
        return 0
    if c >= nc:
        return nc - 1
    return c


@njit(**JIT)
def bin_beads(positions, lo, inv_cell, ncell, cell_of, cell_count, cell_start, cell_beads):
    """Counting sort of beads into cells (stable: beads of a cell in increasing row order).

    inv_cell (3,) [1/m]; ncell (3,) int64; cell_of (N,); cell_count (C,); cell_start (C+1,);
    cell_beads (N,) — the rows of cell c are cell_beads[cell_start[c]:cell_start[c+1]].
    """
    n = positions.shape[0]
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    for c in range(cell_count.shape[0]):
        cell_count[c] = 0
    for i in range(n):
        cx = _cell_coord(positions[i, 0], lo[0], inv_cell[0], nx)
        cy = _cell_coord(positions[i, 1], lo[1], inv_cell[1], ny)
        cz = _cell_coord(positions[i, 2], lo[2], inv_cell[2], nz)
        c = (cz * ny + cy) * nx + cx
        cell_of[i] = c
        cell_count[c] += 1
    cell_start[0] = 0
    for c in range(cell_count.shape[0]):
        cell_start[c + 1] = cell_start[c] + cell_count[c]
        cell_count[c] = 0
    for i in range(n):
        c = cell_of[i]
        cell_beads[cell_start[c] + cell_count[c]] = i
        cell_count[c] += 1


@njit(**JIT_INLINE)
def _stencil_cell(c, offset, n, periodic):
    """Cell coordinate c + offset along an axis of n cells (wrapped if periodic), or -1."""
    k = c + offset
    if periodic:
        return (k + n) % n
    if k < 0 or k >= n:
        return -1
    return k


@njit(**JIT_INLINE)
def _neighbour_row(i, fill, out, base, cap, positions, radii, inv_mass, cell_of, cell_start,
                   cell_beads, ncell, box_len, periodic, skin):
    """Count the half-list neighbours of row i; with fill, write the first ``cap`` of
    them into out[base:]."""
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    c = cell_of[i]
    cx = c % nx
    cy = (c // nx) % ny
    cz = c // (nx * ny)
    xi, yi, zi = positions[i, 0], positions[i, 1], positions[i, 2]
    ri = radii[i]
    frozen_i = inv_mass[i] == 0.0
    count = 0
    for oz in range(-1, 2):
        kz = _stencil_cell(cz, oz, nz, periodic[2])
        if kz < 0:
            continue
        for oy in range(-1, 2):
            ky = _stencil_cell(cy, oy, ny, periodic[1])
            if ky < 0:
                continue
            for ox in range(-1, 2):
                kx = _stencil_cell(cx, ox, nx, periodic[0])
                if kx < 0:
                    continue
                k = (kz * ny + ky) * nx + kx
                for q in range(cell_start[k], cell_start[k + 1]):
                    j = cell_beads[q]
                    if j <= i or (frozen_i and inv_mass[j] == 0.0):
                        continue
                    dx = min_image(xi - positions[j, 0], box_len[0], periodic[0])
                    dy = min_image(yi - positions[j, 1], box_len[1], periodic[1])
                    dz = min_image(zi - positions[j, 2], box_len[2], periodic[2])
                    cut = ri + radii[j] + skin
                    if dx * dx + dy * dy + dz * dz < cut * cut:
                        if fill and count < cap:
                            out[base + count] = j
                        count += 1
    return count


def _make_neighbours(loop):
    def neighbours(fill, positions, radii, inv_mass, cell_of, cell_start, cell_beads, ncell,
                   box_len, periodic, skin, nbr_start, out):
        """fill False: out[i] = number of half-list neighbours of row i (the counts);
        fill True: write row i's neighbours into out[nbr_start[i]:nbr_start[i+1]] (the
        list). Each row writes only its own entries: race-free."""
        for i in loop(positions.shape[0]):
            count = _neighbour_row(i, fill, out, nbr_start[i] if fill else 0, out.shape[0],
                                   positions, radii, inv_mass, cell_of, cell_start,
                                   cell_beads, ncell, box_len, periodic, skin)
            if not fill:
                out[i] = count
    return neighbours


def _make_gather(loop):
    def gather_neighbours(positions, radii, inv_mass, cell_of, cell_start, cell_beads, ncell,
                          box_len, periodic, skin, scratch, counts):
        """One pass for counts and list: counts[i] = number of half-list neighbours of row
        i, the first cap of them in scratch[i * cap:] (cap = scratch.size // N). A row
        with counts[i] > cap needs :func:`neighbours` (fill) for its list."""
        cap = scratch.shape[0] // positions.shape[0]
        for i in loop(positions.shape[0]):
            counts[i] = _neighbour_row(i, True, scratch, i * cap, cap, positions, radii,
                                       inv_mass, cell_of, cell_start, cell_beads, ncell,
                                       box_len, periodic, skin)
    return gather_neighbours


def _make_compact(loop):
    def compact_neighbours(scratch, nbr_start, nbr_list):
        """Copy the rows gathered by :func:`gather_neighbours` (all within cap) into the
        list: nbr_list[nbr_start[i] + k] = scratch[i * cap + k]."""
        n = nbr_start.shape[0] - 1
        cap = scratch.shape[0] // n
        for i in loop(n):
            for k in range(nbr_start[i + 1] - nbr_start[i]):
                nbr_list[nbr_start[i] + k] = scratch[i * cap + k]
    return compact_neighbours


#: :func:`neighbours`, :func:`gather_neighbours`, :func:`compact_neighbours`: threaded and
#: without threads (the same list: each row is written in one fixed order)
neighbours, neighbours_serial = twins(_make_neighbours)
gather_neighbours, gather_neighbours_serial = twins(_make_gather)
compact_neighbours, compact_neighbours_serial = twins(_make_compact)


@njit(**JIT)
def prefix_sum(counts, nbr_start):
    """nbr_start[0] = 0, nbr_start[i+1] = nbr_start[i] + counts[i]; returns the total."""
    nbr_start[0] = 0
    for i in range(counts.shape[0]):
        nbr_start[i + 1] = nbr_start[i] + counts[i]
    return nbr_start[counts.shape[0]]


@njit(**JIT)
def balance_chunks(nbr_start, nbr_list, chunk_bounds):
    """Split rows into C contiguous chunks of about equal work (list entries + 1 per row).

    chunk_bounds (C, 3) int64: rows [start, stop) of chunk c, and ``touch`` such that the
    chunk's pair forces only land on rows [start, touch) (its rows and their j > i).
    """
    n = nbr_start.shape[0] - 1
    n_chunks = chunk_bounds.shape[0]
    total = nbr_start[n] + n
    i = 0
    for c in range(n_chunks):
        chunk_bounds[c, 0] = i
        if c == n_chunks - 1:
            i = n
        else:
            target = (total * (c + 1)) // n_chunks
            while i < n and nbr_start[i] + i < target:
                i += 1
        chunk_bounds[c, 1] = i
        touch = i
        for e in range(nbr_start[chunk_bounds[c, 0]], nbr_start[i]):
            if nbr_list[e] + 1 > touch:
                touch = nbr_list[e] + 1
        chunk_bounds[c, 2] = touch


@njit(**JIT_INLINE)
def _attach_row(i, nbr_start, nbr_list, partner, shear, nbr_slot):
    for e in range(nbr_start[i], nbr_start[i + 1]):
        nbr_slot[e] = -1
    for k in range(partner.shape[1]):
        j = partner[i, k]
        if j < 0:
            continue
        found = False
        for e in range(nbr_start[i], nbr_start[i + 1]):
            if nbr_list[e] == j:
                nbr_slot[e] = k
                found = True
                break
        if not found:
            partner[i, k] = -1
            shear[i, k, 0] = 0.0
            shear[i, k, 1] = 0.0
            shear[i, k, 2] = 0.0


def _make_attach_history(loop):
    def attach_history(nbr_start, nbr_list, partner, shear, nbr_slot):
        """Point each list entry at its history slot (-1 if none) and free the slots of
        pairs that left the list (they cannot be in contact: the skin is larger than one
        step)."""
        for i in loop(nbr_start.shape[0] - 1):
            _attach_row(i, nbr_start, nbr_list, partner, shear, nbr_slot)
    return attach_history


#: :func:`attach_history` threaded and without threads
attach_history, attach_history_serial = twins(_make_attach_history)


@njit(**JIT)
def _permute_vec(a, perm, scratch):
    for i in range(perm.shape[0]):
        for c in range(a.shape[1]):
            scratch[i, c] = a[perm[i], c]
    for i in range(perm.shape[0]):
        for c in range(a.shape[1]):
            a[i, c] = scratch[i, c]


@njit(**JIT)
def _permute_scalar(a, perm, scratch):
    for i in range(perm.shape[0]):
        scratch[i] = a[perm[i]]
    for i in range(perm.shape[0]):
        a[i] = scratch[i]


@njit(**JIT)
def permute_beads(perm, inverse, vectors, scalars, integers, partner, shear, wall_shear,
                  s_vec, s_scalar, s_int, s_partner, s_shear, s_wall):
    """Reorder every per-bead array so that new row i holds old row perm[i].

    vectors: tuple of (N, 3) float64; scalars: tuple of (N,) float64; integers: tuple of
    (N,) int64; scratch arrays of matching shapes. inverse[old] = new is filled here. Pair
    histories move to the new lower index of each pair (spring negated when the order of
    the pair flips). Returns OK, or OVERFLOW if a history found no free slot.
    """
    n = perm.shape[0]
    k_max = partner.shape[1]
    for i in range(n):
        inverse[perm[i]] = i
    for a in vectors:
        _permute_vec(a, perm, s_vec)
    for a in scalars:
        _permute_scalar(a, perm, s_scalar)
    for a in integers:
        _permute_scalar(a, perm, s_int)
    for i in range(n):
        for w in range(wall_shear.shape[1]):
            for c in range(3):
                s_wall[i, w, c] = wall_shear[perm[i], w, c]
    wall_shear[:, :, :] = s_wall
    s_partner[:, :] = -1
    s_shear[:, :, :] = 0.0
    status = OK
    for old in range(n):
        for k in range(k_max):
            j_old = partner[old, k]
            if j_old < 0:
                continue
            a_new = inverse[old]
            b_new = inverse[j_old]
            sign = 1.0
            if b_new < a_new:
                a_new, b_new = b_new, a_new
                sign = -1.0
            placed = False
            for q in range(k_max):
                if s_partner[a_new, q] < 0:
                    s_partner[a_new, q] = b_new
                    for c in range(3):
                        s_shear[a_new, q, c] = sign * shear[old, k, c]
                    placed = True
                    break
            if not placed:
                status = OVERFLOW
    partner[:, :] = s_partner
    shear[:, :, :] = s_shear
    return status
