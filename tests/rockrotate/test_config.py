"""rockrotate.config: units at the edge, experiment.toml + overrides, checks name the value."""
import dataclasses

import pytest

from rockrotate.config import AnalysisConfig, Experiment, VerdictRules, to_dict
from rockrotate.errors import RockrotateError


def test_from_user_converts_to_si():
    e = Experiment.from_user(small_mm=3, large_mm=5, length_cm=46, height_cm=1.8)
    assert (e.small, e.large) == pytest.approx((3e-3, 5e-3), rel=1e-12)
    assert (e.length, e.height) == pytest.approx((0.46, 0.018), rel=1e-12)
    assert e.size_ratio == pytest.approx(0.6, rel=1e-12)
    assert e.concentration == 0.5 and e.missing == ()
    assert e.to_user()["length_cm"] == pytest.approx(46, rel=1e-12)


def test_frozen_and_keyword_only():
    e = Experiment.from_user(small_mm=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.small = 1.0
    with pytest.raises(TypeError):
        Experiment(0.003)  # noqa: the fields are keyword-only
    assert e.missing == ("large_mm", "length_cm", "height_cm")


@pytest.mark.parametrize("kwargs, message", [
    (dict(small_mm=-1), "small_mm must be a finite number > 0, got -1.0"),
    (dict(small_mm=5, large_mm=3), "small_mm must be smaller than large_mm = 3"),
    (dict(concentration=1.0), "concentration must be in \\(0, 1\\), got 1.0"),
    (dict(length_cm="long"), "length_cm must be a number, got 'long'"),
])
def test_bad_values_are_named(kwargs, message):
    with pytest.raises(RockrotateError, match=message):
        Experiment.from_user(**kwargs)


def test_toml_then_overrides(tmp_path):
    (tmp_path / "experiment.toml").write_text(
        'small_mm = 2\nlarge_mm = 5\nlength_cm = 246\nheight_cm = 1.8\n')
    e = Experiment.from_folder(tmp_path, length_cm=130, small_mm=None)
    assert e.length == pytest.approx(1.30) and e.small == pytest.approx(2e-3)
    assert e.name == tmp_path.name
    (tmp_path / "experiment.toml").write_text('small = 2\n')
    with pytest.raises(RockrotateError, match="experiment.toml: unknown key 'small'"):
        Experiment.from_folder(tmp_path)
    (tmp_path / "experiment.toml").write_text('small_mm = \n')
    with pytest.raises(RockrotateError, match="experiment.toml: cannot read"):
        Experiment.from_folder(tmp_path)


def test_analysis_config_checks_and_asdict():
    config = AnalysisConfig(grid=[4, 10], workers=2)
    assert config.grid == (4, 10)
    assert to_dict(config)["rules"]["relative_margin"] == VerdictRules().relative_margin
    with pytest.raises(RockrotateError, match="workers must be >= 1, got 0"):
        AnalysisConfig(workers=0)
    with pytest.raises(RockrotateError, match="overrides must be"):
        AnalysisConfig(overrides={"length": 1})


def test_user_units_round_trip_exactly():
    user = Experiment.from_user(small_mm=3, large_mm=5, length_cm=46, height_cm=1.8).to_user()
    assert (user["small_mm"], user["large_mm"], user["length_cm"], user["height_cm"]) == (
        3.0, 5.0, 46.0, 1.8)
