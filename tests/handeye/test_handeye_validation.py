"""Hand-eye trust: the robot-pose error model estimated from the data, the station-cluster
covariance, the leave-one-station-out validation and jackknife, the f default and the
warnings for ill-determined estimates."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from badinput import run_calib

import calib
from calib.errors import InputError
from calib.handeye import calibrate_hand_eye, cluster_covariance
from calib.io import load_robot_poses
from calib.targets.detection import detect_file
from calib.transforms import invert_transform, make_transform, matrix_from_rvec
from calib_synth.cell import make_cell

IMAGES = Path(__file__).parents[1] / "data" / "images"


def _real(name, n, ext, eye_to_hand):
    folder = IMAGES / name
    camera, mask = calib.load_camera(folder / "camera.yaml"), calib.load_mask(folder / "mask.yaml")
    poses = load_robot_poses(folder / "poses.csv", "m")
    names = sorted(poses, key=lambda p: int(Path(p).stem))[:n]
    dets = [detect_file(folder / p, mask) for p in names]
    return camera, [poses[p] for p in names], [(d.p_mask, d.uv_px) for d in dets], eye_to_hand


@pytest.fixture(scope="module", params=["rosi_10x10", "rosi_charuco"])
def real(request):
    args = {"rosi_10x10": ("rosi_10x10", 15, "png", False), "rosi_charuco": ("rosi_charuco", 8, "jpg", True)}
    camera, B, views, e2h = _real(*args[request.param])
    default = calibrate_hand_eye(B, views, camera, eye_to_hand=e2h)
    exact = calibrate_hand_eye(B, views, camera, eye_to_hand=e2h, robot_model="exact")
    return request.param, default, exact


def test_real_sets_sigma_matches_the_station_jackknife(real):
    """The old pixel-only σ is 4-15x too small against the jackknife over stations; the default's is within
    0.5-2x (measured 0.99-1.01), and the robot-pose errors are found (σ of a degree or so, mm)."""
    _, default, exact = real
    X = "flange_from_camera" if default.eye_in_hand else "world_from_camera"
    q = default.validation["jackknife_ratio"][X]
    assert 0.5 <= q["rotation_deg"] <= 2.0 and 0.5 <= q["position_mm"] <= 2.0, q
    q_exact = exact.validation["jackknife_ratio"][X]
    assert q_exact["rotation_deg"] > 4 and q_exact["position_mm"] > 4, q_exact
    assert any("jackknife" in w for w in exact.warnings) and not any("jackknife" in w for w in default.warnings)
    assert default.robot_model in ("estimated", "exact+robot")
    rs = default.validation["robot_sigma"]
    assert 0.1 < rs["rotation_deg"] < 3 and 1 < rs["position_mm"] < 50 and default.validation["robot_lr"] > 100
    # the reported σ is the one in uncertainty, and the JSON carries the whole validation
    d = json.loads(json.dumps(default.to_dict()))
    assert d["validation"]["jackknife"][X]["rotation_deg"] == pytest.approx(
        default.validation["jackknife"][X]["rotation_deg"])
    assert d["robot_model"] == default.robot_model


def test_real_sets_default_predicts_left_out_stations_no_worse(real):
    """Leave-one-station-out: the default never predicts worse than the robot-exact fit (mm, deg, px), and
    the headline says so in one line. Measured: 10x10 17.5 mm, 2.44 deg, 2.60 px; ChArUco 6.5 mm, 1.0 deg,
    3.75 px."""
    name, default, exact = real
    a, b = default.validation["loo"], exact.validation["loo"]
    for key in ("translation_mm", "rotation_deg", "rms_px"):
        assert a[key] <= b[key] * 1.01, key
    assert a["n_folds"] == len(default.stations) and not a["subsampled"]
    sentence = f"left-out stations are predicted with an rms of {a['translation_mm']:.3g} mm"
    assert default.validation["sentence"].startswith(sentence)
    limits = {"rosi_10x10": (25.0, 3.5, 3.5), "rosi_charuco": (10.0, 1.5, 5.0)}[name]
    assert a["translation_mm"] < limits[0] and a["rotation_deg"] < limits[1] and a["rms_px"] < limits[2]
    assert "validation: left-out stations are predicted" in default.summary()


def _station_jacobians(result, cell, views, h=1e-6):
    """Per-station pixel residuals and their central-difference Jacobian in X's (left rotation rad,
    translation mm), the mask pose known and f fixed."""
    X = result.flange_from_camera

    def residuals(k, x):
        Xp = make_transform(matrix_from_rvec(x[:3]) @ X[:3, :3], X[:3, 3] + x[3:])
        cm = invert_transform(Xp) @ invert_transform(cell.world_from_flange[k]) @ cell.Y
        p, uv = views[k]
        return (result.camera.project(p @ cm[:3, :3].T + cm[:3, 3]) - uv).ravel()

    out = []
    for k in range(len(views)):
        r = residuals(k, np.zeros(6))
        J = np.array([(residuals(k, h * e) - residuals(k, -h * e)) / (2 * h) for e in np.eye(6)]).T
        out.append((r, J))
    return out


def test_sandwich_is_bell_mccaffrey_and_the_jackknife_its_conservative_form():
    """The reported cluster covariance against Bell and McCaffrey's CR2 formula computed here on
    the residuals, V = H⁻¹ Σ J_kᵀ (I − J_k H⁻¹ J_kᵀ)^(−1/2) r_k r_kᵀ (…)^(−1/2) J_k H⁻¹ (from central
    differences); the jackknife form against its finite-sample formula and the refit jackknife."""
    cell = make_cell(np.random.default_rng(31), 6, robot_noise=(0.05, 0.3))
    views = cell.views(0.3, np.random.default_rng(1))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, world_from_mask=cell.Y, fix_focal=True,
                           robot_model="exact")
    blocks = _station_jacobians(r, cell, views)
    K = len(blocks)
    H = sum(J.T @ J for _, J in blocks)
    Hi = np.linalg.inv(H)
    g = np.array([J.T @ res for res, J in blocks])
    Hk = np.array([J.T @ J for _, J in blocks])
    meat = np.zeros_like(H)
    for res, J in blocks:
        e, Q = np.linalg.eigh(np.eye(len(res)) - J @ Hi @ J.T)
        a = J.T @ ((Q / np.sqrt(np.clip(e, 1e-12, None))) @ Q.T) @ res
        meat += np.outer(a, a)
    sd = np.sqrt(np.diag(Hi @ meat @ Hi))
    s = r.validation["sandwich"]["flange_from_camera"]
    np.testing.assert_allclose(s["rotation_deg"], np.degrees(sd[:3]), rtol=2e-4)
    np.testing.assert_allclose(s["position_mm"], sd[3:], rtol=2e-4)
    # the jackknife form: (K-1)/K sum (d_k - mean)(d_k - mean)^T, d_k = (H - H_k)^-1 g_k
    d = np.array([np.linalg.solve(H - J.T @ J, gk) for (_, J), gk in zip(blocks, g)])
    d -= d.mean(axis=0)
    jack = (K - 1) / K * d.T @ d
    np.testing.assert_allclose(cluster_covariance(g, Hk, correction="jackknife"), jack, rtol=1e-8, atol=1e-18)
    sd_j = np.sqrt(np.diag(jack))
    assert np.all(sd_j >= sd * 0.999)  # the jackknife is the conservative one
    # the refit jackknife (nonlinear) agrees with its linearisation
    jk = r.validation["jackknife"]["flange_from_camera"]
    np.testing.assert_allclose(jk["rotation_deg"], np.degrees(sd_j[:3]), rtol=0.05)
    np.testing.assert_allclose(jk["position_mm"], sd_j[3:], rtol=0.05)
    # the plain form: K/(K-1) H^-1 (sum g g^T) H^-1
    plain = cluster_covariance(g, Hk, correction="plain")
    np.testing.assert_allclose(plain, K / (K - 1) * Hi @ (g.T @ g) @ Hi, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(cluster_covariance(g, Hk, leverage=False), plain, rtol=1e-12, atol=1e-20)


@pytest.mark.parametrize("known", [True, False])
def test_robot_sigma_recovered_from_gaussian_robot_noise(known):
    """30 stations, robot noise 0.03 deg / 0.3 mm per axis, 0.2 px: the REML estimate recovers both σ within
    25% (measured 0.027-0.040 deg, 0.27-0.35 mm) and the pixel σ within 10%; the error model is used, predicts
    left-out stations better than the robot-exact fit, and its σ matches the jackknife; the default picks it."""
    rng = np.random.default_rng(3 if known else 4)
    cell = make_cell(rng, 30, robot_noise=(0.03, 0.3))
    views = cell.views(0.2, rng)
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                           world_from_mask=cell.Y if known else None, robot_model="estimated")
    v = r.validation
    assert r.robot_model == "estimated"
    # the default finds the same error model and, the robot errors being independent per station
    # (no structure along the poses), keeps the MAP
    d = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                           world_from_mask=cell.Y if known else None)
    assert d.robot_model == "estimated"
    np.testing.assert_allclose(d.hand_eye, r.hand_eye, atol=1e-9)
    for k in ("rotation_deg", "position_mm"):  # the MAP re-estimates σ once at its own solution
        assert d.validation["robot_sigma"][k] == pytest.approx(v["robot_sigma"][k], rel=0.02)
    qd = d.validation["jackknife_ratio"]["flange_from_camera"]
    assert 0.7 < qd["rotation_deg"] < 1.4 and 0.7 < qd["position_mm"] < 1.4
    assert v["robot_sigma"]["rotation_deg"] == pytest.approx(0.03, rel=0.25)
    assert v["robot_sigma"]["position_mm"] == pytest.approx(0.3, rel=0.25)
    assert v["pixel_sigma_px"] == pytest.approx(0.2, rel=0.1)
    assert v["loo"]["rms_px"] < v["loo_robot_exact"]["rms_px"]
    q = v["jackknife_ratio"]["flange_from_camera"]
    assert 0.7 < q["rotation_deg"] < 1.4 and 0.7 < q["position_mm"] < 1.4
    assert all("robot_correction_mm" in s for s in r.stations) and r.robot_exact_rms_px > r.rms_px


def test_exact_robot_keeps_the_pixel_model():
    """Exact robot poses: no robot term is found, the pixel-only fit is kept, no warning."""
    cell = make_cell(np.random.default_rng(12), 8)
    r = calibrate_hand_eye(cell.world_from_flange, cell.views(0.3, np.random.default_rng(0)), cell.camera,
                           fix_focal=True, world_from_mask=cell.Y)
    assert r.robot_model == "exact" and r.validation["robot_lr"] < 10 and not r.warnings
    assert r.validation["pixel_sigma_px"] == pytest.approx(0.3, rel=0.1)


def test_f_default_follows_the_camera_file():
    """An opencv camera matrix keeps f, a tsai focal_mm is estimated; estimate "f" and fix_focal override."""
    cell = make_cell(np.random.default_rng(5), 6)
    views = cell.views(0.1, np.random.default_rng(2))
    tsai = cell.camera.replace(focal_mm=12.3)
    opencv = tsai.replace(model="opencv")
    kw = {"world_from_mask": cell.Y, "validation": False}
    assert calibrate_hand_eye(cell.world_from_flange, views, opencv, **kw).focal_length == 12.3
    f_tsai = calibrate_hand_eye(cell.world_from_flange, views, tsai, **kw).focal_length
    assert f_tsai == pytest.approx(12.0, abs=0.02)
    r = calibrate_hand_eye(cell.world_from_flange, views, opencv, estimate=("f",), **kw)
    assert r.focal_length == pytest.approx(12.0, abs=0.02) and "focal_length" in r.uncertainty
    assert calibrate_hand_eye(cell.world_from_flange, views, tsai, fix_focal=True, **kw).focal_length == 12.3
    with pytest.raises(InputError, match="contradict"):
        calibrate_hand_eye(cell.world_from_flange, views, tsai, fix_focal=True, estimate="f", **kw)
    with pytest.raises(InputError, match="robot_model"):
        calibrate_hand_eye(cell.world_from_flange, views, tsai, robot_model="magic", **kw)


def test_f_far_from_the_camera_file_is_flagged():
    """A 2% wrong focal_mm in the file, estimated back to the truth: over 3σ away, so a warning says so."""
    cell = make_cell(np.random.default_rng(6), 8)
    views = cell.views(0.2, np.random.default_rng(3))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera.replace(focal_mm=12.24), world_from_mask=cell.Y,
                           validation=False)
    assert abs(r.focal_length - 12.0) < 3 * r.uncertainty["focal_length"]
    assert (12.24 - r.focal_length) / r.uncertainty["focal_length"] > 3
    assert any(w.startswith("f moved from the camera file's 12.24") for w in r.warnings)
    ok = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, world_from_mask=cell.Y, validation=False)
    assert not any("f moved" in w for w in ok.warnings)


def test_ill_determined_intrinsics_are_flagged():
    """Two views nearly square to the mask (tilt under 3°) with 6 px noise determine the centre poorly
    (σ_cx 45 px): σ over 5% of its value is flagged; with 1 px it is not (σ_cx 7.5 px)."""
    cell = make_cell(np.random.default_rng(7), 2, max_tilt_deg=3.0)
    good = calibrate_hand_eye(cell.world_from_flange, cell.views(1.0, np.random.default_rng(4)), cell.camera,
                              world_from_mask=cell.Y, estimate=("center",), validation=False)
    assert good.uncertainty["cx"] < 0.05 * good.camera.cx and not any("ill-determined" in w for w in good.warnings)
    views = cell.views(6.0, np.random.default_rng(4))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, world_from_mask=cell.Y, estimate=("center",),
                           validation=False)
    sd = r.uncertainty["cx"]
    flagged = any(w.startswith("the centre's cx is ill-determined") for w in r.warnings)
    assert flagged == (sd > 0.05 * r.camera.cx), (sd, r.warnings)
    assert flagged


def run_cli(*args):
    return run_calib(*args, cwd=Path.cwd())


def test_cli_handeye_estimate_f_and_validation(tmp_path):
    folder = IMAGES / "rosi_charuco"
    images = sorted(folder.glob("*.jpg"), key=lambda p: int(p.stem))
    common = ["handeye", "--camera", folder / "camera.yaml", "--mask", folder / "mask.yaml", "--robot",
              folder / "poses.csv", "--robot-units", "m", "--eye-to-hand", *images]
    out = run_cli(*common, "--json", tmp_path / "a.json")
    assert out.returncode == 0, out.stderr
    a = json.loads((tmp_path / "a.json").read_text())
    assert a["focal_length"] == pytest.approx(1356.14287)  # a calibrated camera matrix keeps f
    assert a["focal_length_unit"] == "px" and a["focal_length_mm"] is None
    assert a["validation"]["loo"]["n_folds"] == 8 and "left-out stations are predicted" in out.stdout
    assert "jackknife over stations" in out.stdout
    out = run_cli(*common, "--estimate", "f", "--json", tmp_path / "b.json")
    assert out.returncode == 0, out.stderr
    b = json.loads((tmp_path / "b.json").read_text())
    assert abs(b["focal_length"] / 1356.14287 - 1) > 0.005 and "focal_length" in b["uncertainty"]
    out = run_cli(*common, "--robot-exact", "--json", tmp_path / "c.json")
    c = json.loads((tmp_path / "c.json").read_text())
    assert c["robot_model"] == "exact" and "calib: warning: world_from_camera rotation: the spread" in out.stderr


def test_handeye_real_study_on_the_charuco_set():
    """``python -m calib_synth.study handeye-real``'s rows on tests/data (the ChArUco set only, to keep it short):
    before (pixel-only σ) 4-6x under the jackknife, the default within 0.5-2, and its goals met."""
    from calib_synth.studies.handeye_real import handeye_real, handeye_real_table

    data = handeye_real(sets=("rosi_charuco",))
    rows = data["sets"]["rosi_charuco"]["rows"]
    assert set(rows) == {"before", "exact", "default", "robot-sigma"}
    assert min(rows["before"]["jackknife_over_reported"]) > 3
    assert all(0.5 <= q <= 2 for q in rows["default"]["jackknife_over_reported"])
    assert rows["default"]["loo_rms_px"] <= rows["exact"]["loo_rms_px"] * 1.01
    assert all(g["met"] for g in data["goals"]) and "| rosi_charuco (8) | default |" in handeye_real_table(data)
