"""A view's points: their spread (:func:`classify_points`: collinear, coplanar or general;
:func:`plane_frame` of a coplanar target) and their reprojection (:func:`reprojection_residuals`,
:func:`rms_px`), for every solver above the camera (extrinsics, intrinsics, hand-eye).
"""

from __future__ import annotations

import numpy as np

from ..transforms import apply_transform, invert_transform, make_transform
from .intrinsics import Camera

__all__ = ["PLANAR_TOL", "classify_points", "plane_frame", "reprojection_residuals", "rms_px"]

#: Relative thickness (smallest over largest singular value of the centred points)
#: below which a point set is treated as planar.
PLANAR_TOL = 1e-9


def classify_points(p_world: np.ndarray) -> str:
    """"collinear", "coplanar" or "general" from the spread of the points.

    Parameters
    ----------
    p_world : ndarray, shape (N, 3), mm
    """
    if len(p_world) < 3:
        return "collinear"
    s = np.linalg.svd(p_world - p_world.mean(axis=0), compute_uv=False)
    if s[1] <= PLANAR_TOL * s[0]:
        return "collinear"
    return "coplanar" if s[2] <= PLANAR_TOL * s[0] else "general"


def plane_frame(p_world: np.ndarray) -> np.ndarray:
    """world_from_plane (4, 4) for coplanar points: the points have z = 0 in it.

    The frame depends on the plane alone, not on which of its points are given (so that
    the recursive solver, which fixes it from its first points, and a batch solve of more
    points use the same unknowns): z is the plane's normal, signed so that its largest
    component is positive; x is the world x axis projected onto the plane (world y when x
    is nearly normal to it); the origin is the plane's point nearest the world origin.
    For a mask at constant world z this is the world frame shifted in z, so that the
    rotation unknowns (and the paper's pivot r22) stay those of the world frame.
    """
    c = p_world.mean(axis=0)
    normal = np.linalg.svd(p_world - c, full_matrices=False)[2][2]  # thin: U is N x 3, not N x N
    normal = normal if normal[np.argmax(np.abs(normal))] > 0 else -normal
    axis = np.eye(3)[0] if abs(normal[0]) < 0.9 else np.eye(3)[1]
    x = axis - (axis @ normal) * normal
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(normal, x), normal]), (c @ normal) * normal)


def reprojection_residuals(camera: Camera, world_from_camera: np.ndarray, p_world: np.ndarray,
                           uv_px: np.ndarray) -> np.ndarray:
    """Projected minus observed pixels, shape (N, 2), px (distortion applied)."""
    p_cam = apply_transform(invert_transform(world_from_camera), p_world)
    return camera.project(p_cam) - uv_px


def rms_px(residuals: np.ndarray) -> float:
    """RMS length (px) of residual vectors (N, 2); NaN for none."""
    return float(np.sqrt(np.vdot(residuals, residuals) / len(residuals))) if len(residuals) else float("nan")
