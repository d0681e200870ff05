"""A rig of cameras on a robot: flange_from_rig (eye-in-hand) or world_from_rig (eye-to-hand) in one
joint fit over every camera's pixels.

At station k the robot reports ``B_k`` (world_from_flange) and any subset of the rig's cameras
sees the mask. Each camera c projects through its fixed camera_from_rig ``C_c`` and intrinsics
(both from ``calib rig``), so camera c's view of station k is ``C_c @ rig_from_mask_k`` with

- eye-in-hand: ``rig_from_mask_k = inv(X) @ inv(B_k) @ Y``, X = flange_from_rig, Y = world_from_mask;
- eye-to-hand: ``rig_from_mask_k = inv(X) @ B_k @ Y``, X = world_from_rig, Y = flange_from_mask:

the single-camera chain of :mod:`calib.handeye.solver` with the rig as the sensor. The fit is
that chain's (:mod:`calib.handeye.model`, :func:`calib.handeye.refine.refine`): one station is
one robot pose, its robot-pose correction (robot_model "estimated", or a given σ) shared by
all of its cameras, its station-cluster covariance and its leave-one-station-out validation
over all its cameras' pixels. Each camera's flange_from_camera = flange_from_rig @ rig_from_camera
(world_from_camera eye-to-hand) follows, with the σ of the hand-eye part (rig_from_camera is held).

The start: each station's rig_from_mask from all its cameras (:func:`calib.handeye.rig_model.rig_pose`),
then eq 18 (the mask pose known) or OpenCV's hand-eye solvers (unknown), as for one camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.points import rms_px
from ..checks import check_array, check_transform
from ..errors import CalibrationError, DegenerateConfigurationError, InputError
from ..io import robot_units_warning
from ..transforms import invert_transform, mean_transform, skew
from .model import JointProblem, Station
from .refine import refine
from .result import ROBOT_MODEL_WORDS, pose_summary, sigma_text
from .rig_model import RigCameras, rig_pose
from .solver import (
    JACKKNIFE_RATIO,
    NEAR_SINGULAR_CONDITION,
    OUTLIER_STATION_RATIO,
    ROBOT_SIGMA_WARN,
    check_options,
)
from .starts import unknown_mask_start
from .uncertainty import ROBOT_LR_THRESHOLD
from .validation import validation_summary

__all__ = ["RigHandEyeResult", "calibrate_rig_hand_eye"]


def calibrate_rig_hand_eye(world_from_flange, views, rig: RigCameras, *, world_from_mask=None,
                           flange_from_mask=None, eye_to_hand: bool = False, robot_model: str = "auto",
                           robot_sigma=None, pixel_sigma: float | None = None, names: list | None = None,
                           validation: bool = True, robot_sigma_warn=ROBOT_SIGMA_WARN) -> RigHandEyeResult:
    """Hand-eye calibration of a rig of cameras (module docstring).

    Parameters
    ----------
    world_from_flange : sequence of ndarray (4, 4)
        The robot's reported pose at each station, mm.
    views : sequence of dict
        Per station: camera name -> (points_mask (N, 3) mm, pixels (N, 2)), the cameras that saw
        the mask there (any subset of the rig's, at least one).
    rig : RigCameras
        The rig (:func:`calib.handeye.rig_model.load_rig_cameras` of a ``calib rig --json`` result,
        or :meth:`RigCameras.from_rig_result`); its intrinsics and camera_from_rig are held.
    world_from_mask, flange_from_mask, eye_to_hand, robot_model, robot_sigma, pixel_sigma, names,
    validation, robot_sigma_warn
        As for :func:`calib.calibrate_hand_eye`.

    Returns
    -------
    RigHandEyeResult

    Raises
    ------
    InputError
        Mismatched lengths, a camera not in the rig, bad shapes or transforms.
    DegenerateConfigurationError
        A station seen by no camera, too few stations, a singular problem.
    """
    options = check_options(robot_model, robot_sigma, pixel_sigma, validation)
    limits = check_array(robot_sigma_warn, "robot_sigma_warn", (2,))
    if not np.all(limits > 0):
        raise InputError(f"`robot_sigma_warn` must be two positive numbers (deg, mm), got {limits.tolist()}")
    if not isinstance(rig, RigCameras):
        raise InputError(f"`rig` must be a RigCameras (load_rig_cameras of a calib rig result), got "
                         f"{type(rig).__name__}")
    B, V = list(world_from_flange), list(views)
    if len(B) != len(V):
        raise InputError(f"Expected one world_from_flange per station, got {len(B)} poses and {len(V)} views")
    names = [str(n) for n in names] if names is not None else [f"#{k}" for k in range(len(V))]
    if len(names) != len(V):
        raise InputError(f"Expected {len(V)} station names, got {len(names)}")
    if not V:
        raise DegenerateConfigurationError("no stations: hand-eye calibration needs at least 1 station with the "
                                           "mask pose known, 3 without")
    known = flange_from_mask if eye_to_hand else world_from_mask
    if (world_from_mask if eye_to_hand else flange_from_mask) is not None:
        raise InputError("eye-to-hand takes `flange_from_mask`, eye-in-hand `world_from_mask`")
    if known is not None:
        known = check_transform(known, "flange_from_mask" if eye_to_hand else "world_from_mask")
    stations = [rig_station(k, T, v, names[k], rig, eye_to_hand) for k, (T, v) in enumerate(zip(B, V))]
    warnings = []
    X0, Y0, initialisation, candidates, paper = _start(stations, rig, known, warnings)
    warnings += robot_units_warning([s.B for s in stations], [s.camera_from_mask for s in stations],
                                    not eye_to_hand)
    problem = JointProblem(stations, rig, X0, Y0, known is not None, ())
    fit = refine(problem, options)
    valid = validation_summary(fit, not eye_to_hand)
    result = RigHandEyeResult(not eye_to_hand, fit.joint.X, fit.joint.Y, rig, _rows(fit, stations, rig),
                              known is not None, initialisation, candidates, paper, fit.uncertainty, valid,
                              fit.kind, residuals_px=fit.joint.residuals,
                              robot_exact_rms_px=fit.robot_exact_rms if fit.joint.robot is not None else None,
                              camera_index=[s.camera_index for s in stations])
    result.warnings = warnings + _warnings(result, fit, limits)
    return result


def rig_station(k: int, T, view, name: str, rig: RigCameras, eye_to_hand: bool) -> Station:
    """Station k of a rig: its robot pose T and its cameras' views (camera name -> (points_mask,
    pixels)), checked, the points in the rig's camera order, and its start rig_from_mask."""
    T = check_transform(T, f"world_from_flange[{k}]")
    if not isinstance(view, dict):
        raise InputError(f"views[{k}] ({name}): expected a mapping camera name -> (points_mask, pixels)")
    for c in view:
        if c not in rig.names:
            raise InputError(f"views[{k}] ({name}): camera {c!r} is not in the rig (its cameras: "
                             f"{', '.join(rig.names)})")
    p, uv, which = [], [], []
    for c, cname in enumerate(rig.names):
        if cname not in view:
            continue
        try:
            pc, uc = view[cname]
        except (TypeError, ValueError):
            raise InputError(f"views[{k}][{cname!r}] ({name}): expected a pair (points_mask, pixels)") from None
        pc = check_array(pc, f"views[{k}][{cname!r}] points_mask", (None, 3))
        uc = check_array(uc, f"views[{k}][{cname!r}] pixels", (None, 2))
        if len(pc) != len(uc):
            raise InputError(f"views[{k}] ({name}), camera {cname}: {len(pc)} mask points but {len(uc)} pixels")
        if len(pc) < 4:
            raise DegenerateConfigurationError(f"station {name}, camera {cname}: {len(pc)} points; a view needs "
                                               "at least 4")
        p.append(pc)
        uv.append(uc)
        which.append(np.full(len(pc), c))
    if not p:
        raise DegenerateConfigurationError(f"station {name}: seen by no camera of the rig ({', '.join(rig.names)})")
    s = Station(name, np.concatenate(p), np.concatenate(uv), T, T if eye_to_hand else invert_transform(T),
                not eye_to_hand, camera_index=np.concatenate(which))
    try:
        s.camera_from_mask = rig_pose(rig, s.p_mask, s.uv, s.camera_index)
    except CalibrationError as exc:
        raise DegenerateConfigurationError(f"station {name}: {exc}") from None
    s.single_view_camera = rig
    return s


