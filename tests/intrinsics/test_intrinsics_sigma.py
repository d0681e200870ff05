"""The intrinsics σ that holds: the view-clustered CR2 sandwich against a dense brute-force
computation, the leave-one-view-out jackknife against exact refits from scratch, and the
fold-over radius of the distortion against a numerically found root of OpenCV's projection."""

import functools

import cv2
import numpy as np
import pytest
from badinput import run_calib
from intrinsics_scenes import K_TRUE, SIZE, board, project, random_pose, views
from scipy.optimize import brentq

from calib import calibrate_intrinsics as calibrate_with_defaults
from calib.camera import Camera
from calib.intrinsics.covariance import clustered, view_scores
from calib.intrinsics.foldover import beyond_fold, radial_fold
from calib.intrinsics.model import ViewModel
from calib.intrinsics.projection import projection_sigma_px
from calib.intrinsics.validation import jackknife_covariance, one_step_intrinsics
from calib.io import save_points

#: These are tests of the sigma routes' definitions and of the fold on a flat board (the fold table of
#: docs/validation/intrinsics-sigma.md was measured so); the left photos' σ against the jackknife is
#: with calib's defaults, as its tables; the board warp has its own tests (test_intrinsics_warp.py).
calibrate_intrinsics = functools.partial(calibrate_with_defaults, warp=False)


def _shared_error_views(rng, n_views=12, noise_px=0.2, shared_px=0.3):
    """Views with iid noise plus a smooth shift of each view's own (an error shared within the view)."""
    vs, _ = views("opencv", ["planar"] * n_views, rng)
    out = []
    for p, uv in vs:
        c = (uv - uv.mean(axis=0)) / 300.0
        basis = np.column_stack([np.ones(len(c)), c, c * c])
        out.append((p, uv + rng.normal(0, noise_px, uv.shape) + basis @ rng.normal(0, shared_px / 2, (5, 2))))
    return out


def _models(res):
    return [ViewModel(res.model, res.names, res.values, res.camera, v.p_view_mm, v.uv_px) for v in res.views]


def _a_poses(res):
    P = len(res.names)
    return res.x[:P].copy(), res.x[P:].reshape(-1, 6).copy()


def test_sandwich_equals_a_dense_brute_force_cr2():
    """CR2 with the poses absorbed, in residual space: (I − P̃_kk)^(−1/2) of each view's 2N × 2N hat
    block, P̃ the hat matrix of the intrinsics with every pose projected out (Pustejovsky and Tipton)."""
    rng = np.random.default_rng(7)
    res = calibrate_intrinsics(_shared_error_views(rng, noise_px=0.1, shared_px=0.5), image_size=SIZE,
                               validation=False, covariance="cr2")
    assert res.covariance_blocks.method == "cr2"
    a, poses = _a_poses(res)
    parts = []
    for m, pose in zip(_models(res), poses):
        r, B, A = m.evaluate(a, pose)
        M = np.eye(len(r)) - B @ np.linalg.solve(B.T @ B, B.T)  # the pose projected out
        parts.append((M @ A, M @ r))
    S = sum(At.T @ At for At, _ in parts)
    Si = np.linalg.inv(S)
    meat = np.zeros_like(S)
    for At, rt in parts:
        e, Q = np.linalg.eigh(np.eye(len(rt)) - At @ Si @ At.T)
        u = At.T @ ((Q / np.sqrt(e)) @ Q.T) @ rt
        meat += np.outer(u, u)
    np.testing.assert_allclose(res.covariance_blocks.intrinsics, Si @ meat @ Si, rtol=1e-6, atol=0)
    # the iid σ is σ² S⁻¹, the intrinsics block of σ² (JᵀJ)⁻¹ of the dense Jacobian
    np.testing.assert_allclose(res.covariance_blocks.iid().intrinsics, res.sigma_px**2 * Si, rtol=1e-6)
    # errors shared within views: the sandwich is larger than the iid σ
    assert all(res.sigma[n] > 2 * res.sigma_iid[n] for n in ("fx", "fy", "cx", "cy"))


