"""Numba kernels of rockrotate: classify tube-frame pixels with a colour look-up table and
count them per cell in one pass (:func:`classify_tube`), with the dark-bead rules that read
a pixel's surroundings (:func:`_context_label`, :func:`_flagged_label`); the tube finder's
coarse texture (:func:`texture_std`, :func:`texture_levels`, exact ranks :func:`rank_pair`)
and its side profiles (maps :func:`line_maps`, per-segment standard deviations
:func:`segment_std`, :func:`interp_columns`, the edges :func:`profile_crossing`,
:func:`profile_crossings`, :func:`wall_edges`); pixels per label of a component image
(:func:`label_areas`); the colour LUT (:func:`build_lut`).

Kernels take plain arrays, never raise or allocate in their loops, and keep ``.py_func`` as
the plain-Python version for tests. JIT options are copied locally (rockrotate never imports
twin): ``nogil``, ``cache``, numpy error model, fastmath off.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.core.extending import overload

from .segment import N_U, N_W

JIT = dict(nogil=True, cache=True, error_model="numpy")
JIT_PARALLEL = {**JIT, "parallel": True}


# Fixed-point layout of the packed per-value tables (``measure._packed_tables``): one int64 per
# raw channel value holds three biased FIX_BITS fixed-point fields (the value's contributions to
# the LUT coordinates u1, u2 and w, in bins) and a clipped-value flag, so the three table reads
# of a pixel add up to all three coordinates at once.
FIX_BITS = 10                     # fractional bits of a bin coordinate [-]
FIELD_BITS = 20                   # bits per field [-]
FIELD_MASK = (1 << FIELD_BITS) - 1
SAT_FLAG = 1 << 60                # set in the entry of a clipped raw value
ROUND_BIAS = 1 << 40              # makes the rounded fixed-point shift positive before truncation
SHIFT_LIMIT = float(1 << 30)      # |shift| clamp [fixed-point w bins] (int32; a field this far
                                  # saturates the table's w axis either way)
RUN_MIN = 16                      # rows and columns this long or longer use the run path [px]
# A table entry is a label (0, 1, 2) or, in the tables of models with a dark colour (which
# always classify with the context rule on), the dark colour's label with a flag: DISC_FLAG
# for its dim shading, that colour only on a dark bead's disc, HIGHLIGHT_FLAG for a bright
# "neither", that colour only where it encloses it, FACE_FLAG for its lit shading, that colour
# only where its bead surrounds it (:func:`_flagged_label`)
LABEL_MASK = 3
DISC_FLAG = 4
HIGHLIGHT_FLAG = 8
CLIPPED = 16                      # a label run's mark of a clipped pixel (_clipped_label)
FACE_FLAG = 32                    # the dark colour's lit shading: a lit face only inside its
                                  # bead (:func:`_on_face`)
GLINT_FLAG = 64                   # the light colour's dim shading: the dark colour where that
                                  # encloses it (a highlight on a dark bead, :func:`_enclosed`)


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _lut_index(acc, o1, o2, o3, s):
    """Flat index into the (N_U, N_U, N_W) LUT of a packed sum ``acc`` of the three channel
    entries, with ``s`` the pixel's illumination shift in fixed-point w bins (clamped)."""
    i1 = min(max((((acc >> (2 * FIELD_BITS)) & FIELD_MASK) + o1) >> FIX_BITS, 0), N_U - 1)
    i2 = min(max((((acc >> FIELD_BITS) & FIELD_MASK) + o2) >> FIX_BITS, 0), N_U - 1)
    i3 = min(max(((acc & FIELD_MASK) + o3 - s) >> FIX_BITS, 0), N_W - 1)
    return (i1 * N_U + i2) * N_W + i3


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _fill_shifts(shift, p, first, step, n, c0, c1, c2, c3):
    """``shift[j]`` for ``j = first + u step``, ``u < n``: the row's field (:func:`_row_field`)
    at column position ``p[j]``, in fixed-point w bins rounded down as
    ``int(f + ROUND_BIAS) - ROUND_BIAS`` has it (``f + 2**40`` rounded to a double, then less
    ``2**40`` exactly), floored through int32: the loop vectorises (AVX2 converts doubles to
    int32, not to int64)."""
    bias = float(ROUND_BIAS)
    for u in range(n):
        j = first + u * step
        x = p[j]
        y = min(max((c0 + x * (c1 + x * (c2 + x * c3)) + bias) - bias, -SHIFT_LIMIT),
                SHIFT_LIMIT)
        t = np.int32(y)
        shift[j] = t - np.int32(y < t)


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _column_positions(n_cols, first, step, n):
    """``p = (j + 0.5) / n_cols - 0.5`` of tube columns ``j = first + u step``, ``u < n``, at
    index ``u`` (the field's column coordinate, :func:`_fill_shifts`)."""
    inv_cols = 1.0 / n_cols
    p = np.empty(n, dtype=np.float64)
    for u in range(n):
        p[u] = ((first + u * step) + 0.5) * inv_cols - 0.5
    return p


@njit(**JIT)
def _bin_label(acc, lut, o1, o2, o3, s):
    """LUT label of a packed sum ``acc`` (:func:`_lut_index`); 0 for a clipped pixel (the
    table cannot say; :func:`_clipped_label` decides it from its surroundings)."""
    if acc >= SAT_FLAG:
        return 0
    return lut[_lut_index(acc, o1, o2, o3, s)]


@njit(**JIT)
def _pixel_sum(img, packed, row, col):
    """Packed sum of the three channel entries of image pixel (row, col)."""
    return (packed[0, img[row, col, 0]] + packed[1, img[row, col, 1]]
            + packed[2, img[row, col, 2]])


@njit(nogil=True, cache=True, error_model="numpy", inline="never")
def _context_label(img, row, col, acc, packed, lut, o1, o2, o3, s, context):
    """Dark-bead highlight rule: ``context[0]`` when the pixel's corrected brightness reaches
    ``context[1]`` (fixed-point w bins) and at least three of the four pixels ``context[2]``
    away are labelled ``context[0]``, else 0."""
    if acc >= SAT_FLAG or (acc & FIELD_MASK) + o3 - s < context[1]:
        return 0
    want = context[0]
    d = context[2]
    h = img.shape[0]
    w = img.shape[1]
    hits = 0
    for dr, dc in ((0, -d), (0, d), (-d, 0), (d, 0)):
        r = row + dr
        c = col + dc
        if 0 <= r < h and 0 <= c < w:
            e = _bin_label(_pixel_sum(img, packed, r, c), lut, o1, o2, o3, s)
            if _shaded(e, want):
                hits += 1
    return want if hits >= 3 else 0


@njit(**JIT)
def _shaded(e, want):
    """True when table entry ``e`` is colour ``want``'s own shading: plain, or flagged dim
    (``DISC_FLAG``) or lit (``FACE_FLAG``), not a flagged highlight."""
    return (e & LABEL_MASK) == want and (e & HIGHLIGHT_FLAG) == 0


@njit(**JIT)
def _probe(row, col, n, a):
    """Pixel ``a`` px from (row, col) in direction ``n`` (0-3: left, right, up, down; 4-7:
    the diagonals, each step rounded)."""
    if n < 4:
        return row + (0, 0, -a, a)[n], col + (-a, a, 0, 0)[n]
    g = int(a * 0.7071067811865476 + 0.5)
    return row + (-g, -g, g, g)[n - 4], col + (-g, g, -g, g)[n - 4]


