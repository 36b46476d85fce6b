"""The dark-disc rule: a dark colour's dim shading counts only on a dark bead's disc.

A black bead's rim is as dark as a void or the shadowed layer of light beads behind the
wall layer; what tells them apart is the bead's lit face within a bead radius. The colour
table flags the dark colour's dim bins (``kernels.DISC_FLAG``) and the bright "neither" bins
(``kernels.HIGHLIGHT_FLAG``); ``kernels.classify_tube`` resolves them from the pixels around.
"""
import numpy as np
import pytest

from rockrotate.grid import cell_index
from rockrotate.kernels import (DISC_FLAG, FACE_FLAG, FIX_BITS, GLINT_FLAG, HIGHLIGHT_FLAG,
                               classify_tube)
from rockrotate.measure import _packed_tables
from rockrotate.segment import N_U, N_W, U_HI, U_LO, W_HI, W_LO, log_table
from rockrotate.tube import TubeGeometry

AXES = (U_LO, N_U / (U_HI - U_LO), W_LO, N_W / (W_HI - W_LO))
VOID, DIM, LIT, GLINT, WHITE = 8, 25, 48, 120, 220      # grey levels of the scene


def _bin(v):
    return int(np.floor((log_table(8)[v] - AXES[2]) * AXES[3]))


def _lut():
    """By brightness only: void -> 0, dim -> dark (flagged), lit -> dark, glint -> neither
    (flagged highlight), white -> 2."""
    lut = np.zeros((N_U, N_U, N_W), np.uint8)
    edges = [(_bin(a) + _bin(b)) // 2 for a, b in ((VOID, DIM), (DIM, LIT), (LIT, GLINT),
                                                     (GLINT, WHITE))]
    lut[:, :, edges[0]:edges[1]] = DISC_FLAG | 1
    lut[:, :, edges[1]:edges[2]] = 1
    lut[:, :, edges[2]:edges[3]] = HIGHLIGHT_FLAG | 1
    lut[:, :, edges[3]:] = 2
    return lut


def _disc(img, cy, cx, r, value):
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    img[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = value


@pytest.fixture(scope="module")
def scene():
    img = np.full((60, 160, 3), VOID, np.uint8)
    _disc(img, 30, 30, 9, DIM)      # a black bead: dim rim ...
    _disc(img, 29, 29, 6.5, LIT)    # ... around its lit face (the brighter half) ...
    _disc(img, 28, 28, 1.5, GLINT)  # ... with a highlight
    _disc(img, 30, 80, 7, DIM)      # the layer behind, seen through a gap: dim, no lit face
    _disc(img, 30, 130, 8, WHITE)   # a white bead ...
    _disc(img, 30, 130, 2, GLINT)   # ... whose highlight is no black bead's
    return img


def _classify(kernel, img, lut, context, write_labels=True):
    packed, offsets, _ = _packed_tables(8, AXES)
    tube = TubeGeometry(origin_xy=(0.0, 0.0), angle_deg=0.0, length_px=img.shape[1],
                        height_px=img.shape[0])
    row_cell, col_cell = cell_index(tube.shape, (1, 2))
    counts = np.zeros((tube.height_px, 2, 2), np.int64)
    labels = np.zeros(tube.shape if write_labels else (1, 1), np.uint8)
    bright = np.zeros(labels.shape, np.float32)
    frame = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.0, AXES[3], AXES[2]])
    kernel(img, packed, frame, np.zeros((4, 4)), lut.astype(np.int32).ravel(), offsets,
           row_cell, col_cell, counts, labels, write_labels, bright,
           np.asarray(context, np.int64), 1)
    return labels, counts.sum(axis=0)


