"""The periodic rung: slice scene, legs, U_bar, turn, determinism, experiment folder, CLI."""
import json
import math
from dataclasses import replace

import cv2
import numpy as np
import pandas as pd
import pytest

from rockrotate.io.experiment import find_images
from twin.cli import main
from twin.errors import SimulationError
from twin.experiments import ExperimentSpec
from twin.periodic import (PeriodicConfig, build_slice, land, legs, near_base_fraction,
                           periodic_experiment, rephotograph, run_leg, run_trial, tile)
from twin.protocol import STANDARD_GRAVITY, Protocol
from twin.render import Camera

# A tiny slice: 2/3 mm beads, 1.2 cm tube, 1 cm slice (3 cells of 3.3 mm), 3 cm "tube".
TINY = PeriodicConfig(slice_length=0.01, fill=0.5, settle_time=0.05, sample_interval=2e-3,
                      max_leg_time=2.0, rest_time=0.02)
SIDE, LENGTH = 0.012, 0.03


def tiny_slice(seed=3, config=TINY):
    return build_slice(small_diameter=0.002, large_diameter=0.003, side=SIDE, length=LENGTH,
                       config=config, seed=seed)


@pytest.fixture(scope="module")
def piece():
    return tiny_slice()


def test_scene_counts_are_one_to_one_by_volume_and_inside_the_slice(piece):
    small = piece.species == 0
    v_small = np.sum(piece.radii[small] ** 3)
    v_large = np.sum(piece.radii[~small] ** 3)
    # counts are rounded to whole beads: volumes agree within half a bead of each kind
    assert abs(v_small - v_large) <= 0.5 * (0.001 ** 3 + 0.0015 ** 3) + 1e-15
    assert np.all((piece.positions[:, 0] >= 0) & (piece.positions[:, 0] < TINY.slice_length))
    assert np.all(np.abs(piece.positions[:, 1:]) <= 0.5 * SIDE)
    # settled on the z = -side/2 screen cloth, about fill x side deep: its mean height is
    # that of a uniform bed within half a large bead
    assert piece.positions[:, 2].mean() == pytest.approx(
        -0.5 * SIDE + 0.5 * TINY.fill * SIDE, abs=0.0015)
    assert piece.tube.periodic == (True, False, False)
    assert piece.materials[0].youngs_modulus == TINY.youngs_modulus


def test_legs_flip_gravity_per_trial():
    rr, control = legs("rock_rotate", 3), legs("control", 3)
    g = STANDARD_GRAVITY
    for trial in (rr, control):
        sx = [np.sign(leg["gravity"][0]) for leg in trial]
        assert sx == [1.0, -1.0, 1.0]  # streamwise component reverses every leg
        assert [leg["side"] for leg in trial] == ["right", "left", "right"]
        for leg in trial:
            assert np.linalg.norm(leg["gravity"]) == pytest.approx(g, rel=1e-12)
            assert abs(leg["gravity"][0]) == pytest.approx(g * math.sin(math.radians(30)))
    assert [np.sign(leg["gravity"][2]) for leg in rr] == [-1.0, 1.0, -1.0]
    assert [leg["turned"] for leg in rr] == [False, True, True]
    assert [leg["facing_wall"] for leg in rr] == [-1, 1, -1]
    assert [np.sign(leg["gravity"][2]) for leg in control] == [-1.0, -1.0, -1.0]
    assert [leg["turned"] for leg in control] == [False] * 3
    assert [leg["facing_wall"] for leg in control] == [-1] * 3


