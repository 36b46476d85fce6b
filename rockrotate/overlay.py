"""A picture of a measurement for a person to check: segmentation tinted, tube outline, grid."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError

__all__ = ["render_overlay", "TINT_A", "TINT_B"]

TINT_A = (255, 150, 0)    # colour A (small beads): orange
TINT_B = (0, 200, 255)    # colour B (large beads): cyan
_OUTLINE = (255, 255, 0)
_GRID = (255, 255, 255)


def render_overlay(image, measurement, *, alpha: float = 0.45) -> NDArray[np.uint8]:
    """Render the segmentation and grid of ``measurement`` over ``image``.

    Parameters
    ----------
    image : ndarray (H, W, 3) or path
        The photograph that was measured (at its stored size; resized here to the analysed
        scale). Not modified.
    measurement : ImageMeasurement
        Result of :func:`rockrotate.measure.measure_image` on that image.
    alpha : float
        Opacity of the tint, in [0, 1].

    Returns
    -------
    ndarray of shape (h, w, 3), uint8
        RGB at the analysed size: A tinted orange, B cyan, "neither" inside the tube darkened,
        the tube outline in yellow and the cell grid in white, with I_s written in the corner.
    """
    import cv2

    from .grid import cell_edges
    from .measure import _load, classify_tube_frame

    if not (0.0 <= alpha <= 1.0):
        raise RockrotateError(f"alpha must be in [0, 1], got {alpha!r}")
    rgb, _ = _load(image, measurement.scale)
    tube = measurement.tube
    labels = measurement.labels
    if labels is None:
        if measurement.model is None:
            raise RockrotateError("overlay needs the measurement's labels or colour model")
        _, _, labels = classify_tube_frame(rgb, tube, measurement.model,
                                           np.asarray(measurement.illumination), labels=True)
    base = rgb if rgb.dtype == np.uint8 else (rgb >> 8).astype(np.uint8)
    out = base.astype(np.float32)
    a, c, o = tube.along_xy, tube.across_xy, tube.origin_xy
    # tube-frame pixel (i, j) -> image pixel centre coordinates (OpenCV: centre at integer)
    matrix = np.array([[a[0], c[0], o[0] - 0.5 + 0.5 * a[0] + 0.5 * c[0]],
                       [a[1], c[1], o[1] - 0.5 + 0.5 * a[1] + 0.5 * c[1]]])
    h, w = rgb.shape[:2]
    warped = cv2.warpAffine((labels + 1).astype(np.uint8), matrix, (w, h),
                            flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    for value, tint in ((2, TINT_A), (3, TINT_B)):
        m = warped == value
        out[m] = (1 - alpha) * out[m] + alpha * np.asarray(tint, np.float32)
    out[warped == 1] *= 0.4
    out = np.clip(out, 0, 255).astype(np.uint8)
    thickness = max(1, int(round(max(h, w) / 1500)))
    rows, cols = measurement.grid
    for r in cell_edges(tube.height_px, rows):
        p0, p1 = tube.tube_to_image(np.array([[r, 0.0], [r, tube.length_px]]))
        cv2.line(out, _pt(p0), _pt(p1), _GRID, thickness, cv2.LINE_AA)
    for k in cell_edges(tube.length_px, cols):
        p0, p1 = tube.tube_to_image(np.array([[0.0, k], [tube.height_px, k]]))
        cv2.line(out, _pt(p0), _pt(p1), _GRID, thickness, cv2.LINE_AA)
    corners = np.round(tube.corners_xy).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(out, [corners], True, _OUTLINE, thickness + 1, cv2.LINE_AA)
    text = (f"I_s {measurement.intensity_of_segregation:.4f}  fraction A "
            f"{measurement.fraction_a:.3f}  cells {measurement.cells_used}")
    size = max(0.4, max(h, w) / 2500)
    cv2.putText(out, text, (10, int(30 * size) + 5), cv2.FONT_HERSHEY_SIMPLEX, size,
                (255, 255, 255), max(1, thickness), cv2.LINE_AA)
    return out


def _pt(xy) -> tuple[int, int]:
    return int(round(xy[0])), int(round(xy[1]))
