"""Maximum-likelihood refinement (calib.refine): Jacobian, recovery, uncertainty, and
agreement with cv2.solvePnP and Willson's full optimisation."""

import cv2
import numpy as np
import pytest
from conftest import DATA, camera_from_world_vector, sd_distance, willson_log

import calib
from calib import solve_extrinsics
from calib.camera.projection import ProjectionModel, parameter_names
from calib.extrinsics.refine import refine
from calib.io import load_points
from calib.lsq import SIGMA_TOL
from calib.transforms import (
    apply_transform,
    euler_zyx_from_matrix,
    invert_transform,
    make_transform,
    matrix_from_euler_zyx,
    matrix_from_rvec,
    rotation_angle_deg,
    rvec_from_matrix,
)
from calib_synth import CAMERAS, make_scene


def _fd_check(model, x, uv):
    r0, J = model.residuals_and_jacobian(x, uv)
    Jn = np.zeros_like(J)
    for k in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[k]))
        e = np.zeros_like(x)
        e[k] = h
        Jn[:, k] = (model.residuals_and_jacobian(x + e, uv)[0] - model.residuals_and_jacobian(x - e, uv)[0]) / (2 * h)
    scale = np.abs(Jn).max(axis=0) + 1e-12
    return np.max(np.abs(J - Jn) / scale)


@pytest.mark.parametrize("backend", ["tsai", "opencv"])
def test_analytic_jacobian_matches_finite_differences(backend):
    rng = np.random.default_rng(1)
    if backend == "tsai":
        cam = CAMERAS["sony-xc75-matrox"].replace(focal_mm=12.0, sx=1.03, kappa1=-3e-3)
        estimate = ("sx", "center", "kappa1")
    else:
        cam = calib.Camera.from_camera_matrix([[810, 0, 322.5], [0, 790, 241.5], [0, 0, 1]],
                                              [-0.21, 0.09, 0.001, -0.0007, 0.01], pixel_size_mm=0.0055)
        estimate = ("sx", "center", "k1", "k2")
    scene = make_scene(rng, n_points=30, camera=cam, focal_mm=cam.focal_mm, noise_px=0.3, distance_mm=700.0)
    names = parameter_names(False, estimate)
    model = ProjectionModel(scene.camera, names, scene.p_world)
    cfw = invert_transform(scene.world_from_camera)
    extra = {"f": cam.focal_mm, "sx": cam.sx, "cx": cam.cx + 1.3, "cy": cam.cy - 0.7, "kappa1": cam.kappa1,
             "k1": -0.2, "k2": 0.08}
    x = np.concatenate([rvec_from_matrix(cfw[:3, :3]) + [0.01, -0.02, 0.015], cfw[:3, 3] + [2, -3, 5],
                        [extra[n] for n in names[6:]]])
    assert _fd_check(model, x, scene.uv_px) < 1e-5


@pytest.mark.parametrize("coplanar", [False, True])
def test_noise_free_refinement_recovers_the_truth_from_a_perturbed_start(coplanar):
    rng = np.random.default_rng(2)
    cam = CAMERAS["mos5300-matrox"].replace(kappa1=-2e-3)
    scene = make_scene(rng, n_points=40, camera=cam, focal_mm=16.0, coplanar=coplanar)
    cfw = invert_transform(scene.world_from_camera)
    start = make_transform(matrix_from_euler_zyx(0.01, -0.02, 0.015) @ cfw[:3, :3], cfw[:3, 3] * 1.02)
    ref = refine(scene.p_world, scene.uv_px, scene.camera.replace(focal_mm=16.4, kappa1=-1e-3), start,
                 estimate=("kappa1",))
    assert rotation_angle_deg(ref.camera_from_world[:3, :3], cfw[:3, :3]) < 1e-8
    np.testing.assert_allclose(ref.camera_from_world[:3, 3], cfw[:3, 3], rtol=1e-9, atol=1e-7)
    assert ref.camera.focal_mm == pytest.approx(16.0, rel=1e-10)
    assert ref.camera.kappa1 == pytest.approx(-2e-3, rel=1e-8)
    assert np.abs(ref.residuals_px).max() < 1e-8