def test_the_turn_inverts_the_bed_relative_to_gravity(piece):
    """After the turn the bed lands on the other screen cloth as a slab: the beads that were
    nearest the floor are now nearest the free surface (heights measured along gravity), the
    bed keeps its beads and lies against the far wall."""
    leg = legs("rock_rotate", 2)[1]
    assert leg["turned"] and leg["gravity"][2] > 0
    x = piece.positions
    before = x.copy()
    landed = land(piece, x, leg["gravity"], TINY)
    assert np.array_equal(x, before)  # input untouched
    height_before = x[:, 2] + 0.5 * SIDE  # above the floor z = -side/2 (g_z < 0)
    height_after = 0.5 * SIDE - landed[:, 2]  # above the floor z = +side/2 (g_z > 0)
    assert np.all(height_after >= piece.radii - 1e-4)  # none through the wall
    low = height_before < np.median(height_before)
    # a rigid slab's order reverses exactly; landing jostles it by about a bead
    assert np.median(height_after[low]) > np.median(height_after[~low]) + 0.0015
    assert np.corrcoef(height_before, height_after)[0, 1] < -0.8


@pytest.fixture(scope="module")
def control_leg(piece):
    leg = legs("control", 1)[0]
    return leg, run_leg(piece, piece.positions, leg["gravity"], TINY)


def test_leg_conserves_beads_wraps_and_measures_u_bar(piece, control_leg):
    leg, result = control_leg
    assert result.positions.shape == piece.positions.shape
    assert np.all(np.isfinite(result.positions))
    # periodic wrap: every centre back in [0, slice) although the bed travelled 3 slices
    assert np.all((result.positions[:, 0] >= 0) & (result.positions[:, 0] < TINY.slice_length))
    assert result.travelled >= LENGTH > 2 * TINY.slice_length
    assert not result.capped and result.mean_speed > 0
    # t_f = L / U_bar is the leg's duration less the last sample's overshoot,
    # t (travelled - L) / travelled <= U_end dt_sample / U_bar <= 2 dt_sample for a bed
    # accelerating from rest (U_end <= 2 U_bar unless the acceleration grows)
    overshoot = result.duration - LENGTH / result.mean_speed
    assert 0 <= overshoot <= 2 * TINY.sample_interval
    # still on the bottom screen cloth, none through a wall
    assert np.all(np.abs(result.positions[:, 1:]) <= 0.5 * SIDE)
    # from rest, at most free fall down the slope: U_bar <= g sin(theta) t / 2 at the end
    assert result.mean_speed <= 0.5 * abs(leg["gravity"][0]) * result.duration
    # the last sample's speed: positive, at most free fall's g sin(theta) t
    assert 0 < result.end_speed <= abs(leg["gravity"][0]) * result.duration


def test_same_seed_same_run_other_seed_other_packing(piece, control_leg):
    again = tiny_slice()
    assert np.array_equal(again.positions, piece.positions)
    leg, result = control_leg
    rerun = run_leg(again, again.positions, leg["gravity"], TINY)
    assert np.array_equal(rerun.positions, result.positions)
    assert rerun.duration == result.duration
    assert not np.array_equal(tiny_slice(seed=4).positions, piece.positions)


def test_rock_rotate_trial_moves_the_bed_to_the_other_screen_cloth(piece):
    seen = []
    run_trial(piece, "rock_rotate", 2, TINY,
              on_leg=lambda leg, result: seen.append((leg, result.positions[:, 2].mean())))
    assert [leg["rock"] for leg, _ in seen] == [0, 1]
    assert seen[0][1] < 0 < seen[1][1]  # leg 1 runs on z = +side/2, g_z > 0


def test_tile_covers_the_tube_with_copies(piece):
    x, r, s = tile(piece.positions, piece.radii, piece.species,
                   slice_length=TINY.slice_length, length=0.025)
    n = piece.radii.size
    assert x.shape[0] == r.size == s.size
    assert 2 * n < x.shape[0] <= 3 * n
    assert np.all(x[:, 0] < 0.025)
    assert np.array_equal(x[:n], piece.positions)


