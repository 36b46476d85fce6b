"""Bad input, each case its own test: a one-line RockrotateError naming the file, never None."""
import numpy as np
import pytest
from PIL import Image

from rockrotate.errors import RockrotateError
from rockrotate.io.write import write_image
from rockrotate.measure import measure_image


def test_missing_file(tmp_path):
    with pytest.raises(RockrotateError, match=r"nothere\.jpg: no such file"):
        measure_image(tmp_path / "nothere.jpg")


def test_empty_file(tmp_path):
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(RockrotateError, match=r"empty\.png: empty file"):
        measure_image(tmp_path / "empty.png")


def test_truncated_jpeg(tmp_path, paint):
    path = write_image(tmp_path / "cut.jpg", paint(seed=1, pattern="mixed", length_px=400,
                                                   height_px=100).image)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RockrotateError, match=r"cut\.jpg: .*truncated"):
        measure_image(path)


def test_text_file_named_jpg(tmp_path):
    (tmp_path / "notes.jpg").write_text("beads: 3 mm red, 5 mm blue\n")
    with pytest.raises(RockrotateError, match=r"notes\.jpg: not a readable image"):
        measure_image(tmp_path / "notes.jpg")


def test_one_pixel_image(tmp_path):
    Image.fromarray(np.zeros((1, 1, 3), np.uint8)).save(tmp_path / "dot.png")
    with pytest.raises(RockrotateError, match=r"dot\.png: image is 1x1 px, too small"):
        measure_image(tmp_path / "dot.png")


def test_image_with_no_beads(tmp_path, rng):
    # a smooth grey gradient with sensor noise: nothing textured like a bead bed
    ramp = np.linspace(60, 200, 400)[None, :, None] * np.ones((300, 1, 3))
    image = np.clip(ramp + rng.normal(0, 2, ramp.shape), 0, 255).astype(np.uint8)
    path = write_image(tmp_path / "wall.png", image)
    with pytest.raises(RockrotateError, match=r"wall\.png: no bead-filled tube"):
        measure_image(path)


def test_one_colour_only_gives_zero(paint):
    painted = paint(seed=1, pattern="mixed", length_px=700, height_px=180,
                    volume_fraction_a=1.0)
    result = measure_image(painted.image)
    assert result.intensity_of_segregation == 0.0
    assert result.fraction_a == 1.0
    assert result.cells_used == 80


def test_grid_larger_than_region(paint):
    painted = paint(seed=1, pattern="mixed", length_px=400, height_px=100)
    with pytest.raises(RockrotateError, match=r"grid 200x20 is larger than the tube region"):
        measure_image(painted.image, grid=(200, 20))
