"""calibrate_intrinsics on noise-free synthetic views (the truth to 1e-9), its Jacobian, the
Schur-complement step and the covariance against the dense algebra."""

import cv2
import numpy as np
import pytest
from intrinsics_scenes import (
    DIST_TRUE,
    K_TRUE,
    OPENCV_START,
    SIZE,
    TSAI_START,
    TSAI_TRUE,
    board,
    project,
    random_pose,
    views,
)

from calib import calibrate_intrinsics
from calib.intrinsics.model import ViewModel, parameter_names, start_values
from calib.intrinsics.solver import covariance_of, linearise, schur_step
from calib.targets.masks import mask_from_dict


def _check_truth_opencv(res, dist=DIST_TRUE):
    K = res.camera_matrix
    np.testing.assert_allclose(K, K_TRUE, rtol=1e-9, atol=1e-9 * 1100)
    np.testing.assert_allclose(res.dist_coeffs[:len(dist)], dist, rtol=0, atol=1e-9)
    assert res.rms_px < 1e-9


@pytest.mark.parametrize("n_views", [3, 10, 40])
def test_opencv_planar_views_recover_the_truth(n_views):
    rng = np.random.default_rng(n_views)
    vs, poses = views("opencv", ["planar"] * n_views, rng)
    res = calibrate_intrinsics(vs, OPENCV_START, image_size=SIZE, warp=False)
    assert res.names == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
    _check_truth_opencv(res)
    for fit, T in zip(res.views, poses):
        np.testing.assert_allclose(fit.camera_from_view, T, atol=1e-9 * 600)
    assert len(res.x) == 8 + 6 * n_views and res.covariance.shape == (len(res.x),) * 2


def test_opencv_3d_views_and_k3_recover_the_truth():
    rng = np.random.default_rng(7)
    dist = np.array([-0.12, 0.08, 4e-4, -3e-4, 0.01])
    vs, _ = views("opencv", ["3d"] * 4, rng, dist=dist)
    res = calibrate_intrinsics(vs, OPENCV_START, estimate="k1,k2,p1,p2,k3")
    _check_truth_opencv(res, dist)


def test_opencv_mixed_planar_3d_and_z_stage_views_recover_the_truth():
    """A planar view, a 3-D view and z-stage shots (one view) of a mask, in one calibration."""
    rng = np.random.default_rng(11)
    vs, _ = views("opencv", ["planar", "3d", "planar"], rng)
    mask = mask_from_dict({"type": "chessboard", "rows": 7, "cols": 9, "spacing_mm": 30.0,
                           "shots": {"z0.png": [0, 0, 0], "z1.png": [0, 0, 40.0], "z2.png": [0, 0, 80.0]}})
    p_mask = board() + [120.0, 90.0, 0.0]
    p_shots = np.vstack([mask.world_points(p_mask, mask.shot_offset(n)) for n in ("z0.png", "z1.png", "z2.png")])
    T = random_pose(rng)
    vs.append((p_shots, project("opencv", T, p_shots)))
    res = calibrate_intrinsics(vs, OPENCV_START)
    _check_truth_opencv(res)


def test_tsai_non_coplanar_and_planar_views_recover_the_truth():
    rng = np.random.default_rng(3)
    vs, _ = views("tsai", ["3d", "planar", "planar", "planar"], rng)
    res = calibrate_intrinsics(vs, TSAI_START, model="tsai")
    assert res.names == ("f", "sx", "cx", "cy", "kappa1")
    c = res.camera
    got = [c.focal_mm, c.sx, c.cx, c.cy, c.kappa1]
    want = [TSAI_TRUE.focal_mm, TSAI_TRUE.sx, TSAI_TRUE.cx, TSAI_TRUE.cy, TSAI_TRUE.kappa1]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    assert res.rms_px < 1e-9


