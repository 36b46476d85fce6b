"""Hard cases of the issue: 0.4 size ratio packing, 5 m/s wall impacts, the 180-degree turn
with beads piled against an end cap, a pile resting at 60 degrees for 10 s; no bead ever
leaves the tube (the engine's guard would stop the run, and we check the box as well)."""
import math

import numpy as np
import pytest

from twin.config import Integration, Material, Tube
from twin.engine import Simulation
from twin.scenes import random_packing

MAT = Material(restitution=0.5, youngs_modulus=3e7, friction=0.3)
TUBE = Tube(length=0.03, side=0.018, screen=Material(restitution=0.5, youngs_modulus=3e7,
                                                      friction=0.6),
            side_wall=MAT, end_cap=MAT)
G = 9.81


def inside(sim, tube=TUBE):
    x, r = sim.positions, sim.radii
    h = 0.5 * tube.side
    lo = np.array([0.0, -h, -h])
    hi = np.array([tube.length, h, h])
    # centres inside, and no wall overlap beyond the guard's fraction
    return bool(np.all(x - r[:, None] * 0.2 >= lo - r[:, None]) and np.all(x <= hi))


def max_pair_overlap_fraction(sim):
    x, r = sim.positions, sim.radii
    worst = 0.0
    for i, j in sim.contact_pairs():
        delta = r[i] + r[j] - np.linalg.norm(x[i] - x[j])
        worst = max(worst, delta / min(r[i], r[j]))
    return worst


def tilted(tilt_deg, turn=0.0):
    """Gravity tilted by tilt_deg towards the x = 0 end cap, turned by ``turn`` [rad] about x."""
    t = math.radians(tilt_deg)
    gx, gz = -G * math.sin(t), -G * math.cos(t)
    return np.array([gx, -gz * math.sin(turn), gz * math.cos(turn)])


def test_size_ratio_04_dense_packing_settles_safely():
    # 1:1 by volume, d_small / d_large = 0.4: about 15 small beads per large one.
    scene = random_packing(box=TUBE, n_large=24, size_ratio=0.4, materials=[MAT, MAT], seed=5,
                           dt=4e-6)
    assert scene.extra["n_small"] == 375
    sim = scene.simulation()
    z0 = sim.positions[:, 2].mean()
    sim.run(15000)  # 60 ms: the loose packing collapses into a dense bed
    assert inside(sim)
    assert sim.positions[:, 2].mean() < z0 - 1e-4
    # Hertz: a bed 1 cm deep loads a contact with ~0.01 N, d/r ~ 1 %; 5 % is a wide margin.
    assert max_pair_overlap_fraction(sim) < 0.05
    small = sim.species == 0
    pairs = sim.contact_pairs()
    mixed = small[pairs[:, 0]] != small[pairs[:, 1]]
    assert len(pairs) > 150 and mixed.sum() > 25  # small beads really touch large ones


@pytest.mark.parametrize("axis, sign", [(0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)])
def test_bead_fired_at_5_m_per_s_at_every_wall_rebounds(axis, sign):
    # A 3 mm bead at 5 m/s: peak overlap (15 m v^2 / (16 Y* sqrt(R)))^(2/5) = 0.15 mm = 10 % of
    # R (below the guard's 20 %); e stays 0.5 for this damping at any speed; dt = 1e-6
    # resolves the 120 us contact (e converges as (dt/t_c)^2: 0.1 %; allow 1 %).
    x = np.array([0.015, 0.0, 0.0])
    v = np.zeros(3)
    v[axis] = 5.0 * sign
    v[(axis + 1) % 3] = 0.5  # a little obliquity
    sim = Simulation([x], [0.0015], materials=MAT, box=TUBE, velocities=[v], gravity=(0, 0, 0),
                     integration=Integration(dt=1e-6, max_speed=5.0))
    span = (TUBE.length if axis == 0 else TUBE.side) / 2 - 0.0015
    sim.run(int(span / 5.0 / 1e-6) + 400)
    assert inside(sim)
    assert sim.velocities[0, axis] * sign < 0.0  # it came back
    assert -sim.velocities[0, axis] * sign / 5.0 == pytest.approx(0.5, rel=0.01)


