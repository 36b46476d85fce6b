"""Velocity Verlet for translation and rotation, as LIGGGHTS ``fix nve/sphere``.

One step n -> n+1 is

    v(n+1/2) = v(n) + dt/2 F(n)/m,   w(n+1/2) = w(n) + dt/2 T(n)/I,   x(n+1) = x(n) + dt v(n+1/2)
    F(n+1), T(n+1) from x(n+1) and the HALF-STEP velocities v(n+1/2), w(n+1/2)
    v(n+1) = v(n+1/2) + dt/2 F(n+1)/m,  w(n+1) = w(n+1/2) + dt/2 T(n+1)/I

(bench README, pitfall 5): damping forces and the spring increment see half-step velocities.
:func:`kick_drift` is the first line; :func:`finish` sums the per-chunk pair forces, adds
wall forces and gravity, and applies the second kick (fused with the next first line).
Rows are processed in fixed contiguous chunks, so results depend on the chunk count, not on
thread scheduling.
"""
import math

from numba import njit

from ._jit import JIT
from .contact import JIT_INLINE, pair_forces, pair_forces_serial, twins
from .walls import bead_wall_forces

OK = 0
NON_FINITE = 4
OUTSIDE = 5


@njit(**JIT_INLINE)
def _chunk(c, n_chunks, n):
    return (n * c) // n_chunks, (n * (c + 1)) // n_chunks


@njit(**JIT_INLINE)
def _kick_drift_bead(i, dt, half, fx, fy, fz, tx, ty, tz, im, ii, positions, velocities,
                     omegas, xref):
    """Half kick of bead i by force (fx, fy, fz), torque (tx, ty, tz), then drift; returns
    the new centre and |x - xref|^2 [m^2]."""
    vx = velocities[i, 0] + half * fx * im
    vy = velocities[i, 1] + half * fy * im
    vz = velocities[i, 2] + half * fz * im
    velocities[i, 0] = vx
    velocities[i, 1] = vy
    velocities[i, 2] = vz
    omegas[i, 0] += half * tx * ii
    omegas[i, 1] += half * ty * ii
    omegas[i, 2] += half * tz * ii
    x = positions[i, 0] + dt * vx
    y = positions[i, 1] + dt * vy
    z = positions[i, 2] + dt * vz
    positions[i, 0] = x
    positions[i, 1] = y
    positions[i, 2] = z
    dx = x - xref[i, 0]
    dy = y - xref[i, 1]
    dz = z - xref[i, 2]
    return x, y, z, dx * dx + dy * dy + dz * dz


@njit(**JIT_INLINE)
def _drift_guard(x, y, z, periodic, lo, hi):
    """(OK, 0), or (NON_FINITE, axis) / (OUTSIDE, axis) for a centre that is not finite or
    outside [lo, hi] on a non-periodic axis."""
    if not math.isfinite(x):
        return NON_FINITE, 0
    if not math.isfinite(y):
        return NON_FINITE, 1
    if not math.isfinite(z):
        return NON_FINITE, 2
    if not periodic[0] and (x < lo[0] or x > hi[0]):
        return OUTSIDE, 0
    if not periodic[1] and (y < lo[1] or y > hi[1]):
        return OUTSIDE, 1
    if not periodic[2] and (z < lo[2] or z > hi[2]):
        return OUTSIDE, 2
    return OK, 0


@njit(**JIT_INLINE)
def _kick_drift_chunk(c, dt, positions, velocities, omegas, forces, torques, inv_mass,
                      inv_inertia, xref, lo, hi, periodic, max_disp_sq, status):
    n = positions.shape[0]
    n_chunks = max_disp_sq.shape[0]
    half = 0.5 * dt
    start, stop = _chunk(c, n_chunks, n)
    worst = 0.0
    bad, bad_code, bad_axis = -1, OK, 0
    for i in range(start, stop):
        x, y, z, d2 = _kick_drift_bead(
            i, dt, half, forces[i, 0], forces[i, 1], forces[i, 2], torques[i, 0],
            torques[i, 1], torques[i, 2], inv_mass[i], inv_inertia[i], positions, velocities,
            omegas, xref)
        if d2 > worst:
            worst = d2
        if bad < 0:
            code, axis = _drift_guard(x, y, z, periodic, lo, hi)
            if code != OK:
                bad, bad_code, bad_axis = i, code, axis
    max_disp_sq[c] = worst
    if bad >= 0 and status[c, 0] == OK:
        status[c, 0], status[c, 1], status[c, 2] = bad_code, bad, bad_axis


def _make_kick_drift(loop):
    def kick_drift(dt, positions, velocities, omegas, forces, torques, inv_mass, inv_inertia,
                   xref, lo, hi, periodic, max_disp_sq, status):
        """Half kick and drift in place; max_disp_sq[c] = largest |x - xref|^2 [m^2] of
        chunk c.

        status (C, 3) int64 per chunk: (NON_FINITE, row, axis) or (OUTSIDE, row, axis) for
        the first bad bead (a bead centre outside [lo, hi] on a non-periodic axis).
        """
        for c in loop(max_disp_sq.shape[0]):
            _kick_drift_chunk(c, dt, positions, velocities, omegas, forces, torques, inv_mass,
                              inv_inertia, xref, lo, hi, periodic, max_disp_sq, status)
    return kick_drift


