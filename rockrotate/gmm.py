"""Numba kernels of the colour-model fit (:mod:`rockrotate.segment`): a weighted Gaussian
mixture by EM, its k-means++ start, binning of the sample, the illumination field, the shade
floors' histograms and thresholds, and the look-up table's "neither" rule
(:func:`lut_neither`).

Kernels take plain arrays, return status codes or counts, never raise, and keep ``.py_func``
as the plain-Python version for tests. Every per-point loop over mixture densities goes
through :func:`_component_scores` (one point's log densities under every component) or its
all-points form :func:`_all_scores` (the same arithmetic, vectorised over the points). Kernels
that replace NumPy steps keep NumPy's arithmetic order (sums in element order, products as
written), so the fit's results stay the same to the bit; the transcendental functions stay
where they were (libm in the kernels, NumPy's in :mod:`rockrotate.segment`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import JIT

__all__ = ["gmm_log_resp", "gmm_em", "kmeans_init", "bin_points", "field_fit", "lut_neither",
           "nearer_first", "histogram", "kittler_terms", "kittler_pick", "lowest_bin"]

_LOG_2PI = math.log(2.0 * math.pi)


@njit(**JIT)
def _component_scores(x, i, means, precisions, log_norms, out):
    """``out[k] = log_norms[k] - 0.5 (x_i - mu_k)' P_k (x_i - mu_k)`` for every component;
    returns the largest."""
    d = x.shape[1]
    top = -1e300
    for k in range(means.shape[0]):
        pr = precisions[k]
        if d == 3:   # the colour features: the quadratic form written out
            d0 = x[i, 0] - means[k, 0]
            d1 = x[i, 1] - means[k, 1]
            d2 = x[i, 2] - means[k, 2]
            m = (pr[0, 0] * d0 * d0 + pr[1, 1] * d1 * d1 + pr[2, 2] * d2 * d2
                 + 2.0 * (pr[0, 1] * d0 * d1 + pr[0, 2] * d0 * d2 + pr[1, 2] * d1 * d2))
        else:
            m = 0.0
            for a in range(d):
                da = x[i, a] - means[k, a]
                acc = 0.0
                for b in range(d):
                    acc += pr[a, b] * (x[i, b] - means[k, b])
                m += da * acc
        s = log_norms[k] - 0.5 * m
        out[k] = s
        if s > top:
            top = s
    return top


@njit(**JIT)
def _normalise(covs, weights, precisions, log_norms):
    """Precisions and ``log weight - 0.5 log det(2 pi cov)`` of every component; returns 0,
    or -1 if a covariance is not positive definite."""
    d = covs.shape[1]
    for k in range(covs.shape[0]):
        sign, logdet = np.linalg.slogdet(covs[k])
        if sign <= 0.0:
            return -1
        precisions[k] = np.linalg.inv(covs[k])
        log_norms[k] = math.log(weights[k]) - 0.5 * (logdet + d * _LOG_2PI)
    return 0


@njit(**JIT)
def _exp_rel(e):
    """``exp(e)`` of a score relative to the point's largest: 1 for the largest itself
    (``e == 0``) without the call, which is most of the fit's time."""
    return 1.0 if e == 0.0 else math.exp(e)


@njit(**JIT)
def gmm_log_resp(x, means, precisions, log_norms, log_r):
    """Log responsibilities of a Gaussian mixture, in place; returns the mean log-likelihood.

    x : (N, D) float64 points; means : (K, D); precisions : (K, D, D);
    log_norms : (K,) ``log weight - 0.5 log det(2 pi cov)``; log_r : (N, K) output.
    """
    n = x.shape[0]
    k_count = means.shape[0]
    total = 0.0
    for i in range(n):
        top = _component_scores(x, i, means, precisions, log_norms, log_r[i])
        acc = 0.0
        for k in range(k_count):
            acc += _exp_rel(log_r[i, k] - top)
        ll = top + math.log(acc)
        for k in range(k_count):
            log_r[i, k] -= ll
        total += ll
    return total / max(n, 1)


_NEGLIGIBLE = -36.0   # log of a responsibility share below which it is dropped (2e-16)