def _start(stations: list, rig: RigCameras, known, warnings: list) -> tuple:
    """(X0, Y0, initialisation, candidates, paper): eq 18's mean over the stations with the mask pose
    known, else OpenCV's hand-eye solvers on the stations' rig poses."""
    if known is None:
        X0, Y0, candidates, initialisation = unknown_mask_start(stations, rig, warnings)
        return X0, Y0, initialisation, candidates, None
    X0, spread = mean_transform([s.A @ known @ invert_transform(s.camera_from_mask) for s in stations])
    return X0, known, "eq18-mean", {}, {"transform": X0, "spread": spread}


def _rows(fit, stations: list, rig: RigCameras) -> list:
    """Per station: its residuals (all cameras and each), its cameras, rig_from_mask, robot correction."""
    rows = []
    for k, (s, r) in enumerate(zip(stations, fit.joint.residuals)):
        seen = [c for c in range(len(rig.names)) if np.any(s.camera_index == c)]
        row = {"station": k, "name": s.name, "n_points": len(s.uv), "rms_px": rms_px(r),
               "max_px": float(np.linalg.norm(r, axis=1).max()), "cameras": [rig.names[c] for c in seen],
               "camera_rms_px": {rig.names[c]: rms_px(r[s.camera_index == c]) for c in seen},
               "rig_from_mask": fit.joint.camera_from_mask[k]}
        if fit.joint.robot is not None:
            row["robot_correction_deg"] = float(np.degrees(np.linalg.norm(fit.joint.robot[k][:3])))
            row["robot_correction_mm"] = float(np.linalg.norm(fit.joint.robot[k][3:]))
        rows.append(row)
    return rows


