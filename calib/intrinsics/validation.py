"""Leave-one-view-out validation of a many-view calibration: the jackknife σ of the intrinsics
beside the reported σ, and how well the calibration predicts a view it has not seen.

For each view k the calibration is fitted again without it, giving the intrinsics ``a_(−k)``:

- "refit" (the default): Levenberg-Marquardt from the full fit's intrinsics and poses (a warm
  start: a few iterations to the exact minimum without the view);
- "one-step": the Gauss-Newton step of the linearised problem, ``a_(−k) = a + (S − S_k)⁻¹ g_k``
  with the view's Schur block S_k and score g_k (:func:`calib.intrinsics.covariance.view_scores`):
  no refit at all, the first-order form of the same thing.

The jackknife covariance is ``(K − 1)/K Σ_k (a_(−k) − ā)(a_(−k) − ā)ᵀ`` (Efron and Stein): it
measures the spread of the intrinsics over the views as they are, whatever errors they share,
and so checks the reported σ. When a term's jackknife σ and reported σ differ by more than
:data:`RATIO_WARNING` in either direction, the result warns.

The prediction of a new view: view k's pose is fitted alone to its points with the intrinsics
``a_(−k)`` (6 unknowns), and its rms residual measured; the headline is the rms over the
points of all left-out views, "a new view is predicted to within X px rms".
"""

from __future__ import annotations

import time

import numpy as np

from ..lsq import dense_problem, dense_step, minimise
from .covariance import view_scores

__all__ = ["VALIDATION_METHODS", "RATIO_WARNING", "leave_one_view_out", "jackknife_covariance", "one_step_intrinsics",
           "predict_view", "MIN_VIEWS"]

VALIDATION_METHODS = ("refit", "one-step")
#: The fewest views that are validated (each refit keeps at least two).
MIN_VIEWS = 3
#: Below this fit rms (px) the data are noise-free: σ and jackknife are rounding, their ratio not compared.
_NOISE_FREE_PX = 1e-6
#: Warn when the jackknife σ over the reported σ of fx, fy, cx or cy is beyond this factor.
RATIO_WARNING = 2.0
_WARN_TERMS = ("fx", "fy", "cx", "cy", "f", "sx")


def jackknife_covariance(left_out: np.ndarray) -> np.ndarray:
    """``(K − 1)/K Σ_k (a_k − ā)(a_k − ā)ᵀ`` of the K leave-one-out estimates (K, P)."""
    d = left_out - left_out.mean(axis=0)
    K = len(left_out)
    return (K - 1) / K * d.T @ d


def one_step_intrinsics(models, a: np.ndarray, poses: np.ndarray, V_inv: np.ndarray) -> np.ndarray:
    """``a + (S − S_k)⁻¹ g_k`` for every view k (module docstring), (K, P)."""
    scores, blocks = view_scores(models, a, poses, V_inv)
    S = blocks.sum(axis=0)
    return np.array([a + np.linalg.solve(S - Sk, g) for Sk, g in zip(blocks, scores)])


def predict_view(model, a: np.ndarray, pose0: np.ndarray) -> np.ndarray:
    """The residuals (N, 2) px of one view with intrinsics ``a``, its pose (rvec, tvec) fitted
    alone from ``pose0`` by Levenberg-Marquardt."""
    def fun(pose):
        r, B, _ = model.evaluate(a, pose)
        return r, B

    pose, _, _ = minimise(dense_problem(fun), np.asarray(pose0, dtype=float), dense_step,
                          scale=np.abs(pose0) + 1e-3, cost_tol=1e-12, step_tol=1e-12, max_iterations=100)
    return model.evaluate(a, pose, jacobian=False).reshape(-1, 2)


def _refits(models, fit, refine) -> tuple[np.ndarray, list]:
    """The intrinsics without each view, refitted from the full fit, and their iterations."""
    out, iterations = [], []
    for k in range(len(models)):
        rest = models[:k] + models[k + 1:]
        f = refine(rest, fit.a, np.delete(fit.poses, k, axis=0))
        out.append(f.a)
        iterations.append(f.iterations)
    return np.array(out), iterations


