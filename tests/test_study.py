"""The studies of ``python -m synth.study`` (points, ellipse-bias): run as real subprocesses
with small settings, and checked on the facts that hold whatever the noise; the dot-centroid
helper is checked in-process against geometry and against a rendered dot."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calib.masks import Mask
from calib.transforms import make_transform
from synth.presets import PRESETS
from synth.render import camera_from_mask_looking_at, render_view
from synth.scenes import CAMERAS
from synth.study import dot_centroid_bias

REPO = Path(__file__).resolve().parent.parent
ERRORS = ("rot_err_deg", "pos_err_rel", "f_err_rel")
ROW_KEYS = {"n_points", "method", "draws", "determined", "coplanar", "coplanar_determined",
            *ERRORS, *(k + "_p90" for k in ERRORS)}


def run_study(*args, cwd: Path = REPO, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m synth.study ARGS``."""
    return subprocess.run([sys.executable, "-m", "synth.study", *map(str, args)], cwd=cwd,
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


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is not None, reason="matplotlib is installed")
def test_points_plot_without_matplotlib_is_a_one_line_error(tmp_path):
    png = tmp_path / "points.png"
    proc = run_study("points", "--draws", 1, "--n-list", "6", "--plot", png)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synth.study: error:") and "matplotlib" in lines[0]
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
