"""Numba kernels of the colour-model fit (rockrotate.gmm): each against its plain-Python
version, a NumPy statement of what it computes (to the bit where it keeps NumPy's arithmetic
order) or a known answer."""
import math

import numpy as np
import pytest

from rockrotate import gmm

REG = np.full(3, 2e-3)


def _two_clouds(rng, n=3000):
    """Points of a known two-component mixture in 3-D (weights 0.3 / 0.7)."""
    means = np.array([[1.0, 0.5, -2.0], [-0.5, -1.0, -0.5]])
    sd = np.array([[0.2, 0.1, 0.3], [0.1, 0.2, 0.15]])
    pick = (rng.random(n) < 0.7).astype(int)
    return means[pick] + rng.standard_normal((n, 3)) * sd[pick], means, sd


def _start(x):
    means = np.array([x.min(axis=0) * 0.5, x.max(axis=0) * 0.5])
    covs = np.array([np.eye(3) * 0.5, np.eye(3) * 0.5])
    return means, covs, np.array([0.5, 0.5])


def test_em_recovers_a_known_mixture(rng):
    # 3000 points: sampling error of a mean ~ sd / sqrt(n_k) <= 0.01, of a weight ~ 0.01
    x, means, sd = _two_clouds(rng)
    m, c, w = _start(x)
    its = gmm.gmm_em(x, np.ones(len(x)), m, c, w, REG, 200, 1e-9)
    assert 0 < its <= 200
    order = np.argsort(w)
    np.testing.assert_allclose(w[order], [0.3, 0.7], atol=0.03)
    np.testing.assert_allclose(m[order], means, atol=0.03)
    np.testing.assert_allclose(np.sqrt(np.diagonal(c[order], axis1=1, axis2=2)),
                               np.sqrt(sd ** 2 + REG), rtol=0.1)


def test_em_on_binned_points_is_em_on_the_points_with_multiplicities(rng):
    x, _, _ = _two_clouds(rng, 500)
    doubled = np.r_[x, x]
    a = _start(x)
    b = tuple(v.copy() for v in a)
    gmm.gmm_em(x, np.full(len(x), 2.0), *a, REG, 15, 0.0)
    gmm.gmm_em(doubled, np.ones(len(doubled)), *b, REG, 15, 0.0)
    for u, v in zip(a, b):
        np.testing.assert_allclose(u, v, rtol=1e-9, atol=1e-12)


def test_kernels_equal_their_python_versions(rng):
    x, _, _ = _two_clouds(rng, 200)
    counts = rng.integers(1, 4, len(x)).astype(float)
    jit, py = _start(x), _start(x)
    assert gmm.gmm_em(x, counts, *jit, REG, 5, 0.0) == gmm.gmm_em.py_func(x, counts, *py, REG,
                                                                             5, 0.0) == 5
    for u, v in zip(jit, py):
        np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-14)
    m, c, w = jit
    prec = np.linalg.inv(c)
    norms = np.log(w) - 0.5 * (np.linalg.slogdet(c)[1] + 3 * math.log(2 * math.pi))
    r1, r2 = np.empty((len(x), 2)), np.empty((len(x), 2))
    assert gmm.gmm_log_resp(x, m, prec, norms, r1) == pytest.approx(
        gmm.gmm_log_resp.py_func(x, m, prec, norms, r2), rel=1e-12)
    np.testing.assert_allclose(r1, r2, atol=1e-12)
    np.testing.assert_allclose(np.exp(r1).sum(axis=1), 1.0, rtol=1e-12)
    u = rng.random(3)
    outs = [(np.empty((3, 3)), np.empty((3, 3, 3)), np.empty(3)) for _ in range(2)]
    gmm.kmeans_init(x, counts, u, REG, 10, *outs[0])
    gmm.kmeans_init.py_func(x, counts, u, REG, 10, *outs[1])
    for a, b in zip(*outs):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    assert outs[0][2].sum() == pytest.approx(1.0)


