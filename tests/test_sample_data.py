"""sample_data/: the twin-made experiment of the README's first command, and its truth.

README: rockrotate analyze sample_data/twin-3-5mm-46cm --out out/twin-3-5mm-46cm-analysis
"""
import json
import re
import shlex
from pathlib import Path

import pandas as pd
import pytest

from rockrotate.classify import classify_series

ROOT = Path(__file__).resolve().parents[1]
NAME = "twin-3-5mm-46cm"
SAMPLE = ROOT / "sample_data" / NAME
KEYS = ["trial", "side", "step"]


def _photographs(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.glob("*/*/step_*.jpg"))


@pytest.fixture(scope="module")
def truth():
    return pd.read_csv(SAMPLE / "truth.csv")


def test_sample_is_small_complete_and_mixed_by_its_truth(truth):
    total = sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file())
    assert total <= 5_000_000  # issue 5: <= 5 MB
    photos = _photographs(SAMPLE)
    assert len(photos) == 80 and len(truth) == 80
    named = {f"{r.trial}/{r.side}/step_{r.step:03d}.jpg" for r in truth.itertuples()}
    assert named == set(photos)  # one truth row per photograph, keyed as analyze numbers them
    for name in ("experiment.toml", "twin.toml", "verdict.json"):
        assert (SAMPLE / name).is_file()
    assert truth["intensity_of_segregation"].between(0, 1).all()
    assert classify_series(truth).verdict == "mixed"  # Eq. 16: f/f_c = 8.9 for this tube


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    from rockrotate.cli import main

    out = tmp_path_factory.mktemp("readme") / "out" / f"{NAME}-analysis"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(ROOT)
        code = main(["analyze", f"sample_data/{NAME}", "--out", str(out), "--quiet"])
    return code, out


def test_readme_first_command_gives_the_truth_verdict(readme_run, truth):
    code, out = readme_run
    assert code == 0
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["images"] == {"total": 80, "measured": 80}
    assert verdict["verdict"] == classify_series(truth).verdict == "mixed", verdict["reasons"]
    assert (out / "report.html").exists() and (out / "series.png").exists()


def test_readme_first_command_recovers_every_photographs_true_is(readme_run, truth):
    # Issue 5's closed loop on the shipped folder. Measured (2026-12-13): max |dI_s| 0.012,
    # mean 0.0023 over the 80 photographs.
    _, out = readme_run
    measured = pd.read_csv(out / "measurements.csv")
    merged = measured.merge(truth, on=KEYS, suffixes=("", "_truth"), validate="one_to_one")
    assert len(merged) == 80 and merged["error"].isna().all()
    error = merged["intensity_of_segregation"] - merged["intensity_of_segregation_truth"]
    assert error.abs().max() <= 0.02, error.describe()


def _readme_command():
    """The `twin experiment ...` command of sample_data/README.md, as an argv list."""
    text = (ROOT / "sample_data" / "README.md").read_text(encoding="utf-8")
    match = re.search(r"^twin (experiment .*?)(?:&&|$)", text.replace("\\\n", " "),
                      flags=re.MULTILINE)
    assert match, "sample_data/README.md has no `twin experiment` command"
    return shlex.split(match.group(1))


@pytest.mark.slow
def test_readme_twin_command_reproduces_the_sample(tmp_path):
    from twin.cli import main

    argv = _readme_command()
    assert argv[argv.index("--out") + 1] == f"sample_data/{NAME}"
    argv[argv.index("--out") + 1] = str(tmp_path / NAME)
    assert main([*argv, "--no-progress"]) == 0
    again = tmp_path / NAME
    assert _photographs(again) == _photographs(SAMPLE)
    for name in _photographs(SAMPLE):
        assert (again / name).read_bytes() == (SAMPLE / name).read_bytes(), name
    pd.testing.assert_frame_equal(pd.read_csv(again / "truth.csv"),
                                  pd.read_csv(SAMPLE / "truth.csv"))
    for name in ("experiment.toml", "twin.toml"):
        assert (again / name).read_bytes() == (SAMPLE / name).read_bytes(), name
    # the verdict's statistics are reductions over the I_s series: NumPy's SIMD sums may
    # differ in the last bits between NumPy builds (the shipped file's <= 1.3e-15 relative
    # differences on 2026-12-24, with photographs and truth identical to the byte); its
    # words, counts and structure exactly, its floats to 1e-12
    assert _same_json(json.loads((again / "verdict.json").read_text()),
                      json.loads((SAMPLE / "verdict.json").read_text()))


def _same_json(a, b, rel: float = 1e-12) -> bool:
    """JSON values equal, floats within ``rel`` (relative)."""
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, (int, float)) and isinstance(b, (int, float))
                and abs(a - b) <= rel * max(abs(a), abs(b), 1e-300))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_json(a[k], b[k], rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_json(x, y, rel) for x, y in zip(a, b))
    return type(a) is type(b) and a == b
