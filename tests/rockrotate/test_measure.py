"""measure_image: result contents, consistency of counts and labels, options, inputs."""
import json

import numpy as np
import pytest

from rockrotate.grid import cell_counts
from rockrotate.io.write import write_image
from rockrotate.measure import measure_image
from rockrotate.segment import calibrate

TUBE = dict(length_px=800, height_px=200)
GRID = (4, 20)
CLEAN_MAX = 0.01   # issue 2: clean images |dI_s| <= 0.01


@pytest.fixture(scope="module")
def painted(paint):
    return paint(seed=4, pattern="partial", **TUBE)


@pytest.fixture(scope="module")
def result(painted):
    return measure_image(painted.image, grid=GRID, return_labels=True)


def test_clean_tube_within_the_issue_gate(painted, result):
    truth = painted.truth(GRID)
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= CLEAN_MAX
    assert result.cells_used == truth.cells_used == 80


@pytest.mark.parametrize("asked", [None, 3])
def test_counts_are_the_counts_of_the_label_image_on_the_lattice(painted, result, asked):
    # one pass fills both: cell_counts of the returned labels on the counting lattice, times
    # pitch^2, are the reported counts (the automatic pitch here: 1)
    if asked is not None:
        result = measure_image(painted.image, grid=GRID, return_labels=True,
                               count_pitch_px=asked)
    pitch = result.count_pitch
    assert pitch == (1 if asked is None else asked)
    lattice = np.zeros(result.labels.shape, bool)
    lattice[pitch // 2::pitch, pitch // 2::pitch] = True
    count_a, count_b = cell_counts(np.where(lattice, result.labels, 0), result.grid)
    np.testing.assert_array_equal(count_a * pitch ** 2, result.count_a)
    np.testing.assert_array_equal(count_b * pitch ** 2, result.count_b)
    assert result.labels.shape == result.tube.shape


def test_concentrations_nan_exactly_where_not_useful(result):
    assert np.array_equal(np.isnan(result.concentrations), ~result.useful)
    c = result.count_a / np.maximum(result.count_a + result.count_b, 1)
    np.testing.assert_allclose(result.concentrations[result.useful], c[result.useful])


def test_to_dict_is_strict_json(result):
    text = json.dumps(result.to_dict(), allow_nan=False)
    data = json.loads(text)
    assert data["intensity_of_segregation"] == result.intensity_of_segregation
    assert len(data["concentrations"]) == 4 and len(data["tube"]["corners_xy"]) == 4


def test_input_is_not_modified(painted):
    image = painted.image.copy()
    image.setflags(write=False)
    measure_image(image, grid=GRID)
    np.testing.assert_array_equal(image, painted.image)


def test_cell_size_instead_of_grid(painted, result):
    tube = result.tube
    by_size = measure_image(painted.image, cell_px=(tube.height_px / 4, tube.length_px / 20))
    assert by_size.grid == GRID
    assert by_size.intensity_of_segregation == pytest.approx(result.intensity_of_segregation,
                                                             abs=1e-12)


def test_float_and_path_inputs_agree(painted, result, tmp_path):
    path = write_image(tmp_path / "tube.png", painted.image)
    from_path = measure_image(path, grid=GRID)
    assert from_path.intensity_of_segregation == pytest.approx(
        result.intensity_of_segregation, abs=1e-12)
    assert from_path.path == str(path)
    # float input in [0, 1] (skimage convention) is requantised to 16 bit: same picture
    as_float = measure_image(painted.image / 255.0, grid=GRID)
    assert abs(as_float.intensity_of_segregation - result.intensity_of_segregation) <= 0.003


def test_half_scale_is_close(painted, result):
    half = measure_image(painted.image, grid=GRID, scale=0.5)
    assert half.tube.length_px == pytest.approx(result.tube.length_px / 2, abs=2)
    # 7 px beads become 3.5 px: more mixed pixels; the hard-case tolerance applies
    assert abs(half.intensity_of_segregation - result.intensity_of_segregation) <= 0.02


def test_one_calibration_measures_like_a_fresh_fit(painted, result, paint):
    model = calibrate([painted.image, paint(seed=5, pattern="mixed", **TUBE).image])
    with_model = measure_image(painted.image, grid=GRID, calibration=model)
    assert abs(with_model.intensity_of_segregation - result.intensity_of_segregation) <= 0.005


def test_roi_counts_equal_the_crop(painted):
    roi = painted.roi
    result = measure_image(painted.image, grid=GRID, roi=roi, return_labels=True)
    assert result.tube.shape == (roi[3] - roi[1], roi[2] - roi[0])
    assert result.tube.is_axis_aligned


def test_overlay_marks_the_tube(painted, result):
    from rockrotate.overlay import render_overlay

    picture = render_overlay(painted.image, result)
    assert picture.shape == painted.image.shape and picture.dtype == np.uint8
    x0, y0 = np.round(result.tube.corners_xy[0]).astype(int)
    assert tuple(picture[y0, x0 + 50]) == (255, 255, 0)   # the yellow outline
    assert not np.array_equal(picture, painted.image)


def test_classify_row_fast_path_counts_like_the_general_path(painted, result):
    # counting alone and counting with the label image must agree exactly, for a level, a
    # nearly level and a partly outside tube (kernel against its oracle: test_kernels.py)
    from rockrotate.measure import classify_tube_frame
    from rockrotate.tube import TubeGeometry

    coef = np.asarray(result.illumination)
    height, width = painted.image.shape[:2]
    for sub in (TubeGeometry(origin_xy=(150.0, 140.0), angle_deg=0.0, length_px=300,
                             height_px=80),
                TubeGeometry(origin_xy=(150.3, 140.7), angle_deg=0.05, length_px=300,
                             height_px=80),
                TubeGeometry(origin_xy=(width - 300.5, height - 120.2), angle_deg=0.0,
                             length_px=400, height_px=160)):
        fast = classify_tube_frame(painted.image, sub, result.model, coef, grid=(4, 6))
        full = classify_tube_frame(painted.image, sub, result.model, coef, grid=(4, 6),
                                   labels=True)
        np.testing.assert_array_equal(fast[0], full[0])
        np.testing.assert_array_equal(fast[1], full[1])
        assert fast[0].sum() + fast[1].sum() > 0


def test_sixteen_bit_input_measures_like_eight_bit(painted, result):
    # v * 257 maps 8-bit onto 16-bit full scale exactly: same picture, finer table
    deep = measure_image(painted.image.astype(np.uint16) * 257, grid=GRID)
    assert abs(deep.intensity_of_segregation - result.intensity_of_segregation) <= 0.002


@pytest.mark.parametrize("seed, pattern, colors, swaps", [
    (4, "partial", ("#d03a2f", "#2f5fd0"), True), (3, "mixed", ("#e0c020", "#7030a0"), False),
    (12, "partial", ("#202020", "#f0f0f0"), None)])
def test_counts_are_those_of_the_checked_model_on_the_lattice(paint, seed, pattern, colors,
                                                              swaps):
    # measure_image counts with the fitted model and exchanges the counts when the size check
    # exchanges A and B; the result must be, to the bit, that of counting with the checked
    # model on the lattice of the check's pitch (times pitch^2) - with and without the label
    # image, when the fit's first colour is the large bead (swaps), when it is not, and for
    # a black/white pair (dark-bead context rule: counted with the checked model itself)
    from rockrotate.measure import _prepare, _size_check, classify_tube_frame, count_pitch
    from rockrotate.segment import fit_samples

    image = paint(seed=seed, pattern=pattern, colors=colors, **TUBE).image
    prep = _prepare(image, roi=None, scale=1.0)
    fitted = fit_samples([prep.sample], seed=0)
    model, swapped, radius = _size_check(fitted, [prep])
    assert (fitted.dark_floor is not None) == (swaps is None)
    if swaps is not None:
        assert swapped == swaps
    pitch = count_pitch(radius, 100_000)
    assert pitch == 2   # the painter's small beads: 7 px radius
    want_a, want_b, want_labels = classify_tube_frame(prep.rgb, prep.tube, model,
                                                      prep.sample.coef, grid=GRID, labels=True,
                                                      pitch=pitch)
    for labels in (False, True):
        got = measure_image(image, grid=GRID, return_labels=labels, count_pitch_px=pitch)
        assert got.count_pitch == pitch
        np.testing.assert_array_equal(got.count_a, want_a * pitch ** 2)
        np.testing.assert_array_equal(got.count_b, want_b * pitch ** 2)
        assert got.model == model
        if labels:
            np.testing.assert_array_equal(got.labels, want_labels)
        else:
            assert got.labels is None


def test_counting_lattice_changes_I_s_by_less_than_its_point_count_error(paint):
    # a systematic point count at the automatic pitch against counting every pixel, on a
    # tube whose 1 x 4 cells are large enough for pitch 3 (160,000 px, 17,800 points each).
    # A bead's lattice count errs by about sqrt(R) of its pi R^2 points (R = r / pitch = 2.3:
    # ~9 %), independently between beads; ~2,500 beads of each colour move the fraction of A
    # by ~0.5 x 9 % / sqrt(2500) ~ 9e-4 (1 sigma; 3 sigma 2.7e-3); I_s by less
    image = paint(seed=5, pattern="partial", length_px=1600, height_px=400).image
    auto = measure_image(image, grid=(1, 4))
    every = measure_image(image, grid=(1, 4), count_pitch_px=1)
    assert auto.count_pitch == 3 and every.count_pitch == 1
    assert abs(auto.intensity_of_segregation - every.intensity_of_segregation) <= 2.7e-3
    assert abs(auto.fraction_a - every.fraction_a) <= 2.7e-3
    # its default 4 x 20 cells (8,000 px) are too small for a lattice
    assert measure_image(image, grid=GRID).count_pitch == 1


@pytest.mark.parametrize("radius, cell_px, pitch", [
    (float("nan"), 1e6, 1), (0.0, 1e6, 1), (7.0, 0.0, 1), (2.9, 1e6, 1), (3.9, 1e6, 1),
    (4.0, 1e6, 2), (6.0, 1e6, 3), (7.4, 1e6, 3), (8.0, 1e6, 4), (40.0, 1e6, 4),
    (40.0, 47_999, 1), (40.0, 48_000, 2), (40.0, 108_000, 3), (40.0, 192_000, 4),
    (7.0, 113_000, 3)])
def test_count_pitch_keeps_half_the_radius_and_enough_points_per_cell(radius, cell_px, pitch):
    from rockrotate.measure import count_pitch

    assert count_pitch(radius, cell_px) == pitch


@pytest.mark.parametrize("bad", [0, -2, 1.5, "2", True])
def test_bad_count_pitch_is_refused(painted, bad):
    with pytest.raises(ValueError, match="count_pitch_px"):
        measure_image(painted.image, grid=GRID, count_pitch_px=bad)


def _shaded_discs(centres, radius, shape):
    """Label image (colour 1 discs) and log brightness (a sphere's shading) of discs."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    lab = np.zeros(shape, dtype=np.uint8)
    w = np.full(shape, -3.0, dtype=np.float32)
    for r0, c0 in centres:
        d2 = ((rows - r0) ** 2 + (cols - c0) ** 2) / radius ** 2
        inside = d2 < 1.0
        lab[inside] = 1
        w[inside] = np.log(0.2 + 0.8 * np.sqrt(1.0 - d2[inside]))
    return lab, w


def test_size_check_leaves_out_faces_cut_by_the_window_sides():
    # a 32 px window, discs of radius 6 every 14 rows in three columns: whole ones at the
    # centre, halves on both sides (as many as the whole ones, and half the area): the
    # area-weighted median of all faces would be a half face; of whole faces, a whole one
    from rockrotate.measure import _lit_face_area

    radius, shape = 6.0, (600, 32)
    whole = [(10 + 14 * k, 16) for k in range(40)]
    cut = [(10 + 14 * k, c) for k in range(40) for c in (0, 31)]
    lab_whole, w_whole = _shaded_discs(whole, radius, shape)
    lab_all, w_all = _shaded_discs(whole + cut, radius, shape)
    reference, n_whole, _ = _lit_face_area(lab_whole, 1, w_whole)
    area, n, _ = _lit_face_area(lab_all, 1, w_all)
    assert n_whole == n == 40
    assert area == reference


def test_size_check_widens_its_windows_for_beads_wider_than_them(paint):
    # a tall tube (2600 px: 32 px windows) of beads 48 and 80 px across: no whole lit face
    # fits a first window, so the windows widen and the small radius is still measured
    # (lit-face estimate: within 15 % of the painted 24 px) and A is the small beads
    from rockrotate.measure import _prepare, _size_check, _size_windows
    from rockrotate.segment import fit_samples

    painted = paint(seed=3, pattern="mixed", length_px=900, height_px=2600,
                    small_radius_px=24.0, large_radius_px=40.0)
    prep = _prepare(painted.image, roi=(80, 80, 980, 2680), scale=1.0)
    assert _size_windows(prep.tube)[0][1] == 32
    model, swapped, radius = _size_check(fit_samples([prep.sample], seed=0), [prep])
    assert abs(radius - 24.0) <= 0.15 * 24.0
    got = measure_image(painted.image, grid=(4, 4), roi=(80, 80, 980, 2680))
    assert abs(got.fraction_a - painted.truth((4, 4)).fraction_a) <= 0.02


def test_size_check_tells_the_large_beads_under_a_wall_glare_band(paint):
    # a glare band across the large beads (segregated: they fill the top half) cuts their lit
    # faces to the small beads' size (lit-face medians 69-82 px against 70-72 px); the
    # colour's pixels per face (~860 against ~142 px) still tell which beads are large.
    # With A and B exchanged fraction_a would be 1 - 0.52 = 0.48 (issue gate: 0.02 on I_s,
    # the accuracy tests' 0.03 on fraction_a)
    from rockrotate.measure import _prepare, _size_check
    from rockrotate.segment import fit_samples

    painted = paint(seed=12, pattern="segregated", length_px=1200, height_px=300,
                    wall_glare=1.4)
    prep = _prepare(painted.image, roi=None, scale=1.0)
    fitted = fit_samples([prep.sample], seed=0)
    model, swapped, radius = _size_check(fitted, [prep])
    assert abs(radius - 7.0) <= 0.15 * 7.0
    got = measure_image(painted.image, grid=GRID)
    assert abs(got.fraction_a - painted.truth(GRID).fraction_a) <= 0.03


@pytest.mark.parametrize("case, share", [("specular_strong", 0.95), ("wall_glare", 0.85)])
def test_clipped_pixels_take_the_bead_that_encloses_them(paint, case, share):
    # a clipped pixel has no colour to read: a specular highlight (a spot inside a bead) takes
    # its bead's colour, a glare band across the wall stays neither. Measured: 100 % of the
    # strong highlights' 9,000 clipped pixels get their bead; 94 % of the glare band's 31,500
    # stay neither (before the rule every clipped pixel was neither, 7-15 % of a white bead
    # colour in twin photographs)
    from rockrotate.painter import HARD_CASES

    painted = paint(seed=5, pattern="partial", length_px=1200, height_px=300,
                    **HARD_CASES[case])
    x0, y0, x1, y1 = painted.roi
    clipped = (painted.image[y0:y1, x0:x1] == 255).any(axis=2)
    labels = measure_image(painted.image, grid=(4, 20), roi=painted.roi,
                           return_labels=True).labels
    assert clipped.sum() > 5000
    if case == "specular_strong":
        assert (labels[clipped] == painted.tube_labels[clipped]).mean() >= share
    else:
        assert (labels[clipped] == 0).mean() >= share


def test_sample_leaves_out_clipped_pixels_and_points_outside_the_image(painted):
    # the colour fit's sample: a lattice point off the image or on a pixel with a clipped
    # channel is no sample; the others keep their lattice order and channel order
    from rockrotate.measure import _draw_sample
    from rockrotate.segment import features
    from rockrotate.tube import TubeGeometry

    rgb = painted.image.copy()
    rgb[::7, ::5, 1] = 255
    tube = TubeGeometry(origin_xy=(-60.0, -30.0), angle_deg=5.0, length_px=700,
                        height_px=180)
    got = _draw_sample(rgb, tube, "x")
    bgr = _draw_sample(np.ascontiguousarray(rgb[..., ::-1]), tube, "x", order="bgr")
    np.testing.assert_array_equal(got.feat, bgr.feat)
    np.testing.assert_array_equal(got.design, bgr.design)
    # the kept samples, independently: every lattice pixel inside and unclipped, in order
    step = np.sqrt(180 * 700 / 8000)
    ii, jj = np.meshgrid(np.arange(step / 2, 180, step), np.arange(step / 2, 700, step),
                         indexing="ij")
    xy = tube.tube_to_image(np.stack([ii.ravel(), jj.ravel()], axis=1))
    col, row = np.floor(xy[:, 0]).astype(int), np.floor(xy[:, 1]).astype(int)
    inside = (row >= 0) & (row < rgb.shape[0]) & (col >= 0) & (col < rgb.shape[1])
    pix = rgb[row[inside], col[inside]]
    pix = pix[(pix < 255).all(axis=1)]
    assert 0 < len(pix) < inside.sum() < len(xy)
    np.testing.assert_array_equal(got.feat, features(pix))
