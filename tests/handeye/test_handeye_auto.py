"""robot_model="auto": the MAP of the estimated robot-error model on independent robot errors, the
robot-exact estimate with the station-cluster σ on systematic (kinematic) ones; the permutation
test of the corrections' structure; a Monte Carlo check of the σ that auto reports."""

from __future__ import annotations

import numpy as np
import pytest

from calib.handeye import calibrate_hand_eye
from calib.handeye.uncertainty import correction_structure, pose_distances
from calib.handeye.validation import loo_comparison
from calib.transforms import make_transform, matrix_from_rvec, rotation_angle_deg, rvec_from_matrix
from calib_synth.cell import KinematicErrors, make_cell


def _poses(rng, K):
    return [make_transform(matrix_from_rvec(rng.normal(0, 0.5, 3)), rng.uniform(-400, 400, 3)) for _ in range(K)]


def test_pose_distances_scale_free():
    rng = np.random.default_rng(3)
    B = _poses(rng, 10)
    D = pose_distances(B)
    moved = [make_transform(b[:3, :3], 10.0 * b[:3, 3]) for b in B]  # mm -> a tenth of the unit
    np.testing.assert_allclose(pose_distances(moved), D, atol=1e-9)
    assert np.allclose(np.diag(D), 0.0) and np.allclose(D, D.T)
    # the median position and the median angle each count one unit
    off = ~np.eye(10, dtype=bool)
    p = np.array([b[:3, 3] for b in B])
    dp = np.linalg.norm(p[:, None] - p[None], axis=2)
    assert np.all(D[off] >= dp[off] / np.median(dp[off]) - 1e-12)


def test_structure_independent_and_smooth():
    """Independent corrections: p uniform, so over 40 draws about 10% below 0.1; corrections that
    are a smooth function of the pose: p at its floor 1/1000 every time."""
    rng = np.random.default_rng(0)
    p_ind, p_smooth = [], []
    for _ in range(40):
        B = _poses(rng, 25)
        z = rng.normal(size=(25, 6)) * np.r_[np.full(3, 1e-4), np.full(3, 0.1)]
        p_ind.append(correction_structure(z, B, np.degrees(1e-4), 0.1)["p_value"])
        M = rng.normal(size=(6, 3))
        smooth = np.array([M @ b[:3, 3] / 400 + M @ rvec_from_matrix(b[:3, :3]) for b in B])
        noisy = smooth + 0.3 * rng.normal(size=smooth.shape)
        p_smooth.append(correction_structure(noisy * np.r_[np.full(3, 1e-4), np.full(3, 0.1)], B,
                                             np.degrees(1e-4), 0.1)["p_value"])
    p_ind, p_smooth = np.array(p_ind), np.array(p_smooth)
    assert 0.0 <= np.mean(p_ind < 0.1) <= 0.25
    assert 0.3 < np.median(p_ind) < 0.7
    assert np.mean(p_smooth <= 0.01) >= 0.9
    assert correction_structure(z, B, np.degrees(1e-4), 0.1) == correction_structure(z, B, np.degrees(1e-4), 0.1)


def _independent(seed, K, eye_in_hand):
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=(0.04, 0.7))
    return cell, cell.world_from_flange, cell.views(0.3, rng)


def _kinematic_eye_in_hand(seed, K):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        try:
            cell = make_cell(rng, K, kinematic_errors=KinematicErrors(0.03, 0.3, encoder_deg=0.002))
            break
        except ValueError:  # a station out of the arm's reach: draw again
            continue
    return cell, cell.world_from_flange, cell.views(0.3, rng)


def _smooth_eye_to_hand(seed, K):
    """Eye-to-hand stations whose reported flange poses are off by a smooth function of the pose
    (as a robot's kinematic errors are): about 0.04 deg and 0.7 mm per axis, no independent part."""
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, K, eye_in_hand=False)
    c = np.mean([B[:3, 3] for B in cell.world_from_flange_true], axis=0)
    Mr, Mt = rng.normal(0, 0.04 / 300, (3, 3)), rng.normal(0, 0.7 / 300, (3, 3))
    reported = []
    for B in cell.world_from_flange_true:
        d = B[:3, 3] - c
        w = np.radians(Mr @ d + 0.3 * Mr @ np.sin(d / 150.0) * 300 / 150)
        reported.append(make_transform(matrix_from_rvec(w) @ B[:3, :3], B[:3, 3] + Mt @ d + 0.002 * d @ d / 300))
    cell.world_from_flange[:] = reported
    return cell, reported, cell.views(0.3, rng)


