"""What ``calib handeye`` reads its stations from: pose rows matched to images (or points files)
by stem whatever the extension, and Tsai points files in place of images."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calib.errors import InputError
from calib.io import load_robot_poses, poses_for_images

ROSI = Path(__file__).parents[1] / "data" / "images" / "rosi_10x10"


def test_rows_match_images_by_stem_whatever_the_extension():
    poses = load_robot_poses(ROSI / "poses.csv", "m")
    renamed = {k.replace(".png", ".bmp"): v for k, v in poses.items()}
    images = [f"/some/where/{k}.png" for k in (3, 0, 11)]
    got = poses_for_images(images, renamed, "poses.csv")
    for path, T in zip(images, got):
        np.testing.assert_array_equal(T, poses[Path(path).name])
    # an exact file name still wins over a stem: the row 3.png is 3.png's, not 3.bmp's
    both = {**renamed, "3.png": poses["4.png"]}
    np.testing.assert_array_equal(poses_for_images(images[:1], both, "poses.csv")[0], poses["4.png"])
    with pytest.raises(InputError, match=r"'/a/3.png' and '/b/3.jpg' both match the row '3.bmp'"):
        poses_for_images(["/a/3.png", "/b/3.jpg"], renamed, "poses.csv")
