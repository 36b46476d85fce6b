"""The bead-filled tube region of a photograph and the map from image pixels to the tube frame.

Tube frame: rows across the flow height (row 0 at the top of the untilted tube), columns along
the length; one tube-frame pixel is one image pixel (a rotation, no scaling). The tube axis
makes ``angle_deg`` with the image x axis, counter-clockwise as seen (right end up > 0), so a
tube-frame offset (x along, y across) [px] is the image offset
``x * (cos t, -sin t) + y * (sin t, cos t)`` in image (x, y), y down.

Detection (:func:`find_tube`) works in two steps. A coarse mask of textured pixels (local grey
standard deviation: beads and voids alternate, a wall or background does not) on a strided copy
of the image gives a rotated rectangle (``cv2.minAreaRect``); the mask is Otsu's threshold of
the texture, or of its log when that region is clearly larger (black beads beside white ones
are textured too, only less: linear, the threshold can split the two bead colours instead of
the beads from their surroundings). Each side is then refined at full
resolution: along lines parallel to the side the variance of the pixel values is low outside
(uniform wall or background) and high inside (beads), and the side lies where that variance
crosses halfway between the two levels (a long, faint tail beyond a sudden drop of the texture
is a noisy or JPEG-ringing wall, not beads). Where a bed stops short of the wall (an empty top,
an end), an untextured band at the level of the bed's gaps followed by a sharp brightness step
is the wall's edge (:func:`_wall_edges`). Fitting a line to the crossing in several segments per
side also refines the angle. Both steps use only contrast (texture, and brightness at a wall's
edge), not any colour.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError
from .kernels import (interp_columns, line_maps, profile_crossings,
                      rank_pair, segment_levels, segment_std, strided_grey, texture_levels,
                      texture_std, wall_edges)

__all__ = ["TubeGeometry", "find_tube", "tube_from_roi", "parse_roi"]


@dataclass(frozen=True, slots=True, kw_only=True)
class TubeGeometry:
    """A rectangle in the image: the tube interior and its own pixel frame.

    Attributes
    ----------
    origin_xy : (float, float)
        Image (x, y) of the tube-frame corner (0, 0) [px]: the top-left corner of the untilted
        tube; image pixel (row i, col j) spans [j, j + 1) x [i, i + 1).
    angle_deg : float
        Axis angle, counter-clockwise as seen (right end up) > 0 [deg], in (-90, 90).
    length_px : int
        Tube-frame columns (along the axis) [px].
    height_px : int
        Tube-frame rows (across the flow height) [px].
    """

    origin_xy: tuple[float, float]
    angle_deg: float
    length_px: int
    height_px: int

    def __post_init__(self):
        if not (self.length_px >= 1 and self.height_px >= 1):
            raise RockrotateError(f"tube must be at least 1x1 px, got {self.length_px}x"
                                  f"{self.height_px}")
        if not (-90.0 < self.angle_deg < 90.0):
            raise RockrotateError(f"tube angle_deg must be in (-90, 90), got {self.angle_deg!r}")

    @property
    def along_xy(self) -> NDArray[np.float64]:
        """Unit vector of the tube axis (column direction) in image (x, y)."""
        t = math.radians(self.angle_deg)
        return np.array([math.cos(t), -math.sin(t)])

    @property
    def across_xy(self) -> NDArray[np.float64]:
        """Unit vector across the tube (row direction, downwards when level) in image (x, y)."""
        t = math.radians(self.angle_deg)
        return np.array([math.sin(t), math.cos(t)])

    @property
    def shape(self) -> tuple[int, int]:
        """Tube-frame image shape ``(height_px, length_px)``."""
        return self.height_px, self.length_px

    @property
    def corners_xy(self) -> NDArray[np.float64]:
        """Corners (4, 2) in image (x, y) [px]: tube-frame (0,0), (L,0), (L,H), (0,H)."""
        o = np.asarray(self.origin_xy, dtype=np.float64)
        a, c = self.along_xy * self.length_px, self.across_xy * self.height_px
        return np.array([o, o + a, o + a + c, o + c])

    @property
    def is_axis_aligned(self) -> bool:
        """True for an untilted tube on integer pixel boundaries (the tube frame is a crop)."""
        return (self.angle_deg == 0.0 and float(self.origin_xy[0]).is_integer()
                and float(self.origin_xy[1]).is_integer())

    def tube_to_image(self, rc) -> NDArray[np.float64]:
        """Image (x, y) of tube-frame points ``rc`` (..., 2) = (row, col) [px]."""
        rc = np.asarray(rc, dtype=np.float64)
        return (np.asarray(self.origin_xy) + rc[..., 1:2] * self.along_xy
                + rc[..., 0:1] * self.across_xy)

    def image_to_tube(self, xy) -> NDArray[np.float64]:
        """Tube-frame (row, col) of image points ``xy`` (..., 2) = (x, y) [px]."""
        d = np.asarray(xy, dtype=np.float64) - np.asarray(self.origin_xy)
        return np.stack([d @ self.across_xy, d @ self.along_xy], axis=-1)

    def scaled(self, factor: float) -> "TubeGeometry":
        """The same rectangle in an image resized by ``factor`` (e.g. 0.5 for half size)."""
        return TubeGeometry(origin_xy=(self.origin_xy[0] * factor, self.origin_xy[1] * factor),
                            angle_deg=self.angle_deg,
                            length_px=max(1, int(round(self.length_px * factor))),
                            height_px=max(1, int(round(self.height_px * factor))))

    def to_dict(self) -> dict:
        """JSON-ready description: corners, angle and size."""
        return dict(corners_xy=self.corners_xy.round(3).tolist(), angle_deg=float(self.angle_deg),
                    length_px=int(self.length_px), height_px=int(self.height_px),
                    origin_xy=[float(v) for v in self.origin_xy])


def parse_roi(text: str) -> tuple[int, int, int, int]:
    """Parse ``"X0,Y0,X1,Y1"`` into four ints (validity against an image: :func:`tube_from_roi`)."""
    parts = str(text).replace(" ", "").split(",")
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise RockrotateError(f"roi must be X0,Y0,X1,Y1 (four integers), got {text!r}")
    return values  # type: ignore[return-value]


def tube_from_roi(roi, image_shape: tuple[int, ...]) -> TubeGeometry:
    """Tube geometry of a user box ``(x0, y0, x1, y1)`` (x1, y1 exclusive) in an image.

    Raises
    ------
    RockrotateError
        If the box is empty or reaches outside the image.
    """
    try:
        x0, y0, x1, y1 = (int(v) for v in roi)
    except (TypeError, ValueError):
        raise RockrotateError(f"roi must be (x0, y0, x1, y1), got {roi!r}") from None
    h, w = image_shape[:2]
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise RockrotateError(f"roi {x0},{y0},{x1},{y1} must satisfy 0 <= x0 < x1 <= {w} and "
                              f"0 <= y0 < y1 <= {h} (image is {w}x{h} px)")
    return TubeGeometry(origin_xy=(float(x0), float(y0)), angle_deg=0.0, length_px=x1 - x0,
                        height_px=y1 - y0)


# --------------------------------------------------------------------------- detection
_COARSE_SIDE = 512      # strided copy's longer side [px]
_COARSE_SHORT = 48      # strided copy's shorter side, at least [px]
_TEXTURE_WINDOW = 5     # local standard deviation window on the strided copy [px]
_MIN_CONTRAST = 1.8     # textured interior over untextured surroundings, std ratio [-]
_MIN_BED_SHARE = 0.25   # the bed covers at least this share of the region (a short pile in
                        # a tube whose walls outline the region) [-]
_WIDER_REGION = 1.2     # the log-texture region replaces the linear one when this much larger
_PROFILE_POSITIONS = 512  # most positions along a side sampled for its profiles [px]
_PROFILE_STEP = 0.25      # offset step of the profiles across a side [px]
_COARSE_EVERY = 4         # first pass: every 4th profile line (1 px apart) [-]
_FINE_MARGIN = 4.0        # all lines within this of the first pass's edges are sampled [px]
_EDGE_WINDOW = 2.0        # texture "just inside" a line: within this [px]
_EDGE_DROP = 0.25         # a line below this fraction of that texture ends the interior [-]
_TAIL_FRACTION = 0.1      # ... or below this fraction of the interior's texture [-]
_INNER_SEARCH = 2.0       # profiles reach this many search_px inside a side [-]
_DEEP_REACH = 1.0         # ... or, where no bed edge lies within that reach, this fraction of
                          # the coarse region's extent across the side [-]
_MIN_WALL_SEGMENTS = 2    # a wall beyond the bed in this many segments is the side [-]
_DARK_QUANTILE = 0.1      # a bed line's gap brightness: this quantile of its grey [-]
_WALL_STEP = 40.0         # a tube wall's edge: a brightness step of at least this [grey levels]
_GAP_MATCH = 40.0         # an empty band looks like the gaps: within this of their level [grey]
_BAND_TEXTURE = 0.3       # ... and is at most this textured, relative to the bed's edge [-]
_NO_MASK = np.zeros((1, 1), dtype=bool)   # kernels.rank_pair's mask when it takes all values


def find_tube(rgb: NDArray, *, name: str = "image") -> TubeGeometry:
    """Detect the bead-filled tube interior of a photograph.

    Parameters
    ----------
    rgb : ndarray of shape (H, W, 3)
        The photograph (any dtype; not modified).
    name : str
        Used in error messages (e.g. the file name).

    Returns
    -------
    TubeGeometry
        The longer side of the rectangle is the tube axis.

    Raises
    ------
    RockrotateError
        If no textured (bead-filled) region stands out from its surroundings.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise RockrotateError(f"{name}: expected an RGB image (H, W, 3), got shape {rgb.shape}")
    h, w = rgb.shape[:2]
    # at most _COARSE_SIDE px along the longer side, at least _COARSE_SHORT across the shorter
    # (a long tube's photograph: a few strided pixels across the tube are no texture)
    step = max(1, min(int(math.ceil(max(h, w) / _COARSE_SIDE)), min(h, w) // _COARSE_SHORT))
    coarse = _coarse_rectangle(rgb, step, name)
    return _refine(rgb, coarse, search_px=4.0 * step + 8.0)


def _strided_grey(rgb, step) -> NDArray[np.float32]:
    """Mean of the three channels on the 0..255 scale of ``rgb[::step, ::step]``, float32 (any
    dtype), in one pass over the strided pixels (``kernels.strided_grey``)."""
    scale = 255.0 / 65535.0 if rgb.dtype == np.uint16 else (255.0 if rgb.dtype.kind == "f" else 1.0)
    out = np.empty(((rgb.shape[0] + step - 1) // step, (rgb.shape[1] + step - 1) // step),
                   dtype=np.float32)
    strided_grey(rgb, int(step), scale / 3.0, out)
    return out


def _coarse_rectangle(rgb, step, name):
    import cv2

    small = _strided_grey(rgb, step)
    k = _TEXTURE_WINDOW
    mean = cv2.boxFilter(small, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    mean2 = cv2.boxFilter(small * small, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    std = np.empty_like(mean)
    texture_std(mean, mean2, std)
    # level statistics on every other coarse pixel (the texture varies over a bead, not a px)
    thin = std[::2, ::2]
    top = _quantile(thin, 99.5 / 100, thin.size)    # np.percentile(thin, 99.5)
    if not top > 0:
        raise RockrotateError(f"{name}: no bead-filled tube found (the image is uniform)")
    scaled = np.empty(std.shape, np.uint8)
    texture_levels(std, 255.0 / top, scaled)
    level, mask = cv2.threshold(scaled, 0, 1, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    contour = _largest_blob(mask, k)
    # The texture's contrast is a ratio: a black bead's shading is textured as a white bead's
    # is, only darker. With both (black and white beads) Otsu's threshold on the texture can
    # split the bright beads from the dark ones instead of all the beads from their
    # surroundings; on the log of the texture it does not. The log threshold's region stands
    # when it is clearly the larger (else the linear one, which hugs the tube's edges): first
    # in pixel counts from the histogram, then in blob areas.
    hist = cv2.calcHist([scaled], [0], None, [256], [0, 256]).ravel()
    log_level = _otsu_level(hist, np.log(np.arange(256) + 0.5))
    above = np.r_[np.cumsum(hist[::-1])[::-1], 0.0]   # pixels at or above each level
    if log_level < level and above[log_level + 1] > _WIDER_REGION * above[int(level) + 1]:
        wide = _largest_blob((scaled > log_level).astype(np.uint8), k)
        if wide is not None and (contour is None or cv2.contourArea(wide)
                                 > _WIDER_REGION * cv2.contourArea(contour)):
            contour = wide
    if contour is None:
        raise RockrotateError(f"{name}: no bead-filled tube found (no textured region)")
    region = np.zeros(std.shape, np.uint8)
    cv2.drawContours(region, [contour], 0, 1, thickness=cv2.FILLED)
    region = region.view(bool)     # drawn with 1: the 0/1 bytes are the bools
    thin_region = region[::2, ::2]
    # the texture that the bed's least share of the region reaches
    n_in = np.count_nonzero(thin_region)
    inside = _quantile(thin, 1.0 - _MIN_BED_SHARE, n_in, thin_region, True) if n_in else 0.0
    n_out = thin_region.size - n_in
    outside = _median(thin, n_out, thin_region, False) if n_out else 0.0
    if np.count_nonzero(region) < 64 or inside < _MIN_CONTRAST * max(outside, 1.0):
        raise RockrotateError(f"{name}: no bead-filled tube found (texture {inside:.1f} inside vs "
                              f"{outside:.1f} outside, grey levels)")
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(contour.astype(np.float32))
    # minAreaRect works on pixel indices; pixel i covers [i, i + 1) -> centre + 0.5, then
    # the texture window grows the mask by about (k - 1) / 2 on each side.
    grow = (k - 1) / 2.0
    cx, cy = (cx + 0.5) * step, (cy + 0.5) * step
    rw, rh = (rw + 1.0 - 2 * grow) * step, (rh + 1.0 - 2 * grow) * step
    # The along axis is the longer side; express as counter-clockwise-as-seen angle.
    theta = math.radians(angle)
    ex = np.array([math.cos(theta), math.sin(theta)])   # direction of rw in image (x, y)
    if rh > rw:
        rw, rh = rh, rw
        ex = np.array([-ex[1], ex[0]])
    if ex[0] < 0:
        ex = -ex
    angle_deg = math.degrees(math.atan2(-ex[1], ex[0]))
    return _from_centre((cx, cy), angle_deg, max(rw, 2.0), max(rh, 2.0))


def _quantile(values, q, n, mask=None, pick=-1) -> float:
    """``np.quantile(values[mask == pick], q)`` (all ``values`` without a mask) of the ``n``
    selected float32 values, to the bit: its linear interpolation between the two
    neighbouring ranks, in float32 as NumPy has it, of the ranks found by
    ``kernels.rank_pair``."""
    virtual = (n - 1) * q
    k = n - 1 if virtual >= n - 1 else int(math.floor(virtual))
    pair = np.empty(2)
    rank_pair(values, _NO_MASK if mask is None else mask, pick, k, pair)
    a, b = np.float32(pair[0]), np.float32(pair[1])
    if virtual >= n - 1:
        return float(a)
    gamma = virtual - k
    diff = b - a
    return float(b - diff * np.float32(1 - gamma) if gamma >= 0.5 else a + diff * np.float32(gamma))


def _median(values, n, mask, pick) -> float:
    """``np.median(values[mask == pick])`` of the ``n`` selected float32 values, to the bit
    (the mean of the two middle ranks in float32 for an even count)."""
    pair = np.empty(2)
    rank_pair(values, mask, pick, (n - 1) // 2, pair)
    a, b = np.float32(pair[0]), np.float32(pair[1])
    return float(a if n % 2 else (a + b) / np.float32(2))


def _largest_blob(mask, k):
    """Outer contour of the largest region of a 0/1 uint8 ``mask`` once closed and opened by
    a ``k`` x ``k`` square; None when there is none."""
    import cv2

    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((k, k), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((k, k), np.uint8))
    # outer contours: cheaper than labelling every component
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(contours, key=cv2.contourArea) if contours else None


def _otsu_level(hist, x) -> int:
    """Otsu's threshold of a 256-bin histogram whose bin ``v`` holds the value ``x[v]``: the
    level ``t`` (pixels above ``t`` are the upper class) of largest between-class variance."""
    w0 = np.cumsum(hist)[:-1]
    m0 = np.cumsum(hist * x)[:-1]
    n, total = float(hist.sum()), float((hist * x).sum())
    w1 = n - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = np.where((w0 > 0) & (w1 > 0),
                           w0 * w1 * (m0 / w0 - (total - m0) / w1) ** 2, -1.0)
    return int(np.argmax(between))


def _from_centre(centre_xy, angle_deg, length, height) -> TubeGeometry:
    t = math.radians(angle_deg)
    along = np.array([math.cos(t), -math.sin(t)])
    across = np.array([math.sin(t), math.cos(t)])
    n_len, n_hgt = max(1, int(round(length))), max(1, int(round(height)))
    origin = np.asarray(centre_xy) - along * length / 2.0 - across * height / 2.0
    return TubeGeometry(origin_xy=(float(origin[0]), float(origin[1])), angle_deg=float(angle_deg),
                        length_px=n_len, height_px=n_hgt)


def _side_profiles(rgb, start_xy, direction, normal, length, search_px, n_seg, inner_px):
    """Variance along lines parallel to one side, per segment: (n_offsets, n_seg), offsets,
    segment centres, and the first pass's :class:`_Lines` (1 px apart).

    The lines are ``_PROFILE_STEP`` apart from ``inner_px`` inside to ``search_px`` outside
    (a bed may end short of the wall: deeper in); only those within
    ``_FINE_MARGIN`` of where a first pass, every ``_COARSE_EVERY``-th line, finds the edge
    are sampled (the first pass's among them already), the others interpolated from that
    pass (they only set the wall's level).
    """
    usable = 0.9 * length
    per_seg = max(1, int(min(max(usable, 16), _PROFILE_POSITIONS) // n_seg))
    n_pos = per_seg * n_seg
    s = (np.arange(n_pos) + 0.5) * (usable / n_pos) + 0.05 * length
    dt = _PROFILE_STEP
    t = np.arange(-float(inner_px), search_px + dt / 2, dt)
    first = np.arange(0, t.size, _COARSE_EVERY)
    if first[-1] != t.size - 1:
        first = np.r_[first, t.size - 1]
    lines = _line_std(rgb, start_xy, direction, normal, s, t[first], n_seg, per_seg,
                      levels=True)
    var_first = lines.std
    found, edges = _crossings(var_first, lines.t, search_px)
    edges = edges[found]
    centres = s.reshape(n_seg, per_seg).mean(axis=1)
    if not edges.size:
        return _line_std(rgb, start_xy, direction, normal, s, t, n_seg, per_seg), t, centres, \
            lines
    var = np.empty((t.size, n_seg))
    interp_columns(t, lines.t, var_first, var)
    # the first pass's own lines hold their values already (interpolated at the nodes)
    sampled = np.zeros(t.size, dtype=bool)
    sampled[first] = True
    near = np.flatnonzero((t >= edges.min() - _FINE_MARGIN) & (t <= edges.max() + _FINE_MARGIN)
                          & ~sampled)
    var[near] = _line_std(rgb, start_xy, direction, normal, s, t[near], n_seg, per_seg)
    return var, t, centres, lines


@dataclass(frozen=True, slots=True)
class _Lines:
    """Lines parallel to a side, per segment: offsets ``t`` [px], standard deviation along
    each line (channels summed) and mean grey [grey levels of 0..255], arrays of shape
    (n_offsets, n_seg); the lines' samples (n_offsets, n_positions, 3) and their grey level
    [of 0..255] per unit, for :meth:`dark`."""

    t: NDArray
    std: NDArray
    mean: NDArray
    samples: NDArray
    unit: float

    def dark(self, rows) -> NDArray:
        """A dark grey level (``_DARK_QUANTILE``) of lines ``rows`` (indices), per segment
        (len(rows), n_seg) [grey levels of 0..255]."""
        n_seg = self.std.shape[1]
        mean, dark = np.empty((len(rows), n_seg)), np.empty((len(rows), n_seg))
        segment_levels(np.ascontiguousarray(self.samples[rows]), n_seg, _DARK_QUANTILE,
                       255.0 / self.unit, mean, dark)
        return dark * self.unit


def _line_std(rgb, start_xy, direction, normal, s, t, n_seg, per_seg, levels=False):
    """Per line (offset ``t`` along ``normal``) and segment of positions ``s``: standard
    deviation of the bilinear samples, channels summed [grey levels of 0..255]; with
    ``levels`` a :class:`_Lines` that also holds each line's mean grey and its samples."""
    import cv2

    # pixel centres are at integer + 0.5: remap's coordinate i is the centre of pixel i
    map_x = np.empty((t.size, s.size), np.float32)
    map_y = np.empty((t.size, s.size), np.float32)
    line_maps(t, s, float(start_xy[0]), float(start_xy[1]), float(direction[0]),
              float(direction[1]), float(normal[0]), float(normal[1]), map_x, map_y)
    src = rgb if rgb.dtype in (np.uint8, np.uint16, np.float32) else rgb.astype(np.float32)
    vals = cv2.remap(src, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=0)
    # standard deviation (not variance) over each segment's positions, channels summed: it is
    # linear in the blend fraction of a pixel that straddles a uniform wall and the textured
    # interior, so halfway is the edge
    var = np.empty((t.size, n_seg))
    mean = np.empty((t.size, n_seg) if levels else (0, 0))
    vals = np.ascontiguousarray(vals.reshape(t.size, n_seg * per_seg, -1))
    segment_std(vals, n_seg, var, mean)
    unit = 255.0 / 65535.0 if rgb.dtype == np.uint16 else 255.0 if rgb.dtype.kind == "f" else 1.0
    if unit != 1.0:
        var *= unit
        mean *= unit
    if not levels:
        return var
    return _Lines(t=t, std=var, mean=mean, samples=vals, unit=unit)


def _crossings(profiles, t, search_px):
    """Offset where the interior's texture ends, walking outwards from deep inside, for each
    column of ``profiles`` (n_t, n_seg): found (n_seg,) bool and the edges (n_seg,) [px] (0
    where not found).

    A profile is the standard deviation along lines parallel to the side [grey levels] at
    offsets ``t`` [px] (> 0 outside). The walk starts at the most textured line inside and
    stops at the first line as smooth as the surroundings (``floor`` plus a margin); the edge
    is where the profile crosses halfway between the floor and the texture just inside.
    Compiled: ``kernels.profile_crossings`` (:func:`_crossing_py` is one column in NumPy).
    """
    found = np.empty(profiles.shape[1], dtype=bool)
    edges = np.empty(profiles.shape[1])
    profile_crossings(profiles, t, float(search_px), _EDGE_WINDOW, _EDGE_DROP, _TAIL_FRACTION,
                      found, edges)
    return found, edges


def _crossing_py(profile, t, search_px):
    """One profile's :func:`_crossings` in NumPy (the reference of its compiled version):
    the edge [px], or None."""
    floor = float(np.median(profile[t >= search_px / 2]))
    threshold = floor + max(3.0, 0.5 * floor)
    inside = np.flatnonzero(t < 0)
    start = int(inside[np.argmax(profile[inside])])
    if profile[start] < threshold + 3.0:
        return None
    dt = float(t[1] - t[0])
    back = int(round(_EDGE_WINDOW / dt))
    k = start
    while k + 1 < t.size and profile[k + 1] >= threshold:
        k += 1
    if k + 1 >= t.size:
        return None
    # a long tail above the surroundings' level that begins with a sudden drop (below
    # _EDGE_DROP of the texture within _EDGE_WINDOW inside) or falls below _TAIL_FRACTION of
    # the interior's texture is a noisy or JPEG-ringing wall next to the beads (a distant
    # backdrop smoother than it sets the level), not bead texture: stop there
    drop = start
    tail = _TAIL_FRACTION * profile[start]
    while drop < k and profile[drop + 1] >= tail and \
            profile[drop + 1] >= _EDGE_DROP * profile[max(0, drop + 1 - back):drop + 1].max():
        drop += 1
    if k - drop > back:
        k = drop
    near = profile[max(0, k - back):k + 1].max()
    mid = 0.5 * (floor + near)
    j = k
    while j > start and profile[j] < mid:
        j -= 1
    # linear interpolation between t[j] (>= mid) and t[j + 1] (< mid)
    f = (profile[j] - mid) / max(profile[j] - profile[j + 1], 1e-12)
    return float(t[j] + min(max(f, 0.0), 1.0) * dt)


def _wall_edges(lines: _Lines, dark: NDArray, found, edges, search_px):
    """Offset of the tube wall beyond a bed that stops short of it, per segment: found
    (n_seg,) bool and the offsets (n_seg,) [px] (``kernels.wall_edges``).

    Where the bed does not fill the tube (its empty top, or an end), the texture ends at the
    bed's surface and the tube goes on as a band that shows what the gaps between the beads
    show: the backdrop through the tube, or beads further back, shadowed, faintly textured.
    Segment ``j``'s wall is there when the lines from its edge + 1.5 px outwards (the edge's
    blurred tail before that may look like anything) stay within ``_GAP_MATCH`` of the gaps'
    level (the darkest of the dark levels of the bed's lines 1-8 px inside the edge) and at
    most faintly textured (``_BAND_TEXTURE`` of the bed's texture there, or as smooth as
    :func:`_crossings` finds the surroundings: the lines beyond ``search_px`` / 2), until the
    mean steps by at least ``_WALL_STEP`` from a line at the gaps' level 0.5 px or more
    beyond the edge: the wall's edge is where the mean crosses halfway. ``found``,
    ``edges``: each segment's texture end [px]; ``dark``: the lines' dark levels
    (:meth:`_Lines.dark`), needed on those 1-8 px inside the edges only.
    """
    wall_found = np.empty(edges.size, dtype=bool)
    walls = np.empty(edges.size)
    wall_edges(lines.t, lines.std, lines.mean, dark, found, edges, search_px / 2, _GAP_MATCH,
               _WALL_STEP, _BAND_TEXTURE, wall_found, walls)
    return wall_found, walls


def _side_hits(rgb, start, direction, normal, length, n_seg, search_px, inner_px) -> list:
    """One side's (segment centre, edge offset [px], whether a wall) of the segments that
    find an edge (the texture's end, or the wall's edge beyond a bed that stops short of
    it), searched from ``inner_px`` inside the side to ``search_px`` outside."""
    var, t, centres, lines = _side_profiles(rgb, start, direction, normal, length, search_px,
                                            n_seg, inner_px)
    found, edges = _crossings(var, t, search_px)
    # a bed short of the wall or the end cap: the wall's edge beyond it; the gaps' levels
    # of the lines 1-8 px inside the edges only
    ends = edges[found]
    rows = ((lines.t[:, None] < ends - 1.0) & (lines.t[:, None] >= ends - 8.0)).any(axis=1)
    dark = np.full(lines.std.shape, np.nan)
    if rows.any():
        dark[rows] = lines.dark(np.flatnonzero(rows))
    wall_found, walls = _wall_edges(lines, dark, found, edges, search_px)
    offsets = np.where(wall_found, walls, edges)
    return [(float(centres[j]), float(offsets[j]), bool(wall_found[j]))
            for j in np.flatnonzero(found)]


def _refine(rgb, coarse: TubeGeometry, *, search_px: float) -> TubeGeometry:
    """Sub-pixel sides and angle from variance profiles across each side."""
    along, across = coarse.along_xy, coarse.across_xy
    corners = coarse.corners_xy
    big_l, big_h = float(coarse.length_px), float(coarse.height_px)
    # sides: (start corner, direction along the side, outward normal, side length, segments)
    sides = {
        "top": (corners[0], along, -across, big_l, 8),
        "bottom": (corners[3], along, across, big_l, 8),
        "left": (corners[0], across, -along, big_h, 3),
        "right": (corners[1], across, along, big_h, 3),
    }
    offsets, slopes = {}, []
    # one side after another (on two threads OpenCV's remap threads and ours crowd the two
    # cores: slower, session 6)
    for key, (start, direction, normal, length, n_seg) in sides.items():
        inner = _INNER_SEARCH * search_px
        hits = _side_hits(rgb, start, direction, normal, length, n_seg, search_px, inner)
        # a tube wall (a rim, a glare line) can hold the coarse region's edge beyond an empty
        # band wider than the usual reach: where no edge is found, or one so deep that the
        # wall rule cannot read the 8 px inside it, search again from deep inside
        deep = _DEEP_REACH * (big_h if key in ("top", "bottom") else big_l)
        if deep > inner and (not hits or any(e < -inner + 9.0 for _, e, _ in hits)):
            hits = _side_hits(rgb, start, direction, normal, length, n_seg, search_px, deep)
        if not hits:
            offsets[key] = (0.0, length / 2.0)
            continue
        cs, es = np.array([h[0] for h in hits]), np.array([h[1] for h in hits])
        walls = np.array([h[2] for h in hits])
        # segments agree to a pixel or two; when they split (texture leaking onto a wall from
        # compression or demosaicing artefacts), keep the largest group, the innermost on a
        # tie - but a wall that _MIN_WALL_SEGMENTS segments find beyond the bed outranks the
        # bed's surface however many segments end there (a bumpy surface ends the texture
        # at different depths; beads poking into the band hide the wall from some segments)
        near = np.abs(es[:, None] - es) <= 2.0
        support = near.sum(axis=1)
        pool = walls & ((near & walls).sum(axis=1) >= _MIN_WALL_SEGMENTS)
        if not pool.any():
            pool = np.ones(es.size, dtype=bool)
        best = np.flatnonzero(pool & (support == support[pool].max()))
        centre_e = es[best[np.argmin(es[best])]]
        keep = np.abs(es - centre_e) <= 2.0
        cs, es = cs[keep], es[keep]
        if es.size == 0:   # cannot happen (the median is kept), but never a NaN side
            offsets[key] = (0.0, length / 2.0)
            continue
        if key in ("top", "bottom") and cs.size >= 3:
            slope, icpt = np.polyfit(cs, es, 1)
            # offset along the outward normal grows with s: rotate the side direction.
            # top: normal = -across, so d(offset)/ds > 0 means the side tilts toward -across.
            slopes.append(slope if key == "bottom" else -slope)
            offsets[key] = (float(icpt + slope * length / 2.0), length / 2.0)
        else:
            offsets[key] = (float(np.mean(es)), length / 2.0)
    # angle: the side line turns by atan(slope) towards +across when slope > 0 (bottom) ...
    # a side moving toward +across as s (along) grows = axis turning clockwise as seen.
    d_angle = -math.degrees(math.atan(float(np.mean(slopes)))) if slopes else 0.0
    # each side's mid-point moved outward by its offset
    centre = coarse.tube_to_image(np.array([big_h / 2.0, big_l / 2.0]))
    top, bottom = offsets["top"][0], offsets["bottom"][0]
    left, right = offsets["left"][0], offsets["right"][0]
    height = big_h + top + bottom
    length = big_l + left + right
    shift = across * (bottom - top) / 2.0 + along * (right - left) / 2.0
    return _from_centre(centre + shift, coarse.angle_deg + d_angle, length, height)
