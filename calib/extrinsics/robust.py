"""Robust extrinsics: MSAC with minimal sets, then a local optimisation on the inliers.

Minimal sets are 6 points for the non-coplanar 8-unknown system and 4 for the
coplanar one. Each hypothesis is the paper's linear solution of its
minimal set; it is scored by the truncated squared pixel error of every point
(MSAC: ``Σ min(e², t²)``). The sets are drawn, solved and scored in batches
(:mod:`.minimal`: FIRST_BATCH, then BATCH at a time), each polished by one Gauss–Newton step
on its own points (:func:`.minimal.polish_poses`). A new best hypothesis whose inliers do not
yet end the draws is locally optimised (LO-MSAC: re-solved linearly from its inliers while
that lowers the cost). The
number of draws adapts to the inlier fraction w of the best so far
(``log(1 − confidence) / log(1 − w^m)``). The best hypothesis's inliers are re-solved (by
the linear method, or by the refinement started from that hypothesis and then from its last
fit), and the inlier set is recomputed from that pose until it stops changing (at most 5
rounds). Where the refinement from the hypothesis fails, or leaves residuals whose robust
scale (below) puts the threshold above 1.5 times MSAC's, the inliers are solved afresh by
:func:`.pose.solve_prepared` (linear start and its checks: a pose that puts the points behind
the camera is refused there). A point behind the camera is never an inlier.

The threshold t is given (``threshold_px``) or, by default, derived from the data: MSAC
first runs at START_THRESHOLD_PX (raised fourfold, up to MAX_START_THRESHOLD_PX, while no
minimal set finds enough inliers); after each fit, the robust scale of the residuals of
all N points,

    σ = (1 + 5/(N − m)) · sqrt(median(e²) / (2 ln 2))

(Rousseeuw and Leroy's least-median scale, for 2-D residuals: e²/σ² of an inlier is χ²
with 2 degrees of freedom, whose median is 2 ln 2), gives ``t = THRESHOLD_SIGMAS · σ``.
When t grows beyond 1.5 times the threshold MSAC ran at (the residuals are larger than
assumed, as on real photographs with an imperfect camera model), MSAC runs again at the
new t (at most 3 times). The median makes this scale robust while fewer than half the
points are outliers; with more, give the threshold.
"""

from __future__ import annotations

import numpy as np

from ..camera.intrinsics import Camera
from ..camera.points import classify_points, plane_frame, reprojection_residuals
from ..errors import CalibrationError, DegenerateConfigurationError, InputError, PointsBehindCameraError
from ..lsq import single_threaded
from ..transforms import invert_transform, make_transform
from .geometry import check_cheirality
from .linear import COPLANAR_UNKNOWNS, GENERAL_UNKNOWNS, RotationSolution
from .minimal import Hypotheses, MinimalSolver, clearly_general, draw_minimal_sets
from .options import ViewOptions
from .pose import LinearPose, linear, prepare, refine_pose, solve_prepared

MAX_ITERATIONS = 5000
#: The derived threshold, in robust standard deviations σ of the residuals per coordinate:
#: a Gaussian inlier's error exceeds 5σ with probability exp(−12.5) = 3.7e-6 (on real photographs,
#: whose residuals have heavier tails, 4σ rejected 1–4% of good points).
THRESHOLD_SIGMAS = 5.0
#: The threshold of the first MSAC when it is derived, px.
START_THRESHOLD_PX = 2.0
#: When no minimal set has enough inliers at it, the start is raised fourfold, up to this, px.
MAX_START_THRESHOLD_PX = 32.0
#: Floor of the derived threshold, px (noise-free data have σ at the rounding level).
MIN_THRESHOLD_PX = 1e-6
#: Draws after which MSAC stops when every one has put its points behind the camera.
BEHIND_DRAWS = 100
#: Minimal sets solved together in MSAC's first batch, and in each later one. At 10% outliers
#: 6-point sets need 10 draws (log(0.001)/log(1 − 0.9⁶) = 9.1); 12 also ends the draws after one
#: batch when the best hypothesis misses an inlier or two. 10 and 16 measured slower.
FIRST_BATCH = 12
BATCH = 32
#: At most this many point errors (hypotheses × points) are scored at once (memory for large N).
MAX_SCORED = 1 << 21
#: Local optimisation: lines per point of its linear re-solves on the inliers, and most re-solves per new best.
LO_LINES_PER_POINT = 4
LO_ROUNDS = 4
#: Above this fraction of rejected points a result carries a warning.
WARN_REJECTED_FRACTION = 0.3


