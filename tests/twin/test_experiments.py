"""Synthetic experiments: spec, continuum runs, folder layout, truth, metadata, resume, CLI."""
import json
import tomllib

import cv2
import numpy as np
import pandas as pd
import pytest

from rockrotate.config import read_experiment_toml
from rockrotate.grid import cell_counts
from rockrotate.io.experiment import find_images
from rockrotate.mixing import intensity_of_segregation
from twin.cli import main
from twin.errors import SimulationError
from twin.experiments import (ExperimentSpec, continuum_experiment, require_fidelity, toml_text,
                              write_continuum_experiment)
from twin.render import Camera


def test_spec_validation_and_name():
    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46)
    assert spec.name == "d3-5_L46_H1.8"
    assert ExperimentSpec(small_mm=2, large_mm=3, length_cm=76, concentration=0.3).name == \
        "d2-3_L76_H1.8_c0.3"
    with pytest.raises(SimulationError, match="small_mm must be smaller than large_mm = 3"):
        ExperimentSpec(small_mm=5, large_mm=3, length_cm=46)
    with pytest.raises(SimulationError, match="fidelity must be one of"):
        ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, fidelity="exact")
    with pytest.raises(SimulationError, match="length_cm must be a number > 0"):
        ExperimentSpec(small_mm=3, large_mm=5, length_cm=float("nan"))


@pytest.mark.parametrize("fidelity", ["periodic", "tube"])
def test_dem_rungs_say_they_need_the_engine(fidelity):
    with pytest.raises(SimulationError, match=f"--fidelity {fidelity}: not available yet: "
                                              "needs the DEM engine"):
        require_fidelity(fidelity)


def test_toml_text_round_trips_through_tomllib():
    data = {"a": 1, "b": 0.1, "c": "x\"y", "d": [1, 2.5], "e": True, "f": None,
            "t": {"g": 3, "u": {"h": "deep"}}}
    parsed = tomllib.loads(toml_text(data))
    assert parsed == {**data, "f": "none"}


def test_continuum_experiment_table_and_verdicts():
    short = continuum_experiment(ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rocks=30))
    assert len(short.table) == 60
    assert set(short.table.trial) == {"rock_rotate", "control"}
    # Same keys as rockrotate analyze: 0-based steps within trial and side.
    rr_left = short.table[(short.table.trial == "rock_rotate") & (short.table.side == "left")]
    assert rr_left.step.tolist() == list(range(15))
    assert short.verdict.verdict == "mixed"
    # 30 m: every leg segregates fully (f/f_c = 0.14): rock_rotate indistinguishable.
    long = continuum_experiment(ExperimentSpec(small_mm=3, large_mm=5, length_cm=3000, rocks=30))
    assert long.verdict.verdict == "segregated"


def test_experiment_folder_files_metadata_and_determinism(tmp_path):
    spec = ExperimentSpec(small_mm=2, large_mm=4, length_cm=76, rocks=30, seed=3)
    verdict = write_continuum_experiment(spec, tmp_path / "exp")
    exp = tmp_path / "exp"
    truth = pd.read_csv(exp / "truth.csv")
    assert list(truth.columns[:5]) == ["trial", "side", "step", "rock",
                                       "intensity_of_segregation"]
    assert truth.filter(like="wall_c_r").shape[1] == 4
    twin = tomllib.loads((exp / "twin.toml").read_text())
    assert twin["seed"] == 3 and twin["twin_version"]
    assert twin["experiment"]["small_mm"] == 2 and twin["continuum"]["beta"] == 0.2
    assert twin["protocol"]["rocks"] == 30
    meta = read_experiment_toml(exp / "experiment.toml")
    assert meta["length_cm"] == 76 and meta["name"] == spec.name
    stored = json.loads((exp / "verdict.json").read_text())
    assert stored["verdict"] == verdict["verdict"] == "mixed"
    assert stored["experiment"]["f_over_fc"] == pytest.approx(
        100 * 1.8 / ((0.2 + 0.5 * 4) * 76 * 0.5 * 0.5), rel=1e-12)  # Eq. 16, paper constants
    # Same seed, same folder: identical bytes.
    write_continuum_experiment(spec, tmp_path / "again")
    for name in ("truth.csv", "twin.toml", "verdict.json", "experiment.toml"):
        assert (exp / name).read_bytes() == (tmp_path / "again" / name).read_bytes()
    with pytest.raises(SimulationError, match="holds a different experiment"):
        write_continuum_experiment(ExperimentSpec(small_mm=2, large_mm=4, length_cm=130,
                                                  rocks=30), exp)


