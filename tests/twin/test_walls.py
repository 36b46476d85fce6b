"""Sphere-plane walls of the tube: Hertz equilibrium, inward push, per-wall friction, roughness."""
import math

import numpy as np
import pytest

from twin.config import Integration, Material, Tube
from twin.engine import Simulation
from twin.timestep import effective_modulus

R = 0.0015
MAT = Material(restitution=0.5, youngs_modulus=3e7, friction=0.3)
Y_STAR = effective_modulus(MAT, MAT)
MASS = 1000.0 * 4 / 3 * math.pi * R ** 3
K_WALL = 4.0 / 3.0 * Y_STAR * math.sqrt(R)  # F = K d^(3/2), R* = R


def tube(**materials):
    return Tube(length=0.03, side=0.018, **{k: materials.get(k, MAT)
                                           for k in ("screen", "side_wall", "end_cap")})


def test_resting_bead_sinks_to_hertz_equilibrium():
    # m g = K d^(3/2): d_eq = (m g / K)^(2/3) = 2.08 um; e = 0.5 damps the bounce in ~10 t_c.
    d_eq = (MASS * 9.81 / K_WALL) ** (2.0 / 3.0)
    t = tube()
    sim = Simulation([[0.015, 0.0, -0.009 + R]], [R], materials=MAT, box=t,
                     integration=Integration(dt=1e-5), gravity=(0, 0, -9.81))
    sim.run(3000)
    overlap = -0.009 + R - sim.positions[0, 2]
    assert overlap == pytest.approx(d_eq, rel=1e-6)
    assert abs(sim.velocities[0, 2]) < 1e-9


@pytest.mark.parametrize("axis, side", [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)])
def test_every_tube_wall_pushes_inward_with_hertz_force(axis, side):
    # A bead overlapping one wall by 1 um at rest: F = K d^(3/2) along the inward normal.
    t = tube()
    lo = np.array([0.0, -0.009, -0.009])
    hi = np.array([0.03, 0.009, 0.009])
    x = 0.5 * (lo + hi)
    x[axis] = (lo[axis] + R - 1e-6) if side == 1 else (hi[axis] - R + 1e-6)
    sim = Simulation([x], [R], materials=MAT, box=t, gravity=(0, 0, 0),
                     integration=Integration(dt=1e-6))
    f = sim.forces[0]
    expected = np.zeros(3)
    expected[axis] = side * K_WALL * (1e-6) ** 1.5
    np.testing.assert_allclose(f, expected, rtol=1e-6, atol=1e-12 * abs(expected).max())


@pytest.mark.parametrize("wall, mu", [("screen", 0.6), ("side_wall", 0.2)])
def test_sliding_bead_feels_its_walls_friction(wall, mu):
    # A bead launched along x without spin slides with deceleration mu g until it rolls at
    # 5/7 v0 (t_roll = 2 v0 / (7 mu g)). The screen is the z walls, the side walls y.
    materials = {wall: Material(restitution=0.5, youngs_modulus=3e7, friction=mu)}
    t = tube(**materials)
    axis = 2 if wall == "screen" else 1
    d_eq = (MASS * 9.81 / K_WALL) ** (2.0 / 3.0)
    x = np.array([0.005, 0.0, 0.0])
    x[axis] = -0.009 + R - d_eq
    g = np.zeros(3)
    g[axis] = -9.81
    v0 = 0.1
    sim = Simulation([x], [R], materials=MAT, box=t, velocities=[[v0, 0, 0]], gravity=g,
                     integration=Integration(dt=1e-5))
    t_roll = 2 * v0 / (7 * mu * 9.81)
    half = int(round(0.5 * t_roll / 1e-5))
    sim.run(half)
    # Coulomb sliding: v = v0 - mu g t; the Mindlin spring's first steps stick (about
    # t_c = 1e-4 s of elastic loading), a 1e-4 s / t delay: 3 % tolerance.
    assert sim.velocities[0, 0] == pytest.approx(v0 - mu * 9.81 * sim.time, rel=0.03)
    sim.run(4 * half)
    assert sim.velocities[0, 0] == pytest.approx(5.0 / 7.0 * v0, rel=0.01)


def test_frozen_bead_roughness_holds_and_traps_a_rolling_bead():
    # A layer of frozen 3 mm beads on the bottom screen: a free bead launched along x on
    # it is stopped by the bumps (a flat wall would let it roll for ever without rolling
    # resistance), and it rests on top of the layer, never inside it.
    from twin.scenes import frozen_bead_layer
    t = tube()
    box = t.to_box()
    bottom = [w.axis == 2 and w.side == 1 for w in box.walls].index(True)
    layer = frozen_bead_layer(box=box, wall_index=bottom, diameter=0.003, seed=1, coverage=0.7)
    assert np.all(layer[:, 2] == -0.009 + 0.0015)
    free = np.array([[0.015, 0.0, -0.009 + 0.003 + 0.0015 + 1e-3]])
    x = np.vstack([layer, free])
    frozen = np.r_[np.ones(len(layer), bool), False]
    sim = Simulation(x, np.full(len(x), R), materials=MAT, box=t, frozen=frozen,
                     velocities=np.vstack([np.zeros_like(layer), [[0.05, 0.0, 0.0]]]),
                     gravity=(0, 0, -9.81), integration=Integration(dt=1e-5))
    sim.run(30000)
    np.testing.assert_array_equal(sim.positions[:-1], layer)
    # in a pocket of the layer: 1 to 1.6 mm above the frozen centres, clear of the wall
    assert -0.0075 + 0.001 < sim.positions[-1, 2] < -0.0075 + 0.0017
    assert np.linalg.norm(sim.velocities[-1]) < 1e-4


def test_rolling_resistance_decelerates_a_rolling_bead_at_five_sevenths_mu_r_g():
    # CDT torque mu_r R |F_n| against the spin of a rolling bead: with v = R w,
    # (m + I/R^2) dv/dt = -mu_r m g, so a = -(5/7) mu_r g. Without it (mu_r = 0) the bead
    # rolls for ever (bench README).
    mu_r = 0.05
    rough = Material(restitution=0.5, youngs_modulus=3e7, friction=0.3, rolling_friction=mu_r)
    t = tube(screen=rough)
    d_eq = (MASS * 9.81 / K_WALL) ** (2.0 / 3.0)
    v0 = 0.1
    sims = []
    for material in (rough, MAT):
        sim = Simulation([[0.005, 0.0, -0.009 + R - d_eq]], [R], materials=material,
                         box=tube(screen=material), velocities=[[v0, 0, 0]],
                         angular_velocities=[[0.0, v0 / (R - 0.5 * d_eq), 0.0]],
                         gravity=(0, 0, -9.81), integration=Integration(dt=1e-5))
        sim.run(10000)  # 0.1 s
        sims.append(sim)
    assert t.screen.rolling_friction == mu_r
    # 1 % of the 0.035 m/s change: the spring's small stick-slip transient at the start
    assert sims[0].velocities[0, 0] == pytest.approx(v0 - 5 / 7 * mu_r * 9.81 * 0.1, rel=0.01)
    assert sims[1].velocities[0, 0] == pytest.approx(v0, rel=1e-3)
