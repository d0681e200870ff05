"""Maximum-likelihood refinement: Levenberg–Marquardt on pixel reprojection error,
started from the paper's linear solution (beyond the paper).

Parameters, in this order (``Refinement.names``):

- ``rx, ry, rz``: rotation vector of camera_from_world (rad);
- ``tx, ty, tz``: translation of camera_from_world (mm);
- ``f``: focal length (mm), unless fixed;
- optional (``estimate``): ``sx``; ``cx, cy`` (``center``, px); ``kappa1`` (Tsai,
  1/mm², undistorted = distorted·(1 + κ1 r²) as in Willson's code); ``k1, k2``
  (OpenCV's radial terms).

Residuals are projected minus observed pixels, with the lens distortion applied, so
for Gaussian pixel noise the minimum is the maximum-likelihood estimate. The Jacobian
is analytic: for Tsai's model it is derived below (the distorted point is defined
implicitly by ``x_u = x_d (1 + κ1 r_d²)``, so ``dx_d = A⁻¹ (dx_u − x_d r_d² dκ1)``
with ``A = (1 + κ1 r_d²) I + 2 κ1 x_d x_dᵀ``); for OpenCV coefficients it is
``cv2.projectPoints``' own.

Uncertainty: ``cov = σ² (JᵀJ)⁻¹`` at the minimum, with σ the given pixel sigma or
``sqrt(SSE / (2N − p))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from .camera import Camera, _tsai_distortion_factor
from .errors import DegenerateConfigurationError, InputError
from .transforms import make_transform, matrix_from_rvec, rvec_from_matrix

ESTIMABLE = ("sx", "center", "kappa1", "k1", "k2")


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
    """

    camera_from_world: np.ndarray
    camera: Camera
    names: tuple
    x: np.ndarray
    covariance: np.ndarray
    sigma_px: float
    residuals_px: np.ndarray
    iterations: int


def check_estimate(estimate, camera: Camera) -> tuple:
    """Validate the ``estimate`` list (names in ESTIMABLE)."""
    if estimate is None:
        return ()
    if isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    bad = [e for e in estimate if e not in ESTIMABLE]
    if bad:
        raise InputError(f"cannot estimate {bad[0]!r}: expected any of {', '.join(ESTIMABLE)}")
    if "kappa1" in estimate and camera.dist_coeffs is not None:
        raise InputError("the camera uses OpenCV dist_coeffs: estimate k1, k2 rather than kappa1")
    if {"k1", "k2"} & set(estimate) and camera.kappa1 != 0.0:
        raise InputError("the camera uses Tsai's kappa1: estimate kappa1 rather than k1, k2")
    return tuple(dict.fromkeys(estimate))


def _names(fix_focal: bool, estimate: tuple) -> tuple:
    names = ["rx", "ry", "rz", "tx", "ty", "tz"] + ([] if fix_focal else ["f"])
    for e in ESTIMABLE:
        if e in estimate:
            names += ["cx", "cy"] if e == "center" else [e]
    return tuple(names)


