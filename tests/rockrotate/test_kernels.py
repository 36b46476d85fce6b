"""classify_tube against a per-pixel NumPy oracle of its documented arithmetic.

The kernel walks a tube row in runs of pixels that share an image row (a level or nearly
level tube) and maps each pixel on its own when the tube is steep; both must give exactly the
labels of the spec: tube pixel (i, j) samples image pixel ``floor(origin + (j + .5) along +
(i + .5) across)``, its three packed channel entries are added, the fields (minus the
illumination shift for w) floored to bins and clamped, and the LUT read. The oracle below
does that per pixel, vectorised, with no runs.
"""
import math

import numpy as np
import pytest

from rockrotate.grid import cell_index
from rockrotate.kernels import (FIELD_BITS, FIELD_MASK, FIX_BITS, ROUND_BIAS, SAT_FLAG,
                                classify_tube)
from rockrotate.measure import _packed_tables
from rockrotate.segment import N_U, N_W, U_HI, U_LO, W_HI, W_LO
from rockrotate.tube import TubeGeometry

AXES = (U_LO, N_U / (U_HI - U_LO), W_LO, N_W / (W_HI - W_LO))
POLY = np.zeros((4, 4))
POLY[0, 0], POLY[1, 0], POLY[0, 1], POLY[2, 0], POLY[1, 1] = -0.3, 0.4, -0.2, -0.5, 0.1


