"""Colour model: features, persistence, calibration, pinned colours, the LUT kernel, sRGB
decoding, the noise quadrature and the shade floors' threshold and valley."""
import json
import math

import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.segment import (SHADE_RANGE, VALLEY_SMOOTH, ColourModel, _density_valley,
                                _minimum_error_threshold, _noise_levels, _noise_quadrature,
                                _noise_spread, _srgb_to_linear, calibrate, features,
                                lookup_table, parse_colors)

TUBE = dict(length_px=800, height_px=200)


def test_grey_pixels_have_zero_chromaticity():
    grey = np.array([[0, 0, 0], [77, 77, 77], [255, 255, 255]], np.uint8)
    f = features(grey)
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-12)
    assert f[0, 2] < f[1, 2] < f[2, 2]
    # shading scales linear light: the same colour at half the light keeps its chromaticity
    # up to the EPS offset (1e-3 of full scale) and the 8-bit rounding
    lin = np.array([0.6, 0.2, 0.05])
    enc = lambda c: np.round(255 * np.where(c <= 0.0031308, 12.92 * c,
                                            1.055 * c ** (1 / 2.4) - 0.055)).astype(np.uint8)
    u = features(np.stack([enc(lin), enc(lin / 2)]))[:, :2]
    assert np.abs(u[0] - u[1]).max() < 0.05


def test_minimum_error_threshold_splits_two_equal_gaussians(rng):
    # overlapping (3 sigma apart), equal priors and widths: the Bayes threshold is the
    # midpoint; 0.05 = 2.5 bins of 0.02 for the sampling noise of 40000 draws
    x = np.r_[rng.normal(-0.6, 0.2, 20000), rng.normal(0.0, 0.2, 20000)]
    assert _minimum_error_threshold(x, -1.6, 1.0) == pytest.approx(-0.3, abs=0.05)


@pytest.fixture(scope="module")
def model(paint):
    return calibrate(paint(seed=2, pattern="partial", **TUBE).image)


def test_calibration_makes_small_red_beads_a(model):
    # the painter's default: A (small) red #d03a2f, B (large) blue #2f5fd0
    a, b = parse_colors((model.colour_a, model.colour_b))
    assert a[0] > a[2] and b[2] > b[0]


def test_model_round_trips_through_json(model, tmp_path):
    path = model.save(tmp_path / "model.json")
    again = ColourModel.load(path)
    assert again == model
    assert json.loads(path.read_text())["format"] == "rockrotate.ColourModel"
    assert again.swapped().swapped() == model


def test_bad_model_files_are_errors(tmp_path):
    with pytest.raises(RockrotateError, match="no such calibration file"):
        ColourModel.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(RockrotateError, match="bad.json"):
        ColourModel.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(RockrotateError, match="not a rockrotate colour model"):
        ColourModel.load(tmp_path / "other.json")


def test_pinned_colours_decide_a_against_the_size_rule(paint):
    image = paint(seed=2, pattern="partial", **TUBE).image
    pinned = calibrate(image, colors=("#2f5fd0", "#d03a2f"))
    a, b = parse_colors((pinned.colour_a, pinned.colour_b))
    assert a[2] > a[0] and b[0] > b[2] and pinned.pinned


@pytest.mark.parametrize("text", ["#12345,#000000", "#000000", "red,blue", "#gggggg,#000000"])
def test_bad_colour_strings_are_errors(text):
    with pytest.raises(RockrotateError, match="colors"):
        parse_colors(text)


def test_lut_kernel_equals_its_python_version(model):
    from rockrotate.kernels import build_lut
    from rockrotate.segment import N_U, N_W

    lut, axes = lookup_table(model)
    arr = model.arrays
    cov_u = arr["covs"][:, :2, :2]
    args = (arr["means"], np.linalg.inv(arr["covs"]),
            np.log(arr["weights"]) - 0.5 * np.linalg.slogdet(2 * math.pi * arr["covs"])[1],
            np.linalg.inv(cov_u), np.log(arr["weights"]) - 0.5 * np.linalg.slogdet(
                2 * math.pi * cov_u)[1], arr["classes"], axes)
    floor = (np.array([0.0, *model.shade_floor]) if model.shade_floor is not None
             else np.array([np.inf, 0.0, 0.0]))
    from rockrotate.segment import _core_rule

    hue = _core_rule(model)
    small = np.zeros((3, N_U, 8), np.uint8)
    # a slab of the table (3 u1 rows, 8 w bins) through the plain-Python kernel
    sub_axes = axes.copy()
    dark = np.zeros(3)
    build_lut.py_func(*args[:6], sub_axes, 3, 8, floor, *hue, dark, small)
    full = np.zeros((3, N_U, 8), np.uint8)
    build_lut(*args[:6], sub_axes, 3, 8, floor, *hue, dark, full)
    np.testing.assert_array_equal(small, full)
    assert lut.shape == (N_U, N_U, N_W) and set(np.unique(lut)) <= {0, 1, 2}


