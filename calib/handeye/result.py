"""The outcome of a hand-eye calibration: :class:`HandEyeResult` and its JSON, summary and
easy_handeye forms."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..camera.points import reprojection_residuals, rms_px
from ..checks import check_array, check_transform
from ..extrinsics.solve import solve_extrinsics
from ..transforms import euler_zyx_from_matrix, invert_transform, quaternion_from_transform, rotation_angle_deg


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
    focal_length : float
        f in :attr:`focal_length_unit`: mm, or px when the camera file has no pixel pitch (an
        OpenCV camera matrix). :attr:`focal_length_mm` is f in mm, or None without pixel pitch.
    sx : float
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
        the intrinsics, ``pixel_sigma_px`` and ``covariance`` {``parameters``, ``matrix``}; for
        "exact+robot" also ``model_covariance``, the error model's full-rank covariance (the
        cluster one behind the σ has rank at most K − 1; calib check needs the full one).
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
          over all points), their maxima, ``n_folds``, ``subsampled`` (only part of the
          stations left out: never by default), ``method`` ("two-step": two Gauss–Newton
          steps from the full fit, up to LOO_REFIT_MAX_STATIONS stations; "one-step": one,
          above; "refit": full refits), ``one_step`` (the method is "one-step"),
          ``single_view_noise`` (``translation_mm``, ``rotation_deg``: the rms over the
          stations of their own single-view pose's σ at the estimated pixel σ, the part of
          the pose errors that noise explains, in quadrature; ``pixel_sigma_px``; and
          ``pixel_noise_px``, √2 times it, the rms length per point of that pixel noise, the
          floor of ``rms_px``) and
          per-station ``stations``;
          None with too few stations;
        - ``loo_robot_exact``: the same for the robot-exact fit, when another model is used;
        - ``jackknife``: {transform name: {``rotation_deg``, ``position_mm``}} σ over the
          refits, the full jackknife ``σ_J² = (n−1)/n Σ_i (θ_(i) − θ̄)²`` over n stations per axis
          (the axes of ``uncertainty``; a subsample of K folds is scaled for n,
          :func:`calib.handeye.validation.jackknife`);
          ``jackknife_ratio``: rms jackknife σ over rms reported σ, rotation and position;
        - ``refits``: {X's name: X of each leave-one-out refit} (a work point's jackknife);
        - ``sandwich``: the station-cluster (linearised jackknife) σ of the same estimate;
        - ``robot_sigma`` {``rotation_deg``, ``position_mm``}: the robot-pose σ per axis
          estimated from the data (REML), ``robot_sigma_log_covariance`` the 2 × 2 covariance
          of (log σ_r, log σ_t) from the REML curvature (None at a bound; calib check's F
          reference), ``pixel_sigma_px`` with it, and ``robot_lr``, the
          likelihood-ratio statistic of the robot terms (over ROBOT_LR_THRESHOLD: present);
          ``at_bound`` {``rotation_deg``, ``position_mm``, ``pixel_sigma_px``}: "lower" or
          "upper" when that estimate sits at its bound (SIGMA_BOUNDS), a bound rather than an
          estimate, else None;
        - ``sentence``: what ``loo`` means, in one line (the rms of the left-out stations'
          prediction errors, and how much of them the single-view pose noise explains).
    """

    eye_in_hand: bool
    flange_from_camera: np.ndarray | None
    world_from_mask: np.ndarray | None
    world_from_camera: np.ndarray | None
    flange_from_mask: np.ndarray | None
    camera: Camera
    focal_length: float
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
        """Human-readable report: the transform with its σ, what the fit's rms and the estimated noise
        are, the robot model, the validation, the mask pose, f, and per-station residuals."""
        result = self
        name = "flange_from_camera" if result.eye_in_hand else "world_from_camera (robot base)"
        X_name = "flange_from_camera" if result.eye_in_hand else "world_from_camera"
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
                     f"z-y-x Euler deg tilt {e['tilt']:.4f} swing {e['swing']:.4f} spin {e['spin']:.4f}; "
                     f"quaternion xyzw ({q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f})")
        u = result.uncertainty.get(X_name)
        if u:
            lines.append("  std: rotation deg " + ", ".join(f"{v:.4f}" for v in u["rotation_deg"]) +
                         "; position mm " + ", ".join(f"{v:.3f}" for v in u["position_mm"]))
        v = result.validation or {}
        jk = (v.get("jackknife") or {}).get(X_name)
        if jk:
            q = v["jackknife_ratio"][X_name]
            lines.append("  jackknife over stations: rotation deg " + ", ".join(f"{x:.4f}" for x in jk["rotation_deg"])
                         + "; position mm " + ", ".join(f"{x:.3f}" for x in jk["position_mm"])
                         + f" ({q['rotation_deg']:.2g}× and {q['position_mm']:.2g}× the std)")
        lines += _fit_lines(result)
        if v.get("sentence"):
            lines.append(f"validation: {v['sentence']}")
        lines += _comparison_lines(v, result.robot_model)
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
        unit = "mm" if result.focal_length_unit == "mm" else "px (no pixel pitch in the camera file)"
        lines.append(f"f = {result.focal_length:.6g} {unit}, sx = {result.sx:.6g}")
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
    def focal_length_mm(self) -> float | None:
        """f in mm; None for a camera without pixel pitch, whose f is known in px only."""
        return float(self.focal_length) if self.camera.pitch_known else None

    @property
    def focal_length_unit(self) -> str:
        """"mm", or "px" when the camera has no pixel pitch (an OpenCV camera matrix: f in px)."""
        return "mm" if self.camera.pitch_known else "px"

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
               "focal_length": self.focal_length, "focal_length_unit": self.focal_length_unit,
               "focal_length_mm": self.focal_length_mm, "sx": self.sx,
               "camera_matrix": self.camera.camera_matrix().tolist(), "camera": self.camera.to_dict(),
               "rms_px": self.rms_px,
               "n_points": self.n_points, "n_stations": len(self.stations), "mask_known": self.mask_known,
               "initialisation": self.initialisation, "cartesian_groups": self.cartesian_groups,
               "stations": [{k: (T(v) if isinstance(v, np.ndarray) else v) for k, v in s.items()}
                            for s in self.stations],
               "uncertainty": self.uncertainty, "robot_model": self.robot_model, "validation": self.validation,
               "warnings": list(self.warnings)}
        pose = pose_summary(self.hand_eye)
        out["hand_eye"] = {"transform": T(self.hand_eye), **pose, "euler_zyx_deg": dict(pose["euler_zyx_deg"])}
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


