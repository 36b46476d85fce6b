"""rockrotate.theory: Eqs. 2-12 and 16 against hand-computed values and the paper's limits."""
import numpy as np
import pytest

from rockrotate import theory
from rockrotate.errors import RockrotateError
from rockrotate.units import CM, MM


def test_eq16_boundary_for_paper_constants_is_409_cm():
    # By hand: K = 0.2 + 0.5 * 4 = 2.2; L = 100 H / (K (1 - c)(1 - d)) = 180 cm / 0.44.
    length = 100 * 1.8 * CM / (2.2 * 0.5 * 0.4)
    assert length / CM == pytest.approx(409.0909, abs=1e-3)
    assert theory.boundary_aspect_ratio(0.6, 0.5) * 1.8 * CM == pytest.approx(length, rel=1e-12)
    assert theory.frequency_ratio(length, 1.8 * CM, 0.6, 0.5) == pytest.approx(1.0, rel=1e-12)


def test_eq16_hand_value_for_46_cm_tube():
    # 100 * 1.8 / (2.2 * 46 * 0.5 * 0.4) = 180 / 20.24
    expected = 180 / 20.24
    ratio = theory.frequency_ratio(46 * CM, 1.8 * CM, theory.size_ratio(3 * MM, 5 * MM), 0.5,
                                   beta=0.2, alpha=4)
    assert ratio == pytest.approx(expected, rel=1e-12)
    assert theory.predicted_outcome(ratio) == "mixed"
    assert theory.predicted_outcome(theory.frequency_ratio(5.0, 1.8 * CM, 0.6, 0.5)) \
        == "segregated"


def test_eq16_equals_forcing_over_critical_frequency_with_any_velocity():
    # f = 2U/L and f_c from Eq. 12 with gamma_dot = 2U/H: U cancels (Sec. VII).
    for velocity in (0.05, 0.3, 2.0):
        f = theory.forcing_frequency(velocity, 1.3)
        f_c = theory.critical_frequency(theory.tube_shear_rate(velocity, 0.018), 0.2, 4, 0.5,
                                        0.66)
        assert f / f_c == pytest.approx(theory.frequency_ratio(1.3, 0.018, 0.66, 0.5), 1e-12)


def test_eqs2_3_4_agree_and_limits_hold():
    d1, d2, c, k = 3e-3, 5e-3, np.array([0.1, 0.5, 0.9]), 7.0
    eq2 = theory.segregation_velocity_eq2(k, d1, d2, c)
    eq3 = theory.segregation_velocity_eq3(k, d2, c, d1 / d2)
    np.testing.assert_allclose(eq2, eq3, rtol=1e-12)
    # Eq. 4 with K_S = 0 is Eq. 3 with K_T = K d_2.
    np.testing.assert_allclose(theory.segregation_velocity(k * d2, 0.0, c, d1 / d2), eq3,
                               rtol=1e-12)
    assert theory.segregation_velocity(1.0, 2.0, 0.5, 1.0) == 0.0  # d_bar = 1
    assert theory.segregation_velocity(1.0, 2.0, 1.0, 0.6) == 0.0  # c = 1
    np.testing.assert_array_equal(theory.segregation_flux(1.0, 2.0, np.array([0.0, 1.0]), 0.6),
                                  [0.0, 0.0])
    assert theory.segregation_flux(1.0, 2.0, 0.5, 1.0) == 0.0
    # v_s grows monotonically as c -> 0 (Sec. III).
    v = theory.segregation_velocity(1.0, 2.0, np.linspace(0.99, 0.01, 50), 0.6)
    assert np.all(np.diff(v) > 0)


def test_eq5_eq6_eq8_eq9_eq10_eq11_are_consistent():
    k_t, k_s, c, d_bar, r1, dif = 0.01, 0.03, 0.4, 0.66, 1.5e-3, 2e-6
    v = theory.segregation_velocity(k_t, k_s, c, d_bar)
    assert theory.segregation_flux(k_t, k_s, c, d_bar) == pytest.approx(
        theory.segregation_flux_eq5(v, c), rel=1e-12)
    assert theory.segregation_time(r1, k_t, k_s, c, d_bar) == pytest.approx(r1 / v, rel=1e-12)
    # Eq. 9 with beta = K_T R_1/D, alpha = K_S R_1/D is Eq. 10.
    assert theory.peclet_dimensional(k_t, k_s, c, d_bar, r1, dif) == pytest.approx(
        theory.peclet(k_t * r1 / dif, k_s * r1 / dif, c, d_bar), rel=1e-12)
    # Eq. 11 is 1 / Eq. 12, and t_s = t_D / Pe with D = 0.01 R^2 gamma_dot.
    gamma = 25.0
    t_s = theory.segregation_time_sheared(gamma, 0.2, 3.5, c, d_bar)
    assert t_s * theory.critical_frequency(gamma, 0.2, 3.5, c, d_bar) == pytest.approx(1.0)
    assert t_s == pytest.approx(1 / (0.01 * gamma) / theory.peclet(0.2, 3.5, c, d_bar))


def test_vectorised_over_a_grid_and_infinite_without_driving():
    d = np.array([[0.4, 0.6, 1.0]])
    lh = theory.boundary_aspect_ratio(d, np.array([[0.5], [0.3]]))
    assert lh.shape == (2, 3)
    assert np.isinf(lh[:, 2]).all() and np.all(np.isfinite(lh[:, :2]))
    assert np.isinf(theory.segregation_time(1e-3, 1.0, 1.0, 0.5, 1.0))


def test_size_ratio_rejects_non_positive_diameters():
    with pytest.raises(RockrotateError, match="diameters must be > 0"):
        theory.size_ratio(0.0, 5e-3)
