"""The rig calibration: one maximum-likelihood fit of every camera's pose in the rig, every
placement of the target and, optionally, every camera's intrinsics, on the pixels of all views;
and the front door :func:`calibrate_rig`.

The minimiser is calib's Levenberg-Marquardt with the Schur complement
(:func:`calib.lsq.schur_levenberg_marquardt`): the placements are the 6-parameter blocks,
eliminated at every step, so a step costs O(K) in the placements (Triggs et al., "Bundle
adjustment - a modern synthesis", 2000, section 6.1). The start is :mod:`calib.rig.start`.
The covariance of the shared parameters is ``σ² S⁻¹`` (S the Schur complement at the minimum,
σ the fitted pixel sigma ``sqrt(SSE / (2N − P − 6K))``); beside it :mod:`calib.rig.validation`
gives the placement-clustered sandwich, the jackknife over placements and the held-out
prediction of each placement.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..camera.intrinsics import Camera
from ..errors import DegenerateConfigurationError, InputError
from ..intrinsics.solver import covariance_blocks
from ..intrinsics.views import as_views
from ..lsq import single_threaded
from .model import Observation, RigModel, refine_rig
from .result import RigResult
from .start import check_connected, start_rig
from .validation import clustered_covariance, leave_one_out

__all__ = ["calibrate_rig", "observations_of"]


def observations_of(names: list, views: Mapping) -> tuple[list, list, dict]:
    """The observations of ``views`` (camera name -> {placement key -> view}), the placement keys
    (sorted) and each camera's image size (from its views, where they have one).

    Raises
    ------
    InputError
        A camera without views, or views that are not point sets.
    """
    keys = sorted({k for name in names for k in views.get(name, {})})
    index = {k: i for i, k in enumerate(keys)}
    observations, sizes = [], {}
    for c, name in enumerate(names):
        mine = views.get(name) or {}
        if not mine:
            raise InputError(f"camera {name} has no views")
        for key, view in mine.items():
            v = as_views([view])[0]
            label = v.name if hasattr(view, "name") and v.name else f"{name} {key}"
            observations.append(Observation(c, index[key], v.p_view_mm, v.uv_px, label))
            if v.image_size:
                sizes[name] = tuple(int(s) for s in v.image_size)
    return observations, keys, sizes


def calibrate_rig(cameras: Mapping, views: Mapping, *, reference: str | None = None,
                  estimate_intrinsics: bool = False, validation: bool = True) -> RigResult:
    """The extrinsics between N ≥ 2 cameras that see one target in many placements.

    Parameters
    ----------
    cameras : mapping name -> Camera
        The cameras in order (the first is the rig frame unless ``reference``), with their
        intrinsics (held unless ``estimate_intrinsics``).
    views : mapping name -> mapping placement key -> view
        Each camera's views, keyed by placement: a view is a
        :class:`~calib.targets.DetectedView` or (p_board_mm (N, 3), uv_px (N, 2)). Views of one
        key in two cameras are one placement of the target seen by both.
    reference : str, optional
        The camera whose frame is the rig's (default the first).
    estimate_intrinsics : bool
        Fit every camera's intrinsics too (OpenCV's fx, fy, cx, cy, k1, k2, p1, p2; Tsai's f,
        C_x, C_y, κ1), the others held at the camera's values.
    validation : bool
        Refit without each placement in turn: the jackknife over placements and the held-out
        prediction (:mod:`calib.rig.validation`); K more fits.

    Returns
    -------
    RigResult

    Raises
    ------
    InputError
        Fewer than two cameras, a camera that is not a Camera, an unknown reference, a camera
        without views.
    DegenerateConfigurationError
        A camera that shares no placement with another, cameras in two groups that share none,
        a view that cannot be solved, too few residuals, or a near-singular fit.
    """
    names = list(cameras)
    if len(names) < 2:
        raise InputError(f"a rig needs at least two cameras, got {len(names)}")
    for name in names:
        if not isinstance(cameras[name], Camera):
            raise InputError(f"camera {name} is not a calib.Camera (see calib.load_camera)")
    if reference is not None and reference not in cameras:
        raise InputError(f"the reference camera {reference!r} is not one of {', '.join(names)}")
    ref = names.index(reference) if reference is not None else 0
    with single_threaded():
        return _calibrate(names, [cameras[n] for n in names], views, ref, estimate_intrinsics, validation)


def _calibrate(names, cameras, views, ref, estimate, validation) -> RigResult:
    observations, keys, sizes = observations_of(names, views)
    check_connected(observations, names)
    camera_from_rig, b0, _, outliers = start_rig(cameras, observations, len(keys), ref)
    model = RigModel(cameras, observations, len(keys), ref, estimate)
    dof = model.n_residuals - model.n_shared - 6 * len(keys)
    if dof <= 0:
        raise DegenerateConfigurationError(
            f"too few points: {model.n_residuals} residuals for {model.n_shared + 6 * len(keys)} parameters "
            f"({model.n_shared} of the cameras + 6 per placement); add placements", rank=model.n_residuals)
    a, b, ((residuals, ga_k), blocks, sse), iterations = refine_rig(model, model.start_shared(camera_from_rig), b0)
    sigma = math.sqrt(sse / dof)
    cov, cond = covariance_blocks(blocks, model.parameter_names(names), sigma)
    result = RigResult(names=names, reference=ref, model=model, a=a, b=b, placements=keys, residuals=residuals,
                       sigma_px=sigma, covariance=cov.intrinsics, condition_number=cond, iterations=iterations,
                       image_sizes=sizes)
    result.covariance_clustered = clustered_covariance(blocks, ga_k)
    if validation:
        result.validation = leave_one_out(model, a, b)
    result.warnings += [f"placement {keys[k]!r}: camera {names[c]}'s view of it puts camera {names[c]} {deg:.2g} deg "
                        f"and {mm:.3g} mm away from where the other placements put it relative to camera {names[p]}: "
                        f"is it paired with the right image (the part of its name under the glob's '*'), or did "
                        f"the target move between the shots?" for p, c, k, deg, mm in outliers]
    result.warnings += result.check()
    return result
