"""The handeye-speed study (calib_synth.studies.handeye_speed): its structure, with tiny settings.
No test asserts a time or a ratio of times: they depend on the machine."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from calib_synth.cell import make_cell
from calib_synth.studies.handeye import hand_eye_errors
from calib_synth.studies.handeye_speed import growth_exponent, opencv_pipeline

REPO = Path(__file__).resolve().parents[2]


def test_handeye_speed_runs_and_reports_every_k():
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "handeye-speed", "--k-list", "8,6",
                           "--repeat", "1", "--json", "-"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "handeye-speed" and data["k_list"] == [6, 8] and data["repeat"] == 1
    assert [r["stations"] for r in data["rows"]] == [6, 8]
    for r in data["rows"]:
        assert r["calib_s"] > 0 and r["opencv_s"] > 0
        assert math.isclose(r["ratio"], r["calib_s"] / r["opencv_s"])
        # both solved the cell: 0.3 px of noise leaves far less than a degree and a few mm
        assert r["calib_rot_deg"] < 1.0 and r["calib_trans_mm"] < 10.0
        assert r["opencv_rot_deg"] < 1.0 and r["opencv_trans_mm"] < 10.0
    g = data["growth"]
    assert (g["from_k"], g["to_k"]) == (6, 8)
    assert math.isclose(g["calib"], math.log(data["rows"][1]["calib_s"] / data["rows"][0]["calib_s"]) / math.log(8 / 6))
    assert [goal["met"] for goal in data["goals"]] == [None, None]  # K = 100 and 300 not measured
    assert "| 6 |" in proc.stderr and "growth exponent K = 6 to 8" in proc.stderr


def test_growth_exponent_and_the_opencv_pipeline():
    assert growth_exponent([100, 300], {100: 1.0, 300: 9.0}) == 2.0
    assert growth_exponent([30, 100, 300], {30: 5.0, 100: 1.0, 300: 3.0}) == 1.0  # 100 to 300, not 30
    assert growth_exponent([30], {30: 1.0}) is None
    cell = make_cell(np.random.default_rng(0), 8)
    rot, trans = hand_eye_errors(opencv_pipeline(cell, cell.views(0.0)), cell.X)
    assert rot < 1e-6 and trans < 1e-4  # noise-free: solvePnP and TSAI recover the truth
