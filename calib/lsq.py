"""Least squares for every refinement in calib: Levenberg–Marquardt with a step solver,
the normal-matrix checks, and the one-thread BLAS block (beyond the papers).

One minimiser, :func:`minimise`, takes the problem as a ``linearise(x)`` function and the
step as a solver of the damped normal equations: :func:`dense_step` (a few parameters, the
whole normal matrix) or :func:`schur_step` (a bordered problem: a few shared parameters and
many 6-parameter blocks coupled only through them, the views' poses of the intrinsics
calibration, the stations' robot corrections of the hand-eye MAP, eliminated block by block
by the Schur complement; :func:`schur_levenberg_marquardt` runs :func:`minimise` with it).
A plain residual-and-Jacobian function ``fun(x) -> (r, J)`` becomes a problem for it by
:func:`dense_problem`::

    x, (r, (JtJ, g), sse), iterations = minimise(dense_problem(fun), x0, dense_step, scale=np.abs(x0) + 1,
                                                 cost_tol=1e-12, step_tol=1e-10, max_iterations=100)

:func:`levenberg_marquardt` is the one view's fast path (:mod:`calib.extrinsics.refine`): the
same dense algebra in a loop tuned for 6–12 parameters, Gauss–Newton steps while they lower
the cost, Marquardt damping with Nielsen's update when they do not, the normal equations
solved by Cholesky (OpenCV's), one residual-and-Jacobian evaluation per step, and a stop when
what is left after the next Gauss–Newton step is below a thousandth of every parameter's
standard deviation (SIGMA_TOL; measured: 2e-5 to 7e-5 of them) or, with noise-free data,
negligible in the residuals and in every parameter. Run to the numerical minimum
(``sigma_tol=0``) it reaches the minimum that MINPACK's LM
(``scipy.optimize.least_squares(method="lm")``) reaches, to 1e-10 of the parameters
(tests/extrinsics/test_fastpath.py), closer than MINPACK itself does in flat valleys, at a
fraction of its overhead: the problems are tiny and the time went into the calls around them.
Its statistical stop is what the single-view results are pinned to, so it keeps its own loop.

:func:`inverse_normal` checks the rank and conditioning of a normal matrix (column-equilibrated,
MAX_NORMAL_CONDITION) and inverts it for a covariance.

:func:`cluster_covariance` is the cluster-robust (sandwich) covariance with the small-sample
corrections (CR2, the jackknife), the clusters being hand-eye stations or calibration views.

:func:`single_threaded` runs that algebra on one BLAS thread (see there why).
"""

from __future__ import annotations

import contextlib
import sys

import cv2
import numpy as np

from .errors import DegenerateConfigurationError, InputError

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
#: Largest condition number of an equilibrated normal matrix that :func:`inverse_normal` inverts.
MAX_NORMAL_CONDITION = 1e14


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
    """``h = −N⁻¹ g`` by Cholesky and ``−hᵀg`` (``= hᵀN h``); (None, inf) when N is not numerically
    positive definite (its Cholesky factorisation fails: scale-invariant like any Cholesky).
    OpenCV's Cholesky solve (``cv2.solve``, DECOMP_CHOLESKY): 2 µs for these 6–12 unknowns, like
    LAPACK's dposv through scipy, which would cost 0.1 s of import, and against 13 µs for numpy's
    cholesky and solve."""
    ok, h = cv2.solve(N, -g.reshape(-1, 1), flags=cv2.DECOMP_CHOLESKY)
    if not ok:
        return None, np.inf
    h = h.ravel()
    predicted = -float(h @ g)
    return (h, predicted) if predicted >= 0 else (None, np.inf)


#: threadpoolctl's BLAS controllers, found on the first call of :func:`blas_libraries`
_blas = None


def schur_step(blocks, lam):
    """The damped Gauss-Newton step (δa, δb) of a bordered problem by the Schur complement.

    The unknowns are a few shared parameters a (P,) and K blocks b_k (6,) each, coupled only
    through a (the normal matrix has one 6 × 6 block per k). ``blocks`` = (U (P, P), W (K, P, 6),
    V (K, 6, 6), g_a (P,), g_b (K, 6)): ``U = Σ A_kᵀA_k``, ``W_k = A_kᵀB_k``, ``V_k = B_kᵀB_k``
    and the gradients ``g = Jᵀr``; ``lam``: Marquardt's damping (``λ diag`` added to U and
    each V_k). The blocks b_k are eliminated (``S = U − Σ_k W_k V_k⁻¹ W_kᵀ``), batched over k
    in numpy, so the cost grows linearly with K. Returns δa (P,), δb (K, 6).
    """
    U, W, V, ga, gb = blocks
    Ud = U + lam * np.diag(np.maximum(U.diagonal(), 1e-300))
    dV = np.maximum(np.einsum("kii->ki", V), 1e-300)
    Vd = V + lam * dV[:, :, None] * np.eye(6)
    Vinv = np.linalg.inv(Vd)
    Y = np.einsum("kpi,kij->kpj", W, Vinv)
    S = Ud - np.einsum("kpi,kqi->pq", Y, W)
    rhs = -ga + np.einsum("kpi,ki->p", Y, gb)
    da = np.linalg.solve(S, rhs) if len(ga) else np.zeros(0)
    db = -np.einsum("kij,kj->ki", Vinv, gb + np.einsum("kpi,p->ki", W, da))
    return da, db


