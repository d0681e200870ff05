"""The ``scale`` study with small settings, as a real subprocess: its rows, the before/after
runs (here both this checkout), the skip rule of the older code's all-pairs cases, and the
growth exponent. No test asserts a time."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from calib_synth.studies.scale import CASES, MC_LINES_PER_POINT

REPO = Path(__file__).resolve().parents[2]


def test_scale_rows_before_and_after(tmp_path):
    out = tmp_path / "scale.json"
    args = ["scale", "--n", "40,90", "--views", "4,8", "--trials", 2, "--mc-n", 40, "--repeat", 1, "--before", REPO,
            "--before-max-lines", 2000, "--json", out]
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "linear method: 1500 mm box" in proc.stdout and f"wrote {out}" in proc.stdout
    data = json.loads(out.read_text())
    rows = {(r["n"], r["case"], r["code"]): r for r in data["linear"]}
    assert set(rows) == {(n, c, code) for n in (40, 90) for c, _ in CASES for code in ("after", "before")}
    for (n, case, code), r in rows.items():
        if code == "before" and n == 90 and case.startswith("linear"):  # 4005 lines > 2000: not run
            assert "skipped" in r and "s" not in r
            continue
        assert r["s"] > 0 and r["peak_mb"] > 0 and r["traced_mb"] > 0
        assert r["centre_over_bound"] == pytest.approx(r["centre_mm"] / r["centre_bound_mm"])
        if case.startswith("linear"):
            assert r["lines"] == n * (n - 1) // 2  # the default is all pairs up to 1000 points
        if code == "before":  # the same code: the same numbers
            after = rows[n, case, "after"]
            assert (r["lines"], r["centre_mm"]) == (after["lines"], after["centre_mm"])
    acc = data["accuracy"]
    assert [r["method"] for r in acc["rows"]] == [f"linear, {k} per point" for k in MC_LINES_PER_POINT] + \
        ["linear, all pairs", "refined"]
    assert all(r["over_bound"] == pytest.approx(r["centre_rmse_mm"] / acc["centre_bound_mm"]) for r in acc["rows"])
    t = {(r["views"], r["code"]): r["s"] for r in data["intrinsics"]}
    assert set(t) == {(k, code) for k in (4, 8) for code in ("after", "before")}
    assert data["intrinsics_exponent"]["after"] == pytest.approx(math.log(t[8, "after"] / t[4, "after"]) / math.log(2))
    assert [g["met"] for g in data["goals"][:2]] == [None, None]  # 10,000 points not run


def test_scale_bad_options():
    for args in (["--trials", "-1"], ["--n", "3"], ["--before", "/nonexistent-calib"], ["--repeat", "0"]):
        proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "scale", *args], cwd=REPO,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode != 0 and proc.stderr.strip(), args
