"""Ready-made scenes: the reference bench scene, single collisions, random packings.

``reference_scene(n)`` reproduces ``/work/shared/bench/gen_init.py`` exactly (same lattice,
same ``random.Random(20240601)`` stream), so that the twin and LIGGGHTS start from the same
numbers. Collision set-ups copy ``in.collision_liggghts``.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

import numpy as np

from .config import Box, Integration, Material, Tube, Wall
from .errors import SimulationError

__all__ = ["Scene", "reference_scene", "bidisperse_reference_scene",
           "collision_scene", "random_packing",
           "frozen_bead_layer", "REFERENCE_MATERIAL"]

#: Particle and wall material of the bench scene (bench README).
REFERENCE_MATERIAL = Material(restitution=0.5, youngs_modulus=3.0e7, poisson_ratio=0.33,
                              density=1000.0, friction=0.3)

_REF_BOX_XY = 0.06
_REF_SITES = 18
_REF_DIAMETER = 0.003
_REF_VAMP = 0.05
_REF_SEED = 20240601
_REF_ZHI = 0.24


@dataclass(kw_only=True)
class Scene:
    """Inputs of a :class:`twin.engine.Simulation` (SI units).

    Attributes
    ----------
    positions : ndarray (N, 3) [m]; radii : ndarray (N,) [m]; velocities : ndarray (N, 3)
    [m/s]; angular_velocities : ndarray (N, 3) [rad/s]; species : ndarray (N,) int;
    frozen : ndarray (N,) bool; materials : list of Material; box : Box;
    gravity : vector [m/s^2] or schedule; integration : Integration.
    """

    positions: np.ndarray
    radii: np.ndarray
    materials: list
    box: Box
    integration: Integration
    velocities: np.ndarray | None = None
    angular_velocities: np.ndarray | None = None
    species: np.ndarray | None = None
    frozen: np.ndarray | None = None
    gravity: object = (0.0, 0.0, -9.81)
    extra: dict = field(default_factory=dict)

    def simulation(self, **integration_changes):
        """Build the Simulation; keyword arguments replace Integration fields."""
        from .engine import Simulation
        integration = replace(self.integration, **integration_changes)
        return Simulation(self.positions, self.radii, materials=self.materials, box=self.box,
                          integration=integration, species=self.species,
                          velocities=self.velocities,
                          angular_velocities=self.angular_velocities, frozen=self.frozen,
                          gravity=self.gravity)


def reference_rows(n_particles: int, sites: int = _REF_SITES
                   ) -> list[tuple[int, float, float, float, float, float, float]]:
    """(id, x, y, z, vx, vy, vz) rows exactly as gen_init.py computes them (``sites`` = 18;
    other values widen the box at the same lattice spacing, for scaling runs)."""
    per_layer = sites * sites
    s = _REF_BOX_XY / _REF_SITES
    rng = random.Random(_REF_SEED)
    rows = []
    for n in range(n_particles):
        k, r = divmod(n, per_layer)
        j, i = divmod(r, sites)
        x, y, z = (i + 0.5) * s, (j + 0.5) * s, (k + 0.5) * s
        vx = rng.uniform(-_REF_VAMP, _REF_VAMP)
        vy = rng.uniform(-_REF_VAMP, _REF_VAMP)
        vz = rng.uniform(-_REF_VAMP, _REF_VAMP)
        rows.append((n + 1, x, y, z, vx, vy, vz))
    return rows


def reference_scene(n_particles: int = 20000, *, dt: float = 1.0e-5, threads: int = 1,
                    sites: int = _REF_SITES) -> Scene:
    """The bench scene: a loose simple-cubic lattice settling on a wall (bench README).

    Box x, y in [0, 0.06) periodic, z in [0, 0.24] with a wall at z = 0 (open top);
    d = 3 mm, the REFERENCE_MATERIAL, g = 9.81 m/s^2 in -z, dt = 1e-5 s (21 % of the
    Rayleigh time, accepted by the default 25 % limit), skin 0.3 mm. ``sites`` other than
    18 widens the box (sites x 3.333 mm) for throughput-versus-N runs; 18 is gen_init.py's.
    """
    if not (isinstance(sites, int) and sites >= 3):
        raise SimulationError(f"sites must be an int >= 3, got {sites!r}")
    per_layer = sites * sites
    n_layers = -(-n_particles // per_layer)
    s = _REF_BOX_XY / _REF_SITES
    side = sites * s
    if n_particles < 1 or (n_layers - 1 + 0.5) * s + _REF_DIAMETER >= _REF_ZHI:
        raise SimulationError(f"n_particles must be in [1, {int(_REF_ZHI / s - 1.5) * per_layer}]"
                              f" for a box of {sites} x {sites} sites, got {n_particles}")
    rows = np.array(reference_rows(n_particles, sites), dtype=np.float64)
    box = Box(lo=(0.0, 0.0, 0.0), hi=(side, side, _REF_ZHI),
              periodic=(True, True, False),
              walls=(Wall(axis=2, position=0.0, side=1, material=REFERENCE_MATERIAL),))
    return Scene(positions=rows[:, 1:4].copy(), radii=np.full(n_particles, 0.5 * _REF_DIAMETER),
                 velocities=rows[:, 4:7].copy(), materials=[REFERENCE_MATERIAL], box=box,
                 integration=Integration(dt=dt, skin=0.0003, threads=threads),
                 gravity=(0.0, 0.0, -9.81))


def collision_scene(case: str, *, speed: float = 1.0, dt: float = 1.0e-7,
                    material: Material = REFERENCE_MATERIAL, allow_unsafe_dt: bool = False
                    ) -> Scene:
    """A single impact of ``in.collision_liggghts``, no gravity.

    case "wall": a 3 mm sphere 10 um above the z = 0 wall moving at -speed in z;
    "oblique": the same with vx = +speed (45 degrees); "pair": two spheres 10 um apart
    along x approaching head-on at +-speed/2 (relative speed ``speed`` [m/s]).
    """
    r = 0.5 * _REF_DIAMETER
    integration = Integration(dt=dt, skin=0.0003, max_speed=max(speed, 1e-3),
                              allow_unsafe_dt=allow_unsafe_dt)
    if case in ("wall", "oblique"):
        box = Box(lo=(-0.02, -0.02, 0.0), hi=(0.02, 0.02, 0.02),
                  walls=(Wall(axis=2, position=0.0, side=1, material=material),))
        v = [[speed if case == "oblique" else 0.0, 0.0, -speed]]
        return Scene(positions=np.array([[0.0, 0.0, r + 1e-5]]), radii=np.array([r]),
                     velocities=np.array(v), materials=[material], box=box,
                     integration=integration, gravity=(0.0, 0.0, 0.0))
    if case == "pair":
        box = Box(lo=(-0.02, -0.02, 0.0), hi=(0.02, 0.02, 0.02))
        x0 = r + 5e-6
        return Scene(positions=np.array([[-x0, 0.0, 0.01], [x0, 0.0, 0.01]]),
                     radii=np.array([r, r]),
                     velocities=np.array([[0.5 * speed, 0.0, 0.0], [-0.5 * speed, 0.0, 0.0]]),
                     materials=[material], box=box, integration=integration,
                     gravity=(0.0, 0.0, 0.0))
    raise SimulationError(f"case must be 'wall', 'pair' or 'oblique', got {case!r}")


def random_packing(*, box: Box | Tube, n_large: int, size_ratio: float = 1.0,
                   large_diameter: float = 0.003, volume_ratio: float = 1.0,
                   materials: list | None = None, seed: int = 0, fill_height: float | None = None,
                   dt: float | None = None, threads: int = 1, n_small: int | None = None) -> Scene:
    """A random, non-overlapping bidisperse packing (species 0 small, 1 large).

    ``n_small = round(volume_ratio * n_large / size_ratio^3)`` beads of diameter
    ``size_ratio * large_diameter`` [m] (1:1 by volume by default). The box is cut into
    cubic sites of pitch 1.02 large diameters, filled from the bottom up (up to
    ``fill_height`` [m] above ``box.lo[2]`` if given); a site holds one large bead or a
    sub-lattice of small ones, each jittered within its free space. Species 0 is colour A
    (small), species 1 colour B (large). Raises SimulationError if the beads do not fit.
    """
    if not 0.0 < size_ratio <= 1.0:
        raise SimulationError(f"size_ratio must be in (0, 1], got {size_ratio!r}")
    box = box.to_box() if isinstance(box, Tube) else box
    rng = np.random.default_rng(seed)
    r_large = 0.5 * large_diameter
    r_small = size_ratio * r_large
    if n_small is None:
        n_small = int(round(volume_ratio * n_large / size_ratio ** 3)) if size_ratio < 1 else 0
    lo = np.array(box.lo, dtype=float)
    hi = np.array(box.hi, dtype=float)
    if fill_height is not None:
        hi[2] = min(hi[2], lo[2] + fill_height)
    pitch = 2.0 * r_large * 1.02
    axes = []
    for a in range(3):
        if box.periodic[a]:
            count = int(math.floor((hi[a] - lo[a]) / pitch))
            axes.append(lo[a] + (np.arange(count) + 0.5) * (hi[a] - lo[a]) / count)
        else:
            axes.append(np.arange(lo[a] + 0.5 * pitch, hi[a] - 0.5 * pitch + 1e-12, pitch))
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    sites = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    sites = sites[np.lexsort((sites[:, 1], sites[:, 0], sites[:, 2]))]  # bottom layers first
    sub = max(1, int(math.floor(pitch / (2.0 * r_small * 1.02))))
    per_site = sub ** 3
    n_small_sites = -(-n_small // per_site) if n_small else 0
    n_sites = n_large + n_small_sites
    if n_sites > len(sites):
        raise SimulationError(f"{n_large + n_small} beads do not fit in the box below "
                              f"z = {hi[2]:.4g} m: need {n_sites} sites, have {len(sites)}")
    kinds = np.r_[np.ones(n_large, np.int64), np.zeros(n_small_sites, np.int64)]
    kinds = kinds[rng.permutation(n_sites)]
    positions, radii, species = [], [], []
    sub_pitch = pitch / sub
    offsets = (np.stack(np.meshgrid(*[np.arange(sub)] * 3, indexing="ij"), -1).reshape(-1, 3)
               + 0.5) * sub_pitch - 0.5 * pitch
    small_left = n_small
    for site, kind in zip(sites[:n_sites], kinds):
        if kind == 1:
            jitter = 0.45 * (pitch - 2.0 * r_large)
            positions.append(site + rng.uniform(-jitter, jitter, 3))
            radii.append(r_large)
            species.append(1)
        else:
            take = min(per_site, small_left)
            small_left -= take
            jitter = 0.45 * (sub_pitch - 2.0 * r_small)
            for off in offsets[:take]:
                positions.append(site + off + rng.uniform(-jitter, jitter, 3))
                radii.append(r_small)
                species.append(0)
    positions = np.array(positions)
    if materials is None:
        materials = [Material(restitution=0.5), Material(restitution=0.5)]
    if dt is None:
        from .timestep import time_step_limit
        radii_by_species = [r_small, r_large]
        dt = 0.5 * time_step_limit(radii_by_species, materials[:2], Integration(dt=1.0))[0]
    return Scene(positions=positions, radii=np.array(radii), species=np.array(species),
                 materials=list(materials), box=box,
                 integration=Integration(dt=dt, threads=threads), gravity=(0.0, 0.0, -9.81),
                 extra={"n_small": n_small, "n_large": n_large})


def bidisperse_reference_scene(n_particles: int = 20000, *, size_ratio: float = 0.4,
                               dt: float = 1e-5, seed: int = 0) -> Scene:
    """The reference box (x, y periodic 0.06 m, wall at z = 0) with a 1:1-by-volume mixture
    of 3 mm and ``size_ratio`` x 3 mm beads of the reference material, about
    ``n_particles`` beads in all, settling from a random loose packing."""
    n_large = max(1, int(round(n_particles / (1.0 + 1.0 / size_ratio ** 3))))
    n_small = n_particles - n_large
    box = reference_scene(1).box
    scene = random_packing(box=box, n_large=n_large, n_small=n_small, size_ratio=size_ratio,
                           materials=[REFERENCE_MATERIAL, REFERENCE_MATERIAL], seed=seed, dt=dt)
    scene.integration = replace(scene.integration, skin=0.0003, allow_unsafe_dt=False)
    return scene


def frozen_bead_layer(*, box: Box, wall_index: int, diameter: float, seed: int = 0,
                      coverage: float = 0.8) -> np.ndarray:
    """Centres [m] (M, 3) of frozen beads lying on a wall (optional roughness).

    Beads of ``diameter`` [m] sit on the plane of ``box.walls[wall_index]`` on a square
    grid of pitch ``diameter / sqrt(coverage)`` with a random in-plane jitter, touching
    the wall. Pass them to a Simulation with ``frozen=True`` rows.
    """
    wall = box.walls[wall_index]
    rng = np.random.default_rng(seed)
    others = [a for a in range(3) if a != wall.axis]
    pitch = diameter / math.sqrt(coverage)
    grids = [np.arange(box.lo[a] + 0.5 * pitch, box.hi[a] - 0.5 * pitch + 1e-12, pitch)
             for a in others]
    u, v = np.meshgrid(*grids, indexing="ij")
    centres = np.zeros((u.size, 3))
    jit = 0.4 * (pitch - diameter)
    centres[:, others[0]] = u.ravel() + rng.uniform(-jit, jit, u.size)
    centres[:, others[1]] = v.ravel() + rng.uniform(-jit, jit, u.size)
    centres[:, wall.axis] = wall.position + wall.side * 0.5 * diameter
    return centres
