"""The bad-input corpus: hand-eye options (``calib handeye``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from badinput import EXIT_USAGE, check_clean_failure

ROSI = Path(__file__).resolve().parents[1] / "data" / "images" / "rosi_10x10"


@pytest.mark.parametrize("options, names, problem", [
    (["--fix-focal", "--estimate", "f"], "--estimate f", "contradict"),
    (["--estimate", "f,zoom"], "--estimate", "cannot estimate 'zoom'"),
    (["--robot-sigma", "0.02,0.2", "--robot-exact"], "--robot-exact", "not both"),
])
def test_contradictory_or_unknown_handeye_options(tmp_path, options, names, problem):
    out = tmp_path / "he.json"
    inputs = [ROSI / "camera.yaml", ROSI / "mask.yaml", ROSI / "poses.csv", ROSI / "0.png", ROSI / "1.png",
              ROSI / "2.png"]
    check_clean_failure(["handeye", "--camera", inputs[0], "--mask", inputs[1], "--robot", inputs[2],
                         "--robot-units", "m", *inputs[3:], *options, "--json", out],
                        cwd=tmp_path, code=EXIT_USAGE, names=names, problem=problem, inputs=inputs, outputs=[out])
