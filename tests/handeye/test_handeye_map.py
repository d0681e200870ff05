"""The MAP fit with robot-pose corrections (``robot_sigma``): the Schur-complement
Levenberg–Marquardt, batched over the stations, against the dense computation (MINPACK's LM
on the full Jacobian of 12 + 6K columns, and the dense inverse of its normal matrix)."""

from __future__ import annotations

import numpy as np
import pytest

from calib.handeye import joint_residuals
from calib.handeye.model import JointProblem, Station, fit_joint, parameter_layout
from calib.handeye.sensor import CameraSensor
from calib.transforms import (
    invert_transform,
    left_jacobian_so3,
    left_jacobians_so3,
    make_transform,
    matrix_from_rvec,
    rvec_from_matrix,
)
from calib_synth.cell import make_cell

ROBOT_SIGMA = (0.02, 0.1)  # deg, mm


def noisy_cell(seed, K, eye_in_hand, robot_noise=ROBOT_SIGMA, noise_px=0.3):
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=robot_noise)
    views = cell.views(noise_px, rng)
    stations = [Station(f"#{k}", p, uv, B, invert_transform(B) if eye_in_hand else B, eye_in_hand)
                for k, ((p, uv), B) in enumerate(zip(views, cell.world_from_flange))]
    return cell, stations


def perturbed(T, deg, mm, rng):
    """T moved by a random rotation of ``deg`` and translation of ``mm`` (a start away from truth)."""
    w = rng.normal(size=3)
    t = rng.normal(size=3)
    return make_transform(matrix_from_rvec(np.radians(deg) * w / np.linalg.norm(w)) @ T[:3, :3],
                          T[:3, 3] + mm * t / np.linalg.norm(t))


def increment(T, T0):
    """(ω rad, τ mm) with T = (Exp(ω) R0, t0 + τ): the fit's parameters of T from its start T0."""
    return np.r_[rvec_from_matrix(T[:3, :3] @ T0[:3, :3].T), T[:3, 3] - T0[:3, 3]]


def dense_normal_matrix(fit, stations, cam0, X0, Y0, fix_y, intr, sigma_px):
    """JᵀJ (12 + 6K square) of the dense Jacobian (:func:`joint_residuals`) at a fit's solution."""
    K = len(stations)
    lay = parameter_layout(K, fix_y, intr, True)
    x = np.r_[increment(fit.X, X0), [] if fix_y else increment(fit.Y, Y0),
              [fit.sensor.camera.focal_mm if n == "f" else getattr(fit.sensor.camera, n) for n in intr],
              np.concatenate(fit.robot)]
    w_prior = np.tile(np.r_[np.full(3, 1 / np.radians(ROBOT_SIGMA[0])), np.full(3, 1 / ROBOT_SIGMA[1])], K)
    r, J = joint_residuals(x, stations, CameraSensor(cam0), X0, Y0, lay, intr, w_prior, sigma_px)
    return J.T @ J, r


