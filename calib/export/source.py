"""The frames a result file holds, as a controller sees them: :class:`Frame` and :func:`load_frames`.

A hand-eye result (``calib handeye --json``) gives one frame: eye-in-hand, flange_from_camera
is a **tool** (its TCP at the camera's optical centre, z along the optical axis); eye-to-hand,
world_from_camera is a **base** (user) frame in the robot base frame. An extrinsics result
(``calib extrinsics --json``) gives world_from_camera, a base frame in the world (target) frame.
A rig result (``calib rig --json``) gives each camera's rig_from_camera: base frames in the rig
frame, or tool frames when the rig frame is the flange. A rig on a robot (``calib handeye --rig
--json``) gives each camera's hand-eye frame, named by the camera.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..checks import brief
from ..errors import InputError
from ..io.read import load_json
from ..transforms import nearest_rotation

#: Frame kinds: a tool (TCP) on the flange, or a base / user frame in the robot base or world frame.
FRAME_KINDS = ("tool", "base")
#: Largest result file, bytes (64 MiB: a hand-eye result holds every station, some 1.7 kB each).
MAX_RESULT_BYTES = 64 << 20
#: Tolerances on a result's 4×4: its last row against (0, 0, 0, 1), and max |RᵀR − I|.
LAST_ROW_TOL = 1e-9
ORTHONORMAL_TOL = 1e-6


@dataclass
class Frame:
    """One frame to hand to a controller.

    Attributes
    ----------
    name : str
        The frame's name (the camera's, or "camera").
    kind : {"tool", "base"}
    parent_from_child : ndarray (4, 4)
        flange_from_camera (tool), or world_from_camera / rig_from_camera (base), mm.
    what : str
        The transform's name in the result, e.g. "flange_from_camera".
    eye_in_hand : bool or None
        For a hand-eye result; None otherwise.
    """

    name: str
    kind: str
    parent_from_child: np.ndarray
    what: str
    eye_in_hand: bool | None = None


def check_rigid(value, what: str) -> np.ndarray:
    """``value`` as a rigid 4×4 (mm), its rotation made exactly orthonormal.

    Raises
    ------
    InputError
        Not a 4×4 of numbers, a last row not (0, 0, 0, 1) to :data:`LAST_ROW_TOL`, or a
        rotation not orthonormal to :data:`ORTHONORMAL_TOL` with det +1 (not a rotation).
    """
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"`{what}` is not a 4×4 matrix of numbers (got {brief(value)})")
    if np.abs(T[3] - (0, 0, 0, 1)).max() > LAST_ROW_TOL:
        raise InputError(f"`{what}`: the last row is {T[3].tolist()}, expected 0, 0, 0, 1")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > ORTHONORMAL_TOL or det < 0:
        raise InputError(f"`{what}`: the rotation is not a rotation (max |RᵀR − I| = {err:.2g}, det = {det:.6g}; "
                         f"expected orthonormal to {ORTHONORMAL_TOL:g}, det +1)")
    T[:3, :3] = nearest_rotation(R)
    T[3] = (0, 0, 0, 1)
    return T


def _hand_eye(data: dict) -> list:
    eye_in_hand = data.get("eye_in_hand")
    if not isinstance(eye_in_hand, bool):
        raise InputError("`eye_in_hand` is not true or false")
    what = "flange_from_camera" if eye_in_hand else "world_from_camera"
    return [Frame("camera", "tool" if eye_in_hand else "base", check_rigid(data.get(what), what), what, eye_in_hand)]


def _rig(data: dict) -> list:
    cameras = data["cameras"]
    if not isinstance(cameras, list) or not cameras:
        raise InputError("`cameras` is not a list of cameras")
    frames = []
    for k, cam in enumerate(cameras):
        if not isinstance(cam, dict):
            raise InputError(f"`cameras[{k}]` is not a mapping")
        name = cam.get("name", f"camera{k}")
        if not isinstance(name, str) or not name:
            raise InputError(f"`cameras[{k}].name` is not a name")
        frames.append(Frame(name, "base", check_rigid(cam.get("rig_from_camera"), f"cameras[{k}].rig_from_camera"),
                            "rig_from_camera"))
    return frames


def _rig_hand_eye(data: dict) -> list:
    """A rig on a robot (``calib handeye --rig --json``): each camera's flange_from_camera (a tool)
    or world_from_camera (a base frame), named by the camera."""
    eye_in_hand = data.get("eye_in_hand")
    if not isinstance(eye_in_hand, bool):
        raise InputError("`eye_in_hand` is not true or false")
    what = "flange_from_camera" if eye_in_hand else "world_from_camera"
    frames = []
    for k, cam in enumerate(_rig(data)):
        T = check_rigid(data["cameras"][k].get(what), f"cameras[{k}].{what}")
        frames.append(Frame(cam.name, "tool" if eye_in_hand else "base", T, what, eye_in_hand))
    return frames


def result_frames(data) -> tuple[str, list]:
    """(result kind, frames) of a parsed result: "handeye", "extrinsics" or "rig"; see the module."""
    if not isinstance(data, dict):
        raise InputError("not a calib result (expected a JSON object)")
    if "cameras" in data and "eye_in_hand" in data:  # a rig on a robot: one hand-eye frame per camera
        return "handeye", _rig_hand_eye(data)
    if "cameras" in data:
        return "rig", _rig(data)
    if "eye_in_hand" in data:
        return "handeye", _hand_eye(data)
    if "world_from_camera" in data and "camera_from_world" in data:
        return "extrinsics", [Frame("camera", "base", check_rigid(data["world_from_camera"], "world_from_camera"),
                                    "world_from_camera")]
    raise InputError("not a result of calib handeye, extrinsics or rig (no `eye_in_hand`, `world_from_camera` "
                     "or `cameras`)")


def load_frames(path: str | os.PathLike, frame: str | None = None, camera: str | None = None) -> tuple[str, list]:
    """The frames of a result file, checked against the kind asked for.

    Parameters
    ----------
    path : str or path-like
        JSON of ``calib handeye``, ``calib extrinsics`` or ``calib rig``.
    frame : {"tool", "base"}, optional
        The kind wanted; default: the result's own. A hand-eye or extrinsics result has one
        kind (an eye-in-hand camera is a tool, never a base); a rig's cameras are base frames
        in the rig frame, or tools when the rig frame is the flange (``frame="tool"``).
    camera : str, optional
        A rig's camera by name (default: all of them).

    Returns
    -------
    (str, list of Frame)
        The result kind ("handeye", "extrinsics", "rig") and its frames.

    Raises
    ------
    InputError
        Not a result, a transform that is not rigid, a frame kind the result is not, or an
        unknown camera; the message names the file.
    """
    source = f"result {os.fspath(path)}"
    try:
        kind, frames = result_frames(load_json(path, source, MAX_RESULT_BYTES))
        if camera is not None:
            if kind != "rig" and len(frames) == 1:
                raise InputError(f"--camera picks a camera of a rig result; this is a {kind} result")
            frames = [f for f in frames if f.name == camera]
            if not frames:
                raise InputError(f"no camera named {brief(camera)} in `cameras`")
        if frame is not None and frame != frames[0].kind:
            if kind != "rig":
                raise InputError(_wrong_kind(kind, frames[0], frame))
            frames = [Frame(f.name, frame, f.parent_from_child, f.what) for f in frames]
        return kind, frames
    except InputError as exc:
        raise exc.with_source(source) from None


def _wrong_kind(kind: str, frame: Frame, wanted: str) -> str:
    if kind == "handeye":
        mount = "eye-in-hand: its flange_from_camera is a tool" if frame.eye_in_hand else \
            "eye-to-hand: its world_from_camera is a base frame (the camera is fixed)"
        return f"a {wanted} frame was asked for, but the hand-eye result is {mount}"
    return (f"a {wanted} frame was asked for, but an extrinsics result's world_from_camera is a base frame "
            "(the camera in the target's world frame)")
