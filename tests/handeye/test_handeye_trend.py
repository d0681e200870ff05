"""The trend test of the robot-pose corrections (calib.handeye.uncertainty.correction_trend) and its
place in robot_model="auto"'s structure check (calib.handeye.refine.structured)."""

from __future__ import annotations

import numpy as np

from calib.handeye.refine import structured
from calib.handeye.uncertainty import correction_structure, correction_trend
from calib.transforms import make_transform, matrix_from_rvec

SIGMA = np.r_[np.full(3, 1e-4), np.full(3, 0.1)]  # rad, mm: the corrections' σ per axis


def _poses(rng, K):
    return [make_transform(matrix_from_rvec(rng.normal(0, 0.5, 3)), rng.uniform(-400, 400, 3)) for _ in range(K)]


def test_trend_share_is_the_r2_on_the_positions():
    """Corrections exactly linear in the flange position: R² 1 and the permutation floor; a
    correction per station orthogonal to the positions: R² 0. The statistic does not depend
    on the σ it is scaled by when all axes scale alike, nor on the position's origin."""
    rng = np.random.default_rng(1)
    B = _poses(rng, 20)
    p = np.array([b[:3, 3] for b in B])
    M = rng.normal(size=(3, 6))
    z = (p - p.mean(axis=0)) @ M / 400.0 + 2.0
    out = correction_trend(z * SIGMA, B, np.degrees(1e-4), 0.1)
    assert abs(out["trend_share"] - 1.0) < 1e-12
    assert out["p_value"] == 1e-3
    # residuals of a regression on the positions: nothing left to explain
    r = rng.normal(size=(20, 6))
    X = np.c_[np.ones(20), p]
    r -= X @ np.linalg.lstsq(X, r, rcond=None)[0]
    assert correction_trend(r * SIGMA, B, np.degrees(1e-4), 0.1)["trend_share"] < 1e-20
    moved = [make_transform(b[:3, :3], b[:3, 3] + 1000.0) for b in B]
    a = correction_trend(r * SIGMA + 0.01 * z * SIGMA, B, np.degrees(1e-4), 0.1)
    b = correction_trend(3.0 * (r * SIGMA + 0.01 * z * SIGMA), moved, np.degrees(3e-4), 0.3)
    assert abs(a["trend_share"] - b["trend_share"]) < 1e-12 and a["p_value"] == b["p_value"]


def test_trend_independent_uniform_and_linear_found():
    """Independent corrections: p about uniform (mean share 3/(K − 1) = 0.125 at K = 25);
    corrections with a linear trend in the position under unit noise: found at 1% nearly always,
    where the nearest-neighbour comparison finds the same trend less often."""
    rng = np.random.default_rng(0)
    p_ind, share, p_lin, p_near = [], [], [], []
    for _ in range(60):
        B = _poses(rng, 25)
        z = rng.normal(size=(25, 6))
        t = correction_trend(z * SIGMA, B, np.degrees(1e-4), 0.1)
        p_ind.append(t["p_value"])
        share.append(t["trend_share"])
        p = np.array([b[:3, 3] for b in B])
        lin = z + p @ rng.normal(size=(3, 6)) / 400.0
        p_lin.append(correction_trend(lin * SIGMA, B, np.degrees(1e-4), 0.1)["p_value"])
        p_near.append(correction_structure(lin * SIGMA, B, np.degrees(1e-4), 0.1)["p_value"])
    p_ind, p_lin, p_near = map(np.array, (p_ind, p_lin, p_near))
    assert 0.35 < np.median(p_ind) < 0.65 and np.mean(p_ind < 0.1) <= 0.2
    assert abs(np.mean(share) - 3.0 / 24.0) < 0.02
    assert np.mean(p_lin < 0.01) >= 0.9
    assert np.mean(p_lin < 0.01) > np.mean(p_near < 0.01)


def test_structured_by_either_test():
    """The MAP is set aside when either the nearby-station comparison (with its minimum excess) or
    the trend test falls below the structure level; checks without a trend test (older results)
    count on the first alone."""
    base = {"structure_p": 0.6, "structure_level": 0.24, "structure_excess": 0.0, "trend_p": 0.5}
    assert not structured(base)
    assert structured({**base, "trend_p": 0.2})
    assert structured({**base, "structure_p": 0.01, "structure_excess": 0.1})
    assert not structured({**base, "structure_p": 0.01, "structure_excess": 0.01})
    assert not structured({k: v for k, v in base.items() if k != "trend_p"})


def test_a_kinematic_cell_without_neighbour_likeness_found_by_its_trend():
    """The handeye-auto study's kinematic cell (seed 3, 12 stations, eye-in-hand; the IRB4600 arm
    with joint offsets 0.03°, link lengths 0.3 mm): its MAP corrections show no likeness between
    nearby stations (structure p 0.39 at a level of 0.25), and the rule without the trend test
    kept the MAP; 62% of the corrections' spread is a linear function of the flange position
    (p at the floor), so the robot-exact estimate with the station-cluster σ is kept."""
    from calib.handeye import calibrate_hand_eye
    from calib_synth.studies.handeye_auto import auto_cell

    cell, views = auto_cell(3, 12, "eye-in-hand", "kinematic")
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True)
    checks = r.validation["auto_checks"]
    assert checks["structure_level"] == 0.25
    assert checks["structure_p"] > 0.3 and checks["disagreement"] <= 3.0
    assert checks["trend_p"] <= 0.002 and 0.55 < checks["trend_share"] < 0.7
    assert r.robot_model == "exact+robot"