@pytest.fixture(scope="module")
def scene():
    """A random photograph with bead-like patches (some channels clipped) and a LUT."""
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (90, 130, 3)).astype(np.uint8)
    img[rng.random((90, 130)) < 0.02] = 255     # clipped: an enclosing colour's, or neither
    # smooth patches so that the dark-bead context rule finds labelled neighbours
    img[::2, ::2] = img[1::2, 1::2]
    lut = rng.integers(0, 3, (N_U, N_U, N_W)).astype(np.uint8)
    lut[:, :, : N_W // 3] = 0
    return img, lut


def _frame(tube):
    o, a, c = tube.origin_xy, tube.along_xy, tube.across_xy
    return np.array([o[0], o[1], a[0], a[1], c[0], c[1], AXES[3], AXES[2]])


def _oracle(img, lut, tube, grid, context, pitch=1):
    """Labels of every tube pixel, one pixel at a time (vectorised NumPy), and the counts of
    the pixels on the counting lattice of ``pitch`` (rows and columns ``pitch // 2`` mod
    ``pitch``)."""
    packed, offsets, fix_w = _packed_tables(8 if img.dtype == np.uint8 else 16, AXES)
    n_rows, n_cols = tube.shape
    ox, oy, ax, ay, cx, cy = _frame(tube)[:6]
    i = np.arange(n_rows)[:, None].astype(float)
    j = np.arange(n_cols)[None, :].astype(float)
    bx = ox + (i + 0.5) * cx + 0.5 * ax
    by = oy + (i + 0.5) * cy + 0.5 * ay
    xf, yf = bx + j * ax, by + j * ay
    inside = (yf >= 0) & (xf >= 0) & (np.trunc(yf) < img.shape[0]) & (np.trunc(xf) < img.shape[1])
    row = np.where(inside, np.trunc(yf), 0).astype(np.int64)
    col = np.where(inside, np.trunc(xf), 0).astype(np.int64)
    q = (i + 0.5) / n_rows - 0.5
    c = [(POLY[d, 0] + q * (POLY[d, 1] + q * (POLY[d, 2] + q * POLY[d, 3]))) * fix_w
         for d in range(4)]
    c[0] = c[0] + 0.5
    p = (j + 0.5) * (1.0 / n_cols) - 0.5
    shift = np.trunc(c[0] + p * (c[1] + p * (c[2] + p * c[3])) + ROUND_BIAS).astype(
        np.int64) - ROUND_BIAS

    def label_at(r, cc):
        ok = (r >= 0) & (r < img.shape[0]) & (cc >= 0) & (cc < img.shape[1])
        px = img[np.clip(r, 0, img.shape[0] - 1), np.clip(cc, 0, img.shape[1] - 1)]
        acc = packed[0][px[..., 0]] + packed[1][px[..., 1]] + packed[2][px[..., 2]]
        i1 = np.clip((((acc >> 2 * FIELD_BITS) & FIELD_MASK) + offsets[0]) >> FIX_BITS, 0,
                     N_U - 1)
        i2 = np.clip((((acc >> FIELD_BITS) & FIELD_MASK) + offsets[1]) >> FIX_BITS, 0, N_U - 1)
        f3 = (acc & FIELD_MASK) + offsets[2] - shift
        i3 = np.clip(f3 >> FIX_BITS, 0, N_W - 1)
        return np.where(ok & (acc < SAT_FLAG), lut[i1, i2, i3], 0), acc, f3

    labels, acc, f3 = label_at(row, col)
    want, w_min, d = context
    if want > 0:
        hits = sum(label_at(row + dr, col + dc)[0] == want
                   for dr, dc in ((0, -d), (0, d), (-d, 0), (d, 0)))
        rule = (labels == 0) & (acc < SAT_FLAG) & (f3 >= w_min) & (hits >= 3)
        labels = np.where(rule, want, labels)
    # a clipped pixel takes the colour that encloses it: in >= 3 of the 4 axis directions the
    # first unclipped pixel d or 2 d away (the direction ends at the image edge) has that
    # colour, and in none the other
    hits = np.zeros((3, *labels.shape), np.int64)
    for dr, dc in ((0, -1), (0, 1), (-1, 0), (1, 0)):
        found = np.zeros(labels.shape, np.int64)
        done = np.zeros(labels.shape, bool)
        for ring in (1, 2):
            r, cc = row + dr * ring * d, col + dc * ring * d
            done |= ~((r >= 0) & (r < img.shape[0]) & (cc >= 0) & (cc < img.shape[1]))
            lab_p, acc_p, _ = label_at(r, cc)
            take = ~done & (acc_p < SAT_FLAG)
            found = np.where(take, lab_p, found)
            done |= take
        for k in (1, 2):
            hits[k] += found == k
    enclosed = np.where((hits[1] >= 3) & (hits[2] == 0), 1,
                        np.where((hits[2] >= 3) & (hits[1] == 0), 2, 0))
    clipped = acc >= SAT_FLAG
    assert 0 < (clipped & (enclosed > 0)).sum() < clipped.sum()  # the scene tests both ways
    labels = np.where(clipped, enclosed, labels)
    labels = np.where(inside, labels, 0).astype(np.uint8)
    row_cell, col_cell = cell_index(tube.shape, grid)
    lattice = np.zeros(labels.shape, bool)
    lattice[pitch // 2::pitch, pitch // 2::pitch] = True
    counts = np.zeros((*grid, 2), np.int64)
    for k in (1, 2):
        np.add.at(counts[..., k - 1], (np.broadcast_to(row_cell[:, None], labels.shape),
                                       np.broadcast_to(col_cell[None, :], labels.shape)),
                  (labels == k) & lattice)
    brightness = np.where(inside, f3 / fix_w + AXES[2], 0.0)
    return labels, counts, brightness, int((~inside & lattice).sum())


def _kernel(kernel, img, lut, tube, grid, context, write_labels, pitch=1):
    packed, offsets, _ = _packed_tables(8 if img.dtype == np.uint8 else 16, AXES)
    row_cell, col_cell = cell_index(tube.shape, grid)
    counts = np.zeros((tube.height_px, grid[1], 2), np.int64)
    shape = tube.shape if write_labels else (1, 1)
    labels = np.zeros(shape, np.uint8)
    bright = np.zeros(shape, np.float32)
    outside = kernel(img, packed, _frame(tube), POLY, lut.astype(np.int32).ravel(), offsets,
                     row_cell, col_cell, counts, labels, write_labels, bright,
                     np.asarray(context, np.int64), pitch)
    edges = np.r_[0, np.flatnonzero(np.diff(row_cell)) + 1]
    return labels, np.add.reduceat(counts, edges, axis=0), bright, outside


TUBES = {
    "level": TubeGeometry(origin_xy=(10.0, 12.0), angle_deg=0.0, length_px=100, height_px=60),
    "level, sub-pixel origin": TubeGeometry(origin_xy=(10.4, 12.7), angle_deg=0.0,
                                            length_px=100, height_px=60),
    "tilted 0.05 deg": TubeGeometry(origin_xy=(10.3, 12.2), angle_deg=0.05, length_px=110,
                                    height_px=60),
    "tilted 0.9 deg": TubeGeometry(origin_xy=(10.3, 12.2), angle_deg=-0.9, length_px=110,
                                   height_px=60),
    "tilted 12 deg": TubeGeometry(origin_xy=(15.3, 40.7), angle_deg=12.0, length_px=90,
                                  height_px=40),
    "tilted -35 deg": TubeGeometry(origin_xy=(20.5, 5.5), angle_deg=-35.0, length_px=80,
                                   height_px=30),
    "partly outside": TubeGeometry(origin_xy=(70.5, 50.2), angle_deg=0.02, length_px=100,
                                   height_px=60),
}


@pytest.mark.parametrize("name", sorted(TUBES))
@pytest.mark.parametrize("context", [(0, 0, 3), (2, 40 << FIX_BITS, 2)])
@pytest.mark.parametrize("pitch", [1, 2, 3])
def test_kernel_labels_and_counts_equal_the_per_pixel_oracle(scene, name, context, pitch):
    img, lut = scene
    tube = TUBES[name]
    grid = (3, 4)
    want_labels, want_counts, want_bright, want_out = _oracle(img, lut, tube, grid, context,
                                                              pitch)
    assert want_counts.sum() > 100 // pitch ** 2
    # counting alone (the run path of a nearly level tube) and with the label image (every
    # pixel labelled, the lattice's counted)
    for write in (False, True):
        labels, counts, bright, outside = _kernel(classify_tube, img, lut, tube, grid, context,
                                                  write, pitch)
        np.testing.assert_array_equal(counts, want_counts)
        assert outside == want_out
        if write:
            np.testing.assert_array_equal(labels, want_labels)
            np.testing.assert_allclose(bright, want_bright, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["tilted 0.05 deg", "tilted 12 deg"])
def test_kernel_equals_its_python_version(scene, name):
    img, lut = scene
    tube = TUBES[name]
    sub = TubeGeometry(origin_xy=tube.origin_xy, angle_deg=tube.angle_deg, length_px=40,
                       height_px=12)
    context = (2, 40 << FIX_BITS, 2)
    for pitch in (1, 2):
        fast = _kernel(classify_tube, img, lut, sub, (2, 3), context, True, pitch)
        plain = _kernel(classify_tube.py_func, img, lut, sub, (2, 3), context, True, pitch)
        for a, b in zip(fast[:2], plain[:2]):
            np.testing.assert_array_equal(a, b)


def test_sixteen_bit_tables_give_the_eight_bit_labels_at_full_scale(scene):
    # v * 257 is the same sRGB value in 16 bits: same bins to within the fixed-point
    # rounding of the table terms (3 terms of <= 2**-(FIX_BITS+1) bin: a boundary pixel may
    # move), and the oracle agrees exactly with the kernel in 16 bits too
    img, lut = scene
    deep = img.astype(np.uint16) * 257
    tube = TUBES["tilted 0.05 deg"]
    labels, counts, _, _ = _kernel(classify_tube, deep, lut, tube, (3, 4), (0, 0, 3), True)
    want, want_counts, _, _ = _oracle(deep, lut, tube, (3, 4), (0, 0, 3))
    np.testing.assert_array_equal(labels, want)
    np.testing.assert_array_equal(counts, want_counts)
    eight = _oracle(img, lut, tube, (3, 4), (0, 0, 3))[0]
    assert np.mean(labels != eight) <= 0.01


def test_wrong_lut_size_or_pitch_is_refused(scene):
    img, lut = scene
    tube = TUBES["level"]
    packed, offsets, _ = _packed_tables(8, AXES)
    row_cell, col_cell = cell_index(tube.shape, (1, 1))
    status = classify_tube(img, packed, _frame(tube), POLY, np.zeros(10, np.int32), offsets,
                           row_cell, col_cell, np.zeros((60, 1, 2), np.int64),
                           np.zeros((1, 1), np.uint8), False,
                           np.zeros((1, 1), np.float32),
                           np.zeros(3, np.int64), 1)
    assert status == -1
    status = classify_tube(img, packed, _frame(tube), POLY, lut.astype(np.int32).ravel(),
                           offsets, row_cell, col_cell, np.zeros((60, 1, 2), np.int64),
                           np.zeros((1, 1), np.uint8), False,
                           np.zeros((1, 1), np.float32), np.zeros(3, np.int64), 0)
    assert status == -1


def test_packed_fields_reproduce_the_float_log_coordinates():
    # the fixed-point sum of the three entries is the float coordinate to within the
    # rounding of its terms: |error| <= 2 / 2**FIX_BITS bins (u2: 1/2 + 1/2 + 2 x 1/2), and a
    # grey pixel (r = g = b) has u1 = u2 = 0 exactly, on a bin edge as in floating point
    from rockrotate.segment import log_table

    packed, offsets, fix_w = _packed_tables(8, AXES)
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 255, (2000, 3))
    acc = packed[0][rgb[:, 0]] + packed[1][rgb[:, 1]] + packed[2][rgb[:, 2]]
    l = log_table(8)[rgb]
    u1 = (l[:, 0] - l[:, 1]) / math.sqrt(2)
    u2 = (l[:, 0] + l[:, 1] - 2 * l[:, 2]) / math.sqrt(6)
    w = l.mean(axis=1)
    one = 1 << FIX_BITS
    got = [(((acc >> 2 * FIELD_BITS) & FIELD_MASK) + offsets[0]) / one,
           (((acc >> FIELD_BITS) & FIELD_MASK) + offsets[1]) / one,
           ((acc & FIELD_MASK) + offsets[2]) / one]
    want = [(u1 - AXES[0]) * AXES[1], (u2 - AXES[0]) * AXES[1], (w - AXES[2]) * AXES[3]]
    for g, e in zip(got, want):
        assert np.abs(g - e).max() <= 2.0 / one + 1e-9
    grey = np.arange(255)
    acc = packed[0][grey] + packed[1][grey] + packed[2][grey]
    assert np.all(((acc >> 2 * FIELD_BITS) & FIELD_MASK) + offsets[0] == -AXES[0] * AXES[1] * one)
    assert np.all(((acc >> FIELD_BITS) & FIELD_MASK) + offsets[1] == -AXES[0] * AXES[1] * one)


def test_label_areas_are_the_component_statistics_areas():
    import cv2

    from rockrotate.kernels import label_areas

    rng = np.random.default_rng(3)
    face = (rng.random((120, 70)) < 0.45).astype(np.uint8)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(face, connectivity=4)
    areas = np.zeros(n, np.int64)
    assert label_areas(comp, areas) == 0
    assert areas[0] == 0   # the background is not counted
    np.testing.assert_array_equal(areas[1:], stats[1:, cv2.CC_STAT_AREA])
    assert n > 100


@pytest.mark.parametrize("shape, ties", [((2, 9), False), ((40, 33), False), ((41, 33), True),
                                         ((400, 33), False), ((401, 33), True)])
def test_lit_face_is_the_numpy_median_rule(shape, ties):
    # exact np.median (odd and even counts, ties, out-of-range values, fewer than 20
    # pixels: nothing written)
    from rockrotate.kernels import lit_face

    rng = np.random.default_rng(shape[0])
    lab = rng.integers(0, 3, shape).astype(np.uint8)
    w = rng.normal(size=shape).astype(np.float32)
    if ties:   # ties, and values beyond the histogram's range (its end bins)
        w = np.round(w, 1)
        w[0, :5], w[1, :4] = -30.0, 12.0
    for k in (1, 2):
        for kernel in (lit_face, lit_face.py_func):
            face = np.full(shape, 7, np.uint8)
            mask = lab == k
            assert kernel(lab, k, w, face) == mask.sum()
            if mask.sum() >= 20:
                want = mask & (w >= np.median(w[mask]))
                np.testing.assert_array_equal(face, want.astype(np.uint8))
            else:
                assert np.all(face == 7)


def test_segment_std_three_channel_walk_equals_the_per_channel_loop():
    # the three-channel path sums each channel in the same order as the general loop (run
    # here with a fourth, constant channel: its variance is exactly 0) - same bits
    from rockrotate.kernels import segment_std

    rng = np.random.default_rng(5)
    vals = rng.integers(0, 256, (7, 96, 3)).astype(np.uint8)
    fast = np.empty((7, 4))
    segment_std(vals, 4, fast, np.empty((0, 0)))
    padded = np.concatenate([vals, np.full((7, 96, 1), 9, np.uint8)], axis=2)
    plain = np.empty((7, 4))
    segment_std(padded, 4, plain, np.empty((0, 0)))
    np.testing.assert_array_equal(fast, plain)
    want = np.sqrt(vals.reshape(7, 4, 24, 3).astype(float).var(axis=2).sum(axis=2))
    np.testing.assert_allclose(fast, want, rtol=1e-12)


def test_fill_shifts_is_the_biased_truncation_to_the_bit():
    """The vectorised int32 floor equals ``int(f + ROUND_BIAS) - ROUND_BIAS`` of the field,
    for fields of either sign up to 1e5 bins (a log-brightness field of +-9 at 10922 bins
    per unit), at any column stride."""
    from rockrotate.kernels import _column_positions, _fill_shifts

    rng = np.random.default_rng(3)
    n_cols = 777
    for first, step in ((0, 1), (1, 3), (2, 4)):
        n = (n_cols - first + step - 1) // step
        p = _column_positions(n_cols, 0, 1, n_cols)
        for scale in (0.7, 300.0, 1e4, 1e5):
            c = rng.normal(0.0, scale, 4)
            shift = np.zeros(n_cols, dtype=np.int64)
            _fill_shifts(shift, p, first, step, n, *c)
            j = first + step * np.arange(n)
            x = (j + 0.5) * (1.0 / n_cols) - 0.5
            f = c[0] + x * (c[1] + x * (c[2] + x * c[3]))
            want = [int(v + ROUND_BIAS) - ROUND_BIAS for v in f]
            assert shift[j].tolist() == want


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("swap", [False, True])
def test_sample_features_are_the_numpy_lattice_gather_to_the_bit(dtype, swap):
    """The colour sample's one-pass kernel equals its NumPy statement: lattice points mapped
    by ``TubeGeometry.tube_to_image``, floored, those outside the image or with a clipped
    channel dropped, ``segment.features`` of the rest (channels reversed for BGR)."""
    from rockrotate.kernels import sample_features
    from rockrotate.segment import features, log_table

    rng = np.random.default_rng(11)
    top = np.iinfo(dtype).max
    img = rng.integers(0, top, size=(90, 130, 3), endpoint=True).astype(dtype)
    img[rng.random(img.shape[:2]) < 0.1, rng.integers(0, 3)] = top   # clipped channels
    # a tilted tube reaching past the image's left and top edges
    tube = TubeGeometry(origin_xy=(-6.3, 12.7), angle_deg=17.0, length_px=140, height_px=50)
    rows = np.arange(0.9, 50, 1.8)
    cols = np.arange(0.9, 140, 1.8)
    rc = np.stack(np.meshgrid(rows, cols, indexing="ij"), axis=-1).reshape(-1, 2)
    xy = tube.tube_to_image(rc)
    col, row = np.floor(xy[:, 0]).astype(int), np.floor(xy[:, 1]).astype(int)
    inside = (row >= 0) & (row < img.shape[0]) & (col >= 0) & (col < img.shape[1])
    pix = img[row[inside], col[inside]]
    ok = pix.max(axis=1) < top
    want_rc, pix = rc[inside][ok], pix[ok]
    want = features(pix[:, ::-1] if swap else pix)
    o, a, c = tube.origin_xy, tube.along_xy, tube.across_xy
    frame = np.array([o[0], o[1], a[0], a[1], c[0], c[1]])
    feat, got_rc = np.empty((rc.shape[0], 3)), np.empty((rc.shape[0], 2))
    n = sample_features(img, rows, cols, frame, int(top), swap,
                        log_table(8 if dtype == np.uint8 else 16), feat, got_rc)
    assert 0 < n < inside.sum() < rc.shape[0]   # both rules dropped points
    assert np.array_equal(feat[:n], want) and np.array_equal(got_rc[:n], want_rc)
