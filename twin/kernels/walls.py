"""Sphere-plane walls of the square tube, with the same Hertz-Mindlin law as the pairs.

A wall w is the plane x[axis[w]] = position[w]; beads live on the side sign[w] (+1 above,
-1 below), so the contact normal (from the wall to the bead) is sign[w] e_axis. As in
LIGGGHTS ``fix wall/gran``: R* = R, m* = m (the wall is infinitely large and heavy), and
the lever arm of a wall contact is the centre-to-plane distance R - d ("in case of wall
contact, r is the contact radius", ``surface_model_default.h``). The wall is at rest.

Optional roughness is made of frozen beads (infinite mass, never integrated): they are
ordinary beads for the pair kernel; see :func:`twin.scenes.frozen_bead_layer`.
"""
from numba import njit

from .contact import (GN, GT, JIT_INLINE, KN, KT, MU, MU_ROLL, OK, OVERLAP, hertz_mindlin,
                      rolling_torque)


@njit(**JIT_INLINE)
def bead_wall_forces(i, positions, velocities, omegas, radii, mass, species, wall_axis,
                     wall_position, wall_sign, wall_law, clip, dt, max_overlap_fraction,
                     wall_shear, status):
    """Total wall force [N] and torque [N m] on bead i, updating its wall history.

    wall_axis (W,) int64; wall_position (W,) [m]; wall_sign (W,) float64 (+1/-1);
    wall_law (W, S, LAW_COLUMNS): the law table of wall w against species s
    (:func:`twin.kernels.contact.law_row`; R* = R and m* = m come from the bead);
    wall_shear (N, W, 3) [m];
    status (3,) int64 receives OVERLAP on a too-deep contact. Returns (fx, fy, fz, tx, ty, tz).
    """
    fx = fy = fz = tx = ty = tz = 0.0
    r = radii[i]
    s = species[i]
    for w in range(wall_axis.shape[0]):
        a = wall_axis[w]
        sign = wall_sign[w]
        gap = sign * (positions[i, a] - wall_position[w])
        delta = r - gap
        if delta < 0.0:  # LIGGGHTS: touching (gap == 0) counts as contact
            wall_shear[i, w, 0] = 0.0
            wall_shear[i, w, 1] = 0.0
            wall_shear[i, w, 2] = 0.0
            continue
        if delta > max_overlap_fraction * r and status[0] == OK:
            status[0], status[1], status[2] = OVERLAP, i, -1 - w
        nx = sign if a == 0 else 0.0
        ny = sign if a == 1 else 0.0
        nz = sign if a == 2 else 0.0
        cr = r - 0.5 * delta
        fxw, fyw, fzw, txw, tyw, tzw, fn = hertz_mindlin(
            delta, nx, ny, nz, velocities[i, 0], velocities[i, 1], velocities[i, 2],
            cr * omegas[i, 0], cr * omegas[i, 1], cr * omegas[i, 2], r, mass[i],
            wall_law[w, s, KN], wall_law[w, s, KT], wall_law[w, s, GN], wall_law[w, s, GT],
            wall_law[w, s, MU], clip, dt, wall_shear, i, w)
        fx += fxw
        fy += fyw
        fz += fzw
        tx -= cr * txw
        ty -= cr * tyw
        tz -= cr * tzw
        mur = wall_law[w, s, MU_ROLL]
        if mur > 0.0:
            rx, ry, rz = rolling_torque(mur, r, fn, omegas[i, 0], omegas[i, 1], omegas[i, 2])
            tx += rx
            ty += ry
            tz += rz
    return fx, fy, fz, tx, ty, tz
