"""rockrotate.report: figures return their axes; report.html is self-contained and renders."""
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _rr_synthetic import CASES, experiment_table
from skimage.io import imread

from rockrotate.classify import classify_series
from rockrotate.config import Experiment
from rockrotate.pipeline import ExperimentResult, theory_metadata
from rockrotate.report import new_axes, plot_overlay, plot_phase_diagram, plot_series

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def synthetic_result(case="boundary"):
    table = experiment_table(CASES[case], seed=4)
    table["path"] = [f"{t}/{s}/IMG_{k:03d}.jpg" for t, s, k in
                     zip(table.trial, table.side, table.step)]
    for column in ("fraction_a", "cells_used", "lacey_index", "height_px", "width_px"):
        table[column] = 1.0
    table["error"] = None
    experiment = Experiment.from_user(small_mm=3, large_mm=5, length_cm=130, height_cm=1.8,
                                      name=f"synthetic-{case}")
    rng = np.random.default_rng(0)
    overlay = (rng.random((60, 300, 3)) * 255).astype(np.uint8)
    return ExperimentResult(folder=Path("synthetic"), experiment=experiment,
                            measurements=table, verdict=classify_series(table), problems=[],
                            metadata=theory_metadata(experiment),
                            overlays=[("painted overlay", overlay)])


def test_plot_functions_take_and_return_axes():
    result = synthetic_result()
    ax = new_axes()
    assert plot_series(result.measurements, verdict=result.verdict, ax=ax) is ax
    # Four series of 15 steps plus four plateau segments.
    assert len(ax.lines) >= 8
    assert plot_overlay(np.zeros((4, 8, 3), np.uint8)) is not None
    summary = pd.DataFrame({"small_mm": [2, 3], "large_mm": [5, 5], "length_cm": [46, 246],
                            "height_cm": [1.8, 1.8], "concentration": [0.5, 0.5],
                            "verdict": ["mixed", "segregated"]})
    ax2 = new_axes()
    assert plot_phase_diagram(summary, ax=ax2) is ax2
    # One filled (mixed) and one open (segregated) marker collection.
    assert len(ax2.collections) == 2


def test_report_is_self_contained(tmp_path):
    out = synthetic_result().write(tmp_path / "analysis")
    html = (out / "report.html").read_text()
    assert {"measurements.csv", "verdict.json", "series.png", "report.html"} <= {
        p.name for p in out.iterdir()}
    sources = re.findall(r'src="([^"]+)"', html)
    assert len(sources) == 2 and all(s.startswith("data:image/png;base64,") for s in sources)
    assert "http://" not in html and "https://" not in html
    assert "boundary" in html and "disagree" in html


def test_report_renders_in_headless_chromium(tmp_path):
    assert Path(CHROMIUM).exists(), "Chromium is needed to check report.html renders"
    out = synthetic_result().write(tmp_path / "analysis")
    shot = tmp_path / "shot.png"
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                        "--disable-quic", "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={profile}", f"--screenshot={shot}",
                        "--window-size=1200,2000", (out / "report.html").as_uri()],
                       check=True, timeout=120, capture_output=True)
    rgb = imread(shot)[..., :3].astype(int)
    assert rgb.shape[:2] == (2000, 1200)
    non_white = (rgb.min(axis=2) < 235).mean()
    # A page of text alone is < 5 % non-white; the series figure and the overlay add well
    # over 10 %, and their lines and noise bring thousands of distinct colours.
    assert non_white > 0.10, non_white
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 2000
    # The plot's two trial colours are present (rock_rotate blue #1f77b4, control red).
    blue = (np.abs(rgb - [31, 119, 180]).sum(axis=2) < 40).sum()
    red = (np.abs(rgb - [214, 39, 40]).sum(axis=2) < 40).sum()
    assert blue > 200 and red > 200


def test_metadata_without_geometry_says_what_is_missing():
    meta = theory_metadata(Experiment.from_user(small_mm=3, large_mm=5))
    assert meta["f_over_fc"] is None and meta["predicted"] is None
    assert "length_cm, height_cm" in meta["theory_note"]
    full = theory_metadata(Experiment.from_user(small_mm=3, large_mm=5, length_cm=46,
                                                height_cm=1.8))
    assert full["f_over_fc"] == pytest.approx(180 / (2.2 * 46 * 0.2), rel=1e-12)
    assert full["boundary_length_cm"] == pytest.approx(409.0909, abs=1e-3)
