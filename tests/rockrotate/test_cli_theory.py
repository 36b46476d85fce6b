"""`rockrotate predict`, `fit` and `diagram` in-process through cli.main."""
import json
from pathlib import Path

import numpy as np
import pytest
from skimage.io import imread

from rockrotate.cli import main

TABLE1 = Path(__file__).parents[1] / "data" / "table1" / "table1_outcomes.csv"


def test_predict_json_matches_eq16_by_hand(capsys):
    assert main(["predict", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
                 "--height-cm", "1.8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # K = 0.2 + 0.5 * 4 = 2.2; Pe = 2.2 * 0.5 * 0.4 = 0.44; f/f_c = 180 / (0.44 * 46).
    assert out["size_ratio"] == pytest.approx(0.6, rel=1e-12)
    assert out["peclet"] == pytest.approx(0.44, rel=1e-12)
    assert out["f_over_fc"] == pytest.approx(180 / (0.44 * 46), rel=1e-12)
    assert out["predicted"] == "mixed"
    assert out["boundary_length_cm"] == pytest.approx(409.0909, abs=1e-3)


def test_predict_segregated_beyond_the_boundary_and_options(capsys):
    assert main(["predict", "--small-mm", "3", "--large-mm", "5", "--length-cm", "410",
                 "--height-cm", "1.8", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["predicted"] == "segregated"
    assert main(["predict", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
                 "--height-cm", "1.8", "--concentration", "0.3", "--beta", "1",
                 "--alpha", "0", "--json"]) == 0
    # K = 1: f/f_c = 180 / (46 * 0.7 * 0.4)
    assert json.loads(capsys.readouterr().out)["f_over_fc"] == pytest.approx(180 / 12.88)
    assert main(["predict", "--small-mm", "3", "--large-mm", "5", "--length-cm", "46",
                 "--height-cm", "1.8"]) == 0
    assert "-> mixed" in capsys.readouterr().out


def test_predict_bad_input_is_one_line_error(capsys):
    assert main(["predict", "--small-mm", "5", "--large-mm", "3", "--length-cm", "46",
                 "--height-cm", "1.8"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("rockrotate: error: small_mm must be smaller") and err.count("\n") == 1


def test_fit_json_on_table1(capsys):
    assert main(["fit", str(TABLE1), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"K", "K_interval", "misclassified", "beta", "alpha", "note"} <= set(out)
    assert out["K"] == pytest.approx(180 / 26, rel=1e-12)
    assert out["beta"] is None and out["alpha"] is None and out["misclassified"] == []
    assert main(["fit", str(TABLE1)]) == 0
    assert "K = 6.923" in capsys.readouterr().out


def test_diagram_writes_a_figure(tmp_path, capsys):
    out = tmp_path / "fig5a.png"
    assert main(["diagram", str(TABLE1), "--out", str(out)]) == 0
    image = imread(out)
    assert image.ndim == 3 and image.shape[0] > 300
    # Markers and curves: black, orange (boundary), blue (paper), green (fit) pixels exist.
    rgb = image[..., :3].astype(int)
    assert (rgb.sum(axis=2) < 60).sum() > 500
    assert ((rgb[..., 0] > 200) & (rgb[..., 1] > 100) & (rgb[..., 1] < 160)
            & (rgb[..., 2] < 60)).sum() > 50
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50


def test_fit_missing_file_is_error(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "none.csv")]) == 1
    assert "none.csv" in capsys.readouterr().err