def ransac_extrinsics(p: np.ndarray, uv: np.ndarray, camera: Camera, options: ViewOptions | None = None, *,
                      threshold_px: float | None = None, confidence: float = 0.999, seed: int = 0, **keywords):
    """Robust :func:`calib.solve_extrinsics`.

    Parameters
    ----------
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    camera : Camera
    options : ViewOptions, optional
        Built and checked (:meth:`ViewOptions.build`), applied to the final solve on the
        inliers; its ``threshold_px`` is the inlier threshold. Without it, ``keywords``
        (method, fix_focal, fix_sx, pivot, estimate, pixel_sigma, pairs, as for
        solve_extrinsics) and ``threshold_px`` build it.
    threshold_px : float or None
        Inlier threshold on the reprojection error, px (without ``options``). None (default):
        derived from the data, THRESHOLD_SIGMAS robust standard deviations of the residuals
        (see the module docstring).
    confidence : float
        Probability of drawing at least one all-inlier minimal set.
    seed : int
        Seed of the draws (the result is reproducible).

    Returns
    -------
    ExtrinsicsResult
        With ``inliers`` (N,) bool, ``inlier_threshold_px``, ``residuals_px`` for all N
        points, ``rms_px`` and ``n_points`` over the inliers.

    Notes
    -----
    The same stages as the plain solve (:mod:`.pose`): the points are prepared once
    (:func:`.pose.prepare`); the minimal sets, the local optimisation and the inliers are solved
    by :func:`.pose.linear` and :func:`.pose.refine_pose` (or :func:`.pose.solve_prepared`),
    without checking the points again, and all of it runs with the BLAS libraries on one thread
    (:func:`calib.lsq.single_threaded`).
    """
    if options is None:
        options = ViewOptions.build(camera, robust=True, threshold_px=threshold_px, **keywords)
    if not 0 < confidence < 1:
        raise InputError(f"Expected `confidence` in (0, 1), got {confidence!r}")
    with single_threaded():
        p, uv = prepare(p, uv)
        return _ransac(p, uv, camera, options, confidence, seed)


def _ransac(p: np.ndarray, uv: np.ndarray, camera: Camera, options: ViewOptions, confidence: float, seed: int):
    """MSAC, then the fits on the inliers, at the derived threshold until it settles (module docstring)."""
    derived = options.threshold_px is None
    n = len(p)
    kind = "general" if n >= 5 and clearly_general(p[None])[0] else classify_points(p)
    m = 6 if kind == "general" else 4
    if n < m + 1:
        raise DegenerateConfigurationError(f"robust estimation needs more than {m} points, got {n}")
    rng = np.random.default_rng(seed)
    # the hypotheses hold S_x where the final solve does (the refinement holds it at the camera's value)
    minimal = options.replace(method="linear", estimate=(), pairs=None, fix_sx=options.linear_fix_sx)
    solver = MinimalSolver(p, uv, camera, kind, plane_frame(p) if kind == "coplanar" else None,
                           focal_mm=minimal.focal_mm, fix_sx=minimal.fix_sx, pivot=minimal.pivot)
    scale = (1.0 + 5.0 / (n - m)) / np.sqrt(2.0 * np.log(2.0))  # σ = scale · sqrt(median e²)
    threshold = START_THRESHOLD_PX if derived else float(options.threshold_px)
    rounds = 0
    while True:
        msac_threshold = threshold
        try:
            inliers, start = _msac(p, uv, camera, threshold, m, rng, confidence, minimal, derived, solver)
        except PointsBehindCameraError:
            raise
        except DegenerateConfigurationError:
            if not derived or threshold >= MAX_START_THRESHOLD_PX:
                raise
            threshold *= 4.0  # residuals far above the start: no minimal set fits 2 px
            continue
        rounds += 1
        result, inliers, e, threshold = _fit_inliers(p, uv, camera, options, inliers, start, m, scale,
                                                     threshold, msac_threshold)
        if not derived or threshold <= 1.5 * msac_threshold or rounds == 3:
            break
    return _report(result, p, inliers, e, threshold, derived)