def _mixture(rows):
    """Means, covariances and weights of ``(weight, (u1, u2, w), (s_u1, s_u2, s_w))`` rows."""
    weights = np.array([r[0] for r in rows])
    means = np.array([r[1] for r in rows], dtype=float)
    covs = np.array([np.diag(np.square(r[2])) for r in rows], dtype=float)
    return means, covs, weights / weights.sum()


def test_a_blend_component_does_not_chain_two_hues_into_one(rng):
    # The mixture fitted to a 'combined' photograph (partial pattern, seed 11): red lit
    # faces (0, 5), blue (1, 3), edge pixels blending red and blue (2, within 3 Mahalanobis
    # of both) and a broad dark rest (4). Chained pair by pair, the blend joined red and blue
    # into one colour and the image read as one colour (I_s 0 against 0.232).
    from rockrotate.segment import _colour_clusters, _label_components

    means, covs, weights = _mixture([
        (0.246, (1.631, 1.194, -2.526), (0.341, 0.261, 0.608)),
        (0.191, (-0.614, -1.491, -2.243), (0.272, 0.366, 0.530)),
        (0.070, (0.982, -0.206, -2.817), (0.555, 0.429, 0.616)),
        (0.187, (-0.602, -1.610, -2.909), (0.433, 0.282, 0.382)),
        (0.140, (0.829, -0.051, -4.455), (1.048, 1.236, 0.740)),
        (0.167, (1.850, 1.198, -3.261), (0.199, 0.445, 0.451))])
    clusters = _colour_clusters(means, covs, [0, 1, 2, 3, 5])
    red, blue = {0, 5}, {1, 3}
    assert not any(red & set(c) and blue & set(c) for c in clusters), clusters
    pick = rng.choice(len(weights), size=4000, p=weights)
    x = means[pick] + rng.standard_normal((4000, 3)) * np.sqrt(np.diagonal(covs, axis1=1,
                                                                           axis2=2))[pick]
    classes = _label_components(means, covs, weights, None, x)[0]
    assert classes[0] != classes[1] and {classes[0], classes[1]} == {1, 2}


def test_a_light_colours_shading_component_is_that_colour_for_a_same_hue_pair(rng):
    # The mixture of a black-and-white photograph (partial pattern, seed 12): void (0), white
    # lit faces (1), black (2, 3), a grey of black highlights and blends (4) and the white
    # beads' shaded rims (5), 0.61 below the white core. Left neither, the rims cost white
    # 23 % of its pixels (fraction_a off by 0.066); they lie within a quarter of the 3.4
    # brightness gap of the two cores and are white's. The grey between stays neither.
    from rockrotate.segment import _label_components

    s = (0.049, 0.049)
    means, covs, weights = _mixture([
        (0.079, (0.0, 0.0, -5.795), (*s, 0.364)), (0.288, (0.0, 0.0, -0.465), (*s, 0.198)),
        (0.245, (0.0, 0.0, -3.883), (*s, 0.227)), (0.098, (0.0, 0.0, -4.309), (*s, 0.444)),
        (0.175, (0.0, 0.0, -2.817), (*s, 0.583)), (0.115, (0.0, 0.0, -1.074), (*s, 0.389))])
    pick = rng.choice(len(weights), size=4000, p=weights)
    x = means[pick] + rng.standard_normal((4000, 3)) * np.sqrt(np.diagonal(covs, axis1=1,
                                                                           axis2=2))[pick]
    classes, _, _, floors, cores, dark, _ = _label_components(means, covs, weights, None, x)
    assert classes[5] == classes[1] != 0 and classes[2] not in (0, classes[1])
    assert classes[4] == 0 and floors is None and cores is None and dark[0] == classes[2]
    # the shadow below black (0) is black's down to its dark floor only: it lies below that
    assert classes[0] in (0, classes[2]) and dark[1] > means[0, 2] + SHADE_RANGE


def test_a_dark_noisy_void_cluster_does_not_take_a_bead_colours_place(rng):
    # The mixture of a twin-rendered photograph (twin.render, noise 8 grey levels, small red
    # beads at the bottom): red (4, 5), blue (1), voids whose chromaticity is noise (0, 2:
    # chained, 0.253 of the pixels, outweighing blue's 0.246) and a grey void (3). Taken by
    # weight alone, the void pair became colour B and blue was "neither" (I_s off by 0.16);
    # of near-equal candidates the lit one, blue, is the bead colour.
    from rockrotate.segment import _label_components

    means, covs, weights = _mixture([
        (0.141, (0.936, 0.553, -5.612), (0.594, 0.699, 0.396)),
        (0.246, (-0.951, -1.980, -2.560), (0.313, 0.217, 0.483)),
        (0.112, (-0.238, -0.781, -5.521), (0.721, 0.632, 0.429)),
        (0.201, (0.076, -0.117, -4.298), (0.420, 0.395, 0.245)),
        (0.189, (2.029, 1.561, -2.623), (0.218, 0.320, 0.322)),
        (0.112, (1.968, 1.458, -3.210), (0.291, 0.409, 0.387))])
    pick = rng.choice(len(weights), size=4000, p=weights)
    x = means[pick] + rng.standard_normal((4000, 3)) * np.sqrt(np.diagonal(covs, axis1=1,
                                                                           axis2=2))[pick]
    classes = _label_components(means, covs, weights, None, x)[0]
    assert classes[1] != 0 and classes[4] != 0 and classes[1] != classes[4]
    assert classes[0] == classes[2] == classes[3] == 0


