"""The projection difference of two cameras over the image (beyond the papers).

How differently do two calibrations of one camera (a recalibration, or two halves of the
views: :mod:`calib.intrinsics.crossval`) map the scene to pixels? Following mrcal's
``mrcal-show-projection-diff`` (Kogan, mrcal documentation, "Projection differences"), each
pixel ``q`` of a grid over the image is

1. unprojected with camera A to its ray ``p_a`` (a direction, z = 1, in A's camera frame);
2. rotated into B's camera frame, ``p_b = R p_a`` (``R`` = b_from_a);
3. projected with camera B: ``diff(q) = project_B(R p_a) − q``, px.

The camera frame of a calibration is defined by its own intrinsics: a shift of the centre
trades against a rotation of every view's pose, and two calibrations from different views of
different boards share no frame but the camera's. So by default ``R`` is fitted, the rotation
that minimises ``Σ |diff(q)|²`` over the grid (Gauss-Newton from the identity): what is left is
the difference a rotation of the camera cannot explain, i.e. a difference of the lenses (the
fit may weight the pixels: the cross-validation weights them by their predicted precision). With
``fit_rotation=False``, ``R = I`` (the two frames taken as one; any tilt between them shows up
as a difference). The rays are directions (points at infinity): the optical centres of two
calibrations of one camera coincide, so no translation enters.

Pixels whose ray does not project back onto themselves with camera A (beyond the radius where
its distortion folds over, :func:`unproject`) are left out (NaN).

For the cross-validation, :func:`projection_diff` also gives the first-order derivatives of the
difference with respect to each camera's intrinsics, with the rotation fit taken into account
(the fitted difference is ``(I − J_R (J_Rᵀ J_R)⁻¹ J_Rᵀ) diff``, J_R its derivative by R)::

    ∂diff/∂a_A = −(∂π_B/∂xy) (∂π_A/∂xy)⁻¹ ∂π_A/∂a_A,    ∂diff/∂a_B = ∂π_B/∂a_B

(π the projection of a ray (x, y, 1); the first by the implicit function theorem on
``π_A(xy) = q``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..camera import camera_image_size, load_camera
from ..camera.intrinsics import Camera
from ..checks import check_image_size
from ..errors import InputError
from ..transforms import make_transform, matrices_from_rvecs, rvec_from_matrix
from .projection import pixel_grid, project_with_jacobian

__all__ = ["ProjectionDiff", "camera_model", "unproject", "projection_diff", "compare_camera_files",
           "ROUND_TRIP_TOL_PX"]

#: A pixel whose unprojected ray projects back farther than this from it is left out, px.
ROUND_TRIP_TOL_PX = 1e-3
_ROTATION_ITERATIONS = 30


def camera_model(camera: Camera) -> str:
    """The intrinsics model of a camera: "tsai" (κ1, no OpenCV coefficients) or "opencv"."""
    return "tsai" if camera.dist_coeffs is None and camera.kappa1 != 0.0 else "opencv"


def unproject(camera: Camera, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rays (x, y, 1) of pixels, camera frame, and which of them project back onto their pixel.

    Parameters
    ----------
    camera : Camera
    uv_px : ndarray (M, 2)
        Observed (distorted) pixels, px.

    Returns
    -------
    p : ndarray (M, 3)
        The rays at z = 1 (unitless).
    valid : ndarray (M,), bool
        ``|project(p) − uv| ≤`` :data:`ROUND_TRIP_TOL_PX` (False where the distortion's inverse
        does not exist: beyond its fold-over radius).
    """
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    xy = camera.pixels_to_image_mm(uv) / camera.focal_mm
    p = np.column_stack([xy, np.ones(len(uv))])
    back = camera.project(p)
    valid = np.all(np.isfinite(p), axis=1) & (np.hypot(*(back - uv).T) <= ROUND_TRIP_TOL_PX)
    return p, valid


