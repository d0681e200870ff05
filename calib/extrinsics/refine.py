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

The minimiser (:func:`levenberg_marquardt`) is a small dense Levenberg–Marquardt in
numpy: Gauss–Newton steps while they lower the cost, Marquardt damping with Nielsen's
update when they do not, the 6–12 normal equations solved by Cholesky (LAPACK dposv),
one residual-and-Jacobian evaluation per step, and a stop when what is left after the
next Gauss–Newton step is below a thousandth of every parameter's standard deviation
(SIGMA_TOL; measured: 2e-5 to 7e-5 of them) or, with noise-free data, negligible in the
residuals and in every parameter. Run to the numerical minimum (``sigma_tol=0``) it
reaches the minimum that MINPACK's LM (``scipy.optimize.least_squares(method="lm")``,
which calib used before) reaches, to 1e-10 of the parameters (tests/extrinsics/test_fastpath.py),
closer than MINPACK itself does in flat valleys, at a fraction of its overhead: the
problems are tiny and the time went into the calls around them.

Uncertainty: ``cov = σ² (JᵀJ)⁻¹`` with the analytic J at the minimum, σ the given pixel
sigma or ``sqrt(SSE / (2N − p))``; the camera centre's covariance follows by the
analytic Jacobian of ``c = −Rᵀ t`` (:func:`uncertainty`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from ..camera.model import Camera, tsai_distortion_factor
from ..errors import DegenerateConfigurationError, InputError
from ..transforms import make_transform

ESTIMABLE = ("sx", "center", "kappa1", "k1", "k2")
#: Convergence (see :func:`levenberg_marquardt`): the Gauss–Newton step h₀ is the last
#: when the iteration contracts (ρ ≤ 0.1) and what is left after it, ρ h₀, moves the
#: residuals by less than STEP_TOL ‖r‖ (about 1e-9 √(2N − p) standard deviations of the
#: parameters) ...
STEP_TOL = 1e-9
#: ... and every parameter by less than PARAMETER_TOL of its scale (refine: the larger of
#: the current |x| and |x| at the start; the norm of t for the translation; 1 rad for the
#: rotation vector) ...
PARAMETER_TOL = 1e-10
#: ... with ρ, the contraction of the steps in the residuals and in the scaled parameters,
#: taken as at least ASSUMED_RATE: the first steps contract quadratically, faster than
#: the linear rate that follows (measured up to 2e-2 with f free), so that what they show
#: would promise too much.
ASSUMED_RATE = 0.01
#: ... or, the statistical test, what is left after it, ρ h₀ (ρ at least ASSUMED_RATE), is
#: below SIGMA_TOL standard deviations of every parameter: ``ρ ‖J h₀‖ ≤ SIGMA_TOL σ̂`` with
#: ``σ̂² = ‖r‖² / (M − P)``, which bounds ``|δ_i| ≤ SIGMA_TOL σ_i`` for every parameter i
#: (Cauchy–Schwarz in the metric JᵀJ; σ_i² = σ̂² ((JᵀJ)⁻¹)_ii is its reported variance).
#: A thousandth of a standard deviation is below what any estimate can show (it changes
#: an RMSE by 1e-6 of itself) and tighter than where scipy's least_squares stops by default
#: (ftol = 1e-8 on the cost, ~2e-3 σ at 300 residuals) or cv2.solvePnP's ITERATIVE (steps
#: below FLT_EPSILON of the parameters). With noise-free data σ̂ is at the rounding level,
#: so the test never fires before the others and the minimum is reached to machine
#: precision.
SIGMA_TOL = 1e-3
#: Absolute floor of the step test, px rms per residual: far below any pixel noise,
#: far above the rounding of projected pixels (≈ 1e-13 px).
STEP_FLOOR_PX = 1e-11
#: A step whose predicted decrease of the cost is below this fraction of it is beyond
#: what the cost's rounding resolves (ill-conditioned problems, near the minimum): it is
#: kept unless the cost rose by more than ROUNDING, and such steps end the iteration
#: when they stop shrinking.
RESOLVE_TOL = 1e-10
#: Relative rise of the cost that such a negligible step may show from rounding alone.
ROUNDING = 1e-12
#: Damping, relative to diag(JᵀJ) (Marquardt's scaling), after the first failed step
#: (the iteration starts with Gauss–Newton steps, λ = 0), and below which it returns to 0.
START_DAMPING = 1e-3
MIN_DAMPING = 1e-9
#: Damping at which the iteration gives up lowering the cost (its steps are ~1e-16 of
#: the Gauss–Newton step's).
MAX_DAMPING = 1e16
#: Largest number of residual evaluations.
MAX_EVALUATIONS = 200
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


def levenberg_marquardt(fun, x0: np.ndarray, *, scale: np.ndarray | None = None,
                        max_evaluations: int = MAX_EVALUATIONS, sigma_tol: float = SIGMA_TOL, residuals=None):
    """Minimise ``‖r(x)‖²`` by Levenberg–Marquardt.

    Parameters
    ----------
    fun : callable
        ``fun(x)`` returns ``(r (M,), J (M, P))``, the residuals and their Jacobian, or
        ``(r, J, B)`` with ``B = [Jᵀ; rᵀ]`` (P + 1, M), whose Gram matrix ``B Bᵀ`` gives
        JᵀJ, Jᵀr and rᵀr in one product.
    x0 : ndarray (P,)
    scale : ndarray (P,), optional
        Typical magnitude of each parameter (default 1): the early stop (Notes) also
        needs what is left of every parameter below PARAMETER_TOL of it.
    max_evaluations : int
    sigma_tol : float
        The statistical stop (SIGMA_TOL, Notes): what the iteration leaves is below this
        many standard deviations of every parameter. 0 turns it off, so that the
        iteration runs to the numerical minimum.
    residuals : callable, optional
        ``residuals(x)``, the residuals alone; it gives the returned ``r`` after a last
        Gauss–Newton step (default ``r + J h₀``, exact to second order in h₀).

    Returns
    -------
    x : ndarray (P,)
    r : ndarray (M,)
        Residuals at x (after a last Gauss–Newton step, ``residuals(x)`` or ``r + J h₀``: see Notes).
    J : ndarray (M, P)
        Jacobian at the point before the last Gauss–Newton step (Notes) when the
        iteration ended with one (x differs from it by that negligible step, J by as
        little), else at x.
    JtJ : ndarray (P, P)
        ``JᵀJ`` of that J.
    evaluations : int
        Calls of ``fun``.

    Notes
    -----
    Steps solve ``(JᵀJ + λ D) h = −Jᵀr`` by Cholesky, with ``D = diag(JᵀJ)``
    (Marquardt's scaling: invariant to the units of the parameters). The iteration
    starts with Gauss–Newton steps (λ = 0); a step is kept when it lowers the cost. On
    a failure λ becomes START_DAMPING, then grows by ν (doubling); after a success
    it follows Nielsen's rule, ``λ·max(1/3, 1 − (2ρ − 1)³)`` with ρ the actual over the
    predicted decrease, back to 0 below MIN_DAMPING; above MAX_DAMPING the iteration
    stops.

    Every iteration first solves the Gauss–Newton step h₀ (whatever λ). It is the last
    step when it is negligible (``‖J h₀‖ ≤ 0.1 STEP_TOL ‖r‖`` plus STEP_FLOOR_PX rms), or
    when the iteration contracts (ρ_r = ‖J h₀‖/‖J h_prev‖ ≤ 0.1) so that what it leaves,
    about ρ h₀, is negligible: statistically, ``max(ρ_r, ASSUMED_RATE) ‖J h₀‖ ≤ sigma_tol
    σ̂`` (SIGMA_TOL); or numerically, in the residuals, ``ρ_r ‖J h₀‖ ≤ STEP_TOL ‖r‖``, and
    in the parameters, ρ = max(ρ_r, max|h₀/s| / max|h_prev/s|, ASSUMED_RATE) ≤ 0.1 and
    ``ρ max|h₀/s| ≤ PARAMETER_TOL`` with s the parameters' scales. That step is taken
    without evaluating ``fun`` again.

    Near the minimum of an ill-conditioned problem the predicted decrease can fall
    below what the cost's rounding resolves (RESOLVE_TOL): such steps are judged by
    their contraction rather than by the cost, kept unless the cost rose by more than
    ROUNDING, and the iteration ends when they stop shrinking (the rounding floor).
    """
    x = np.array(x0, dtype=float)
    r, J, A, g, cost = _normal_equations(fun(x))
    if not np.isfinite(cost):
        raise DegenerateConfigurationError("the starting pose gives non-finite residuals (a point on the "
                                           "camera's focal plane)")
    lam, nu, evaluations, tries, previous, h_prev = 0.0, 2.0, 1, 0, 0.0, None
    scale = np.ones(len(x)) if scale is None else np.maximum(np.asarray(scale, dtype=float), 1e-300)
    floor = len(r) * STEP_FLOOR_PX**2
    dof = len(r) - len(x)
    stat = sigma_tol**2 / dof if sigma_tol > 0 and dof > 0 else 0.0  # (sigma_tol σ̂)² = stat · cost
    diagonal = slice(None, None, len(x) + 1)  # of A.flat
    while evaluations < max_evaluations and tries < 2 * max_evaluations:
        tries += 1
        h0, moved0 = _cholesky_solve(A, g)  # the Gauss–Newton step and ‖J h₀‖²
        rho2 = moved0 / previous if previous > 0 else np.inf  # squared contraction ‖J h₀‖² / ‖J h_prev‖²
        # The last step: negligible, or the iteration contracts (ρ ≤ 0.1, in the residuals
        # and in the scaled parameters) so that what is left after it, about ρ h₀, is
        # negligible in the residuals and in every parameter.
        negligible = moved0 <= (0.1 * STEP_TOL) ** 2 * cost + floor
        settled = rho2 <= 1e-2 and (
            max(rho2, ASSUMED_RATE**2) * moved0 <= stat * cost  # statistically
            or (rho2 * moved0 <= STEP_TOL**2 * cost and _parameters_settled(h0, h_prev, rho2, x, scale)))  # numerically
        if negligible or settled:
            # the last step, taken without evaluating the Jacobian again
            x = x + h0
            r = residuals(x) if residuals is not None else r + J @ h0
            break
        if moved0 <= RESOLVE_TOL * cost and rho2 > 0.25:
            break  # at the rounding floor: the Gauss–Newton steps no longer shrink
        if lam == 0.0 and h0 is not None:
            h, predicted = h0, moved0
        else:
            lam = lam or START_DAMPING
            d = A.flat[diagonal]
            d = np.maximum(d, max(1e-30 * d.max(), 1e-300))
            N = A.copy()
            N.flat[diagonal] += lam * d
            h, predicted = _cholesky_solve(N, g)
            if h is None:
                lam, nu = lam * nu, 2.0 * nu
                continue
            predicted += lam * float(h @ (d * h))  # ‖J h‖² + 2λ hᵀDh
        x_new = x + h
        r_new, J_new, A_new, g_new, cost_new = _normal_equations(fun(x_new))
        evaluations += 1
        # a step whose predicted decrease is below what the cost's rounding resolves is
        # judged by its contraction, not by the cost: kept unless the cost rose beyond rounding
        tiny = predicted <= RESOLVE_TOL * cost
        if cost_new < cost or (tiny and cost_new <= cost * (1.0 + ROUNDING)):  # nan compares False
            if lam:
                rho = (cost - cost_new) / predicted
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                lam = lam if lam > MIN_DAMPING else 0.0
            x, r, J, A, g, cost, nu, previous, h_prev = x_new, r_new, J_new, A_new, g_new, cost_new, 2.0, predicted, h
        elif tiny:
            break  # a negligible step that raised the cost: nothing left to gain
        else:
            lam, nu = (lam * nu, 2.0 * nu) if lam else (START_DAMPING, 2.0)
            if lam > MAX_DAMPING:
                break  # the damped steps have shrunk to nothing without lowering the cost
    return x, r, J, A, evaluations


def _normal_equations(out):
    """(r, J, JᵀJ, Jᵀr, rᵀr) from what ``fun`` returned (see :func:`levenberg_marquardt`)."""
    if len(out) == 3:
        r, J, B = out
        G = B @ B.T
        p = len(G) - 1
        return r, J, G[:p, :p], G[:p, p], float(G[p, p])
    r, J = out
    return r, J, J.T @ J, J.T @ r, float(r @ r)


def _parameters_settled(h0: np.ndarray, h_prev: np.ndarray, rho2: float, x: np.ndarray, scale: np.ndarray) -> bool:
    """Whether what a contracting iteration leaves after the step h₀, estimated as ρ h₀ with
    ρ the larger of the contractions in the residuals (√rho2) and in the scaled parameters
    (max|h₀/s| / max|h_prev/s|) and at least ASSUMED_RATE, is below PARAMETER_TOL of every
    parameter's scale s = max(scale, |x|)."""
    a, b = np.abs(np.array((h0, h_prev)) / np.maximum(scale, np.abs(x))).max(axis=1)
    rho = max(rho2**0.5, a / max(b, 1e-300))
    return rho <= 0.1 and max(rho, ASSUMED_RATE) * a <= PARAMETER_TOL


def _cholesky_solve(N: np.ndarray, g: np.ndarray):
    """``h = −N⁻¹ g`` by Cholesky (LAPACK dposv, scale-invariant like any Cholesky solve)
    and ``−hᵀg`` (``= hᵀN h``); (None, inf) when N is not numerically positive definite."""
    _, h, info = _dposv(N, -g)
    if info != 0:
        return None, np.inf
    predicted = -float(h @ g)
    return (h, predicted) if predicted >= 0 else (None, np.inf)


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
        if n == "f":  # f in mm, or px for a camera without pixel pitch; focal_length_mm is the deprecated name
            out["focal_length"] = float(sd[i])
        out["focal_length_mm" if n == "f" else n] = float(sd[i])
    out["pixel_sigma_px"] = ref.sigma_px
    out["covariance"] = {"parameters": list(names), "matrix": cov.tolist()}
    return out