def _draw(rng, means, covs, weights, n=4000):
    """``n`` samples of a diagonal mixture (the brightness data of the shade floors)."""
    pick = rng.choice(len(weights), size=n, p=weights)
    sd = np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    return means[pick] + rng.standard_normal((n, 3)) * sd[pick]


def test_a_flat_void_is_neither_whatever_its_brightness(rng):
    # The mixture of a twin-rendered photograph with a light-grey void (90, 90, 90) behind
    # red and blue beads: red (4), blue (1, its highlights 3), the shadowed layer behind (0,
    # 2) and the void (5), 0.227 of the pixels and brighter than blue's core. The void is one
    # flat colour: its brightness spread is no wider than its chromaticity's (noise, here the
    # covariance floor), where a sphere's shading spreads a bead colour's pixels in w. Taken
    # for a bead colour (brighter than blue, nearly as heavy), it was colour B and blue
    # "neither" (I_s off by 0.14).
    from rockrotate.segment import _flat, _label_components

    floor = 0.045
    means, covs, weights = _mixture([
        (0.145, (0.858, 0.615, -5.571), (0.085, 0.070, 0.205)),
        (0.204, (-0.957, -1.992, -2.660), (0.071, 0.083, 0.357)),
        (0.099, (-0.337, -0.849, -5.481), (0.055, 0.086, 0.209)),
        (0.033, (-0.874, -1.862, -1.880), (0.120, 0.173, 0.309)),
        (0.292, (1.997, 1.501, -2.829), (0.092, 0.085, 0.401)),
        (0.227, (0.0, 0.0, -2.271), (floor, floor, floor))])
    assert list(np.flatnonzero(_flat(covs))) == [5]
    classes = _label_components(means, covs, weights, None, _draw(rng, means, covs, weights))[0]
    assert {classes[1], classes[4]} == {1, 2} and classes[3] == classes[1]
    assert classes[5] == 0 and classes[0] == classes[2] == 0


def test_the_lit_colour_of_near_equal_heavy_clusters_is_a_bead_colour(rng):
    # The mixture of a twin-rendered photograph under weak ambient light (0.15): red (4,
    # 5), blue (1, 3), the layer behind (0) and a cloud of the voids and the beads' dark rims
    # (2), the heaviest (0.335). As the heaviest it was colour A and blue went to it by hue
    # (I_s off by 0.11); bead faces are lit, so of the clusters nearly as heavy as the
    # heaviest the brightest is the first colour, and a heavier void does not push the
    # second bead colour out of the rivals.
    from rockrotate.segment import _label_components

    means, covs, weights = _mixture([
        (0.167, (0.838, 0.598, -5.680), (0.216, 0.161, 0.410)),
        (0.184, (-0.881, -1.888, -3.049), (0.132, 0.184, 0.627)),
        (0.335, (-0.053, -0.340, -4.714), (0.191, 0.330, 0.622)),
        (0.044, (-0.895, -1.894, -1.981), (0.122, 0.175, 0.344)),
        (0.043, (1.936, 1.450, -2.354), (0.130, 0.115, 0.282)),
        (0.226, (1.937, 1.445, -3.267), (0.132, 0.121, 0.495))])
    classes = _label_components(means, covs, weights, None, _draw(rng, means, covs, weights))[0]
    assert {classes[1], classes[5]} == {1, 2}
    assert classes[2] == 0 and classes[0] == 0


def test_lut_bins_of_a_flat_void_are_neither():
    # a flat grey void between red and blue beads: the nearer-core hue rule alone gives its
    # bins (chromaticity 0, above both shade floors) to a bead colour; the void's component
    # explains them far better, so they are neither, while the beads' own bins keep their
    # colours
    from rockrotate.segment import U_HI, U_LO, W_HI, W_LO

    s = 0.045
    means = ((1.9, 1.4, -2.8), (-0.9, -1.9, -2.6), (0.0, 0.0, -2.3), (0.8, 0.6, -5.6))
    sds = ((0.09, 0.09, 0.4), (0.08, 0.08, 0.36), (s, s, s), (0.2, 0.2, 0.4))
    model = ColourModel(means=means, covariances=tuple(tuple(map(tuple, np.diag(np.square(d))))
                                                      for d in sds),
                        weights=(0.3, 0.25, 0.25, 0.2), classes=(1, 2, 0, 0),
                        shade_floor=(-4.3, -4.1), cores=(0, 1))
    lut, _ = lookup_table(model)

    def label(u1, u2, w):
        n_u, n_w = lut.shape[0], lut.shape[2]
        i = int((u1 - U_LO) / (U_HI - U_LO) * n_u)
        j = int((u2 - U_LO) / (U_HI - U_LO) * n_u)
        return int(lut[i, j, int((w - W_LO) / (W_HI - W_LO) * n_w)])

    assert label(0.01, 0.01, -2.3) == 0 and label(-0.01, -0.01, -2.25) == 0
    assert label(1.9, 1.4, -2.8) == 1 and label(-0.9, -1.9, -2.6) == 2
    assert label(1.9, 1.4, -3.5) == 1 and label(-0.9, -1.9, -1.9) == 2