def minimise(linearise, x0: np.ndarray, step, *, scale: np.ndarray, cost_tol: float, step_tol: float,
             max_iterations: int, floor: float = 0.0, rise_tol: float = 0.0) -> tuple:
    """Levenberg–Marquardt (Marquardt's scaling) with a given step solver: the one minimiser of
    the calibrations with many parameters (module docstring).

    Parameters
    ----------
    linearise : callable
        ``linearise(x)`` returns ``(residuals, normal, sse)``: anything, what ``step`` takes (the
        normal equations at x) and the sum of squares at x (P,).
    x0 : ndarray (P,)
    step : callable
        ``step(normal, lam)`` returns the damped Gauss–Newton step h (P,), the solution of
        ``(JᵀJ + λ diag(JᵀJ)) h = −Jᵀr``: :func:`dense_step`, or a Schur-complement solver
        (:func:`schur_levenberg_marquardt` builds one from :func:`schur_step`).
    scale : ndarray (P,)
        Typical magnitudes of x: a step below ``step_tol`` of them all stops.
    cost_tol : float
        Stop when a step with damping below 1 lowered the sum of squares by less than this fraction.
    step_tol : float
    max_iterations : int
        Linearisations at most.
    floor : float
        Stop when the sum of squares is at or below it (noise-free data: at the minimum).
    rise_tol : float
        Stop when a rejected step raised the sum of squares by no more than this fraction: the
        rounding floor of the sum, where every step, damped or not, only moves it by rounding
        (default 0: never; without it such an iteration raises and lowers λ until
        ``max_iterations``).

    Returns
    -------
    x : ndarray (P,)
    state : tuple
        ``linearise(x)`` at the returned point.
    iterations : int
        Linearisations made.

    Notes
    -----
    λ starts at 1e-3; a step is kept when it does not raise the sum of squares (λ then shrinks
    tenfold, to 1e-12 at least), else λ grows tenfold, up to 1e16, where the iteration gives up.
    """
    x = np.array(x0, dtype=float)
    residuals, normal, sse = linearise(x)
    lam, iterations = 1e-3, 1
    while iterations < max_iterations:
        h = step(normal, lam)
        x1 = x + h
        new = linearise(x1)
        iterations += 1
        if np.isfinite(new[2]) and new[2] <= sse:
            gain = sse - new[2]
            x, (residuals, normal, sse) = x1, new
            small = np.max(np.abs(h) / scale) < step_tol
            if gain <= cost_tol * sse and lam < 1.0 or small or sse <= floor:
                break
            lam = max(lam * 0.1, 1e-12)
        else:
            if new[2] - sse <= rise_tol * sse:
                break  # at the rounding floor of the sum of squares
            lam *= 10.0
            if lam > 1e16:
                break
    return x, (residuals, normal, sse), iterations


def dense_problem(fun):
    """A plain ``fun(x) -> (r (M,), J (M, P))`` as :func:`minimise`'s ``linearise``: it returns
    ``(r, (JᵀJ, Jᵀr), rᵀr)``, the normal equations that :func:`dense_step` solves."""
    def linearise(x):
        r, J = fun(x)
        return r, (J.T @ J, J.T @ r), float(r @ r)
    return linearise


def dense_step(normal, lam: float) -> np.ndarray:
    """The damped Gauss–Newton step ``h = −(JᵀJ + λ diag(JᵀJ))⁻¹ Jᵀr`` of ``normal = (JᵀJ, Jᵀr)``
    (:func:`dense_problem`), for :func:`minimise`; NaN where the damped matrix is singular (the
    step then fails and :func:`minimise` raises λ)."""
    JtJ, g = normal
    N = JtJ + lam * np.diag(np.maximum(JtJ.diagonal(), 1e-300))
    try:
        return np.linalg.solve(N, -g)
    except np.linalg.LinAlgError:
        return np.full(len(g), np.nan)


