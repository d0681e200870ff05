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

Steps of :func:`calibrate_hand_eye`:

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

Jacobian: poses are carried with their derivatives (:class:`_Pose`) as left rotation
increments ``δR = [φ]× R`` and translation increments ``δt``, through products and
inverses; the projection's derivative is :mod:`calib.refine`'s analytic one at a zero
rotation vector on pre-rotated points, so no rotation-vector Jacobian is singular at
180° (a camera looking down at a mask on a table sits near there).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from ..camera.model import Camera
from ..checks import check_array, check_transform
from ..errors import CalibrationError, DegenerateConfigurationError, InputError
from ..extrinsics.refine import ProjectionModel, check_estimate, parameter_names
from ..extrinsics.solve import reprojection_residuals, rms_px, solve_extrinsics
from ..transforms import (
    apply_transform,
    euler_zyx_from_matrix,
    invert_transform,
    left_jacobian_so3,
    make_transform,
    matrix_from_rvec,
    mean_transform,
    quaternion_from_transform,
    rotation_angle_deg,
    rvec_from_matrix,
    skew,
)

#: OpenCV's AX = XB solvers, tried in this order.
HAND_EYE_METHODS = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK,
                    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD, "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
                    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
#: OpenCV's AX = ZB (robot-world) solvers.
ROBOT_WORLD_METHODS = {"SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}

#: Flange rotations closer than this (deg) count as equal: such stations differ by a pure translation.
CARTESIAN_TOL_DEG = 0.1
#: With the mask pose unknown, relative rotations below this angle (deg) carry no information.
MIN_MOTION_DEG = 2.0
#: Two rotation axes closer than this angle (deg) count as parallel.
MIN_AXIS_ANGLE_DEG = 5.0
#: A station whose RMS exceeds this multiple of the median is flagged in the warnings.
OUTLIER_STATION_RATIO = 4.0
#: Without robot_sigma, a joint RMS over this multiple of the single-view RMS is flagged: the
#: robot's reported poses are then less exact than the camera's own measurements.
ROBOT_EXACT_RATIO = 2.0
#: ``robot_model`` values of :func:`calibrate_hand_eye`.
ROBOT_MODELS = ("auto", "exact", "estimated")
#: robot_model="auto" keeps the MAP of the estimated robot-error model only when its leave-one-out
#: pixel RMS is below this fraction of the robot-exact fit's.
AUTO_MAP_MARGIN = 0.8
#: The station jackknife and the reported σ disagreeing by more than this factor is flagged.
JACKKNIFE_RATIO = 2.0
#: An estimated intrinsic (f, S_x, the centre) whose σ exceeds this fraction of its value is flagged.
ILL_DETERMINED_FRACTION = 0.05
#: An estimated f this many σ from the camera file's value is flagged.
FOCAL_SHIFT_SIGMAS = 3.0
#: A joint problem with an equilibrated condition number above this is flagged as near-singular
#: (above 1e14 it is refused).
NEAR_SINGULAR_CONDITION = 1e10


@contextmanager
def quiet_opencv():
    """Silence OpenCV's own log lines (calibrateHandEye prints "[ERROR...] Not enough informative
    motions" on stderr); calib reports failures itself, in one line."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


class _Pose:
    """A rigid pose (R, t) with its derivatives with respect to a parameter vector.

    ``dphi`` (3, P): left rotation increment per parameter (δR = [dphi·δx]× R);
    ``dt`` (3, P): translation increment per parameter.
    """

    def __init__(self, R, t, dphi, dt):
        self.R, self.t, self.dphi, self.dt = R, t, dphi, dt

    @classmethod
    def constant(cls, T: np.ndarray, n_params: int) -> _Pose:
        return cls(T[:3, :3], T[:3, 3], np.zeros((3, n_params)), np.zeros((3, n_params)))

    @classmethod
    def leaf(cls, T0: np.ndarray, x: np.ndarray, start: int, n_params: int) -> _Pose:
        """``R = Exp(ω) R0``, ``t = t0 + τ`` with (ω, τ) = x[start:start+6]."""
        w, tau = x[start:start + 3], x[start + 3:start + 6]
        dphi, dt = np.zeros((3, n_params)), np.zeros((3, n_params))
        dphi[:, start:start + 3] = left_jacobian_so3(w)
        dt[:, start + 3:start + 6] = np.eye(3)
        return cls(matrix_from_rvec(w) @ T0[:3, :3], T0[:3, 3] + tau, dphi, dt)

    def __matmul__(self, other: _Pose) -> _Pose:
        Rt2 = self.R @ other.t
        return _Pose(self.R @ other.R, Rt2 + self.t, self.dphi + self.R @ other.dphi,
                     -skew(Rt2) @ self.dphi + self.R @ other.dt + self.dt)

    def inv(self) -> _Pose:
        Rt = self.R.T
        return _Pose(Rt, -Rt @ self.t, -Rt @ self.dphi, -Rt @ skew(self.t) @ self.dphi - Rt @ self.dt)

    def matrix(self) -> np.ndarray:
        return make_transform(self.R, self.t)


@dataclass
class HandEyeResult:
    """Outcome of :func:`calibrate_hand_eye`.

    Attributes
    ----------
    eye_in_hand : bool
        True: camera on the flange (paper 2). False: camera fixed, mask on the flange.
    flange_from_camera : ndarray (4, 4) or None
        ⁶ₛT of paper 2, mm (eye-in-hand).
    world_from_mask : ndarray (4, 4) or None
        The mask in the robot base frame, mm (eye-in-hand; given or estimated).
    world_from_camera : ndarray (4, 4) or None
        The fixed camera in the robot base frame, mm (eye-to-hand).
    flange_from_mask : ndarray (4, 4) or None
        The mask on the flange, mm (eye-to-hand; given or estimated).
    camera : Camera
        With the refined f, S_x and any estimated extras.
    focal_length_mm, sx : float
    rms_px : float
        Over all points of all stations, px.
    n_points : int
    stations : list of dict
        Per station: ``station`` (index), ``name``, ``n_points``, ``rms_px``, ``max_px``,
        ``camera_from_mask`` (4×4, from the calibrated chain), and with robot noise
        modelled ``robot_correction_deg`` / ``robot_correction_mm``.
    mask_known : bool
        The mask pose was given (paper mode) rather than estimated.
    initialisation : str
        "eq18-mean" (paper mode), "cartesian" (with pure-translation groups), "stacked"
        (eye-to-hand, mask pose known: all stations as one target) or "cv2.<METHOD>".
    cartesian_groups : list of list of int
        Stations stacked into one virtual target (pure translations).
    paper : dict or None
        Mask pose known: the eq-18 estimate before the joint refinement (``transform``)
        and the spread of the per-station estimates about it (``spread``).
    candidates : dict
        Mask pose unknown: pixel RMS of each OpenCV initialiser, or why it failed.
    uncertainty : dict
        Standard deviations (``rotation_deg``: small rotations about the frame axes of
        the transform's left-hand frame; ``position_mm``) of the estimated transforms,
        the intrinsics, ``pixel_sigma_px`` and ``covariance`` {``parameters``, ``matrix``}.
    warnings : list of str
    residuals_px : list of ndarray (N_k, 2)
        Reprojected minus observed pixels per station.
    robot_exact_rms_px : float or None
        With robot-pose corrections (``robot_sigma``, or the estimated error model): the
        RMS of the fit that takes the reported robot poses as exact (``rms_px`` is then
        after the pose corrections, and smaller).
    robot_model : str
        The error model behind the estimate and ``uncertainty``: "exact+robot" (the
        default when robot errors beyond pixel noise are found: the robot-exact estimate,
        with the station-cluster covariance, Bell–McCaffrey corrected), "exact" (no robot
        error beyond pixel noise, or ``robot_model="exact"``: pixel-only σ), "estimated"
        (``robot_model="estimated"``: robot-pose σ estimated from the data and used as the
        prior of per-station pose corrections) or "given" (``robot_sigma``).
    validation : dict
        How well the calibration predicts stations it did not see, and the error model:

        - ``loo``: leave-one-station-out prediction of each left-out station's
          camera_from_mask through the chain (its reported robot pose, the refit X and Y)
          against its own single-view pose (intrinsics kept): ``translation_mm`` (rms over
          stations of the distance at the mask points' centroid), ``rotation_deg`` (rms
          angle), ``rms_px`` (the station's pixels reprojected through the prediction, rms
          over all points), their maxima, ``n_folds``, ``subsampled`` (more than
          MAX_LOO_FOLDS stations: every n-th left out) and per-station ``stations``;
          None with too few stations;
        - ``loo_robot_exact``: the same for the robot-exact fit, when another model is used;
        - ``jackknife``: {transform name: {``rotation_deg``, ``position_mm``}} σ over the
          refits, ``σ_J² = (K−1)/K Σ_k (θ_(k) − θ̄)²`` per axis (the axes of ``uncertainty``);
          ``jackknife_ratio``: rms jackknife σ over rms reported σ, rotation and position;
        - ``sandwich``: the station-cluster (linearised jackknife) σ of the same estimate;
        - ``robot_sigma`` {``rotation_deg``, ``position_mm``}: the robot-pose σ per axis
          estimated from the data (REML), ``pixel_sigma_px`` with it, and ``robot_lr``, the
          likelihood-ratio statistic of the robot terms (over ROBOT_LR_THRESHOLD: present);
        - ``sentence``: what ``loo`` means, in one line.
    """

    eye_in_hand: bool
    flange_from_camera: np.ndarray | None
    world_from_mask: np.ndarray | None
    world_from_camera: np.ndarray | None
    flange_from_mask: np.ndarray | None
    camera: Camera
    focal_length_mm: float
    sx: float
    rms_px: float
    n_points: int
    stations: list
    mask_known: bool
    initialisation: str
    cartesian_groups: list = field(default_factory=list)
    paper: dict | None = None
    candidates: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    residuals_px: list = field(default_factory=list, repr=False)
    robot_exact_rms_px: float | None = None
    robot_model: str = "exact"
    validation: dict = field(default_factory=dict)

    def summary(self) -> str:
        """Human-readable report: the transform with its σ, the mask pose, f, and per-station residuals."""
        result = self
        name = "flange_from_camera" if result.eye_in_hand else "world_from_camera (robot base)"
        s = pose_summary(result.hand_eye)
        e = s["euler_zyx_deg"]
        lines = [f"{'eye-in-hand' if result.eye_in_hand else 'eye-to-hand'}, {len(result.stations)} stations, "
                 f"{result.n_points} points; mask pose {'known' if result.mask_known else 'estimated'}; "
                 f"start: {result.initialisation}"]
        if result.cartesian_groups:
            lines.append("pure-translation groups (one virtual target each): " +
                         "; ".join(",".join(str(k) for k in g) for g in result.cartesian_groups))
        lines.append(f"{name} =")
        lines += ["  " + " ".join(f"{v:12.6f}" for v in row) for row in result.hand_eye]
        t = s["translation_mm"]
        q = s["quaternion_xyzw"]
        lines.append(f"  translation mm ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}); "
                     f"z-y-x deg rz {e['rz']:.4f} ry {e['ry']:.4f} rx {e['rx']:.4f}; "
                     f"quaternion xyzw ({q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f})")
        u = result.uncertainty.get("flange_from_camera" if result.eye_in_hand else "world_from_camera")
        if u:
            lines.append("  std: rotation deg " + ", ".join(f"{v:.4f}" for v in u["rotation_deg"]) +
                         "; position mm " + ", ".join(f"{v:.3f}" for v in u["position_mm"]))
        v = result.validation or {}
        if v.get("robot_sigma"):
            model = {"estimated": "estimated from the data and used to weigh the stations",
                     "exact+robot": "robot errors found; the robot-exact estimate is kept, with σ robust to "
                                    "errors shared within a station",
                     "exact": "robot poses taken as exact", "given": "the given robot_sigma"}[result.robot_model]
            rs = v["robot_sigma"]
            lines.append(f"  robot-pose error model: {model}; estimated σ per axis {rs['rotation_deg']:.3g} deg, "
                         f"{rs['position_mm']:.3g} mm, pixel σ {v['pixel_sigma_px']:.3g} px")
        jk = (v.get("jackknife") or {}).get(X_name := ("flange_from_camera" if result.eye_in_hand
                                                      else "world_from_camera"))
        if jk:
            q = v["jackknife_ratio"][X_name]
            lines.append("  jackknife over stations: rotation deg " + ", ".join(f"{x:.4f}" for x in jk["rotation_deg"])
                         + "; position mm " + ", ".join(f"{x:.3f}" for x in jk["position_mm"])
                         + f" ({q['rotation_deg']:.2g}× and {q['position_mm']:.2g}× the std)")
        if v.get("sentence"):
            lines.append(f"validation: {v['sentence']}")
        other = result.world_from_mask if result.eye_in_hand else result.flange_from_mask
        if not result.mask_known:
            o = pose_summary(other)
            name_y = "world_from_mask" if result.eye_in_hand else "flange_from_mask"
            lines.append(f"{name_y} (estimated): translation mm "
                         + ", ".join(f"{v:.3f}" for v in o["translation_mm"]))
        if result.paper is not None and result.paper["spread"]:
            sp = result.paper["spread"]
            lines.append(f"per-station estimates (eq 18) spread: rotation rms {sp['rotation_deg_rms']:.4f} deg, "
                         f"translation rms {sp['translation_mm_rms']:.3f} mm")
        unit = "mm" if result.camera.pitch_known else "px (no pixel pitch in the camera file)"
        lines.append(f"f = {result.focal_length_mm:.6g} {unit}, sx = {result.sx:.6g}, rms = {result.rms_px:.4f} px")
        if result.robot_exact_rms_px is not None:
            deg = [st["robot_correction_deg"] for st in result.stations]
            mm = [st["robot_correction_mm"] for st in result.stations]
            lines.append(f"robot poses corrected (robot_sigma): rms {np.sqrt(np.mean(np.square(deg))):.4f} deg, "
                         f"{np.sqrt(np.mean(np.square(mm))):.3f} mm (max {max(deg):.4f} deg, {max(mm):.3f} mm); "
                         f"with the reported poses taken as exact the rms is {result.robot_exact_rms_px:.4f} px")
        lines.append("station  rms px  max px  points  image")
        for st in result.stations:
            lines.append(f"{st['station']:7d} {st['rms_px']:7.3f} {st['max_px']:7.3f} {st['n_points']:7d}  "
                         f"{st['name']}")
        return "\n".join(lines)

    def validate(self, world_from_flange: np.ndarray, points_mask: np.ndarray, pixels: np.ndarray) -> dict:
        """Check the calibration on a held-out station.

        Parameters
        ----------
        world_from_flange : ndarray (4, 4)
            The robot's reported pose at that station, mm.
        points_mask : ndarray (N, 3)
            Detected mask points, mask frame, mm.
        pixels : ndarray (N, 2)
            Their observed pixels.

        Returns
        -------
        dict
            ``rms_px`` and ``max_px``: the pixels predicted through the calibrated chain
            (robot pose, hand-eye, mask pose) against the observed ones; ``rotation_deg``
            and ``translation_mm``: the predicted camera_from_mask against the station's own
            single-view pose (f fixed at the calibrated value).
        """
        p = check_array(points_mask, "points_mask", (None, 3))
        uv = check_array(pixels, "pixels", (None, 2))
        predicted = self.predict_camera_from_mask(world_from_flange)
        r = reprojection_residuals(self.camera, invert_transform(predicted), p, uv)
        observed = solve_extrinsics(p, uv, self.camera, method="refined", fix_focal=True).camera_from_world
        return {"rms_px": rms_px(r), "max_px": float(np.linalg.norm(r, axis=1).max()),
                "rotation_deg": rotation_angle_deg(predicted[:3, :3], observed[:3, :3]),
                "translation_mm": float(np.linalg.norm(predicted[:3, 3] - observed[:3, 3]))}

    @property
    def hand_eye(self) -> np.ndarray:
        """The transform a robot program needs: flange_from_camera (eye-in-hand) or
        world_from_camera (eye-to-hand), (4, 4)."""
        return self.flange_from_camera if self.eye_in_hand else self.world_from_camera

    def predict_camera_from_mask(self, world_from_flange: np.ndarray) -> np.ndarray:
        """camera_from_mask (4, 4) predicted for a robot pose world_from_flange (4, 4)."""
        B = check_transform(world_from_flange, "world_from_flange")
        if self.eye_in_hand:
            return invert_transform(self.flange_from_camera) @ invert_transform(B) @ self.world_from_mask
        return invert_transform(self.world_from_camera) @ B @ self.flange_from_mask

    def to_dict(self) -> dict:
        """JSON-ready form (README, "Hand-eye")."""
        def T(m):
            return None if m is None else np.asarray(m).tolist()

        out = {"eye_in_hand": self.eye_in_hand,
               "flange_from_camera": T(self.flange_from_camera), "world_from_mask": T(self.world_from_mask),
               "world_from_camera": T(self.world_from_camera), "flange_from_mask": T(self.flange_from_mask),
               "focal_length_mm": self.focal_length_mm, "sx": self.sx,
               "camera_matrix": self.camera.camera_matrix().tolist(), "rms_px": self.rms_px,
               "n_points": self.n_points, "n_stations": len(self.stations), "mask_known": self.mask_known,
               "initialisation": self.initialisation, "cartesian_groups": self.cartesian_groups,
               "stations": [{k: (T(v) if isinstance(v, np.ndarray) else v) for k, v in s.items()}
                            for s in self.stations],
               "uncertainty": self.uncertainty, "robot_model": self.robot_model, "validation": self.validation,
               "warnings": list(self.warnings)}
        out["hand_eye"] = {"transform": T(self.hand_eye), **pose_summary(self.hand_eye)}
        if self.paper is not None:
            out["paper"] = {"transform": T(self.paper["transform"]), "spread": self.paper["spread"]}
        if self.candidates:
            out["candidates"] = self.candidates
        if self.camera.kappa1:
            out["kappa1"] = self.camera.kappa1
        return out

    def to_easy_handeye(self, *, robot_base_frame: str = "base_link", robot_effector_frame: str = "tool0",
                        tracking_base_frame: str = "camera", tracking_marker_frame: str = "mask") -> dict:
        """The easy_handeye (ROS) calibration file as a mapping: ``transformation`` in
        metres with a quaternion (x, y, z, w), from the effector (eye-in-hand) or the
        robot base (eye-to-hand) to the camera."""
        T = self.hand_eye
        q = quaternion_from_transform(T)
        x, y, z = (T[:3, 3] / 1000.0).tolist()
        return {"eye_on_hand": self.eye_in_hand, "robot_base_frame": robot_base_frame,
                "robot_effector_frame": robot_effector_frame, "tracking_base_frame": tracking_base_frame,
                "tracking_marker_frame": tracking_marker_frame,
                "transformation": {"x": x, "y": y, "z": z, "qx": float(q[0]), "qy": float(q[1]),
                                   "qz": float(q[2]), "qw": float(q[3])}}


def pose_summary(T: np.ndarray) -> dict:
    """Translation (mm), z-y-x Euler angles (deg) and unit quaternion (x, y, z, w) of a transform."""
    a, b, g = np.degrees(euler_zyx_from_matrix(T[:3, :3]))
    return {"translation_mm": T[:3, 3].tolist(), "euler_zyx_deg": {"rz": float(a), "ry": float(b), "rx": float(g)},
            "quaternion_xyzw": quaternion_from_transform(T).tolist()}


@dataclass
class _Station:
    name: str
    p_mask: np.ndarray
    uv: np.ndarray
    B: np.ndarray            # world_from_flange as given
    A: np.ndarray            # inv(B) (eye-in-hand) or B
    eye_in_hand: bool
    camera_from_mask: np.ndarray | None = None  # its single-view pose, when it has one


def calibrate_hand_eye(world_from_flange, views, camera: Camera, *, world_from_mask=None, flange_from_mask=None,
                       eye_to_hand: bool = False, fix_focal: bool | None = None, estimate=None,
                       robot_model: str = "auto", robot_sigma: tuple | None = None,
                       pixel_sigma: float | None = None, names: list | None = None,
                       cartesian_tol_deg: float = CARTESIAN_TOL_DEG, validation: bool = True) -> HandEyeResult:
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
        Leave each station out in turn (at most MAX_LOO_FOLDS, evenly spaced) and predict
        it: ``result.validation``. "auto" always does when it finds robot errors.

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
    if robot_model not in ROBOT_MODELS:
        raise InputError(f"`robot_model` must be one of {', '.join(ROBOT_MODELS)}, got {robot_model!r}")
    estimate, fix_focal = _focal_choice(estimate, fix_focal, camera)
    stations, camera, known = _check_inputs(world_from_flange, views, camera, world_from_mask, flange_from_mask,
                                            eye_to_hand, fix_focal, names)
    camera_file = camera
    eye_in_hand = not eye_to_hand
    if robot_sigma is not None:
        robot_sigma = check_array(robot_sigma, "robot_sigma", (2,))
        if np.any(robot_sigma <= 0):
            raise InputError(f"`robot_sigma` must be two positive numbers (deg, mm), got {robot_sigma.tolist()}")
    if pixel_sigma is not None and not pixel_sigma > 0:
        raise InputError(f"`pixel_sigma` must be > 0 px, got {pixel_sigma!r}")
    warnings = []
    groups = _cartesian_groups(stations, cartesian_tol_deg) if known is not None else []
    paper, candidates, groups_used = None, {}, []
    if known is not None:
        X0, camera, paper, groups_used, auto_sx = _known_mask_start(stations, camera, known, eye_in_hand, groups,
                                                                  fix_focal, warnings)
        Y0 = known
        initialisation = ("cartesian" if groups_used else "eq18-mean") if eye_in_hand else "stacked"
    else:
        auto_sx = False
        camera = _single_view_poses(stations, camera, fix_focal, warnings)
        X0, Y0, candidates, initialisation = _unknown_mask_start(stations, camera, warnings)
    from ..io.files import robot_units_warning  # metres read as mm, or the reverse
    warnings += robot_units_warning([s.B for s in stations], [s.camera_from_mask for s in stations], eye_in_hand)
    if estimate is None:
        estimate = ("sx",) if auto_sx and not fix_focal else ()
    estimate = check_estimate(estimate, camera)
    fit = _refine(stations, camera, X0, Y0, fix_y=known is not None, fix_focal=fix_focal, estimate=estimate,
                  robot_model=robot_model, robot_sigma=robot_sigma, pixel_sigma=pixel_sigma, validation=validation)
    X, Y, camera = fit["X"], fit["Y"], fit["camera"]
    residuals = fit["residuals"]
    all_r = np.concatenate(residuals)
    rms = rms_px(all_r)
    rows = []
    for k, (s, r) in enumerate(zip(stations, residuals)):
        row = {"station": k, "name": s.name, "n_points": len(s.uv), "rms_px": rms_px(r),
               "max_px": float(np.linalg.norm(r, axis=1).max()), "camera_from_mask": fit["camera_from_mask"][k]}
        if fit["robot"] is not None:
            row["robot_correction_deg"] = float(np.degrees(np.linalg.norm(fit["robot"][k][:3])))
            row["robot_correction_mm"] = float(np.linalg.norm(fit["robot"][k][3:]))
        rows.append(row)
    single = [rms_px(_residuals(camera, s.camera_from_mask, s)) for s in stations if s.camera_from_mask is not None]
    if fit["kind"] == "exact" and single and rms > ROBOT_EXACT_RATIO * float(np.median(single)) + 0.05:
        warnings.append(f"the joint fit's rms {rms:.3g} px is over {ROBOT_EXACT_RATIO:g}× the median single-view rms "
                        f"{np.median(single):.3g} px: the robot poses and the camera model disagree at this level; "
                        "check the poses' units and accuracy and the intrinsics (e.g. free f or distortion)" +
                        ("" if robot_model == "auto" else
                         ", or let calib estimate the robot-pose errors (the default robot_model='auto')"))
    valid = _validation(fit, eye_in_hand)
    warnings += _quality_warnings(fit, valid, camera_file, eye_in_hand)
    med = float(np.median([r["rms_px"] for r in rows]))
    for r in rows:
        if len(rows) >= 3 and r["rms_px"] > OUTLIER_STATION_RATIO * max(med, 0.05):
            warnings.append(f"station {r['name']}: rms {r['rms_px']:.3g} px is over {OUTLIER_STATION_RATIO:g}× the "
                            f"median {med:.3g} px: check its robot pose and detection")
    return HandEyeResult(
        eye_in_hand=eye_in_hand,
        flange_from_camera=X if eye_in_hand else None, world_from_mask=Y if eye_in_hand else None,
        world_from_camera=None if eye_in_hand else X, flange_from_mask=None if eye_in_hand else Y,
        camera=camera, focal_length_mm=float(camera.focal_mm), sx=float(camera.sx), rms_px=rms,
        n_points=int(len(all_r)), stations=rows, mask_known=known is not None, initialisation=initialisation,
        cartesian_groups=groups_used, paper=paper, candidates=candidates,
        uncertainty=fit["uncertainty"], warnings=warnings, residuals_px=residuals,
        robot_exact_rms_px=fit["robot_exact_rms"] if fit["robot"] is not None else None,
        robot_model=fit["kind"], validation=valid)


def _focal_choice(estimate, fix_focal, camera):
    """(estimate without "f", fix_focal resolved): ``"f"`` in ``estimate`` frees f; ``fix_focal``
    None follows the camera (an opencv matrix keeps f, a tsai focal_mm is a start)."""
    if isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    if estimate is not None and "f" in estimate:
        if fix_focal:
            raise InputError("fix_focal and estimate 'f' contradict each other: give one")
        return tuple(e for e in estimate if e != "f"), False
    if fix_focal is None:
        fix_focal = camera.focal_is_calibrated if isinstance(camera, Camera) else False
    return estimate, bool(fix_focal)


def _validation(fit, eye_in_hand) -> dict:
    """``result.validation`` (HandEyeResult) from _refine's output."""
    c = fit["components"]
    X_name, Y_name = ("flange_from_camera", "world_from_mask") if eye_in_hand else \
        ("world_from_camera", "flange_from_mask")
    out = {"robot_model": fit["kind"],
           "robot_sigma": {"rotation_deg": c["rotation_deg"], "position_mm": c["position_mm"]},
           "pixel_sigma_px": c["pixel_sigma_px"], "robot_lr": c["lr"],
           "loo": None, "loo_robot_exact": None, "jackknife": None, "jackknife_ratio": None,
           "sandwich": None if fit["sandwich"] is None else
           {k: v for k, v in fit["sandwich"].items() if k in (X_name, Y_name)}, "sentence": None}
    loo = fit["loo"]
    if loo is None or len(loo["rows"]) < 3:
        return out
    n_folds = len(_loo_folds(len(fit["residuals"])))
    out["loo"] = _loo_summary(loo, len(fit["residuals"]), n_folds)
    if fit.get("loo_exact") is not None and fit["kind"] != "exact":
        out["loo_robot_exact"] = _loo_summary(fit["loo_exact"], len(fit["residuals"]), n_folds)
        out["loo_robot_exact"].pop("stations")
    out["jackknife"] = {X_name: _jackknife(loo["X"], fit["X"])}
    if fit["lay"]["y"] is not None:
        out["jackknife"][Y_name] = _jackknife(loo["Y"], fit["Y"])
    out["jackknife_ratio"] = {}
    for name, jk in out["jackknife"].items():
        u = fit["uncertainty"][name]
        out["jackknife_ratio"][name] = {
            k: float(np.sqrt(np.mean(np.square(jk[k]))) / max(np.sqrt(np.mean(np.square(u[k]))), 1e-300))
            for k in ("rotation_deg", "position_mm")}
    v = out["loo"]
    sub = f" (every {len(fit['residuals']) / v['n_folds']:.3g}th station)" if v["subsampled"] else ""
    if v["translation_mm"] is not None:
        out["sentence"] = (f"a new station is predicted to within {v['translation_mm']:.3g} mm and "
                           f"{v['rotation_deg']:.3g} deg ({v['rms_px']:.3g} px rms), from leaving each of "
                           f"{v['n_folds']} stations out in turn{sub}")
    else:
        out["sentence"] = (f"a new station's mask pixels are predicted to within {v['rms_px']:.3g} px rms, from "
                           f"leaving each of {v['n_folds']} stations out in turn{sub}")
    return out


def _quality_warnings(fit, valid, camera_file, eye_in_hand) -> list:
    """Ill-determined intrinsics, a near-singular system, f far from the file's, σ against the jackknife."""
    out, unc, cam = [], fit["uncertainty"], fit["camera"]
    values = {"focal_length_mm": ("f", cam.focal_mm), "sx": ("S_x", cam.sx), "cx": ("the centre's cx", cam.cx),
              "cy": ("the centre's cy", cam.cy)}
    for key, (what, value) in values.items():
        if key in unc and value and unc[key] > ILL_DETERMINED_FRACTION * abs(value):
            out.append(f"{what} is ill-determined: σ {unc[key]:.3g} is {100 * unc[key] / abs(value):.3g}% of its "
                       f"value {value:.6g}; keep it fixed or add stations that tilt the mask more")
    if fit["condition_number"] > NEAR_SINGULAR_CONDITION:
        out.append(f"the joint problem is near-singular (condition number {fit['condition_number']:.3g}): some "
                   "parameters are barely determined; add tilted stations or estimate fewer intrinsics")
    if "focal_length_mm" in unc and camera_file.focal_mm is not None and unc["focal_length_mm"] > 0:
        z = (cam.focal_mm - camera_file.focal_mm) / unc["focal_length_mm"]
        if abs(z) > FOCAL_SHIFT_SIGMAS:
            out.append(f"f moved from the camera file's {camera_file.focal_mm:.6g} to {cam.focal_mm:.6g} "
                       f"({100 * (cam.focal_mm / camera_file.focal_mm - 1):+.2g}%, {z:+.1f}σ): the free f is "
                       "absorbing another error (robot poses, distortion); with a calibrated camera keep f "
                       "(--fix-focal)")
    ratio = valid.get("jackknife_ratio")
    if ratio:
        name = "flange_from_camera" if eye_in_hand else "world_from_camera"
        for k, what in (("rotation_deg", "rotation"), ("position_mm", "position")):
            q = ratio[name][k]
            if not 1 / JACKKNIFE_RATIO <= q <= JACKKNIFE_RATIO:
                out.append(f"{name} {what}: the spread over left-out stations (jackknife) is {q:.2g}× the reported "
                           "σ: the error model does not describe these stations; trust the jackknife figure "
                           "(validation.jackknife)")
    ex, mo = valid.get("loo_robot_exact"), valid.get("loo")
    if fit["kind"] in ("estimated", "given") and ex and mo and mo["rms_px"] > ex["rms_px"]:
        out.append(f"the robot-pose error model ({fit['kind']}) predicts left-out stations worse than taking the "
                   f"robot poses as exact ({mo['rms_px']:.3g} px against {ex['rms_px']:.3g} px rms): it overfits "
                   "the stations; the default robot_model='auto' keeps the robot-exact estimate")
    return out


def _check_inputs(world_from_flange, views, camera, world_from_mask, flange_from_mask, eye_to_hand, fix_focal,
                  names):
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera, got {type(camera).__name__}")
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
    stations = []
    for k, (T, view) in enumerate(zip(B, V)):
        T = check_transform(T, f"world_from_flange[{k}]")
        try:
            p, uv = view
        except (TypeError, ValueError):
            raise InputError(f"Expected views[{k}] to be a pair (points_mask, pixels)") from None
        p = check_array(p, f"views[{k}] points_mask", (None, 3))
        uv = check_array(uv, f"views[{k}] pixels", (None, 2))
        if len(p) != len(uv):
            raise InputError(f"views[{k}] ({names[k]}): {len(p)} mask points but {len(uv)} pixels")
        if len(p) < 4:
            raise DegenerateConfigurationError(f"station {names[k]}: {len(p)} points; a station needs at least 4")
        stations.append(_Station(names[k], p, uv, T, T if eye_to_hand else invert_transform(T), not eye_to_hand))
    return stations, camera, known


def _cartesian_groups(stations: list, tol_deg: float) -> list:
    """Indices of stations whose flange rotations agree to ``tol_deg``, in groups of two or more."""
    groups = []
    for k, s in enumerate(stations):
        for g in groups:
            if rotation_angle_deg(s.B[:3, :3], stations[g[0]].B[:3, :3]) < tol_deg:
                g.append(k)
                break
        else:
            groups.append([k])
    return [g for g in groups if len(g) >= 2]


def _world_points(s: _Station, Y: np.ndarray, eye_in_hand: bool) -> np.ndarray:
    """Mask points of a station in the world (eye-in-hand: Y = world_from_mask) or in the
    flange-independent world of a fixed camera (eye-to-hand: B_k @ Y, Y = flange_from_mask)."""
    return apply_transform(Y if eye_in_hand else s.B @ Y, s.p_mask)


def _known_mask_start(stations, camera, Y, eye_in_hand, groups, fix_focal, warnings):
    """Paper mode: X by eq 18 per station, or from stacked virtual targets; their SE(3) mean."""
    estimates, used, auto_sx = [], [], False
    if eye_in_hand:
        targets = [(g, np.concatenate([_world_points(stations[k], Y, True) - (stations[k].B[:3, 3] -
                                                                               stations[g[0]].B[:3, 3]) for k in g]))
                   for g in groups]
    else:  # the fixed camera sees the mask points of every station in the world: one target
        targets = [(list(range(len(stations))), np.concatenate([_world_points(s, Y, False) for s in stations]))]
    stacked = []
    for g, p in targets:
        what = ("Cartesian group " if eye_in_hand else "stations ") + ", ".join(stations[k].name for k in g)
        try:
            r = solve_extrinsics(p, np.concatenate([stations[k].uv for k in g]), camera, method="refined",
                                 fix_focal=fix_focal)
        except CalibrationError as exc:
            warnings.append(f"{what}: {exc}")
            continue
        stacked.append((g, r))
        auto_sx |= r.system == "general"
        # eq 18 for the group's first station: its camera pose is that of the virtual target
        estimates.append(stations[g[0]].A @ r.world_from_camera if eye_in_hand else r.world_from_camera)
    if stacked:
        camera = max(stacked, key=lambda gr: len(gr[0]))[1].camera
        used = [g for g, _ in stacked if len(g) >= 2]
    # with f from a stacked target, the stations' own poses use it; else they solve their own f
    camera = _single_view_poses(stations, camera, fix_focal or bool(stacked), warnings)
    per = {k: s.A @ Y @ invert_transform(s.camera_from_mask)
           for k, s in enumerate(stations) if s.camera_from_mask is not None}
    grouped = {k for g, _ in stacked for k in g}
    estimates += [X for k, X in per.items() if k not in grouped]
    if not estimates:
        raise DegenerateConfigurationError("no station gave a camera pose: " + "; ".join(warnings))
    X0, _ = mean_transform(estimates)
    spread = mean_transform(list(per.values()))[1] if per else None
    return X0, camera, {"transform": X0, "spread": spread}, used, auto_sx


def _single_view_poses(stations, camera, fix_focal, warnings) -> Camera:
    """camera_from_mask of each station from its own view (paper 2's per-station solve).

    With f free each station solves its own f, and the median is returned as the common
    start; a station that cannot (a mask parallel to the image plane determines no f)
    is solved again with f fixed at that median.
    """
    retry, f = [], []
    for s in stations:
        try:
            r = solve_extrinsics(s.p_mask, s.uv, camera, method="refined", fix_focal=fix_focal)
            s.camera_from_mask = r.camera_from_world
            f.append(r.focal_length_mm)
        except CalibrationError:
            s.camera_from_mask = None
            retry.append(s)
    if not fix_focal:
        if f:
            camera = camera.replace(focal_mm=float(np.median(f)))
        elif camera.focal_mm is None:
            raise DegenerateConfigurationError("no station determines the focal length on its own: tilt the mask "
                                               "in some views, or give focal_mm")
    for s in retry:
        try:
            r = solve_extrinsics(s.p_mask, s.uv, camera, method="refined", fix_focal=True)
            s.camera_from_mask = r.camera_from_world
        except CalibrationError as exc:
            warnings.append(f"station {s.name}: no single-view pose ({exc})")
    return camera


def rotation_diversity(A_list: list) -> tuple[int, float]:
    """How many independent rotation axes the relative motions of the stations span.

    Parameters
    ----------
    A_list : list of ndarray (4, 4)
        The stations' A_k (module docstring).

    Returns
    -------
    n_axes : int
        0, 1 or 2+ (reported as 2): the rank of the set of rotation axes of the relative
        motions ``inv(A_0) A_k`` that turn by more than MIN_MOTION_DEG.
    max_angle_deg : float
        The largest relative rotation.
    """
    axes, max_angle = [], 0.0
    for i in range(len(A_list)):
        for j in range(i + 1, len(A_list)):
            rv = rvec_from_matrix(A_list[i][:3, :3].T @ A_list[j][:3, :3])
            a = np.degrees(np.linalg.norm(rv))
            max_angle = max(max_angle, a)
            if a > MIN_MOTION_DEG:
                axes.append(rv / np.linalg.norm(rv))
    if not axes:
        return 0, max_angle
    sv = np.linalg.svd(np.array(axes), compute_uv=False)
    return (2 if len(sv) > 1 and sv[1] / sv[0] > np.sin(np.radians(MIN_AXIS_ANGLE_DEG)) else 1), max_angle


def _unknown_mask_start(stations, camera, warnings):
    """X from OpenCV's hand-eye solvers (best pixel RMS), Y by the SE(3) mean."""
    good = [s for s in stations if s.camera_from_mask is not None]
    if len(good) < 3:
        raise DegenerateConfigurationError(
            f"{len(good)} station(s) with a camera pose: with the mask pose unknown, hand-eye calibration needs at "
            "least 3 stations, turned about 2 non-parallel axes")
    n_axes, max_angle = rotation_diversity([s.A for s in good])
    if n_axes < 2:
        what = ("the flange never turns (pure translations)" if n_axes == 0 else
                "the flange turns about one axis only")
        raise DegenerateConfigurationError(
            f"{what} (largest relative rotation {max_angle:.2f}°): with the mask pose unknown the hand-eye "
            f"transform needs rotations of over {MIN_MOTION_DEG:g}° about 2 non-parallel axes; add tilted stations, "
            "or give the mask pose (world_from_mask) to use the paper's Cartesian mode", rank=n_axes)
    Rg = [s.A[:3, :3].T for s in good]          # "gripper2base" of OpenCV: inv(A)
    tg = [(-s.A[:3, :3].T @ s.A[:3, 3]).reshape(3, 1) for s in good]
    Rc = [s.camera_from_mask[:3, :3] for s in good]
    tc = [s.camera_from_mask[:3, 3].reshape(3, 1) for s in good]
    candidates, results = {}, []
    for name, flag in HAND_EYE_METHODS.items():
        try:
            with quiet_opencv():
                R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=flag)
            results.append(("cv2." + name, make_transform(R, t.ravel())))
        except cv2.error as exc:
            candidates["cv2." + name] = f"failed: {str(exc).strip().splitlines()[-1]}"
    Rb = [s.A[:3, :3] for s in good]
    tb = [s.A[:3, 3].reshape(3, 1) for s in good]
    for name, flag in ROBOT_WORLD_METHODS.items():
        try:
            with quiet_opencv():
                _, _, R, t = cv2.calibrateRobotWorldHandEye(Rc, tc, Rb, tb, method=flag)
            results.append(("cv2." + name, invert_transform(make_transform(R, t.ravel()))))
        except cv2.error as exc:
            candidates["cv2." + name] = f"failed: {str(exc).strip().splitlines()[-1]}"
    best = None
    for name, X in results:
        if not np.all(np.isfinite(X)) or abs(np.linalg.det(X[:3, :3]) - 1) > 1e-3:
            candidates[name] = "failed: returned NaN or not a rotation"
            continue
        Y, _ = mean_transform([invert_transform(s.A) @ X @ s.camera_from_mask for s in good])
        rms = rms_px(np.concatenate([_residuals(camera, invert_transform(X) @ s.A @ Y, s) for s in stations]))
        candidates[name] = rms
        if best is None or rms < best[0]:
            best = (rms, name, X, Y)
    if best is None:
        raise DegenerateConfigurationError("every OpenCV hand-eye initialiser failed: " +
                                           "; ".join(f"{k}: {v}" for k, v in candidates.items()))
    return best[2], best[3], candidates, best[1]


def _residuals(camera: Camera, camera_from_mask: np.ndarray, s: _Station) -> np.ndarray:
    """Projected minus observed pixels (N, 2) of a station for a given camera_from_mask."""
    return reprojection_residuals(camera, invert_transform(camera_from_mask), s.p_mask, s.uv)


def _refine(stations, camera, X0, Y0, *, fix_y, fix_focal, estimate, robot_model, robot_sigma, pixel_sigma,
            validation) -> dict:
    """Joint Levenberg–Marquardt over X, Y, intrinsics (and robot corrections), the robot-pose
    error model, and the leave-one-station-out validation (:func:`calibrate_hand_eye`)."""
    intr = list(parameter_names(fix_focal, estimate)[6:])
    # the robot poses taken as exact; a given pixel σ only scales the weights and the covariance
    exact = _lm(stations, camera, X0, Y0, fix_y, intr, None, pixel_sigma or 1.0,
                given_sigma=pixel_sigma is not None)
    exact_rms = rms_px(np.concatenate(exact["residuals"]))
    lin = _linearise(stations, exact, fix_y, intr)
    with np.errstate(all="ignore"):
        components = estimate_error_model(lin)
    K = len(stations)
    folds = _loo_folds(K) if K >= (3 if fix_y else 4) else []
    observed = _observed_poses(stations, exact["camera"]) if folds else None

    def loo(fit, sigma_r, sigma_px):
        return _leave_one_out(stations, fit, fix_y, intr, sigma_r, sigma_px, observed, folds)

    def model_sigma_of(c):
        """((rotation deg, position mm), pixel px) of an estimated error model."""
        return (c["rotation_deg"], c["position_mm"]), c["pixel_sigma_px"]

    def map_fit(c):
        """The MAP of the estimated error model, its σ re-estimated once at its own solution."""
        f = _lm(stations, exact["camera"], exact["X"], exact["Y"], fix_y, intr, *model_sigma_of(c), light=True)
        with np.errstate(all="ignore"):
            c = estimate_error_model(_linearise(stations, f, fix_y, intr))
        return _lm(stations, f["camera"], f["X"], f["Y"], fix_y, intr, *model_sigma_of(c)), c

    loo_exact = loo_model = None
    if robot_sigma is not None:
        # MAP with the robot prior; an unknown pixel σ is re-estimated from the pixel residuals
        # of each fit (the first, robot-exact fit overstates it: it absorbs the robot errors)
        sigma = pixel_sigma if pixel_sigma is not None else exact["sigma_px"]
        fit = exact
        for _ in range(1 if pixel_sigma is not None else 4):
            fit = _lm(stations, fit["camera"], fit["X"], fit["Y"], fix_y, intr, robot_sigma, sigma)
            if pixel_sigma is not None or abs(fit["sigma_px"] / sigma - 1) < 0.02:
                break
            sigma = fit["sigma_px"]
        kind, model_sigma = "given", (tuple(robot_sigma), sigma)
        if folds:
            loo_exact = loo(exact, None, 1.0)
    elif robot_model == "exact" or (robot_model == "auto" and components["lr"] <= ROBOT_LR_THRESHOLD):
        fit, kind, model_sigma = exact, "exact", (None, exact["uncertainty"]["pixel_sigma_px"])
    elif robot_model == "auto":
        # robot errors beyond pixel noise. Two estimates: the MAP of the estimated error model
        # (station weights from the robot-pose σ), and the robot-exact one with a covariance
        # robust to errors shared within a station. The MAP is kept only when it predicts
        # left-out stations clearly better (AUTO_MAP_MARGIN): with independent robot errors it
        # is much more exact, but with a robot's systematic (kinematic) errors it predicts
        # about as well and its σ is several times too small.
        sig = (components["rotation_deg"], components["position_mm"])
        fit, kind, model_sigma = dict(exact), "exact+robot", (sig, components["pixel_sigma_px"])
        if folds:
            loo_exact = loo(exact, None, 1.0)
            m, c2 = map_fit(components)
            loo_m = loo(m, *model_sigma_of(c2))
            if _loo_rms(loo_m) < AUTO_MAP_MARGIN * _loo_rms(loo_exact):
                fit, kind, components, loo_model, model_sigma = m, "estimated", c2, loo_m, model_sigma_of(c2)
    else:
        fit, components = map_fit(components)
        kind, model_sigma = "estimated", model_sigma_of(components)
        if folds:  # the held-out check: the model's and the robot-exact fit's left-out predictions
            loo_model, loo_exact = loo(fit, *model_sigma), loo(exact, None, 1.0)
    fit["robot_exact_rms"] = exact_rms
    fit["kind"], fit["components"] = kind, components
    fit["loo"] = None
    if folds and (validation or kind in ("estimated", "exact+robot")):
        fold_fit = loo_model if kind == "estimated" else loo_exact if kind in ("exact", "exact+robot") else None
        if fold_fit is None:
            fold_fit = loo(fit, model_sigma[0], model_sigma[1] if kind != "exact" else 1.0)
        fit["loo"] = fold_fit
        fit["loo_exact"] = loo_exact if kind != "exact" else fold_fit
    # the cluster-robust (sandwich) covariance of the same estimate, stations as clusters
    fit["sandwich"] = None
    if folds:
        if kind in ("estimated", "given"):
            lin_fit = _linearise(stations, fit, fix_y, intr)
            JVJ, JVr, _, _ = _scaled(lin_fit, model_sigma[1], np.radians(model_sigma[0][0]), model_sigma[0][1])
        else:
            JVJ, JVr = lin["JtJ"], lin["Jtr"]
        try:
            with np.errstate(all="ignore"):
                cov = cluster_covariance(JVr, JVJ)
        except np.linalg.LinAlgError:  # a station without which the problem is singular
            cov = None
        if cov is not None and np.all(np.isfinite(cov)):
            fit["sandwich"] = _uncertainty(cov, exact["lay"], intr, stations[0].eye_in_hand, None)
    if kind == "exact+robot":
        if fit["sandwich"] is None:  # no robust covariance: the model's, for the robot-exact estimate
            cov = _ols_covariance(lin, *model_sigma[0], model_sigma[1])
            fit["uncertainty"] = _uncertainty(cov, exact["lay"], intr, stations[0].eye_in_hand, model_sigma[1])
        else:
            fit["uncertainty"] = {**fit["sandwich"], "pixel_sigma_px": model_sigma[1],
                                  "covariance": {"parameters": exact["uncertainty"]["covariance"]["parameters"],
                                                 "matrix": cov.tolist()}}
    return fit


def _loo_rms(loo: dict) -> float:
    """RMS held-out pixel error of leave-one-out refits."""
    return float(np.sqrt(sum(r["sq_px"] for r in loo["rows"]) / max(sum(r["n_points"] for r in loo["rows"]), 1)))


def _inv_normal(H: np.ndarray) -> np.ndarray:
    d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    return np.linalg.inv(H * np.outer(d, d)) * np.outer(d, d)


def _ols_covariance(lin, deg, mm, sigma_px) -> np.ndarray:
    """Covariance of the robot-exact (unweighted) estimate under the robot error model:
    ``H⁻¹ (Σ_k J_kᵀ V_k J_k) H⁻¹`` with ``H = Σ_k J_kᵀ J_k``."""
    d = np.r_[np.full(3, np.radians(deg)), np.full(3, mm)] ** 2
    Hi = _inv_normal(lin["JtJ"].sum(axis=0))
    meat = sigma_px**2 * lin["JtJ"].sum(axis=0) + np.einsum("kip,i,kiq->pq", lin["GtJ"], d, lin["GtJ"])
    return Hi @ meat @ Hi


def _observed_poses(stations, camera) -> list:
    """Each station's own single-view camera_from_mask with the calibrated intrinsics kept."""
    out = []
    for s in stations:
        try:
            out.append(solve_extrinsics(s.p_mask, s.uv, camera, method="refined", fix_focal=True,
                                        fix_sx=True).camera_from_world)
        except CalibrationError:
            out.append(None)
    return out


def _uncertainty(cov, lay, intr, eye_in_hand, sigma_px) -> dict:
    """σ of the transforms and intrinsics from a covariance over (X, Y, intrinsics) (module docstring)."""
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    X_name, Y_name = ("flange_from_camera", "world_from_mask") if eye_in_hand else \
        ("world_from_camera", "flange_from_mask")
    unc = {X_name: {"rotation_deg": np.degrees(sd[0:3]).tolist(), "position_mm": sd[3:6].tolist()}}
    if lay["y"] is not None:
        unc[Y_name] = {"rotation_deg": np.degrees(sd[6:9]).tolist(), "position_mm": sd[9:12].tolist()}
    for i, n in enumerate(intr):
        unc["focal_length_mm" if n == "f" else n] = float(sd[lay["intr"] + i])
    if sigma_px is not None:
        unc["pixel_sigma_px"] = float(sigma_px)
        names = lay["names"][:len(cov)]
        unc["covariance"] = {"parameters": [n.replace("X.", X_name + ".").replace("Y.", Y_name + ".")
                                            for n in names], "matrix": np.asarray(cov).tolist()}
    return unc


def _layout(n_stations: int, fix_y: bool, intr: list, robot: bool) -> dict:
    names = [f"X.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    if not fix_y:
        names += [f"Y.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    i0 = len(names)
    names += intr
    r0 = len(names)
    if robot:
        for k in range(n_stations):
            names += [f"robot{k}.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    return {"names": names, "y": None if fix_y else 6, "intr": i0, "robot": r0 if robot else None}


def _chain(x, stations, X0, Y0, lay) -> list:
    """camera_from_mask _Pose of every station at parameters x."""
    P = len(x)
    Xp = _Pose.leaf(X0, x, 0, P)
    Xi = Xp.inv()
    Yp = _Pose.constant(Y0, P) if lay["y"] is None else _Pose.leaf(Y0, x, lay["y"], P)
    out = []
    for k, s in enumerate(stations):
        if lay["robot"] is None:
            A = _Pose.constant(s.A, P)
        else:
            B = _Pose.leaf(s.B, x, lay["robot"] + 6 * k, P)
            A = B.inv() if s.eye_in_hand else B
        out.append(Xi @ A @ Yp)
    return out


def joint_residuals(x, stations, camera, X0, Y0, lay, intr, w_prior, sigma_px) -> tuple:
    """Weighted residuals and their analytic Jacobian for the joint refinement.

    Pixel residuals (projected − observed, px) of every station divided by ``sigma_px``,
    then, with the robot prior (``w_prior`` (6K,) = 1/σ per correction), the prior
    residuals. Returns r (M,) and J (M, P).
    """
    P = len(x)
    i0, n_intr = lay["intr"], len(intr)
    model_names = ("rx", "ry", "rz", "tx", "ty", "tz", *intr)
    r_all, J_all = [], []
    for s, C in zip(stations, _chain(x, stations, X0, Y0, lay)):
        # the projection's derivative at a zero rotation vector on the pre-rotated points is
        # its derivative with respect to a left rotation increment of C
        m = ProjectionModel(camera, model_names, s.p_mask @ C.R.T)
        r, Jm = m.residuals_and_jacobian(np.r_[0.0, 0.0, 0.0, C.t, x[i0:i0 + n_intr]], s.uv)
        J = Jm[:, :3] @ C.dphi + Jm[:, 3:6] @ C.dt
        J[:, i0:i0 + n_intr] += Jm[:, 6:]
        r_all.append(r / sigma_px)
        J_all.append(J / sigma_px)
    if w_prior is not None:
        Jr = np.zeros((len(w_prior), P))
        Jr[:, lay["robot"]:] = np.diag(w_prior)
        r_all.append(x[lay["robot"]:] * w_prior)
        J_all.append(Jr)
    return np.concatenate(r_all), np.vstack(J_all)


def _lm(stations, camera, X0, Y0, fix_y, intr, robot_sigma, sigma_px, given_sigma=False, light=False,
        whiten=None) -> dict:
    """Levenberg–Marquardt of the joint problem from (X0, Y0, camera). ``light``: only the
    solution (X, Y, camera), without the covariance, for leave-one-out refits. ``whiten``:
    per station (U (2N_k, 6), c (6,)) of :func:`_whitening`: the robot-pose errors integrated
    out (generalised least squares with V_k fixed at a linearisation) instead of estimated
    per station; it needs ``robot_sigma`` None and ``sigma_px`` = σ_p of the whitening."""
    lay = _layout(len(stations), fix_y, intr, robot_sigma is not None)
    names = lay["names"]
    P = len(names)
    model_names = ("rx", "ry", "rz", "tx", "ty", "tz", *intr)
    model0 = ProjectionModel(camera, model_names, stations[0].p_mask)  # start values and the result's Camera
    start = model0.camera_values
    x0 = np.zeros(P)
    for i, n in enumerate(intr):
        x0[lay["intr"] + i] = start[n]
    eye_in_hand = stations[0].eye_in_hand
    w_prior = None
    if robot_sigma is not None:
        w_prior = np.tile(np.r_[np.full(3, 1.0 / np.radians(robot_sigma[0])), np.full(3, 1.0 / robot_sigma[1])],
                          len(stations))
    n_obs = sum(2 * len(s.uv) for s in stations)
    if n_obs <= P:
        raise DegenerateConfigurationError(f"{n_obs} pixel coordinates for {P} parameters: add stations or points")
    cache = {}

    def evaluate(x):
        if "x" not in cache or not np.array_equal(cache["x"], x):
            cache["x"] = x.copy()
            r, J = joint_residuals(x, stations, camera, X0, Y0, lay, intr, w_prior, sigma_px)
            if whiten is not None:
                i = 0
                for s, (U, c) in zip(stations, whiten):
                    n = 2 * len(s.uv)
                    r[i:i + n] += U @ (c * (U.T @ r[i:i + n]))
                    J[i:i + n] += U @ (c[:, None] * (U.T @ J[i:i + n]))
                    i += n
            cache["r"], cache["J"] = r, J
        return cache["r"], cache["J"]

    scale = np.ones(P)
    for i, n in enumerate(intr):
        scale[lay["intr"] + i] = max(abs(start[n]), 1e-3) if n != "kappa1" else 1e-4
    sol = least_squares(lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1], method="lm",
                        x_scale=scale, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    x = sol.x
    r, J = evaluate(x)
    poses = _chain(x, stations, X0, Y0, lay)
    X = _Pose.leaf(X0, x, 0, P).matrix()
    Y = Y0 if lay["y"] is None else _Pose.leaf(Y0, x, lay["y"], P).matrix()
    cam = model0.camera_for(np.r_[np.zeros(6), x[lay["intr"]:lay["intr"] + len(intr)]])
    if light:
        return {"X": X, "Y": Y, "camera": cam}
    JtJ = J.T @ J
    d = 1.0 / np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    eq = JtJ * np.outer(d, d)
    cond = float(np.linalg.cond(eq))
    if not np.isfinite(cond) or cond > 1e14:
        raise DegenerateConfigurationError(
            f"the joint hand-eye problem is singular (condition number {cond:.3g}): the stations do not determine "
            f"all of {', '.join(n for n in names if not n.startswith('robot'))}; add tilted stations or estimate "
            "fewer parameters", condition_number=cond)
    cov_unit = np.linalg.inv(eq) * np.outer(d, d)
    sse_pix = float(np.sum(r[:n_obs] ** 2)) * sigma_px**2
    # pixel degrees of freedom: n − tr(J_pixᵀJ_pix (JᵀJ)⁻¹), the parameters the pixels pay for
    Jp = J[:n_obs]
    dof = n_obs - float(np.sum((Jp.T @ Jp) * cov_unit))
    est_sigma = float(np.sqrt(sse_pix / max(dof, 1.0)))
    factor = 1.0 if (given_sigma or robot_sigma is not None) else (est_sigma / sigma_px) ** 2
    cov = factor * cov_unit
    residuals, i = [], 0
    for s in stations:
        n = 2 * len(s.uv)
        residuals.append(r[i:i + n].reshape(-1, 2) * sigma_px)
        i += n
    keep = [i for i, n in enumerate(names) if not n.startswith("robot")]
    unc = _uncertainty(cov[np.ix_(keep, keep)], lay, intr, eye_in_hand,
                       sigma_px if (given_sigma or robot_sigma is not None) else est_sigma)
    robot = [x[lay["robot"] + 6 * k:lay["robot"] + 6 * k + 6] for k in range(len(stations))] \
        if robot_sigma is not None else None
    return {"X": X, "Y": Y, "camera": cam, "residuals": residuals, "sigma_px": est_sigma, "uncertainty": unc,
            "camera_from_mask": [C.matrix() for C in poses], "robot": robot, "condition_number": cond,
            "iterations": int(sol.nfev), "lay": lay}


# --- the robot-pose error model, estimated from the data ------------------------------------
#
# Linearised at a fit, station k's pixel residuals r_k (2N_k,) are
#     r_k = J_k δθ + G_k b_k + e_k,   e_k ~ N(0, σ_p² I),   b_k ~ N(0, D),  D = diag(σ_r² I₃, σ_t² I₃)
# with J_k the Jacobian in the calibration's parameters θ (X, Y, intrinsics) and G_k the
# Jacobian in a correction b_k of the station's reported robot pose (a rotation about the base
# axes, rad, and a translation, mm). So r_k ~ N(J_k δθ, V_k), V_k = σ_p² I + G_k D G_kᵀ: the
# variance components (σ_p, σ_r, σ_t) are estimated by restricted (marginal) maximum
# likelihood, REML, which integrates δθ out as well. With Woodbury's identity every term is a
# sum over stations of 6×6 and P×P products, so the estimate costs nothing next to one fit.


def _linearise(stations, fit, fix_y, intr) -> dict:
    """Per-station blocks of the linear model above at a fit (robot poses as reported).

    Returns a dict of stacked arrays: ``JtJ`` (K, P, P), ``GtJ`` (K, 6, P), ``GtG`` (K, 6, 6),
    ``Jtr`` (K, P), ``Gtr`` (K, 6), ``rtr`` (K,), ``n`` (K,) pixel coordinates, and ``J``,
    ``r`` (lists of the per-station (2N_k, P) and (2N_k,) arrays, px, unweighted).
    """
    lay = _layout(1, fix_y, intr, True)
    P0 = lay["robot"]
    model_names = ("rx", "ry", "rz", "tx", "ty", "tz", *intr)
    start = ProjectionModel(fit["camera"], model_names, stations[0].p_mask).camera_values
    x = np.zeros(P0 + 6)
    for i, n in enumerate(intr):
        x[lay["intr"] + i] = start[n]
    out = {k: [] for k in ("JtJ", "GtJ", "GtG", "Jtr", "Gtr", "rtr", "n", "J", "r", "G")}
    for s in stations:
        r, Jf = joint_residuals(x, [s], fit["camera"], fit["X"], fit["Y"], lay, intr, None, 1.0)
        J, G = Jf[:, :P0], Jf[:, P0:]
        for key, v in (("JtJ", J.T @ J), ("GtJ", G.T @ J), ("GtG", G.T @ G), ("Jtr", J.T @ r), ("Gtr", G.T @ r),
                       ("rtr", r @ r), ("n", len(r)), ("J", J), ("r", r), ("G", G)):
            out[key].append(v)
    return {k: (v if k in ("J", "r", "G") else np.array(v)) for k, v in out.items()}


def _whitening(lin, sigma_px, deg, mm) -> list:
    """Per station (U, c) with ``V_k^(-1/2) r = (r + U (c ⊙ Uᵀ r)) / σ_p``, ``V_k = σ_p² I + G_k D G_kᵀ``.

    From the thin SVD ``G_k D^(1/2) = U S Wᵀ``: ``V_k = σ_p² (I − U Uᵀ) + U (σ_p² + S²) Uᵀ``, so
    ``c = σ_p (σ_p² + S²)^(-1/2) − 1``, applied on top of the plain 1/σ_p weighting.
    """
    d = np.r_[np.full(3, np.radians(deg)), np.full(3, mm)]
    out = []
    for G in lin["G"]:
        U, S, _ = np.linalg.svd(G * d, full_matrices=False)
        out.append((U, sigma_px / np.sqrt(sigma_px**2 + S**2) - 1.0))
    return out


def _scaled(lin, sigma_px, sigma_rad, sigma_mm):
    """Per-station V_k⁻¹ products: JᵀV⁻¹J (K,P,P), JᵀV⁻¹r (K,P), rᵀV⁻¹r (K,), log|V_k| (K,)."""
    sp = sigma_px**2
    d = np.r_[np.full(3, sigma_rad), np.full(3, sigma_mm)]
    GtG = lin["GtG"] * np.outer(d, d)
    GtJ, Gtr = lin["GtJ"] * d[:, None], lin["Gtr"] * d
    C = np.eye(6) + GtG / sp                                    # I + Gsᵀ Gs / σ_p²
    Ci = np.linalg.inv(C)
    CiGJ, CiGr = Ci @ GtJ, np.einsum("kij,kj->ki", Ci, Gtr)
    JVJ = (lin["JtJ"] - np.einsum("kip,kiq->kpq", GtJ, CiGJ) / sp) / sp
    JVr = (lin["Jtr"] - np.einsum("kip,ki->kp", GtJ, CiGr) / sp) / sp
    rVr = (lin["rtr"] - np.einsum("ki,ki->k", Gtr, CiGr) / sp) / sp
    logdet = lin["n"] * np.log(sp) + np.linalg.slogdet(C)[1]
    return JVJ, JVr, rVr, logdet


def _reml(lin, sigma_px, sigma_rad, sigma_mm) -> float:
    """−2 log restricted likelihood of the variance components (up to a constant)."""
    JVJ, JVr, rVr, logdet = _scaled(lin, sigma_px, sigma_rad, sigma_mm)
    H, b = JVJ.sum(axis=0), JVr.sum(axis=0)
    d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H * np.outer(d, d)
    sign, logdet_H = np.linalg.slogdet(Hs)
    if sign <= 0:
        return np.inf
    quad = float(b @ (d * np.linalg.solve(Hs, d * b)))
    return float(logdet.sum() + logdet_H - 2 * np.log(d).sum() + rVr.sum() - quad)


#: Bounds of the estimated components: pixel σ (px), robot rotation σ (deg), robot position σ (mm).
SIGMA_BOUNDS = {"px": (1e-4, 1e3), "deg": (1e-5, 5.0), "mm": (1e-4, 100.0)}
#: The robot components count as present when they lower −2 log L (REML) by more than this
#: (a likelihood-ratio test; about p < 0.002 for the boundary mixture of χ²₁ and χ²₂).
ROBOT_LR_THRESHOLD = 10.0


def estimate_error_model(lin) -> dict:
    """REML estimate of (σ_p px, σ_r deg, σ_t mm) from :func:`_linearise` blocks.

    Returns ``pixel_sigma_px``, ``rotation_deg``, ``position_mm``, ``lr`` (the drop of −2 log L
    against the pixel-only model) and ``pixel_only_sigma_px`` (σ_p of that model).
    """
    from scipy.optimize import minimize, minimize_scalar

    lo = np.log([SIGMA_BOUNDS[k][0] for k in ("px", "deg", "mm")])
    hi = np.log([SIGMA_BOUNDS[k][1] for k in ("px", "deg", "mm")])

    def cost(z):
        z = np.clip(z, lo, hi)
        px, deg, mm = np.exp(z)
        with np.errstate(all="ignore"):
            v = _reml(lin, px, np.radians(deg), mm)
        return v if np.isfinite(v) else 1e300

    # the pixel-only model first: its σ_p bounds the search
    null = minimize_scalar(lambda z: cost(np.r_[z, lo[1], lo[2]]), bounds=(lo[0], hi[0]), method="bounded",
                           options={"xatol": 1e-6})
    starts = [np.clip(np.r_[null.x + dz, np.log(deg), np.log(mm)], lo, hi)
              for dz in (0.0, -0.7, -1.5) for deg in (1e-3, 0.01, 0.1, 1.0) for mm in (1e-2, 0.1, 1.0, 10.0)]
    z0 = min(starts, key=cost)
    best = minimize(cost, z0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 2000})
    px, deg, mm = np.exp(np.clip(best.x, lo, hi))
    return {"pixel_sigma_px": float(px), "rotation_deg": float(deg), "position_mm": float(mm),
            "lr": float(null.fun - best.fun), "pixel_only_sigma_px": float(np.exp(null.x))}


def cluster_covariance(scores: np.ndarray, normal_blocks: np.ndarray, *, correction: str = "cr2",
                       leverage: bool | None = None) -> np.ndarray:
    """Cluster-robust (sandwich) covariance with the stations as clusters.

    Parameters
    ----------
    scores : ndarray (K, P)
        ``g_k = J_kᵀ W_k r_k``: station k's weighted Jacobian times its weighted residuals at
        the solution.
    normal_blocks : ndarray (K, P, P)
        ``H_k = J_kᵀ W_k J_k``; the normal matrix is ``H = Σ_k H_k``.
    correction : {"cr2", "plain", "jackknife"}
        The small-sample correction for the pull of each station on the fit:

        - "plain": ``K/(K−1) · H⁻¹ (Σ_k g_k g_kᵀ) H⁻¹``, biased low with few stations;
        - "cr2" (default): Bell and McCaffrey's bias-reduced form, each station's residuals
          scaled by ``(I − P_kk)^(−1/2)`` with ``P_kk = J_k H⁻¹ J_kᵀ`` its block of the hat
          matrix; computed in parameter space as ``u_k = (I − H_k H⁻¹)^(−1/2) g_k`` (the same
          thing, by the push-through identity), ``H⁻¹ (Σ_k u_k u_kᵀ) H⁻¹``. Unbiased when the
          errors are independent with equal variance; the default of ``calibrate_hand_eye``;
        - "jackknife": ``(K−1)/K · Σ_k (δ_k − δ̄)(δ_k − δ̄)ᵀ`` with ``δ_k = (H − H_k)⁻¹ g_k``,
          the Gauss–Newton step that leaving station k out makes: the jackknife over stations
          of the linearised problem (conservative with few stations).
    leverage : bool, optional
        Older spelling: True for "jackknife", False for "plain".

    Returns
    -------
    ndarray (P, P)
    """
    if leverage is not None:
        correction = "jackknife" if leverage else "plain"
    if correction not in ("cr2", "plain", "jackknife"):
        raise InputError(f"`correction` must be cr2, plain or jackknife, got {correction!r}")
    g, Hk = np.asarray(scores), np.asarray(normal_blocks)
    K = len(g)
    H = Hk.sum(axis=0)
    if correction == "plain":
        Hi = _inv_normal(H)
        return K / max(K - 1, 1) * Hi @ (g.T @ g) @ Hi
    if correction == "jackknife":
        d = np.array([_inv_normal(H - Hk[k]) @ g[k] for k in range(K)])
        d -= d.mean(axis=0)
        return (K - 1) / K * d.T @ d
    # cr2, on the equilibrated problem: H~ = D H D, g~ = D g, and V = D V~ D
    dsc = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    Ht = H * np.outer(dsc, dsc)
    w, V = np.linalg.eigh(Ht)
    if w.min() <= w.max() * 1e-15:
        raise np.linalg.LinAlgError("singular normal matrix")
    h_half, h_mhalf = (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T
    u = np.empty_like(g, dtype=float)
    for k in range(K):
        S = h_mhalf @ (Hk[k] * np.outer(dsc, dsc)) @ h_mhalf  # H~^-1/2 H~_k H~^-1/2, eigenvalues in [0, 1)
        e, Q = np.linalg.eigh((S + S.T) / 2)
        f = 1.0 / np.sqrt(np.clip(1.0 - e, 1e-12, None))
        u[k] = h_half @ ((Q * f) @ Q.T) @ (h_mhalf @ (dsc * g[k]))
    Hti = (V / w) @ V.T
    return (Hti @ (u.T @ u) @ Hti) * np.outer(dsc, dsc)


# --- leave one station out -----------------------------------------------------------------

#: At most this many leave-one-out refits; with more stations, an evenly spaced subset is left out.
MAX_LOO_FOLDS = 50


def _loo_folds(n_stations: int) -> list:
    if n_stations <= MAX_LOO_FOLDS:
        return list(range(n_stations))
    return sorted(set(np.rint(np.linspace(0, n_stations - 1, MAX_LOO_FOLDS)).astype(int).tolist()))


def _transform_delta(T: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """(6,) small left rotation (deg, about the left frame's axes) and position change (mm) of T from T_ref."""
    return np.r_[np.degrees(rvec_from_matrix(T[:3, :3] @ T_ref[:3, :3].T)), T[:3, 3] - T_ref[:3, 3]]


def _leave_one_out(stations, fit, fix_y, intr, robot_sigma, sigma_px, observed, folds) -> dict:
    """Refit without each station of ``folds`` (from the full fit), predict its mask pose.

    ``observed[k]``: station k's own single-view camera_from_mask (or None). With
    ``robot_sigma`` the refits integrate the robot-pose errors out (:func:`_whitening`, at the
    full fit) rather than estimate a correction per station: the same estimate to first
    order, at the cost of a robot-exact fit. Returns per-fold rows and the refits' X and Y
    (for the jackknife).
    """
    rows, Xs, Ys = [], [], []
    whiten = None
    if robot_sigma is not None:
        whiten = _whitening(_linearise(stations, fit, fix_y, intr), sigma_px, *robot_sigma)
    for k in folds:
        sub = [s for i, s in enumerate(stations) if i != k]
        try:
            if whiten is None:
                f = _lm(sub, fit["camera"], fit["X"], fit["Y"], fix_y, intr, None, sigma_px, given_sigma=True,
                        light=True)
            else:
                f = _lm(sub, fit["camera"], fit["X"], fit["Y"], fix_y, intr, None, sigma_px, given_sigma=True,
                        light=True, whiten=[w for i, w in enumerate(whiten) if i != k])
        except DegenerateConfigurationError:
            continue
        Xs.append(f["X"])
        Ys.append(f["Y"])
        s = stations[k]
        pred = invert_transform(f["X"]) @ s.A @ f["Y"]
        r = _residuals(f["camera"], pred, s)
        row = {"station": k, "name": s.name, "rms_px": rms_px(r), "sq_px": float(np.sum(r**2)),
               "n_points": len(s.uv)}
        if observed[k] is not None:
            c = s.p_mask.mean(axis=0)
            row["rotation_deg"] = rotation_angle_deg(pred[:3, :3], observed[k][:3, :3])
            row["translation_mm"] = float(np.linalg.norm(apply_transform(pred, c) - apply_transform(observed[k], c)))
        rows.append(row)
    return {"rows": rows, "X": Xs, "Y": Ys}


def _loo_summary(loo: dict, n_stations: int, n_folds: int) -> dict:
    rows = loo["rows"]
    pose = [r for r in rows if "rotation_deg" in r]
    out = {"rms_px": float(np.sqrt(sum(r["sq_px"] for r in rows) / sum(r["n_points"] for r in rows))),
           "translation_mm": float(np.sqrt(np.mean([r["translation_mm"] ** 2 for r in pose]))) if pose else None,
           "rotation_deg": float(np.sqrt(np.mean([r["rotation_deg"] ** 2 for r in pose]))) if pose else None,
           "translation_mm_max": max((r["translation_mm"] for r in pose), default=None),
           "rotation_deg_max": max((r["rotation_deg"] for r in pose), default=None),
           "rms_px_max": max(r["rms_px"] for r in rows),
           "n_folds": len(rows), "n_stations": n_stations, "subsampled": n_folds < n_stations,
           "stations": [{k: v for k, v in r.items() if k != "sq_px"} for r in rows]}
    return out


def _jackknife(transforms: list, full: np.ndarray) -> dict:
    """σ_J (rotation deg about the left frame's axes, position mm) over leave-one-out refits."""
    d = np.array([_transform_delta(T, full) for T in transforms])
    K = len(d)
    sd = np.sqrt((K - 1) / K * np.sum((d - d.mean(axis=0)) ** 2, axis=0))
    return {"rotation_deg": sd[:3].tolist(), "position_mm": sd[3:].tolist()}