@njit(**JIT)
def _all_scores(xt, means, precisions, log_norms, scores):
    """:func:`_component_scores` of every point, component by component (a loop over the
    points that vectorises): ``scores[k, i]`` of the points ``xt[:, i]`` (3, N), the same
    arithmetic to the bit."""
    n = xt.shape[1]
    x0 = xt[0]
    x1 = xt[1]
    x2 = xt[2]
    for k in range(means.shape[0]):
        pr = precisions[k]
        p00 = pr[0, 0]
        p11 = pr[1, 1]
        p22 = pr[2, 2]
        p01 = pr[0, 1]
        p02 = pr[0, 2]
        p12 = pr[1, 2]
        mu0 = means[k, 0]
        mu1 = means[k, 1]
        mu2 = means[k, 2]
        norm = log_norms[k]
        row = scores[k]
        for i in range(n):
            d0 = x0[i] - mu0
            d1 = x1[i] - mu1
            d2 = x2[i] - mu2
            m = (p00 * d0 * d0 + p11 * d1 * d1 + p22 * d2 * d2
                 + 2.0 * (p01 * d0 * d1 + p02 * d0 * d2 + p12 * d1 * d2))
            row[i] = norm - 0.5 * m


@njit(**JIT)
def gmm_em(x, counts, means, covs, weights, reg, n_iter, tol):
    """Weighted EM for a Gaussian mixture in 3-D, in place on ``means``, ``covs``, ``weights``.

    x : (N, 3) points with multiplicities counts : (N,); reg : (3,) added to each
    covariance diagonal. Responsibilities below 2e-16 of a point's largest are dropped.
    Stops when the mean log-likelihood changes by less than ``tol``. Returns the number of
    iterations run, or -1 if a covariance lost positive definiteness.

    Each iteration: all scores (:func:`_all_scores`), each point's responsibilities times
    its count over their sum (in place), then each component's sums over the points in
    point order.
    """
    n = x.shape[0]
    k_count = means.shape[0]
    precisions = np.empty((k_count, 3, 3))
    log_norms = np.empty(k_count)
    xt = np.ascontiguousarray(x.T)
    resp = np.empty((k_count, n))
    prev = -1e300
    it = 0
    for it in range(1, n_iter + 1):
        if _normalise(covs, weights, precisions, log_norms) < 0:
            return -1
        _all_scores(xt, means, precisions, log_norms, resp)
        total = 0.0
        count_total = 0.0
        judged = it < n_iter   # the last iteration's likelihood decides nothing
        for i in range(n):
            top = -1e300
            for k in range(k_count):
                if resp[k, i] > top:
                    top = resp[k, i]
            acc = 0.0
            for k in range(k_count):
                e = resp[k, i] - top
                e = _exp_rel(e) if e > _NEGLIGIBLE else 0.0
                resp[k, i] = e
                acc += e
            c = counts[i]
            if judged:
                total += (top + math.log(acc)) * c
            count_total += c
            scale = c / acc
            for k in range(k_count):
                if resp[k, i] != 0.0:
                    resp[k, i] *= scale
        wsum = 0.0
        for k in range(k_count):
            # sum r, sum r x (3), sum r x x' (upper triangle, 6)
            s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = 0.0
            r_k = resp[k]
            for i in range(n):
                r = r_k[i]
                if r == 0.0:
                    continue
                x0 = x[i, 0]
                x1 = x[i, 1]
                x2 = x[i, 2]
                s0 += r
                s1 += r * x0
                s2 += r * x1
                s3 += r * x2
                s4 += r * x0 * x0
                s5 += r * x0 * x1
                s6 += r * x0 * x2
                s7 += r * x1 * x1
                s8 += r * x1 * x2
                s9 += r * x2 * x2
            nk = s0 + 1e-9
            m0 = s1 / nk
            m1 = s2 / nk
            m2 = s3 / nk
            means[k, 0] = m0
            means[k, 1] = m1
            means[k, 2] = m2
            covs[k, 0, 0] = s4 / nk - m0 * m0 + reg[0]
            covs[k, 0, 1] = covs[k, 1, 0] = s5 / nk - m0 * m1
            covs[k, 0, 2] = covs[k, 2, 0] = s6 / nk - m0 * m2
            covs[k, 1, 1] = s7 / nk - m1 * m1 + reg[1]
            covs[k, 1, 2] = covs[k, 2, 1] = s8 / nk - m1 * m2
            covs[k, 2, 2] = s9 / nk - m2 * m2 + reg[2]
            weights[k] = max(nk / count_total, 1e-4)
            wsum += weights[k]
        for k in range(k_count):
            weights[k] /= wsum
        mean_ll = total / count_total
        if abs(mean_ll - prev) < tol:
            break
        prev = mean_ll
    return it


