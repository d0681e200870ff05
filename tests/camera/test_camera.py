"""Camera model (paper 2, eqs 1–2), distortion and camera files."""

import cv2
import numpy as np
import pytest

import calib
from calib import Camera, InputError, load_camera

# Asymmetric values everywhere, so that a swapped x/y or a transposition shows up.
CAM = Camera(ncx=768, nfx=512, sensor_dx_mm=0.0084, sensor_dy_mm=0.0098, cx=261.5, cy=237.25, sx=1.043,
             focal_mm=16.0)


def test_frame_buffer_formula_eq2():
    xy = np.array([[1.2, -0.7], [-0.3, 0.45]])
    uv = CAM.image_mm_to_pixels(xy)
    dx = 0.0084 * 768 / 512
    np.testing.assert_allclose(uv[:, 0], 1.043 * xy[:, 0] / dx + 261.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(uv[:, 1], xy[:, 1] / 0.0098 + 237.25, rtol=0, atol=1e-12)
    np.testing.assert_allclose(CAM.pixels_to_image_mm(uv), xy, atol=1e-14)


def test_camera_matrix_round_trip():
    K = CAM.camera_matrix()
    dx = 0.0084 * 768 / 512
    np.testing.assert_allclose(K, [[16 * 1.043 / dx, 0, 261.5], [0, 16 / 0.0098, 237.25], [0, 0, 1]])
    back = Camera.from_camera_matrix(K, pixel_size_mm=[dx, 0.0098])
    np.testing.assert_allclose(back.camera_matrix(), K, rtol=1e-14)
    assert back.focal_mm == pytest.approx(16.0, rel=1e-14)
    assert back.sx == pytest.approx(1.043, rel=1e-14)


def test_projection_matches_cv2_projectPoints():
    rng = np.random.default_rng(3)
    p_cam = np.column_stack([rng.uniform(-80, 90, 20), rng.uniform(-60, 70, 20), rng.uniform(500, 900, 20)])
    ours = CAM.project(p_cam)
    theirs, _ = cv2.projectPoints(p_cam, np.zeros(3), np.zeros(3), CAM.camera_matrix(), None)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)


def test_tsai_kappa1_definition_and_inverse():
    cam = CAM.replace(kappa1=-6e-4 / 0.25)
    rng = np.random.default_rng(4)
    uv_d = np.column_stack([rng.uniform(0, 512, 50), rng.uniform(0, 480, 50)])
    # Willson: undistorted = distorted (1 + kappa1 r_d^2), r_d in mm of the distorted point.
    xd = (uv_d[:, 0] - cam.cx) * cam.dx_mm / cam.sx
    yd = (uv_d[:, 1] - cam.cy) * cam.sensor_dy_mm
    factor = 1 + cam.kappa1 * (xd**2 + yd**2)
    xy_u = cam.pixels_to_image_mm(uv_d)
    np.testing.assert_allclose(xy_u, np.column_stack([xd * factor, yd * factor]), atol=1e-15)
    np.testing.assert_allclose(cam.image_mm_to_pixels(xy_u), uv_d, atol=1e-9)


def test_opencv_distortion_round_trip_and_against_cv2():
    K = np.array([[535.9, 0, 342.3], [0, 541.2, 235.6], [0, 0, 1]])
    dist = np.array([-0.266, -0.0386, 0.00178, -0.00028, 0.238])
    cam = Camera.from_camera_matrix(K, dist)
    rng = np.random.default_rng(5)
    p_cam = np.column_stack([rng.uniform(-0.3, 0.35, 30), rng.uniform(-0.25, 0.2, 30), np.ones(30)]) * 700
    ours = cam.project(p_cam)
    theirs, _ = cv2.projectPoints(p_cam, np.zeros(3), np.zeros(3), K, dist)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)
    ideal = cam.project(p_cam, distort=False)
    np.testing.assert_allclose(cam.undistort_pixels(ours), ideal, atol=1e-6)


