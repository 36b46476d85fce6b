"""Tube geometry: user boxes, the frame mapping, and detection of level and tilted tubes."""
import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.tube import TubeGeometry, find_tube, parse_roi, tube_from_roi

TUBE = dict(length_px=900, height_px=220)


def test_roi_is_an_exact_crop():
    tube = tube_from_roi((10, 20, 110, 70), (100, 200, 3))
    assert tube.shape == (50, 100) and tube.angle_deg == 0.0 and tube.is_axis_aligned
    np.testing.assert_array_equal(tube.corners_xy, [[10, 20], [110, 20], [110, 70], [10, 70]])
    # tube-frame pixel (i, j) centre maps to image pixel centre (x0 + j + .5, y0 + i + .5)
    np.testing.assert_allclose(tube.tube_to_image(np.array([[0.5, 0.5], [49.5, 99.5]])),
                               [[10.5, 20.5], [109.5, 69.5]])


@pytest.mark.parametrize("roi", [(0, 0, 0, 10), (5, 5, 4, 10), (0, 0, 201, 10), (-1, 0, 5, 5)])
def test_roi_outside_the_image_is_an_error(roi):
    with pytest.raises(RockrotateError, match="roi"):
        tube_from_roi(roi, (100, 200, 3))


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "1,2,3,4,5", ""])
def test_parse_roi_rejects_bad_text(text):
    with pytest.raises(RockrotateError, match="X0,Y0,X1,Y1"):
        parse_roi(text)


def test_frame_round_trip_and_orientation():
    tube = TubeGeometry(origin_xy=(100.0, 400.0), angle_deg=30.0, length_px=300, height_px=80)
    rc = np.array([[0.0, 0.0], [10.0, 250.0], [80.0, 300.0]])
    np.testing.assert_allclose(tube.image_to_tube(tube.tube_to_image(rc)), rc, atol=1e-9)
    # counter-clockwise as seen: the right end is higher (smaller image y)
    right_end = tube.tube_to_image(np.array([0.0, 300.0]))
    assert right_end[1] < 400.0 and right_end[0] > 100.0


def test_level_tube_found_to_a_pixel(paint):
    painted = paint(seed=1, pattern="mixed", **TUBE)
    tube = find_tube(painted.image)
    # the side is where the wall's smoothness gives way to beads; 1 px is the edge blur
    assert np.abs(tube.corners_xy - painted.corners_xy).max() <= 1.5
    assert abs(tube.angle_deg) <= 0.1


def test_long_thin_tube_found(paint):
    # a 246 cm tube at ~3 px/mm: 7400 x 54 px; striding the longer side to 512 px alone would
    # leave ~4 coarse pixels across the tube, no texture window fits
    painted = paint(seed=2, pattern="mixed", length_px=7400, height_px=54, margin_px=40,
                    small_radius_px=4.5, large_radius_px=7.5)
    tube = find_tube(painted.image)
    assert np.abs(tube.corners_xy - painted.corners_xy).max() <= 1.5


@pytest.mark.parametrize("tilt", [30.0, -35.0])
def test_tilted_tube_found_with_its_angle(paint, tilt):
    painted = paint(seed=1, pattern="segregated", tilt_deg=tilt, **TUBE)
    tube = find_tube(painted.image)
    assert tube.angle_deg == pytest.approx(tilt, abs=0.15)
    assert np.abs(tube.corners_xy - painted.corners_xy).max() <= 1.5
    assert (tube.length_px, tube.height_px) == pytest.approx((900, 220), abs=2)


def test_uniform_image_has_no_tube(rng):
    image = np.clip(120 + rng.normal(0, 3, (200, 300, 3)), 0, 255).astype(np.uint8)
    with pytest.raises(RockrotateError, match="no bead-filled tube"):
        find_tube(image, name="flat.png")


