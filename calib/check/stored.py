"""A stored hand-eye calibration, read back from the JSON of ``calib handeye``: the chain's
transforms, the calibrated intrinsics, the full covariance of (X, Y, intrinsics) and the noise
model the calibration found (pixel σ, robot-pose σ).

X is flange_from_camera (eye-in-hand) or world_from_camera (eye-to-hand); Y is world_from_mask
or flange_from_mask. The covariance is over the left increments of X and Y (a small rotation
ω about the axes of the transform's left-hand frame, rad, and a translation τ, mm:
``R = Exp(ω) R0``, ``t = t0 + τ``), then the estimated intrinsics, in the order of its
``parameters`` list (:func:`calib.handeye.model.uncertainty_summary`). A Y that was given (mask
pose known) has no rows: it is taken as exact.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..camera.projection import ProjectionModel
from ..checks import check_transform
from ..errors import InputError
from ..io.read import load_json

#: The names of X and Y by mount (True: eye-in-hand).
TRANSFORM_NAMES = {True: ("flange_from_camera", "world_from_mask"), False: ("world_from_camera", "flange_from_mask")}
_AXES = ("wx", "wy", "wz", "tx", "ty", "tz")


@dataclass(frozen=True)
class StoredCalibration:
    """A hand-eye calibration as ``calib check`` uses it.

    Attributes
    ----------
    eye_in_hand : bool
    X, Y : ndarray (4, 4)
        The hand-eye transform and the mask pose (module docstring), mm.
    camera : Camera
        With the calibrated intrinsics.
    intrinsics : tuple of str
        The estimated intrinsics, in the covariance's order (f, sx, cx, cy, kappa1, k1, k2).
    covariance : ndarray (12 + n, 12 + n)
        Of (X increment, Y increment, intrinsics); Y's rows and columns are zero when Y was given.
    y_known : bool
        Y was given (not estimated).
    pixel_sigma_px : float
    robot_sigma : (float, float)
        The robot-pose σ per axis, (deg, mm), estimated from the calibration's data.
    n_stations : int
        Stations of the calibration.
    refits : list of ndarray (4, 4)
        X of each leave-one-station-out refit, when the JSON has them.
    reported_covariance_x : ndarray (6, 6) or None
        The covariance behind the reported σ of X (``uncertainty.covariance``; with
        ``model_covariance`` stored, ``covariance`` is the error model's, this the cluster one).
    covariance_robot : (ndarray, ndarray) or None
        The parts of ``covariance`` proportional to σ_r² and to σ_t² (``model_covariance_robot``),
        same shape; None when the calibration did not store them.
    robot_log_covariance : ndarray (2, 2) or None
        Cov of (log σ_r, log σ_t) as estimated (``validation.robot_sigma_log_covariance``, REML).
    covariance_adjustment : ndarray or None
        Kenward–Roger's addition to ``covariance`` for a MAP calibration's estimated weights
        (``model_covariance_robot.kenward_roger``), same shape; calib check adds it.
    robot_model : str or None
        The calibration's ``robot_model`` ("exact", "exact+robot", "estimated", "given"), when stored.
    """

    eye_in_hand: bool
    X: np.ndarray
    Y: np.ndarray
    camera: Camera
    intrinsics: tuple
    covariance: np.ndarray
    y_known: bool
    pixel_sigma_px: float
    robot_sigma: tuple
    n_stations: int
    refits: tuple = ()
    reported_covariance_x: np.ndarray | None = None
    covariance_robot: tuple | None = None
    robot_log_covariance: np.ndarray | None = None
    covariance_adjustment: np.ndarray | None = None
    robot_model: str | None = None

    @property
    def names(self) -> tuple:
        """(X's name, Y's name): flange_from_camera, world_from_mask or world_from_camera, flange_from_mask."""
        return TRANSFORM_NAMES[self.eye_in_hand]

    @property
    def covariance_x(self) -> np.ndarray:
        """(6, 6) covariance of X's increment (ω rad, τ mm) behind its reported σ (what a work point's σ uses)."""
        return self.covariance[:6, :6] if self.reported_covariance_x is None else self.reported_covariance_x


def load_calibration(path: str | os.PathLike, camera: Camera) -> StoredCalibration:
    """Read the JSON of ``calib handeye`` at ``path``; ``camera`` is the camera file the calibration
    started from (its model; the calibrated intrinsics come from the JSON).

    Raises
    ------
    InputError
        Not a hand-eye result, or one without the covariance, naming the file.
    """
    source = f"calibration {path}"
    data = load_json(path, source)
    try:
        return calibration_from_dict(data, camera)
    except InputError as exc:
        raise exc.with_source(source) from None


def calibration_from_dict(data, camera: Camera) -> StoredCalibration:
    """:class:`StoredCalibration` from the mapping of :meth:`calib.handeye.HandEyeResult.to_dict`."""
    if not isinstance(data, dict) or not isinstance(data.get("eye_in_hand"), bool) or "hand_eye" not in data:
        raise InputError("not a result of calib handeye (no eye_in_hand and hand_eye keys): calib check needs "
                         "the JSON that calib handeye --json wrote")
    eye_in_hand = data["eye_in_hand"]
    x_name, y_name = TRANSFORM_NAMES[eye_in_hand]
    X = check_transform(data.get(x_name), x_name)
    Y = check_transform(data.get(y_name), y_name)
    unc = data.get("uncertainty") or {}
    cov = unc.get("model_covariance") or unc.get("covariance") or {}  # model_covariance: see docs/check.md
    names, matrix = cov.get("parameters"), cov.get("matrix")
    if not isinstance(names, list) or matrix is None:
        raise InputError("has no uncertainty.covariance: rerun calib handeye with this version to store it")
    full = _full_covariance(names, np.asarray(matrix, dtype=float), x_name, y_name)
    intr = tuple(n for n in names if not n.startswith((x_name + ".", y_name + ".")))
    robot = (data.get("validation") or {}).get("robot_sigma") or {}
    sigma_px = unc.get("pixel_sigma_px")
    if not (isinstance(sigma_px, (int, float)) and sigma_px > 0):
        raise InputError("has no uncertainty.pixel_sigma_px > 0")
    refits = ((data.get("validation") or {}).get("refits") or {}).get(x_name) or []
    reported = None
    if unc.get("model_covariance") and (unc.get("covariance") or {}).get("parameters") == names:
        reported = _full_covariance(names, np.asarray(unc["covariance"]["matrix"], dtype=float), x_name,
                                    y_name)[:6, :6]
    return StoredCalibration(eye_in_hand, X, Y, calibrated_camera(camera, data.get("camera"), intr), intr, full,
                             not any(n.startswith(y_name + ".") for n in names), float(sigma_px),
                             (float(robot.get("rotation_deg", 0.0)), float(robot.get("position_mm", 0.0))),
                             int(data.get("n_stations", 0)), tuple(np.asarray(T, dtype=float) for T in refits),
                             reported, *_robot_terms(unc, data.get("validation") or {}, names, x_name, y_name),
                             data.get("robot_model") if isinstance(data.get("robot_model"), str) else None)


def _robot_terms(unc: dict, validation: dict, names: list, x_name: str, y_name: str) -> tuple:
    """(covariance_robot, robot_log_covariance, covariance_adjustment) of :class:`StoredCalibration`, or Nones."""
    parts, logc = unc.get("model_covariance_robot"), validation.get("robot_sigma_log_covariance")
    if logc is not None:
        logc = np.asarray(logc, dtype=float)
        if logc.shape != (2, 2) or not np.all(np.isfinite(logc)):
            raise InputError("validation.robot_sigma_log_covariance must be 2 x 2 finite numbers")
    if not isinstance(parts, dict) or parts.get("parameters") != names:
        return None, logc, None
    kr = parts.get("kenward_roger")
    return tuple(_full_covariance(names, np.asarray(parts[k], dtype=float), x_name, y_name)
                 for k in ("rotation", "position")), logc, \
        None if kr is None else _full_covariance(names, np.asarray(kr, dtype=float), x_name, y_name)


def _full_covariance(names: list, matrix: np.ndarray, x_name: str, y_name: str) -> np.ndarray:
    """The covariance over (X, Y, intrinsics) with zero rows for a given Y."""
    if matrix.shape != (len(names), len(names)) or not np.all(np.isfinite(matrix)):
        raise InputError(f"uncertainty.covariance.matrix must be {len(names)} x {len(names)} finite numbers")
    order = [f"{x_name}.{a}" for a in _AXES] + [f"{y_name}.{a}" for a in _AXES]
    if names[:6] != order[:6]:
        raise InputError(f"uncertainty.covariance.parameters must start with {', '.join(order[:6])}")
    intr = [n for n in names if n not in order]
    full_names = order + intr
    index = [full_names.index(n) for n in names]
    full = np.zeros((len(full_names), len(full_names)))
    full[np.ix_(index, index)] = matrix
    return full


def calibrated_camera(camera: Camera, stored: dict | None, intrinsics: tuple) -> Camera:
    """``camera`` with the calibrated values of the estimated ``intrinsics``, read from the result's
    ``camera`` mapping (the same model as the calibration's fit, :class:`ProjectionModel`)."""
    if not intrinsics:
        return camera
    if not isinstance(stored, dict):
        raise InputError(f"estimated {', '.join(intrinsics)} but has no camera key with their values: rerun "
                         "calib handeye with this version")
    values = {"f": stored.get("focal_mm"), "sx": stored.get("sx"), "cx": stored.get("cx"), "cy": stored.get("cy"),
              "kappa1": stored.get("kappa1", 0.0)}
    dist = stored.get("dist_coeffs") or [0.0, 0.0]
    values.update(k1=dist[0], k2=dist[1])
    model = ProjectionModel(camera, ("rx", "ry", "rz", "tx", "ty", "tz", *intrinsics), np.zeros((1, 3)))
    x = np.zeros(6 + len(intrinsics))
    for i, n in enumerate(intrinsics):
        if not isinstance(values[n], (int, float)):
            raise InputError(f"camera.{n} must be a number")
        x[6 + i] = values[n]
    return model.camera_for(x)
