"""The bad-input corpus, inputs part: robot-pose files, camera files, points files, hand-eye image
matching and slit path correction that must fail cleanly rather than be misread.

Each case builds its files in a fresh folder and runs ``calib`` through
:func:`badinput.check_clean_failure`: the exit code, one stderr line naming the file and the
problem, no traceback or Python warning, inputs unchanged, no output left.

``python tests/cli/test_bad_input_inputs.py`` prints the table of every case: input, exit code and
the message calib gives.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
from badinput import EXIT_INPUT, check_clean_failure, run_calib

TESTS = Path(__file__).resolve().parents[1]
NCC = TESTS / "data" / "NCC_CD.DAT"
STAR = TESTS.parent / "samples" / "camera_star1.yaml"
ROSI = TESTS / "data" / "images" / "rosi_10x10"
SLIT = TESTS.parent / "samples" / "slit"

TSAI = ("model: tsai\nncx: 576\nnfx: 576\nsensor_dx_mm: 0.023\nsensor_dy_mm: 0.023\ncx: 262.0\ncy: 212.0\n"
        "focal_mm: 70.0\n")
FS_HEAD = "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
QUAT_ROW = "0.png,716.9,3.3,853.3,-0.0170,0.9997,-0.0143,-0.0021\n"


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


# --- robot poses: calib handeye stops at the pose file, before any image is read -------------

def _handeye(tmp: Path, poses_text: str, *extra, images=None):
    camera = tmp / "camera.yaml"
    mask = tmp / "mask.yaml"
    shutil.copy(ROSI / "camera.yaml", camera)
    shutil.copy(ROSI / "mask.yaml", mask)
    poses = _write(tmp / "poses.csv", poses_text)
    if images is None:
        images = [tmp / "0.png"]
        shutil.copy(ROSI / "0.png", images[0])
    out = tmp / "he.json"
    args = ["handeye", "--camera", camera, "--mask", mask, "--robot", poses, *extra, *images, "--json", out]
    return args, poses, [camera, mask, poses, *images], [out]


def case_ur_rotation_vector_header(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,rx,ry,rz\n0.png,716.9,3.3,853.3,0.1,3.1,0.02\n")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 1: the header 'image,x,y,z,rx,ry,rz' does not say what rx,ry,rz are .*"
                        r"--robot-rotation \(quaternion: qx,qy,qz,qw; zyx-deg or zyx-rad: .*rotvec: .*matrix"}


def case_two_rotation_forms_in_header(tmp):
    args, poses, inputs, outputs = _handeye(
        tmp, "image,x,y,z,qx,qy,qz,qw,a,b,c\n0.png,1,2,3,0,0,0,1,0,0,0\n")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"names more than one rotation form \(qx,qy,qz,qw, a,b,c\): give --robot-rotation"}


def case_no_rotation_columns(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,yaw,pitch,roll\n0.png,1,2,3,0,0,0\n")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 1: expected a header image,x,y,z and a rotation"}


def case_rotation_flag_without_its_columns(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,rz,ry,rx\n0.png,1,2,3,10,20,30\n",
                                            "--robot-rotation", "quaternion")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"--robot-rotation quaternion needs the columns qx,qy,qz,qw"}


def case_rotation_vector_in_degrees(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,rx,ry,rz\n0.png,716.9,3.3,853.3,5,178,1\n",
                                            "--robot-rotation", "rotvec")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 2: rotation vector .* has length 178.\d+ rad, over 2π"}


def case_euler_radians_given_degrees(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,a,b,c\n0.png,716.9,3.3,853.3,90,0,180\n",
                                            "--robot-rotation", "zyx-rad")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 2: angle 180 rad is over 2π: are the angles in degrees\?"}


MATRIX_HEADER = "image," + ",".join(f"m{i}{j}" for i in range(4) for j in range(4)) + "\n"


def case_matrix_last_row(tmp):
    args, poses, inputs, outputs = _handeye(
        tmp, MATRIX_HEADER + "0.png,1,0,0,100,0,1,0,200,0,0,1,300,0,0,0,1\n"
                             "1.png,1,0,0,100,0,1,0,200,0,0,1,300,100,200,300,1\n")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
            "problem": r"line 3: the matrix's last row m30..m33 = \[100.0, 200.0, 300.0, 1.0\], expected 0, 0, 0, 1"}


def case_matrix_not_a_rotation(tmp):
    args, poses, inputs, outputs = _handeye(
        tmp, MATRIX_HEADER + "0.png,1,0,0,100,0,1,0,200,0,0,-1,300,0,0,0,1\n")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 2: the rotation m00..m22 is not a rotation matrix .*det = -1"}


def case_robot_position_out_of_range(tmp):
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,qx,qy,qz,qw\n0.png,1e300,0,0,0,0,0,1\n",
                                            "--robot-units", "m")
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"line 2: position \[1e\+300, 0.0, 0.0\] is out of range"}


def case_same_image_name_in_two_folders(tmp):
    images = [tmp / "a" / "0.png", tmp / "b" / "0.png"]
    for p in images:
        p.parent.mkdir()
        shutil.copy(ROSI / "0.png", p)
    args, poses, inputs, outputs = _handeye(tmp, "image,x,y,z,qx,qy,qz,qw\n" + QUAT_ROW, images=images)
    return {"args": args, "names": poses, "inputs": inputs, "outputs": outputs,
                "problem": r"images '.*a/0.png' and '.*b/0.png' both match the row '0.png'"}


# --- camera files: calib extrinsics on Willson's points --------------------------------------

def _extrinsics(tmp: Path, camera_text: str, name: str = "camera.yaml", points: Path | None = None):
    camera = _write(tmp / name, camera_text)
    if points is None:
        points = tmp / "points.txt"
        shutil.copy(NCC, points)
    out, yml = tmp / "out.json", tmp / "out.yml"
    args = ["extrinsics", "--camera", camera, "--points", points, "--json", out, "--yaml", yml]
    return args, camera, [camera, points], [out, yml]


def case_filestorage_rows_cols_not_data(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, FS_HEAD + "   data: [ 500., 0., 320., 0., 500., 240., 0., 0. ]\n",
                                             "camera.yml")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"'camera_matrix': rows x cols = 3 x 3 = 9, but data has 8 values"}


def case_filestorage_plain_list(tmp):
    args, cam, inputs, outputs = _extrinsics(
        tmp, "%YAML:1.0\n---\ncamera_matrix: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n", "camera.yml")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"'camera_matrix' must be an !!opencv-matrix \(rows, cols, dt, data\), got a plain list"}


def case_filestorage_truncated(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, FS_HEAD + "   data: [ 500., 0., 320., 0., 500.,\n", "camera.yml")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"OpenCV could not parse this FileStorage file: line 7: .*\(truncated or malformed\)"}


def case_filestorage_fx_absurd(tmp):
    args, cam, inputs, outputs = _extrinsics(
        tmp, FS_HEAD + "   data: [ 1e300, 0., 320., 0., 500., 240., 0., 0., 1. ]\n", "camera.yml")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`camera_matrix` fx = 1e\+300 px is outside the plausible range \[0.001, 1e\+08\] px"}


def case_yaml_matrix_rows_cols_not_data(tmp):
    args, cam, inputs, outputs = _extrinsics(
        tmp, "model: opencv\ncamera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0]}\n")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`camera_matrix`: rows x cols = 3 x 3 = 9, but data has 8 values"}


def case_cx_absurd(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI.replace("cx: 262.0", "cx: 1e12"))
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`cx` = 1e\+12 px is outside the plausible range \[-100000, 100000\] px"}


def case_focal_absurd(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI.replace("focal_mm: 70.0", "focal_mm: 1e11"))
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`focal_mm` = 1e\+11 mm is outside the plausible range \[0.001, 100000\] mm"}


def case_sensor_dx_absurd(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI.replace("sensor_dx_mm: 0.023", "sensor_dx_mm: 1e11"))
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`sensor_dx_mm` = 1e\+11 mm is outside the plausible range \[1e-05, 10\] mm"}


def case_focal_1e300(tmp):
    """Beyond every file's number limit: refused by the reader, naming the line and the key."""
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI.replace("focal_mm: 70.0", "focal_mm: 1e300"))
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
            "problem": r"line \d+: `focal_mm`: the number 1e\+300 is out of range \(\|value\| <= 1e\+12\)"}