def test_near_base_fraction_follows_gravity():
    positions = np.array([[0, 0, -0.004], [0, 0, 0.004]])
    radii, species = np.array([0.001, 0.0015]), np.array([0, 1])
    assert near_base_fraction(positions, radii, species, gravity=(1, 0, -9), side=0.01,
                              depth=0.002) == 1.0
    assert near_base_fraction(positions, radii, species, gravity=(1, 0, 9), side=0.01,
                              depth=0.002) == 0.0
    with pytest.raises(SimulationError, match="near-base layer"):
        near_base_fraction(positions, radii, species, gravity=(1, 0, 9), side=0.01,
                           depth=1e-4)


def test_config_validation():
    with pytest.raises(SimulationError, match="fill must be in"):
        PeriodicConfig(fill=1.0)
    with pytest.raises(SimulationError, match="youngs_modulus must be a number > 0"):
        PeriodicConfig(youngs_modulus=float("nan"))
    with pytest.raises(SimulationError, match="periodic box length along x"):
        tiny_slice(config=replace(TINY, slice_length=0.005))
    with pytest.raises(SimulationError, match=r"stop_min_time must be in \[0, max_leg_time\]"):
        PeriodicConfig(stop_min_time=100.0)
    with pytest.raises(SimulationError, match="stop_kinetic_energy must be a number > 0"):
        PeriodicConfig(stop_kinetic_energy=0.0)


def test_a_bed_below_its_repose_angle_stops_and_ends_the_leg(piece):
    """At 12 degrees (tan 12 = 0.21, below the beads' friction 0.3) the bed shifts as the
    slope is applied and comes to rest: the leg ends then (stopped, short of L), not at the
    cap, and the bed at rest meets the settle criterion."""
    a = math.radians(12)
    g = STANDARD_GRAVITY * np.array([math.sin(a), 0.0, -math.cos(a)])
    result = run_leg(piece, piece.positions, g, TINY)
    assert result.stopped and not result.capped
    assert result.travelled < LENGTH
    assert TINY.stop_min_time <= result.duration < TINY.max_leg_time
    # at rest: the centre of mass moves no faster than the rms speed sqrt(2 KE / m)
    assert abs(result.end_speed) <= math.sqrt(2 * TINY.stop_kinetic_energy)


SPEC = ExperimentSpec(small_mm=2, large_mm=3, length_cm=3, height_cm=1.2, rocks=2,
                      fidelity="periodic", seed=3)
CAMERA = Camera(px_per_mm=4.0, jpeg_quality=90, noise_sigma=1.0, seed=3)


