"""Numba kernels of the colour-model fit (rockrotate.gmm): each against its plain-Python
version and against a known answer."""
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
