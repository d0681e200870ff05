"""Paper 1: laser slit-light sensors (Kim & Han, "The Position Estimation of a Body Using 2-D
Slit Light Vision Sensors").

A slit sensor projects a plane of laser light onto the body and returns 2-D points of the
stripe in that plane. Where the light crosses a straight corner line of the body (a *feature
line* a–b, fixed in the body frame), the stripe has a corner; its apex is the *measured
point*. Several sensors give several such points, and from them the pose of the body
relative to its nominal pose.

Frames (docs/conventions.md, docs/slit.md): ``ref`` (fixed, Z up), ``body`` (equal to ``ref``
at the nominal pose), ``sensor`` (light plane x = 0; measurements (y, z) mm) and ``robot``
(the base frame of the path to correct). Transforms are 4×4 arrays ``a_from_b`` with
``p_a = a_from_b @ p_b``; lengths in mm, angles in rad. The pose's rotation is z-y-x,
``R = Rz(tilt) Ry(swing) Rx(spin)``: paper 1's alpha, beta, gamma (eq 29).

Modules
-------
- :mod:`calib.slit.sensor`: sensor calibration (eqs 1–10).
- :mod:`calib.slit.corner`: the corner algorithm (section 2.1, Fig 2).
- :mod:`calib.slit.pose2d`: the analytic 2-D pose (section 3, eqs 11–28).
- :mod:`calib.slit.pose3d`: the exact model, A, and the linear (eq 63) and refined 3-D pose
  (section 4, eqs 29–63).
- :mod:`calib.slit.path`: robot path correction (eqs 64–65).
- :mod:`calib.slit.files`: the setup, measurements, path and pose files.
- :mod:`calib.slit.example`: the paper's numerical example (section 5) against its printed tables.
"""

from .corner import STRIPE_METHODS, Corner, NoCornerError, corner_from_image, fit_corner, stripe_centres
from .example import (
    PAPER_EQ66_A,
    PAPER_EQ66_V,
    PAPER_EQ67_A_PINV,
    compare_with_paper,
    example_data,
    example_text,
    paper_example_setup,
    row_labels,
)
from .files import (
    CALIBRATION_KEYS,
    SETUP_KEYS,
    load_measurements,
    load_path,
    load_pose_json,
    load_setup,
    save_path,
    setup_from_dict,
)
from .path import correct_path
from .pose2d import HorizontalFeatureLineError, Pose2D, estimate_pose_2d
from .pose3d import (
    CONDITION_WARNING,
    EULER_ZYX_NAMES,
    METHODS,
    PARALLEL_TOLERANCE,
    PARAMETERS,
    RANK_TOLERANCE,
    LineParallelToPlaneError,
    SlitPose,
    SlitSetup,
    estimate_pose_3d,
    intersect,
    jacobian,
)
from .sensor import light_plane, sensor_rotation, sensor_to_ref, sensor_transform, sensor_translation

__all__ = [
    "PARAMETERS",
    "EULER_ZYX_NAMES",
    "METHODS",
    "RANK_TOLERANCE",
    "CONDITION_WARNING",
    "PARALLEL_TOLERANCE",
    "HorizontalFeatureLineError",
    "LineParallelToPlaneError",
    "NoCornerError",
    "sensor_rotation",
    "sensor_translation",
    "sensor_transform",
    "sensor_to_ref",
    "light_plane",
    "Corner",
    "fit_corner",
    "STRIPE_METHODS",
    "stripe_centres",
    "corner_from_image",
    "Pose2D",
    "estimate_pose_2d",
    "intersect",
    "jacobian",
    "SlitPose",
    "SlitSetup",
    "estimate_pose_3d",
    "correct_path",
    "SETUP_KEYS",
    "CALIBRATION_KEYS",
    "setup_from_dict",
    "load_setup",
    "load_measurements",
    "load_path",
    "save_path",
    "load_pose_json",
    "paper_example_setup",
    "PAPER_EQ66_A",
    "PAPER_EQ66_V",
    "PAPER_EQ67_A_PINV",
    "row_labels",
    "compare_with_paper",
    "example_data",
    "example_text",
]