def test_photographs_folder_is_readable_by_rockrotate_and_resumes(tmp_path):
    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=15, rocks=4, seed=2)
    camera = Camera(px_per_mm=4.0, jpeg_quality=90, noise_sigma=2.0)
    exp = tmp_path / "exp"
    write_continuum_experiment(spec, exp, photographs=True, camera=camera)
    found = find_images(exp)
    assert not found.problems
    assert len(found.images) == 8
    truth = pd.read_csv(exp / "truth.csv")
    merged = found.images.merge(truth, on=["trial", "side", "step"], validate="one_to_one")
    assert len(merged) == 8
    # Every photograph's label image gives the truth row's label I_s exactly.
    for row in merged.itertuples():
        labels = cv2.imread(str(exp / "truth" / "labels" / row.trial / row.side /
                                f"step_{row.step:03d}.png"), cv2.IMREAD_UNCHANGED)
        assert labels.shape == (72, 600)
        assert intensity_of_segregation(*cell_counts(labels, (4, 20))) == \
            row.intensity_of_segregation
    # Resume: a photograph lost in a killed run is rendered again, the others are kept.
    lost = exp / "rock_rotate" / "left" / "step_001.jpg"
    kept = exp / "control" / "right" / "step_000.jpg"
    kept_time = kept.stat().st_mtime_ns
    lost.unlink()
    (exp / "truth" / "labels" / "rock_rotate" / "left" / "step_001.png").unlink()
    write_continuum_experiment(spec, exp, photographs=True, camera=camera)
    assert lost.exists() and kept.stat().st_mtime_ns == kept_time
    assert pd.read_csv(exp / "truth.csv").equals(truth)


def test_twin_experiment_cli(tmp_path, capsys):
    out = tmp_path / "exp"
    code = main(["experiment", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
                 "--seed", "4", "--out", str(out)])
    assert code == 0
    assert "verdict mixed" in capsys.readouterr().err
    assert (out / "truth.csv").exists() and (out / "verdict.json").exists()


@pytest.mark.slow
def test_rockrotate_analyze_recovers_every_photographs_true_is(tmp_path):
    # Closed loop at the experiment level: twin folder -> rockrotate's own pipeline.
    # Measured here: 24 photographs of 3/5 mm, 46 cm, |error| median 0.0008, max 0.0045.
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment

    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rocks=12, seed=1)
    exp = tmp_path / "exp"
    write_continuum_experiment(spec, exp, photographs=True, camera=Camera(jpeg_quality=92,
                                                                          noise_sigma=2.0))
    result = analyze_experiment(exp, AnalysisConfig(progress=False, workers=1),
                                out=tmp_path / "analysis")
    truth = pd.read_csv(exp / "truth.csv")
    merged = result.measurements.merge(truth, on=["trial", "side", "step"],
                                       suffixes=("", "_truth"), validate="one_to_one")
    assert len(merged) == 24 and merged["error"].isna().all()
    error = merged["intensity_of_segregation"] - merged["intensity_of_segregation_truth"]
    assert error.abs().max() <= 0.02, error.describe()


def test_profiles_per_row_band_from_labels_and_bead_volumes():
    from twin.experiments import concentration_profiles

    labels = np.zeros((8, 10), np.uint8)
    labels[4:6, :4] = 1
    labels[4:6, 4:] = 2
    labels[6:, :] = 2
    side = 0.02
    # Unturned (facing wall -1): photograph row from the top is depth (side/2 - z) / side.
    positions = np.array([[0.0, 0.0, -0.001], [0.0, 0.0, -0.002], [0.0, 0.0, -0.009]])
    radii = np.array([1.0, 2.0, 1.0]) * 1e-3
    species = np.array([0, 1, 0])
    wall, bulk = concentration_profiles(labels, positions, radii, species, side=side,
                                        facing_wall=-1, rows=4)
    assert wall == [None, None, 0.4, 0.0]
    assert bulk[0] is None and bulk[1] is None
    assert bulk[2] == pytest.approx(1 / 9, rel=1e-12)  # small 1 mm^3 of 1 + 8 mm^3
    assert bulk[3] == 1.0


