"""The bad-input corpus: ArUco and AprilTag mask files (``calib extrinsics --mask``)."""

from __future__ import annotations

import cv2
import pytest
import yaml
from badinput import EXIT_DEGENERATE, EXIT_INPUT, check_clean_failure

from calib.camera import Camera
from calib.targets.masks import mask_from_dict
from calib_synth.render import camera_from_mask_looking_at, render_view

K = [[1000.0, 0.0, 642.5], [0.0, 1000.0, 481.5], [0.0, 0.0, 1.0]]
BOARD = {"type": "aruco", "rows": 3, "cols": 4, "marker_mm": 40.0, "separation_mm": 10.0,
         "dictionary": "DICT_5X5_100"}


def _inputs(tmp_path, mask_doc):
    """camera.yaml, mask.yaml (mask_doc) and one render of the BOARD: the inputs of a run."""
    camera = tmp_path / "camera.yaml"
    camera.write_text(f"model: opencv\ncamera_matrix: {K}\n")
    mask = tmp_path / "mask.yaml"
    mask.write_text(yaml.safe_dump(mask_doc))
    board = mask_from_dict(BOARD)
    image, _ = render_view(board, Camera.from_camera_matrix(K), camera_from_mask_looking_at(board, 600, 20, 10),
                           (1280, 960))
    png = tmp_path / "view.png"
    cv2.imwrite(str(png), image)
    return [camera, mask, png]


@pytest.mark.parametrize("change, problem", [
    ({"dictionary": "DICT_5X5_99"}, r"mask\.yaml: unknown ArUco `dictionary` 'DICT_5X5_99'"),
    ({"type": "apriltag", "dictionary": "36h12"}, r"mask\.yaml: unknown AprilTag family `dictionary` '36h12'"),
    ({"ids": list(range(11)) + [100]}, r"mask\.yaml: `ids`: marker id 100 is not in DICT_5X5_100"),
    ({"ids": list(range(6))}, r"mask\.yaml: `ids` lists 6 ids but rows x cols = 3x4 makes 12 markers"),
    ({"first_id": 95}, r"mask\.yaml: `first_id` 95 \+ 12 markers runs past the 100 ids"),
])
def test_bad_marker_mask_file(tmp_path, change, problem):
    inputs = _inputs(tmp_path, {**BOARD, **change})
    out = tmp_path / "pose.json"
    check_clean_failure(["extrinsics", "--camera", inputs[0], "--mask", inputs[1], inputs[2], "--json", out],
                        cwd=tmp_path, code=EXIT_INPUT, names=inputs[1], problem=problem, inputs=inputs,
                        outputs=[out])


def test_wrong_ids_in_the_mask_file(tmp_path):
    """The board carries ids 0..11; a mask file saying 20..31 finds markers not in its layout."""
    inputs = _inputs(tmp_path, {**BOARD, "first_id": 20})
    out = tmp_path / "pose.json"
    check_clean_failure(["extrinsics", "--camera", inputs[0], "--mask", inputs[1], inputs[2], "--json", out],
                        cwd=tmp_path, code=EXIT_DEGENERATE, names=inputs[2],
                        problem=r"view\.png: marker id \d+ is not in the mask's layout .*check ids/rows/cols",
                        inputs=inputs, outputs=[out])
