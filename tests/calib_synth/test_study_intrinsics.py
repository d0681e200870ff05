"""The intrinsics study (calib_synth.studies.intrinsics): its structure, with tiny settings. No test
asserts a time or a ratio of times: they depend on the machine."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_intrinsics_study_runs_and_both_methods_reach_the_same_minimum():
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "intrinsics", "--views", "6,10", "--repeat", "1",
                           "--json", "-"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "intrinsics" and [r["views"] for r in data["rows"]] == [6, 10]
    for r in data["rows"]:
        assert r["points"] == 54 * r["views"]
        assert math.isclose(r["ratio"], r["ms"]["calib"] / r["ms"]["calibrateCamera"])
        # the same points (float32) and the same model: the same minimum
        assert r["max_difference_sigma"] < 1e-2
        assert abs(r["rms_px"]["calib"] - r["rms_px"]["calibrateCamera"]) < 1e-7
        assert 0.35 < r["rms_px"]["calib"] < 0.5  # 0.3 px per axis: about 0.42 px
    e = data["growth_exponent"]["calib"]
    lo, hi = data["rows"]
    assert math.isclose(e, math.log(hi["ms"]["calib"] / lo["ms"]["calib"]) / math.log(10 / 6))
    assert [g["met"] for g in data["goals"]] == [None]  # 20 views not measured
    assert "growth exponent calib" in proc.stderr


def test_intrinsics_warp_study_recovers_the_bend_and_counts_false_rejections(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "intrinsics-warp", "--views", "8", "--trials",
                           "4", "--real", str(tmp_path), "--json", "-"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    (row,) = data["rows"]
    assert row["views"] == 8 and row["points"] == 8 * 63 and data["real"] == []  # no set in the empty folder
    assert row["exact_warp_error_mm"] < 1e-9 and row["exact_relative_error"] < 1e-9
    assert set(row["rmse_over_crlb"]) == {"warp_x", "warp_y", "fx", "fy", "cx", "cy"}
    assert all(v > 0 for v in row["crlb"].values()) and 0 <= row["false_rejections"] <= row["points"] * 4
    assert data["goals"][0]["met"] is True
    assert "RMSE/CRLB" in proc.stderr
    bad = subprocess.run([sys.executable, "-m", "calib_synth.study", "intrinsics-warp", "--bow", "1"], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "--bow" in bad.stderr and "Traceback" not in bad.stderr


def test_intrinsics_sigma_study_on_the_left_photos_and_a_small_monte_carlo():
    """The real-set row with calib's defaults (board warp, outliers dropped): every route's σ, the
    refitted jackknife over each, CR3 the default and within 0.5-2; and the Monte Carlo rows."""
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "intrinsics-sigma", "--sets", "opencv_left",
                           "--trials", "3", "--views", "10", "--json", "-"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    (row,) = data["real"]
    assert row["set"] == "opencv_left" and row["n_views"] == 13 and row["default"] == "cr3"
    assert set(row["ratio"]) == {"iid", "cr2", "cr3", "vc"}
    for route, ratios in row["ratio"].items():
        for n, r in ratios.items():
            assert math.isclose(r, row["jackknife"][n] / row["sigma"][route][n], rel_tol=1e-12)
    assert all(0.5 <= r <= 2 for r in row["ratio"]["cr3"].values()), row["ratio"]
    assert [r["scenario"] for r in data["monte_carlo"]] == ["iid", "bent", "bent-per-view", "view-error"]
    assert all(r["trials"] == 3 and set(r["ratio_cr3"]) == {"fx", "fy", "cx", "cy"} for r in data["monte_carlo"])
