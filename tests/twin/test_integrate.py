"""Velocity Verlet: exact for constant forces; energy and momentum invariants of a gas."""
import math

import numpy as np
import pytest

from twin.config import Box, Integration, Material
from twin.engine import Simulation
from twin.kernels import integrate
from twin.timestep import effective_modulus


def test_free_flight_is_exact_parabola():
    # Constant force: velocity Verlet is exact, x = x0 + v0 t + g t^2 / 2 to round-off.
    box = Box(lo=(-1, -1, -1), hi=(1, 1, 1))
    mat = Material(restitution=0.5)
    v0 = np.array([[0.3, -0.2, 1.0]])
    w0 = np.array([[10.0, -5.0, 2.0]])
    g = np.array([1.0, -2.0, -9.81])
    sim = Simulation([[0.0, 0.0, 0.0]], [0.001], materials=mat, box=box, velocities=v0,
                     angular_velocities=w0, gravity=g,
                     integration=Integration(dt=1e-4, allow_unsafe_dt=True))
    sim.run(1000)
    t = sim.time
    np.testing.assert_allclose(sim.positions[0], v0[0] * t + 0.5 * g * t * t, rtol=1e-11,
                               atol=1e-14)
    # 2000 half kicks, each rounding by ~1e-16 m/s
    np.testing.assert_allclose(sim.velocities[0], v0[0] + g * t, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sim.angular_velocities[0], w0[0])  # no torque


def total_energy(sim, mat):
    """Kinetic + Hertz elastic energy 8/15 Y* sqrt(R*) d^(5/2) of the current contacts [J]."""
    et, er = sim.kinetic_energy()
    x, r = sim.positions, sim.radii
    length = np.array(sim.box.lengths)
    y = effective_modulus(mat, mat)
    u = 0.0
    for i, j in sim.contact_pairs():
        d = x[i] - x[j]
        d -= length * np.round(d / length)
        delta = r[i] + r[j] - math.sqrt(d @ d)
        u += 8.0 / 15.0 * y * math.sqrt(r[i] * r[j] / (r[i] + r[j])) * max(delta, 0.0) ** 2.5
    return et + er + u


def run_elastic_gas(make_gas, steps):
    sim = make_gas(64, restitution=1.0, friction=0.0, speed=0.5, dt=1e-6)
    mat = sim.materials[0]
    e0 = total_energy(sim, mat)
    collisions = 0

    def count(s):
        nonlocal collisions
        collisions += len(s.contact_pairs())
    sim.run(steps, callback=count, every=10)
    return e0, total_energy(sim, mat), collisions


def test_elastic_gas_conserves_energy_short(make_gas):
    # e = 1, mu = 0: the Hertz law is conservative; Verlet's energy error is bounded,
    # O((dt/t_c)^2) = (1e-6 / 1.5e-4)^2 = 4e-5 per contact at worst.
    e0, e1, contacts = run_elastic_gas(make_gas, 5000)
    assert contacts > 0
    assert e1 == pytest.approx(e0, rel=1e-4)


@pytest.mark.slow
def test_elastic_gas_conserves_energy_1e5_steps(make_gas):
    # The figure: 1e-4 relative over 1e5 steps.
    e0, e1, contacts = run_elastic_gas(make_gas, 100_000)
    assert contacts > 100
    assert e1 == pytest.approx(e0, rel=1e-4)


@pytest.mark.parametrize("threads", [1, 2])
def test_momentum_is_conserved_to_round_off(make_gas, threads):
    # Damped, frictional gas in a periodic box (no walls, no gravity): every pair force is
    # applied exactly antisymmetrically, so P changes only by summation round-off,
    # about 1e-16 of sum(m |v|) per step.
    sim = make_gas(125, restitution=0.5, friction=0.3, speed=1.0, dt=2e-6, threads=threads)
    p0 = (sim.state.mass[:, None] * sim.state.velocities).sum(axis=0)
    scale = (sim.state.mass[:, None] * np.abs(sim.state.velocities)).sum()
    sim.run(3000)
    assert len(sim.contact_pairs()) > 0 or sim.kinetic_energy()[0] < 0.99 * 0.5 * scale
    p1 = (sim.state.mass[:, None] * sim.state.velocities).sum(axis=0)
    assert np.abs(p1 - p0).max() <= 3000 * 1e-16 * scale


def test_kick_drift_compiled_equals_plain(rng):
    n = 30
    arrays = [rng.normal(size=(n, 3)) for _ in range(5)]
    inv = rng.uniform(1, 2, n)
    outs = []
    for fn in (integrate.kick_drift, integrate.kick_drift.py_func):
        a = [x.copy() for x in arrays]
        disp = np.zeros(2)
        status = np.zeros((2, 3), np.int64)
        fn(1e-3, a[0], a[1], a[2], a[3], a[4], inv, inv, a[0].copy() * 0, np.full(3, -10.0),
           np.full(3, 10.0), np.zeros(3, bool), disp, status)
        outs.append((a, disp, status))
    for x, y in zip(outs[0][0], outs[1][0]):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
