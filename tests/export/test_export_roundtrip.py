"""calib export, every format: export then read back, over random poses and the hard cases
(gimbal lock of each Euler set, 180° turns, the identity), to 1e-9 rad and 1e-9 mm.

The formats calib reads back as robot poses (KUKA, ABB, UR, FANUC) go through
:func:`calib.io.load_robot_poses`, as a user's poses file would; the others (Yaskawa, Stäubli,
URDF, ROS 2, easy_handeye) are parsed here, with the vendors' formulas written out
independently of calib's (rotations built from elementary matrices, the quaternion formula)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from calib.export import FORMATS, Frame, Target
from calib.io import load_robot_poses
from calib.transforms import make_transform, rot_x, rot_y, rot_z

ROTATION_TOL_RAD = 1e-9
POSITION_TOL_MM = 1e-9
pytestmark = pytest.mark.filterwarnings("error")  # scipy's gimbal-lock warning is not passed on
NUM = r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"


def hard_rotations() -> list:
    """The identity, 180° turns, and the gimbal lock of z-y-x (B = ±90°) and x-y-z (Stäubli ry = ±90°)."""
    d = np.radians
    out = [np.eye(3), rot_x(np.pi), rot_y(np.pi), rot_z(np.pi),
           Rotation.from_rotvec(np.pi * np.array([1, 1, 0]) / np.sqrt(2)).as_matrix(),
           Rotation.from_rotvec(np.pi * np.array([1, -2, 3]) / np.sqrt(14)).as_matrix()]
    for b in (90.0, -90.0, 90.0 - 1e-7, -90.0 + 1e-5):
        for a, c in ((0.0, 0.0), (30.0, -40.0), (-170.0, 120.0)):
            out.append(rot_z(d(a)) @ rot_y(d(b)) @ rot_x(d(c)))
            out.append(rot_x(d(a)) @ rot_y(d(b)) @ rot_z(d(c)))
    return out


def poses() -> list:
    rng = np.random.default_rng(26)
    Rs = hard_rotations() + list(Rotation.random(200, random_state=7).as_matrix())
    return [make_transform(R, rng.uniform(-2000, 2000, 3)) for R in Rs]


POSES = poses()


def angle_rad(R1, R2) -> float:
    """The angle between two rotations from the chord ‖R1 − R2‖_F = 2√2 sin(θ/2), exact near 0."""
    return float(2 * np.arcsin(min(1.0, np.linalg.norm(R1 - R2) / (2 * np.sqrt(2)))))


def quaternion_matrix(x, y, z, w) -> np.ndarray:
    """The rotation of a unit quaternion, Hamilton's formula written out."""
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def fields(text: str) -> dict:
    """``NAME = number`` pairs of a text."""
    return {k: float(v) for k, v in re.findall(rf"\b(\w+) = ({NUM})", text)}


def read_yaskawa(text: str, kind: str) -> np.ndarray:
    if kind == "tool":
        f = fields(text)
        R = rot_z(np.radians(f["Rz"])) @ rot_y(np.radians(f["Ry"])) @ rot_x(np.radians(f["Rx"]))
        return make_transform(R, [f["X"], f["Y"], f["Z"]])
    pts = {k: np.array([float(v) for v in vals.split(",")])
           for k, vals in re.findall(r"^(ORG|XX|XY) = (.*)$", text, re.MULTILINE)}
    x = pts["XX"] - pts["ORG"]
    x /= np.linalg.norm(x)
    y = pts["XY"] - pts["ORG"]
    y -= (y @ x) * x
    y /= np.linalg.norm(y)
    return make_transform(np.column_stack([x, y, np.cross(x, y)]), pts["ORG"])


def read_staubli(text: str, kind: str) -> np.ndarray:
    x, y, z, rx, ry, rz = (float(v) for v in re.search(r"trsf = \{(.*)\}", text).group(1).split(","))
    return make_transform(rot_x(np.radians(rx)) @ rot_y(np.radians(ry)) @ rot_z(np.radians(rz)), [x, y, z])