def test_a_void_inside_a_broad_neither_cloud_is_neither_in_the_lut(rng):
    # The mixture of a twin-rendered photograph of green and orange beads with a grey void
    # (30, 28, 32): green (1, 3), orange (4, 5), the layer behind (0) and a broad cloud of
    # the voids and the green beads behind (2), which holds the void. By hue alone the void
    # is green's (nearer) and lies above green's shade floor: a third of the tube read as
    # green (I_s off by 0.07). The cloud explains those pixels far better than green does,
    # so they are neither; the beads' lit faces and rims, and the edge pixels blending a
    # green and an orange bead, keep a bead colour.
    from rockrotate.segment import _label_components, _linear_of

    means, covs, weights = _mixture([
        (0.117, (0.503, 1.013, -5.414), (0.071, 0.102, 0.220)),
        (0.224, (-1.681, 0.551, -2.977), (0.084, 0.047, 0.358)),
        (0.344, (-0.183, 0.001, -4.758), (0.352, 0.176, 0.655)),
        (0.042, (-1.506, 0.505, -2.043), (0.196, 0.066, 0.398)),
        (0.039, (0.983, 2.555, -1.937), (0.052, 0.139, 0.163)),
        (0.234, (0.990, 2.564, -2.510), (0.050, 0.133, 0.357))])
    classes, hex_a, hex_b, floors, cores, dark, _ = _label_components(
        means, covs, weights, None, _draw(rng, means, covs, weights))
    assert cores is not None and {classes[1], classes[5]} == {1, 2} and classes[2] == 0
    model = ColourModel.from_arrays(means, covs, weights, classes, colour_a=hex_a,
                                    colour_b=hex_b, shade_floor=floors, cores=cores)
    lut, (u_lo, u_scale, w_lo, w_scale) = lookup_table(model)

    def label(u1, u2, w):
        return int(lut[int((u1 - u_lo) * u_scale), int((u2 - u_lo) * u_scale),
                       int((w - w_lo) * w_scale)])

    green, orange = classes[1], classes[5]
    assert label(0.073, -0.123, -4.27) == 0                       # the void
    assert label(-1.68, 0.55, -2.98) == green and label(-1.68, 0.55, -3.6) == green
    assert label(0.99, 2.56, -2.5) == orange and label(0.99, 2.56, -3.2) == orange
    blend = np.log(0.5 * (_linear_of(means[1]) + _linear_of(means[5])))
    u = ((blend[0] - blend[1]) / math.sqrt(2), (blend[0] + blend[1] - 2 * blend[2]) / math.sqrt(6))
    assert label(u[0], u[1], float(blend.mean())) in (1, 2)


def test_a_heavy_unlit_cluster_is_not_the_first_bead_colour(rng):
    # The mixture of a twin-rendered photograph under weak ambient light (0.2) with a 40 %
    # fall-off (small red beads at the left end; full covariances: the chaining depends on
    # them): red (4, 5), blue (1, 3), and the voids (2) chained with the red layer behind
    # (0) into the heaviest cluster (0.47). Its brightest component lies 2.7 below blue's:
    # no lit bead face. As the first colour it took red's place (I_s off by 0.047).
    from rockrotate.segment import _label_components

    means = np.array([[0.808, 0.577, -5.647], [-0.86, -1.842, -2.102], [-0.058, -0.329, -4.835],
                      [-0.835, -1.821, -3.225], [1.822, 1.352, -2.33], [1.898, 1.41, -3.333]])
    covs = np.array([
        [[0.0547, 0.0375, 0.0917], [0.0375, 0.0297, 0.0653], [0.0917, 0.0653, 0.1818]],
        [[0.016, 0.0215, 0.0382], [0.0215, 0.0352, 0.0591], [0.0382, 0.0591, 0.1307]],
        [[0.0336, 0.0536, 0.0973], [0.0536, 0.0943, 0.159], [0.0973, 0.159, 0.3709]],
        [[0.0235, 0.0321, -0.0968], [0.0321, 0.0504, -0.144], [-0.0968, -0.144, 0.4503]],
        [[0.0326, 0.0261, -0.0555], [0.0261, 0.0242, -0.0471], [-0.0555, -0.0471, 0.1339]],
        [[0.0185, 0.0149, 0.0586], [0.0149, 0.0155, 0.0531], [0.0586, 0.0531, 0.2195]]])
    weights = np.array([0.148, 0.053, 0.325, 0.229, 0.039, 0.207])
    weights = weights / weights.sum()
    classes = _label_components(means, covs, weights, None, _draw(rng, means, covs, weights))[0]
    assert {classes[3], classes[5]} == {1, 2} and classes[2] == 0 and classes[0] == 0


