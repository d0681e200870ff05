"""``python -m synth.study handeye`` and ``cartesian``: structure and the facts that hold for
any seed (small runs; the full tables are in the README)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def run_study(*args):
    return subprocess.run([sys.executable, "-m", "synth.study", *map(str, args)], cwd=REPO, capture_output=True,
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
