"""calib on real photographs (tests/data/images, see SOURCE.txt there).

- OpenCV's 13 left chessboard photos: calib's pose against cv2.solvePnP on the same
  corners, and against the extrinsic_parameters OpenCV shipped in left_intrinsics.yml;
- circle grids (camera_calibration_API): every image detected, consistent ordering;
- ROS-Industrial's 10x10 modified circle grid: origin dot, per-view RMS, axes;
- the CLI on the chessboard set (JSON and OpenCV FileStorage output).

Run with ``-s`` to see the tables.
"""

import json
import subprocess
import sys
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest

import calib
from calib.targets.detection import detect_file, read_image
from calib.targets.masks import load_mask
from calib.transforms import make_transform, matrix_from_rvec, rotation_angle_deg

IMAGES = Path(__file__).parents[1] / "data" / "images"
CHESS = IMAGES / "opencv_chessboard_9x6"
ROSI = IMAGES / "rosi_10x10"
ASYM = IMAGES / "circles_asymmetric_4x11"
SYM = IMAGES / "circles_symmetric_5x6"
#: left_intrinsics.yml's extrinsic_parameters rows are for these images, in this order.
CHESS_NAMES = [f"left{i:02d}.jpg" for i in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)]
#: The circle-grid camera is not documented: a long lens, fx ~ 2700-3100 px (SOURCE.txt).
CIRCLE_CAMERA_MATRIX = [[2700.0, 0.0, 320.0], [0.0, 2700.0, 240.0], [0.0, 0.0, 1.0]]


@cache
def _detections(folder: Path, names: tuple):
    mask = load_mask(folder / "mask.yaml")
    return mask, [detect_file(str(folder / n), mask) for n in names]


def _pngs(folder: Path) -> tuple:
    return tuple(sorted((p.name for p in folder.glob("*.png")), key=lambda n: (len(n), n)))


def _opencv_storage():
    fs = cv2.FileStorage(str(CHESS / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    try:
        return (fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat(),
                fs.getNode("extrinsic_parameters").mat())
    finally:
        fs.release()


def _pose_diff(a: np.ndarray, b: np.ndarray) -> tuple:
    """(rotation angle deg, translation distance mm) between two 4x4 camera_from_world."""
    return rotation_angle_deg(a[:3, :3], b[:3, :3]), float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def _points_in_camera(result, p_mask: np.ndarray) -> np.ndarray:
    cfw = result.camera_from_world
    return p_mask @ cfw[:3, :3].T + cfw[:3, 3]


def _z_towards_line_of_sight(result, p_mask: np.ndarray) -> float:
    """Cosine between the mask z axis and the ray from the camera to the mask centre, in
    the camera frame: > 0 when z points away from the camera (into the board)."""
    centre = _points_in_camera(result, p_mask).mean(axis=0)
    return float(result.camera_from_world[:3, 2] @ centre / np.linalg.norm(centre))


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


# -- 1. OpenCV chessboard: calib against solvePnP and OpenCV's shipped extrinsics ------------

def test_chessboard_pose_matches_solvepnp_and_opencv_extrinsics():
    camera = calib.load_camera(CHESS / "left_intrinsics.yml")
    K, dist, shipped = _opencv_storage()
    assert shipped.shape == (13, 6)
    np.testing.assert_allclose(camera.camera_matrix(), K, rtol=0, atol=1e-9)
    np.testing.assert_allclose(camera.dist_coeffs, dist.ravel(), rtol=0, atol=0)
    _, detections = _detections(CHESS, tuple(CHESS_NAMES))
    assert [len(d.ids) for d in detections] == [54] * 13
    rows = []
    for i, (name, d) in enumerate(zip(CHESS_NAMES, detections)):
        np.testing.assert_array_equal(d.ids, np.arange(54))
        ours = calib.solve_extrinsics(d.p_mask, d.uv_px, camera, method="linear", fix_focal=True)
        assert ours.system == "coplanar" and "focal" in ours.fixed
        ok, rvec, tvec = cv2.solvePnP(d.p_mask, d.uv_px, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        pnp = make_transform(matrix_from_rvec(rvec), tvec)
        proj, _ = cv2.projectPoints(d.p_mask, rvec, tvec, K, dist)
        pnp_rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - d.uv_px) ** 2, axis=1))))
        ocv = make_transform(matrix_from_rvec(shipped[i, :3]), shipped[i, 3:] * 1000.0)  # m -> mm
        rows.append((name, ours.rms_px, *_pose_diff(ours.camera_from_world, pnp), pnp_rms,
                     *_pose_diff(ours.camera_from_world, ocv), *_pose_diff(pnp, ocv)))
    print("\nOpenCV left chessboard, 9x6, 25 mm, left_intrinsics.yml, calib fix_focal=True (distortion removed)")
    print(f"{'view':12s}{'calib rms px':>13s}{'rot diff deg':>13s}{'trans diff mm':>14s}{'solvePnP rms':>13s}"
          f" | vs OpenCV shipped: {'calib deg':>9s}{'calib mm':>9s}{'PnP deg':>9s}{'PnP mm':>8s}")
    for r in rows:
        print(f"{r[0]:12s}{r[1]:13.3f}{r[2]:13.4f}{r[3]:14.3f}{r[4]:13.3f} | {'':19s}"
              f"{r[5]:9.4f}{r[6]:9.3f}{r[7]:9.4f}{r[8]:8.3f}")
    a = np.array([r[1:] for r in rows])
    print(f"largest calib-vs-solvePnP difference: rotation {a[:, 1].max():.4f} deg, translation {a[:, 2].max():.3f} mm;"
          f" calib rms max {a[:, 0].max():.3f} px (solvePnP {a[:, 3].max():.3f} px)")
    print(f"largest calib-vs-OpenCV-shipped difference: rotation {a[:, 4].max():.4f} deg, "
          f"translation {a[:, 5].max():.3f} mm (solvePnP vs shipped: {a[:, 6].max():.4f} deg, {a[:, 7].max():.3f} mm)")
    # Measured (OpenCV 5.1.0): calib vs solvePnP at most 0.220 deg (left06) and 0.352 mm (left06),
    # at 300-400 mm range; calib rms 0.191-0.272 px against solvePnP's 0.173-0.248 px.
    assert a[:, 1].max() < 0.3 and a[:, 2].max() < 0.5
    assert a[:, 0].max() < 1.0
    assert a[:, 0].max() < 0.35
    # Against the shipped extrinsics (a full calibration by OpenCV's sample, on its own corners):
    # at most 0.671 deg and 1.096 mm (left02, where solvePnP itself is 0.564 deg / 1.024 mm off).
    # A 180-degree ordering flip of our corners would give ~180 deg here.
    assert a[:, 4].max() < 1.0 and a[:, 5].max() < 1.5


