"""The lens-model check of calibrate_intrinsics (calib.intrinsics.crossval): two halves of the
views fitted alone, their projection difference against its predicted σ."""

import json

import numpy as np
import pytest
from intrinsics_scenes import views

from calib.intrinsics import calibrate_intrinsics
from calib.intrinsics.crossval import RATIO_LIMIT, cross_validate_fits
from calib.intrinsics.projection import camera_with, intrinsic_values
from calib.intrinsics.solver import check_points, cross_validate, refit_views
from calib_synth.studies.intrinsics_crossval import intrinsics_crossval, true_camera

SIZE = (1280, 960)


def test_noise_free_views_give_halves_that_agree_to_rounding():
    vs, _ = views("opencv", ["planar"] * 10, np.random.default_rng(0))
    r = calibrate_intrinsics(vs, image_size=SIZE, warp=False)
    c = r.cross_validation
    assert c.folds == 2 and c.groups[0] == [f"view {k}" for k in range(1, 11, 2)]
    assert np.nanmax(c.diff.magnitude_px) < 1e-9 and c.observed_rms_px < 1e-10
    assert not c.flagged and not any("lens model" in w for w in r.warnings)
    d = r.to_dict()["cross_validation"]
    assert set(d) >= {"ratio", "observed_rms_px", "predicted_rms_px", "seconds", "pairs", "flagged", "limit"}
    assert d["pairs"][0]["center"].keys() == {"observed_px", "predicted_px"}
    json.dumps(d)
    assert calibrate_intrinsics(vs, image_size=SIZE, validation=False, warp=False).cross_validation is None
    assert calibrate_intrinsics(vs, image_size=SIZE, validation=False, warp=False).to_dict()["cross_validation"] is None


def test_the_halves_are_the_calibrations_of_their_views_alone():
    rng = np.random.default_rng(3)
    vs, _ = views("opencv", ["planar"] * 8, rng)
    noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
    r = calibrate_intrinsics(noisy, image_size=SIZE, validation=False, warp=False)
    camera, cov = refit_views(r, [0, 2, 4, 6])
    alone = calibrate_intrinsics(noisy[0::2], image_size=SIZE, validation=False, warp=False, covariance="iid")
    names = r.names
    assert np.allclose(intrinsic_values(camera, "opencv", names), intrinsic_values(alone.camera, "opencv", names),
                       rtol=1e-7, atol=1e-9)
    assert np.allclose(cov, alone.covariance_blocks.intrinsics, rtol=1e-4)


def test_the_ratio_is_the_difference_over_its_predicted_sigma():
    """Monte Carlo: halves of noisy views of the true lens; the observed rms difference over the
    grid against the predicted one, and the ratio near 1."""
    rng = np.random.default_rng(5)
    vs, _ = views("opencv", ["planar"] * 12, rng)
    obs, pred, per_dof = [], [], []
    for _ in range(25):
        noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
        c = calibrate_intrinsics(noisy, image_size=SIZE, warp=False).cross_validation
        obs += [q["observed_rms_px"] ** 2 for q in c.pairs if q["split"] == "order"]
        pred += [q["predicted_rms_px"] ** 2 for q in c.pairs if q["split"] == "order"]
        per_dof += [s["chi2"] / s["dof"] for s in c.splits]
        assert [s["dof"] for s in c.splits] == [8, 8]
    assert 0.6 < np.sqrt(np.mean(obs) / np.mean(pred)) < 1.4
    # each split's chi-square has 8 degrees of freedom: chi2 / dof averages 1 (sd about 0.07 here)
    assert 0.75 < np.mean(per_dof) < 1.3


def _rational_views(seed, n_views=20):
    from calib.transforms import apply_transform
    from calib_synth.studies.intrinsics_accuracy import draw_views, target_points

    camera, rng = true_camera("rational"), np.random.default_rng(seed)
    p = target_points("planar")
    return [(p, camera.project(apply_transform(T, p)) + rng.normal(0, 0.2, (len(p), 2)))
            for T in draw_views(camera, p, n_views, rng)]


def test_a_lens_the_model_cannot_follow_is_flagged_with_one_line():
    noisy = _rational_views(2)
    r = calibrate_intrinsics(noisy, image_size=SIZE)  # the defaults: the warp estimated, outliers dropped
    assert "warp_x" in r.names and r.rejected["points"]
    # the corners the model misses are rejected from the fit, and the check takes every one back
    assert r.cross_validation.restored_points == len(r.rejected["points"])
    assert r.to_dict()["cross_validation"]["restored_points"] == len(r.rejected["points"])
    assert r.cross_validation.ratio > RATIO_LIMIT
    lines = [w for w in r.warnings if w.startswith("the lens model (or the board) does not fit the data")]
    assert len(lines) == 1 and "--estimate" in lines[0] and "--model" in lines[0]
    assert "--warp" not in lines[0]  # the warp is estimated already: the line does not suggest it
    assert "--warp" in r.cross_validation.warning(warp_estimated=False)
    assert "does NOT fit" in r.summary()
    # without the points taken back the check would see about half of the misfit
    kept = cross_validate_fits(r, lambda idx: refit_views(r, idx))
    assert kept.ratio < 0.6 * r.cross_validation.ratio
    # with k3 and the rational terms the model is the lens: nothing rejected, no flag
    r = calibrate_intrinsics(noisy, image_size=SIZE, estimate="k1,k2,p1,p2,k3,rational")
    assert not r.rejected["points"] and not r.cross_validation.flagged


