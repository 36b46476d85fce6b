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


# columns of a law table (S, S, LAW_COLUMNS) / (W, S, LAW_COLUMNS): everything of a contact
# that depends on the two materials only, computed once (see :func:`law_row`)
KN, KT, GN, GT, MU, MU_ROLL, REFF, MEFF = range(8)
LAW_COLUMNS = 8


def law_row(ystar, gstar, beta, mu, mu_roll, reff=0.0, meff=0.0):
    """One row of a law table from Y*, G* [Pa], beta, mu, mu_r [-] (and R* [m], m* [kg]
    when every pair of the two species has the same ones; else 0).

    k_n = KN sqrt(R* d), k_t = KT sqrt(R* d), gamma_{n,t} = G{N,T} sqrt(sqrt(R* d) m*):
    KN = 4/3 Y*, KT = 8 G*, GN = -2 sqrt(5/6) beta sqrt(2 Y*), GT = -2 sqrt(5/6) beta sqrt(8 G*)
    (the README's gamma = -2 sqrt(5/6) beta sqrt(S m*) with S_n = 2 Y* sqrt(R* d), S_t = k_t).
    """
    row = [0.0] * LAW_COLUMNS
    row[KN] = 4.0 / 3.0 * ystar
    row[KT] = 8.0 * gstar
    row[GN] = -2.0 * SQRT_FIVE_SIXTHS * beta * math.sqrt(2.0 * ystar)
    row[GT] = -2.0 * SQRT_FIVE_SIXTHS * beta * math.sqrt(8.0 * gstar)
    row[MU], row[MU_ROLL], row[REFF], row[MEFF] = mu, mu_roll, reff, meff
    return row


@njit(**JIT_INLINE)
def hertz_mindlin(delta, nx, ny, nz, vrx, vry, vrz, wrx, wry, wrz, reff, meff,
                  kn_c, kt_c, gn_c, gt_c, mu, clip, dt, shear, row, slot):
    """Force on bead i [N] and the torque direction n x F_t [N] of one contact.

    delta : overlap [m] > 0; (nx, ny, nz) unit normal from j to i; (vrx, vry, vrz) relative
    velocity v_i - v_j [m/s]; (wrx, wry, wrz) = (R_i - d/2) w_i + (R_j - d/2) w_j [m/s]
    (the wall: only the bead term); reff R* [m], meff m* [kg]; kn_c, kt_c, gn_c, gt_c the
    material constants of :func:`law_row`; mu [-]; clip: clip F_n at 0; dt [s].
    ``shear[row, slot]`` (3,) is the spring xi [m], updated in place. Returns
    (fx, fy, fz, tx, ty, tz, fn) with t = n x F_t, so the torque on i is -(R_i - d/2) t
    and on j -(R_j - d/2) t; fn the normal force [N].
    Three square roots per sticking contact (sqrt(R* d), the damping's sqrt, none for
    |xi|: the Coulomb test compares squares), a fourth and one division when it slides.
    """
    sqrtval = math.sqrt(reff * delta)
    kn = kn_c * sqrtval
    kt = kt_c * sqrtval
    root = math.sqrt(sqrtval * meff)
    vn = vrx * nx + vry * ny + vrz * nz
    fn = kn * delta - gn_c * root * vn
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
    shrsq = s0 * s0 + s1 * s1 + s2 * s2
    ft_friction = mu * abs(fn)
    if kt * kt * shrsq > ft_friction * ft_friction:  # |F_t| = kt |xi| > mu |F_n|: slides
        ratio = ft_friction / (kt * math.sqrt(shrsq))
        s0 *= ratio  # xi = -F_t / k_t
        s1 *= ratio
        s2 *= ratio
        ftx = -(kt * s0)
        fty = -(kt * s1)
        ftz = -(kt * s2)
    else:
        gammat = gt_c * root
        ftx = -(kt * s0) - gammat * vtrx
        fty = -(kt * s1) - gammat * vtry
        ftz = -(kt * s2) - gammat * vtrz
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
               nbr_start, nbr_list, nbr_slot, partner, shear, box_len, periodic, law,
               uniform, clip, dt, max_overlap_fraction, buf, status):
    """Pair forces of the rows [lo, hi) of the half list into buf (N, 6): force, torque."""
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
            sj = species[j]
            if uniform:  # one radius and mass per species, no frozen beads: tabled R*, m*
                reff = law[si, sj, REFF]
                meff = law[si, sj, MEFF]
            else:
                reff = ri * rj / radsum
                mi, mj = mass[i], mass[j]
                if inv_mass[j] == 0.0:
                    meff = mi
                elif inv_mass[i] == 0.0:
                    meff = mj
                else:
                    meff = mi * mj / (mi + mj)
            fx, fy, fz, tx, ty, tz, fn = hertz_mindlin(
                delta, nx, ny, nz, vrx, vry, vrz, wrx, wry, wrz, reff, meff,
                law[si, sj, KN], law[si, sj, KT], law[si, sj, GN], law[si, sj, GT],
                law[si, sj, MU], clip, dt, shear, i, slot)
            fix += fx
            fiy += fy
            fiz += fz
            tix -= cri * tx
            tiy -= cri * ty
            tiz -= cri * tz
            bx = -(crj * tx)
            by = -(crj * ty)
            bz = -(crj * tz)
            mur = law[si, sj, MU_ROLL]
            if mur > 0.0:
                rx, ry, rz = rolling_torque(mur, reff, fn, wix - wjx, wiy - wjy, wiz - wjz)
                tix += rx
                tiy += ry
                tiz += rz
                bx -= rx
                by -= ry
                bz -= rz
            buf[j, 0] -= fx
            buf[j, 1] -= fy
            buf[j, 2] -= fz
            buf[j, 3] += bx
            buf[j, 4] += by
            buf[j, 5] += bz
        buf[i, 0] += fix
        buf[i, 1] += fiy
        buf[i, 2] += fiz
        buf[i, 3] += tix
        buf[i, 4] += tiy
        buf[i, 5] += tiz