# -- 2. circle grids ------------------------------------------------------------------------

@pytest.mark.parametrize("folder,n_points", [(ASYM, 44), (SYM, 30)], ids=["asymmetric_4x11", "symmetric_5x6"])
def test_circle_grid_every_image_detected(folder, n_points):
    names = _pngs(folder)
    assert len(names) == 4
    mask, detections = _detections(folder, names)
    assert mask.n_points == n_points
    for name, d in zip(names, detections):
        assert len(d.ids) == n_points, name
        np.testing.assert_array_equal(d.ids, np.arange(n_points))
        assert d.image_size == (640, 480)


@pytest.mark.parametrize("folder", [ASYM, SYM], ids=["asymmetric_4x11", "symmetric_5x6"])
def test_circle_grid_pose_has_opencv_frame(folder):
    """Points in front of the camera and z into the board (away from the camera), with f
    fixed at 2700 px and with f free (coplanar solver)."""
    names = _pngs(folder)
    _, detections = _detections(folder, names)
    camera = calib.Camera.from_camera_matrix(CIRCLE_CAMERA_MATRIX)
    print(f"\n{folder.name}: {'image':34s}{'f':>6s}{'f px':>8s}{'rms px':>8s}{'min z':>8s}{'cos(z, ray)':>12s}")
    for name, d in zip(names, detections):
        for fix_focal in (True, False):
            r = calib.solve_extrinsics(d.p_mask, d.uv_px, camera, method="linear", fix_focal=fix_focal)
            assert r.system == "coplanar"
            z = _points_in_camera(r, d.p_mask)[:, 2]
            cos = _z_towards_line_of_sight(r, d.p_mask)
            print(f"{'':{len(folder.name) + 2}s}{name:34s}{'fixed' if fix_focal else 'free':>6s}"
                  f"{r.focal_length:8.0f}{r.rms_px:8.3f}{z.min():8.1f}{cos:12.3f}")
            assert np.all(z > 0), name
            # Measured: 0.971-0.999; the ordering flipped in handedness would give about -1.
            assert cos > 0.9, name
            # Measured rms 0.34-0.83 px, but 2.2-2.3 px on Image__2018-02-12__15-14-55 (asymmetric),
            # where solvePnP at f = 2700 gives 0.70 px: the linear method on a near-frontal,
            # long-focal view without a distortion model. Only a loose bound here.
            assert r.rms_px < 3.0, name


