"""The gravity schedule of the rock-and-rotate protocol: exact angles, walls and sides."""
import math

import numpy as np
import pytest

from twin.errors import SimulationError
from twin.protocol import (FACING_WALL_UNTURNED, STANDARD_GRAVITY, Protocol, ScheduleGravity,
                           build_schedule, facing_wall, gravity_vector, photographs,
                           run_schedule)
from twin.units import DEG

G = STANDARD_GRAVITY


def test_level_unturned_gravity_is_minus_z_and_rocking_stays_in_xz_plane():
    np.testing.assert_allclose(gravity_vector(0.0, 0.0), [0.0, 0.0, -G], atol=0)
    g = gravity_vector(30 * DEG, 0.0)
    np.testing.assert_allclose(g, [G * 0.5, 0.0, -G * math.sqrt(3) / 2], rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, -30.0, 60.0])
def test_half_turn_maps_y_z_to_minus_y_minus_z(tilt_deg):
    before = gravity_vector(tilt_deg * DEG, 0.1)
    after = gravity_vector(tilt_deg * DEG, 0.1 + math.pi)
    # x unchanged, (y, z) -> (-y, -z), to round-off of sin/cos near pi.
    np.testing.assert_allclose(after, before * [1, -1, -1], atol=1e-14 * G)


def test_gravity_magnitude_is_exact_along_every_phase():
    for trial in ("rock_rotate", "control"):
        for phase in build_schedule(Protocol(trial=trial, rocks=4)):
            t = np.linspace(-0.1, phase.duration + 0.1, 17)
            norms = np.linalg.norm(phase.gravity(t), axis=-1)
            np.testing.assert_allclose(norms, G, rtol=1e-14)


def test_rock_rotate_schedule_order_sides_walls_and_turns():
    protocol = Protocol(trial="rock_rotate", rocks=4)
    phases = build_schedule(protocol)
    assert [p.kind for p in phases] == ["rock", "tilt", "turn"] * 3 + ["rock"]
    rocks = [p for p in phases if p.kind == "rock"]
    assert [p.side for p in rocks] == ["right", "left", "right", "left"]
    assert [p.step for p in rocks] == [0, 0, 1, 1]
    # The camera-facing wall alternates after each turn.
    assert [p.facing_wall for p in rocks] == [FACING_WALL_UNTURNED, -FACING_WALL_UNTURNED] * 2
    # Right-leaning rocks pull beads to +x, left-leaning to -x; after an odd number of turns the
    # beads rest on the z = +side/2 wall (gravity +z).
    for k, p in enumerate(rocks):
        g = p.gravity(p.duration)
        assert np.sign(g[0]) == (1 if p.side == "right" else -1)
        assert np.sign(g[2]) == (-1 if k % 2 == 0 else 1)
        assert abs(g[1]) < 1e-14 * G
        assert abs(g[0]) == pytest.approx(G * 0.5, rel=1e-14)


def test_control_has_no_turn_and_never_changes_wall():
    phases = build_schedule(Protocol(trial="control", rocks=5))
    assert "turn" not in {p.kind for p in phases}
    assert {p.facing_wall for p in phases} == {FACING_WALL_UNTURNED}
    for p in phases:
        assert p.gravity(p.duration)[2] < 0  # always resting on the z = -side/2 wall


def test_phases_are_continuous_in_gravity_and_ramps_take_rate_time():
    protocol = Protocol(trial="rock_rotate", rocks=6)
    phases = build_schedule(protocol)
    np.testing.assert_allclose(phases[0].gravity(0.0), [0, 0, -G], atol=1e-15)
    for previous, phase in zip(phases, phases[1:]):
        np.testing.assert_allclose(previous.gravity(previous.duration), phase.gravity(0.0),
                                   atol=1e-12)
    tilt = next(p for p in phases if p.kind == "tilt")
    assert tilt.duration == pytest.approx(30 * DEG / protocol.tilt_rate, rel=1e-14)
    assert tilt.settle and tilt.side is None
    turn = next(p for p in phases if p.kind == "turn")
    assert turn.duration == pytest.approx(math.pi / protocol.turn_rate, rel=1e-14)
    # Second rock ramps from +60 deg (the tilt) through level to -30 deg.
    second = [p for p in phases if p.kind == "rock"][1]
    assert second.tilt_start == pytest.approx(60 * DEG)
    assert second.tilt_end == pytest.approx(-30 * DEG)
    assert second.duration == pytest.approx(90 * DEG / protocol.tilt_rate, rel=1e-14)


def test_photographs_records_match_schedule():
    records = photographs(Protocol(trial="rock_rotate", rocks=3))
    assert [(r["side"], r["step"], r["inverted"]) for r in records] == [
        ("right", 0, False), ("left", 0, True), ("right", 1, False)]
    assert all(not r["inverted"] for r in photographs(Protocol(trial="control", rocks=3)))


def test_turn_is_slow_compared_with_gravity():
    # Default turn rate 90 deg/s at a 2 cm radius: (pi/2)^2 * 0.02 / 9.81 = 5.0e-3.
    ratio = Protocol().frame_acceleration_ratio(0.02)
    assert ratio == pytest.approx((math.pi / 2) ** 2 * 0.02 / G, rel=1e-14)
    assert ratio < 1e-2