def test_dim_dark_pixels_count_only_on_a_dark_bead_disc(scene):
    # probes 5 and 10 px away: about half and one bead radius (measure: 0.55 r)
    w_core = _bin(LIT) << FIX_BITS
    labels, counts = _classify(classify_tube, scene, _lut(), (1, w_core, 5))
    yy, xx = np.mgrid[0:60, 0:160]
    bead = (yy - 30) ** 2 + (xx - 30) ** 2 < 81
    behind = (yy - 30) ** 2 + (xx - 80) ** 2 < 49
    white = (yy - 30) ** 2 + (xx - 130) ** 2 < 64
    assert np.all(labels[bead] == 1)                      # rim, lit face and highlight
    assert np.all(labels[behind] == 0)                    # no lit face within reach
    assert np.all(labels[white & ((yy - 30) ** 2 + (xx - 130) ** 2 >= 4)] == 2)
    assert np.all(labels[(yy - 30) ** 2 + (xx - 130) ** 2 < 4] == 0)   # not enclosed by black
    assert np.all(labels[~(bead | behind | white)] == 0)
    assert labels.max() <= 2
    # counting alone gives the label image's counts, and the plain-Python kernel the same
    _, fast = _classify(classify_tube, scene, _lut(), (1, w_core, 5), write_labels=False)
    assert fast[:, 0].sum() == np.sum(labels == 1) and fast[:, 1].sum() == np.sum(labels == 2)
    plain, _ = _classify(classify_tube.py_func, scene, _lut(), (1, w_core, 5))
    np.testing.assert_array_equal(plain, labels)


def test_flags_without_the_context_rule_fall_back_to_plain_labels(scene):
    # the rule off (label 0): a flagged bin is never written as a label above 2
    labels, _ = _classify(classify_tube, scene, _lut(), (0, 0, 3))
    assert labels.max() <= 2


def test_a_dark_colour_of_another_hue_gets_the_rule_and_two_bright_hues_do_not(paint):
    from rockrotate.measure import _prepare
    from rockrotate.segment import fit_samples, lookup_table

    for colors, dark in ((("#e8d9b0", "#2e2e2e"), True), (("#d03a2f", "#2f5fd0"), False)):
        image = paint(seed=3, pattern="mixed", colors=colors, length_px=600,
                      height_px=160).image
        model = fit_samples([_prepare(image, roi=None, scale=1.0).sample], seed=0)
        assert model.shade_floor is not None           # two distinct hues
        assert (model.dark_floor is not None) == dark
        lut, _ = lookup_table(model)
        assert bool(np.any(lut > 2)) == dark            # flagged bins only with a dark colour



def _mixture_sample(rows, n=4000):
    """Means, diagonal covariances, normalised weights of ``rows`` (weight, mean, sd) and
    ``n`` points drawn from that mixture (seeded)."""
    weights = np.array([r[0] for r in rows])
    means = np.array([r[1] for r in rows], dtype=float)
    covs = np.array([np.diag(np.square(r[2])) for r in rows], dtype=float)
    rng = np.random.default_rng(0)
    pick = rng.choice(len(weights), size=n, p=weights / weights.sum())
    sd = np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    x = means[pick] + rng.standard_normal((n, 3)) * sd[pick]
    return means, covs, weights / weights.sum(), x

