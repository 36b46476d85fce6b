"""Hertz-Mindlin contact law with tangential history (LIGGGHTS ``hertz tangential history``).

The scalar law follows ``/work/shared/bench/README.md`` (checked there against LIGGGHTS
3.8 ``normal_model_hertz.h``, ``tangential_model_history.h``, ``surface_model_default.h``):

    S_n = 2 Y* sqrt(R* d),  k_n = 4/3 Y* sqrt(R* d),  k_t = S_t = 8 G* sqrt(R* d)
    gamma_{n,t} = -2 sqrt(5/6) beta sqrt(S_{n,t} m*),  beta = ln e / sqrt(ln^2 e + pi^2)
    F_n = k_n d - gamma_n v_n        (not clipped unless ``clip``)
    xi += v_t,rel dt, then projected on the tangent plane;  F_t = -k_t xi
    |F_t| > mu |F_n|: F_t scaled to mu |F_n|, xi = -F_t / k_t; else F_t -= gamma_t v_t,rel
    optional rolling resistance (CDT): torque -mu_r R* |F_n| w_rel / |w_rel|

Kernels take float64/int64 arrays in SI units, never allocate, print or raise; trouble
is reported by status codes the engine turns into messages.
"""
import math

from numba import njit, prange

from ._jit import JIT, JIT_PARALLEL

# helpers called per bead or per pair: inlined, so that no array arguments are
# reference-counted on every call (that costs ~40 ns per array argument)
JIT_INLINE = {**JIT, "inline": "always"}

SQRT_FIVE_SIXTHS = 0.91287092917527685576161630466800355658790782499663875

# status codes (column 0 of a status row; column 1 holds the bead row, column 2 the partner)
OK = 0
OVERFLOW = 1
OVERLAP = 2
COINCIDENT = 3


@njit(**JIT_INLINE)
def hertz_mindlin(delta, nx, ny, nz, vrx, vry, vrz, wrx, wry, wrz, reff, meff,
                  ystar, gstar, beta, mu, clip, dt, shear, row, slot):
    """Force on bead i [N] and the torque direction n x F_t [N] of one contact.

    delta : overlap [m] > 0; (nx, ny, nz) unit normal from j to i; (vrx, vry, vrz) relative
    velocity v_i - v_j [m/s]; (wrx, wry, wrz) = (R_i - d/2) w_i + (R_j - d/2) w_j [m/s]
    (the wall: only the bead term); reff R* [m], meff m* [kg]; ystar Y*, gstar G* [Pa];
    beta [-]; mu [-]; clip: clip F_n at 0; dt [s]. ``shear[row, slot]`` (3,) is the spring
    xi [m], updated in place. Returns (fx, fy, fz, tx, ty, tz, fn) with t = n x F_t, so
    the torque on i is -(R_i - d/2) t and on j -(R_j - d/2) t; fn the normal force [N].
    """
    sqrtval = math.sqrt(reff * delta)
    sn = 2.0 * ystar * sqrtval
    kt = 8.0 * gstar * sqrtval
    kn = 4.0 / 3.0 * ystar * sqrtval
    gamman = -2.0 * SQRT_FIVE_SIXTHS * beta * math.sqrt(sn * meff)
    gammat = -2.0 * SQRT_FIVE_SIXTHS * beta * math.sqrt(kt * meff)
    vn = vrx * nx + vry * ny + vrz * nz
    fn = kn * delta - gamman * vn
    if clip and fn < 0.0:
        fn = 0.0
    vtx = vrx - vn * nx
    vty = vry - vn * ny
    vtz = vrz - vn * nz
    vtrx = vtx - (nz * wry - ny * wrz)
    vtry = vty - (nx * wrz - nz * wrx)
    vtrz = vtz - (ny * wrx - nx * wry)
    s0 = shear[row, slot, 0] + vtrx * dt
    s1 = shear[row, slot, 1] + vtry * dt
    s2 = shear[row, slot, 2] + vtrz * dt
    rsht = s0 * nx + s1 * ny + s2 * nz
    s0 -= rsht * nx
    s1 -= rsht * ny
    s2 -= rsht * nz
    shrmag = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    ftx = -(kt * s0)
    fty = -(kt * s1)
    ftz = -(kt * s2)
    ft_shear = kt * shrmag
    ft_friction = mu * abs(fn)
    if ft_shear > ft_friction:
        if shrmag != 0.0:
            ratio = ft_friction / ft_shear
            ftx *= ratio
            fty *= ratio
            ftz *= ratio
            s0 = -ftx / kt
            s1 = -fty / kt
            s2 = -ftz / kt
        else:
            ftx = 0.0
            fty = 0.0
            ftz = 0.0
    else:
        ftx -= gammat * vtrx
        fty -= gammat * vtry
        ftz -= gammat * vtrz
    shear[row, slot, 0] = s0
    shear[row, slot, 1] = s1
    shear[row, slot, 2] = s2
    tx = ny * ftz - nz * fty
    ty = nz * ftx - nx * ftz
    tz = nx * fty - ny * ftx
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz, tx, ty, tz, fn


