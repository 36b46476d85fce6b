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


def _fill(exp, degree, seed):
    """One photograph of the fill before the first rock, ``degree`` segregated (0 mixed)."""
    from _rr_painted import TINY, generator

    from rockrotate.io.write import write_image
    from rockrotate.painter import paint_tube

    shape = dict(length_px=TINY["length_px"], height_px=TINY["height_px"],
                 small_radius_px=TINY["small_radius_px"], large_radius_px=TINY["large_radius_px"])
    painted = paint_tube(seed=seed, margin_px=24, colors=generator().DEFAULT_COLOURS,
                         pattern=generator().segregation_pattern(
                             degree, small_radius_px=shape["small_radius_px"],
                             large_radius_px=shape["large_radius_px"]), **shape)
    return write_image(exp / "fill" / "IMG_000.jpg", painted.image, jpeg_quality=88)


@pytest.fixture(scope="module")
def segregated_exp(tmp_path_factory):
    exp = tmp_path_factory.mktemp("fill") / "exp"
    paint(exp, "segregated", seed=12)
    return exp


def _analyze(exp, out, *flags):
    code = main(["analyze", str(exp), "--out", str(out), "--quiet", "--workers", "1", *flags])
    return code, json.loads((out / "verdict.json").read_text())


def test_fill_photographs_check_that_the_control_segregated(segregated_exp, tmp_path):
    # both trials sit at the segregated level: "segregated" when the fill was mixed, and
    # "inconclusive" when the fill already looked as segregated as the control
    exp = segregated_exp
    _fill(exp, 0.0, seed=3)
    code, mixed_fill = _analyze(exp, tmp_path / "a")
    assert code == 0 and mixed_fill["verdict"] == "segregated", mixed_fill["reasons"]
    assert mixed_fill["fill"]["mixed_level"] < 0.25
    assert mixed_fill["rules"]["mixed_level"] == mixed_fill["fill"]["mixed_level"]
    assert any(d["name"] == "control_segregated" and d["passed"]
               for d in mixed_fill["decisions"])
    _fill(exp, 0.9, seed=3)
    code, layered_fill = _analyze(exp, tmp_path / "b")
    assert code == 0 and layered_fill["verdict"] == "inconclusive", layered_fill["reasons"]
    assert layered_fill["fill"]["mixed_level"] > 0.3
    # a level given on the command line is used as it is, and the fill is not measured
    code, given = _analyze(exp, tmp_path / "c", "--mixed-level", "0.05")
    assert code == 0 and given["verdict"] == "segregated" and given["fill"] is None
    assert given["rules"]["mixed_level"] == 0.05


def test_an_unreadable_fill_photograph_is_named_and_fails_the_run(segregated_exp, tmp_path,
                                                                   capsys):
    exp = tmp_path / "exp"
    import shutil
    shutil.copytree(segregated_exp, exp)
    (exp / "fill").mkdir(exist_ok=True)
    for old in (exp / "fill").iterdir():
        old.unlink()
    (exp / "fill" / "IMG_000.jpg").write_bytes(b"\x00garbage")
    code, verdict = _analyze(exp, tmp_path / "out")
    assert code == 3
    assert "IMG_000.jpg" in capsys.readouterr().err
    assert verdict["fill"]["mixed_level"] is None
    assert any("not checked" in reason for reason in verdict["reasons"])
