"""The hand-eye chain's sensor: what sits at the chain's end and turns a station's points into pixels.

The joint model (:mod:`calib.handeye.model`) gives each station's pose of the mask in the
sensor's frame, ``sensor_from_mask_k = inv(X) @ A_k @ Y``: camera_from_mask for one camera,
rig_from_mask for a rig of cameras (:class:`calib.handeye.rig_model.RigCameras`). The core
(model, starts, validation) never asks which; it calls these methods, which both sensors have:

``intrinsic_values(intr)``
    (n,) the sensor's values of the estimated intrinsics ``intr`` (names of
    :func:`calib.camera.projection.parameter_names`; f in mm, S_x, cx and cy in px, κ1 in 1/mm²).
``with_intrinsics(intr, values)``
    The sensor with those intrinsics set to ``values`` (n,): the fit's sensor.
``points_jacobian(p_sensor, uv, stations, intr, values)``
    Projected minus observed pixels r (2N,) (u, v of each point in turn) of points p_sensor
    (N, 3) (sensor frame, mm; the points of ``stations`` in order, observed at ``uv`` (N, 2)),
    with the intrinsics ``intr`` at ``values``, and J (2N, 6 + n): their derivative with respect
    to (ω, τ) of a pose at zero applied to the points, ``p ↦ Exp(ω) p + τ``, then the intrinsics.
``points_residuals(p_sensor, uv, stations)``
    Projected minus observed pixels (N, 2) of those points, without the Jacobian.
``observed_pose(s)``
    Station s's own single-view sensor_from_mask (4, 4) with the sensor's intrinsics kept, or
    None when no pose is found (the validation measures its predictions against it).

A station's pixels through a pose are :func:`calib.handeye.model.station_residuals`, the pose's
derivative (a left rotation increment and a translation) :func:`calib.handeye.model.pose_jacobian`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..camera.projection import ProjectionModel
from ..errors import CalibrationError
from ..extrinsics.solve import solve_extrinsics

__all__ = ["CameraSensor"]

_POSE = ("rx", "ry", "rz", "tx", "ty", "tz")


@dataclass(frozen=True)
class CameraSensor:
    """One camera as the hand-eye chain's sensor (module docstring): its frame is the chain's end.

    Attributes
    ----------
    camera : Camera
        The camera's intrinsics (the start's, or a fit's).
    """

    camera: Camera

    def _model(self, intr, p_camera: np.ndarray) -> ProjectionModel:
        return ProjectionModel(self.camera, (*_POSE, *intr), p_camera)

    def intrinsic_values(self, intr) -> np.ndarray:
        """(n,) the camera's values of the intrinsics ``intr`` (f mm, S_x, cx and cy px, κ1 1/mm², k1, k2)."""
        if not len(intr):
            return np.zeros(0)
        start = self._model(intr, np.zeros((0, 3))).camera_values
        return np.array([start[n] for n in intr], dtype=float)

    def with_intrinsics(self, intr, values) -> CameraSensor:
        """The camera with the intrinsics ``intr`` set to ``values`` (n,) (the camera itself when there are none)."""
        return CameraSensor(self._model(intr, np.zeros((0, 3))).camera_for(np.r_[np.zeros(6), values]))

    def points_jacobian(self, p_sensor, uv, stations, intr, values) -> tuple:
        """r (2N,) and J (2N, 6 + n) of points p_sensor (N, 3) (camera frame, mm) observed at uv (N, 2)
        (module docstring); ``stations`` are not needed for one camera."""
        return self._model(intr, p_sensor).residuals_and_jacobian(np.r_[np.zeros(6), values], uv)

    def points_residuals(self, p_sensor, uv, stations) -> np.ndarray:
        """Projected minus observed pixels (N, 2) of points p_sensor (N, 3) (camera frame, mm)."""
        return self.camera.project(p_sensor) - uv

    def observed_pose(self, s) -> np.ndarray | None:
        """Station s's own camera_from_mask (4, 4) with this camera's intrinsics kept (f and S_x fixed).

        A station whose start pose was solved with f fixed and came out with exactly these
        intrinsics keeps that pose: solving again is the same problem."""
        if s.camera_from_mask is not None and s.single_view_camera is not None and s.single_view_camera == self.camera:
            return s.camera_from_mask
        try:
            return solve_extrinsics(s.p_mask, s.uv, self.camera, method="refined", fix_focal=True,
                                    fix_sx=True).camera_from_world
        except CalibrationError:
            return None