@pytest.mark.parametrize("value", [20, 46, 120, 235])
def test_noise_spread_is_the_log_chromaticity_spread_of_sensor_noise(rng, value):
    # Gaussian noise of 8 / 255 on a grey: the spread of u1 = (l_r - l_g) / sqrt 2 (one
    # log channel's own spread) at that grey's brightness, clipping at 0 and 255 included
    sigma = 8.0
    pixels = np.clip(np.rint(value + sigma * rng.standard_normal((200_000, 3))), 0, 255)
    feat = features(pixels.astype(np.uint8))
    w = float(features(np.full((1, 3), value, dtype=np.uint8))[0, 2])
    predicted = float(_noise_spread(np.array([w]), np.array([sigma / 255.0]))[0])
    assert predicted == pytest.approx(feat[:, 0].std(), rel=0.05)
    # and the noise level it reads back from that spread is the one put in
    level = _noise_levels(np.array([[0.0, 0.0, w]]), np.array([feat[:, 0].std()]))[0]
    assert level * 255.0 == pytest.approx(sigma, rel=0.1)


def test_in_a_noisy_photograph_the_least_noisy_component_can_be_a_clusters_core():
    # black in a twin.render photograph with noise 8 (left pattern, packing seed 1003): its
    # lit faces (0, w -3.84) and a heavier dimmer component (1, w -4.27) that mixes in its
    # rims and the layer behind; by weight alone the dim one was the core (I_s off by 0.093)
    from rockrotate.segment import _lit_core

    means = np.array([[0.03, 0.15, -3.84], [0.03, -0.13, -4.27]])
    spread = np.array([0.334, 0.439])
    weights = np.array([0.194, 0.386])
    levels = _noise_levels(means, spread)
    assert levels[0] < levels[1]
    assert _lit_core([0, 1], means, weights) == 1
    assert _lit_core([0, 1], means, weights, noise=levels) == 0


def test_a_heavy_unlit_candidate_does_not_push_the_lit_second_colour_out(rng):
    # The mixture of a twin-rendered photograph (red and blue beads, grey void (30, 28, 32),
    # layer behind at 12 %; H1's diagnosis, session 7): red (3, 4), blue's lit faces (2,
    # 0.172), the voids and the layer behind of both colours chained into one unlit cluster
    # (0, 1: 0.298) and a grey void (5). Weighed against the unlit cluster's mass, blue was
    # no rival: blue's core became the layer behind (0), a dark floor followed and blue
    # counted 13 % too many pixels. The heaviest candidate is the heaviest lit one.
    from rockrotate.segment import _label_components

    means, covs, weights = _mixture([
        (0.150, (-0.27, -0.90, -5.35), (0.72, 0.63, 0.43)),
        (0.148, (1.49, 0.85, -5.65), (0.59, 0.70, 0.40)),
        (0.172, (-0.93, -1.96, -2.41), (0.31, 0.22, 0.48)),
        (0.240, (2.00, 1.53, -2.60), (0.22, 0.32, 0.32)),
        (0.130, (1.96, 1.46, -3.20), (0.29, 0.41, 0.39)),
        (0.160, (-0.05, -0.12, -4.30), (0.42, 0.40, 0.25))])
    classes, _, _, _, cores, _, _ = _label_components(means, covs, weights, None,
                                                   _draw(rng, means, covs, weights))
    assert cores == (3, 2)
    assert {classes[2], classes[3]} == {1, 2}
    assert classes[0] == classes[1] == classes[5] == 0


def test_a_dark_bead_colour_below_the_first_colours_shading_is_lit(rng):
    # The mixture of a cream-and-black photograph (streamwise pattern, seed 11): cream (4;
    # its shading 0 and 5), black (3), a grey of black highlights and blends
    # (1) and the void (2). Black lies a shadow's gap below cream's shading 0 (0.122):
    # weighed as unlit against it, black's mass dropped out of ``top``, the
    # grey became colour B and fraction_a was off by 0.055. Only a candidate of another
    # hue than the first colour above it marks a candidate unlit.
    from rockrotate.segment import _label_components

    means = np.array([[0.105, 0.437, -1.88], [0.0, 0.001, -3.182], [0.001, 0.005, -5.793],
                      [0.0, 0.002, -4.013], [0.106, 0.433, -0.808], [0.098, 0.405, -3.561]])
    covs = np.array([
        [[0.002, 0.0, 0.0013], [0.0, 0.0021, 0.002], [0.0013, 0.002, 0.5868]],
        [[0.0022, 0.0, -0.0002], [0.0, 0.0023, -0.0005], [-0.0002, -0.0005, 0.9359]],
        [[0.0023, -0.0001, -0.0002], [-0.0001, 0.0024, -0.0002], [-0.0002, -0.0002, 0.141]],
        [[0.0025, 0.0, 0.0001], [0.0, 0.0025, 0.0], [0.0001, 0.0, 0.0844]],
        [[0.002, 0.0001, -0.0006], [0.0001, 0.0023, -0.0025], [-0.0006, -0.0025, 0.0569]],
        [[0.0022, 0.0006, 0.0086], [0.0006, 0.0043, 0.0351], [0.0086, 0.0351, 0.6909]]])
    weights = np.array([0.122, 0.104, 0.083, 0.315, 0.354, 0.022])
    weights = weights / weights.sum()
    classes, _, _, _, cores, _, _ = _label_components(means, covs, weights, None,
                                                   _draw(rng, means, covs, weights))
    assert cores == (4, 3)
    assert classes[4] != classes[3] and classes[1] == classes[2] == 0


