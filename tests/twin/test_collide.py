"""Single impacts against the LIGGGHTS 3.8 figures of /work/shared/bench/README.md."""
import json

import pytest

from twin.cli import main


# dt = 1e-5: a faithful re-implementation of the LIGGGHTS law and of nve/sphere (half-step
# velocities in the damping and the spring increment, touching counts as a wall contact)
# reproduces LIGGGHTS's printed digits; the tolerance is half a unit of the last digit.
@pytest.mark.parametrize("case, key, reference, half_unit", [
    ("wall", "restitution", 0.5061, 0.00005),
    ("wall", "contact_time_s", 1.662e-4, 0.0005e-4),
    ("pair", "restitution", 0.5032, 0.00005),
    ("pair", "contact_time_s", 1.441e-4, 0.0005e-4),
    ("oblique", "vx_out", 0.69411, 0.000005),
    ("oblique", "omega_y_out", 503.64, 0.005),
    ("oblique", "slip_restitution", 0.061, 0.0005),
])
def test_production_step_matches_liggghts_digits(collision, case, key, reference, half_unit):
    assert collision(case, dt=1e-5)[key] == pytest.approx(reference, abs=half_unit)


# Converged (dt = 1e-7) values: the issue asks e to 0.5 %, contact times and the oblique
# rebound to 1 %; LIGGGHTS printed 5 digits, so we also hold them to 2e-4 relative.
@pytest.mark.parametrize("case, key, reference", [
    ("wall", "restitution", 0.49996),
    ("wall", "contact_time_s", 1.7013e-4),
    ("pair", "restitution", 0.50000),
    ("pair", "contact_time_s", 1.4810e-4),
    ("oblique", "vx_out", 0.69830),
    ("oblique", "omega_y_out", 497.75),
])
def test_converged_values_match_liggghts(collision, case, key, reference):
    assert collision(case, dt=1e-7)[key] == pytest.approx(reference, rel=2e-4)


def test_converged_restitution_is_the_requested_one(collision):
    # The LIGGGHTS damping reproduces e = 0.5 exactly as dt -> 0 (README): 0.5 % asked.
    assert collision("wall", dt=1e-7)["restitution"] == pytest.approx(0.5, rel=5e-3)
    assert collision("pair", dt=1e-7)["restitution"] == pytest.approx(0.5, rel=5e-3)


@pytest.mark.parametrize("case", ["wall", "pair"])
def test_elastic_contact_lasts_the_hertz_time(collision, case):
    # e = 1: no damping, the contact time is Hertz's 2.868 (m*^2/(R* Y*^2 v))^(1/5). The issue
    # asks 2 %; the gap-crossing interpolation error is O((dt/t_c)^2) ~ 1e-6, so hold 1e-4.
    # The rebound speed equals the approach speed to the O((dt/t_c)^2) Verlet error.
    result = collision(case, dt=1e-7, restitution=1.0)
    assert result["contact_time_s"] == pytest.approx(result["hertz_time_s"], rel=1e-4)
    assert result["restitution"] == pytest.approx(1.0, abs=1e-5)


def test_peak_overlap_and_force_match_liggghts(collision):
    # README: 1 m/s wall impact at dt = 1e-7, peak force 0.2526 N, peak overlap 41.6 um.
    result = collision("wall", dt=1e-7)
    assert result["peak_force_n"] == pytest.approx(0.2526, abs=0.00005 + 1e-4)
    assert result["peak_overlap_m"] == pytest.approx(41.6e-6, abs=0.05e-6 + 0.05e-6)


def test_cli_prints_the_issue_keys(capsys):
    assert main(["collide", "--case", "oblique", "--speed", "1.0", "--dt", "1e-5",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("restitution", "contact_time_s", "vx_out", "omega_y_out"):
        assert key in result
    assert result["vx_out"] == pytest.approx(0.69411, abs=5e-6)


def test_cli_refuses_an_unsafe_step(capsys):
    assert main(["collide", "--dt", "5e-5"]) == 1
    err = capsys.readouterr().err
    assert "exceeds the safe limit" in err and "allow_unsafe_dt" in err
