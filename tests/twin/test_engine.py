"""Simulation: guards with one-line errors and checkpoints, gravity forms, ordering, threads."""
import os
import re

import numpy as np
import pytest

from twin.config import Box, Integration, Material, Tube
from twin.engine import Gravity, Simulation
from twin.errors import SimulationError

MAT = Material(restitution=0.5, youngs_modulus=3e7)
R = 0.0015
OPEN = Box(lo=(-0.05, -0.05, -0.05), hi=(0.05, 0.05, 0.05))


def one_line_with_checkpoint(error):
    message = str(error.value)
    assert "\n" not in message
    path = re.search(r"state saved to (\S+\.npz)", message).group(1)
    assert os.path.exists(path)
    restored = Simulation.load_checkpoint(path)  # inspectable
    os.remove(path)
    return message, restored


def test_overlap_guard_names_both_beads(tmp_path):
    with pytest.raises(SimulationError) as error:
        Simulation([[0, 0, 0], [2 * R - 0.5 * R, 0, 0]], [R, R], materials=MAT, box=OPEN,
                   gravity=(0, 0, 0), integration=Integration(dt=1e-6),
                   checkpoint_dir=tmp_path)
    message, restored = one_line_with_checkpoint(error)
    assert message.startswith("initial state: bead 0 overlaps bead 1 by 0.5 of the radius")
    assert restored.n == 2


def test_wall_overlap_guard(tmp_path):
    # Approaching the wall at 5 m/s with a dt far above the limit (override): the bead
    # goes deep into the wall within one step and the guard stops it.
    sim = Simulation([[0.015, 0, -0.009 + R + 1e-6]], [R], materials=MAT,
                     box=Tube(length=0.03, side=0.018), gravity=(0, 0, 0),
                     velocities=[[0, 0, -5.0]], checkpoint_dir=tmp_path,
                     integration=Integration(dt=1e-4, allow_unsafe_dt=True))
    with pytest.raises(SimulationError) as error:
        sim.run(10)
    message, _ = one_line_with_checkpoint(error)
    assert "bead 0 overlaps wall 4 (z = -0.009 m)" in message


def test_bead_leaving_an_open_box_is_stopped(tmp_path):
    sim = Simulation([[0.0489995, 0, 0]], [R], materials=MAT, box=OPEN, gravity=(0, 0, 0),
                     velocities=[[1.0, 0, 0]], integration=Integration(dt=1e-5),
                     checkpoint_dir=tmp_path)
    with pytest.raises(SimulationError) as error:
        sim.run(1000)
    message, restored = one_line_with_checkpoint(error)
    assert "bead 0 left the box along x" in message
    assert sim.step == 100  # 1 mm at 1 m/s: the 101st step crosses x = 0.05


def test_non_finite_guard(tmp_path):
    sim = Simulation([[0, 0, 0]], [R], materials=MAT, box=OPEN, gravity=(0, 0, 0),
                     integration=Integration(dt=1e-5), checkpoint_dir=tmp_path)
    sim.state.velocities[0, 1] = np.inf
    with pytest.raises(SimulationError) as error:
        sim.run(1)
    message, _ = one_line_with_checkpoint(error)
    assert "bead 0 has a non-finite y" in message


def test_contact_slot_overflow_guard(tmp_path):
    # Bead 0 touches beads 1 and 2 but has one history slot.
    x = [[0, 0, 0], [2 * R + 1e-7, 0, 0], [-(2 * R + 1e-7), 0, 0]]
    v = [[0, 0, 0], [-0.1, 0, 0], [0.1, 0, 0]]
    sim = Simulation(x, [R, R, R], materials=MAT, box=OPEN, gravity=(0, 0, 0), velocities=v,
                     integration=Integration(dt=1e-6, max_contacts=1), checkpoint_dir=tmp_path)
    with pytest.raises(SimulationError) as error:
        sim.run(10)
    message, _ = one_line_with_checkpoint(error)
    assert "more than K = 1 contacts on bead 0; raise Integration.max_contacts" in message


@pytest.mark.parametrize("kwargs, match", [
    (dict(positions=[[0, 0, 1.0]]), "bead 0 starts outside the box along z"),
    (dict(velocities=[[np.nan, 0, 0]]), "velocities must be finite"),
    (dict(radii=[-1.0]), "radii finite and > 0"),
    (dict(species=[3]), "species must be"),
    (dict(gravity=(0, 0)), "gravity must be a finite 3-vector"),
])
def test_bad_inputs_are_one_line_errors(kwargs, match):
    args = dict(positions=[[0, 0, 0]], radii=[R]) | kwargs
    with pytest.raises(SimulationError, match=match):
        Simulation(args.pop("positions"), args.pop("radii"), materials=MAT, box=OPEN,
                   integration=Integration(dt=1e-6), **args)


