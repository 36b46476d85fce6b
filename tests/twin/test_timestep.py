"""Rayleigh and Hertz times, and the refusal of an unsafe step."""
import math

import pytest

from twin.config import Integration, Material
from twin.errors import SimulationError
from twin.timestep import (HERTZ_CONSTANT, check_time_step, effective_modulus,
                           effective_shear_modulus, hertz_time, rayleigh_time)

REF = Material(restitution=0.5, youngs_modulus=3.0e7, poisson_ratio=0.33)
R = 0.0015


def test_readme_moduli_and_rayleigh_time():
    assert effective_modulus(REF, REF) == pytest.approx(1.68331e7, rel=1e-5)
    assert effective_shear_modulus(REF, REF) == pytest.approx(3.37671e6, rel=1e-5)
    t_r = rayleigh_time(R, REF)
    assert t_r == pytest.approx(4.7691e-5, rel=1e-4)
    assert 1e-5 / t_r == pytest.approx(0.20968102, rel=1e-6)  # LIGGGHTS's warning figure


def test_hertz_constant_and_time():
    # 2 (5/4)^(2/5) (2/5) B(2/5, 1/2) (3/4)^(2/5) = 2.86827 (LIGGGHTS quotes 2.87).
    assert HERTZ_CONSTANT == pytest.approx(2.86827, abs=1e-5)
    m = 1000 * 4 / 3 * math.pi * R ** 3
    # the README's 1.557e-4 s is this formula with m* = m, R* = R at 1 m/s
    assert hertz_time(effective_mass=m, effective_radius=R, effective_modulus=1.68331e7,
                      speed=1.0) == pytest.approx(1.557e-4, rel=1e-3)


def test_reference_step_is_accepted_and_a_larger_one_refused():
    limit = check_time_step([R], [REF], Integration(dt=1e-5))
    assert limit == pytest.approx(0.25 * 4.7691e-5, rel=1e-4)
    with pytest.raises(SimulationError, match=r"dt = 2e-05 s exceeds the safe limit 1\.192e-05"):
        check_time_step([R], [REF], Integration(dt=2e-5))
    assert check_time_step([R], [REF], Integration(dt=2e-5, allow_unsafe_dt=True)) == limit


def test_smallest_species_sets_the_limit():
    limit = check_time_step([0.4 * R, R], [REF, REF], Integration(dt=1e-6))
    assert limit == pytest.approx(0.25 * rayleigh_time(0.4 * R, REF), rel=1e-12)


def test_hertz_limit_at_high_speed():
    # At 1000 m/s the Hertz time (v^-1/5) drops below the Rayleigh time.
    with pytest.raises(SimulationError, match="Hertz time"):
        check_time_step([R], [REF], Integration(dt=1e-5, max_speed=1000.0))


def test_a_stiff_wall_shortens_the_limit():
    # A 100x stiffer wall: Y* -> ~2 Y*(bead), bead-wall t_H at 1000 m/s becomes the limit.
    steel = Material(restitution=0.5, youngs_modulus=3e9)
    fast = Integration(dt=1e-6, max_speed=1000.0)
    soft_limit = check_time_step([R], [REF], fast)
    with pytest.raises(SimulationError, match="bead-wall Hertz time"):
        check_time_step([R], [REF], Integration(dt=0.99 * soft_limit, max_speed=1000.0),
                        [steel])
