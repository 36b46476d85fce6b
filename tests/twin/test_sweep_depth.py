"""`twin sweep --depth D`: the tube rung's poured bed, passed to every run and recorded."""
import json
import tomllib

import pandas as pd
import pytest

from twin.cli import main
from twin.tube_rung import DEFAULT_DEPTH

# A tiny tube (2/3 mm beads, 3 x 1 x 1 cm, E = 1 MPa), one rock per trial.
TINY = ["sweep", "--size-ratios", "2/3", "--lengths-cm", "3", "--height-cm", "1.0",
        "--rocks", "1", "--fidelity", "tube", "--youngs-mpa", "1", "--threads", "1",
        "--no-progress"]


def _captured_tube_config(monkeypatch, argv):
    import twin.sweep

    seen = {}

    def fake_run_sweep(specs, out, *, tube_config=None, **_):
        seen["config"] = tube_config
        return pd.DataFrame({"verdict": ["mixed"] * len(specs)})

    monkeypatch.setattr(twin.sweep, "run_sweep", fake_run_sweep)
    assert main(argv) == 0
    return seen["config"]


def test_the_flag_reaches_the_tube_rungs_config(monkeypatch, tmp_path):
    argv = TINY + ["--out", str(tmp_path / "s")]
    assert _captured_tube_config(monkeypatch, argv + ["--depth", "0.35"]).depth == 0.35
    # Without the flag, the tube rung's default bed (as `twin experiment`).
    assert _captured_tube_config(monkeypatch, argv).depth == DEFAULT_DEPTH


@pytest.mark.parametrize("fidelity", ["continuum", "periodic"])
def test_the_flag_is_the_tube_rungs_only(tmp_path, capsys, fidelity):
    out = tmp_path / "s"
    code = main(["sweep", "--size-ratios", "3/5", "--lengths-cm", "46", "--fidelity", fidelity,
                 "--depth", "0.5", "--no-progress", "--out", str(out)])
    errors = [line for line in capsys.readouterr().err.splitlines() if line]
    assert code != 0 and len(errors) == 1
    assert f"--depth 0.5: only the tube rung pours its fill (--fidelity tube), not the " \
           f"{fidelity} rung" in errors[0]
    assert not out.exists()


def test_a_bad_depth_is_one_line_naming_it(tmp_path, capsys):
    out = tmp_path / "s"
    code = main(TINY + ["--depth", "1.2", "--out", str(out)])
    errors = [line for line in capsys.readouterr().err.splitlines() if line]
    assert code != 0 and len(errors) == 1 and "depth must be None or in (0, 1)" in errors[0]
    assert not (out / "runs").exists()


@pytest.mark.slow
def test_a_tube_sweep_pours_to_the_depth_and_records_it(tmp_path):
    out = tmp_path / "s"
    assert main(TINY + ["--depth", "0.4", "--out", str(out)]) == 0
    (run,) = (out / "runs").iterdir()
    toml = tomllib.loads((run / "twin.toml").read_text())
    assert toml["tube_rung"]["depth"] == 0.4
    fill = json.loads((run / "verdict.json").read_text())["fill"]
    assert fill["settled"] is True and fill["pours"] >= 2  # poured, not one packing
    summary = pd.read_csv(out / "summary.csv")
    assert summary["source"].tolist() == [
        "label images of the rendered photographs (tube rung, bed poured to 0.4 of the side)"]
