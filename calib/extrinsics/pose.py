"""One view's pose, focal length and S_x from points, without outlier rejection: paper 2's pipeline.

1. Pixels → undistorted image-plane mm (eq 2 inverted, distortion removed).
2. A line through every pair of points (eqs 3–8).
3. R, f and S_x from the 8-unknown system (eq 9), or from the coplanar reduced
   system when the points lie in one plane (Tsai's coplanar method), chosen automatically.
4. The translation by point least squares (eqs 11–16).
5. With method "refined": maximum-likelihood refinement (:mod:`.refine`).

The solve runs in three stages, each given the view's :class:`~.options.ViewOptions`:
:func:`prepare` (the points checked), :func:`linear` (steps 1–4), :func:`refine_pose`
(step 5) or :func:`linear_result`. :func:`calib.extrinsics.solve_extrinsics` (:mod:`.solve`)
is the front door: it builds the options and calls :func:`solve_pose`, or MSAC
(:mod:`.robust`) with ``robust=True``, which calls the same stages on its minimal sets and
inliers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..camera.intrinsics import Camera
from ..camera.points import reprojection_residuals, rms_px
from ..checks import check_correspondences
from ..errors import DegenerateConfigurationError
from ..lsq import single_threaded
from ..transforms import apply_transform, invert_transform, make_transform
from .geometry import check_cheirality, prepare_geometry
from .linear import RotationSolution, rotation_from_points
from .lines import default_pairs
from .options import ViewOptions
from .refine import WARN_NORMAL_CONDITION, refine, uncertainty
from .result import ExtrinsicsResult
from .translation import translation_from_points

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


def solve_pose(world_mm, pixels, camera: Camera, options: ViewOptions | None = None, **keywords) -> ExtrinsicsResult:
    """world_from_camera, f and S_x of one view from point correspondences, every point used.

    :func:`calib.extrinsics.solve_extrinsics` without ``robust``.

    Parameters
    ----------
    world_mm : array_like (N, 3), mm
    pixels : array_like (N, 2), px
    camera : Camera
    options : ViewOptions, optional
        Built and checked (:meth:`ViewOptions.build`); without it, ``keywords`` are those of
        :meth:`ViewOptions.build` (solve_extrinsics' own).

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
    The three stages: :func:`prepare` (the points checked), :func:`linear` (steps 1–4 of the
    module docstring), then :func:`refine_pose` (method "refined") or :func:`linear_result`.
    The solve runs with the BLAS libraries on one thread (:func:`calib.lsq.single_threaded`).
    """
    if options is None:
        options = ViewOptions.build(camera, **keywords)
    with single_threaded():
        p, uv = prepare(world_mm, pixels)
        return solve_prepared(p, uv, camera, options)


def prepare(world_mm, pixels) -> tuple[np.ndarray, np.ndarray]:
    """The first stage: the points checked (:func:`calib.checks.check_correspondences`), as
    float64 arrays (N, 3) mm and (N, 2) px. MSAC prepares all the points once; the subsets it
    solves are not checked again (a subset of distinct finite points is distinct and finite)."""
    return check_correspondences(world_mm, pixels, ("world_mm", "pixels"))


def solve_prepared(p: np.ndarray, uv: np.ndarray, camera: Camera, options: ViewOptions) -> ExtrinsicsResult:
    """:func:`solve_pose` on prepared points (:func:`prepare`), on the caller's BLAS threads:
    :func:`linear`, then :func:`refine_pose` or :func:`linear_result` as ``options.method`` says."""
    start = linear(p, uv, camera, options)
    if options.method == "linear":
        return linear_result(start, p, uv, camera, options)
    return refine_pose(start, p, uv, camera, options)


class LinearPose(NamedTuple):
    """The linear solution (:func:`linear`), as the linear result and the refinement take it."""

    solution: RotationSolution
    R: np.ndarray
    t: np.ndarray
    sx: float
    warnings: list
    n_lines: int


def linear(p: np.ndarray, uv: np.ndarray, camera: Camera, options: ViewOptions,
           pairs: str | int | None = None) -> LinearPose:
    """The second stage, steps 1–4 of the module docstring: the line system (eq 9), S_x and the
    translation (eqs 11–16), S_x held as ``options.linear_fix_sx`` says.

    Parameters
    ----------
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    camera : Camera
    options : ViewOptions
    pairs : "all", "sparse" or int, optional
        In place of ``options.pairs`` (MSAC's local optimisation); where both are None, the
        linear method's default for the number of points (:func:`calib.extrinsics.lines.default_pairs`).
    """
    kind, world_from_plane = prepare_geometry(p)
    n = len(p)
    xy = camera.pixels_to_image_mm(uv)
    pairs = options.pairs if pairs is None else pairs
    if pairs is None:  # the linear method's default, by the number of points
        pairs = default_pairs(n)
    q = p
    if kind == "general":
        hint = (f" from {n} non-coplanar points: too few points, at least 6 in general position are needed "
                "(the abstract's five give rank 7)") if n < 6 else f" from {n} points"
    else:
        q = apply_transform(invert_transform(world_from_plane), p)  # in the plane frame
        hint = f" from {n} coplanar points"
    sol, n_lines = rotation_from_points(q, xy, kind, pairs, focal_mm=options.focal_mm, pivot=options.pivot, what=hint)
    return pose_from_rotation(sol, p, uv, xy, camera, world_from_plane, options, n_lines)


def refine_pose(linear: LinearPose, p: np.ndarray, uv: np.ndarray, camera: Camera,
                options: ViewOptions) -> ExtrinsicsResult:
    """The third stage: the maximum-likelihood refinement of the linear solution
    (:func:`calib.extrinsics.refine.refine`).

    It starts from the linear pose and f. S_x starts from the linear estimate when it is
    estimated, and is otherwise held at the camera file's value (the linear S_x is a
    noisy estimate, not a known constant; the linear stage then solves the starting
    translation with the camera's S_x as well, :attr:`ViewOptions.linear_fix_sx`).
    """
    sol, estimate = linear.solution, options.estimate
    camera_from_world = make_transform(linear.R.T, -(linear.R.T @ linear.t))
    ref = refine(p, uv, camera, camera_from_world, fix_focal=options.fix_focal, estimate=estimate,
                 pixel_sigma=options.pixel_sigma, focal_mm=sol.focal_mm,
                 sx=linear.sx if "sx" in estimate else camera.sx)
    Rc, tc = ref.camera_from_world[:3, :3], ref.camera_from_world[:3, 3]
    fixed = tuple(x for x in ("focal", "sx")
                  if (x == "focal" and options.fix_focal) or (x == "sx" and "sx" not in estimate))
    residuals = ref.residuals_px  # projected minus observed, px, at the refined parameters
    warnings = list(linear.warnings)
    check_cheirality(ref.camera_from_world, p, warnings)
    sigmas = uncertainty(ref)
    warnings += poorly_determined(ref, sigmas)
    return ExtrinsicsResult(
        world_from_camera=make_transform(Rc.T, -(Rc.T @ tc)), focal_length=float(ref.camera.focal_mm),
        sx=float(ref.camera.sx), camera=ref.camera, rms_px=rms_px(residuals), n_points=len(p),
        n_lines=linear.n_lines, method="refined", system=sol.kind,
        condition_number=sol.condition_number, pivot=sol.pivot, fixed=fixed,
        residuals_px=residuals, uncertainty=sigmas, warnings=warnings, estimated=estimate)


def linear_result(linear: LinearPose, p: np.ndarray, uv: np.ndarray, camera: Camera, options: ViewOptions,
                  method: str = "linear") -> ExtrinsicsResult:
    """The ExtrinsicsResult of the linear solution: its camera, the residuals and the cheirality check.

    Parameters
    ----------
    linear : LinearPose
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    camera : Camera
    options : ViewOptions
    method : str
        The result's ``method`` ("linear"; "linear-rls" for :mod:`.rls`).
    """
    sol, R, t, sx, warnings = linear.solution, linear.R, linear.t, linear.sx, linear.warnings
    fixed = tuple(name for name, on in (("focal", options.fix_focal), ("sx", options.fix_sx or sol.kind == "coplanar"))
                  if on)
    solved = camera.replace(focal_mm=sol.focal_mm, sx=sx)
    world_from_camera = make_transform(R, t)
    check_cheirality(invert_transform(world_from_camera), p, warnings)
    residuals = reprojection_residuals(solved, world_from_camera, p, uv)
    return ExtrinsicsResult(
        world_from_camera=world_from_camera, focal_length=sol.focal_mm, sx=float(sx), camera=solved,
        rms_px=rms_px(residuals), n_points=len(p), n_lines=linear.n_lines, method=method,
        system=sol.kind, condition_number=sol.condition_number, pivot=sol.pivot, fixed=fixed,
        residuals_px=residuals, warnings=warnings)


def pose_from_rotation(sol: RotationSolution, p: np.ndarray, uv: np.ndarray, xy: np.ndarray, camera: Camera,
                       world_from_plane: np.ndarray | None, options: ViewOptions, n_lines: int) -> LinearPose:
    """S_x, the translation (eqs 11–16) and the warnings of a rotation solution: the end of
    :func:`linear` (and of :mod:`.rls`'s solves).

    Parameters
    ----------
    sol : RotationSolution
        R in the plane frame when ``world_from_plane`` is given (coplanar).
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    xy : ndarray (N, 2)
        ``uv`` on the image plane (mm, undistorted) with the camera's own S_x; it is
        recomputed only when S_x was solved to a different value.
    camera : Camera
    world_from_plane : ndarray (4, 4) or None
    options : ViewOptions
        S_x is held as :attr:`ViewOptions.linear_fix_sx` says; the tilt warning is for f free.
    n_lines : int
        Lines of the system, for the result.
    """
    coplanar = sol.kind == "coplanar"
    sx = camera.sx if (options.linear_fix_sx or coplanar) else camera.sx * sol.sx_ratio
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
    if coplanar and not options.fix_focal:
        tilt = float(np.degrees(np.arccos(min(1.0, abs(R[:, 2] @ world_from_plane[:3, 2])))))
        if tilt < WARN_TILT_DEG:
            warnings.append(f"the mask is only {tilt:.2g}° from parallel to the image plane: f and the distance "
                            "are poorly separated; fix the focal length or tilt the mask")
    return LinearPose(sol, R, t, float(sx), warnings, n_lines)


def poorly_determined(ref, sigmas: dict) -> list:
    """Warnings for estimated f, S_x and image centre whose σ exceeds WARN_RELATIVE_SIGMA of
    the value, and for a near-singular normal matrix (WARN_NORMAL_CONDITION)."""
    out = []
    c = ref.camera
    unit = "mm" if c.pitch_known else "px"
    for name, value, label, u in (("focal_length", c.focal_mm, "f", unit), ("sx", c.sx, "S_x", ""),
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