@njit(**JIT)
def _enclosed(img, row, col, want, packed, lut, o1, o2, o3, s, d):
    """True when colour ``want`` encloses pixel (row, col): in at least three of the four
    axis directions the pixel ``d`` px away, or failing it the one ``2 d`` away, has that
    colour's entry (lit or flagged dim), and none of the four ``d`` px away is the other bead
    colour (a light bead's blurred edge beside a void or the layer behind is no highlight)."""
    h = img.shape[0]
    w = img.shape[1]
    other = 3 - want
    hits = 0
    for n in range(4):
        for ring in range(1, 3):
            r, c = _probe(row, col, n, ring * d)
            if 0 <= r < h and 0 <= c < w:
                e = _bin_label(_pixel_sum(img, packed, r, c), lut, o1, o2, o3, s)
                if ring == 1 and (e & LABEL_MASK) == other:
                    return False
                if _shaded(e, want):
                    hits += 1
                    break
    return hits >= 3


@njit(**JIT)
def _on_face(img, row, col, want, packed, lut, o1, o2, o3, s, d):
    """True when pixel (row, col), of colour ``want``'s lit shading, lies on a lit face of
    that colour: fewer than two of the four pixels ``d`` px away in the axis directions have
    the other bead colour's entry. A bead's lit face lies inside its disc: with ``d`` about
    half the bead radius at most one probe (outwards) leaves the disc from all but its
    outermost pixels. A patch of the layer behind (light beads in shadow) or a light bead's
    blurred rim as bright, seen in a gap, has light beads on two sides or more."""
    h = img.shape[0]
    w = img.shape[1]
    other = 3 - want
    hits = 0
    for n in range(4):
        r, c = _probe(row, col, n, d)
        if 0 <= r < h and 0 <= c < w:
            e = _bin_label(_pixel_sum(img, packed, r, c), lut, o1, o2, o3, s)
            if (e & LABEL_MASK) == other:
                hits += 1
    return hits < 2


