"""Maximum-likelihood refinement of one view: Levenberg–Marquardt on pixel reprojection
error, started from the paper's linear solution (beyond the paper).

The parameters (``Refinement.names``: pose, f unless fixed, then the estimated intrinsics)
and the projection with its analytic Jacobian are the camera's
(:mod:`calib.camera.projection`: :func:`~calib.camera.projection.parameter_names`,
:class:`~calib.camera.projection.ProjectionModel`). Residuals are projected minus observed
pixels, with the lens distortion applied, so for Gaussian pixel noise the minimum is the
maximum-likelihood estimate.

The minimiser is :func:`calib.lsq.levenberg_marquardt`, the one view's fast path.

Uncertainty: ``cov = σ² (JᵀJ)⁻¹`` with the analytic J at the minimum (:func:`calib.lsq.inverse_normal`),
σ the given pixel sigma or ``sqrt(SSE / (2N − p))``; the camera centre's covariance follows by the
analytic Jacobian of ``c = −Rᵀ t`` (:func:`uncertainty`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..camera.projection import ProjectionModel, check_estimate, parameter_names
from ..errors import DegenerateConfigurationError
from ..lsq import SIGMA_TOL, inverse_normal, levenberg_marquardt
from ..transforms import make_transform

__all__ = ["WARN_NORMAL_CONDITION", "Refinement", "refine", "uncertainty"]

#: Condition number of the equilibrated JᵀJ above which a result carries a warning
#: (calib.extrinsics.poorly_determined). Measured on the real photographs, Tsai's data and
#: synthetic scenes: at most 5.2e6 where every estimated f, S_x and centre has σ within 5% of
#: its value; above 1e8 only views where they are ill-determined (f free on a near-frontal
#: long-focus view, 4.5e7–8.3e7 with σ_f 56–84%; the centre too, 1.1e8–1.0e9).
WARN_NORMAL_CONDITION = 1e8


@dataclass
class Refinement:
    """Outcome of :func:`refine`.

    Attributes
    ----------
    camera_from_world : ndarray (4, 4)
    camera : Camera
        With the refined f, S_x, centre and distortion.
    names : tuple of str
        Parameter order of ``x`` and ``covariance``.
    x : ndarray (P,)
    covariance : ndarray (P, P)
    sigma_px : float
        Pixel standard deviation used for the covariance.
    residuals_px : ndarray (N, 2)
    iterations : int
        Residual-and-Jacobian evaluations of the minimiser.
    condition_number : float
        Of the column-equilibrated JᵀJ at the minimum (the square of the Jacobian's).
    """

    camera_from_world: np.ndarray
    camera: Camera
    names: tuple
    x: np.ndarray
    covariance: np.ndarray
    sigma_px: float
    residuals_px: np.ndarray
    iterations: int
    condition_number: float = float("nan")


def refine(p_world: np.ndarray, uv_px: np.ndarray, camera: Camera, camera_from_world: np.ndarray, *,
           fix_focal: bool = False, estimate=(), pixel_sigma: float | None = None, focal_mm: float | None = None,
           sx: float | None = None, sigma_tol: float = SIGMA_TOL) -> Refinement:
    """Levenberg–Marquardt refinement from a starting pose (see the module docstring).

    Parameters
    ----------
    p_world : ndarray (N, 3), mm
    uv_px : ndarray (N, 2), observed px
    camera : Camera
        Starting intrinsics (f, S_x, centre, distortion).
    camera_from_world : ndarray (4, 4)
        Starting pose.
    fix_focal : bool
    estimate : iterable of str
        Extra parameters among ESTIMABLE.
    pixel_sigma : float, optional
        Known pixel noise σ for the covariance; default from the residuals.
    focal_mm, sx : float, optional
        Starting f and S_x in place of the camera's (saves building a Camera for them).
    sigma_tol : float
        Stop when what is left is below this many standard deviations of every parameter
        (SIGMA_TOL; 0: run to the numerical minimum; see :func:`levenberg_marquardt`).

    Returns
    -------
    Refinement

    Raises
    ------
    DegenerateConfigurationError
        Fewer residuals than parameters, or a singular JᵀJ at the minimum.
    """
    estimate = check_estimate(estimate, camera)
    names = parameter_names(fix_focal, estimate)
    p_world = np.asarray(p_world, dtype=float)
    uv_px = np.asarray(uv_px, dtype=float)
    model = ProjectionModel(camera, names, p_world, focal_mm=focal_mm, sx=sx)
    m = 2 * len(p_world)
    if m <= len(names):
        raise DegenerateConfigurationError(
            f"{len(p_world)} points give {m} residuals for {len(names)} parameters ({', '.join(names)}): "
            "add points or estimate fewer parameters", rank=m)
    rvec0 = cv2.Rodrigues(np.ascontiguousarray(camera_from_world[:3, :3], dtype=float))[0].ravel()
    start = model.camera_values
    x0 = np.concatenate([rvec0, camera_from_world[:3, 3], [start[n] for n in names[6:]]])
    obs = model.observed(uv_px)
    scale = np.abs(x0)
    scale[0:3] = 1.0
    scale[3:6] = np.sqrt(x0[3:6] @ x0[3:6])
    x, r, _, JtJ, evaluations = levenberg_marquardt(lambda v: model.evaluate(v, obs), x0, scale=scale,
                                                    sigma_tol=sigma_tol, residuals=lambda v: model.residuals(v, obs))
    cov, cond = inverse_normal(JtJ, names)
    dof = m - len(names)
    sigma = float(pixel_sigma) if pixel_sigma is not None else float(np.sqrt(r @ r / dof))
    cov *= sigma**2
    R = cv2.Rodrigues(x[:3])[0]
    return Refinement(make_transform(R, x[3:6]), model.camera_for(x), names, x, cov, sigma,
                      model.residuals_px(r), evaluations, cond)


def uncertainty(ref: Refinement) -> dict:
    """Standard deviations for the result's ``uncertainty`` (README, "JSON result").

    ``rotation_deg``: the rotation vector of world_from_camera (the negated rotation
    vector of camera_from_world: same σ); ``position_mm``: the camera centre in the
    world, ``c = −Rᵀ t``, propagated with the Jacobian of that map: ``∂c/∂t = −Rᵀ`` and
    ``∂c_j/∂r_k = −Σ_i (∂R_ij/∂r_k) t_i`` with cv2.Rodrigues' derivative of R.
    """
    names, cov, x = ref.names, ref.covariance, ref.x
    sd = np.sqrt(np.maximum(cov.diagonal(), 0.0))
    out = {"rotation_deg": np.degrees(sd[:3]).tolist()}
    R, dR = cv2.Rodrigues(np.ascontiguousarray(x[:3], dtype=float))
    G = np.empty((3, 6))
    G[:, 0:3] = (x[3:6] @ dR.reshape(3, 3, 3)).T  # [k, j] = Σ_i t_i ∂R_ij/∂r_k, transposed
    G[:, 3:6] = R.T
    # the sign of G (c = −Rᵀt) does not change the variances
    out["position_mm"] = np.sqrt(np.maximum(((G @ cov[:6, :6]) * G).sum(axis=1), 0.0)).tolist()
    for i, n in enumerate(names[6:], start=6):
        out["focal_length" if n == "f" else n] = float(sd[i])  # f in mm, or px for a camera without pixel pitch
    out["pixel_sigma_px"] = ref.sigma_px
    out["covariance"] = {"parameters": list(names), "matrix": cov.tolist()}
    return out