def read_urdf(text: str, kind: str) -> np.ndarray:
    origin = ET.fromstring(text[text.index("<joint"):]).find("origin")
    t = np.array(origin.get("xyz").split(), float) * 1000.0
    r, p, y = (float(v) for v in origin.get("rpy").split())
    return make_transform(rot_z(y) @ rot_y(p) @ rot_x(r), t)


def read_ros2(text: str, kind: str) -> np.ndarray:
    f = {k: float(v) for k, v in re.findall(rf"--(\w+) ({NUM})", text)}
    return make_transform(quaternion_matrix(f["qx"], f["qy"], f["qz"], f["qw"]),
                          np.array([f["x"], f["y"], f["z"]]) * 1000.0)


def read_easy_handeye(text: str, kind: str) -> np.ndarray:
    data = yaml.safe_load(text)
    assert data["parameters"]["eye_on_hand"] is (kind == "tool")
    t = data["transformation"]
    return make_transform(quaternion_matrix(t["qx"], t["qy"], t["qz"], t["qw"]),
                          np.array([t["x"], t["y"], t["z"]]) * 1000.0)


LITERAL = {"kuka": r"\{X [^}]*\}", "abb": r"\[\[[^\]]*\],\[[^\]]*\]\]", "ur": r"p\[[^\]]*\]",
           "fanuc": r"^X = .*$"}
READERS = {"yaskawa": read_yaskawa, "staubli": read_staubli, "urdf": read_urdf, "ros2": read_ros2,
           "easy_handeye": read_easy_handeye}


def read_back(fmt: str, texts: list, kind: str, tmp_path) -> list:
    """The transforms of exported texts: the importable forms through a poses file with a pose
    column (calib's reader), the others through this module's parsers."""
    if fmt in READERS:
        return [READERS[fmt](t, kind) for t in texts]
    rows = [f"p{k}.png,{re.search(LITERAL[fmt], t, re.MULTILINE).group(0)}" for k, t in enumerate(texts)]
    path = tmp_path / f"{fmt}.csv"
    path.write_text("image,pose\n" + "\n".join(rows) + "\n")
    got = load_robot_poses(path)
    return [got[f"p{k}.png"] for k in range(len(texts))]


def test_every_format_is_covered():
    assert set(FORMATS) == set(LITERAL) | set(READERS)


@pytest.mark.parametrize("kind", ["tool", "base"])
@pytest.mark.parametrize("fmt", list(FORMATS))
def test_round_trip_to_1e9(fmt, kind, tmp_path):
    target = Target("CAMERA", 1, "tool0" if kind == "tool" else "base_link")
    texts = [FORMATS[fmt].write(Frame("camera", kind, T, "flange_from_camera"), target) for T in POSES]
    back = read_back(fmt, texts, kind, tmp_path)
    rot = max(angle_rad(T[:3, :3], B[:3, :3]) for T, B in zip(POSES, back))
    pos = max(float(np.abs(T[:3, 3] - B[:3, 3]).max()) for T, B in zip(POSES, back))
    print(f"{fmt} {kind}: {len(POSES)} poses, max rotation error {rot:.2e} rad, max position error {pos:.2e} mm")
    assert rot < ROTATION_TOL_RAD and pos < POSITION_TOL_MM
    for B in back:
        assert np.array_equal(B[3], [0, 0, 0, 1])


def test_the_hard_cases_are_hard():
    """The set really holds B = ±90° for z-y-x and ry = ±90° for x-y-z, and 180° turns."""
    from calib.io import xyz_deg_from_matrix, zyx_deg_from_matrix

    Rs = hard_rotations()
    assert sum(abs(abs(zyx_deg_from_matrix(R)[1]) - 90) < 1e-6 for R in Rs) >= 6
    assert sum(abs(abs(xyz_deg_from_matrix(R)[1]) - 90) < 1e-6 for R in Rs) >= 6
    assert sum(abs(np.trace(R) + 1) < 1e-12 for R in Rs) >= 5