@njit(nogil=True, cache=True, error_model="numpy", inline="never")
def _flagged_label(img, row, col, entry, packed, lut, o1, o2, o3, s, d):
    """Label of a pixel whose table ``entry`` carries a flag, for the colour
    ``want = entry & LABEL_MASK``.

    ``HIGHLIGHT_FLAG`` (neither, at least as bright as the dark colour's core): ``want`` when
    that colour encloses the pixel (:func:`_enclosed`: a highlight on a dark bead), else 0.
    ``GLINT_FLAG`` (the light colour ``want``'s dim shading, as bright as a highlight on a
    dark bead): the dark colour ``3 - want`` when that encloses the pixel, else ``want``.
    ``FACE_FLAG`` (the dark colour's lit shading): ``want`` on a lit face (:func:`_on_face`),
    else 0. ``DISC_FLAG`` (the dark colour's dim shading): ``want`` when one of the pixels
    ``d`` and ``3 d / 2`` px away in 8 directions is a lit face of that colour - its entry is
    ``want`` itself or a lit face, or an enclosed highlight -, else 0 (a void, or the shadowed
    layer behind). With
    ``d`` about half the dark beads' radius (``measure``'s probe distance) that reaches about
    0.8 radii: a bead's dim rim lies within half a radius of its lit face (to 0.4-0.6 r in
    painted and rendered photographs), the gaps beside it mostly further.
    """
    want = entry & LABEL_MASK
    if entry & HIGHLIGHT_FLAG:
        return want if _enclosed(img, row, col, want, packed, lut, o1, o2, o3, s, d) else 0
    if entry & GLINT_FLAG:
        dark = 3 - want
        return dark if _enclosed(img, row, col, dark, packed, lut, o1, o2, o3, s, d) else want
    if entry & FACE_FLAG:
        return want if _on_face(img, row, col, want, packed, lut, o1, o2, o3, s, d) else 0
    h = img.shape[0]
    w = img.shape[1]
    for a in (d, (3 * d) // 2):
        for n in range(8):
            r, c = _probe(row, col, n, a)
            if 0 <= r < h and 0 <= c < w:
                e = _bin_label(_pixel_sum(img, packed, r, c), lut, o1, o2, o3, s)
                if (e == want or (e == FACE_FLAG | want
                                  and _on_face(img, r, c, want, packed, lut, o1, o2, o3, s, d))
                        or (e == HIGHLIGHT_FLAG | want
                            and _enclosed(img, r, c, want, packed, lut, o1, o2, o3, s, d))):
                    return want
    return 0


@njit(nogil=True, cache=True, error_model="numpy", inline="never")
def _clipped_label(img, row, col, packed, lut, o1, o2, o3, s, d):
    """Label of a clipped pixel (a channel at full scale: no colour to read): the bead
    colour that encloses it - in at least three of the four axis directions the first
    unclipped pixel ``d`` or ``2 d`` px away is that colour (a dark colour's dim shading
    counting as it), and in none the other colour -, else 0. A specular highlight that
    clips is inside its bead; a glare band across the wall, longer than ``2 d``, is not
    enclosed along its length and stays neither."""
    h = img.shape[0]
    w = img.shape[1]
    hits_a = 0
    hits_b = 0
    for n in range(4):
        for ring in range(1, 3):
            r, c = _probe(row, col, n, ring * d)
            if not (0 <= r < h and 0 <= c < w):
                break
            acc = _pixel_sum(img, packed, r, c)
            if acc >= SAT_FLAG:
                continue
            e = lut[_lut_index(acc, o1, o2, o3, s)]
            if (e & HIGHLIGHT_FLAG) == 0:
                label = e & LABEL_MASK
                hits_a += label == 1
                hits_b += label == 2
            break
    if hits_a >= 3 and hits_b == 0:
        return 1
    if hits_b >= 3 and hits_a == 0:
        return 2
    return 0


@njit(**JIT)
def _run_length(j, n_cols, xf, yf, ax, ay, bx, by, col, row, w, stop):
    """Length of the run of tube pixels from column ``j`` on that sample image row ``row``
    at image columns ``col, col + 1, ...`` (inside the image, before column ``stop``)."""
    k = min(n_cols, stop) - j
    k = min(k, w - col)
    if ay > 0.0:
        k = min(k, int(min((row + 1.0 - yf) / ay, 1e9)) + 1)
    elif ay < 0.0:
        k = min(k, int(min((yf - row) / -ay, 1e9)) + 1)
    if ax < 1.0:
        k = min(k, int(min((xf - col) / (1.0 - ax), 1e9)) + 1)
    # the coordinates are monotonic in j: the run holds if its last pixel does
    while k > 1:
        t = j + k - 1
        if int(by + t * ay) == row and by + t * ay >= 0.0 and int(bx + t * ax) == col + k - 1:
            break
        k -= 1
    return max(k, 1)


@njit(**JIT)
def _count_run(img, packed, lut, shift, row, col, j, k, o1, o2, o3, t0, pitch, d):
    """Pixels of A and B among ``img[row, col + t0:col + k:pitch]``, tube columns from
    ``j`` (the hot loop: no labels, no context rule; clipped pixels by
    :func:`_clipped_label` with probes ``d`` px long, in a second pass when the run has
    any)."""
    pixels = img[row]
    n_a = 0
    n_b = 0
    n_clipped = 0
    p0 = packed[0]
    p1 = packed[1]
    p2 = packed[2]
    # a unit-step loop over the counted pixels (a strided range does not vectorise)
    for u in range((k - t0 + pitch - 1) // pitch):
        t = t0 + u * pitch
        c = col + t
        acc = p0[pixels[c, 0]] + p1[pixels[c, 1]] + p2[pixels[c, 2]]
        label = lut[_lut_index(acc, o1, o2, o3, shift[j + t])]
        clipped = acc >= SAT_FLAG
        label = label if not clipped else 0
        n_a += label & 1
        n_b += label >> 1
        n_clipped += clipped
    if n_clipped > 0:
        for u in range((k - t0 + pitch - 1) // pitch):
            t = t0 + u * pitch
            if _pixel_sum(img, packed, row, col + t) >= SAT_FLAG:
                label = _clipped_label(img, row, col + t, packed, lut, o1, o2, o3,
                                       shift[j + t], d)
                n_a += label & 1
                n_b += label >> 1
    return n_a, n_b


@njit(**JIT)
def _label_run(img, packed, lut, shift, row, col, j, k, o1, o2, o3, context, lab_row,
               bright_row, dst, inv_fix_w, w_lo, t0, pitch):
    """:func:`_count_run` with the context rule, writing the labels and the brightness
    ``w - f`` of tube columns ``j .. j + k - 1`` into ``lab_row`` and ``bright_row`` from
    index ``dst`` on; counts the labels ``t0, t0 + pitch, ...`` of the run."""
    pixels = img[row]
    p0 = packed[0]
    p1 = packed[1]
    p2 = packed[2]
    labs = lab_row[dst:dst + k]
    bright = bright_row[dst:dst + k]
    sh = shift[j:j + k]
    # plain table lookups first (a loop without calls or branches: it vectorises) ...
    for t in range(k):
        c = col + t
        acc = p0[pixels[c, 0]] + p1[pixels[c, 1]] + p2[pixels[c, 2]]
        label = lut[_lut_index(acc, o1, o2, o3, sh[t])]
        labs[t] = label if acc < SAT_FLAG else CLIPPED
        bright[t] = ((acc & FIELD_MASK) + o3 - sh[t]) * inv_fix_w + w_lo
    # ... then the dark-bead context rule on the pixels left at 0, and the dark-disc rule on
    # the flagged ones (both read the table's entries, not the labels being written)
    for t in range(k):
        if labs[t] == CLIPPED:
            labs[t] = _clipped_label(img, row, col + t, packed, lut, o1, o2, o3, sh[t],
                                     context[2])
    if context[0] > 0:
        for t in range(k):
            if labs[t] == 0:
                c = col + t
                labs[t] = _context_label(img, row, c, _pixel_sum(img, packed, row, c), packed,
                                         lut, o1, o2, o3, sh[t], context)
            elif labs[t] > LABEL_MASK:
                labs[t] = _flagged_label(img, row, col + t, labs[t], packed, lut, o1, o2,
                                         o3, sh[t], context[2])
    else:
        # (flags come with the rule on; without it: a dim dark pixel is its colour, a
        # highlight neither, as the plain table would have them)
        for t in range(k):
            if labs[t] > LABEL_MASK:
                labs[t] = labs[t] & LABEL_MASK if (labs[t] & HIGHLIGHT_FLAG) == 0 else 0
    n_a = 0
    n_b = 0
    for t in range(t0, k, pitch):
        n_a += labs[t] & 1
        n_b += labs[t] >> 1
    return n_a, n_b


@njit(**JIT_PARALLEL)
def classify_tube(img, packed, frame, poly, lut, offsets, row_cell, col_cell, row_counts,
                  labels, write_labels, brightness, context, pitch):
    """Classify every tube-frame pixel and count labels per (tube row, cell column).

    Parameters
    ----------
    img : (H, W, 3) uint8 or uint16
        The photograph, channels in any order (``packed`` follows it).
    packed : (3, 2**bits) int64
        Per raw value ``v`` of image channel ``c``: the value's contributions to the LUT
        coordinates ``(u1, u2, w)`` in bins, fixed point with ``FIX_BITS`` fractional bits and
        biased non-negative, in fields ``FIELD_BITS`` wide (u1 highest), plus ``SAT_FLAG`` for
        a clipped value (``measure._packed_tables``).
    frame : (8,) float64
        ``origin_x, origin_y, along_x, along_y, across_x, across_y`` [px], the LUT's w bins
        per unit of w and its lower w edge (for ``brightness``). Tube-frame pixel (i, j) samples image pixel ``floor(origin + (j + .5)
        along + (i + .5) across)``.
    poly : (4, 4) float64
        Illumination field ``f = sum coef[d, e] p**d q**e`` (log), with
        ``p = (j + .5) / n_cols - .5`` and ``q = (i + .5) / n_rows - .5``.
    lut : (N_U * N_U * N_W,) int32
        Label per quantised ``(u1, u2, w - f)`` (``segment.lookup_table`` flattened; int32
        for gathered loads). Entries with ``DISC_FLAG`` or ``HIGHLIGHT_FLAG`` (a dark
        colour's table) are resolved by the dark-disc rule (:func:`_flagged_label`) at the
        context's distance; they need the context rule on (``context[0] > 0``) and the label
        path (the counting-only path reads plain labels).
    offsets : (3,) int64
        Added to each field (removing the biases and the LUT's lower edges) before the shift
        by ``FIX_BITS`` gives the bin; clamped to the table.
    row_cell : (n_rows,) int64, col_cell : (n_cols,) int64
        Cell row of each tube row, cell column of each tube column (``grid.cell_index``,
        non-decreasing).
    row_counts : (n_rows, n_cell_cols, 2) int64, zeroed
        Output: pixels of A (``[..., 0]``) and B (``[..., 1]``) per tube row and cell column.
    labels : (n_rows, n_cols) uint8
        Output label image of the tube (0 outside the image) when ``write_labels``; any shape
        otherwise.
    write_labels : bool
        Write ``labels`` and ``brightness``.
    brightness : float32, the shape of ``labels``
        Output with the labels: illumination-corrected log brightness ``w - f`` (0 outside).
    context : (3,) int64
        ``[label, w_min, distance]``: a pixel the table calls neither but with ``w - f`` at
        least ``w_min`` (fixed-point bins, as the third field plus its offset) becomes
        ``label`` when at least three of the four pixels ``distance`` px away (left, right,
        up, down) are ``label`` (a highlight on a dark bead is surrounded by the bead);
        label 0 disables this. ``distance`` is also the probe of the clipped-pixel rule
        (:func:`_clipped_label`, always on: a clipped pixel takes the bead colour that
        encloses it).
    pitch : int >= 1
        Counting lattice [px]: only tube pixels with ``i % pitch == j % pitch == pitch // 2``
        are counted (a systematic point count of the areas; 1 counts every pixel). The label
        image, when asked for, holds every pixel's label whatever the pitch.

    Returns
    -------
    int
        Number of counted (lattice) tube-frame pixels that fell outside the image (labelled
        0), or -1 (nothing done) when ``lut`` is not of the size above or ``pitch`` < 1.

    Notes
    -----
    A tube row is walked in runs of pixels that sample one image row at consecutive image
    columns (the whole cell of a level tube), classified with no per-pixel coordinate work;
    a steeply tilted row (runs shorter than ``RUN_MIN``) maps each pixel on its own. Both
    give the same labels.
    """
    if lut.shape[0] != N_U * N_U * N_W or pitch < 1:
        return -1
    ends = _run_ends(col_cell)
    cols_p = _column_positions(col_cell.shape[0], 0, 1, col_cell.shape[0])
    n_blocks = min(row_cell.shape[0], 64)
    outside = 0
    for blk in prange(n_blocks):
        outside += _classify_block(img, packed, frame, poly, lut, offsets, row_cell, col_cell,
                                   row_counts, labels, write_labels, brightness, context, pitch,
                                   ends, cols_p, blk, n_blocks)
    return outside


@njit(**JIT)
def classify_tube_serial(img, packed, frame, poly, lut, offsets, row_cell, col_cell, row_counts,
                         labels, write_labels, brightness, context, pitch):
    """:func:`classify_tube` on the calling thread alone (the same blocks in order, the same
    result): for a worker thread while another thread runs a parallel kernel."""
    if lut.shape[0] != N_U * N_U * N_W or pitch < 1:
        return -1
    ends = _run_ends(col_cell)
    cols_p = _column_positions(col_cell.shape[0], 0, 1, col_cell.shape[0])
    n_blocks = min(row_cell.shape[0], 64)
    outside = 0
    for blk in range(n_blocks):
        outside += _classify_block(img, packed, frame, poly, lut, offsets, row_cell, col_cell,
                                   row_counts, labels, write_labels, brightness, context, pitch,
                                   ends, cols_p, blk, n_blocks)
    return outside


@njit(**JIT)
def _run_ends(col_cell):
    """Per tube column, the first column after it in another cell (a run ends at a cell's
    last column)."""
    n_cols = col_cell.shape[0]
    ends = np.empty(n_cols, dtype=np.int64)
    if n_cols > 0:
        ends[n_cols - 1] = n_cols
    for j in range(n_cols - 2, -1, -1):
        ends[j] = j + 1 if col_cell[j + 1] != col_cell[j] else ends[j + 1]
    return ends


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _row_field(poly, q, fix_w):
    """The illumination field along the tube row at ``q`` as a cubic in ``p`` (coefficients
    in fixed-point w bins; the constant + 0.5, to round)."""
    c0 = (poly[0, 0] + q * (poly[0, 1] + q * (poly[0, 2] + q * poly[0, 3]))) * fix_w + 0.5
    c1 = (poly[1, 0] + q * (poly[1, 1] + q * (poly[1, 2] + q * poly[1, 3]))) * fix_w
    c2 = (poly[2, 0] + q * (poly[2, 1] + q * (poly[2, 2] + q * poly[2, 3]))) * fix_w
    c3 = (poly[3, 0] + q * (poly[3, 1] + q * (poly[3, 2] + q * poly[3, 3]))) * fix_w
    return c0, c1, c2, c3


@njit(**JIT)
def _classify_block(img, packed, frame, poly, lut, offsets, row_cell, col_cell, row_counts,
                    labels, write_labels, brightness, context, pitch, ends, cols_p, blk,
                    n_blocks):
    """Tube rows ``blk * n_rows // n_blocks`` up to the next block's of :func:`classify_tube`
    (``cols_p``: every column's field position, :func:`_column_positions`); returns the
    counted pixels outside the image."""
    off = pitch // 2
    n_rows = row_cell.shape[0]
    n_cols = col_cell.shape[0]
    h = img.shape[0]
    w = img.shape[1]
    ox, oy, ax, ay, cx, cy = frame[0], frame[1], frame[2], frame[3], frame[4], frame[5]
    fix_w = frame[6] * (1 << FIX_BITS)
    w_lo = frame[7]
    o1, o2, o3 = offsets[0], offsets[1], offsets[2]
    ctx_label = context[0]
    runs = abs(ay) * RUN_MIN <= 1.0 and (1.0 - ax) * RUN_MIN <= 1.0
    some_labels = write_labels
    j_step = 1 if some_labels or ctx_label > 0 else pitch
    j_first = off if j_step > 1 else 0
    shift = np.empty(n_cols, dtype=np.int64)
    # scratch row for the context rule without a label image
    lab_buf = np.empty(n_cols if ctx_label > 0 else 1, dtype=np.uint8)
    bright_buf = np.empty(lab_buf.shape[0], dtype=np.float32)
    miss = 0
    for i in range(blk * n_rows // n_blocks, (blk + 1) * n_rows // n_blocks):
        counted = i % pitch == off
        # a row off the counting lattice is walked only for its labels
        n_walk = n_cols if counted or some_labels else 0
        c0, c1, c2, c3 = _row_field(poly, (i + 0.5) / n_rows - 0.5, fix_w)
        # (counting alone reads the shift of the lattice's columns only)
        _fill_shifts(shift, cols_p, j_first, j_step, (n_walk - j_first + j_step - 1) // j_step,
                     c0, c1, c2, c3)
        bx = ox + (i + 0.5) * cx + 0.5 * ax
        by = oy + (i + 0.5) * cy + 0.5 * ay
        counts = row_counts[i]
        j = 0
        while j < n_walk:
            # floor() of a non-negative coordinate is its truncation; negative is outside
            yf = by + j * ay
            xf = bx + j * ax
            dst = j if some_labels else -1
            if not (yf >= 0.0 and xf >= 0.0 and int(yf) < h and int(xf) < w):
                if counted and j % pitch == off:
                    miss += 1
                if dst >= 0:
                    labels[i, dst] = 0
                    brightness[i, dst] = 0.0
                j += 1
                continue
            row = int(yf)
            col = int(xf)
            cell = col_cell[j]
            k = 1
            if runs:
                k = _run_length(j, n_cols, xf, yf, ax, ay, bx, by, col, row, w, ends[j])
            # the run's first counted pixel (k: none)
            t0 = k
            if counted:
                t0 = (off - j) % pitch
            if dst >= 0:
                n_ab = _label_run(img, packed, lut, shift, row, col, j, k, o1, o2, o3,
                                  context, labels[i], brightness[i], dst, 1.0 / fix_w,
                                  w_lo, t0, pitch)
            elif t0 >= k:
                n_ab = (0, 0)
            elif ctx_label > 0:
                n_ab = _label_run(img, packed, lut, shift, row, col, j, k, o1, o2, o3,
                                  context, lab_buf, bright_buf, j, 1.0 / fix_w, w_lo,
                                  t0, pitch)
            else:
                n_ab = _count_run(img, packed, lut, shift, row, col, j, k, o1, o2, o3,
                                  t0, pitch, context[2])
            counts[cell, 0] += n_ab[0]
            counts[cell, 1] += n_ab[1]
            j += k
    return miss


@njit(**JIT)
def sample_features(img, rows, cols, frame, top, swap, table, feat, rc):
    """The colour sample's features on a tube-frame lattice, in one pass.

    Tube point ``(rows[a], cols[b])`` [px, fractional] samples image pixel
    ``floor((origin + cols[b] along) + rows[a] across)`` (``TubeGeometry.tube_to_image``'s
    arithmetic); points outside the image or with a channel at ``top`` (clipped) are left
    out. For each kept point, in row-major lattice order: ``feat`` gets
    ``segment.features`` of its pixel (``table``: ``segment.log_table``; channels read in
    reverse when ``swap``, a BGR image) and ``rc`` its (row, col). Returns the points kept.
    ``frame`` holds ``origin_x, origin_y, along_x, along_y, across_x, across_y``.
    """
    ox, oy, ax, ay, cx, cy = frame[0], frame[1], frame[2], frame[3], frame[4], frame[5]
    h = img.shape[0]
    w = img.shape[1]
    inv2 = 1 / math.sqrt(2)
    inv6 = 1 / math.sqrt(6)
    n = 0
    for a in range(rows.shape[0]):
        r = rows[a]
        for b in range(cols.shape[0]):
            c = cols[b]
            x = math.floor((ox + c * ax) + r * cx)
            y = math.floor((oy + c * ay) + r * cy)
            if not (x >= 0 and x < w and y >= 0 and y < h):
                continue
            v0 = img[int(y), int(x), 0]
            v1 = img[int(y), int(x), 1]
            v2 = img[int(y), int(x), 2]
            if v0 >= top or v1 >= top or v2 >= top:
                continue
            if swap:
                v0, v2 = v2, v0
            lr = table[v0]
            lg = table[v1]
            lb = table[v2]
            feat[n, 0] = (lr - lg) * inv2
            feat[n, 1] = (lr + lg - 2 * lb) * inv6
            feat[n, 2] = (lr + lg + lb) / 3.0
            rc[n, 0] = r
            rc[n, 1] = c
            n += 1
    return n


@njit(**JIT)
def lattice_sums(img, packed, frame, n_rows, n_cols, pitch, sums):
    """The packed sums of the counting lattice's pixels, ahead of the colour model.

    ``sums[a, b]`` (int64, shape ``(ceil((n_rows - pitch // 2) / pitch), ceil((n_cols -
    pitch // 2) / pitch))``) is the sum of the three ``packed`` channel entries of tube pixel
    ``(pitch // 2 + a pitch, pitch // 2 + b pitch)`` (the pixel :func:`classify_tube` reads
    for it), or -1 when that pixel falls outside the image. ``packed`` depends on the LUT
    axes only, so this needs the tube, not the model; :func:`count_lattice` finishes the
    count. ``frame`` and ``packed`` as in :func:`classify_tube`. Returns 0.
    """
    off = pitch // 2
    h = img.shape[0]
    w = img.shape[1]
    ox, oy, ax, ay, cx, cy = frame[0], frame[1], frame[2], frame[3], frame[4], frame[5]
    p0 = packed[0]
    p1 = packed[1]
    p2 = packed[2]
    for a in range(sums.shape[0]):
        i = off + a * pitch
        bx = ox + (i + 0.5) * cx + 0.5 * ax
        by = oy + (i + 0.5) * cy + 0.5 * ay
        out = sums[a]
        for b in range(sums.shape[1]):
            j = off + b * pitch
            yf = by + j * ay
            xf = bx + j * ax
            if yf >= 0.0 and xf >= 0.0 and int(yf) < h and int(xf) < w:
                row = int(yf)
                col = int(xf)
                out[b] = (p0[img[row, col, 0]] + p1[img[row, col, 1]]
                          + p2[img[row, col, 2]])
            else:
                out[b] = -1
    return 0


@njit(**JIT)
def count_lattice(img, sums, packed, frame, poly, lut, offsets, row_cell, col_cell,
                  row_counts, d, pitch):
    """:func:`classify_tube`'s counts (no labels, no context rule) from
    :func:`lattice_sums`: the field, the table and the clipped-pixel rule (probes ``d`` px
    long, on the image) per lattice point; the same counts. Arguments as in
    :func:`classify_tube`; returns the lattice points outside the image, or -1 (nothing
    done) when ``lut`` or ``sums`` does not fit."""
    n_rows = row_cell.shape[0]
    n_cols = col_cell.shape[0]
    off = pitch // 2
    if (lut.shape[0] != N_U * N_U * N_W or pitch < 1
            or sums.shape[0] != (n_rows - off + pitch - 1) // pitch
            or sums.shape[1] != (n_cols - off + pitch - 1) // pitch):
        return -1
    ox, oy, ax, ay, cx, cy = frame[0], frame[1], frame[2], frame[3], frame[4], frame[5]
    fix_w = frame[6] * (1 << FIX_BITS)
    o1, o2, o3 = offsets[0], offsets[1], offsets[2]
    n_b = sums.shape[1]
    if n_b == 0:
        return 0
    shift = np.empty(n_b, dtype=np.int64)
    lattice_p = _column_positions(n_cols, off, pitch, n_b)
    # the lattice columns of each cell column: [first[c], first[c + 1])
    n_cell_cols = row_counts.shape[1]
    first = np.full(n_cell_cols + 1, n_b, dtype=np.int64)
    for b in range(n_b - 1, -1, -1):
        first[col_cell[off + b * pitch]] = b
    for c in range(n_cell_cols - 1, -1, -1):
        first[c] = min(first[c], first[c + 1])
    outside = 0
    for a in range(sums.shape[0]):
        i = off + a * pitch
        c0, c1, c2, c3 = _row_field(poly, (i + 0.5) / n_rows - 0.5, fix_w)
        _fill_shifts(shift, lattice_p, 0, 1, n_b, c0, c1, c2, c3)
        row_sums = sums[a]
        counts = row_counts[i]
        for c in range(n_cell_cols):
            n_a = 0
            n_bb = 0
            n_odd = 0
            # plain table reads (branch-free: an outside point's -1 or a clipped sum reads
            # some entry, then counts as 0) ...
            for b in range(first[c], first[c + 1]):
                acc = row_sums[b]
                # (| and a product, not `or` and a branch: the loop vectorises)
                odd = np.int64((acc < 0) | (acc >= SAT_FLAG))
                label = lut[_lut_index(acc, o1, o2, o3, shift[b])] * (1 - odd)
                n_a += label & 1
                n_bb += label >> 1
                n_odd += odd
            # ... then the outside and clipped points of the cell, if any
            if n_odd > 0:
                bx = ox + (i + 0.5) * cx + 0.5 * ax
                by = oy + (i + 0.5) * cy + 0.5 * ay
                for b in range(first[c], first[c + 1]):
                    acc = row_sums[b]
                    if acc < 0:
                        outside += 1
                    elif acc >= SAT_FLAG:
                        j = off + b * pitch
                        label = _clipped_label(img, int(by + j * ay), int(bx + j * ax), packed,
                                               lut, o1, o2, o3, shift[b], d)
                        n_a += label & 1
                        n_bb += label >> 1
            counts[c, 0] += n_a
            counts[c, 1] += n_bb
    return outside


@njit(**JIT)
def profile_crossing(profile, t, search_px, window, drop_fraction, tail_fraction):
    """``tube._crossing_py`` compiled: ``(True, edge offset [px])``, or ``(False, 0.0)`` when the
    profile holds no texture edge (same arithmetic, same result to the bit)."""
    n = t.size
    n_far = 0
    for k in range(n):
        if t[k] >= search_px / 2:
            n_far += 1
    if n_far == 0:
        return False, 0.0
    far = np.empty(n_far)
    n_far = 0
    for k in range(n):
        if t[k] >= search_px / 2:
            far[n_far] = profile[k]
            n_far += 1
    floor = np.median(far)
    threshold = floor + max(3.0, 0.5 * floor)
    start = -1
    for k in range(n):
        if t[k] < 0 and (start < 0 or profile[k] > profile[start]):
            start = k
    if start < 0 or profile[start] < threshold + 3.0:
        return False, 0.0
    dt = t[1] - t[0]
    back = int(round(window / dt))
    k = start
    while k + 1 < n and profile[k + 1] >= threshold:
        k += 1
    if k + 1 >= n:
        return False, 0.0
    drop = start
    tail = tail_fraction * profile[start]
    while drop < k:
        inner = profile[drop]
        for q in range(max(0, drop + 1 - back), drop + 1):
            inner = max(inner, profile[q])
        if profile[drop + 1] < tail or profile[drop + 1] < drop_fraction * inner:
            break
        drop += 1
    if k - drop > back:
        k = drop
    near = profile[k]
    for q in range(max(0, k - back), k + 1):
        near = max(near, profile[q])
    mid = 0.5 * (floor + near)
    j = k
    while j > start and profile[j] < mid:
        j -= 1
    f = (profile[j] - mid) / max(profile[j] - profile[j + 1], 1e-12)
    return True, t[j] + min(max(f, 0.0), 1.0) * dt


@njit(**JIT)
def label_areas(labels, out):
    """Pixels per label of an int32 label image (``cv2.connectedComponents``): ``out[k]``
    += the count of label k > 0 (``out`` zeroed, one entry per label; the background's
    ``out[0]`` is left alone: counting it serialises on one entry); returns 0."""
    for i in range(labels.shape[0]):
        row = labels[i]
        for j in range(labels.shape[1]):
            if row[j] != 0:
                out[row[j]] += 1
    return 0


_FACE_BINS = 4096          # histogram bins of the median search in :func:`lit_face`
_FACE_W = (-16.0, 8.0)     # their range of log brightness (beyond it: the end bins) [-]


@njit(**JIT)
def _face_bin(v):
    """Histogram bin of a log brightness ``v`` (monotonic: order-preserving)."""
    b = int((v - _FACE_W[0]) * ((_FACE_BINS - 1) / (_FACE_W[1] - _FACE_W[0])))
    return min(max(b, 0), _FACE_BINS - 1)


@njit(**JIT)
def lit_face(lab, k, w, face):
    """Lit-face mask of colour ``k``: ``face = (lab == k) & (w >= median(w[lab == k]))``
    (uint8 0/1, ``np.median``'s value: the mean of the two middle values, in float32, for an
    even count), written when colour ``k`` has at least 20 pixels; returns that count.

    The median is selected exactly: a histogram of ``_FACE_BINS`` bins finds the bins of the
    middle ranks, and only those bins' values are sorted.
    """
    n = 0
    hist = np.zeros(_FACE_BINS, dtype=np.int64)
    for i in range(lab.shape[0]):
        for j in range(lab.shape[1]):
            if lab[i, j] == k:
                n += 1
                hist[_face_bin(w[i, j])] += 1
    if n < 20:
        return n
    # bins holding the ranks (n - 1) // 2 and n // 2 (0-based), and the ranks before them
    r1 = (n - 1) // 2
    r2 = n // 2
    b1 = -1
    b2 = -1
    below = 0
    before = 0
    for b in range(_FACE_BINS):
        if b1 < 0 and below + hist[b] > r1:
            b1 = b
            before = below
        if below + hist[b] > r2:
            b2 = b
            break
        below += hist[b]
    picked = np.empty(hist[b1:b2 + 1].sum(), dtype=np.float32)
    m = 0
    for i in range(lab.shape[0]):
        for j in range(lab.shape[1]):
            if lab[i, j] == k:
                b = _face_bin(w[i, j])
                if b1 <= b <= b2:
                    picked[m] = w[i, j]
                    m += 1
    chosen = np.sort(picked)
    level = chosen[r1 - before]
    if r2 != r1:
        level = np.float32(np.float32(chosen[r1 - before] + chosen[r2 - before])
                           / np.float32(2.0))
    for i in range(lab.shape[0]):
        for j in range(lab.shape[1]):
            face[i, j] = 1 if lab[i, j] == k and w[i, j] >= level else 0
    return n


@njit(**JIT)
def strided_grey(img, step, scale, out):
    """Grey of every ``step``-th pixel of every ``step``-th row, in one pass:
    ``out[i, j] = (c0 + c1 + c2) * scale`` of pixel ``(i step, j step)``, float32 arithmetic
    as NumPy's ``astype(float32)``, ``+=``, ``*=`` (a float64 image's sums in float64, then
    float32). ``out`` (ceil(H / step), ceil(W / step)) float32; returns 0."""
    s = np.float32(scale)
    for i in range(out.shape[0]):
        row = img[i * step]
        for j in range(out.shape[1]):
            v = np.float32(row[j * step, 0])
            v = np.float32(v + row[j * step, 1])
            v = np.float32(v + row[j * step, 2])
            out[i, j] = np.float32(v * s)
    return 0


@njit(**JIT)
def segment_levels(vals, n_seg, quantile, full_scale, mean, dark):
    """Mean grey and a dark grey level (the ``quantile`` point, to 1/256 of ``full_scale``)
    over positions, per segment; grey is the mean of the channels.

    Parameters
    ----------
    vals : (n_t, n_pos, C) uint8, uint16 or float32
        Samples along lines (rows) at positions (columns); ``n_pos`` a multiple of ``n_seg``.
    n_seg : int
    quantile : float
        In [0, 1].
    full_scale : float
        The samples' white (255, 65535 or 1).
    mean, dark : (n_t, n_seg) float64
        Outputs [the samples' units].
    """
    n_t, n_pos, n_ch = vals.shape
    m = n_pos // n_seg
    counts = np.empty(256, np.int64)
    to_bin = 256.0 / full_scale
    rank = quantile * (m - 1)
    for a in range(n_t):
        for g in range(n_seg):
            total = 0.0
            counts[:] = 0
            for k in range(g * m, (g + 1) * m):
                v = 0.0
                for c in range(n_ch):
                    v += float(vals[a, k, c])
                v /= n_ch
                total += v
                counts[min(255, max(0, int(v * to_bin)))] += 1
            mean[a, g] = total / m
            seen = 0
            for level in range(256):
                seen += counts[level]
                if seen > rank:
                    dark[a, g] = (level + 0.5) / to_bin
                    break


def _integer_samples(vals):
    """Whether ``vals`` holds integers (compiled: a constant of the dtype)."""
    return vals.dtype.kind in "ui"


@overload(_integer_samples, jit_options=dict(nogil=True, cache=True))
def _integer_samples_jit(vals):
    integer = isinstance(vals.dtype, types.Integer)
    return lambda vals: integer


@njit(**JIT)
def _channel_sums(row, lo, hi, zero):
    """Sums and sums of squares of the three channels of the samples ``row[lo:hi]``, in
    ``zero``'s type (``np.int64(0)``: exact for integer samples; ``0.0``: float64, in
    position order), as float64: (r, r^2, g, g^2, b, b^2)."""
    r1 = r2 = g1 = g2 = b1 = b2 = zero
    for k in range(lo, hi):
        v0 = row[k, 0] + zero
        v1 = row[k, 1] + zero
        v2 = row[k, 2] + zero
        r1 += v0
        r2 += v0 * v0
        g1 += v1
        g2 += v1 * v1
        b1 += v2
        b2 += v2 * v2
    return float(r1), float(r2), float(g1), float(g2), float(b1), float(b2)


_THIRDS = np.arange(3 * 255 + 1) / 3.0   # a uint8 sample's channel sum / 3


@njit(**JIT)
def _mean_grey(row, lo, hi, exact):
    """Mean grey of the samples ``row[lo:hi]`` as :func:`segment_levels` adds it (a float32
    sample's float() stays float32); for integer samples the channel sum is exact, its
    third a table look-up below 766."""
    level = 0.0
    for k in range(lo, hi):
        if exact:
            total = np.int64(row[k, 0]) + np.int64(row[k, 1]) + np.int64(row[k, 2])
            level += _THIRDS[total] if total < _THIRDS.size else float(total) / 3
        else:
            v = 0.0
            v += float(row[k, 0])
            v += float(row[k, 1])
            v += float(row[k, 2])
            level += v / 3
    return level / (hi - lo)


@njit(**JIT)
def segment_std(vals, n_seg, out, grey):
    """Standard deviation over positions, channels summed in quadrature, per segment; and
    the mean grey (mean of the channels) as :func:`segment_levels` has it, to the bit.

    Parameters
    ----------
    vals : (n_t, n_pos, C) uint8, uint16 or float32
        Samples along lines (rows) at positions (columns); ``n_pos`` a multiple of ``n_seg``.
    n_seg : int
        Equal runs of positions.
    out : (n_t, n_seg) float64
        Output: ``sqrt(sum_c var_c)`` over each run's positions (float64 sums).
    grey : (n_t, n_seg) float64, or shape (0, 0)
        Output, with three channels (else not written): the mean grey [the samples' units].
    """
    n_t, n_pos, n_ch = vals.shape
    m = n_pos // n_seg
    if n_ch == 3:
        # the three channels in one walk over the positions (six independent sums; each
        # channel's sums in the same order as below, so the same result to the bit); integer
        # samples' sums are integers below 2**53, exact in float64 in any order: summed as
        # int64 (the same values, faster)
        want_grey = grey.shape[0] > 0
        exact = _integer_samples(vals)
        for a in range(n_t):
            row = vals[a]
            for g in range(n_seg):
                if exact:
                    r1, r2, g1, g2, b1, b2 = _channel_sums(row, g * m, (g + 1) * m, np.int64(0))
                else:
                    r1, r2, g1, g2, b1, b2 = _channel_sums(row, g * m, (g + 1) * m, 0.0)
                if want_grey:
                    grey[a, g] = _mean_grey(row, g * m, (g + 1) * m, exact)
                total = 0.0
                mean = r1 / m
                total += max(r2 / m - mean * mean, 0.0)
                mean = g1 / m
                total += max(g2 / m - mean * mean, 0.0)
                mean = b1 / m
                total += max(b2 / m - mean * mean, 0.0)
                out[a, g] = math.sqrt(total)
        return
    for a in range(n_t):
        for g in range(n_seg):
            total = 0.0
            for c in range(n_ch):
                s1 = 0.0
                s2 = 0.0
                for k in range(g * m, (g + 1) * m):
                    v = float(vals[a, k, c])
                    s1 += v
                    s2 += v * v
                mean = s1 / m
                total += max(s2 / m - mean * mean, 0.0)
            out[a, g] = math.sqrt(total)


@njit(**JIT)
def line_maps(t, s, start_x, start_y, dir_x, dir_y, normal_x, normal_y, map_x, map_y):
    """``cv2.remap``'s maps of lines parallel to a side, x and y in one pass:
    ``map[a, k] = float32(t[a] normal) + float32(start - 0.5 + s[k] dir)`` in float32 (the
    float64 terms rounded to float32 first, as ``np.add.outer`` of the ``astype(float32)``
    vectors has it; pixel centres are at integer + 0.5, remap's coordinate i is the centre
    of pixel i). ``t`` (n_t,) offsets and ``s`` (n_pos,) positions float64 [px]; ``map_*``
    (n_t, n_pos) float32; returns 0."""
    pos_x = np.empty(s.size, np.float32)
    pos_y = np.empty(s.size, np.float32)
    for k in range(s.size):
        pos_x[k] = start_x - 0.5 + s[k] * dir_x
        pos_y[k] = start_y - 0.5 + s[k] * dir_y
    for a in range(map_x.shape[0]):
        off_x = np.float32(t[a] * normal_x)
        off_y = np.float32(t[a] * normal_y)
        for k in range(s.size):
            map_x[a, k] = off_x + pos_x[k]
            map_y[a, k] = off_y + pos_y[k]
    return 0


@njit(**JIT)
def interp_columns(x, xp, fp, out):
    """``out[:, j] = np.interp(x, xp, fp[:, j])`` for every column, NumPy's arithmetic to the
    bit (its slopes, a node's own value at the node, the last value at and past the last
    node). ``x`` (n,) and ``xp`` (m,) increasing float64 with ``xp[0] <= x``; ``fp`` (m, c),
    ``out`` (n, c) float64; returns 0."""
    m = xp.size
    for j in range(fp.shape[1]):
        q = 0
        for i in range(x.size):
            v = x[i]
            while q + 1 < m and xp[q + 1] <= v:
                q += 1
            if q == m - 1 or xp[q] == v:
                out[i, j] = fp[q, j]
            else:
                slope = (fp[q + 1, j] - fp[q, j]) / (xp[q + 1] - xp[q])
                out[i, j] = slope * (v - xp[q]) + fp[q, j]
                if np.isnan(out[i, j]):
                    out[i, j] = slope * (v - xp[q + 1]) + fp[q + 1, j]
                    if np.isnan(out[i, j]) and fp[q, j] == fp[q + 1, j]:
                        out[i, j] = fp[q, j]
    return 0

@njit(**JIT)
def texture_std(mean, mean2, std):
    """Local standard deviation from local means of the grey and its square:
    ``std = sqrt(max(mean2 - mean * mean, 0))`` in float32 as NumPy's ufuncs compute it.
    All (H, W) float32; returns 0."""
    zero = np.float32(0.0)
    for i in range(std.shape[0]):
        for j in range(std.shape[1]):
            m = mean[i, j]
            std[i, j] = np.sqrt(max(np.float32(mean2[i, j] - np.float32(m * m)), zero))
    return 0


@njit(**JIT)
def texture_levels(std, scale, levels):
    """``levels = clip(std * scale, 0, 255).astype(uint8)`` with ``scale`` rounded to float32
    first, as NumPy has a float32 array times a Python float. ``std`` (H, W) float32,
    ``levels`` (H, W) uint8; returns 0."""
    s = np.float32(scale)
    for i in range(std.shape[0]):
        for j in range(std.shape[1]):
            levels[i, j] = min(max(np.float32(std[i, j] * s), np.float32(0.0)), np.float32(255.0))
    return 0


@njit(**JIT)
def profile_crossings(profiles, t, search_px, window, drop_fraction, tail_fraction, found,
                      edge):
    """:func:`profile_crossing` of each column of ``profiles`` (n_t, n_seg): ``found[j]``
    (bool) and ``edge[j]`` [px] (0 when not found)."""
    for j in range(profiles.shape[1]):
        found[j], edge[j] = profile_crossing(profiles[:, j], t, search_px, window,
                                             drop_fraction, tail_fraction)


@njit(**JIT)
def wall_edges(t, std, mean, dark, found, edge, far, gap_match, wall_step, band_texture,
               wall_found, wall):
    """The tube finder's wall rule (``tube._wall_edges``) for every segment ``j`` with
    ``found[j]``: ``wall_found[j]`` and the wall's offset ``wall[j]`` [px].

    Parameters
    ----------
    t : (n_t,) float64
        Line offsets [px], increasing.
    std, mean, dark : (n_t, n_seg) float64
        Per line and segment: texture, mean grey and dark level (``dark`` needed on the
        lines 1-8 px inside each edge only) [grey levels].
    found, edge : (n_seg,) bool, float64
        The texture's end per segment (where found) [px].
    far : float
        The surroundings' texture is the median of the lines' at offsets ``t >= far`` [px].
    gap_match, wall_step, band_texture : float
        ``tube._GAP_MATCH``, ``_WALL_STEP``, ``_BAND_TEXTURE``.
    wall_found, wall : (n_seg,) bool, float64
        Output.
    """
    n = t.size
    column = np.empty(n)
    for j in range(std.shape[1]):
        wall_found[j] = False
        wall[j] = 0.0
        if not found[j]:
            continue
        e = edge[j]
        # the lines 1-8 px inside the edge: their most texture and darkest level; the
        # first line beyond e + 0.5
        n_inside = 0
        top = 0.0
        gaps = 0.0
        for k in range(n):
            if t[k] < e - 1.0 and t[k] >= e - 8.0:
                if n_inside == 0 or std[k, j] > top:
                    top = std[k, j]
                if n_inside == 0 or dark[k, j] < gaps:
                    gaps = dark[k, j]
                n_inside += 1
        first = n
        for k in range(n):
            if t[k] > e + 0.5:
                first = k
                break
        if n_inside == 0 or n - first < 2 or first == 0:
            continue
        m = 0
        for k in range(n):
            if t[k] >= far:
                column[m] = std[k, j]
                m += 1
        floor = np.median(column[:m])     # the surroundings' texture (tube._crossing_py's)
        faint = max(floor + max(3.0, 0.5 * floor), band_texture * top)
        for k in range(first, n):
            if t[k - 1] > e + 0.5 and abs(mean[k - 1, j] - gaps) <= gap_match and \
                    abs(mean[k, j] - mean[k - 1, j]) >= wall_step / 2 and \
                    abs(mean[min(k + 1, n - 1), j] - mean[k - 1, j]) >= wall_step:
                # the step (sharp: half of it within one line): halfway between the band's
                # last line and the wall 2 lines on
                band = mean[k - 1, j]
                outer = mean[min(k + 2, n - 1), j]
                mid = 0.5 * (band + outer)
                lo = mean[k - 1, j] - mid
                hi = mean[k, j] - mid
                f = lo / (lo - hi) if lo != hi else 0.5
                wall_found[j] = True
                wall[j] = t[k - 1] + min(max(f, 0.0), 1.0) * (t[k] - t[k - 1])
                break
            if t[k] > e + 1.5 and (abs(mean[k, j] - gaps) > gap_match or std[k, j] > faint):
                break   # past the edge's blurred tail: not the gaps' look


_RANK_BINS = 1024   # histogram bins of a pass of :func:`rank_pair`
_RANK_SORT = 256    # a bin with at most this many values is sorted


@njit(**JIT)
def rank_pair(values, mask, pick, k, out):
    """The ``k``-th and ``k + 1``-th smallest (0-based; the ``k``-th again past the last) of
    the selected ``values``, exactly (``np.partition``'s values): ``out[0]``, ``out[1]``.

    Parameters
    ----------
    values : (H, W) float32 (any strides), no NaN
    mask : (H, W) bool, or any shape when ``pick`` < 0
        Selects the values where ``mask == pick``; all of them when ``pick`` < 0.
    pick : int
    k : int
        In [0, count of the selected values).
    out : (2,) float64
        Output.

    The selected values are copied once; a histogram of ``_RANK_BINS`` order-preserving
    bins over their range finds the rank's bin, whose values are moved to the front (the
    smallest value above it noted for the next rank), and so on until a bin holds one value
    or few enough to sort.
    """
    held = np.empty(values.size, values.dtype)
    n = 0
    lo = np.inf
    hi = -np.inf
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if pick < 0 or mask[i, j] == pick:
                v = values[i, j]
                held[n] = v
                lo = min(lo, float(v))
                hi = max(hi, float(v))
                n += 1
    hist = np.empty(_RANK_BINS, np.int64)
    m = n          # held[:m] are the candidates, in [lo, hi], holding ranks below .. + m - 1
    below = 0
    above = np.inf   # the smallest value above the candidates
    while lo < hi and m > _RANK_SORT:
        base = lo
        scale = (_RANK_BINS - 1) / (hi - lo)
        hist[:] = 0
        for q in range(m):
            hist[min(int((float(held[q]) - base) * scale), _RANK_BINS - 1)] += 1
        b = 0
        while below + hist[b] <= k:
            below += hist[b]
            b += 1
        # the bin's values to the front (the bins preserve order: the ranks under it are
        # counted in ``below``, the values over it are larger than all of its own)
        kept = 0
        lo = np.inf
        hi = -np.inf
        for q in range(m):
            v = float(held[q])
            c = min(int((v - base) * scale), _RANK_BINS - 1)
            if c == b:
                held[kept] = held[q]
                kept += 1
                lo = min(lo, v)
                hi = max(hi, v)
            elif c > b:
                above = min(above, v)
        m = kept
    if lo == hi:
        # all candidates equal
        out[0] = lo
        out[1] = lo if (k + 1 < below + m or k + 1 >= n) else above
    else:
        ranked = np.sort(held[:m])
        q = k - below
        out[0] = ranked[q]
        out[1] = ranked[q + 1] if q + 1 < m else (out[0] if k + 1 >= n else above)


@njit(**JIT)
def _chroma_score(means, precisions_u, log_norms_u, k, x0, x1):
    """Log density of component ``k``'s chromaticity marginal at (u1, u2) = (x0, x1)."""
    d0 = x0 - means[k, 0]
    d1 = x1 - means[k, 1]
    pu = precisions_u[k]
    return log_norms_u[k] - 0.5 * (pu[0, 0] * d0 * d0 + pu[1, 1] * d1 * d1
                                   + 2.0 * pu[0, 1] * d0 * d1)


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
                    if classes[k] != 0:
                        top = max(top, _chroma_score(means, precisions_u, log_norms_u, k, x0, x1))
                for k in range(k_count):
                    if classes[k] == 0:
                        continue
                    p = math.exp(_chroma_score(means, precisions_u, log_norms_u, k, x0, x1) - top)
                    if classes[k] == 1:
                        ma += p
                    else:
                        mb += p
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