def _warnings(result: RigHandEyeResult, fit, limits) -> list:
    """Outlier stations, a near-singular problem, σ against the jackknife, implausible robot errors,
    cameras that saw no station."""
    out = []
    med = float(np.median([r["rms_px"] for r in result.stations]))
    for r in result.stations:
        if len(result.stations) >= 3 and r["rms_px"] > OUTLIER_STATION_RATIO * max(med, 0.05):
            out.append(f"station {r['name']}: rms {r['rms_px']:.3g} px is over {OUTLIER_STATION_RATIO:g}× the "
                       f"median {med:.3g} px: check its robot pose and detections")
    if fit.joint.condition_number > NEAR_SINGULAR_CONDITION:
        out.append(f"the joint problem is near-singular (condition number {fit.joint.condition_number:.3g}): add "
                   "tilted stations")
    ratio = (result.validation.get("jackknife_ratio") or {}).get(result.x_name)
    for key, what in (("rotation_deg", "rotation"), ("position_mm", "position")):
        if ratio and not 1 / JACKKNIFE_RATIO <= ratio[key] <= JACKKNIFE_RATIO:
            out.append(f"{result.x_name} {what}: the spread over left-out stations (jackknife) is {ratio[key]:.2g}× "
                       "the reported σ: the error model does not describe these stations; trust the jackknife")
    c = fit.components
    if c["lr"] > ROBOT_LR_THRESHOLD and (c["rotation_deg"] > limits[0] or c["position_mm"] > limits[1]):
        out.append(f"the robot's reported poses are off by an estimated σ of {c['rotation_deg']:.3g} deg and "
                   f"{c['position_mm']:.3g} mm per axis, more than the limits {limits[0]:g} deg, {limits[1]:g} mm: "
                   "check the timing of poses and images, their units and rotation form, the robot's calibration, "
                   "and that the rig and the mask are firmly mounted")
    for cam in result.cameras():
        if cam["n_stations"] == 0:
            out.append(f"camera {cam['name']} of the rig saw no station: its pose follows from the rig alone")
    return out


