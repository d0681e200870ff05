"""Robust extrinsics (MSAC, calib.robust) against gross outliers."""

import json
import subprocess
import sys

import numpy as np
import pytest

import calib
from calib import solve_extrinsics
from calib.io import save_points
from calib.transforms import rotation_angle_deg
from synth import make_scene


def _corrupt(scene, fraction, seed):
    rng = np.random.default_rng(seed)
    uv = scene.uv_px.copy()
    n = len(uv)
    bad = rng.choice(n, int(round(fraction * n)), replace=False)
    uv[bad] += rng.uniform(20, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
    truth = np.ones(n, bool)
    truth[bad] = False
    return uv, truth


@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.4])
def test_outliers_are_found_and_the_pose_matches_the_clean_solve(coplanar, fraction):
    scene = make_scene(np.random.default_rng(7), n_points=80, noise_px=0.3, focal_mm=25.0, coplanar=coplanar)
    uv, truth = _corrupt(scene, fraction, 8)
    r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
    clean = solve_extrinsics(scene.p_world[truth], scene.uv_px[truth], scene.camera, fix_focal=True,
                             method="refined")
    np.testing.assert_array_equal(r.inliers, truth)
    assert rotation_angle_deg(r.world_from_camera[:3, :3], clean.world_from_camera[:3, :3]) < 1e-6
    assert r.n_points == truth.sum() and r.residuals_px.shape == (80, 2)
    assert r.rms_px < 0.6
    plain = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined")
    assert rotation_angle_deg(plain.world_from_camera[:3, :3], scene.world_from_camera[:3, :3]) > \
        5 * rotation_angle_deg(r.world_from_camera[:3, :3], scene.world_from_camera[:3, :3])


def test_robust_is_reproducible_and_reports_inliers_in_json(tmp_path):
    scene = make_scene(np.random.default_rng(9), n_points=40, noise_px=0.3, focal_mm=25.0)
    uv, truth = _corrupt(scene, 0.2, 10)
    a = solve_extrinsics(scene.p_world, uv, scene.camera, robust=True)
    b = solve_extrinsics(scene.p_world, uv, scene.camera, robust=True)
    np.testing.assert_array_equal(a.world_from_camera, b.world_from_camera)
    pts = tmp_path / "p.txt"
    save_points(pts, scene.p_world, uv)
    cam = tmp_path / "cam.yaml"
    c = scene.camera
    cam.write_text(f"model: tsai\nncx: {c.ncx}\nnfx: {c.nfx}\nsensor_dx_mm: {c.sensor_dx_mm}\n"
                   f"sensor_dy_mm: {c.sensor_dy_mm}\ncx: {c.cx}\ncy: {c.cy}\nsx: {c.sx}\nfocal_mm: {c.focal_mm}\n")
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(cam), "--points", str(pts),
                           "--robust", "--fix-focal", "--json", "-"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["inliers"] == truth.tolist()
    assert "outliers" in proc.stderr  # the warning line


def test_too_many_outliers_is_an_explained_error():
    scene = make_scene(np.random.default_rng(11), n_points=20, focal_mm=25.0)
    uv = np.random.default_rng(12).uniform(0, 500, scene.uv_px.shape)
    with pytest.raises(calib.DegenerateConfigurationError, match="inliers|minimal"):
        solve_extrinsics(scene.p_world, uv, scene.camera, robust=True, ransac_threshold_px=0.5)