class _Model:
    """Projection of world points as a function of the parameter vector, with its Jacobian."""

    def __init__(self, camera: Camera, names: tuple, p_world: np.ndarray):
        self.camera, self.names, self.p = camera, names, p_world
        self.opencv = camera.dist_coeffs is not None
        self.index = {n: i for i, n in enumerate(names)}

    def unpack(self, x: np.ndarray) -> dict:
        c = self.camera
        v = {"f": c.focal_mm, "sx": c.sx, "cx": c.cx, "cy": c.cy, "kappa1": c.kappa1,
             "k1": c.dist_coeffs[0] if self.opencv else 0.0, "k2": c.dist_coeffs[1] if self.opencv else 0.0}
        v.update({n: x[i] for n, i in self.index.items()})
        return v

    def camera_for(self, x: np.ndarray) -> Camera:
        v = self.unpack(x)
        changes = dict(focal_mm=float(v["f"]), sx=float(v["sx"]), cx=float(v["cx"]), cy=float(v["cy"]))
        if self.opencv:
            dist = list(self.camera.dist_coeffs)
            dist[0], dist[1] = float(v["k1"]), float(v["k2"])
            # OpenCV's model: distortion on the normalised coordinates of the solved matrix
            changes.update(dist_coeffs=tuple(dist), distortion_matrix=None)
            cam = self.camera.replace(**changes)
            return cam.replace(distortion_matrix=tuple(cam.camera_matrix().ravel()))
        return self.camera.replace(kappa1=float(v["kappa1"]), **changes)

    def residuals_and_jacobian(self, x: np.ndarray, uv_obs: np.ndarray):
        v = self.unpack(x)
        c = self.camera
        rvec, t = x[0:3], x[3:6]
        n = len(self.p)
        J = np.zeros((n, 2, len(x)))
        if self.opencv:
            cam = self.camera_for(x)
            K = cam.camera_matrix()
            uv, jac = cv2.projectPoints(self.p, rvec, t, K, np.array(cam.dist_coeffs))
            uv = uv.reshape(n, 2)
            jac = jac.reshape(n, 2, -1)
            J[:, :, 0:6] = jac[:, :, 0:6]
            dfx, dfy = jac[:, :, 6], jac[:, :, 7]
            if "f" in self.index:
                J[:, :, self.index["f"]] = dfx * v["sx"] / c.dx_mm + dfy / c.sensor_dy_mm
            if "sx" in self.index:
                J[:, :, self.index["sx"]] = dfx * v["f"] / c.dx_mm
            for k, name in enumerate(("cx", "cy")):
                if name in self.index:
                    J[:, :, self.index[name]] = jac[:, :, 8 + k]
            for k, name in enumerate(("k1", "k2")):
                if name in self.index:
                    J[:, :, self.index[name]] = jac[:, :, 10 + k]
            return (uv - uv_obs).ravel(), J.reshape(2 * n, -1)
        R, dR = cv2.Rodrigues(rvec)  # dR: (3, 9), d vec(R) row-major / d rvec
        pc = self.p @ R.T + t
        X, Y, Z = pc.T
        if np.any(Z <= 0):
            pass  # points behind the camera give large residuals; the optimiser moves away
        f = v["f"]
        xu = f * pc[:, :2] / Z[:, None]
        # d xu / d pc: (n, 2, 3)
        dxu_dpc = np.zeros((n, 2, 3))
        dxu_dpc[:, 0, 0] = f / Z
        dxu_dpc[:, 1, 1] = f / Z
        dxu_dpc[:, 0, 2] = -f * X / Z**2
        dxu_dpc[:, 1, 2] = -f * Y / Z**2
        dpc_drot = np.einsum("kij,nj->nik", dR.reshape(3, 3, 3), self.p)  # (n, 3, 3): d pc_i / d rvec_k
        dxu = np.zeros((n, 2, len(x)))
        dxu[:, :, 0:3] = dxu_dpc @ dpc_drot
        dxu[:, :, 3:6] = dxu_dpc
        if "f" in self.index:
            dxu[:, :, self.index["f"]] = pc[:, :2] / Z[:, None]
        k1 = v["kappa1"]
        if k1 != 0.0 or "kappa1" in self.index:
            ru = np.hypot(xu[:, 0], xu[:, 1])
            xd = xu * _tsai_distortion_factor(ru, k1)[:, None]
            rd2 = np.sum(xd**2, axis=1)
            A = (1 + k1 * rd2)[:, None, None] * np.eye(2) + 2 * k1 * xd[:, :, None] * xd[:, None, :]
            Ainv = np.linalg.inv(A)
            dxd = Ainv @ dxu
            if "kappa1" in self.index:
                dxd[:, :, self.index["kappa1"]] = -(Ainv @ (xd * rd2[:, None])[:, :, None])[:, :, 0]
        else:
            xd, dxd = xu, dxu
        sx = v["sx"]
        uv = np.column_stack([sx * xd[:, 0] / c.dx_mm + v["cx"], xd[:, 1] / c.sensor_dy_mm + v["cy"]])
        J[:, 0, :] = sx / c.dx_mm * dxd[:, 0, :]
        J[:, 1, :] = dxd[:, 1, :] / c.sensor_dy_mm
        if "sx" in self.index:
            J[:, 0, self.index["sx"]] = xd[:, 0] / c.dx_mm
        if "cx" in self.index:
            J[:, 0, self.index["cx"]] = 1.0
            J[:, 1, self.index["cy"]] = 1.0
        return (uv - uv_obs).ravel(), J.reshape(2 * n, -1)