@dataclass
class ProjectionDiff:
    """The projection difference of two cameras (module docstring).

    Attributes
    ----------
    image_size : (int, int)
        (width, height), px.
    us : ndarray (nx,), vs : ndarray (ny,)
        The grid, px.
    diff_px : ndarray (ny, nx, 2)
        ``project_B(R unproject_A(q)) − q`` at ``(us[i], vs[j])`` in ``[j, i]``, px; NaN where
        the pixel is left out.
    probes : dict
        ``center`` (2,) and ``corners`` (4, 2) [top-left, top-right, bottom-right, bottom-left]:
        the difference at these pixels, px (rotation as fitted on the grid).
    b_from_a : ndarray (3, 3)
        The rotation R (identity unless fitted).
    fit_rotation : bool
    jacobians : tuple or None
        With ``names_a``, ``names_b`` given: (∂diff/∂a_A (M, 2, P_A), ∂diff/∂a_B (M, 2, P_B)) at
        the valid grid pixels in row-major order (rotation fit projected out when fitted), and
        ``valid`` (ny, nx) bool.
    """

    image_size: tuple
    us: np.ndarray
    vs: np.ndarray
    diff_px: np.ndarray
    probes: dict
    b_from_a: np.ndarray
    fit_rotation: bool
    jacobians: tuple | None = None

    @property
    def magnitude_px(self) -> np.ndarray:
        """|diff| (ny, nx), px (NaN where left out)."""
        return np.hypot(self.diff_px[..., 0], self.diff_px[..., 1])

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.diff_px[..., 0])

    def summary(self) -> dict:
        """The JSON form: ``rms_px``, ``max_px`` over the grid's valid pixels, ``center_px``,
        ``corners_px`` (|diff| at the probes), ``rotation_deg`` (the angle of R), ``fit_rotation``,
        ``grid`` [nx, ny], ``left_out`` (grid pixels without a ray)."""
        m = self.magnitude_px[self.valid]
        angle = float(np.degrees(np.linalg.norm(rvec_from_matrix(self.b_from_a))))
        c = self.probes
        return {"rms_px": float(np.sqrt(np.mean(m**2))) if m.size else None,
                "max_px": float(m.max()) if m.size else None,
                "center_px": _norm(c["center"]), "corners_px": [_norm(x) for x in c["corners"]],
                "rotation_deg": angle, "fit_rotation": self.fit_rotation,
                "grid": [len(self.us), len(self.vs)], "left_out": int((~self.valid).sum())}


def _norm(d) -> float | None:
    v = float(np.hypot(d[0], d[1]))
    return v if math.isfinite(v) else None


