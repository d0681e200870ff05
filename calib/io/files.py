"""The names of the former single files module, kept for code that imports
``calib.io.files``. They live in :mod:`.safe` (safe YAML reading, atomic writes),
:mod:`.points` (points files), :mod:`.robot` (robot poses) and :mod:`.opencv_yaml` (OpenCV
FileStorage output); new code imports them from :mod:`calib.io`."""

from .opencv_yaml import DISTORTION_FIT_GRID, opencv_distortion, write_opencv_yaml
from .points import load_points, save_points
from .robot import (
    MATRIX_LAST_ROW_TOL,
    MATRIX_ORTHONORMAL_TOL,
    ROBOT_EULER_COLUMNS,
    ROBOT_QUATERNION_COLUMNS,
    ROBOT_ROTATIONS,
    ROBOT_UNITS,
    UNITS_RATIO_RANGE,
    load_robot_poses,
    robot_units_warning,
)
from .safe import safe_load_yaml, write_atomic, write_in_place, write_json

__all__ = [
    "safe_load_yaml", "write_atomic", "write_in_place", "write_json",
    "load_points", "save_points",
    "DISTORTION_FIT_GRID", "opencv_distortion", "write_opencv_yaml",
    "UNITS_RATIO_RANGE", "robot_units_warning", "ROBOT_QUATERNION_COLUMNS", "ROBOT_EULER_COLUMNS", "ROBOT_UNITS",
    "ROBOT_ROTATIONS", "MATRIX_LAST_ROW_TOL", "MATRIX_ORTHONORMAL_TOL", "load_robot_poses",
]