#: :func:`kick_drift` threaded and without threads (same chunks, same result)
kick_drift, kick_drift_serial = twins(_make_kick_drift)


@njit(**JIT_INLINE)
def _finish_chunk(c, dt, gravity, buf, chunk_bounds, positions, velocities, omegas,
                  forces, torques, radii, mass, inv_mass, inv_inertia, species, wall_axis,
                  wall_position, wall_sign, wall_law, clip, max_overlap_fraction, wall_shear,
                  status, fused):
    # fused = (drift, xref, lo, hi, periodic, max_disp_sq, drift_status): one tuple, as a
    # call with more than 30 arguments compiles to f(*args), which Numba cannot inline
    drift, xref, lo, hi, periodic, max_disp_sq, drift_status = fused
    n = positions.shape[0]
    n_buf = buf.shape[0]
    if drift:  # (a local running max here is mis-compiled inside prange: keep it in memory)
        max_disp_sq[c] = 0.0
    n_chunks = status.shape[0]
    half = 0.5 * dt
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    start, stop = _chunk(c, n_chunks, n)
    status_c = status[c]  # one view per chunk, not one per bead (a view costs a refcount)
    for i in range(start, stop):
        fx = fy = fz = tx = ty = tz = 0.0
        for b in range(n_buf):
            if i < chunk_bounds[b, 0] or i >= chunk_bounds[b, 2]:
                continue  # pair chunk b never touches row i (its buffer is stale there)
            fx += buf[b, i, 0]
            fy += buf[b, i, 1]
            fz += buf[b, i, 2]
            tx += buf[b, i, 3]
            ty += buf[b, i, 4]
            tz += buf[b, i, 5]
        im = inv_mass[i]
        if im != 0.0:
            wx, wy, wz, wtx, wty, wtz = bead_wall_forces(
                i, positions, velocities, omegas, radii, mass, species, wall_axis,
                wall_position, wall_sign, wall_law, clip, dt, max_overlap_fraction,
                wall_shear, status_c)
            m = mass[i]
            fx += wx + m * gx
            fy += wy + m * gy
            fz += wz + m * gz
            tx += wtx
            ty += wty
            tz += wtz
        forces[i, 0] = fx
        forces[i, 1] = fy
        forces[i, 2] = fz
        torques[i, 0] = tx
        torques[i, 1] = ty
        torques[i, 2] = tz
        ii = inv_inertia[i]
        velocities[i, 0] += half * fx * im
        velocities[i, 1] += half * fy * im
        velocities[i, 2] += half * fz * im
        omegas[i, 0] += half * tx * ii
        omegas[i, 1] += half * ty * ii
        omegas[i, 2] += half * tz * ii
        if status[c, 0] == 0:
            for a in range(3):
                if not (math.isfinite(velocities[i, a]) and math.isfinite(omegas[i, a])):
                    status[c, 0], status[c, 1], status[c, 2] = NON_FINITE, i, a
                    break
        if drift and status[c, 0] == OK:  # the next step's first half kick and drift
            x, y, z, d2 = _kick_drift_bead(i, dt, half, fx, fy, fz, tx, ty, tz, im, ii,
                                           positions, velocities, omegas, xref)
            if d2 > max_disp_sq[c]:
                max_disp_sq[c] = d2
            if drift_status[c, 0] == OK:
                code, axis = _drift_guard(x, y, z, periodic, lo, hi)
                if code != OK:
                    drift_status[c, 0], drift_status[c, 1], drift_status[c, 2] = code, i, axis


def _make_finish(loop):
    def finish(dt, gravity, buf, chunk_bounds, positions, velocities, omegas, forces, torques,
               radii, mass, inv_mass, inv_inertia, species, wall_axis, wall_position,
               wall_sign, wall_law, clip, max_overlap_fraction, wall_shear, status, fused):
        """F(n+1) = sum of pair buffers + walls + m g; then the second half kick, in place.

        gravity (3,) [m/s^2]; buf (C, N, 6) per-chunk pair forces [N] and torques [N m],
        valid on rows chunk_bounds[c, 0] <= i < chunk_bounds[c, 2] (see pair_forces);
        wall_law (W, S, LAW_COLUMNS); status (C, 3) as in :func:`kick_drift` plus OVERLAP
        from the walls. ``fused`` = (drift, xref, lo, hi, periodic, max_disp_sq,
        drift_status): with drift True the next step's :func:`kick_drift` is fused in (one
        pass over the beads instead of two, the same operations in the same order, so bit
        for bit the same); finish guards go to status (that chunk then stops drifting),
        drift guards to drift_status. With drift False the other members are ignored.
        """
        for c in loop(status.shape[0]):
            _finish_chunk(c, dt, gravity, buf, chunk_bounds, positions, velocities, omegas,
                          forces, torques, radii, mass, inv_mass, inv_inertia, species,
                          wall_axis, wall_position, wall_sign, wall_law, clip,
                          max_overlap_fraction, wall_shear, status, fused)
    return finish


