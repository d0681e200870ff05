"""Robot hand-eye calibration: paper 2's ⁶ₛT (eq 18) and beyond.

Two set-ups, one model. At station k the robot reports ``world_from_flange_k``
(``B_k``, world = robot base) and the camera sees the mask, giving pixels of known
mask points:

- **eye-in-hand** (paper 2: the camera on the 6th axis, the mask fixed in the world).
  Unknowns ``X = flange_from_camera`` (⁶ₛT) and ``Y = world_from_mask``:
  ``camera_from_mask_k = inv(X) @ inv(B_k) @ Y``.
- **eye-to-hand** (the camera fixed, the mask on the flange). Unknowns
  ``X = world_from_camera`` and ``Y = flange_from_mask``:
  ``camera_from_mask_k = inv(X) @ B_k @ Y``.

So ``camera_from_mask_k = inv(X) @ A_k @ Y`` with ``A_k = inv(B_k)`` or ``B_k``.

:func:`calibrate_hand_eye` reads check → start → refine → validate → report: the inputs are
checked (:class:`Setup`), the start found (steps 1–3, :class:`Start`), the joint problem
(:class:`calib.handeye.model.JointProblem`) refined under the robot model
(:func:`calib.handeye.refine.refine`, step 4), validated by leaving stations out, and
reported (:class:`HandEyeResult`). The steps:

1. **Paper mode** (the mask pose known, as in paper 2). Each station's camera pose is
   solved (:func:`calib.solve_extrinsics`), and eq 18,
   ``flange_from_camera = inv(world_from_flange) @ world_from_camera``, gives one
   estimate per station; their SE(3) mean (:func:`calib.transforms.mean_transform`)
   and spread are reported.
2. **Cartesian mode** (docs/handeye.md). Stations whose flange rotations agree (to
   ``cartesian_tol_deg``) differ by a pure translation Δ_k. The camera then moved by
   the same Δ_k, so the mask points of image k are the points ``P − Δ_k`` seen from the
   group's first station: the group is **one** virtual target, non-coplanar when the
   moves leave the mask plane, from which f and S_x come with the pose (paper 2's
   application). AX = XB solvers (cv2.calibrateHandEye) are degenerate for such
   stations; this mode is not. Eye-to-hand with ``flange_from_mask`` known stacks the
   mask points of every station in the world in the same way.
3. **Unknown mask pose.** X is initialised by every method of cv2.calibrateHandEye and
   cv2.calibrateRobotWorldHandEye; a method that fails or returns NaN is skipped, and
   the candidate with the smallest pixel RMS (Y by the SE(3) mean over stations) wins.
   This needs rotations about two non-parallel axes.
4. **Joint refinement** (beyond the paper): Levenberg–Marquardt on the pixels of all
   stations over X, Y (when unknown), f (unless fixed) and any ``estimate`` extras, with
   an analytic Jacobian. With ``robot_sigma`` the robot poses are not taken as exact:
   each station gets a rotation and translation correction with a Gaussian prior of
   that standard deviation (a MAP estimate; pixels are weighted by ``pixel_sigma``).

The pieces: :mod:`calib.handeye.starts` (steps 1–3), :mod:`calib.handeye.model` (the chain,
its analytic Jacobian and the fit of step 4), :mod:`calib.handeye.refine` (one fit per robot
model, chosen from a table), :mod:`calib.handeye.uncertainty` (the robot-pose
error model and the station-cluster covariance), :mod:`calib.handeye.validation`
(leave-one-station-out) and :mod:`calib.handeye.result` (:class:`HandEyeResult`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..camera.points import rms_px
from ..camera.projection import check_estimate, parameter_names
from ..checks import check_array, check_transform
from ..errors import DegenerateConfigurationError, InputError
from ..extrinsics.options import focal_choice
from ..io import robot_units_warning
from ..transforms import invert_transform
from .model import JointProblem, Station, station_residuals
from .refine import AUTO_GUARD_RATIO, ROBOT_MODELS, HandEyeFit, RefineOptions, refine
from .result import HandEyeResult, sigma_text
from .sensor import CameraSensor
from .starts import (
    CARTESIAN_TOL_DEG,
    cartesian_groups,
    known_mask_start,
    single_view_poses,
    unknown_mask_start,
)
from .uncertainty import ROBOT_LR_THRESHOLD
from .validation import validation_summary

__all__ = ["FOCAL_SHIFT_SIGMAS", "ILL_DETERMINED_FRACTION", "JACKKNIFE_RATIO", "NEAR_SINGULAR_CONDITION",
           "OUTLIER_STATION_RATIO", "ROBOT_EXACT_RATIO", "ROBOT_SIGMA_WARN", "calibrate_hand_eye"]

OUTLIER_STATION_RATIO = 4.0
#: Without robot_sigma, a joint RMS over this multiple of the single-view RMS is flagged: the
#: robot's reported poses are then less exact than the camera's own measurements.
ROBOT_EXACT_RATIO = 2.0
#: The station jackknife and the reported σ disagreeing by more than this factor is flagged.
JACKKNIFE_RATIO = 2.0
#: An estimated intrinsic (f, S_x, the centre) whose σ exceeds this fraction of its value is flagged.
ILL_DETERMINED_FRACTION = 0.05
#: An estimated f this many σ from the camera file's value is flagged.
FOCAL_SHIFT_SIGMAS = 3.0
#: A joint problem with an equilibrated condition number above this is flagged as near-singular
#: (above 1e14 it is refused).
NEAR_SINGULAR_CONDITION = 1e10
#: The robot-pose σ per axis (deg, mm) above which an estimated robot error is flagged as
#: implausible for an industrial arm (``robot_sigma_warn``): such arms repeat to 0.02-0.1 mm and
#: are accurate, uncalibrated, to a few tenths of a mm to about 1 mm and a few hundredths of a
#: degree. A cobot or a large arm may need more; the defaults flag what points to another cause.
ROBOT_SIGMA_WARN = (0.1, 1.0)


@dataclass
class Setup:
    """The checked input of :func:`calibrate_hand_eye`: the stations, the known mask pose (Y) or
    None, the set-up, the focal choice, and whether ``estimate`` was left to the default."""

    stations: list
    known: np.ndarray | None
    eye_in_hand: bool
    fix_focal: bool
    estimate: tuple
    default_estimate: bool


@dataclass
class Start:
    """The start of the joint fit (:mod:`calib.handeye.starts`): X0, Y0, the camera, and what the
    result reports of it."""

    X0: np.ndarray
    Y0: np.ndarray
    camera: Camera
    initialisation: str
    paper: dict | None = None
    candidates: dict | None = None
    groups: list | None = None
    auto_sx: bool = False


def calibrate_hand_eye(world_from_flange, views, camera: Camera, *, world_from_mask=None, flange_from_mask=None,
                       eye_to_hand: bool = False, fix_focal: bool | None = None, estimate=None,
                       robot_model: str = "auto", robot_sigma: tuple | None = None,
                       pixel_sigma: float | None = None, names: list | None = None,
                       cartesian_tol_deg: float = CARTESIAN_TOL_DEG, validation: bool = True,
                       robot_sigma_warn: tuple = ROBOT_SIGMA_WARN) -> HandEyeResult:
    """Hand-eye calibration from robot poses and mask views (module docstring).

    Parameters
    ----------
    world_from_flange : sequence of ndarray (4, 4)
        ʷ₆T at each station, mm (robot base = world).
    views : sequence of (points_mask (N_k, 3), pixels (N_k, 2))
        Mask points in the mask frame (mm) and their observed pixels at each station.
    camera : Camera
        Intrinsics; f is kept or estimated as ``fix_focal`` says.
    world_from_mask : ndarray (4, 4), optional
        Eye-in-hand: the known mask pose (paper mode). Estimated when omitted.
    flange_from_mask : ndarray (4, 4), optional
        Eye-to-hand: the known mask pose on the flange. Estimated when omitted.
    eye_to_hand : bool
        The camera is fixed and the mask is on the flange.
    fix_focal : bool, optional
        True: keep f from the camera; False: estimate it. Default (None): follow the camera
        (:meth:`calib.Camera.focal_is_calibrated`): an ``opencv`` camera matrix is a
        calibration and keeps f, a ``tsai`` file's ``focal_mm`` is a nominal start and f is
        estimated. ``"f"`` in ``estimate`` also frees it.
    estimate : iterable of str, optional
        Extra intrinsics for the joint refinement, among ``f``, ``sx``, ``center``,
        ``kappa1``, ``k1``, ``k2``. Default: ``sx`` when a Cartesian group forms a
        non-coplanar target and f is free (paper 2's application), else none.
    robot_model : {"auto", "exact", "estimated"}
        How the reported robot poses are treated when ``robot_sigma`` is not given.
        "auto" (default): the robot-pose error σ (rotation, position) is estimated from the
        data together with the pixel σ (REML, module notes); when it is significant, the
        robot-exact estimate is kept and its covariance is made robust to the errors shared
        within a station (the station-cluster sandwich with Bell and McCaffrey's correction,
        :func:`cluster_covariance`), which is what the station jackknife measures. "exact":
        the poses are exact and σ comes from the pixels alone. "estimated": a MAP fit that
        weighs the stations by the estimated σ. It predicts left-out stations better when
        the robot's errors are independent from station to station, but a real robot's
        errors are largely systematic (kinematics), and there its σ was found several times
        too small and its held-out prediction worse on real robots; a warning says when it
        predicts left-out stations worse than the robot-exact fit.
    robot_sigma : (float, float), optional
        Standard deviations of the robot's reported rotation (deg) and position (mm);
        given, the poses get corrections with this prior (overrides ``robot_model``).
    pixel_sigma : float, optional
        Pixel noise σ (px): weights pixels against the robot prior and scales the
        covariance. Default: estimated from the residuals.
    names : list of str, optional
        Station names for messages (e.g. image files).
    cartesian_tol_deg : float
        Flange rotations that agree to this angle make a pure-translation group.
    validation : bool
        Leave each station out in turn and predict it, and the station jackknife:
        ``result.validation``. "auto" always does when it finds robot errors. With more
        than LOO_REFIT_MAX_STATIONS stations each left-out solution is one Gauss–Newton step
        from the full fit, else two (the same as full refits to well below their spread).
    robot_sigma_warn : (float, float)
        Robot-pose σ per axis (deg, mm) above which robot errors found in the data are flagged
        as more than the robot's class makes plausible, with their likely causes (default
        ROBOT_SIGMA_WARN, an industrial arm: 0.1 deg, 1 mm).

    Returns
    -------
    HandEyeResult

    Raises
    ------
    InputError
        Mismatched lengths, bad shapes or transforms, a mask pose of the wrong kind.
    DegenerateConfigurationError
        Too few stations, stations without enough rotation when the mask pose is
        unknown, or a singular joint problem (with its condition number).
    """
    options = check_options(robot_model, robot_sigma, pixel_sigma, validation)
    robot_sigma_warn = check_array(robot_sigma_warn, "robot_sigma_warn", (2,))
    if not np.all(robot_sigma_warn > 0):
        raise InputError(f"`robot_sigma_warn` must be two positive numbers (deg, mm), got {robot_sigma_warn.tolist()}")
    setup = _check_inputs(world_from_flange, views, camera, world_from_mask, flange_from_mask, eye_to_hand,
                          fix_focal, estimate, names)
    warnings = []
    start = _start(setup, camera, cartesian_tol_deg, warnings)
    warnings += robot_units_warning([s.B for s in setup.stations], [s.camera_from_mask for s in setup.stations],
                                    setup.eye_in_hand)
    problem = JointProblem(setup.stations, CameraSensor(start.camera), start.X0, start.Y0, setup.known is not None,
                           _estimated_intrinsics(setup, start))
    fit = refine(problem, options)
    valid = validation_summary(fit, setup.eye_in_hand)
    rows = _station_rows(fit, setup.stations)
    warnings += _fit_warnings(fit, valid, rows, setup.stations, camera, options)
    warnings += _plausibility_warnings(fit, valid, robot_sigma_warn)
    return _report(setup, start, fit, valid, rows, warnings)


def check_options(robot_model, robot_sigma, pixel_sigma, validation) -> RefineOptions:
    """The robot model's arguments of :func:`calibrate_hand_eye` (and of the rig's), checked."""
    if robot_model not in ROBOT_MODELS:
        raise InputError(f"`robot_model` must be one of {', '.join(ROBOT_MODELS)}, got {robot_model!r}")
    if robot_sigma is not None:
        robot_sigma = check_array(robot_sigma, "robot_sigma", (2,))
        if np.any(robot_sigma <= 0):
            raise InputError(f"`robot_sigma` must be two positive numbers (deg, mm), got {robot_sigma.tolist()}")
    if pixel_sigma is not None and not pixel_sigma > 0:
        raise InputError(f"`pixel_sigma` must be > 0 px, got {pixel_sigma!r}")
    return RefineOptions(robot_model, robot_sigma, pixel_sigma, validation)


def _check_inputs(world_from_flange, views, camera, world_from_mask, flange_from_mask, eye_to_hand, fix_focal,
                  estimate, names) -> Setup:
    """The stations, the known mask pose and the focal choice (:func:`calib.extrinsics.pose.focal_choice`)."""
    default_estimate = estimate is None
    fix_focal, estimate = focal_choice(camera, fix_focal, estimate)
    B = list(world_from_flange)
    V = list(views)
    if len(B) != len(V):
        raise InputError(f"Expected one world_from_flange per view, got {len(B)} poses and {len(V)} views")
    if not V:
        raise DegenerateConfigurationError("no stations: hand-eye calibration needs at least 1 station with the "
                                           "mask pose known, 3 without")
    names = [str(n) for n in names] if names is not None else [f"#{k}" for k in range(len(V))]
    if len(names) != len(V):
        raise InputError(f"Expected {len(V)} station names, got {len(names)}")
    if eye_to_hand and world_from_mask is not None:
        raise InputError("eye-to-hand: the mask is on the flange, so give `flange_from_mask`, not `world_from_mask`")
    if not eye_to_hand and flange_from_mask is not None:
        raise InputError("eye-in-hand: the mask is fixed in the world, so give `world_from_mask`, not "
                         "`flange_from_mask`")
    known = world_from_mask if not eye_to_hand else flange_from_mask
    if known is not None:
        known = check_transform(known, "world_from_mask" if not eye_to_hand else "flange_from_mask")
    if fix_focal and camera.focal_mm is None:
        raise InputError("fix_focal needs the camera's focal_mm")
    stations = [_station(k, T, view, names[k], eye_to_hand) for k, (T, view) in enumerate(zip(B, V))]
    return Setup(stations, known, not eye_to_hand, fix_focal, estimate, default_estimate)


def _station(k, T, view, name, eye_to_hand) -> Station:
    """Station k from its robot pose T and its view (points_mask, pixels), checked."""
    T = check_transform(T, f"world_from_flange[{k}]")
    try:
        p, uv = view
    except (TypeError, ValueError):
        raise InputError(f"Expected views[{k}] to be a pair (points_mask, pixels)") from None
    p = check_array(p, f"views[{k}] points_mask", (None, 3))
    uv = check_array(uv, f"views[{k}] pixels", (None, 2))
    if len(p) != len(uv):
        raise InputError(f"views[{k}] ({name}): {len(p)} mask points but {len(uv)} pixels")
    if len(p) < 4:
        raise DegenerateConfigurationError(f"station {name}: {len(p)} points; a station needs at least 4")
    return Station(name, p, uv, T, T if eye_to_hand else invert_transform(T), not eye_to_hand)


def _start(setup: Setup, camera: Camera, cartesian_tol_deg: float, warnings: list) -> Start:
    """The joint fit's start: paper mode (the mask pose known) or OpenCV's solvers (:mod:`calib.handeye.starts`)."""
    stations = setup.stations
    if setup.known is None:
        camera = single_view_poses(stations, camera, setup.fix_focal, warnings)
        X0, Y0, candidates, initialisation = unknown_mask_start(stations, CameraSensor(camera), warnings)
        return Start(X0, Y0, camera, initialisation, None, candidates, [])
    groups = cartesian_groups(stations, cartesian_tol_deg)
    X0, camera, paper, used, auto_sx = known_mask_start(stations, camera, setup.known, setup.eye_in_hand, groups,
                                                        setup.fix_focal, warnings)
    initialisation = ("cartesian" if used else "eq18-mean") if setup.eye_in_hand else "stacked"
    return Start(X0, setup.known, camera, initialisation, paper, {}, used, auto_sx)


def _estimated_intrinsics(setup: Setup, start: Start) -> tuple:
    """The intrinsics the joint fit estimates: ``estimate`` (default: S_x when a Cartesian group
    formed a non-coplanar target and f is free, paper 2's application), and f unless fixed."""
    estimate = setup.estimate
    if setup.default_estimate:
        estimate = ("sx",) if start.auto_sx and not setup.fix_focal else ()
    return tuple(parameter_names(setup.fix_focal, check_estimate(estimate, start.camera))[6:])


def _station_rows(fit: HandEyeFit, stations: list) -> list:
    """``HandEyeResult.stations``: each station's residuals, pose through the chain and robot correction."""
    rows = []
    for k, (s, r) in enumerate(zip(stations, fit.joint.residuals)):
        row = {"station": k, "name": s.name, "n_points": len(s.uv), "rms_px": rms_px(r),
               "max_px": float(np.linalg.norm(r, axis=1).max()), "camera_from_mask": fit.joint.camera_from_mask[k]}
        if fit.joint.robot is not None:
            row["robot_correction_deg"] = float(np.degrees(np.linalg.norm(fit.joint.robot[k][:3])))
            row["robot_correction_mm"] = float(np.linalg.norm(fit.joint.robot[k][3:]))
        rows.append(row)
    return rows


def _report(setup: Setup, start: Start, fit: HandEyeFit, valid: dict, rows: list, warnings: list) -> HandEyeResult:
    """The :class:`HandEyeResult` of a refined fit."""
    X, Y, camera, eye_in_hand = fit.joint.X, fit.joint.Y, fit.joint.sensor.camera, setup.eye_in_hand
    all_r = np.concatenate(fit.joint.residuals)
    return HandEyeResult(
        eye_in_hand=eye_in_hand,
        flange_from_camera=X if eye_in_hand else None, world_from_mask=Y if eye_in_hand else None,
        world_from_camera=None if eye_in_hand else X, flange_from_mask=None if eye_in_hand else Y,
        camera=camera, focal_length=float(camera.focal_mm), sx=float(camera.sx), rms_px=rms_px(all_r),
        n_points=int(len(all_r)), stations=rows, mask_known=setup.known is not None,
        initialisation=start.initialisation, cartesian_groups=start.groups, paper=start.paper,
        candidates=start.candidates, uncertainty=fit.uncertainty, warnings=warnings,
        residuals_px=fit.joint.residuals,
        robot_exact_rms_px=fit.robot_exact_rms if fit.joint.robot is not None else None,
        robot_model=fit.kind, validation=valid)


def _fit_warnings(fit: HandEyeFit, valid: dict, rows: list, stations: list, camera_file: Camera,
                  options: RefineOptions) -> list:
    """The joint fit against the single views, the quality of the estimate, outlier stations."""
    out = []
    rms = rms_px(np.concatenate(fit.joint.residuals))
    single = [rms_px(station_residuals(fit.joint.sensor, s.camera_from_mask, s)) for s in stations
              if s.camera_from_mask is not None]
    if fit.kind == "exact" and single and rms > ROBOT_EXACT_RATIO * float(np.median(single)) + 0.05:
        out.append(f"the joint fit's rms {rms:.3g} px is over {ROBOT_EXACT_RATIO:g}× the median single-view rms "
                   f"{np.median(single):.3g} px: the robot poses and the camera model disagree at this level; "
                   "check the poses' units and accuracy and the intrinsics (e.g. free f or distortion)" +
                   ("" if options.robot_model == "auto" else
                    ", or let calib estimate the robot-pose errors (the default robot_model='auto')"))
    out += _quality_warnings(fit, valid, camera_file, stations[0].eye_in_hand) + _auto_guard_warnings(fit)
    med = float(np.median([r["rms_px"] for r in rows]))
    for r in rows:
        if len(rows) >= 3 and r["rms_px"] > OUTLIER_STATION_RATIO * max(med, 0.05):
            out.append(f"station {r['name']}: rms {r['rms_px']:.3g} px is over {OUTLIER_STATION_RATIO:g}× the "
                       f"median {med:.3g} px: check its robot pose and detection")
    return out


def _auto_guard_warnings(fit: HandEyeFit) -> list:
    """The outcome's guard of the "auto" robot model: the estimate it kept predicts left-out stations'
    pixels far worse (AUTO_GUARD_RATIO) than the one it set aside, against what its checks found."""
    checks = fit.components.get("auto_checks") or {}
    if checks.get("guard_ratio", 1.0) <= AUTO_GUARD_RATIO:
        return []
    kept, other = ("the robot-error model's MAP", "the robot-exact estimate") if fit.kind == "estimated" else \
        ("the robot-exact estimate", "the robot-error model's MAP")
    return [f"the robot model was chosen against the held-out check: {kept} predicts left-out stations with an "
            f"rms {checks['guard_ratio']:.3g}x that of {other} (structure p {checks['structure_p']:.3g}, "
            f"disagreement {checks['disagreement']:.3g}); compare both robot models' results before trusting "
            "either, and report the data set if you can"]


def _plausibility_warnings(fit: HandEyeFit, valid: dict, limits) -> list:
    """Robot errors found in the data (the likelihood-ratio test) above ``limits`` (deg, mm per axis):
    more than the robot's class makes plausible, so most likely another cause. An estimate at its
    bound (``valid["at_bound"]``) is said as one ("> 5 deg")."""
    c, bound = fit.components, valid.get("at_bound") or {}
    if c["lr"] <= ROBOT_LR_THRESHOLD or (c["rotation_deg"] <= limits[0] and c["position_mm"] <= limits[1]):
        return []
    deg, mm = (sigma_text(c[k], unit, bound.get(k)) for k, unit in (("rotation_deg", "deg"), ("position_mm", "mm")))
    return [f"the robot's reported poses are off by an estimated σ of {deg} and "
            f"{mm} per axis, more than a robot of this class should be (the "
            f"robot_sigma_warn limits {limits[0]:g} deg, {limits[1]:g} mm): check the timing of poses and images "
            "(the robot still moving, a pose recorded before or after its image, rows matched to the wrong "
            "images), the units of the poses and their rotation form, the robot's own calibration (its "
            "kinematic model), and that the camera and the mask are firmly mounted"]


def _quality_warnings(fit: HandEyeFit, valid: dict, camera_file: Camera, eye_in_hand: bool) -> list:
    """Ill-determined intrinsics, a near-singular system, f far from the file's, σ against the jackknife."""
    out, unc, cam = [], fit.uncertainty, fit.joint.sensor.camera
    values = {"focal_length": ("f", cam.focal_mm), "sx": ("S_x", cam.sx), "cx": ("the centre's cx", cam.cx),
              "cy": ("the centre's cy", cam.cy)}
    for key, (what, value) in values.items():
        if key in unc and value and unc[key] > ILL_DETERMINED_FRACTION * abs(value):
            out.append(f"{what} is ill-determined: σ {unc[key]:.3g} is {100 * unc[key] / abs(value):.3g}% of its "
                       f"value {value:.6g}; keep it fixed or add stations that tilt the mask more")
    if fit.joint.condition_number > NEAR_SINGULAR_CONDITION:
        out.append(f"the joint problem is near-singular (condition number {fit.joint.condition_number:.3g}): some "
                   "parameters are barely determined; add tilted stations or estimate fewer intrinsics")
    if "focal_length" in unc and camera_file.focal_mm is not None and unc["focal_length"] > 0:
        z = (cam.focal_mm - camera_file.focal_mm) / unc["focal_length"]
        if abs(z) > FOCAL_SHIFT_SIGMAS:
            out.append(f"f moved from the camera file's {camera_file.focal_mm:.6g} to {cam.focal_mm:.6g} "
                       f"({100 * (cam.focal_mm / camera_file.focal_mm - 1):+.2g}%, {z:+.1f}σ): the free f is "
                       "absorbing another error (robot poses, distortion); with a calibrated camera keep f "
                       "(fix_focal=True)")
    ratio = valid.get("jackknife_ratio")
    if ratio:
        name = "flange_from_camera" if eye_in_hand else "world_from_camera"
        for k, what in (("rotation_deg", "rotation"), ("position_mm", "position")):
            q = ratio[name][k]
            if not 1 / JACKKNIFE_RATIO <= q <= JACKKNIFE_RATIO:
                out.append(f"{name} {what}: the spread over left-out stations (jackknife) is {q:.2g}× the reported "
                           "σ: the error model does not describe these stations; trust the jackknife figure "
                           "(result.validation['jackknife'])")
    ex, mo = valid.get("loo_robot_exact"), valid.get("loo")
    if fit.kind in ("estimated", "given") and ex and mo and mo["rms_px"] > ex["rms_px"]:
        out.append(f"the robot-pose error model ({fit.kind}) predicts left-out stations worse than taking the "
                   f"robot poses as exact ({mo['rms_px']:.3g} px against {ex['rms_px']:.3g} px rms): it overfits "
                   "the stations; the default robot_model='auto' keeps the robot-exact estimate")
    return out