def test_a_second_colour_of_the_first_ones_hue_is_its_lit_component(rng):
    # The mixture fitted (fit seed 1) to a twin-rendered photograph of small white beads over
    # large black ones ("bottom" pattern): white (0, its shading 1), black split into its lit
    # faces (2) and a heavier component of its rims (4), the flat grey void (3) and the
    # shadowed layer behind (5). Both black components are same-hue candidates nearly as
    # heavy as white; taken as the heaviest, the rims were black's core, the lit faces 0.77
    # above them "neither", and I_s read -0.21 off. Bead faces are lit: the brightest rival.
    from rockrotate.segment import _label_components

    means, covs, weights = _mixture([
        (0.193, (0.0, 0.0, -0.42), (0.045, 0.045, 0.232)),
        (0.101, (0.0, 0.0, -1.24), (0.045, 0.045, 0.615)),
        (0.173, (0.0, 0.0, -3.75), (0.045, 0.045, 0.299)),
        (0.227, (0.07, -0.12, -4.27), (0.045, 0.047, 0.045)),
        (0.209, (0.0, 0.0, -4.52), (0.045, 0.045, 0.356)),
        (0.097, (0.0, 0.0, -6.02), (0.045, 0.045, 0.147))])
    classes, _, _, _, _, dark, light = _label_components(means, covs, weights, None,
                                                         _draw(rng, means, covs, weights))
    assert classes[0] == classes[1] != 0
    assert classes[2] == 3 - classes[0]
    assert classes[3] == 0 and classes[5] in (0, classes[2])
    # the dark colour's brightness is its lit component's (the mode of its density, within
    # a w bin of the lighter colour's floor, 0.09); white ends halfway down to it; the layer
    # behind (5) lies below black's dark floor
    assert dark is not None and dark[0] == classes[2] and dark[2] == pytest.approx(-3.75,
                                                                                   abs=0.09)
    assert light == (classes[0], pytest.approx(0.5 * (-0.42 + dark[2])))
    assert dark[1] > means[5, 2] + SHADE_RANGE


