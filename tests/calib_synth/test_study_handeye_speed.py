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
                           "--repeat", "1", "--json", "-"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "handeye-speed" and data["k_list"] == [6, 8] and data["repeat"] == 1
    assert data["mounts"] == ["eye-in-hand", "eye-to-hand"] and data["robot_levels"] == [[0.0, 0.0], [0.02, 0.2]]
    assert [(r["mount"], r["robot_noise"], r["stations"]) for r in data["rows"]] == [
        (m, n, k) for m in data["mounts"] for n in data["robot_levels"] for k in (6, 8)]
    for r in data["rows"]:
        assert r["calib_s"] > 0 and r["opencv_s"] > 0
        assert math.isclose(r["ratio"], r["calib_s"] / r["opencv_s"]) and r["calib_cpu_s"] > 0
        assert r["robot_model"] in ("exact", "exact+robot", "estimated")
        # both solved the cell: far less than a few degrees and a few cm off
        assert r["calib_rot_deg"] < 2.0 and r["calib_trans_mm"] < 30.0
        assert r["opencv_rot_deg"] < 2.0 and r["opencv_trans_mm"] < 30.0
    g = data["growth"][0]
    assert (g["from_k"], g["to_k"]) == (6, 8) and len(data["growth"]) == 4
    assert math.isclose(g["calib"], math.log(data["rows"][1]["calib_s"] / data["rows"][0]["calib_s"]) / math.log(8 / 6))
    assert [goal["met"] for goal in data["goals"]] == [None] * 4  # K = 25 and 214 not measured
    assert "| eye-to-hand | 0.02, 0.2 | 6 |" in proc.stderr and "growth exponent K = 6 to 8" in proc.stderr


def test_growth_exponent_and_the_opencv_pipeline():
    assert growth_exponent([100, 300], {100: 1.0, 300: 9.0}) == 2.0
    assert growth_exponent([30, 100, 300], {30: 5.0, 100: 1.0, 300: 3.0}) == 1.0  # the two largest, not 30
    assert growth_exponent([30], {30: 1.0}) is None
    for eye_in_hand in (True, False):
        cell = make_cell(np.random.default_rng(0), 8, eye_in_hand=eye_in_hand)
        rot, trans = hand_eye_errors(opencv_pipeline(cell, cell.views(0.0)), cell.X)
        assert rot < 1e-6 and trans < 1e-4  # noise-free: solvePnP and TSAI recover the truth
