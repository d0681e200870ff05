"""Safe defaults of the extrinsics solvers: whether f is estimated follows the camera file,
ill-determined estimates are warned about, points behind the camera are caught in every solver
path, and the robust threshold is derived from the data."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import calib
from calib import Camera, IncrementalExtrinsics, InputError, solve_extrinsics
from calib.errors import PointsBehindCameraError
from calib.targets.detection import detect_file
from calib.targets.masks import load_mask
from calib.transforms import apply_transform, invert_transform, make_transform, matrix_from_rvec, rotation_angle_deg
from calib_synth import make_scene

IMAGES = Path(__file__).parents[1] / "data" / "images"
CHESS = IMAGES / "opencv_chessboard_9x6"
ASYM = IMAGES / "circles_asymmetric_4x11"
CIRCLE_K = [[2700.0, 0.0, 320.0], [0.0, 2700.0, 240.0], [0.0, 0.0, 1.0]]


def _opencv_twin(camera: Camera) -> Camera:
    """The same pinhole camera as an ``opencv`` model (its matrix a calibration)."""
    return Camera.from_camera_matrix(camera.camera_matrix())


def _scene_and_opencv_camera(seed=1, **kw):
    scene = make_scene(np.random.default_rng(seed), **kw)
    return scene, _opencv_twin(scene.camera)


def _focal_px(result) -> float:
    return float(result.camera_matrix[1, 1])


# -- f follows the camera file ------------------------------------------------------------

@pytest.mark.parametrize("method", ["linear", "refined"])
@pytest.mark.parametrize("coplanar", [False, True])
def test_opencv_camera_keeps_f_and_tsai_camera_estimates_it(method, coplanar):
    scene = make_scene(np.random.default_rng(2), n_points=40, coplanar=coplanar)  # exact pixels
    tsai = scene.camera.replace(focal_mm=scene.camera.focal_mm * 1.1)  # a nominal value 10% off
    ocv = _opencv_twin(tsai)
    assert not tsai.focal_is_calibrated and ocv.focal_is_calibrated
    kept = solve_extrinsics(scene.p_world, scene.uv_px, ocv, method=method)
    assert "focal" in kept.fixed and not kept.focal_estimated and not kept.to_dict()["focal_estimated"]
    assert _focal_px(kept) == pytest.approx(ocv.camera_matrix()[1, 1], rel=1e-12)
    est = solve_extrinsics(scene.p_world, scene.uv_px, tsai, method=method)
    assert est.focal_estimated and est.to_dict()["focal_estimated"]
    assert est.focal_length_mm == pytest.approx(scene.camera.focal_mm, rel=1e-8)  # the truth, not the start
    forced = solve_extrinsics(scene.p_world, scene.uv_px, ocv, method=method, estimate=("f",))
    assert forced.focal_estimated
    assert _focal_px(forced) == pytest.approx(scene.camera.camera_matrix()[1, 1], rel=1e-8)
    fixed = solve_extrinsics(scene.p_world, scene.uv_px, tsai, method=method, fix_focal=True)
    assert not fixed.focal_estimated and fixed.focal_length_mm == tsai.focal_mm
    free = solve_extrinsics(scene.p_world, scene.uv_px, ocv, method=method, fix_focal=False)
    assert free.focal_estimated


def test_opencv_camera_default_is_solvepnp():
    """With f kept, the refined pose is cv2.solvePnP's (both maximum likelihood)."""
    scene, ocv = _scene_and_opencv_camera(seed=4, n_points=50, noise_px=0.5)
    r = solve_extrinsics(scene.p_world, scene.uv_px, ocv, method="refined")
    ok, rvec, tvec = cv2.solvePnP(scene.p_world, scene.uv_px, ocv.camera_matrix(), None,
                                  flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok
    pnp = make_transform(matrix_from_rvec(rvec), tvec.ravel())
    assert rotation_angle_deg(r.camera_from_world[:3, :3], pnp[:3, :3]) < 1e-5
    assert np.linalg.norm(r.camera_from_world[:3, 3] - pnp[:3, 3]) < 1e-5 * np.linalg.norm(pnp[:3, 3])


def test_fix_focal_true_with_estimate_f_is_an_error():
    scene, ocv = _scene_and_opencv_camera()
    with pytest.raises(InputError, match="contradict"):
        solve_extrinsics(scene.p_world, scene.uv_px, ocv, method="linear", fix_focal=True, estimate=("f",))
    with pytest.raises(InputError, match="contradict"):
        solve_extrinsics(scene.p_world, scene.uv_px, ocv, fix_focal=True, estimate="f,sx", method="refined")


def test_incremental_and_lines_follow_the_camera():
    scene, ocv = _scene_and_opencv_camera(seed=5, n_points=12)
    inc = IncrementalExtrinsics(ocv)
    for p, uv in zip(scene.p_world, scene.uv_px):
        r = inc.add(p, uv)
    assert "focal" in r.fixed
    inc = IncrementalExtrinsics(scene.camera)  # tsai: estimated
    for p, uv in zip(scene.p_world, scene.uv_px):
        r = inc.add(p, uv)
    assert "focal" not in r.fixed and r.focal_length_mm == pytest.approx(scene.camera.focal_mm, rel=1e-8)
    xy = ocv.pixels_to_image_mm(scene.uv_px)
    pairs = np.array([(i, j) for i in range(12) for j in range(i + 1, 12)])
    explicit = calib.lines_from_explicit(scene.p_world[pairs[:, 0]],
                                         scene.p_world[pairs[:, 1]] - scene.p_world[pairs[:, 0]],
                                         image_points_a=xy[pairs[:, 0]], image_points_b=xy[pairs[:, 1]])
    assert "focal" in calib.solve_extrinsics_from_lines(explicit, ocv).fixed
    free = calib.solve_extrinsics_from_lines(explicit, ocv, estimate=("f",))
    assert "focal" not in free.fixed and _focal_px(free) == pytest.approx(ocv.camera_matrix()[1, 1], rel=1e-8)


def test_left01_f_and_position_with_and_without_estimate_f():
    """OpenCV's left01 with its own calibration: f is OpenCV's unless --estimate f."""
    camera = calib.load_camera(CHESS / "left_intrinsics.yml")
    mask = load_mask(CHESS / "mask.yaml")
    d = detect_file(str(CHESS / "left01.jpg"), mask)
    kept = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined")
    free = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("f",))
    assert _focal_px(kept) == pytest.approx(camera.camera_matrix()[1, 1], rel=1e-12)  # 535.9157 px
    # measured: f 545.85 ± 3.79 px estimated, and the camera 7.26 mm away from the f-kept position
    assert _focal_px(free) == pytest.approx(545.85, abs=0.05)
    moved = np.linalg.norm(kept.world_from_camera[:3, 3] - free.world_from_camera[:3, 3])
    assert moved == pytest.approx(7.26, abs=0.05)
    assert kept.warnings == [] and free.warnings == []


