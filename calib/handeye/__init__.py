"""Robot hand-eye calibration (paper 2, eq 18): flange_from_camera (eye-in-hand) or
world_from_camera (eye-to-hand) from robot poses and views of a mask.

Modules: :mod:`~calib.handeye.solver` (:func:`calibrate_hand_eye`), :mod:`~calib.handeye.starts`
(paper mode, Cartesian groups, OpenCV's solvers), :mod:`~calib.handeye.model` (the joint problem
and its fit), :mod:`~calib.handeye.refine` (one fit per robot model),
:mod:`~calib.handeye.uncertainty` (robot-pose error model, cluster covariance),
:mod:`~calib.handeye.validation` (leave one station out), :mod:`~calib.handeye.result`
(:class:`HandEyeResult`), :mod:`~calib.handeye.overlay` (per-station pictures and points files),
:mod:`~calib.handeye.rig` (:func:`calibrate_rig_hand_eye`: a rig of cameras on a robot),
:mod:`~calib.handeye.rig_model` (the rig's cameras as the chain's sensor) and
:mod:`~calib.handeye.sensor` (the sensor's interface, and one camera's :class:`CameraSensor`).
"""

from .model import joint_residuals
from .overlay import station_reprojections, write_station_overlays, write_station_points
from .refine import AUTO_DISAGREEMENT, AUTO_STRUCTURE_P, AUTO_STRUCTURE_P_RANGE, ROBOT_MODELS
from .result import HandEyeResult, pose_summary
from .rig import RigHandEyeResult, calibrate_rig_hand_eye
from .rig_model import RigCameras, load_rig_cameras
from .sensor import CameraSensor
from .solver import (
    FOCAL_SHIFT_SIGMAS,
    ILL_DETERMINED_FRACTION,
    JACKKNIFE_RATIO,
    NEAR_SINGULAR_CONDITION,
    OUTLIER_STATION_RATIO,
    ROBOT_EXACT_RATIO,
    ROBOT_SIGMA_WARN,
    calibrate_hand_eye,
)
from .starts import (
    CARTESIAN_TOL_DEG,
    HAND_EYE_METHODS,
    MIN_AXIS_ANGLE_DEG,
    MIN_MOTION_DEG,
    ROBOT_WORLD_METHODS,
    quiet_opencv,
    rotation_diversity,
)
from .uncertainty import ROBOT_LR_THRESHOLD, SIGMA_BOUNDS, cluster_covariance, estimate_error_model
from .validation import MAX_LOO_FOLDS

__all__ = [
    "HAND_EYE_METHODS", "ROBOT_MODELS", "CameraSensor", "HandEyeResult", "calibrate_hand_eye",
    "RigCameras", "RigHandEyeResult", "calibrate_rig_hand_eye", "load_rig_cameras",
    "cluster_covariance", "estimate_error_model", "joint_residuals", "pose_summary", "quiet_opencv",
    "rotation_diversity",
    "station_reprojections", "write_station_overlays", "write_station_points",
    # tuning constants of the solver (module-level in the single module they came from)
    "AUTO_DISAGREEMENT", "AUTO_STRUCTURE_P", "AUTO_STRUCTURE_P_RANGE", "CARTESIAN_TOL_DEG", "FOCAL_SHIFT_SIGMAS",
    "ILL_DETERMINED_FRACTION",
    "JACKKNIFE_RATIO",
    "MAX_LOO_FOLDS", "MIN_AXIS_ANGLE_DEG", "MIN_MOTION_DEG", "NEAR_SINGULAR_CONDITION", "OUTLIER_STATION_RATIO",
    "ROBOT_EXACT_RATIO", "ROBOT_LR_THRESHOLD", "ROBOT_SIGMA_WARN", "ROBOT_WORLD_METHODS", "SIGMA_BOUNDS",
]
