"""One function per controller format, and the registry :data:`FORMATS` (docs/file-formats.md,
"Controller frames").

Each function takes a :class:`~calib.export.source.Frame` and the :class:`Target` (the name,
number and parent frame it gets on the controller) and returns the controller's own text. The
rotation conventions are those of :mod:`calib.io.controller`, which also reads the pose forms
back. Numbers are written in fixed point with enough decimals that nothing is lost on the way
(1e-10 mm or deg, 1e-13 m or rad); the controller keeps them to its own precision.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from ..checks import brief
from ..errors import InputError
from ..io.controller import (
    quaternion_wxyz_from_matrix,
    rotvec_from_matrix,
    xyz_deg_from_matrix,
    zyx_deg_from_matrix,
)
from .source import FRAME_KINDS, load_frames


@dataclass
class Target:
    """Where the frame goes on the controller.

    Attributes
    ----------
    name : str
        The frame's name (a tooldata's, a TF child frame's).
    index : int
        Its number: KUKA TOOL_DATA[n] / BASE_DATA[n], FANUC UTOOL / UFRAME n, Yaskawa tool or
        user frame n.
    parent : str
        The parent frame, for ROS (URDF link, TF frame id).
    """

    name: str
    index: int
    parent: str


def number(v: float, decimals: int) -> str:
    """``v`` in fixed point, at most ``decimals`` decimals, trailing zeros and "-0" dropped."""
    text = f"{float(v):.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "", "-") else text


def _mm(values) -> list:
    return [number(v, 10) for v in values]


def _deg(values) -> list:
    """Angles in degrees, −180 written as 180 (the same turn; controllers show (−180, 180])."""
    return ["180" if t == "-180" else t for t in _mm(values)]


def _si(values) -> list:
    return [number(v, 13) for v in values]


def _origin(frame) -> str:
    kind = "tool: the TCP at the camera, z along its optical axis" if frame.kind == "tool" else "base frame"
    return f"{frame.what} ({kind})"


def kuka(frame, target: Target) -> str:
    """KUKA KRL ``TOOL_DATA[n]`` / ``BASE_DATA[n]`` (``$config.dat``): mm, deg, R = Rz(A) Ry(B) Rx(C)."""
    T = frame.parent_from_child
    x, y, z = _mm(T[:3, 3])
    a, b, c = _deg(zyx_deg_from_matrix(T[:3, :3]))
    data = "TOOL" if frame.kind == "tool" else "BASE"
    return (f"; calib export: {_origin(frame)}; mm, deg, R = Rz(A) Ry(B) Rx(C)\n"
            f"{data}_DATA[{target.index}]={{X {x},Y {y},Z {z},A {a},B {b},C {c}}}\n"
            f'{data}_NAME[{target.index},]="{target.name}"\n')


def abb(frame, target: Target) -> str:
    """ABB RAPID ``tooldata`` (the robot holds the camera) or ``wobjdata`` (a fixed user frame):
    mm, quaternion [q1, q2, q3, q4] with q1 = w, q1 ≥ 0."""
    T = frame.parent_from_child
    pose = f"[[{','.join(_mm(T[:3, 3]))}],[{','.join(number(q, 15) for q in quaternion_wxyz_from_matrix(T[:3, :3]))}]]"
    head = f"! calib export: {_origin(frame)}; mm, quaternion q1 = w\n"
    if frame.kind == "tool":
        return (head + "! the load is tool0's: set the camera's mass and centre of gravity (LoadIdentify)\n"
                f"PERS tooldata {target.name}:=[TRUE,{pose},[0.001,[0,0,0.001],[1,0,0,0],0,0,0]];\n")
    return head + f'PERS wobjdata {target.name}:=[FALSE,TRUE,"",{pose},[[0,0,0],[1,0,0,0]]];\n'


def ur(frame, target: Target) -> str:
    """UR URScript ``p[x, y, z, rx, ry, rz]``: m, rotation vector in rad (the pendant shows mm
    and deg); a tool is set with ``set_tcp``."""
    T = frame.parent_from_child
    p = f"p[{','.join(_si(np.r_[T[:3, 3] / 1000.0, rotvec_from_matrix(T[:3, :3])]))}]"
    head = f"# calib export: {_origin(frame)}; m, rotation vector in rad\n"
    if frame.kind == "tool":
        return head + f"set_tcp({p})\n"
    return head + f"# a feature: p_base = pose_trans({target.name}, p_camera)\n{target.name} = {p}\n"


def _xyzwpr(frame) -> list:
    T = frame.parent_from_child
    r, p, w = zyx_deg_from_matrix(T[:3, :3])
    return [*_mm(T[:3, 3]), *_deg((w, p, r))]


def fanuc(frame, target: Target) -> str:
    """FANUC UTOOL / UFRAME by direct entry: X, Y, Z mm and W, P, R deg, R = Rz(R) Ry(P) Rx(W)."""
    what = f"UTOOL {target.index} (tool frame" if frame.kind == "tool" else f"UFRAME {target.index} (user frame"
    v = _xyzwpr(frame)
    return (f"! calib export: {_origin(frame)}; mm, deg, R = Rz(R) Ry(P) Rx(W)\n"
            f"! {what}, Direct Entry), comment {target.name}\n"
            + ", ".join(f"{k} = {x}" for k, x in zip("XYZWPR", v)) + "\n")


def yaskawa(frame, target: Target) -> str:
    """Yaskawa tool file: X, Y, Z mm and Rx, Ry, Rz deg as FANUC's W, P, R; a user frame is
    taught by three points (ORG, XX on its x axis, XY in its x-y plane), given in mm."""
    T = frame.parent_from_child
    if frame.kind == "tool":
        v = _xyzwpr(frame)
        return (f"// calib export: {_origin(frame)}; mm, deg, R = Rz(Rz) Ry(Ry) Rx(Rx)\n"
                f"// TOOL {target.index} {target.name}\n"
                + ", ".join(f"{k} = {x}" for k, x in zip(("X", "Y", "Z", "Rx", "Ry", "Rz"), v)) + "\n")
    org, xx, xy = T[:3, 3], T[:3, 3] + 100.0 * T[:3, 0], T[:3, 3] + 100.0 * T[:3, 1]
    lines = [f"{k} = {', '.join(_mm(p))}" for k, p in (("ORG", org), ("XX", xx), ("XY", xy))]
    return (f"// calib export: {_origin(frame)}; user frame by three points in the robot frame, mm\n"
            f"// USER FRAME {target.index} {target.name}: XX is 100 mm along x, XY 100 mm along y\n"
            + "\n".join(lines) + "\n")


def staubli(frame, target: Target) -> str:
    """Stäubli VAL3 ``trsf`` {x, y, z, rx, ry, rz}: mm, deg, R = Rx(rx) Ry(ry) Rz(rz)."""
    T = frame.parent_from_child
    v = [*_mm(T[:3, 3]), *_deg(xyz_deg_from_matrix(T[:3, :3]))]
    var = f"{'t' if frame.kind == 'tool' else 'f'}{target.name}"
    return (f"// calib export: {_origin(frame)}; mm, deg, R = Rx(rx) Ry(ry) Rz(rz)\n"
            f"{var}.trsf = {{{', '.join(v)}}}\n")


def urdf(frame, target: Target) -> str:
    """A URDF fixed ``<joint>``: origin xyz in m, rpy in rad (fixed axes: R = Rz(y) Ry(p) Rx(r))."""
    T = frame.parent_from_child
    a, b, c = np.radians(zyx_deg_from_matrix(T[:3, :3]))
    return (f"<!-- calib export: {_origin(frame)}; m, rad, rpy: R = Rz(yaw) Ry(pitch) Rx(roll) -->\n"
            f'<joint name="{target.name}_joint" type="fixed">\n'
            f'  <parent link="{target.parent}"/>\n'
            f'  <child link="{target.name}"/>\n'
            f'  <origin xyz="{" ".join(_si(T[:3, 3] / 1000.0))}" rpy="{" ".join(_si((c, b, a)))}"/>\n'
            "</joint>\n")


def _xyz_quaternion(T) -> tuple:
    w, x, y, z = quaternion_wxyz_from_matrix(T[:3, :3])
    return T[:3, 3] / 1000.0, (x, y, z, w)


def ros2(frame, target: Target) -> str:
    """``ros2 run tf2_ros static_transform_publisher`` with the named arguments (m, quaternion);
    the transform is frame-id_from_child-frame-id."""
    t, q = _xyz_quaternion(frame.parent_from_child)
    args = [f"--{k} {v}" for k, v in zip(("x", "y", "z"), _si(t))]
    args += [f"--{k} {number(v, 15)}" for k, v in zip(("qx", "qy", "qz", "qw"), q)]
    return (f"# calib export: {_origin(frame)}; m, quaternion x y z w\n"
            "ros2 run tf2_ros static_transform_publisher " + " ".join(args)
            + f" --frame-id {target.parent} --child-frame-id {target.name}\n")


def easy_handeye(frame, target: Target) -> str:
    """The YAML easy_handeye writes (``parameters`` and ``transformation``: m, quaternion), for
    its publisher: the transform from the effector (eye on hand) or the robot base to the camera."""
    import yaml

    t, q = _xyz_quaternion(frame.parent_from_child)
    on_hand = frame.kind == "tool"
    parameters = {"eye_on_hand": on_hand, "freehand_robot_movement": False, "move_group": "manipulator",
                  "move_group_namespace": "/", "namespace": f"/easy_handeye_eye_on_{'hand' if on_hand else 'base'}/",
                  "robot_base_frame": "base_link" if on_hand else target.parent,
                  "robot_effector_frame": target.parent if on_hand else "tool0",
                  "tracking_base_frame": target.name, "tracking_marker_frame": "mask"}
    transformation = {k: float(v) for k, v in zip(("x", "y", "z", "qx", "qy", "qz", "qw"), (*t, *q))}
    return (f"# calib export: {frame.what}; m, quaternion x y z w\n"
            + yaml.safe_dump({"parameters": parameters, "transformation": transformation}, default_flow_style=False))


@dataclass
class ExportFormat:
    """A format of :data:`FORMATS`: its writer, a one-line summary, the default frame name of a
    tool and of a base frame, the range of frame numbers, and whether it needs a hand-eye result."""

    write: object
    summary: str
    default_names: tuple = ("camera", "camera")
    index_ranges: tuple | None = None
    hand_eye_only: bool = False


#: The formats of ``calib export --to``: name -> :class:`ExportFormat`.
FORMATS = {
    "kuka": ExportFormat(kuka, "KUKA KRL TOOL_DATA / BASE_DATA (mm, deg, ZYX A B C)", ("CAMERA", "CAMERA"),
                         ((1, 16), (1, 32))),
    "abb": ExportFormat(abb, "ABB RAPID tooldata / wobjdata (mm, quaternion q1 = w)", ("tCamera", "wobjCamera")),
    "ur": ExportFormat(ur, "UR URScript p[x,y,z,rx,ry,rz] (m, rotation vector rad)"),
    "fanuc": ExportFormat(fanuc, "FANUC UTOOL / UFRAME X Y Z W P R (mm, deg)", ("CAMERA", "CAMERA"),
                          ((1, 10), (1, 9))),
    "yaskawa": ExportFormat(yaskawa, "Yaskawa tool X Y Z Rx Ry Rz / user frame ORG XX XY (mm, deg)",
                            ("CAMERA", "CAMERA"), ((0, 63), (1, 63))),
    "staubli": ExportFormat(staubli, "Staubli VAL3 trsf {x,y,z,rx,ry,rz} (mm, deg, XYZ)", ("Camera", "Camera")),
    "urdf": ExportFormat(urdf, "URDF fixed joint, origin xyz rpy (m, rad)", ("camera_optical_frame",) * 2),
    "ros2": ExportFormat(ros2, "ROS 2 static_transform_publisher arguments (m, quaternion)",
                         ("camera_optical_frame",) * 2),
    "easy_handeye": ExportFormat(easy_handeye, "easy_handeye calibration YAML (m, quaternion)",
                                 ("camera_optical_frame",) * 2, hand_eye_only=True),
}


_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,23}")
#: The parent frame of each (result kind, frame kind), for ROS: a tool hangs from the flange.
DEFAULT_PARENTS = {("handeye", "tool"): "tool0", ("handeye", "base"): "base_link", ("extrinsics", "base"): "world",
                   ("rig", "base"): "rig", ("rig", "tool"): "tool0"}


def export_text(path, to: str, *, frame: str | None = None, name: str | None = None, index: int | None = None,
                parent: str | None = None, camera: str | None = None) -> str:
    """The controller text of a result file's frame(s) (``calib export``).

    Parameters
    ----------
    path : str or path-like
        JSON of ``calib handeye``, ``calib extrinsics`` or ``calib rig``.
    to : str
        A format of :data:`FORMATS`.
    frame : {"tool", "base"}, optional
        The kind wanted (default: the result's own; see :func:`~calib.export.source.load_frames`).
    name : str, optional
        The frame's name on the controller (default: the format's, or a rig camera's name);
        letters, digits and _, starting with a letter, at most 24 characters.
    index : int, optional
        Its number (KUKA TOOL_DATA[n], FANUC UTOOL n, Yaskawa tool n; default the range's
        start); a rig's cameras take n, n + 1, ….
    parent : str, optional
        The parent frame for ROS (default tool0 for a tool, base_link for an eye-to-hand
        camera, world for extrinsics, rig for a rig).
    camera : str, optional
        One camera of a rig result.

    Returns
    -------
    str

    Raises
    ------
    InputError
        An unknown format, a result that is not of the kind asked for or that the format cannot
        take, a transform that is not rigid, a bad name or number.
    """
    if to not in FORMATS:
        raise InputError(f"unknown format {to!r}: expected one of {', '.join(FORMATS)}")
    fmt = FORMATS[to]
    kind, frames = load_frames(path, frame, camera)
    if fmt.hand_eye_only and kind != "handeye":
        raise InputError(f"--to {to} needs a hand-eye result (calib handeye --json); this is a {kind} result",
                         f"result {os.fspath(path)}")
    first = 1 if index is None else index
    if fmt.index_ranges is not None:
        lo, hi = fmt.index_ranges[FRAME_KINDS.index(frames[0].kind)]
        if not lo <= first <= hi - len(frames) + 1:
            last = "" if len(frames) == 1 else f" (to {first + len(frames) - 1}, one per camera)"
            raise InputError(f"{frames[0].kind} number {first}{last} is out of range for {to}: {lo} to {hi}")
    parts = []
    for k, f in enumerate(frames):
        label = name if name is not None else \
            (f.name if kind == "rig" or len(frames) > 1 else fmt.default_names[FRAME_KINDS.index(f.kind)])
        if not _NAME.fullmatch(label):
            raise InputError(f"frame name {brief(label)} is not a name a controller takes (letters, digits and _, "
                             "starting with a letter, at most 24 characters): give --name")
        parts.append(fmt.write(f, Target(label, first + k, parent or DEFAULT_PARENTS[(kind, f.kind)])))
    return "\n".join(parts)
