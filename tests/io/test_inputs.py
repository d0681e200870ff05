"""Inputs read as they are meant: robot-pose rotation forms, camera-file numbers and ranges, the
--yaml camera round trip, the robot units warning, and slit correct-path's setup.

Independent truth: OpenCV's Rodrigues for UR rotation vectors, scipy's intrinsic Euler angles for
KUKA's A, B, C, OpenCV's own projection for the fitted distortion coefficients.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import InputError, load_camera, solve_extrinsics
from calib.handeye import calibrate_hand_eye
from calib.io import (
    load_points,
    load_robot_poses,
    opencv_distortion,
    robot_units_warning,
    safe_load_yaml,
    write_opencv_yaml,
)
from calib.transforms import make_transform

TESTS = Path(__file__).resolve().parents[1]
NCC = TESTS / "data" / "NCC_CD.DAT"
STAR = TESTS.parent / "samples" / "camera_star1.yaml"
ROSI = TESTS / "data" / "images" / "rosi_10x10"
CHESS = TESTS / "data" / "images" / "opencv_chessboard_9x6"
SLIT = TESTS.parent / "samples" / "slit"

RNG = np.random.default_rng(12)
T_MM = np.array([412.5, -120.25, 633.0])


def _poses(tmp_path, text, name="poses.csv", **kw):
    f = tmp_path / name
    f.write_bytes(text.encode("utf-8"))
    return load_robot_poses(f, **kw)


# --- robot-pose forms ----------------------------------------------------------------------

def test_ur_rotation_vector_is_opencv_rodrigues(tmp_path):
    rvec = np.array([0.3, -2.9, 0.4])  # |rvec| near pi, as UR reports a downward tool
    text = "image,x,y,z,rx,ry,rz\na.png,0.4125,-0.12025,0.633," + ",".join(repr(float(v)) for v in rvec) + "\n"
    T = _poses(tmp_path, text, units="m", rotation="rotvec")["a.png"]
    np.testing.assert_allclose(T[:3, :3], cv2.Rodrigues(rvec)[0], atol=1e-14)
    np.testing.assert_allclose(T[:3, 3], T_MM, rtol=1e-15)


def test_kuka_abc_is_intrinsic_zyx_degrees(tmp_path):
    abc = [30.0, -20.0, 110.0]
    T = _poses(tmp_path, "image,x,y,z,a,b,c\na.png,412.5,-120.25,633," + ",".join(map(str, abc)) + "\n")["a.png"]
    np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("ZYX", abc, degrees=True).as_matrix(), atol=1e-15)
    np.testing.assert_array_equal(T[:3, 3], T_MM)


def test_euler_forms_agree_by_name_and_radians(tmp_path):
    """rz,ry,rx (the contract's order) needs no flag; the same angles in another column order with
    zyx-deg, in radians with zyx-rad, and as a, b, c all give one rotation."""
    zyx = np.array([-75.0, 42.0, 170.0])
    ref = _poses(tmp_path, f"image,x,y,z,rz,ry,rx\na,1,2,3,{zyx[0]},{zyx[1]},{zyx[2]}\n")["a"]
    by_name = _poses(tmp_path, f"image,rx,ry,rz,x,y,z\na,{zyx[2]},{zyx[1]},{zyx[0]},1,2,3\n",
                     rotation="zyx-deg")["a"]
    rad = np.radians(zyx)
    in_rad = _poses(tmp_path, f"image,x,y,z,a,b,c\na,1,2,3,{rad[0]:.17g},{rad[1]:.17g},{rad[2]:.17g}\n",
                    rotation="zyx-rad")["a"]
    np.testing.assert_allclose(by_name, ref, atol=1e-15)
    np.testing.assert_allclose(in_rad, ref, atol=1e-14)
    np.testing.assert_allclose(ref[:3, :3], Rotation.from_euler("ZYX", zyx, degrees=True).as_matrix(), atol=1e-15)


def test_matrix_rows_row_major(tmp_path):
    R = Rotation.from_rotvec(RNG.normal(size=3)).as_matrix()
    T = make_transform(R, T_MM)
    header = "image," + ",".join(f"m{i}{j}" for i in range(4) for j in range(4))
    got = _poses(tmp_path, header + "\na.png," + ",".join(repr(float(v)) for v in T.ravel()) + "\n")["a.png"]
    np.testing.assert_allclose(got, T, atol=1e-15)
    # printed to 6 decimals, as controllers do: accepted, and made exactly orthonormal
    rounded = _poses(tmp_path, header + "\na.png," + ",".join(f"{v:.6f}" for v in T.ravel()) + "\n")["a.png"]
    assert np.abs(rounded[:3, :3].T @ rounded[:3, :3] - np.eye(3)).max() < 1e-15
    assert np.abs(rounded - T).max() < 2e-6


def test_utf8_bom_is_stripped(tmp_path):
    q = Rotation.from_euler("ZYX", [10, 20, 30], degrees=True).as_quat()
    text = "\ufeffimage,x,y,z,qx,qy,qz,qw\na.png,1,2,3," + ",".join(repr(float(v)) for v in q) + "\n"
    np.testing.assert_allclose(_poses(tmp_path, text)["a.png"][:3, 3], [1, 2, 3])
    f = tmp_path / "points.csv"
    f.write_bytes("\ufeffx,y,z,u,v\n1,2,3,4,5\n6,7,8,9,10\n".encode("utf-8"))
    p, _uv = load_points(f)
    np.testing.assert_array_equal(p, [[1, 2, 3], [6, 7, 8]])


@pytest.mark.parametrize("header", ["rx,ry,rz", "ry,rz,rx", "rx,rz,ry"])
def test_rx_ry_rz_orders_other_than_rz_ry_rx_are_refused(tmp_path, header):
    with pytest.raises(InputError, match="does not say what rx,ry,rz are .* give --robot-rotation"):
        _poses(tmp_path, f"image,x,y,z,{header}\na,1,2,3,0.1,0.2,0.3\n")


# --- camera files ----------------------------------------------------------------------------

def test_yaml_12_numbers():
    data = safe_load_yaml("a: -6e-4\nb: 1.0e10\nc: 576\nd: 0.023\ne: 1e\nf: '1e-4'\n")
    assert data == {"a": -6e-4, "b": 1e10, "c": 576, "d": 0.023, "e": "1e", "f": "1e-4"}
    assert isinstance(data["c"], int)


def test_camera_kappa1_in_yaml_11_exponent_form(tmp_path):
    f = tmp_path / "cam.yaml"
    f.write_text(STAR.read_text() + "kappa1: -6e-4\n")
    assert load_camera(f).kappa1 == -6e-4


def test_api_coordinates_out_of_range_are_named():
    p, uv = load_points(NCC)
    p[4, 1] = 1e300
    with pytest.raises(InputError, match=r"`world_mm` value 1e\+300 at point 4 \(0-based\) is out of range"):
        solve_extrinsics(p, uv, load_camera(STAR), method="linear")


# --- --yaml output: the camera read back is the camera solved ----------------------------------

def _round_trip(tmp_path, result) -> calib.Camera:
    out = tmp_path / "out.yml"
    write_opencv_yaml(out, [("view", result)])
    return load_camera(out)


@pytest.mark.parametrize("estimate", [(), ("kappa1", "center"), ("kappa1", "center", "sx")])
def test_yaml_round_trip_tsai_kappa1(tmp_path, estimate):
    cam = load_camera(STAR).replace(kappa1=-6e-4)
    r = solve_extrinsics(*load_points(NCC), cam, method="refined", estimate=estimate)
    back = _round_trip(tmp_path, r)
    assert back == r.camera
    if estimate:
        assert (back.cx, back.cy) != (cam.cx, cam.cy)  # the estimate, not the file's centre


def test_yaml_round_trip_opencv_with_distortion(tmp_path):
    cam = load_camera(CHESS / "left_intrinsics.yml")
    from calib.targets.detection import detect_file
    mask = calib.load_mask(CHESS / "mask.yaml")
    d = detect_file(CHESS / "left01.jpg", mask)
    r = solve_extrinsics(d.p_mask, d.uv_px, cam, method="refined", estimate=("k1", "k2"))
    back = _round_trip(tmp_path, r)
    assert back == r.camera
    fs = cv2.FileStorage(str(tmp_path / "out.yml"), cv2.FILE_STORAGE_READ)
    dist = fs.getNode("distortion_coefficients").mat().ravel()
    fs.release()
    np.testing.assert_array_equal(dist, r.camera.dist_coeffs)  # OpenCV's own model: written exactly


def test_kappa1_fit_matches_opencv_projection(tmp_path):
    """The fitted (k1, k2, k3) through cv2.projectPoints reproduce the Tsai camera's pixels to the
    stated residual; k1 is -kappa1 f^2 to first order."""
    cam = load_camera(STAR).replace(kappa1=-6e-4)
    dist, fit = opencv_distortion(cam)
    assert dist[2] == dist[3] == 0.0
    assert fit["max_px"] < 2e-3 and fit["rms_px"] < fit["max_px"]
    assert dist[0] == pytest.approx(6e-4 * 70.0**2, rel=2e-3)
    p_cam = np.column_stack([RNG.uniform(-0.06, 0.06, (200, 2)), np.ones(200)]) * 1000.0  # within the image
    ours = cam.project(p_cam)
    theirs, _ = cv2.projectPoints(p_cam, np.zeros(3), np.zeros(3), cam.camera_matrix(), dist)
    assert np.linalg.norm(ours - theirs.reshape(-1, 2), axis=1).max() <= fit["max_px"] * 1.01
    out = tmp_path / "o.yml"
    r = solve_extrinsics(*load_points(NCC), cam, method="linear", fix_focal=True)
    write_opencv_yaml(out, [("v", r)])
    text = out.read_text()
    assert "fitted to Tsai's kappa1" in text and "distortion_fit_max_px" in text


def test_cli_yaml_keeps_estimated_centre(tmp_path):
    out = tmp_path / "o.yml"
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(STAR), "--points",
                           str(NCC), "--estimate", "kappa1,center", "--json", str(tmp_path / "o.json"),
                           "--yaml", str(out)], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "o.json").read_text())
    back = load_camera(out)
    assert [back.cx, back.cy] == data["center_px"]
    assert back.kappa1 == data["kappa1"] and back.kappa1 != 0
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    view_K = fs.getNode("views").at(0).getNode("camera_matrix").mat()
    fs.release()
    np.testing.assert_array_equal(K, view_K)
    np.testing.assert_array_equal(K[:2, 2], data["center_px"])


# --- robot units warning: the real ROS-Industrial set, read with the wrong unit -----------------

@pytest.fixture(scope="module")
def rosi_views():
    from calib.targets.detection import detect_file
    mask = calib.load_mask(ROSI / "mask.yaml")
    names = [f"{k}.png" for k in range(15)]
    return names, [(d.p_mask, d.uv_px) for d in (detect_file(ROSI / n, mask) for n in names)]


@pytest.mark.parametrize("scale, units, expected", [
    (1.0, "m", None),            # right: no warning
    (1.0, "mm", "metres read as mm: .*load them with units='m' \\(load_robot_poses\\)"),
    (1000.0, "m", "mm read as metres: .*load them with units='mm' \\(load_robot_poses, the default\\)"),
])
def test_units_warning_on_rosi(tmp_path, rosi_views, scale, units, expected):
    names, views = rosi_views
    lines = (ROSI / "poses.csv").read_text().splitlines()
    rows = [lines[1]] + [",".join([f[0], *(repr(float(v) * scale) for v in f[1:4]), *f[4:]])
                         for f in (line.split(",") for line in lines[2:])]
    poses = _poses(tmp_path, "\n".join(rows) + "\n", units=units)
    r = calibrate_hand_eye([poses[n] for n in names], views, load_camera(ROSI / "camera.yaml"), fix_focal=True)
    units_warnings = [w for w in r.warnings if "robot positions look like" in w]
    if expected is None:
        assert units_warnings == []
    else:
        assert len(units_warnings) == 1 and __import__("re").search(expected, units_warnings[0])


def test_units_warning_ratio_window():
    """Synthetic stations: camera spread / robot spread of 1000 and 1/1000 warn; 1, 30 and 1/30 do not."""
    B = [make_transform(np.eye(3), RNG.normal(0, 200, 3)) for _ in range(6)]
    C = [np.linalg.inv(b) for b in B]  # camera at the flange, mask frame = world
    for s, warns in ((1.0, False), (30.0, False), (1 / 30, False), (1e-3, True), (1e3, True)):
        scaled = [make_transform(np.eye(3), b[:3, 3] * s) for b in B]
        assert bool(robot_units_warning(scaled, C)) == warns, s


# --- slit correct-path --pose: the setup named in the pose file ------------------------------

def test_correct_path_takes_the_setup_named_in_the_pose(tmp_path):

    def run(*a):
        return subprocess.run([sys.executable, "-m", "calib.cli", "slit", *map(str, a)], cwd=tmp_path,
                              capture_output=True, text=True, check=False)

    shutil.copy(SLIT / "fig6_setup.yaml", tmp_path / "setup.yaml")
    p = run("pose", "--setup", "setup.yaml", "--measurements", SLIT / "fig6_measurements.csv", "--json", "pose.json")
    assert p.returncode == 0, p.stderr
    a = run("correct-path", "--pose", "pose.json", "--path", SLIT / "fig6_path.csv", "--out", "a.csv")
    b = run("correct-path", "--pose", "pose.json", "--setup", "setup.yaml", "--path", SLIT / "fig6_path.csv",
            "--out", "b.csv")
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    assert "setup setup.yaml (named in pose.json)" in a.stdout
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    # the same as estimating the pose from the measurements with that setup ...
    c = run("correct-path", "--measurements", SLIT / "fig6_measurements.csv", "--setup",
            SLIT / "fig6_setup.yaml", "--path", SLIT / "fig6_path.csv", "--out", "c.csv")
    assert c.returncode == 0 and (tmp_path / "c.csv").read_text() == (tmp_path / "a.csv").read_text()
    # ... and not what the identity robot_from_ref (the old silent default) gives
    from calib.slit import correct_path, load_path, load_pose_json
    pts, _, _ = load_path(SLIT / "fig6_path.csv")
    identity = correct_path(pts, load_pose_json(tmp_path / "pose.json"))
    got, _, _ = load_path(tmp_path / "a.csv")
    assert np.abs(got - identity).max() > 1.0


def test_mask_file_reads_yaml_1_2_numbers(tmp_path):
    """`spacing_mm: 2.5e1` is a number in YAML 1.2 (PyYAML's 1.1 resolver reads it as a string)."""
    from calib.targets.masks import load_mask

    path = tmp_path / "mask.yaml"
    path.write_text("type: circles\nrows: 5\ncols: 6\nspacing_mm: 2.5e1\n")
    assert load_mask(path).spacing_mm == 25.0