def test_a_gross_detection_error_stays_out_of_the_check():
    rng = np.random.default_rng(6)
    vs, _ = views("opencv", ["planar"] * 12, rng)
    noisy = [(p, uv + rng.normal(0, 0.2, uv.shape)) for p, uv in vs]
    noisy[3][1][10] += (6.0, -4.0)  # one misdetected corner
    r = calibrate_intrinsics(noisy, image_size=SIZE)
    assert [(q["view"], q["point"]) for q in r.rejected["points"]] == [("view 4", 10)]
    points, restored = check_points(r)
    assert restored == 0 and [len(p) for p, _ in points] == [len(v.p_view_mm) for v in r.views]
    assert r.cross_validation.restored_points == 0 and not r.cross_validation.flagged


def test_k_folds_and_too_few_views():
    rng = np.random.default_rng(4)
    vs, _ = views("opencv", ["planar"] * 9, rng)
    noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
    r = calibrate_intrinsics(noisy, image_size=SIZE, warp=False)
    c = cross_validate(r, folds=3)
    # three groups in order, then three by radius; every pair of each split
    assert [g[0] for g in c.groups[:3]] == ["view 1", "view 2", "view 3"] and len(c.groups) == 6
    assert [p["groups"] for p in c.pairs] == [[0, 1], [0, 2], [1, 2], [3, 4], [3, 5], [4, 5]]
    for s in c.splits:
        pairs = [p for p in c.pairs if p["split"] == s["split"]]
        assert s["ratio"] == pytest.approx(np.sqrt(sum(p["chi2"] for p in pairs) / sum(p["dof"] for p in pairs)))
    assert c.ratio == max(s["ratio"] for s in c.splits) and c.split == max(c.splits, key=lambda s: s["ratio"])["split"]
    assert cross_validate(r, folds=2, fit_rotation=False).pairs[0]["diff"]["rotation_deg"] == 0.0
    few = calibrate_intrinsics(noisy[:3], image_size=SIZE, warp=False)
    assert few.cross_validation.ratio is None and "at least 2" in few.cross_validation.reason
    assert "not run" in few.summary()


def test_the_flag_rates_on_a_small_seeded_set():
    """With calibrate_intrinsics' defaults (the warp estimated, outliers dropped)."""
    data = intrinsics_crossval(trials=12, n_views=20, sigma_px=0.2, seed=1, cases=("adequate", "rational"))
    assert not data["pinned"]
    rates = {row["case"]: row["flag_rate"] for row in data["cases"]}
    # the rates themselves (over 200 trials) are the study's: here only that they part
    # (seed 1: 10 of 12 flagged; 3 of 12 when the check fits only the points the calibration kept)
    assert rates["adequate"] <= 1 / 12 and rates["rational"] >= 9 / 12


def test_camera_with_keeps_the_check_camera_model():
    """refit_views' camera is an opencv camera of the estimated terms (what compare differentiates)."""
    vs, _ = views("opencv", ["planar"] * 6, np.random.default_rng(0))
    r = calibrate_intrinsics(vs, image_size=SIZE, validation=False, warp=False)
    camera, _ = refit_views(r, [0, 1, 2])
    again = camera_with(camera, "opencv", r.names, intrinsic_values(camera, "opencv", r.names))
    assert np.allclose(again.camera_matrix(), camera.camera_matrix(), rtol=1e-12)


def test_tsai_halves_agree_noise_free_and_a_missing_kappa1_is_flagged():
    from intrinsics_scenes import TSAI_START

    vs, _ = views("tsai", ["planar"] * 8 + ["3d"] * 2, np.random.default_rng(0))
    r = calibrate_intrinsics(vs, TSAI_START, model="tsai", image_size=SIZE, warp=False)
    assert r.names == ("f", "sx", "cx", "cy", "kappa1") and np.nanmax(r.cross_validation.diff.magnitude_px) < 1e-9
    held = calibrate_intrinsics(vs, TSAI_START, model="tsai", estimate="f,cx,cy", image_size=SIZE, warp=False)
    assert held.cross_validation.flagged and held.cross_validation.observed_rms_px > 1.0
