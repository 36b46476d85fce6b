"""Exact checks of twin.analysis on hand-computable beds: cut spheres, lattices, brute force."""
import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from twin.analysis import (
    contact_pairs,
    coordination_number,
    fit_bagnold_exponent,
    h99,
    kinetic_energy,
    percentile_nearest_rank,
    phi_slab,
    solid_fraction_profile,
    sphere_volume_between,
    velocity_profile,
)
from twin.errors import SimulationError

DATA = Path(__file__).resolve().parents[1] / "data" / "liggghts"
D = 0.003
R = D / 2


def cubic_lattice(n_side, n_layers, spacing, *, z0=0.0):
    """Simple-cubic sites, n_side x n_side per layer, layer k at z0 + k spacing."""
    k, j, i = np.meshgrid(np.arange(n_layers), np.arange(n_side), np.arange(n_side), indexing="ij")
    return np.stack([(i.ravel() + 0.5) * spacing, (j.ravel() + 0.5) * spacing,
                     z0 + k.ravel() * spacing], axis=1)


def brute_force_pairs(positions, radii, box, periodic):
    n = len(positions)
    i, j = np.triu_indices(n, k=1)
    delta = positions[i] - positions[j]
    for axis in range(3):
        if periodic[axis]:
            delta[:, axis] -= box[axis] * np.round(delta[:, axis] / box[axis])
    touching = np.einsum("ij,ij->i", delta, delta) < (radii[i] + radii[j]) ** 2
    return np.stack([i[touching], j[touching]], axis=1)


# --- percentiles and H_99 ---------------------------------------------------------------


def test_nearest_rank_percentile_of_a_permutation(rng):
    values = rng.permutation(100) + 1.0  # 1..100
    assert percentile_nearest_rank(values, 0.99) == 99.0  # ceil(99) = 99th value
    assert percentile_nearest_rank(values, 0.905) == 91.0  # ceil(90.5) = 91
    assert percentile_nearest_rank(values, 1.0) == 100.0
    assert percentile_nearest_rank(values, 0.001) == 1.0


def test_nearest_rank_is_not_shifted_by_binary_round_off():
    # 0.99 * 20000 is 19800 in exact arithmetic: the 19800th value (index 19799), not 19801st.
    values = np.arange(20000.0)
    assert percentile_nearest_rank(values, 0.99) == 19799.0
    assert percentile_nearest_rank(values, 0.90) == 17999.0


@pytest.mark.parametrize("fraction", [0.0, -0.1, 1.5, float("nan")])
def test_percentile_fraction_outside_unit_interval_is_an_error(fraction):
    with pytest.raises(SimulationError, match="fraction must be in"):
        percentile_nearest_rank([1.0, 2.0], fraction)


def test_h99_is_99th_centre_plus_radius(rng):
    z = rng.permutation(np.arange(200) * 0.001)
    # ceil(0.99 * 200) = 198 -> index 197 of the sorted heights.
    assert h99(z, R) == pytest.approx(0.197 + R, abs=1e-15)
    radii = np.where(np.isclose(z, 0.197), 0.002, R)
    assert h99(z, radii) == pytest.approx(0.197 + 0.002, abs=1e-15)


def test_nan_height_is_an_error():
    with pytest.raises(SimulationError, match="z must be finite"):
        h99([0.1, float("nan")], R)


# --- exact volumes ----------------------------------------------------------------------


def test_sphere_cut_by_planes_has_cap_volumes():
    volume = 4.0 / 3.0 * math.pi * R ** 3
    centre = np.array([0.01])
    # Half below the equator, all of it in a slab that contains it, nothing in one that misses it.
    assert sphere_volume_between(0.0, 0.01, centre, R)[0] == pytest.approx(volume / 2, rel=1e-14)
    assert sphere_volume_between(0.0, 1.0, centre, R)[0] == pytest.approx(volume, rel=1e-14)
    assert sphere_volume_between(0.02, 1.0, centre, R)[0] == 0.0
    # Cap of height R/2: pi (R/2)^2 (3R - R/2) / 3 = 5 pi R^3 / 24.
    cap = sphere_volume_between(0.01 + R / 2, 1.0, centre, R)[0]
    assert cap == pytest.approx(5.0 * math.pi * R ** 3 / 24.0, rel=1e-14)


