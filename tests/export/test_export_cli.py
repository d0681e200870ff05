"""``calib export`` from the command line: the result kinds (hand-eye, extrinsics, rig), stdout
and --out, and every bad input as one line (tests/badinput.py)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from badinput import EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

from calib.io import parse_pose_literal
from calib.transforms import make_transform, rot_x, rot_y, rot_z

ROSI = Path(__file__).resolve().parents[1] / "data" / "images" / "rosi_10x10"
d = np.radians
X = make_transform(rot_z(d(-89.4)) @ rot_y(d(0.31)) @ rot_x(d(2.09)), [-73.29, 27.54, 86.51])
W = make_transform(rot_z(d(100)) @ rot_y(d(-170)) @ rot_x(d(5)), [900.0, -50.0, 1400.0])


def write_json(path: Path, data) -> Path:
    path.write_text(json.dumps(data))
    return path


def hand_eye(tmp_path, eye_in_hand=True, T=X) -> Path:
    key, other = ("flange_from_camera", "world_from_camera") if eye_in_hand else \
        ("world_from_camera", "flange_from_camera")
    return write_json(tmp_path / "he.json", {"eye_in_hand": eye_in_hand, key: T.tolist(), other: None})


def extrinsics(tmp_path) -> Path:
    return write_json(tmp_path / "ex.json", {"world_from_camera": W.tolist(),
                                             "camera_from_world": {"rvec": [0, 0, 0], "tvec": [0, 0, 0]}})


def rig(tmp_path) -> Path:
    """A rig result as calib rig writes it: cameras with name, camera_matrix, dist_coeffs, rig_from_camera."""
    right = make_transform(rot_y(d(-5)), [120.0, 0.5, -1.0])
    cams = [{"name": n, "camera_matrix": [[800, 0, 320], [0, 800, 240], [0, 0, 1]], "dist_coeffs": [0] * 5,
             "rig_from_camera": T.tolist()} for n, T in (("left", np.eye(4)), ("right", right))]
    return write_json(tmp_path / "rig.json", {"cameras": cams})


def test_hand_eye_tool_to_stdout_and_to_a_file(tmp_path):
    path = hand_eye(tmp_path)
    proc = run_calib("export", path, "--to", "kuka", "--index", 3, "--name", "CAM3", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "TOOL_DATA[3]={X -73.29," in proc.stdout and 'TOOL_NAME[3,]="CAM3"' in proc.stdout
    _, T = parse_pose_literal(proc.stdout[proc.stdout.index("{"):proc.stdout.index("}") + 1])
    assert np.allclose(T, X, atol=1e-9)
    out = tmp_path / "cam.dat"
    proc2 = run_calib("export", path, "--to", "kuka", "--index", 3, "--name", "CAM3", "--out", out, cwd=tmp_path)
    assert proc2.returncode == 0 and proc2.stdout == f"wrote {out}\n"
    assert out.read_text() == proc.stdout


def test_eye_to_hand_and_extrinsics_are_base_frames(tmp_path):
    proc = run_calib("export", hand_eye(tmp_path, eye_in_hand=False, T=W), "--to", "abb", cwd=tmp_path)
    assert proc.returncode == 0 and "PERS wobjdata" in proc.stdout
    proc = run_calib("export", extrinsics(tmp_path), "--to", "ros2", cwd=tmp_path)
    assert proc.returncode == 0 and "--frame-id world --child-frame-id camera_optical_frame" in proc.stdout
    proc = run_calib("export", hand_eye(tmp_path), "--to", "ros2", "--parent", "flange", cwd=tmp_path)
    assert "--frame-id flange" in proc.stdout


def test_rig_cameras_each_a_frame_and_one_by_name(tmp_path):
    path = rig(tmp_path)
    proc = run_calib("export", path, "--to", "fanuc", "--frame", "tool", "--index", 4, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "UTOOL 4 (tool frame, Direct Entry), comment left" in proc.stdout
    assert "UTOOL 5 (tool frame, Direct Entry), comment right" in proc.stdout
    proc = run_calib("export", path, "--to", "urdf", "--camera", "right", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.count("<joint") == 1
    assert '<parent link="rig"/>' in proc.stdout and '<child link="right"/>' in proc.stdout
    assert 'xyz="0.12 0.0005 -0.001"' in proc.stdout


def test_help_has_an_example():
    proc = run_calib("export", "--help", cwd=Path.cwd())
    assert proc.returncode == 0 and "calib export handeye.json --to kuka" in proc.stdout


def not_a_rotation(tmp_path) -> Path:
    return hand_eye(tmp_path, T=np.diag([1.01, 1, 1, 1]) @ X)


def mirrored(tmp_path) -> Path:
    return hand_eye(tmp_path, T=np.diag([1.0, 1, -1, 1]) @ X)


@pytest.mark.parametrize("make, options, problem", [
    (hand_eye, ["--to", "kuka", "--frame", "base"], "eye-in-hand: its flange_from_camera is a tool"),
    (lambda p: hand_eye(p, False, W), ["--to", "ur", "--frame", "tool"], "eye-to-hand"),
    (extrinsics, ["--to", "fanuc", "--frame", "tool"], "extrinsics result's world_from_camera is a base frame"),
    (extrinsics, ["--to", "easy_handeye"], "needs a hand-eye result"),
    (not_a_rotation, ["--to", "abb"], "not a rotation"),
    (mirrored, ["--to", "abb"], r"not a rotation .*det = -1"),
    (lambda p: write_json(p / "x.json", {"rms_px": 0.1}), ["--to", "ur"], "not a result of calib"),
    (rig, ["--to", "ur", "--camera", "middle"], "no camera named 'middle'"),
    (hand_eye, ["--to", "kuka", "--camera", "left"], "picks a camera of a rig result"),
])
def test_wrong_result_for_the_format_or_frame(tmp_path, make, options, problem):
    path = make(tmp_path)
    out = tmp_path / "out.txt"
    check_clean_failure(["export", path, *options, "--out", out], cwd=tmp_path, code=EXIT_INPUT, names=path,
                        problem=problem, inputs=[path], outputs=[out])


@pytest.mark.parametrize("options, names, problem", [
    (["--to", "kuka", "--name", "my camera"], "'my camera'", "not a name a controller takes"),
    (["--to", "kuka", "--index", "17"], "17", "tool number 17 is out of range for kuka: 1 to 16"),
    (["--to", "siemens"], "--to", "invalid choice"),
])
def test_bad_options(tmp_path, options, names, problem):
    path = hand_eye(tmp_path)
    check_clean_failure(["export", path, *options], cwd=tmp_path, code=EXIT_USAGE, names=names, problem=problem,
                        inputs=[path])


def test_output_over_the_input_is_refused(tmp_path):
    path = hand_eye(tmp_path)
    check_clean_failure(["export", path, "--to", "ur", "--out", path], cwd=tmp_path, code=EXIT_USAGE, names=path,
                        problem="never writes over an input", inputs=[path])


@pytest.mark.parametrize("rows, problem", [
    (["0.png,{X 1,Y 0,Z 0,A 0,B 0,C 0}", "1.png,[[1,2,3],[1,0,0,0]]"],
     "line 3: this pose is in ABB form, line 2's in KUKA form: one controller form per file"),
    (["0.png,X 1 Y 2 Z 3 W 0 P 0 R 0", "1.png,p[0.1,0,0,0,0,0]"], "UR form, line 2's in FANUC form"),
    (["0.png,[[1,2,3],[0.9,0,0.383,0]]"], r"line 2: quaternion .* has length 0.97\d*, expected 1: not a rotation"),
    (["0.png,{X 1,Y 0,Z 0,A 0,B 0}"], "line 2: KUKA pose .* has no C"),
    (["0.png,p[0,0,0,0,0,90]"], "over 2π"),
    (["0.png,Z 3 W 0"], "not a controller pose"),
])
def test_bad_pose_column(tmp_path, rows, problem):
    poses = tmp_path / "poses.csv"
    poses.write_text("image,pose\n" + "\n".join(rows) + "\n")
    out = tmp_path / "he.json"
    check_clean_failure(["handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot", poses,
                         ROSI / "0.png", ROSI / "1.png", ROSI / "2.png", "--json", out],
                        cwd=tmp_path, code=EXIT_INPUT, names=poses, problem=problem, inputs=[poses], outputs=[out])


@pytest.mark.parametrize("header, options, problem", [
    ("image,x,y,z,pose", [], "pose column and the column 'x'"),
    ("image,pose", ["--robot-rotation", "quaternion"], "leave out --robot-rotation"),
    ("image,pose", ["--robot-units", "m"], "KUKA pose is in mm by definition"),
])
def test_pose_column_with_other_forms(tmp_path, header, options, problem):
    poses = tmp_path / "poses.csv"
    row = "0.png,1,2,3,{X 1,Y 0,Z 0,A 0,B 0,C 0}" if "x" in header else "0.png,{X 1,Y 0,Z 0,A 0,B 0,C 0}"
    poses.write_text(f"{header}\n{row}\n")
    check_clean_failure(["handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot", poses,
                         *options, ROSI / "0.png"], cwd=tmp_path, code=EXIT_INPUT, names=poses, problem=problem,
                        inputs=[poses])


def test_a_real_extrinsics_result_is_exported_as_written(tmp_path):
    """calib extrinsics on the bundled sample, then calib export: the base frame is the JSON's
    world_from_camera, read back from the KUKA and UR texts."""
    samples = Path(__file__).resolve().parents[2] / "samples"
    out = tmp_path / "ex.json"
    proc = run_calib("extrinsics", "--camera", samples / "ncc" / "camera.yaml",
                     "--points", samples / "ncc" / "points.txt", "--json", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    W = np.array(json.loads(out.read_text())["world_from_camera"])
    for fmt, pattern in (("kuka", r"\{X [^}]*\}"), ("ur", r"p\[[^\]]*\]")):
        proc = run_calib("export", out, "--to", fmt, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        _, T = parse_pose_literal(re.search(pattern, proc.stdout).group(0))
        assert np.allclose(T, W, atol=1e-9)


def test_the_ros_industrial_poses_as_controller_literals(tmp_path):
    """The ROS-Industrial set's robot poses (quaternions, metres) rewritten as ABB robtargets,
    KUKA E6POS and UR poses (exported by calib from the CSV's own matrices) read back as the
    same world_from_flange, to 1e-9 mm and rad."""
    from calib.export import FORMATS, Frame, Target
    from calib.io import load_robot_poses

    csv = load_robot_poses(ROSI / "poses.csv", "m")
    patterns = {"abb": r"\[\[[^\]]*\],\[[^\]]*\]\]", "kuka": r"\{X [^}]*\}", "ur": r"p\[[^\]]*\]",
                "fanuc": r"^X = .*$"}
    for fmt, pattern in patterns.items():
        rows = []
        for name, T in csv.items():
            text = FORMATS[fmt].write(Frame("c", "base", T, "world_from_flange"), Target("P", 1, "base"))
            literal = re.search(pattern, text, re.MULTILINE).group(0)
            if fmt == "kuka":
                literal = "{E6POS: " + literal[1:-1] + ", S 2, T 35, E1 0.0}"  # as $POS_ACT prints it
            rows.append(f"{name},{literal}")
        path = tmp_path / f"{fmt}.csv"
        path.write_text("image,pose\n" + "\n".join(rows) + "\n")
        got = load_robot_poses(path, "m" if fmt == "ur" else "mm")
        assert list(got) == list(csv)
        for name in csv:
            assert np.abs(got[name][:3, 3] - csv[name][:3, 3]).max() < 1e-9
            assert np.linalg.norm(got[name][:3, :3] - csv[name][:3, :3]) < 1e-9


def test_a_result_of_many_stations_is_not_refused_as_too_large(tmp_path):
    """A hand-eye result keeps every station (some 1.7 kB each): 400 stations are over the 256 KiB
    of a setup file, and well under the result limit."""
    from calib.io.read import MAX_DOCUMENT_BYTES

    station = {"station": 0, "name": "x" * 40, "camera_from_mask": X.tolist(), "rms_px": 0.2,
               "validation": {"translation_mm": 1.0, "rotation_deg": 0.1, "residuals": [0.1] * 60}}
    path = write_json(tmp_path / "he.json", {"eye_in_hand": True, "flange_from_camera": X.tolist(),
                                             "stations": [station] * 400})
    assert path.stat().st_size > MAX_DOCUMENT_BYTES
    proc = run_calib("export", path, "--to", "ur", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "set_tcp(p[-0.07329," in proc.stdout
