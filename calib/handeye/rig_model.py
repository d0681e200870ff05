"""A rig of cameras as the hand-eye chain's sensor: every camera projects through its fixed
camera_from_rig and its intrinsics (both from ``calib rig``), so one station of a rig on a robot
is one rig_from_mask seen by any subset of the cameras.

The joint hand-eye model (:mod:`calib.handeye.model`) carries a rig station as one
:class:`~calib.handeye.model.Station` whose points are every camera's, in camera order, with
``camera_index`` naming each point's camera; the chain then gives ``rig_from_mask_k = inv(X) @ A_k @ Y``
(X = flange_from_rig or world_from_rig) and :meth:`RigCameras.residuals_and_jacobian` takes the
points from the rig frame to each camera and projects them there. :class:`RigCameras` is the
chain's sensor as one camera's :class:`calib.handeye.sensor.CameraSensor` is (the methods of
:mod:`calib.handeye.sensor`), its intrinsics held.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera.files import camera_from_dict
from ..camera.projection import ProjectionModel
from ..errors import CalibrationError, InputError
from ..io.read import load_json
from ..transforms import apply_transform, invert_transform, make_transform, matrix_from_rvec, skew

__all__ = ["RigCameras", "load_rig_cameras", "rig_pose"]

_POSE = ("rx", "ry", "rz", "tx", "ty", "tz")


@dataclass(eq=False)
class RigCameras:
    """The cameras of a calibrated rig, held fixed in a hand-eye fit.

    Attributes
    ----------
    names : tuple of str
        The cameras, in the rig's order.
    cameras : tuple of Camera
        Each camera's intrinsics.
    camera_from_rig : ndarray (C, 4, 4)
        Each camera's pose in the rig frame (the rig result's rig_from_camera inverted), mm.
    reference : str or None
        The camera whose frame is the rig's.

    Equality is identity: a station's start pose was solved with these very cameras
    (:meth:`observed_pose`).
    """

    names: tuple
    cameras: tuple
    camera_from_rig: np.ndarray
    reference: str | None = None

    def intrinsic_values(self, intr) -> np.ndarray:
        """No intrinsic is estimated: (0,) (the sensor interface, :mod:`calib.handeye.sensor`)."""
        if len(intr):
            raise InputError(f"a rig's intrinsics are held: cannot estimate {', '.join(intr)}")
        return np.zeros(0)

    def with_intrinsics(self, intr, values) -> RigCameras:
        """The rig itself: its intrinsics are held."""
        return self

    def points_jacobian(self, p_sensor, uv, stations, intr, values) -> tuple:
        """r (2N,) and J (2N, 6) of points p_sensor (N, 3) (rig frame, mm) observed at uv (N, 2), the
        points of ``stations`` in order, each in its camera (:meth:`residuals_and_jacobian`)."""
        return self.residuals_and_jacobian(p_sensor, uv, np.concatenate([s.camera_index for s in stations]))

    def points_residuals(self, p_sensor, uv, stations) -> np.ndarray:
        """Projected minus observed pixels (N, 2) of points p_sensor (N, 3) (rig frame, mm) of ``stations``."""
        return self.project(p_sensor, np.concatenate([s.camera_index for s in stations])) - uv

    def observed_pose(self, s) -> np.ndarray | None:
        """Station s's own rig_from_mask (4, 4) from all its cameras (:func:`rig_pose`; its start pose,
        solved with this rig), or None when no camera gives one."""
        if s.camera_from_mask is not None and s.single_view_camera is self:
            return s.camera_from_mask
        try:
            return rig_pose(self, s.p_mask, s.uv, s.camera_index)
        except CalibrationError:
            return None

    def rig_from_camera(self, c: int) -> np.ndarray:
        """rig_from_camera (4, 4) of camera c, mm."""
        return invert_transform(self.camera_from_rig[c])

    def project(self, p_rig: np.ndarray, which: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of points p_rig (N, 3) (rig frame, mm), each in its camera ``which`` (N,)."""
        uv = np.empty((len(p_rig), 2))
        for c, cam in enumerate(self.cameras):
            sel = which == c
            if np.any(sel):
                uv[sel] = cam.project(apply_transform(self.camera_from_rig[c], p_rig[sel]))
        return uv

    def residuals_and_jacobian(self, p_rig: np.ndarray, uv: np.ndarray, which: np.ndarray) -> tuple:
        """Projected minus observed pixels of points p_rig (N, 3) in their cameras ``which`` (N,),
        r (2N,) (u, v of each point in turn), and J (2N, 6): their derivative with respect to
        (ω, τ) of a rig pose at zero applied to the points, ``p ↦ Exp(ω) p + τ`` (as
        :class:`~calib.camera.projection.ProjectionModel` gives it for one camera at a zero pose):
        ``∂uv/∂τ = J_c R_c`` and ``∂uv/∂ω = −J_c R_c [p]×``, J_c the camera's derivative with
        respect to its own points, R_c its camera_from_rig rotation."""
        r, J = np.empty((len(p_rig), 2)), np.empty((len(p_rig), 2, 6))
        for c, cam in enumerate(self.cameras):
            sel = np.flatnonzero(which == c)
            if not len(sel):
                continue
            T = self.camera_from_rig[c]
            m = ProjectionModel(cam, _POSE, apply_transform(T, p_rig[sel]))
            rc, Jc = m.residuals_and_jacobian(np.zeros(6), uv[sel])
            Jt = Jc.reshape(-1, 2, 6)[:, :, 3:] @ T[:3, :3]
            r[sel] = rc.reshape(-1, 2)
            J[sel, :, 3:] = Jt
            J[sel, :, :3] = -Jt @ skew(p_rig[sel])
        return r.ravel(), J.reshape(-1, 6)

    def pose_jacobian(self, rig_from_mask: np.ndarray, p_mask: np.ndarray, uv: np.ndarray, which: np.ndarray):
        """Residuals (2N,) and their derivative (2N, 6) with respect to a left rotation increment
        and a translation of rig_from_mask (``δR = [φ]× R``, ``δt``), the points p_mask (N, 3) mm."""
        r, J = self.residuals_and_jacobian(apply_transform(rig_from_mask, p_mask), uv, which)
        J[:, :3] += J[:, 3:] @ skew(rig_from_mask[:3, 3])
        return r, J

    def residuals(self, rig_from_mask: np.ndarray, p_mask: np.ndarray, uv: np.ndarray, which: np.ndarray):
        """Projected minus observed pixels (N, 2) of a station through rig_from_mask (4, 4)."""
        return self.project(apply_transform(rig_from_mask, p_mask), which) - uv

    @classmethod
    def from_rig_result(cls, result) -> RigCameras:
        """The cameras of a :class:`calib.rig.RigResult`."""
        return cls(tuple(result.names), tuple(result.cameras),
                   np.array([result.camera_from_rig(c) for c in range(len(result.names))]),
                   result.names[result.reference])


