"""End-to-end tests of ``samples/handeye_setup.py``, the robot hand-eye setup sample,
run as a real subprocess on both backends (simulated cell, controller-export CSV).

Contract (the script's docstring and --help): exit 0 on success; one line
``handeye_setup: error: ...`` on stderr and a non-zero exit on a bad argument or input,
with no output written; ``handeye.json`` (HandEyeResult.to_dict() plus ``validation``,
``skipped`` and, in simulation, the truth under ``simulation``) and an easy_handeye-style
``handeye.yaml`` in --out.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
SCRIPT = REPO / "samples" / "handeye_setup.py"
ROSI = TESTS / "data" / "images" / "rosi_10x10"
ROSI_ARGS = ("--robot", ROSI / "poses.csv", "--camera", ROSI / "camera.yaml",
             "--mask", ROSI / "mask.yaml", "--robot-units", "m", "--fix-focal")
ROSI_IMAGES = tuple(ROSI / f"{k}.png" for k in range(15))


def run_script(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], check=False, cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def angle_deg(A, B) -> float:
    R = np.asarray(A)[:3, :3].T @ np.asarray(B)[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def outputs(out: Path) -> tuple[dict, dict]:
    """The two result files, which must be all that the run left in ``out``."""
    assert sorted(p.name for p in out.iterdir()) == ["handeye.json", "handeye.yaml"]  # no temporaries
    return json.loads((out / "handeye.json").read_text()), yaml.safe_load((out / "handeye.yaml").read_text())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "out"
    proc = run_script("--simulate", "--stations", 5, "--holdout", 2, "--seed", 0, "--out", out)
    return proc, out


def test_simulation_runs_and_writes_both_files(simulated):
    proc, out = simulated
    assert proc.returncode == 0, proc.stderr
    for step in ("1. plan stations", "2. capture", "3. calibrate", "4. validate", "5. write"):
        assert f"== {step}" in proc.stdout
    assert f"wrote {out / 'handeye.json'}" in proc.stdout and f"wrote {out / 'handeye.yaml'}" in proc.stdout
    data, easy = outputs(out)
    assert data["eye_in_hand"] and not data["mask_known"] and data["n_stations"] == 5
    assert easy["eye_on_hand"] is True
    t = easy["transformation"]
    assert np.allclose([t["x"], t["y"], t["z"]], np.array(data["flange_from_camera"])[:3, 3] / 1000.0)
    assert np.isclose(np.linalg.norm([t["qx"], t["qy"], t["qz"], t["qw"]]), 1.0)


def test_simulation_recovers_the_true_hand_eye_transform(simulated):
    _, out = simulated
    data, _ = outputs(out)
    truth = data["simulation"]
    X, X_true = np.array(data["flange_from_camera"]), np.array(truth["flange_from_camera"])
    Y, Y_true = np.array(data["world_from_mask"]), np.array(truth["world_from_mask"])
    # measured over seeds 0-5 with these options: up to 0.03 deg and 0.32 mm (robot noise 0.02 deg / 0.1 mm)
    assert angle_deg(X, X_true) < 0.2
    assert np.linalg.norm(X[:3, 3] - X_true[:3, 3]) < 2.0
    assert angle_deg(Y, Y_true) < 0.2 and np.linalg.norm(Y[:3, 3] - Y_true[:3, 3]) < 2.0
    assert truth["flange_from_camera_error"]["rotation_deg"] == pytest.approx(angle_deg(X, X_true), abs=1e-6)
    # the CAD value the stations were planned with is far worse than the calibration
    assert angle_deg(np.array(truth["cad_flange_from_camera"]), X_true) > 5 * angle_deg(X, X_true)


def test_simulation_validates_on_held_out_stations(simulated):
    _, out = simulated
    data, _ = outputs(out)
    v = data["validation"]
    calibrated = {s["name"] for s in data["stations"]}
    assert len(v["stations"]) == 2 and not calibrated & {s["station"] for s in v["stations"]}
    # held-out rms is the robot noise seen through the chain (1.5 px here, 0.7-2.7 px over seeds 0-5)
    assert 0 < v["rms_px"] < 5.0
    assert v["rotation_deg_max"] < 0.3 and v["translation_mm_max"] < 3.0
    for s in v["stations"]:
        assert s["truth"]["rotation_deg"] < 0.3 and s["truth"]["translation_mm"] < 3.0


def test_simulation_with_the_mask_pose_known_uses_cartesian_stations(tmp_path):
    out = tmp_path / "out"
    proc = run_script("--simulate", "--mask-known", "--stations", 5, "--holdout", 1, "--seed", 1, "--out", out)
    assert proc.returncode == 0, proc.stderr
    data, _ = outputs(out)
    assert data["mask_known"] and data["initialisation"] == "cartesian" and data["cartesian_groups"]
    X, X_true = np.array(data["flange_from_camera"]), np.array(data["simulation"]["flange_from_camera"])
    assert angle_deg(X, X_true) < 0.2 and np.linalg.norm(X[:3, 3] - X_true[:3, 3]) < 2.0
    assert np.allclose(data["world_from_mask"], data["simulation"]["world_from_mask"])


def test_csv_backend_on_the_real_rosi_set(tmp_path):
    out = tmp_path / "out"
    proc = run_script(*ROSI_ARGS, "--holdout", 3, "--out", out, *ROSI_IMAGES)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    data, easy = outputs(out)
    assert "simulation" not in data and not data["mask_known"] and data["n_stations"] == 12
    assert [s["station"] for s in data["validation"]["stations"]] == ["4.png", "7.png", "10.png"]
    # measured: calibration rms 2.0 px, held-out rms 1.7 px (a Kinect on an industrial robot)
    assert np.isfinite(data["validation"]["rms_px"]) and data["validation"]["rms_px"] < 4.0
    assert data["rms_px"] < 4.0
    # the camera sits some 100 mm out on the wrist, its axis along the flange z axis
    X = np.array(data["flange_from_camera"])
    assert 50 < np.linalg.norm(X[:3, 3]) < 200 and X[2, 2] > 0.99
    assert easy["transformation"]["z"] == pytest.approx(X[2, 3] / 1000.0)


def test_csv_station_without_a_mask_or_image_is_reported_and_skipped(tmp_path):
    images = tmp_path / "images"
    shutil.copytree(ROSI, images, ignore=shutil.ignore_patterns("poses"))
    cv2.imwrite(str(images / "1.png"), np.full((480, 640), 128, np.uint8))  # no mask in view
    (images / "2.png").unlink()
    out = tmp_path / "out"
    proc = run_script(*ROSI_ARGS, "--holdout", 2, "--out", out, *(images / p.name for p in ROSI_IMAGES))
    assert proc.returncode == 0, proc.stderr
    assert "1.png" in proc.stdout and "skipped" in proc.stdout
    data, _ = outputs(out)
    assert [s["station"] for s in data["skipped"]] == ["1.png", "2.png"]
    assert data["n_stations"] == 11


def test_missing_csv_is_a_one_line_error_without_output(tmp_path):
    out = tmp_path / "out"
    missing = tmp_path / "nope.csv"
    proc = run_script("--robot", missing, *ROSI_ARGS[2:], "--out", out)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handeye_setup: error: ") and "nope.csv" in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()


@pytest.mark.parametrize("args, what", [(("--robot", ROSI / "poses.csv"), "--camera"),
                                        (("--holdout", "-1"), "--holdout"),
                                        ((ROSI / "0.png",), "IMAGE arguments need --robot"),
                                        (("--eye-to-hand",), "--eye-to-hand needs --robot"),
                                        (("--json", "-"), "--json takes a file"),
                                        (("--robot-sigma", "0.1"), "--robot-sigma")])
def test_bad_options_are_one_line_usage_errors(tmp_path, args, what):
    proc = run_script(*args, "--out", tmp_path / "out")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handeye_setup: error: ") and what in lines[0]
    assert not (tmp_path / "out").exists()


def test_help_shows_examples():
    proc = run_script("--help")
    assert proc.returncode == 0
    assert "examples:" in proc.stdout and "--simulate" in proc.stdout and "--robot" in proc.stdout
    for option in ("--camera", "--mask", "--robot", "--robot-units", "--robot-rotation", "--json", "--yaml",
                   "--eye-to-hand", "--fix-focal", "--estimate", "IMAGE"):
        assert option in proc.stdout


def test_options_match_calib_handeye():
    """Every option the sample shares with ``calib handeye`` is spelled the same: both helps
    list them."""
    sample = run_script("--help").stdout
    handeye = subprocess.run([sys.executable, "-m", "calib.cli", "handeye", "--help"], capture_output=True,
                             text=True, cwd=REPO).stdout
    for option in ("--camera", "--mask", "--robot", "--robot-units", "--robot-rotation", "--json", "--yaml",
                   "--eye-to-hand", "--fix-focal", "--estimate", "IMAGE"):
        assert option in sample and option in handeye, option


def test_the_old_csv_and_images_options_are_refused(tmp_path):
    """--csv and --images DIR, the spellings of --robot and of the images before calib handeye's
    options, are usage errors."""
    for old in (["--csv", ROSI / "poses.csv"], ["--robot", ROSI / "poses.csv", "--images", ROSI]):
        proc = run_script(*old, *ROSI_ARGS[2:], "--holdout", 0, "--out", tmp_path / "out")
        assert proc.returncode == 2 and "unrecognized arguments" in proc.stderr and "Traceback" not in proc.stderr
        assert not (tmp_path / "out").exists()


def test_json_and_yaml_files(tmp_path):
    """--json and --yaml write those files (and nothing into handeye_out/)."""
    proc = run_script(*ROSI_ARGS, "--holdout", 0, "--json", tmp_path / "he.json", "--yaml", tmp_path / "he.yaml",
                      *ROSI_IMAGES[::2])
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["he.json", "he.yaml"]
    data = json.loads((tmp_path / "he.json").read_text())
    assert data["n_stations"] == 8 and set(data["hand_eye"]["euler_zyx_deg"]) == {"tilt", "swing", "spin"}
    assert not (REPO / "handeye_out").exists()


def test_csv_rotation_form_is_passed_to_the_reader(tmp_path):
    """A UR-style export (x,y,z,rx,ry,rz rotation vectors) needs --robot-rotation rotvec, as in
    calib handeye: without it the sample refuses the ambiguous header in one line; with it the
    run reads the same poses as the quaternion file and succeeds."""
    from calib.io import load_robot_poses
    from calib.transforms import rvec_from_matrix

    poses = load_robot_poses(ROSI / "poses.csv", "m")
    rows = ["image,x,y,z,rx,ry,rz"]
    for name, B in poses.items():
        x, y, z = B[:3, 3] / 1000.0
        rx, ry, rz = rvec_from_matrix(B[:3, :3])
        rows.append(",".join([name, *(repr(float(v)) for v in (x, y, z, rx, ry, rz))]))
    ur = tmp_path / "ur.csv"
    ur.write_text("\n".join(rows) + "\n")
    args = [a if a != ROSI / "poses.csv" else ur for a in ROSI_ARGS] + list(ROSI_IMAGES)
    refused = run_script(*args, "--out", tmp_path / "a")
    assert refused.returncode != 0 and "--robot-rotation" in refused.stderr
    assert "Traceback" not in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    ok = run_script(*args, "--robot-rotation", "rotvec", "--out", tmp_path / "b")
    assert ok.returncode == 0, ok.stderr
    B_ur = load_robot_poses(ur, "m", "rotvec")
    assert max(np.abs(B_ur[k] - poses[k]).max() for k in poses) < 1e-9
