"""calib.check.check_drift: the χ² statistic against a direct dense computation (finite-difference
Jacobians, the full pixel covariance), the false-alarm rate on a seeded run, a 5 mm bump caught
and named, and the command's exit codes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from badinput import EXIT_OK, run_calib
from scipy.stats import chi2 as chi2_dist

from calib.check import calibration_from_dict, check_drift
from calib.check.drift import increment
from calib.handeye import calibrate_hand_eye
from calib.transforms import apply_transform, invert_transform
from calib_synth.cell import CELL_CAMERA, make_cell

EXIT_DRIFT = 5


def calibrated_cell(seed, n_cal=12, n_new=5, robot_noise=(0.0, 0.0), eye_in_hand=True):
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, n_cal + n_new, eye_in_hand=eye_in_hand, robot_noise=robot_noise)
    views = cell.views(0.3, rng)
    res = calibrate_hand_eye(cell.world_from_flange[:n_cal], views[:n_cal], CELL_CAMERA, fix_focal=True,
                             eye_to_hand=not eye_in_hand, validation=False)
    cal = calibration_from_dict(json.loads(json.dumps(res.to_dict())), CELL_CAMERA)
    return cell, cal, cell.world_from_flange[n_cal:], views[n_cal:]


def _pixels(cal, B, p, theta, b):
    X, Y = increment(cal.X, theta[:6]), increment(cal.Y, theta[6:])
    Bk = increment(B, b)
    A = invert_transform(Bk) if cal.eye_in_hand else Bk
    return CELL_CAMERA.project(apply_transform(invert_transform(X) @ A @ Y, p)).ravel()


def _fd(f, n, h=1e-6):
    return np.column_stack([(f(h * e) - f(-h * e)) / (2 * h) for e in np.eye(n)])


def direct_chi2(cal, poses, views):
    """The score test built densely: FD Jacobians, V_k = σ² I + G D Gᵀ, Cov g = A + A Σ_cal A."""
    d = np.r_[np.full(3, np.radians(cal.robot_sigma[0])), np.full(3, cal.robot_sigma[1])] ** 2
    g, A = np.zeros(12), np.zeros((12, 12))
    for B, (p, uv) in zip(poses, views):
        r = _pixels(cal, B, p, np.zeros(12), np.zeros(6)) - uv.ravel()
        J = _fd(lambda t, B=B, p=p: _pixels(cal, B, p, t, np.zeros(6)), 12)
        G = _fd(lambda b, B=B, p=p: _pixels(cal, B, p, np.zeros(12), b), 6)
        Vi = np.linalg.inv(cal.pixel_sigma_px**2 * np.eye(len(r)) + (G * d) @ G.T)
        g += J.T @ Vi @ r
        A += J.T @ Vi @ J
    cov = A + A @ cal.covariance[:12, :12] @ A
    return float(g @ np.linalg.solve(cov, g))


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_chi2_matches_a_direct_dense_computation(eye_in_hand):
    cell, cal, poses, views = calibrated_cell(11, eye_in_hand=eye_in_hand)
    cal = dataclasses.replace(cal, robot_sigma=(0.01, 0.1))  # exercise the robot-pose noise term
    X = cal.X.copy()
    X[:3, 3] += [0.05, 0.0, 0.0]  # a small change, so that the statistic is not near zero
    moved = dataclasses.replace(cell, X=X)
    views = [moved.pixels(k, 0.3, np.random.default_rng(k)) for k in range(12, 17)]
    got = check_drift(cal, poses, views)
    want = direct_chi2(cal, poses, views)
    assert got.dof == 12
    assert got.chi2 == pytest.approx(want, rel=1e-5)
    assert got.p_value == pytest.approx(chi2_dist.sf(want, 12), rel=1e-4, abs=1e-12)


def test_false_alarm_rate_on_a_seeded_run():
    """30 calibrated cells x 5 new sets of 3 stations: the statistic is χ²(12) (mean 12, sd of the
    mean about 0.4) and a 90% test alarms about 10% of the time. Fixed seeds: not flaky."""
    stats = []
    for seed in range(30):
        cell, cal, _, _ = calibrated_cell(100 + seed, n_new=0)
        rng = np.random.default_rng(1000 + seed)
        new = make_cell(np.random.default_rng(100 + seed), 12 + 15, eye_in_hand=True)  # same cell, more stations
        assert np.allclose(new.X, cell.X)
        for j in range(5):
            ks = range(12 + 3 * j, 15 + 3 * j)
            stats.append(check_drift(cal, [new.world_from_flange[k] for k in ks],
                                     [new.pixels(k, 0.3, rng) for k in ks]).chi2)
    stats = np.array(stats)
    assert 10.0 < stats.mean() < 14.0
    assert 0.03 < np.mean(stats > chi2_dist.ppf(0.90, 12)) < 0.2
    assert np.mean(stats > chi2_dist.ppf(0.99, 12)) < 0.05


def test_false_alarm_rate_with_robot_noise_on_a_seeded_run():
    """40 cells calibrated on 20 stations with 0.02 deg / 0.2 mm robot-pose noise x 5 new sets of 3
    stations: the p values of untouched cells are uniform (mean 1/2, 10% below 0.1; the bands are
    about 4 binomial σ wide, the 5 sets of a cell sharing its calibration) and the 99% test alarms
    about 1% of the time (at most 6 of 200). Fixed seeds: not flaky."""
    p = []
    for seed in range(40):
        _, cal, poses, views = calibrated_cell(300 + seed, n_cal=20, n_new=15, robot_noise=(0.02, 0.2))
        for j in range(5):
            p.append(check_drift(cal, poses[3 * j:3 * j + 3], views[3 * j:3 * j + 3]).p_value)
    p = np.array(p)
    assert 0.42 < p.mean() < 0.58
    assert 0.04 < np.mean(p < 0.1) < 0.18
    assert np.sum(p < 0.01) <= 6


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_a_5_mm_bump_is_caught_and_named(eye_in_hand):
    cell, cal, poses, _ = calibrated_cell(21, eye_in_hand=eye_in_hand)
    X = cell.X.copy()
    X[:3, 3] += [3.0, -4.0, 0.0]
    bumped = dataclasses.replace(cell, X=X)
    views = [bumped.pixels(k, 0.3, np.random.default_rng(k)) for k in range(12, 17)]
    r = check_drift(cal, poses, views, work_point=cell.X[:3, 3])
    assert r.verdict == "drift" and r.moved == "camera"
    x_name = cal.names[0]
    assert r.parts[x_name]["shift_mm"] == pytest.approx(5.0, abs=0.3)
    assert np.allclose(r.parts[x_name]["position_mm"], [3.0, -4.0, 0.0], atol=0.3)
    assert r.work_point_mm == pytest.approx(5.0, abs=0.3)  # the camera centre moved with it
    d = r.to_dict()
    assert set(d) >= {"verdict", "chi2", "dof", "p_value", "confidence", "rotation_deg", "position_mm",
                      "work_point_mm", "per_station"}


def test_a_moved_mask_is_named():
    cell, cal, poses, _ = calibrated_cell(22)
    Y = cell.Y.copy()
    Y[:3, 3] += [0.0, 0.0, 2.0]
    moved = dataclasses.replace(cell, Y=Y)
    views = [moved.pixels(k, 0.3, np.random.default_rng(k)) for k in range(12, 17)]
    r = check_drift(cal, poses, views)
    assert r.verdict == "drift" and r.moved == "mask"
    assert r.parts["world_from_mask"]["shift_mm"] == pytest.approx(2.0, abs=0.3)


def test_exit_codes(cell_files, tmp_path):
    f = cell_files
    cal_json = tmp_path / "he.json"
    proc = run_calib("handeye", "--camera", f["camera"], "--robot", f["poses"], "--points", *f["cal"],
                     "--json", cal_json, cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    common = ["check", "--calibration", cal_json, "--camera", f["camera"], "--robot", f["poses"]]
    ok = run_calib(*common, "--points", *f["new"], "--json", tmp_path / "ok.json", cwd=tmp_path)
    assert ok.returncode == EXIT_OK, ok.stderr
    assert json.loads((tmp_path / "ok.json").read_text())["check"]["verdict"] == "pass"
    drift = run_calib(*common, "--points", *f["bumped"], "--work-point", "0,0,200", "--json", tmp_path / "d.json",
                      cwd=tmp_path)
    assert drift.returncode == EXIT_DRIFT, drift.stderr
    assert "what moved: the camera on the flange" in drift.stdout
    d = json.loads((tmp_path / "d.json").read_text())
    assert d["check"]["verdict"] == "drift" and d["check"]["position_mm"] > 4.0
    assert d["check"]["work_point_mm"] == pytest.approx(5.0, abs=0.5)
    assert d["work_point"]["frame"] == "flange"