def _renamed(obj, old: str, new: str):
    """``obj`` (dicts, lists) with the dict keys ``old`` and strings ``old.…`` renamed to ``new``."""
    if isinstance(obj, dict):
        return {(new if k == old else k): _renamed(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_renamed(v, old, new) for v in obj]
    if isinstance(obj, str) and obj.startswith(old + "."):
        return new + obj[len(old):]
    return obj


@dataclass
class RigHandEyeResult:
    """Outcome of :func:`calibrate_rig_hand_eye`.

    Attributes
    ----------
    eye_in_hand : bool
    hand_eye : ndarray (4, 4)
        flange_from_rig (eye-in-hand) or world_from_rig (eye-to-hand), mm.
    mask_pose : ndarray (4, 4)
        world_from_mask (eye-in-hand) or flange_from_mask (eye-to-hand), given or estimated, mm.
    rig : RigCameras
    stations : list of dict
        Per station: ``station``, ``name``, ``n_points``, ``rms_px``, ``max_px``, ``cameras`` (the
        cameras that saw it), ``camera_rms_px`` (per camera), ``rig_from_mask`` (through the chain),
        and with robot corrections ``robot_correction_deg`` / ``_mm``.
    mask_known : bool
    initialisation : str
        "eq18-mean" or "cv2.<METHOD>".
    candidates : dict
        Mask pose unknown: each OpenCV initialiser's pixel rms, or why it failed.
    paper : dict or None
        Mask pose known: the eq-18 mean before the joint fit and the stations' spread about it.
    uncertainty : dict
        As :attr:`calib.handeye.HandEyeResult.uncertainty`, the hand-eye transform named
        flange_from_rig / world_from_rig (its σ: the station-cluster one when robot errors are found).
    validation : dict
        As :attr:`calib.handeye.HandEyeResult.validation` (leave one station out, all its cameras'
        pixels; the jackknife), the transform named as in ``uncertainty``.
    robot_model : str
        "exact", "exact+robot", "estimated" or "given" (:attr:`calib.handeye.HandEyeResult.robot_model`).
    warnings : list of str
    residuals_px : list of ndarray (N_k, 2)
    robot_exact_rms_px : float or None
    camera_index : list of ndarray (N_k,)
        Each station's points' cameras (indices into ``rig.names``), the rows of ``residuals_px``.
    """

    eye_in_hand: bool
    hand_eye: np.ndarray
    mask_pose: np.ndarray
    rig: RigCameras
    stations: list
    mask_known: bool
    initialisation: str
    candidates: dict
    paper: dict | None
    uncertainty: dict
    validation: dict
    robot_model: str
    warnings: list = field(default_factory=list)
    residuals_px: list = field(default_factory=list, repr=False)
    robot_exact_rms_px: float | None = None
    camera_index: list = field(default_factory=list, repr=False)

    def __post_init__(self):
        joint = "flange_from_camera" if self.eye_in_hand else "world_from_camera"
        self.uncertainty = _renamed(self.uncertainty, joint, self.x_name)
        self.validation = _renamed(self.validation, joint, self.x_name)

    @property
    def x_name(self) -> str:
        """"flange_from_rig" (eye-in-hand) or "world_from_rig" (eye-to-hand)."""
        return "flange_from_rig" if self.eye_in_hand else "world_from_rig"

    @property
    def y_name(self) -> str:
        return "world_from_mask" if self.eye_in_hand else "flange_from_mask"

    @property
    def camera_name(self) -> str:
        """"flange_from_camera" or "world_from_camera": each camera's hand-eye transform."""
        return "flange_from_camera" if self.eye_in_hand else "world_from_camera"

    @property
    def rms_px(self) -> float:
        return rms_px(np.concatenate(self.residuals_px))

    @property
    def n_points(self) -> int:
        return int(sum(len(r) for r in self.residuals_px))

    def camera_hand_eye(self, c: int) -> np.ndarray:
        """Camera c's flange_from_camera (eye-in-hand) or world_from_camera (eye-to-hand), (4, 4) mm."""
        return self.hand_eye @ self.rig.rig_from_camera(c)

    def camera_sigma(self, c: int) -> dict | None:
        """σ (``rotation_deg``, ``position_mm`` per axis) of camera c's hand-eye transform from the
        covariance of the rig's (rig_from_camera held): X_c = X T_c takes X's left rotation increment ω
        and translation τ to ``(ω, τ − [R t_c]× ω)``."""
        cov = (self.uncertainty.get("covariance") or {}).get("matrix")
        if cov is None:
            return None
        t_c = self.hand_eye[:3, :3] @ self.rig.rig_from_camera(c)[:3, 3]
        J = np.eye(6)
        J[3:, :3] = -skew(t_c)
        sd = np.sqrt(np.maximum(np.diag(J @ np.asarray(cov)[:6, :6] @ J.T), 0.0))
        return {"rotation_deg": np.degrees(sd[:3]).tolist(), "position_mm": sd[3:].tolist()}

    def cameras(self) -> list:
        """Per camera: ``name``, ``rig_from_camera``, its hand-eye transform and σ, its stations,
        points and rms px."""
        out = []
        for c, name in enumerate(self.rig.names):
            r = [res[which == c] for res, which in zip(self.residuals_px, self.camera_index) if np.any(which == c)]
            out.append({"name": name, "rig_from_camera": self.rig.rig_from_camera(c).tolist(),
                        self.camera_name: self.camera_hand_eye(c).tolist(), "uncertainty": self.camera_sigma(c),
                        "n_stations": len(r), "n_points": int(sum(len(x) for x in r)),
                        "rms_px": rms_px(np.concatenate(r)) if r else None})
        return out

    def summary(self) -> str:
        """Human-readable report: the rig's hand-eye transform with its σ and jackknife, the fit, the
        robot model, the validation, each camera's hand-eye transform, the stations."""
        s, X = pose_summary(self.hand_eye), self.x_name
        e, t = s["euler_zyx_deg"], s["translation_mm"]
        lines = [f"{'eye-in-hand' if self.eye_in_hand else 'eye-to-hand'} rig of {len(self.rig.names)} cameras "
                 f"({', '.join(self.rig.names)}), {len(self.stations)} stations, {self.n_points} points; mask pose "
                 f"{'known' if self.mask_known else 'estimated'}; start: {self.initialisation}", f"{X} ="]
        lines += ["  " + " ".join(f"{v:12.6f}" for v in row) for row in self.hand_eye]
        lines.append(f"  translation mm ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}); z-y-x Euler deg tilt {e['tilt']:.4f} "
                     f"swing {e['swing']:.4f} spin {e['spin']:.4f}")
        u = self.uncertainty.get(X)
        if u:
            which = "station-cluster" if self.robot_model == "exact+robot" else "from the pixels and the error model"
            lines.append(f"  std ({which}): rotation deg " + ", ".join(f"{v:.4f}" for v in u["rotation_deg"]) +
                         "; position mm " + ", ".join(f"{v:.3f}" for v in u["position_mm"]))
        v = self.validation or {}
        jk = (v.get("jackknife") or {}).get(X)
        if jk:
            q = v["jackknife_ratio"][X]
            lines.append("  jackknife over stations: rotation deg " + ", ".join(f"{x:.4f}" for x in jk["rotation_deg"])
                         + "; position mm " + ", ".join(f"{x:.3f}" for x in jk["position_mm"])
                         + f" ({q['rotation_deg']:.2g}× and {q['position_mm']:.2g}× the std)")
        lines.append(f"fit: rms {self.rms_px:.4g} px over all {self.n_points} points of every camera")
        if v.get("robot_sigma"):
            rs, b = v["robot_sigma"], v.get("at_bound") or {}
            px = sigma_text(v["pixel_sigma_px"], "px", b.get("pixel_sigma_px"))
            lines.append(f"noise (REML): pixel σ {px} per axis; robot-pose σ per axis "
                         f"{sigma_text(rs['rotation_deg'], 'deg', b.get('rotation_deg'))}, "
                         f"{sigma_text(rs['position_mm'], 'mm', b.get('position_mm'))}")
            lines.append(f"robot model: {ROBOT_MODEL_WORDS[self.robot_model]}")
        if v.get("sentence"):
            lines.append(f"validation: {v['sentence']}")
        if not self.mask_known:
            lines.append(f"{self.y_name} (estimated): translation mm "
                         + ", ".join(f"{x:.3f}" for x in self.mask_pose[:3, 3]))
        for cam in self.cameras():
            tc, sd = np.asarray(cam[self.camera_name])[:3, 3], cam["uncertainty"]
            text = f"camera {cam['name']}: {self.camera_name} translation mm ({tc[0]:.3f}, {tc[1]:.3f}, {tc[2]:.3f})"
            if sd:
                text += " ± (" + ", ".join(f"{x:.3g}" for x in sd["position_mm"]) + ")"
            rms = "-" if cam["rms_px"] is None else f"{cam['rms_px']:.4g}"
            lines.append(text + f"; {cam['n_stations']} stations, rms {rms} px")
        lines.append("station  rms px  max px  points  cameras  name")
        for st in self.stations:
            lines.append(f"{st['station']:7d} {st['rms_px']:7.3f} {st['max_px']:7.3f} {st['n_points']:7d}  "
                         f"{','.join(st['cameras'])}  {st['name']}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready form (docs/rig.md, "A rig on a robot")."""
        def T(m):
            return np.asarray(m).tolist()

        pose = pose_summary(self.hand_eye)
        out = {"eye_in_hand": self.eye_in_hand, self.x_name: T(self.hand_eye), self.y_name: T(self.mask_pose),
               "hand_eye": {"transform": T(self.hand_eye), **pose}, "reference": self.rig.reference,
               "cameras": self.cameras(), "rms_px": self.rms_px, "n_points": self.n_points,
               "n_stations": len(self.stations), "mask_known": self.mask_known,
               "initialisation": self.initialisation,
               "stations": [{k: (T(v) if isinstance(v, np.ndarray) else v) for k, v in s.items()}
                            for s in self.stations],
               "uncertainty": self.uncertainty, "robot_model": self.robot_model, "validation": self.validation,
               "robot_exact_rms_px": self.robot_exact_rms_px, "warnings": list(self.warnings)}
        if self.paper is not None:
            out["paper"] = {"transform": T(self.paper["transform"]), "spread": self.paper["spread"]}
        if self.candidates:
            out["candidates"] = self.candidates
        return out
