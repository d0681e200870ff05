"""Willson's Tsai data (tests/data, see SOURCE.txt) against his generating values.

Willson's convention: P_cam = R P_world + T, R = Rz(Rz) Ry(Ry) Rx(Rx), i.e. his
(R, T) is our camera_from_world.
"""

import numpy as np
import pytest
from conftest import DATA, willson_log

from calib import Camera, solve_extrinsics
from calib.io import load_points
from calib.transforms import apply_transform, euler_zyx_from_matrix, make_transform, matrix_from_euler_zyx

STAR_I = dict(ncx=576, nfx=576, sensor_dx_mm=0.023, sensor_dy_mm=0.023)


def generating(log):
    g = willson_log(log)["generation"]
    rx, ry, rz = np.radians(g["R_deg"])
    camera_from_world = make_transform(matrix_from_euler_zyx(rz, ry, rx), g["T"])
    cam = Camera(**STAR_I, cx=g["C"][0], cy=g["C"][1], sx=g["sx"], focal_mm=g["f"], kappa1=g["kappa1"])
    return g, cam, camera_from_world


def willson_pose(result):
    cw = result.camera_from_world
    a, b, c = np.degrees(euler_zyx_from_matrix(cw[:3, :3]))
    return cw[:3, 3], np.array([c, b, a])


@pytest.mark.parametrize("dat, log, mean_px, max_px", [
    ("NCC_CD.DAT", "NCCAL.LOG", 0.080730, 0.264077),
    ("CC_CD.DAT", "CCAL.LOG", 0.098131, 0.309085),
])
def test_generating_model_reproduces_the_data_within_willsons_stated_noise(dat, log, mean_px, max_px):
    """Projecting with Willson's generating values must give exactly the
    "distorted image plane error" his generator printed: this checks our eq 2 and κ1."""
    _, cam, camera_from_world = generating(log)
    p_world, uv = load_points(DATA / dat)
    err = np.linalg.norm(cam.project(apply_transform(camera_from_world, p_world)) - uv, axis=1)
    assert err.mean() == pytest.approx(mean_px, abs=2e-6)
    assert err.max() == pytest.approx(max_px, abs=2e-6)


def test_generating_rotation_matches_printed_matrix():
    text = (DATA / "NCCAL.LOG").read_text()
    block = text.split("R\n", 1)[1].splitlines()[:3]
    R_printed = np.array([[float(v) for v in row.split()] for row in block])
    _, _, camera_from_world = generating("NCCAL.LOG")
    np.testing.assert_allclose(camera_from_world[:3, :3], R_printed, atol=1e-6)


@pytest.mark.parametrize("kappa_known", [False, True], ids=["distortion-ignored", "kappa1-known"])
def test_linear_solution_on_non_coplanar_data(kappa_known):
    g, cam, _ = generating("NCCAL.LOG")
    p_world, uv = load_points(DATA / "NCC_CD.DAT")
    guess = cam.replace(focal_mm=None, kappa1=g["kappa1"] if kappa_known else 0.0)
    result = solve_extrinsics(p_world, uv, guess, method="linear")
    T, R_deg = willson_pose(result)
    print(f"NCC linear ({'kappa1 known' if kappa_known else 'no distortion'}): f={result.focal_length_mm:.4f} "
          f"T={T.round(3)} R={R_deg.round(4)} sx={result.sx:.6f} rms={result.rms_px:.4f}")
    assert result.system == "general" and result.n_lines == 300 * 299 // 2
    if kappa_known:
        assert result.focal_length_mm == pytest.approx(g["f"], rel=0.005)
        np.testing.assert_allclose(T, g["T"], atol=6.5)
        np.testing.assert_allclose(R_deg, g["R_deg"], atol=0.03)
        assert result.sx == pytest.approx(1.0, abs=5e-4)
        assert result.rms_px < 0.1  # the data's own noise: mean 0.08 px
    else:
        # Expected: f ≈ 69.8, Tz ≈ 1977 and angles within 0.5°, against Willson's basic f = 68.17
        assert result.focal_length_mm == pytest.approx(69.8, abs=0.05)
        assert T[2] == pytest.approx(1977, abs=2)
        np.testing.assert_allclose(R_deg, g["R_deg"], atol=0.5)
        basic = willson_log("NCCAL.LOG")["basic"]
        assert abs(result.focal_length_mm - g["f"]) < abs(basic["f"] - g["f"])


def test_linear_solution_on_coplanar_data_with_kappa1_known():
    g, cam, _ = generating("CCAL.LOG")
    p_world, uv = load_points(DATA / "CC_CD.DAT")
    result = solve_extrinsics(p_world, uv, cam.replace(focal_mm=None), method="linear")
    T, R_deg = willson_pose(result)
    print(f"CC linear (kappa1 known): f={result.focal_length_mm:.4f} T={T.round(3)} R={R_deg.round(4)}")
    assert result.system == "coplanar"
    assert result.pivot != "r22"  # r22 = 0.063 here: the auto pivot avoids it
    assert result.focal_length_mm == pytest.approx(g["f"], rel=0.03)
    assert T[2] == pytest.approx(g["T"][2], rel=0.03)
    np.testing.assert_allclose(T[:2], g["T"][:2], atol=1.0)
    np.testing.assert_allclose(R_deg, g["R_deg"], atol=0.15)