@njit(**JIT_INLINE)
def rolling_torque(mu_r, reff, fn, wx, wy, wz):
    """CDT rolling-resistance torque on i [N m] for relative spin w = w_i - w_j [rad/s]."""
    norm = math.sqrt(wx * wx + wy * wy + wz * wz)
    if mu_r == 0.0 or norm == 0.0:
        return 0.0, 0.0, 0.0
    scale = -mu_r * reff * abs(fn) / norm
    return scale * wx, scale * wy, scale * wz


@njit(**JIT_INLINE)
def min_image(d, length, periodic):
    """Minimum-image component of a separation d [m] along an axis of period ``length``
    (the image shift is skipped, bit-identically, when |d| is already below length/2)."""
    if periodic and (d >= 0.5 * length or d < -0.5 * length):
        return d - length * math.floor(d / length + 0.5)
    return d


@njit(**JIT_INLINE)
def _pair_rows(lo, hi, positions, velocities, omegas, radii, mass, inv_mass, species,
               nbr_start, nbr_list, nbr_slot, partner, shear, box_len, periodic,
               ystar, gstar, beta, mu, mu_roll, clip, dt, max_overlap_fraction,
               fbuf, tbuf, status):
    """Pair forces of the rows [lo, hi) of the half list into fbuf/tbuf (N, 3)."""
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    k_max = partner.shape[1]
    for i in range(lo, hi):
        if nbr_start[i] == nbr_start[i + 1]:
            continue  # no candidates: adding +0.0 to the buffer row would change nothing
        xi, yi, zi = positions[i, 0], positions[i, 1], positions[i, 2]
        vix, viy, viz = velocities[i, 0], velocities[i, 1], velocities[i, 2]
        wix, wiy, wiz = omegas[i, 0], omegas[i, 1], omegas[i, 2]
        ri = radii[i]
        si = species[i]
        mi = mass[i]
        frozen_i = inv_mass[i] == 0.0
        fix = fiy = fiz = tix = tiy = tiz = 0.0
        for e in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_list[e]
            dx = min_image(xi - positions[j, 0], lx, px)
            dy = min_image(yi - positions[j, 1], ly, py)
            dz = min_image(zi - positions[j, 2], lz, pz)
            rsq = dx * dx + dy * dy + dz * dz
            rj = radii[j]
            radsum = ri + rj
            slot = nbr_slot[e]
            if rsq >= radsum * radsum:
                if slot >= 0:  # contact opened: free its history
                    partner[i, slot] = -1
                    shear[i, slot, 0] = 0.0
                    shear[i, slot, 1] = 0.0
                    shear[i, slot, 2] = 0.0
                    nbr_slot[e] = -1
                continue
            if rsq == 0.0:
                if status[0] == OK:
                    status[0], status[1], status[2] = COINCIDENT, i, j
                continue
            if slot < 0:  # new contact: take a free slot
                for k in range(k_max):
                    if partner[i, k] < 0:
                        slot = k
                        break
                if slot < 0:
                    if status[0] == OK:
                        status[0], status[1], status[2] = OVERFLOW, i, j
                    continue
                partner[i, slot] = j
                nbr_slot[e] = slot
            r = math.sqrt(rsq)
            rinv = 1.0 / r
            nx, ny, nz = dx * rinv, dy * rinv, dz * rinv
            delta = radsum - r
            if delta > max_overlap_fraction * min(ri, rj) and status[0] == OK:
                status[0], status[1], status[2] = OVERLAP, i, j
            cri = ri - 0.5 * delta
            crj = rj - 0.5 * delta
            wjx, wjy, wjz = omegas[j, 0], omegas[j, 1], omegas[j, 2]
            wrx = cri * wix + crj * wjx
            wry = cri * wiy + crj * wjy
            wrz = cri * wiz + crj * wjz
            vrx = vix - velocities[j, 0]
            vry = viy - velocities[j, 1]
            vrz = viz - velocities[j, 2]
            if inv_mass[j] == 0.0:
                meff = mi
            elif frozen_i:
                meff = mass[j]
            else:
                meff = mi * mass[j] / (mi + mass[j])
            reff = ri * rj / radsum
            sj = species[j]
            fx, fy, fz, tx, ty, tz, fn = hertz_mindlin(
                delta, nx, ny, nz, vrx, vry, vrz, wrx, wry, wrz, reff, meff,
                ystar[si, sj], gstar[si, sj], beta[si, sj], mu[si, sj], clip, dt,
                shear, i, slot)
            fix += fx
            fiy += fy
            fiz += fz
            fbuf[j, 0] -= fx
            fbuf[j, 1] -= fy
            fbuf[j, 2] -= fz
            tix -= cri * tx
            tiy -= cri * ty
            tiz -= cri * tz
            tbuf[j, 0] -= crj * tx
            tbuf[j, 1] -= crj * ty
            tbuf[j, 2] -= crj * tz
            mur = mu_roll[si, sj]
            if mur > 0.0:
                rx, ry, rz = rolling_torque(mur, reff, fn, wix - wjx, wiy - wjy, wiz - wjz)
                tix += rx
                tiy += ry
                tiz += rz
                tbuf[j, 0] -= rx
                tbuf[j, 1] -= ry
                tbuf[j, 2] -= rz
        fbuf[i, 0] += fix
        fbuf[i, 1] += fiy
        fbuf[i, 2] += fiz
        tbuf[i, 0] += tix
        tbuf[i, 1] += tiy
        tbuf[i, 2] += tiz


