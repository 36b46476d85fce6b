"""`rockrotate measure` in-process: JSON and table output, failures, overlays, calibration."""
import json

import pytest

from rockrotate.cli import main
from rockrotate.io.write import write_image

TUBE = dict(length_px=700, height_px=180)
KEYS = {"path", "intensity_of_segregation", "fraction_a", "cells_used", "count_pitch", "error"}


@pytest.fixture(scope="module")
def files(paint, tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    good = [write_image(folder / f"step{i}.png", paint(seed=i, pattern=p, **TUBE).image)
            for i, p in ((1, "mixed"), (2, "segregated"))]
    bad = folder / "broken.jpg"
    bad.write_text("this is not a photograph")
    return good, bad


def test_json_lists_one_object_per_image(files, capsys):
    good, _ = files
    assert main(["measure", *map(str, good), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["path"] for r in rows] == [str(p) for p in good]
    assert all(set(r) == KEYS and r["error"] is None for r in rows)
    # mixed below segregated (truths ~0.1 and ~0.45)
    assert rows[0]["intensity_of_segregation"] < 0.2 < rows[1]["intensity_of_segregation"]


def test_a_bad_image_fails_alone_with_exit_3(files, capsys):
    good, bad = files
    code = main(["measure", str(good[0]), str(bad), str(good[1]), "--json"])
    captured = capsys.readouterr()
    rows = json.loads(captured.out)
    assert code == 3
    assert [r["error"] is None for r in rows] == [True, False, True]
    assert "broken.jpg" in rows[1]["error"] and "\n" not in rows[1]["error"]
    assert "broken.jpg" in captured.err


def test_table_output(files, capsys):
    good, _ = files
    assert main(["measure", str(good[0]), "--grid", "2x10"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:4] == ["image", "I_s", "frac_A", "cells"]
    assert out[1].split()[3] == "20"


def test_overlay_and_calibration_files(files, tmp_path, capsys):
    good, _ = files
    cal = tmp_path / "model.json"
    args = ["measure", *map(str, good), "--json", "--calibration", str(cal),
            "--overlay", str(tmp_path / "check")]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert cal.exists()
    assert sorted(p.name for p in (tmp_path / "check").iterdir()) == [
        "step1_overlay.png", "step2_overlay.png"]
    # second run loads the saved model: identical numbers
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out) == first


def test_count_pitch_option(files, capsys):
    # this small tube's 4 x 20 cells are too small for a lattice (automatic pitch 1); pitch 2
    # asked for moves I_s by the point-count error of ~400 points per cell (2.8e-3 measured)
    good, _ = files
    runs = {}
    for option in ([], ["--count-pitch", "2"]):
        assert main(["measure", str(good[0]), "--json", *option]) == 0
        runs[len(option)] = json.loads(capsys.readouterr().out)[0]
    assert runs[0]["count_pitch"] == 1 and runs[2]["count_pitch"] == 2
    assert abs(runs[0]["intensity_of_segregation"] - runs[2]["intensity_of_segregation"]) <= 0.01


@pytest.mark.parametrize("option", [["--grid", "4by20"], ["--roi", "1,2,3"],
                                    ["--colors", "#zzzzzz,#000000"], ["--scale", "2"],
                                    ["--count-pitch", "0"]])
def test_bad_options_are_one_line_errors(files, capsys, option):
    good, _ = files
    assert main(["measure", str(good[0]), *option]) == 1
    err = capsys.readouterr().err
    assert err.startswith("rockrotate: error:") and err.count("\n") == 1