def settled_pile(n=150, seed=1):
    scene = random_packing(box=TUBE, n_large=n, materials=[MAT, MAT], seed=seed, dt=1e-5)
    scene.gravity = tilted(60.0)
    sim = scene.simulation()
    sim.run(8000)  # 80 ms: the beads slide down the 60-degree floor into the x = 0 cap
    return scene, sim


def test_turn_180_about_the_tube_axis_with_beads_against_an_end_cap(tmp_path):
    # Tilt 60 degrees towards the x = 0 cap, then turn gravity 180 degrees about x in 50 ms
    # (the rotate step of the protocol, resumed from a checkpoint with the schedule), then
    # let it settle: the pile moves from the bottom screen (z < 0) to the top one (z > 0)
    # and towards the cap. (A pile filling the whole cross-section jams instead: wall
    # friction holds the plug, as Janssen's effect predicts; 60 beads do not fill it.)
    scene, sim = settled_pile(60)
    assert sim.positions[:, 2].mean() < -0.005
    t0, duration = sim.time, 0.05
    times = np.linspace(t0, t0 + duration, 51)
    vectors = np.array([tilted(60.0, math.pi * (t - t0) / duration) for t in times])
    path = sim.save_checkpoint(tmp_path / "pile.npz")
    turned = Simulation.load_checkpoint(path, gravity=(times, vectors))
    turned.run(5000)
    ke_turning = sum(turned.kinetic_energy())
    turned.run(20000)
    assert inside(turned)
    assert turned.positions[:, 2].mean() > 0.002        # now on the other screen wall
    assert turned.positions[:, 0].mean() < 0.006        # piled against the x = 0 cap
    assert sum(turned.kinetic_energy()) < 1e-2 * ke_turning   # at rest again
    assert max_pair_overlap_fraction(turned) < 0.05


@pytest.mark.slow
def test_pile_at_60_degrees_rests_for_10_s_without_creep_or_energy_gain():
    scene, sim = settled_pile(n=100, seed=2)
    sim.run(122000)  # settle 1.3 s in all (this pile avalanches once, between 0.3 and 0.8 s)
    g = tilted(60.0)
    m = sim.state.mass

    def energy(s):
        # kinetic + gravitational (-m g . x); elastic energy is bounded and tiny (d ~ 1 um)
        return sum(s.kinetic_energy()) - float((m[:, None] * s.state.positions * g).sum())
    x0, e0 = sim.positions, energy(sim)
    ke0 = sum(sim.kinetic_energy())
    sim.run(1_000_000)  # 10 s
    assert inside(sim)
    # no creep: no bead moves by more than 1 % of a diameter in 10 s
    assert np.abs(sim.positions - x0).max() < 0.03e-3
    # no energy gain: the mechanical energy can only fall (dissipative contacts); the
    # elastic energy not counted here is < N * 8/15 Y* sqrt(R*) d^(5/2) ~ 1e-10 J.
    assert energy(sim) <= e0 + 1e-9
    assert sum(sim.kinetic_energy()) <= max(ke0, 1e-12)


@pytest.mark.parametrize("ratio", [1.0, 0.4])
def test_random_packing_has_no_overlaps_and_the_right_mix(ratio):
    scene = random_packing(box=TUBE, n_large=20, size_ratio=ratio, materials=[MAT, MAT], seed=9)
    x, r = scene.positions, scene.radii
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(x))
    assert np.all(d >= r[:, None] + r[None, :] - 1e-15)
    h = TUBE.side / 2
    assert np.all(np.abs(x[:, 1:]) <= h - r[:, None]) and np.all(x[:, 0] >= r)
    small = scene.species == 0
    if ratio < 1:  # 1:1 by volume
        assert (r[small] ** 3).sum() == pytest.approx((r[~small] ** 3).sum(), rel=0.01)
