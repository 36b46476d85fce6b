"""Continuum rung (Eq. 7, 1-D in depth): the scheme's invariants, its order, and the physics."""
import math

import numpy as np
import pytest

from rockrotate.grid import cell_edges
from twin.continuum import (ContinuumCase, ContinuumConfig, cell_concentrations,
                            cell_counts_from_profile, diffusivity, face_flux, layer_numbers,
                            run_case, segregation_flux, series_table, simulate, solve_legs)
from twin.errors import SimulationError
from twin.units import CM, MM


def logistic_cell_averages(n, k, y0=0.5):
    """Exact cell averages of c = 1 / (1 + exp(-k (y - y0))) on n equal cells of [0, 1]."""
    faces = np.linspace(0.0, 1.0, n + 1)
    return np.diff(np.logaddexp(0.0, k * (faces - y0)) / k) * n


def eq16_f_over_fc(size_ratio, length, height, beta, alpha, c=0.5):
    """Paper Eq. 16: f/f_c = 100 H / ([beta + (1 - c) alpha] L (1 - c)(1 - d_bar))."""
    return 100 * height / ((beta + (1 - c) * alpha) * length * (1 - c) * (1 - size_ratio))


def test_dimensionless_flux_is_eq6_in_layer_units():
    # 3/5 mm beads, H = 1.8 cm, L = 1.3 m, U = 0.4 m/s: J_s [m/s] = a j(c) H / t_f.
    d1, d2, length, height, speed, beta, alpha = 3 * MM, 5 * MM, 1.3, 1.8 * CM, 0.4, 0.2, 4.0
    shear = 2 * speed / height
    d = diffusivity(d1 / 2, shear)
    assert d == pytest.approx(0.01 * (d1 / 2) ** 2 * shear, rel=1e-15)
    c = np.linspace(0, 1, 11)
    j_s = segregation_flux(c, size_ratio=d1 / d2, k_t=beta * d / (d1 / 2),
                           k_s=alpha * d / (d1 / 2))
    a, b = layer_numbers(d1, d2, length, height)
    t_f = length / speed
    np.testing.assert_allclose(j_s, a * face_flux(c, c, beta, alpha) * height / t_f,
                               rtol=1e-13, atol=1e-18)
    assert b == pytest.approx(d * t_f / height ** 2, rel=1e-13)
    # Eq. 6 limits: d_bar = 1 or c in {0, 1} give no flux.
    assert segregation_flux(0.3, size_ratio=1.0, k_t=1.0, k_s=1.0) == 0.0
    np.testing.assert_array_equal(segregation_flux([0.0, 1.0], size_ratio=0.5, k_t=1, k_s=1), 0)


def test_two_point_flux_is_consistent_and_monotone():
    c = np.linspace(0.0, 1.0, 41)
    left, right = np.meshgrid(c, c, indexing="ij")
    flux = face_flux(left, right, 0.2, 4.0)
    np.testing.assert_allclose(np.diag(flux), c * (1 - c) * (0.2 + 4.0 * (1 - c)), rtol=1e-15)
    assert np.all(np.diff(flux, axis=0) >= 0)  # nondecreasing in c_left
    assert np.all(np.diff(flux, axis=1) <= 0)  # nonincreasing in c_right
    assert np.all(flux[0, :] == 0) and np.all(flux[:, -1] == 0)  # cannot leave [0, 1]


@pytest.mark.parametrize("invert", [False, True])
def test_mass_conserved_to_round_off_and_c_in_unit_interval(rng, invert):
    initial = rng.random((6, 50))
    a = np.array([0.0, 0.05, 0.5, 2.0, 10.0, 1.0])
    b = np.array([0.01, 0.0, 0.02, 0.002, 0.01, 1.0])
    profiles = solve_legs(initial, a, b, legs=5, beta=0.2, alpha=4.0, invert=invert)
    mass0 = initial.sum(axis=1)
    # Round-off: each of ~1e3-1e4 steps adds O(N eps) to the sum.
    np.testing.assert_allclose(profiles.sum(axis=2), mass0[:, None] * np.ones(5), rtol=1e-11)
    assert profiles.min() >= 0.0 and profiles.max() <= 1.0


@pytest.mark.parametrize("alpha", [0.0, 4.0])
@pytest.mark.parametrize("peclet", [10.0, 1e3])
def test_no_oscillation_up_to_peclet_1e3(alpha, peclet):
    # From a uniform layer the exact profile stays nondecreasing with depth at all times (the
    # wall fluxes force c_y >= 0 there and c_y obeys a maximum principle). Layer Peclet number
    # a (beta + alpha) / b = peclet; cell Peclet = peclet / 64 up to 16.
    n, beta = 64, 1.0
    a = 0.05
    b = a * (beta + alpha) / peclet
    profiles = solve_legs(np.full(n, 0.5), a, b, legs=40, beta=beta, alpha=alpha, invert=False)
    assert np.diff(profiles, axis=1).min() >= -1e-14
    assert profiles.min() >= 0.0 and profiles.max() <= 1.0
    # Total variation bounded by that of the final segregated state (<= 1).
    assert np.abs(np.diff(profiles, axis=1)).sum(axis=1).max() <= 1.0 + 1e-12