def projection_diff(camera_a: Camera, camera_b: Camera, image_size, *, fit_rotation: bool = True,
                    step_px: float | None = None, names_a=None, names_b=None, weights=None,
                    model: str | None = None) -> ProjectionDiff:
    """The projection difference of camera B against camera A over the image (module docstring).

    Parameters
    ----------
    camera_a, camera_b : Camera
        Two cameras of one image size (opencv or tsai, :func:`camera_model`).
    image_size : (int, int)
        (width, height), px.
    fit_rotation : bool
        Fit the rotation b_from_a (default) or take it as the identity.
    step_px : float, optional
        Grid spacing (default: the longer side over 40, as the projection-σ map's).
    names_a, names_b : tuple of str, optional
        Intrinsics of each camera to differentiate by (:data:`calib.intrinsics.OPENCV_TERMS` or
        ``TSAI_TERMS`` order); both or neither.
    weights : ndarray (ny, nx), optional
        Weights >= 0 of the grid pixels in the rotation fit (default: all 1).
    model : {"opencv", "tsai"}, optional
        The model of both cameras (that of ``names_a``, ``names_b``); default each camera's
        :func:`camera_model`.

    Returns
    -------
    ProjectionDiff

    Raises
    ------
    InputError
        Not cameras, a bad size, or no grid pixel with a ray.
    """
    for name, cam in (("camera_a", camera_a), ("camera_b", camera_b)):
        if not isinstance(cam, Camera):
            raise InputError(f"Expected `{name}` to be a calib.Camera, got {type(cam).__name__}")
    w, h = check_image_size(image_size)
    us, vs = pixel_grid(w, h, step_px)
    uu, vv = np.meshgrid(us, vs)
    q = np.column_stack([uu.ravel(), vv.ravel()])
    p, valid = unproject(camera_a, q)
    if not valid.any():
        raise InputError("no pixel of the grid has a ray through camera A (its distortion folds over everywhere)")
    model_a, model_b = (model, model) if model is not None else (camera_model(camera_a), camera_model(camera_b))
    w_fit = np.ones(valid.sum()) if weights is None else np.asarray(weights, dtype=float).ravel()[valid]
    if len(w_fit) != valid.sum() or not np.all(np.isfinite(w_fit) & (w_fit >= 0)) or not w_fit.any():
        raise InputError(f"Expected `weights` of shape {(len(vs), len(us))}, finite, >= 0 and not all 0")
    R = _fit_rotation(camera_b, model_b, p[valid], q[valid], w_fit) if fit_rotation else np.eye(3)
    T = make_transform(R, np.zeros(3))
    diff = np.full((len(q), 2), np.nan)
    uv_b, d_b, pose_b = project_with_jacobian(camera_b, model_b, tuple(names_b or ()), T, p[valid])
    diff[valid] = uv_b - q[valid]
    probe_q = np.array([[(w - 1) / 2, (h - 1) / 2], [0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
    probe_p, probe_ok = unproject(camera_a, probe_q)
    probe = np.where(probe_ok[:, None], camera_b.project(probe_p @ R.T) - probe_q, np.nan)
    jac = None
    if names_a is not None:
        jac = _jacobians(camera_a, model_a, tuple(names_a), p[valid], d_b, pose_b, R, w_fit if fit_rotation else None)
        jac = (*jac, valid.reshape(len(vs), len(us)))
    return ProjectionDiff((w, h), us, vs, diff.reshape(len(vs), len(us), 2), {"center": probe[0], "corners": probe[1:]},
                          R, bool(fit_rotation), jac)


def _fit_rotation(camera_b: Camera, model_b: str, p: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The rotation R minimising Σ w |project_B(R p) − q|² (Gauss-Newton on its rotation vector)."""
    rvec = np.zeros(3)
    sw = np.repeat(np.sqrt(w), 2)
    for _ in range(_ROTATION_ITERATIONS):
        uv, _, d_pose = project_with_jacobian(camera_b, model_b, (), make_transform(matrices_from_rvecs(rvec)[0],
                                                                                     np.zeros(3)), p)
        J = d_pose[:, :, :3].reshape(-1, 3)
        step = np.linalg.lstsq(J * sw[:, None], -(uv - q).ravel() * sw, rcond=None)[0]
        rvec = rvec + step
        if np.linalg.norm(step) < 1e-15:
            break
    return matrices_from_rvecs(rvec)[0]


def _jacobians(camera_a, model_a, names_a, p, d_b, pose_b, R, w):
    """(∂diff/∂a_A, ∂diff/∂a_B), (M, 2, P) each, the rotation fit (weights ``w``, None: not fitted)
    projected out: ``(I − J_R (J_Rᵀ W J_R)⁻¹ J_Rᵀ W)`` (module docstring)."""
    _, d_a, pose_a = project_with_jacobian(camera_a, model_a, names_a, np.eye(4), p)
    J_axy = pose_a[:, :, 3:5]  # ∂π_A/∂(x, y) of the ray (x, y, 1): the translation columns
    J_bxy = (pose_b[:, :, 3:6] @ R)[:, :, :2]
    G_a = -J_bxy @ np.linalg.solve(J_axy, d_a)
    G_b = d_b
    if w is not None:
        J_R = pose_b[:, :, :3].reshape(-1, 3)
        JW = J_R.T * np.repeat(w, 2)
        pinv = np.linalg.solve(JW @ J_R, JW)
        G_a = G_a - (J_R @ (pinv @ G_a.reshape(-1, G_a.shape[2]))).reshape(G_a.shape)
        G_b = G_b - (J_R @ (pinv @ G_b.reshape(-1, G_b.shape[2]))).reshape(G_b.shape)
    return G_a, G_b


def _load(path, which: str) -> tuple[Camera, tuple]:
    camera = load_camera(path)
    size = camera_image_size(path)
    if size is None:
        raise InputError(f"{path}: camera file {which} gives no image size (image_width, image_height)")
    return camera, size


def compare_camera_files(path_a, path_b, *, fit_rotation: bool = True, step_px: float | None = None) -> ProjectionDiff:
    """:func:`projection_diff` of two camera files (OpenCV FileStorage YAML, as ``--yaml`` writes).

    Raises
    ------
    InputError
        A file that is not a camera file, without an image size, or of another image size than
        the other.
    """
    camera_a, size_a = _load(path_a, "A")
    camera_b, size_b = _load(path_b, "B")
    if tuple(size_a) != tuple(size_b):
        raise InputError(f"{path_b}: its image size {size_b[0]}x{size_b[1]} is not that of {path_a} "
                         f"({size_a[0]}x{size_a[1]}): the cameras cannot be compared")
    return projection_diff(camera_a, camera_b, size_a, fit_rotation=fit_rotation, step_px=step_px)