def twins(make):
    """(threaded, serial) kernels compiled from one body: ``make(loop)`` returns the
    function, whose chunk loop is ``for c in loop(...)`` (prange, or range). The closure
    over ``loop`` gives the two their own Numba cache entries."""
    return njit(**JIT_PARALLEL)(make(prange)), njit(**JIT)(make(range))


def _make_pair_forces(loop):
    def pair_forces(positions, velocities, omegas, radii, mass, inv_mass, species, nbr_start,
                    nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len, periodic, law,
                    uniform, clip, dt, max_overlap_fraction, buf, status):
        """All pair forces of a half Verlet list, one force/torque buffer per chunk of rows.

        Chunk c handles rows chunk_bounds[c, 0]..chunk_bounds[c, 1] and writes only rows
        [chunk_bounds[c, 0], chunk_bounds[c, 2]) of buf[c] (C, N, 6: force [N], torque
        [N m]) and the history rows it owns, so the threads never race and the result
        depends on the chunk count only. status (C, 3) int64: first trouble per chunk.
        law (S, S, LAW_COLUMNS) per species pair (:func:`law_row`); uniform: R*, m* are
        tabled (one radius and mass per species, no frozen bead); periodic (3,) bool;
        box_len (3,) [m].
        """
        for c in loop(chunk_bounds.shape[0]):
            b = buf[c]
            for i in range(chunk_bounds[c, 0], chunk_bounds[c, 2]):
                for a in range(6):
                    b[i, a] = 0.0
            _pair_rows(chunk_bounds[c, 0], chunk_bounds[c, 1], positions, velocities, omegas,
                       radii, mass, inv_mass, species, nbr_start, nbr_list, nbr_slot, partner,
                       shear, box_len, periodic, law, uniform, clip, dt, max_overlap_fraction,
                       b, status[c])
    return pair_forces


#: :func:`pair_forces` threaded, and without threads (same chunks, same result bit for bit)
pair_forces, pair_forces_serial = twins(_make_pair_forces)