def test_cli_json_says_whether_f_was_estimated(tmp_path):
    args = [sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(CHESS / "left_intrinsics.yml"),
            "--mask", str(CHESS / "mask.yaml"), str(CHESS / "left01.jpg"), "--json", "-"]
    kept = json.loads(subprocess.run(args, capture_output=True, text=True, check=True).stdout)
    free = json.loads(subprocess.run(args + ["--estimate", "f"], capture_output=True, text=True, check=True).stdout)
    assert kept["focal_estimated"] is False and "focal" in kept["fixed"]
    assert free["focal_estimated"] is True and "f" in free["uncertainty"]["covariance"]["parameters"]
    assert kept["camera_matrix"][1][1] == pytest.approx(535.9157, abs=1e-3)
    text = subprocess.run(args[:-2], capture_output=True, text=True, check=True).stdout
    assert "(fixed)" in text.splitlines()[2]


# -- ill-determined estimates ---------------------------------------------------------------

def _frontal_plane_scene(rng, tilt_deg, noise_px):
    """A planar 7x7 grid seen nearly face-on by a 16 mm camera at 600 mm."""
    cam = make_scene(np.random.default_rng(0)).camera.replace(focal_mm=16.0)
    g = np.linspace(-60, 60, 7)
    p = np.array([(x, y, 0.0) for y in g for x in g])
    t = np.radians(tilt_deg)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    camera_from_world = make_transform(R, [0, 0, 600.0])
    uv = cam.project(apply_transform(camera_from_world, p))
    return cam, p, uv + rng.normal(0, noise_px, uv.shape), camera_from_world