def test_experiment_folder_truth_verdict_and_resume(tmp_path):
    out = tmp_path / "exp"
    calls = []
    verdict = periodic_experiment(SPEC, out, config=TINY, camera=CAMERA, progress=calls.append)
    assert sum(calls) == 2 * SPEC.rocks
    truth = pd.read_csv(out / "truth.csv")
    assert list(zip(truth.trial, truth.side, truth.step)) == [
        ("control", "left", 0), ("control", "right", 0),
        ("rock_rotate", "left", 0), ("rock_rotate", "right", 0)]
    assert truth.intensity_of_segregation.between(0, 1).all()
    assert (truth.mean_speed > 0).all() and not truth.capped.any()
    assert np.allclose(truth.flow_time, 0.03 / truth.mean_speed)
    assert (truth.end_speed > 0).all()
    # the first leg is the same in both trials (same packing, same gravity)
    first = truth[truth.side == "right"].intensity_of_segregation.to_numpy()
    assert first[0] == first[1]
    found = find_images(out)
    assert len(found.images) == 2 * SPEC.rocks and not found.problems
    merged = found.images.merge(truth, on=["trial", "side", "step"], validate="one_to_one")
    assert len(merged) == 2 * SPEC.rocks
    assert json.loads((out / "verdict.json").read_text())["verdict"] == verdict["verdict"]
    # the settled fill, photographed before the first rock: its label image's I_s is the
    # mixed level of the verdict's rules, and the photograph sits where rockrotate looks
    from rockrotate.grid import cell_counts
    from rockrotate.io.experiment import find_fill_images
    from rockrotate.mixing import intensity_of_segregation

    assert [p.name for p in find_fill_images(out)] == ["fill.jpg"]
    fill_labels = cv2.imread(str(out / "truth" / "labels" / "fill" / "fill.png"),
                             cv2.IMREAD_UNCHANGED)
    level = intensity_of_segregation(*cell_counts(fill_labels, (4, 20)))
    assert verdict["mixed_level"] == pytest.approx(level)
    assert verdict["rules"]["mixed_level"] == pytest.approx(level)
    toml = (out / "twin.toml").read_text()
    assert "[periodic_rung]" in toml and "[material]" in toml and "[tube.screen]" in toml
    assert "youngs_modulus = 3000000.0" in toml
    # resume: lose the last leg of each trial and the finish marker; the rerun redoes them
    before = truth.copy()
    for trial in ("rock_rotate", "control"):
        for ext in ("npz", "json"):
            (out / "checkpoints" / f"{trial}_leg001.{ext}").unlink()
    (out / "twin.toml").unlink()
    calls.clear()
    periodic_experiment(SPEC, out, config=TINY, camera=CAMERA, progress=calls.append)
    assert sum(calls) == 2 * SPEC.rocks  # 1 resumed + 1 rerun leg per trial
    pd.testing.assert_frame_equal(pd.read_csv(out / "truth.csv"), before)
    # photographed again from the checkpoints: the run's own camera gives the same files;
    # another camera other photographs with the same truth (rephotograph checks the labels)
    again = rephotograph(out, tmp_path / "again")
    for photo in [*out.glob("*/*/step_*.jpg"), out / "fill" / "fill.jpg"]:
        assert (again / photo.relative_to(out)).read_bytes() == photo.read_bytes(), photo
    assert (again / "truth.csv").read_bytes() == (out / "truth.csv").read_bytes()
    assert find_images(again).images.shape[0] == 2 * SPEC.rocks
    other = rephotograph(out, tmp_path / "other", camera=replace(CAMERA, noise_sigma=0.0))
    assert (other / "control" / "left" / "step_000.jpg").read_bytes() != \
        (out / "control" / "left" / "step_000.jpg").read_bytes()
    with pytest.raises(SimulationError, match="twin.toml: not found"):
        rephotograph(tmp_path / "again", tmp_path / "x")
    with pytest.raises(SimulationError, match="holds a different experiment"):
        periodic_experiment(replace(SPEC, seed=4), out, config=TINY, camera=CAMERA)
    with pytest.raises(SimulationError, match='spec.fidelity must be "periodic"'):
        periodic_experiment(replace(SPEC, fidelity="tube"), out, config=TINY)


def test_cli_experiment_and_sweep_at_the_periodic_rung(tmp_path, capsys):
    args = ["--small-mm", "2", "--large-mm", "3", "--height-cm", "1.2", "--rocks", "1",
            "--seed", "3", "--fidelity", "periodic", "--slice-cm", "1", "--no-progress"]
    assert main(["experiment", "--length-cm", "3", *args, "--out", str(tmp_path / "e")]) == 0
    assert "periodic rung, 1 rocks per trial" in capsys.readouterr().err
    assert (tmp_path / "e" / "verdict.json").exists()
    # photographed again at another scale and without the wall's rim
    again = ["rephotograph", str(tmp_path / "e"), "--out", str(tmp_path / "r")]
    assert main([*again, "--px-per-mm", "3", "--wall-mm", "0"]) == 0
    photo = cv2.imread(str(tmp_path / "r" / "control" / "right" / "step_000.jpg"))
    assert photo.shape[:2] == (36 + 2 * 24, 90 + 2 * 24)   # 1.2 x 3 cm at 3 px/mm, margins
    capsys.readouterr()
    assert main([*again, "--jpeg-quality", "101"]) == 1
    assert "jpeg_quality" in capsys.readouterr().err
    sweep = ["--size-ratios", "2/3", "--lengths-cm", "3", "--height-cm", "1.2", "--rocks",
             "1", "--seed", "3", "--fidelity", "periodic", "--slice-cm", "1", "--no-progress"]
    assert main(["sweep", *sweep, "--out", str(tmp_path / "s")]) == 0
    summary = pd.read_csv(tmp_path / "s" / "summary.csv")
    assert summary.fidelity.tolist() == ["periodic"]
    assert summary.source.iloc[0] == "label images of the rendered photographs (periodic rung)"


