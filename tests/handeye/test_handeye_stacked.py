"""The numerical shortcuts of the joint fit against the exact computations: all stations
projected at once against each station on its own, and the REML with σ_p profiled out
against the three-component criterion and its direct three-dimensional minimisation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from calib.camera.points import reprojection_residuals
from calib.handeye import calibrate_hand_eye, estimate_error_model, joint_residuals
from calib.handeye.model import (
    DifferentiablePose,
    JointProblem,
    Station,
    parameter_layout,
    stacked_residuals,
)
from calib.handeye.sensor import CameraSensor
from calib.handeye.uncertainty import SIGMA_BOUNDS, profiled_reml, scaled_blocks
from calib.transforms import invert_transform
from calib_synth.cell import make_cell


def cell_stations(seed, K, eye_in_hand=True, robot_noise=(0.0, 0.0)):
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=robot_noise)
    views = cell.views(0.3, rng)
    stations = [Station(f"#{k}", p, uv, B, invert_transform(B) if eye_in_hand else B, eye_in_hand)
                for k, ((p, uv), B) in enumerate(zip(views, cell.world_from_flange))]
    return cell, views, stations


@pytest.mark.parametrize("eye_in_hand", [True, False])
@pytest.mark.parametrize("kappa1", [0.0, -2e-4])
def test_stacked_residuals_are_the_per_station_ones(eye_in_hand, kappa1):
    """r against each station's own reprojection; J against central differences, and the shared
    robot-correction columns against the per-station robot layout (one station at a time) and
    central differences."""
    cell, _, stations = cell_stations(3, 5, eye_in_hand)
    cam = cell.camera.replace(kappa1=kappa1)
    sensor = CameraSensor(cam)
    intr = ["f", "sx", "cx", "cy", "kappa1"]
    lay = parameter_layout(1, False, intr, False)
    rng = np.random.default_rng(1)
    x = rng.normal(size=len(lay["names"])) * 1e-3
    x[lay["intr"]:] = [cam.focal_mm * 1.01, cam.sx * 1.002, cam.cx + 3.0, cam.cy - 2.0, kappa1 * 1.1]
    r, J = joint_residuals(x, stations, sensor, cell.X, cell.Y, lay, intr, None, 0.5)
    X = DifferentiablePose.leaf(cell.X, x, 0, len(x)).matrix()  # X and Y at x, for each station's own chain
    Y = DifferentiablePose.leaf(cell.Y, x, 6, len(x)).matrix()
    cam_x = cam.replace(focal_mm=x[12], sx=x[13], cx=x[14], cy=x[15], kappa1=x[16])
    ref = np.concatenate([reprojection_residuals(cam_x, invert_transform(invert_transform(X) @ s.A @ Y), s.p_mask,
                                                 s.uv).ravel() for s in stations])
    assert np.abs(r * 0.5 - ref).max() < 1e-9
    for k in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[k])) if lay["names"][k] != "kappa1" else 1e-10
        e = np.zeros(len(x))
        e[k] = h
        fd = (joint_residuals(x + e, stations, sensor, cell.X, cell.Y, lay, intr, None, 0.5)[0] -
              joint_residuals(x - e, stations, sensor, cell.X, cell.Y, lay, intr, None, 0.5)[0]) / (2 * h)
        assert np.abs(fd - J[:, k]).max() / max(1.0, np.abs(fd).max()) < 1e-5, lay["names"][k]
    lay1 = parameter_layout(1, False, intr, True)
    x1 = np.r_[x, rng.normal(size=6) * 1e-3]
    r1, J1 = stacked_residuals(x1, stations, sensor, cell.X, cell.Y, lay1, intr, 0.5)
    one = [joint_residuals(x1, [s], sensor, cell.X, cell.Y, lay1, intr, None, 0.5) for s in stations]
    assert np.abs(r1 - np.concatenate([o[0] for o in one])).max() < 1e-9
    Jref = np.vstack([o[1] for o in one])
    assert np.abs(J1 - Jref).max() < 1e-9 * np.abs(Jref).max()
    for k in range(len(x), len(x1)):  # the shared correction's columns against central differences
        e = np.zeros(len(x1))
        e[k] = 1e-6
        fd = (stacked_residuals(x1 + e, stations, sensor, cell.X, cell.Y, lay1, intr, 0.5)[0] -
              stacked_residuals(x1 - e, stations, sensor, cell.X, cell.Y, lay1, intr, 0.5)[0]) / 2e-6
        assert np.abs(fd - J1[:, k]).max() / max(1.0, np.abs(fd).max()) < 1e-5, lay1["names"][k]


def reference_criterion(lin, px, rad, mm):
    """−2 log restricted likelihood at (σ_p, σ_r, σ_t), from the per-station V_k⁻¹ products."""
    JVJ, JVr, rVr, logdet = scaled_blocks(lin, px, rad, mm)
    H, b = JVJ.sum(axis=0), JVr.sum(axis=0)
    return float(logdet.sum() + np.linalg.slogdet(H)[1] + rVr.sum() - b @ np.linalg.solve(H, b))


def fitted_lin(seed, K, robot_noise):
    cell, views, stations = cell_stations(seed, K, robot_noise=robot_noise)
    res = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, robot_model="exact",
                             validation=False)
    problem = JointProblem(stations, CameraSensor(res.camera), res.flange_from_camera, res.world_from_mask, False, ())
    return problem.linearise()


@pytest.fixture(scope="module")
def noisy_lin():
    return fitted_lin(11, 40, (0.02, 0.3))


def test_profiled_reml_is_the_criterion_at_its_minimising_pixel_sigma(noisy_lin):
    for deg, mm in ((0.02, 0.3), (1e-4, 1.0), (0.3, 1e-3)):
        rho_r, rho_t = np.radians(deg) / 0.3, mm / 0.3
        value, px = profiled_reml(noisy_lin, rho_r, rho_t)
        ref = reference_criterion(noisy_lin, px, rho_r * px, rho_t * px)
        assert abs(value - ref) < 1e-7 * max(1.0, abs(ref))
        for f in (0.999, 1.001):  # σ_p minimises it at fixed ratios
            assert reference_criterion(noisy_lin, f * px, rho_r * f * px, rho_t * f * px) > ref


@pytest.mark.parametrize("seed, K, robot_noise", [(11, 40, (0.02, 0.3)), (12, 30, (0.05, 0.0)), (13, 60, (0.0, 0.0))])
def test_error_model_is_the_three_component_minimum(seed, K, robot_noise, noisy_lin):
    """The 2-D profiled search reaches the minimum of a direct 3-D Nelder–Mead over (σ_p, σ_r, σ_t)."""
    lin = noisy_lin if seed == 11 else fitted_lin(seed, K, robot_noise)
    lo = np.log([SIGMA_BOUNDS[k][0] for k in ("px", "deg", "mm")])
    hi = np.log([SIGMA_BOUNDS[k][1] for k in ("px", "deg", "mm")])

    def cost(z):
        px, deg, mm = np.exp(np.clip(z, lo, hi))
        with np.errstate(all="ignore"):
            v = reference_criterion(lin, px, np.radians(deg), mm)
        return v if np.isfinite(v) else 1e300

    c = estimate_error_model(lin)
    z_new = np.log([c["pixel_sigma_px"], c["rotation_deg"], c["position_mm"]])
    starts = [np.r_[np.log(c["pixel_only_sigma_px"]) + dz, np.log(d), np.log(m)]
              for dz in (0.0, -0.7, -1.5) for d in (1e-3, 0.01, 0.1, 1.0) for m in (1e-2, 0.1, 1.0, 10.0)]
    best = minimize(cost, min(starts, key=cost), method="Nelder-Mead",
                    options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 5000})
    null = minimize(lambda z: cost(np.r_[z[0], lo[1], lo[2]]), [np.log(c["pixel_only_sigma_px"])],
                    method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-10})
    assert cost(z_new) <= best.fun + 1e-5
    assert abs(c["lr"] - (null.fun - best.fun)) < 1e-4 * max(1.0, abs(null.fun - best.fun)) + 1e-4
    assert abs(c["pixel_sigma_px"] / np.exp(best.x[0]) - 1) < 1e-4
    if robot_noise != (0.0, 0.0):  # the components present are determined: the same σ
        for i, present in ((1, robot_noise[0] > 0), (2, robot_noise[1] > 0)):
            if present:
                assert abs(z_new[i] - best.x[i]) < 1e-3
    else:
        assert c["lr"] < 10.0