def test_asymmetric_grid_order_is_opencvs():
    """acircles keep OpenCV's (unambiguous) order: each calib point is the same index of
    cv2.findCirclesGrid's own result on the image."""
    names = _pngs(ASYM)
    mask, detections = _detections(ASYM, names)
    for name, d in zip(names, detections):
        gray = read_image(str(ASYM / name))
        found, centres = cv2.findCirclesGrid(gray, mask.pattern_size, flags=cv2.CALIB_CB_ASYMMETRIC_GRID)
        assert found, name
        c = centres.reshape(-1, 2)
        distance = np.linalg.norm(d.uv_px[:, None] - c[None], axis=2)
        np.testing.assert_array_equal(np.argmin(distance, axis=1), np.arange(44), err_msg=name)
        # Measured: at most 0.55 px apart (calib's own blob detector); the pitch is ~15-30 px.
        assert np.max(np.diag(distance)) < 1.0, name
        g = d.uv_px.reshape(mask.rows, mask.cols, 2)
        assert _cross(g[0, -1] - g[0, 0], g[-1, 0] - g[0, 0]) > 0, name  # OpenCV frame: clockwise


def test_symmetric_grid_follows_documented_rule():
    """circles without origin dot (calib.masks): point 0 is the one nearer the image's
    top-left (of the two 180-degree orders), and x -> y turns clockwise in the image."""
    names = _pngs(SYM)
    mask, detections = _detections(SYM, names)
    for name, d in zip(names, detections):
        g = d.uv_px.reshape(mask.rows, mask.cols, 2)
        first, last = d.uv_px[0], d.uv_px[-1]
        assert np.hypot(*first) < np.hypot(*last), name
        assert first.sum() < last.sum(), name
        assert _cross(g[0, -1] - g[0, 0], g[-1, 0] - g[0, 0]) > 0, name
        # Same points as OpenCV's own detection (in either of its orders).
        found, centres = cv2.findCirclesGrid(read_image(str(SYM / name)), mask.pattern_size,
                                             flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        assert found, name
        distance = np.linalg.norm(d.uv_px[:, None] - centres.reshape(-1, 2)[None], axis=2)
        assert np.max(np.min(distance, axis=1)) < 1.0, name
        assert len(set(np.argmin(distance, axis=1).tolist())) == 30, name


# -- 3. ROS-Industrial 10x10 modified circle grid --------------------------------------------

def _dark_blob_area(gray: np.ndarray, uv: np.ndarray, half: int) -> int:
    """Pixels of the dark blob at ``uv`` (Otsu threshold in a window): independent of calib's
    blob detector."""
    x, y = np.round(uv).astype(int)
    y0, x0 = max(y - half, 0), max(x - half, 0)
    win = gray[y0:y + half + 1, x0:x + half + 1]
    _, dark = cv2.threshold(win, 0, 1, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    _, labels = cv2.connectedComponents(dark.astype(np.uint8))
    cy, cx = y - y0, x - x0
    label = labels[cy, cx]
    if label == 0:  # centre pixel not dark: take the component nearest the centre
        ys, xs = np.nonzero(labels)
        k = np.argmin((ys - cy) ** 2 + (xs - cx) ** 2)
        label = labels[ys[k], xs[k]]
    return int(np.count_nonzero(labels == label))


def _line_residual(points: np.ndarray) -> float:
    """Largest distance (px) of 2-D points from their total-least-squares line."""
    c = points - points.mean(axis=0)
    normal = np.linalg.svd(c)[2][1]
    return float(np.max(np.abs(c @ normal)))


def test_rosi_10x10_origin_dot_rms_and_axes():
    names = tuple(f"{i}.png" for i in range(15))
    mask, detections = _detections(ROSI, names)
    camera = calib.load_camera(ROSI / "camera.yaml")
    s = mask.spacing_mm
    assert mask.origin_dot and mask.n_points == 100
    P = mask.points_mask()
    np.testing.assert_allclose(P[9], [9 * s, 0, 0])
    np.testing.assert_allclose(P[90], [0, 9 * s, 0])
    print("\nROS-Industrial 10x10 modified circle grid, camera.yaml, fix_focal=True")
    print(f"{'view':>5s}{'points':>7s}{'rms px':>8s}{'cos(z, ray)':>12s}{'dot0/others':>12s}{'row fit px':>11s}"
          f"{'col fit px':>11s}{'x dir deg':>10s}{'y dir deg':>10s}")
    stats = []
    for name, d in zip(names, detections):
        assert len(d.ids) == 100, name
        np.testing.assert_array_equal(d.ids, np.arange(100))
        r = calib.solve_extrinsics(d.p_mask, d.uv_px, camera, method="linear", fix_focal=True)
        assert r.system == "coplanar"
        assert np.all(_points_in_camera(r, d.p_mask)[:, 2] > 0), name
        cos = _z_towards_line_of_sight(r, d.p_mask)
        g = d.uv_px.reshape(10, 10, 2)
        # The big dot is point 0: its dark area against the largest of the other 99.
        pitch = np.median(np.linalg.norm(np.diff(g, axis=1), axis=2))
        gray = read_image(str(ROSI / name))
        areas = np.array([_dark_blob_area(gray, uv, int(0.5 * pitch)) for uv in d.uv_px])
        ratio = areas[0] / areas[1:].max()
        # x from point 0 to point 9 along a row of the image grid, y from point 0 to point 90
        # down a column; and the solved pose's projected mask x and y axes at point 0 point
        # along them (to the detected points 9 and 90).
        row_fit, col_fit = _line_residual(g[0]), _line_residual(g[:, 0])
        along_x = (g[0] - g[0, 0]) @ (g[0, 9] - g[0, 0])
        along_y = (g[:, 0] - g[0, 0]) @ (g[9, 0] - g[0, 0])
        assert np.all(np.diff(along_x) > 0) and np.all(np.diff(along_y) > 0), name
        cfw = r.camera_from_world
        axes = camera.project((np.array([[0, 0, 0], [9 * s, 0, 0], [0, 9 * s, 0]]) @ cfw[:3, :3].T) + cfw[:3, 3])

        def angle(a, b):
            return np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))

        x_deg, y_deg = angle(axes[1] - axes[0], g[0, 9] - g[0, 0]), angle(axes[2] - axes[0], g[9, 0] - g[0, 0])
        print(f"{name[:-4]:>5s}{len(d.ids):7d}{r.rms_px:8.3f}{cos:12.3f}{ratio:12.2f}{row_fit:11.2f}{col_fit:11.2f}"
              f"{x_deg:10.2f}{y_deg:10.2f}")
        stats.append((r.rms_px, cos, ratio, row_fit, col_fit, x_deg, y_deg))
        # ROS-I frame, z out of the printed face: x -> y anticlockwise in the image (v down).
        assert _cross(g[0, 9] - g[0, 0], g[9, 0] - g[0, 0]) < 0, name
    a = np.array(stats)
    print(f"rms max {a[:, 0].max():.3f} px (upstream's threshold 1.5 px); cos(z, ray) max {a[:, 1].max():.3f}; "
          f"dot-0 area ratio min {a[:, 2].min():.2f}; row/col line fit max {a[:, 3:5].max():.2f} px; "
          f"axis direction max {a[:, 5:7].max():.2f} deg")
    # Measured: rms 0.271-0.868 px (view 5); upstream's gtest allows 1.5 px.
    assert np.all(a[:, 0] < 1.0)
    # z towards the camera in every view (measured cos -0.731 .. -0.984; z into the board
    # would give > 0).
    assert np.all(a[:, 1] < -0.6)
    # The big dot's area is 2.36-3.92x the largest other dot's.
    assert np.all(a[:, 2] > 1.8)
    # A row / column of the grid is a straight image line: at most 1.34 px off (view 2, whose big
    # dot sits in the image corner at u = 10 px, where the uncorrected Kinect distortion is largest).
    assert np.all(a[:, 3:5] < 2.0)
    # Projected mask x / y axes at point 0 point to the detected points 9 / 90: at most 0.88 deg.
    assert np.all(a[:, 5:7] < 1.5)


