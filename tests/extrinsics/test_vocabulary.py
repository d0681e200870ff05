"""One vocabulary for the extrinsics result: ``focal_length`` with ``focal_length_unit`` ("mm" or
"px"), ``focal_length_mm`` f in mm only (None, JSON null, for a camera without pixel pitch), and
``method`` saying which method ran.

Independent truth: the pixels are OpenCV's projection (cv2.projectPoints) of known points
through a known camera matrix, so the focal length to find is the matrix's, in px, or the
lens's, in mm, when the pixel pitch is known.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from calib import IncrementalExtrinsics, solve_extrinsics
from calib.camera import Camera, camera_from_dict
from calib.transforms import make_transform, matrix_from_euler_zyx

REPO = Path(__file__).resolve().parents[2]
#: An OpenCV calibration: fx = fy = 1500 px (fx differs in one test), centre (640, 480).
K = np.array([[1500.0, 0.0, 640.0], [0.0, 1500.0, 480.0], [0.0, 0.0, 1.0]])


def _scene(K, n=40, coplanar=False, seed=0):
    """World points (N, 3) mm and their exact pixels (N, 2) through K, by cv2.projectPoints."""
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(-200, 200, n), rng.uniform(-150, 150, n),
                         np.zeros(n) if coplanar else rng.uniform(-100, 100, n)])
    camera_from_world = make_transform(matrix_from_euler_zyx(0.2, -0.3, 2.8), [30.0, -20.0, 1500.0])
    rvec = cv2.Rodrigues(camera_from_world[:3, :3])[0]
    uv, _ = cv2.projectPoints(p, rvec, camera_from_world[:3, 3], K, None)
    return p, uv.reshape(-1, 2)


@pytest.mark.parametrize("method", ["linear", "refined"])
@pytest.mark.parametrize("coplanar", [False, True])
def test_opencv_camera_focal_length_is_in_px(method, coplanar):
    p, uv = _scene(K, coplanar=coplanar)
    camera = camera_from_dict({"model": "opencv", "camera_matrix": K.tolist()})
    r = solve_extrinsics(p, uv, camera, method=method)  # an opencv camera keeps f: K's
    assert r.focal_length_unit == "px"
    assert r.focal_length == pytest.approx(K[0, 0], rel=1e-12)
    assert r.focal_length_mm is None  # f is known in px only
    d = json.loads(r.to_json())
    assert d["focal_length"] == pytest.approx(K[0, 0], rel=1e-12) and d["focal_length_unit"] == "px"
    assert d["focal_length_mm"] is None and "focal_units" not in d
    assert d["method"] == method == r.method
    assert f"f  = {K[0, 0]:.6f} px (fixed)" in r.summary()
    # f estimated from exact pixels: K's again
    free = solve_extrinsics(p, uv, camera, method=method, estimate=("f",))
    assert free.focal_length_unit == "px" and free.focal_length == pytest.approx(K[0, 0], rel=1e-8)
    assert "px (estimated)" in free.summary()
    if method == "refined":
        u = free.uncertainty
        assert u["focal_length"] > 0 and "focal_length_mm" not in u


def test_opencv_camera_with_fx_not_fy_gives_fy_and_sx():
    Kx = K.copy()
    Kx[0, 0] = 1512.0
    p, uv = _scene(Kx)
    r = solve_extrinsics(p, uv, Camera.from_camera_matrix(Kx), method="refined")
    assert r.focal_length_unit == "px"
    assert r.focal_length == pytest.approx(Kx[1, 1], rel=1e-12) and r.sx * r.focal_length == pytest.approx(Kx[0, 0])


@pytest.mark.parametrize("method", ["linear", "refined"])
def test_tsai_camera_focal_length_is_in_mm(method):
    # A Tsai camera: f = 12 mm, 0.008 mm pixels, N_cx = N_fx, S_x = 1: fx = fy = 1500 px
    camera = camera_from_dict({"model": "tsai", "ncx": 1280, "nfx": 1280, "sensor_dx_mm": 0.008,
                               "sensor_dy_mm": 0.008, "cx": 640, "cy": 480, "focal_mm": 11.0})  # a nominal f
    p, uv = _scene(K)
    r = solve_extrinsics(p, uv, camera, method=method)  # a tsai camera estimates f
    assert r.focal_length_unit == "mm" and r.focal_length == pytest.approx(1500.0 * 0.008, rel=1e-8)
    d = r.to_dict()
    assert d["focal_length_unit"] == "mm" and d["focal_length"] == d["focal_length_mm"] == r.focal_length_mm
    assert "focal_units" not in d
    assert "mm (estimated)" in r.summary()


def test_opencv_camera_with_pixel_size_is_in_mm():
    camera = camera_from_dict({"model": "opencv", "camera_matrix": K.tolist(), "pixel_size_mm": 0.008})
    p, uv = _scene(K)
    r = solve_extrinsics(p, uv, camera, method="linear")
    assert r.focal_length_unit == "mm" and r.focal_length == pytest.approx(1500.0 * 0.008, rel=1e-12)


@pytest.mark.parametrize("method", ["linear", "refined"])
def test_method_says_which_ran(method):
    p, uv = _scene(K, n=30)
    uv_bad = uv.copy()
    uv_bad[:4] += 60.0  # four gross outliers
    camera = Camera.from_camera_matrix(K)
    r = solve_extrinsics(p, uv_bad, camera, method=method, robust=True)
    assert r.method == method == r.to_dict()["method"] and not r.inliers[:4].any() and r.inliers[4:].all()
    assert (r.uncertainty is not None) == (method == "refined")
    assert r.summary().startswith(f"method {method} (")


def test_incremental_method_is_linear_rls():
    p, uv = _scene(K, n=10)
    inc = IncrementalExtrinsics(Camera.from_camera_matrix(K))
    results = [inc.add(a, b) for a, b in zip(p, uv)]
    last = results[-1]
    assert last.method == "linear-rls" == last.to_dict()["method"] and last.uncertainty is None
    assert last.focal_length_unit == "px" and last.focal_length == pytest.approx(K[0, 0], rel=1e-12)


def test_cli_json_and_yaml_give_the_focal_length_and_its_unit(tmp_path):
    p, uv = _scene(K)
    np.savetxt(tmp_path / "pts.txt", np.hstack([p, uv]), fmt="%.17g")
    (tmp_path / "cam.yaml").write_text(f"model: opencv\ncamera_matrix: {K.tolist()}\n")
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", "cam.yaml", "--points",
                           "pts.txt", "--json", "out.json", "--yaml", "out.yml"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.returncode == 0, proc.stderr
    assert f"f  = {K[0, 0]:.6f} px (fixed)" in proc.stdout and "method refined (" in proc.stdout
    d = json.loads((tmp_path / "out.json").read_text())
    assert d["focal_length"] == pytest.approx(K[0, 0], rel=1e-12) and d["focal_length_unit"] == "px"
    assert d["method"] == "refined"
    fs = cv2.FileStorage(str(tmp_path / "out.yml"), cv2.FILE_STORAGE_READ)
    view = fs.getNode("views").at(0)
    assert view.getNode("focal_length").real() == pytest.approx(K[0, 0], rel=1e-12)
    assert view.getNode("focal_length_unit").string() == "px"
    assert view.getNode("focal_length_mm").empty()  # f is known in px only
    fs.release()
