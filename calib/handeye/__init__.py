"""Robot hand-eye calibration (paper 2, eq 18): flange_from_camera (eye-in-hand) or
world_from_camera (eye-to-hand) from robot poses and views of a mask."""

from .solver import (
    HAND_EYE_METHODS,
    ROBOT_MODELS,
    HandEyeResult,
    calibrate_hand_eye,
    cluster_covariance,
    estimate_error_model,
    joint_residuals,
    pose_summary,
    quiet_opencv,
    rotation_diversity,
)

__all__ = [
    "HAND_EYE_METHODS", "ROBOT_MODELS", "HandEyeResult", "calibrate_hand_eye",
    "cluster_covariance", "estimate_error_model", "joint_residuals", "pose_summary", "quiet_opencv",
    "rotation_diversity",
]
