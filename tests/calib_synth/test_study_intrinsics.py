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
