"""The DEM engine: a :class:`Simulation` owns the state, steps it and guards it.

Public API (stable)
-------------------
Build a run from arrays, materials, a container and gravity, run it, read it back::

    import numpy as np
    from twin.config import Box, Integration, Material, Tube, Wall
    from twin.engine import Simulation
    from twin.scenes import reference_scene

    glass = Material(restitution=0.5, youngs_modulus=3e7)        # one Material per species
    box = Box(lo=(0, 0, 0), hi=(0.06, 0.06, 0.24), periodic=(True, True, False),
              walls=(Wall(axis=2, position=0.0, side=+1, material=glass),))
    # or: box = Tube(length=0.3, side=0.018)            (closed square tube, tube frame)
    sim = Simulation(positions, radii,                    # (N, 3) [m], (N,) [m]
                     materials=[glass],                   # species s uses materials[s]
                     species=None,                        # (N,) int, default all 0
                     velocities=None, angular_velocities=None,   # (N, 3) [m/s], [rad/s]
                     frozen=None,                         # (N,) bool: wall-roughness beads
                     box=box,                             # Box or Tube
                     gravity=(0.0, 0.0, -9.81),           # vector, g(t), or (times, vectors)
                     integration=Integration(dt=1e-5, threads=2))
    sim.run(20000)                                        # raises SimulationError on a guard
    sim.run(1000, callback=f, every=100)                  # f(sim) every 100 steps
    sim.compile()                                         # JIT/cache-load now (before timing)
    sim.positions, sim.velocities, sim.angular_velocities  # (N, 3) copies, input order
    sim.radii, sim.species, sim.time, sim.step             # [m], int, [s], steps done
    sim.kinetic_energy()                                   # (translational, rotational) [J]
    sim.contact_pairs()                                    # (P, 2) input indices in contact
    sim.save_checkpoint(path); Simulation.load_checkpoint(path, gravity=...)  # bitwise resume
    sim.gravity = (times, vectors)                         # change g(t) between runs
    twin.output.write_dump(path, sim) / write_vtk(path, sim) / DumpWriter(path)  # OVITO, ParaView

    scene = reference_scene(20000)       # the bench scene, exactly as gen_init.py
    sim = scene.simulation(threads=2)    # -> Simulation (kwargs replace Integration fields)
    # also: scenes.random_packing(box=Tube(...), n_large=..., size_ratio=0.4, seed=...),
    #       scenes.frozen_bead_layer(...) for rough walls, scenes.collision_scene(case)

Steps run in batches inside one Numba call (``Simulation.BATCH``); with threads=1 the
serial kernels are used. Results are bitwise reproducible for a fixed thread count; beads
are re-sorted into cell order now and then, which only reorders rows internally (every
accessor returns input order).

Gravity is evaluated at t(n+1) when the forces of step n -> n+1 are computed. A schedule
``(times, vectors)`` [s], [m/s^2] is interpolated linearly per component and held constant
outside its range; a callable must return a 3-vector [m/s^2].

Guards (each stops the run with a one-line SimulationError naming the bead by its input
index and the checkpoint written for inspection): non-finite values, an overlap above
``Integration.max_overlap_fraction`` of the smaller radius, more contacts than history
slots, and a bead centre outside the box on a non-periodic axis.
"""
from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable

import numba
import numpy as np

from .config import Box, Integration, Material, Tube
from .errors import SimulationError
from .kernels import cells as _cells
from .kernels import contact as _contact
from .kernels import integrate as _integrate
from .state import ParticleState
from .timestep import check_time_step, effective_modulus, effective_shear_modulus

__all__ = ["Simulation", "Gravity"]

# Threading layer: Numba's default (TBB when installed) is kept on purpose. It is thread- and
# fork-safe, which dask workers (threads) and ProcessPoolExecutor (fork) need; the
# "workqueue" layer aborts the process on concurrent launches. Its one cost: the TBB pool
# can take seconds to shut down at interpreter exit on a loaded machine. Set
# NUMBA_THREADING_LAYER=workqueue for single-run scripts if that matters.

_AXES = "xyz"


def damping_beta(restitution: float) -> float:
    """beta = ln e / sqrt(ln^2 e + pi^2) [-] (0 for e = 1)."""
    log_e = math.log(restitution)
    return log_e / math.sqrt(log_e * log_e + math.pi * math.pi)


