"""The robot-pose error model (REML) against the robot's true pose errors, large ones included; the
linearisation at a MAP's corrections; the MAP and its error model at their fixed point; and the
robot-plausibility warning at a large and at an ordinary robot error."""

from __future__ import annotations

import numpy as np
import pytest

from calib.handeye import ROBOT_SIGMA_WARN, CameraSensor, calibrate_hand_eye, estimate_error_model
from calib.handeye.model import JointProblem, Station
from calib.handeye.refine import MAP_SIGMA_TOL, Refinement, RefineOptions
from calib.transforms import invert_transform, rotation_angle_deg
from calib_synth.cell import make_cell

WARNING = "the robot's reported poses are off"


def noisy_cell(seed, K, robot_noise, eye_in_hand=True):
    """A cell, its views (0.2 px) and the rms per axis of its reported poses' true errors (deg, mm)."""
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=robot_noise)
    views = cell.views(0.2, rng)
    rot, pos = [], []
    for B, T in zip(cell.world_from_flange, cell.world_from_flange_true):
        rot.append(rotation_angle_deg(B[:3, :3], T[:3, :3]))
        pos.append(B[:3, 3] - T[:3, 3])
    truth = np.sqrt(np.mean(np.square(rot)) / 3), np.sqrt(np.mean(np.square(pos)))
    return cell, views, truth


def joint_problem(cell, views, result):
    """The joint problem (f fixed) of a cell, started at a result's solution."""
    eih = cell.eye_in_hand
    stations = [Station(f"#{k}", p, uv, B, invert_transform(B) if eih else B, eih)
                for k, ((p, uv), B) in enumerate(zip(views, cell.world_from_flange))]
    Y = result.world_from_mask if eih else result.flange_from_mask
    return JointProblem(stations, CameraSensor(result.camera), result.hand_eye, Y, False, ())


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_a_large_robot_error_is_estimated_at_its_size(eye_in_hand):
    """0.5 deg and 5 mm per axis, independent per station (estimated at 0.15 and 0.3 of that, on
    eye-in-hand, while the robot-to-pixel ratio was bounded at the pixel-only model's σ_p): the first
    estimate (robot_model="exact", linearised at the robot-exact fit), the MAP's own (its fixed point)
    and the default's are within 0.85-1.15 of the true errors' rms per axis, and the pixel σ within
    10% of the 0.2 px of the simulation."""
    cell, views, truth = noisy_cell(21, 25, (0.5, 5.0), eye_in_hand)
    for model in ("exact", "estimated", "auto"):
        r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                               eye_to_hand=not eye_in_hand, robot_model=model)
        s = r.validation["robot_sigma"]
        assert 0.85 < s["rotation_deg"] / truth[0] < 1.15, (model, s, truth)
        assert 0.85 < s["position_mm"] / truth[1] < 1.15, (model, s, truth)
        assert r.validation["pixel_sigma_px"] == pytest.approx(0.2, rel=0.1 if model != "exact" else 0.15)
        assert r.validation["at_bound"] == {"rotation_deg": None, "position_mm": None, "pixel_sigma_px": None}


def test_the_linearisation_at_corrections_is_first_order_about_them():
    """The working residual r(b) − G(b) b of linearise(corrections=b) is the residual at the
    reported poses to first order: its difference from linearise()'s shrinks as |b|² (a quarter
    at half the corrections), is under 2% of the corrections' first-order effect G b at 0.5 deg and
    5 mm per axis, and is linearise()'s exactly at b = 0."""
    cell, views, _ = noisy_cell(22, 8, (0.05, 0.5))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, robot_model="exact",
                           validation=False)
    problem = joint_problem(cell, views, r)
    lin0 = problem.linearise()
    r0 = np.concatenate(lin0["r"])
    assert np.array_equal(np.concatenate(problem.linearise(np.zeros((8, 6)))["r"]), r0)
    b = np.random.default_rng(3).normal(size=(8, 6)) * np.r_[np.full(3, np.radians(0.5)), np.full(3, 5.0)]
    d = [np.abs(np.concatenate(problem.linearise(t * b)["r"]) - r0).max() for t in (1.0, 0.5, 0.25)]
    assert 3.6 < d[0] / d[1] < 4.4 and 3.8 < d[1] / d[2] < 4.2
    shift = np.abs(np.concatenate([G @ bk for G, bk in zip(lin0["G"], b)])).max()  # the first-order part
    assert d[0] < 0.02 * shift


def test_the_map_and_its_error_model_are_at_their_fixed_point():
    """Refinement.map_fit: the error model re-estimated at the MAP's solution and corrections is the
    one the MAP was weighted with, within MAP_SIGMA_TOL, from a first estimate far off (the MAP
    starts from the first estimate at a fifth of its size)."""
    cell, views, _ = noisy_cell(23, 25, (0.5, 5.0))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, robot_model="exact",
                           validation=False)
    ref = Refinement.start(joint_problem(cell, views, r), RefineOptions(robot_model="estimated", validation=False))
    far = {**ref.components, "rotation_deg": ref.components["rotation_deg"] / 5,
           "position_mm": ref.components["position_mm"] / 5}
    fit, c = ref.map_fit(far)
    again = estimate_error_model(ref.problem.restart(fit).linearise(fit.robot))
    for k in ("pixel_sigma_px", "rotation_deg", "position_mm"):
        assert abs(np.log(again[k] / c[k])) < 1.5 * MAP_SIGMA_TOL, k
        assert abs(np.log(c[k] / ref.components[k])) < 0.1, k


@pytest.mark.parametrize("robot_noise, warns", [((0.5, 5.0), True), ((0.02, 0.2), False)])
def test_the_plausibility_warning_at_a_large_and_an_ordinary_robot_error(robot_noise, warns):
    """0.5 deg / 5 mm per axis is flagged, its estimate in the message at its size; 0.02 deg / 0.2 mm
    (an ordinary arm, under ROBOT_SIGMA_WARN) is not, though the robot errors are found."""
    cell, views, truth = noisy_cell(24, 25, robot_noise)
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True)
    s = r.validation["robot_sigma"]
    assert r.validation["robot_lr"] > 10.0
    flagged = [w for w in r.warnings if WARNING in w]
    assert bool(flagged) == warns
    assert (s["rotation_deg"] > ROBOT_SIGMA_WARN[0]) == warns and (s["position_mm"] > ROBOT_SIGMA_WARN[1]) == warns
    assert 0.8 < s["rotation_deg"] / truth[0] < 1.25 and 0.8 < s["position_mm"] / truth[1] < 1.25
    if warns:
        assert f"an estimated σ of {s['rotation_deg']:.3g} deg and {s['position_mm']:.3g} mm per axis" in flagged[0]
