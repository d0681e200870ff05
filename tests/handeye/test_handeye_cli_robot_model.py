"""``calib handeye --robot-model auto|exact|estimated`` and ``--robot-sigma``: each reaches its robot
model of :func:`calib.calibrate_hand_eye`, with the same numbers as the API on the same detections,
and the CLI's warnings speak the CLI's words."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from badinput import EXIT_USAGE, check_clean_failure, run_calib

import calib
from calib.cli.handeye import in_cli_words
from calib.handeye import calibrate_hand_eye
from calib.io import load_robot_poses
from calib.targets.detection import detect_file

CHARUCO = Path(__file__).parents[1] / "data" / "images" / "rosi_charuco"
IMAGES = sorted(CHARUCO.glob("*.jpg"), key=lambda p: int(p.stem))
COMMON = ["handeye", "--camera", CHARUCO / "camera.yaml", "--mask", CHARUCO / "mask.yaml", "--robot",
          CHARUCO / "poses.csv", "--robot-units", "m", "--eye-to-hand", *IMAGES]


@pytest.fixture(scope="module")
def api_inputs():
    camera, mask = calib.load_camera(CHARUCO / "camera.yaml"), calib.load_mask(CHARUCO / "mask.yaml")
    poses = load_robot_poses(CHARUCO / "poses.csv", "m")
    dets = [detect_file(p, mask) for p in IMAGES]
    return [poses[p.name] for p in IMAGES], [(d.p_mask, d.uv_px) for d in dets], camera


def cli_json(tmp_path, *options):
    out = tmp_path / "he.json"
    proc = run_calib(*COMMON, *options, "--json", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text()), proc.stderr


@pytest.mark.parametrize("options, api, kind", [
    (["--robot-model", "exact"], {"robot_model": "exact"}, "exact"),
    (["--robot-model", "estimated"], {"robot_model": "estimated"}, "estimated"),
    (["--robot-model", "auto"], {}, None),
    (["--robot-sigma", "0.05,0.5"], {"robot_sigma": (0.05, 0.5)}, "given"),
    (["--robot-model", "estimated", "--robot-sigma", "0.05,0.5"], {"robot_sigma": (0.05, 0.5)}, "given"),
])
def test_each_robot_model_is_the_api_s(tmp_path, api_inputs, options, api, kind):
    """The CLI's result is the API's for the same robot model: the transform to 1e-12 (the same
    detections, the same arithmetic), the model's name and the estimated robot-pose σ."""
    B, views, camera = api_inputs
    ref = calibrate_hand_eye(B, views, camera, eye_to_hand=True, **api)
    got, stderr = cli_json(tmp_path, *options)
    assert got["robot_model"] == ref.robot_model == (kind or ref.robot_model)
    np.testing.assert_allclose(got["world_from_camera"], ref.world_from_camera, rtol=0, atol=1e-9)
    assert got["rms_px"] == pytest.approx(ref.rms_px, rel=1e-12)
    assert got["validation"]["robot_sigma"] == pytest.approx(ref.validation["robot_sigma"], rel=1e-12)
    if ref.robot_model in ("estimated", "given"):  # each station's pose corrected
        assert all(s["robot_correction_mm"] > 0 for s in got["stations"])
    for w in ref.warnings:  # every API warning, in the CLI's words
        assert f"calib: warning: {in_cli_words(w)}" in stderr
    assert "robot_model=" not in stderr and "fix_focal=" not in stderr


def test_robot_exact_is_robot_model_exact(tmp_path):
    a, _ = cli_json(tmp_path, "--robot-exact")
    b, _ = cli_json(tmp_path, "--robot-model", "exact")
    assert a["robot_model"] == "exact" and a["world_from_camera"] == b["world_from_camera"]
    assert a["uncertainty"] == b["uncertainty"]


def test_warnings_in_cli_words():
    """The API's argument names become the CLI's options; nothing else changes but the spacing."""
    assert in_cli_words("keep f (fix_focal=True);\n  the default robot_model='auto' keeps it") == \
        "keep f (--fix-focal); the default --robot-model auto keeps it"
    assert in_cli_words("rms 3 px over 2× the median") == "rms 3 px over 2× the median"


@pytest.mark.parametrize("options, names, problem", [
    (["--robot-model", "mapped"], "--robot-model", "invalid choice.*'mapped'"),
    (["--robot-model", "exact", "--robot-sigma", "0.02,0.2"], "--robot-model exact", "cannot be combined"),
    (["--robot-model", "auto", "--robot-sigma", "0.02,0.2"], "--robot-model auto", "cannot be combined"),
    (["--robot-model", "estimated", "--robot-exact"], "--robot-exact", "give one of them"),
    (["--robot-model", "estimated", "--robot-sigma", "0.02"], "--robot-sigma", "two numbers > 0"),
    (["--robot-sigma", "0.02,-1"], "--robot-sigma", "two numbers > 0"),
])
def test_bad_robot_model_options(tmp_path, options, names, problem):
    """One line naming the option, exit 2, nothing written, before any image is read."""
    out = tmp_path / "he.json"
    inputs = [CHARUCO / "camera.yaml", CHARUCO / "mask.yaml", CHARUCO / "poses.csv", *IMAGES]
    check_clean_failure([*COMMON, *options, "--json", out], cwd=tmp_path, code=EXIT_USAGE, names=names,
                        problem=problem, inputs=inputs, outputs=[out])
