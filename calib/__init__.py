"""calib: camera extrinsics from 2-D/3-D line correspondences (Tsai's camera model; paper 2),
robot hand-eye calibration, and laser slit-light sensors (paper 1).

One subpackage per concept: :mod:`calib.camera`, :mod:`calib.extrinsics`, :mod:`calib.targets`,
:mod:`calib.handeye`, :mod:`calib.intrinsics`, :mod:`calib.rig`, :mod:`calib.pictures`, :mod:`calib.slit`,
:mod:`calib.io`,
and the command line :mod:`calib.cli`.
The names below are the API that robot scripts import.

Conventions (docs/conventions.md): transforms are 4×4 ``a_from_b`` arrays
(``p_a = a_from_b @ p_b``), lengths in mm, pixels for frame-buffer coordinates, radians in the
API and degrees in reports; Euler angles are z-y-x, ``R = Rz(tilt) Ry(swing) Rx(spin)``.

The names and subpackages are imported on first use (:func:`__getattr__`): ``import calib``
costs little, and ``calib --help`` imports neither the solvers nor scipy. ``from calib import
solve_extrinsics`` and ``calib.camera`` work as before.
"""

from .errors import CalibrationError, DegenerateConfigurationError, InputError, PointsBehindCameraError

__version__ = "0.2.0.dev0"

__all__ = [
    "Camera", "load_camera", "camera_from_dict",
    "CalibrationError", "DegenerateConfigurationError", "InputError", "PointsBehindCameraError",
    "solve_extrinsics", "solve_extrinsics_from_lines", "calibrate_hand_eye", "HandEyeResult",
    "calibrate_rig_hand_eye", "RigHandEyeResult",
    "calibrate_intrinsics", "IntrinsicsResult", "calibrate_rig", "RigResult",
    "LineCorrespondences", "lines_from_points", "lines_from_explicit",
    "ExtrinsicsResult", "Result", "IncrementalExtrinsics", "RecursiveLeastSquares",
    "Mask", "load_mask", "Detection", "detect", "detect_file", "read_image", "ImageError", "MaskNotFoundError",
]

_CAMERA = ("Camera", "load_camera", "camera_from_dict")
_EXTRINSICS = ("solve_extrinsics", "solve_extrinsics_from_lines", "LineCorrespondences", "lines_from_points",
               "lines_from_explicit", "ExtrinsicsResult", "Result", "IncrementalExtrinsics", "RecursiveLeastSquares")
_HANDEYE = ("calibrate_hand_eye", "HandEyeResult", "calibrate_rig_hand_eye", "RigHandEyeResult")
_INTRINSICS = ("calibrate_intrinsics", "IntrinsicsResult")
_RIG = ("calibrate_rig", "RigResult")
_TARGETS = ("Mask", "load_mask", "Detection", "detect", "detect_file", "read_image", "ImageError", "MaskNotFoundError")
#: The subpackages and modules that ``import calib`` made attributes of ``calib`` before they
#: were imported on first use (``calib.transforms.make_transform`` after ``import calib``).
_MODULES = ("camera", "checks", "extrinsics", "handeye", "intrinsics", "io", "targets", "transforms")


def __getattr__(name: str):
    """A name of :data:`__all__` or a subpackage, imported on first use and then kept."""
    if name in _CAMERA or name == "camera":
        import calib.camera as home
    elif name in _EXTRINSICS or name == "extrinsics":
        import calib.extrinsics as home
    elif name in _HANDEYE or name == "handeye":
        import calib.handeye as home
    elif name in _INTRINSICS or name == "intrinsics":
        import calib.intrinsics as home
    elif name in _RIG:
        import calib.rig as home
    elif name in _TARGETS or name == "targets":
        import calib.targets as home
    elif name == "checks":
        import calib.checks as home
    elif name == "io":
        import calib.io as home
    elif name == "transforms":
        import calib.transforms as home
    else:
        raise AttributeError(f"module 'calib' has no attribute {name!r}")
    value = home if name in _MODULES else getattr(home, name)
    globals()[name] = value
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(__all__) | set(_MODULES))
