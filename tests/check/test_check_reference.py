"""The reference distribution of calib check with estimated robot-pose errors: Satterthwaite's ν
against a dense finite-difference computation, the F quantiles it is compared with, and the χ²
reference kept without robot errors; the stored robot parts of the calibration's covariance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2 as chi2_dist
from test_check_drift import _fd, _pixels, calibrated_cell

from calib.check import check_drift


def dense_cov_g(cal, poses, views, shift=(0.0, 0.0)):
    """Cov g of the check built densely (FD Jacobians), g weighted with the calibration's σ̂ and
    the true σ_r², σ_t² = σ̂² exp(shift) in the new stations' noise and in the calibration's
    covariance through its robot parts."""
    e = np.exp(shift)
    d = np.r_[np.full(3, np.radians(cal.robot_sigma[0]) ** 2), np.full(3, cal.robot_sigma[1] ** 2)]
    S = cal.covariance + (e[0] - 1) * cal.covariance_robot[0] + (e[1] - 1) * cal.covariance_robot[1]
    if cal.covariance_adjustment is not None:
        S = S + cal.covariance_adjustment
    A, C = np.zeros((12, 12)), np.zeros((12, 12))
    for B, (p, uv) in zip(poses, views):
        J = _fd(lambda t, B=B, p=p: _pixels(cal, B, p, t, np.zeros(6)), 12)
        G = _fd(lambda b, B=B, p=p: _pixels(cal, B, p, np.zeros(12), b), 6)
        Vi = np.linalg.inv(cal.pixel_sigma_px**2 * np.eye(len(uv.ravel())) + (G * d) @ G.T)
        V = cal.pixel_sigma_px**2 * np.eye(len(uv.ravel())) + (G * d * np.repeat(e, 3)) @ G.T
        A += J.T @ Vi @ J
        C += J.T @ Vi @ V @ Vi @ J
    return C + A @ S[:12, :12] @ A


@pytest.fixture(scope="module")
def robot_check():
    cell, cal, poses, views = calibrated_cell(5, n_cal=20, robot_noise=(0.02, 0.2))
    assert cal.robot_log_covariance is not None and cal.covariance_robot is not None
    assert len(cal.intrinsics) == 0  # the dense Cov g below has no intrinsics rows
    return cal, poses, views


def test_effective_dof_matches_a_dense_computation(robot_check):
    cal, poses, views = robot_check
    got = check_drift(cal, poses, views)
    Ci = np.linalg.inv(dense_cov_g(cal, poses, views))
    h = 1e-4
    d = np.array([np.trace(Ci @ (dense_cov_g(cal, poses, views, h * e) - dense_cov_g(cal, poses, views, -h * e)))
                  / (2 * h * 12) for e in np.eye(2)])
    nu = 2.0 / (d @ (4 * cal.robot_log_covariance) @ d)
    assert np.isfinite(got.effective_dof) and got.effective_dof == pytest.approx(nu, rel=2e-3)
    assert got.to_dict()["effective_dof"] == got.effective_dof


def test_the_reference_is_the_statistic_averaged_over_the_true_robot_sigma(robot_check):
    """Monte Carlo of the reference's definition: the true log σ² drawn about the estimate with the
    REML covariance W (mean diag(W)/2: σ̂² unbiased), g ~ N(0, Cov g at that σ) (dense), the
    statistic gᵀ Ĉ⁻¹ g against the check's threshold and p value."""
    cal, poses, views = robot_check
    got = check_drift(cal, poses, views)
    C0 = dense_cov_g(cal, poses, views)
    # Cov g is linear in exp(shift): C(x) = C0 + Σ_j (exp(x_j) − 1) D_j
    D = [dense_cov_g(cal, poses, views, np.log(2.0) * e) - C0 for e in np.eye(2)]
    rng = np.random.default_rng(7)
    W = 4 * cal.robot_log_covariance
    x = rng.multivariate_normal(np.diag(W) / 2, W, size=4000)
    Li = np.linalg.cholesky(np.linalg.inv(C0))
    stats = []
    for xj in x:
        L = np.linalg.cholesky(C0 + np.expm1(xj[0]) * D[0] + np.expm1(xj[1]) * D[1])
        stats.append(np.sum((rng.standard_normal((100, 12)) @ L.T @ Li) ** 2, axis=1))
    stats = np.concatenate(stats)
    assert float(np.mean(stats > got.threshold)) == pytest.approx(0.01, abs=0.0015)
    assert got.threshold > chi2_dist.ppf(0.99, 12)
    assert got.p_value == pytest.approx(float(np.mean(stats > got.chi2)), abs=0.01 + 0.1 * got.p_value)
    assert check_drift(cal, poses, views, confidence=0.999).threshold > got.threshold


def test_robot_parts_of_the_stored_covariance_are_within_it():
    """Each robot part is positive semi-definite and at most the whole (the rest is the pixels')."""
    _, cal, _, _ = calibrated_cell(5, n_cal=20, robot_noise=(0.02, 0.2))
    whole = cal.covariance[:12, :12]
    for part in cal.covariance_robot:
        P = part[:12, :12]
        assert np.linalg.eigvalsh((P + P.T) / 2).min() > -1e-9 * np.abs(P).max()
        assert np.all(np.diag(P) <= np.diag(whole) * (1 + 1e-9))


def test_without_robot_errors_the_reference_is_chi2():
    _, cal, poses, views = calibrated_cell(7)
    got = check_drift(cal, poses, views)
    assert got.effective_dof == np.inf and got.to_dict()["effective_dof"] is None
    assert got.threshold == pytest.approx(chi2_dist.ppf(0.99, 12), rel=1e-12)
    bare = dataclasses.replace(cal, robot_log_covariance=None)
    assert check_drift(bare, poses, views).chi2 == pytest.approx(got.chi2, rel=1e-12)
