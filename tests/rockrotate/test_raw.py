"""Camera RAW through the ``raw`` extra (rawpy / LibRaw): a painted tube written as a Bayer DNG.

A NEF cannot be made here (Nikon's format is read, not written, by the libraries available),
but LibRaw unpacks a NEF's raw data into the same Bayer mosaic a DNG stores, and everything
after that (demosaicing, white balance, colour matrix, output curve, orientation) is the code
path these tests exercise.
"""
import json

import numpy as np
import pytest

from rockrotate.cli import main
from rockrotate.errors import RockrotateError
from rockrotate.io.images import apply_orientation, read_image

from _rr_dng import write_dng


TUBE = dict(length_px=1200, height_px=300, seed=3, pattern="partial")
# Demosaicing interpolates the two missing channels of every pixel from its neighbours: away
# from edges the picture comes back within the 14-bit quantisation (1/64 of an 8-bit level);
# bead edges blur by about a pixel, as in the painter's Bayer "combined" hard case, which
# moves the mean colour by about a level (measured 0.04 levels median, mean colour 1.1).
MEDIAN_LEVELS = 0.5          # median |difference| per channel [8-bit levels]
MEAN_LEVELS = 2.0            # mean colour per channel [8-bit levels]
HARD_MAX, FRACTION_HARD = 0.02, 0.03   # the hard-case gates of test_accuracy


@pytest.fixture(scope="module")
def painted(paint):
    return paint(**TUBE)


@pytest.fixture(scope="module")
def dng(painted, tmp_path_factory):
    path = tmp_path_factory.mktemp("raw") / "DSC_0001.dng"
    write_dng(path, painted.image)
    return path


def test_dng_reads_at_full_depth_as_the_photograph(painted, dng):
    out = read_image(dng)
    assert out.dtype == np.uint16 and out.shape == painted.image.shape
    diff = np.abs(out / 257.0 - painted.image)
    assert np.median(diff) <= MEDIAN_LEVELS, np.median(diff)
    # channel order: the painted tube's mean colour comes back in the same channels
    np.testing.assert_allclose(out.reshape(-1, 3).mean(0) / 257.0,
                               painted.image.reshape(-1, 3).mean(0), atol=MEAN_LEVELS)


@pytest.mark.parametrize("orientation", [3, 6, 8])
def test_dng_orientation_is_applied_once(painted, dng, tmp_path, orientation):
    turned = tmp_path / f"turned{orientation}.dng"
    write_dng(turned, painted.image, orientation=orientation)
    np.testing.assert_array_equal(read_image(turned),
                                  apply_orientation(read_image(dng), orientation))


def test_measure_image_on_a_dng_meets_the_hard_case_gate(painted, dng):
    from rockrotate.measure import measure_image

    truth = painted.truth((4, 20))
    result = measure_image(dng, grid=(4, 20))
    assert abs(result.intensity_of_segregation - truth.intensity_of_segregation) <= HARD_MAX
    assert abs(result.fraction_a - truth.fraction_a) <= FRACTION_HARD


def test_cli_measures_a_dng_and_names_a_broken_one(dng, tmp_path, capsys):
    broken = tmp_path / "DSC_0002.NEF"
    broken.write_bytes(dng.read_bytes()[:4000])
    code = main(["measure", str(dng), str(broken), "--json"])
    rows = json.loads(capsys.readouterr().out)
    assert code != 0
    assert rows[0]["error"] is None and 0.0 < rows[0]["intensity_of_segregation"] < 1.0
    assert "DSC_0002.NEF" in rows[1]["error"] and "\n" not in rows[1]["error"]


def test_a_text_file_named_nef_is_a_one_line_error(tmp_path):
    path = tmp_path / "DSC_0003.NEF"
    path.write_text("not a raw file")
    with pytest.raises(RockrotateError, match=r"DSC_0003.NEF: not a readable RAW file"):
        read_image(path)
