"""The work-point σ (calib.check.workpoint): its Jacobian against finite differences, the
propagated covariance against a Monte Carlo of the transform's error, the extrinsics
covariance's change of parameters, the station jackknife, and the commands' --work-point."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from badinput import EXIT_OK, run_calib

from calib.check.drift import increment
from calib.check.workpoint import (
    point_jacobian,
    sigma_over_points,
    work_point_sigma,
    world_from_camera_covariance,
)
from calib.transforms import invert_transform, make_transform, matrix_from_rvec, rvec_from_matrix

RNG = np.random.default_rng(7)
T = make_transform(matrix_from_rvec([0.3, -1.2, 2.0]), [40.0, -25.0, 110.0])
P = np.array([120.0, 300.0, -450.0])


def located(T1, p=P, T0=T):
    """The point p of T0's left frame, held in the camera frame, located through T1."""
    return (T1 @ invert_transform(T0) @ np.r_[p, 1.0])[:3]


def test_jacobian_matches_finite_differences():
    h = 1e-6
    fd = np.column_stack([(located(increment(T, h * e)) - located(increment(T, -h * e))) / (2 * h)
                          for e in np.eye(6)])
    assert np.allclose(point_jacobian(T, P), fd, atol=1e-6)
    pts = RNG.normal(size=(4, 3)) * 300
    assert np.allclose(point_jacobian(T, pts)[2], point_jacobian(T, pts[2]))


def test_sigma_matches_a_monte_carlo():
    A = RNG.normal(size=(6, 6))
    S = A @ A.T * 1e-6
    S[3:, 3:] += np.eye(3) * 0.01  # ~0.1 mm translation, ~1 mrad rotation
    draws = RNG.multivariate_normal(np.zeros(6), S, size=20000)
    moved = np.array([located(increment(T, d)) for d in draws])
    wp = work_point_sigma(T, S, P)
    assert np.allclose(np.cov(moved.T), wp.covariance, rtol=0.05, atol=1e-4 * np.abs(wp.covariance).max())
    assert np.allclose(wp.sigma_mm, moved.std(axis=0), rtol=0.03)
    assert wp.distance_mm == pytest.approx(np.linalg.norm(P - T[:3, 3]))
    assert sigma_over_points(T, S, P[None])[0] == pytest.approx(wp.sigma_3d_mm)
    # the ellipsoid is the covariance's eigen-decomposition
    e = wp.ellipsoid
    assert np.allclose((e["axes"].T * e["semi_axes_mm"] ** 2) @ e["axes"], wp.covariance)


def test_sigma_grows_with_the_lever_arm():
    S = np.diag([1e-6] * 3 + [0.01] * 3)  # 1 mrad per axis, 0.1 mm per axis
    near = work_point_sigma(T, S, T[:3, 3])
    far = work_point_sigma(T, S, T[:3, 3] + [0.0, 0.0, 1000.0])
    assert near.sigma_3d_mm == pytest.approx(np.sqrt(0.03))
    assert far.sigma_3d_mm == pytest.approx(np.sqrt(0.03 + 2 * 1e-6 * 1000.0**2))
    assert far.growth_mm_per_m == pytest.approx(np.sqrt(2) * 1e-3 * 1000)


def test_extrinsics_covariance_change_of_parameters():
    C = make_transform(matrix_from_rvec([0.4, 0.2, -2.5]), [30.0, -60.0, 900.0])
    x0 = np.r_[rvec_from_matrix(C[:3, :3]), C[:3, 3]]

    def w_increment(x):
        W = invert_transform(make_transform(cv2.Rodrigues(x[:3])[0], x[3:]))
        W0 = invert_transform(C)
        return np.r_[rvec_from_matrix(W[:3, :3] @ W0[:3, :3].T), W[:3, 3] - W0[:3, 3]]

    h = 1e-6
    M = np.column_stack([(w_increment(x0 + h * e) - w_increment(x0 - h * e)) / (2 * h) for e in np.eye(6)])
    A = RNG.normal(size=(6, 6))
    S = A @ A.T
    assert np.allclose(world_from_camera_covariance(C, S), M @ S @ M.T, rtol=1e-5, atol=1e-6)


def test_jackknife_over_refits():
    refits = [increment(T, d) for d in RNG.normal(size=(12, 6)) * [1e-3, 1e-3, 1e-3, 0.2, 0.2, 0.2]]
    wp = work_point_sigma(T, np.eye(6) * 1e-6, P, refits=refits)
    pts = np.array([located(R) for R in refits])
    n = len(pts)
    assert np.allclose(wp.jackknife_mm, np.sqrt((n - 1) / n * ((pts - pts.mean(axis=0)) ** 2).sum(axis=0)))
    assert wp.loo_max_mm == pytest.approx(np.linalg.norm(pts - P, axis=1).max())


def test_handeye_and_check_work_point(cell_files, tmp_path):
    f = cell_files
    out = tmp_path / "he.json"
    proc = run_calib("handeye", "--camera", f["camera"], "--robot", f["poses"], "--points", *f["cal"],
                     "--work-point", "0,0,300", "--work-point-frame", "camera", "--json", out,
                     "--workspace=-200,-200,100,200,200,100", "--plot", tmp_path / "wp.png", cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "work point" in proc.stdout and "per metre of lever arm" in proc.stdout
    d = json.loads(out.read_text())
    wp = d["work_point"]
    X = np.array(d["flange_from_camera"])
    assert np.allclose(wp["point_mm"], X[:3, :3] @ [0, 0, 300] + X[:3, 3])
    cov = np.array(d["uncertainty"]["covariance"]["matrix"])[:6, :6]
    assert np.allclose(wp["sigma_mm"], work_point_sigma(X, cov, wp["point_mm"]).sigma_mm)
    assert len(wp["jackknife_mm"]) == 3 and wp["loo_max_mm"] > 0
    assert cv2.imread(str(tmp_path / "wp.png")) is not None
