"""The left-out solutions of the hand-eye validation against exact refits, the single-view pose
noise of the headline against Monte Carlo, and how the result reads: bounds shown as bounds,
the plausibility warning for large robot errors, the API's words in Python and the CLI's on
the command line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from badinput import run_calib

import calib.handeye.validation as validation
from calib.extrinsics.solve import solve_extrinsics
from calib.handeye import ROBOT_SIGMA_WARN, calibrate_hand_eye
from calib.handeye.model import JointProblem, Station
from calib.handeye.refine import Refinement, RefineOptions
from calib.handeye.result import sigma_text
from calib.handeye.sensor import CameraSensor
from calib.transforms import apply_transform, invert_transform, rotation_angle_deg
from calib_synth.cell import make_cell

ROSI = Path(__file__).parents[1] / "data" / "images" / "rosi_10x10"


def _refinement(n, eye_in_hand, robot_noise, seed):
    """A simulated cell's joint problem (mask pose unknown, f fixed, started at the truth), refined
    robot-exact, with its error model (Refinement.start)."""
    rng = np.random.default_rng([seed, n])
    cell = make_cell(rng, n, eye_in_hand=eye_in_hand, robot_noise=robot_noise)
    stations = [Station(str(k), p, uv, B, invert_transform(B) if eye_in_hand else B, eye_in_hand)
                for k, ((p, uv), B) in enumerate(zip(cell.views(0.3, rng), cell.world_from_flange))]
    problem = JointProblem(stations, CameraSensor(cell.camera), cell.X, cell.Y, False, ())
    return Refinement.start(problem, RefineOptions())


def _misfit(approx, exact, full_X):
    """Largest difference of the left-out X (rotation deg and position mm, per axis) between two
    sets of solutions, over the spread (sd) of the exact ones about the full fit."""
    d = np.array([validation.transform_delta(approx[k].X, exact[k].X) for k in exact])
    spread = np.array([validation.transform_delta(exact[k].X, full_X) for k in exact]).std(axis=0)
    return float((np.abs(d).max(axis=0) / spread).max())


@pytest.mark.parametrize("n, eye_in_hand, robot_noise", [(12, False, (0.05, 0.5)), (25, True, (0.02, 0.2)),
                                                         (12, True, (0.0, 0.0))])
def test_two_step_refits_match_the_exact_refits(n, eye_in_hand, robot_noise):
    """Both kinds of left-out refit the validation makes, robot-exact and with the robot-pose
    errors integrated out (the MAP's): the two Gauss-Newton steps land within 1e-2 of the
    spread of the exact refits on every axis (measured: 1e-6 to 2e-3); the first step alone
    is off by up to a third of it at 12 stations, which is why the second is taken."""
    ref = _refinement(n, eye_in_hand, robot_noise, 4)
    c = ref.components
    at = ref.problem.restart(ref.exact)
    one_step = []
    for robot_sigma, px in ((None, 1.0), ((c["rotation_deg"], c["position_mm"]), c["pixel_sigma_px"])):
        exact = validation.exact_refits(at, robot_sigma, px, ref.folds)
        two = validation.two_step_refits(at, robot_sigma, px, ref.folds)
        one = validation.one_step_refits(at, robot_sigma, px, ref.folds)
        assert set(exact) == set(two) == set(ref.folds)
        assert _misfit(two, exact, ref.exact.X) < 1e-2
        one_step.append(_misfit(one, exact, ref.exact.X))
        # the held-out pixels through either: the same rms to 1e-4
        rows = {name: [validation.predicted_row(k, ref.problem.stations[k], sol[k], ref.observed[k])
                       for k in ref.folds] for name, sol in (("exact", exact), ("two", two))}
        assert validation.loo_rms({"rows": rows["two"]}) == pytest.approx(validation.loo_rms({"rows": rows["exact"]}),
                                                                        rel=1e-4)
    if n == 12 and max(robot_noise) > 0:
        assert max(one_step) > 0.05  # one step is not enough with few stations


def test_reported_validation_matches_exact_refits(monkeypatch):
    """calibrate_hand_eye's validation (two steps per fold at 20 stations) against the same with
    exact refits: held-out errors to 1e-4, jackknife σ to 1e-3."""
    rng = np.random.default_rng(11)
    cell = make_cell(rng, 20, robot_noise=(0.02, 0.2))
    views = cell.views(0.3, rng)
    fast = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True).validation
    monkeypatch.setattr(validation, "EXACT_LOO_REFITS", True)
    slow = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True).validation
    assert fast["loo"]["method"] == "two-step" and slow["loo"]["method"] == "refit"
    for key in ("rms_px", "translation_mm", "rotation_deg"):
        assert fast["loo"][key] == pytest.approx(slow["loo"][key], rel=1e-4)
    for name, jk in slow["jackknife"].items():
        for k in ("rotation_deg", "position_mm"):
            np.testing.assert_allclose(fast["jackknife"][name][k], jk[k], rtol=1e-3)


def test_single_view_noise_matches_monte_carlo():
    """The single-view pose noise of the headline (single_view_noise at the pixel σ) against the
    spread of 400 solved poses of one station with 0.3 px noise: within 12 % (the Monte Carlo
    carries about 3.5 % of sampling error in an rms)."""
    rng = np.random.default_rng(2)
    cell = make_cell(rng, 4)
    k, sigma = 1, 0.3
    true = cell.camera_from_mask(k)
    p, uv = cell.views(0.0)[k]
    station = type("S", (), {"p_mask": p, "uv": uv})
    mm2, rad2 = validation.single_view_noise(station, true, CameraSensor(cell.camera))
    c = p.mean(axis=0)
    d_mm, d_deg = [], []
    for _ in range(400):
        T = solve_extrinsics(p, uv + rng.normal(0, sigma, uv.shape), cell.camera, method="refined", fix_focal=True,
                             fix_sx=True).camera_from_world
        d_mm.append(np.linalg.norm(apply_transform(T, c) - apply_transform(true, c)))
        d_deg.append(rotation_angle_deg(T[:3, :3], true[:3, :3]))
    assert np.sqrt(np.mean(np.square(d_mm))) == pytest.approx(sigma * np.sqrt(mm2), rel=0.12)
    assert np.sqrt(np.mean(np.square(d_deg))) == pytest.approx(sigma * np.degrees(np.sqrt(rad2)), rel=0.12)


def test_bounds_are_shown_as_bounds():
    assert sigma_text(1e-5, "deg", "lower") == "< 1e-05 deg"
    assert sigma_text(5.0, "deg", "upper") == "> 5 deg"
    assert sigma_text(0.0213, "mm", None) == "0.0213 mm"
    # exact robot poses: the robot-pose rotation σ is estimated at its lower bound
    rng = np.random.default_rng(1)
    cell = make_cell(rng, 15)
    r = calibrate_hand_eye(cell.world_from_flange, cell.views(0.3, rng), cell.camera, fix_focal=True)
    v = r.validation
    assert v["at_bound"]["rotation_deg"] == "lower" and v["robot_sigma"]["rotation_deg"] == pytest.approx(1e-5)
    line = next(line for line in r.summary().splitlines() if line.startswith("noise, estimated"))
    assert v["at_bound"]["position_mm"] == "lower"
    assert "robot-pose σ per axis < 1e-05 deg, < 0.0001 mm" in line
    assert f"pixel σ {v['pixel_sigma_px']:.3g} px per axis (the detection noise" in line
    assert re.search(r"^fit: rms [0-9.]+ px over all \d+ points: this fit's residuals", r.summary(), re.M)
    head = v["sentence"]
    assert head.startswith("left-out stations are predicted with an rms of ")
    noise = v["loo"]["single_view_noise"]
    assert f"accounts for about {noise['translation_mm']:.2g} mm / {noise['rotation_deg']:.2g} deg" in head
    assert noise["pixel_sigma_px"] == v["pixel_sigma_px"]
    # the left-out pixels of exact robot poses are the pixel noise: √2 σ per point (rms length)
    assert v["loo"]["rms_px"] == pytest.approx(noise["pixel_noise_px"], rel=0.1)
    assert f"the pixel noise for {noise['pixel_noise_px']:.2g} px" in head


@pytest.mark.parametrize("robot_noise, warns", [((0.5, 5.0), True), ((0.0, 0.0), False)])
def test_implausible_robot_errors_warn(robot_noise, warns):
    """A simulated robot with 0.5 deg and 5 mm errors per axis is flagged, with its likely causes;
    a clean one is not; the limits are an option."""
    rng = np.random.default_rng(8)
    cell = make_cell(rng, 20, robot_noise=robot_noise)
    views = cell.views(0.3, rng)
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True)
    flagged = [w for w in r.warnings if "the robot's reported poses are off" in w]
    assert bool(flagged) == warns
    if warns:
        c = r.validation["robot_sigma"]
        assert c["rotation_deg"] > ROBOT_SIGMA_WARN[0] or c["position_mm"] > ROBOT_SIGMA_WARN[1]
        for cause in ("timing", "units", "robot's own calibration", "firmly mounted", "robot_sigma_warn"):
            assert cause in flagged[0]
        loose = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                                   robot_sigma_warn=(5.0, 50.0))
        assert not [w for w in loose.warnings if "the robot's reported poses are off" in w]


def test_warnings_speak_the_cli_s_words_on_the_command_line(tmp_path):
    """The ROS-Industrial 10x10 set read without --robot-units m: the units warning and the
    plausibility warning (its Kinect-on-a-robot poses, read in mm, are off by more than the
    estimate's bounds, shown as bounds) in the CLI's words, none of the API's; --robot-sigma-warn
    raises the limits."""
    common = ["handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot",
              ROSI / "poses.csv", "--fix-focal", *sorted(ROSI.glob("*.png")), "--json", tmp_path / "he.json"]
    proc = run_calib(*common, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "give --robot-units m" in proc.stderr and "the --robot-sigma-warn limits 0.1 deg, 1 mm" in proc.stderr
    assert re.search(r"off by an estimated σ of [0-9.]+ deg and > 100 mm per axis", proc.stderr)
    for api in ("units='", "load_robot_poses", "robot_sigma_warn", "robot_model=", "fix_focal=", "result."):
        assert api not in proc.stderr and api not in proc.stdout
    api_warnings = json.loads((tmp_path / "he.json").read_text())["warnings"]
    assert any("load them with units='m' (load_robot_poses)" in w for w in api_warnings)
    quiet = run_calib(*common, "--robot-sigma-warn", "5,100", cwd=tmp_path)
    assert quiet.returncode == 0 and "robot's reported poses are off" not in quiet.stderr