def test_compiled_edge_crossing_is_the_numpy_one():
    # side profiles like the tube finder's: textured inside (t < 0), a blended edge, a
    # smooth wall; plus profiles with no edge (texture everywhere, or none): same edge to
    # the bit, or None in both
    from rockrotate.tube import _crossing_py, _crossings

    def crossing(profile, t, search_px):
        found, edges = _crossings(profile[:, None], t, search_px)
        return float(edges[0]) if found[0] else None

    rng = np.random.default_rng(11)
    t = np.arange(-28.0, 28.0 + 0.125, 0.25)
    checked = 0
    profiles = []
    for n in range(200):
        edge = rng.uniform(-6.0, 6.0)
        width = rng.uniform(0.3, 3.0)
        level = rng.uniform(4.0, 60.0)
        profile = level / (1.0 + np.exp((t - edge) / width)) + rng.uniform(0.0, 8.0)
        profile = profile + rng.normal(0.0, rng.uniform(0.0, 2.0), t.size)
        if n % 20 == 0:
            profile = np.full(t.size, 30.0)        # no edge: texture everywhere
        if n % 20 == 1:
            profile = rng.uniform(0.0, 1.0, t.size)  # no texture
        for sub in (t, t[::4]):
            p = profile if sub is t else profile[::4]
            want, got = _crossing_py(p, sub, 28.0), crossing(p, sub, 28.0)
            assert got == want
            checked += want is not None
        profiles.append(profile)
    assert checked > 300
    # all of a side's segments in one call (columns): the same edges
    columns = np.stack(profiles, axis=1)
    found, edges = _crossings(columns, t, 28.0)
    for j, profile in enumerate(profiles):
        want = _crossing_py(profile, t, 28.0)
        assert (want is not None) == found[j] and (want is None or edges[j] == want)


def test_segment_levels_mean_and_dark_level():
    # the wall-edge rule's line levels: mean grey exactly, the 10 % point of the greys between
    # the order statistics around it, to within one bin (1/256 of full scale), for uint8 and
    # uint16 samples
    from rockrotate.kernels import segment_levels

    rng = np.random.default_rng(5)
    for dtype, full in ((np.uint8, 255.0), (np.uint16, 65535.0)):
        vals = rng.integers(0, int(full) + 1, (7, 96, 3)).astype(dtype)
        mean, dark = np.empty((7, 4)), np.empty((7, 4))
        segment_levels(vals, 4, 0.1, full, mean, dark)
        grey = vals.astype(float).mean(axis=2).reshape(7, 4, 24)
        np.testing.assert_allclose(mean, grey.mean(axis=2), rtol=1e-12)
        low = np.quantile(grey, 0.1, axis=2, method="lower")
        high = np.quantile(grey, 0.1, axis=2, method="higher")
        assert np.all(dark >= low - full / 256) and np.all(dark <= high + full / 256)


def test_segment_std_mean_grey_is_segment_levels_mean_to_the_bit():
    # the first pass's mean grey comes from the standard deviation's walk, the dark levels
    # (segment_levels) only for the lines the wall rule reads: the two means must agree
    from rockrotate.kernels import segment_levels, segment_std

    rng = np.random.default_rng(6)
    for dtype, full in ((np.uint8, 255.0), (np.uint16, 65535.0), (np.float32, 1.0)):
        vals = (rng.integers(0, 256, (5, 60, 3)) * (full / 255.0)).astype(dtype)
        std, grey = np.empty((5, 3)), np.empty((5, 3))
        segment_std(vals, 3, std, grey)
        mean, dark = np.empty((5, 3)), np.empty((5, 3))
        segment_levels(vals, 3, 0.1, full, mean, dark)
        np.testing.assert_array_equal(grey, mean)
        alone = np.empty((5, 3))
        segment_std(vals, 3, alone, np.empty((0, 0)))
        np.testing.assert_array_equal(std, alone)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("step", [1, 3, 8])
def test_strided_grey_is_the_numpy_grey_of_the_strided_view(dtype, step):
    # the coarse pass's grey in one pass over the strided pixels: the same float32
    # arithmetic as astype(float32), += and *= on the view (float64 sums for float64)
    from rockrotate.tube import _strided_grey

    rng = np.random.default_rng(7)
    full = {np.uint8: 255, np.uint16: 65535}.get(dtype, 1.0)
    rgb = (rng.random((61, 47, 3)) * full).astype(dtype)
    view = rgb[::step, ::step]
    scale = 255.0 / 65535.0 if dtype == np.uint16 else (255.0 if dtype in (np.float32, np.float64)
                                                        else 1.0)
    want = view[..., 0].astype(np.float32)
    want += view[..., 1]
    want += view[..., 2]
    want *= np.float32(scale / 3.0)
    got = _strided_grey(rgb, step)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)