#: What each robot model did, in the summary (HandEyeResult.robot_model).
ROBOT_MODEL_WORDS = {
    "exact": "the robot poses are taken as exact; σ from the pixels alone",
    "exact+robot": "robot-pose errors found; the robot-exact estimate is kept, with a σ robust to the errors "
                   "shared within a station (station-cluster sandwich)",
    "estimated": "robot-pose errors found; each station's pose is corrected with the estimated robot-pose σ as "
                 "its prior (the MAP)",
    "given": "each station's pose is corrected with the given robot_sigma as its prior (the MAP)"}


def sigma_text(value: float, unit: str, bound: str | None, digits: str = ".3g") -> str:
    """An estimated σ for the summary: "0.02 mm", or at a bound of the estimate "< 1e-05 deg"
    ("lower": the data put it there or below) or "> 5 deg"."""
    sign = {"lower": "< ", "upper": "> "}.get(bound, "")
    return f"{sign}{value:{digits}} {unit}"


def _fit_lines(result) -> list:
    """The fit's rms and the estimated noise, each said for what it is, and the robot model."""
    v = result.validation or {}
    lines = [f"fit: rms {result.rms_px:.4g} px over all {result.n_points} points: this fit's residuals (the "
             "pixel noise and whatever the model leaves, e.g. robot-pose errors the fit cannot absorb), as the "
             "rms length of the residual vectors: pixel noise alone of σ per axis gives √2 σ"]
    if result.robot_exact_rms_px is not None:
        deg = [st["robot_correction_deg"] for st in result.stations]
        mm = [st["robot_correction_mm"] for st in result.stations]
        lines.append(f"robot poses corrected (the MAP): rms {np.sqrt(np.mean(np.square(deg))):.4f} deg, "
                     f"{np.sqrt(np.mean(np.square(mm))):.3f} mm (max {max(deg):.4f} deg, {max(mm):.3f} mm); "
                     f"with the reported poses taken as exact the rms is {result.robot_exact_rms_px:.4f} px")
    if v.get("robot_sigma"):
        rs, b = v["robot_sigma"], v.get("at_bound") or {}
        lines.append("noise, estimated from the data (REML): pixel σ "
                     f"{sigma_text(v['pixel_sigma_px'], 'px', b.get('pixel_sigma_px'))} per axis (the detection "
                     "noise alone, robot-pose errors apart); robot-pose σ per axis "
                     f"{sigma_text(rs['rotation_deg'], 'deg', b.get('rotation_deg'))}, "
                     f"{sigma_text(rs['position_mm'], 'mm', b.get('position_mm'))}")
        lines.append(f"robot model: {ROBOT_MODEL_WORDS[result.robot_model]}")
    return lines


def _comparison_lines(v: dict, kind: str) -> list:
    """When another robot model's estimate ("estimated", "given") was compared with the robot-exact
    one on left-out stations: both figures, and which predicts better by the px figure, which decides."""
    mo, ex = v.get("loo"), v.get("loo_robot_exact")
    if kind not in ("estimated", "given") or not mo or not ex:
        return []

    def figures(w):
        pose = f" ({w['translation_mm']:.3g} mm / {w['rotation_deg']:.3g} deg)" if w["translation_mm"] is not None \
            else ""
        return f"{w['rms_px']:.3g} px{pose}"

    better = f"the {kind} model" if mo["rms_px"] <= ex["rms_px"] else "the robot poses taken as exact"
    return [f"models compared on left-out stations: {kind} {figures(mo)}, robot poses as exact {figures(ex)}; "
            f"the px figure decides ({better} predicts better): it weighs every point of a left-out station, "
            "while mm and deg are measured against its single-view pose, which has noise of its own"]


def pose_summary(T: np.ndarray) -> dict:
    """Translation, z-y-x Euler angles and unit quaternion of a transform.

    Parameters
    ----------
    T : ndarray (4, 4)
        A rigid transform, mm.

    Returns
    -------
    dict
        ``translation_mm`` (3,), ``euler_zyx_deg`` {``tilt``, ``swing``, ``spin``} with
        ``R = Rz(tilt) Ry(swing) Rx(spin)``, ``quaternion_xyzw`` (4,).
    """
    a, b, g = np.degrees(euler_zyx_from_matrix(T[:3, :3]))
    return {"translation_mm": T[:3, 3].tolist(),
            "euler_zyx_deg": {"tilt": float(a), "swing": float(b), "spin": float(g)},
            "quaternion_xyzw": quaternion_from_transform(T).tolist()}