def load_rig_cameras(path: str | os.PathLike) -> RigCameras:
    """The cameras of a ``calib rig --json`` result: ``cameras`` [{``name``, ``camera_matrix``,
    ``dist_coeffs``, ``rig_from_camera``}].

    Raises
    ------
    InputError
        Not a JSON file, or not a rig result (naming what is missing), or a bad camera.
    """
    source = os.fspath(path)
    data = load_json(path, source)  # strict JSON under calib's size and nesting limits
    cams = data.get("cameras") if isinstance(data, dict) else None
    if not isinstance(cams, list) or not cams or not all(isinstance(c, dict) and "rig_from_camera" in c for c in cams):
        kind = _kind(data)
        raise InputError(f"not a calib rig result (no 'cameras' list with 'rig_from_camera'){kind}: give the JSON "
                         "that calib rig --json writes", source)
    names, cameras, poses = [], [], []
    for i, c in enumerate(cams):
        name = str(c.get("name", f"camera{i + 1}"))
        if name in names:
            raise InputError(f"the camera name {name!r} is given twice", source)
        try:
            cam = camera_from_dict({"model": "opencv", "camera_matrix": c.get("camera_matrix"),
                                    "dist_coeffs": c.get("dist_coeffs")})
            T = np.asarray(c["rig_from_camera"], dtype=float)
        except (InputError, TypeError, ValueError) as exc:
            raise InputError(f"camera {name!r}: {exc}", source) from None
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or \
                not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise InputError(f"camera {name!r}: rig_from_camera is not a 4×4 rigid transform", source)
        names.append(name)
        cameras.append(cam)
        poses.append(invert_transform(T))
    return RigCameras(tuple(names), tuple(cameras), np.array(poses), data.get("reference"))


def _kind(data) -> str:
    """What a JSON result that is not a rig's looks like it is, for the message."""
    if not isinstance(data, dict):
        return ""
    for key, what in (("flange_from_camera", "a hand-eye result"), ("world_from_camera", "an extrinsics or "
                      "hand-eye result"), ("camera_matrix", "a camera's result"), ("views", "a batch result")):
        if key in data:
            return f"; it looks like {what}"
    return ""


def rig_pose(rig: RigCameras, p_mask: np.ndarray, uv: np.ndarray, which: np.ndarray, *, iterations: int = 30):
    """rig_from_mask (4, 4) of one station from every camera's view of the mask: each camera's own
    ``cv2.solvePnP`` taken to the rig frame, the one that best explains all the pixels refined by
    Gauss–Newton on all of them (left rotation increments).

    Raises
    ------
    CalibrationError
        No camera gives a pose.
    """
    best = None
    for c, cam in enumerate(rig.cameras):
        sel = which == c
        if np.count_nonzero(sel) < 4:
            continue
        K, D = cam.camera_matrix(), np.asarray(cam.dist_coeffs if cam.dist_coeffs is not None else [], float)
        ok, rvec, tvec = cv2.solvePnP(p_mask[sel], uv[sel], K, D, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            continue
        T = rig.rig_from_camera(c) @ make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel())
        rms = float(np.sqrt(np.mean(rig.residuals(T, p_mask, uv, which) ** 2)))
        if np.isfinite(rms) and (best is None or rms < best[0]):
            best = (rms, T)
    if best is None:
        raise CalibrationError("no camera of the rig gives a pose of the mask")
    T = best[1]
    for _ in range(iterations):
        r, J = rig.pose_jacobian(T, p_mask, uv, which)
        d = -np.linalg.lstsq(J, r, rcond=None)[0]
        T = make_transform(matrix_from_rvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])
        if np.max(np.abs(d)) < 1e-13 * max(1.0, np.abs(T[:3, 3]).max()):
            break
    return T
