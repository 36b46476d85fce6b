"""rockrotate.pipeline on painted experiments: verdicts, outputs, failures, batch, dask.

Painted photographs are small (``_rr_painted.TINY``, 32 per experiment); the batch fixture
is shared by the output, summary and failure tests. The coarser-grid, dask and boundary
checks measure more images and are marked slow.
"""
import json
import shutil

import numpy as np
import pandas as pd
import pytest
from _rr_painted import SAMPLE, paint

from rockrotate.config import AnalysisConfig
from rockrotate.errors import RockrotateError
from rockrotate.pipeline import analyze_batch, analyze_experiment

FAST = dict(workers=1, progress=False)


@pytest.fixture(scope="module")
def painted(tmp_path_factory):
    """Tiny painted experiments: mixed at 46 cm, segregated at 246 cm (3/5 mm beads)."""
    root = tmp_path_factory.mktemp("painted")
    truth = {
        "exp-mixed": paint(root / "exp-mixed", "mixed", seed=11,
                           metadata=dict(small_mm=3, large_mm=5, length_cm=46)),
        "exp-segregated": paint(root / "exp-segregated", "segregated", seed=12,
                                metadata=dict(small_mm=3, large_mm=5, length_cm=246)),
    }
    return root, truth


@pytest.fixture(scope="module")
def batch(painted, tmp_path_factory):
    """One local batch over both experiments, a corrupt image and an empty experiment."""
    source, _ = painted
    root = tmp_path_factory.mktemp("batch") / "root"
    shutil.copytree(source, root)
    bad = root / "exp-mixed" / "control" / "left" / "IMG_004.jpg"
    bad.write_bytes(b"not a jpeg")
    (root / "exp-empty" / "control" / "left").mkdir(parents=True)
    result = analyze_batch(root, AnalysisConfig(progress=False), workers=2)
    return result, root, bad


def test_batch_summary_and_verdicts(batch):
    result, root, _ = batch
    assert result.out == root.parent / "root-analysis"
    summary = pd.read_csv(result.out / "summary.csv")
    assert set(summary["name"]) == {"exp-mixed", "exp-segregated", "exp-empty"}
    by_name = summary.set_index("name")
    assert by_name.loc["exp-mixed", "verdict"] == "mixed"
    assert by_name.loc["exp-segregated", "verdict"] == "segregated"
    assert by_name.loc["exp-empty", "verdict"] == "failed"
    # Eq. 16, paper constants: f/f_c = 100 H / (2.2 L 0.5 0.4).
    assert by_name.loc["exp-segregated", "f_over_fc"] == pytest.approx(180 / (2.2 * 246 * .2))
    for column in ("small_mm", "large_mm", "size_ratio", "length_cm", "height_cm",
                   "concentration", "plateau_rock_rotate_left", "plateau_control_right"):
        assert column in summary.columns
    # Fig. 5a of the batch, with a fit: mixed at 46 cm and segregated at 246 cm bound K.
    assert (result.out / "diagram.png").stat().st_size > 10_000
    assert not any("diagram.png" in p for p in result.problems)


def test_batch_keeps_going_past_bad_files_and_names_them(batch):
    result, _, bad = batch
    assert result.failed
    assert any(str(bad) in f for f in result.failures)
    assert any("exp-empty" in f and "no images found" in f for f in result.failures)


def test_experiment_outputs(batch, painted):
    result, _, _ = batch
    out = result.out / "exp-mixed-analysis"
    table = pd.read_csv(out / "measurements.csv")
    assert {"trial", "side", "step", "path", "intensity_of_segregation", "fraction_a",
            "cells_used", "error"} <= set(table.columns)
    assert len(table) == 32 and table["error"].notna().sum() >= 1
    # Measured I_s keeps the painter's truth ordering: rock_rotate below control per side.
    truth = painted[1]["exp-mixed"].groupby(["trial", "side"])["intensity_of_segregation"].mean()
    measured = table.groupby(["trial", "side"])["intensity_of_segregation"].mean()
    for side in ("left", "right"):
        assert measured["control", side] > measured["rock_rotate", side]
        assert truth["control", side] > truth["rock_rotate", side]
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "mixed"
    assert verdict["experiment"]["f_over_fc"] == pytest.approx(180 / (2.2 * 46 * 0.2))
    for trial in ("rock_rotate", "control"):
        for side in ("left", "right"):
            assert {"mean", "uncertainty"} <= set(verdict["plateaus"][trial][side])
    assert all({"statistic", "threshold"} <= set(d) for d in verdict["decisions"])
    assert any("IMG_004.jpg" in p for p in verdict["problems"])
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 2 and "mixed" in html