def _fit_inliers(p, uv, camera: Camera, options: ViewOptions, inliers, start: LinearPose, m: int, scale: float,
                 threshold: float, msac_threshold: float):
    """The fits on MSAC's inliers: refined from its best hypothesis, then from the last fit (or
    solved afresh, :func:`.pose.solve_prepared`), the inliers recomputed from each fit's pose
    until they stop changing (at most 5 fits), the threshold re-derived from each fit's
    residuals when it is not given (module docstring).

    Returns
    -------
    result : ExtrinsicsResult
        The last fit.
    inliers : ndarray (N,) bool
    e : ndarray (N, 2)
        Its residuals on all points, px.
    threshold : float
    """
    derived = options.threshold_px is None
    from_start, fits = options.method == "refined", 0
    while fits < 5:
        if from_start:  # from the best hypothesis, then from the last fit
            try:
                result = refine_pose(start, p[inliers], uv[inliers], camera, options)
            except DegenerateConfigurationError:
                from_start = False  # the linear method's checks say why
                continue
        else:
            result = solve_prepared(p[inliers], uv[inliers], camera, options)
        e, e2 = _errors(result, p, uv)
        robust_threshold = max(THRESHOLD_SIGMAS * scale * float(np.sqrt(np.median(e2))), MIN_THRESHOLD_PX)
        if from_start and robust_threshold > 1.5 * msac_threshold:
            # the fit from the hypothesis explains the points far worse than MSAC's threshold assumed
            # (real residuals above it, or no pose that fits at all, e.g. z flipped): solve the
            # inliers afresh from the linear method, with its checks
            from_start = False
            continue
        if from_start:
            start = _start_of(result, start)
        fits += 1
        if derived:
            threshold = robust_threshold
        new = e2 < threshold**2
        if new.sum() < m or np.array_equal(new, inliers):
            break
        inliers = new
    return result, inliers, e, threshold


def _report(result, p: np.ndarray, inliers: np.ndarray, e: np.ndarray, threshold: float, derived: bool):
    """The robust ExtrinsicsResult: ``result`` with the residuals of all points, the inliers, the
    threshold, the cheirality over all points and the warnings on the rejected ones."""
    n = len(p)
    warnings = [w for w in result.warnings if "behind the camera" not in w]
    check_cheirality(result.camera_from_world, p, warnings)  # over all N points, outliers too
    result.residuals_px = e
    result.inliers = inliers
    result.inlier_threshold_px = float(threshold)
    result.n_points = int(inliers.sum())
    result.rms_px = float(np.sqrt(np.mean(np.sum(e[inliers] ** 2, axis=1))))
    rejected = n - int(inliers.sum())
    how = "derived from the data" if derived else "given"
    if rejected > WARN_REJECTED_FRACTION * n:
        warnings.append(f"{rejected} of {n} points ({100 * rejected / n:.0f}%) are rejected as outliers (over "
                        f"{threshold:.3g} px, {how}): more than {100 * WARN_REJECTED_FRACTION:.0f}%, so the result "
                        "rests on a subset; check the camera model (distortion, f) and the point pairing"
                        + ("" if derived else ", or let the threshold be derived from the data"))
    elif rejected:
        warnings.append(f"{rejected} of {n} points are outliers (over {threshold:.3g} px, {how})")
    result.warnings = warnings
    return result


def _errors(result, p: np.ndarray, uv: np.ndarray):
    """Residuals (N, 2) px of a result on all points, and their squared lengths (N,), inf
    for points behind the camera."""
    return _pose_errors(result.camera, result.world_from_camera, p, uv)