@njit(**JIT)
def _sq_distances(xt, centre, out):
    """``out[i] = (t0^2 + t1^2) + t2^2``, ``t = xt[:, i] - centre``: squared distances of
    the points ``xt`` (3, N) to ``centre`` (3,)."""
    for i in range(xt.shape[1]):
        t0 = xt[0, i] - centre[0]
        t1 = xt[1, i] - centre[1]
        t2 = xt[2, i] - centre[2]
        out[i] = t0 * t0 + t1 * t1 + t2 * t2


@njit(**JIT)
def _label_nearest(xt, centres, label, best):
    """``label[i]``: the first of the ``centres`` (K, 3) nearest to point ``xt[:, i]`` (3, N)
    in squared distance (``(t0^2 + t1^2) + t2^2``), centre by centre (a loop over the points
    that vectorises); ``best`` (N,) is scratch."""
    x0 = xt[0]
    x1 = xt[1]
    x2 = xt[2]
    label[:] = 0
    best[:] = 1e300
    for j in range(centres.shape[0]):
        c0 = centres[j, 0]
        c1 = centres[j, 1]
        c2 = centres[j, 2]
        for i in range(xt.shape[1]):
            t0 = x0[i] - c0
            t1 = x1[i] - c1
            t2 = x2[i] - c2
            dd = t0 * t0 + t1 * t1 + t2 * t2
            nearer = dd < best[i]
            best[i] = dd if nearer else best[i]
            label[i] = j if nearer else label[i]


@njit(**JIT)
def _draw(prob, u):
    """Index drawn from unnormalised probabilities ``prob`` with the uniform number ``u``
    (``numpy.random.Generator.choice``'s rule: the first index whose cumulative share
    exceeds ``u``)."""
    total = 0.0
    for i in range(prob.shape[0]):
        total += prob[i]
    acc = 0.0
    for i in range(prob.shape[0]):
        acc += prob[i]
        if acc / total > u:
            return i
    return prob.shape[0] - 1


@njit(**JIT)
def kmeans_init(x, counts, uniforms, reg, n_lloyd, centres, covs, weights):
    """k-means++ start of a mixture of ``K = uniforms.size`` components on points ``x``
    (N, 3), in place.

    Centres drawn with probability ``counts`` (first) and ``counts * squared distance to the
    nearest centre`` (the rest), using the uniform numbers ``uniforms`` (K,); then
    ``n_lloyd`` weighted Lloyd steps; covariances (plus ``reg`` on the diagonal) and weights
    of the final clusters (a cluster of <= 3 points: ``0.05 I``). Returns 0.
    """
    n, d = x.shape
    k_count = uniforms.shape[0]
    xt = np.ascontiguousarray(x.T)
    prob = counts.copy()
    centres[0] = x[_draw(prob, uniforms[0])]
    d2 = np.empty(n)
    _sq_distances(xt, centres[0], d2)
    t = np.empty(n)
    for j in range(1, k_count):
        total = 0.0
        for i in range(n):
            prob[i] = d2[i] * counts[i]
            total += prob[i]
        centres[j] = x[_draw(prob if total > 0 else counts, uniforms[j])]
        _sq_distances(xt, centres[j], t)
        for i in range(n):
            d2[i] = min(d2[i], t[i])
    label = np.empty(n, dtype=np.int64)
    mass = np.empty(k_count)
    sums = np.empty((k_count, d))
    best = np.empty(n)
    for step in range(n_lloyd + 1):
        _label_nearest(xt, centres, label, best)
        if step == n_lloyd:
            break
        mass[:] = 0.0
        sums[:] = 0.0
        for i in range(n):
            mass[label[i]] += counts[i]
            for a in range(d):
                sums[label[i], a] += counts[i] * x[i, a]
        for j in range(k_count):
            if mass[j] > 0:
                for a in range(d):
                    centres[j, a] = sums[j, a] / mass[j]
    mass[:] = 0.0
    covs[:] = 0.0
    for i in range(n):
        j = label[i]
        mass[j] += counts[i]
        for a in range(d):
            for b in range(d):
                covs[j, a, b] += counts[i] * (x[i, a] - centres[j, a]) * (x[i, b] - centres[j, b])
    total = 0.0
    for j in range(k_count):
        if mass[j] > 3:
            for a in range(d):
                for b in range(d):
                    covs[j, a, b] /= mass[j]
                covs[j, a, a] += reg[a]
        else:
            covs[j] = 0.0
            for a in range(d):
                covs[j, a, a] = 0.05
        weights[j] = max(mass[j], 1e-3)
        total += weights[j]
    for j in range(k_count):
        weights[j] /= total
    return 0


