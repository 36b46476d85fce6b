"""Checkpoints hold everything: resuming is bitwise identical to an uninterrupted run."""
import numpy as np
import pytest

from twin.engine import Simulation
from twin.errors import SimulationError

FIELDS = ("positions", "velocities", "angular_velocities", "forces")


def _snapshot(sim):
    return {name: getattr(sim, name) for name in FIELDS} | {
        "partner": sim.state.partner.copy(), "shear": sim.state.shear.copy(),
        "wall_shear": sim.state.wall_shear.copy(), "ids": sim.state.ids.copy()}


@pytest.mark.parametrize("threads", [1, 2])
def test_resume_is_bitwise_identical(make_pile, tmp_path, threads):
    # Dense random packing settling in a closed tube: many contacts with history, wall
    # contacts, list rebuilds and re-sorts (resort_every=1) inside both halves.
    scene = make_pile(120, threads=threads)
    straight = scene.simulation(resort_every=1)
    straight.run(1000)
    assert straight.contact_pairs().shape[0] > 30 and straight.n_rebuilds >= 1
    straight.run(1000)

    first = scene.simulation(resort_every=1)
    first.run(1000)
    path = first.save_checkpoint(tmp_path / "half.npz")
    resumed = Simulation.load_checkpoint(path)
    resumed.run(1000)
    assert resumed.step == straight.step == 2000 and resumed.time == straight.time
    a, b = _snapshot(straight), _snapshot(resumed)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_gravity_schedule_survives_a_checkpoint(make_pile, tmp_path):
    scene = make_pile(40)
    scene.gravity = (np.array([0.0, 0.01]), np.array([[0, 0, -9.81], [5.0, 0, -8.0]]))
    straight = scene.simulation()
    straight.run(200)
    half = scene.simulation()
    half.run(100)
    resumed = Simulation.load_checkpoint(half.save_checkpoint(tmp_path / "g.npz"))
    resumed.run(100)
    np.testing.assert_array_equal(straight.positions, resumed.positions)


def test_callable_gravity_must_be_passed_again(make_pile, tmp_path):
    scene = make_pile(20)
    scene.gravity = lambda t: (0.0, 0.0, -9.81)
    sim = scene.simulation()
    sim.run(5)
    path = sim.save_checkpoint(tmp_path / "c.npz")
    with pytest.raises(SimulationError, match="gravity callable"):
        Simulation.load_checkpoint(path)
    assert Simulation.load_checkpoint(path, gravity=scene.gravity).step == 5


def test_not_a_checkpoint_is_a_one_line_error(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"nope")
    with pytest.raises(SimulationError, match="not a twin checkpoint"):
        Simulation.load_checkpoint(bad)