def _em_point_by_point(x, counts, means, covs, weights, reg, n_iter):
    """EM one point at a time (each point's scores, responsibilities and sums in turn): the
    reference of gmm_em's component-major loops."""
    k_count = means.shape[0]
    resp, prec, norms = np.empty(k_count), np.empty((k_count, 3, 3)), np.empty(k_count)
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    for _ in range(n_iter):
        gmm._normalise(covs, weights, prec, norms)
        stats = np.zeros((k_count, 10))
        count_total = 0.0
        for i in range(x.shape[0]):
            top = gmm._component_scores(x, i, means, prec, norms, resp)
            acc = 0.0
            for k in range(k_count):
                e = resp[k] - top
                resp[k] = math.exp(e) if e > gmm._NEGLIGIBLE else 0.0
                acc += resp[k]
            count_total += counts[i]
            scale = counts[i] / acc
            for k in range(k_count):
                if resp[k] != 0.0:
                    r = resp[k] * scale
                    stats[k, 0] += r
                    for a in range(3):
                        stats[k, 1 + a] += r * x[i, a]
                    for p in range(6):
                        stats[k, 4 + p] += r * x[i, pairs[p][0]] * x[i, pairs[p][1]]
        total = 0.0
        for k in range(k_count):
            nk = stats[k, 0] + 1e-9
            for a in range(3):
                means[k, a] = stats[k, 1 + a] / nk
            for p in range(6):
                a, b = pairs[p]
                covs[k, a, b] = stats[k, 4 + p] / nk - means[k, a] * means[k, b]
                covs[k, b, a] = covs[k, a, b]
            for a in range(3):
                covs[k, a, a] += reg[a]
            weights[k] = max(nk / count_total, 1e-4)
            total += weights[k]
        for k in range(k_count):
            weights[k] /= total


def test_em_by_components_is_em_point_by_point_to_the_bit(rng):
    # gmm_em scores all points per component (a loop that vectorises), then sums per
    # component in point order: the same operations as one point at a time
    from numba import njit

    reference = njit(_em_point_by_point)
    x, _, _ = _two_clouds(rng, 300)
    x = np.r_[x, x[:40] + 5.0]                  # a far cloud: responsibilities dropped
    counts = rng.integers(1, 5, len(x)).astype(float)
    start = (np.array([[1.0, 0.5, -2.0], [-0.5, -1.0, -0.5], [5.0, 5.0, 5.0]]),
             np.stack([np.eye(3) * 0.3] * 3), np.full(3, 1 / 3))
    got = tuple(v.copy() for v in start)
    want = tuple(v.copy() for v in start)
    assert gmm.gmm_em(x, counts, *got, REG, 7, 0.0) == 7
    reference(x, counts, *want, REG, 7)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_kmeans_draws_follow_numpys_choice_rule(rng):
    # segment's start must stay the k-means++ of numpy's Generator.choice (reproducible
    # models across the Python -> Numba move): the first index whose cumulative share > u
    p = rng.random(50)
    for u in rng.random(20):
        expected = int(np.searchsorted(np.cumsum(p) / np.cumsum(p)[-1], u, side="right"))
        assert gmm._draw(p, u) == expected


def test_binning_keeps_every_point_and_each_cells_mean(rng):
    x = rng.normal(0.0, 1.0, (5000, 3))
    size = np.array([0.25, 0.25, 0.15])
    means, counts = np.empty_like(x), np.empty(len(x))
    m = gmm.bin_points(x, size, 1 << 22, means, counts)
    assert counts[:m].sum() == len(x)
    cells, inverse = np.unique(np.floor(x / size).astype(np.int64), axis=0, return_inverse=True)
    assert m == len(cells)
    inverse = inverse.ravel()
    ref = np.stack([np.bincount(inverse, weights=x[:, d]) for d in range(3)], axis=1)
    np.testing.assert_allclose(means[:m], ref / np.bincount(inverse)[:, None], rtol=1e-12)
    np.testing.assert_array_equal(counts[:m], np.bincount(inverse))      # same (sorted) order
    assert gmm.bin_points(x * 1e3, size, 1 << 22, means, counts) == -1    # too wide a span


