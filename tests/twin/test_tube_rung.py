"""The tube rung's settled fill: its photograph, its label image, the verdict's mixed level,
and resume after a kill (a tiny tube: 61 beads of 2/3 mm, one rock per trial, E = 1 MPa)."""
import json
import shutil

import cv2
import numpy as np
import pytest

from rockrotate.grid import cell_counts
from rockrotate.io.experiment import find_fill_images, find_images
from rockrotate.mixing import intensity_of_segregation
from twin.experiments import ExperimentSpec, TubeConfig, tube_experiment

SPEC = ExperimentSpec(small_mm=2, large_mm=3, length_cm=3, height_cm=1.0, rocks=1,
                      fidelity="tube", seed=2)
CONFIG = TubeConfig(youngs_modulus=1e6, fill=0.8, threads=1)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    exp = tmp_path_factory.mktemp("tube") / "exp"
    return exp, tube_experiment(SPEC, exp, tube_config=CONFIG)


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_fill_is_photographed_settled_and_sets_the_verdicts_mixed_level(tiny_run):
    from twin.engine import Simulation
    from twin.experiments import _tube_scene
    from twin.config import Material, Tube
    from twin.units import CM

    exp, verdict = tiny_run
    assert [p.name for p in find_fill_images(exp)] == ["fill.jpg"]
    assert len(find_images(exp).images) == 2
    labels = cv2.imread(str(exp / "truth" / "labels" / "fill" / "fill.png"),
                        cv2.IMREAD_UNCHANGED)
    assert cv2.imread(str(exp / "fill" / "fill.jpg")) is not None
    assert labels.shape == (50, 150)  # the 1 x 3 cm wall at 5 px/mm
    truth = intensity_of_segregation(*cell_counts(labels, (4, 20)))
    stored = json.loads((exp / "verdict.json").read_text())
    # The mixed level is the fill label image's exact I_s, given to the verdict rules.
    assert stored["mixed_level"] == verdict["mixed_level"] == truth
    assert stored["rules"]["mixed_level"] == truth
    assert 0.0 < truth < 1.0 and set(np.unique(labels)) == {0, 1, 2}
    # Settled by the protocol's kinetic-energy criterion, not by its time cap.
    protocol = SPEC.protocol()
    fill = stored["fill"]
    assert fill["settled"] is True
    assert fill["kinetic_energy_per_mass"] < protocol.settle_kinetic_energy
    assert protocol.settle_min_time <= fill["time"] < protocol.settle_max_time
    # The beads fell under -z: the settled fill lies lower than the random packing it
    # started from, and both trials' first photographs start from it (identical truth).
    tube = Tube(length=SPEC.length_cm * CM, side=SPEC.height_cm * CM)
    bead = Material(restitution=CONFIG.restitution, youngs_modulus=CONFIG.youngs_modulus)
    packing = _tube_scene(SPEC, tube, [bead, bead], CONFIG.fill, SPEC.seed)
    settled = Simulation.load_checkpoint(exp / "checkpoints" / "fill.npz",
                                         gravity=np.array([0.0, 0.0, -9.80665]))
    assert settled.n == len(packing.radii) == 61
    drop = packing.positions[:, 2].mean() - settled.positions[:, 2].mean()
    assert drop > 0.5 * SPEC.large_mm * 1e-3, drop
    first = [(exp / "truth" / "labels" / t / "right" / "step_000.png").read_bytes()
             for t in ("rock_rotate", "control")]
    assert first[0] == first[1]


def test_rockrotate_analyze_reads_the_fill_as_the_mixed_level(tiny_run, tmp_path):
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment

    exp, verdict = tiny_run
    result = analyze_experiment(exp, AnalysisConfig(progress=False, workers=1))
    assert result.fill["images"] == [str(exp / "fill" / "fill.jpg")]
    # The closed-loop tolerance on one photograph's I_s.
    assert result.fill["mixed_level"] == pytest.approx(verdict["mixed_level"], abs=0.02)


def test_resume_after_a_kill_gives_identical_files(tiny_run, tmp_path):
    exp, _ = tiny_run
    before = _files(exp)
    # Killed after rock_rotate's photograph: control, the fill photograph and every
    # finished-run file are lost; the settled fill's checkpoint survives.
    killed = tmp_path / "killed"
    shutil.copytree(exp, killed)
    for name in ("twin.toml", "verdict.json", "truth.csv", "experiment.toml",
                 "fill/fill.jpg", "truth/labels/fill/fill.png", "control/right/step_000.jpg",
                 "truth/labels/control/right/step_000.png",
                 "checkpoints/control_phase000.npz", "checkpoints/control_phase000.json"):
        (killed / name).unlink()
    tube_experiment(SPEC, killed, tube_config=CONFIG)
    assert _files(killed) == before
    # Killed during the settle (nothing on disk): the same seed gives the same folder.
    fresh = tmp_path / "fresh"
    tube_experiment(SPEC, fresh, tube_config=CONFIG)
    assert _files(fresh) == before