def test_refined_with_f_fixed_equals_solvepnp_iterative():
    """Both are maximum-likelihood on the same points: the same minimum, up to where each stops
    (calib within SIGMA_TOL standard deviations of every parameter; solvePnP when its steps fall
    below FLT_EPSILON of the parameters): measured at most 1.1e-6 deg / 1e-6 relative here,
    1.9e-5 standard deviations."""
    worst = worst_sd = 0.0
    for seed in range(10):
        scene = make_scene(np.random.default_rng(10 + seed), n_points=40, noise_px=0.5, focal_mm=25.0)
        ours = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, fix_focal=True, method="refined")
        ok, rvec, tvec = cv2.solvePnP(scene.p_world, scene.uv_px, scene.camera.camera_matrix(), None,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        cfw = ours.camera_from_world
        worst = max(worst, rotation_angle_deg(cfw[:3, :3], matrix_from_rvec(rvec)),
                    np.linalg.norm(cfw[:3, 3] - tvec.ravel()) / np.linalg.norm(tvec))
        worst_sd = max(worst_sd, sd_distance(camera_from_world_vector(cfw),
                                             np.concatenate([rvec.ravel(), tvec.ravel()]),
                                             ours.uncertainty["covariance"]["matrix"]))
    print(f"\nlargest difference from solvePnP: {worst:.2e} (deg, relative), {worst_sd:.2e} standard deviations")
    assert worst < 1e-5, worst
    assert worst_sd < 2 * SIGMA_TOL, worst_sd


def test_monte_carlo_spread_matches_the_predicted_uncertainty():
    """300 noisy copies of one scene, f free: observed standard deviation of each
    reported quantity over the mean predicted one, within 0.8–1.25."""
    base = make_scene(np.random.default_rng(20), n_points=40, focal_mm=25.0)
    rng = np.random.default_rng(21)
    sigma = 0.5
    obs, pred = [], []
    for _ in range(300):
        uv = base.uv_exact + rng.normal(0, sigma, base.uv_exact.shape)
        r = solve_extrinsics(base.p_world, uv, base.camera.replace(focal_mm=None), method="refined",
                             pixel_sigma=sigma)
        obs.append(np.concatenate([-rvec_from_matrix(r.camera_from_world[:3, :3]), r.world_from_camera[:3, 3],
                                   [r.focal_length_mm]]))
        u = r.uncertainty
        pred.append(np.concatenate([np.radians(u["rotation_deg"]), u["position_mm"], [u["focal_length"]]]))
    ratio = np.std(obs, axis=0, ddof=1) / np.mean(pred, axis=0)
    print("\nMonte Carlo observed/predicted sigma (rx ry rz, cx cy cz, f):", np.round(ratio, 3))
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio


def _willson(result):
    cw = result.camera_from_world
    a, b, c = np.degrees(euler_zyx_from_matrix(cw[:3, :3]))
    return cw[:3, 3], np.array([c, b, a])


def test_ncc_full_optimisation_against_willson():
    """--estimate kappa1,center,sx on NCC_CD.DAT: Willson's full optimisation minimises
    the error on the undistorted image plane, calib the pixel error (the maximum-likelihood
    objective): the two minima lie within a fraction of calib's 1-sigma of each other, and
    calib's pixel SSE is the smaller."""
    w = willson_log("NCCAL.LOG")["full"]
    p, uv = load_points(DATA / "NCC_CD.DAT")
    cam = calib.Camera(ncx=576, nfx=576, sensor_dx_mm=0.023, sensor_dy_mm=0.023, cx=262, cy=212)
    r = solve_extrinsics(p, uv, cam, method="refined", estimate=("kappa1", "center", "sx"))
    T, R_deg = _willson(r)
    u = r.uncertainty
    print(f"\nNCC refined: f={r.focal_length_mm:.4f}±{u['focal_length']:.3f} T={T.round(3)} R={R_deg.round(4)} "
          f"kappa1={r.camera.kappa1:.5e} C=({r.camera.cx:.3f}, {r.camera.cy:.3f}) sx={r.sx:.6f}")
    assert abs(r.focal_length_mm - w["f"]) < 0.6 * u["focal_length"]
    assert abs(T[2] - w["T"][2]) < 0.6 * u["position_mm"][2] + 1.0
    np.testing.assert_allclose(R_deg, w["R_deg"], atol=0.02)
    assert r.camera.kappa1 == pytest.approx(w["kappa1"], rel=0.01)
    np.testing.assert_allclose([r.camera.cx, r.camera.cy], w["C"], atol=0.2)
    assert r.sx == pytest.approx(w["sx"], abs=2e-5)
    W = make_transform(matrix_from_euler_zyx(*np.radians(w["R_deg"][::-1])), w["T"])
    wcam = cam.replace(focal_mm=w["f"], kappa1=w["kappa1"], sx=w["sx"], cx=w["C"][0], cy=w["C"][1])
    sse_willson = np.sum((wcam.project(apply_transform(W, p)) - uv) ** 2)
    assert np.sum(r.residuals_px**2) < sse_willson


def test_cc_coplanar_full_optimisation_against_willson():
    w = willson_log("CCAL.LOG")["full"]
    p, uv = load_points(DATA / "CC_CD.DAT")
    cam = calib.Camera(ncx=576, nfx=576, sensor_dx_mm=0.023, sensor_dy_mm=0.023, cx=262, cy=212)
    r = solve_extrinsics(p, uv, cam, method="refined", estimate=("kappa1", "center"))
    T, R_deg = _willson(r)
    u = r.uncertainty
    print(f"\nCC refined: f={r.focal_length_mm:.3f}±{u['focal_length']:.2f} T={T.round(3)} R={R_deg.round(4)} "
          f"kappa1={r.camera.kappa1:.5e} C=({r.camera.cx:.3f}, {r.camera.cy:.3f})")
    assert r.system == "coplanar"
    assert abs(r.focal_length_mm - w["f"]) < u["focal_length"]
    assert abs(T[2] - w["T"][2]) < u["position_mm"][2] + 5.0
    np.testing.assert_allclose(R_deg, w["R_deg"], atol=0.03)
    assert r.camera.kappa1 == pytest.approx(w["kappa1"], rel=0.02)


def test_bad_estimate_and_too_many_parameters():
    scene = make_scene(np.random.default_rng(3), n_points=6)
    with pytest.raises(calib.InputError, match="cannot estimate 'focus'"):
        solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="refined", estimate=("focus",))
    with pytest.raises(calib.InputError, match="needs method='refined'"):
        solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", estimate=("sx",))
    four = make_scene(np.random.default_rng(4), n_points=4, coplanar=True)
    with pytest.raises(calib.DegenerateConfigurationError, match="parameters"):
        solve_extrinsics(four.p_world, four.uv_px, four.camera, method="refined",
                         estimate=("sx", "center", "kappa1"))