@pytest.mark.parametrize("K", [12, 25])
@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_auto_keeps_the_map_on_independent_robot_errors(K, eye_in_hand):
    cell, B, views = _independent(1, K, eye_in_hand)
    auto = calibrate_hand_eye(B, views, cell.camera, fix_focal=True, eye_to_hand=not eye_in_hand)
    assert auto.robot_model == "estimated"
    m = calibrate_hand_eye(B, views, cell.camera, fix_focal=True, eye_to_hand=not eye_in_hand,
                           robot_model="estimated")
    np.testing.assert_allclose(auto.hand_eye, m.hand_eye, atol=1e-9)
    checks = auto.validation["auto_checks"]
    assert checks["structure_p"] >= checks["structure_level"] and checks["disagreement"] <= 3.0
    assert checks["loo_z"] <= 2.0 and checks["guard_ratio"] <= 1.25


@pytest.mark.parametrize("K", [12, 25])
def test_auto_keeps_robot_exact_on_kinematic_errors(K):
    cell, B, views = _kinematic_eye_in_hand(2, K)
    auto = calibrate_hand_eye(B, views, cell.camera, fix_focal=True)
    assert auto.robot_model == "exact+robot"
    checks = auto.validation["auto_checks"]
    assert checks["structure_p"] < checks["structure_level"] or checks["disagreement"] > 3.0
    exact = calibrate_hand_eye(B, views, cell.camera, fix_focal=True, robot_model="exact")
    np.testing.assert_allclose(auto.hand_eye, exact.hand_eye, atol=1e-9)


@pytest.mark.parametrize("K", [12, 25])
def test_auto_keeps_robot_exact_on_smooth_errors_eye_to_hand(K):
    cell, B, views = _smooth_eye_to_hand(4, K)
    auto = calibrate_hand_eye(B, views, cell.camera, fix_focal=True, eye_to_hand=True)
    assert auto.robot_model == "exact+robot"


def test_monte_carlo_sigma_of_auto_on_independent_errors():
    """Over 16 independent-error cells of 16 stations (auto picks the MAP on most), the error of
    flange_from_camera per axis over its reported σ has an rms (over the cells) within 0.6-1.6:
    the σ of whichever model auto picked holds."""
    z, used = [], []
    for seed in range(16):
        cell, B, views = _independent(100 + seed, 16, True)
        r = calibrate_hand_eye(B, views, cell.camera, fix_focal=True)
        used.append(r.robot_model)
        X, X_true = r.hand_eye, cell.X
        err = np.r_[np.degrees(rvec_from_matrix(X[:3, :3] @ X_true[:3, :3].T)), X[:3, 3] - X_true[:3, 3]]
        u = r.uncertainty["flange_from_camera"]
        z.append(err / np.r_[u["rotation_deg"], u["position_mm"]])
    z_rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert used.count("estimated") >= 10, used
    assert np.all(z_rms > 0.6) and np.all(z_rms < 1.6), z_rms


def _speed_cell(K, eye_in_hand):
    """The cells of ``python -m calib_synth.study handeye-speed`` (seed 0) with independent robot errors
    of 0.02 deg and 0.2 mm per axis and 0.3 px."""
    rng = np.random.default_rng([0, K, 0 if eye_in_hand else 1])
    cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=(0.02, 0.2))
    return cell, cell.views(0.3, rng)


def _error(T, T_true):
    return rotation_angle_deg(T[:3, :3], T_true[:3, :3]), float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))


@pytest.mark.parametrize("K, eye_in_hand", [(25, True), (12, False)])
def test_auto_keeps_the_map_when_it_predicts_about_as_well(K, eye_in_hand):
    """Independent robot errors where the MAP's held-out px rms is a hair above the robot-exact fit's
    (1.60 against 1.58 px, 1.09 against 1.07: each left-out station carries its own robot error,
    which neither predicts): not significantly worse (paired z 0.3-0.4) with corrections that look
    unstructured (structure p 0.71, 0.97), so the MAP is kept, and it is several times more exact
    than the robot-exact estimate against the truth."""
    cell, views = _speed_cell(K, eye_in_hand)
    kw = {"fix_focal": True, "eye_to_hand": not eye_in_hand}
    auto = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, **kw)
    exact = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, robot_model="exact", **kw)
    checks = auto.validation["auto_checks"]
    assert checks["loo_rms_px"] > checks["loo_exact_rms_px"]
    assert 0.0 < checks["loo_z"] < 1.0 and checks["structure_p"] >= 0.5
    assert auto.robot_model == "estimated"
    e_auto, e_exact = _error(auto.hand_eye, cell.X), _error(exact.hand_eye, cell.X)
    assert e_auto[0] < e_exact[0] / 2.5 and e_auto[1] < e_exact[1] / 3, (e_auto, e_exact)
    assert not any("held-out check" in w for w in auto.warnings)