def test_field_fit_recovers_a_known_illumination_field(rng):
    # Two bead colours at w = -2 and -0.5 (sd 0.03) under a field f = 0.3 p - 0.2 q^2 (the
    # constant held at 0) at 4000 random points: a coefficient's standard error is about
    # 0.03 / sqrt(4000) / 0.075 (the spread of p^2 over [-1/2, 1/2]) = 0.006; 0.02 is 3 of it.
    n = 4000
    pq = rng.random((n, 2)) - 0.5
    terms = [(d, e) for d in range(3) for e in range(3) if d + e <= 2]
    design = np.stack([pq[:, 0] ** d * pq[:, 1] ** e for d, e in terms], axis=1)
    truth = np.zeros(len(terms))
    truth[terms.index((1, 0))] = 0.3
    truth[terms.index((0, 2))] = -0.2
    lit = np.where(rng.random(n) < 0.5, -2.0, -0.5)
    feat = np.c_[rng.normal(0, 0.05, (n, 2)), lit + rng.normal(0, 0.03, n) + design @ truth]
    means = np.array([[0.0, 0.0, -2.0], [0.0, 0.0, -0.5]])
    covs = np.array([np.diag([0.0025, 0.0025, 0.03 ** 2])] * 2)
    weights = np.array([0.5, 0.5])
    coef = np.zeros(len(terms))
    assert gmm.field_fit(feat, design, means, covs, weights, coef, 1, 3, 2, 1.5) == 0
    np.testing.assert_allclose(coef, truth, atol=0.02)
    again = np.zeros(len(terms))
    gmm.field_fit.py_func(feat, design, means, covs, weights, again, 1, 3, 2, 1.5)
    np.testing.assert_allclose(again, coef, rtol=1e-10, atol=1e-12)
    # a singular system (every sample on one column) is reported, not solved
    flat = design.copy()
    flat[:, 1:] = flat[:1, 1:]
    assert gmm.field_fit(feat, flat, means, covs, weights, np.zeros(len(terms)), 0, 1, 1,
                         1.5) == -1


def _neither_case():
    """A LUT slab of bead labels and a model: red A (0), blue B (1), a broad dark void (2),
    a component left out of the rule (3, class -1) and glare (4, bright, pale red)."""
    means = np.array([[1.9, 1.4, -2.8], [-0.9, -1.9, -2.6], [0.0, 0.0, -4.3], [1.8, 1.3, -5.5],
                      [1.0, 0.7, -1.6]])
    sd = np.array([[0.09, 0.09, 0.4], [0.08, 0.08, 0.36], [0.4, 0.4, 0.3], [0.2, 0.2, 0.4],
                   [0.5, 0.5, 0.4]])
    covs = np.array([np.diag(s ** 2) for s in sd])
    weights = np.array([0.3, 0.25, 0.3, 0.1, 0.05])
    logdet = np.linalg.slogdet(2 * math.pi * covs)[1]
    logdet_u = np.linalg.slogdet(2 * math.pi * covs[:, :2, :2])[1]
    args = (means, np.linalg.inv(covs), np.log(weights) - 0.5 * logdet,
            np.linalg.inv(covs[:, :2, :2]).copy(), np.log(weights) - 0.5 * logdet_u,
            np.array([1, 2, 0, -1, 0]))
    # bins of 0.25 in u over [-2.5, 2.5), 0.25 in w over [-6, -1)
    axes = np.array([-2.5, 4.0, -6.0, 4.0])
    # every bin a bead colour: the nearer one in chromaticity (as the two-hue rule)
    centre = -2.5 + (np.arange(20) + 0.5) / 4.0
    uu = np.stack(np.meshgrid(centre, centre, indexing="ij"), axis=-1)
    near_a = (np.square(uu - means[0, :2]).sum(-1) <= np.square(uu - means[1, :2]).sum(-1))
    lut = np.repeat(np.where(near_a, 1, 2)[:, :, None], 20, axis=2).astype(np.uint8)
    lin = np.exp([[-0.5, -3.5, -3.9], [-3.9, -2.5, -0.7]])     # lit red and blue
    pooled = np.linalg.inv(0.5 * (covs[0, :2, :2] + covs[1, :2, :2]))
    return lut, args, axes, lin, pooled, means[:2, 2].copy()


