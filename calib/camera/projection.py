"""The projection of world points as a function of a parameter vector (pose, f, S_x, image
centre, distortion), with its analytic Jacobian: the model that every refinement fits
(one view's, :mod:`calib.extrinsics.refine`; the intrinsics calibration's, :mod:`calib.intrinsics`;
the hand-eye chain's, :mod:`calib.handeye`).

Parameters, in this order (:func:`parameter_names`):

- ``rx, ry, rz``: rotation vector of camera_from_world (rad);
- ``tx, ty, tz``: translation of camera_from_world (mm);
- ``f``: focal length (mm), unless fixed;
- optional (``estimate``): ``sx``; ``cx, cy`` (``center``, px); ``kappa1`` (Tsai,
  1/mm², undistorted = distorted·(1 + κ1 r²) as in Willson's code); ``k1, k2``
  (OpenCV's radial terms).

Residuals are projected minus observed pixels, with the lens distortion applied (paper 2,
eqs 1-2). The Jacobian is analytic: for Tsai's model it is derived in :meth:`ProjectionModel._tsai`
(the distorted point is defined implicitly by ``x_u = x_d (1 + κ1 r_d²)``, so
``dx_d = A⁻¹ (dx_u − x_d r_d² dκ1)`` with ``A = (1 + κ1 r_d²) I + 2 κ1 x_d x_dᵀ``); for OpenCV
coefficients it is ``cv2.projectPoints``' own.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from ..errors import InputError
from .intrinsics import Camera, tsai_distortion_factor

__all__ = ["ESTIMABLE", "ProjectionModel", "check_estimate", "parameter_names"]

#: Intrinsics a refinement can estimate besides f.
ESTIMABLE = ("sx", "center", "kappa1", "k1", "k2")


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
        :func:`calib.lsq.levenberg_marquardt`)."""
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