def test_f_warning_when_sigma_exceeds_5_percent_and_the_sigma_is_real():
    """A near-frontal planar view: f's σ is over 5% of f (warned), and Monte Carlo agrees with it;
    a tilted view of the same grid is well determined (no warning)."""
    rng = np.random.default_rng(21)
    cam, p, uv, _ = _frontal_plane_scene(rng, 6.0, 0.3)
    r = solve_extrinsics(p, uv, cam, method="refined")
    sigma = r.uncertainty["focal_length"]
    assert sigma > 0.05 * r.focal_length_mm
    assert any(w.startswith("f is poorly determined") for w in r.warnings)
    fs = [solve_extrinsics(p, _frontal_plane_scene(np.random.default_rng(100 + k), 6.0, 0.3)[2], cam,
                           method="refined").focal_length_mm for k in range(40)]
    assert np.std(fs) > 0.05 * cam.focal_mm  # the spread is real, not an artefact of the formula
    assert 0.6 < np.std(fs) / sigma < 1.6
    cam, p, uv, _ = _frontal_plane_scene(rng, 40.0, 0.3)
    good = solve_extrinsics(p, uv, cam, method="refined")
    assert good.uncertainty["focal_length"] < 0.05 * good.focal_length_mm
    assert not any("poorly determined" in w for w in good.warnings)


def test_centre_and_sx_warnings():
    scene = make_scene(np.random.default_rng(4), n_points=50, noise_px=0.3)
    r = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="refined", estimate=("sx", "center"))
    u = r.uncertainty
    flagged = {name for name in ("cx", "cy") if u[name] > 0.05 * getattr(r.camera, name)}
    assert flagged  # measured: cx 281.7 ± 23.7 px, cy 233.8 ± 24.4 px
    for name in flagged:
        assert any(w.startswith(f"the image centre {name} is poorly determined") for w in r.warnings)
    assert u["sx"] < 0.05 * r.sx and not any(w.startswith("S_x") for w in r.warnings)


def test_asymmetric_circle_view_f_ill_determined_with_estimate_f():
    camera = Camera.from_camera_matrix(CIRCLE_K)
    mask = load_mask(ASYM / "mask.yaml")
    d = detect_file(str(ASYM / "Image__2018-02-12__15-13-40.png"), mask)
    free = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("f",))
    # measured: f 29689 ± 24900 px (84%) from a 2700 px start
    assert free.uncertainty["focal_length"] > 0.5 * free.focal_length
    assert any(w.startswith("f is poorly determined") for w in free.warnings)
    kept = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined")
    assert kept.focal_length == camera.focal_mm and not any("poorly" in w for w in kept.warnings)


def test_thin_target_linear_condition_warning():
    """A box 0.5% as deep as wide: the linear system's condition number exceeds WARN_CONDITION."""
    from calib.extrinsics.pose import WARN_CONDITION
    scene = make_scene(np.random.default_rng(0), n_points=50, coplanar=True)
    normal = np.linalg.svd(scene.p_world - scene.p_world.mean(axis=0))[2][2]
    p = scene.p_world + np.outer(np.random.default_rng(1).uniform(-1, 1, 50) * 1.0, normal)
    uv = scene.camera.project(apply_transform(invert_transform(scene.world_from_camera), p))
    uv += np.random.default_rng(2).normal(0, 0.3, uv.shape)
    r = solve_extrinsics(p, uv, scene.camera, method="linear")
    assert r.system == "general" and r.condition_number > WARN_CONDITION
    assert any("near-singular" in w for w in r.warnings)
    box = make_scene(np.random.default_rng(0), n_points=50, noise_px=0.3)
    r = solve_extrinsics(box.p_world, box.uv_px, box.camera, method="linear")
    assert r.condition_number < WARN_CONDITION and r.warnings == []