def test_lut_neither_equals_its_python_version_and_spares_the_beads():
    lut, args, axes, lin, pooled, core_w = _neither_case()
    w_log = np.log([1 / 1.8, 1 / 1.8])
    fast, slow = lut.copy(), lut.copy()
    n_fast = gmm.lut_neither(fast, *args, axes, w_log, lin, pooled, core_w)
    n_slow = gmm.lut_neither.py_func(slow, *args, axes, w_log, lin, pooled, core_w)
    np.testing.assert_array_equal(fast, slow)
    assert n_fast == n_slow == np.count_nonzero(fast != lut) > 0
    assert np.all(fast[fast != lut] == 0)

    def at(u1, u2, w):
        return fast[int((u1 + 2.5) * 4), int((u2 + 2.5) * 4), int((w + 6.0) * 4)]

    # the void's own bins are neither; the beads' lit faces and rims keep their colours,
    # and so does the left-out component's bin (the floor's business, not this rule's)
    assert at(0.05, 0.05, -4.3) == 0 and at(-0.2, 0.2, -4.0) == 0
    assert at(1.9, 1.4, -2.8) == 1 and at(1.9, 1.4, -3.9) == 1
    assert at(-0.9, -1.9, -2.6) == 2 and at(-0.9, -1.9, -3.6) == 2
    assert at(1.8, 1.3, -5.5) == lut[int(4.3 * 4), int(3.8 * 4), int(0.5 * 4)]
    # an edge pixel half red, half blue: far from both colours and explained better by the
    # void, yet a blend of the two beads, so a bead colour; its mirror image about the
    # void's chromaticity is no blend and is neither
    blend = np.log(0.5 * (lin[0] + lin[1]))
    u = ((blend[0] - blend[1]) / math.sqrt(2), (blend[0] + blend[1] - 2 * blend[2]) / math.sqrt(6))
    assert at(u[0], u[1], -4.3) != 0 and at(-u[0], -u[1], -4.3) == 0
    # red with as much white light (a highlight), brighter than red's core: red, though the
    # glare explains it better; no highlight below the core, nor off that blend
    pale = np.log(0.5 * (lin[0] + lin[0].max()))
    u = ((pale[0] - pale[1]) / math.sqrt(2), (pale[0] + pale[1] - 2 * pale[2]) / math.sqrt(6))
    assert at(u[0], u[1], -1.6) == 1
    assert at(u[0], u[1], -3.0) == 0 and at(0.2, 1.2, -1.6) == 0


# ---------------------------------------------------------------------------------------------
# Kernels that replace NumPy steps promise NumPy's arithmetic order, so each is checked to the
# bit against a NumPy statement of what it computes (and its plain-Python version with it).

def _compiled_and_plain(kernel):
    return kernel, kernel.py_func


def _quad_2(d, p):
    """``d' p d`` of rows ``d`` (..., 2) under a symmetric ``p`` (2, 2), as written."""
    return (p[0, 0] * d[..., 0] ** 2 + 2.0 * p[0, 1] * d[..., 0] * d[..., 1]
            + p[1, 1] * d[..., 1] ** 2)


def test_nearer_first_is_the_smaller_quadratic_form_to_the_bit(rng):
    a = rng.normal(size=(2, 2))
    precision = a @ a.T + 0.1 * np.eye(2)                  # correlated: not Euclidean
    centres = rng.normal(size=(2, 2))
    x = rng.normal(size=(2000, 3))                         # the third column is not looked at
    want = _quad_2(x[:, None, :2] - centres, precision)
    want = want[:, 0] <= want[:, 1]
    for kernel in _compiled_and_plain(gmm.nearer_first):
        out = np.empty(len(x), dtype=np.bool_)
        kernel(x, centres, precision, out)
        np.testing.assert_array_equal(out, want)
    assert 0 < want.sum() < len(x)
    # ties go to the first: points on the bisector of two centres (exactly equal forms),
    # and every point when the centres coincide; no points, no work
    bisector = np.c_[np.zeros(5), rng.normal(size=5), rng.normal(size=5)]
    for c in (np.array([[-1.0, 0.5], [1.0, 0.5]]), np.array([[0.3, 0.2], [0.3, 0.2]])):
        out = np.zeros(5, dtype=np.bool_)
        gmm.nearer_first(bisector, c, np.eye(2), out)
        assert out.all()
    gmm.nearer_first(np.empty((0, 3)), centres, precision, np.empty(0, dtype=np.bool_))


