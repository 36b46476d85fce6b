"""Numba kernels of rockrotate: classify tube-frame pixels with a colour look-up table and
count them per cell in one pass.

Kernels take plain arrays, never raise or allocate in their loops, and keep ``.py_func`` as
the plain-Python version for tests. JIT options are copied locally (rockrotate never imports
twin): ``nogil``, ``cache``, numpy error model, fastmath off.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

JIT = dict(nogil=True, cache=True, error_model="numpy")
JIT_PARALLEL = {**JIT, "parallel": True}


@njit(**JIT)
def _lut_label(tabs, lut, r, g, b, off1, off2, off3, shift, w_scale):
    """LUT label of raw channel values (r, g, b) under illumination shift ``shift``."""
    nu = lut.shape[0]
    nw = lut.shape[2]
    i1 = min(max(int(tabs[r, 0] - tabs[g, 0] + off1), 0), nu - 1)
    i2 = min(max(int(tabs[r, 1] + tabs[g, 1] - 2.0 * tabs[b, 1] + off2), 0), nu - 1)
    i3 = min(max(int(tabs[r, 2] + tabs[g, 2] + tabs[b, 2] + off3 - shift * w_scale), 0), nw - 1)
    return lut[i1, i2, i3]


@njit(**JIT)
def _label_at(rgb, row, col, tabs, lut, off1, off2, off3, shift, w_scale, sat):
    """LUT label of image pixel (row, col) under illumination shift ``shift``; 0 outside."""
    if row < 0 or row >= rgb.shape[0] or col < 0 or col >= rgb.shape[1]:
        return 0
    r = rgb[row, col, 0]
    g = rgb[row, col, 1]
    b = rgb[row, col, 2]
    if r >= sat or g >= sat or b >= sat:
        return 0
    return _lut_label(tabs, lut, r, g, b, off1, off2, off3, shift, w_scale)


@njit(nogil=True, cache=True, error_model="numpy", inline="never")
def _context_label(rgb, row, col, r, g, b, tabs, lut, off1, off2, off3, shift, w_scale, sat,
                   ctx_label, ctx_w, ctx_d):
    """Dark-bead highlight rule: ``ctx_label`` when the pixel is brighter than ``ctx_w`` and
    at least three of the four pixels ``ctx_d`` away are ``ctx_label``, else 0."""
    wv = (tabs[r, 3] + tabs[g, 3] + tabs[b, 3]) * (1.0 / 3.0) - shift
    if wv < ctx_w:
        return 0
    hits = 0
    for dr, dc in ((0, -ctx_d), (0, ctx_d), (-ctx_d, 0), (ctx_d, 0)):
        if _label_at(rgb, row + dr, col + dc, tabs, lut, off1, off2, off3, shift, w_scale,
                     sat) == ctx_label:
            hits += 1
    return ctx_label if hits >= 3 else 0


@njit(**JIT_PARALLEL)
def classify_tube(rgb, tabs, frame, poly, lut, offsets, sat, row_cell, col_cell,
                  row_counts, labels, write_labels, brightness, context):
    """Classify every tube-frame pixel and count labels per (tube row, cell column).

    Parameters
    ----------
    rgb : (H, W, 3) uint8 or uint16
        The photograph, RGB.
    tabs : (2**bits, 4) float64
        Per raw channel value ``v`` (one row, so a pixel reads three rows) with ``l = log(linear(v) + eps)``: ``l s_u / sqrt 2``,
        ``l s_u / sqrt 6``, ``l s_w / 3`` and ``l`` (s_u, s_w: LUT bins per unit of u, w).
    frame : (7,) float64
        ``origin_x, origin_y, along_x, along_y, across_x, across_y`` [px] and unused.
        Tube-frame pixel (i, j) samples image pixel ``floor(origin + (j + .5) along
        + (i + .5) across)``.
    poly : (4, 4) float64
        Illumination field ``f = sum coef[d, e] p**d q**e`` (log), with
        ``p = (j + .5) / n_cols - .5`` and ``q = (i + .5) / n_rows - .5``.
    lut : (nu, nu, nw) uint8
        Label per quantised ``(u1, u2, w - f)``.
    offsets : (3,) float64
        ``-u_lo s_u, -u_lo s_u, -w_lo s_w``: bin = int(scaled value + offset), clamped.
    sat : int
        Raw value at which a channel counts as clipped (label 0).
    row_cell : (n_rows,) int64, col_cell : (n_cols,) int64
        Cell row of each tube row, cell column of each tube column (``grid.cell_index``).
    row_counts : (n_rows, n_cell_cols, 2) int64, zeroed
        Output: pixels of A (``[..., 0]``) and B (``[..., 1]``) per tube row and cell column.
    labels : (n_rows, n_cols) uint8, or (1, 1) when ``write_labels`` is False
        Output label image of the tube frame.
    write_labels : bool
    brightness : (n_rows, n_cols) float32, or (1, 1)
        Output with the labels: illumination-corrected log brightness ``w - f``.
    context : (3,) float64
        ``[label, w_min, distance]``: a pixel the table calls neither but brighter than
        ``w_min`` becomes ``label`` when at least three of the four pixels ``distance`` px
        away (left, right, up, down) are ``label`` (a highlight on a dark bead is surrounded
        by the bead); label 0 disables this.

    Returns
    -------
    int
        Number of tube-frame pixels that fell outside the image (labelled 0).
    """
    n_rows = row_cell.shape[0]
    n_cols = col_cell.shape[0]
    h = rgb.shape[0]
    w = rgb.shape[1]
    ox, oy, ax, ay, cx, cy = frame[0], frame[1], frame[2], frame[3], frame[4], frame[5]
    w_scale = frame[6]
    off1, off2, off3 = offsets[0], offsets[1], offsets[2]
    inv_cols = 1.0 / n_cols
    ctx_label = int(context[0])
    ctx_w = context[1]
    ctx_d = int(context[2])
    outside = 0
    for i in prange(n_rows):
        q = (i + 0.5) / n_rows - 0.5
        c0 = poly[0, 0] + q * (poly[0, 1] + q * (poly[0, 2] + q * poly[0, 3]))
        c1 = poly[1, 0] + q * (poly[1, 1] + q * (poly[1, 2] + q * poly[1, 3]))
        c2 = poly[2, 0] + q * (poly[2, 1] + q * (poly[2, 2] + q * poly[2, 3]))
        c3 = poly[3, 0] + q * (poly[3, 1] + q * (poly[3, 2] + q * poly[3, 3]))
        bx = ox + (i + 0.5) * cx + 0.5 * ax
        by = oy + (i + 0.5) * cy + 0.5 * ay
        counts = row_counts[i]
        miss = 0
        y_last = by + (n_cols - 1) * ay
        x_last = bx + (n_cols - 1) * ax
        # the coordinates are monotonic in j: when both ends of the tube row fall on one image
        # row and inside the image, every pixel does (no per-pixel row or bounds work)
        if (not write_labels and by >= 0.0 and y_last >= 0.0 and bx >= 0.0 and x_last >= 0.0
                and int(by) == int(y_last) and int(by) < h and int(bx) < w
                and int(x_last) < w):
            row = int(by)
            n_a = 0
            n_b = 0
            cell = col_cell[0]
            for j in range(n_cols):
                if col_cell[j] != cell:
                    counts[cell, 0] += n_a
                    counts[cell, 1] += n_b
                    n_a = 0
                    n_b = 0
                    cell = col_cell[j]
                col = int(bx + j * ax)
                r = rgb[row, col, 0]
                g = rgb[row, col, 1]
                b = rgb[row, col, 2]
                if r < sat and g < sat and b < sat:
                    p = (j + 0.5) * inv_cols - 0.5
                    shift = c0 + p * (c1 + p * (c2 + p * c3))
                    label = _lut_label(tabs, lut, r, g, b, off1, off2, off3, shift, w_scale)
                    if label == 0 and ctx_label > 0:
                        label = _context_label(rgb, row, col, r, g, b, tabs, lut, off1, off2,
                                               off3, shift, w_scale, sat, ctx_label, ctx_w,
                                               ctx_d)
                    n_a += label == 1
                    n_b += label == 2
            counts[cell, 0] += n_a
            counts[cell, 1] += n_b
        else:
            for j in range(n_cols):
                # floor() of a non-negative coordinate is its truncation; negative is outside
                yf = by + j * ay
                xf = bx + j * ax
                label = 0
                if yf >= 0.0 and xf >= 0.0 and int(yf) < h and int(xf) < w:
                    row = int(yf)
                    col = int(xf)
                    r = rgb[row, col, 0]
                    g = rgb[row, col, 1]
                    b = rgb[row, col, 2]
                    p = (j + 0.5) * inv_cols - 0.5
                    shift = c0 + p * (c1 + p * (c2 + p * c3))
                    if r < sat and g < sat and b < sat:
                        label = _lut_label(tabs, lut, r, g, b, off1, off2, off3, shift, w_scale)
                        if label == 0 and ctx_label > 0:
                            label = _context_label(rgb, row, col, r, g, b, tabs, lut, off1,
                                                   off2, off3, shift, w_scale, sat, ctx_label,
                                                   ctx_w, ctx_d)
                    if write_labels:
                        brightness[i, j] = ((tabs[r, 3] + tabs[g, 3] + tabs[b, 3]) * (1.0 / 3.0)
                                            - shift)
                else:
                    miss += 1
                if label > 0:
                    counts[col_cell[j], label - 1] += 1
                if write_labels:
                    labels[i, j] = label
        outside += miss
    return outside


@njit(**JIT_PARALLEL)
def build_lut(means, precisions, log_norms, precisions_u, log_norms_u, classes, lut_axes, nu, nw,
              shade_floor, core_means, core_precision, bright, by_angle, dark, lut):
    """Fill ``lut`` (nu, nu, nw) with a label per bin of ``(u1, u2, w)``.

    When ``shade_floor[0]`` is finite (two distinct hues), the bin takes the colour, A or B,
    whose components' chromaticity marginal is the more probable at its (u1, u2), or 0 when
    its ``w`` lies below that colour's floor ``shade_floor[label]``. Otherwise (hues too
    alike) it takes the class (0, 1, 2) of largest posterior mass summed over its components.

    Parameters
    ----------
    means : (K, 3) float64
        Component means in (u1, u2, w).
    precisions : (K, 3, 3) float64
        Inverse covariances.
    log_norms : (K,) float64
        ``log(weight) - 0.5 log det(2 pi cov)`` per component.
    precisions_u, log_norms_u : (K, 2, 2), (K,) float64
        The same for the chromaticity marginal (u1, u2).
    classes : (K,) int64
        Label 0/1/2 of each component.
    lut_axes : (4,) float64
        ``u_lo, u_scale, w_lo, w_scale``; bin centres are ``lo + (k + .5) / scale``.
    shade_floor : (3,) float64
        ``[flag, floor_a, floor_b]``: flag finite selects the two-hue rule.
    core_means : (2, 2) float64, core_precision : (2, 2) float64, bright : float
        Two-hue rule: bins with ``w <= bright`` take the hue of the nearer core (A first) in
        the pooled metric; brighter bins (highlights) the more probable colour, or, when
        ``by_angle``, the core whose chromaticity direction from neutral is nearer (a
        highlight mixes a bead's colour with the light's, moving it towards neutral).
    dark : (3,) float64
        Same-hue rule: ``[label, floor, core_w]``; a bin the posterior calls neither but whose
        ``w`` lies between ``floor`` and ``core_w`` is the dark colour ``label`` (its shaded
        rim); label 0 disables this.
    lut : (nu, nu, nw) uint8
        Output.
    """
    k_count = means.shape[0]
    u_lo, u_scale, w_lo, w_scale = lut_axes[0], lut_axes[1], lut_axes[2], lut_axes[3]
    two_hues = math.isfinite(shade_floor[0])
    for a in prange(nu):
        x0 = u_lo + (a + 0.5) / u_scale
        mass = np.zeros(3)
        tmp = np.zeros(k_count)
        for b in range(nu):
            x1 = u_lo + (b + 0.5) / u_scale
            if two_hues:
                # the hue alone (A/B components' chromaticity marginal, or the nearer core)
                # picks the colour; the colour's floor then splits lit beads from shadow
                ma = 0.0
                mb = 0.0
                top = -1e300
                for k in range(k_count):
                    if classes[k] == 0:
                        continue
                    d0 = x0 - means[k, 0]
                    d1 = x1 - means[k, 1]
                    pu = precisions_u[k]
                    m = pu[0, 0] * d0 * d0 + pu[1, 1] * d1 * d1 + 2.0 * pu[0, 1] * d0 * d1
                    score = log_norms_u[k] - 0.5 * m
                    if score > top:
                        top = score
                for k in range(k_count):
                    if classes[k] == 0:
                        continue
                    d0 = x0 - means[k, 0]
                    d1 = x1 - means[k, 1]
                    pu = precisions_u[k]
                    m = pu[0, 0] * d0 * d0 + pu[1, 1] * d1 * d1 + 2.0 * pu[0, 1] * d0 * d1
                    if classes[k] == 1:
                        ma += math.exp(log_norms_u[k] - 0.5 * m - top)
                    else:
                        mb += math.exp(log_norms_u[k] - 0.5 * m - top)
                side_bright = 1 if ma >= mb else 2
                if by_angle:
                    na = math.hypot(core_means[0, 0], core_means[0, 1])
                    nb = math.hypot(core_means[1, 0], core_means[1, 1])
                    ca = (x0 * core_means[0, 0] + x1 * core_means[0, 1]) / na
                    cb = (x0 * core_means[1, 0] + x1 * core_means[1, 1]) / nb
                    side_bright = 1 if ca >= cb else 2
                e0 = x0 - core_means[0, 0]
                e1 = x1 - core_means[0, 1]
                f0 = x0 - core_means[1, 0]
                f1 = x1 - core_means[1, 1]
                cp = core_precision
                da = cp[0, 0] * e0 * e0 + cp[1, 1] * e1 * e1 + 2.0 * cp[0, 1] * e0 * e1
                db = cp[0, 0] * f0 * f0 + cp[1, 1] * f1 * f1 + 2.0 * cp[0, 1] * f0 * f1
                side_core = 1 if da <= db else 2
                for c in range(nw):
                    x2 = w_lo + (c + 0.5) / w_scale
                    side = side_core if x2 <= bright else side_bright
                    lut[a, b, c] = side if x2 >= shade_floor[side] else 0
                continue
            for c in range(nw):
                x2 = w_lo + (c + 0.5) / w_scale
                best = -1e300
                for k in range(k_count):
                    d0 = x0 - means[k, 0]
                    d1 = x1 - means[k, 1]
                    d2 = x2 - means[k, 2]
                    pr = precisions[k]
                    m = (pr[0, 0] * d0 * d0 + pr[1, 1] * d1 * d1 + pr[2, 2] * d2 * d2
                         + 2.0 * (pr[0, 1] * d0 * d1 + pr[0, 2] * d0 * d2 + pr[1, 2] * d1 * d2))
                    mass_k = log_norms[k] - 0.5 * m
                    tmp[k] = mass_k
                    if mass_k > best:
                        best = mass_k
                mass[0] = 0.0
                mass[1] = 0.0
                mass[2] = 0.0
                for k in range(k_count):
                    mass[classes[k]] += math.exp(tmp[k] - best)
                label = 0
                if mass[1] > mass[label]:
                    label = 1
                if mass[2] > mass[label]:
                    label = 2
                if label == 0 and dark[0] > 0 and dark[1] <= x2 <= dark[2]:
                    label = int(dark[0])
                lut[a, b, c] = label


@njit(**JIT)
def gmm_log_resp(x, means, precisions, log_norms, log_r):
    """Log responsibilities of a Gaussian mixture, in place; returns the mean log-likelihood.

    x : (N, D) float64 points; means : (K, D); precisions : (K, D, D);
    log_norms : (K,) ``log weight - 0.5 log det(2 pi cov)``; log_r : (N, K) output.
    """
    n, d = x.shape
    k_count = means.shape[0]
    total = 0.0
    diff = np.empty(d)
    for i in range(n):
        top = -1e300
        for k in range(k_count):
            for a in range(d):
                diff[a] = x[i, a] - means[k, a]
            m = 0.0
            for a in range(d):
                acc = 0.0
                for b in range(d):
                    acc += precisions[k, a, b] * diff[b]
                m += diff[a] * acc
            s = log_norms[k] - 0.5 * m
            log_r[i, k] = s
            if s > top:
                top = s
        acc = 0.0
        for k in range(k_count):
            acc += math.exp(log_r[i, k] - top)
        ll = top + math.log(acc)
        for k in range(k_count):
            log_r[i, k] -= ll
        total += ll
    return total / max(n, 1)


@njit(**JIT)
def gmm_em(x, counts, means, covs, weights, reg, n_iter, tol):
    """Weighted EM for a Gaussian mixture, in place on ``means``, ``covs``, ``weights``.

    x : (N, D) points with multiplicities counts : (N,); reg : (D,) added to each
    covariance diagonal. Returns the number of iterations run.
    """
    n, d = x.shape
    k_count = means.shape[0]
    log_r = np.empty((n, k_count))
    precisions = np.empty((k_count, d, d))
    log_norms = np.empty(k_count)
    prev = -1e300
    it = 0
    for it in range(1, n_iter + 1):
        for k in range(k_count):
            precisions[k] = np.linalg.inv(covs[k])
            sign, logdet = np.linalg.slogdet(covs[k])
            log_norms[k] = math.log(weights[k]) - 0.5 * (logdet + d * math.log(2 * math.pi))
        total = 0.0
        # E step
        diff = np.empty(d)
        for i in range(n):
            top = -1e300
            for k in range(k_count):
                if d == 3:   # the colour features: the quadratic form written out
                    d0 = x[i, 0] - means[k, 0]
                    d1 = x[i, 1] - means[k, 1]
                    d2 = x[i, 2] - means[k, 2]
                    pr = precisions[k]
                    m = (d0 * (pr[0, 0] * d0 + pr[0, 1] * d1 + pr[0, 2] * d2)
                         + d1 * (pr[1, 0] * d0 + pr[1, 1] * d1 + pr[1, 2] * d2)
                         + d2 * (pr[2, 0] * d0 + pr[2, 1] * d1 + pr[2, 2] * d2))
                else:
                    for a in range(d):
                        diff[a] = x[i, a] - means[k, a]
                    m = 0.0
                    for a in range(d):
                        acc = 0.0
                        for b in range(d):
                            acc += precisions[k, a, b] * diff[b]
                        m += diff[a] * acc
                s = log_norms[k] - 0.5 * m
                log_r[i, k] = s
                if s > top:
                    top = s
            # one exp per component: r_k = exp(s_k - top) / sum_k exp(s_k - top)
            acc = 0.0
            for k in range(k_count):
                e = math.exp(log_r[i, k] - top)
                log_r[i, k] = e
                acc += e
            ll = top + math.log(acc)
            weight = counts[i] / acc
            for k in range(k_count):
                log_r[i, k] *= weight
            total += ll * counts[i]
        # M step from sums accumulated in one pass over the points
        count_total = 0.0
        nk = np.full(k_count, 1e-9)
        sx = np.zeros((k_count, d))
        sxx = np.zeros((k_count, d, d))
        for i in range(n):
            count_total += counts[i]
            for k in range(k_count):
                r = log_r[i, k]
                nk[k] += r
                for a in range(d):
                    sx[k, a] += r * x[i, a]
                    for b in range(a, d):
                        sxx[k, a, b] += r * x[i, a] * x[i, b]
        for k in range(k_count):
            for a in range(d):
                means[k, a] = sx[k, a] / nk[k]
            for a in range(d):
                for b in range(a, d):
                    c = sxx[k, a, b] / nk[k] - means[k, a] * means[k, b]
                    covs[k, a, b] = c
                    covs[k, b, a] = c
                covs[k, a, a] += reg[a]
            weights[k] = max(nk[k] / count_total, 1e-4)
        wsum = 0.0
        for k in range(k_count):
            wsum += weights[k]
        for k in range(k_count):
            weights[k] /= wsum
        mean_ll = total / count_total
        if abs(mean_ll - prev) < tol:
            break
        prev = mean_ll
    return it
