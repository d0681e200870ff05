"""Path correction (paper 1, eqs 64-65): a robot path taught at the nominal body pose,
corrected for the measured pose."""

from __future__ import annotations

import numpy as np

from ..checks import check_array, check_transform
from ..transforms import apply_transform, invert_transform


def correct_path(path_robot, ref_from_body, robot_from_ref=None) -> np.ndarray:
    """Correct a robot path taught at the nominal pose for the measured body pose (eqs 64–65).

    Taught at the nominal pose, the path's body-frame points are its ref-frame points
    (eq 64: ``body_P = ref_P = ref_from_robot @ robot_P``). With the body moved,

        robot_P' = robot_from_ref @ ref_from_body @ body_P.

    (Eq 65 prints ʳ_RT, the ref_from_robot of eq 64, in front, where its inverse is meant.)

    Parameters
    ----------
    path_robot : array_like, shape (N, 3)
        Taught path, robot frame, mm.
    ref_from_body : array_like, shape (4, 4)
        Measured body pose (:class:`SlitPose`).
    robot_from_ref : array_like, shape (4, 4), optional
        Identity by default (robot frame = ref frame).

    Returns
    -------
    path_corrected : ndarray, shape (N, 3)
        Robot frame, mm.
    """
    p = check_array(path_robot, "path_robot", (None, 3))
    T = check_transform(ref_from_body, "ref_from_body")
    robot_from_ref = np.eye(4) if robot_from_ref is None else check_transform(robot_from_ref, "robot_from_ref")
    body_p = apply_transform(invert_transform(robot_from_ref), p)
    return apply_transform(robot_from_ref @ T, body_p)