def test_histogram_is_bincount_of_the_floor_bins_to_the_bit(rng):
    lo, step, n_bins = -1.0, 0.25, 12                      # every edge exact in binary
    values = np.r_[rng.uniform(-2.0, 3.0, 3000),
                   lo + step * np.arange(-2, n_bins + 3),  # on every edge, and beyond
                   np.nextafter(lo, -np.inf), np.nan, np.inf, -np.inf]
    weights = rng.random(values.size)
    j = np.floor((values - lo) / step)
    inside = (j >= 0) & (j < n_bins)                       # NaN lies in no bin
    bins = j[inside].astype(np.int64)
    for w in (None, weights):
        want = np.bincount(bins, None if w is None else w[inside], minlength=n_bins)
        # a second call adds to what is there: the sums of the values twice over
        twice = np.bincount(np.r_[bins, bins], None if w is None else np.r_[w[inside], w[inside]],
                            minlength=n_bins)
        for kernel in _compiled_and_plain(gmm.histogram):
            out = np.zeros(n_bins)
            kernel(values, w, lo, step, out)
            np.testing.assert_array_equal(out, want)
            kernel(values, w, lo, step, out)
            np.testing.assert_array_equal(out, twice)

    def one(v):
        out = np.zeros(n_bins)
        gmm.histogram(np.array([v]), None, lo, step, out)
        return np.flatnonzero(out).tolist()

    # bins are [lo + j step, lo + (j + 1) step): a value on an edge is in the bin above it;
    # one a hair below lo is in none (floor, not truncation towards 0), nor is the top edge
    assert one(lo + 3 * step) == [3] and one(lo + 3 * step - 1e-12) == [2]
    assert one(lo) == [0] and one(np.nextafter(lo, -np.inf)) == []
    assert one(lo + n_bins * step) == [] and one(lo + n_bins * step - 1e-12) == [11]
    out = np.ones(n_bins)
    gmm.histogram(np.empty(0), None, lo, step, out)
    np.testing.assert_array_equal(out, 1.0)


def _kittler_numpy(h, hc, hcc, step):
    """Each split's side variances (plus ``step^2 / 12``) and shares, where both sides hold
    >= 5 % of the total (else 1), by NumPy's cumulative sums."""
    total = h.sum()
    p1 = np.cumsum(h)[:-1]
    s1 = np.cumsum(hc)[:-1]
    q1 = np.cumsum(hcc)[:-1]
    p2, s2, q2 = total - p1, hc.sum() - s1, hcc.sum() - q1
    ok = (p1 >= 0.05 * total) & (p2 >= 0.05 * total)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.stack([np.maximum(q1 / p1 - (s1 / p1) ** 2, 0) + step * step / 12,
                          np.maximum(q2 / p2 - (s2 / p2) ** 2, 0) + step * step / 12,
                          p1 / total, p2 / total])
    terms[:, ~ok] = 1.0
    return terms, ok


def _histograms(rng):
    """Histograms with empty bins, fractional weights, splits exactly at 5 %, none ok, one
    and two bins."""
    return [rng.poisson(rng.uniform(0, 30, 60)).astype(float),
            rng.random(80) * (rng.random(80) < 0.6),
            np.array([5.0, 90.0, 5.0]), np.array([4.0, 92.0, 4.0]), np.array([0, 0, 9.0, 0]),
            np.array([7.0]), np.array([3.0, 7.0])]