def test_a_pour_clears_the_bed_walls_and_itself_and_keeps_the_mixture():
    from twin.experiments import _CONTACT_OVERLAP, _pour_beads

    rng = np.random.default_rng(4)
    lo, hi = np.array([0.0, -0.005, -0.005]), np.array([0.03, 0.005, 0.005])
    radii_of = np.array([1.0e-3, 1.5e-3])
    # A bed of large beads on the floor, neighbours overlapping as settled contacts do.
    x = np.arange(1.5e-3, 0.03 - 1.5e-3, 2.9e-3)
    bed = np.stack([x, np.zeros_like(x), np.full_like(x, -0.005 + 1.5e-3)], axis=1)
    bed_radii = np.full(len(x), 1.5e-3)
    left = np.array([400, 100])  # more than fit: the pour keeps a fraction of each
    centres, species = _pour_beads(bed, bed_radii, left, radii_of, lo, hi, rng)
    counts = np.bincount(species, minlength=2)
    assert 0 < counts[1] < 100 and counts[0] < 400
    # The same fraction of each species (1:1 by volume stays 1:1), to one bead.
    assert abs(counts[0] / 400 - counts[1] / 100) <= 1 / 100
    r = radii_of[species]
    assert np.all(centres - r[:, None] >= lo) and np.all(centres + r[:, None] <= hi)
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=2) - (r[:, None] + r[None])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= 0.0
    to_bed = np.linalg.norm(centres[:, None] - bed[None], axis=2) - (r[:, None] + bed_radii)
    assert to_bed.min() >= 0.0  # at full radii, though bed neighbours overlap by 0.1 mm
    assert 2 * 1.5e-3 - 2.9e-3 < _CONTACT_OVERLAP * 2 * 1.5e-3


def test_tube_config_depth_is_validated():
    from twin.errors import SimulationError

    assert TubeConfig(depth=0.6).depth == 0.6
    for bad in (0.0, 1.0, float("nan"), -0.2):
        with pytest.raises(SimulationError, match=r"^depth must be None or in \(0, 1\)"):
            TubeConfig(depth=bad)


@pytest.mark.slow
def test_a_poured_fill_is_deep_mixed_and_rockrotate_measures_it(tmp_path):
    # 60 % of the side poured (167 beads in 5 pours): the bed covers half the wall, so
    # rockrotate finds the tube and measures the fill (on a one-packing fill of a 10 cm tube,
    # a tenth of the wall, it finds no bead-filled tube). At 2 mm beads of 10 px its I_s is
    # 0.31 against the label image's 0.39: the closed loop's 0.02 needs more pixels a bead.
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment
    from twin.engine import Simulation

    config = TubeConfig(youngs_modulus=1e6, depth=0.6, threads=1)
    exp = tmp_path / "exp"
    verdict = tube_experiment(SPEC, exp, tube_config=config)
    assert verdict["fill"]["settled"] is True and verdict["fill"]["pours"] >= 2
    settled = Simulation.load_checkpoint(exp / "checkpoints" / "fill.npz",
                                         gravity=np.array([0.0, 0.0, -9.80665]))
    volume = settled.radii ** 3
    small = volume[settled.species == 0].sum() / volume.sum()
    assert small == pytest.approx(0.5, abs=(1.5 / 2) ** 3 / settled.n)  # 1:1 to a bead
    side = SPEC.height_cm * 1e-2
    top = (settled.positions[:, 2] + settled.radii).max() + 0.5 * side
    assert top > 0.6 * side
    labels = cv2.imread(str(exp / "truth" / "labels" / "fill" / "fill.png"),
                        cv2.IMREAD_UNCHANGED)
    # A bed at least 0.6 of the side deep, its beads covering at least 60 % of the wall
    # there (a square layer of spheres against a plane covers pi/4).
    assert np.count_nonzero(labels) > 0.6 * 0.6 * labels.size
    result = analyze_experiment(exp, AnalysisConfig(progress=False, workers=1))
    assert result.fill["errors"] == [] and 0.0 < result.fill["mixed_level"] < 1.0
    assert result.measurements["error"].isna().all()


def test_depth_flag_is_the_tube_rungs_only(tmp_path, capsys):
    from twin.cli import main

    code = main(["experiment", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
                 "--fidelity", "periodic", "--depth", "0.5", "--out", str(tmp_path / "a")])
    errors = [line for line in capsys.readouterr().err.splitlines() if line]
    assert code != 0 and len(errors) == 1
    assert "--depth 0.5: only the tube rung pours its fill" in errors[0]
    assert not (tmp_path / "a").exists()