def test_refined_normal_matrix_condition_warning():
    from calib.extrinsics.refine import WARN_NORMAL_CONDITION
    camera = Camera.from_camera_matrix(CIRCLE_K)
    mask = load_mask(ASYM / "mask.yaml")
    d = detect_file(str(ASYM / "Image__2018-02-12__15-11-38.png"), mask)
    r = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("center",))
    assert any("normal-matrix condition number" in w for w in r.warnings)  # measured 1.0e9
    r = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined")
    assert r.warnings == []
    assert WARN_NORMAL_CONDITION == 1e8


# -- points behind the camera ---------------------------------------------------------------

def _behind(coplanar: bool, n_behind: int | None, seed=3, n=30):
    """A scene whose first n_behind points (all if None) are reflected through the camera
    centre: the same pixels, behind the camera."""
    s = make_scene(np.random.default_rng(seed), n_points=n, coplanar=coplanar, noise_px=0.1)
    pc = apply_transform(invert_transform(s.world_from_camera), s.p_world)
    pc[: n if n_behind is None else n_behind] *= -1
    return s, apply_transform(s.world_from_camera, pc)


def _z(result, p):
    return apply_transform(result.camera_from_world, p)[:, 2]


PATHS = [dict(method="linear"), dict(method="refined"), dict(method="linear", robust=True),
         dict(method="refined", robust=True)]


@pytest.mark.parametrize("options", PATHS, ids=["linear", "refined", "robust-linear", "robust-refined"])
def test_all_points_behind_is_an_error_general(options):
    s, p = _behind(False, None)
    with pytest.raises(PointsBehindCameraError, match="behind the camera"):
        solve_extrinsics(p, s.uv_px, s.camera, **options)


@pytest.mark.parametrize("options", PATHS, ids=["linear", "refined", "robust-linear", "robust-refined"])
@pytest.mark.parametrize("coplanar", [False, True], ids=["general", "coplanar"])
def test_some_points_behind_is_a_warning(options, coplanar):
    s, p = _behind(coplanar, 5)
    r = solve_extrinsics(p, s.uv_px, s.camera, **options)
    assert "5 of 30 points are behind the camera in the solved pose: they cannot be images of these world points; " \
           "check their coordinates and pixels" in r.warnings
    assert np.count_nonzero(_z(r, p) <= 0) == 5
    if r.inliers is not None:
        assert not r.inliers[:5].any() and r.inliers[5:].all()  # a point behind is never an inlier


def test_coplanar_reflection_is_a_valid_pose_not_an_error():
    """Every point of a plane reflected through the camera centre is seen, with the same pixels,
    by the camera turned by 180 degrees: that pose has every point in front and fits."""
    s, p = _behind(True, None)
    r = solve_extrinsics(p, s.uv_px, s.camera, method="refined")
    assert np.all(_z(r, p) > 0) and r.rms_px < 0.2 and r.warnings == []


def test_incremental_points_behind():
    s, p = _behind(False, None, n=12)
    inc = IncrementalExtrinsics(s.camera)
    with pytest.raises(PointsBehindCameraError):
        for pw, uv in zip(p, s.uv_px):
            inc.add(pw, uv)
    s, p = _behind(False, 2, n=12)
    inc = IncrementalExtrinsics(s.camera)
    for pw, uv in zip(p, s.uv_px):
        r = inc.add(pw, uv)
    assert "2 of 12 points are behind the camera" in r.warnings[0]


def test_cli_all_behind_exit_4(tmp_path):
    from calib.io import save_points
    s, p = _behind(False, None)
    pts = tmp_path / "p.txt"
    save_points(pts, p, s.uv_px)
    cam = tmp_path / "cam.yaml"
    c = s.camera
    cam.write_text(f"model: tsai\nncx: {c.ncx}\nnfx: {c.nfx}\nsensor_dx_mm: {c.sensor_dx_mm}\n"
                   f"sensor_dy_mm: {c.sensor_dy_mm}\ncx: {c.cx}\ncy: {c.cy}\nsx: {c.sx}\nfocal_mm: {c.focal_mm}\n")
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(cam), "--points", str(pts)],
                          capture_output=True, text=True)
    assert proc.returncode == 4 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "all 30 points are behind the camera" in proc.stderr


