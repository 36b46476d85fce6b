"""benchmarks/twin_phase_diagram.py: the per-run table of a DEM sweep and the seed comparison."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rockrotate.classify import classify_series
from twin.experiments import ExperimentSpec
from twin.sweep import summary_row


@pytest.fixture
def script(benchmark_script):
    return benchmark_script("twin_phase_diagram")


def _run(folder: Path, length_cm: float, rr_level: float, *, rocks: int = 12, seed: int = 0):
    """A run folder whose I_s series plateau at rr_level (rock_rotate) and 0.40 (control)."""
    rng = np.random.default_rng(seed)
    rows = [{"trial": trial, "side": side, "step": step,
             "intensity_of_segregation": (rr_level if trial == "rock_rotate" else 0.40)
             + rng.normal(0.0, 0.005)}
            for trial in ("rock_rotate", "control") for side in ("left", "right")
            for step in range(rocks // 2)]
    table = pd.DataFrame(rows)
    spec = ExperimentSpec(small_mm=3.0, large_mm=5.0, length_cm=length_cm, rocks=rocks,
                          fidelity="periodic")
    record = {**classify_series(table).to_dict(), "experiment": spec.experiment_metadata()}
    folder.mkdir(parents=True)
    table.to_csv(folder / "truth.csv", index=False)
    (folder / "verdict.json").write_text(json.dumps(record))
    return summary_row(record, folder, images=len(table), fidelity="periodic")


def test_run_table_reads_the_verdict_statistics_and_rocks(script, tmp_path):
    summary = pd.DataFrame([_run(tmp_path / "a", 46.0, 0.40),
                            _run(tmp_path / "b", 10.0, 0.20, rocks=8)])
    runs = script.run_table(summary)
    assert list(runs["length_cm"]) == [10.0, 46.0]  # sorted by length
    assert list(runs["rocks"]) == [8, 12]
    assert list(runs["verdict"]) == ["mixed", "segregated"]
    # (control - rock_rotate) / control: 0.5 when rock_rotate sits at half the control
    # level, 0 when at it; the series' noise (0.005 on 0.4) bounds the error.
    assert runs.loc[0, "ctl_minus_rr"] == pytest.approx(0.5, abs=0.03)
    assert runs.loc[1, "ctl_minus_rr"] == pytest.approx(0.0, abs=0.03)
    assert (runs["ctl_minus_rr_lo"] < runs["ctl_minus_rr"]).all()
    assert (runs["ctl_minus_rr"] < runs["ctl_minus_rr_hi"]).all()
    assert runs["left_minus_right"].abs().max() < 0.03
    json.dumps(script.records(runs), allow_nan=False)  # results.json refuses NaN


def test_seed_comparison_joins_on_pair_and_length(script, tmp_path):
    first = script.run_table(pd.DataFrame([_run(tmp_path / "a", 10.0, 0.20),
                                           _run(tmp_path / "b", 46.0, 0.40)]))
    second = script.run_table(pd.DataFrame([_run(tmp_path / "c", 10.0, 0.38, seed=1)]))
    joined = script.seed_comparison(first, second)
    assert len(joined) == 1 and joined.loc[0, "length_cm"] == 10.0
    assert joined.loc[0, "verdict_seed1"] == "mixed"
    assert joined.loc[0, "verdict_seed2"] != "mixed"
    with pytest.raises(ValueError, match="no finished run"):
        script.seed_comparison(first, pd.DataFrame())


def test_profile_intensity_of_the_bed_depth_profile(script):
    truth = pd.DataFrame({"bulk_c_r0": [0.0, 0.5, np.nan, 0.04],
                          "bulk_c_r1": [0.0, 0.5, 0.0, 0.14],
                          "bulk_c_r2": [1.0, 0.5, 1.0, 0.61],
                          "bulk_c_r3": [1.0, 0.5, 1.0, 0.91]})
    intensity = script.profile_intensity(truth)
    # Sieved into bands of one species: 1 (an empty band is left out); the same mixture in
    # every band: 0; a measured sieved 3/5 mm control bed (rows of a periodic run): 0.71.
    assert intensity[:3] == pytest.approx([1.0, 0.0, 1.0], abs=1e-12)
    assert intensity[3] == pytest.approx(0.71, abs=0.005)
    with pytest.raises(ValueError, match="row bands"):
        script.profile_intensity(truth.assign(bulk_c_r1=np.nan, bulk_c_r2=np.nan))
