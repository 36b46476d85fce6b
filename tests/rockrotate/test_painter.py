"""The test painter's own truths: its labels are the geometry, its patterns do what they say."""
import math

import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.painter import HARD_CASES, PATTERNS, paint_tube


def _brute_force_labels(beads, shape, offset_xy=(0.0, 0.0), rotation=None):
    """Label of each pixel centre from every bead's depth, without the z-buffer's tricks."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    px = np.stack([xx.ravel() + 0.5, yy.ravel() + 0.5], axis=1) - np.asarray(offset_xy)
    if rotation is not None:
        px = px @ rotation          # image offsets -> tube offsets
    d2 = ((px[:, None, :] - beads["xy"][None, :, :]) ** 2).sum(axis=2)
    r2 = beads["r"][None, :] ** 2
    depth = np.where(d2 < r2, beads["z"][None, :] - np.sqrt(np.maximum(r2 - d2, 0)), np.inf)
    nearest = depth.argmin(axis=1)
    hit = np.isfinite(depth.min(axis=1))
    label = np.where(hit & beads["front"][nearest], beads["species"][nearest], 0)
    return label.reshape(h, w).astype(np.uint8)


def test_tube_labels_equal_a_brute_force_depth_test():
    # Exact identity: the z-buffer and a per-pixel min over all beads must agree everywhere.
    painted = paint_tube(seed=3, length_px=160, height_px=64, small_radius_px=5.0,
                         large_radius_px=8.0, margin_px=10)
    expected = _brute_force_labels(painted.beads, painted.tube_labels.shape)
    np.testing.assert_array_equal(painted.tube_labels, expected)


def test_tilted_image_labels_equal_a_brute_force_depth_test():
    painted = paint_tube(seed=4, length_px=160, height_px=64, small_radius_px=5.0,
                         large_radius_px=8.0, margin_px=6, tilt_deg=30.0)
    theta = math.radians(30.0)
    rot = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    centre_img = painted.corners_xy.mean(axis=0)
    beads = dict(painted.beads, xy=(painted.beads["xy"] - [80.0, 32.0]) @ rot.T)
    expected = _brute_force_labels(beads, painted.labels.shape, offset_xy=centre_img)
    np.testing.assert_array_equal(painted.labels, expected)


def test_level_tube_image_labels_are_the_tube_labels_inside_the_roi(mixed_tube):
    x0, y0, x1, y1 = mixed_tube.roi
    np.testing.assert_array_equal(mixed_tube.labels[y0:y1, x0:x1], mixed_tube.tube_labels)
    outside = mixed_tube.labels.copy()
    outside[y0:y1, x0:x1] = 0
    assert not outside.any()
    assert mixed_tube.image.shape == (240 + 160, 1000 + 160, 3)
    np.testing.assert_allclose(mixed_tube.corners_xy, [[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def test_labels_are_geometry_and_do_not_depend_on_camera_defects(paint, small_tube):
    # Noise, blur, Bayer mosaic, sharpening, JPEG, fall-off, cast and highlights change the
    # picture, never the truth.
    clean = paint(seed=5, **small_tube)
    spoilt = paint_tube(seed=5, noise_sigma=8 / 255, blur_sigma=1.5, jpeg_quality=60,
                        illumination_falloff=0.4, white_balance=(1.3, 1.0, 0.7), specular=1.6,
                        demosaic=True, sharpen=0.8, **small_tube)
    np.testing.assert_array_equal(clean.labels, spoilt.labels)
    assert not np.array_equal(clean.image, spoilt.image)
    assert spoilt.jpeg_bytes[:2] == b"\xff\xd8"


def test_image_colours_follow_the_labels(mixed_tube):
    # Mean colour of label-A pixels is nearer the nominal A colour than B, and vice versa;
    # voids are dark (shadowed back layer: <= 15 % of the light, plus blur from neighbours).
    rgb = mixed_tube.image.astype(float)
    lab = mixed_tube.labels
    mean_a, mean_b = rgb[lab == 1].mean(axis=0), rgb[lab == 2].mean(axis=0)
    assert mean_a[0] > 1.5 * mean_a[2]      # A is red (#d03a2f)
    assert mean_b[2] > 1.5 * mean_b[0]      # B is blue (#2f5fd0)
    x0, y0, x1, y1 = mixed_tube.roi
    inside = np.zeros(lab.shape, bool)
    inside[y0:y1, x0:x1] = True
    void = rgb[(lab == 0) & inside].mean(axis=0)
    assert void.max() < 0.5 * min(mean_a.max(), mean_b.max())


@pytest.mark.parametrize("seed", [1, 2])
def test_coverage_is_a_dense_packing(paint, seed, small_tube):
    # Spec: a dense random 2-D packing with 80-88 % of the wall covered by front beads.
    painted = paint(seed=seed, **small_tube)
    coverage = np.count_nonzero(painted.tube_labels) / painted.tube_labels.size
    assert 0.80 <= coverage <= 0.88
    assert coverage == pytest.approx(painted.params["coverage"])


@pytest.mark.parametrize("volume_fraction_a", [0.3, 0.5, 0.7])
def test_bead_sites_are_a_with_the_pattern_probability(paint, volume_fraction_a, small_tube):
    # Mixed pattern: a site is A with p = (phi / r_a^2) / (phi / r_a^2 + (1 - phi) / r_b^2),
    # independently: the count of A is binomial, asserted within 3 sigma.
    painted = paint(seed=11, volume_fraction_a=volume_fraction_a, **small_tube)
    species = painted.beads["species"][painted.beads["front"]]
    wa, wb = volume_fraction_a / 7.0**2, (1 - volume_fraction_a) / 12.0**2
    p = wa / (wa + wb)
    sigma = math.sqrt(p * (1 - p) / species.size)
    assert np.mean(species == 1) == pytest.approx(p, abs=3 * sigma)


@pytest.mark.parametrize("volume_fraction_a", [0.3, 0.5, 0.7])
def test_fraction_a_is_the_area_of_the_beads_painted(paint, volume_fraction_a, small_tube):
    # The truth's fraction of A equals the projected area of the A beads placed (wall area
    # fraction = volume fraction, so its expectation is volume_fraction_a), up to the
    # residual overlaps of the packing, where a small bead's centre is nearer the camera
    # than a large bead's rim: measured +0.008, bound 0.015.
    painted = paint(seed=11, volume_fraction_a=volume_fraction_a, **small_tube)
    front = painted.beads["front"]
    area = painted.beads["r"][front] ** 2
    area_a = area[painted.beads["species"][front] == 1].sum() / area.sum()
    assert painted.truth().fraction_a == pytest.approx(area_a, abs=0.015)


def test_small_beads_are_small(mixed_tube):
    front = mixed_tube.beads["front"]
    species = mixed_tube.beads["species"][front]
    r = mixed_tube.beads["r"][front]
    assert r[species == 1].mean() == pytest.approx(7.0, rel=0.01)
    assert r[species == 2].mean() == pytest.approx(12.0, rel=0.01)
    for kind in (1, 2):   # 2 % size spread per species
        assert r[species == kind].std() < 0.03 * r[species == kind].mean()


def test_segregated_tube_has_far_higher_i_s_than_a_mixed_one(mixed_tube, segregated_tube):
    # Full segregation into 2 of 4 rows: I_s = 0.5 sqrt(80/79) = 0.503, less the
    # interface (one large radius) and bead-scale roughness. A random mixture of
    # ~15 beads per cell gives I_s ~ 0.15 (binomial spread of C_i).
    mixed = mixed_tube.truth((4, 20))
    seg = segregated_tube.truth((4, 20))
    assert seg.intensity_of_segregation > 0.42
    assert mixed.intensity_of_segregation < 0.22
    c = seg.concentrations
    assert c[-1].min() > 0.9 and c[0].max() < 0.1    # A at the bottom (last row); strays
    assert seg.fraction_a == pytest.approx(0.5, abs=0.04)


def test_streamwise_pattern_puts_the_small_beads_at_the_left_end(paint, small_tube):
    truth = paint(seed=1, pattern="streamwise", **small_tube).truth((4, 20))
    c = truth.concentrations
    assert c[:, :8].min() > 0.9 and c[:, 12:].max() < 0.1
    assert truth.intensity_of_segregation > 0.42


def test_partial_pattern_lies_between_mixed_and_segregated(paint, mixed_tube, segregated_tube,
                                                           small_tube):
    partial = paint(seed=1, pattern="partial", **small_tube).truth().intensity_of_segregation
    assert (mixed_tube.truth().intensity_of_segregation + 0.03 < partial
            < segregated_tube.truth().intensity_of_segregation - 0.1)


def test_callable_pattern_gives_the_site_probability():
    # p = 1 in the left half, 0 in the right: only A left, only B right (the interface
    # moves by at most a bead during relaxation).
    painted = paint_tube(seed=2, pattern=lambda u, v: (u < 0.5) * 1.0, length_px=400,
                         height_px=120)
    lab = painted.tube_labels
    assert not np.any(lab[:, :170] == 2) and not np.any(lab[:, 230:] == 1)
    assert painted.params["pattern"] == "callable"


def test_same_seed_same_picture_other_seed_other_picture(mixed_tube, small_tube):
    again = paint_tube(seed=1, pattern="mixed", **small_tube)
    np.testing.assert_array_equal(again.image, mixed_tube.image)
    np.testing.assert_array_equal(again.labels, mixed_tube.labels)
    other = paint_tube(seed=2, pattern="mixed", **small_tube)
    assert np.mean(other.labels != mixed_tube.labels) > 0.2


@pytest.mark.parametrize("tilt_deg", [30.0, -35.0])
def test_tilt_preserves_the_tube_frame_truth(paint, mixed_tube, tilt_deg, small_tube):
    tilted = paint(seed=1, pattern="mixed", tilt_deg=tilt_deg, **small_tube)
    np.testing.assert_array_equal(tilted.tube_labels, mixed_tube.tube_labels)
    assert tilted.roi is None and tilted.tilt_deg == tilt_deg
    # corners: a length_px x height_px rectangle turned by tilt_deg (right end up for > 0)
    tl, tr, br, bl = tilted.corners_xy
    assert np.hypot(*(tr - tl)) == pytest.approx(1000.0)
    assert np.hypot(*(bl - tl)) == pytest.approx(240.0)
    assert math.degrees(math.atan2(-(tr - tl)[1], (tr - tl)[0])) == pytest.approx(tilt_deg)
    # the image-frame labels hold the same beads: per-species pixel counts agree within the
    # pixel-boundary fraction (perimeter/area of a 7 px disc ~ 0.3 px^-1, times a random
    # +-0.5 px boundary sampling averaged over ~2000 beads: well under 1 %)
    for species in (1, 2):
        level = np.count_nonzero(mixed_tube.tube_labels == species)
        assert np.count_nonzero(tilted.labels == species) == pytest.approx(level, rel=0.01)
    # and so does the truth of a grid
    assert tilted.truth().intensity_of_segregation == mixed_tube.truth().intensity_of_segregation


def test_tilted_labels_map_back_onto_the_tube_labels(paint, mixed_tube, small_tube):
    tilted = paint(seed=1, pattern="mixed", tilt_deg=30.0, **small_tube)
    tl, tr, _, bl = tilted.corners_xy
    ex, ey = (tr - tl) / 1000.0, (bl - tl) / 240.0
    rows, cols = np.mgrid[0:240, 0:1000] + 0.5
    x = tl[0] + cols * ex[0] + rows * ey[0]
    y = tl[1] + cols * ex[1] + rows * ey[1]
    sampled = tilted.labels[np.floor(y).astype(int), np.floor(x).astype(int)]
    # nearest-pixel resampling misplaces labels only along bead edges: <= 12 % of pixels
    assert np.mean(sampled == mixed_tube.tube_labels) > 0.88


def test_wall_glare_saturates_its_core_and_labels_it_neither(small_tube):
    painted = paint_tube(seed=6, wall_glare=1.6, noise_sigma=8 / 255, **small_tube)
    clean = paint_tube(seed=6, **small_tube)
    lost = (clean.labels > 0) & (painted.labels == 0)
    assert lost.any() and not np.any((clean.labels == 0) & (painted.labels > 0))
    # every lost pixel is white, saturated, noise or not (the PSF of 0.5 px blurs only the
    # core's rim)
    white = (painted.image >= 250).all(axis=2)
    assert white[lost].mean() > 0.95


def test_tilted_wall_glare_truth_agrees_between_frames(small_tube):
    # The tube-frame truth of a tilted tube with glare is shaded as the camera sees it, so
    # the image-frame and tube-frame label counts agree to the pixel-boundary fraction.
    painted = paint_tube(seed=6, wall_glare=1.4, tilt_deg=-30.0, **small_tube)
    level = paint_tube(seed=6, **small_tube)
    for species in (1, 2):
        in_tube = np.count_nonzero(painted.tube_labels == species)
        assert np.count_nonzero(painted.labels == species) == pytest.approx(in_tube, rel=0.01)
        assert in_tube < 0.97 * np.count_nonzero(level.tube_labels == species)  # glare took some


def test_tiny_beads_paint_with_mixed_pixels():
    painted = paint_tube(seed=7, **HARD_CASES["tiny_3_4"], length_px=400, height_px=120)
    r = painted.beads["r"][painted.beads["front"]]
    assert 2.8 < r.min() and r.max() < 4.3
    assert 0.80 <= np.count_nonzero(painted.tube_labels) / painted.tube_labels.size <= 0.88


def test_hard_cases_cover_the_issue_list():
    keys = set().union(*(case.keys() for case in HARD_CASES.values()))
    assert {"illumination_falloff", "noise_sigma", "jpeg_quality", "blur_sigma",
            "white_balance", "specular", "small_radius_px", "colors", "tilt_deg"} <= keys
    assert HARD_CASES["falloff_40"]["illumination_falloff"] == 0.4
    assert HARD_CASES["noise_8"]["noise_sigma"] == pytest.approx(8 / 255)
    assert HARD_CASES["jpeg_60"]["jpeg_quality"] == 60
    assert HARD_CASES["blur_1.5"]["blur_sigma"] == 1.5
    tilts = sorted(c["tilt_deg"] for name, c in HARD_CASES.items() if name.startswith("tilt"))
    assert tilts == [-35.0, -30.0, 30.0, 35.0]


def test_falloff_darkens_one_end_by_the_given_fraction(paint, small_tube):
    clean = paint(seed=8, **small_tube)
    dim = paint(seed=8, illumination_falloff=0.4, **small_tube)
    x0, y0, x1, y1 = clean.roi

    def linear(img, cols):
        c = img[y0:y1, cols].astype(float) / 255
        return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).mean()

    left, right = slice(x0, x0 + 60), slice(x1 - 60, x1)
    # the lit end keeps >= 90 % of its light, the far end loses 30-40 % (60 px from the end,
    # along a direction 15 +- 5 deg off the axis)
    assert linear(dim.image, left) / linear(clean.image, left) > 0.9
    assert 0.6 <= linear(dim.image, right) / linear(clean.image, right) <= 0.72


@pytest.mark.parametrize("pattern", PATTERNS)
def test_every_pattern_paints(paint, pattern, small_tube):
    painted = paint(seed=1, pattern=pattern, **small_tube)
    assert painted.image.dtype == np.uint8 and painted.labels.dtype == np.uint8
    assert set(np.unique(painted.tube_labels)) <= {0, 1, 2}


@pytest.mark.parametrize("kwargs, name", [
    (dict(small_radius_px=12.0, large_radius_px=7.0), "small_radius_px"),
    (dict(colors=("red", "#2f5fd0")), "colors"),
    (dict(pattern="swirl"), "pattern"),
    (dict(volume_fraction_a=1.5), "volume_fraction_a"),
    (dict(tilt_deg=90.0), "tilt_deg"),
    (dict(jpeg_quality=0), "jpeg_quality"),
    (dict(noise_sigma=float("nan")), "noise_sigma"),
    (dict(white_balance=(1.0, 0.0, 1.0)), "white_balance"),
    (dict(length_px=3), "length_px"),
    (dict(illumination_falloff=1.0), "illumination_falloff"),
])
def test_bad_arguments_raise_one_line_naming_the_parameter(kwargs, name):
    with pytest.raises(RockrotateError, match=name) as info:
        paint_tube(seed=0, **kwargs)
    assert "\n" not in str(info.value)


def test_callable_pattern_out_of_range_is_an_error():
    with pytest.raises(RockrotateError, match="pattern"):
        paint_tube(seed=0, pattern=lambda u, v: u + 1.0, length_px=200, height_px=60)