def _pose_errors(camera: Camera, world_from_camera: np.ndarray, p: np.ndarray, uv: np.ndarray):
    """:func:`_errors` of a camera and its pose."""
    e = reprojection_residuals(camera, world_from_camera, p, uv)
    e2 = np.sum(e**2, axis=1)
    return e, np.where(np.isfinite(e2) & _in_front(invert_transform(world_from_camera), p), e2, np.inf)


def _msac(p, uv, camera, threshold, m, rng, confidence, minimal, derived, solver: MinimalSolver):
    """The inliers (N,) bool of the best MSAC hypothesis at ``threshold`` px, and that
    hypothesis as a :class:`.pose.LinearPose` (the refinement's start).

    The minimal sets are drawn and solved in batches (:class:`.minimal.MinimalSolver`); each
    new best hypothesis is locally optimised (:func:`_local_optimisation`), and the number of
    draws needed follows its inlier fraction."""
    n = len(p)
    t2 = threshold**2
    best_cost, best, behind, start = np.inf, None, 0, None
    needed, it = MAX_ITERATIONS, 0
    while it < min(needed, MAX_ITERATIONS):
        k = min(BATCH if it else FIRST_BATCH, min(needed, MAX_ITERATIONS) - it, max(1, MAX_SCORED // n))
        if it < BEHIND_DRAWS:
            k = min(k, BEHIND_DRAWS - it)  # a batch ends at BEHIND_DRAWS, where the behind rule is checked
        idx = draw_minimal_sets(rng, n, m, k)
        hyp = solver.solve(idx)
        it += k
        behind += int(np.count_nonzero(hyp.behind))
        valid = np.flatnonzero(hyp.valid)
        e2 = solver.squared_errors(hyp, valid)
        single = [_single_hypothesis(p, uv, camera, idx[j], minimal) for j in np.flatnonzero(hyp.fallback)]
        behind += sum(1 for s in single if s is _BEHIND)
        single = [s for s in single if s is not None and s is not _BEHIND]
        if single:
            e2 = np.vstack([e2, *(s[0] for s in single)])
        if behind == it == BEHIND_DRAWS:
            break  # every draw so far puts its points behind the camera: the data are at fault
        if not len(e2):
            continue
        cost = np.minimum(e2, t2).sum(axis=1)
        j = int(np.argmin(cost))
        if cost[j] < best_cost:
            best_cost, best = float(cost[j]), e2[j] < t2
            start = _hypothesis_start(hyp, valid[j], solver.kind) if j < len(valid) else single[j - len(valid)][1]
            if _draws_needed(best.mean(), m, confidence, needed, it) > it:  # LO only where it can end MSAC sooner
                best_cost, best, start = _local_optimisation(
                    p, uv, camera, best, best_cost, start, t2, m, minimal,
                    lambda inl, needed=needed, it=it: _draws_needed(inl.mean(), m, confidence, needed, it) <= it)
            needed = _draws_needed(best.mean(), m, confidence, needed, it)
    if (best is None or best.sum() < m) and behind >= it / 2:
        raise PointsBehindCameraError(
            f"{behind} of {it} minimal sets of {m} points put all their points behind the camera, and no pose fits "
            f"{m} or more points: the world coordinates or the pairing of points and pixels are wrong (a sign or "
            "axis error, e.g. z flipped)")
    if best is None or best.sum() < m:
        raise DegenerateConfigurationError(
            f"no minimal set of {m} points gave a pose with {m} or more inliers within {threshold:.3g} px "
            f"after {it} draws: too many outliers" + (", or raise the threshold" if not derived else ""))
    return best, start


def _start(kind: str, R: np.ndarray, t: np.ndarray, focal_mm: float, sx: float, condition: float, pivot: str,
           n_lines: int) -> LinearPose:
    """A refinement's start: the rotation R (3, 3) of world_from_camera, the camera centre t (3,)
    mm, f and S_x, with the line system ("general" or "coplanar", its condition number, pivot
    name and number of lines) the result reports."""
    names = GENERAL_UNKNOWNS if kind == "general" else COPLANAR_UNKNOWNS
    sol = RotationSolution(R, float(focal_mm), 1.0, kind, len(names) - 1, float(condition), pivot, [R])
    return LinearPose(sol, R, t, float(sx), [], int(n_lines))


def _hypothesis_start(hyp: Hypotheses, k: int, kind: str) -> LinearPose:
    """Minimal solution k of ``hyp`` as a refinement's start: its pose, f and S_x, and its
    line system's condition number and pivot (the lines of all pairs of its points)."""
    names, m = (GENERAL_UNKNOWNS, 6) if kind == "general" else (COPLANAR_UNKNOWNS, 4)
    return _start(kind, hyp.R[k], hyp.t[k], hyp.focal_mm[k], hyp.sx[k], hyp.condition[k], names[int(hyp.pivot[k])],
                  m * (m - 1) // 2)


def _start_of(result, start: LinearPose) -> LinearPose:
    """The pose, f and S_x of a refined ``result`` as the next refinement's start, with the
    line system of ``start``."""
    W, sol = result.world_from_camera, start.solution
    return _start(sol.kind, W[:3, :3], W[:3, 3], result.focal_length, result.sx, sol.condition_number, sol.pivot,
                  start.n_lines)


def _draws_needed(w: float, m: int, confidence: float, needed: int, it: int) -> int:
    """The draws after which a minimal set of m inliers has been drawn with probability
    ``confidence``, for an inlier fraction w: ``log(1 − confidence) / log(1 − w^m)`` (``needed``
    when w = 0, ``it`` when w = 1)."""
    if w >= 1:
        return it
    if w <= 0:
        return needed
    return int(np.ceil(np.log(1 - confidence) / np.log(1 - w**m)))


_BEHIND = object()  # a single solve's pose put its points behind the camera


def _single_hypothesis(p, uv, camera, sample, minimal):
    """(squared errors (N,), :class:`.pose.LinearPose`) of the linear solve of one minimal set
    (for sets whose geometry the batched solver leaves to :func:`.pose.solve_prepared`), _BEHIND, or
    None when it fails."""
    try:
        hyp = solve_prepared(p[sample], uv[sample], camera, minimal)
        W = hyp.world_from_camera
        return _errors(hyp, p, uv)[1], _start(hyp.system, W[:3, :3], W[:3, 3], hyp.focal_length, hyp.sx,
                                              hyp.condition_number, hyp.pivot, hyp.n_lines)
    except PointsBehindCameraError:
        return _BEHIND
    except (CalibrationError, FloatingPointError, np.linalg.LinAlgError):
        return None


def _local_optimisation(p, uv, camera, inliers, cost, start, t2, m, minimal, enough):
    """LO-MSAC: re-solve (linear, LO_LINES_PER_POINT lines per point) from the inliers of a new
    best hypothesis while that lowers the MSAC cost and changes the inliers, at most LO_ROUNDS
    times, and until ``enough(inliers)`` says that the draws made so far suffice for them.

    Returns
    -------
    cost : float
        The MSAC cost of the best pose found.
    inliers : ndarray (N,) bool
        Its inliers at the threshold.
    start : LinearPose
        That pose (``start`` itself when no re-solve lowered the cost).
    """
    for _ in range(LO_ROUNDS):
        if inliers.sum() <= m:
            break
        try:
            fit = linear(p[inliers], uv[inliers], camera, minimal, pairs=LO_LINES_PER_POINT)
            solved = camera.replace(focal_mm=fit.solution.focal_mm, sx=fit.sx)
            e2 = _pose_errors(solved, make_transform(fit.R, fit.t), p, uv)[1]
        except (CalibrationError, FloatingPointError, np.linalg.LinAlgError):
            break
        c = float(np.sum(np.minimum(e2, t2)))
        if not c < cost:
            break
        new = e2 < t2
        cost, same, inliers, start = c, np.array_equal(new, inliers), new, fit
        if same or enough(inliers):
            break
    return cost, inliers, start


def _in_front(camera_from_world: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N,) bool: the points with camera-frame z > 0."""
    return p @ camera_from_world[2, :3] + camera_from_world[2, 3] > 0