def test_clustered_blocks_match_their_dense_form_and_drive_the_projection_sigma():
    """Σ_ab_k = −Σ_aa Y_k, Σ_bb = δ σ² V⁻¹ + Yᵀ Σ_aa Y: the O(K) quadratic form of the projection
    σ equals the one of the dense matrix, and it is the sandwich's, not the iid one."""
    rng = np.random.default_rng(8)
    res = calibrate_intrinsics(_shared_error_views(rng, noise_px=0.1, shared_px=0.5), image_size=SIZE,
                               validation=False)
    cov = res.covariance_blocks
    P, K = cov.n_intrinsics, cov.n_views
    dense = cov.dense()
    np.testing.assert_array_equal(dense[:P, :P], cov.intrinsics)
    for k in (0, K - 1):
        s = slice(P + 6 * k, P + 6 * k + 6)
        np.testing.assert_allclose(dense[:P, s], -cov.intrinsics @ cov.Y[k], rtol=1e-12)
        np.testing.assert_allclose(dense[s, s], cov.scale * cov.V_inv[k] + cov.Y[k].T @ cov.intrinsics @ cov.Y[k],
                                   rtol=1e-10)
    uv = np.array([[100.0, 80.0], [640.0, 480.0], [1200.0, 900.0]])
    args = (res.camera, res.model, res.names)
    blocks = projection_sigma_px(*args, cov, res.camera_from_view, uv, res.distance_mm)
    full = projection_sigma_px(*args, dense, res.camera_from_view, uv, res.distance_mm)
    iid = projection_sigma_px(*args, cov.iid(), res.camera_from_view, uv, res.distance_mm)
    np.testing.assert_allclose(blocks, full, rtol=1e-8)
    assert np.all(blocks > 2 * iid)
    assert res.projection_sigma()["center"] == pytest.approx(
        projection_sigma_px(*args, cov, res.camera_from_view, [[639.5, 479.5]], res.distance_mm)[0], rel=1e-12)


def test_sandwich_holds_in_a_monte_carlo_of_iid_noise():
    """An adequate model with independent noise: the CR2 σ, the CR3 σ (the default) and the iid σ
    match the spread of the estimates over 60 trials (sampling error of σ MC about 9 %)."""
    rng = np.random.default_rng(3)
    poses = [random_pose(rng) for _ in range(12)]
    p = board()
    exact = [project("opencv", T, p) for T in poses]
    terms = ("fx", "fy", "cx", "cy")
    est, rep = [], {"cr2": [], "cr3": [], "iid": []}
    for _ in range(60):
        res = calibrate_intrinsics([(p, uv + rng.normal(0, 0.3, uv.shape)) for uv in exact], image_size=SIZE,
                                   validation=False, covariance="cr2")
        est.append([res.values[n] for n in terms])
        rep["cr2"].append([res.sigma[n] for n in terms])
        rep["iid"].append([res.sigma_iid[n] for n in terms])
        a, poses_fit = _a_poses(res)
        cr3 = clustered(res.covariance_blocks, _models(res), a, poses_fit, "cr3").intrinsics.diagonal()
        rep["cr3"].append(np.sqrt(cr3[:4]))
    mc = np.std(est, axis=0, ddof=1)
    for route, s in rep.items():
        ratio = mc / np.sqrt(np.mean(np.square(s), axis=0))
        assert np.all((ratio > 0.75) & (ratio < 1.3)), (route, ratio)