@njit(**JIT)
def bin_points(x, size, max_cells, means, counts):
    """Collapse points ``x`` (N, 3) onto a grid of cells of ``size`` (3,): per occupied cell
    the mean of its points into ``means`` (N, 3) and their number into ``counts`` (N,), cells
    in lexicographic order of their grid index. Returns the number of cells, or -1 when the
    points span more than ``max_cells`` grid cells or lie 1e9 cells or more from the origin
    (the caller bins another way)."""
    n = x.shape[0]
    if n == 0:
        return -1
    # grid indices floor(x / size), in loops over the flat coordinates that vectorise
    flat = np.ascontiguousarray(x).reshape(-1)
    q = np.empty(3 * n)
    for i in range(n):
        q[3 * i] = np.floor(flat[3 * i] / size[0])
        q[3 * i + 1] = np.floor(flat[3 * i + 1] / size[1])
        q[3 * i + 2] = np.floor(flat[3 * i + 2] / size[2])
    near = True
    for j in range(3 * n):
        near &= abs(q[j]) < 1e9
    if not near:
        return -1
    idx = np.empty(3 * n, dtype=np.int32)
    for j in range(3 * n):
        idx[j] = np.int32(q[j])
    lo0 = hi0 = idx[0]
    lo1 = hi1 = idx[1]
    lo2 = hi2 = idx[2]
    for i in range(n):
        lo0 = min(lo0, idx[3 * i])
        hi0 = max(hi0, idx[3 * i])
        lo1 = min(lo1, idx[3 * i + 1])
        hi1 = max(hi1, idx[3 * i + 1])
        lo2 = min(lo2, idx[3 * i + 2])
        hi2 = max(hi2, idx[3 * i + 2])
    span1 = np.int64(hi1 - lo1) + 1
    span2 = np.int64(hi2 - lo2) + 1
    n_cells = (np.int64(hi0 - lo0) + 1) * span1 * span2
    if n_cells > max_cells:
        return -1
    cell_of = np.full(n_cells, -1, dtype=np.int32)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        key[i] = (((idx[3 * i] - lo0) * span1 + (idx[3 * i + 1] - lo1)) * span2
                  + (idx[3 * i + 2] - lo2))
        cell_of[key[i]] = 0
    m = 0
    for c in range(n_cells):    # cells numbered in key order
        if cell_of[c] == 0:
            cell_of[c] = m
            counts[m] = 0.0
            means[m, 0] = 0.0
            means[m, 1] = 0.0
            means[m, 2] = 0.0
            m += 1
    for i in range(n):
        c = cell_of[key[i]]
        counts[c] += 1.0
        means[c, 0] += x[i, 0]
        means[c, 1] += x[i, 1]
        means[c, 2] += x[i, 2]
    for c in range(m):
        means[c, 0] /= counts[c]
        means[c, 1] /= counts[c]
        means[c, 2] /= counts[c]
    return m


@njit(**JIT)
def _solve_spd(a, b, out):
    """Solve ``a out = b`` for a symmetric positive definite (T, T) ``a`` by Cholesky, in
    place on ``a``; returns 0, or -1 if ``a`` is not (numerically) positive definite."""
    t = a.shape[0]
    for j in range(t):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 1e-12 * max(abs(a[0, 0]), 1e-300):
            return -1
        a[j, j] = math.sqrt(s)
        for i in range(j + 1, t):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / a[j, j]
    for i in range(t):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * out[k]
        out[i] = s / a[i, i]
    for i in range(t - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, t):
            s -= a[k, i] * out[k]
        out[i] = s / a[i, i]
    return 0