def test_coarse_quantiles_are_numpys_to_the_bit():
    # the coarse pass's texture levels (percentile of all, quantile inside the region,
    # median outside) from kernels.rank_pair: NumPy's values, ties and zeros included, on
    # strided views as the coarse pass has them
    from rockrotate.tube import _median, _quantile

    rng = np.random.default_rng(8)
    for n in range(300):
        h, w = rng.integers(1, 70, 2)
        values = [rng.random((h, w)) * 100, rng.integers(0, 5, (h, w)),
                  np.where(rng.random((h, w)) < 0.7, 0, rng.random((h, w)) * 50),
                  rng.standard_exponential((h, w)) * 10][n % 4].astype(np.float32)
        full = np.zeros((2 * h, 2 * w), np.float32)
        full[::2, ::2] = values
        thin = full[::2, ::2]
        mask = rng.random((h, w)) < rng.uniform(0.05, 0.95)
        n_in = int(mask.sum())
        assert _quantile(thin, 99.5 / 100, thin.size) == float(np.percentile(thin, 99.5))
        assert _quantile(thin, 0.0, thin.size) == float(np.min(thin))
        if n_in:
            assert _quantile(thin, 0.75, n_in, mask, True) == float(np.quantile(thin[mask], 0.75))
        if n_in < mask.size:
            assert _median(thin, mask.size - n_in, mask, False) == float(np.median(thin[~mask]))


def test_texture_kernels_are_the_numpy_expressions():
    import cv2

    from rockrotate.kernels import texture_levels, texture_std

    rng = np.random.default_rng(9)
    small = (rng.random((90, 130)) * 255).astype(np.float32)
    small[:, :60] = 17.0    # untextured: mean2 - mean**2 rounds to 0 or just below
    mean = cv2.boxFilter(small, -1, (5, 5), borderType=cv2.BORDER_REFLECT)
    mean2 = cv2.boxFilter(small * small, -1, (5, 5), borderType=cv2.BORDER_REFLECT)
    want = np.sqrt(np.maximum(mean2 - mean * mean, 0.0))
    std = np.empty_like(mean)
    texture_std(mean, mean2, std)
    np.testing.assert_array_equal(std.view(np.uint32), want.view(np.uint32))
    for scale in (255.0 / float(want.max()), 3.3):
        levels = np.empty(std.shape, np.uint8)
        texture_levels(std, scale, levels)
        np.testing.assert_array_equal(levels, np.clip(want * scale, 0, 255).astype(np.uint8))


def test_line_maps_and_column_interpolation_are_numpys():
    # the side profiles' remap maps (np.add.outer of float32 offsets) and the first pass's
    # interpolation onto every line (np.interp per segment): the same values to the bit
    from rockrotate.kernels import interp_columns, line_maps

    rng = np.random.default_rng(10)
    t, s = rng.normal(0, 50, 37), rng.uniform(0, 4000, 61)
    start, direction = rng.uniform(-5, 3000, 2), np.array([0.8, -0.6])
    normal = np.array([0.6, 0.8])
    maps = np.empty((2, 37, 61), np.float32)
    line_maps(t, s, *start, *direction, *normal, maps[0], maps[1])
    for c in range(2):
        want = np.add.outer((t * normal[c]).astype(np.float32),
                            (start[c] - 0.5 + s * direction[c]).astype(np.float32))
        np.testing.assert_array_equal(maps[c], want)
    t = np.arange(-80.0, 40.25 + 0.125, 0.25)     # the last line off the every-4th grid
    nodes = np.r_[np.arange(0, t.size, 4), t.size - 1]
    values = rng.standard_exponential((nodes.size, 8)) * 20
    values[1::2, 3] = values[0:-1:2, 3]   # flat runs
    out = np.empty((t.size, 8))
    interp_columns(t, t[nodes], values, out)
    for j in range(8):
        np.testing.assert_array_equal(out[:, j], np.interp(t, t[nodes], values[:, j]))


def test_segment_std_integer_sums_are_the_float_walk():
    # integer samples are summed as int64 (exact, as the float64 walk is below 2**53) and
    # their grey thirds looked up: the same bits as the float walk (float32 samples of the
    # same uint8 values; the general channel loop, padded with a constant fourth channel,
    # for uint16)
    from rockrotate.kernels import segment_std

    rng = np.random.default_rng(12)
    vals = rng.integers(0, 256, (6, 90, 3)).astype(np.uint8)
    std, grey = np.empty((6, 3)), np.empty((6, 3))
    segment_std(vals, 3, std, grey)
    walked = np.empty((6, 3)), np.empty((6, 3))
    segment_std(vals.astype(np.float32), 3, *walked)
    np.testing.assert_array_equal(std, walked[0])
    np.testing.assert_array_equal(grey, walked[1])
    deep = rng.integers(0, 65536, (6, 90, 3)).astype(np.uint16)
    segment_std(deep, 3, std, np.empty((0, 0)))
    padded = np.concatenate([deep, np.full((6, 90, 1), 7, np.uint16)], axis=2)
    segment_std(padded, 3, walked[0], np.empty((0, 0)))
    np.testing.assert_array_equal(std, walked[0])
