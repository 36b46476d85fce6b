"""Photograph -> intensity of segregation: find the tube, classify, count per cell, Eq. 13.

:func:`measure_image` is the orchestration; the pieces are :mod:`rockrotate.tube` (geometry),
:mod:`rockrotate.segment` (colour model), :mod:`rockrotate.kernels` (one fused pass that
classifies tube-frame pixels through a look-up table and counts them per cell, without warping
the image), :mod:`rockrotate.grid` (cells) and :mod:`rockrotate.mixing` (indices).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError
from .grid import cell_index
from .mixing import (MIN_BEAD_FRACTION, concentrations, fraction_a, intensity_of_segregation,
                     lacey_index, useful_cells)
from .segment import ColourModel, _Sample, _bits, _design, fit_field, fit_samples, log_table
from .segment import N_U, N_W, U_HI, U_LO, W_HI, W_LO, lookup_table, poly_matrix
from .threads import POOL, shared_map
from .tube import TubeGeometry, find_tube, tube_from_roi

__all__ = ["measure_image", "ImageMeasurement", "classify_tube_frame"]

SAMPLE_PIXELS = 8_000   # tube pixels drawn to fit the colour model [-]
CONTEXT_PX = 3           # default probe distance of the dark-bead highlight rule [px]
_SIZE_WINDOWS = 3        # tube windows used to tell the small beads from the large ones,
SIZE_WINDOW_PX = 80_000  # each about this many pixels [px]
SIZE_WINDOW_MIN_WIDTH = 32   # and at least this many columns wide [px],
SIZE_WIDEN = 4           # this many times wider if no colour shows 5 whole faces in one
PITCH_PER_RADIUS = 2.0   # the counting lattice's pitch is at most the small beads' radius / 2
MIN_CELL_POINTS = 12_000  # and leaves a cell at least this many lattice points [-]
MAX_PITCH = 4            # coarsest counting lattice [px]
AHEAD_MAX_POINTS = 1_200_000  # a count run ahead on one worker beside the size check has at
                              # most this many lattice points (the camera frame's 1.0 M at
                              # pitch 3, ~5 ms); a larger one waits for both cores after it
# the axes of every colour table (segment.lookup_table): (u_lo, u bins per unit, w_lo, w bins
# per unit); they fix the packed per-value tables, so a count can start before the model
LUT_AXES = (U_LO, N_U / (U_HI - U_LO), W_LO, N_W / (W_HI - W_LO))


@dataclass(frozen=True)
class ImageMeasurement:
    """Result of :func:`measure_image` for one photograph.

    Attributes
    ----------
    intensity_of_segregation : float
        I_s (Eq. 13) [-].
    fraction_a : float
        Bead pixels of colour A over all bead pixels in the tube region [-].
    lacey : float
        Lacey index with infinite particles per cell (``mixing.lacey_index``) [-].
    cells_used : int
        Useful cells N.
    concentrations : ndarray of shape (R, C)
        C_i [-]; NaN exactly where ``useful`` is False.
    useful : ndarray of shape (R, C), bool
    count_a, count_b : ndarray of shape (R, C), int64
        Bead pixels of A and B per cell [px]: the counting lattice's points times
        ``count_pitch ** 2`` (every pixel at pitch 1).
    grid : (int, int)
        (rows, cols).
    tube : TubeGeometry
        Tube interior in the analysed image (``corners_xy``, ``angle_deg``).
    scale : float
        Analysed size over stored size [-].
    model : ColourModel
        Colour model used.
    labels : ndarray of shape (height_px, length_px), uint8, or None
        Tube-frame label image (0 neither, 1 A, 2 B), when asked for.
    path : str or None
        Source file, if the image came from one.
    illumination : tuple of float
        Coefficients of the fitted log-illumination field over the tube frame
        (``segment`` polynomial terms), to reproduce the classification.
    count_pitch : int
        Pitch of the counting lattice [px]: the counts are of every ``count_pitch``-th pixel
        of every ``count_pitch``-th tube row (:func:`count_pitch`); 1 counts every pixel.
    """

    intensity_of_segregation: float
    fraction_a: float
    lacey: float
    cells_used: int
    concentrations: NDArray[np.float64]
    useful: NDArray[np.bool_]
    count_a: NDArray[np.int64]
    count_b: NDArray[np.int64]
    grid: tuple[int, int]
    tube: TubeGeometry
    scale: float = 1.0
    model: ColourModel | None = field(default=None, repr=False)
    labels: NDArray[np.uint8] | None = field(default=None, repr=False)
    path: str | None = None
    illumination: tuple = field(default=(), repr=False)
    count_pitch: int = 1

    def to_dict(self) -> dict:
        """JSON-ready dictionary (NaN as None)."""
        conc = [[None if not np.isfinite(v) else float(v) for v in row]
                for row in np.atleast_2d(self.concentrations)]
        return dict(path=self.path, intensity_of_segregation=float(self.intensity_of_segregation),
                    fraction_a=float(self.fraction_a), lacey=float(self.lacey),
                    cells_used=int(self.cells_used), grid=list(self.grid),
                    concentrations=conc, count_a=self.count_a.tolist(),
                    count_b=self.count_b.tolist(), useful=self.useful.tolist(),
                    tube=self.tube.to_dict(), scale=float(self.scale),
                    count_pitch=int(self.count_pitch),
                    colour_a=self.model.colour_a if self.model else None,
                    colour_b=self.model.colour_b if self.model else None)


# --------------------------------------------------------------------------- loading
def _as_rgb(image) -> tuple[NDArray, str | None]:
    """Array or path -> RGB uint8/uint16 array (never a modified input) and the path."""
    if isinstance(image, (str, os.PathLike)):
        from .io.images import read_image

        return read_image(image), str(image)
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[:, :, :3]
    elif arr.ndim == 3 and arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise RockrotateError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got shape "
                              f"{np.shape(image)}")
    if arr.shape[0] < 8 or arr.shape[1] < 8:
        raise RockrotateError(f"image is {arr.shape[1]}x{arr.shape[0]} px, too small "
                              f"(need at least 8 px a side)")
    if arr.dtype not in (np.uint8, np.uint16):
        from skimage.util import img_as_float32

        f = img_as_float32(arr)
        if not np.all(np.isfinite(f)):
            raise RockrotateError("image holds NaN or infinite values")
        arr = np.round(np.clip(f, 0.0, 1.0) * 65535.0).astype(np.uint16)
    return arr, None


def _load(image, scale: float, order: str = "rgb") -> tuple[NDArray, str | None]:
    """The image to analyse at ``scale``, and its path; a file is read in channel ``order``
    (an array always comes back RGB)."""
    if not (0.0 < scale <= 1.0):
        raise RockrotateError(f"scale must be in (0, 1], got {scale!r}")
    if isinstance(image, (str, os.PathLike)):
        from .io.images import read_image

        reduce = int(round(1 / scale)) if scale in (0.5, 0.25, 0.125) else 1
        rgb, path = read_image(image, reduce=reduce, order=order), str(image)
        if reduce > 1:
            return rgb, path
    else:
        rgb, path = _as_rgb(image)
    if scale != 1.0:
        import cv2

        h, w = rgb.shape[:2]
        size = (max(8, int(round(w * scale))), max(8, int(round(h * scale))))
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    return rgb, path


@dataclass
class _Prepared:
    rgb: NDArray
    name: str
    path: str | None
    tube: TubeGeometry
    sample: _Sample
    order: str = "rgb"   # channel order of ``rgb``


def _prepare(image, *, roi, scale) -> _Prepared:
    # a file stays in OpenCV's BGR: the kernel's per-channel tables take any order
    order = "bgr" if isinstance(image, (str, os.PathLike)) else "rgb"
    rgb, path = _load(image, scale, order)
    name = path or "image"
    if roi is not None:
        roi_scaled = roi if scale == 1.0 else [int(round(v * scale)) for v in roi]
        tube = tube_from_roi(roi_scaled, rgb.shape)
    else:
        tube = find_tube(rgb, name=name)
    return _Prepared(rgb=rgb, name=name, path=path, tube=tube,
                     sample=_draw_sample(rgb, tube, name, order), order=order)


def _draw_sample(rgb, tube: TubeGeometry, name: str, order: str = "rgb") -> _Sample:
    """Tube pixels on a regular tube-frame lattice, unclipped and inside the image: their
    features and illumination design (``kernels.sample_features``)."""
    from .kernels import sample_features

    n_rows, n_cols = tube.shape
    step = max(1.0, math.sqrt(n_rows * n_cols / SAMPLE_PIXELS))
    i = np.arange(step / 2, n_rows, step)
    j = np.arange(step / 2, n_cols, step)
    o, a, c = tube.origin_xy, tube.along_xy, tube.across_xy
    frame = np.array([o[0], o[1], a[0], a[1], c[0], c[1]], dtype=np.float64)
    feat = np.empty((i.size * j.size, 3))
    rc = np.empty((i.size * j.size, 2))
    bits = _bits(rgb.dtype)
    n = sample_features(rgb, i, j, frame, (1 << bits) - 1, order == "bgr", log_table(bits),
                        feat, rc)
    if n < 50:
        raise RockrotateError(f"{name}: the tube region holds too few usable pixels "
                              f"({n}) to fit a colour model")
    feat, rc = feat[:n], rc[:n]
    design = _design(np.stack([rc[:, 1] / n_cols - 0.5, rc[:, 0] / n_rows - 0.5], axis=1))
    return _Sample(feat=feat, design=design, coef=np.zeros(design.shape[1]))


# --------------------------------------------------------------------------- classification
def classify_tube_frame(rgb, tube: TubeGeometry, model: ColourModel, coef, *,
                        grid=(1, 1), labels: bool = False, brightness: bool = False,
                        order: str = "rgb", pitch: int = 1, serial: bool = False,
                        sums=None):
    """Classify every tube-frame pixel (one Numba pass) and count A and B per cell.

    Parameters
    ----------
    rgb : ndarray (H, W, 3), uint8 or uint16
    tube : TubeGeometry
    model : ColourModel
    coef : ndarray
        Illumination field coefficients (``segment`` polynomial terms).
    grid : (rows, cols)
    labels : bool
        Also return the tube-frame label image.
    brightness : bool
        Also return (after the labels) the illumination-corrected log brightness image.
    order : {"rgb", "bgr"}
        Channel order of ``rgb`` (``"bgr"``: OpenCV's, classified without a channel swap).
    pitch : int
        Counting lattice [px]: count every ``pitch``-th pixel of every ``pitch``-th tube row
        (``kernels.classify_tube``); the label image keeps every pixel.
    serial : bool
        Classify on the calling thread alone (``kernels.classify_tube_serial``, the same
        result): for a worker thread while another runs a parallel kernel.
    sums : ndarray, optional
        The lattice's packed sums (:func:`lattice_sums`, same tube and ``pitch``): the count
        finished from them (``kernels.count_lattice``, serial, the same counts); not with
        ``labels`` nor a dark colour's context rule.

    Returns
    -------
    count_a, count_b : ndarray of shape (rows, cols), int64
    label_image : ndarray of shape tube.shape, uint8, or None
    """
    from .kernels import classify_tube, classify_tube_serial, count_lattice

    rows, cols = grid
    row_cell, col_cell = cell_index(tube.shape, grid)
    lut, axes = lookup_table(model)
    packed, offsets, fix_w = _packed_tables(8 if rgb.dtype == np.uint8 else 16, tuple(axes),
                                            order)
    o, a, c = tube.origin_xy, tube.along_xy, tube.across_xy
    frame = np.array([o[0], o[1], a[0], a[1], c[0], c[1], axes[3], axes[2]])
    row_counts = np.zeros((tube.height_px, cols, 2), dtype=np.int64)
    shape = tube.shape if labels else (1, 1)
    out = np.zeros(shape, dtype=np.uint8)
    bright = np.zeros(shape, dtype=np.float32)
    # [dark label, its highlights' brightness, probe distance]: the label 0 switches the
    # dark-bead rules off; the distance also serves the clipped-pixel rule
    context = np.array([0, 0, int(model.context_px or CONTEXT_PX)], dtype=np.int64)
    if model.dark_floor is not None:
        # same-hue pair (e.g. black and white): highlights on the dark beads by context
        context = np.array([int(model.dark_floor[0]),
                            int(math.floor((float(model.dark_floor[2]) - axes[2]) * fix_w + 0.5)),
                            int(model.context_px or CONTEXT_PX)], dtype=np.int64)
    if sums is not None:
        if labels or context[0] != 0 or tuple(axes) != LUT_AXES:
            raise RockrotateError("classify_tube_frame: sums count without labels, without "
                                  f"a context rule and on the axes {LUT_AXES} only")
        status = count_lattice(rgb, sums, packed, frame, poly_matrix(coef), _flat_lut(lut),
                               offsets, row_cell, col_cell, row_counts, int(context[2]),
                               int(pitch))
    else:
        kernel = classify_tube_serial if serial else classify_tube
        status = kernel(rgb, packed, frame, poly_matrix(coef), _flat_lut(lut), offsets,
                        row_cell, col_cell, row_counts, out, bool(labels), bright, context,
                        int(pitch))
    if status < 0:
        raise RockrotateError(f"colour look-up table of shape {lut.shape} does not fit the "
                              f"classification kernel")
    edges = np.r_[0, np.flatnonzero(np.diff(row_cell)) + 1]
    counts = np.add.reduceat(row_counts, edges, axis=0)
    if brightness:
        return counts[..., 0], counts[..., 1], out, bright
    return counts[..., 0], counts[..., 1], (out if labels else None)


def lattice_sums(rgb, tube: TubeGeometry, pitch: int, order: str = "rgb") -> NDArray:
    """The counting lattice's packed channel sums (``kernels.lattice_sums``): the part of the
    count that needs no colour model, for :func:`classify_tube_frame` ``sums``."""
    from .kernels import lattice_sums as kernel

    packed = _packed_tables(8 if rgb.dtype == np.uint8 else 16, LUT_AXES, order)[0]
    o, a, c = tube.origin_xy, tube.along_xy, tube.across_xy
    frame = np.array([o[0], o[1], a[0], a[1], c[0], c[1], LUT_AXES[3], LUT_AXES[2]])
    off = pitch // 2
    sums = np.empty(((tube.height_px - off + pitch - 1) // pitch,
                     (tube.length_px - off + pitch - 1) // pitch), dtype=np.int64)
    kernel(rgb, packed, frame, tube.height_px, tube.length_px, int(pitch), sums)
    return sums


def _flat_lut(lut: NDArray[np.uint8]) -> NDArray[np.int32]:
    """The LUT as the kernel reads it: flat int32 (gathered loads), cached per table."""
    key = id(lut)
    hit = _FLAT_LUTS.get(key)
    if hit is None or hit[0] is not lut:
        hit = (lut, np.ascontiguousarray(lut, dtype=np.int32).ravel())
        if len(_FLAT_LUTS) >= 8:
            _FLAT_LUTS.clear()
        _FLAT_LUTS[key] = hit
    return hit[1]


_FLAT_LUTS: dict = {}


@functools.lru_cache(maxsize=8)
def _packed_tables(bits: int, axes: tuple, order: str = "rgb"):
    """Per raw value of each image channel, the packed fixed-point LUT-coordinate terms of
    ``kernels.classify_tube`` (rows in the image's channel ``order``), the field offsets
    and the fixed-point w bins per unit of w."""
    from .kernels import FIELD_BITS, FIX_BITS, SAT_FLAG

    ltab = log_table(bits)
    u_lo, u_scale, w_lo, w_scale = axes
    one = float(1 << FIX_BITS)
    t0 = ltab * (u_scale / math.sqrt(2) * one)
    t1 = ltab * (u_scale / math.sqrt(6) * one)
    t2 = np.rint(ltab * (w_scale / 3.0 * one)).astype(np.int64)
    zero = np.zeros_like(t2)
    # (u1, u2, w) terms of a red, green and blue value: u1 = (l_r - l_g) / sqrt 2,
    # u2 = (l_r + l_g - 2 l_b) / sqrt 6, w = (l_r + l_g + l_b) / 3, in bins; rounded so that
    # a grey pixel's u1 and u2 stay exactly 0 (on a bin edge, as in floating point)
    r0, r1 = np.rint(t0), np.rint(t1)
    terms = {"r": (r0, r1, t2), "g": (-r0, r1, t2), "b": (zero, -2.0 * r1, t2)}
    bias = int(max(np.abs(np.asarray(v)).max() for f in terms.values() for v in f)) + 1
    if 3 * 2 * bias >= 1 << FIELD_BITS:
        raise RockrotateError(f"LUT axes {axes} overflow the {FIELD_BITS}-bit fields")
    packed = np.zeros((3, 1 << bits), dtype=np.int64)
    for row, channel in enumerate(order):
        f1, f2, f3 = (np.asarray(v, dtype=np.int64) + bias for v in terms[channel])
        packed[row] = (f1 << 2 * FIELD_BITS) | (f2 << FIELD_BITS) | f3
    packed[:, -1] += SAT_FLAG   # a clipped value: decided by its surroundings
    offsets = np.array([int(round(-u_lo * u_scale * one)) - 3 * bias,
                        int(round(-u_lo * u_scale * one)) - 3 * bias,
                        int(round(-w_lo * w_scale * one)) - 3 * bias], dtype=np.int64)
    packed.setflags(write=False)
    return packed, offsets, w_scale * one


def _lit_face_area(lab, k, w) -> tuple[float, int, int]:
    """Median area [px] of the lit faces of the beads of colour ``k`` in the label image
    ``lab``, how many whole faces were seen, and the colour's pixels.

    A bead is a shaded sphere: its lit face (pixels of its colour at least as bright as the
    colour's median, ``kernels.lit_face``) is one blob, separated from the neighbours' faces
    by their darker rims, so the blob area scales with the bead's cross-section whether or
    not beads of one colour touch; faces cut by the window's sides are left out (they would
    pull the median down). ``w`` is the log brightness, smoothed against sensor noise.
    """
    import cv2

    from .kernels import label_areas, lit_face

    face = np.empty(lab.shape, dtype=np.uint8)
    pixels = lit_face(lab, k, w, face)
    if pixels < 20:
        return float("nan"), 0, pixels
    # component areas by counting labels (a third of the time of the statistics call)
    n, comp = cv2.connectedComponents(face, connectivity=4, ltype=cv2.CV_32S)
    areas = np.zeros(n, dtype=np.int64)
    label_areas(comp, areas)
    # whole faces only: one cut by the window's first or last column is a part of a face
    areas[comp[:, 0]] = 0
    areas[comp[:, -1]] = 0
    areas = areas[1:]
    areas = np.sort(areas[areas >= 3])
    if areas.size == 0:
        return float("nan"), 0, pixels
    # area-weighted median: a large dark bead's lit face comes with thin rim fragments (a light
    # neighbour's blur) that outnumber the faces and pull the plain median down
    cumulative = np.cumsum(areas)
    return (float(areas[np.searchsorted(cumulative, 0.5 * cumulative[-1])]), int(areas.size),
            pixels)


def _window_tasks(window) -> list[tuple[NDArray, int, NDArray]]:
    """The (labels, colour, smoothed brightness) of colours A and B in one (labels,
    brightness) window, for :func:`_lit_face_area`."""
    import cv2

    lab, w = window
    w = cv2.GaussianBlur(w, (0, 0), 1.0)
    return [(lab, k, w) for k in (1, 2)]


def _size_windows(tube: TubeGeometry, widen: int = 1) -> list[tuple[int, int]]:
    """The bead-size check's tube windows: (first column, width), distinct, in order.

    Each is the tube's full height and ``SIZE_WINDOW_PX`` pixels (at least
    ``SIZE_WINDOW_MIN_WIDTH`` columns), ``widen`` times wider when beads are large.
    """
    width = max(SIZE_WINDOW_MIN_WIDTH, int(SIZE_WINDOW_PX / max(tube.height_px, 1)))
    width = min(tube.length_px, widen * width)
    starts = np.linspace(0, tube.length_px - width, _SIZE_WINDOWS).round().astype(int)
    return [(int(start), width) for start in np.unique(starts)]


def _classified_windows(model: ColourModel, prep: _Prepared, widen: int = 1) -> list:
    """The size-check windows' (labels, brightness), in order, each classified on its own by
    the serial kernel on the free threads (windows side by side, and beside a count that may
    run ahead on a worker)."""
    tube = prep.tube
    lookup_table(model)   # built here: its parallel kernel must not run on two threads at once

    def classify(window):
        start, width = window
        sub = TubeGeometry(origin_xy=tuple(tube.tube_to_image(np.array([0.0, start]))),
                           angle_deg=tube.angle_deg, length_px=width, height_px=tube.height_px)
        coef = _sub_field(prep.sample.coef, tube, start, width)
        _, _, lab, w = classify_tube_frame(prep.rgb, sub, model, coef, labels=True,
                                           brightness=True, order=prep.order, serial=True)
        return lab, w

    return shared_map(classify, _size_windows(tube, widen))


def _window_faces(model: ColourModel, prep: _Prepared) -> dict[int, list]:
    """Per colour (1, 2): the (typical lit-face area [px], whole faces seen, colour pixels)
    of each size-check window of one image that shows at least 5; the windows are widened
    ``SIZE_WIDEN`` times (once) when no colour shows 5 whole faces in any window (beads as
    large as the window is wide)."""
    for widen in (1, SIZE_WIDEN):
        wins = _classified_windows(model, prep, widen)
        # the windows' smoothing and face statistics per colour (OpenCV and NumPy release
        # the GIL) on the free threads, in window order
        tasks = [task for found in shared_map(_window_tasks, wins) for task in found]
        areas = shared_map(lambda task: _lit_face_area(*task), tasks)
        faces = {1: [], 2: []}
        for k, (area, count, pixels) in zip((1, 2) * len(wins), areas):
            if count >= 5:
                faces[k].append((area, count, pixels))
        if faces[1] or faces[2] or wins[0][0].shape[1] >= prep.tube.length_px:
            break
    return faces


def _size_ab(model: ColourModel, prepared: list[_Prepared]) -> ColourModel:
    """Make A the colour of the smaller beads (lit-face median times pixels per face in a few
    tube windows)."""
    return _size_check(model, prepared)[0]


def _size_check(model: ColourModel, prepared: list[_Prepared]
                ) -> tuple[ColourModel, bool, float]:
    """:func:`_size_ab`, whether it exchanged A and B, and the smaller beads' radius [px]
    (NaN when neither colour showed enough beads)."""
    faces = {1: [], 2: []}
    for prep in prepared:
        for k, found in _window_faces(model, prep).items():
            faces[k].extend(found)
    typical, cross_section = {}, {}
    for k in (1, 2):
        if faces[k]:
            a, n, pixels = (np.array(v, dtype=float) for v in zip(*faces[k]))
            typical[k] = float(np.sum(a * n) / n.sum())
            # two estimates of the bead's cross-section: its lit face, and the colour's pixels
            # per face; their product decides which colour is the larger (a glare band that
            # cuts the large beads' faces to the small ones' size leaves most of the large
            # beads' pixels to few faces)
            cross_section[k] = typical[k] * float(pixels.sum() / n.sum())
    if typical:
        # the dark-bead highlight rule probes about half the dark beads' radius away (the
        # smaller beads' without that rule)
        dark = None if model.dark_floor is None else int(model.dark_floor[0])
        radius = _face_radius(typical[dark] if dark in typical else min(typical.values()))
        model = dataclasses.replace(model, context_px=int(min(max(round(0.55 * radius), 2), 12)))
    small = _face_radius(min(typical.values())) if typical else float("nan")
    if 1 in typical and 2 in typical and cross_section[1] > cross_section[2]:
        return model.swapped(), True, small
    return model, False, small


def _face_radius(area: float) -> float:
    """Bead radius [px] of a typical lit-face area [px]: lit face ~ pi (0.68 r)^2 for these
    shaded spheres."""
    return math.sqrt(area / math.pi) / 0.68


def _checked_pitch(pitch) -> int:
    """A user's counting pitch as an int >= 1 [px]."""
    if isinstance(pitch, bool) or not isinstance(pitch, (int, np.integer)) or pitch < 1:
        raise RockrotateError(f"count_pitch_px must be an integer >= 1, got {pitch!r}")
    return int(pitch)


def count_pitch(radius_px: float, cell_px: float) -> int:
    """Pitch [px] of the counting lattice for small beads of radius ``radius_px`` [px] and
    cells of ``cell_px`` pixels.

    A systematic point count estimates each cell's areas without bias; its error falls as
    the lattice gets finer against the beads and the cells. Two limits: the pitch is at most
    r / ``PITCH_PER_RADIUS`` (a small bead's cross-section keeps pi 2^2 ~ 13 points or more),
    and a cell keeps ``MIN_CELL_POINTS`` points or more (the I_s error from the count goes
    as 1 / sqrt(points per cell): measured 2.8e-3 at 390 points - pitch 2 on a 700 x 180 px
    tube in 4 x 20 cells -, so ~5e-4 at 12,000). On the camera frame (3872 x 2592, small
    beads 7 px, 4 x 20 cells of 12,400 points at pitch 3) pitch 3 moves I_s by <= 2e-4 and
    the fraction of A by <= 1.1e-4 from counting every pixel (4 patterns).
    At most ``MAX_PITCH``; 1 (every pixel) when the bead size is unknown.
    """
    if not (radius_px > 0 and cell_px > 0):   # also NaN
        return 1
    by_size = radius_px // PITCH_PER_RADIUS
    by_cells = math.floor(math.sqrt(cell_px / MIN_CELL_POINTS))
    return int(min(max(min(by_size, by_cells), 1), MAX_PITCH))


_SWAP_LABELS = np.array([0, 2, 1], dtype=np.uint8)


def _sub_field(coef, tube: TubeGeometry, start: int, width: int) -> NDArray:
    """Illumination coefficients re-expressed for a tube window [start, start + width)."""
    from .segment import _poly_terms

    # p_full = (start + j + .5) / L - .5 = a * p_sub + b with p_sub = (j + .5) / width - .5
    big_l = tube.length_px
    a = width / big_l
    b = (start + width / 2.0) / big_l - 0.5
    terms = _poly_terms()
    out = np.zeros(len(terms))
    index = {t: n for n, t in enumerate(terms)}
    for (d, e), c in zip(terms, coef):
        # expand (a p + b)^d q^e
        for k in range(d + 1):
            out[index[(k, e)]] += c * math.comb(d, k) * a ** k * b ** (d - k)
    return out


# --------------------------------------------------------------------------- public
def _resolve_grid(grid, cell_px, tube: TubeGeometry) -> tuple[int, int]:
    if cell_px is not None:
        if np.isscalar(cell_px):
            cell_px = (cell_px, cell_px)
        ch, cw = (float(v) for v in cell_px)
        if not (ch > 0 and cw > 0):
            raise RockrotateError(f"cell_px must be > 0, got {cell_px!r}")
        grid = (max(1, int(round(tube.height_px / ch))), max(1, int(round(tube.length_px / cw))))
    try:
        rows, cols = (int(v) for v in grid)
    except (TypeError, ValueError):
        raise RockrotateError(f"grid must be (rows, cols), got {grid!r}") from None
    if rows < 1 or cols < 1:
        raise RockrotateError(f"grid must have rows, cols >= 1, got {grid!r}")
    if rows > tube.height_px or cols > tube.length_px:
        raise RockrotateError(f"grid {rows}x{cols} is larger than the tube region "
                              f"({tube.height_px}x{tube.length_px} px)")
    return rows, cols


def measure_image(image, *, grid=(4, 20), roi=None, colors=None,
                  calibration: ColourModel | str | os.PathLike | None = None, scale: float = 1.0,
                  cell_px=None, min_bead_fraction: float = MIN_BEAD_FRACTION,
                  min_bead_pixels: float = 1, return_labels: bool = False,
                  seed: int = 0, count_pitch_px: int | None = None) -> ImageMeasurement:
    """Intensity of segregation of one tube photograph.

    Parameters
    ----------
    image : ndarray of shape (H, W), (H, W, 3) or (H, W, 4), or path
        The photograph (any dtype, skimage ``img_as_float32`` conventions; not modified),
        or a JPEG/PNG/TIFF/RAW file (``io.images.read_image``).
    grid : (rows, cols)
        Cells across the flow height and along the tube length.
    roi : (x0, y0, x1, y1), optional
        Tube interior as an axis-aligned box in the stored image (after EXIF orientation;
        x1, y1 exclusive) [px]; detected automatically when None.
    colors : (str, str) or str, optional
        Nominal ``#RRGGBB`` colours of A (small beads) and B, to pin which colour is which.
    calibration : ColourModel or path, optional
        A saved colour model (``segment.calibrate``) used instead of fitting one to this image.
    scale : float
        Analyse the image resized by this factor, in (0, 1] (0.5: half resolution).
    cell_px : float or (float, float), optional
        Cell size (height, length) [px of the analysed image] instead of ``grid``.
    min_bead_fraction, min_bead_pixels : float
        Useful-cell rule (``mixing.useful_cells``).
    return_labels : bool
        Keep the tube-frame label image in the result.
    seed : int
        Seed of the colour-model fit.
    count_pitch_px : int, optional
        Pitch of the counting lattice [px] (1: count every pixel); by default
        :func:`count_pitch` of the small beads' radius from the bead-size check and of the
        cell size, and 1 when that check does not run (a calibration or nominal colours
        given).

    Returns
    -------
    ImageMeasurement

    Raises
    ------
    RockrotateError
        Unreadable image, no tube, grid larger than the region, no bead pixels, or fewer than
        2 useful cells.
    """
    prep = _prepare(image, roi=roi, scale=scale)
    try:
        rows, cols = _resolve_grid(grid, cell_px, prep.tube)
    except RockrotateError as error:
        raise RockrotateError(f"{prep.name}: {error}") from None
    cell_area = prep.tube.height_px * prep.tube.length_px / (rows * cols)
    # without a context rule the count needs the bead-size check's answer only for its
    # pitch, which is at most the cells' (count_pitch): it is counted at that pitch on a
    # worker thread, kept when the check agrees; the part that needs no colour model (the
    # lattice's pixels) already during the fit
    ahead_pitch = count_pitch(PITCH_PER_RADIUS * MAX_PITCH, cell_area)
    ahead_points = prep.tube.height_px * prep.tube.length_px / ahead_pitch ** 2
    may_count_ahead = (calibration is None and colors is None and count_pitch_px is None
                       and not return_labels and ahead_points <= AHEAD_MAX_POINTS)
    sums = None
    if may_count_ahead and ahead_pitch > 1:
        sums = POOL.submit(lattice_sums, prep.rgb, prep.tube, ahead_pitch, prep.order)
    if calibration is not None:
        model = calibration if isinstance(calibration, ColourModel) else ColourModel.load(
            calibration)
        coef = fit_field(model, prep.sample)
    else:
        model = fit_samples([prep.sample], colors=colors, seed=seed)
        coef = prep.sample.coef
    checked, swap, radius = model, False, float("nan")
    ahead = None
    if calibration is None and colors is None:
        if may_count_ahead and model.dark_floor is None:
            # the table first, here: its build is a parallel kernel, which must not run on
            # two threads at once (Numba's default threading layer)
            lookup_table(model)
            ahead = ahead_pitch, POOL.submit(classify_tube_frame, prep.rgb, prep.tube, model,
                                             coef, grid=(rows, cols), order=prep.order,
                                             pitch=ahead_pitch, serial=True,
                                             sums=None if sums is None else sums.result())
        # which colour is the small beads' and how large they are, from a few tube windows
        checked, swap, radius = _size_check(model, [prep])
        if model.dark_floor is not None:
            # the dark-bead context rule needs the checked model's probe distance
            model, swap = checked, False
    if count_pitch_px is None:
        pitch = count_pitch(radius, cell_area)
    else:
        pitch = _checked_pitch(count_pitch_px)
    # without a context rule no label depends on another, and the exchanged model's table is
    # this table with labels 1 and 2 exchanged: count with it and exchange the counts
    if ahead is not None and ahead[0] == pitch:
        count_a, count_b, labels = ahead[1].result()
    else:
        count_a, count_b, labels = classify_tube_frame(prep.rgb, prep.tube, model, coef,
                                                       grid=(rows, cols), labels=return_labels,
                                                       order=prep.order, pitch=pitch)
    if swap:
        count_a, count_b = count_b, count_a
        labels = None if labels is None else _SWAP_LABELS[labels]
    model = checked
    # each lattice point stands for pitch^2 pixels: counts stay in pixels (min_bead_pixels)
    count_a, count_b = count_a * pitch ** 2, count_b * pitch ** 2
    if count_a.sum() + count_b.sum() == 0:
        raise RockrotateError(f"{prep.name}: no bead pixels found in the tube region")
    rule = dict(min_bead_fraction=min_bead_fraction, min_bead_pixels=min_bead_pixels)
    useful = useful_cells(count_a, count_b, **rule)
    try:
        i_s = intensity_of_segregation(count_a, count_b, **rule)
        lacey = lacey_index(count_a, count_b, **rule)
    except RockrotateError as error:
        raise RockrotateError(f"{prep.name}: {error}") from None
    return ImageMeasurement(
        intensity_of_segregation=i_s, fraction_a=fraction_a(count_a, count_b), lacey=lacey,
        cells_used=int(useful.sum()), concentrations=concentrations(count_a, count_b, useful),
        useful=useful, count_a=count_a, count_b=count_b, grid=(rows, cols), tube=prep.tube,
        scale=float(scale), model=model, labels=labels, path=prep.path,
        illumination=tuple(float(c) for c in coef), count_pitch=pitch)
