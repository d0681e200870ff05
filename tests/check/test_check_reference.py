"""The reference distribution of calib check with estimated robot-pose errors: Satterthwaite's ν
against a dense finite-difference computation, the F quantiles it is compared with, and the χ²
reference kept without robot errors; the stored robot parts of the calibration's covariance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2 as chi2_dist
from scipy.stats import f as f_dist
from test_check_drift import _fd, _pixels, calibrated_cell

from calib.check import check_drift


def dense_cov_g(cal, poses, views, shift=(0.0, 0.0)):
    """Cov g of the check built densely (FD Jacobians), with σ_r², σ_t² times exp(shift) in the new
    stations' noise and in the calibration's covariance through its robot parts."""
    e = np.exp(shift)
    d = np.r_[np.full(3, np.radians(cal.robot_sigma[0]) ** 2 * e[0]), np.full(3, cal.robot_sigma[1] ** 2 * e[1])]
    S = cal.covariance + (e[0] - 1) * cal.covariance_robot[0] + (e[1] - 1) * cal.covariance_robot[1]
    A = np.zeros((12, 12))
    for B, (p, uv) in zip(poses, views):
        J = _fd(lambda t, B=B, p=p: _pixels(cal, B, p, t, np.zeros(6)), 12)
        G = _fd(lambda b, B=B, p=p: _pixels(cal, B, p, np.zeros(12), b), 6)
        Vi = np.linalg.inv(cal.pixel_sigma_px**2 * np.eye(len(uv.ravel())) + (G * d) @ G.T)
        A += J.T @ Vi @ J
    return A + A @ S[:12, :12] @ A


def test_effective_dof_matches_a_dense_computation_and_sets_the_f_reference():
    cell, cal, poses, views = calibrated_cell(5, n_cal=20, robot_noise=(0.02, 0.2))
    assert cal.robot_log_covariance is not None and cal.covariance_robot is not None
    assert len(cal.intrinsics) == 0  # the dense Cov g below has no intrinsics rows
    got = check_drift(cal, poses, views)
    C = dense_cov_g(cal, poses, views)
    Ci = np.linalg.inv(C)
    h = 1e-4
    d = np.array([np.trace(Ci @ (dense_cov_g(cal, poses, views, h * e) - dense_cov_g(cal, poses, views, -h * e)))
                  / (2 * h * 12) for e in np.eye(2)])
    nu = 2.0 / (d @ (4 * cal.robot_log_covariance) @ d)
    assert np.isfinite(got.effective_dof) and got.effective_dof == pytest.approx(nu, rel=2e-3)
    assert got.threshold == pytest.approx(12 * f_dist.ppf(0.99, 12, got.effective_dof), rel=1e-9)
    assert got.threshold > chi2_dist.ppf(0.99, 12)
    assert got.p_value == pytest.approx(f_dist.sf(got.chi2 / 12, 12, got.effective_dof), rel=1e-9)
    assert got.to_dict()["effective_dof"] == got.effective_dof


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
