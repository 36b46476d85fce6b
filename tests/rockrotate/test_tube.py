"""Tube geometry: user boxes, the frame mapping, and detection of level and tilted tubes."""
import numpy as np
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.tube import TubeGeometry, find_tube, parse_roi, tube_from_roi

TUBE = dict(length_px=900, height_px=220)


def test_roi_is_an_exact_crop():
    tube = tube_from_roi((10, 20, 110, 70), (100, 200, 3))
    assert tube.shape == (50, 100) and tube.angle_deg == 0.0 and tube.is_axis_aligned
    np.testing.assert_array_equal(tube.corners_xy, [[10, 20], [110, 20], [110, 70], [10, 70]])
    # tube-frame pixel (i, j) centre maps to image pixel centre (x0 + j + .5, y0 + i + .5)
    np.testing.assert_allclose(tube.tube_to_image(np.array([[0.5, 0.5], [49.5, 99.5]])),
                               [[10.5, 20.5], [109.5, 69.5]])


@pytest.mark.parametrize("roi", [(0, 0, 0, 10), (5, 5, 4, 10), (0, 0, 201, 10), (-1, 0, 5, 5)])
def test_roi_outside_the_image_is_an_error(roi):
    with pytest.raises(RockrotateError, match="roi"):
        tube_from_roi(roi, (100, 200, 3))


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "1,2,3,4,5", ""])
def test_parse_roi_rejects_bad_text(text):
    with pytest.raises(RockrotateError, match="X0,Y0,X1,Y1"):
        parse_roi(text)


def test_frame_round_trip_and_orientation():
    tube = TubeGeometry(origin_xy=(100.0, 400.0), angle_deg=30.0, length_px=300, height_px=80)
    rc = np.array([[0.0, 0.0], [10.0, 250.0], [80.0, 300.0]])
    np.testing.assert_allclose(tube.image_to_tube(tube.tube_to_image(rc)), rc, atol=1e-9)
    # counter-clockwise as seen: the right end is higher (smaller image y)
    right_end = tube.tube_to_image(np.array([0.0, 300.0]))
    assert right_end[1] < 400.0 and right_end[0] > 100.0


def test_level_tube_found_to_a_pixel(paint):
    painted = paint(seed=1, pattern="mixed", **TUBE)
    tube = find_tube(painted.image)
    # the side is where the wall's smoothness gives way to beads; 1 px is the edge blur
    assert np.abs(tube.corners_xy - painted.corners_xy).max() <= 1.5
    assert abs(tube.angle_deg) <= 0.1


@pytest.mark.parametrize("tilt", [30.0, -35.0])
def test_tilted_tube_found_with_its_angle(paint, tilt):
    painted = paint(seed=1, pattern="segregated", tilt_deg=tilt, **TUBE)
    tube = find_tube(painted.image)
    assert tube.angle_deg == pytest.approx(tilt, abs=0.15)
    assert np.abs(tube.corners_xy - painted.corners_xy).max() <= 1.5
    assert (tube.length_px, tube.height_px) == pytest.approx((900, 220), abs=2)


def test_uniform_image_has_no_tube(rng):
    image = np.clip(120 + rng.normal(0, 3, (200, 300, 3)), 0, 255).astype(np.uint8)
    with pytest.raises(RockrotateError, match="no bead-filled tube"):
        find_tube(image, name="flat.png")