@pytest.mark.parametrize("n_views", [3, 40])
def test_tsai_planar_views_with_sx_kept_recover_the_truth(n_views):
    rng = np.random.default_rng(5)
    vs, _ = views("tsai", ["planar"] * n_views, rng)
    res = calibrate_intrinsics(vs, TSAI_START.replace(sx=TSAI_TRUE.sx), model="tsai", estimate="f,cx,cy,kappa1")
    c = res.camera
    np.testing.assert_allclose([c.focal_mm, c.cx, c.cy, c.kappa1],
                               [TSAI_TRUE.focal_mm, TSAI_TRUE.cx, TSAI_TRUE.cy, TSAI_TRUE.kappa1], rtol=1e-9)
    assert c.sx == TSAI_TRUE.sx


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(1)
    p = board()
    T = random_pose(rng)
    if model == "opencv":
        names = parameter_names("opencv", "k1,k2,p1,p2,k3,k4,k5,k6")
        cam = OPENCV_START
        uv = project("opencv", T, p)
    else:
        names = parameter_names("tsai", None)
        cam = TSAI_START
        uv = project("tsai", T, p)
    fixed = start_values(model, cam)
    if model == "opencv":
        fixed.update(k1=-0.1, k2=0.05, p1=1e-3, p2=-1e-3, k3=0.01, k4=0.01, k5=0.02, k6=0.01)
    else:
        fixed.update(kappa1=3e-3, sx=1.01)
    m = ViewModel(model, names, fixed, cam, p, uv)
    a = np.array([fixed[n] for n in names])
    pose = np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel() + 0.01, T[:3, 3] + 1.0])
    r, B, A = m.evaluate(a, pose)
    x = np.concatenate([a, pose])
    J = np.hstack([A, B])
    for j in range(len(x)):
        h = 1e-5 * max(abs(x[j]), 1.0)
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        num = (m.evaluate(xp[:len(a)], xp[len(a):], jacobian=False) -
               m.evaluate(xm[:len(a)], xm[len(a):], jacobian=False)) / (2 * h)
        np.testing.assert_allclose(J[:, j], num, rtol=1e-5, atol=1e-6 * np.abs(num).max() + 1e-9)


def _dense(models, a, poses):
    """J (2N, P) and r over the whole x, assembled densely."""
    P, K = len(a), len(poses)
    rows, rs = [], []
    for k, (m, pose) in enumerate(zip(models, poses)):
        r, B, A = m.evaluate(a, pose)
        J = np.zeros((len(r), P + 6 * K))
        J[:, :P] = A
        J[:, P + 6 * k:P + 6 * k + 6] = B
        rows.append(J)
        rs.append(r)
    return np.vstack(rows), np.concatenate(rs)


def test_schur_step_and_covariance_equal_the_dense_solution():
    rng = np.random.default_rng(2)
    vs, poses = views("opencv", ["planar"] * 5, rng)
    noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
    names = parameter_names("opencv", None)
    fixed = start_values("opencv", OPENCV_START)
    models = [ViewModel("opencv", names, fixed, OPENCV_START, p, uv) for p, uv in noisy]
    a = np.array([1090.0, 1080.0, 645.0, 475.0, -0.1, 0.05, 0.0, 0.0])
    pose_rows = np.array([np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]]) for T in poses])
    _, blocks, _ = linearise(models, a, pose_rows)
    J, r = _dense(models, a, pose_rows)
    lam = 1e-2
    N = J.T @ J
    dense = np.linalg.solve(N + lam * np.diag(N.diagonal()), -J.T @ r)
    da, db = schur_step(blocks, lam)
    np.testing.assert_allclose(np.concatenate([da, db.ravel()]), dense, rtol=1e-7, atol=1e-10)
    cov, _ = covariance_of(blocks, names, 0.5)
    np.testing.assert_allclose(cov, 0.25 * np.linalg.inv(N), rtol=1e-6, atol=1e-12 * np.abs(cov).max())
    res = calibrate_intrinsics(noisy, OPENCV_START, warp=False, covariance="iid")
    J, r = _dense([ViewModel("opencv", names, fixed, OPENCV_START, p, uv) for p, uv in noisy], res.x[:8],
                  res.x[8:].reshape(-1, 6))
    sigma2 = r @ r / (len(r) - len(res.x))
    assert res.sigma_px**2 == pytest.approx(sigma2, rel=1e-12)
    np.testing.assert_allclose(res.covariance, sigma2 * np.linalg.inv(J.T @ J), rtol=1e-5,
                               atol=1e-9 * np.abs(res.covariance).max())
    assert res.sigma == pytest.approx(dict(zip(names, np.sqrt(res.covariance.diagonal()[:8]))))
    # the gradient vanishes at the minimum
    g = J.T @ r
    assert np.max(np.abs(g) * np.sqrt(1.0 / np.maximum((J**2).sum(0), 1e-300))) < 1e-6 * np.sqrt(r @ r)