def test_kittler_terms_are_numpys_cumulative_sums_to_the_bit(rng):
    step = 0.02
    for h in _histograms(rng):
        c = -2.0 + step * (np.arange(h.size) + 0.5)
        hc = h * c
        hcc = hc * c
        want, want_ok = _kittler_numpy(h, hc, hcc, step)
        for kernel in _compiled_and_plain(gmm.kittler_terms):
            terms = np.full((4, h.size - 1), np.nan)
            ok = np.zeros(h.size - 1, dtype=np.bool_)
            assert kernel(h, hc, hcc, h.sum(), hc.sum(), hcc.sum(), step, terms, ok) \
                == want_ok.any()
            np.testing.assert_array_equal(ok, want_ok)
            np.testing.assert_array_equal(terms, want)
    # (the kernel's ok being NumPy's) the 5 % bound is inclusive: both splits of (5, 90, 5)
    # are ok, neither of (4, 92, 4)
    blank = np.zeros(3)
    assert _kittler_numpy(np.array([5.0, 90.0, 5.0]), blank, blank, step)[1].all()
    assert not _kittler_numpy(np.array([4.0, 92.0, 4.0]), blank, blank, step)[1].any()


def _kittler_pick_numpy(terms, ok):
    v1, v2, f1, f2 = terms
    crit = f1 * np.log(v1) / 2 + f2 * np.log(v2) / 2 - f1 * np.log(f1) - f2 * np.log(f2)
    return int(np.argmin(np.where(ok, crit, np.inf))) if ok.any() else -1


def test_kittler_pick_is_the_first_least_criterion_of_the_ok_splits(rng):
    step = 0.02
    cases = []
    for h in _histograms(rng):
        c = -2.0 + step * (np.arange(h.size) + 0.5)
        cases.append(_kittler_numpy(h, h * c, h * c * c, step))
    # ties: splits 1 and 4 equal and least of the ok ones (the first wins); split 0 less but
    # not ok
    terms = rng.uniform(0.2, 0.8, (4, 6))
    terms[:, 4] = terms[:, 1] = [1e-4, 1e-4, 0.5, 0.5]
    terms[:, 0] = [1e-6, 1e-6, 0.5, 0.5]
    cases.append((terms, np.array([False, True, True, True, True, True])))
    cases.append((terms[:, :1], np.array([True])))
    for terms, ok in cases:
        for kernel in _compiled_and_plain(gmm.kittler_pick):
            assert kernel(terms, np.log(terms), ok) == _kittler_pick_numpy(terms, ok)
    assert _kittler_pick_numpy(*cases[-2]) == 1 and _kittler_pick_numpy(*cases[3]) == -1


def _lowest_bin_numpy(values, edges, lo, hi):
    centres = 0.5 * (edges[1:] + edges[:-1])
    window = np.flatnonzero((centres >= lo) & (centres <= hi))
    if window.size == 0:
        return -1
    return int(window[::-1][np.argmin(values[window][::-1])])     # the last of equals


def test_lowest_bin_is_the_last_least_bin_of_the_window(rng):
    edges = -5.0 + 0.25 * np.arange(41)                   # centres -4.875, -4.625, ... exact
    values = rng.integers(0, 4, 40).astype(float)          # many ties
    windows = [(-4.0, 2.0), (-4.125, -3.125),              # bounds on centres: inclusive
               (-4.1, -3.9), (1.0, -1.0),                  # no centre inside: -1
               (-np.inf, np.inf), (4.875, 9.0)]            # all bins; the last alone
    for kernel in _compiled_and_plain(gmm.lowest_bin):
        for lo, hi in windows:
            assert kernel(values, edges, lo, hi) == _lowest_bin_numpy(values, edges, lo, hi)
        assert kernel(values[:1], edges[:2], -9.0, 9.0) == 0
        assert kernel(values[:0], edges[:1], -9.0, 9.0) == -1
    assert gmm.lowest_bin(np.zeros(40), edges, -4.125, -3.125) == 7   # ties: the brightest
    assert gmm.lowest_bin(values, edges, -4.1, -3.9) == -1


def test_pair_sums_add_in_point_order_to_the_bit(rng):
    # out[p] = sum_i w_i (a_i b_i) from 0 in point order: NumPy's cumsum adds in that order
    # (np.sum adds pairwise, which rounds differently)
    rows = rng.normal(size=(5, 301))
    w = rng.random(301)
    for n, n_out in [(301, k) for k in range(10)] + [(1, 5), (0, 6)]:   # blocks of 4, rest
        first = rng.integers(0, 5, n_out)
        second = rng.integers(0, 5, n_out)
        want = [np.cumsum(np.r_[0.0, w[:n] * (rows[a, :n] * rows[b, :n])])[-1]
                for a, b in zip(first, second)]
        for kernel in _compiled_and_plain(gmm._pair_sums):
            out = np.full(n_out, np.nan)
            kernel(np.ascontiguousarray(rows[:, :n]), w[:n], first, second, out)
            np.testing.assert_array_equal(out, want)