def test_the_lighter_of_one_hue_ends_halfway_to_the_darker_bin_by_bin(rng):
    # Small white beads over large black ones, twin-rendered ("left" pattern): white (0), a
    # broad component of its rims and of blends with black (1), black (2, its rims 4), the
    # flat void (3), the layer behind (5). Fit seeds 1 and 3 placed (1) 1.08 and 1.12 below
    # white's core; a third of the cores' gap (1.09) counted it whole as white or not at
    # all: fraction_a +0.078 or 0.000. It is white's, and white's pixels end halfway down to
    # black, in the look-up table, wherever the fit put the component.
    from rockrotate.segment import ColourModel, _label_components, lookup_table
    from rockrotate.segment import W_LO

    rows = [(0.179, (0.0, 0.0, -0.47), (0.045, 0.045, 0.271)),
            (0.088, (0.0, 0.0, -1.55), (0.045, 0.045, 0.767)),
            (0.202, (0.0, 0.0, -3.75), (0.045, 0.045, 0.261)),
            (0.226, (0.07, -0.12, -4.27), (0.046, 0.047, 0.045)),
            (0.190, (0.0, 0.0, -4.51), (0.045, 0.045, 0.365)),
            (0.116, (0.0, 0.0, -6.02), (0.045, 0.045, 0.143))]
    tables = []
    for shift in (0.0, -0.04):     # the shaded component 1.08 / 1.12 below white's core
        rows[1] = (rows[1][0], (0.0, 0.0, -1.55 + shift), rows[1][2])
        means, covs, weights = _mixture(rows)
        classes, hex_a, hex_b, floors, cores, dark, light = _label_components(
            means, covs, weights, None, _draw(rng, means, covs, weights))
        assert classes[1] == classes[0] != 0 and light[0] == classes[0]
        assert light[1] == pytest.approx(0.5 * (-0.47 + dark[2]))
        model = ColourModel.from_arrays(means, covs, weights, classes, colour_a=hex_a,
                                        colour_b=hex_b, shade_floor=floors, cores=cores,
                                        dark_floor=dark, light_floor=light)
        assert ColourModel.from_dict(model.to_dict()) == model
        assert model.swapped().light_floor == (3 - light[0], light[1])
        lut, axes = lookup_table(model)
        centres = W_LO + (np.arange(lut.shape[2]) + 0.5) / axes[3]
        grey = lut[lut.shape[0] // 2, lut.shape[1] // 2]     # u = 0: the hue of both
        assert not np.any(grey[centres < light[1]] == light[0])
        tables.append(grey)
    # the grey axis reads the same from both fits
    assert np.mean(tables[0] == tables[1]) >= 0.95


def test_the_darker_of_one_hue_reads_alike_however_the_fit_splits_it(rng):
    # Small black beads over large white ones, twin-rendered ("left" pattern), fitted from
    # seeds 3 and 4: white (0, its shading 1), the flat void (3) and the layer behind (5);
    # black as one component (2) beside one of its rims and the layer behind, 0.72 below
    # (4), or as a narrow lit component (2) and a heavier broad one (4) holding both. Taken
    # as black's core, the broad one put black's lit-face threshold and floor 0.3-0.4 lower
    # (I_s -0.024 against -0.001). Black's lit brightness is where its density stops rising
    # above its core, its floor from the mean of its components and those just below, the
    # components below its core are black's down to that floor: both fits read alike.
    from rockrotate.segment import LIT_ABOVE_CORE, W_LO, _label_components

    fits = [[(0.185, (0.0, 0.0, -0.42), (0.045, 0.045, 0.234)),
             (0.100, (0.0, 0.0, -1.27), (0.045, 0.045, 0.596)),
             (0.215, (0.0, 0.0, -3.81), (0.045, 0.045, 0.364)),
             (0.228, (0.07, -0.12, -4.27), (0.045, 0.047, 0.045)),
             (0.156, (0.0, 0.0, -4.53), (0.045, 0.045, 0.383)),
             (0.117, (0.0, 0.0, -6.03), (0.045, 0.045, 0.138))],
            [(0.171, (0.0, 0.0, -0.39), (0.045, 0.045, 0.213)),
             (0.109, (0.0, 0.0, -1.15), (0.045, 0.045, 0.522)),
             (0.082, (0.0, 0.0, -3.77), (0.045, 0.045, 0.171)),
             (0.230, (0.07, -0.12, -4.28), (0.046, 0.048, 0.045)),
             (0.294, (0.0, 0.0, -4.21), (0.045, 0.045, 0.580)),
             (0.114, (0.0, 0.0, -6.04), (0.045, 0.045, 0.129))]]
    darks, tables = [], []
    for rows in fits:
        means, covs, weights = _mixture(rows)
        classes, hex_a, hex_b, floors, cores, dark, light = _label_components(
            means, covs, weights, None, _draw(rng, means, covs, weights, n=20000))
        assert classes[0] == classes[1] != 0 and classes[3] == 0
        assert classes[2] == classes[4] == classes[5] == 3 - classes[0] == dark[0]
        assert light == (classes[0], pytest.approx(0.5 * (means[0, 2] + dark[2])))
        model = ColourModel.from_arrays(means, covs, weights, classes, colour_a=hex_a,
                                        colour_b=hex_b, shade_floor=floors, cores=cores,
                                        dark_floor=dark, light_floor=light)
        lut, axes = lookup_table(model)
        centres = W_LO + (np.arange(lut.shape[2]) + 0.5) / axes[3]
        grey = lut[lut.shape[0] // 2, lut.shape[1] // 2] & 3    # u = 0: the hue of both
        assert not np.any(grey[centres < dark[1]] == dark[0])   # the layer behind: neither
        darks.append(dark)
        tables.append(grey)
    # the lit-face threshold moves less than its own margin above the core, the floor less
    # than a w bin (0.09), and the grey axis reads the same from both fits
    assert abs(darks[0][2] - darks[1][2]) < LIT_ABOVE_CORE
    assert abs(darks[0][1] - darks[1][1]) < 1.0 / axes[3]
    assert np.mean(tables[0] == tables[1]) >= 0.95


def _srgb_formula(v):
    """IEC 61966-2-1 decoding of sRGB values ``v`` in [0, 1] to linear light, as written."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


@pytest.mark.parametrize("bits", [8, 16])
def test_srgb_decoding_is_the_srgb_formula_to_the_bit(bits):
    # every 8- and 16-bit value, the branch point and the value just above it
    v = np.r_[np.arange(2 ** bits) / (2 ** bits - 1), 0.04045, np.nextafter(0.04045, 1.0)]
    got = _srgb_to_linear(v)
    np.testing.assert_array_equal(got, _srgb_formula(v))
    assert got[0] == 0.0 and np.all(np.diff(got[:-2]) > 0)
    assert got[-2] == 0.04045 / 12.92 != got[-1]


def test_srgb_decoding_of_values_outside_0_1_does_not_warn():
    v = np.array([[-1.0, -0.1, -0.055, -0.0], [0.5, 1.0, 1.5, 40.0]])
    before = v.copy()
    with np.errstate(all="raise"):     # a negative base's power would raise 'invalid'
        got = _srgb_to_linear(v)
    np.testing.assert_array_equal(v, before)
    # the linear segment goes on below 0, the power law above 1
    np.testing.assert_array_equal(got[0], v[0] / 12.92)
    np.testing.assert_array_equal(got[1], ((v[1] + 0.055) / 1.055) ** 2.4)
    assert _srgb_to_linear([0.5, 0.02]).tolist() == _srgb_formula(np.array([0.5, 0.02])).tolist()


def test_noise_quadrature_is_hermegauss_computed_once_and_read_only():
    nodes, wts = np.polynomial.hermite_e.hermegauss(24)
    values, got_nodes, got_wts = _noise_quadrature()
    np.testing.assert_array_equal(got_nodes, nodes)
    np.testing.assert_array_equal(got_wts, wts / wts.sum())
    np.testing.assert_array_equal(values, np.linspace(0.0, 1.0, 256))
    # weights of a standard normal: its moments 1, 0, 1, 3 (24 nodes are exact to degree 47)
    for k, moment in enumerate([1.0, 0.0, 1.0, 0.0, 3.0]):
        assert got_wts @ got_nodes ** k == pytest.approx(moment, abs=1e-13)
    assert all(a is b for a, b in zip(_noise_quadrature(), (values, got_nodes, got_wts)))
    for a in (values, got_nodes, got_wts):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0
    # and a fit's use of them leaves them as computed
    _noise_spread(np.array([-4.0, -1.0, 0.0]), np.array([0.01, 0.05, 0.2]))
    np.testing.assert_array_equal(_noise_quadrature()[1], nodes)
    np.testing.assert_array_equal(_noise_quadrature()[2], wts / wts.sum())


def _kittler_numpy(values, lo, hi, step, weights):
    """The Kittler-Illingworth threshold in NumPy: floor bins, cumulative sums, argmin."""
    edges = np.arange(lo, hi + step, step)
    idx = np.floor((values - lo) / step)
    inside = (idx >= 0) & (idx < edges.size - 1)
    h = np.bincount(idx[inside].astype(np.int64),
                    None if weights is None else weights[inside], minlength=edges.size - 1)
    total = h.sum()
    if total < 50:
        return None
    c = 0.5 * (edges[1:] + edges[:-1])
    hc = h * c
    p1, s1, q1 = np.cumsum(h)[:-1], np.cumsum(hc)[:-1], np.cumsum(hc * c)[:-1]
    p2, s2, q2 = total - p1, hc.sum() - s1, (hc * c).sum() - q1
    ok = (p1 >= 0.05 * total) & (p2 >= 0.05 * total)
    if not ok.any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        v1 = np.maximum(q1 / p1 - (s1 / p1) ** 2, 0) + step * step / 12
        v2 = np.maximum(q2 / p2 - (s2 / p2) ** 2, 0) + step * step / 12
        f1, f2 = p1 / total, p2 / total
        j = f1 * np.log(v1) / 2 + f2 * np.log(v2) / 2 - f1 * np.log(f1) - f2 * np.log(f2)
    return float(edges[1:-1][np.argmin(np.where(ok, j, np.inf))])


def test_minimum_error_threshold_is_the_numpy_criterions_to_the_bit(rng):
    # two shade populations of random sizes and spreads, unweighted and weighted, on and off
    # the bin edges; a lone bin (no split with 5 % each side) and too few values: None
    for _ in range(20):
        n1, n2 = rng.integers(30, 3000, 2)
        x = np.r_[rng.normal(rng.uniform(-3, -2), rng.uniform(0.05, 0.4), n1),
                  rng.normal(rng.uniform(-2, -1), rng.uniform(0.05, 0.4), n2)]
        x[::7] = np.round(x[::7] / 0.02) * 0.02
        for weights in (None, rng.random(x.size)):
            assert (_minimum_error_threshold(x, -3.5, -0.5, weights=weights)
                    == _kittler_numpy(x, -3.5, -0.5, 0.02, weights))
    assert _minimum_error_threshold(np.full(100, -1.0), -3.5, -0.5) is None
    assert _minimum_error_threshold(np.linspace(-3, -1, 49), -3.5, -0.5) is None


def _valley_numpy(values, lo, hi, step):
    pad = 3.0 * VALLEY_SMOOTH
    edges = np.arange(lo - pad, hi + pad + step, step)
    idx = np.floor((values - edges[0]) / step)
    inside = (idx >= 0) & (idx < edges.size - 1)
    hist = np.bincount(idx[inside].astype(np.int64), minlength=edges.size - 1).astype(float)
    half = int(math.ceil(pad / step))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * step / VALLEY_SMOOTH) ** 2)
    smooth = np.convolve(hist, kernel / kernel.sum(), mode="same")
    centres = 0.5 * (edges[1:] + edges[:-1])
    window = np.flatnonzero((centres >= lo) & (centres <= hi))
    if window.size == 0:
        return None
    return float(centres[window[::-1][np.argmin(smooth[window][::-1])]])


def test_density_valley_is_the_brightest_least_smoothed_bin_to_the_bit(rng):
    for _ in range(20):
        x = np.r_[rng.normal(-3.0, rng.uniform(0.1, 0.5), rng.integers(50, 2000)),
                  rng.normal(-1.5, rng.uniform(0.1, 0.5), rng.integers(50, 2000))]
        lo, hi = rng.uniform(-3.5, -2.5), rng.uniform(-2.0, -1.0)
        assert _density_valley(x, lo, hi) == _valley_numpy(x, lo, hi, 0.02)
    # no values over a stretch of the window: the smoothed density is 0 on many bins (ties),
    # and the valley is the brightest of them, more than 3 smoothing widths below the rest
    x = np.r_[rng.normal(-3.0, 0.05, 500), rng.normal(-1.0, 0.05, 500)]
    valley = _density_valley(x, -2.5, -1.2)
    assert valley == _valley_numpy(x, -2.5, -1.2, 0.02)
    assert -1.0 - 0.25 - 3 * VALLEY_SMOOTH - 0.02 < valley < -1.0 - 3 * VALLEY_SMOOTH
