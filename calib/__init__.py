"""calib: camera extrinsics from 2-D/3-D line correspondences (Tsai's camera model; paper 2),
robot hand-eye calibration, and laser slit-light sensors (paper 1).

One subpackage per concept: :mod:`calib.camera`, :mod:`calib.extrinsics`, :mod:`calib.targets`,
:mod:`calib.handeye`, :mod:`calib.slit`, :mod:`calib.io`, and the command line :mod:`calib.cli`.
The names below are the API that robot scripts import.

Conventions (docs/conventions.md): transforms are 4×4 ``a_from_b`` arrays
(``p_a = a_from_b @ p_b``), lengths in mm, pixels for frame-buffer coordinates, radians in the
API and degrees in reports; Euler angles are z-y-x, ``R = Rz(tilt) Ry(swing) Rx(spin)``.
"""

from . import _compat
from .camera import Camera, camera_from_dict, load_camera
from .errors import CalibrationError, DegenerateConfigurationError, InputError, PointsBehindCameraError
from .extrinsics import (
    IncrementalExtrinsics,
    LineCorrespondences,
    RecursiveLeastSquares,
    Result,
    lines_from_explicit,
    lines_from_points,
    solve_extrinsics,
    solve_extrinsics_from_lines,
)
from .handeye import HandEyeResult, calibrate_hand_eye
from .targets import Detection, ImageError, Mask, MaskNotFoundError, detect, detect_file, load_mask, read_image

__version__ = "0.2.0.dev0"

_compat.install()

__all__ = [
    "Camera", "load_camera", "camera_from_dict",
    "CalibrationError", "DegenerateConfigurationError", "InputError", "PointsBehindCameraError",
    "solve_extrinsics", "solve_extrinsics_from_lines", "calibrate_hand_eye", "HandEyeResult",
    "LineCorrespondences", "lines_from_points", "lines_from_explicit",
    "Result", "IncrementalExtrinsics", "RecursiveLeastSquares",
    "Mask", "load_mask", "Detection", "detect", "detect_file", "read_image", "ImageError", "MaskNotFoundError",
]