def schur_levenberg_marquardt(linearise, a0: np.ndarray, b0: np.ndarray, *, scale: np.ndarray, cost_tol: float,
                              step_tol: float, max_iterations: int, floor: float = 0.0,
                              rise_tol: float = 0.0) -> tuple:
    """:func:`minimise` of a bordered problem, each step by :func:`schur_step`.

    Parameters
    ----------
    linearise : callable
        ``linearise(a, b)`` returns ``(residuals, blocks, sse)``: anything, the blocks of
        :func:`schur_step` and the sum of squares at shared parameters a (P,) and blocks b (K, 6).
    a0 : ndarray (P,)
    b0 : ndarray (K, 6)
    scale : ndarray (P + 6K,)
        Typical magnitudes of (a, b.ravel()): a step below ``step_tol`` of them all stops.
    cost_tol, step_tol, max_iterations, floor, rise_tol
        As :func:`minimise`.

    Returns
    -------
    a : ndarray (P,)
    b : ndarray (K, 6)
    state : tuple
        ``linearise(a, b)`` at the returned point.
    iterations : int
        Linearisations made.
    """
    a0 = np.asarray(a0, dtype=float)
    p = len(a0)

    def flat(x):  # copies: the arithmetic on them is that of fresh arrays (alignment)
        return linearise(x[:p].copy(), x[p:].reshape(-1, 6).copy())

    def step(blocks, lam):
        da, db = schur_step(blocks, lam)
        return np.concatenate([da, db.ravel()])

    x, state, iterations = minimise(flat, np.concatenate([a0, np.asarray(b0, dtype=float).ravel()]), step,
                                    scale=scale, cost_tol=cost_tol, step_tol=step_tol,
                                    max_iterations=max_iterations, floor=floor, rise_tol=rise_tol)
    return x[:p].copy(), x[p:].reshape(-1, 6).copy(), state, iterations


def inverse_normal(JtJ: np.ndarray, names) -> tuple:
    """The inverse of a normal matrix JᵀJ (P, P), by its column-equilibrated eigen-decomposition,
    and that matrix's condition number; raises where the data do not determine every parameter.

    Parameters
    ----------
    JtJ : ndarray (P, P)
    names : sequence of str
        The parameters, for the message.

    Returns
    -------
    inverse : ndarray (P, P)
        ``(JᵀJ)⁻¹``; times σ² it is the covariance.
    condition_number : float
        Of ``D JᵀJ D`` with ``D = diag(JᵀJ)^(-1/2)``.

    Raises
    ------
    DegenerateConfigurationError
        Condition number above MAX_NORMAL_CONDITION, or not finite.
    """
    d = 1.0 / np.sqrt(np.maximum(JtJ.diagonal(), 1e-300))
    dd = d[:, None] * d
    _, w, V = cv2.eigen(JtJ * dd)  # equilibrated; descending eigenvalues, eigenvectors as rows
    w = w.ravel()
    cond = float(w[0] / w[-1]) if w[-1] > 0 else float("inf")
    if not np.isfinite(cond) or cond > MAX_NORMAL_CONDITION:
        raise DegenerateConfigurationError(
            f"the refinement's normal matrix is singular (condition number {cond:.3g}): the data do not "
            f"determine all of {', '.join(names)}; estimate fewer parameters", condition_number=cond)
    inverse = (V.T / w) @ V
    inverse *= dd
    return inverse, cond