def test_loo_comparison_is_the_paired_z():
    rng = np.random.default_rng(7)
    sq_a, sq_b = rng.uniform(1, 3, 20), rng.uniform(1, 3, 20)
    rows = [{"rows": [{"station": k, "sq_px": float(v), "n_points": 10} for k, v in enumerate(sq)]}
            for sq in (sq_a, sq_b)]
    rows[1]["rows"].append({"station": 20, "sq_px": 100.0, "n_points": 10})  # left out by one run only: not paired
    out = loo_comparison(*rows)
    d = sq_a - sq_b
    assert out["loo_z"] == pytest.approx(d.mean() / (d.std(ddof=1) / np.sqrt(20)), rel=1e-12)
    assert out["loo_rms_px"] == pytest.approx(np.sqrt(sq_a.sum() / 200), rel=1e-12)
    assert out["loo_exact_rms_px"] == pytest.approx(np.sqrt(sq_b.sum() / 200), rel=1e-12)
    same = loo_comparison(rows[0], rows[0])
    assert same["loo_z"] == 0.0 and same["loo_rms_px"] == same["loo_exact_rms_px"]


def test_the_guard_warns_when_the_kept_estimate_predicts_far_worse(monkeypatch):
    """The guard's plumbing: with its ratio lowered below what the kept estimate shows, the warning
    names the kept and the other estimate and the checks (at its real level it is silent here)."""
    import calib.handeye.solver as solver

    cell, B, views = _kinematic_eye_in_hand(2, 12)
    auto = calibrate_hand_eye(B, views, cell.camera, fix_focal=True)
    ratio = auto.validation["auto_checks"]["guard_ratio"]
    assert auto.robot_model == "exact+robot" and 0.5 < ratio < 1.25
    assert not any("held-out check" in w for w in auto.warnings)
    monkeypatch.setattr(solver, "AUTO_GUARD_RATIO", ratio / 2)
    again = calibrate_hand_eye(B, views, cell.camera, fix_focal=True)
    hit = [w for w in again.warnings if "held-out check" in w]
    assert len(hit) == 1 and "the robot-exact estimate predicts" in hit[0] and f"{ratio:.3g}x" in hit[0]


def test_auto_keeps_the_map_at_300_stations_despite_a_faint_structure():
    """300 eye-to-hand stations with independent robot errors (0.02 deg, 0.2 mm): the permutation
    test finds the corrections' faint likeness at nearby poses significant (p 0.008 < 0.05), but
    it is below what a robot's kinematic errors show (excess correlation 0.048 < 0.05), so the
    MAP is kept (it also predicts left-out stations better, z −1.5), more exact than the
    robot-exact estimate."""
    rng = np.random.default_rng([18, 300, 24, False, False])
    cell = make_cell(rng, 300, eye_in_hand=False, robot_noise=(0.02, 0.2))
    views = cell.views(0.3, rng)
    auto = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, eye_to_hand=True)
    checks = auto.validation["auto_checks"]
    assert checks["structure_p"] < checks["structure_level"] == 0.05
    assert 0.0 < checks["structure_excess"] < 0.05 and checks["loo_z"] < 0.0
    assert auto.robot_model == "estimated"
    exact = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, eye_to_hand=True,
                               robot_model="exact")
    e_auto, e_exact = _error(auto.hand_eye, cell.X), _error(exact.hand_eye, cell.X)
    assert e_auto[0] < e_exact[0] and e_auto[0] < 0.02 / 1.5, (e_auto, e_exact)


def test_a_held_out_tie_without_the_structure_p_keeps_robot_exact():
    """A kinematic arm (the handeye-sigma study's, seed 1, its eighth trial, 12 stations) whose
    structure the test misses (p 0.44) and whose MAP agrees with the robot-exact estimate
    (disagreement 2.7): the MAP predicts left-out stations a hair worse (z 0.11), and without the
    structure p's support (≥ 0.5) that tie keeps the robot-exact estimate."""
    rng = np.random.default_rng(1)
    for _ in range(8):
        for _ in range(100):
            try:
                cell = make_cell(rng, 18, kinematic_errors=KinematicErrors(0.03, 0.3, encoder_deg=0.002))
                break
            except ValueError:
                continue
        views = cell.views(0.3, rng)
    auto = calibrate_hand_eye(cell.world_from_flange[:12], views[:12], cell.camera, fix_focal=True)
    checks = auto.validation["auto_checks"]
    assert 0.0 < checks["loo_z"] < 2.0 and 0.3 < checks["structure_p"] < 0.5 and checks["disagreement"] < 3.0
    assert auto.robot_model == "exact+robot"