@njit(**JIT)
def _pair_sums(rows, w, first, second, out):
    """``out[p] = sum_i w[i] (rows[first[p], i] rows[second[p], i])``, each summed in point
    order from 0; four sums at a time (independent chains the processor overlaps)."""
    n = w.shape[0]
    n_out = out.shape[0]
    p = 0
    while p < n_out:
        if p + 4 <= n_out:
            a0, b0 = rows[first[p]], rows[second[p]]
            a1, b1 = rows[first[p + 1]], rows[second[p + 1]]
            a2, b2 = rows[first[p + 2]], rows[second[p + 2]]
            a3, b3 = rows[first[p + 3]], rows[second[p + 3]]
            s0 = s1 = s2 = s3 = 0.0
            for i in range(n):
                w_i = w[i]
                s0 += w_i * (a0[i] * b0[i])
                s1 += w_i * (a1[i] * b1[i])
                s2 += w_i * (a2[i] * b2[i])
                s3 += w_i * (a3[i] * b3[i])
            out[p] = s0
            out[p + 1] = s1
            out[p + 2] = s2
            out[p + 3] = s3
            p += 4
        else:
            a0, b0 = rows[first[p]], rows[second[p]]
            s0 = 0.0
            for i in range(n):
                s0 += w[i] * (a0[i] * b0[i])
            out[p] = s0
            p += 1


@njit(**JIT)
def field_fit(feat, design, means, covs, weights, coef, first_term, rounds, huber_steps,
              huber_k):
    """Illumination field of one image under a mixture, in place on ``coef`` (T,).

    Each round computes the samples' responsibilities under the current field, then each
    sample's target (its ``w`` minus its components' mean brightness, weighted by
    responsibility over variance) and fits the design terms ``first_term:`` to it by
    weighted least squares with ``huber_steps`` Huber reweightings at ``huber_k`` standard
    deviations (terms before ``first_term`` stay 0: the first image's field has no
    constant). feat : (N, 3); design : (N, T). Returns 0, or -1 if a covariance or the
    normal equations are singular (``coef`` then holds the last good field).

    Sums over the samples run in sample order; the loops go term by term over the samples
    (the design transposed), which vectorises.
    """
    n = feat.shape[0]
    k_count = means.shape[0]
    t_count = design.shape[1]
    precisions = np.empty((k_count, 3, 3))
    log_norms = np.empty(k_count)
    if _normalise(covs, weights, precisions, log_norms) < 0:
        return -1
    inv_var = np.empty(k_count)
    for k in range(k_count):
        inv_var[k] = 1.0 / covs[k, 2, 2]
    terms = np.empty((t_count + 1, n))   # the design's terms, one row each, and a row of 1
    for i in range(n):
        for t in range(t_count):
            terms[t, i] = design[i, t]
        terms[t_count, i] = 1.0
    xs = np.empty((3, n))                # corrected features, one row per feature
    for i in range(n):
        xs[0, i] = feat[i, 0]
        xs[1, i] = feat[i, 1]
    scores = np.empty((k_count, n))
    weight = np.empty(n)
    root_weight = np.empty(n)
    target = np.empty(n)
    wr = np.empty(n)
    wt = np.empty(n)
    acc = np.empty(n)
    m = t_count - first_term
    # the normal matrix's lower triangle (pairs of fitted terms), then the right-hand side
    # (each fitted term times the row of 1: d * 1 == d exactly)
    n_pairs = m * (m + 1) // 2
    first = np.empty(n_pairs, dtype=np.int64)
    second = np.empty(n_pairs, dtype=np.int64)
    p = 0
    for a in range(m):
        for b in range(a + 1):
            first[p] = first_term + a
            second[p] = first_term + b
            p += 1
    rhs_first = np.arange(first_term, t_count)
    rhs_second = np.full(m, t_count)
    packed = np.empty(n_pairs)
    normal = np.empty((m, m))
    rhs = np.empty(m)
    sol = np.empty(m)
    for _ in range(rounds):
        acc[:] = 0.0
        for t in range(t_count):
            c = coef[t]
            row = terms[t]
            for i in range(n):
                acc[i] += row[i] * c
        for i in range(n):
            xs[2, i] = feat[i, 2] - acc[i]
        _all_scores(xs, means, precisions, log_norms, scores)
        for i in range(n):
            top = -1e300
            for k in range(k_count):
                if scores[k, i] > top:
                    top = scores[k, i]
            total = 0.0
            wi = 0.0
            mi = 0.0
            for k in range(k_count):
                e = scores[k, i] - top
                if e > _NEGLIGIBLE:
                    e = _exp_rel(e)
                    total += e
                    wi += e * inv_var[k]
                    mi += e * means[k, 2] * inv_var[k]
            weight[i] = wi / total
            target[i] = feat[i, 2] - mi / wi
            wr[i] = weight[i]
            root_weight[i] = math.sqrt(weight[i])
        for _ in range(huber_steps):
            _pair_sums(terms, wr, first, second, packed)
            for i in range(n):
                wt[i] = wr[i] * target[i]
            _pair_sums(terms, wt, rhs_first, rhs_second, rhs)
            p = 0
            for a in range(m):
                for b in range(a + 1):
                    normal[a, b] = packed[p]
                    normal[b, a] = packed[p]
                    p += 1
            if _solve_spd(normal, rhs, sol) < 0:
                return -1
            acc[:] = 0.0
            for a in range(m):
                c = sol[a]
                row = terms[first_term + a]
                for i in range(n):
                    acc[i] += row[i] * c
            for i in range(n):
                z = abs(target[i] - acc[i]) * root_weight[i]
                wr[i] = weight[i] if z <= huber_k else weight[i] * huber_k / max(z, 1e-12)
        for t in range(first_term):
            coef[t] = 0.0
        for a in range(m):
            coef[first_term + a] = sol[a]
    return 0