@pytest.mark.slow
def test_small_beads_sink_over_a_control_leg():
    """3/5 mm in a 1.8 cm tube, one 46 cm control leg: the bed starts mixed (near-base small
    fraction close to the input 0.5) and the small beads collect at the base (a fully
    segregated base layer would be 1)."""
    config = PeriodicConfig()
    piece = build_slice(small_diameter=0.003, large_diameter=0.005, side=0.018, length=0.46,
                        config=config, seed=1)
    leg = legs("control", 1)[0]
    depth = 0.005
    before = near_base_fraction(piece.positions, piece.radii, piece.species,
                                gravity=leg["gravity"], side=0.018, depth=depth)
    result = run_leg(piece, piece.positions, leg["gravity"], config)
    after = near_base_fraction(result.positions, piece.radii, piece.species,
                               gravity=leg["gravity"], side=0.018, depth=depth)
    assert before < 0.7
    assert after - before > 0.2
    assert Protocol().rock_angle == pytest.approx(math.radians(30))


def test_rock_angle_sets_each_legs_gravity_and_is_recorded(tmp_path, capsys):
    """--rock-deg reaches the legs: streamwise gravity g sin(theta), reversing every leg, and
    twin.toml records it (experiment.rock_deg and protocol.rock_angle)."""
    import tomllib

    spec = ExperimentSpec(small_mm=2, large_mm=3, length_cm=3, height_cm=1.2, rocks=2,
                          rock_deg=24)
    plan = legs("rock_rotate", 2, spec.protocol("rock_rotate"))
    g = STANDARD_GRAVITY
    assert [leg["gravity"][0] for leg in plan] == pytest.approx(
        [g * math.sin(math.radians(24)), -g * math.sin(math.radians(24))], rel=1e-12)
    assert [leg["tilt"] for leg in plan] == pytest.approx([math.radians(24),
                                                          -math.radians(24)], rel=1e-12)
    args = ["--small-mm", "2", "--large-mm", "3", "--height-cm", "1.2", "--rocks", "1",
            "--seed", "3", "--fidelity", "periodic", "--slice-cm", "1", "--no-progress",
            "--length-cm", "3", "--rock-deg", "24"]
    assert main(["experiment", *args, "--out", str(tmp_path / "e")]) == 0
    assert "at 24 deg" in capsys.readouterr().err
    toml = tomllib.loads((tmp_path / "e" / "twin.toml").read_text())
    assert toml["experiment"]["rock_deg"] == 24.0
    assert toml["protocol"]["rock_angle"] == pytest.approx(math.radians(24), rel=1e-15)
    truth = pd.read_csv(tmp_path / "e" / "truth.csv")
    # from rest at most free fall down a 24 degree slope: U_bar <= g sin(24) t / 2
    assert np.all(truth.mean_speed <= 0.5 * g * math.sin(math.radians(24)) * truth.leg_time)
    sweep = ["--size-ratios", "2/3", "--lengths-cm", "3", "--height-cm", "1.2", "--rocks",
             "1", "--seed", "3", "--fidelity", "periodic", "--slice-cm", "1", "--no-progress",
             "--rock-deg", "24"]
    assert main(["sweep", *sweep, "--out", str(tmp_path / "s")]) == 0
    run = tmp_path / "s" / "runs" / "d2-3_L3_H1.2_rock24"
    assert tomllib.loads((run / "twin.toml").read_text())["experiment"]["rock_deg"] == 24.0
    # the same run as the experiment's: same seed, same angle, same truth
    pd.testing.assert_frame_equal(pd.read_csv(run / "truth.csv"), truth)