def test_phi_slab_of_touching_cubic_lattice_is_pi_over_six():
    # 30 layers at z = k d: z_90 is layer 26 (rank 27 n), slab [5 d, 21 d] runs centre plane to
    # centre plane through 16 whole periods, each holding one sphere per site: phi = pi/6 exactly.
    positions = cubic_lattice(6, 30, D)
    box = (6 * D, 6 * D)
    assert phi_slab(positions, R, box) == pytest.approx(math.pi / 6.0, rel=1e-12)


def test_phi_slab_ignores_where_spheres_sit_in_periodic_x_y(rng):
    positions = cubic_lattice(6, 30, D)
    box = (6 * D, 6 * D)
    moved = positions.copy()
    moved[:, :2] += rng.uniform(-1.0, 1.0, size=(len(moved), 2))  # anywhere, even outside the box
    before = moved.copy()
    assert phi_slab(moved, R, box) == pytest.approx(math.pi / 6.0, rel=1e-12)
    np.testing.assert_array_equal(moved, before)  # input not modified


def test_phi_slab_of_shallow_bed_is_an_error():
    with pytest.raises(SimulationError, match="too shallow"):
        phi_slab(cubic_lattice(4, 8, D), R, (4 * D, 4 * D))


def test_solid_fraction_profile_of_one_sphere_and_of_a_lattice():
    area = 0.01 * 0.01
    profile = solid_fraction_profile([[0.0, 0.0, 0.05]], R, (0.01, 0.01),
                                     [0.05 - R, 0.05, 0.05 + R])
    half = 2.0 / 3.0 * math.pi * R ** 3
    np.testing.assert_allclose(profile, [half / (area * R)] * 2, rtol=1e-13)
    lattice = solid_fraction_profile(cubic_lattice(5, 12, D), R, (5 * D, 5 * D),
                                     np.arange(1, 11) * D)
    np.testing.assert_allclose(lattice, math.pi / 6.0, rtol=1e-12)


# --- contacts ---------------------------------------------------------------------------


@pytest.mark.parametrize("n_layers", [2, 7])
def test_compressed_cubic_lattice_has_six_neighbour_bonds(n_layers):
    # Spacing 0.999 d: each site touches its 6 lattice neighbours, none of the 12 at sqrt(2) s.
    # Periodic in x, y: 2 horizontal bonds per site, n (K - 1) vertical: Z = 4 + 2 (K - 1) / K.
    n_side, spacing = 7, 0.999 * D
    positions = cubic_lattice(n_side, n_layers, spacing)
    box = (n_side * spacing, n_side * spacing, 1.0)
    expected = 4.0 + 2.0 * (n_layers - 1) / n_layers
    assert coordination_number(positions, R, box) == pytest.approx(expected, rel=1e-14)
    assert len(contact_pairs(positions, R, box)) == n_side ** 2 * (3 * n_layers - 1)


def test_spheres_just_apart_have_no_contacts():
    positions = cubic_lattice(7, 4, 1.0001 * D)
    assert coordination_number(positions, R, (7 * 1.0001 * D, 7 * 1.0001 * D, 1.0)) == 0.0


@pytest.mark.parametrize("periodic", [(True, True, False), (False, False, False), (True, True, True)])
@pytest.mark.parametrize("side", [0.008, 0.03])  # 0.008: fewer than 3 cells across
def test_cell_list_pairs_equal_brute_force(rng, periodic, side):
    box = np.array([side, side, 0.02])
    n = int(box.prod() / 2e-8)  # solid fraction about 0.25
    positions = rng.uniform(0.0, 1.0, size=(n, 3)) * box
    radii = rng.uniform(0.4 * R, R, size=n)
    pairs = contact_pairs(positions, radii, box, periodic=periodic)
    expected = brute_force_pairs(positions, radii, box, periodic)
    assert len(expected) > n / 3  # dense enough to test something
    np.testing.assert_array_equal(pairs, expected)