def test_near_singular_warning_and_parallel_mask():
    cam = CAMERAS["mos5300-matrox"].replace(focal_mm=16.0)
    g = np.arange(5) * 20.0
    X, Y = np.meshgrid(g, g)
    p = np.column_stack([X.ravel(), Y.ravel(), np.zeros(25)])
    from calib.transforms import rot_x, rot_z
    T = make_transform(rot_z(0.3) @ np.diag([1, -1, -1]) @ rot_x(np.radians(2.0)), [40, 40, 800])
    uv = cam.project(apply_transform(invert_transform(T), p))
    r = solve_extrinsics(p, uv, cam.replace(focal_mm=None), method="linear")
    assert any("from parallel" in w for w in r.warnings)
    assert "warnings" in r.to_dict() and r.to_dict()["warnings"]


def test_k1_k2_estimated_from_a_camera_without_distortion():
    """A camera file with no dist_coeffs: k1, k2 start at zero and come out exactly (noise-free)."""
    from calib_synth.scenes import make_scene

    truth = calib.Camera(ncx=640, nfx=640, sensor_dx_mm=0.006, sensor_dy_mm=0.006, cx=322.0, cy=238.0,
                         focal_mm=6.0, dist_coeffs=(-0.21, 0.09, 0.0, 0.0, 0.0))
    scene = make_scene(np.random.default_rng(5), n_points=60, camera=truth, focal_mm=6.0)
    start = truth.replace(dist_coeffs=None, distortion_matrix=None)
    assert start.dist_coeffs is None
    r = calib.solve_extrinsics(scene.p_world, scene.uv_px, start, method="refined", fix_focal=True,
                               estimate="k1,k2")
    np.testing.assert_allclose(r.camera.dist_coeffs[:2], [-0.21, 0.09], atol=1e-9)
    assert r.rms_px < 1e-8 and r.uncertainty["k1"] >= 0
