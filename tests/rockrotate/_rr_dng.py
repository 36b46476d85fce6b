"""A camera RAW file for the tests: a photograph mosaicked into a Bayer DNG.

The sRGB picture is linearised, sampled through an RGGB colour filter array, offset by a black
level and scaled to a 14-bit white level, and written uncompressed with the DNG tags LibRaw
needs (CFA layout, levels, a colour matrix whose camera primaries are sRGB's, a neutral
white balance, the orientation). Reading it back goes through LibRaw's demosaicing, white
balance, colour matrix and output curve: the same path as a Nikon NEF, whose raw data LibRaw
unpacks into the same Bayer mosaic.
"""
from __future__ import annotations

import numpy as np
import tifffile

BLACK, WHITE = 512, 16383          # 14-bit sensor levels [DN]
# XYZ (D65) -> linear sRGB: the DNG ColorMatrix1 of a camera with sRGB's primaries
_XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                         [-0.9692660, 1.8760108, 0.0415560],
                         [0.0556434, -0.2040259, 1.0572252]])


def _srgb_to_linear(rgb8: np.ndarray) -> np.ndarray:
    v = rgb8.astype(np.float64) / 255.0
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _rationals(matrix: np.ndarray) -> list[int]:
    return [v for x in matrix.ravel() for v in (int(round(x * 10000)), 10000)]


def write_dng(path, rgb8: np.ndarray, *, orientation: int = 1) -> None:
    """Write the (H, W, 3) uint8 sRGB photograph ``rgb8`` (even H and W) as a Bayer DNG."""
    lin = _srgb_to_linear(rgb8)
    cfa = np.empty(lin.shape[:2])
    cfa[0::2, 0::2] = lin[0::2, 0::2, 0]
    cfa[0::2, 1::2] = lin[0::2, 1::2, 1]
    cfa[1::2, 0::2] = lin[1::2, 0::2, 1]
    cfa[1::2, 1::2] = lin[1::2, 1::2, 2]
    data = np.round(BLACK + cfa * (WHITE - BLACK)).astype(np.uint16)
    tags = [
        (254, "I", 1, 0, True),                              # NewSubfileType: main image
        (33421, "H", 2, (2, 2), True),                       # CFARepeatPatternDim
        (33422, "B", 4, (0, 1, 1, 2), True),                 # CFAPattern: R G / G B
        (50706, "B", 4, (1, 4, 0, 0), True),                 # DNGVersion
        (50707, "B", 4, (1, 1, 0, 0), True),                 # DNGBackwardVersion
        (50708, "s", 0, "rockrotate test camera", True),     # UniqueCameraModel
        (50714, "H", 1, BLACK, True),                        # BlackLevel
        (50717, "H", 1, WHITE, True),                        # WhiteLevel
        (50721, "2i", 9, _rationals(_XYZ_TO_SRGB), True),    # ColorMatrix1
        (50778, "H", 1, 21, True),                           # CalibrationIlluminant1: D65
        (50728, "2I", 3, (1, 1, 1, 1, 1, 1), True),          # AsShotNeutral
        (274, "H", 1, int(orientation), True),               # Orientation
    ]
    tifffile.imwrite(path, data, photometric=32803, compression=None, extratags=tags,
                     metadata=None)
