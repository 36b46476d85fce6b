"""Read photographs into RGB arrays: the one place channel order and EXIF orientation are handled.

JPEG, PNG and TIFF are decoded by OpenCV with its own orientation handling switched off
(``IMREAD_IGNORE_ORIENTATION``); the EXIF orientation tag is then read with Pillow (header only,
no second decode) and applied here, once. 16-bit PNG/TIFF stay uint16. Camera RAW (NEF, CR2,
ARW, DNG, ...) goes through the optional ``rawpy`` (``pip install 'rockrotate[raw]'``), which
demosaics with the camera white balance and applies the orientation itself.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import RockrotateError

__all__ = ["read_image", "apply_orientation", "RAW_SUFFIXES", "MIN_SIDE_PX"]

RAW_SUFFIXES = frozenset({".nef", ".nrw", ".cr2", ".cr3", ".crw", ".arw", ".srf", ".sr2", ".dng",
                          ".raf", ".orf", ".rw2", ".pef", ".srw", ".raw", ".rwl", ".3fr", ".erf",
                          ".kdc", ".mrw", ".x3f"})
MIN_SIDE_PX = 8  # smallest image side accepted [px]: below this there is nothing to measure

_EXIF_ORIENTATION = 0x0112


def read_image(path: str | os.PathLike, *, reduce: int = 1, order: str = "rgb") -> NDArray:
    """Read a photograph as an RGB array, EXIF orientation applied.

    Parameters
    ----------
    path : str or path-like
        JPEG, PNG, TIFF, or camera RAW (needs the ``raw`` extra).
    reduce : {1, 2, 4, 8}, optional
        Decode at 1/reduce of the full size (JPEG decodes faster at reduced size; 8-bit result).
    order : {"rgb", "bgr"}, optional
        Channel order of the result; ``"bgr"`` (OpenCV's own) skips the channel swap, for
        code that reads channels through per-channel tables (``measure``).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8 or uint16
        RGB (or BGR), rows top to bottom as the photograph is meant to be viewed. Grey images are
        replicated to three channels; an alpha channel is dropped.

    Raises
    ------
    RockrotateError
        Missing, empty, unreadable, truncated or too-small file (the message names it).
    """
    path = Path(path)
    if reduce not in (1, 2, 4, 8):
        raise RockrotateError(f"reduce must be 1, 2, 4 or 8, got {reduce!r}")
    if order not in ("rgb", "bgr"):
        raise RockrotateError(f"order must be 'rgb' or 'bgr', got {order!r}")
    if not path.exists():
        raise RockrotateError(f"{path}: no such file")
    if path.is_dir():
        raise RockrotateError(f"{path}: is a directory, not an image")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise RockrotateError(f"{path}: cannot read ({error.strerror or error})") from None
    if not data:
        raise RockrotateError(f"{path}: empty file")
    if path.suffix.lower() in RAW_SUFFIXES:
        rgb = _read_raw(path, data)
        if reduce > 1:
            rgb = _reduce(rgb, reduce)
        if order == "bgr":
            rgb = np.ascontiguousarray(rgb[..., ::-1])
    else:
        rgb = _decode(path, data, reduce, swap=order == "rgb")
        rgb = apply_orientation(rgb, _orientation(path, data))
    if min(rgb.shape[:2]) < MIN_SIDE_PX:
        raise RockrotateError(f"{path}: image is {rgb.shape[1]}x{rgb.shape[0]} px, too small "
                              f"(need at least {MIN_SIDE_PX} px a side)")
    return rgb


def _decode(path: Path, data: bytes, reduce: int, swap: bool = True) -> NDArray:
    import cv2  # noqa: F811

    if reduce == 1:
        flags = cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR | cv2.IMREAD_IGNORE_ORIENTATION
    else:
        flags = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
                 8: cv2.IMREAD_REDUCED_COLOR_8}[reduce] | cv2.IMREAD_IGNORE_ORIENTATION
    buffer = np.frombuffer(data, dtype=np.uint8)
    try:
        image = cv2.imdecode(buffer, flags)
    except cv2.error:
        image = None
    if image is None or image.size == 0:
        raise RockrotateError(f"{path}: not a readable image (corrupt, truncated or not an "
                              f"image file)")
    if _looks_truncated(data):
        raise RockrotateError(f"{path}: truncated JPEG (no end-of-image marker)")
    import cv2

    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.shape[2] == 4 and image.dtype in (np.uint8, np.uint16):
        # alpha dropped
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if swap else cv2.COLOR_BGRA2BGR)
    elif image.shape[2] == 4:
        image = image[:, :, 2::-1] if swap else image[:, :, :3]
    elif image.shape[2] == 3 and image.dtype in (np.uint8, np.uint16):
        if swap:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)  # BGR -> RGB, here only
    elif image.shape[2] == 3:
        image = image[:, :, ::-1] if swap else image
    else:
        image = np.repeat(image[:, :, :1], 3, axis=2)
    if image.dtype == np.uint8 or image.dtype == np.uint16:
        return np.ascontiguousarray(image)
    from skimage.util import img_as_uint

    if np.issubdtype(image.dtype, np.floating):
        image = np.clip(np.nan_to_num(image, nan=0.0), 0.0, 1.0)
    return np.ascontiguousarray(img_as_uint(image))


def _looks_truncated(data: bytes) -> bool:
    """A JPEG whose last bytes hold no end-of-image marker (OpenCV fills the rest with grey)."""
    if data[:3] != b"\xff\xd8\xff":
        return False
    return b"\xff\xd9" not in data[-64:]


def _orientation(path: Path, data: bytes) -> int:
    """EXIF orientation tag 1..8 (1 when absent or unreadable)."""
    import io

    from PIL import Image

    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n":
            raw = _png_exif(data)
            if raw is None:
                return 1
            exif = Image.Exif()
            exif.load(raw)
        else:
            with Image.open(io.BytesIO(data)) as img:  # lazy: parses the header only
                exif = img.getexif()
        value = int(exif.get(_EXIF_ORIENTATION, 1))
    except Exception:  # a damaged EXIF block must not stop the measurement
        return 1
    return value if 1 <= value <= 8 else 1


def _png_exif(data: bytes) -> bytes | None:
    """The raw eXIf chunk of a PNG, found by walking the chunks (no pixel decode)."""
    pos = 8
    while pos + 8 <= len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        if kind == b"eXIf":
            return data[pos + 8:pos + 8 + length]
        if kind == b"IEND":
            return None
        pos += 12 + length
    return None


def apply_orientation(image: NDArray, orientation: int) -> NDArray:
    """Turn an image stored with EXIF ``orientation`` (1..8) to the upright view.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, C)
    orientation : int
        EXIF tag 0x0112: 1 upright, 2 mirrored, 3 rotated 180, 4 flipped, 5 transposed,
        6 needs 90 degrees clockwise, 7 transversed, 8 needs 90 degrees anticlockwise.

    Returns
    -------
    ndarray
        A contiguous array (a new one unless ``orientation == 1``).
    """
    ops = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: np.swapaxes(a, 0, 1),
        6: lambda a: np.swapaxes(a, 0, 1)[:, ::-1],
        7: lambda a: np.swapaxes(a, 0, 1)[::-1, ::-1],
        8: lambda a: np.swapaxes(a, 0, 1)[::-1],
    }
    if orientation not in ops:
        raise RockrotateError(f"EXIF orientation must be 1..8, got {orientation!r}")
    return np.ascontiguousarray(ops[orientation](image))


def _read_raw(path: Path, data: bytes) -> NDArray:
    try:
        import rawpy
    except ImportError:
        raise RockrotateError(f"{path}: camera RAW needs the optional rawpy package: "
                              f"pip install 'rockrotate[raw]'") from None
    try:
        with rawpy.imread(str(path)) as raw:
            # the sRGB curve (LibRaw's default is BT.709's: the colour model linearises every
            # pixel as sRGB), and the file's white level kept (LibRaw would otherwise take a
            # frame's own maximum above 75 % of it, so frames of one series would differ)
            rgb = raw.postprocess(use_camera_wb=True, output_bps=16, no_auto_bright=True,
                                  gamma=(2.4, 12.92), adjust_maximum_thr=0.0)
    except Exception as error:  # rawpy raises its own LibRawError family
        raise RockrotateError(f"{path}: not a readable RAW file ({type(error).__name__})") from None
    return np.ascontiguousarray(rgb)


def _reduce(rgb: NDArray, factor: int) -> NDArray:
    import cv2

    h, w = rgb.shape[:2]
    return cv2.resize(rgb, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)