#: :func:`finish` threaded and without threads
finish, finish_serial = twins(_make_finish)


@njit(**JIT)
def kinetic_energy(velocities, omegas, mass, inv_inertia):
    """Translational and rotational kinetic energy [J] of the free beads."""
    et = 0.0
    er = 0.0
    for i in range(velocities.shape[0]):
        if inv_inertia[i] == 0.0:
            continue
        et += 0.5 * mass[i] * (velocities[i, 0] ** 2 + velocities[i, 1] ** 2
                               + velocities[i, 2] ** 2)
        er += 0.5 / inv_inertia[i] * (omegas[i, 0] ** 2 + omegas[i, 1] ** 2 + omegas[i, 2] ** 2)
    return et, er


# ---------------------------------------------------------------- fused step loops
NEED_REBUILD = 1
GUARD = 2


@njit(**JIT_INLINE)
def _tripped(status):
    for c in range(status.shape[0]):
        if status[c, 0] != OK:
            return True
    return False


@njit(**JIT_INLINE)
def _worst(values):
    worst = 0.0
    for v in values:
        if v > worst:
            worst = v
    return worst


@njit(**JIT)
def advance(threaded, n_steps, mid_step, dt, gravity_steps, half_skin_sq, positions,
            velocities, omegas, forces, torques, radii, mass, inv_mass, inv_inertia, species,
            partner, shear, wall_shear, xref, lo, hi, box_len, periodic, nbr_start, nbr_list,
            nbr_slot, chunk_bounds, law, uniform, wall_axis, wall_position, wall_sign,
            wall_law, clip, max_overlap_fraction, buf, disp, status, drift_status):
    """Up to n_steps velocity-Verlet steps in one call (no Python between steps).

    threaded: the threaded kernels (else their serial twins: no thread-pool overhead, the
    same results for the same chunk count). gravity_steps (n_steps, 3): g at the end of
    each step [m/s^2]. mid_step: the first step's drift is already done (resume after a
    list rebuild). Returns (steps_done, code): code 0 all done; NEED_REBUILD: a bead moved
    more than skin/2 — the drift of step steps_done + 1 is done, its forces are pending;
    GUARD: status holds the trouble. Every step but the last finishes with the second kick
    fused with the next step's first kick and drift; drift_status (C, 3) is its scratch.
    """
    done = 0
    drifted = mid_step
    for s in range(n_steps):
        if not drifted:
            if threaded:
                kick_drift(dt, positions, velocities, omegas, forces, torques, inv_mass,
                           inv_inertia, xref, lo, hi, periodic, disp, status)
            else:
                kick_drift_serial(dt, positions, velocities, omegas, forces, torques, inv_mass,
                                  inv_inertia, xref, lo, hi, periodic, disp, status)
            if _tripped(status):
                return done, GUARD
            if _worst(disp) > half_skin_sq:
                return done, NEED_REBUILD
        drifted = False
        if threaded:
            pair_forces(positions, velocities, omegas, radii, mass, inv_mass, species,
                        nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear, box_len,
                        periodic, law, uniform, clip, dt, max_overlap_fraction, buf, status)
        else:
            pair_forces_serial(positions, velocities, omegas, radii, mass, inv_mass, species,
                               nbr_start, nbr_list, nbr_slot, chunk_bounds, partner, shear,
                               box_len, periodic, law, uniform, clip, dt,
                               max_overlap_fraction, buf, status)
        if _tripped(status):
            return done, GUARD
        last = s == n_steps - 1
        if threaded:
            finish(dt, gravity_steps[s], buf, chunk_bounds, positions, velocities, omegas,
                   forces, torques, radii, mass, inv_mass, inv_inertia, species, wall_axis,
                   wall_position, wall_sign, wall_law, clip, max_overlap_fraction, wall_shear,
                   status, (not last, xref, lo, hi, periodic, disp, drift_status))
        else:
            finish_serial(dt, gravity_steps[s], buf, chunk_bounds, positions, velocities,
                          omegas, forces, torques, radii, mass, inv_mass, inv_inertia, species,
                          wall_axis, wall_position, wall_sign, wall_law, clip,
                          max_overlap_fraction, wall_shear, status,
                          (not last, xref, lo, hi, periodic, disp, drift_status))
        if _tripped(status):
            return done, GUARD
        done += 1
        if last:
            break
        drifted = True
        if _tripped(drift_status):
            status[:, :] = drift_status
            drift_status[:, :] = 0
            return done, GUARD
        if _worst(disp) > half_skin_sq:
            return done, NEED_REBUILD
    return done, OK
