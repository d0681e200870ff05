"""calibrate_intrinsics against published results and OpenCV on the same input: Zhang's five
views, and OpenCV's 13 left chessboard photos."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from calib import calibrate_intrinsics, load_camera
from calib.camera import Camera
from calib.targets import detect_all, load_mask, views_from_detections

DATA = Path(__file__).resolve().parents[1] / "data"
ZHANG = DATA / "zhang"
LEFT = DATA / "images" / "opencv_chessboard_9x6"
START = Camera.from_camera_matrix(np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]))
#: OpenCV's criteria tight enough that its minimum is the numerical one.
TIGHT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-16)


def as_float32(a):
    """OpenCV's calibrateCamera works on float32 points: give calib the same numbers."""
    return np.asarray(a, dtype=np.float32).astype(float)


def zhang_views():
    plane = np.loadtxt(ZHANG / "Model.txt").reshape(-1, 2)
    p = as_float32(np.column_stack([plane, np.zeros(len(plane))]))
    return [(p, as_float32(np.loadtxt(ZHANG / f"data{k}.txt").reshape(-1, 2))) for k in range(1, 6)]


def opencv_calibration(views, size, flags):
    rms, K, dist, _, _ = cv2.calibrateCamera([v[0].astype(np.float32) for v in views],
                                             [v[1].astype(np.float32) for v in views], size, None, None,
                                             flags=flags, criteria=TIGHT)
    return rms, K, dist.ravel()


def test_zhang_k1_k2_equals_opencv_and_is_near_zhangs_published_result():
    views = zhang_views()
    res = calibrate_intrinsics(views, START, estimate="k1,k2", warp=False)
    rms, K, dist = opencv_calibration(views, (640, 480), cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3)
    ours = [res.values[n] for n in ("fx", "fy", "cx", "cy", "k1", "k2")]
    np.testing.assert_allclose(ours, [K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist[0], dist[1]], rtol=1e-6)
    assert res.rms_px == pytest.approx(rms, abs=1e-6)
    # Zhang's own figures (his model has a skew term gamma = 0.2045, OpenCV's has none)
    alpha, gamma, beta, u0, v0 = np.loadtxt(ZHANG / "calibration-result-zhang-withdistortion.txt", max_rows=1)
    k1, k2 = np.loadtxt(ZHANG / "calibration-result-zhang-withdistortion.txt", skiprows=2, max_rows=1)
    np.testing.assert_allclose(ours[:4], [alpha, beta, u0, v0], atol=0.5)  # px; his sigma about 1 px
    np.testing.assert_allclose(ours[4:], [k1, k2], atol=2e-3)


@pytest.fixture(scope="module")
def left_views():
    mask = load_mask(LEFT / "mask.yaml")
    detected = detect_all(sorted(str(p) for p in LEFT.glob("left*.jpg")), mask)
    views, errors = views_from_detections(detected, mask)
    assert errors == [] and len(views) == 13
    return views


def test_left_photos_equal_opencv_on_the_same_corners(left_views):
    pairs = [(as_float32(v.p_view_mm), as_float32(v.uv_px)) for v in left_views]
    res = calibrate_intrinsics(pairs, START, estimate="k1,k2,p1,p2,k3", warp=False)
    rms, K, dist = opencv_calibration(pairs, (640, 480), 0)
    names = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    np.testing.assert_allclose([res.values[n] for n in names], [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *dist],
                               rtol=1e-6, atol=1e-9)
    assert res.rms_px == pytest.approx(rms, abs=1e-6)


def test_left_photos_near_the_shipped_calibration(left_views):
    """left_intrinsics.yml was calibrated with fx = fy (CALIB_FIX_ASPECT_RATIO): calib's fx and
    fy (free) are within 0.6% of it, the centre within 2 px."""
    res = calibrate_intrinsics(left_views, START, estimate="k1,k2,p1,p2,k3", warp=False)
    shipped = load_camera(LEFT / "left_intrinsics.yml").camera_matrix()
    K = res.camera_matrix
    np.testing.assert_allclose(np.diag(K)[:2], np.diag(shipped)[:2], rtol=6e-3)
    np.testing.assert_allclose(K[:2, 2], shipped[:2, 2], atol=2.0)
    assert res.image_size == (640, 480)
    assert res.rms_px < 0.2