def case_kappa1_absurd(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI + "kappa1: 1e10\n")  # a YAML 1.1 string, read as a number
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"`kappa1` = 1e\+10 1/mm\^2 is outside the plausible range \[-1, 1\] 1/mm\^2"}


def case_kappa1_folds_over_the_image(tmp):
    args, cam, inputs, outputs = _extrinsics(tmp, TSAI + "kappa1: -0.01\n")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
            "problem": r"`kappa1` = -0.01 1/mm\^2 is implausible for this sensor: kappa1 r\^2 = -0.601 at the "
                       r"image corner \(r = 7.75 mm from cx, cy\), expected within \[-0.333, 1\]"}


def case_yaml_output_edited(tmp):
    """A --yaml output whose camera_matrix was edited no longer agrees with its tsai_camera."""
    from calib import load_camera, solve_extrinsics
    from calib.io import load_points, write_opencv_yaml

    src = tmp / "solved.yml"
    write_opencv_yaml(src, [("NCC", solve_extrinsics(*load_points(NCC), load_camera(STAR), method="linear"))])
    text = src.read_text()
    src.unlink()
    head, rest = text.split("data: [ ", 1)
    args, cam, inputs, outputs = _extrinsics(tmp, head + "data: [ 3100., " + rest.split(",", 1)[1], "camera.yml")
    return {"args": args, "names": cam, "inputs": inputs, "outputs": outputs,
                "problem": r"'camera_matrix' and 'tsai_camera' disagree"}


