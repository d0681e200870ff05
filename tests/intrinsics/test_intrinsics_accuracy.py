"""The intrinsics-accuracy study, fast: few trials, fixed seed, bounds that a factor-2 error in the
solver's σ, the projection σ or the bound would break."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calib_synth.studies.intrinsics_accuracy import run_case

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("model, target", [("opencv", "planar"), ("tsai", "non-coplanar")])
def test_noise_free_and_monte_carlo(model, target):
    case = run_case(model, target, 10, 40, 0.3, np.random.default_rng(11))
    assert case["trials"] == 40 and case["failed_trials"] == 0
    assert case["noise_free_max_relative_error"] <= 1e-9
    params = case["parameters"].values()
    crlb = np.array([p["rmse_over_crlb"] for p in params])
    ratio = np.array([p["observed_over_predicted"] for p in params]
                     + [p["observed_over_predicted"] for p in case["projection"].values()])
    # 40 trials: a σ is known to about 11%; each ratio within 0.6-1.6, their mean within 0.8-1.25
    assert crlb.max() <= 1.6 and 0.8 <= crlb.mean() <= 1.25, crlb
    assert 0.6 <= ratio.min() and ratio.max() <= 1.6, ratio
    assert 0.8 <= ratio.mean() <= 1.25, ratio
    # the RMSE is the bound's, not the solver's own σ: the two agree at the truth (to the noise)
    for p in params:
        assert p["predicted_sigma"] == pytest.approx(p["crlb"], rel=0.15)
    proj = case["projection"]
    assert proj["corner"]["predicted_sigma_px"] > proj["centre"]["predicted_sigma_px"] > 0


def test_the_study_command(tmp_path):
    out = tmp_path / "acc.json"
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "intrinsics-accuracy", "--trials", "3",
                           "--views", "3", "--json", str(out)], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert [(c["model"], c["target"], c["views"]) for c in data["cases"]] == [
        ("opencv", "planar", 3), ("opencv", "non-coplanar", 3), ("tsai", "planar", 3), ("tsai", "non-coplanar", 3)]
    assert data["cases"][2]["names"] == ["f", "cx", "cy", "kappa1"]
    assert all(c["noise_free_max_relative_error"] <= 1e-9 for c in data["cases"])
    assert "goal: noise-free: every intrinsic within 1e-09 relative: met" in proc.stdout
    assert proc.stdout.count("goal: ") == 3 and f"wrote {out}" in proc.stdout