def test_coordination_of_selected_spheres():
    positions = cubic_lattice(7, 5, 0.999 * D)
    box = (7 * 0.999 * D, 7 * 0.999 * D, 1.0)
    interior = (positions[:, 2] > 0.5 * D) & (positions[:, 2] < 3.5 * D)
    assert coordination_number(positions, R, box, select=interior) == 6.0
    assert coordination_number(positions, R, box, select=positions[:, 2] < 0.5 * D) == 5.0


# --- flow profiles ----------------------------------------------------------------------


def test_velocity_profile_bins_by_centre_height():
    heights = np.array([0.0, 0.5, 1.0, 1.5, 2.5])
    velocities = np.array([1.0, 3.0, 10.0, 20.0, 7.0])
    centres, mean, counts = velocity_profile(heights, velocities, [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(centres, [0.5, 1.5, 2.5])
    np.testing.assert_array_equal(mean, [2.0, 15.0, 7.0])
    np.testing.assert_array_equal(counts, [2, 2, 1])


@pytest.mark.parametrize("exponent", [1.5, 1.0, 2.3])
@pytest.mark.parametrize("slip", [0.0, 0.04])
def test_bagnold_fit_recovers_exact_profile(exponent, slip):
    flow_height = 0.06
    heights = np.linspace(0.002, 0.055, 25)
    velocities = slip + 0.8 * (1.0 - (1.0 - heights / flow_height) ** exponent)
    fit = fit_bagnold_exponent(heights, velocities, flow_height, with_slip=slip > 0.0)
    assert fit.exponent == pytest.approx(exponent, abs=1e-6)
    assert fit.surface_velocity == pytest.approx(0.8, rel=1e-6)
    assert fit.slip_velocity == pytest.approx(slip, abs=1e-7)
    assert fit.rms_residual < 1e-7


def test_bagnold_fit_of_noisy_profile_is_within_its_scatter(rng):
    # 1 % noise on 40 points: the exponent is determined to well under 0.05 (checked by the
    # spread over seeds: sigma_p ~ 0.01), so 0.05 is a > 4-sigma bound.
    flow_height = 0.06
    heights = np.linspace(0.001, 0.059, 40)
    clean = 0.5 * (1.0 - (1.0 - heights / flow_height) ** 1.5)
    fit = fit_bagnold_exponent(heights, clean + rng.normal(0.0, 0.005, heights.size), flow_height)
    assert fit.exponent == pytest.approx(1.5, abs=0.05)


def test_bagnold_heights_above_surface_are_an_error():
    with pytest.raises(SimulationError, match="heights must lie in"):
        fit_bagnold_exponent([0.01, 0.07], [0.1, 0.2], 0.06)


def test_kinetic_energy_translation_and_rotation():
    velocities = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 2.0]])
    spins = np.array([[0.0, 10.0, 0.0], [0.0, 0.0, 0.0]])
    assert kinetic_energy(velocities, 2.0) == pytest.approx(0.5 * 2.0 * (1.0 + 8.0), rel=1e-15)
    total = kinetic_energy(velocities, 2.0, angular_velocities=spins, inertia=0.01)
    assert total == pytest.approx(9.0 + 0.5 * 0.01 * 100.0, rel=1e-15)


# --- the LIGGGHTS reference state -------------------------------------------------------


def test_measures_of_liggghts_bed_match_bench_readme():
    # The stored t = 0.2 s LIGGGHTS state (1 rank, tests/data/liggghts/README.md) gives the bench
    # README's figures to the digits it quotes: H_99 0.133093 m, phi_slab 0.5916, Z 4.58.
    with gzip.open(DATA / "final_t0.2_1rank_positions.csv.gz", "rt") as handle:
        positions = np.loadtxt(handle, delimiter=",", skiprows=1)
    reference = json.loads((DATA / "reference.json").read_text())["settle_t0.2_1rank"]
    assert len(positions) == 20000
    assert h99(positions[:, 2], R) == pytest.approx(0.133093, abs=5e-7)
    assert phi_slab(positions, R, (0.06, 0.06)) == pytest.approx(0.5916, abs=5e-5)
    assert coordination_number(positions, R, (0.06, 0.06, 0.24)) == pytest.approx(4.58, abs=5e-3)
    assert h99(positions[:, 2], R) == pytest.approx(reference["h99_m"], abs=1e-9)
