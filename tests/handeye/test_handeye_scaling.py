"""The hand-eye steps that scale with the number of stations: the batched pair tests against
straightforward per-pair references, OpenCV's starts on a spread subset against the starts on
all stations, and the one-step leave-one-out against full refits."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib.handeye.starts as starts
import calib.handeye.validation as validation
from calib.handeye import calibrate_hand_eye
from calib.handeye.starts import (
    MIN_AXIS_ANGLE_DEG,
    MIN_MOTION_DEG,
    cartesian_groups,
    rotation_diversity,
    spread_stations,
)
from calib.transforms import make_transform, matrix_from_rvec
from calib_synth.cell import make_cell


def reference_groups(stations, tol_deg):
    """Station after station: the first group whose first station is within tol_deg, or a new one."""
    groups = []
    for k, s in enumerate(stations):
        for g in groups:
            R = s.B[:3, :3] @ stations[g[0]].B[:3, :3].T
            if np.degrees(Rotation.from_matrix(R).magnitude()) < tol_deg:
                g.append(k)
                break
        else:
            groups.append([k])
    return [g for g in groups if len(g) >= 2]


def reference_diversity(A_list):
    """Every pair i < j in a double loop."""
    axes, max_angle = [], 0.0
    for i in range(len(A_list)):
        for j in range(i + 1, len(A_list)):
            rv = Rotation.from_matrix(A_list[i][:3, :3].T @ A_list[j][:3, :3]).as_rotvec()
            a = np.degrees(np.linalg.norm(rv))
            max_angle = max(max_angle, a)
            if a > MIN_MOTION_DEG:
                axes.append(rv / np.linalg.norm(rv))
    if not axes:
        return 0, max_angle
    sv = np.linalg.svd(np.array(axes), compute_uv=False)
    return (2 if len(sv) > 1 and sv[1] / sv[0] > np.sin(np.radians(MIN_AXIS_ANGLE_DEG)) else 1), max_angle


def random_stations(rng, n, n_leaders, tol_deg):
    """Stations whose rotations are copies of a few leaders, turned by less or more than tol_deg."""
    leaders = Rotation.random(n_leaders, random_state=rng.integers(1 << 31)).as_matrix()
    out = []
    for _ in range(n):
        R = leaders[rng.integers(n_leaders)]
        kind = rng.integers(3)
        if kind == 1:  # inside the tolerance
            R = matrix_from_rvec(rng.normal(size=3) / np.sqrt(3) * np.radians(0.3 * tol_deg)) @ R
        elif kind == 2:  # just outside, or far
            R = matrix_from_rvec(rng.normal(size=3) * np.radians(rng.choice([2.0 * tol_deg, 40.0]))) @ R
        out.append(SimpleNamespace(B=make_transform(R, rng.normal(size=3) * 100)))
    return out


@pytest.mark.parametrize("seed", range(5))
def test_cartesian_groups_are_those_of_the_per_pair_reference(seed):
    rng = np.random.default_rng(seed)
    stations = random_stations(rng, 120, 8, 0.1)
    groups = cartesian_groups(stations, 0.1)
    assert groups == reference_groups(stations, 0.1)
    assert len(groups) >= 2
    assert cartesian_groups([], 0.1) == []


@pytest.mark.parametrize("seed", range(5))
def test_rotation_diversity_is_that_of_the_per_pair_reference(seed):
    rng = np.random.default_rng(seed)
    general = [make_transform(R, rng.normal(size=3)) for R in Rotation.random(60, random_state=seed).as_matrix()]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    one_axis = [make_transform(matrix_from_rvec(axis * np.radians(a)), rng.normal(size=3))
                for a in rng.uniform(-40, 40, 30)]
    still = [make_transform(matrix_from_rvec(rng.normal(size=3) * 1e-3), rng.normal(size=3)) for _ in range(20)]
    for A_list, n_axes in ((general, 2), (one_axis, 1), (still, 0)):
        got, ref = rotation_diversity(A_list), reference_diversity(A_list)
        assert got[0] == ref[0] == n_axes
        assert got[1] == pytest.approx(ref[1], abs=1e-12)
    assert rotation_diversity(general[:1]) == (0, 0.0)


def test_spread_stations_is_deterministic_and_farthest_first():
    rng = np.random.default_rng(1)
    A = [make_transform(R, np.zeros(3)) for R in Rotation.random(100, random_state=2).as_matrix()]
    chosen = spread_stations(A, 10)
    assert chosen == spread_stations(A, 10) and len(chosen) == 10 and chosen[0] == 0
    assert chosen == sorted(set(chosen))
    assert spread_stations(A[:7], 10) == list(range(7))
    # farthest point: the second station is the one farthest in rotation from station 0
    ang = [np.degrees(Rotation.from_matrix(A[0][:3, :3].T @ T[:3, :3]).magnitude()) for T in A]
    assert int(np.argmax(ang)) in chosen
    del rng


def test_starts_on_a_subset_reach_the_all_station_solution(monkeypatch):
    rng = np.random.default_rng(5)
    cell = make_cell(rng, 45)
    views = cell.views(0.0)
    sub = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, validation=False)
    monkeypatch.setattr(starts, "START_STATIONS", 10**6)
    every = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, validation=False)
    for a, b in ((sub.flange_from_camera, every.flange_from_camera), (sub.world_from_mask, every.world_from_mask),
                 (sub.flange_from_camera, cell.X), (sub.world_from_mask, cell.Y)):
        assert np.abs(a[:3, :3] - b[:3, :3]).max() < 1e-9
        assert np.abs(a[:3, 3] - b[:3, 3]).max() < 1e-9 * 1000  # mm, 1e-9 relative to a metre


@pytest.mark.parametrize("kwargs", [{"robot_model": "exact"}, {"robot_sigma": (0.002, 0.01)}])
def test_one_step_leave_one_out_matches_the_refits(monkeypatch, kwargs):
    rng = np.random.default_rng(3)
    cell = make_cell(rng, 56, robot_noise=(0.002, 0.01))
    views = cell.views(0.3, rng)
    fast = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, **kwargs).validation
    monkeypatch.setattr(validation, "EXACT_LOO_REFITS", True)
    monkeypatch.setattr(validation, "MAX_LOO_FOLDS", 10**6)
    slow = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, **kwargs).validation
    assert fast["loo"]["n_folds"] == slow["loo"]["n_folds"] == 56
    for key in ("rms_px", "translation_mm", "rotation_deg"):
        assert fast["loo"][key] == pytest.approx(slow["loo"][key], rel=1e-3)
    for name, jk in slow["jackknife"].items():
        for k in ("rotation_deg", "position_mm"):
            np.testing.assert_allclose(fast["jackknife"][name][k], jk[k], rtol=1e-2)
            assert fast["jackknife_ratio"][name][k] == pytest.approx(slow["jackknife_ratio"][name][k], rel=1e-2)


def test_chain_rms_in_one_projection_equals_the_per_station_residuals():
    """The start's ranking RMS (all stations in one projection) against each station's own
    reprojection, for a chain that is off the truth (asymmetric errors in X and Y)."""
    from calib.camera.points import reprojection_residuals, rms_px
    from calib.handeye.model import Station
    from calib.handeye.sensor import CameraSensor
    from calib.transforms import invert_transform

    rng = np.random.default_rng([5, 40])
    cell = make_cell(rng, 40)
    stations = [Station(str(k), p, uv, B, invert_transform(B), True)
                for k, ((p, uv), B) in enumerate(zip(cell.views(0.3, rng), cell.world_from_flange))]
    X = cell.X @ make_transform(matrix_from_rvec(np.radians([0.3, -0.2, 0.1])), np.array([1.5, -0.7, 2.0]))
    Y = cell.Y @ make_transform(matrix_from_rvec(np.radians([-0.1, 0.25, 0.05])), np.array([-2.0, 0.4, 1.1]))
    mask_from_camera = [invert_transform(invert_transform(X) @ s.A @ Y) for s in stations]
    reference = rms_px(np.concatenate([reprojection_residuals(cell.camera, T, s.p_mask, s.uv)
                                       for T, s in zip(mask_from_camera, stations)]))
    assert reference > 1.0  # the chain is off: the test compares real residuals
    assert starts.chain_rms_px(CameraSensor(cell.camera), X, Y, stations) == pytest.approx(reference, rel=1e-12)