def test_load_tsai_yaml(tmp_path):
    f = tmp_path / "cam.yaml"
    f.write_text("model: tsai\nncx: 768\nnfx: 512\nsensor_dx_mm: 0.0084\nsensor_dy_mm: 0.0098\n"
                 "cx: 261.5\ncy: 237.25\nsx: 1.043\nfocal_mm: 16\nkappa1: -2.5e-4\n")
    cam = load_camera(f)
    assert cam == CAM.replace(kappa1=-2.5e-4)
    assert cam.dx_mm == pytest.approx(0.0126)


def test_load_opencv_yaml(tmp_path):
    f = tmp_path / "cam.yaml"
    f.write_text("model: opencv\ncamera_matrix: [[800, 0, 320.5], [0, 790, 241.25], [0, 0, 1]]\n"
                 "dist_coeffs: [0.1, -0.02, 0.001, 0.0005, 0.0]\npixel_size_mm: 0.005\n")
    cam = load_camera(f)
    np.testing.assert_allclose(cam.camera_matrix(), [[800, 0, 320.5], [0, 790, 241.25], [0, 0, 1]])
    assert cam.focal_mm == pytest.approx(790 * 0.005)
    assert cam.sx == pytest.approx(800 / 790)
    assert cam.pitch_known
    assert cam.dist_coeffs == (0.1, -0.02, 0.001, 0.0005, 0.0)


def test_load_opencv_filestorage_as_shipped(data_dir):
    cam = load_camera(data_dir / "images" / "opencv_chessboard_9x6" / "left_intrinsics.yml")
    fs = cv2.FileStorage(str(data_dir / "images" / "opencv_chessboard_9x6" / "left_intrinsics.yml"),
                         cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(cam.camera_matrix(), fs.getNode("camera_matrix").mat(), rtol=1e-15)
    np.testing.assert_allclose(cam.dist_coeffs, fs.getNode("distortion_coefficients").mat().ravel())
    assert not cam.pitch_known


@pytest.mark.parametrize("text, words", [
    ("model: tsai\nncx: 576\nnfx: 576\nsensor_dy_mm: 0.023\ncx: 1\ncy: 2\n", "missing key 'sensor_dx_mm'"),
    ("model: tsai\nncx: 576\nnfx: 576\nsensor_dx_mm: -0.023\nsensor_dy_mm: 0.023\ncx: 1\ncy: 2\n",
     "`sensor_dx_mm` must be a number > 0, got -0.023"),
    ("model: tsai\nncx: 576\nnfx: 576\nsensor_dx_mm: 0.023\nsensor_dy_mm: 0.023\ncx: 1\ncy: 2\nfocal: 3\n",
     "unknown key 'focal'"),
    ("model: pinhole\n", "'model' must be 'tsai' or 'opencv'"),
    ("model: opencv\ncamera_matrix: [[1, 0, 2], [0, 1, 2]]\n", "shape (3, 3), got (2, 3)"),
    ("- 1\n- 2\n", "expected a YAML mapping"),
    ("", "empty"),
])
def test_bad_camera_files_name_the_file(tmp_path, text, words):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(InputError) as err:
        load_camera(f)
    assert words in str(err.value)
    assert str(f) in str(err.value)


def test_missing_camera_file(tmp_path):
    with pytest.raises(InputError, match="camera file .*nope.yaml: cannot read"):
        load_camera(tmp_path / "nope.yaml")


def test_kappa1_and_dist_coeffs_are_exclusive():
    with pytest.raises(InputError, match="not both"):
        CAM.replace(kappa1=1e-4, dist_coeffs=(0.1, 0, 0, 0))


def test_public_api_names():
    for name in ("load_camera", "solve_extrinsics", "IncrementalExtrinsics", "DegenerateConfigurationError"):
        assert hasattr(calib, name)