def cluster_covariance(scores: np.ndarray, normal_blocks: np.ndarray, *, correction: str = "cr2",
                       leverage: bool | None = None) -> np.ndarray:
    """Cluster-robust (sandwich) covariance, the clusters being hand-eye stations or calibration views.

    Parameters
    ----------
    scores : ndarray (K, P)
        ``g_k = J_kᵀ W_k r_k``: station k's weighted Jacobian times its weighted residuals at
        the solution.
    normal_blocks : ndarray (K, P, P)
        ``H_k = J_kᵀ W_k J_k``; the normal matrix is ``H = Σ_k H_k``.
    correction : {"cr2", "plain", "jackknife"}
        The small-sample correction for the pull of each station on the fit:

        - "plain": ``K/(K−1) · H⁻¹ (Σ_k g_k g_kᵀ) H⁻¹``, biased low with few stations;
        - "cr2" (default): Bell and McCaffrey's bias-reduced form, each station's residuals
          scaled by ``(I − P_kk)^(−1/2)`` with ``P_kk = J_k H⁻¹ J_kᵀ`` its block of the hat
          matrix; computed in parameter space as ``u_k = (I − H_k H⁻¹)^(−1/2) g_k`` (the same
          thing, by the push-through identity), ``H⁻¹ (Σ_k u_k u_kᵀ) H⁻¹``. Unbiased when the
          errors are independent with equal variance; the default of ``calibrate_hand_eye``;
        - "jackknife": ``(K−1)/K · Σ_k (δ_k − δ̄)(δ_k − δ̄)ᵀ`` with ``δ_k = (H − H_k)⁻¹ g_k``,
          the Gauss–Newton step that leaving station k out makes: the jackknife over stations
          of the linearised problem (conservative with few stations).
    leverage : bool, optional
        Older spelling: True for "jackknife", False for "plain".

    Returns
    -------
    ndarray (P, P)

    Notes
    -----
    Parameters of one cluster only (the pose of a calibration view) are eliminated first: with
    the Schur complement's per-cluster blocks ``H_k = U_k − W_k V_k⁻¹ W_kᵀ`` and scores
    ``g_k = g_a,k − W_k V_k⁻¹ g_b,k`` this is the CR2 of the shared parameters of Pustejovsky and
    Tipton ("Small-sample methods for cluster-robust variance estimation", 2018, the absorbed
    fixed effects), :func:`calib.intrinsics.covariance.view_scores`.
    """
    if leverage is not None:
        correction = "jackknife" if leverage else "plain"
    if correction not in ("cr2", "plain", "jackknife"):
        raise InputError(f"`correction` must be cr2, plain or jackknife, got {correction!r}")
    g, Hk = np.asarray(scores), np.asarray(normal_blocks)
    K = len(g)
    H = Hk.sum(axis=0)
    if correction == "plain":
        Hi = equilibrated_inverse(H)
        return K / max(K - 1, 1) * Hi @ (g.T @ g) @ Hi
    if correction == "jackknife":
        d = np.array([equilibrated_inverse(H - Hk[k]) @ g[k] for k in range(K)])
        d -= d.mean(axis=0)
        return (K - 1) / K * d.T @ d
    # cr2, on the equilibrated problem: H~ = D H D, g~ = D g, and V = D V~ D
    dsc = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    Ht = H * np.outer(dsc, dsc)
    w, V = np.linalg.eigh(Ht)
    if w.min() <= w.max() * 1e-15:
        raise np.linalg.LinAlgError("singular normal matrix")
    h_half, h_mhalf = (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T
    u = np.empty_like(g, dtype=float)
    for k in range(K):
        S = h_mhalf @ (Hk[k] * np.outer(dsc, dsc)) @ h_mhalf  # H~^-1/2 H~_k H~^-1/2, eigenvalues in [0, 1)
        e, Q = np.linalg.eigh((S + S.T) / 2)
        f = 1.0 / np.sqrt(np.clip(1.0 - e, 1e-12, None))
        u[k] = h_half @ ((Q * f) @ Q.T) @ (h_mhalf @ (dsc * g[k]))
    Hti = (V / w) @ V.T
    return (Hti @ (u.T @ u) @ Hti) * np.outer(dsc, dsc)


def equilibrated_inverse(H: np.ndarray) -> np.ndarray:
    """``H⁻¹`` of a normal matrix, inverted with its columns equilibrated (no check of its condition)."""
    d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    return np.linalg.inv(H * np.outer(d, d)) * np.outer(d, d)


def blas_libraries() -> list:
    """threadpoolctl's controllers of the BLAS libraries loaded in this process (numpy's, scipy's and
    OpenCV's OpenBLAS, each its own copy), found on the first call and again once scipy.linalg (and its
    BLAS) has been imported since: scipy is not imported for them."""
    global _blas
    with_scipy = "scipy.linalg" in sys.modules
    if _blas is None or _blas[0] != with_scipy:
        from threadpoolctl import ThreadpoolController

        _blas = (with_scipy, [c for c in ThreadpoolController().lib_controllers if c.user_api == "blas"])
    return _blas[1]


@contextlib.contextmanager
def single_threaded():
    """Run the block with every BLAS library on one thread, and restore their threads after.

    calib's algebra is small and dense (6-12 normal equations, 9-column systems, a few
    thousand rows at most): a second BLAS thread cannot speed it up, and on a loaded machine
    OpenBLAS's threads wait for a core, each product then costing a scheduler time slice
    rather than microseconds. The solve of a view (:func:`calib.extrinsics.pose.solve_pose`)
    runs inside this block. Entering it costs about a microsecond per library (a get, and a
    set only where a library is not on one thread already; threadpoolctl's own
    ``threadpool_limits`` searches the loaded libraries on every entry, about 0.5 ms). The
    thread count is the process's: another thread of the caller running BLAS at the same time
    runs single-threaded as well until the block ends.
    """
    changed = []
    for lib in blas_libraries():
        n = lib.get_num_threads()
        if n != 1:
            lib.set_num_threads(1)
            changed.append((lib, n))
    try:
        yield
    finally:
        for lib, n in changed:
            lib.set_num_threads(n)