def test_jackknife_refits_equal_fits_from_scratch_and_the_one_step_is_close():
    rng = np.random.default_rng(4)
    vs = _shared_error_views(rng, n_views=10, noise_px=0.1, shared_px=0.05)
    res = calibrate_intrinsics(vs, image_size=SIZE)
    v = res.validation
    assert v["method"] == "refit" and len(v["views"]) == 10
    scratch = []
    for k in range(len(vs)):
        r = calibrate_intrinsics(vs[:k] + vs[k + 1:], image_size=SIZE, validation=False, covariance="iid")
        scratch.append([r.values[n] for n in res.names])
        # the left-out view's prediction: its pose fitted alone with these intrinsics
        cam = r.camera
        p, uv = vs[k]
        ok, rvec, tvec = cv2.solvePnP(p, uv, cam.camera_matrix(), np.asarray(cam.dist_coeffs),
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        rvec, tvec = cv2.solvePnPRefineLM(p, uv, cam.camera_matrix(), np.asarray(cam.dist_coeffs), rvec, tvec,
                                          (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14))
        e = cv2.projectPoints(p, rvec, tvec, cam.camera_matrix(), np.asarray(cam.dist_coeffs))[0].reshape(-1, 2) - uv
        assert v["views"][k]["rms_px"] == pytest.approx(np.sqrt(np.mean(np.sum(e * e, axis=1))), rel=1e-6)
    scratch = np.array(scratch)
    jack = np.sqrt(np.diag(jackknife_covariance(scratch)))
    np.testing.assert_allclose([v["sigma"][n] for n in res.names], jack, rtol=1e-5)
    for n in res.names:
        assert v["ratio"][n] == pytest.approx(v["sigma"][n] / res.sigma[n], rel=1e-12)
    # the one-step (linearised) jackknife: each left-out estimate within 3 % of its exact move
    a, poses = _a_poses(res)
    one = one_step_intrinsics(_models(res), a, poses, res.covariance_blocks.V_inv)
    moves = scratch - a
    assert np.all(np.abs(one - scratch) <= 0.03 * np.abs(moves).max(axis=0) + 1e-12)
    pooled = np.sqrt(np.mean([x["rms_px"] ** 2 for x in v["views"]]))
    assert v["prediction_rms_px"] == pytest.approx(pooled, rel=1e-12)  # the views have equal point counts
    assert v["prediction_rms_px"] > res.rms_px


def test_view_scores_sum_to_zero_and_their_blocks_to_the_schur_complement():
    rng = np.random.default_rng(5)
    res = calibrate_intrinsics(_shared_error_views(rng), image_size=SIZE, validation=False)
    a, poses = _a_poses(res)
    g, Sk = view_scores(_models(res), a, poses, res.covariance_blocks.V_inv)
    scale = np.abs(g).max()
    np.testing.assert_allclose(g.sum(axis=0) / scale, 0.0, atol=1e-6)  # the gradient at the minimum
    np.testing.assert_allclose(Sk.sum(axis=0), np.linalg.inv(res.covariance_blocks.S_inv), rtol=1e-6)


def test_jackknife_warning_when_it_differs_more_than_twice():
    """A model that cannot follow the lens (k3 of the truth left out at a wide angle), few views
    with strong shared errors: the iid σ is far below the jackknife, which warns."""
    rng = np.random.default_rng(6)
    vs = _shared_error_views(rng, n_views=10, noise_px=0.05, shared_px=1.0)
    res = calibrate_intrinsics(vs, image_size=SIZE, covariance="iid")
    assert max(res.validation["ratio"][n] for n in ("fx", "fy", "cx", "cy")) > 2
    assert any("jackknife" in w for w in res.warnings)
    assert res.to_dict()["warnings"] == res.warnings
    assert "validation" in res.to_dict() and "warnings" not in res.to_dict()["validation"]


def test_validation_off_and_too_few_views():
    rng = np.random.default_rng(9)
    vs = _shared_error_views(rng, n_views=4)
    res = calibrate_intrinsics(vs, image_size=SIZE, validation=False)
    assert res.validation is None and "validation" not in res.to_dict()
    # 4 views, 8 intrinsics: too few clusters for the sandwich and the jackknife, which keep the iid σ
    assert res.covariance_blocks.method == "iid" and res.sigma == res.sigma_iid
    res = calibrate_intrinsics(vs[:2], image_size=SIZE, estimate="k1")
    assert "skipped" in res.validation and "skipped" in res.summary()


def test_cli_no_validation(tmp_path):
    rng = np.random.default_rng(10)
    paths = []
    for k, (p, uv) in enumerate(_shared_error_views(rng, n_views=9)):
        paths.append(tmp_path / f"v{k}.txt")
        save_points(paths[-1], p, uv)
    base = ["intrinsics", "--points", *paths, "--image-size", "1280,960", "--no-warp"]
    out = run_calib(*base, "--json", tmp_path / "a.json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "a new view is predicted to within" in out.stdout and "jackknife sigma" in out.stdout
    import json

    d = json.loads((tmp_path / "a.json").read_text())
    assert set(d["validation"]["sigma"]) == set(d["estimated"]) and d["validation"]["time_s"] > 0
    assert d["uncertainty"]["method"] == "cr3" and set(d["uncertainty"]["sigma_iid"]) == set(d["estimated"])
    out = run_calib(*base, "--no-validation", "--json", tmp_path / "b.json", cwd=tmp_path)
    assert out.returncode == 0 and "jackknife" not in out.stdout
    assert "validation" not in json.loads((tmp_path / "b.json").read_text())


# -- the fold-over radius ------------------------------------------------------------------------

def _rho(r, dist):
    """The distorted normalised radius of the ray at radius r on x, by OpenCV's own projection."""
    uv = cv2.projectPoints(np.array([[r, 0.0, 1.0]]), np.zeros(3), np.zeros(3), np.eye(3), np.asarray(dist))[0]
    return float(uv[0, 0, 0])


def _numeric_fold(dist, r_max=3.0, h=1e-6):
    """The first r where dρ/dr (central differences of OpenCV's projection) changes sign."""
    d = lambda r: (_rho(r + h, dist) - _rho(r - h, dist)) / (2 * h)  # noqa: E731
    rs = np.linspace(1e-3, r_max, 3000)
    ds = np.array([d(r) for r in rs])
    i = np.flatnonzero(ds <= 0)
    if not len(i):
        return None
    return brentq(d, rs[i[0] - 1], rs[i[0]], xtol=1e-12)


@pytest.mark.parametrize("dist", [[-0.25, -0.3, 0, 0, 0], [-0.3, 0.05, 0, 0, -0.2],
                                  [0.1, -0.2, 0, 0, 0.01, 0.3, -0.1, 0.05]])
def test_fold_radius_is_the_numerical_root_of_opencvs_radial_map(dist):
    cam = Camera.from_camera_matrix(K_TRUE, np.array(dist, dtype=float))
    fold = radial_fold(cam)
    r_num = _numeric_fold(dist)
    assert fold is not None and r_num is not None
    assert fold["normalised"] == pytest.approx(r_num, rel=1e-6)
    assert fold["distorted"] == pytest.approx(_rho(r_num, dist), rel=1e-9)
    np.testing.assert_allclose(fold["px"], np.array([K_TRUE[0, 0], K_TRUE[1, 1]]) * fold["distorted"], rtol=1e-12)
    c = K_TRUE[:2, 2]
    inside = c + [0.999 * fold["px"][0], 0.0]
    outside = c + [0.0, 1.001 * fold["px"][1]]
    assert beyond_fold(cam, np.array([inside, outside])).tolist() == [False, True]


@pytest.mark.parametrize("dist", [[-0.1, 0.01, 0, 0, 0], [0.1, 0.05, 0, 0, 0.01], [0, 0, 0, 0, 0]])
def test_a_monotonic_distortion_does_not_fold(dist):
    assert _numeric_fold(dist, r_max=10.0) is None
    assert radial_fold(Camera.from_camera_matrix(K_TRUE, np.array(dist, dtype=float))) is None


def test_tsai_fold_radius():
    cam = Camera(ncx=1280, nfx=1280, sensor_dx_mm=0.005, sensor_dy_mm=0.005, cx=640.0, cy=480.0, sx=1.0,
                 focal_mm=5.5, kappa1=-0.02)
    fold = radial_fold(cam)
    r_d = brentq(lambda r: 1 + 3 * cam.kappa1 * r * r, 0.0, 100.0)  # d r_u / d r_d = 0, mm
    assert fold["distorted"] * 5.5 == pytest.approx(r_d, rel=1e-12)
    assert fold["px"][0] == pytest.approx(r_d / 0.005, rel=1e-12)


def test_a_calibration_that_folds_before_the_corners_writes_null_there():
    """The truth folds at 0.575 (normalised, distorted) inside the image corners (0.73): the fitted
    model finds it; the corners' projection σ are null, the centre's a number, and a warning says so."""
    dist = np.array([-0.25, -0.3, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(11)
    p = board()
    vs = []
    for _ in range(12):
        T = random_pose(rng)
        vs.append((p, project("opencv", T, p, dist=dist) + rng.normal(0, 0.05, (len(p), 2))))
    res = calibrate_intrinsics(vs, image_size=SIZE, validation=False)
    truth = radial_fold(Camera.from_camera_matrix(K_TRUE, dist))
    assert res.fold["folds"] and res.fold["corners_beyond"] == 4
    assert res.fold["distorted"] == pytest.approx(truth["distorted"], rel=0.02)
    d = res.to_dict()
    sigma = d["uncertainty"]["projection_sigma_px"]
    assert sigma["corners"] == [None] * 4 and sigma["center"] > 0 and sigma["max"] > 0
    assert d["uncertainty"]["distortion_valid_radius"]["folds"] is True
    assert any("folds over" in w for w in res.warnings)
    assert "distortion valid to" in res.summary()
    assert np.isnan(res.projection_sigma_map()[2]).any()
    # the default model on mild distortion: no fold
    assert calibrate_intrinsics(_shared_error_views(rng), image_size=SIZE, validation=False).fold == {"folds": False}


# -- OpenCV's 13 left photos -------------------------------------------------------------------

@pytest.fixture(scope="module")
def left_views():
    from pathlib import Path

    from calib.targets import detect_all, load_mask, views_from_detections

    folder = Path(__file__).resolve().parents[1] / "data" / "images" / "opencv_chessboard_9x6"
    mask = load_mask(folder / "mask.yaml")
    vs, errors = views_from_detections(detect_all(sorted(str(p) for p in folder.glob("left*.jpg")), mask), mask)
    assert not errors and len(vs) == 13
    return vs


def test_left_photos_sigma_holds_against_the_jackknife(left_views):
    """calib's defaults (board warp, outliers dropped), as docs/validation/intrinsics-sigma.md
    measures: the iid σ of cx is 3.75 times too small against the refitted jackknife; the CR3 σ
    (the default) is within 0.5-2 of it (1.00, 1.00, 1.01, 1.00), the CR2 σ too (1.04-1.09)."""
    res = calibrate_with_defaults(left_views)
    assert res.covariance_blocks.method == "cr3" and res.board_warp is not None
    ratio = res.validation["ratio"]
    assert all(0.5 <= ratio[n] <= 2 for n in ("fx", "fy", "cx", "cy")), ratio
    assert all(abs(ratio[n] - 1) < 0.1 for n in ("fx", "fy", "cx", "cy")), ratio  # linear over one view's move
    jack = res.validation["sigma"]
    assert jack["cx"] / res.sigma_iid["cx"] > 3
    a, poses = _a_poses(res)
    models = [ViewModel(res.model, res.names, res.values, res.camera, v.p_view_mm, v.uv_px, res.board_extent)
              for v in res.views]
    cr2 = clustered(res.covariance_blocks, models, a, poses, "cr2").intrinsics.diagonal()
    assert all(0.5 <= jack[n] / np.sqrt(cr2[i]) <= 2 for i, n in enumerate(("fx", "fy", "cx", "cy")))
    assert not any("jackknife" in w for w in res.warnings)
    assert res.validation["prediction_rms_px"] == pytest.approx(0.184, abs=0.002)
    assert res.fold == {"folds": False}


def test_left_photos_with_the_rational_terms_fold_before_three_corners(left_views):
    res = calibrate_intrinsics(left_views, estimate="k1,k2,p1,p2,k3,rational", validation=False)
    assert res.fold["folds"] and res.fold["corners_beyond"] == 3
    assert res.fold["px"][0] == pytest.approx(383, abs=2)
    d = res.to_dict()["uncertainty"]["projection_sigma_px"]
    assert [c is None for c in d["corners"]] == [True, False, True, True]
    assert sum("folds over" in w for w in res.warnings) == 1


def test_variance_component_route_is_its_formula():
    """"vc": S⁻¹ (σ² S + τ² K Σ S_k S⁻¹ S_k) S⁻¹, τ² from the moments of the CR2 scores; never below iid."""
    rng = np.random.default_rng(12)
    vs = _shared_error_views(rng, noise_px=0.1, shared_px=0.5)
    res = calibrate_intrinsics(vs, image_size=SIZE, covariance="vc", validation=False)
    cr2 = calibrate_intrinsics(vs, image_size=SIZE, validation=False, covariance="cr2")
    assert res.covariance_blocks.method == "vc"
    a, poses = _a_poses(res)
    _, Sk = view_scores(_models(res), a, poses, res.covariance_blocks.V_inv)
    S = Sk.sum(axis=0)
    Si = np.linalg.inv(S)
    K, P, s2 = len(Sk), len(a), res.sigma_px**2
    meat = S @ cr2.covariance_blocks.intrinsics @ S
    shape = K * sum(B @ Si @ B for B in Sk)
    tau2 = (np.trace(Si @ meat) - s2 * P) / np.trace(Si @ shape)
    assert tau2 > 0
    np.testing.assert_allclose(res.covariance_blocks.intrinsics, Si @ (s2 * S + tau2 * shape) @ Si, rtol=1e-6)
    assert all(res.sigma[n] > res.sigma_iid[n] for n in res.names)
    assert "variance components" in res.summary()
