"""rockrotate.io.experiment: folder layouts, natural order, manifest, problem reports."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rockrotate.errors import RockrotateError
from rockrotate.io.experiment import (find_experiments, find_images, image_size_problems,
                                      natural_key)


def touch(folder: Path, names):
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        (folder / name).write_bytes(b"")


def test_natural_sort():
    names = ["img10.jpg", "img2.jpg", "IMG1.jpg", "img2b.jpg"]
    assert sorted(names, key=natural_key) == ["IMG1.jpg", "img2.jpg", "img2b.jpg", "img10.jpg"]


def test_four_folder_layout_in_natural_order(tmp_path):
    for trial in ("rock_rotate", "control"):
        for side in ("left", "right"):
            touch(tmp_path / trial / side, ["DSC_10.jpg", "DSC_9.JPG", "DSC_100.tif",
                                            "DSC_9.labels.png", ".hidden.jpg", "notes.txt"])
    found = find_images(tmp_path)
    assert found.problems == [] and found.layout == "folders"
    rows = found.images[(found.images.trial == "control") & (found.images.side == "right")]
    assert [Path(p).name for p in rows["path"]] == ["DSC_9.JPG", "DSC_10.jpg", "DSC_100.tif"]
    assert list(rows["step"]) == [0, 1, 2]
    assert list(found.images.columns) == ["trial", "side", "step", "path"]


def test_missing_side_and_unequal_counts_are_reported_not_fatal(tmp_path):
    touch(tmp_path / "rock_rotate" / "left", ["a1.png", "a2.png", "a3.png"])
    touch(tmp_path / "rock_rotate" / "right", ["b1.png", "b2.png"])
    touch(tmp_path / "control" / "left", ["c1.png"])
    found = find_images(tmp_path)
    assert f"{tmp_path / 'control' / 'right'}: missing side (no images)" in found.problems
    assert (f"{tmp_path}: unequal step counts in rock_rotate: left 3, right 2"
            in found.problems)
    assert len(found.images) == 6


def test_missing_trial_is_reported(tmp_path):
    touch(tmp_path / "rock_rotate" / "left", ["a1.png"])
    found = find_images(tmp_path)
    assert f"{tmp_path / 'control'}: missing trial" in found.problems


def test_single_sequence_with_manifest(tmp_path):
    touch(tmp_path / "left", [f"s{i}.jpg" for i in range(1, 11)])
    touch(tmp_path / "right", [f"t{i}.jpg" for i in range(1, 11)])
    (tmp_path / "manifest.toml").write_text(
        '[sequence]\ncontrol_start = 6\n[sequence.right]\ncontrol_first = "t5.jpg"\n')
    found = find_images(tmp_path)
    assert found.layout == "sequence"
    counts = found.images.groupby(["trial", "side"]).size().to_dict()
    assert counts == {("control", "left"): 4, ("rock_rotate", "left"): 6,
                      ("control", "right"): 6, ("rock_rotate", "right"): 4}
    control_left = found.images[(found.images.trial == "control") & (found.images.side == "left")]
    assert Path(control_left["path"].iloc[0]).name == "s7.jpg"
    assert list(control_left["step"]) == [0, 1, 2, 3]


@pytest.mark.parametrize("manifest, message", [
    ("[sequence]\ncontrol_start = 0\n", "control_start must be an integer in \\[1, 9\\]"),
    ('[sequence]\ncontrol_first = "x.jpg"\n', "control_first = 'x.jpg' is not an image"),
    ("[other]\n", "needs a \\[sequence\\] table"),
])
def test_bad_manifest_is_named(tmp_path, manifest, message):
    touch(tmp_path / "left", [f"s{i}.jpg" for i in range(10)])
    (tmp_path / "manifest.toml").write_text(manifest)
    with pytest.raises(RockrotateError, match=message):
        find_images(tmp_path)


def test_not_an_experiment(tmp_path):
    with pytest.raises(RockrotateError, match="not an experiment folder"):
        find_images(tmp_path)
    with pytest.raises(RockrotateError, match="not a folder"):
        find_images(tmp_path / "nope")
    touch(tmp_path / "control" / "left", ["readme.txt"])
    with pytest.raises(RockrotateError, match="no images found"):
        find_images(tmp_path)


def test_mixed_image_sizes_name_the_odd_file_per_camera():
    # Each side is its own camera: right's 600x90 is fine, left's c.jpg is odd.
    table = pd.DataFrame({"path": ["a.jpg", "b.jpg", "c.jpg", "d.jpg", "e.jpg", "f.jpg"],
                          "side": ["left"] * 4 + ["right"] * 2,
                          "height_px": [100, 100, 120, np.nan, 90, 90],
                          "width_px": [400, 400, 400, np.nan, 600, 600]})
    assert image_size_problems(table) == [
        "c.jpg: image size 400x120 px differs from the other images' 400x100 px from the "
        "same camera"]


def test_find_experiments_skips_outputs_and_does_not_descend(tmp_path):
    touch(tmp_path / "b10" / "control" / "left", ["x.png"])
    touch(tmp_path / "b2" / "control" / "left", ["x.png"])
    touch(tmp_path / "b2" / "control" / "left" / "control" / "left", ["x.png"])
    touch(tmp_path / "b2-analysis" / "control" / "left", ["x.png"])
    touch(tmp_path / "group" / "c1" / "rock_rotate" / "left", ["x.png"])
    found = find_experiments(tmp_path)
    assert [p.relative_to(tmp_path).as_posix() for p in found] == ["b2", "b10", "group/c1"]
    with pytest.raises(RockrotateError, match="no experiment folders found"):
        find_experiments(tmp_path / "b2-analysis" / "control")
