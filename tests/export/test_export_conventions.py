"""The controllers' conventions pinned by their own examples, and the frame's direction: a point
known in the camera frame, moved through the exported TCP, lands where the robot puts it."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from calib.export import export_text
from calib.io import load_robot_poses, parse_pose_literal
from calib.transforms import make_transform, rot_x, rot_y, rot_z

pytestmark = pytest.mark.filterwarnings("error")
d = np.radians


def test_abb_gripper_example_is_45_degrees_about_y():
    """ABB's RAPID reference, tooldata: ``gripper`` has its TCP at (97.4, 0, 223.1) mm and
    q = [0.924, 0, 0.383, 0], the tool's z turned 45° about the flange's y."""
    _, T = parse_pose_literal("[[97.4, 0, 223.1], [0.924, 0, 0.383 ,0]]")
    assert np.allclose(T[:3, 3], [97.4, 0, 223.1], atol=1e-12)
    assert np.allclose(T[:3, :3], rot_y(d(45)), atol=2e-3)  # the manual's 3 decimals
    assert np.allclose(T[:3, 2], [np.sqrt(0.5), 0, np.sqrt(0.5)], atol=2e-3)
    text = ("PERS tooldata gripper := [TRUE, [[97.4, 0, 223.1], [0.924, 0, 0.383 ,0]], "
            "[5, [23, 0, 75], [1, 0, 0, 0], 0, 0, 0]];")
    _, T2 = parse_pose_literal(text[text.index("[["):], "abb")  # the tframe of the whole tooldata
    assert np.array_equal(T, T2)


def test_abb_export_of_a_45_degree_turn_about_y_gives_the_manuals_quaternion():
    from calib.export import FORMATS, Frame, Target

    text = FORMATS["abb"].write(Frame("c", "tool", make_transform(rot_y(d(45)), [97.4, 0, 223.1]), "x"),
                                Target("gripper", 1, "tool0"))
    q = [float(v) for v in re.search(r"\],\[([^\]]*)\]\]", text).group(1).split(",")]
    assert np.allclose(q, [0.924, 0, 0.383, 0], atol=5e-4)
    assert np.allclose(q, [np.cos(d(22.5)), 0, np.sin(d(22.5)), 0], atol=1e-15)


@pytest.mark.parametrize("literal, R", [
    # KUKA: A about z, then B about the new y, then C about the newest x
    ("{X 0,Y 0,Z 0,A 90,B 0,C 0}", np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])),  # tool x along base y
    ("{X 0,Y 0,Z 0,A 0,B 90,C 0}", np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])),  # tool x along base -z
    ("{X 0,Y 0,Z 0,A 0,B 0,C 90}", np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])),  # tool y along base z
    ("{X 0,Y 0,Z 0,A 0,B 0,C 180}", np.diag([1.0, -1, -1])),                        # tool z pointing down
    # FANUC: W about x, P about y, R about z, all fixed axes (R = Rz(R) Ry(P) Rx(W))
    ("X 0 Y 0 Z 0 W 180 P 0 R 0", np.diag([1.0, -1, -1])),
    ("X = 0 mm, Y = 0 mm, Z = 0 mm, W = 0 deg, P = 0 deg, R = 90 deg", np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])),
    # UR: rotation vector (rad)
    ("p[0,0,0,0,0,1.5707963267948966]", np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])),
    ("p[0,0,0,3.141592653589793,0,0]", np.diag([1.0, -1, -1])),
])
def test_elementary_turns(literal, R):
    _, T = parse_pose_literal(literal)
    assert np.allclose(T[:3, :3], R, atol=1e-15)


def test_kuka_and_fanuc_compose_as_documented():
    """A general KUKA A, B, C and FANUC W, P, R against the elementary rotations multiplied out."""
    _, K = parse_pose_literal("{X 500.5,Y -20,Z 830,A 30,B -50,C 170}")
    assert np.allclose(K, make_transform(rot_z(d(30)) @ rot_y(d(-50)) @ rot_x(d(170)), [500.5, -20, 830]),
                       atol=1e-12)
    _, F = parse_pose_literal("X 500.5 Y -20 Z 830 W 170 P -50 R 30")
    assert np.allclose(F, K, atol=1e-12)  # the same convention: W = C, P = B, R = A
    _, U = parse_pose_literal("p[0.5005,-0.02,0.83,0.1,-0.2,0.3]")
    assert np.allclose(U[:3, 3], [500.5, -20, 830], atol=1e-12)  # metres read as metres


def test_e6pos_with_status_turn_and_external_axes():
    _, T = parse_pose_literal("{E6POS: X 1.5, Y -2, Z 3, A 10, B 20, C 30, S 6, T 27, E1 0.0, E2 0.0, E3 0.0, "
                              "E4 0.0, E5 0.0, E6 0.0}")
    assert np.allclose(T, make_transform(rot_z(d(10)) @ rot_y(d(20)) @ rot_x(d(30)), [1.5, -2, 3]), atol=1e-12)


def hand_eye_json(path, X, eye_in_hand=True):
    key = "flange_from_camera" if eye_in_hand else "world_from_camera"
    path.write_text(json.dumps({"eye_in_hand": eye_in_hand, key: X.tolist(),
                                ("world_from_camera" if eye_in_hand else "flange_from_camera"): None}))
    return path


X_TRUE = make_transform(rot_z(d(-89.4)) @ rot_y(d(0.31)) @ rot_x(d(2.09)), [-73.29, 27.54, 86.51])


@pytest.mark.parametrize("fmt", ["kuka", "fanuc"])
def test_a_point_seen_by_the_camera_lands_where_the_robot_puts_it(tmp_path, fmt):
    """Eye-in-hand: a point 400 mm along the optical axis, in the exported tool, with the robot
    at a pose given as the controller writes it, is at world_from_flange · flange_from_camera ·
    p_camera, the chain calib's hand-eye solution means. KUKA and FANUC compute a TCP as
    flange · tool with the tool's numbers read by their own convention (multiplied out here)."""
    text = export_text(hand_eye_json(tmp_path / "he.json", X_TRUE), fmt)
    if fmt == "kuka":
        v = dict(re.findall(r"([XYZABC]) (-?[\d.]+)", re.search(r"\{.*\}", text).group(0)))
        tool = make_transform(rot_z(d(float(v["A"]))) @ rot_y(d(float(v["B"]))) @ rot_x(d(float(v["C"]))),
                              [float(v[k]) for k in "XYZ"])
        robot = "{X 812.5,Y -140.25,Z 633,A 170,B -25,C 95}"
    else:
        v = dict(re.findall(r"([XYZWPR]) = (-?[\d.]+)", text.splitlines()[-1]))
        tool = make_transform(rot_z(d(float(v["R"]))) @ rot_y(d(float(v["P"]))) @ rot_x(d(float(v["W"]))),
                              [float(v[k]) for k in "XYZ"])
        robot = "X 812.5 Y -140.25 Z 633 W 95 P -25 R 170"
    _, world_from_flange = parse_pose_literal(robot)
    p_camera = np.array([10.0, -5.0, 400.0, 1.0])
    expected = world_from_flange @ X_TRUE @ p_camera
    assert np.allclose(world_from_flange @ tool @ p_camera, expected, atol=1e-8)
    # the inverse, the classic mistake, is far off
    assert np.linalg.norm((world_from_flange @ np.linalg.inv(tool) @ p_camera - expected)[:3]) > 100
    # the TCP's z is the optical axis
    assert np.allclose(tool[:3, 2], X_TRUE[:3, 2], atol=1e-12)