def test_black_and_white_stay_two_colours_when_white_splits_over_two_clusters():
    # The mixture fitted to a twin.render black-and-white photograph (small black beads at
    # the bottom, packing seed 1001): void (0), voids and the dim layer behind, faintly
    # tinted (1), black lit faces (2), a broad grey of blends (3), and white split into its
    # shaded rims (4) and lit faces (5), 0.68 apart in brightness, over SHADE_RANGE: two
    # clusters, each lighter than SHADOW_WEIGHT of black's. Weighed one by one, white read as
    # black's highlight and the image as one colour (fraction_a 1.0, I_s off by 0.37); and
    # the heavier dim component (1) made black's core, so the layer behind read black.
    from rockrotate.segment import _label_components

    s = (0.045, 0.045)
    rows = [(0.159, (0.0, 0.0, -5.992), (*s, 0.251)),
            (0.337, (0.047, -0.080, -4.400), (0.082, 0.082, 0.184)),
            (0.249, (0.0, 0.0, -3.862), (*s, 0.274)),
            (0.034, (0.0, 0.0, -2.888), (*s, 0.730)),
            (0.083, (0.0, 0.0, -1.067), (*s, 0.431)),
            (0.138, (0.0, 0.0, -0.389), (*s, 0.197))]
    means, covs, weights, x = _mixture_sample(rows)
    classes, _, _, _, _, dark, _ = _label_components(means, covs, weights, None, x)
    assert classes[4] == classes[5] != 0 and classes[2] not in (0, classes[5])
    # black's brightness is its lit face's (2), not the as heavy dim component's (1); the
    # layer behind (0) is black's at most below its dark floor (neither in the table)
    assert dark is not None and dark[0] == classes[2] and dark[2] == pytest.approx(-3.862,
                                                                                   abs=0.02)
    assert classes[0] in (0, classes[2]) and dark[1] > means[0, 2] + 1.0


RIM = 160     # a white bead's shaded rim, and a highlight on a black bead as bright


def _lut_faces():
    """:func:`_lut` with the lit range flagged a lit face (``FACE_FLAG``) and the range
    around ``RIM`` flagged white's dim shading (``GLINT_FLAG``), as ``segment`` flags them."""
    lut = _lut()
    lut[lut == 1] = FACE_FLAG | 1
    lo, hi = (_bin(GLINT) + _bin(RIM)) // 2, (_bin(RIM) + _bin(WHITE)) // 2
    lut[:, :, lo:hi] = GLINT_FLAG | 2
    return lut


def test_a_lit_face_counts_inside_its_bead_and_a_glint_on_it_is_the_dark_colour():
    # a black bead (rim, lit face, a highlight as bright as a white bead's rim), a patch of
    # the lit face's brightness in the gap between two white beads (the layer behind seen
    # between light beads, or their blurred rims), with a dim ring round it, and a white bead
    # with a shaded rim
    img = np.full((60, 200, 3), VOID, np.uint8)
    _disc(img, 30, 30, 9, DIM)
    _disc(img, 29, 29, 6.5, LIT)
    _disc(img, 28, 28, 1.5, RIM)
    _disc(img, 30, 93, 9, WHITE)
    _disc(img, 30, 117, 9, WHITE)
    _disc(img, 30, 105, 3, DIM)
    _disc(img, 30, 105, 2, LIT)
    _disc(img, 30, 165, 10, RIM)
    _disc(img, 30, 165, 7, WHITE)
    w_core = _bin(LIT) << FIX_BITS
    labels, counts = _classify(classify_tube, img, _lut_faces(), (1, w_core, 5))
    yy, xx = np.mgrid[0:60, 0:200]

    def disc(cy, cx, r):
        return (yy - cy) ** 2 + (xx - cx) ** 2 < r * r

    assert np.all(labels[disc(30, 30, 9)] == 1)            # rim, lit face and its glint
    gap = disc(30, 105, 3)
    assert np.all(labels[gap] == 0)                        # no bead of its own around it
    assert np.all(labels[disc(30, 165, 10)] == 2)          # a white bead's rim stays white
    assert np.all(labels[(disc(30, 93, 9) | disc(30, 117, 9)) & ~gap] == 2)
    _, fast = _classify(classify_tube, img, _lut_faces(), (1, w_core, 5), write_labels=False)
    assert fast[:, 0].sum() == np.sum(labels == 1) and fast[:, 1].sum() == np.sum(labels == 2)
    plain, _ = _classify(classify_tube.py_func, img, _lut_faces(), (1, w_core, 5))
    np.testing.assert_array_equal(plain, labels)
    # without the rule: lit faces are the dark colour, glints the light one
    off, _ = _classify(classify_tube, img, _lut_faces(), (0, 0, 5))
    assert np.all(off[disc(30, 105, 2)] == 1) and np.all(off[disc(28, 28, 1.5)] == 2)