@njit(**JIT)
def nearer_first(x, centres, precision, out):
    """``out[i]``: point i's chromaticity ``x[i, :2]`` is at least as near the first of the
    ``centres`` (2, 2) as the second, by the squared distance under ``precision`` (2, 2)
    (``p00 d0^2 + 2 p01 d0 d1 + p11 d1^2``, in that order). out : (N,) bool."""
    p00 = precision[0, 0]
    p01 = 2.0 * precision[0, 1]
    p11 = precision[1, 1]
    for i in range(x.shape[0]):
        a0 = x[i, 0] - centres[0, 0]
        a1 = x[i, 1] - centres[0, 1]
        b0 = x[i, 0] - centres[1, 0]
        b1 = x[i, 1] - centres[1, 1]
        out[i] = (p00 * (a0 * a0) + p01 * a0 * a1 + p11 * (a1 * a1)
                  <= p00 * (b0 * b0) + p01 * b0 * b1 + p11 * (b1 * b1))


@njit(**JIT)
def histogram(values, weights, lo, step, out):
    """Add ``weights[i]`` (``weights`` None: 1) to bin ``floor((values[i] - lo) / step)`` of
    ``out`` (B,) where that lies in [0, B), in point order (``numpy.bincount``'s sums)."""
    n_bins = out.shape[0]
    for i in range(values.shape[0]):
        j = np.floor((values[i] - lo) / step)
        if j >= 0 and j < n_bins:
            if weights is None:
                out[int(j)] += 1.0
            else:
                out[int(j)] += weights[i]


@njit(**JIT)
def kittler_terms(h, hc, hcc, total, total_c, total_cc, step, terms, ok):
    """Terms of the Kittler-Illingworth criterion at each split ``j`` (after bin ``j``) of a
    histogram ``h`` (B,) of bin centres ``c``: ``hc = h c``, ``hcc = hc c``, their totals
    (NumPy's sums). Into ``terms`` (4, B - 1): each side's variance (plus ``step^2 / 12``)
    and share of ``total``, where both sides hold >= 5 % of it (``ok``), else 1. Sides by
    running sums in bin order (``numpy.cumsum``), the arithmetic in NumPy's order. Returns
    True if any split is ok."""
    quantum = step * step / 12
    any_ok = False
    p1 = h[0]
    s1 = hc[0]
    q1 = hcc[0]
    for j in range(h.shape[0] - 1):
        if j > 0:
            p1 += h[j]
            s1 += hc[j]
            q1 += hcc[j]
        p2 = total - p1
        s2 = total_c - s1
        q2 = total_cc - q1
        ok[j] = p1 >= 0.05 * total and p2 >= 0.05 * total
        if ok[j]:
            any_ok = True
            m1 = s1 / p1
            m2 = s2 / p2
            terms[0, j] = max(q1 / p1 - m1 * m1, 0.0) + quantum
            terms[1, j] = max(q2 / p2 - m2 * m2, 0.0) + quantum
            terms[2, j] = p1 / total
            terms[3, j] = p2 / total
        else:
            terms[:, j] = 1.0
    return any_ok


