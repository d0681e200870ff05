"""Many-view camera calibration: the joint maximum-likelihood refinement of the intrinsics and
every view's pose on the pixels, and the front door :func:`calibrate_intrinsics`.

The minimiser is Levenberg-Marquardt (Marquardt's scaling: ``λ diag(JᵀJ)`` added) on the
residuals of all views, projected minus observed pixels. The normal equations have one 6 × 6
block per view pose, coupled only through the intrinsics; each step eliminates the pose blocks
by the Schur complement (as in bundle adjustment, Triggs et al., "Bundle adjustment - a modern
synthesis", 2000, section 6.1)::

    [U   W ] [δa]   [−g_a]      S = U − Σ_k W_k V_k⁻¹ W_kᵀ
    [Wᵀ  V ] [δb] = [−g_b]      S δa = −g_a + Σ_k W_k V_k⁻¹ g_k,  δb_k = V_k⁻¹ (−g_k − W_kᵀ δa)

with ``U = Σ A_kᵀ A_k``, ``W_k = A_kᵀ B_k``, ``V_k = B_kᵀ B_k`` (A_k, B_k the Jacobians of view
k by the intrinsics and by its pose), batched over the views with numpy (``einsum`` and a
batched 6 × 6 inverse): the cost of a step grows linearly with the number of views.

The covariance of the whole parameter vector (:mod:`calib.intrinsics.model`) is
``σ² (JᵀJ)⁻¹`` at the minimum, σ the fitted pixel sigma ``sqrt(SSE / (2N − P))``.

Outliers: the pooled robust sigma of the residual components is ``1.4826 · median |r|`` (the
MAD about zero); a view whose median residual length, or a point whose residual length,
exceeds REJECT_SIGMAS robust sigmas (and at least REJECT_FLOOR_PX; a point also REJECT_SIGMAS
of its own view's robust sigma) is reported in ``rejected``
(a few bad points do not reject their view); by default (``robust=True``) they are dropped and
the fit repeated from the current solution until none is left (``robust=False``: kept).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..camera.intrinsics import Camera
from ..camera.points import classify_points
from ..checks import check_image_size
from ..errors import DegenerateConfigurationError, InputError
from ..lsq import MAX_NORMAL_CONDITION, schur_levenberg_marquardt, schur_step, single_threaded
from .covariance import COVARIANCE_METHODS, DEFAULT_COVARIANCE, ViewBlockCovariance, clustered
from .crossval import CrossValidation, cross_validate_fits
from .foldover import fold_report
from .model import (
    OPENCV_TERMS,
    WARP_TERMS,
    ViewModel,
    board_extent,
    camera_from_values,
    parameter_names,
    start_values,
)
from .pictures import coverage_warning
from .result import IntrinsicsResult, ViewFit
from .start import default_camera, is_planar, start_intrinsics
from .validation import leave_one_view_out
from .views import as_views

__all__ = ["calibrate_intrinsics", "resolve_image_size", "refine_intrinsics", "linearise", "schur_step",
           "covariance_of", "covariance_blocks", "Fit", "refit_views", "cross_validate", "check_points", "RICHER_TERMS",
           "REJECT_SIGMAS", "REJECT_FLOOR_PX", "RELATIVE_COST_TOL", "MAX_ITERATIONS", "MAX_ROBUST_ROUNDS", "MAD_SCALE"]

#: A view or point this many robust sigmas beyond zero is an outlier.
REJECT_SIGMAS = 5.0
#: ... and at least this far, px (noise-free data have a robust sigma of ~1e-12 px).
REJECT_FLOOR_PX = 0.1
#: The median absolute deviation of a Gaussian times this is its sigma.
MAD_SCALE = 1.4826
MAX_ITERATIONS = 200
MAX_ROBUST_ROUNDS = 5
#: Converged when a near-Gauss-Newton step (damping below 1) lowers the sum of squares by less
#: than this fraction: what is left of the step is then ~1e-6 of every parameter's sigma.
RELATIVE_COST_TOL = 1e-12
_STEP_TOL = 1e-12
#: The flat fit that starts the board warp's stops at this relative gain: near enough its
#: minimum for the warp's basin and the outliers (the warp's fit then converges to RELATIVE_COST_TOL).
START_COST_TOL = 1e-6
_ZERO_RMS_PX = 1e-12
#: The opencv terms of the richer lens model that decides which rejected points the lens-model
#: check takes back (:func:`check_points`): every radial, rational and thin-prism term.
RICHER_TERMS = OPENCV_TERMS[:16]


class Fit:
    """The state of the refinement at its minimum (see :func:`refine_intrinsics`).

    Attributes
    ----------
    a : ndarray (P_i,)
        The estimated intrinsics, in ``names`` order.
    poses : ndarray (K, 6)
        rvec, tvec of each camera_from_view.
    residuals : list of ndarray (2 N_k,)
        Projected minus observed px, u and v of each point in turn.
    blocks : tuple (U, W, V, g_a, g_b)
        The normal-equation blocks at the minimum.
    iterations : int
        Linearisations.
    """

    def __init__(self, a, poses, residuals, blocks, iterations):
        self.a, self.poses, self.residuals, self.blocks, self.iterations = a, poses, residuals, blocks, iterations

    @property
    def sse(self) -> float:
        return float(sum(r @ r for r in self.residuals))


def linearise(models, a, poses):
    """Residuals and the normal blocks of every view."""
    P = len(a)
    residuals, grams = [], []
    for m, pose in zip(models, poses):
        r, B, A = m.evaluate(a, pose)
        M = np.empty((len(r), P + 7))
        M[:, :P], M[:, P:P + 6], M[:, P + 6] = A, B, r
        grams.append(M.T @ M)
        residuals.append(r)
    G = np.array(grams)  # (K, P + 7, P + 7)
    U = G[:, :P, :P].sum(axis=0)
    W = G[:, :P, P:P + 6]
    V = G[:, P:P + 6, P:P + 6]
    ga = G[:, :P, P + 6].sum(axis=0)
    gb = G[:, P:P + 6, P + 6]
    sse = float(G[:, P + 6, P + 6].sum())
    return residuals, (U, W, V, ga, gb), sse


def refine_intrinsics(models: list, a0: np.ndarray, poses0: np.ndarray, *,
                      max_iterations: int = MAX_ITERATIONS, cost_tol: float = RELATIVE_COST_TOL) -> Fit:
    """Levenberg-Marquardt over the intrinsics and every pose (module docstring).

    Parameters
    ----------
    models : list of ViewModel
    a0 : ndarray (P_i,)
        Start intrinsics.
    poses0 : ndarray (K, 6)
        Start poses (rvec, tvec of camera_from_view).
    max_iterations : int
    cost_tol : float
        Converged when a near-Gauss-Newton step lowers the sum of squares by less than this
        fraction (default RELATIVE_COST_TOL).

    Returns
    -------
    Fit
    """
    a, poses = np.array(a0, dtype=float), np.array(poses0, dtype=float)
    floor = _ZERO_RMS_PX**2 * sum(len(m.obs) for m in models)  # noise-free data: at the minimum
    scale = np.concatenate([np.abs(a), np.abs(poses).ravel()]) + 1e-12
    a, poses, (residuals, blocks, _), iterations = schur_levenberg_marquardt(
        lambda a, b: linearise(models, a, b), a, poses, scale=scale, cost_tol=cost_tol, step_tol=_STEP_TOL,
        max_iterations=max_iterations, floor=floor)
    return Fit(a, poses, residuals, blocks, iterations)


def covariance_of(blocks, names: tuple, sigma: float):
    """σ² (JᵀJ)⁻¹ of the whole x, dense (P + 6K)², and the condition number of the
    column-equilibrated Schur complement S (:func:`covariance_blocks`, whose raises it shares)."""
    cov, cond = covariance_blocks(blocks, names, sigma)
    return cov.dense(), cond


def covariance_blocks(blocks, names: tuple, sigma: float) -> tuple[ViewBlockCovariance, float]:
    """σ² (JᵀJ)⁻¹ of the whole x by the block inverse (the poses eliminated), kept in its blocks,
    and the condition number of the column-equilibrated Schur complement S; raises when it is
    near-singular.

    ``Σ_aa = S⁻¹``, ``Σ_ab_k = −S⁻¹ Y_k``, ``Σ_bb_kl = δ_kl V_k⁻¹ + Y_kᵀ S⁻¹ Y_l``, ``Y_k = W_k V_k⁻¹``
    (:class:`calib.intrinsics.covariance.ViewBlockCovariance`: O(K) in the views).
    """
    U, W, V, _, _ = blocks
    Vinv = np.linalg.inv(V)
    Y = np.einsum("kpi,kij->kpj", W, Vinv)
    S = U - np.einsum("kpi,kqi->pq", Y, W)
    d = 1.0 / np.sqrt(np.maximum(S.diagonal(), 1e-300))
    w, Q = np.linalg.eigh(S * d[:, None] * d)
    cond = float(w[-1] / w[0]) if w[0] > 0 else float("inf")
    if not np.isfinite(cond) or cond > MAX_NORMAL_CONDITION:
        weak = Q[:, 0]
        which = [names[i] for i in np.argsort(-np.abs(weak))[:2] if abs(weak[i]) > 0.1]
        raise DegenerateConfigurationError(
            f"the calibration's normal matrix is near-singular (condition number {cond:.3g}): the views do not "
            f"determine {' and '.join(which)}; estimate fewer terms, or add views at other tilts and distances",
            condition_number=cond)
    Saa = (Q / w) @ Q.T
    Saa *= d[:, None] * d
    return ViewBlockCovariance(Saa, Y, Vinv, sigma**2), cond


def _outliers(views, fit, point_index):
    """The views and points beyond REJECT_SIGMAS robust sigmas (module docstring): a point must
    be beyond them of the pooled sigma and of its own view's (a view blurred or seen at a steep
    angle has a wider scatter; its points within it are no gross errors)."""
    r = np.concatenate(fit.residuals)
    sigma = MAD_SCALE * float(np.median(np.abs(r))) if len(r) else 0.0
    thr = max(REJECT_SIGMAS * sigma, REJECT_FLOOR_PX)
    bad_views, bad_points = [], []
    for k, res in enumerate(fit.residuals):
        e = np.hypot(res[0::2], res[1::2])
        median = float(np.median(e))
        if median > thr:
            bad_views.append({"view": views[k].name, "median_px": median, "rms_px": float(np.sqrt(np.mean(e * e)))})
            continue
        own = max(thr, REJECT_SIGMAS * MAD_SCALE * float(np.median(np.abs(res))))
        for i in np.flatnonzero(e > own):
            bad_points.append({"view": views[k].name, "point": int(point_index[k][i]), "residual_px": float(e[i])})
    return {"sigma_px": sigma, "threshold_px": thr}, bad_views, bad_points


def calibrate_intrinsics(views, camera: Camera | None = None, *, model: str = "opencv", estimate=None,
                         robust: bool = True, image_size=None, warp: bool | None = None,
                         covariance: str = DEFAULT_COVARIANCE, validation: bool = True) -> IntrinsicsResult:
    """Camera intrinsics and every view's pose from many views of known points.

    Parameters
    ----------
    views : list of (p_view_mm (N, 3), uv_px (N, 2)) or of :class:`~calib.targets.DetectedView`
        The points of each view in its own frame (mm; planar, or 3-D, or z-stage shots
        combined) and their observed pixels (distorted).
    camera : Camera or None
        The start camera: its pixel pitch (and N_cx, N_fx for tsai), and the values of the
        terms that are not estimated. None (opencv only): the centre at the image's centre
        ((W − 1)/2, (H − 1)/2, as OpenCV's), fx and fy from Zhang's closed form with that
        centre, no distortion, the pixel pitch unknown
        (:func:`calib.intrinsics.start.default_camera`).
    model : {"opencv", "tsai"}
        "opencv": fx, fy, cx, cy and OpenCV's dist_coeffs (k1, k2, p1, p2, k3, k4-k6, s1-s4,
        tau_x, tau_y);
        "tsai": f, S_x, C_x, C_y and κ1 (calib.camera.Camera).
    estimate : iterable of str, str or None
        The terms to estimate (:func:`calib.intrinsics.model.parameter_names`). Default: the
        projection terms and, for opencv, k1, k2, p1, p2; for tsai, κ1 (f, sx, cx, cy, kappa1).
    robust : bool
        True (default): drop the views and points in ``rejected`` and fit again (module
        docstring); False: keep them (they are still reported).
    image_size : (int, int) or None
        (width, height), px (:func:`resolve_image_size`); default the views' own, else
        ``(2 C_x, 2 C_y)`` of the camera, with a warning.
    warp : bool or None
        Estimate the board warp (warp_x, warp_y, mm: :mod:`calib.intrinsics.model`) with the
        rest. None (default): when every view is of a planar board on z = 0 (spread in x and
        y), fitted flat (with a warning) where the views do not determine the warp; True: the
        views must be so; False: the board is taken as flat (OpenCV's model, as
        cv2.calibrateCamera).
    covariance : {"cr3", "cr2", "iid", "vc"}
        How the covariance of the intrinsics is estimated (:mod:`calib.intrinsics.covariance`):
        "cr3" (default), the linearised delete-one-view jackknife, which holds when errors are
        shared within views and when a few views pull hard on the fit; "cr2", the view-clustered
        sandwich with the CR2 correction; "iid", ``σ² (JᵀJ)⁻¹`` of independent pixel errors (the
        result keeps it too); "vc", a variance-component model of view jitter.
    validation : bool
        Refit with each view left out: the jackknife σ beside the reported σ, and the
        prediction of a left-out view (:mod:`calib.intrinsics.validation`; ``result.validation``);
        and run the check of the lens model (:func:`cross_validate`: two halves of the views,
        split in order and by radius, fitted alone and compared; ``cross_validation`` of the
        result, and a warning when their lens terms differ by more than twice their σ). False: neither
        (``validation`` and ``cross_validation`` are None).

    Returns
    -------
    IntrinsicsResult

    Raises
    ------
    InputError
        Bad views, an unknown term or one the model lacks, a camera that is not a Camera; no
        camera for tsai; an image size that is bad, disagrees with the views', or is unknown;
        the warp with views off z = 0.
    DegenerateConfigurationError
        Too few views or points, frontal or parallel views, Tsai's S_x without a non-coplanar
        view, or a near-singular system (with its condition number).
    """
    with single_threaded():  # small dense algebra: BLAS threads only wait for a core (calib.lsq)
        result = _calibrate(views, camera, model, estimate, robust, image_size, warp, covariance, validation)
        if validation:
            result.cross_validation = cross_validate(result)
            check = result.cross_validation.warning(warp_estimated=result.board_warp is not None)
            result.warnings += [check] if check else []
        return result


def refit_views(result: IntrinsicsResult, indices, points=None) -> tuple:
    """The calibration of some of a result's views alone, from the result's solution.

    Parameters
    ----------
    result : IntrinsicsResult
    indices : list of int
        Into ``result.views``.
    points : list of (p_view_mm (N, 3), uv_px (N, 2)) or None
        The points of each of those views to fit (:func:`check_points`); default their points
        as fitted.

    Returns
    -------
    camera : Camera
        The solved camera of those views.
    covariance : ndarray (P, P)
        ``σ² S⁻¹`` of its intrinsics (``result.names``), σ the fitted pixel sigma of those views.

    Raises
    ------
    DegenerateConfigurationError
        Too few residuals, or a near-singular system.
    """
    views = [result.views[k] for k in indices]
    points = [(v.p_view_mm, v.uv_px) for v in views] if points is None else points
    names = result.names
    _check_counts([len(p) for p, _ in points], names)
    models = [ViewModel(result.model, names, result.values, result.camera, p, uv, result.board_extent)
              for p, uv in points]
    a = np.array([result.values[n] for n in names])
    fit = refine_intrinsics(models, a, np.array([np.concatenate([v.rvec, v.tvec]) for v in views]))
    dof = sum(len(r) for r in fit.residuals) - len(names) - 6 * len(views)
    cov = covariance_blocks(fit.blocks, names, float(np.sqrt(fit.sse / dof)))[0]
    values = dict(result.values)
    values.update(zip(names, fit.a.tolist()))
    return camera_from_values(result.model, values, result.camera), cov.intrinsics


def check_points(result: IntrinsicsResult) -> tuple[list, int]:
    """The points of each of ``result.views`` that the lens-model check fits, and how many of
    them the fit had rejected.

    The outlier rejection judges points against the fitted lens model: a lens the model cannot
    follow leaves its largest misfit at the image's corners, and the rejection drops just the
    points that show it. The check tests the model, so it must not lose them; but a gross
    detection error must not pass for a model error either. The data tell the two apart: a
    rejected point (of a view kept) that a richer lens model (the estimated terms and every one
    of :data:`RICHER_TERMS`, the board warp as estimated), fitted to every point of the kept
    views from the result's solution, brings within the outlier threshold (``rejected
    ["threshold_px"]``) is a point the lens misses, and the check takes it back; a point no
    smooth lens fits stays out. Only for opencv (tsai: the fitted points).
    """
    fitted = [(v.p_view_mm, v.uv_px) for v in result.views]
    given = [(result.detected or {}).get(v.name) for v in result.views]
    extra = [np.zeros(0, int) if g is None else np.setdiff1d(np.arange(len(g[0])), v.point_index)
             for v, g in zip(result.views, given)]
    if result.model != "opencv" or not any(len(e) for e in extra):
        return fitted, 0
    warp = WARP_TERMS if result.names[-2:] == WARP_TERMS else ()
    names = tuple(n for n in OPENCV_TERMS if n in result.names or n in RICHER_TERMS) + warp
    every = [f if g is None else g for f, g in zip(fitted, given)]
    models = [ViewModel("opencv", names, result.values, result.camera, p, uv, result.board_extent) for p, uv in every]
    poses = np.array([np.concatenate([v.rvec, v.tvec]) for v in result.views])
    fit = refine_intrinsics(models, np.array([result.values[n] for n in names]), poses)
    out, restored = [], 0
    for v, (p, uv), r, e in zip(result.views, every, fit.residuals, extra):
        back = e[np.hypot(r[0::2], r[1::2])[e] <= result.rejected["threshold_px"]]
        use = np.union1d(v.point_index, back)
        restored += len(back)
        out.append((p[use], uv[use]))
    return out, restored


def cross_validate(result: IntrinsicsResult, folds: int = 2, fit_rotation: bool = True,
                   step_px: float | None = None) -> CrossValidation:
    """The check of the lens model (:func:`calib.intrinsics.crossval.cross_validate_fits`): the
    views in ``folds`` groups, each fitted alone (:func:`refit_views`) on its points of
    :func:`check_points` (the rejected points a richer lens explains taken back), compared over
    the image."""
    with single_threaded():
        start = time.perf_counter()
        points, restored = check_points(result)
        seconds = time.perf_counter() - start
        out = cross_validate_fits(result, lambda idx: refit_views(result, idx, [points[k] for k in idx]),
                                  folds=folds, fit_rotation=fit_rotation, step_px=step_px)
        out.restored_points, out.seconds = restored, out.seconds + seconds
        return out


def _calibrate(views, camera, model, estimate, robust, image_size, warp, covariance=DEFAULT_COVARIANCE,
               validation=True) -> IntrinsicsResult:
    if camera is not None and not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera (see calib.load_camera), got {type(camera).__name__}")
    if camera is None and model == "tsai":
        raise InputError("the tsai model needs a start camera (its pixel pitch, N_cx and N_fx)")
    if covariance not in COVARIANCE_METHODS:
        raise InputError(f"`covariance` must be {' or '.join(COVARIANCE_METHODS)}, got {covariance!r}")
    views = as_views(views)
    detected = {v.name: (v.p_view_mm, v.uv_px) for v in views}
    base = parameter_names(model, estimate)
    _check_views(views)
    _check_counts([len(v.p_view_mm) for v in views], base)
    image_size, warnings = resolve_image_size(views, camera, image_size)
    if camera is None:
        camera = default_camera([(v.p_view_mm, v.uv_px) for v in views], image_size)
    fixed = start_values(model, camera)
    values, poses = start_intrinsics(model, base, fixed, [(v.p_view_mm, v.uv_px) for v in views], camera)
    auto = warp is None
    extent = _auto_extent(views) if auto else board_extent([v.p_view_mm for v in views]) if warp else None
    point_index = [np.arange(len(v.p_view_mm)) for v in views]
    setup = (model, fixed, camera, None)
    fit, kept, rejected = _fit_dropping_outliers(views, point_index, base, setup, np.array([values[n] for n in base]),
                                                 poses, robust, RELATIVE_COST_TOL if extent is None else START_COST_TOL)
    views, point_index = [views[k] for k in kept], [point_index[k] for k in kept]
    result, final = None, fit
    if extent is not None:  # from the flat minimum, the outliers dropped: the warp's basin (module docstring)
        names = base + WARP_TERMS
        try:
            _check_counts([len(i) for i in point_index], names, robust=bool(rejected["points"] or rejected["views"]))
            fit_w, kept, rejected_w = _fit_dropping_outliers(views, point_index, names, setup[:3] + (extent,),
                                                             np.concatenate([fit.a, [0.0, 0.0]]), fit.poses, robust)
            if robust:
                rejected_w["views"][:0], rejected_w["points"][:0] = rejected["views"], rejected["points"]
            result = _result(model, names, fixed, camera, [views[k] for k in kept], [point_index[k] for k in kept],
                             fit_w, rejected_w, tuple(image_size), extent)
            final = fit_w
        except DegenerateConfigurationError as exc:
            if not auto:
                raise
            warnings.append(f"the board warp is not determined by these views ({exc}): the board is taken as flat")
    if result is None:
        result = _result(model, base, fixed, camera, views, point_index, fit, rejected, tuple(image_size), None)
    coverage = coverage_warning(result.image_size, np.vstack([v.uv_px for v in result.views]))
    result.warnings[:0] = warnings
    result.warnings += [coverage] if coverage else []
    result.detected = detected
    models = [ViewModel(model, result.names, fixed, camera, v.p_view_mm, v.uv_px, result.board_extent)
              for v in result.views]
    _uncertainty(result, models, final, covariance, validation)
    return result


def _auto_extent(views):
    """The board's extent (:func:`calib.intrinsics.model.board_extent`) when every view is of a
    planar board on z = 0 spread in x and y, else None (the warp is then not estimated)."""
    try:
        return board_extent([v.p_view_mm for v in views])
    except InputError:
        return None


def _fit_dropping_outliers(views, point_index, names, setup, a, poses, robust, cost_tol=RELATIVE_COST_TOL):
    """The fit, the indices of the views kept and ``rejected``: with ``robust`` the outliers are
    dropped and the fit repeated from its solution until none is left (MAX_ROBUST_ROUNDS at
    most); ``point_index`` (each view's points used) is updated in place."""
    model, fixed, camera, extent = setup
    rejected = {"views": [], "points": [], "dropped": bool(robust)}
    kept = list(range(len(views)))
    for _ in range(MAX_ROBUST_ROUNDS + 1):
        current = [views[k] for k in kept]
        models = [ViewModel(model, names, fixed, camera, v.p_view_mm[point_index[k]], v.uv_px[point_index[k]],
                            extent) for k, v in zip(kept, current)]
        fit = refine_intrinsics(models, a, poses, cost_tol=cost_tol)
        stats, bad_views, bad_points = _outliers(current, fit, [point_index[k] for k in kept])
        rejected.update(stats)
        if not robust or not (bad_views or bad_points):
            if not robust:
                rejected["views"], rejected["points"] = bad_views, bad_points
            break
        rejected["views"] += bad_views
        rejected["points"] += bad_points
        drop = {v["view"] for v in bad_views}
        by_view = {}
        for p in bad_points:
            by_view.setdefault(p["view"], set()).add(p["point"])
        keep_rows = [j for j, k in enumerate(kept) if views[k].name not in drop]
        for k in kept:
            if views[k].name in by_view:
                point_index[k] = np.array([i for i in point_index[k] if i not in by_view[views[k].name]])
        a, poses = fit.a, fit.poses[keep_rows]
        kept = [kept[j] for j in keep_rows]
        _check_counts([len(point_index[k]) for k in kept], names, robust=True)
    return fit, kept, rejected


def _uncertainty(result: IntrinsicsResult, models, fit, covariance: str, validation: bool) -> None:
    """The result's covariance by ``covariance``, its fold-over radius and its leave-one-view-out
    validation, with their warnings."""
    result.covariance_blocks = clustered(result.covariance_blocks, models, fit.a, fit.poses, covariance)
    result.fold, warnings = fold_report(result.camera, result.image_size)
    result.warnings += warnings
    if validation:
        result.validation = leave_one_view_out(models, fit, result.names, result.sigma, result.covariance_blocks.V_inv,
                                               refine=refine_intrinsics)
        result.warnings += result.validation["warnings"]


def _check_views(views) -> None:
    """Collinear views, and views with too few points for their kind."""
    for v in views:
        if classify_points(v.p_view_mm) == "collinear":
            raise DegenerateConfigurationError(f"{v.name}: its {len(v.p_view_mm)} points are collinear")
        need = 4 if is_planar(v.p_view_mm) else 6
        if len(v.p_view_mm) < need:
            raise DegenerateConfigurationError(f"{v.name}: {len(v.p_view_mm)} points; a view needs at least {need} "
                                               f"({'planar' if need == 4 else 'non-coplanar'})")


def resolve_image_size(views, camera: Camera | None, image_size=None) -> tuple[tuple, list]:
    """The image size of a calibration, and the warnings it gives.

    Parameters
    ----------
    views : list of :class:`~calib.targets.DetectedView` (or pairs, :func:`calibrate_intrinsics`)
    camera : Camera or None
    image_size : (int, int) or None
        (width, height), px, as given.

    Returns
    -------
    image_size : (int, int)
        ``image_size`` when given (it must equal the views' own), else the views' own, else
        ``(2 C_x, 2 C_y)`` of the camera (with a warning: the corner coverage is judged on it).
    warnings : list of str

    Raises
    ------
    InputError
        ``image_size`` not two integers > 0, or not the size of the views' images; views of
        images of different sizes; no size and no camera.
    """
    own = sorted({tuple(int(s) for s in v.image_size) for v in as_views(views) if v.image_size})
    if len(own) > 1:
        raise InputError(f"the views come from images of {len(own)} sizes: "
                         f"{', '.join(f'{w}x{h}' for w, h in own)}")
    if image_size is not None:
        size = check_image_size(image_size)
        if own and size != own[0]:
            raise InputError(f"the image size {size[0]}x{size[1]} is not that of the images ({own[0][0]}x{own[0][1]})")
        return size, []
    if own:
        return own[0], []
    if camera is None:
        raise InputError("the image size is unknown: give image_size (width, height), or views of images")
    size = (int(round(2 * camera.cx)), int(round(2 * camera.cy)))
    return size, [f"the image size {size[0]}x{size[1]} is guessed as twice the start camera's centre: the corner "
                  "coverage is judged on it; give the image size"]


def _check_counts(counts: list, names, robust: bool = False) -> None:
    """Enough residuals for the parameters (intrinsics + 6 per view); ``counts``: points per view."""
    n, views = sum(counts), counts
    P = len(names) + 6 * len(views)
    after = " after the outliers were dropped" if robust else ""
    if not views:
        raise DegenerateConfigurationError(f"no view is left{after}")
    if 2 * n <= P:
        per_view = n / len(views)
        need = "" if per_view <= 3 else \
            f" (at least {math.floor(len(names) / (2 * per_view - 6)) + 1} views of {per_view:.3g} points are needed)"
        raise DegenerateConfigurationError(
            f"too few views{after}: {len(views)} view{'s' if len(views) > 1 else ''} of {n} points give {2 * n} "
            f"residuals for {P} parameters ({len(names)} intrinsics + 6 per view); add views{need}", rank=2 * n)


def _result(model, names, fixed, camera, views, point_index, fit, rejected, image_size, extent) -> IntrinsicsResult:
    values = dict(fixed)
    values.update(zip(names, fit.a.tolist()))
    solved = camera_from_values(model, values, camera)
    m = sum(len(r) for r in fit.residuals)
    dof = m - len(names) - 6 * len(views)
    sigma = float(np.sqrt(fit.sse / dof))
    cov, cond = covariance_blocks(fit.blocks, names, sigma)
    fits = []
    for v, idx, pose, r in zip(views, point_index, fit.poses, fit.residuals):
        fits.append(ViewFit(v.name, list(v.images), pose[:3].copy(), pose[3:].copy(), v.p_view_mm[idx],
                            v.uv_px[idx], r.reshape(-1, 2), idx))
    x = np.concatenate([fit.a, fit.poses.ravel()])
    return IntrinsicsResult(model=model, names=tuple(names), camera=solved, values=values, x=x, covariance_blocks=cov,
                            sigma_px=sigma, views=fits, rejected=rejected, condition_number=cond,
                            iterations=fit.iterations, image_size=image_size, warnings=held_terms(model, names, fixed),
                            board_extent=extent)


def held_terms(model: str, names, fixed: dict) -> list:
    """A warning for each distortion term that is not estimated but held at a non-zero value of
    the start camera (a previous calibration's k3, say): the other terms are fitted around it."""
    terms = ("kappa1",) if model == "tsai" else OPENCV_TERMS[4:]
    return [f"{t} is not estimated: held at the start camera's value {fixed[t]:.6g} (estimate it, or start from "
            f"a camera file without it)" for t in terms if t not in names and fixed.get(t, 0.0) != 0.0]