def law_tables(state: ParticleState, materials, walls):
    """Contact-law tables of a run: (pair (S, S, C), uniform, wall (W, S, C)).

    Rows are :func:`twin.kernels.contact.law_row` of each species pair (mixed Y*, G*;
    beta of the mean restitution; mean mu, mu_r) and of each wall against each species.
    ``uniform`` is True when every species present has one radius and one mass and no
    bead is frozen: the pair rows then also hold R* and m*, and the kernel skips their
    divisions.
    """
    s = len(materials)
    free = state.inv_mass != 0.0
    radius, mass = np.zeros(s), np.zeros(s)
    uniform = bool(free.all())
    for a in range(s):
        rows = state.species == a
        if rows.any():
            radius[a], mass[a] = state.radii[rows][0], state.mass[rows][0]
            uniform = uniform and bool(np.all(state.radii[rows] == radius[a])
                                       and np.all(state.mass[rows] == mass[a]))
    pair = np.zeros((s, s, _contact.LAW_COLUMNS))
    for a, ma in enumerate(materials):
        for b, mb in enumerate(materials):
            present = radius[a] > 0.0 and radius[b] > 0.0
            reff = radius[a] * radius[b] / (radius[a] + radius[b]) if present else 0.0
            meff = mass[a] * mass[b] / (mass[a] + mass[b]) if present else 0.0
            pair[a, b] = _contact.law_row(
                effective_modulus(ma, mb), effective_shear_modulus(ma, mb),
                damping_beta(0.5 * (ma.restitution + mb.restitution)),
                0.5 * (ma.friction + mb.friction),
                0.5 * (ma.rolling_friction + mb.rolling_friction), reff, meff)
    wall = np.zeros((len(walls), s, _contact.LAW_COLUMNS))
    for w, wl in enumerate(walls):
        for b, mb in enumerate(materials):
            wall[w, b] = _contact.law_row(
                effective_modulus(wl.material, mb), effective_shear_modulus(wl.material, mb),
                damping_beta(wl.material.restitution), wl.material.friction,
                wl.material.rolling_friction)
    return pair, uniform, wall


class Gravity:
    """Gravity vector g(t) [m/s^2]: constant, a callable, or a linear schedule.

    Parameters
    ----------
    spec : sequence of 3 float, callable, or (times, vectors)
        A constant vector; ``g(t) -> 3-vector``; or times (T,) [s] increasing with
        vectors (T, 3) [m/s^2].
    """

    def __init__(self, spec):
        self.constant = None
        self.times = None
        self.vectors = None
        self.function = None
        if callable(spec):
            self.function = spec
        elif isinstance(spec, tuple) and len(spec) == 2 and np.ndim(spec[0]) == 1:
            times = np.asarray(spec[0], dtype=np.float64)
            vectors = np.asarray(spec[1], dtype=np.float64)
            if vectors.shape != (times.size, 3) or times.size < 1:
                raise SimulationError(f"gravity schedule needs times (T,) and vectors (T, 3), "
                                      f"got {times.shape} and {vectors.shape}")
            if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(vectors)):
                raise SimulationError("gravity schedule times must increase and vectors be "
                                      "finite")
            self.times, self.vectors = times, vectors
        else:
            vector = np.asarray(spec, dtype=np.float64)
            if vector.shape != (3,) or not np.all(np.isfinite(vector)):
                raise SimulationError(f"gravity must be a finite 3-vector, got {spec!r}")
            self.constant = vector.copy()
        self._out = np.zeros(3)

    def at(self, times: np.ndarray) -> np.ndarray:
        """g at each of ``times`` [s] as a new (T, 3) float64 array [m/s^2]."""
        times = np.asarray(times, dtype=np.float64)
        if self.constant is not None:
            return np.repeat(self.constant[None, :], times.size, axis=0)
        if self.function is not None:
            return np.array([self(t).copy() for t in times]).reshape(times.size, 3)
        return np.stack([np.interp(times, self.times, self.vectors[:, a]) for a in range(3)],
                        axis=1)

    def __call__(self, t: float) -> np.ndarray:
        """g(t) [m/s^2] as a (3,) float64 array (reused: copy it to keep it)."""
        if self.constant is not None:
            return self.constant
        if self.function is not None:
            g = np.asarray(self.function(t), dtype=np.float64)
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise SimulationError(f"gravity callable returned {g!r} at t = {t:.6g} s; "
                                      "need a finite 3-vector")
            self._out[:] = g
            return self._out
        for a in range(3):
            self._out[a] = np.interp(t, self.times, self.vectors[:, a])
        return self._out


