"""The tube rung's bed: poured (to 0.7 of the side by default), its photograph, its label
image, the verdict's mixed level, what rockrotate measures of it, and resume after a kill (a
tiny tube: 2/3 mm beads, 3 x 1 x 1 cm, one rock per trial, E = 1 MPa); the one-packing bed on
request; the default bed of the paper's 3/5 mm beads measured by rockrotate within the closed
loop's 0.02 (slow)."""
import json
import shutil

import cv2
import numpy as np
import pytest

from rockrotate.grid import cell_counts
from rockrotate.io.experiment import find_fill_images, find_images
from rockrotate.mixing import intensity_of_segregation
from twin.experiments import ExperimentSpec
from twin.tube_rung import DEFAULT_DEPTH, TubeConfig, tube_experiment

SPEC = ExperimentSpec(small_mm=2, large_mm=3, length_cm=3, height_cm=1.0, rocks=1,
                      fidelity="tube", seed=2)
CONFIG = TubeConfig(youngs_modulus=1e6, threads=1)  # the default bed
PACKED = TubeConfig(youngs_modulus=1e6, fill=0.8, depth=None, threads=1)  # one packing


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    exp = tmp_path_factory.mktemp("tube") / "exp"
    return exp, tube_experiment(SPEC, exp, tube_config=CONFIG)


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _fill_labels(exp):
    return cv2.imread(str(exp / "truth" / "labels" / "fill" / "fill.png"), cv2.IMREAD_UNCHANGED)


def _settled(checkpoints):
    from twin.engine import Simulation

    return Simulation.load_checkpoint(checkpoints / "fill.npz",
                                      gravity=np.array([0.0, 0.0, -9.80665]))


def test_the_bed_is_poured_settled_and_sets_the_mixed_level(tiny_run):
    from twin.periodic import bead_counts

    exp, verdict = tiny_run
    assert [p.name for p in find_fill_images(exp)] == ["fill.jpg"]
    assert len(find_images(exp).images) == 2
    labels = _fill_labels(exp)
    assert cv2.imread(str(exp / "fill" / "fill.jpg")) is not None
    assert labels.shape == (50, 150)  # the 1 x 3 cm wall at 5 px/mm
    truth = intensity_of_segregation(*cell_counts(labels, (4, 20)))
    stored = json.loads((exp / "verdict.json").read_text())
    # The mixed level is the fill label image's exact I_s, given to the verdict rules.
    assert stored["mixed_level"] == verdict["mixed_level"] == truth
    assert stored["rules"]["mixed_level"] == truth
    assert 0.0 < truth < 1.0 and set(np.unique(labels)) == {0, 1, 2}
    assert stored["source"] == ("label images of the rendered photographs (tube rung, bed "
                                "poured to 0.7 of the side)")
    # Poured in several pours, each settled by the protocol's kinetic-energy criterion.
    protocol = SPEC.protocol()
    fill = stored["fill"]
    assert fill["settled"] is True and fill["pours"] >= 2
    assert fill["kinetic_energy_per_mass"] < protocol.settle_kinetic_energy
    assert fill["time"] >= fill["pours"] * protocol.settle_min_time
    # Every bead of the bed at 1:1 by volume, and the bed that deep: its top bead above
    # DEFAULT_DEPTH of the side, its beads covering at least 60 % of the wall up there
    # (a square layer of spheres against a plane covers pi/4).
    side = SPEC.height_cm * 1e-2
    volume = 0.6 * DEFAULT_DEPTH * SPEC.length_cm * 1e-2 * side ** 2
    counts = bead_counts(small_diameter=2e-3, large_diameter=3e-3, concentration=0.5,
                         volume=volume)
    settled = _settled(exp / "checkpoints")
    assert np.bincount(settled.species, minlength=2).tolist() == list(counts)
    assert (settled.positions[:, 2] + settled.radii).max() + 0.5 * side > DEFAULT_DEPTH * side
    assert np.count_nonzero(labels) > 0.6 * DEFAULT_DEPTH * labels.size
    # Both trials' first photographs start from the settled bed (identical truth).
    first = [(exp / "truth" / "labels" / t / "right" / "step_000.png").read_bytes()
             for t in ("rock_rotate", "control")]
    assert first[0] == first[1]