def leave_one_view_out(models, fit, names, sigma: dict, V_inv: np.ndarray, *, refine=None,
                       method: str = "refit") -> dict:
    """The jackknife σ, its ratio to ``sigma`` and the prediction of each left-out view.

    Parameters
    ----------
    models : list of ViewModel
        The views of the fit.
    fit : Fit
        The full fit (:func:`calib.intrinsics.solver.refine_intrinsics`).
    names : tuple of str
        The estimated intrinsics.
    sigma : dict
        The reported σ of each (the result's :attr:`~calib.intrinsics.IntrinsicsResult.sigma`).
    V_inv : ndarray (K, 6, 6)
        The inverse pose blocks at the minimum.
    refine : callable
        ``refine(models, a0, poses0) -> Fit`` (:func:`calib.intrinsics.solver.refine_intrinsics`),
        for "refit".
    method : {"refit", "one-step"}

    Returns
    -------
    dict
        ``method``; ``sigma`` (the jackknife σ of each term) and ``ratio`` (over the reported);
        ``prediction_rms_px`` (the headline) and ``views`` (each left-out view's ``rms_px``);
        ``covariance`` (names, matrix); ``time_s``; ``warnings``. With fewer than MIN_VIEWS
        views only ``method``, ``skipped`` (why) and ``warnings``.
    """
    t0 = time.perf_counter()
    if len(models) < MIN_VIEWS:
        return {"method": method, "skipped": f"{len(models)} views: leaving one out needs at least {MIN_VIEWS}",
                "warnings": []}
    if method == "refit":
        left_out, iterations = _refits(models, fit, refine)
    else:
        left_out, iterations = one_step_intrinsics(models, fit.a, fit.poses, V_inv), None
    cov = jackknife_covariance(left_out)
    jack = np.sqrt(np.maximum(cov.diagonal(), 0.0))
    errors = [predict_view(m, left_out[k], fit.poses[k]) for k, m in enumerate(models)]
    e2 = [np.sum(e * e, axis=1) for e in errors]
    out = {"method": method, "sigma": dict(zip(names, jack.tolist())),
           "ratio": {n: float(j / sigma[n]) if sigma[n] > 0 else float("nan") for n, j in zip(names, jack)},
           "prediction_rms_px": float(np.sqrt(np.mean(np.concatenate(e2)))),
           "views": [{"rms_px": float(np.sqrt(np.mean(x)))} for x in e2],
           "covariance": {"names": list(names), "matrix": cov.tolist()}}
    if iterations is not None:
        out["iterations"] = iterations
    noise_free = np.sqrt(fit.sse / sum(len(m.obs) for m in models)) < _NOISE_FREE_PX
    out["warnings"] = [] if noise_free else _ratio_warnings(out["ratio"], out["sigma"], sigma)
    out["time_s"] = time.perf_counter() - t0
    return out


def _ratio_warnings(ratio: dict, jack: dict, sigma: dict) -> list:
    """One line when the jackknife and the reported σ of the projection terms differ by more
    than RATIO_WARNING."""
    off = [n for n in ratio if n in _WARN_TERMS and np.isfinite(ratio[n]) and ratio[n] > 0
           and not 1 / RATIO_WARNING <= ratio[n] <= RATIO_WARNING]
    if not off:
        return []
    worst = max(off, key=lambda n: abs(np.log(ratio[n])))
    which = "larger" if ratio[worst] > 1 else "smaller"
    return [f"the leave-one-view-out jackknife sigma of {', '.join(off)} is {ratio[worst]:.2g}x the reported sigma "
            f"({worst} {jack[worst]:.3g} against {sigma[worst]:.3g}): the reported sigma is "
            f"{'too small' if which == 'larger' else 'too large'} for these views; add views, or check the lens "
            f"model and the board"]
