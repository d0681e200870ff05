"""Projection uncertainty of a many-view intrinsics calibration (beyond the papers).

How well does the calibrated camera project a point? The parameter vector of the calibration
is ``x = [intrinsics (names), rvec_1, tvec_1, ..., rvec_K, tvec_K]`` (the poses are those of
camera_from_view_k, rad and mm) with covariance ``cov`` (px-scaled, σ² (JᵀJ)⁻¹). The
intrinsics alone do not say how far a projection may be off, because they are correlated with
the poses: a shifted centre is partly absorbed by shifted poses. Following mrcal's idea
(Kogan, mrcal documentation, "Projection uncertainty"), the point q_px is

1. unprojected with the solved camera to the point ``p_camera`` at depth ``distance_mm`` on
   its ray;
2. mapped into each calibration view's frame with the solved pose, ``p_view_k =
   view_from_camera_k p_camera``, where it is held fixed;
3. reprojected through the perturbed intrinsics and the perturbed pose of each view, and the
   K pixels averaged: ``q*(x) = (1/K) Σ_k project(intrinsics(x), camera_from_view_k(x) p_view_k)``.

To first order ``cov(q*) = G cov Gᵀ`` (2 × 2) with ``G = ∂q*/∂x``, whose intrinsics columns are
the mean of the K views' intrinsics Jacobians and whose pose columns of view k are that view's
pose Jacobian over K (all evaluated at the solved x, where every view gives the same pixel).
The reported σ is the worst direction's, ``sqrt(λ_max(cov(q*)))``, px. Averaging the points
in the camera frame instead of the pixels, as mrcal does, gives the same first-order result.

Jacobians: for the ``"opencv"`` model those of :func:`cv2.projectPoints` (d uv / d rvec, tvec,
fx, fy, cx, cy, dist_coeffs); for ``"tsai"`` the analytic one of
:class:`calib.extrinsics.ProjectionModel` (pose, f, S_x, C_x, C_y, κ1).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..camera.projection import ProjectionModel
from ..checks import check_array, check_image_size, check_transform
from ..errors import InputError
from ..transforms import rvec_from_matrix
from .covariance import ViewBlockCovariance
from .model import OPENCV_TERMS, TSAI_TERMS, dist_length

__all__ = ["INTRINSIC_NAMES", "camera_with", "check_image_size", "intrinsic_values", "pixel_grid",
           "project_with_jacobian", "projection_sigma_map", "projection_sigma_px", "projection_sigma_summary"]

#: The intrinsic parameters of each model, in the order of the parameter vector (a calibration
#: estimates a subset, in this order).
INTRINSIC_NAMES = {"opencv": OPENCV_TERMS, "tsai": TSAI_TERMS}

_POSE_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")
#: Points per block of the σ computation (bounds the memory of the (M, 2, P) Jacobian).
_CHUNK = 2048
#: Grid columns of the default map (step_px=None), along the image's longer side.
_MAP_COLUMNS = 40


def _check_model(camera: Camera, model: str, names) -> tuple:
    if model not in INTRINSIC_NAMES:
        raise InputError(f"Expected `model` to be 'opencv' or 'tsai', got {model!r}")
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.camera.Camera, got {type(camera).__name__}")
    names = tuple(names)
    order = INTRINSIC_NAMES[model]
    bad = [n for n in names if n not in order]
    if bad:
        raise InputError(f"unknown {model} intrinsic {bad[0]!r} in `names`: expected a subset of {', '.join(order)}")
    if list(names) != sorted(names, key=order.index) or len(set(names)) != len(names):
        raise InputError(f"Expected `names` in the order {', '.join(order)} without repeats, got {', '.join(names)}")
    if camera.focal_mm is None:
        raise InputError("the camera has no focal length (focal_mm)")
    if model == "tsai" and camera.dist_coeffs is not None:
        raise InputError("model 'tsai' needs a camera without OpenCV dist_coeffs (it has kappa1)")
    if model == "opencv":
        if camera.kappa1 != 0.0:
            raise InputError("model 'opencv' needs a camera without Tsai's kappa1")
        if camera.dist_coeffs is not None and not np.allclose(
                np.reshape(camera.distortion_matrix, (3, 3)), camera.camera_matrix(), rtol=1e-12, atol=0.0):
            raise InputError("the camera's dist_coeffs belong to another camera matrix than its own: "
                             "build it with Camera.from_camera_matrix")
    return names


def _opencv_parts(camera: Camera, names=()) -> tuple[np.ndarray, np.ndarray]:
    """Camera matrix (3, 3) and the dist_coeffs padded to at least 8 values, and to the length
    of OpenCV's (12, 14) that holds the distortion terms ``names``."""
    d = np.zeros(0) if camera.dist_coeffs is None else np.asarray(camera.dist_coeffs, dtype=float)
    terms = INTRINSIC_NAMES["opencv"][4:]
    n = max(8, len(d), dist_length([terms.index(t) for t in names if t in terms]))
    return camera.camera_matrix(), np.concatenate([d, np.zeros(n - len(d))])