# -- 4. CLI on the chessboard set ----------------------------------------------------------------

def test_cli_extrinsics_on_chessboard_photos(tmp_path):
    out_json, out_yml = tmp_path / "poses.json", tmp_path / "poses.yml"
    images = [str(CHESS / n) for n in CHESS_NAMES]
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera",
                           str(CHESS / "left_intrinsics.yml"), "--mask", str(CHESS / "mask.yaml"), *images,
                           "--fix-focal", "--json", str(out_json), "--yaml", str(out_yml)],
                          check=False, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "13 views solved, 0 failed" in proc.stdout
    data = json.loads(out_json.read_text())
    assert len(data["views"]) == 13 and data["errors"] == []
    assert [v["image"] for v in data["views"]] == images
    for v in data["views"]:
        assert v["n_points"] == 54 and v["rms_px"] < 1.0 and v["fixed"] == ["focal", "sx"]
    fs = cv2.FileStorage(str(out_yml), cv2.FILE_STORAGE_READ)
    try:
        assert fs.isOpened()
        K, _, _ = _opencv_storage()
        np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), K, rtol=0, atol=1e-9)
        assert int(fs.getNode("n_views").real()) == 13
        node = fs.getNode("views")
        assert node.size() == 13
        for i, v in enumerate(data["views"]):
            view = node.at(i)
            assert view.getNode("image").string() == v["image"]
            np.testing.assert_allclose(view.getNode("rvec").mat().ravel(), v["camera_from_world"]["rvec"],
                                       rtol=0, atol=1e-9)
            np.testing.assert_allclose(view.getNode("tvec").mat().ravel(), v["camera_from_world"]["tvec"],
                                       rtol=0, atol=1e-9)
    finally:
        fs.release()
