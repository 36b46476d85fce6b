"""benchmarks/left_right.py: each run's left - right per trial and source, and the pool."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from twin.experiments import ExperimentSpec, twin_toml

RR_RIGHT, CONTROL = 0.30, 0.40
BED = {"bulk_c_r0": 0.3, "bulk_c_r1": 0.5, "bulk_c_r2": 0.5, "bulk_c_r3": 0.7}


@pytest.fixture
def script(benchmark_script):
    return benchmark_script("left_right")


def _run(folder: Path, split: float, *, seed: int, rocks: int = 16) -> Path:
    """A finished run whose photographs' rock_rotate left plateau lies ``split`` below its right
    one and whose bed profile is the same in every photograph."""
    rng = np.random.default_rng(seed)
    rows = [{"trial": trial, "side": side, "step": step,
             "intensity_of_segregation": (CONTROL if trial == "control" else
                                          RR_RIGHT - (split if side == "left" else 0.0))
             + rng.normal(0.0, 0.002), **BED}
            for trial in ("rock_rotate", "control") for side in ("left", "right")
            for step in range(rocks // 2)]
    spec = ExperimentSpec(small_mm=3.0, large_mm=5.0, length_cm=46.0, rocks=rocks,
                          fidelity="periodic", seed=seed)
    folder.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(folder / "truth.csv", index=False)
    (folder / "verdict.json").write_text(json.dumps({"verdict": "inconclusive",
                                                     "mixed_level": 0.1}))
    (folder / "twin.toml").write_text(twin_toml(spec, {}))
    return folder


def test_splits_are_in_units_of_the_control_level(script, tmp_path):
    row = script.side_splits(_run(tmp_path / "a", 0.04, seed=1))
    assert (row["pair"], row["length_cm"], row["seed"], row["fidelity"]) == (
        "3/5", "46", 1, "periodic")
    assert row["photographs_rock_rotate_left_minus_right"] == pytest.approx(-0.04 / CONTROL,
                                                                             abs=0.01)
    assert abs(row["photographs_control_left_minus_right"]) < 0.01
    assert row["bed_rock_rotate_left_minus_right"] == pytest.approx(0.0, abs=1e-12)
    assert row["bed_control_left_minus_right"] == pytest.approx(0.0, abs=1e-12)


def test_the_pool_finds_a_split_every_run_shares(script, tmp_path):
    runs = [_run(tmp_path / f"r{i}", split, seed=i)
            for i, split in enumerate((0.02, 0.03, 0.025, 0.035))]
    assert script.runs_of([tmp_path / "r0", tmp_path]) == [tmp_path / "r0"]
    table = pd.DataFrame([script.side_splits(run) for run in runs])
    rock_rotate = script.pooled(table["photographs_rock_rotate_left_minus_right"], 0.99)
    assert (rock_rotate["runs"], rock_rotate["negative"], rock_rotate["positive"]) == (4, 4, 0)
    assert rock_rotate["mean"] == pytest.approx(-0.0275 / CONTROL, abs=0.01)
    assert rock_rotate["low"] < rock_rotate["mean"] < rock_rotate["high"] < 0
    assert rock_rotate["sign_test_p"] == pytest.approx(0.125)
    control = script.pooled(table["photographs_control_left_minus_right"], 0.99)
    assert control["low"] < 0 < control["high"]


def test_the_pool_of_one_run_has_no_interval(script):
    single = script.pooled([-0.1, float("nan")], 0.99)
    assert single["runs"] == 1 and np.isnan(single["low"]) and np.isnan(single["high"])


def test_sign_test_is_the_exact_binomial_tail(script):
    assert script.sign_test(4, 0) == pytest.approx(2 / 16)
    assert script.sign_test(13, 2) == pytest.approx(2 * (1 + 15 + 105) / 2 ** 15)
    assert script.sign_test(3, 3) == 1.0 and np.isnan(script.sign_test(0, 0))
