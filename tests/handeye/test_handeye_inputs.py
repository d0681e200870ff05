"""What ``calib handeye`` reads its stations from: pose rows matched to images (or points files)
by stem whatever the extension, and Tsai points files in place of images."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from badinput import run_calib

from calib.errors import InputError
from calib.io import load_points, load_robot_poses, poses_for_images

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


def _numbers_agree(a, b, path=""):
    """Every number of two JSON results equal to 1e-9 (relative above 1), every key the same;
    only the stations' names (their files) differ."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            if k != "name":
                _numbers_agree(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b)):
            _numbers_agree(u, v, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert abs(a - b) <= 1e-9 * max(1.0, abs(a)), (path, a, b)
    else:
        assert a == b, path


def test_points_files_give_the_result_of_the_images(tmp_path):
    """The stations written by --points-out from the images, fed back with --points (no mask
    file, rows 0.png matched to 0.txt by stem): the same result to 1e-9, every output written."""
    common = ["handeye", "--camera", ROSI / "camera.yaml", "--robot", ROSI / "poses.csv", "--robot-units", "m"]
    images = sorted(ROSI.glob("*.png"))
    a = run_calib(*common, "--mask", ROSI / "mask.yaml", *images, "--json", "a.json", "--points-out", "pts",
                  cwd=tmp_path)
    assert a.returncode == 0, a.stderr
    points = sorted((tmp_path / "pts").glob("*.txt"))
    assert [p.stem for p in points] == [p.stem for p in images]
    b = run_calib(*common, "--points", *points, "--json", "b.json", "--yaml", "b.yaml", "--points-out", "pts2",
                  cwd=tmp_path)
    assert b.returncode == 0, b.stderr
    ra, rb = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    assert [s["name"] for s in rb["stations"]] == [str(p) for p in points]
    _numbers_agree(ra, rb)
    assert yaml.safe_load((tmp_path / "b.yaml").read_text())["transformation"]
    for p in points:  # the points written again are the points read
        for x, y in zip(load_points(p), load_points(tmp_path / "pts2" / p.name)):
            np.testing.assert_array_equal(x, y)
    # the summary is the one of the images, but for the stations' names
    strip = [line for line in a.stdout.splitlines() if "wrote" not in line and ".png" not in line]
    assert strip == [line for line in b.stdout.splitlines() if "wrote" not in line and ".txt" not in line]