@njit(**JIT)
def kittler_pick(terms, logs, ok):
    """The first ok split of least ``f1 ln(v1) / 2 + f2 ln(v2) / 2 - f1 ln f1 - f2 ln f2``
    (``terms`` = v1, v2, f1, f2 from :func:`kittler_terms`, ``logs`` their logarithms)."""
    best = math.inf
    pick = -1
    for j in range(ok.shape[0]):
        if ok[j]:
            f1 = terms[2, j]
            f2 = terms[3, j]
            crit = f1 * logs[0, j] / 2 + f2 * logs[1, j] / 2 - f1 * logs[2, j] - f2 * logs[3, j]
            if crit < best or pick < 0:
                best = crit
                pick = j
    return pick


@njit(**JIT)
def lowest_bin(values, edges, lo, hi):
    """The bin of least ``values`` (B,) whose centre (between ``edges`` (B + 1,)) lies in
    [lo, hi], the last of equals; -1 if none does."""
    best = math.inf
    pick = -1
    for j in range(values.shape[0] - 1, -1, -1):
        centre = 0.5 * (edges[j + 1] + edges[j])
        if lo <= centre <= hi and (values[j] < best or pick < 0):
            best = values[j]
            pick = j
    return pick


@njit(**JIT)
def _chroma_quad(precisions_u, means, k, x0, x1):
    """``(u - mu_k)' P_k (u - mu_k)`` of chromaticity ``u = (x0, x1)`` under component k."""
    d0 = x0 - means[k, 0]
    d1 = x1 - means[k, 1]
    pr = precisions_u[k]
    return pr[0, 0] * d0 * d0 + pr[1, 1] * d1 * d1 + 2.0 * pr[0, 1] * d0 * d1


_BLEND_STEPS = 16   # proportions of a blend of the two bead colours tried [-]


@njit(**JIT)
def _blend_curve(blend_lin, n_steps, out):
    """Chromaticities ``out`` (n_steps - 1, 2) of lit pixels blending the two linear colours
    ``blend_lin`` (2, 3) in proportions 1/n_steps ... (n_steps - 1)/n_steps (the features'
    offset, negligible against a lit colour, left out)."""
    for t in range(1, n_steps):
        f = t / n_steps
        l0 = math.log(f * blend_lin[0, 0] + (1.0 - f) * blend_lin[1, 0])
        l1 = math.log(f * blend_lin[0, 1] + (1.0 - f) * blend_lin[1, 1])
        l2 = math.log(f * blend_lin[0, 2] + (1.0 - f) * blend_lin[1, 2])
        out[t - 1, 0] = (l0 - l1) / math.sqrt(2.0)
        out[t - 1, 1] = (l0 + l1 - 2.0 * l2) / math.sqrt(6.0)


@njit(**JIT)
def _on_blend(x0, x1, curve, precision, reach):
    """True if chromaticity ``(x0, x1)`` lies within Mahalanobis ``reach`` (``precision``)
    of a point of ``curve`` (M, 2)."""
    for t in range(curve.shape[0]):
        e0 = x0 - curve[t, 0]
        e1 = x1 - curve[t, 1]
        if (precision[0, 0] * e0 * e0 + precision[1, 1] * e1 * e1
                + 2.0 * precision[0, 1] * e0 * e1 <= reach * reach):
            return True
    return False