# --- points files ---------------------------------------------------------------------------

def _points(tmp: Path, line_no: int, line: str):
    lines = NCC.read_text().splitlines()
    lines[line_no - 1] = line
    points = _write(tmp / "points.txt", "\n".join(lines) + "\n")
    camera = tmp / "camera.yaml"
    shutil.copy(STAR, camera)
    out = tmp / "out.json"
    return ["extrinsics", "--camera", camera, "--points", points, "--json", out], points, [camera, points], [out]


def case_points_world_coordinate_1e300(tmp):
    args, points, inputs, outputs = _points(tmp, 6, "1e300 0 0 100 100")
    return {"args": args, "names": points, "inputs": inputs, "outputs": outputs,
                "problem": r"line 6: world coordinate 1e300 is out of range \(\|value\| <= 1e\+09 mm\)"}


def case_points_pixel_1e300(tmp):
    args, points, inputs, outputs = _points(tmp, 9, "10 20 30 -1e300 100")
    return {"args": args, "names": points, "inputs": inputs, "outputs": outputs,
                "problem": r"line 9: pixel coordinate -1e300 is out of range \(\|value\| <= 1e\+09 px\)"}


# --- slit correct-path --pose: robot_from_ref comes from a named setup, never the identity -----

def _correct_path(tmp: Path, setup_value, *, with_setup_key=True):
    from calib.slit import load_measurements, load_setup

    setup = load_setup(SLIT / "fig6_setup.yaml")
    ref_from_body = setup.estimate(load_measurements(SLIT / "fig6_measurements.csv", setup)).ref_from_body
    pose = {"ref_from_body": ref_from_body.tolist()}
    if with_setup_key:
        pose["setup"] = setup_value
    pose_file = _write(tmp / "pose.json", json.dumps(pose))
    path = tmp / "path.csv"
    shutil.copy(SLIT / "fig6_path.csv", path)
    out = tmp / "corrected.csv"
    args = ["slit", "correct-path", "--pose", pose_file, "--path", path, "--out", out]
    return args, pose_file, [pose_file, path], [out]


def case_slit_pose_without_setup(tmp):
    args, pose, inputs, outputs = _correct_path(tmp, None, with_setup_key=False)
    return {"args": args, "names": pose, "inputs": inputs, "outputs": outputs,
                "problem": r"names no setup \(key `setup`\), so robot_from_ref is unknown: give --setup"}


def case_slit_pose_setup_missing(tmp):
    args, pose, inputs, outputs = _correct_path(tmp, "gone/setup.yaml")
    return {"args": args, "names": pose, "inputs": inputs, "outputs": outputs,
                "problem": r"names the setup 'gone/setup.yaml', which is not found beside the pose file: give --setup"}


CASES = {name[len("case_"):]: fn for name, fn in sorted(globals().items()) if name.startswith("case_")}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input(tmp_path, name):
    case = CASES[name](tmp_path)
    check_clean_failure(case["args"], cwd=tmp_path, code=case.get("code", EXIT_INPUT), names=case["names"],
                        problem=case["problem"], inputs=case["inputs"], outputs=case["outputs"])


def main() -> None:
    """Print the table: case, input file, exit code, message."""
    print("| case | input | exit | message |\n|---|---|---|---|")
    for name, fn in CASES.items():
        with tempfile.TemporaryDirectory() as tmp:
            case = fn(Path(tmp))
            proc = run_calib(*case["args"], cwd=Path(tmp))
            message = proc.stderr.strip().replace(tmp + "/", "").replace("|", "\\|")
            print(f"| {name} | {Path(case['names']).name} | {proc.returncode} | `{message}` |")


if __name__ == "__main__":
    sys.path.insert(0, str(TESTS))
    main()
