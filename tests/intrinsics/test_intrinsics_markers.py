"""calib intrinsics on images of ArUco and AprilTag grid boards: the detection of the marker mask
types feeds the many-view calibration, which recovers the rendering camera."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from calib.camera import Camera
from calib.targets.masks import mask_from_dict
from calib_synth.render import camera_from_mask_looking_at, render_view

K_TRUE = np.array([[1000.0, 0.0, 642.5], [0.0, 1004.0, 479.5], [0.0, 0.0, 1.0]])
SIZE = (1280, 960)
#: (distance mm, tilt deg, roll deg, azimuth deg): tilted views about several axes
POSES = [(600, 35, 10, 0), (650, 30, 100, 60), (700, 40, 200, 120), (620, 25, 290, 200), (680, 45, 40, 280),
         (640, 20, 160, 330)]
BOARDS = {
    "aruco": {"type": "aruco", "rows": 4, "cols": 5, "marker_mm": 36.0, "separation_mm": 9.0,
              "dictionary": "DICT_4X4_50"},
    "apriltag": {"type": "apriltag", "rows": 3, "cols": 4, "marker_mm": 40.0, "separation_mm": 10.0,
                 "dictionary": "36h11"},
}


@pytest.mark.parametrize("kind", sorted(BOARDS))
def test_intrinsics_from_marker_board_images(tmp_path, kind):
    doc = BOARDS[kind]
    mask = mask_from_dict(doc)
    camera = Camera.from_camera_matrix(K_TRUE)
    images = []
    for k, pose in enumerate(POSES):
        image, _ = render_view(mask, camera, camera_from_mask_looking_at(mask, *pose), SIZE)
        path = tmp_path / f"view{k}.png"
        cv2.imwrite(str(path), image)
        images.append(path.name)
    (tmp_path / "mask.yaml").write_text(yaml.safe_dump(doc))
    start = {"model": "opencv", "camera_matrix": [[900.0, 0.0, 640.0], [0.0, 900.0, 480.0], [0.0, 0.0, 1.0]]}
    (tmp_path / "start.yaml").write_text(yaml.safe_dump(start))
    run = subprocess.run([sys.executable, "-m", "calib.cli", "intrinsics", "--camera", "start.yaml", "--mask",
                          "mask.yaml", *images, "--json", "out.json"], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["n_views"] == len(POSES)
    assert out["n_points"] == len(POSES) * mask.n_points  # every marker's corners in every view
    K = np.array(out["camera_matrix"])
    assert abs(K[0, 0] / K_TRUE[0, 0] - 1) < 5e-4 and abs(K[1, 1] / K_TRUE[1, 1] - 1) < 5e-4
    assert np.abs(K[:2, 2] - K_TRUE[:2, 2]).max() < 0.6
    assert out["rms_px"] < 0.05
