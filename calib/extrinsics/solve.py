"""The front doors of the single-view solve: :func:`solve_extrinsics` (points; every point,
or MSAC with ``robust=True``) and :func:`solve_extrinsics_from_lines` (explicit line
correspondences).

The options are checked once, into a :class:`~.options.ViewOptions`; the work is done below:
:mod:`.pose` (the solve from all points, linear or refined),
:mod:`.robust` (MSAC, which calls :mod:`.pose`), :mod:`.geometry` (point classification,
cheirality, residuals).
"""

from __future__ import annotations

import numpy as np

from ..camera.intrinsics import Camera
from ..errors import InputError
from ..transforms import apply_transform, invert_transform, make_transform
from .linear import rotation_from_lines
from .lines import LineCorrespondences
from .options import ViewOptions, focal_choice
from .pose import solve_pose
from .result import ExtrinsicsResult
from .robust import ransac_extrinsics
from .translation import translation_from_lines

__all__ = ["solve_extrinsics", "solve_extrinsics_from_lines"]


def solve_extrinsics(world_mm, pixels, camera: Camera, *, method: str = "refined", fix_focal: bool | None = None,
                     fix_sx: bool = False, pivot: int | str = "auto", estimate=(),
                     pixel_sigma: float | None = None, pairs: str | None = None, robust: bool = False,
                     ransac_threshold_px: float | None = None) -> ExtrinsicsResult:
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
    method : {"refined", "linear"}
        "refined" (default, as the command line's) is paper 2's linear solution followed by
        maximum-likelihood Levenberg–Marquardt on pixel error over the pose and f
        (:mod:`calib.extrinsics.refine`), with the uncertainty; "linear" is paper 2's method
        alone (line system, then translation).
    estimate : iterable of str
        "f": estimate f even for a calibrated (``opencv``) camera. With "refined": also
        estimate any of "sx", "center", "kappa1", "k1", "k2".
    pixel_sigma : float, optional
        With "refined": the known pixel noise σ for the covariance.
    pairs : {"all", "sparse"} or int, optional
        Which point pairs make the lines: "all" N(N−1)/2 as in the paper (O(N²)),
        "sparse", about 12 per point with short and long baselines (O(N);
        :func:`calib.extrinsics.lines.sparse_pair_indices`), or an int k, about k per point.
        Default: for the linear method all pairs up to 1000 points (the paper's), about 100
        per point above (:func:`calib.extrinsics.lines.default_pairs`, O(N)); START_LINES_PER_POINT (4) for
        "refined", whose linear step only starts the refinement. Any line set is folded
        into the system in blocks: the memory is O(N).
    robust : bool
        MSAC with minimal sets (6 points, or 4 coplanar), then the chosen method on the
        inliers (:mod:`calib.extrinsics.robust`); the ExtrinsicsResult has ``inliers``.
    ransac_threshold_px : float or None
        Inlier threshold on the reprojection error, px; None (default): derived from the
        data (:mod:`calib.extrinsics.robust`).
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
        Normalisation of the line system (see :mod:`calib.extrinsics.linear`); "r22" is eq 9.

    Returns
    -------
    ExtrinsicsResult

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
    options = ViewOptions.build(camera, method=method, fix_focal=fix_focal, fix_sx=fix_sx, pivot=pivot,
                                estimate=estimate, pixel_sigma=pixel_sigma, pairs=pairs, robust=robust,
                                threshold_px=ransac_threshold_px)
    if not robust:
        return solve_pose(world_mm, pixels, camera, options)
    return ransac_extrinsics(world_mm, pixels, camera, options)


def solve_extrinsics_from_lines(lines: LineCorrespondences, camera: Camera, *, fix_focal: bool | None = None,
                                pivot: int | str = "auto", estimate=()) -> ExtrinsicsResult:
    """world_from_camera and f from explicit 2-D/3-D line correspondences.

    The rotation and f come from eq 9; the position from the lines' interpretation
    planes (:func:`calib.extrinsics.translation.translation_from_lines`). S_x is kept from the
    camera, since the image lines were converted to mm with it.

    Parameters
    ----------
    lines : LineCorrespondences
        From :func:`calib.extrinsics.lines.lines_from_explicit`; image lines in undistorted mm.
    camera : Camera
    fix_focal : bool or None
        As in :func:`solve_extrinsics`: None follows the camera (an ``opencv`` camera's f
        kept, a ``tsai`` camera's estimated).
    estimate : iterable of str
        () or ("f",): estimate f whatever the camera.

    Returns
    -------
    ExtrinsicsResult
        ``rms_px`` is the RMS distance, in px along y, of each projected world-line
        point from its measured image line; ``n_points`` is 0.
    """
    fix_focal, rest = focal_choice(camera, fix_focal, estimate)
    if rest:
        raise InputError(f"cannot estimate {rest[0]!r} from line correspondences: only 'f'")
    focal = ViewOptions.build(camera, method="linear", fix_focal=fix_focal).focal_mm
    if lines.points_world is None:
        raise InputError("the line correspondences need a point on each world line for the translation")
    sol = rotation_from_lines(lines, "general", focal_mm=focal, pivot=pivot, what=f" from {len(lines)} lines")
    t = translation_from_lines(sol.R, sol.focal_mm, lines.points_world, lines.lines_image)
    world_from_camera = make_transform(sol.R, t)
    p_cam = apply_transform(invert_transform(world_from_camera), lines.points_world)
    xy = sol.focal_mm * p_cam[:, :2] / p_cam[:, 2:3]
    dist_px = (np.sum(lines.lines_image[:, :2] * xy, axis=1) + lines.lines_image[:, 2]) / camera.sensor_dy_mm
    solved = camera.replace(focal_mm=sol.focal_mm)
    return ExtrinsicsResult(
        world_from_camera=world_from_camera, focal_length=sol.focal_mm, sx=camera.sx, camera=solved,
        rms_px=float(np.sqrt(np.mean(dist_px**2))), n_points=0, n_lines=len(lines), method="linear",
        system="general", condition_number=sol.condition_number, pivot=sol.pivot,
        fixed=("sx",) + (("focal",) if fix_focal else ()))
