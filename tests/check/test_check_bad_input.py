"""Bad input of ``calib check`` and of ``--work-point``: one line each, nothing written."""

from __future__ import annotations

import json

import pytest
from badinput import EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib


@pytest.fixture(scope="module")
def calibration(cell_files, tmp_path_factory):
    f = cell_files
    out = tmp_path_factory.mktemp("cal") / "he.json"
    proc = run_calib("handeye", "--camera", f["camera"], "--robot", f["poses"], "--points", *f["cal"], "--json", out,
                     cwd=out.parent)
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_check_with_fewer_than_3_stations(cell_files, calibration, tmp_path):
    f = cell_files
    out = tmp_path / "ck.json"
    check_clean_failure(["check", "--calibration", calibration, "--camera", f["camera"], "--robot", f["poses"],
                         "--points", *f["new"][:2], "--json", out], cwd=tmp_path, code=EXIT_USAGE,
                        names="3 new stations", problem="got 2", inputs=[calibration, *f["new"][:2]], outputs=[out])


@pytest.mark.parametrize("options, names, problem", [
    (["--work-point", "0,0,100", "--work-point-frame", "world"], "--work-point-frame world",
     "eye-in-hand camera .* flange frame"),
    (["--work-point", "0,0"], "--work-point", "three numbers"),
    (["--work-point", "0,0,x"], "--work-point", "three numbers"),
    (["--work-point-frame", "flange"], "--work-point-frame", "needs --work-point"),
    (["--workspace=0,0,0,1,1,1"], "--plot", "go together"),
])
def test_a_work_point_with_the_wrong_frame_or_form(cell_files, calibration, tmp_path, options, names, problem):
    f = cell_files
    out = tmp_path / "ck.json"
    check_clean_failure(["check", "--calibration", calibration, "--camera", f["camera"], "--robot", f["poses"],
                         "--points", *f["new"], *options, "--json", out], cwd=tmp_path, code=EXIT_USAGE,
                        names=names, problem=problem, inputs=[calibration], outputs=[out])


def test_handeye_eye_to_hand_work_point_in_the_flange_frame(cell_files, tmp_path):
    f = cell_files
    out = tmp_path / "he.json"
    check_clean_failure(["handeye", "--camera", f["camera"], "--robot", f["poses"], "--points", *f["cal"],
                         "--eye-to-hand", "--work-point", "0,0,100", "--work-point-frame", "flange", "--json", out],
                        cwd=tmp_path, code=EXIT_USAGE, names="--work-point-frame flange",
                        problem="eye-to-hand camera .* world frame", outputs=[out])


def test_a_calibration_of_the_wrong_kind(cell_files, tmp_path):
    f = cell_files
    wrong = tmp_path / "pose.json"
    wrong.write_text(json.dumps({"world_from_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}))
    check_clean_failure(["check", "--calibration", wrong, "--camera", f["camera"], "--robot", f["poses"],
                         "--points", *f["new"]], cwd=tmp_path, code=EXIT_INPUT, names=wrong,
                        problem="not a result of calib handeye", inputs=[wrong])


def test_a_rig_on_a_robot_result_is_refused_in_one_line(cell_files, tmp_path):
    f = cell_files
    eye = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    rig = tmp_path / "rig_handeye.json"
    rig.write_text(json.dumps({"eye_in_hand": True, "flange_from_rig": eye, "world_from_mask": eye,
                               "hand_eye": {"transform": eye}, "cameras": []}))
    check_clean_failure(["check", "--calibration", rig, "--camera", f["camera"], "--robot", f["poses"],
                         "--points", *f["new"]], cwd=tmp_path, code=EXIT_INPUT, names=rig,
                        problem="rig on a robot", inputs=[rig])