def test_too_small_periodic_box_is_refused():
    box = Box(lo=(0, 0, 0), hi=(0.008, 0.1, 0.1), periodic=(True, False, False))
    with pytest.raises(SimulationError, match="periodic box length along x"):
        Simulation([[0.004, 0.05, 0.05]], [R], materials=MAT, box=box,
                   integration=Integration(dt=1e-6))


def test_inputs_are_not_modified():
    x = np.array([[0.0, 0.0, 0.0]])
    v = np.array([[1.0, 0.0, 0.0]])
    sim = Simulation(x, [R], materials=MAT, box=OPEN, velocities=v, gravity=(0, 0, -9.81),
                     integration=Integration(dt=1e-5))
    sim.run(10)
    assert x[0, 0] == 0.0 and v[0, 0] == 1.0


def test_gravity_forms_agree():
    # A linear ramp as a schedule and as a callable give the same trajectory, bitwise.
    def ramp(t):
        return (0.0, 10.0 * t, -9.81)
    times = np.array([0.0, 1.0])
    schedule = (times, np.array([[0.0, 0.0, -9.81], [0.0, 10.0, -9.81]]))
    g = Gravity(schedule)
    np.testing.assert_allclose(g(0.25), ramp(0.25), rtol=1e-15)
    runs = []
    for spec in (ramp, schedule):
        sim = Simulation([[0, 0, 0]], [R], materials=MAT, box=OPEN, gravity=spec,
                         integration=Integration(dt=1e-4, allow_unsafe_dt=True))
        sim.run(500)
        runs.append(sim.positions)
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-12, atol=1e-15)
    # y(t) = 10 t^3 / 6 for g_y = 10 t, to the O(dt^2) of Verlet with a time-varying force
    assert runs[0][0, 1] == pytest.approx(10 * 0.05 ** 3 / 6, rel=1e-3)


def test_resorting_and_threads_change_only_round_off(make_pile):
    scene = make_pile(120)
    finals = []
    for changes in (dict(resort_every=0), dict(resort_every=1), dict(threads=2)):
        sim = scene.simulation(**changes)
        sim.run(800)
        finals.append(sim.positions)
    # Different summation order: differences of a few ulps, amplified by the dense
    # packing's (weak, at t = 8 ms) chaos; 1e-12 m is 1e-9 of a diameter.
    for other in finals[1:]:
        np.testing.assert_allclose(other, finals[0], rtol=0, atol=1e-12)


def test_tabled_effective_radius_and_mass_equal_the_per_pair_ones(make_pile):
    # One radius and mass per species, no frozen bead: the pair kernel reads R*, m* from
    # the law table; computed per pair instead, the trajectory is the same bit for bit.
    scene = make_pile(120)
    runs = []
    for tabled in (True, False):
        sim = scene.simulation()
        assert sim._uniform
        sim._uniform = tabled
        sim.run(1500)
        assert len(sim.contact_pairs()) > 50  # the pile has landed: many contacts
        runs.append((sim.positions, sim.angular_velocities))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_frozen_beads_never_move_and_hold_the_pile(make_pile):
    # A floor of frozen beads under one free bead, zero gravity on the frozen ones.
    floor = np.array([[x, y, 0.0] for x in (-0.003, 0.0, 0.003) for y in (-0.003, 0.0, 0.003)])
    x = np.vstack([floor, [[0.0, 0.0, 2 * R + 1e-5]]])
    frozen = np.r_[np.ones(9, bool), False]
    sim = Simulation(x, np.full(10, R), materials=MAT, box=OPEN, frozen=frozen,
                     gravity=(0, 0, -9.81), integration=Integration(dt=1e-5))
    sim.run(3000)
    np.testing.assert_array_equal(sim.positions[:9], floor)
    assert sim.positions[9, 2] == pytest.approx(2 * R, abs=5e-6)  # resting on bead 4
    assert sim.frozen.sum() == 9


def test_lammps_dump_and_vtk_round_trip(make_pile, tmp_path):
    from twin.output import DumpWriter, write_dump, write_vtk
    sim = make_pile(30).simulation()
    with DumpWriter(tmp_path / "traj.dump") as writer:
        sim.run(20, callback=writer, every=10)
    text = (tmp_path / "traj.dump").read_text()
    assert text.count("ITEM: TIMESTEP") == 2 and "ITEM: BOX BOUNDS ff ff ff" in text
    path = write_dump(tmp_path / "one.dump", sim)
    lines = path.read_text().splitlines()
    assert lines[8] == "ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz radius"
    table = np.array([[float(v) for v in line.split()] for line in lines[9:]])
    # %.15g keeps 15 significant digits: positions to 1e-15 relative
    np.testing.assert_allclose(table[:, 2:5], sim.positions, rtol=1e-14)
    np.testing.assert_array_equal(table[:, 1], sim.species + 1)
    vtk = write_vtk(tmp_path / "beads.vtk", sim).read_text()
    assert vtk.startswith("# vtk DataFile Version 3.0") and f"POINTS {sim.n} double" in vtk
    assert "SCALARS radius double 1" in vtk and "VECTORS velocity double" in vtk
