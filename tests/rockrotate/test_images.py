"""read_image: formats, bit depth, channel order, EXIF orientation applied exactly once."""
import io

import cv2
import numpy as np
import pytest
from PIL import Image, ImageOps

from rockrotate.errors import RockrotateError
from rockrotate.io.images import apply_orientation, read_image


def _rgb(rng, h=24, w=40):
    # Distinct rows/cols so any flip or transpose is visible; channels differ (RGB vs BGR).
    image = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    image[0, 0] = (255, 0, 0)
    return image


def test_png_round_trip_is_rgb_and_exact(tmp_path, rng):
    image = _rgb(rng)
    Image.fromarray(image).save(tmp_path / "a.png")
    out = read_image(tmp_path / "a.png")
    assert out.dtype == np.uint8 and out.shape == image.shape
    np.testing.assert_array_equal(out, image)
    assert tuple(out[0, 0]) == (255, 0, 0)


def test_bgr_order_is_the_rgb_image_reversed(tmp_path, rng):
    # the measurement reads files in OpenCV's order (no swap); same picture, EXIF applied
    image = _rgb(rng)
    buffer = io.BytesIO()
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.fromarray(image).save(buffer, format="PNG", exif=exif.tobytes())
    (tmp_path / "a.png").write_bytes(buffer.getvalue())
    rgb = read_image(tmp_path / "a.png")
    bgr = read_image(tmp_path / "a.png", order="bgr")
    np.testing.assert_array_equal(bgr, rgb[..., ::-1])
    assert rgb.shape == (40, 24, 3) and bgr.flags.c_contiguous
    deep = rng.integers(0, 65536, size=(20, 30, 3), dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "a.tif"), deep[:, :, ::-1])
    np.testing.assert_array_equal(read_image(tmp_path / "a.tif", order="bgr"), deep[..., ::-1])
    with pytest.raises(RockrotateError, match="order"):
        read_image(tmp_path / "a.png", order="rbg")


def test_sixteen_bit_tiff_and_png_keep_full_depth(tmp_path, rng):
    image = rng.integers(0, 65536, size=(20, 30, 3), dtype=np.uint16)
    for name in ("a.tif", "a.png"):
        cv2.imwrite(str(tmp_path / name), image[:, :, ::-1])
        out = read_image(tmp_path / name)
        assert out.dtype == np.uint16
        np.testing.assert_array_equal(out, image)


def test_jpeg_is_rgb(tmp_path):
    image = np.zeros((32, 32, 3), np.uint8)
    image[...] = (200, 30, 30)
    Image.fromarray(image).save(tmp_path / "a.jpg", quality=95)
    out = read_image(tmp_path / "a.jpg")
    # JPEG error on a flat colour is a few levels; red must stay red (not swapped to blue).
    assert np.abs(out.astype(int) - image).max() <= 4


def test_grey_and_rgba_inputs_become_rgb(tmp_path, rng):
    grey = rng.integers(0, 256, size=(16, 20), dtype=np.uint8)
    Image.fromarray(grey).save(tmp_path / "g.png")
    out = read_image(tmp_path / "g.png")
    assert out.shape == (16, 20, 3)
    np.testing.assert_array_equal(out[:, :, 1], grey)
    rgba = rng.integers(0, 256, size=(16, 20, 4), dtype=np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "c.png")
    np.testing.assert_array_equal(read_image(tmp_path / "c.png"), rgba[:, :, :3])


@pytest.mark.parametrize("orientation", range(1, 9))
def test_orientation_matches_pillow_exif_transpose(orientation, rng):
    image = _rgb(rng)
    expected = np.asarray(ImageOps.exif_transpose(_with_orientation(image, orientation)))
    np.testing.assert_array_equal(apply_orientation(image, orientation), expected)


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_exif_orientation_is_applied_once_from_file(tmp_path, suffix):
    # A 48 x 80 grey picture with a red 16 x 16 block in its top-left corner, stored with
    # orientation 6 ("turn 90 degrees clockwise to view"): upright it is 80 x 48 with the
    # block in the top-right corner. Applied twice it would be 48 x 80 again.
    image = np.full((48, 80, 3), 128, np.uint8)
    image[:16, :16] = (220, 20, 20)
    exif = Image.Exif()
    exif[0x0112] = 6
    path = tmp_path / f"o{suffix}"
    Image.fromarray(image).save(path, exif=exif.tobytes())
    out = read_image(path)
    assert out.shape == (80, 48, 3)
    block = out[2:14, -14:-2].reshape(-1, 3).mean(axis=0)
    # JPEG error on flat colour blocks is a few levels; 20 leaves room for chroma bleeding.
    np.testing.assert_allclose(block, (220, 20, 20), atol=20)
    np.testing.assert_allclose(out[40:60, 10:30].reshape(-1, 3).mean(axis=0), 128, atol=5)


def _with_orientation(image, orientation):
    exif = Image.Exif()
    exif[0x0112] = orientation
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", exif=exif.tobytes())
    buf.seek(0)
    return Image.open(buf)


def test_raw_without_rawpy_names_the_extra(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_rawpy(name, *args, **kwargs):
        if name == "rawpy":
            raise ImportError("no rawpy")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rawpy)
    path = tmp_path / "DSC_0001.NEF"
    path.write_bytes(b"not really a raw file")
    with pytest.raises(RockrotateError, match=r"DSC_0001.NEF.*rockrotate\[raw\]"):
        read_image(path)


def test_reduced_decode_halves_the_size(tmp_path, rng):
    image = np.repeat(np.repeat(_rgb(rng, 16, 24), 4, 0), 4, 1)
    Image.fromarray(image).save(tmp_path / "a.jpg", quality=95)
    assert read_image(tmp_path / "a.jpg", reduce=2).shape == (32, 48, 3)