def intrinsic_values(camera: Camera, model: str, names) -> np.ndarray:
    """The values of the intrinsics ``names`` of ``camera`` (units as in :data:`INTRINSIC_NAMES`'s model).

    Returns
    -------
    ndarray, shape (len(names),)
        opencv: fx, fy, cx, cy px, distortion unitless; tsai: f mm, S_x, C_x, C_y px, κ1 1/mm².
    """
    names = _check_model(camera, model, names)
    if model == "tsai":
        v = {"f": camera.focal_mm, "sx": camera.sx, "cx": camera.cx, "cy": camera.cy, "kappa1": camera.kappa1}
    else:
        K, dist = _opencv_parts(camera, INTRINSIC_NAMES["opencv"])
        v = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
        v.update(zip(INTRINSIC_NAMES["opencv"][4:], dist))
    return np.array([v[n] for n in names], dtype=float)


def camera_with(camera: Camera, model: str, names, values) -> Camera:
    """``camera`` with the intrinsics ``names`` set to ``values`` (shape (len(names),)).

    For ``"opencv"`` the camera is rebuilt with :meth:`Camera.from_camera_matrix` (its pixel pitch
    kept), so its dist_coeffs belong to the new matrix; for ``"tsai"`` f, S_x, C_x, C_y and κ1
    are replaced.
    """
    names = _check_model(camera, model, names)
    values = check_array(values, "values", (len(names),))
    v = dict(zip(names, values.tolist()))
    if model == "tsai":
        return camera.replace(focal_mm=v.get("f", camera.focal_mm), sx=v.get("sx", camera.sx),
                              cx=v.get("cx", camera.cx), cy=v.get("cy", camera.cy),
                              kappa1=v.get("kappa1", camera.kappa1))
    K, dist = _opencv_parts(camera, names)
    for i, n in enumerate(("fx", "fy", "cx", "cy")):
        if n in v:
            K[(0, 1, 0, 1)[i], (0, 1, 2, 2)[i]] = v[n]
    for i, n in enumerate(INTRINSIC_NAMES["opencv"][4:len(dist) + 4]):
        if n in v:
            dist[i] = v[n]
    pitch = (camera.dx_mm, camera.sensor_dy_mm) if camera.pitch_known else None
    return Camera.from_camera_matrix(K, dist if np.any(dist) else None, pixel_size_mm=pitch)