class Simulation:
    """A DEM run of spheres in a box or tube (see the module docstring for the API).

    Parameters
    ----------
    positions : array_like of shape (N, 3)
        Bead centres [m].
    radii : array_like of shape (N,)
        Radii [m].
    materials : Material or sequence of Material
        Material of each species.
    box : Box or Tube
        Container (walls, periodic axes).
    integration : Integration
        Time step and numerical settings; dt is checked against the Rayleigh/Hertz limit.
    species, velocities, angular_velocities, frozen : array_like, optional
        (N,) int, (N, 3) [m/s], (N, 3) [rad/s], (N,) bool.
    gravity : sequence of 3 float, callable or (times, vectors)
        See :class:`Gravity` [m/s^2].
    checkpoint_dir : path, optional
        Where guard checkpoints go (default: the system temporary directory).
    """

    def __init__(self, positions, radii, *, materials, box, integration: Integration,
                 species=None, velocities=None, angular_velocities=None, frozen=None,
                 gravity=(0.0, 0.0, -9.81), checkpoint_dir=None):
        if isinstance(materials, Material):
            materials = [materials]
        materials = list(materials)
        box = box.to_box() if isinstance(box, Tube) else box
        if not isinstance(box, Box):
            raise SimulationError(f"box must be a Box or Tube, got {type(box).__name__}")
        x = np.asarray(positions, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 1:
            raise SimulationError(f"positions must have shape (N, 3), got {x.shape}")
        n = x.shape[0]
        r = np.asarray(radii, dtype=np.float64)
        if r.shape not in ((n,), ()):
            raise SimulationError(f"radii must have shape ({n},), got {r.shape}")
        r = np.broadcast_to(r, (n,))
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise SimulationError("positions must be finite and radii finite and > 0")
        sp = np.zeros(n, np.int64) if species is None else np.asarray(species).astype(np.int64)
        if sp.shape != (n,) or sp.min() < 0 or sp.max() >= len(materials):
            raise SimulationError(f"species must be (N,) ints in [0, {len(materials)}), "
                                  f"got range [{sp.min()}, {sp.max()}]")
        for a in range(3):
            if not box.periodic[a] and (np.any(x[:, a] < box.lo[a]) or np.any(x[:, a] > box.hi[a])):
                bad = int(np.flatnonzero((x[:, a] < box.lo[a]) | (x[:, a] > box.hi[a]))[0])
                raise SimulationError(f"bead {bad} starts outside the box along {_AXES[a]}: "
                                      f"{x[bad, a]!r} not in [{box.lo[a]}, {box.hi[a]}]")
        for name, arr in (("velocities", velocities), ("angular_velocities", angular_velocities)):
            if arr is not None and (np.shape(arr) != (n, 3) or not np.all(np.isfinite(arr))):
                raise SimulationError(f"{name} must be finite with shape ({n}, 3), got shape "
                                      f"{np.shape(arr)}")
        # time-step check over the species present (smallest radius of each)
        present = np.unique(sp)
        r_min = [float(r[sp == s].min()) for s in present]
        self.dt_limit = check_time_step(r_min, [materials[s] for s in present], integration,
                                        [wall.material for wall in box.walls])
        r_max_all, r_min_all = float(r.max()), float(r.min())
        skin = integration.skin if integration.skin is not None else 0.2 * r_max_all
        k = integration.max_contacts
        if k is None:
            k = int(math.ceil(16 * ((r_max_all + r_min_all) / (2 * r_min_all)) ** 2))
        densities = np.array([materials[s].density for s in sp])
        state = ParticleState.create(x, r, densities, velocities=velocities,
                                     angular_velocities=angular_velocities, species=sp,
                                     frozen=frozen, max_contacts=k, n_walls=len(box.walls))
        self._configure(state, materials, box, integration, skin, gravity, checkpoint_dir)
        self._setup_forces()

    # ------------------------------------------------------------------ construction
    def _configure(self, state, materials, box, integration, skin, gravity, checkpoint_dir):
        """Tables and work buffers (shared by __init__ and checkpoint restore)."""
        self.state = state
        self.materials = tuple(materials)
        self.box = box
        self.integration = integration
        self.skin = float(skin)
        self.gravity = gravity
        self.checkpoint_dir = checkpoint_dir
        self.time = 0.0
        self.step = 0
        self.n_rebuilds = 0
        n = state.n
        self._law, self._uniform, self._wall_law = law_tables(state, materials, box.walls)
        self._wall_axis = np.array([wl.axis for wl in box.walls], dtype=np.int64)
        self._wall_position = np.array([wl.position for wl in box.walls], dtype=np.float64)
        self._wall_sign = np.array([float(wl.side) for wl in box.walls], dtype=np.float64)
        self._lo = np.array(box.lo, dtype=np.float64)
        self._hi = np.array(box.hi, dtype=np.float64)
        self._len = self._hi - self._lo
        self._periodic = np.array(box.periodic, dtype=np.bool_)
        # cells: edge >= largest diameter + skin; periodic axes need >= 3 cells
        cell_min = 2.0 * float(state.radii.max()) + self.skin
        ncell = np.maximum(1, np.floor(self._len / cell_min)).astype(np.int64)
        for a in range(3):
            if box.periodic[a] and ncell[a] < 3:
                raise SimulationError(
                    f"periodic box length along {_AXES[a]} is {self._len[a]:.4g} m; it must be "
                    f">= 3 x (largest diameter + skin) = {3 * cell_min:.4g} m")
        while int(np.prod(ncell)) > max(4 * n, 64):  # sparse scenes: coarser cells
            shrink = [a for a in range(3) if not box.periodic[a] and ncell[a] > 1]
            if not shrink:
                break
            a = max(shrink, key=lambda q: ncell[q])
            ncell[a] = max(1, ncell[a] // 2)
        self._ncell = ncell
        self._inv_cell = ncell / self._len
        n_cells = int(np.prod(ncell))
        self._cell_of = np.zeros(n, np.int64)
        self._cell_count = np.zeros(n_cells, np.int64)
        self._cell_start = np.zeros(n_cells + 1, np.int64)
        self._cell_beads = np.zeros(n, np.int64)
        self._counts = np.zeros(n, np.int64)
        self._nbr_start = np.zeros(n + 1, np.int64)
        self._nbr_list = np.zeros(max(16 * n, 16), np.int64)
        self._nbr_slot = np.full(self._nbr_list.size, -1, np.int64)
        # one-pass list build: up to 2 K neighbours per row gathered, then compacted
        self._gathered = np.zeros(n * 2 * state.partner.shape[1], np.int64)
        c = integration.threads
        self._chunk_bounds = np.zeros((c, 3), np.int64)
        self._buf = np.zeros((c, n, 6))  # per-chunk pair force [N] and torque [N m]
        self._status = np.zeros((c, 3), np.int64)
        self._drift_status = np.zeros((c, 3), np.int64)
        self._disp = np.zeros(c)
        self._xref = state.positions.copy()
        kk, ww = state.partner.shape[1], state.wall_shear.shape[1]
        self._scratch = (np.zeros((n, 3)), np.zeros(n), np.zeros(n, np.int64),
                         np.zeros((n, kk), np.int64), np.zeros((n, kk, 3)),
                         np.zeros((n, ww, 3)))
        self._inverse = np.zeros(n, np.int64)
        self._k = self._kernels()

    def _setup_forces(self):
        """Build the list and F(0), T(0) without touching the contact histories."""
        self._in_setup = True
        self._rebuild()
        st = self.state
        saved = (st.partner.copy(), st.shear.copy(), st.wall_shear.copy(),
                 self._nbr_slot.copy())
        self._forces(self.gravity(self.time), 0.0)
        st.partner[:], st.shear[:], st.wall_shear[:] = saved[0], saved[1], saved[2]
        self._nbr_slot[:] = saved[3]
        self._in_setup = False

    @property
    def gravity(self) -> Gravity:
        """g(t) [m/s^2]; assign a vector, a callable or a (times, vectors) schedule."""
        return self._gravity

    @gravity.setter
    def gravity(self, spec):
        self._gravity = spec if isinstance(spec, Gravity) else Gravity(spec)

    # ------------------------------------------------------------------ stepping
    def _set_threads(self):
        numba.set_num_threads(min(self.integration.threads, numba.config.NUMBA_NUM_THREADS))

    def _kernels(self):
        """The threaded kernels, or their serial twins for one thread (same results, no
        thread-pool overhead)."""
        serial = self.integration.threads == 1
        pick = (lambda module, name: getattr(module, name + "_serial" if serial else name))
        return {name: pick(module, name) for module, names in (
            (_cells, ("neighbours", "gather_neighbours", "compact_neighbours",
                      "attach_history")), (_contact, ("pair_forces",)),
            (_integrate, ("finish",)))
            for name in names}

    def _rebuild(self):
        st = self.state
        _cells.wrap_positions(st.positions, self._lo, self._len, self._periodic)
        every = self.integration.resort_every
        if every and self.n_rebuilds % every == 0:
            _cells.bin_beads(st.positions, self._lo, self._inv_cell, self._ncell, self._cell_of,
                             self._cell_count, self._cell_start, self._cell_beads)
            perm = self._cell_beads.copy()
            sv, ss, si, sp, sh, sw = self._scratch
            status = _cells.permute_beads(
                perm, self._inverse,
                (st.positions, st.velocities, st.angular_velocities, st.forces, st.torques,
                 self._xref),
                (st.radii, st.mass, st.inv_mass, st.inv_inertia), (st.species, st.ids),
                st.partner, st.shear, st.wall_shear, sv, ss, si, sp, sh, sw)
            if status:
                self._fail("more than {k} contacts on one bead while re-sorting; raise "
                           "Integration.max_contacts".format(k=st.partner.shape[1]))
        _cells.bin_beads(st.positions, self._lo, self._inv_cell, self._ncell, self._cell_of,
                         self._cell_count, self._cell_start, self._cell_beads)
        args = (st.positions, st.radii, st.inv_mass, self._cell_of, self._cell_start,
                self._cell_beads, self._ncell, self._len, self._periodic, self.skin)
        self._k["gather_neighbours"](*args, self._gathered, self._counts)
        total = _cells.prefix_sum(self._counts, self._nbr_start)
        if total > self._nbr_list.size:
            self._nbr_list = np.zeros(int(total * 1.3) + 16, np.int64)
            self._nbr_slot = np.full(self._nbr_list.size, -1, np.int64)
        if int(self._counts.max()) <= self._gathered.size // st.n:  # one pass was enough
            self._k["compact_neighbours"](self._gathered, self._nbr_start, self._nbr_list)
        else:
            self._k["neighbours"](True, *args, self._nbr_start, self._nbr_list)
        self._k["attach_history"](self._nbr_start, self._nbr_list, st.partner, st.shear,
                                  self._nbr_slot)
        _cells.balance_chunks(self._nbr_start, self._nbr_list, self._chunk_bounds)
        self._xref[:] = st.positions
        self.n_rebuilds += 1

    def _forces(self, g, dt):
        st = self.state
        integ = self.integration
        self._k["pair_forces"](
            st.positions, st.velocities, st.angular_velocities, st.radii, st.mass, st.inv_mass,
            st.species, self._nbr_start, self._nbr_list, self._nbr_slot, self._chunk_bounds,
            st.partner, st.shear, self._len, self._periodic, self._law, self._uniform,
            integ.clip_attraction, dt, integ.max_overlap_fraction, self._buf, self._status)
        self._check("pair")
        self._k["finish"](
            dt, g, self._buf, self._chunk_bounds, st.positions, st.velocities,
            st.angular_velocities, st.forces, st.torques, st.radii, st.mass, st.inv_mass,
            st.inv_inertia, st.species, self._wall_axis, self._wall_position, self._wall_sign,
            self._wall_law, integ.clip_attraction, integ.max_overlap_fraction, st.wall_shear,
            self._status, (False, self._xref, self._lo, self._hi, self._periodic, self._disp,
                           self._drift_status))
        self._check("finish")

    def run(self, steps: int, *, callback: Callable[["Simulation"], None] | None = None,
            every: int = 0) -> "Simulation":
        """Advance ``steps`` time steps; call ``callback(self)`` every ``every`` steps.

        Raises
        ------
        SimulationError
            When a guard trips (the message names the bead and the checkpoint written).
        """
        if int(steps) != steps or steps < 0:
            raise SimulationError(f"steps must be an int >= 0, got {steps!r}")
        self._set_threads()
        remaining = int(steps)
        while remaining > 0:
            batch = min(remaining, self.BATCH)
            if callback is not None and every:
                batch = min(batch, every - self.step % every)
            self._advance(batch)
            remaining -= batch
            if callback is not None and every and self.step % every == 0:
                callback(self)
        return self

    #: steps per call of the fused step loop (gravity is precomputed per batch)
    BATCH = 512

    def _advance(self, n_steps: int):
        """Exactly n_steps steps through the fused kernel, rebuilding lists as it asks."""
        dt = self.integration.dt
        gravity = np.ascontiguousarray(
            self.gravity.at((self.step + 1 + np.arange(n_steps)) * dt))
        done_total, mid_step = 0, False
        while done_total < n_steps:
            done, code = self._call_advance(n_steps - done_total, mid_step,
                                            gravity[done_total:])
            done_total += done
            self.step += done
            self.time = self.step * dt
            if code == _integrate.GUARD:
                self._check("step")
            mid_step = code == _integrate.NEED_REBUILD
            if mid_step:
                self._rebuild()

    def _call_advance(self, n_steps, mid_step, gravity):
        st = self.state
        integ = self.integration
        return _integrate.advance(
            integ.threads > 1, n_steps, mid_step, integ.dt, gravity, (0.5 * self.skin) ** 2,
            st.positions, st.velocities, st.angular_velocities, st.forces, st.torques,
            st.radii, st.mass, st.inv_mass, st.inv_inertia, st.species, st.partner,
            st.shear, st.wall_shear, self._xref, self._lo, self._hi, self._len,
            self._periodic, self._nbr_start, self._nbr_list, self._nbr_slot,
            self._chunk_bounds, self._law, self._uniform, self._wall_axis,
            self._wall_position, self._wall_sign, self._wall_law, integ.clip_attraction,
            integ.max_overlap_fraction, self._buf, self._disp, self._status,
            self._drift_status)

    def compile(self) -> "Simulation":
        """Compile (or load from cache) the step loop now, without stepping (for timings)."""
        self._set_threads()
        self._call_advance(0, False, np.zeros((1, 3)))
        return self

    # ------------------------------------------------------------------ guards
    def _check(self, where):
        status = self._status
        if not status[:, 0].any():
            return
        c = int(np.flatnonzero(status[:, 0])[0])
        code, row, other = (int(v) for v in status[c])
        status[:] = 0
        st = self.state
        bead = int(st.ids[row])
        k = st.partner.shape[1]
        if code == _contact.OVERFLOW:
            reason = (f"more than K = {k} contacts on bead {bead}; raise "
                      "Integration.max_contacts")
        elif code == _contact.OVERLAP:
            if other >= 0:
                d = st.positions[row] - st.positions[other]
                d -= self._len * np.round(d / self._len) * self._periodic
                delta = st.radii[row] + st.radii[other] - float(np.sqrt(d @ d))
                frac = delta / min(st.radii[row], st.radii[other])
                what = f"bead {int(st.ids[other])}"
            else:
                w = -1 - other
                wl = self.box.walls[w]
                gap = wl.side * (st.positions[row, wl.axis] - wl.position)
                frac = (st.radii[row] - gap) / st.radii[row]
                what = f"wall {w} ({_AXES[wl.axis]} = {wl.position:g} m)"
            reason = (f"bead {bead} overlaps {what} by {frac:.3g} of the radius "
                      f"(> max_overlap_fraction {self.integration.max_overlap_fraction:g}); "
                      "lower dt or check the scene")
        elif code == _contact.COINCIDENT:
            reason = f"beads {bead} and {int(st.ids[other])} have coincident centres"
        elif code == _integrate.NON_FINITE:
            reason = f"bead {bead} has a non-finite {_AXES[other]} position or velocity"
        elif code == _integrate.OUTSIDE:
            reason = (f"bead {bead} left the box along {_AXES[other]}: "
                      f"{st.positions[row, other]:.6g} m not in "
                      f"[{self._lo[other]:g}, {self._hi[other]:g}] m")
        else:  # pragma: no cover - kernels only emit the codes above
            reason = f"kernel status {code} on bead {bead}"
        self._fail(reason)

    def _fail(self, reason: str):
        directory = self.checkpoint_dir or tempfile.gettempdir()
        os.makedirs(directory, exist_ok=True)
        path = os.path.join(directory, f"twin-guard-step{self.step}-{os.getpid()}.npz")
        try:
            self.save_checkpoint(path)
            where = f"state saved to {path}"
        except Exception as error:  # the guard message matters more than the file
            where = f"no checkpoint ({error})"
        when = ("initial state" if getattr(self, "_in_setup", False)
                else f"step {self.step + 1} (t = {self.time + self.integration.dt:.6g} s)")
        raise SimulationError(f"{when}: {reason}; {where}")

    # ------------------------------------------------------------------ read-out
    def _original(self, a: np.ndarray) -> np.ndarray:
        out = np.empty_like(a)
        out[self.state.ids] = a
        return out

    @property
    def n(self) -> int:
        """Number of beads."""
        return self.state.n

    @property
    def positions(self) -> np.ndarray:
        """Bead centres [m], (N, 3), input order (periodic axes wrapped into the box)."""
        x = self._original(self.state.positions)
        for a in range(3):
            if self.box.periodic[a]:
                x[:, a] = self._lo[a] + np.mod(x[:, a] - self._lo[a], self._len[a])
        return x

    @property
    def velocities(self) -> np.ndarray:
        """Velocities [m/s], (N, 3), input order."""
        return self._original(self.state.velocities)

    @property
    def angular_velocities(self) -> np.ndarray:
        """Angular velocities [rad/s], (N, 3), input order."""
        return self._original(self.state.angular_velocities)

    @property
    def forces(self) -> np.ndarray:
        """Forces of the last evaluation [N], (N, 3), input order."""
        return self._original(self.state.forces)

    @property
    def radii(self) -> np.ndarray:
        """Radii [m], (N,), input order."""
        return self._original(self.state.radii)

    @property
    def species(self) -> np.ndarray:
        """Species index, (N,), input order."""
        return self._original(self.state.species)

    @property
    def frozen(self) -> np.ndarray:
        """True for frozen (wall-roughness) beads, (N,), input order."""
        return self._original(self.state.inv_mass == 0.0)

    def kinetic_energy(self) -> tuple[float, float]:
        """(translational, rotational) kinetic energy of the free beads [J]."""
        st = self.state
        return _integrate.kinetic_energy(st.velocities, st.angular_velocities, st.mass,
                                         st.inv_inertia)

    def contact_pairs(self) -> np.ndarray:
        """(P, 2) int64 input indices (i, j) of bead pairs in contact at the last step."""
        st = self.state
        rows, slots = np.nonzero(st.partner >= 0)
        pairs = np.stack([st.ids[rows], st.ids[st.partner[rows, slots]]], axis=1)
        return np.sort(pairs, axis=1)

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path) -> os.PathLike:
        """Write everything needed for a bitwise resume (see :mod:`twin.checkpoint`)."""
        from .checkpoint import save_checkpoint
        return save_checkpoint(self, path)

    @classmethod
    def load_checkpoint(cls, path, *, gravity=None, checkpoint_dir=None,
                        threads=None) -> "Simulation":
        """Resume from a checkpoint; pass ``gravity`` if the run used a callable
        (``threads`` continues with another thread count, no longer bitwise)."""
        from .checkpoint import load_checkpoint
        return load_checkpoint(path, gravity=gravity, checkpoint_dir=checkpoint_dir,
                               threads=threads)

    def engine_arrays(self) -> dict[str, np.ndarray]:
        """Engine-side arrays a bitwise resume needs (neighbour list, buffers, counters)."""
        return {"nbr_start": self._nbr_start, "nbr_list": self._nbr_list,
                "nbr_slot": self._nbr_slot, "chunk_bounds": self._chunk_bounds,
                "xref": self._xref,
                "counters": np.array([self.step, self.n_rebuilds], np.int64),
                "time": np.array([self.time])}