@pytest.mark.parametrize("eye_in_hand,fix_y", [(True, False), (False, False), (True, True)])
def test_map_schur_equals_dense(eye_in_hand, fix_y):
    """X, Y, f, each station's correction and the residuals within 1e-6 σ of MINPACK on the dense
    Jacobian; the covariance (the shared block of the dense (JᵀJ)⁻¹), σ_p and the condition
    number of the dense equilibrated JᵀJ to 1e-9 relative."""
    K = 10
    cell, stations = noisy_cell(4, K, eye_in_hand)
    rng = np.random.default_rng(7)
    X0, Y0 = perturbed(cell.X, 0.3, 2.0, rng), cell.Y if fix_y else perturbed(cell.Y, 0.3, 2.0, rng)
    cam0 = cell.camera.replace(focal_mm=cell.camera.focal_mm * 1.003)
    intr, sigma_px = ["f"], 0.3
    problem = JointProblem(stations, CameraSensor(cam0), X0, Y0, fix_y, tuple(intr))
    new = fit_joint(problem, ROBOT_SIGMA, sigma_px)
    ref = fit_joint(problem, ROBOT_SIGMA, sigma_px, dense=True)
    JtJ, r = dense_normal_matrix(ref, stations, cam0, X0, Y0, fix_y, intr, sigma_px)
    d = 1 / np.sqrt(np.diag(JtJ))
    cov = np.linalg.inv(JtJ * np.outer(d, d)) * np.outer(d, d)  # unit σ_p: residuals are in σ_p
    sd = np.sqrt(np.diag(cov))
    P0 = 7 if fix_y else 13
    # the parameters, in their σ
    assert np.all(np.abs(increment(new.X, ref.X)) / sd[:6] < 1e-6)
    if not fix_y:
        assert np.all(np.abs(increment(new.Y, ref.Y)) / sd[6:12] < 1e-6)
    assert abs(new.sensor.camera.focal_mm - ref.sensor.camera.focal_mm) / sd[P0 - 1] < 1e-6
    robot_new, robot_ref = np.array(new.robot), np.array(ref.robot)
    assert np.all(np.abs(robot_new - robot_ref) / sd[P0:].reshape(K, 6) < 1e-6)
    assert np.abs(robot_ref).max() > 1e-4  # the corrections are not trivially zero
    for a, b in zip(new.residuals, ref.residuals):
        assert np.abs(a - b).max() < 1e-6 * sigma_px
    assert np.abs(np.concatenate(ref.residuals).ravel() - r[:-6 * K] * sigma_px).max() < 1e-9
    for a, b in zip(new.camera_from_mask, ref.camera_from_mask):  # rotation, and position (mm)
        assert np.abs(a[:3, :3] - b[:3, :3]).max() < 1e-9 and np.abs(a[:3, 3] - b[:3, 3]).max() < 1e-6
    # the covariance of (X, Y, f): the dense inverse's block, and MINPACK's path's
    c_new = np.array(new.uncertainty["covariance"]["matrix"])
    c_ref = np.array(ref.uncertainty["covariance"]["matrix"])
    for c in (c_ref, cov[:P0, :P0]):
        assert np.abs(c_new - c).max() < 1e-9 * np.abs(c).max()
        assert np.all(np.abs(np.sqrt(np.diag(c_new)) / np.sqrt(np.diag(c)) - 1) < 1e-9)
    assert new.uncertainty["covariance"]["parameters"] == ref.uncertainty["covariance"]["parameters"]
    assert new.sigma_px == pytest.approx(ref.sigma_px, rel=1e-9)
    cond = np.linalg.cond(JtJ * np.outer(d, d))
    assert new.condition_number == pytest.approx(cond, rel=1e-8)
    assert ref.condition_number == pytest.approx(cond, rel=1e-8)
    light = fit_joint(problem, ROBOT_SIGMA, sigma_px, light=True)
    assert np.array_equal(light.X, new.X) and np.array_equal(light.Y, new.Y)


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_map_noise_free_recovers_truth(eye_in_hand):
    """Exact pixels and robot poses: the MAP lands on the truth to near machine precision,
    with zero corrections, from a start 0.3° and 2 mm away."""
    cell, stations = noisy_cell(5, 8, eye_in_hand, robot_noise=(0.0, 0.0), noise_px=0.0)
    rng = np.random.default_rng(8)
    X0, Y0 = perturbed(cell.X, 0.3, 2.0, rng), perturbed(cell.Y, 0.3, 2.0, rng)
    start = CameraSensor(cell.camera.replace(focal_mm=cell.camera.focal_mm * 1.003))
    fit = fit_joint(JointProblem(stations, start, X0, Y0, False, ("f",)), ROBOT_SIGMA, 0.3)
    assert np.abs(increment(fit.X, cell.X)).max() < 1e-9
    assert np.abs(increment(fit.Y, cell.Y)).max() < 1e-9
    assert fit.sensor.camera.focal_mm == pytest.approx(cell.camera.focal_mm, rel=1e-11)
    assert np.abs(np.array(fit.robot)).max() < 1e-11
    assert np.abs(np.concatenate(fit.residuals)).max() < 1e-8


def test_left_jacobians_are_the_single_ones():
    """The batched SO(3) left Jacobian against the single one, above and below the series' θ."""
    rng = np.random.default_rng(2)
    w = np.r_[rng.normal(size=(5, 3)), 1e-8 * rng.normal(size=(2, 3)), np.zeros((1, 3)),
              [[0.0, 0.0, 3.0]]].reshape(-1, 3)
    J = left_jacobians_so3(w)
    for wk, Jk in zip(w, J):
        assert np.abs(Jk - left_jacobian_so3(wk)).max() < 1e-15
