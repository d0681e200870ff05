"""One view's pose, focal length and S_x from points, without outlier rejection: paper 2's pipeline.

1. Pixels → undistorted image-plane mm (eq 2 inverted, distortion removed).
2. A line through every pair of points (eqs 3–8).
3. R, f and S_x from the 8-unknown system (eq 9), or from the coplanar reduced
   system when the points lie in one plane (Tsai's coplanar method), chosen automatically.
4. The translation by point least squares (eqs 11–16).
5. With method "refined": maximum-likelihood refinement (:mod:`.refine`).

:func:`calib.extrinsics.solve_extrinsics` (:mod:`.solve`) is the front door: it calls
:func:`solve_pose`, or MSAC (:mod:`.robust`) with ``robust=True``, which calls
:func:`solve_pose` on its minimal sets and inliers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..camera.intrinsics import Camera
from ..checks import check_correspondences
from ..errors import DegenerateConfigurationError, InputError
from ..transforms import apply_transform, invert_transform, make_transform
from .geometry import check_cheirality, prepare_geometry, reprojection_residuals, rms_px
from .linear import RotationSolution, rotation_from_points
from .lines import default_pairs
from .lm import single_threaded
from .refine import WARN_NORMAL_CONDITION, check_estimate, refine, uncertainty
from .result import ExtrinsicsResult
from .translation import translation_from_points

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


def solve_pose(world_mm, pixels, camera: Camera, *, method: str = "linear", fix_focal: bool | None = None,
               fix_sx: bool = False, pivot: int | str = "auto", estimate=(), pixel_sigma: float | None = None,
               pairs: str | None = None) -> ExtrinsicsResult:
    """world_from_camera, f and S_x of one view from point correspondences, every point used.

    :func:`calib.extrinsics.solve_extrinsics` without ``robust``; the parameters are its own.

    Returns
    -------
    ExtrinsicsResult
        ``method`` is the method that ran, "linear" or "refined".

    Raises
    ------
    InputError, DegenerateConfigurationError, PointsBehindCameraError
        As :func:`calib.extrinsics.solve_extrinsics`.

    Notes
    -----
    The solve runs with the BLAS libraries on one thread (:func:`calib.extrinsics.lm.single_threaded`).
    """
    with single_threaded():
        return _solve_pose(world_mm, pixels, camera, method=method, fix_focal=fix_focal, fix_sx=fix_sx, pivot=pivot,
                           estimate=estimate, pixel_sigma=pixel_sigma, pairs=pairs)


def _solve_pose(world_mm, pixels, camera: Camera, *, method: str, fix_focal: bool | None, fix_sx: bool,
                pivot: int | str, estimate, pixel_sigma: float | None, pairs: str | None) -> ExtrinsicsResult:
    p, uv = check_correspondences(world_mm, pixels, ("world_mm", "pixels"))
    fix_focal, estimate = focal_choice(camera, fix_focal, estimate)
    return solve_checked(p, uv, camera, method=method, fix_focal=fix_focal, fix_sx=fix_sx, pivot=pivot,
                         estimate=estimate, pixel_sigma=pixel_sigma, pairs=pairs)


def solve_checked(p: np.ndarray, uv: np.ndarray, camera: Camera, *, method: str = "linear", fix_focal: bool,
                  fix_sx: bool = False, pivot: int | str = "auto", estimate: tuple = (),
                  pixel_sigma: float | None = None, pairs: str | int | None = None) -> ExtrinsicsResult:
    """:func:`solve_pose` on points already checked, with f's choice already made.

    For callers that solve subsets of points that :func:`calib.checks.check_correspondences`
    has accepted (MSAC's local optimisation and its solves on the inliers,
    :mod:`calib.extrinsics.robust`): a subset of distinct finite points is distinct and
    finite, so the checks are not repeated. It runs on the caller's BLAS threads (the caller
    holds :func:`calib.extrinsics.lm.single_threaded`).

    Parameters
    ----------
    p : ndarray (N, 3), float64, world mm
    uv : ndarray (N, 2), float64, observed px
    camera : Camera
    fix_focal : bool
        As :func:`focal_choice` decided it.
    estimate : tuple of str
        Without "f" (as :func:`focal_choice` returned it).
    method, fix_sx, pivot, pixel_sigma, pairs
        As :func:`calib.extrinsics.solve_extrinsics`.
    """
    focal = check_options(camera, method, fix_focal)
    if method == "linear" and estimate:
        raise InputError("`estimate` needs method='refined'")
    chosen = pairs if pairs is not None else default_pairs(len(p)) if method == "linear" else START_LINES_PER_POINT
    sol, world_from_plane, xy, n_lines = _line_solution(p, uv, camera, focal, pivot, chosen)
    if method == "linear":
        return finish_extrinsics(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal, fix_sx=fix_sx,
                                 method="linear", n_lines=n_lines)
    estimate = check_estimate(estimate, camera)
    # S_x is held at the camera's value unless estimated: the start's translation then uses it too
    linear = LinearPose(sol, *linear_pose(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal,
                                          fix_sx=fix_sx or "sx" not in estimate), n_lines=n_lines)
    return refine_result(linear, p, uv, camera, fix_focal=fix_focal, estimate=estimate, pixel_sigma=pixel_sigma)


def linear_fit(p: np.ndarray, uv: np.ndarray, camera: Camera, *, fix_focal: bool, fix_sx: bool = False,
               pivot: int | str = "auto", pairs: str | int = "all") -> LinearPose:
    """The linear pose of :func:`solve_checked` (method "linear") without its ExtrinsicsResult, for MSAC's
    local optimisation, which scores it on all points and may start the refinement from it.

    Parameters as :func:`solve_checked`.

    Returns
    -------
    LinearPose
    """
    sol, world_from_plane, xy, n_lines = _line_solution(p, uv, camera, check_options(camera, "linear", fix_focal),
                                                        pivot, pairs)
    return LinearPose(sol, *linear_pose(sol, p, uv, xy, camera, world_from_plane, fix_focal=fix_focal, fix_sx=fix_sx),
                      n_lines=n_lines)


def _line_solution(p: np.ndarray, uv: np.ndarray, camera: Camera, focal: float | None, pivot: int | str,
                   pairs: str | int):
    """Steps 1–3 of the module docstring: (RotationSolution, world_from_plane or None, the
    image-plane mm (N, 2), the number of lines)."""
    kind, world_from_plane = prepare_geometry(p)
    n = len(p)
    xy = camera.pixels_to_image_mm(uv)
    if kind == "general":
        hint = (f" from {n} non-coplanar points: too few points, at least 6 in general position are needed "
                "(the abstract's five give rank 7)") if n < 6 else f" from {n} points"
    else:
        p = apply_transform(invert_transform(world_from_plane), p)
        hint = f" from {n} coplanar points"
    sol, n_lines = rotation_from_points(p, xy, kind, pairs, focal_mm=focal, pivot=pivot, what=hint)
    return sol, world_from_plane, xy, n_lines


class LinearPose(NamedTuple):
    """The linear solution as the refinement starts from it (:func:`linear_pose`)."""

    solution: RotationSolution
    R: np.ndarray
    t: np.ndarray
    sx: float
    warnings: list
    n_lines: int


def refine_result(linear: LinearPose, p: np.ndarray, uv: np.ndarray, camera: Camera, *, fix_focal: bool,
                  estimate: tuple = (), pixel_sigma: float | None = None) -> ExtrinsicsResult:
    """The maximum-likelihood refinement of the linear solution (:mod:`calib.extrinsics.refine`).

    It starts from the linear pose and f. S_x starts from the linear estimate when it is
    estimated, and is otherwise held at the camera file's value (the linear S_x is a
    noisy estimate, not a known constant; :func:`solve_extrinsics` then solves the
    starting translation with the camera's S_x as well). ``estimate`` is the tuple that
    :func:`calib.extrinsics.refine.check_estimate` returned (:func:`solve_extrinsics` has checked it).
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
    return ExtrinsicsResult(
        world_from_camera=make_transform(Rc.T, -(Rc.T @ tc)), focal_length_mm=float(ref.camera.focal_mm),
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


def check_options(camera: Camera, method: str, fix_focal: bool) -> float | None:
    """Check the options of a solve, and give the focal length to hold.

    Parameters
    ----------
    camera : Camera
    method : {"linear", "refined"}
    fix_focal : bool
        Whether f is kept from the camera (as :func:`focal_choice` decided).

    Returns
    -------
    float or None
        ``camera.focal_mm`` when f is kept (mm, or px for a camera without pixel pitch),
        else None (f is estimated).

    Raises
    ------
    InputError
        ``camera`` is not a Camera, an unknown method, or f kept without a focal length.
    """
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera (see calib.load_camera), got {type(camera).__name__}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
    if fix_focal and camera.focal_mm is None:
        raise InputError("fix_focal needs a focal length in the camera file (focal_mm)")
    return camera.focal_mm if fix_focal else None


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


def finish_extrinsics(sol: RotationSolution, p: np.ndarray, uv: np.ndarray, xy: np.ndarray, camera: Camera,
                      world_from_plane: np.ndarray | None, *, fix_focal: bool, fix_sx: bool, method: str,
                      n_lines: int) -> ExtrinsicsResult:
    """From a rotation solution to an ExtrinsicsResult: S_x, the translation (eqs 11–16) and residuals.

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
    return ExtrinsicsResult(
        world_from_camera=world_from_camera, focal_length_mm=sol.focal_mm, sx=float(sx), camera=solved,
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