def test_rockrotate_analyze_finds_the_tube_and_reads_the_fill(tiny_run):
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment

    exp, verdict = tiny_run
    result = analyze_experiment(exp, AnalysisConfig(progress=False, workers=1))
    assert result.fill["images"] == [str(exp / "fill" / "fill.jpg")]
    assert result.fill["errors"] == [] and result.measurements["error"].isna().all()
    # The closed-loop tolerance on one photograph's I_s.
    assert result.fill["mixed_level"] == pytest.approx(verdict["mixed_level"], abs=0.02)


def test_the_dem_closed_loop_script_measures_a_tube_run_where_it_lies(tiny_run, tmp_path,
                                                                      benchmark_script):
    # benchmarks/dem_closed_loop.py: a tube run is found as such, measured as photographed
    # (its folder left unchanged, the analysis written under OUT) and compared per photograph.
    script = benchmark_script("dem_closed_loop")
    exp, verdict = tiny_run
    assert script.rung_of(exp) == "tube" and script.rung_of(tmp_path) is None
    assert script.runs_of([exp, tmp_path]) == [exp]
    before = _files(exp)
    summary, table = script.check_run(exp, tmp_path / "out", workers=1)
    assert _files(exp) == before
    assert (summary["rung"], summary["photographs"], summary["measured"]) == ("tube", 2, 2)
    assert len(table) == 2 and summary["max_abs_dIs"] <= 0.02, table
    assert summary["fill_true"] == pytest.approx(verdict["mixed_level"], abs=1e-12)
    assert summary["verdict"] == summary["truth_verdict"]
    assert (tmp_path / "out" / f"{exp.parent.parent.name}_{exp.name}-analysis").is_dir()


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


@pytest.mark.slow
def test_killed_during_the_pours_the_same_seed_gives_the_same_folder(tiny_run, tmp_path):
    exp, _ = tiny_run
    fresh = tmp_path / "fresh"  # nothing on disk
    tube_experiment(SPEC, fresh, tube_config=CONFIG)
    assert _files(fresh) == _files(exp)


def test_a_pour_clears_the_bed_walls_and_itself_and_keeps_the_mixture():
    from twin.tube_rung import _CONTACT_OVERLAP, _pour_beads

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


def test_the_last_large_bead_finds_the_one_pocket_it_fits():
    # A box 3.16 mm high holds a 3 mm bead (grown by the pour's 5 % margin: 3.15 mm) only
    # with its centre in a 0.01 mm band: 0.3 % of the tries. 40 tries a bead (the per-bead
    # rate) place it one time in eight; the pour's MIN_POUR_TRIES (20000) every time.
    from twin.tube_rung import MIN_POUR_TRIES, _pour_beads

    assert MIN_POUR_TRIES >= 20000
    lo, hi = np.array([0.0, -0.005, -1.58e-3]), np.array([0.03, 0.005, 1.58e-3])
    radii_of = np.array([1.0e-3, 1.5e-3])
    for seed in range(5):
        centres, species = _pour_beads(np.zeros((0, 3)), np.zeros(0), np.array([0, 1]),
                                       radii_of, lo, hi, np.random.default_rng(seed))
        assert species.tolist() == [1] and abs(centres[0, 2]) <= 0.005e-3 + 1e-12


def test_tube_config_bed_is_validated():
    from twin.errors import SimulationError

    assert TubeConfig().depth == DEFAULT_DEPTH == 0.7 and TubeConfig(depth=None).depth is None
    for bad in (0.0, 1.0, float("nan"), -0.2):
        with pytest.raises(SimulationError, match=r"^depth must be None or in \(0, 1\)"):
            TubeConfig(depth=bad)


