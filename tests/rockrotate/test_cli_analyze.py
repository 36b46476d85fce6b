"""`rockrotate analyze` in-process: the README's first command, flags and exit codes."""
import json

import pytest
from _rr_painted import SAMPLE, paint

from rockrotate.cli import main


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    """The painted 40-photograph folder (tests/rockrotate/_rr_painted.py), analysed as the README
    analyses the shipped sample (tests/test_sample_data.py runs the README command itself)."""
    out = tmp_path_factory.mktemp("readme") / "out" / "exp-3-5mm-46cm-analysis"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(SAMPLE.parents[1])
        code = main(["analyze", "sample_data/exp-3-5mm-46cm", "--out", str(out), "--quiet"])
    return code, out


def test_painted_folder_is_mixed(readme_run, capsys):
    code, out = readme_run
    assert code == 0
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "mixed", verdict["reasons"]
    assert verdict["images"] == {"total": 40, "measured": 40}
    assert (out / "measurements.csv").exists() and (out / "series.png").exists()
    html = (out / "report.html").read_text()
    # The series figure and four overlays are embedded.
    assert html.count("data:image/png;base64,") == 5


def test_default_output_overrides_and_a_bad_image(tmp_path, capsys):
    exp = tmp_path / "exp"
    paint(exp, "mixed", seed=21)
    (exp / "rock_rotate" / "right" / "IMG_005.jpg").write_bytes(b"\x00garbage")
    code = main(["analyze", str(exp), "--quiet", "--workers", "1", "--length-cm", "500",
                 "--grid", "4x10"])
    captured = capsys.readouterr()
    assert code == 3
    assert "IMG_005.jpg" in captured.err and "exp: mixed" in captured.out
    verdict = json.loads((tmp_path / "exp-analysis" / "verdict.json").read_text())
    assert verdict["experiment"]["length_cm"] == 500
    # Eq. 16, paper constants: the d_bar = 0.6 boundary is at 409 cm, so 500 cm segregates.
    assert verdict["experiment"]["predicted"] == "segregated"
    assert verdict["config"]["grid"] == [4, 10]


@pytest.mark.parametrize("argv, message", [
    (["--scheduler", "tcp://x:1"], "--scheduler needs --batch"),
    (["--grid", "4by20"], "grid"),
    (["--colors", "red"], "--colors must be two colours"),
])
def test_usage_errors_are_one_line(argv, message, capsys):
    assert main(["analyze", str(SAMPLE), *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
