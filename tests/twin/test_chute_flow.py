"""Slow validation: steady flow down a rough incline has Bagnold's velocity profile.

Silbert et al. (2001, Phys. Rev. E 64, 051302) simulated monodisperse frictional spheres
(mu = 0.5, e = 0.88) flowing down a rough, periodic incline; in the bulk of a steady flow the
downhill velocity is v(h) = v_s (1 - (1 - h/H)^(3/2)) (Bagnold rheology), with the solid fraction
uniform away from the base and the free surface. The twin does the same with Hertz-Mindlin
3 mm beads (Table II stiffness and density, Silbert's friction and restitution): a periodic
10 d x 5 d cell tilted to 24 degrees, a rough base of frozen beads on a wall, ~20 d of flowing
beads. The exponent fitted to the time-averaged bulk profile must be 1.5 +- 0.15 (issue 4).

Measured (2026-12-13, 1 thread, fixed seeds, so bitwise reproducible): p = 1.526, phi in the bulk
0.566-0.573, mean speed 0.594 then 0.618 m/s over the two halves of the window. Caveat: the
exponent is determined only to about +-0.1 by this 40 tau window. The two halves alone give 1.43
and 1.64, and the same set-up on a 10 d x 10 d cell gives p = 1.362 (speeds 0.567 / 0.578 m/s,
inside the band but near its edge). The flow still creeps (~0.1 % per tau) after 150 tau, so
an engine change that moves the chaotic trajectory can move p by ~0.1. A longer window or a
wider cell (2-4x the cost) would tighten it.
"""
import math

import numpy as np
import pytest

from twin.analysis import fit_bagnold_exponent, percentile_nearest_rank, solid_fraction_profile
from twin.analysis import velocity_profile
from twin.config import Box, Integration, Material, Wall
from twin.engine import Simulation

D = 0.003  # bead diameter [m]
BEADS = Material(restitution=0.88, youngs_modulus=3.0e7, poisson_ratio=0.33, density=1000.0,
                 friction=0.5)
TILT_DEG = 24.0
LENGTH, WIDTH = 10 * D, 5 * D  # periodic cell along and across the flow [m]
DEPTH_D = 20  # flowing layer thickness in diameters
TAU = math.sqrt(D / 9.81)  # [s]
DT = 1.0e-5  # [s], 21 % of the Rayleigh time (as the reference scene)
SETTLE_TAU, AVERAGE_TAU, SAMPLES = 150.0, 40.0, 80
THREADS = 1


def rough_base(rng, attempts=20000):
    """Frozen beads on the wall: a jammed random sequential packing of d-disks in the periodic
    x-y plane (coverage ~0.55), each raised by a random 0 to d/2, so the base is disordered
    (an ordered base lets the first layer crystallise and slip)."""
    centres = np.zeros((0, 2))
    box = np.array([LENGTH, WIDTH])
    for xy in rng.uniform(0.0, 1.0, size=(attempts, 2)) * box:
        delta = centres - xy
        delta -= box * np.round(delta / box)
        if not np.any(np.einsum("ij,ij->i", delta, delta) < D * D):
            centres = np.vstack([centres, xy])
    heights = D / 2 + rng.uniform(0.0, D / 2, size=len(centres))
    return np.column_stack([centres, heights])


