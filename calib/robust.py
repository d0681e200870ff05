"""Robust extrinsics: MSAC with minimal sets, then a local optimisation on the inliers.

Minimal sets are 6 points for the non-coplanar 8-unknown system and 4 for the
coplanar one (DESIGN §3). Each hypothesis is the paper's linear solution of its
minimal set; it is scored by the truncated squared pixel error of every point
(MSAC: ``Σ min(e², t²)``). The number of draws adapts to the inlier fraction found so
far (``log(1 − confidence) / log(1 − w^m)``). The best hypothesis's inliers are
re-solved (linear, then refined if asked), and the inlier set is recomputed from that
pose until it stops changing (at most 5 rounds).
"""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .errors import CalibrationError, DegenerateConfigurationError, InputError

MAX_ITERATIONS = 5000


def ransac_extrinsics(p: np.ndarray, uv: np.ndarray, camera: Camera, *, threshold_px: float = 2.0,
                      confidence: float = 0.999, seed: int = 0, **options):
    """Robust :func:`calib.solve_extrinsics`.

    Parameters
    ----------
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    camera : Camera
    threshold_px : float
        Inlier threshold on the reprojection error, px.
    confidence : float
        Probability of drawing at least one all-inlier minimal set.
    seed : int
        Seed of the draws (the result is reproducible).
    **options
        method, fix_focal, fix_sx, pivot, estimate, pixel_sigma, pairs, as for
        solve_extrinsics; applied to the final solve on the inliers.

    Returns
    -------
    Result
        With ``inliers`` (N,) bool, ``residuals_px`` for all N points, ``rms_px`` and
        ``n_points`` over the inliers.
    """
    from .extrinsics import classify_points, reprojection_residuals, solve_extrinsics

    if not threshold_px > 0:
        raise InputError(f"Expected `threshold_px` > 0, got {threshold_px!r}")
    if not 0 < confidence < 1:
        raise InputError(f"Expected `confidence` in (0, 1), got {confidence!r}")
    n = len(p)
    m = 6 if classify_points(p) == "general" else 4
    if n < m + 1:
        raise DegenerateConfigurationError(f"robust estimation needs more than {m} points, got {n}")
    rng = np.random.default_rng(seed)
    t2 = threshold_px**2
    minimal = {k: v for k, v in options.items() if k in ("fix_focal", "fix_sx", "pivot")}
    best_cost, best = np.inf, None
    needed, it = MAX_ITERATIONS, 0
    while it < min(needed, MAX_ITERATIONS):
        it += 1
        sample = rng.choice(n, m, replace=False)
        try:
            hyp = solve_extrinsics(p[sample], uv[sample], camera, method="linear", **minimal)
            e2 = np.sum(reprojection_residuals(hyp.camera, hyp.world_from_camera, p, uv) ** 2, axis=1)
        except (CalibrationError, FloatingPointError, np.linalg.LinAlgError):
            continue
        e2 = np.where(np.isfinite(e2), e2, np.inf)
        cost = float(np.sum(np.minimum(e2, t2)))
        if cost < best_cost:
            best_cost, best = cost, e2 < t2
            w = best.mean()
            needed = it if w >= 1 else int(np.ceil(np.log(1 - confidence) / np.log(1 - w**m))) if w > 0 else needed
    if best is None or best.sum() < m:
        raise DegenerateConfigurationError(
            f"no minimal set of {m} points gave a pose with {m} or more inliers within {threshold_px} px "
            f"after {it} draws: too many outliers, or raise the threshold")
    inliers = best
    for _ in range(5):
        result = solve_extrinsics(p[inliers], uv[inliers], camera, **options)
        e = reprojection_residuals(result.camera, result.world_from_camera, p, uv)
        new = np.sum(e**2, axis=1) < t2
        if new.sum() < m or np.array_equal(new, inliers):
            break
        inliers = new
    result.residuals_px = e
    result.inliers = inliers
    result.n_points = int(inliers.sum())
    result.rms_px = float(np.sqrt(np.mean(np.sum(e[inliers] ** 2, axis=1))))
    result.warnings = list(result.warnings) + ([f"{n - inliers.sum()} of {n} points are outliers "
                                                f"(over {threshold_px} px)"] if inliers.sum() < n else [])
    return result