def test_nearest_centre_labels_are_numpys_argmin_to_the_bit(rng):
    x = rng.normal(size=(500, 3))
    centres = rng.normal(size=(6, 3))
    centres[5] = centres[2]                                # a duplicate: never its label
    # points on the bisector of two centres: an exact tie, the first wins
    tied = np.c_[np.zeros(8), rng.normal(size=(8, 2))]
    pair = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    for x, centres in ((x, centres), (tied, pair), (x, centres[:1]), (x[:0], centres)):
        d = x[:, None, :] - centres
        dist = (d[..., 0] ** 2 + d[..., 1] ** 2) + d[..., 2] ** 2
        xt = np.ascontiguousarray(x.T)
        for kernel in _compiled_and_plain(gmm._sq_distances):
            for j in range(len(centres)):
                out = np.full(len(x), np.nan)
                kernel(xt, centres[j], out)
                np.testing.assert_array_equal(out, dist[:, j])
        want = np.argmin(dist, axis=1) if len(x) else np.empty(0, dtype=np.int64)
        for kernel in _compiled_and_plain(gmm._label_nearest):
            label = np.full(len(x), -1, dtype=np.int64)
            kernel(xt, centres, label, np.empty(len(x)))
            np.testing.assert_array_equal(label, want)
        assert 5 not in want and (centres is not pair or not want.any())


def test_binning_whatever_the_layout_matches_bincount_to_the_bit(rng):
    # half the points on cell edges (multiples of the size): each in the cell above the edge
    size = np.array([0.25, 0.5, 0.125])
    x = np.r_[rng.integers(-8, 8, (300, 3)) * size, rng.uniform(-2.0, 2.0, (300, 3))]
    cells, inverse = np.unique(np.floor(x / size), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse)
    mean = np.stack([np.bincount(inverse, x[:, d]) for d in range(3)], axis=1) / count[:, None]
    span = int(np.prod(cells.max(axis=0) - cells.min(axis=0) + 1))
    for layout in (x, np.asfortranarray(x), np.repeat(x, 2, axis=1)[:, ::2]):
        means, counts = np.empty((len(x), 3)), np.empty(len(x))
        assert gmm.bin_points(layout, size, span, means, counts) == len(cells)
        np.testing.assert_array_equal(counts[:len(cells)], count)     # cells in sorted order
        np.testing.assert_array_equal(means[:len(cells)], mean)
        assert gmm.bin_points(layout, size, span - 1, means, counts) == -1
    one = np.empty((1, 3)), np.empty(1)
    assert gmm.bin_points(np.array([[(1e9 - 1) * 0.25, 0.0, 0.0]]), size, 8, *one) == 1
    assert gmm.bin_points(np.array([[1e9 * 0.25, 0.0, 0.0]]), size, 8, *one) == -1
    assert gmm.bin_points(np.empty((0, 3)), size, 8, *one) == -1