def test_a_same_hue_dark_colours_bins_below_its_floor_are_neither():
    # black (label 2) over the whole brightness axis, as one broad component holding black
    # and the voids gives it in a compressed photograph: below its dark floor -5.0 the bins
    # are neither, between floor and lit face disc-flagged, brighter lit-face-flagged; a
    # dark colour of another hue (no light_w) keeps the disc rule down to the bottom
    from rockrotate.segment import LIT_ABOVE_CORE, _flag_dim_dark

    axes = np.array([U_LO, N_U / (U_HI - U_LO), W_LO, N_W / (W_HI - W_LO)])
    centres = W_LO + (np.arange(N_W) + 0.5) / axes[3]
    lut = np.full((N_U, N_U, N_W), 2, dtype=np.uint8)
    _flag_dim_dark(lut, axes, 2, -4.0, -0.5, -5.0)
    below, dim = centres < -5.0, (centres >= -5.0) & (centres < -4.0 + LIT_ABOVE_CORE)
    assert below.any() and dim.any()
    assert np.all(lut[:, :, below] == 0)
    assert np.all(lut[:, :, dim] == 2 | DISC_FLAG)
    assert np.all(lut[:, :, ~below & ~dim] == 2 | FACE_FLAG)
    other = np.full((N_U, N_U, N_W), 2, dtype=np.uint8)
    _flag_dim_dark(other, axes, 2, -4.0, None, -5.0)
    assert np.all(other[:, :, below] == 2 | DISC_FLAG)


def test_black_and_white_rendered_white_rims_are_white_and_black_has_no_deep_floor():
    # The mixture fitted to twin.render's black-and-white photograph ("left" pattern, fit
    # seed 0): a floor (0), the flat void (1), black as one broad component holding its lit
    # faces, its rims and the dim layer of white beads behind (2), white's shaded rims (3,
    # 1.26 below its core, nearer white's core than black's:
    # white, cut at the light floor halfway between the cores), its mid shading (4) and lit faces
    # (5). White's rims were neither (a quarter of the gap: -0.009 in I_s), and black's
    # minimum-error floor (-5.43) took the layer behind beside black beads for their rims.
    from rockrotate.segment import EPS, SHADE_RANGE, _label_components, _srgb_to_linear

    s = (0.045, 0.045)
    rows = [(0.116, (0.0, 0.0, -6.036), (*s, 0.133)),
            (0.227, (0.072, -0.122, -4.279), (*s, 0.045)),
            (0.375, (0.0, 0.0, -4.115), (*s, 0.529)),
            (0.046, (0.0, 0.0, -1.591), (*s, 0.553)),
            (0.096, (0.0, 0.0, -0.825), (*s, 0.321)),
            (0.140, (0.0, 0.0, -0.336), (*s, 0.172))]
    means, covs, weights, x = _mixture_sample(rows)
    classes, _, _, _, _, dark, _ = _label_components(means, covs, weights, None, x)
    assert classes[3] == classes[4] == classes[5] != 0
    assert classes[2] not in (0, classes[5]) and classes[1] == 0
    assert dark is not None and dark[0] == classes[2] and classes[0] in (0, classes[2])
    # the floor: no deeper than black's shading range below its brightness, so above the
    # layer behind's darker half (sRGB 20 and less: white at 12 %, shaded), below black's
    # rim lit by the ambient light alone (46 x 0.5 = sRGB 23)
    def w(srgb):
        return float(np.log(_srgb_to_linear(srgb / 255.0) + EPS))

    assert dark[1] >= dark[2] - SHADE_RANGE - 1e-9 and dark[1] > means[0, 2] + 1.0
    assert w(20) < dark[1] < w(23)
