"""Has the cell drifted, and what does the calibration mean at the tool?

:mod:`~calib.check.stored` (a hand-eye result read back: :func:`load_calibration`),
:mod:`~calib.check.drift` (:func:`check_drift`, the χ² test of new stations against it),
:mod:`~calib.check.workpoint` (:func:`work_point_sigma`, the σ of a point located through a
calibration, and its map over a workspace).
"""

from .drift import DEFAULT_CONFIDENCE, MIN_CHECK_STATIONS, PARTS, DriftCheck, check_drift
from .stored import StoredCalibration, calibration_from_dict, load_calibration
from .workpoint import WorkPointSigma, point_jacobian, sigma_over_points, work_point_sigma, world_from_camera_covariance

__all__ = ["DEFAULT_CONFIDENCE", "MIN_CHECK_STATIONS", "PARTS", "DriftCheck", "StoredCalibration", "WorkPointSigma",
           "calibration_from_dict", "check_drift", "load_calibration", "point_jacobian", "sigma_over_points",
           "work_point_sigma", "world_from_camera_covariance"]
