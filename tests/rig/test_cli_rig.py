"""calib rig from the command line: OpenCV's stereo pairs end to end, the files it writes, and
its bad input (each one line naming the input)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from calib.camera import load_camera
from tests.badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

PAIRS = Path(__file__).resolve().parents[1] / "data" / "images" / "opencv_chessboard_9x6"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The pairs' images, mask and each side's camera file from calib intrinsics."""
    d = tmp_path_factory.mktemp("pairs")
    for p in list(PAIRS.glob("left*.jpg")) + list(PAIRS.glob("right*.jpg")) + [PAIRS / "mask.yaml"]:
        shutil.copy(p, d / p.name)
    for side in ("left", "right"):
        images = sorted(str(p.name) for p in d.glob(f"{side}*.jpg"))
        proc = run_calib("intrinsics", "--mask", "mask.yaml", *images, "--yaml", f"{side}.yml", cwd=d)
        assert proc.returncode == 0, proc.stderr
    return d


def _rig(*extra, left="left*.jpg", right="right*.jpg"):
    return ["rig", "--mask", "mask.yaml", "--camera", "left=left.yml", "--images", f"left={left}",
            "--camera", "right=right.yml", "--images", f"right={right}", *extra]


def test_stereo_pair_end_to_end(workdir):
    proc = run_calib(*_rig("--json", "rig.json", "--yaml", "stereo.yml", "--no-validation"), cwd=workdir)
    assert proc.returncode == 0, proc.stderr
    for name in ("rig.json", "stereo.yml", "stereo-left.yml", "stereo-right.yml"):
        assert f"wrote {name}" in proc.stdout
    data = json.loads((workdir / "rig.json").read_text())
    assert [c["name"] for c in data["cameras"]] == ["left", "right"] and data["reference"] == "left"
    assert np.allclose(data["cameras"][0]["rig_from_camera"], np.eye(4))
    fs = cv2.FileStorage(str(workdir / "stereo.yml"), cv2.FILE_STORAGE_READ)
    R, T = fs.getNode("R").mat(), fs.getNode("T").mat()
    for key in ("M1", "D1", "M2", "D2", "E", "F", "R1", "R2", "P1", "P2", "Q"):
        assert fs.getNode(key).mat() is not None, key
    fs.release()
    assert np.allclose(R, data["stereo"]["R"]) and np.allclose(T.ravel(), data["stereo"]["T"])
    assert 80 < np.linalg.norm(T) < 90  # the pair is about 83 mm apart (25 mm squares)
    right = load_camera(workdir / "stereo-right.yml")
    assert np.allclose(right.camera_matrix(), data["cameras"][1]["camera_matrix"])
    # the camera file is one that calib extrinsics reads
    proc = run_calib("extrinsics", "--camera", "stereo-right.yml", "--mask", "mask.yaml", "right01.jpg", cwd=workdir)
    assert proc.returncode == 0, proc.stderr


def test_glob_without_star(workdir):
    out = workdir / "bad.json"
    check_clean_failure(_rig("--json", out, left="left01.jpg"), cwd=workdir, code=EXIT_INPUT, names="left01.jpg",
                        problem=r"no '\*'", outputs=[out])


def test_name_given_twice(workdir):
    args = ["rig", "--mask", "mask.yaml", "--camera", "left=left.yml", "--images", "left=left*.jpg",
            "--camera", "left=right.yml", "--images", "right=right*.jpg"]
    check_clean_failure(args, cwd=workdir, code=EXIT_USAGE, names="left", problem="given twice")


def test_camera_with_no_shared_view(workdir):
    d = workdir / "apart"
    d.mkdir()
    for k, name in (("01", "x"), ("02", "y"), ("03", "z")):
        shutil.copy(workdir / f"left{k}.jpg", d / f"left{k}.jpg")
        shutil.copy(workdir / f"right{k}.jpg", d / f"right_{name}.jpg")
    out = d / "bad.json"
    args = ["rig", "--mask", "../mask.yaml", "--camera", "left=../left.yml", "--images", "left=left*.jpg",
            "--camera", "right=../right.yml", "--images", "right=right_*.jpg", "--json", out]
    check_clean_failure(args, cwd=d, code=EXIT_DEGENERATE, names="camera left", problem="shares a placement with "
                        "another", outputs=[out])


def test_two_disconnected_groups(workdir):
    d = workdir / "groups"
    d.mkdir()
    for k in ("01", "02", "03"):
        shutil.copy(workdir / f"left{k}.jpg", d / f"a{k}.jpg")
        shutil.copy(workdir / f"right{k}.jpg", d / f"b{k}.jpg")
    for k in ("11", "12", "13"):
        shutil.copy(workdir / f"left{k}.jpg", d / f"c{k}.jpg")
        shutil.copy(workdir / f"right{k}.jpg", d / f"d{k}.jpg")
    args = ["rig", "--mask", "../mask.yaml"]
    for name, cam in (("a", "left"), ("b", "right"), ("c", "left"), ("d", "right")):
        args += ["--camera", f"{name}=../{cam}.yml", "--images", f"{name}={name}*.jpg"]
    check_clean_failure(args, cwd=d, code=EXIT_DEGENERATE, names="{a, b} and {c, d}", problem="2 groups")


def test_image_that_matches_no_other_camera_is_a_warning(workdir):
    """A warning, not an error: the view is still a view of its camera (with --estimate-intrinsics it
    informs that camera's intrinsics) and one unmatched image must not lose the others; the line
    names the image."""
    d = workdir / "extra"
    d.mkdir()
    for p in list(workdir.glob("left*.jpg")) + list(workdir.glob("right*.jpg")) + list(workdir.glob("*.y*ml")):
        shutil.copy(p, d / p.name)
    (d / "right01.jpg").unlink()
    proc = run_calib(*_rig("--no-validation"), cwd=d)
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if "placement '01'" in x]
    assert len(lines) == 1 and lines[0].startswith("calib: warning: left01.jpg: no other camera has a view")


def test_render_rig_preset_refuses_single_camera_options(tmp_path):
    out = tmp_path / "pair"
    check_clean_failure(["render", "--preset", "stereo", "--out", out, "--k1", "0.1"], cwd=tmp_path, code=EXIT_USAGE,
                        names="--k1", problem="not an option of the rig presets", folders=[out])


def test_glob_that_matches_nothing(workdir):
    check_clean_failure(_rig(left="nothing*.jpg"), cwd=workdir, code=EXIT_INPUT, names="nothing*.jpg",
                        problem="no file matches")