def chute(seed=7):
    """Frozen rough base on the z = 0 wall, then a loose jittered lattice of flowing beads."""
    wall = Wall(axis=2, position=0.0, side=1, material=BEADS)
    box = Box(lo=(0.0, 0.0, 0.0), hi=(LENGTH, WIDTH, 80 * D), periodic=(True, True, False),
              walls=(wall,))
    rng = np.random.default_rng(seed)
    base = rough_base(rng)
    pitch = 1.1 * D
    nx, ny = int(LENGTH // pitch), int(WIDTH // pitch)
    # 20 d of flowing beads at solid fraction ~0.57: N = 0.57 * 20 d * L W / (pi d^3 / 6)
    n_flow = int(round(0.57 * DEPTH_D * D * LENGTH * WIDTH / (math.pi * D ** 3 / 6)))
    layers = -(-n_flow // (nx * ny))
    k, j, i = np.meshgrid(np.arange(layers), np.arange(ny), np.arange(nx), indexing="ij")
    sites = np.stack([(i.ravel() + 0.5) * LENGTH / nx, (j.ravel() + 0.5) * WIDTH / ny,
                      2.2 * D + k.ravel() * pitch], axis=1)[:n_flow]
    sites[:, :2] += rng.uniform(-0.04 * D, 0.04 * D, size=(n_flow, 2))
    positions = np.vstack([base, sites])
    frozen = np.r_[np.ones(len(base), bool), np.zeros(n_flow, bool)]
    velocities = np.zeros_like(positions)
    velocities[~frozen] = rng.uniform(-0.01, 0.01, size=(n_flow, 3))
    angle = math.radians(TILT_DEG)
    gravity = (9.81 * math.sin(angle), 0.0, -9.81 * math.cos(angle))
    sim = Simulation(positions, np.full(len(positions), D / 2), materials=[BEADS], box=box,
                     frozen=frozen, velocities=velocities, gravity=gravity,
                     integration=Integration(dt=DT, skin=0.1 * D, threads=THREADS))
    return sim, frozen, float(base[:, 2].mean() + D / 2)


@pytest.fixture(scope="module")
def steady_flow():
    sim, frozen, base_top = chute()
    sim.run(int(SETTLE_TAU * TAU / DT))
    every = int(AVERAGE_TAU * TAU / DT / SAMPLES)
    snapshots = []
    for _ in range(SAMPLES):
        sim.run(every)
        snapshots.append((sim.positions[~frozen], sim.velocities[~frozen]))
    return snapshots, base_top


@pytest.mark.slow
def test_bulk_velocity_profile_has_bagnold_exponent(steady_flow):
    snapshots, base_top = steady_flow
    heights = np.concatenate([x[:, 2] for x, _ in snapshots]) - base_top
    downhill = np.concatenate([v[:, 0] for _, v in snapshots])
    # Free surface: the 99th-percentile centre plus a radius (H_99 of the bench README).
    flow_height = float(np.mean([percentile_nearest_rank(x[:, 2], 0.99) for x, _ in snapshots])
                        + D / 2 - base_top)
    assert flow_height == pytest.approx(DEPTH_D * D, rel=0.15)
    edges = np.arange(0.0, flow_height + 1e-12, 0.5 * D)
    centres, mean, counts = velocity_profile(heights, downhill, edges)
    # Bulk: 2 d above the base (layering at the rough base) to 3 d below the surface (dilute
    # saltating layer), the range over which Silbert et al. fit Bagnold's profile.
    bulk = (centres > 2 * D) & (centres < flow_height - 3 * D) & (counts > 0)
    # The rough base allows no slip (v at the base is ~2 % of v_s), so v(0) = 0 as in the
    # Silbert form v_s (1 - (1 - h/H)^p).
    fit = fit_bagnold_exponent(centres[bulk], mean[bulk], flow_height)
    print(f"chute: H={flow_height / D:.2f} d, p={fit.exponent:.4f}, "
          f"v_s={fit.surface_velocity:.4f} m/s, rms={fit.rms_residual:.4f} m/s")
    assert fit.surface_velocity > 5 * math.sqrt(9.81 * D)  # it flows, and fast (~6 sqrt(g d))
    assert fit.exponent == pytest.approx(1.5, abs=0.15)


@pytest.mark.slow
def test_flow_is_steady_over_the_averaging_window(steady_flow):
    # From rest the flow approaches its steady speed over ~150 tau (H^2 / viscosity); after
    # that the mean speed drifts by < 0.1 % per tau plus ~2 % fluctuations between snapshots.
    snapshots, _ = steady_flow
    speeds = np.array([v[:, 0].mean() for _, v in snapshots])
    first, second = speeds[: SAMPLES // 2].mean(), speeds[SAMPLES // 2:].mean()
    print(f"chute: mean downhill speed {first:.4f} then {second:.4f} m/s")
    assert second == pytest.approx(first, rel=0.06)


@pytest.mark.slow
def test_solid_fraction_is_uniform_in_the_bulk(steady_flow):
    snapshots, base_top = steady_flow
    box = (LENGTH, WIDTH)
    surface = np.mean([percentile_nearest_rank(x[:, 2], 0.99) for x, _ in snapshots])
    edges = base_top + np.arange(3 * D, surface - base_top - 4 * D + 1e-12, 2 * D)
    profiles = np.array([solid_fraction_profile(x, D / 2, box, edges) for x, _ in snapshots])
    phi = profiles.mean(axis=0)
    print(f"chute: phi per 2 d slab {np.round(phi, 4).tolist()}")
    # Steady Bagnold flow has a depth-independent solid fraction (Silbert et al.: ~0.55-0.6 at
    # 24 degrees). The sampling error of a 2 d slab of ~60 beads averaged over 60 snapshots is
    # well under 1 %; 3 % allows for the weak I-dependence near the surface.
    assert 0.5 < phi.mean() < 0.62
    assert np.abs(phi / phi.mean() - 1.0).max() < 0.03