@njit(**JIT)
def lut_neither(lut, means, precisions, log_norms, precisions_u, log_norms_u, classes,
                lut_axes, w_log_density, blend_lin, blend_precision, core_w):
    """Set to 0 (neither) the bead bins of a LUT that the neither components explain better.

    A bin labelled colour L (1 or 2) becomes neither when the largest joint density of a
    neither component (class 0, full 3-d Gaussian) at the bin centre exceeds its joint
    density under L: the summed chromaticity marginal of L's components times a flat
    brightness density over L's shading (``exp(w_log_density[L - 1])``). A bin whose
    chromaticity is that of a blend of the two bead colours (within Mahalanobis 3 of a lit
    blend, :func:`_on_blend`) stays: an edge pixel between an A and a B bead; so does one
    brighter than a colour's core on the blend of that colour with white light (a specular
    highlight or glare on the bead).

    Parameters
    ----------
    lut : (nu, nu, nw) uint8
        Labels per bin of ``(u1, u2, w)``, changed in place.
    means : (K, 3), precisions : (K, 3, 3), log_norms : (K,) float64
        Components and ``log weight - 0.5 log det(2 pi cov)``.
    precisions_u : (K, 2, 2), log_norms_u : (K,) float64
        The same for the chromaticity marginal.
    classes : (K,) int64
        Label 0/1/2 of each component, or -1 for one left out of the rule.
    lut_axes : (4,) float64
        ``u_lo, u_scale, w_lo, w_scale``; bin centres are ``lo + (k + .5) / scale``.
    w_log_density : (2,) float64
        Log brightness density of a bead pixel of A and of B [-].
    blend_lin : (2, 3) float64
        Linear RGB of the two bead colours' cores (> 0).
    blend_precision : (2, 2) float64
        Chromaticity precision of a blend (the cores' pooled one).
    core_w : (2,) float64
        Log brightness of the two cores: highlights are brighter.

    Returns
    -------
    int
        Bins set to neither.
    """
    nu = lut.shape[0]
    nw = lut.shape[2]
    k_count = means.shape[0]
    u_lo, u_scale, w_lo, w_scale = lut_axes[0], lut_axes[1], lut_axes[2], lut_axes[3]
    changed = 0
    curve = np.empty((_BLEND_STEPS - 1, 2))
    _blend_curve(blend_lin, _BLEND_STEPS, curve)
    # the blends of each colour with white light (a highlight: the colour plus a grey)
    pair = np.empty((2, 3))
    lit = np.empty((2, _BLEND_STEPS - 1, 2))
    for j in range(2):
        top = max(blend_lin[j, 0], blend_lin[j, 1], blend_lin[j, 2])
        for ch in range(3):
            pair[0, ch] = blend_lin[j, ch]
            pair[1, ch] = top
        _blend_curve(pair, _BLEND_STEPS, lit[j])
    bead = np.empty(3)
    half = np.empty(3)
    score = np.empty(k_count)
    for a in range(nu):
        x0 = u_lo + (a + 0.5) / u_scale
        for b in range(nu):
            x1 = u_lo + (b + 0.5) / u_scale
            bead[1] = -1e300
            bead[2] = -1e300
            for k in range(k_count):
                score[k] = log_norms_u[k] - 0.5 * _chroma_quad(precisions_u, means, k, x0, x1)
                if classes[k] > 0:
                    bead[classes[k]] = max(bead[classes[k]], score[k])
            for label in (1, 2):
                if bead[label] > -1e299:
                    acc = 0.0
                    for k in range(k_count):
                        if classes[k] == label:
                            acc += math.exp(score[k] - bead[label])
                    bead[label] += math.log(acc) + w_log_density[label - 1]
            low = min(bead[1], bead[2])
            blend = -1   # unknown yet: only looked at where a neither component could win
            highlight = math.inf
            for k in range(k_count):
                if classes[k] != 0:
                    continue
                # at this chromaticity the component's log density is
                # peak - 0.5 P_ww (w - w_star)^2: it exceeds colour L's within half[L] of
                # w_star
                pr = precisions[k]
                d0 = x0 - means[k, 0]
                d1 = x1 - means[k, 1]
                w_star = means[k, 2] - (pr[2, 0] * d0 + pr[2, 1] * d1) / pr[2, 2]
                d2 = w_star - means[k, 2]
                m = (pr[0, 0] * d0 * d0 + pr[1, 1] * d1 * d1 + pr[2, 2] * d2 * d2
                     + 2.0 * (pr[0, 1] * d0 * d1 + pr[0, 2] * d0 * d2 + pr[1, 2] * d1 * d2))
                peak = log_norms[k] - 0.5 * m
                if peak <= low:
                    continue
                if blend < 0:
                    blend = 1 if _on_blend(x0, x1, curve, blend_precision, 3.0) else 0
                    highlight = math.inf
                    for j in range(2):
                        if _on_blend(x0, x1, lit[j], blend_precision, 3.0):
                            highlight = min(highlight, core_w[j])
                if blend == 1:
                    break
                half[0] = -1.0
                for label in (1, 2):
                    gap = peak - bead[label]
                    half[label] = math.sqrt(2.0 * gap / pr[2, 2]) if gap > 0.0 else -1.0
                reach = max(half[1], half[2])
                c_lo = max(int(math.floor((w_star - reach - w_lo) * w_scale)), 0)
                c_hi = min(int(math.floor((min(w_star + reach, highlight) - w_lo) * w_scale)),
                           nw - 1)
                for c in range(c_lo, c_hi + 1):
                    label = lut[a, b, c]
                    if label != 0 and abs(w_lo + (c + 0.5) / w_scale - w_star) < half[label]:
                        lut[a, b, c] = 0
                        changed += 1
    return changed