def test_settle_criterion_needs_min_time_and_respects_cap():
    p = Protocol(settle_kinetic_energy=1e-6, settle_min_time=0.2, settle_max_time=5.0)
    assert not p.is_settled(0.0, 0.1)  # beads at rest before the leg has started
    assert p.is_settled(5e-7, 0.3)
    assert not p.is_settled(2e-6, 4.9)
    assert p.is_settled(1.0, 5.0)  # the cap


def test_from_deg_and_facing_wall():
    p = Protocol.from_deg(rock_angle_deg=25.0, tilt_angle_deg=70.0)
    assert p.rock_angle == pytest.approx(25 * DEG) and p.tilt_angle == pytest.approx(70 * DEG)
    assert facing_wall(0.0) == FACING_WALL_UNTURNED
    assert facing_wall(3 * math.pi) == -FACING_WALL_UNTURNED
    with pytest.raises(SimulationError, match="turn must be a multiple of pi"):
        facing_wall(1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(trial="shake"), "trial must be one of"),
    (dict(rocks=0), "rocks must be an integer >= 1"),
    (dict(rocks=2.0), "rocks must be an integer"),
    (dict(rock_angle=0.0), "rock_angle must be in"),
    (dict(tilt_angle=20 * DEG), "tilt_angle must be between"),
    (dict(turn_rate=float("nan")), "turn_rate must be > 0"),
    (dict(settle_min_time=100.0), "settle_min_time must be in"),
])
def test_bad_protocol_parameters_are_one_line_errors(kwargs, match):
    with pytest.raises(SimulationError, match=match):
        Protocol(**kwargs)


class FakeSimulation:
    """Time advances by dt per step; the kinetic energy per unit mass (total mass 2 kg) gets
    ``peak`` per unit change of g_x / |g| (a rock sets the beads flowing) and decays with time
    constant ``tau``."""

    def __init__(self, gravity, dt, tau=0.1, peak=1e-2):
        self.gravity, self.dt, self.tau, self.peak = gravity, dt, tau, peak
        self.time, self.energy, self.samples = 0.0, 0.0, []
        self.last = gravity(0.0).copy()

    def run(self, steps):
        for _ in range(steps):
            self.time += self.dt
            g = self.gravity(self.time).copy()
            self.samples.append((self.time, g))
            kick = self.peak * abs(g[0] - self.last[0]) / G
            self.energy = self.energy * math.exp(-self.dt / self.tau) + kick
            self.last = g

    def kinetic_energy(self):
        return (2.0 * self.energy, 0.0)


def test_run_schedule_ramps_settles_and_photographs_in_order():
    protocol = Protocol(trial="rock_rotate", rocks=3, settle_kinetic_energy=1e-6,
                        settle_min_time=0.2, settle_max_time=5.0)
    gravity = ScheduleGravity()
    dt = 1e-3
    sim = FakeSimulation(gravity, dt)
    shots = []
    runs = run_schedule(sim, protocol, gravity, dt=dt, total_mass=2.0, check_interval=0.01,
                        on_photograph=lambda phase, s: shots.append((phase.side, phase.step,
                                                                     phase.facing_wall,
                                                                     s.time)))
    assert [r.phase.kind for r in runs] == ["rock", "tilt", "turn", "rock", "tilt", "turn",
                                            "rock"]
    assert [(side, step, wall) for side, step, wall, _ in shots] == [
        ("right", 0, FACING_WALL_UNTURNED), ("left", 0, -FACING_WALL_UNTURNED),
        ("right", 1, FACING_WALL_UNTURNED)]
    for run in runs:
        # Each ramp lasts its duration to within one step; rocks and tilts settle, turns not.
        assert run.end - run.start >= run.phase.duration - 1e-9
        assert run.phase.settle == (run.phase.kind != "turn")
        if run.phase.settle:
            assert run.settled and run.kinetic_energy_per_mass < 1e-6
        else:
            assert run.settled is None
            assert run.end - run.start == pytest.approx(run.phase.duration, abs=dt)
    # Gravity keeps |g| and follows the phases: during the first turn it leaves the x-z plane.
    turn = runs[2]
    inside = [g for t, g in sim.samples if turn.start < t < turn.end]
    assert max(abs(g[1]) for g in inside) > 0.4 * G
    np.testing.assert_allclose([np.linalg.norm(g) for _, g in sim.samples], G, rtol=1e-12)


def test_run_schedule_time_cap_ends_an_unsettled_rock():
    protocol = Protocol(trial="control", rocks=1, settle_kinetic_energy=1e-12,
                        settle_min_time=0.0, settle_max_time=0.5)
    gravity = ScheduleGravity()
    sim = FakeSimulation(gravity, 1e-3, tau=10.0)
    (run,) = run_schedule(sim, protocol, gravity, dt=1e-3, total_mass=2.0)
    assert run.settled is False
    assert run.end - run.start == pytest.approx(run.phase.duration + 0.5, abs=0.021)
