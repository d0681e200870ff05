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

The minimiser is :func:`calib.extrinsics.lm.levenberg_marquardt` (:mod:`.lm`).

Uncertainty: ``cov = σ² (JᵀJ)⁻¹`` with the analytic J at the minimum, σ the given pixel
sigma or ``sqrt(SSE / (2N − p))``; the camera centre's covariance follows by the
analytic Jacobian of ``c = −Rᵀ t`` (:func:`uncertainty`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera.intrinsics import Camera, tsai_distortion_factor
from ..errors import DegenerateConfigurationError, InputError
from ..transforms import make_transform
from .lm import (
    ASSUMED_RATE,
    MAX_DAMPING,
    MAX_EVALUATIONS,
    MIN_DAMPING,
    PARAMETER_TOL,
    RESOLVE_TOL,
    ROUNDING,
    SIGMA_TOL,
    START_DAMPING,
    STEP_FLOOR_PX,
    STEP_TOL,
    levenberg_marquardt,
)

#: This module's names, and those of :mod:`.lm` that it gave before the minimiser moved there.
__all__ = [
    "ESTIMABLE", "MAX_NORMAL_CONDITION", "WARN_NORMAL_CONDITION", "Refinement", "check_estimate", "parameter_names",
    "ProjectionModel", "refine", "uncertainty",
    "STEP_TOL", "PARAMETER_TOL", "ASSUMED_RATE", "SIGMA_TOL", "STEP_FLOOR_PX", "RESOLVE_TOL", "ROUNDING",
    "START_DAMPING", "MIN_DAMPING", "MAX_DAMPING", "MAX_EVALUATIONS", "levenberg_marquardt",
]

ESTIMABLE = ("sx", "center", "kappa1", "k1", "k2")
#: Largest condition number of the equilibrated JᵀJ at the minimum.
MAX_NORMAL_CONDITION = 1e14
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


def check_estimate(estimate, camera: Camera) -> tuple:
    """Validate the ``estimate`` list (names in ESTIMABLE)."""
    if estimate is None or isinstance(estimate, (tuple, list, str)) and not estimate:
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


@functools.lru_cache(maxsize=64)
def parameter_names(fix_focal: bool, estimate: tuple) -> tuple:
    """Names of the refined parameters, in the order of the parameter vector.

    Parameters
    ----------
    fix_focal : bool
        True: f is kept (not a parameter).
    estimate : tuple of str
        Intrinsics to estimate, any of :data:`ESTIMABLE`.

    Returns
    -------
    tuple of str
        ``rx, ry, rz`` (rotation vector of camera_from_world, rad), ``tx, ty, tz`` (mm), then
        ``f`` (mm) unless fixed, then ``sx``, ``cx, cy`` (px), ``kappa1`` (1/mm²), ``k1``, ``k2``
        as estimated.
    """
    names = ["rx", "ry", "rz", "tx", "ty", "tz"] + ([] if fix_focal else ["f"])
    for e in ESTIMABLE:
        if e in estimate:
            names += ["cx", "cy"] if e == "center" else [e]
    return tuple(names)


class ProjectionModel:
    """Projection of world points as a function of the parameter vector, with its analytic Jacobian.

    Parameters
    ----------
    camera : Camera
        The camera whose intrinsics are the values of the parameters not in ``names``.
    names : tuple of str
        The parameter vector's names, as :func:`parameter_names` gives them.
    p_world : (N, 3) array, mm
        The world points.
    focal_mm, sx : float, optional
        Values of f and S_x to use instead of the camera's, where they are not parameters.
    """

    def __init__(self, camera: Camera, names: tuple, p_world: np.ndarray, *, focal_mm: float | None = None,
                 sx: float | None = None):
        self.camera, self.names, self.p = camera, tuple(names), np.asarray(p_world, dtype=float)
        # OpenCV's model when the camera has dist_coeffs, or when k1, k2 are to be estimated
        # from zero (a camera file without distortion has dist_coeffs None)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.opencv = camera.dist_coeffs is not None or "k1" in self.index or "k2" in self.index
        c = camera
        self._base = {"f": c.focal_mm if focal_mm is None else float(focal_mm),
                      "sx": c.sx if sx is None else float(sx),
                      "cx": c.cx, "cy": c.cy, "kappa1": c.kappa1,
                      "k1": c.dist_coeffs[0] if c.dist_coeffs else 0.0,
                      "k2": c.dist_coeffs[1] if c.dist_coeffs else 0.0}
        self._free = tuple(self.index.items())[6:]
        self._dx, self._dy = c.dx_mm, c.sensor_dy_mm
        self._dist = np.array(c.dist_coeffs or (0.0,) * 5, dtype=float) if self.opencv else None
        self._tsai_distortion = c.kappa1 != 0.0 or "kappa1" in self.index
        self._i_f, self._i_sx, self._i_kappa1 = (self.index.get(k) for k in ("f", "sx", "kappa1"))
        self._f, self._sx, self._kappa1 = self._base["f"], self._base["sx"], c.kappa1
        self._a = np.array([[self._sx / self._dx], [1.0 / self._dy]])  # image-plane mm to px, per axis
        self.pT = np.ascontiguousarray(self.p.T)  # (3, N)

    @property
    def camera_values(self) -> dict:
        """The camera's (start) value of every parameter name: f, sx, cx, cy, kappa1, k1, k2."""
        return dict(self._base)

    def unpack(self, x: np.ndarray) -> dict:
        v = dict(self._base)
        for n, i in self._free:
            v[n] = x[i]
        return v

    def camera_for(self, x: np.ndarray) -> Camera:
        if not self.opencv and len(x) == 6 and self._f == self.camera.focal_mm and self._sx == self.camera.sx:
            return self.camera  # only the pose is refined: the camera is the one given (frozen, so shared)
        v = self.unpack(x)
        changes = dict(focal_mm=float(v["f"]), sx=float(v["sx"]), cx=float(v["cx"]), cy=float(v["cy"]))
        if self.opencv:
            dist = list(self.camera.dist_coeffs or (0.0,) * 5)
            dist[0], dist[1] = float(v["k1"]), float(v["k2"])
            # OpenCV's model: distortion on the normalised coordinates of the solved matrix
            changes.update(dist_coeffs=tuple(dist), distortion_matrix=None)
            cam = self.camera.replace(**changes)
            return cam.replace(distortion_matrix=tuple(cam.camera_matrix().ravel()))
        return self.camera.replace(kappa1=float(v["kappa1"]), **changes)

    def residuals_and_jacobian(self, x: np.ndarray, uv_obs: np.ndarray):
        """Residuals (2N,), projected minus observed px, u and v of each point in turn,
        and their Jacobian (2N, P) with respect to ``x``."""
        r, J = self.evaluate(x, self.observed(uv_obs))[:2]
        if self.opencv:
            return r, np.ascontiguousarray(J)
        n = len(self.p)
        return r.reshape(2, n).T.ravel(), J.reshape(2, n, -1).transpose(1, 0, 2).reshape(2 * n, -1)

    def observed(self, uv_obs: np.ndarray) -> np.ndarray:
        """The observed pixels as :meth:`evaluate` takes them: in its row order, and for
        Tsai's model less the image centre when that is not estimated."""
        uv_obs = np.asarray(uv_obs, dtype=float)
        if self.opencv:
            return uv_obs.reshape(-1)
        centre = np.zeros((2, 1)) if "cx" in self.index else np.array([[self._base["cx"]], [self._base["cy"]]])
        obs = uv_obs.T - centre
        return obs.reshape(-1)

    def residuals_px(self, r: np.ndarray) -> np.ndarray:
        """Residuals of :meth:`evaluate` as (N, 2), px."""
        return r.reshape(-1, 2) if self.opencv else r.reshape(2, -1).T.copy()

    def evaluate(self, x: np.ndarray, obs: np.ndarray):
        """Residuals (2N,) and Jacobian (2N, P) in this model's row order: u and v of each
        point in turn for OpenCV, all u then all v for Tsai (``obs`` from :meth:`observed`);
        the Jacobian may be a transposed view. For Tsai a third array ``[Jᵀ; rᵀ]``
        (P + 1, 2N) comes too, whose Gram matrix holds JᵀJ, Jᵀr and rᵀr at once (see
        :func:`levenberg_marquardt`)."""
        return self._opencv(x, obs) if self.opencv else self._tsai(x, obs)

    def residuals(self, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The residuals of :meth:`evaluate` alone (2N,), without the Jacobian."""
        return self._opencv(x, obs, jacobian=False) if self.opencv else self._tsai(x, obs, jacobian=False)

    def _opencv(self, x: np.ndarray, obs: np.ndarray, jacobian: bool = True):
        v = self.unpack(x)
        n, index = len(self.p), self.index
        f, sx = v["f"], v["sx"]
        K = np.array([[f * sx / self._dx, 0.0, v["cx"]], [0.0, f / self._dy, v["cy"]], [0.0, 0.0, 1.0]])
        dist = self._dist.copy()
        dist[0], dist[1] = v["k1"], v["k2"]
        uv, jac = cv2.projectPoints(self.p, x[0:3], x[3:6], K, dist)
        if not jacobian:
            return uv.reshape(2 * n) - obs
        J = np.zeros((2 * n, len(x)))
        J[:, 0:6] = jac[:, 0:6]
        dfx, dfy = jac[:, 6], jac[:, 7]
        if "f" in index:
            J[:, index["f"]] = dfx * (sx / self._dx) + dfy / self._dy
        if "sx" in index:
            J[:, index["sx"]] = dfx * (f / self._dx)
        if "cx" in index:
            J[:, index["cx"]] = jac[:, 8]
            J[:, index["cy"]] = jac[:, 9]
        for k, name in ((10, "k1"), (11, "k2")):
            if name in index:
                J[:, index[name]] = jac[:, k]
        return uv.reshape(2 * n) - obs, J

    def _tsai(self, x: np.ndarray, obs: np.ndarray, jacobian: bool = True):
        # Arrays are (parameter, u|v, point): every operation runs over contiguous points,
        # u and v together, with the scale factors folded in (few, large numpy operations).
        n, npar, index = len(self.p), len(x), self.index
        R, dR = cv2.Rodrigues(x[0:3])  # dR: (3, 9), d vec(R) row-major / d rvec
        pc = R @ self.pT
        pc += x[3:6, None]
        iz = 1.0 / pc[2]  # points behind the camera give large residuals; LM moves away
        xy = pc[0:2] * iz  # (2, N) normalised pinhole coordinates X/Z, Y/Z
        i_f, i_sx = self._i_f, self._i_sx
        f = self._f if i_f is None else float(x[i_f])
        sx = self._sx if i_sx is None else float(x[i_sx])
        a = self._a if i_sx is None else np.array([[sx / self._dx], [1.0 / self._dy]])
        if jacobian:
            J = np.zeros((npar + 1, 2, n))  # the last row takes the residuals (see evaluate)
            r = J[npar]
            # G[k, i] = d pc_i / d r_k = Σ_j dR[k, 3i + j] p_j
            G = (dR.reshape(9, 3) @ self.pT).reshape(3, 3, n)
        else:
            r = np.empty((2, n))
        # d (X/Z, Y/Z) = (d(X, Y) − (X/Z, Y/Z) dZ) / Z, times s per axis
        if not self._tsai_distortion:  # u = a_x f X/Z + C_x, v = a_y f Y/Z + C_y
            fa = f * a
            if jacobian:
                s = fa * iz
                self._pose_jacobian(J, G, xy, s, s[0], s[1])
                if i_f is not None:
                    np.multiply(xy, a, out=J[i_f])
                if i_sx is not None:
                    np.multiply(xy[0], f / self._dx, out=J[i_sx, 0])
            np.multiply(xy, fa, out=r)
        else:
            # d x_u (mm) first; the distorted point solves x_u = x_d (1 + κ1 r_d²), so
            # d x_d = A⁻¹ (d x_u − x_d r_d² dκ1) with A = a I + b x_d x_dᵀ, a = 1 + κ1 r_d², b = 2 κ1:
            # A⁻¹ = (I − b/(a + b r_d²) x_d x_dᵀ) / a
            k1 = self._kappa1 if self._i_kappa1 is None else float(x[self._i_kappa1])
            xd = f * xy  # undistorted image-plane mm, then distorted
            xd *= tsai_distortion_factor(np.hypot(xd[0], xd[1]), k1)
            if jacobian:
                s = f * iz
                self._pose_jacobian(J, G, xy, s, s, s)
                if i_f is not None:
                    J[i_f] = xy
                rd2 = xd[0] * xd[0] + xd[1] * xd[1]
                ad = 1.0 + k1 * rd2
                if self._i_kappa1 is not None:
                    np.multiply(xd, -rd2, out=J[self._i_kappa1])
                Jp = J[:npar]
                proj = ((2.0 * k1) / (ad + 2.0 * k1 * rd2)) * (xd[0] * Jp[:, 0] + xd[1] * Jp[:, 1])
                Jp -= xd * proj[:, None, :]
                Jp *= a / ad
                if i_sx is not None:
                    np.multiply(xd[0], 1.0 / self._dx, out=J[i_sx, 0])
            np.multiply(xd, a, out=r)
        if "cx" in index:
            if jacobian:
                J[index["cx"], 0] = 1.0
                J[index["cy"], 1] = 1.0
            r += x[[index["cx"], index["cy"]], None]
        r -= obs.reshape(2, n)
        if not jacobian:
            return r.reshape(2 * n)
        B = J.reshape(npar + 1, 2 * n)
        return B[npar], B[:npar].T, B

    @staticmethod
    def _pose_jacobian(J, G, xy, s, su, sv):
        """Rows 0–5 of J (rvec, t): ``s d(X/Z, Y/Z)`` with ``d(X/Z) = (dX − (X/Z) dZ) / Z``
        (``s`` holds the 1/Z; ``su``, ``sv`` are its u and v rows)."""
        J[0:3] = (G[:, 0:2] - xy * G[:, 2:3]) * s
        J[3, 0] = su
        J[4, 1] = sv
        np.multiply(xy, s, out=J[5])
        np.negative(J[5], out=J[5])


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
    x0 = np.concatenate([rvec0, camera_from_world[:3, 3], [model._base[n] for n in names[6:]]])
    obs = model.observed(uv_px)
    scale = np.abs(x0)
    scale[0:3] = 1.0
    scale[3:6] = np.sqrt(x0[3:6] @ x0[3:6])
    x, r, _, JtJ, evaluations = levenberg_marquardt(lambda v: model.evaluate(v, obs), x0, scale=scale,
                                                    sigma_tol=sigma_tol, residuals=lambda v: model.residuals(v, obs))
    d = 1.0 / np.sqrt(np.maximum(JtJ.diagonal(), 1e-300))
    dd = d[:, None] * d
    _, w, V = cv2.eigen(JtJ * dd)  # equilibrated; descending eigenvalues, eigenvectors as rows
    w = w.ravel()
    cond = float(w[0] / w[-1]) if w[-1] > 0 else float("inf")
    if not np.isfinite(cond) or cond > MAX_NORMAL_CONDITION:
        raise DegenerateConfigurationError(
            f"the refinement's normal matrix is singular (condition number {cond:.3g}): the data do not "
            f"determine all of {', '.join(names)}; estimate fewer parameters", condition_number=cond)
    dof = m - len(names)
    sigma = float(pixel_sigma) if pixel_sigma is not None else float(np.sqrt(r @ r / dof))
    cov = (V.T / w) @ V
    cov *= dd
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