def refine(p_world: np.ndarray, uv_px: np.ndarray, camera: Camera, camera_from_world: np.ndarray, *,
           fix_focal: bool = False, estimate=(), pixel_sigma: float | None = None) -> Refinement:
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

    Returns
    -------
    Refinement

    Raises
    ------
    DegenerateConfigurationError
        Fewer residuals than parameters, or a singular JᵀJ at the minimum.
    """
    estimate = check_estimate(estimate, camera)
    names = _names(fix_focal, estimate)
    model = _Model(camera, names, np.asarray(p_world, float))
    x0 = np.concatenate([rvec_from_matrix(camera_from_world[:3, :3]), camera_from_world[:3, 3]])
    extra = {"f": camera.focal_mm, "sx": camera.sx, "cx": camera.cx, "cy": camera.cy, "kappa1": camera.kappa1,
             "k1": camera.dist_coeffs[0] if camera.dist_coeffs else 0.0,
             "k2": camera.dist_coeffs[1] if camera.dist_coeffs else 0.0}
    x0 = np.concatenate([x0, [extra[n] for n in names[6:]]])
    m = 2 * len(p_world)
    if m <= len(names):
        raise DegenerateConfigurationError(
            f"{len(p_world)} points give {m} residuals for {len(names)} parameters ({', '.join(names)}): "
            "add points or estimate fewer parameters", rank=m)
    cache = {}

    def fun(x):
        r, J = model.residuals_and_jacobian(x, uv_px)
        cache["J"], cache["x"] = J, x.copy()
        return r

    def jac(x):
        if "x" in cache and np.array_equal(cache["x"], x):
            return cache["J"]
        return model.residuals_and_jacobian(x, uv_px)[1]

    scale = np.maximum(np.abs(x0), 1e-3)
    sol = least_squares(fun, x0, jac=jac, method="lm", x_scale=scale, xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=200)
    r, J = model.residuals_and_jacobian(sol.x, uv_px)
    JtJ = J.T @ J
    d = 1.0 / np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    eq = JtJ * np.outer(d, d)
    cond = np.linalg.cond(eq)
    if not np.isfinite(cond) or cond > 1e14:
        raise DegenerateConfigurationError(
            f"the refinement's normal matrix is singular (condition number {cond:.3g}): the data do not "
            f"determine all of {', '.join(names)}; estimate fewer parameters", condition_number=cond)
    dof = m - len(names)
    sigma = float(pixel_sigma) if pixel_sigma is not None else float(np.sqrt(np.sum(r**2) / dof))
    cov = sigma**2 * (np.linalg.inv(eq) * np.outer(d, d))
    R = matrix_from_rvec(sol.x[:3])
    return Refinement(make_transform(R, sol.x[3:6]), model.camera_for(sol.x), names, sol.x, cov, sigma,
                      r.reshape(-1, 2), int(sol.nfev))


def uncertainty(ref: Refinement) -> dict:
    """Standard deviations for the result's ``uncertainty`` (DESIGN §6).

    ``rotation_deg``: the rotation vector of world_from_camera (the negated rotation
    vector of camera_from_world: same σ); ``position_mm``: the camera centre in the
    world, ``c = −Rᵀ t``, propagated with the Jacobian of that map.
    """
    names, cov, x = ref.names, ref.covariance, ref.x
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    out = {"rotation_deg": np.degrees(sd[:3]).tolist()}

    def centre(p):
        return -matrix_from_rvec(p[:3]).T @ p[3:6]

    G = np.zeros((3, 6))
    for k in range(6):
        h = 1e-7 * max(1.0, abs(x[k]))
        e = np.zeros(6)
        e[k] = h
        G[:, k] = (centre(x[:6] + e) - centre(x[:6] - e)) / (2 * h)
    out["position_mm"] = np.sqrt(np.maximum(np.diag(G @ cov[:6, :6] @ G.T), 0.0)).tolist()
    for i, n in enumerate(names[6:], start=6):
        out["focal_length_mm" if n == "f" else n] = float(sd[i])
    out["pixel_sigma_px"] = ref.sigma_px
    out["covariance"] = {"parameters": list(names), "matrix": cov.tolist()}
    return out
