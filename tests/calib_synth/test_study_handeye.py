"""``python -m calib_synth.study handeye``, ``cartesian`` and ``handeye-sigma``: structure and the facts that hold for
any seed (small runs; the full tables are in the README)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def run_study(*args):
    return subprocess.run([sys.executable, "-m", "calib_synth.study", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_handeye_study_json_and_table():
    proc = run_study("handeye", "--trials", 3, "--stations", 8, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "| cv2.PARK |" in proc.stderr and "mask known" in proc.stderr  # the table goes to stderr
    data = json.loads(proc.stdout)
    rows = data["rows"]
    assert set(rows) >= {"cv2.TSAI", "cv2.PARK", "cv2.HORAUD", "cv2.ANDREFF", "cv2.DANIILIDIS",
                         "calib, mask known", "calib, mask unknown, robot noise modelled"}
    assert all(r["failures"] == 0 for r in rows.values())
    best = min(rows[f"cv2.{m}"]["rot_deg_rms"] for m in ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"))
    assert abs(min(r["rot_vs_best_cv2"] for n, r in rows.items() if n.startswith("cv2")) - 1) < 1e-12
    assert rows["calib, mask known"]["rot_deg_rms"] / best == rows["calib, mask known"]["rot_vs_best_cv2"]
    assert [g["goal"] for g in data["goals"]][0].startswith("mask known")


def test_cartesian_study_and_bad_options(tmp_path):
    out = tmp_path / "c.json"
    proc = run_study("cartesian", "--trials", 2, "--stations", 4, "--json", out)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout and "pure-translation" in proc.stdout
    data = json.loads(out.read_text())
    assert data["median"]["trans_mm"] < 5.0 and data["median"]["f_mm"] < 0.1
    assert data["cv2_failed_or_off_by_50mm"] == data["cv2_runs"] == 10  # AX = XB has no rotation to use
    assert run_study("handeye", "--trials", 0).returncode == 2
    assert run_study("handeye", "--robot-noise", "x").returncode == 2


def _rms(a, axis=0):
    return np.sqrt(np.mean(np.square(np.asarray(a, dtype=float)), axis=axis))


def test_handeye_sigma_study_json_and_ratios_from_the_records():
    proc = run_study("handeye-sigma", "--trials", 3, "--stations", 8, "--heldout", 2, "--jackknife-trials", 1,
                     "--records", "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "| exact | MC σ / reported (against the true transform) |" in proc.stderr
    assert "| default | MC σ / reported (against the best transform for this robot's reported poses) |" in proc.stderr
    assert "| robot-sigma | study jackknife / reported |" in proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "handeye-sigma" and data["axes"] == ["rx_deg", "ry_deg", "rz_deg", "x_mm", "y_mm", "z_mm"]
    assert set(data["rows"]) == set(data["records"]) == {"exact", "exact+robot", "robot-sigma", "default"}
    assert data["rows"]["robot-sigma"]["kwargs"] == {"robot_sigma": [0.04, 0.7]}
    # exact+robot is the same robot-exact fit, with its station-cluster σ instead of the pixel-only one
    for a, b in zip(data["records"]["exact"], data["records"]["exact+robot"]):
        assert a["error"] == b["error"] and a["reported_sigma"] != b["reported_sigma"]
    assert data["rows"]["exact+robot"]["robot_model_used"] == {"exact+robot": 3}
    for model, recs in data["records"].items():
        row = data["rows"][model]
        assert row["failures"] == 0 and row["trials"] == len(recs) == 3
        # the ratios, recomputed here from the same per-trial records
        err = np.array([r["error"] for r in recs])
        sig = np.array([r["reported_sigma"] for r in recs])
        assert err.shape == sig.shape == (3, 6) and np.all(sig > 0)
        assert np.allclose(row["monte_carlo_sigma"], np.sqrt((err**2).mean(axis=0)), rtol=1e-12)
        assert np.allclose(row["mc_over_reported"], _rms(err) / _rms(sig), rtol=1e-12)
        assert np.allclose(row["z_rms"], _rms(err / sig), rtol=1e-12)
        eff = np.array([r["error_effective"] for r in recs])
        assert np.allclose(row["mc_effective_over_reported"], _rms(eff) / _rms(sig), rtol=1e-12)
        jk = [r for r in recs if r["jackknife_sigma"] is not None]
        assert len(jk) == row["jackknife_trials"] == 1
        assert np.allclose(row["jackknife_over_reported"],
                           np.array(jk[0]["jackknife_sigma"]) / np.array(jk[0]["reported_sigma"]), rtol=1e-12)
        lib = np.array([r["library_jackknife_sigma"] for r in recs])  # calib's own, result.validation
        assert lib.shape == (3, 6)
        assert np.allclose(row["library_jackknife_over_reported"], _rms(lib) / _rms(sig), rtol=1e-12)
        px = np.concatenate([r["heldout"]["rms_px"] for r in recs])
        assert px.shape == (6,) and abs(row["heldout_rms_px_rms"] - _rms(px)) < 1e-12
    # a real robot error: the reported poses are off by tenths of a mm and hundredths of a degree
    pe = np.array(data["robot_pose_error_rms"])
    assert np.all((pe[:3] > 0.005) & (pe[:3] < 0.2)) and np.all((pe[3:] > 0.05) & (pe[3:] < 3))


def test_handeye_sigma_exact_under_reports_and_the_default_matches_monte_carlo():
    # robot poses with systematic kinematic errors, taken as exact: the reported sigma of the hand-eye
    # transform is several times too small on every axis (as on real robots). The default (robot errors
    # found, the robot-exact estimate with the station-cluster CR2 covariance) matches the Monte Carlo
    # spread about the best transform for each robot's reported poses (the part of the error that data
    # can show): pooled over the six axes, sqrt(mean(ratio^2)) is 1.15 on these 8 trials (per axis
    # 0.59-1.70, noisy at 8 trials; 0.76-1.09 at 40 trials, docs/validation/handeye.md). Its held-out
    # prediction is that of the robot-exact estimate.
    proc = run_study("handeye-sigma", "--trials", 8, "--jackknife-trials", 0, "--models", "exact,default",
                     "--seed", 1, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)["rows"]
    exact, default = np.array(rows["exact"]["mc_over_reported"]), np.array(rows["default"]["mc_over_reported"])
    assert "jackknife_sigma" not in rows["exact"] and rows["exact"]["robot_model_used"] == {"exact": 8}
    assert rows["default"]["robot_model_used"] == {"exact+robot": 8}
    assert exact.min() > 4.0, exact
    assert np.all(default < exact / 2)
    default_eff = np.array(rows["default"]["mc_effective_over_reported"])
    exact_eff = np.array(rows["exact"]["mc_effective_over_reported"])
    pooled = float(np.sqrt(np.mean(default_eff ** 2)))
    assert 0.7 < pooled < 1.4, default_eff
    assert float(np.sqrt(np.mean(exact_eff ** 2))) > 4.0, exact_eff
    assert exact_eff[5] < 0.8 * exact[5], (exact_eff, exact)
    for key in ("heldout_translation_mm_rms", "heldout_rotation_deg_rms"):
        assert rows["default"][key] <= rows["exact"][key]


def test_effective_transforms_absorb_a_constant_robot_error_exactly():
    # errors of joint 1 (offset, d1) and joint 6 (offset, d6) only: the reported flange pose is
    # W B_true E with W, E the same at every station, so the best transforms for the reported poses
    # are exactly E⁻¹ X and W Y (noise-free: to near machine precision), whatever the stations
    from dataclasses import replace

    from calib_synth.cell import IRB4600, KinematicErrors, make_cell
    from calib_synth.studies.handeye_sigma import effective_transforms, transform_error

    cell = make_cell(np.random.default_rng(3), 6, kinematic_errors=KinematicErrors(0.0, 0.0))
    off = np.radians([0.05, 0, 0, 0, 0, -0.08])
    arm = replace(IRB4600, theta_offset_rad=IRB4600.theta_offset_rad + off,
                  d_mm=IRB4600.d_mm + [0.4, 0, 0, 0, 0, 0.6])
    cell = replace(cell, robot_true=arm)
    q = cell.joints_rad[0]
    n1 = IRB4600.frames(q)
    # reported = nominal(q) = W true(q) E: E from the last link, W from the first
    E = np.linalg.inv(arm.links(q)[5]) @ IRB4600.links(q)[5]
    W = IRB4600.links(q)[0] @ np.linalg.inv(arm.links(q)[0])
    assert np.allclose(W @ arm.forward(q) @ E, n1[6], atol=1e-9)
    q2 = cell.joints_rad[3]  # the same W and E at another station
    assert np.allclose(W @ arm.forward(q2) @ E, IRB4600.forward(q2), atol=1e-9)
    eff = effective_transforms(cell, np.random.default_rng(0), 30)
    for kind in ("pixels", "constant"):
        X_eff, Y_eff = eff[kind]
        assert np.abs(transform_error(X_eff, np.linalg.inv(E) @ cell.X)).max() < 1e-7, kind
        assert np.abs(transform_error(Y_eff, W @ cell.Y)).max() < 1e-6, kind
    # and the true transform is off by E: 0.08 deg about the flange axis, 0.6 mm along it
    d = transform_error(cell.X, eff["pixels"][0])
    assert abs(np.linalg.norm(d[:3]) - 0.08) < 1e-6 and abs(abs(d[5]) - 0.6) < 1e-6


def test_effective_transforms_absorb_a_constant_robot_error_exactly_eye_to_hand():
    # the same with the camera beside the arm and the mask on the flange: reported = W true E
    # gives the best world_from_camera W X and flange_from_mask E⁻¹ Y, and the true ones are off
    from dataclasses import replace

    from calib_synth.cell import IRB4600, KinematicErrors
    from calib_synth.studies.handeye_sigma import draw_cell, effective_transforms, transform_error

    cell, _ = draw_cell(np.random.default_rng(4), 6, KinematicErrors(0.0, 0.0), eye_to_hand=True)
    assert not cell.eye_in_hand
    off = np.radians([0.05, 0, 0, 0, 0, -0.08])
    arm = replace(IRB4600, theta_offset_rad=IRB4600.theta_offset_rad + off,
                  d_mm=IRB4600.d_mm + [0.4, 0, 0, 0, 0, 0.6])
    cell = replace(cell, robot_true=arm)
    q = cell.joints_rad[0]
    E = np.linalg.inv(arm.links(q)[5]) @ IRB4600.links(q)[5]
    W = IRB4600.links(q)[0] @ np.linalg.inv(arm.links(q)[0])
    eff = effective_transforms(cell, np.random.default_rng(0), 30, distance_mm=(700.0, 1200.0))
    for kind in ("pixels", "constant"):
        X_eff, Y_eff = eff[kind]
        assert np.abs(transform_error(X_eff, W @ cell.X)).max() < 1e-6, kind
        assert np.abs(transform_error(Y_eff, np.linalg.inv(E) @ cell.Y)).max() < 1e-6, kind
    # world_from_camera moves with W: 0.05 deg about the base z axis
    d = transform_error(cell.X, eff["pixels"][0])
    assert abs(np.linalg.norm(d[:3]) - 0.05) < 1e-6


def test_effective_transforms_keep_the_cells_mix_of_wrist_configurations():
    # the arm reaches 3 of this cell's 10 stations with its wrist flipped (its kinematic errors move
    # the flange differently there): the further stations of the best transform come in the same mix
    # as the fitted ones
    from calib_synth.cell import KinematicErrors
    from calib_synth.studies.handeye_sigma import draw_cell, effective_transforms

    cell, _ = draw_cell(np.random.default_rng(5), 10, KinematicErrors(0.03, 0.3, encoder_deg=0.002))
    flipped = np.sin(cell.joints_rad[:, 4]) < 0
    assert flipped.sum() == 3
    for n_fitted in (10, 5):
        f = flipped[:n_fitted].mean()
        eff = effective_transforms(cell, np.random.default_rng(0), 40, 9, n_fitted=n_fitted)
        assert eff["wrist_flipped"] == round(40 * f) / 40 and 0 < f < 1
        # the joints it returns are the true arm's at those stations, in that mix
        q = eff["joints_rad"]
        assert q.shape == (40, 6) and np.mean(np.sin(q[:, 4]) < 0) == eff["wrist_flipped"]


def test_whole_chains_reach_their_stations_along_one_chain_of_inverse_kinematics():
    # further station sets drawn as a cell's: the true arm reaches every view, each station seeded
    # from the one before, so the wrist configuration persists along a chain as in the cell
    from calib_synth.cell import KinematicErrors
    from calib_synth.studies.handeye_sigma import draw_cell, whole_chains

    cell, _ = draw_cell(np.random.default_rng(4), 6, KinematicErrors(0.03, 0.3), eye_to_hand=True)
    chains = whole_chains(cell, np.random.default_rng(1), 2, 7, (700.0, 1200.0))
    assert len(chains) == 2
    for q, cms in chains:
        assert q.shape == (7, 6) and len(cms) == 7
        for qk, cm in zip(q, cms):
            assert np.allclose(cell.robot_true.forward(qk), cell.X @ cm @ np.linalg.inv(cell.Y), atol=1e-7)
        assert not np.allclose(q[0], q[1])


def test_chain_spread_is_nil_for_a_constant_robot_error():
    # with errors of joints 1 and 6 only, every station set's best transform is exactly E⁻¹ X (the
    # test above): the chains' spread is zero and the cell's own noise-free fit is E⁻¹ X
    from dataclasses import replace

    from calib_synth.cell import IRB4600, KinematicErrors, make_cell, robot_joints
    from calib_synth.studies.handeye_sigma import chain_spread, transform_error

    cell = make_cell(np.random.default_rng(3), 6, kinematic_errors=KinematicErrors(0.0, 0.0))
    arm = replace(IRB4600, theta_offset_rad=IRB4600.theta_offset_rad + np.radians([0.05, 0, 0, 0, 0, -0.08]),
                  d_mm=IRB4600.d_mm + [0.4, 0, 0, 0, 0, 0.6])
    cell = replace(cell, robot_true=arm, joints_rad=robot_joints(arm, cell.world_from_flange_true))
    q = cell.joints_rad[0]
    E = np.linalg.inv(arm.links(q)[5]) @ IRB4600.links(q)[5]
    s = chain_spread(cell, np.random.default_rng(0), 3, 6, (700.0, 950.0))
    assert np.abs(transform_error(s["own"][0], np.linalg.inv(E) @ cell.X)).max() < 1e-7
    assert s["sd"].shape == s["sd_given_mix"].shape == (6,)
    assert s["sd"].max() < 1e-7 and s["sd_given_mix"].max() < 1e-7


def test_handeye_sigma_chain_spread_from_the_records():
    # --chains: per robot the spread of noise-free fits over further station sets of its kind, with the
    # Monte Carlo of the noise (the fit against its own stations' noise-free fit) added, over the reported σ
    from calib_synth.studies.handeye_sigma import handeye_sigma

    data = handeye_sigma(trials=2, stations=8, heldout=2, jackknife_trials=0, models=("exact", "exact+robot"),
                         chains=3)
    for model in ("exact", "exact+robot"):
        recs, row = data["records"][model], data["rows"][model]
        sig = np.array([r["reported_sigma"] for r in recs])
        noise = _rms(np.array([r["error_own"] for r in recs]))
        for key in ("chain_sd", "chain_sd_given_mix"):
            sd = np.array([r[key] for r in recs])
            assert sd.shape == (2, 6) and np.all(sd > 0)
            assert np.allclose(row[f"{key}_over_reported"], np.hypot(_rms(sd), noise) / _rms(sig), rtol=1e-12)
    # the same fits: the same chains and errors, another σ
    assert data["records"]["exact"][0]["chain_sd"] == data["records"]["exact+robot"][0]["chain_sd"]
    assert min(data["rows"]["exact"]["chain_sd_over_reported"]) > 1.5  # the pixel-only σ is far too small


def test_handeye_sigma_map_and_its_own_cluster_sigma():
    # "estimated" is the MAP fit with its model σ; "+cluster" is the same fit with the station-cluster
    # sandwich of its own estimate (result.validation["sandwich"]): the same errors, another σ
    from calib.handeye import calibrate_hand_eye
    from calib_synth.studies.handeye_sigma import draw_cell, handeye_sigma

    models = ["estimated", "estimated+cluster", "default", "default+cluster"]
    data = handeye_sigma(2, 10, 2, jackknife_trials=0, models=models, seed=3, independent=(0.01, 0.1))
    rec = data["records"]
    for a, b in (("estimated", "estimated+cluster"), ("default", "default+cluster")):
        for ra, rb in zip(rec[a], rec[b]):
            # where the default keeps the robot-exact estimate it reports that estimate's sandwich already
            same = ra["robot_model_used"] == "exact+robot"
            assert ra["error"] == rb["error"] and (ra["reported_sigma"] == rb["reported_sigma"]) == same
    assert data["rows"]["estimated"]["robot_model_used"] == {"estimated": 2}
    # the second cell's corrections have a trend in the flange position (p 0.09 at a level of 0.25)
    assert [t["robot_model_used"] for t in rec["default"]] == ["estimated", "exact+robot"]
    # the first trial's cell again: its MAP fit's sandwich is what the +cluster row reports
    rng = np.random.default_rng(3)
    cell, _ = draw_cell(rng, 12, None, (0.01, 0.1))
    views = cell.views(0.3, rng)
    r = calibrate_hand_eye(cell.world_from_flange[:10], views[:10], cell.camera, fix_focal=True,
                           robot_model="estimated")
    u = r.validation["sandwich"]["flange_from_camera"]
    assert np.allclose(rec["estimated+cluster"][0]["reported_sigma"], list(u["rotation_deg"]) + list(u["position_mm"]))


def test_handeye_sigma_bad_options():
    for args in (["--robot-sigma", "x"], ["--robot-sigma", "0,1"], ["--models", "exact,nope"],
                 ["--models", "x+cluster"], ["--trials", "0"], ["--joint-deg", "-1"], ["--chains", "2"],
                 ["--chains", "x"]):
        proc = run_study("handeye-sigma", *args)
        assert proc.returncode == 2 and "usage:" in proc.stderr, args