def project_with_jacobian(camera: Camera, model: str, names, camera_from_view: np.ndarray,
                          p_view: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project points of a view's frame, with the Jacobian wrt the intrinsics and the view's pose.

    Parameters
    ----------
    camera : Camera
        The camera (the values of the intrinsics).
    model : {"opencv", "tsai"}
    names : tuple of str
        The intrinsics the Jacobian is taken with respect to (:data:`INTRINSIC_NAMES` order).
    camera_from_view : ndarray, shape (4, 4)
        The pose, mm; the Jacobian is wrt its rotation vector (rad) and translation (mm).
    p_view : ndarray, shape (N, 3)
        Points in the view's frame, mm.

    Returns
    -------
    uv_px : ndarray, shape (N, 2)
        The projections, px, lens distortion applied.
    d_intrinsics : ndarray, shape (N, 2, len(names))
        d uv / d intrinsics.
    d_pose : ndarray, shape (N, 2, 6)
        d uv / d (rvec, tvec).
    """
    names = _check_model(camera, model, names)
    T = check_transform(camera_from_view, "camera_from_view")
    p = check_array(p_view, "p_view", (None, 3))
    n = len(p)
    x_pose = np.concatenate([rvec_from_matrix(T[:3, :3]), T[:3, 3]])
    if model == "tsai":
        pm = ProjectionModel(camera, _POSE_NAMES + names, p)
        x = np.concatenate([x_pose, intrinsic_values(camera, model, names)])
        r, J = pm.residuals_and_jacobian(x, np.zeros((n, 2)))  # observed 0: the residuals are the pixels
        J = J.reshape(n, 2, -1)
        return r.reshape(n, 2), J[:, :, 6:].copy(), J[:, :, :6].copy()
    K, dist = _opencv_parts(camera, names)
    uv, jac = cv2.projectPoints(p, x_pose[:3], x_pose[3:], K, dist)
    jac = jac.reshape(n, 2, -1)
    column = {"fx": 6, "fy": 7, "cx": 8, "cy": 9}
    column.update((name, 10 + i) for i, name in enumerate(INTRINSIC_NAMES["opencv"][4:]))
    return uv.reshape(n, 2), jac[:, :, [column[name] for name in names]], jac[:, :, :6].copy()


def _check_inputs(camera, model, names, cov, camera_from_view, distance_mm):
    names = _check_model(camera, model, names)
    if isinstance(camera_from_view, np.ndarray) and camera_from_view.ndim == 3:
        camera_from_view = list(camera_from_view)
    if not isinstance(camera_from_view, (list, tuple)) or not camera_from_view:
        raise InputError("Expected `camera_from_view` to be a non-empty list of (4, 4) transforms")
    poses = [check_transform(T, f"camera_from_view[{k}]") for k, T in enumerate(camera_from_view)]
    P = len(names) + 6 * len(poses)
    if isinstance(cov, ViewBlockCovariance):
        if cov.shape != (P, P):
            raise InputError(f"Expected `cov` for {len(names)} intrinsics and {len(poses)} views, shape {(P, P)}, "
                             f"got {cov.shape}")
    else:
        cov = check_array(cov, "cov", (P, P))
    if not (isinstance(distance_mm, (int, float, np.integer, np.floating)) and math.isfinite(distance_mm)
            and distance_mm > 0):
        raise InputError(f"`distance_mm` must be a number > 0, got {distance_mm!r}")
    return names, cov, poses


def projection_sigma_px(camera: Camera, model: str, names, cov: np.ndarray, camera_from_view,
                        uv_px: np.ndarray, distance_mm: float) -> np.ndarray:
    """Worst-direction σ of the projection of the point at depth ``distance_mm`` on each pixel's ray.

    See the module docstring for the method.

    Parameters
    ----------
    camera : Camera
        The solved camera.
    model : {"opencv", "tsai"}
    names : tuple of str
        The estimated intrinsics, in :data:`INTRINSIC_NAMES` order.
    cov : ndarray, shape (P, P), or ViewBlockCovariance
        Covariance of ``x = [intrinsics, rvec_1, tvec_1, ..., rvec_K, tvec_K]``, P = len(names) + 6 K
        (units: those of the intrinsics, rad, mm); in its blocks
        (:class:`calib.intrinsics.covariance.ViewBlockCovariance`, as
        :attr:`calib.intrinsics.IntrinsicsResult.covariance_blocks`) the cost is O(K), dense O(K²).
    camera_from_view : list of K ndarray (4, 4)
        The solved poses of the calibration views, mm.
    uv_px : ndarray, shape (M, 2)
        Pixels (as observed, distorted), px.
    distance_mm : float
        Depth z of the point along each ray in the camera frame, mm, > 0.

    Returns
    -------
    ndarray, shape (M,)
        sqrt of the largest eigenvalue of the 2 × 2 covariance of the projection, px.

    Raises
    ------
    InputError
        Wrong shapes or values.
    """
    names, cov, poses = _check_inputs(camera, model, names, cov, camera_from_view, distance_mm)
    uv = check_array(uv_px, "uv_px", (None, 2))
    out = np.empty(len(uv))
    for s in range(0, len(uv), _CHUNK):
        out[s:s + _CHUNK] = _sigma(camera, model, names, cov, poses, uv[s:s + _CHUNK], float(distance_mm))
    return out


def _sigma(camera, model, names, cov, poses, uv, distance_mm):
    if isinstance(cov, ViewBlockCovariance):
        return _sigma_blocks(camera, model, names, cov, poses, uv, distance_mm)
    m, ni, k = len(uv), len(names), len(poses)
    G = np.zeros((m, 2, ni + 6 * k))
    for j, d_intr, d_pose in _view_jacobians(camera, model, names, poses, uv, distance_mm):
        G[:, :, :ni] += d_intr
        G[:, :, ni + 6 * j:ni + 6 * j + 6] = d_pose
    G /= k
    GC = G @ cov
    a = np.einsum("mp,mp->m", GC[:, 0], G[:, 0])
    b = np.einsum("mp,mp->m", GC[:, 0], G[:, 1])
    c = np.einsum("mp,mp->m", GC[:, 1], G[:, 1])
    return _largest_sigma(a, b, c)


def _sigma_blocks(camera, model, names, cov: ViewBlockCovariance, poses, uv, distance_mm):
    """:func:`_sigma` with the covariance in its blocks: ``G cov Gᵀ`` summed over the views
    (:meth:`ViewBlockCovariance.quadratic_form`), O(K) where the dense product is O(K²)."""
    m, ni, k = len(uv), len(names), len(poses)
    G_a, H, D = np.zeros((m, 2, ni)), np.zeros((m, 2, ni)), np.zeros((m, 2, 2))
    for j, d_intr, d_pose in _view_jacobians(camera, model, names, poses, uv, distance_mm):
        G_a += d_intr
        cov.pose_terms(j, d_pose / k, H, D)
    C = cov.quadratic_form(G_a / k, H, D)
    return _largest_sigma(C[:, 0, 0], C[:, 0, 1], C[:, 1, 1])


def _view_jacobians(camera, model, names, poses, uv, distance_mm):
    """For each view j: (j, d uv / d intrinsics (M, 2, P), d uv / d pose_j (M, 2, 6)) of the point at
    depth ``distance_mm`` on each pixel's ray, held fixed in the view's frame (module docstring)."""
    xy = camera.pixels_to_image_mm(uv) / camera.focal_mm  # (X/Z, Y/Z) on the ray
    p_camera = distance_mm * np.column_stack([xy, np.ones(len(uv))])
    for j, T in enumerate(poses):
        p_view = (p_camera - T[:3, 3]) @ T[:3, :3]  # view_from_camera p_camera
        _, d_intr, d_pose = project_with_jacobian(camera, model, names, T, p_view)
        yield j, d_intr, d_pose


def _largest_sigma(a, b, c):
    """sqrt of the larger eigenvalue of the 2 × 2 covariances [[a, b], [b, c]]."""
    lam = 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
    return np.sqrt(np.maximum(lam, 0.0))


def pixel_grid(w: int, h: int, step_px) -> tuple[np.ndarray, np.ndarray]:
    """The grid of :func:`projection_sigma_map`: columns ``us`` and rows ``vs``, px, from 0 to
    w − 1 (h − 1) inclusive, evenly, at most ``step_px`` apart (None: the longer side over 40)."""
    if step_px is None:
        step_px = max(w - 1, h - 1, 1) / _MAP_COLUMNS
    if not (isinstance(step_px, (int, float, np.integer, np.floating)) and math.isfinite(step_px) and step_px > 0):
        raise InputError(f"`step_px` must be a number > 0, got {step_px!r}")
    us = np.linspace(0.0, w - 1.0, max(2, int(math.ceil((w - 1) / step_px)) + 1))
    vs = np.linspace(0.0, h - 1.0, max(2, int(math.ceil((h - 1) / step_px)) + 1))
    return us, vs


def projection_sigma_map(camera: Camera, model: str, names, cov: np.ndarray, camera_from_view, image_size,
                         distance_mm: float, step_px: float | None = None):
    """:func:`projection_sigma_px` on a grid of pixels covering the image.

    Parameters
    ----------
    camera, model, names, cov, camera_from_view, distance_mm
        As for :func:`projection_sigma_px`.
    image_size : (int, int)
        (width, height), px.
    step_px : float, optional
        Largest spacing of the grid, px; by default the longer side over 40. The grid runs from
        pixel 0 to width − 1 (height − 1) inclusive, evenly.

    Returns
    -------
    us : ndarray, shape (nx,)
        Column coordinates of the grid, px.
    vs : ndarray, shape (ny,)
        Row coordinates, px.
    sigma : ndarray, shape (ny, nx)
        σ at (us[i], vs[j]) in ``sigma[j, i]``, px.
    """
    w, h = check_image_size(image_size)
    us, vs = pixel_grid(w, h, step_px)
    uu, vv = np.meshgrid(us, vs)
    s = projection_sigma_px(camera, model, names, cov, camera_from_view, np.column_stack([uu.ravel(), vv.ravel()]),
                            distance_mm)
    return us, vs, s.reshape(len(vs), len(us))


def projection_sigma_summary(camera: Camera, model: str, names, cov: np.ndarray, camera_from_view, image_size,
                             distance_mm: float, sigma_map: np.ndarray | None = None) -> dict:
    """σ of :func:`projection_sigma_px` at the image centre, corners and edge mid-points, and its maximum.

    Parameters
    ----------
    camera, model, names, cov, camera_from_view, distance_mm
        As for :func:`projection_sigma_px`.
    image_size : (int, int)
        (width, height), px.
    sigma_map : ndarray (ny, nx), optional
        The σ of :func:`projection_sigma_map` at its default step, when it has been computed
        already (it is computed otherwise).

    Returns
    -------
    dict
        ``distance_mm``; ``center`` (at ((w − 1)/2, (h − 1)/2)); ``corners`` [top-left, top-right,
        bottom-right, bottom-left] (pixels (0, 0), (w − 1, 0), ...); ``edges`` [top, right, bottom,
        left] (their mid-points); ``max``: the largest σ of these points and of the default map's
        grid. All σ in px.
    """
    w, h = check_image_size(image_size)
    r, b, cu, cv = w - 1.0, h - 1.0, (w - 1.0) / 2, (h - 1.0) / 2
    points = np.array([[cu, cv], [0, 0], [r, 0], [r, b], [0, b], [cu, 0], [r, cv], [cu, b], [0, cv]])
    s = projection_sigma_px(camera, model, names, cov, camera_from_view, points, distance_mm)
    grid = sigma_map if sigma_map is not None else \
        projection_sigma_map(camera, model, names, cov, camera_from_view, (w, h), distance_mm)[2]
    return {"distance_mm": float(distance_mm), "center": float(s[0]), "corners": s[1:5].tolist(),
            "edges": s[5:9].tolist(), "max": float(max(s.max(), grid.max()))}
