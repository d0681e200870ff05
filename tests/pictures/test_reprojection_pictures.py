"""The reprojection record and the overlays drawn from it: where the marks go, what the solvers'
clients put in the record (checked against an independent projection of the fit), and the floor
(neither the targets nor the pictures import a solver)."""

from pathlib import Path

import numpy as np
import pytest
from test_architecture import edges

from calib.camera import load_camera
from calib.extrinsics import solve_views
from calib.intrinsics import calibrate_intrinsics, view_reprojections
from calib.pictures import Reprojection, draw_overlay
from calib.targets import detect_all, load_mask, views_from_detections
from calib.transforms import apply_transform, invert_transform

BOARD = Path(__file__).parents[1] / "data" / "images" / "opencv_chessboard_9x6"
SOLVERS = ("calib.extrinsics", "calib.intrinsics", "calib.handeye", "calib.slit", "calib.cli")


def reachable(graph: dict, start: str) -> set:
    seen, todo = set(), [start]
    while todo:
        for m in graph[todo.pop()]:
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


@pytest.mark.parametrize("package", ["calib.targets", "calib.pictures"])
def test_targets_and_pictures_reach_no_solver(package):
    graph = edges()
    for module in [m for m in graph if m == package or m.startswith(package + ".")]:
        bad = sorted(m for m in reachable(graph, module) if m.startswith(SOLVERS))
        assert bad == [], f"{module} imports {bad}"


def test_overlay_marks_detected_reprojected_and_the_magnified_residual():
    """A detection at (40, 60) with residual (2, 0) and gain 5: a green ring of radius 4 around
    it, a red dot at (42, 60), a yellow line to (50, 60); nothing else but the caption."""
    record = Reprojection("x", np.array([[40.0, 60.0]]), np.array([[2.0, 0.0]]), 2.0)
    np.testing.assert_array_equal(record.reprojected_px, [[42.0, 60.0]])
    img = draw_overlay(np.zeros((120, 160), np.uint8), record, gain=5).astype(int)
    for x, y in [(40, 64), (36, 60), (40, 56)]:  # the ring
        assert img[y, x, 1] > 120 and img[y, x, 0] == img[y, x, 2] == 0
    assert img[62, 42, 2] == 255 and img[62, 42, :2].max() == 0  # the red dot, below the line
    for x in (44, 46, 48):  # the residual line, yellow
        assert img[60, x, 1] > 150 and img[60, x, 2] > 200 and img[60, x, 0] == 0
    img[55:66, 35:52] = 0
    assert img[30:].max() == 0  # no axes without a pose, and the caption stays in the top band


@pytest.fixture(scope="module")
def board():
    mask = load_mask(BOARD / "mask.yaml")
    images = sorted(str(p) for p in BOARD.glob("left0[1-4].jpg"))
    return mask, load_camera(BOARD / "left_intrinsics.yml"), detect_all(images, mask)


def test_a_solved_view_gives_the_pixels_its_pose_projects(board):
    mask, camera, detected = board
    batch = solve_views(detected, mask, camera, method="refined")
    assert batch.errors == [] and len(batch.views) == 4
    for view in batch.views:
        (record,) = view.reprojections(mask)
        r = view.result
        expected = r.camera.project(apply_transform(invert_transform(r.world_from_camera), view.world_points(mask)))
        np.testing.assert_allclose(record.reprojected_px, expected, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(record.uv_px, view.detections[0].uv_px)
        assert record.image == view.images[0] and record.rms_px == r.rms_px and record.axis_mm == 3 * mask.spacing_mm
        img = draw_overlay(np.zeros((480, 640), np.uint8), record)
        o = np.round(r.camera.project(invert_transform(r.world_from_camera)[None, :3, 3])[0]).astype(int)
        assert img[o[1], o[0]].max() > 0  # the axes start at the projected world origin


def test_calibration_records_match_the_fit(board):
    """The overlay records (every detected point, recomputed from the pose) equal the fit's own
    residuals when no point was rejected; the picture records are the fit's views, renamed."""
    mask, camera, detected = board
    views, failures = views_from_detections(detected, mask)
    assert failures == []
    result = calibrate_intrinsics(views, camera, estimate="k1,k2")
    by_path = {p: d for p, d, _ in detected}
    overlays = view_reprojections(result, mask=mask, detections=by_path)
    assert [r.image for r in overlays] == [v.images[0] for v in result.views]
    for record, fit in zip(overlays, result.views):
        np.testing.assert_allclose(record.residual_px, fit.residuals_px, rtol=0, atol=1e-9)
        np.testing.assert_allclose(record.world_from_camera @ fit.camera_from_view, np.eye(4), atol=1e-12)
    names = {v.name: f"v{k}" for k, v in enumerate(result.views)}
    pictures = view_reprojections(result, names)
    assert [r.name for r in pictures] == list(names.values())
    assert all(r.image is None and r.camera is None for r in pictures)
