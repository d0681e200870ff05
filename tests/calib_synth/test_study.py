"""The studies of ``python -m calib_synth.study`` (points, ellipse-bias, crlb, speed, robust: modules of
calib_synth.studies): run as real subprocesses with small settings, and checked on the facts that hold
whatever the noise; the dot-centroid helper is checked in-process against geometry and against a
rendered dot, the Cramér–Rao bound against calib.extrinsics.refine's covariance. No test asserts a time or a ratio of
times: they depend on the machine."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calib.targets.masks import Mask
from calib.transforms import left_jacobian_so3, make_transform
from calib_synth.presets import PRESETS
from calib_synth.render import camera_from_mask_looking_at, render_view
from calib_synth.scenes import CAMERAS
from calib_synth.studies.crlb import CRLB_METHODS, centre_jacobian, crlb, crlb_bounds, crlb_target
from calib_synth.studies.ellipse_bias import dot_centroid_bias
from calib_synth.studies.speed import SPEED_METHODS

REPO = Path(__file__).resolve().parents[2]
ERRORS = ("rot_err_deg", "pos_err_rel", "f_err_rel")
ROW_KEYS = {"n_points", "method", "draws", "determined", "coplanar", "coplanar_determined",
            *ERRORS, *(k + "_p90" for k in ERRORS)}


def run_study(*args, cwd: Path = REPO, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m calib_synth.study ARGS``."""
    return subprocess.run([sys.executable, "-m", "calib_synth.study", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def rows_by(data: dict) -> dict:
    return {(r["n_points"], r["method"]): r for r in data["rows"]}


# -- points --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def noisy_points() -> dict:
    proc = run_study("points", "--draws", 10, "--n-list", "5,6,7,8,12,30", "--seed", 3, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "points: tsai-ncc" in proc.stderr and "Paper 2" in proc.stderr  # the table goes to stderr
    return json.loads(proc.stdout)  # stdout is the JSON alone


def test_points_json_structure(noisy_points):
    data = noisy_points
    assert data["study"] == "points" and data["preset"] == "tsai-ncc"
    assert data["n_world_points"] == 300 and data["draws"] == 10 and data["noise_px"] == 0.1
    assert data["kappa1"] == 0.0 and data["focal_true_mm"] == 70.0
    assert isinstance(data["comparison"], str) and "rank" in data["comparison"]
    assert set(data["batch_degenerate_ranks"]) == set(data["batch_plane_plus_one"]) == {"5", "6", "7", "8", "12", "30"}
    assert data["rls_batch_max_rel_diff_coplanar"] >= 0
    assert [(r["n_points"], r["method"]) for r in data["rows"]] == [
        (n, m) for n in (5, 6, 7, 8, 12, 30) for m in ("batch", "rls")]
    for r in data["rows"]:
        assert set(r) == ROW_KEYS
        assert r["draws"] == 10 and 0.0 <= r["coplanar"] <= 1.0


def test_points_five_are_never_determined_six_are(noisy_points):
    """Rank 2n - 3 = 7 < 8 at n = 5: no non-coplanar 5-point draw is solved, by either method."""
    rows = rows_by(noisy_points)
    for method in ("batch", "rls"):
        r5 = rows[5, method]
        assert r5["determined"] == 0
        assert all(r5[k] is None for k in ERRORS)
        for n in (6, 7, 8, 12, 30):
            assert rows[n, method]["determined"] > 0
    # every non-coplanar 5-point batch solve raised with rank 7
    ranks = noisy_points["batch_degenerate_ranks"]["5"]
    assert set(ranks) == {"7"}
    assert ranks["7"] == round((1 - rows[5, "batch"]["coplanar"]) * 10)


def test_points_rls_equals_batch(noisy_points):
    """Same points, same pivot: RLS equals batch least squares to rounding."""
    data = noisy_points
    assert data["pivot"] == "r22" and data["rls_batch_pivot_mismatches"] == 0
    assert data["rls_batch_max_rel_diff"] < 1e-6
    rows = rows_by(data)
    for n in (6, 7, 8, 12, 30):
        batch, rls = rows[n, "batch"], rows[n, "rls"]
        assert rls["determined"] == batch["determined"]
        for key in (*ERRORS, *(k + "_p90" for k in ERRORS)):
            assert rls[key] == pytest.approx(batch[key], rel=1e-6), (n, key)


def test_points_noise_free_errors_vanish(tmp_path):
    out = tmp_path / "points.json"
    proc = run_study("points", "--draws", 6, "--n-list", "5,6,7,10,40", "--noise-px", 0, "--json", out)
    assert proc.returncode == 0, proc.stderr
    assert "points: tsai-ncc" in proc.stdout and f"wrote {out}" in proc.stdout
    data = json.loads(out.read_text())
    assert data["noise_px"] == 0
    for r in data["rows"]:
        if r["n_points"] == 5:
            assert r["determined"] == 0
            continue
        assert r["determined"] > 0
        for key in (*ERRORS, *(k + "_p90" for k in ERRORS)):
            assert r[key] < 1e-8, (r["n_points"], r["method"], key, r[key])


def test_points_plot_without_matplotlib_is_a_one_line_error(tmp_path):
    """matplotlib is hidden from the study (``sys.modules["matplotlib"] = None`` makes its
    import fail), so that the test runs whether it is installed or not."""
    png = tmp_path / "points.png"
    code = ("import runpy, sys; sys.modules['matplotlib'] = None; "
            "sys.argv = ['calib_synth.study', 'points', '--draws', '1', '--n-list', '6', '--plot', sys.argv[1]]; "
            "runpy.run_module('calib_synth.study', run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code, str(png)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("calib_synth.study: error:") and "matplotlib" in lines[0]
    assert not png.exists()


def test_points_bad_options():
    assert run_study("points", "--n-list", "5,x").returncode == 2
    proc = run_study("points", "--draws", 0)
    assert proc.returncode != 0 and "--draws" in proc.stderr


# -- ellipse-bias --------------------------------------------------------------------------

def conic_centre(camera, camera_from_mask, centre_mask, radius_mm) -> np.ndarray:
    """Exact centre (px) of the image of a circle without distortion: the pole of the line at
    infinity of the projected conic (its dual conic's last column)."""
    K = camera.camera_matrix()
    H = K @ np.column_stack([camera_from_mask[:3, 0], camera_from_mask[:3, 1], camera_from_mask[:3, :3]
                             @ centre_mask + camera_from_mask[:3, 3]])
    Hi = np.linalg.inv(H)
    conic = Hi.T @ np.diag([1.0, 1.0, -radius_mm**2]) @ Hi
    dual = np.linalg.inv(conic)
    return dual[:2, 2] / dual[2, 2]


def test_ellipse_bias_json_and_table():
    proc = run_study("ellipse-bias", "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "ellipse-bias" in proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "ellipse-bias"
    rows = {(r["preset"], r["distortion"]): r for r in data["rows"]}
    assert set(rows) == {(p, d) for p in ("tsai-ncc", "tsai-cc") for d in (True, False)}
    for (name, distortion), r in rows.items():
        assert {"preset", "distortion", "n_dots", "bias_mean_px", "bias_median_px", "bias_max_px"} <= set(r)
        assert r["n_dots"] == (300 if name == "tsai-ncc" else 100)
        assert 0 < r["bias_median_px"] <= r["bias_max_px"]
        assert 0 < r["bias_mean_px"] <= r["bias_max_px"]
        assert len(r["bias_mean_vec_px"]) == 2
        assert r["kappa1"] == (PRESETS[name].camera.kappa1 if distortion else 0.0)


def test_dot_seen_frontally_has_no_bias():
    """A circle parallel to the image plane images as a circle about the projected centre."""
    camera = CAMERAS["photometrics-star-i"].replace(focal_mm=25.0)
    camera_from_mask = make_transform(np.eye(3), [-40.0, 25.0, 600.0])
    centres = np.array([[0.0, 0.0, 0.0], [30.0, -20.0, 0.0], [-60.0, 50.0, 0.0]])
    bias, centre_uv, area = dot_centroid_bias(camera, camera_from_mask, centres, 5.0)
    assert np.abs(bias).max() < 1e-9
    radius_px = 5.0 * 25.0 / 600.0 / camera.sensor_dy_mm
    assert area == pytest.approx(np.pi * radius_px**2, rel=1e-4)  # 720-gon inscribed in the circle


@pytest.mark.parametrize("name", ["tsai-ncc", "tsai-cc"])
def test_undistorted_bias_is_the_exact_ellipse_centre(name):
    """Without distortion the polygon centroid is the centre of the projected ellipse."""
    p = PRESETS[name]
    camera = p.camera.replace(kappa1=0.0)
    radius = 0.25 * p.mask.spacing_mm
    for offset in p.offsets():
        wfm = p.mask.world_from_mask
        camera_from_mask = p.camera_from_world @ make_transform(wfm[:3, :3], wfm[:3, 3] + offset)
        centres = p.mask.points_mask()
        bias, centre_uv, _ = dot_centroid_bias(camera, camera_from_mask, centres, radius)
        exact = np.array([conic_centre(camera, camera_from_mask, c, radius) for c in centres]) - centre_uv
        assert np.abs(bias - exact).max() < 1e-6
        assert np.linalg.norm(bias, axis=1).min() > 1e-3  # perspective alone moves every dot


@pytest.mark.parametrize("kappa1, shift_mm", [(0.0, 0.0), (-5e-3, 12.0)])
def test_centroid_matches_rendered_dot(kappa1, shift_mm):
    """One large dot (78 px across), tilted by 50°, rendered at 8x supersampling: its
    dark-pixel-weighted centroid is the analytic centroid, not the projected centre."""
    camera = CAMERAS["photometrics-star-i"].replace(focal_mm=25.0, cx=100.0, cy=100.0, kappa1=kappa1)
    mask = Mask("circles", 1, 1, 80.0)  # one dot of radius 20 mm
    camera_from_mask = camera_from_mask_looking_at(mask, 450.0, 50.0, 10.0)
    camera_from_mask[:3, 3] += [shift_mm, -0.5 * shift_mm, 0.0]
    bias, centre_uv, area = dot_centroid_bias(camera, camera_from_mask, mask.points_mask(), 20.0)
    analytic = centre_uv[0] + bias[0]
    image, _ = render_view(mask, camera, camera_from_mask, (200, 200), supersample=8, px_per_mm=30.0,
                           background=255)
    weight = 255.0 - image.astype(float)
    v, u = np.mgrid[0:200, 0:200]
    half = 1.5 * np.sqrt(area[0] / np.pi)
    weight *= (np.abs(u - analytic[0]) < half) & (np.abs(v - analytic[1]) < half)
    rendered = np.array([(weight * u).sum(), (weight * v).sum()]) / weight.sum()
    assert np.linalg.norm(bias[0]) > 0.5
    assert np.linalg.norm(rendered - analytic) < 0.05
    assert np.linalg.norm(rendered - centre_uv[0]) > 0.5


# -- crlb ----------------------------------------------------------------------------------

CRLB_ROW_KEYS = {"sigma", "method", "estimates_f", "bound", "trials", "failures", "rot_rmse_rad", "rot_ratio",
                 "rot_angle_rmse_rad", "rot_angle_ratio", "pos_rmse_mm", "pos_ratio", "f_rmse_mm", "f_ratio"}


@pytest.fixture(scope="module")
def crlb_run() -> dict:
    proc = run_study("crlb", "--trials", 5, "--sigmas", "0.5,1", "--seed", 2, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "crlb: tsai-ncc" in proc.stderr and "goal:" in proc.stderr  # the table goes to stderr
    return json.loads(proc.stdout)  # stdout is the JSON alone


def test_crlb_json_structure(crlb_run):
    data = crlb_run
    assert data["study"] == "crlb" and data["preset"] == "tsai-ncc"
    assert data["n_points"] == 168 and data["trials"] == 5 and data["sigmas"] == [0.5, 1.0] and data["seed"] == 2
    assert data["focal_true_mm"] == 70.0 and 1900 < data["distance_mm"] < 2200
    names = [m for m, _ in CRLB_METHODS]
    assert [(r["sigma"], r["method"]) for r in data["rows"]] == [(s, m) for s in (0.5, 1.0) for m in names]
    bounds = {b["sigma"]: b for b in data["bounds"]}
    for r in data["rows"]:
        assert set(r) == CRLB_ROW_KEYS
        assert r["trials"] == 5 and r["failures"] == 0
        assert r["bound"] == ("f free" if r["estimates_f"] else "f known")
        b = bounds[r["sigma"]]["f_free" if r["estimates_f"] else "f_known"]
        assert r["rot_ratio"] == pytest.approx(r["rot_rmse_rad"] / b["rot_rad"])
        assert r["rot_angle_ratio"] == pytest.approx(r["rot_angle_rmse_rad"] / b["rot_angle_rad"])
        assert r["pos_ratio"] == pytest.approx(r["pos_rmse_mm"] / b["pos_mm"])
        if r["estimates_f"]:
            assert r["f_ratio"] == pytest.approx(r["f_rmse_mm"] / b["f_mm"])
        else:
            assert r["f_rmse_mm"] is None and r["f_ratio"] is None
    assert {r["method"] for r in data["rows"] if r["estimates_f"]} == {
        "linear (paper, all pairs)", "linear (sparse pairs)", "refined f free", "calibrateCamera"}
    pairs = [(a["sigma"], tuple(a["methods"])) for a in data["agreement"]]
    assert pairs == [(s, p) for s in (0.5, 1.0) for p in (("refined f fixed", "solvePnP ITERATIVE"),
                                                          ("refined f free", "calibrateCamera"))]
    for a in data["agreement"]:
        assert a["compared"] == 5 and a["max_pose_diff"] == max(a["max_rot_rad"], a["max_trans_rel"])
    assert len(data["goals"]) == 2 and all(isinstance(g["met"], bool) for g in data["goals"])


def test_crlb_bounds_scale_with_sigma_and_knowing_f_helps(crlb_run):
    """The bound is sigma times a fixed matrix; fixing f can only lower the pose bounds."""
    b05, b1 = crlb_run["bounds"]
    for key in ("f_free", "f_known"):
        for q in ("rot_rad", "rot_angle_rad", "pos_mm", "f_mm"):
            if b1[key][q] is not None:
                assert b1[key][q] == pytest.approx(2 * b05[key][q], rel=1e-12)
    for q in ("rot_rad", "rot_angle_rad", "pos_mm"):
        assert b1["f_known"][q] <= b1["f_free"][q]


def test_crlb_target_is_the_centred_8x7x3_grid():
    p, uv, camera, cfw = crlb_target()
    assert p.shape == (168, 3) and camera.kappa1 == 0.0 and camera.focal_mm == 70.0
    np.testing.assert_array_equal(np.unique(p[:, 2]), [0.0, 20.0, 40.0])
    np.testing.assert_array_equal(np.unique(p[:, 0]), 30.0 + 20.0 * np.arange(8))
    np.testing.assert_array_equal(np.unique(p[:, 1]), 40.0 + 20.0 * np.arange(7))
    np.testing.assert_allclose(p[:, :2].mean(axis=0), [100.0, 100.0])
    np.testing.assert_array_equal(cfw, PRESETS["tsai-ncc"].camera_from_world)
    assert np.all((uv > 0) & (uv < [576, 480]))


@pytest.mark.parametrize("start", ["truth", "linear"])
@pytest.mark.parametrize("fix_focal", [False, True])
def test_crlb_equals_the_covariance_refine_reports(fix_focal, start):
    """On exact pixels refine stops at the truth, where its covariance sigma^2 (J^T J)^-1 is the bound:
    started there, or from the linear solution as solve_extrinsics(method="refined") does."""
    from calib import solve_extrinsics
    from calib.extrinsics.refine import refine, uncertainty

    sigma = 0.37
    p, uv, camera, cfw = crlb_target()
    b = crlb_bounds(camera, cfw, p, sigma)["f_known" if fix_focal else "f_free"]
    if start == "truth":
        ref = refine(p, uv, camera, cfw, fix_focal=fix_focal, pixel_sigma=sigma)
        names, cov, u = list(ref.names), ref.covariance, uncertainty(ref)
    else:
        r = solve_extrinsics(p, uv, camera if fix_focal else camera.replace(focal_mm=None), method="refined",
                             fix_focal=fix_focal, pixel_sigma=sigma)
        u = r.uncertainty
        names, cov = u["covariance"]["parameters"], np.array(u["covariance"]["matrix"])
    assert names == b["names"]
    bound = b["covariance"]
    scale = np.sqrt(np.outer(np.diag(bound), np.diag(bound)))
    assert (np.abs(cov - bound) / scale).max() < 1e-6
    np.testing.assert_allclose(u["position_mm"], b["position_sd_mm"], rtol=1e-6)
    assert np.linalg.norm(np.radians(u["rotation_deg"])) == pytest.approx(b["rot_rad"], rel=1e-6)
    assert np.linalg.norm(u["position_mm"]) == pytest.approx(b["pos_mm"], rel=1e-6)
    if not fix_focal:
        assert u["focal_length"] == pytest.approx(b["f_mm"], rel=1e-6)


def test_crlb_from_an_independent_jacobian():
    """The bound from a finite-difference Jacobian of camera.project (not calib.refine's analytic one)."""
    from calib.transforms import matrix_from_rvec, rvec_from_matrix

    p, uv, camera, cfw = crlb_target()
    x = np.concatenate([rvec_from_matrix(cfw[:3, :3]), cfw[:3, 3], [camera.focal_mm]])

    def project(v):
        return camera.project(p @ matrix_from_rvec(v[:3]).T + v[3:6], focal_mm=v[6]).ravel()

    J = np.zeros((2 * len(p), 7))
    for k in range(7):
        h = 1e-6 * max(1.0, abs(x[k]))
        e = np.zeros(7)
        e[k] = h
        J[:, k] = (project(x + e) - project(x - e)) / (2 * h)
    b = crlb_bounds(camera, cfw, p, 1.0)
    for key, cols in (("f_free", 7), ("f_known", 6)):
        cov = np.linalg.inv(J[:, :cols].T @ J[:, :cols])
        bound = b[key]["covariance"]
        scale = np.sqrt(np.outer(np.diag(bound), np.diag(bound)))
        assert (np.abs(cov - bound) / scale).max() < 1e-5, key


def test_centre_and_rotation_jacobians_match_finite_differences():
    from calib.transforms import matrix_from_rvec, rvec_from_matrix

    x = np.array([0.52, 0.03, -0.4, -100.0, -85.0, 2000.0])

    def centre(v):
        return -matrix_from_rvec(v[:3]).T @ v[3:6]

    def log_error(d):
        return rvec_from_matrix(matrix_from_rvec(x[:3] + d) @ matrix_from_rvec(x[:3]).T)

    G = np.zeros((3, 6))
    Jl = np.zeros((3, 3))
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1e-6
        G[:, k] = (centre(x + e) - centre(x - e)) / 2e-6
        if k < 3:
            Jl[:, k] = (log_error(e[:3]) - log_error(-e[:3])) / 2e-6
    np.testing.assert_allclose(centre_jacobian(x), G, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(left_jacobian_so3(x[:3]), Jl, rtol=1e-6, atol=1e-8)


def test_crlb_refined_f_fixed_equals_solvepnp_when_noise_is_tiny():
    """Both are the maximum-likelihood pose with f known: with 1e-6 px of noise they agree to 1e-6."""
    data = crlb(trials=3, sigmas=[1e-6], seed=5)
    agree = {tuple(a["methods"]): a for a in data["agreement"]}
    a = agree["refined f fixed", "solvePnP ITERATIVE"]
    assert a["compared"] == 3 and a["max_pose_diff"] < 1e-6
    assert next(g for g in data["goals"] if "solvePnP" in g["goal"])["met"]


def test_crlb_bad_options():
    assert run_study("crlb", "--sigmas", "0.5,x").returncode == 2
    assert run_study("crlb", "--sigmas", "0").returncode == 2
    proc = run_study("crlb", "--trials", 0)
    assert proc.returncode != 0 and "--trials" in proc.stderr


# -- speed ---------------------------------------------------------------------------------


def test_speed_json_and_table(tmp_path):
    out = tmp_path / "speed.json"
    proc = run_study("speed", "--repeat", 1, "--n-list", "20,50", "--json", out)
    assert proc.returncode == 0, proc.stderr
    assert "speed: per-view solve time" in proc.stdout and f"wrote {out}" in proc.stdout
    data = json.loads(out.read_text())
    assert data["study"] == "speed" and data["repeat"] == 1 and data["n_list"] == [20, 50]
    assert [(r["n_points"], r["method"]) for r in data["rows"]] == [(n, m) for n in (20, 50) for m in SPEED_METHODS]
    ms = {(r["n_points"], r["method"]): r["ms"] for r in data["rows"]}
    for r in data["rows"]:
        assert r["ms"] > 0 and r["calls_per_sample"] >= 1
        assert r["rot_err_deg"] is not None and r["trans_err_rel"] is not None  # every method solved the view
    for q in data["ratios"]:
        n = q["n_points"]
        assert q["refined_over_solvepnp"] == pytest.approx(ms[n, "calib refined f free"] / ms[n, "solvePnP ITERATIVE"])
        assert q["refined_over_calibrate"] == pytest.approx(ms[n, "calib refined f free"] / ms[n, "calibrateCamera"])
    g = data["growth"]
    assert (g["from_n"], g["to_n"]) == (20, 50)  # 150 and 1000 are not both in the list
    for m in SPEED_METHODS:
        assert g["exponents"][m] == pytest.approx(np.log(ms[50, m] / ms[20, m]) / np.log(50 / 20))
    assert [goal["met"] for goal in data["goals"] if "N = 150" in goal["goal"]] == [None] * 3  # not measured
    assert data["planar"]["n_points"] == 2000 and data["planar"]["fixed_over_solvepnp"] == pytest.approx(
        data["planar"]["ms"]["calib refined f fixed"] / data["planar"]["ms"]["solvePnP ITERATIVE"])
    assert data["startup"]["runs"] == 10 and data["startup"]["ratio"] == pytest.approx(
        data["startup"]["help_s"] / data["startup"]["import_cv2_numpy_s"])
    assert [goal["met"] is not None for goal in data["goals"] if "N = 150" not in goal["goal"]] == [True, True]
    assert set(data["load_average"]) == {"before", "after"}
    assert data["threads"] == 1 and isinstance(data["blas_limited"], list)  # the default: every method on one core


def test_speed_json_to_stdout_and_bad_options():
    proc = run_study("speed", "--repeat", 1, "--n-list", "20", "--threads", 0, "--planar-n", 0, "--startup-runs", 0,
                     "--json", "-")
    assert proc.returncode == 0, proc.stderr
    assert "speed: per-view solve time" in proc.stderr and "threads: the libraries' own settings" in proc.stderr
    data = json.loads(proc.stdout)
    assert data["threads"] is None and data["blas_limited"] == []
    assert data["planar"] is None and data["startup"] is None
    assert data["growth"]["exponents"] == {m: None for m in SPEED_METHODS}  # one N: no slope
    assert run_study("speed", "--threads", -1).returncode != 0
    assert run_study("speed", "--n-list", "20,x").returncode == 2
    proc = run_study("speed", "--repeat", 0)
    assert proc.returncode != 0 and "--repeat" in proc.stderr


def test_robust_study_structure_and_inliers():
    import json as _json
    import subprocess as _sp
    import sys as _sys
    proc = _sp.run([_sys.executable, "-m", "calib_synth.study", "robust", "--trials", "2", "--fractions", "0.3",
                    "--json", "-"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = _json.loads(proc.stdout)["rows"]
    assert {r["method"] for r in rows} == {"calib robust refined", "cv2.solvePnPRansac"}
    ours = next(r for r in rows if r["method"] == "calib robust refined")
    assert ours["inlier_agreement"] >= 0.98 and ours["rot_err_deg_max"] < 0.5
