"""Geometry of one view's points as the line system needs it: which system (general or
coplanar, with the plane frame; :func:`prepare_geometry`), the point alone off a plane that
the 8-unknown system cannot use, and the cheirality check (points in front of the camera).
The classification, the plane frame and the residuals themselves are the camera's
(:mod:`calib.camera.points`).

These helpers are shared by the single-view solve (:mod:`.pose`), MSAC (:mod:`.robust`)
and the recursive solver (:mod:`.rls`).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera.points import classify_points, plane_frame
from ..errors import DegenerateConfigurationError, PointsBehindCameraError


def prepare_geometry(p_world: np.ndarray) -> tuple[str, np.ndarray | None]:
    """Classify the points and check there are enough of them.

    Returns
    -------
    kind : {"general", "coplanar"}
    world_from_plane : ndarray (4, 4) for coplanar points, else None

    Raises
    ------
    DegenerateConfigurationError
        Collinear points, or fewer than 4 coplanar points.
    """
    n = len(p_world)
    if n >= 5 and _no_lone_point(p_world - (np.ones(n) @ p_world) / n):
        return "general", None  # far from planar, and no point alone off a plane: the common case
    kind = classify_points(p_world)
    if kind == "collinear":
        raise DegenerateConfigurationError(
            f"the {n} world points are collinear (or fewer than 3): they fix no rotation about their line; "
            "add points off that line (at least 4 coplanar or 6 in general position)", rank=0)
    if kind == "coplanar":
        if n < 4:
            raise DegenerateConfigurationError(f"too few points: {n} coplanar points; at least 4 are needed")
        return kind, plane_frame(p_world)
    lone = lone_point_off_plane(p_world)
    if lone is not None:
        raise DegenerateConfigurationError(
            f"only one of the {n} points (point {lone}, 0-based) lies off the plane of the others, which leaves "
            "the 8-unknown line system with rank 7: add at least one more point off that plane, or drop it to "
            "use the coplanar solver", rank=7)
    return kind, None


def lone_point_off_plane(p_world: np.ndarray) -> int | None:
    """Index of the one point without which the others are coplanar, else None.

    Such a set has rank 7 in eq 9 however many points the plane holds (checked on
    exact data); with noise the rank loss hides behind a moderate condition number,
    so it is found from the geometry instead. Leave-one-out scatter matrices,
    ``S − N/(N−1) (x_i − m)(x_i − m)ᵀ``, are tested all at once.
    """
    n = len(p_world)
    if n < 5:
        return None
    d = p_world - p_world.mean(axis=0)
    if _no_lone_point(d):
        return None
    scatter = d.T @ d
    loo = scatter[None] - (n / (n - 1)) * d[:, :, None] * d[:, None, :]
    ev = np.linalg.eigvalsh(loo)  # ascending, squared singular values
    # The rank-one downdate loses about 1e-16 of the scatter to rounding, so the test is
    # on singular values below 1e-6 of the extent rather than PLANAR_TOL.
    flat = ev[:, 0] <= 1e-12 * ev[:, 2]
    return int(np.argmax(flat)) if flat.any() else None


def _no_lone_point(d: np.ndarray) -> bool:
    """True when a bound shows at little cost that the centred points ``d`` (N ≥ 5, 3) are
    far from planar (smallest over largest singular value above 1e-3, so "general" for
    :func:`classify_points`) and that no point lies alone off the plane of the others.

    With the scatter ``S = dᵀd`` (eigenvalues μ) and the leverage ``h_i = d_iᵀ S⁻¹ d_i``,
    ``det(S_i) = det(S) (1 − c h_i)`` for the leave-one-out ``S_i = S − c d_i d_iᵀ``
    (c = N/(N−1)), and S_i's eigenvalues are at most S's, so
    ``e_min/e_max(S_i) ≥ (μ_min/μ_max)(1 − c h_i)``. :func:`lone_point_off_plane` flags
    ``e_min ≤ 1e-12 e_max``; a bound above 1e-9 for every i rules that out. False only
    means "not shown": the exact tests then decide. The 3 × 3 eigenproblem is accurate
    here because it is used only when S is well conditioned (μ_min/μ_max > 1e-6).
    """
    n = len(d)
    _, w, V = cv2.eigen(d.T @ d)  # descending eigenvalues, eigenvectors as rows
    w = w.ravel()
    if not w[2] > 1e-6 * w[0]:
        return False
    y = d @ V.T
    h = (y * y) @ (1.0 / w)
    return bool((w[2] / w[0]) * (1.0 - (n / (n - 1)) * h.max()) > 1e-9)


def check_cheirality(camera_from_world: np.ndarray, p_world: np.ndarray, warnings: list) -> None:
    """Check that the solved pose puts the points in front of the camera (z > 0).

    Parameters
    ----------
    camera_from_world : ndarray, shape (4, 4)
    p_world : ndarray, shape (N, 3), mm
    warnings : list of str
        "N of M points are behind the camera" is appended when some are.

    Raises
    ------
    PointsBehindCameraError
        Every point is behind the camera.
    """
    z_camera = p_world @ camera_from_world[2, :3] + camera_from_world[2, 3]
    behind = int(np.count_nonzero(~(z_camera > 0)))
    if behind == len(p_world):
        raise PointsBehindCameraError(
            f"all {behind} points are behind the camera in the only pose that fits their pixels: the world "
            "coordinates or the pairing of points and pixels are wrong (a sign or axis error, e.g. z flipped)")
    if behind:
        warnings.append(f"{behind} of {len(p_world)} points are behind the camera in the solved pose: they cannot "
                        "be images of these world points; check their coordinates and pixels")