def test_sharp_front_at_peclet_1e3_has_at_most_two_transition_cells():
    # Steady state, alpha = 0: logistic of width b / (a beta) = 1e-3 << h = 1/40.
    # The discrete front: two cells between 1 % and 99 %, tails falling geometrically.
    profile = solve_legs(np.full(40, 0.5), 50.0, 0.05, legs=1, beta=1.0, alpha=0.0,
                         invert=False)[-1]
    transition = (profile > 0.01) & (profile < 0.99)
    assert transition.sum() <= 2
    assert profile[:17].max() < 1e-5 and profile[23:].min() > 1 - 1e-5
    assert np.diff(profile).min() >= 0.0


def test_steady_state_is_logistic_with_second_order_convergence():
    # alpha = 0: zero flux b c_y = a beta c (1 - c) -> logistic, rate k = a beta / b, and
    # y0 = 1/2 by mass for c0 = 1/2. 300 legs of a = 0.06, b = 0.003: ~ 900 diffusion
    # times of a cell at n = 128, converged far below the discretisation error.
    k = 20.0
    errors = []
    sizes = [16, 32, 64, 128]
    for n in sizes:
        c = solve_legs(np.full(n, 0.5), 300 * k * 0.01, 300 * 0.01, legs=1, beta=1.0,
                       alpha=0.0, invert=False)
        errors.append(np.abs(c - logistic_cell_averages(n, k)).mean())
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # Measured 2.29, 2.20, 2.05 (MUSCL/van Leer with a smooth monotone solution).
    assert order.min() > 1.9, (errors, order)


def test_transient_with_inversion_converges_at_second_order():
    # Smooth initial profile 0.5 + 0.3 cos(pi y) (exact cell averages), two legs with an
    # inversion between them; errors against n = 640 restricted by cell averaging.
    sizes = [20, 40, 80, 160, 640]
    solutions = []
    for n in sizes:
        faces = np.linspace(0.0, 1.0, n + 1)
        c0 = 0.5 + 0.3 * np.diff(np.sin(np.pi * faces)) / np.pi * n
        solutions.append(solve_legs(c0, 0.5, 0.05, legs=2, beta=0.2, alpha=4.0,
                                    invert=True)[-1])
    reference = solutions[-1]
    errors = np.array([np.abs(s - reference.reshape(n, -1).mean(axis=1)).mean()
                       for n, s in zip(sizes[:-1], solutions[:-1])])
    order = np.log2(errors[:-1] / errors[1:])
    # Measured 2.41, 2.37, 2.26 for 25/50/100/200 against 800.
    assert order.min() > 1.8, (errors, order)


def test_inversion_alone_swaps_top_and_bottom_exactly(rng):
    c0 = rng.random(9)
    profiles = solve_legs(c0, 0.0, 0.0, legs=3, beta=0.2, alpha=4.0, invert=True)
    np.testing.assert_array_equal(profiles[0], c0)
    np.testing.assert_array_equal(profiles[1], c0[::-1])
    np.testing.assert_array_equal(profiles[2], c0)


def test_compiled_kernel_equals_plain_python(rng):
    c0 = rng.random(12)
    compiled, plain = np.empty((2, 12)), np.empty((2, 12))
    assert run_case(c0.copy(), 0.4, 0.02, 0.2, 4.0, True, 0.45, compiled) == 0
    assert run_case.py_func(c0.copy(), 0.4, 0.02, 0.2, 4.0, True, 0.45, plain) == 0
    np.testing.assert_allclose(compiled, plain, rtol=0, atol=1e-14)


def test_cell_concentrations_integrate_profile_over_pixel_rows(rng):
    # Brute force: each of the 90 pixel rows averages its share of 72 finer sub-cells.
    profiles = rng.random((3, 72))
    got = cell_concentrations(profiles, rows_px=90, rows=4)
    pixel_rows = np.repeat(profiles, 90, axis=-1).reshape(3, 90, 72).mean(axis=-1)
    edges = cell_edges(90, 4)
    expected = np.stack([pixel_rows[:, edges[i]:edges[i + 1]].mean(axis=1) for i in range(4)], 1)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    count_a, count_b = cell_counts_from_profile(profiles[0], rows_px=90, cols_px=2300)
    assert count_a.shape == (4, 20)
    np.testing.assert_allclose(count_a + count_b,
                               np.outer(np.diff(edges), np.diff(cell_edges(2300, 20))))


def _plateau(series, k=3):
    return float(np.mean(series[-k:]))