@njit(**JIT_INLINE)
def _pair_chunk(c, positions, velocities, omegas, radii, mass, inv_mass, species, nbr_start,
                nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len, periodic, ystar,
                gstar, beta, mu, mu_roll, clip, dt, max_overlap_fraction, fbuf, tbuf, status):
    fb = fbuf[c]
    tb = tbuf[c]
    for i in range(chunk_bounds[c, 0], chunk_bounds[c, 2]):
        for a in range(3):
            fb[i, a] = 0.0
            tb[i, a] = 0.0
    _pair_rows(chunk_bounds[c, 0], chunk_bounds[c, 1], positions, velocities, omegas, radii,
               mass, inv_mass, species, nbr_start, nbr_list, nbr_slot, partner, shear,
               box_len, periodic, ystar, gstar, beta, mu, mu_roll, clip, dt,
               max_overlap_fraction, fb, tb, status[c])


@njit(**JIT_PARALLEL)
def pair_forces(positions, velocities, omegas, radii, mass, inv_mass, species,
                nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len, periodic,
                ystar, gstar, beta, mu, mu_roll, clip, dt, max_overlap_fraction,
                fbuf, tbuf, status):
    """All pair forces of a half Verlet list, one force buffer per chunk of rows.

    Chunk c handles rows chunk_bounds[c, 0]..chunk_bounds[c, 1] and writes only rows
    [chunk_bounds[c, 0], chunk_bounds[c, 2]) of fbuf[c], tbuf[c] (C, N, 3) and the history
    rows it owns, so the threads never race and the result depends on the chunk count only.
    status (C, 3) int64: first trouble per chunk.
    Tables ystar, gstar, beta, mu, mu_roll are (S, S); periodic (3,) bool; box_len (3,) [m].
    """
    for c in prange(chunk_bounds.shape[0]):
        _pair_chunk(c, positions, velocities, omegas, radii, mass, inv_mass, species,
                    nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len,
                    periodic, ystar, gstar, beta, mu, mu_roll, clip, dt, max_overlap_fraction,
                    fbuf, tbuf, status)


@njit(**JIT)
def pair_forces_serial(positions, velocities, omegas, radii, mass, inv_mass, species,
                       nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len,
                       periodic, ystar, gstar, beta, mu, mu_roll, clip, dt,
                       max_overlap_fraction, fbuf, tbuf, status):
    """:func:`pair_forces` without threads (same chunks, same result bit for bit)."""
    for c in range(chunk_bounds.shape[0]):
        _pair_chunk(c, positions, velocities, omegas, radii, mass, inv_mass, species,
                    nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len,
                    periodic, ystar, gstar, beta, mu, mu_roll, clip, dt, max_overlap_fraction,
                    fbuf, tbuf, status)