def test_log_responsibilities_are_the_normalised_log_densities(rng):
    x, _, _ = _two_clouds(rng, 400)
    x = np.r_[x, [[40.0, -40.0, 40.0]]]            # far from all: every density underflows
    means = np.array([[1.0, 0.5, -2.0], [-0.5, -1.0, -0.5], [-0.5, -1.0, -0.5]])  # 1, 2 tie
    a = rng.normal(size=(3, 3, 3)) * 0.2
    covs = a @ a.transpose(0, 2, 1) + 0.05 * np.eye(3)
    covs[2] = covs[1]
    weights = np.array([0.5, 0.25, 0.25])
    prec = np.linalg.inv(covs)
    norms = np.log(weights) - 0.5 * (np.linalg.slogdet(covs)[1] + 3 * math.log(2 * math.pi))
    d = x[:, None, :] - means
    scores = norms - 0.5 * np.einsum("nka,kab,nkb->nk", d, prec, d)
    top = scores.max(axis=1, keepdims=True)
    ll = top[:, 0] + np.log(np.exp(scores - top).sum(axis=1))
    for kernel in _compiled_and_plain(gmm.gmm_log_resp):
        log_r = np.empty((len(x), 3))
        mean_ll = kernel(x, means, prec, norms, log_r)
        # the kernel writes the quadratic form out term by term, einsum sums in its own
        # order: the scores agree to a few ulps of their size (up to 1e5 for the far point),
        # and so does all that follows from them; 1e-13 of it is ~500 ulps
        scale = 1e-13 * (1.0 + np.abs(scores).max(axis=1, keepdims=True))
        assert np.all(np.abs(log_r - (scores - ll[:, None])) <= scale)
        assert mean_ll == pytest.approx(ll.mean(), rel=1e-13)
        np.testing.assert_array_equal(log_r[:, 1], log_r[:, 2])        # equal components
        np.testing.assert_allclose(np.exp(log_r).sum(axis=1), 1.0, rtol=1e-14)


def _kmeans_numpy(x, counts, uniforms, reg, n_lloyd):
    """k-means++ draws by numpy's choice rule, weighted Lloyd steps, final clusters'
    covariances (0.05 I for <= 3 points) and weights; sums in point order (bincount)."""
    k = len(uniforms)

    def draw(p, u):
        share = np.cumsum(p) / np.cumsum(p)[-1]
        return min(int(np.searchsorted(share, u, side="right")), len(p) - 1)

    def sq(c):
        d = x - c
        return (d[..., 0] ** 2 + d[..., 1] ** 2) + d[..., 2] ** 2

    centres = np.empty((k, 3))
    centres[0] = x[draw(counts, uniforms[0])]
    d2 = sq(centres[0])
    for j in range(1, k):
        prob = d2 * counts
        centres[j] = x[draw(prob if prob.any() else counts, uniforms[j])]
        d2 = np.minimum(d2, sq(centres[j]))
    for step in range(n_lloyd + 1):
        label = np.argmin(sq(centres[:, None, :]).T, axis=1)
        if step == n_lloyd:
            break
        mass = np.bincount(label, counts, minlength=k)
        sums = np.stack([np.bincount(label, counts * x[:, a], minlength=k) for a in range(3)], 1)
        moved = mass > 0
        centres[moved] = sums[moved] / mass[moved, None]
    mass = np.bincount(label, counts, minlength=k)
    d = x - centres[label]
    covs = np.array([[np.bincount(label, counts * d[:, a] * d[:, b], minlength=k)
                      for b in range(3)] for a in range(3)]).transpose(2, 0, 1)
    big = mass > 3
    covs[big] = covs[big] / mass[big, None, None] + np.diag(reg)
    covs[~big] = 0.05 * np.eye(3)
    weights = np.maximum(mass, 1e-3)
    return centres, covs, weights / np.cumsum(weights)[-1]


def test_kmeans_start_is_its_numpy_statement_to_the_bit(rng):
    x, _, _ = _two_clouds(rng, 300)
    cases = [(np.r_[x, [[9.0, 9.0, 9.0]]], 4),      # a lone far point: a cluster of 1
             (x, 3),
             (np.ones((20, 3)), 3)]                  # all alike: no distance to draw by
    for points, k in cases:
        counts = rng.integers(1, 5, len(points)).astype(float)
        uniforms = rng.random(k)
        want = _kmeans_numpy(points, counts, uniforms, REG, 10)
        for kernel in _compiled_and_plain(gmm.kmeans_init):
            got = np.empty((k, 3)), np.empty((k, 3, 3)), np.empty(k)
            assert kernel(points, counts, uniforms, REG, 10, *got) == 0
            for a, b in zip(got, want):
                np.testing.assert_array_equal(a, b)
    # all points alike: every one in the first cluster (no spread but reg), two empty ones
    total = counts.sum()
    np.testing.assert_array_equal(want[2], np.array([total, 1e-3, 1e-3]) / (total + 1e-3 + 1e-3))
    np.testing.assert_array_equal(want[1][0], np.diag(REG))