def test_short_tubes_mix_long_tubes_segregate_and_boundary_near_f_fc_1():
    # d_bar = 0.6 (3/5 mm), H = 1.8 cm, paper constants beta = 0.2, alpha = 4.
    config = ContinuumConfig()
    lengths = np.geomspace(0.46, 32.0, 16)
    cases = [ContinuumCase(small_diameter=3 * MM, large_diameter=5 * MM, length=float(L),
                           height=1.8 * CM) for L in lengths]
    _, intensity = simulate(cases, rocks=30, config=config)
    rr, ct = intensity[:, 0], intensity[:, 1]
    # 46 cm: the rock_rotate plateau is far below control (mixed).
    assert _plateau(rr[0]) < 0.25 * _plateau(ct[0])
    # 32 m (f/f_c = 0.13): every leg segregates fully, rock_rotate = control within 1 %.
    assert _plateau(rr[-1]) == pytest.approx(_plateau(ct[-1]), rel=0.01)
    # Never back: the rock_rotate plateau rises monotonically with length.
    assert np.all(np.diff([_plateau(s) for s in rr]) > 0)
    # Left/right disagreement over the first 12 rocks (right-leaning rocks start from the less
    # segregated state) peaks near f/f_c = 1 (Eq. 16 with the model's own beta, alpha).
    _, early = simulate(cases, rocks=12, config=config)
    disagreement = (early[:, 0, 0::2] - early[:, 0, 1::2]).mean(axis=1)
    peak = int(np.argmax(disagreement))
    f_fc = eq16_f_over_fc(0.6, lengths[peak], 1.8 * CM, config.beta, config.alpha)
    assert 0.5 < f_fc < 2.0, f_fc
    assert disagreement[peak] > 5 * disagreement[-1] and disagreement[peak] > 2 * disagreement[0]


def test_series_table_rows_columns_and_steps():
    case = ContinuumCase(small_diameter=2 * MM, large_diameter=5 * MM, length=0.46,
                         height=1.8 * CM)
    profiles, intensity = simulate([case], rocks=5)
    table = series_table(case, profiles[0], intensity[0])
    assert list(table.columns[:5]) == ["trial", "side", "step", "rock",
                                       "intensity_of_segregation"]
    assert len(table) == 10
    rr = table[table.trial == "rock_rotate"]
    assert list(zip(rr.side, rr.step)) == [("right", 0), ("left", 0), ("right", 1),
                                           ("left", 1), ("right", 2)]
    np.testing.assert_array_equal(table.filter(like="wall_c").to_numpy(),
                                  table.filter(like="bulk_c").to_numpy())
    # Row means average back to the input concentration (rows 22, 23, 23, 22 px of 90).
    widths = np.diff(cell_edges(90, 4))
    np.testing.assert_allclose(table.filter(like="wall_c").to_numpy() @ widths / 90, 0.5,
                               rtol=1e-12)
    # First photographs of both trials are the same leg from the same start.
    assert intensity[0, 0, 0] == intensity[0, 1, 0]


@pytest.mark.parametrize("kwargs, match", [
    (dict(beta=-1.0), "beta must be >= 0"),
    (dict(cells=3), "cells must be an integer >= 4"),
    (dict(cfl=0.7), "cfl must be in"),
])
def test_bad_config_is_one_line_error(kwargs, match):
    with pytest.raises(SimulationError, match=match):
        ContinuumConfig(**kwargs)


def test_bad_case_and_inputs_are_errors():
    with pytest.raises(SimulationError, match="large_diameter must be > small_diameter"):
        ContinuumCase(small_diameter=5 * MM, large_diameter=3 * MM, length=1.0, height=0.02)
    with pytest.raises(SimulationError, match="initial must be in"):
        solve_legs(np.full(8, 1.5), 0.1, 0.1, legs=1, beta=0.2, alpha=4.0, invert=False)
    with pytest.raises(SimulationError, match="a must be finite"):
        solve_legs(np.full(8, 0.5), math.nan, 0.1, legs=1, beta=0.2, alpha=4.0, invert=False)


def test_photograph_intensity_is_rockrotate_is_per_photograph(rng):
    # The batched Eq. 13 equals rockrotate's per-image I_s on the same cell counts, on the
    # default grid and on a coarse camera's 3x4 grid of unequal cells (16 x 18 px).
    from rockrotate.mixing import intensity_of_segregation
    from twin.continuum import photograph_intensity

    profiles = rng.random((2, 3, 48))
    for case, config in [
            (ContinuumCase(small_diameter=3 * MM, large_diameter=5 * MM, length=0.46,
                           height=1.8 * CM), ContinuumConfig()),
            (ContinuumCase(small_diameter=3 * MM, large_diameter=5 * MM, length=0.02,
                           height=1.8 * CM), ContinuumConfig(px_per_mm=0.9, grid=(3, 4)))]:
        got = photograph_intensity(profiles, case, config)
        rows_px = round(case.height * 1e3 * config.px_per_mm)
        cols_px = round(case.length * 1e3 * config.px_per_mm)
        count_a, count_b = cell_counts_from_profile(profiles, rows_px=rows_px, cols_px=cols_px,
                                                    grid=config.grid)
        expected = [[intensity_of_segregation(count_a[i, j], count_b[i, j]) for j in range(3)]
                    for i in range(2)]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
