"""One view's pose, focal length and S_x from points: paper 2's pipeline.

1. Pixels → undistorted image-plane mm (eq 2 inverted, distortion removed).
2. A line through every pair of points (eqs 3–8).
3. R, f and S_x from the 8-unknown system (eq 9), or from the coplanar reduced
   system when the points lie in one plane (Tsai's coplanar method), chosen automatically.
4. The translation by point least squares (eqs 11–16).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ..camera.model import Camera
from ..checks import check_correspondences
from ..errors import DegenerateConfigurationError, InputError, PointsBehindCameraError
from ..transforms import apply_transform, invert_transform, make_transform
from .linear import RotationSolution, rotation_from_lines
from .lines import LineCorrespondences, choose_pairs, lines_from_points
from .refine import WARN_NORMAL_CONDITION, check_estimate, refine, uncertainty
from .result import Result
from .translation import translation_from_lines, translation_from_points

METHODS = ("linear", "refined")
#: Lines per point of the linear step that starts method="refined" (``pairs`` default):
#: Levenberg–Marquardt reaches the same minimum from it as from all pairs, in as many
#: steps (measured on the speed scene: 2.12 against 2.07 evaluations with 12 per point).
START_LINES_PER_POINT = 4
#: Condition number of the (column-equilibrated) linear system above which a result carries
#: a warning. Measured: real photographs 1.2–13.6, Tsai's data 2.0–3.0, 200 random synthetic
#: scenes of 6–80 points at most 24.9; a box 1% as deep as it is wide gives 12–76 and rotation
#: errors of 4–32° at 0.3 px, 0.1% deep 93–246 and 42–177° (the solver rejects above
#: MAX_CONDITION, 1e10, only where the rank is lost).
WARN_CONDITION = 30.0
#: An estimated f, S_x or image centre whose standard deviation exceeds this fraction of its
#: value is warned about (method "refined"): the data do not determine it.
WARN_RELATIVE_SIGMA = 0.05
#: A coplanar view with f free closer than this to parallel with the image plane is warned about.
WARN_TILT_DEG = 5.0
#: Relative thickness (smallest over largest singular value of the centred points)
#: below which a point set is treated as planar.
PLANAR_TOL = 1e-9


def classify_points(p_world: np.ndarray) -> str:
    """"collinear", "coplanar" or "general" from the spread of the points.

    Parameters
    ----------
    p_world : ndarray, shape (N, 3), mm
    """
    if len(p_world) < 3:
        return "collinear"
    s = np.linalg.svd(p_world - p_world.mean(axis=0), compute_uv=False)
    if s[1] <= PLANAR_TOL * s[0]:
        return "collinear"
    return "coplanar" if s[2] <= PLANAR_TOL * s[0] else "general"


def plane_frame(p_world: np.ndarray) -> np.ndarray:
    """world_from_plane (4, 4) for coplanar points: the points have z = 0 in it.

    The frame depends on the plane alone, not on which of its points are given (so that
    the recursive solver, which fixes it from its first points, and a batch solve of more
    points use the same unknowns): z is the plane's normal, signed so that its largest
    component is positive; x is the world x axis projected onto the plane (world y when x
    is nearly normal to it); the origin is the plane's point nearest the world origin.
    For a mask at constant world z this is the world frame shifted in z, so that the
    rotation unknowns (and the paper's pivot r22) stay those of the world frame.
    """
    c = p_world.mean(axis=0)
    normal = np.linalg.svd(p_world - c)[2][2]
    normal = normal if normal[np.argmax(np.abs(normal))] > 0 else -normal
    axis = np.eye(3)[0] if abs(normal[0]) < 0.9 else np.eye(3)[1]
    x = axis - (axis @ normal) * normal
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(normal, x), normal]), (c @ normal) * normal)


def solve_extrinsics(world_mm, pixels, camera: Camera, *, method: str = "linear", fix_focal: bool | None = None,
                     fix_sx: bool = False, pivot: int | str = "auto", estimate=(),
                     pixel_sigma: float | None = None, pairs: str | None = None, robust: bool = False,
                     ransac_threshold_px: float | None = None) -> Result:
    """world_from_camera, f and S_x of one view from point correspondences.

    Parameters
    ----------
    world_mm : array_like, shape (N, 3)
        Points in the world frame, mm.
    pixels : array_like, shape (N, 2)
        Their observed frame-buffer coordinates (x_f, y_f), px, with distortion.
    camera : Camera
        Intrinsics; its S_x is a starting value unless fixed, its f is kept or a starting
        value as ``fix_focal`` says.
    method : {"linear", "refined"}
        "linear" is paper 2's method (line system, then translation); "refined" adds
        maximum-likelihood Levenberg–Marquardt on pixel error over the pose and f
        (:mod:`calib.refine`), with the uncertainty.
    estimate : iterable of str
        "f": estimate f even for a calibrated (``opencv``) camera. With "refined": also
        estimate any of "sx", "center", "kappa1", "k1", "k2".
    pixel_sigma : float, optional
        With "refined": the known pixel noise σ for the covariance.
    pairs : {"all", "sparse"} or int, optional
        Which point pairs make the lines: "all" N(N−1)/2 as in the paper (O(N²)),
        "sparse", about 12 per point with short and long baselines (O(N);
        :func:`calib.lines.sparse_pair_indices`), or an int k, about k per point.
        Default: "all" for the linear method (the paper's); START_LINES_PER_POINT (4)
        for "refined", whose linear step only starts the refinement.
    robust : bool
        MSAC with minimal sets (6 points, or 4 coplanar), then the chosen method on the
        inliers (:mod:`calib.robust`); the Result has ``inliers``.
    ransac_threshold_px : float or None
        Inlier threshold on the reprojection error, px; None (default): derived from the
        data (:mod:`calib.robust`).
    fix_focal : bool or None
        Keep f from the camera file (True; ``camera.focal_mm`` must be set) or estimate it
        (False). None (default) follows the camera (:attr:`Camera.focal_is_calibrated`):
        an ``opencv`` camera matrix is a calibration, so f is kept (solvePnP's answer); a
        ``tsai`` camera's ``focal_mm`` is a nominal start, so f is estimated, as in paper 2.
        ``"f"`` in ``estimate`` means False.
    fix_sx : bool
        Keep S_x from the camera file. A coplanar target always keeps it: the linear
        coplanar system cannot measure S_x (as in Tsai's coplanar method).
    pivot : "auto", "r22" or int
        Normalisation of the line system (see :mod:`calib.solvers`); "r22" is eq 9.

    Returns
    -------
    Result

    Raises
    ------
    InputError
        Bad shapes, NaN, duplicate points, unknown method, fix_focal without f, fix_focal
        with "f" in estimate.
    DegenerateConfigurationError
        Too few points, collinear points, rank loss or near-singularity, or a
        planar mask parallel to the image plane with f unknown;
        :class:`~calib.errors.PointsBehindCameraError` when the solved pose puts every
        point behind the camera.
    """
    p, uv = check_correspondences(world_mm, pixels, ("world_mm", "pixels"))
    fix_focal, estimate = focal_choice(camera, fix_focal, estimate)
    focal = _check_options(camera, method, fix_focal)
    if robust:
        from .robust import ransac_extrinsics
        return ransac_extrinsics(p, uv, camera, threshold_px=ransac_threshold_px, method=method,
                                 fix_focal=fix_focal, fix_sx=fix_sx, pivot=pivot, estimate=estimate,
                                 pixel_sigma=pixel_sigma, pairs=pairs)
    kind, world_from_plane = prepare_geometry(p)
    n = len(p)
    xy = camera.pixels_to_image_mm(uv)
    chosen = choose_pairs(n, pairs if pairs is not None else "all" if method == "linear" else START_LINES_PER_POINT)
    if kind == "general":
        lines = lines_from_points(p, xy, chosen)
        hint = (f" from {n} non-coplanar points: too few points, at least 6 in general position are needed "
                "(the abstract's five give rank 7)") if n < 6 else f" from {n} points"
    else:
        lines = lines_from_points(apply_transform(invert_transform(world_from_plane), p), xy, chosen)
        hint = f" from {n} coplanar points"
    if method == "linear" and estimate:
        raise InputError("`estimate` needs method='refined'")
    sol = rotation_from_lines(lines, kind, focal_mm=focal, pivot=pivot, what=hint)
    if method == "linear":
        return finish_extrinsics(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal, fix_sx=fix_sx,
                                 method="linear", n_lines=len(lines))
    estimate = check_estimate(estimate, camera)
    # S_x is held at the camera's value unless estimated: the start's translation then uses it too
    linear = LinearPose(sol, *linear_pose(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal,
                                          fix_sx=fix_sx or "sx" not in estimate), n_lines=len(lines))
    return refine_result(linear, p, uv, camera, fix_focal=fix_focal, estimate=estimate, pixel_sigma=pixel_sigma)


class LinearPose(NamedTuple):
    """The linear solution as the refinement starts from it (:func:`linear_pose`)."""

    solution: RotationSolution
    R: np.ndarray
    t: np.ndarray
    sx: float
    warnings: list
    n_lines: int


def refine_result(linear: LinearPose, p: np.ndarray, uv: np.ndarray, camera: Camera, *, fix_focal: bool,
                  estimate: tuple = (), pixel_sigma: float | None = None) -> Result:
    """The maximum-likelihood refinement of the linear solution (:mod:`calib.refine`).

    It starts from the linear pose and f. S_x starts from the linear estimate when it is
    estimated, and is otherwise held at the camera file's value (the linear S_x is a
    noisy estimate, not a known constant; :func:`solve_extrinsics` then solves the
    starting translation with the camera's S_x as well). ``estimate`` is the tuple that
    :func:`calib.refine.check_estimate` returned (:func:`solve_extrinsics` has checked it).
    """
    sol = linear.solution
    camera_from_world = make_transform(linear.R.T, -(linear.R.T @ linear.t))
    ref = refine(p, uv, camera, camera_from_world, fix_focal=fix_focal, estimate=estimate, pixel_sigma=pixel_sigma,
                 focal_mm=sol.focal_mm, sx=linear.sx if "sx" in estimate else camera.sx)
    Rc, tc = ref.camera_from_world[:3, :3], ref.camera_from_world[:3, 3]
    fixed = tuple(x for x in ("focal", "sx") if (x == "focal" and fix_focal) or (x == "sx" and "sx" not in estimate))
    residuals = ref.residuals_px  # projected minus observed, px, at the refined parameters
    warnings = list(linear.warnings)
    check_cheirality(ref.camera_from_world, p, warnings)
    sigmas = uncertainty(ref)
    warnings += poorly_determined(ref, sigmas)
    return Result(world_from_camera=make_transform(Rc.T, -(Rc.T @ tc)), focal_length_mm=float(ref.camera.focal_mm),
                  sx=float(ref.camera.sx), camera=ref.camera, rms_px=rms_px(residuals), n_points=len(p),
                  n_lines=linear.n_lines, method="refined", system=sol.kind,
                  condition_number=sol.condition_number, pivot=sol.pivot, fixed=fixed,
                  residuals_px=residuals, uncertainty=sigmas, warnings=warnings, estimated=estimate)


def focal_choice(camera: Camera, fix_focal: bool | None, estimate) -> tuple[bool, tuple]:
    """Whether f is kept, and ``estimate`` without "f" (the other estimated parameters).

    f follows the camera unless told otherwise (:attr:`Camera.focal_is_calibrated`): an
    ``opencv`` camera matrix is a calibration, kept; a ``tsai`` camera's ``focal_mm`` is a
    nominal start, estimated. ``fix_focal`` True or False, or "f" in ``estimate``,
    override it.

    Raises
    ------
    InputError
        ``fix_focal=True`` together with "f" in ``estimate``; ``camera`` not a Camera.
    """
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera (see calib.load_camera), got {type(camera).__name__}")
    if isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    estimate = () if estimate is None else tuple(estimate)
    rest = tuple(e for e in estimate if e != "f")
    if len(rest) < len(estimate):
        if fix_focal:
            raise InputError("fix_focal=True and estimate 'f' contradict each other: give one of them")
        return False, rest
    if fix_focal is None:
        return camera.focal_is_calibrated, rest
    return bool(fix_focal), rest


def check_cheirality(camera_from_world: np.ndarray, p_world: np.ndarray, warnings: list) -> None:
    """Check that the solved pose puts the points in front of the camera (z > 0).

    Parameters
    ----------
    camera_from_world : ndarray, shape (4, 4)
    p_world : ndarray, shape (N, 3), mm
    warnings : list of str
        "N of M points are behind the camera" is appended when some are.

    Raises
    ------
    PointsBehindCameraError
        Every point is behind the camera.
    """
    z_camera = p_world @ camera_from_world[2, :3] + camera_from_world[2, 3]
    behind = int(np.count_nonzero(~(z_camera > 0)))
    if behind == len(p_world):
        raise PointsBehindCameraError(
            f"all {behind} points are behind the camera in the only pose that fits their pixels: the world "
            "coordinates or the pairing of points and pixels are wrong (a sign or axis error, e.g. z flipped)")
    if behind:
        warnings.append(f"{behind} of {len(p_world)} points are behind the camera in the solved pose: they cannot "
                        "be images of these world points; check their coordinates and pixels")


def poorly_determined(ref, sigmas: dict) -> list:
    """Warnings for estimated f, S_x and image centre whose σ exceeds WARN_RELATIVE_SIGMA of
    the value, and for a near-singular normal matrix (WARN_NORMAL_CONDITION)."""
    out = []
    c = ref.camera
    unit = "mm" if c.pitch_known else "px"
    for name, value, label, u in (("focal_length_mm", c.focal_mm, "f", unit), ("sx", c.sx, "S_x", ""),
                                  ("cx", c.cx, "the image centre cx", "px"), ("cy", c.cy, "the image centre cy", "px")):
        sd = sigmas.get(name)
        if sd is not None and not sd <= WARN_RELATIVE_SIGMA * abs(value):
            advice = ("keep the camera file's f (--fix-focal) or use a view with more depth or tilt" if label == "f"
                      else "hold it at the camera file's value or add views that determine it")
            out.append(f"{label} is poorly determined: {value:.6g} ± {sd:.3g} {u} "
                       f"(1 sigma, {100 * sd / abs(value):.3g}% "
                       f"of its value, more than {100 * WARN_RELATIVE_SIGMA:g}%); "
                       + advice)
    if ref.condition_number > WARN_NORMAL_CONDITION:
        out.append(f"the refinement is near-singular (normal-matrix condition number {ref.condition_number:.3g}): "
                   f"the data barely determine {', '.join(ref.names)}; estimate fewer parameters")
    return out


def prepare_geometry(p_world: np.ndarray) -> tuple[str, np.ndarray | None]:
    """Classify the points and check there are enough of them.

    Returns
    -------
    kind : {"general", "coplanar"}
    world_from_plane : ndarray (4, 4) for coplanar points, else None

    Raises
    ------
    DegenerateConfigurationError
        Collinear points, or fewer than 4 coplanar points.
    """
    n = len(p_world)
    if n >= 5 and _no_lone_point(p_world - (np.ones(n) @ p_world) / n):
        return "general", None  # far from planar, and no point alone off a plane: the common case
    kind = classify_points(p_world)
    if kind == "collinear":
        raise DegenerateConfigurationError(
            f"the {n} world points are collinear (or fewer than 3): they fix no rotation about their line; "
            "add points off that line (at least 4 coplanar or 6 in general position)", rank=0)
    if kind == "coplanar":
        if n < 4:
            raise DegenerateConfigurationError(f"too few points: {n} coplanar points; at least 4 are needed")
        return kind, plane_frame(p_world)
    lone = lone_point_off_plane(p_world)
    if lone is not None:
        raise DegenerateConfigurationError(
            f"only one of the {n} points (point {lone}, 0-based) lies off the plane of the others, which leaves "
            "the 8-unknown line system with rank 7: add at least one more point off that plane, or drop it to "
            "use the coplanar solver", rank=7)
    return kind, None


def lone_point_off_plane(p_world: np.ndarray) -> int | None:
    """Index of the one point without which the others are coplanar, else None.

    Such a set has rank 7 in eq 9 however many points the plane holds (checked on
    exact data); with noise the rank loss hides behind a moderate condition number,
    so it is found from the geometry instead. Leave-one-out scatter matrices,
    ``S − N/(N−1) (x_i − m)(x_i − m)ᵀ``, are tested all at once.
    """
    n = len(p_world)
    if n < 5:
        return None
    d = p_world - p_world.mean(axis=0)
    if _no_lone_point(d):
        return None
    scatter = d.T @ d
    loo = scatter[None] - (n / (n - 1)) * d[:, :, None] * d[:, None, :]
    ev = np.linalg.eigvalsh(loo)  # ascending, squared singular values
    # The rank-one downdate loses about 1e-16 of the scatter to rounding, so the test is
    # on singular values below 1e-6 of the extent rather than PLANAR_TOL.
    flat = ev[:, 0] <= 1e-12 * ev[:, 2]
    return int(np.argmax(flat)) if flat.any() else None


def _no_lone_point(d: np.ndarray) -> bool:
    """True when a bound shows at little cost that the centred points ``d`` (N ≥ 5, 3) are
    far from planar (smallest over largest singular value above 1e-3, so "general" for
    :func:`classify_points`) and that no point lies alone off the plane of the others.

    With the scatter ``S = dᵀd`` (eigenvalues μ) and the leverage ``h_i = d_iᵀ S⁻¹ d_i``,
    ``det(S_i) = det(S) (1 − c h_i)`` for the leave-one-out ``S_i = S − c d_i d_iᵀ``
    (c = N/(N−1)), and S_i's eigenvalues are at most S's, so
    ``e_min/e_max(S_i) ≥ (μ_min/μ_max)(1 − c h_i)``. :func:`lone_point_off_plane` flags
    ``e_min ≤ 1e-12 e_max``; a bound above 1e-9 for every i rules that out. False only
    means "not shown": the exact tests then decide. The 3 × 3 eigenproblem is accurate
    here because it is used only when S is well conditioned (μ_min/μ_max > 1e-6).
    """
    n = len(d)
    _, w, V = cv2.eigen(d.T @ d)  # descending eigenvalues, eigenvectors as rows
    w = w.ravel()
    if not w[2] > 1e-6 * w[0]:
        return False
    y = d @ V.T
    h = (y * y) @ (1.0 / w)
    return bool((w[2] / w[0]) * (1.0 - (n / (n - 1)) * h.max()) > 1e-9)


def finish_extrinsics(sol: RotationSolution, p: np.ndarray, uv: np.ndarray, xy: np.ndarray, camera: Camera,
                      world_from_plane: np.ndarray | None, *, fix_focal: bool, fix_sx: bool, method: str,
                      n_lines: int) -> Result:
    """From a rotation solution to a Result: S_x, the translation (eqs 11–16) and residuals.

    Parameters
    ----------
    sol : RotationSolution
        R in the plane frame when ``world_from_plane`` is given (coplanar).
    p : ndarray, shape (N, 3), world mm
    uv : ndarray, shape (N, 2), observed px
    xy : ndarray, shape (N, 2)
        ``uv`` on the image plane (mm, undistorted) with the camera's own S_x; it is
        recomputed only when S_x was solved to a different value.
    camera : Camera
    world_from_plane : ndarray, shape (4, 4), or None
    """
    R, t, sx, warnings = linear_pose(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal, fix_sx=fix_sx)
    fixed = tuple(name for name, on in (("focal", fix_focal), ("sx", fix_sx or sol.kind == "coplanar")) if on)
    solved = camera.replace(focal_mm=sol.focal_mm, sx=sx)
    world_from_camera = make_transform(R, t)
    check_cheirality(invert_transform(world_from_camera), p, warnings)
    residuals = reprojection_residuals(solved, world_from_camera, p, uv)
    return Result(world_from_camera=world_from_camera, focal_length_mm=sol.focal_mm, sx=float(sx), camera=solved,
                  rms_px=rms_px(residuals), n_points=len(p), n_lines=n_lines, method=method, system=sol.kind,
                  condition_number=sol.condition_number, pivot=sol.pivot, fixed=fixed, residuals_px=residuals,
                  warnings=warnings)


def linear_pose(sol: RotationSolution, p: np.ndarray, uv: np.ndarray, xy: np.ndarray, camera: Camera,
                world_from_plane: np.ndarray | None, *, fix_focal: bool, fix_sx: bool):
    """S_x, the translation (eqs 11–16) and the warnings of a rotation solution (see
    :func:`finish_extrinsics`).

    Returns
    -------
    R : ndarray (3, 3)
        Rotation of world_from_camera.
    t : ndarray (3,)
        Camera centre in the world, mm.
    sx : float
    warnings : list of str
    """
    coplanar = sol.kind == "coplanar"
    sx = camera.sx if (fix_sx or coplanar) else camera.sx * sol.sx_ratio
    if sx != camera.sx:
        xy = camera.pixels_to_image_mm(uv, sx=sx)
    if coplanar:
        R, t = _pick_coplanar(sol, world_from_plane[:3, :3], p, xy)
    else:
        R = sol.R
        t = translation_from_points(R, sol.focal_mm, p, xy)
    warnings = []
    if sol.condition_number > WARN_CONDITION:
        warnings.append(f"the linear system is near-singular (condition number {sol.condition_number:.3g}, above "
                        f"{WARN_CONDITION:g}): the pose and f are poorly determined; add points that spread the "
                        "target in depth and across")
    if coplanar and not fix_focal:
        tilt = float(np.degrees(np.arccos(min(1.0, abs(R[:, 2] @ world_from_plane[:3, 2])))))
        if tilt < WARN_TILT_DEG:
            warnings.append(f"the mask is only {tilt:.2g}° from parallel to the image plane: f and the distance "
                            "are poorly separated; fix the focal length or tilt the mask")
    return R, t, float(sx), warnings


def solve_extrinsics_from_lines(lines: LineCorrespondences, camera: Camera, *, fix_focal: bool | None = None,
                                pivot: int | str = "auto", estimate=()) -> Result:
    """world_from_camera and f from explicit 2-D/3-D line correspondences.

    The rotation and f come from eq 9; the position from the lines' interpretation
    planes (:func:`calib.translation.translation_from_lines`). S_x is kept from the
    camera, since the image lines were converted to mm with it.

    Parameters
    ----------
    lines : LineCorrespondences
        From :func:`calib.lines.lines_from_explicit`; image lines in undistorted mm.
    camera : Camera
    fix_focal : bool or None
        As in :func:`solve_extrinsics`: None follows the camera (an ``opencv`` camera's f
        kept, a ``tsai`` camera's estimated).
    estimate : iterable of str
        () or ("f",): estimate f whatever the camera.

    Returns
    -------
    Result
        ``rms_px`` is the RMS distance, in px along y, of each projected world-line
        point from its measured image line; ``n_points`` is 0.
    """
    fix_focal, rest = focal_choice(camera, fix_focal, estimate)
    if rest:
        raise InputError(f"cannot estimate {rest[0]!r} from line correspondences: only 'f'")
    focal = _check_options(camera, "linear", fix_focal)
    if lines.points_world is None:
        raise InputError("the line correspondences need a point on each world line for the translation")
    sol = rotation_from_lines(lines, "general", focal_mm=focal, pivot=pivot, what=f" from {len(lines)} lines")
    t = translation_from_lines(sol.R, sol.focal_mm, lines.points_world, lines.lines_image)
    world_from_camera = make_transform(sol.R, t)
    p_cam = apply_transform(invert_transform(world_from_camera), lines.points_world)
    xy = sol.focal_mm * p_cam[:, :2] / p_cam[:, 2:3]
    dist_px = (np.sum(lines.lines_image[:, :2] * xy, axis=1) + lines.lines_image[:, 2]) / camera.sensor_dy_mm
    solved = camera.replace(focal_mm=sol.focal_mm)
    return Result(world_from_camera=world_from_camera, focal_length_mm=sol.focal_mm, sx=camera.sx, camera=solved,
                  rms_px=float(np.sqrt(np.mean(dist_px**2))), n_points=0, n_lines=len(lines), method="linear",
                  system="general", condition_number=sol.condition_number, pivot=sol.pivot,
                  fixed=("sx",) + (("focal",) if fix_focal else ()))


def reprojection_residuals(camera: Camera, world_from_camera: np.ndarray, p_world: np.ndarray,
                           uv_px: np.ndarray) -> np.ndarray:
    """Projected minus observed pixels, shape (N, 2), px (distortion applied)."""
    p_cam = apply_transform(invert_transform(world_from_camera), p_world)
    return camera.project(p_cam) - uv_px


def _check_options(camera: Camera, method: str, fix_focal: bool) -> float | None:
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera (see calib.load_camera), got {type(camera).__name__}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
    if fix_focal and camera.focal_mm is None:
        raise InputError("fix_focal needs a focal length in the camera file (focal_mm)")
    return camera.focal_mm if fix_focal else None


def rms_px(residuals: np.ndarray) -> float:
    """RMS length (px) of residual vectors (N, 2); NaN for none."""
    return float(np.sqrt(np.vdot(residuals, residuals) / len(residuals))) if len(residuals) else float("nan")


def _pick_coplanar(sol: RotationSolution, world_from_plane_R: np.ndarray, p: np.ndarray,
                   xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of R and Rz(π)·R, keep the one whose translation puts the points in front of the
    camera with the smaller image-plane residual."""
    best = None
    for Rp in sol.candidates:
        R = world_from_plane_R @ Rp
        t = translation_from_points(R, sol.focal_mm, p, xy)
        p_cam = (p - t) @ R
        proj = sol.focal_mm * p_cam[:, :2] / p_cam[:, 2:3]
        score = (np.count_nonzero(p_cam[:, 2] <= 0), float(np.sum((proj - xy) ** 2)))
        if best is None or score < best[0]:
            best = (score, R, t)
    if best[0][0] == len(p):
        raise DegenerateConfigurationError("no solution puts the points in front of the camera")
    return best[1], best[2]