def test_an_eye_to_hand_camera_is_a_base_frame_in_robot_coordinates(tmp_path):
    """Eye-to-hand: BASE_DATA / the UR feature take a point in the camera frame to the robot
    base frame: p_base = world_from_camera · p_camera."""
    W = make_transform(rot_z(d(135)) @ rot_y(d(160)) @ rot_x(d(-10)), [1200.0, 300.0, 1500.0])
    path = hand_eye_json(tmp_path / "he.json", W, eye_in_hand=False)
    p_camera = np.array([25.0, 40.0, 900.0, 1.0])
    kuka = export_text(path, "kuka")
    assert "BASE_DATA[1]=" in kuka
    _, base = parse_pose_literal(re.search(r"\{.*\}", kuka).group(0))
    ur = export_text(path, "ur")
    _, feature = parse_pose_literal(re.search(r"p\[.*\]", ur).group(0))
    for T in (base, feature):
        assert np.allclose(T @ p_camera, W @ p_camera, atol=1e-8)


def test_pose_column_reads_each_form_and_matches_the_csv_form(tmp_path):
    """A poses file with controller literals gives the same world_from_flange as the x,y,z,a,b,c
    CSV (KUKA), with unquoted commas in the last column, comments and E6POS."""
    (tmp_path / "k.csv").write_text("# KUKA $POS_ACT per image\nimage,pose\n"
                                    "0.png,{X 812.5,Y -140.25,Z 633,A 170,B -25,C 95}\n"
                                    '1.png,"{E6POS: X 10, Y 20, Z 30, A 0, B 90, C 0, S 2, T 10}"\n')
    (tmp_path / "c.csv").write_text("image,x,y,z,a,b,c\n0.png,812.5,-140.25,633,170,-25,95\n1.png,10,20,30,0,90,0\n")
    k, c = load_robot_poses(tmp_path / "k.csv"), load_robot_poses(tmp_path / "c.csv")
    assert list(k) == ["0.png", "1.png"]
    for name in k:
        assert np.allclose(k[name], c[name], atol=1e-12)
    (tmp_path / "a.csv").write_text("image,pose\n0.png,[[812.5,-140.25,633],[0.5,0.5,0.5,0.5]]\n")
    (tmp_path / "u.csv").write_text("image,pose\n0.png,p[0.8125,-0.14025,0.633,1.2091995761561452,"
                                    "1.2091995761561452,1.2091995761561452]\n")
    (tmp_path / "f.csv").write_text("pose,image\n\"X 812.5, Y -140.25, Z 633, W 90, P 0, R 90\",0.png\n")
    a, u, f = (load_robot_poses(tmp_path / n)["0.png"] for n in ("a.csv", "u.csv", "f.csv"))
    assert np.allclose(a, u, atol=1e-9) and np.allclose(a, f, atol=1e-9)
    assert np.allclose(a[:3, :3], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)


def test_ur_pose_column_with_metres_given_is_read_once_in_metres(tmp_path):
    (tmp_path / "u.csv").write_text("image,pose\n0.png,p[0.8,0,0.5,0,0,0]\n")
    assert np.allclose(load_robot_poses(tmp_path / "u.csv", "m")["0.png"][:3, 3], [800, 0, 500])