@pytest.mark.slow
def test_tube_rung_runs_the_engine_through_the_protocol_and_resumes(tmp_path):
    # A 6 cm tube of 3/5 mm beads, softened to 3 MPa, two rocks per trial: C's engine driven by
    # twin.protocol.run_schedule, photographed after each rock.
    from twin.tube_rung import TubeConfig, tube_experiment

    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=6, rocks=2, fidelity="tube")
    config = TubeConfig(youngs_modulus=3e6, threads=1)
    exp = tmp_path / "exp"
    verdict = tube_experiment(spec, exp, tube_config=config)
    found = find_images(exp)
    assert len(found.images) == 4 and not found.problems
    truth = pd.read_csv(exp / "truth.csv")
    assert len(truth) == 4 and json.loads((exp / "verdict.json").read_text())["verdict"] == \
        verdict["verdict"]
    # Both trials start from the same packing and the same first rock: identical truth (the
    # photographs differ only by their sensor-noise seeds).
    first = [(exp / "truth" / "labels" / t / "right" / "step_000.png").read_bytes()
             for t in ("rock_rotate", "control")]
    assert first[0] == first[1]
    # Resume after the last photograph of rock_rotate was lost: bitwise the same label image.
    label = exp / "truth" / "labels" / "rock_rotate" / "left" / "step_000.png"
    before = label.read_bytes()
    for path in (label, exp / "rock_rotate" / "left" / "step_000.jpg",
                 exp / "checkpoints" / "rock_rotate_phase003.npz",
                 exp / "checkpoints" / "rock_rotate_phase003.json", exp / "twin.toml"):
        path.unlink()
    tube_experiment(spec, exp, tube_config=config)
    assert label.read_bytes() == before
    assert pd.read_csv(exp / "truth.csv").equals(truth)


def test_rock_angle_is_validated_named_and_sets_the_protocol():
    from twin.experiments import protocol_parameters, require_rock_angle
    from twin.units import DEG

    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rock_deg=24)
    assert spec.name == "d3-5_L46_H1.8_rock24"  # a sweep keeps 24 and 30 degrees apart
    assert ExperimentSpec(small_mm=3, large_mm=5, length_cm=46).rock_deg == 30.0
    protocol = spec.protocol("control")
    assert protocol.rock_angle == pytest.approx(24 * DEG, rel=1e-15)
    assert protocol.trial == "control" and protocol.rocks == spec.rocks
    assert protocol_parameters(spec)["rock_angle"] == pytest.approx(24 * DEG, rel=1e-15)
    assert ExperimentSpec(**spec.to_dict()) == spec
    default = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46)
    assert "rock_deg" not in default.to_dict()  # twin.toml as before the option
    assert ExperimentSpec(**default.to_dict()) == default
    assert protocol_parameters(default)["rock_angle"] == pytest.approx(30 * DEG, rel=1e-15)
    for bad in (0.0, 60.0, -5.0, float("nan")):
        with pytest.raises(SimulationError, match=r"^rock_deg must be in \(0, 60\) degrees"):
            ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rock_deg=bad)
    require_rock_angle("continuum", 30.0)
    require_rock_angle("periodic", 24.0)
    with pytest.raises(SimulationError, match="--rock-deg 24: the continuum rung has no rock"):
        require_rock_angle("continuum", 24.0)


def test_twin_experiment_cli_rock_angle_errors_are_one_line(tmp_path, capsys):
    base = ["experiment", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46"]
    assert main([*base, "--rock-deg", "24", "--out", str(tmp_path / "a")]) != 0
    assert main([*base, "--fidelity", "periodic", "--rock-deg", "75",
                 "--out", str(tmp_path / "b")]) != 0
    errors = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(errors) == 2
    assert "continuum rung has no rock angle" in errors[0]
    assert "rock_deg must be in (0, 60) degrees" in errors[1] and "75" in errors[1]
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