# -- the robust threshold -------------------------------------------------------------------

def test_derived_threshold_keeps_noisy_inliers_a_fixed_2px_drops_them():
    """3 px noise and 20% gross outliers (30-80 px): the derived threshold keeps every inlier
    and rejects every outlier; a 2 px threshold rejects over 30% and says so."""
    scene = make_scene(np.random.default_rng(31), n_points=100, noise_px=3.0, focal_mm=25.0)
    rng = np.random.default_rng(32)
    uv = scene.uv_px.copy()
    bad = rng.choice(100, 20, replace=False)
    uv[bad] += rng.uniform(30, 80, (20, 2)) * rng.choice([-1, 1], (20, 2))
    truth = np.ones(100, bool)
    truth[bad] = False
    r = solve_extrinsics(scene.p_world, uv, scene.camera, method="refined", robust=True)
    np.testing.assert_array_equal(r.inliers, truth)
    assert 5 * 3.0 * 0.8 < r.inlier_threshold_px < 5 * 3.0 * 1.5
    d = r.to_dict()
    assert d["inlier_fraction"] == 0.8 and d["inlier_threshold_px"] == r.inlier_threshold_px
    assert "robust: 80 of 100 points are inliers (80.0%)" in r.summary()
    assert not any("more than 30%" in w for w in r.warnings)
    fixed = solve_extrinsics(scene.p_world, uv, scene.camera, method="refined", robust=True, ransac_threshold_px=2.0)
    assert fixed.inlier_threshold_px == 2.0 and fixed.inliers.mean() < 0.7
    assert any("more than 30%" in w for w in fixed.warnings)


def test_derived_threshold_on_exact_data_keeps_all_points():
    scene = make_scene(np.random.default_rng(33), n_points=40)
    r = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", robust=True)
    assert r.inliers.all() and r.inlier_threshold_px < 1e-5 and r.warnings == []
    assert r.focal_length_mm == pytest.approx(scene.camera.focal_mm, rel=1e-9)


def test_chessboard_without_its_distortion_model():
    """OpenCV's left04 with the distortion coefficients dropped (residuals of a few px, a wrong
    camera model rather than outliers): 2 px keeps 81% and moves f by 76 px; the derived threshold
    keeps 98% and f within 9 px of the plain solve's."""
    camera = calib.load_camera(CHESS / "left_intrinsics.yml").replace(dist_coeffs=None, distortion_matrix=None)
    mask = load_mask(CHESS / "mask.yaml")
    d = detect_file(str(CHESS / "left04.jpg"), mask)
    plain = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("f",))
    fixed = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("f",), robust=True,
                             ransac_threshold_px=2.0)
    derived = solve_extrinsics(d.p_mask, d.uv_px, camera, method="refined", estimate=("f",), robust=True)
    assert fixed.inliers.mean() < 0.85 and abs(_focal_px(fixed) - _focal_px(plain)) > 50
    assert derived.inliers.mean() > 0.95 and abs(_focal_px(derived) - _focal_px(plain)) < 15


def test_derived_threshold_when_no_minimal_set_fits_2px():
    """5 px noise: the start is raised until minimal sets find inliers, and the derived
    threshold then separates the 60-150 px outliers exactly."""
    scene = make_scene(np.random.default_rng(31), n_points=100, noise_px=5.0, focal_mm=25.0)
    rng = np.random.default_rng(32)
    uv = scene.uv_px.copy()
    bad = rng.choice(100, 20, replace=False)
    uv[bad] += rng.uniform(60, 150, (20, 2)) * rng.choice([-1, 1], (20, 2))
    r = solve_extrinsics(scene.p_world, uv, scene.camera, method="refined", robust=True, fix_focal=True)
    truth = np.ones(100, bool)
    truth[bad] = False
    np.testing.assert_array_equal(r.inliers, truth)
    assert 5 * 5.0 < r.inlier_threshold_px < 5 * 5.0 * 1.5