@pytest.mark.slow
def test_coarser_grid_gives_the_same_verdict(painted):
    root, _ = painted
    result = analyze_experiment(root / "exp-mixed", AnalysisConfig(grid=(2, 10), **FAST))
    assert result.verdict.verdict == "mixed", result.verdict.reasons
    assert result.measurements["cells_used"].max() <= 20


def test_swapped_colours_give_the_same_verdict(tmp_path):
    # A is now the blue (small) beads and B red: I_s is symmetric under C -> 1 - C, and the
    # calibration must find which colour is the small bead by itself.
    paint(tmp_path / "swapped", "segregated", seed=5, colors=("#2f5fd0", "#d03a2f"))
    result = analyze_experiment(tmp_path / "swapped", AnalysisConfig(**FAST))
    assert result.verdict.verdict == "segregated", result.verdict.reasons


def test_output_never_inside_the_input():
    with pytest.raises(RockrotateError, match="inside the input folder"):
        analyze_experiment(SAMPLE, AnalysisConfig(**FAST), out=SAMPLE / "analysis")
    with pytest.raises(RockrotateError, match="inside the input folder"):
        analyze_batch(SAMPLE.parent, AnalysisConfig(**FAST), out=SAMPLE.parent / "x")


@pytest.mark.slow
def test_boundary_experiment_is_boundary(tmp_path):
    paint(tmp_path / "boundary", "boundary", seed=7)
    result = analyze_experiment(tmp_path / "boundary", AnalysisConfig(progress=False))
    assert result.verdict.verdict == "boundary", result.verdict.reasons


@pytest.mark.slow
def test_batch_on_a_dask_local_cluster(painted, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    from rockrotate.cli import main

    root = tmp_path / "root"
    shutil.copytree(painted[0] / "exp-segregated", root / "exp-segregated")
    out = tmp_path / "dask-out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        # The CLI path: --scheduler ADDRESS connects its own client to the cluster.
        code = main(["analyze", str(root), "--batch", "--scheduler",
                     cluster.scheduler_address, "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["verdict"]) == ["segregated"]
    assert (out / "exp-segregated-analysis" / "report.html").exists()


@pytest.fixture(scope="module")
def twin_folder(tmp_path_factory):
    """A twin experiment of four photographs (one per series: a mixed bed, small beads at the
    bottom, a gradient, small beads at the left end; the periodic runs' camera: noise 2, JPEG
    92) and their exact I_s. One mixture fit from seed 0 of these four takes the shadowed
    layer of red beads behind for a dark bead colour (I_s up to 0.18 off); 2 of 8 seeds do."""
    import cv2
    from test_twin_photographs import LENGTH, PATTERNS, SIDE, _packing

    from rockrotate.grid import cell_counts
    from rockrotate.mixing import intensity_of_segregation
    from twin.render import Camera, render

    folder = tmp_path_factory.mktemp("twin") / "exp-twin"
    camera = Camera(px_per_mm=5.0, margin_px=40, noise_sigma=2.0, jpeg_quality=92)
    series = [("control", "left"), ("control", "right"), ("rock_rotate", "left"),
              ("rock_rotate", "right")]
    truth = {}
    for i, ((trial, side), phi) in enumerate(zip(series, PATTERNS.values())):
        pos, rad, species = _packing(np.random.default_rng(2000 + 10 * i), phi)
        photo = render(pos, rad, species, length=LENGTH, side=SIDE, facing_wall=-1,
                       camera=camera, seed=0)
        (folder / trial / side).mkdir(parents=True)
        cv2.imwrite(str(folder / trial / side / "IMG_000.png"), photo.image[..., ::-1])
        truth[(trial, side)] = intensity_of_segregation(*cell_counts(photo.labels, (4, 20)))
    return folder, truth


def test_calibration_is_the_typical_fit_of_several_initialisations(twin_folder):
    # Each photograph within the 0.02 of its exact I_s, through the experiment-wide
    # calibration; and so from another seed (restarts from seeds 0-4 and 2-6).
    from rockrotate.measure import measure_image
    from rockrotate.segment import calibrate

    folder, truth = twin_folder
    result = analyze_experiment(folder, AnalysisConfig(**FAST))
    errors = {(r.trial, r.side): abs(r.intensity_of_segregation - truth[(r.trial, r.side)])
              for r in result.measurements.itertuples()}
    assert len(errors) == 4 and max(errors.values()) <= 0.02, errors
    paths = sorted(folder.glob("*/*/IMG_000.png"))
    exact = [truth[(p.parent.parent.name, p.parent.name)] for p in paths]
    for seed in (2,):
        model = calibrate([str(p) for p in paths], seed=seed)
        worst = max(abs(measure_image(str(p), calibration=model).intensity_of_segregation - t)
                    for p, t in zip(paths, exact))
        assert worst <= 0.02, (seed, worst)