def test_the_one_packing_bed_on_request_settles_shallow(tmp_path):
    # TubeConfig(depth=None): one packing of ``fill`` of the engine's sites, settled in the
    # level tube: 61 beads, lower than the packing they started from, one settle.
    from twin.config import Material, Tube
    from twin.tube_rung import _settled_fill, _tube_scene
    from twin.units import CM

    tube = Tube(length=SPEC.length_cm * CM, side=SPEC.height_cm * CM)
    bead = Material(restitution=PACKED.restitution, youngs_modulus=PACKED.youngs_modulus)
    packing = _tube_scene(SPEC, tube, [bead, bead], PACKED.fill, SPEC.seed)
    state, record = _settled_fill(packing, SPEC, PACKED, tmp_path)
    assert record["pours"] == 1 and record["settled"] is True and record["beads"] == 61
    settled = _settled(tmp_path)
    assert state == tmp_path / "fill.npz"
    drop = packing.positions[:, 2].mean() - settled.positions[:, 2].mean()
    assert drop > 0.5 * SPEC.large_mm * 1e-3, drop


def _experiment_config(monkeypatch, argv):
    import twin.tube_rung

    seen = {}

    def fake(spec, out, *, tube_config, **_):
        seen["config"] = tube_config
        return {"verdict": "mixed"}

    monkeypatch.setattr(twin.tube_rung, "tube_experiment", fake)
    from twin.cli import main

    assert main(argv) == 0
    return seen["config"]


def test_experiment_flags_choose_the_bed(monkeypatch, tmp_path, capsys):
    from twin.cli import main

    base = ["experiment", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
            "--fidelity", "tube", "--no-progress", "--out", str(tmp_path / "a")]
    assert _experiment_config(monkeypatch, base).depth == DEFAULT_DEPTH
    assert _experiment_config(monkeypatch, base + ["--depth", "0.6"]).depth == 0.6
    packed = _experiment_config(monkeypatch, base + ["--fill", "0.3"])
    assert packed.depth is None and packed.fill == 0.3
    capsys.readouterr()
    for extra, message in ((["--depth", "0.5", "--fill", "0.3"],
                            "--depth 0.5 with --fill 0.3: the tube rung either pours"),
                           (["--depth", "0.5", "--fidelity", "periodic"],
                            "--depth 0.5: only the tube rung pours its fill")):
        code = main(base + extra)
        errors = [line for line in capsys.readouterr().err.splitlines() if line]
        assert code != 0 and len(errors) == 1 and message in errors[0]
    assert not (tmp_path / "a").exists()


@pytest.mark.slow
def test_closed_loop_on_a_default_tube_run_of_the_papers_beads(tmp_path):
    # The default bed (0.7 of the side) of 3/5 mm beads in a 5 cm tube, two rocks per trial, E
    # softened to 3 MPa, photographed at the default camera: rockrotate finds the tube in
    # every photograph and measures each one's I_s within the 0.02 of its label
    # image, the fill's too, and gives the truth series' verdict.
    import pandas as pd
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment

    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=5, rocks=2, fidelity="tube",
                          seed=1)
    exp = tmp_path / "exp"
    verdict = tube_experiment(spec, exp, tube_config=TubeConfig(youngs_modulus=3e6,
                                                                threads=1))
    result = analyze_experiment(exp, AnalysisConfig(progress=False, workers=1))
    assert result.fill["errors"] == [] and result.measurements["error"].isna().all()
    truth = pd.read_csv(exp / "truth.csv")
    table = result.measurements.merge(truth, on=["trial", "side", "step"],
                                      suffixes=("", "_truth"), validate="one_to_one")
    assert len(table) == 4
    error = (table["intensity_of_segregation"] - table["intensity_of_segregation_truth"]).abs()
    assert error.max() <= 0.02, table
    assert result.fill["mixed_level"] == pytest.approx(verdict["mixed_level"], abs=0.02)
