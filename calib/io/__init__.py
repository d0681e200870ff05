"""Files: points files (:mod:`.points`), robot poses (:mod:`.robot`) and controllers' pose forms
(:mod:`.controller`), OpenCV FileStorage output
(:mod:`.opencv_yaml`), hardened reading of every input (:mod:`.read`) and atomic writes (:mod:`.safe`)."""

from .controller import (
    LITERAL_FORMS,
    literal_form,
    matrix_from_quaternion_wxyz,
    matrix_from_rotvec,
    matrix_from_xyz_deg,
    matrix_from_zyx_deg,
    parse_pose_literal,
    quaternion_wxyz_from_matrix,
    rotvec_from_matrix,
    xyz_deg_from_matrix,
    zyx_deg_from_matrix,
)
from .opencv_yaml import DISTORTION_FIT_GRID, opencv_distortion, write_camera_yaml, write_opencv_yaml
from .points import load_points, save_points
from .read import safe_load_yaml
from .robot import (
    MATRIX_LAST_ROW_TOL,
    MATRIX_ORTHONORMAL_TOL,
    ROBOT_EULER_COLUMNS,
    ROBOT_QUATERNION_COLUMNS,
    ROBOT_ROTATIONS,
    ROBOT_UNITS,
    UNITS_RATIO_RANGE,
    load_robot_poses,
    pose_for_image,
    poses_for_images,
    robot_units_warning,
)
from .safe import write_atomic, write_in_place, write_json

__all__ = [
    "LITERAL_FORMS", "literal_form", "parse_pose_literal",
    "zyx_deg_from_matrix", "matrix_from_zyx_deg", "xyz_deg_from_matrix", "matrix_from_xyz_deg",
    "quaternion_wxyz_from_matrix", "matrix_from_quaternion_wxyz", "rotvec_from_matrix", "matrix_from_rotvec",
    "safe_load_yaml",
    "load_points",
    "save_points",
    "write_atomic",
    "write_in_place",
    "write_json",
    "DISTORTION_FIT_GRID",
    "opencv_distortion",
    "write_opencv_yaml", "write_camera_yaml",
    "UNITS_RATIO_RANGE",
    "robot_units_warning",
    "ROBOT_QUATERNION_COLUMNS",
    "ROBOT_EULER_COLUMNS",
    "ROBOT_UNITS",
    "ROBOT_ROTATIONS",
    "MATRIX_LAST_ROW_TOL",
    "MATRIX_ORTHONORMAL_TOL",
    "load_robot_poses", "pose_for_image", "poses_for_images",
]
