"""The result of a rig calibration: every camera's pose in the rig, the fit, its uncertainty and
validation, and for two cameras the stereo pair as OpenCV's ``stereoCalibrate`` and
``stereoRectify`` give it."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..io.opencv_yaml import opencv_distortion
from ..pictures.record import Reprojection
from ..transforms import invert_transform, make_transform, skew

__all__ = ["RigResult", "JACKKNIFE_WARN_RATIO"]

#: A jackknife sigma this many times the model's (or a third of it) is warned about.
JACKKNIFE_WARN_RATIO = 2.0
_POSE = ("rx", "ry", "rz", "tx", "ty", "tz")


@dataclass
class RigResult:
    """A calibrated rig (:func:`calib.calibrate_rig`).

    Attributes
    ----------
    names : list of str
        The cameras, in input order.
    reference : int
        The camera whose frame is the rig's.
    model : RigModel
    a : ndarray (P,)
        The shared parameters (:mod:`calib.rig.model`).
    b : ndarray (K, 6)
        rvec, tvec of every rig_from_board.
    placements : list of str
        The placement keys, in the order of b.
    residuals : list of ndarray (2 N_o,)
        Projected minus observed px of every observation (``model.observations``).
    sigma_px : float
        Fitted pixel sigma.
    covariance : ndarray (P, P)
        ``σ² S⁻¹`` of a.
    covariance_clustered : ndarray (P, P) or None
        The placement-clustered sandwich (:mod:`calib.rig.validation`).
    validation : dict or None
        The refits without each placement (:func:`calib.rig.validation.leave_one_out`).
    """

    names: list
    reference: int
    model: object
    a: np.ndarray
    b: np.ndarray
    placements: list
    residuals: list
    sigma_px: float
    covariance: np.ndarray
    condition_number: float
    iterations: int
    image_sizes: dict
    covariance_clustered: np.ndarray | None = None
    validation: dict | None = None
    warnings: list = field(default_factory=list)

    @property
    def cameras(self) -> list:
        """The solved Camera of each camera."""
        return [self.model.camera(self.a, c) for c in range(len(self.names))]

    def camera_from_rig(self, c: int) -> np.ndarray:
        """camera_c_from_rig (4, 4), mm."""
        return self.model.camera_pose(self.a, c)

    def rig_from_camera(self, c: int) -> np.ndarray:
        """rig_from_camera_c (4, 4), mm."""
        return invert_transform(self.camera_from_rig(c))

    def image_size(self, c: int) -> tuple:
        """(width, height) px of camera c's images, else twice its centre."""
        cam = self.cameras[c]
        return self.image_sizes.get(self.names[c], (int(round(2 * cam.cx)), int(round(2 * cam.cy))))

    def opencv_camera(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV's camera matrix (3, 3) and dist_coeffs of camera c."""
        cam = self.cameras[c]
        return cam.camera_matrix(), opencv_distortion(cam)[0]

    @property
    def rms_px(self) -> float:
        r = np.concatenate(self.residuals)
        return float(np.sqrt(np.mean(r.reshape(-1, 2) ** 2) * 2))

    def camera_rms(self) -> list:
        """Rms px of each camera's residuals."""
        out = []
        for c in range(len(self.names)):
            r = [x for x, o in zip(self.residuals, self.model.observations) if o.camera == c]
            out.append(float(np.sqrt(np.mean(np.concatenate(r) ** 2) * 2)))
        return out

    def view_rms(self) -> list:
        """One dict per view: camera, placement, image, rms px, points."""
        return [{"camera": self.names[o.camera], "placement": self.placements[o.placement], "image": o.name,
                 "rms_px": float(np.sqrt(np.mean(r**2) * 2)), "points": len(o.uv_px)}
                for r, o in zip(self.residuals, self.model.observations)]

    def reprojections(self, names: dict | None = None, axis_mm: float | None = None) -> list:
        """One :class:`~calib.pictures.Reprojection` per view (``names``: image -> record name),
        with its fitted pose and camera for the board's axes (``axis_mm`` long)."""
        names, cams, out = names or {}, self.cameras, []
        for i, (o, r) in enumerate(zip(self.model.observations, self.residuals)):
            pose = self.model.composed(self.a, self.b, i, False)
            board_from_camera = invert_transform(make_transform(cv2.Rodrigues(pose[:3])[0], pose[3:]))
            out.append(Reprojection(names.get(o.name, o.name), o.uv_px, r.reshape(-1, 2),
                                    float(np.sqrt(np.mean(r**2) * 2)), o.name, board_from_camera, cams[o.camera],
                                    axis_mm))
        return out

    def pose_covariances(self, covariance: np.ndarray | None) -> dict:
        """camera name -> the 6 × 6 covariance of its (rvec, tvec) of camera_from_rig (None for the
        reference, or without a covariance)."""
        if covariance is None:
            return {}
        return {self.names[c]: covariance[i:i + 6, i:i + 6] for c, i in self.model.pose_index.items()}

    def stereo(self) -> dict | None:
        """For two cameras, the pair as ``cv2.stereoCalibrate`` returns it (x₂ = R x₁ + T, T in
        mm; E = [T]ₓ R; F = K₂⁻ᵀ E K₁⁻¹ scaled to F₃₃ = 1), OpenCV's stereo sample's average epipolar
        error, and ``cv2.stereoRectify``'s R1, R2, P1, P2, Q with the rectified pair's error."""
        if len(self.names) != 2:
            return None
        T21 = self.camera_from_rig(1) @ self.rig_from_camera(0)
        R, T = T21[:3, :3], T21[:3, 3]
        (K1, D1), (K2, D2) = self.opencv_camera(0), self.opencv_camera(1)
        E = skew(T) @ R
        F = np.linalg.inv(K2).T @ E @ np.linalg.inv(K1)
        F = F / F[2, 2] if abs(F[2, 2]) > 0 else F
        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K1, D1, K2, D2, self.image_size(0), R, T.reshape(3, 1))
        pairs = self._pairs()
        return {"R": R, "T": T, "E": E, "F": F, "R1": R1, "R2": R2, "P1": P1, "P2": P2, "Q": Q,
                "epipolar_error_px": epipolar_error(pairs, (K1, D1), (K2, D2), F),
                "rectified_error_px": rectified_error(pairs, (K1, D1, R1, P1), (K2, D2, R2, P2)),
                "pairs": len(pairs)}

    def check(self) -> list:
        """The warnings: views seen by one camera alone, and a jackknife sigma that disagrees with
        the model's by more than :data:`JACKKNIFE_WARN_RATIO`."""
        out = []
        count = np.bincount([o.placement for o in self.model.observations], minlength=len(self.placements))
        for o in self.model.observations:
            if count[o.placement] == 1:
                out.append(f"{o.name}: no other camera has a view of placement {self.placements[o.placement]!r}: "
                           f"it adds nothing to the rig's extrinsics"
                           + (" (it informs the camera's intrinsics)" if self.model.names[o.camera] else
                              " and is fitted alone"))
        jk = (self.validation or {}).get("covariance_jackknife")
        if jk is not None:
            for name, cov in self.pose_covariances(self.covariance).items():
                i = self.model.pose_index[self.names.index(name)]
                ratio = np.sqrt(np.diag(jk)[i:i + 6] / np.diag(cov))
                worst = int(np.argmax(np.abs(np.log(ratio))))
                if not 1 / JACKKNIFE_WARN_RATIO <= ratio[worst] <= JACKKNIFE_WARN_RATIO:
                    out.append(f"camera {name}: the jackknife over placements gives {ratio[worst]:.2g} times the "
                               f"model's sigma of {_POSE[worst]}: the pixel noise is not what the fit assumes "
                               f"(a bad view, board or lens error); trust the larger sigma")
        return out

    def uncertainty(self) -> dict:
        """σ of every camera's pose in the rig (model, clustered, jackknife) and the covariances."""
        jk = (self.validation or {}).get("covariance_jackknife")
        poses = []
        for c, i in self.model.pose_index.items():
            entry = {"camera": self.names[c], "parameters": "rvec (rad), tvec (mm) of camera_from_rig"}
            for label, cov in (("", self.covariance), ("clustered_", self.covariance_clustered),
                               ("jackknife_", jk)):
                if cov is None:
                    continue
                block = cov[i:i + 6, i:i + 6]
                sigma = np.sqrt(np.maximum(np.diag(block), 0.0))
                entry[f"{label}sigma_rotation_deg"] = np.degrees(sigma[:3]).tolist()
                entry[f"{label}sigma_translation_mm"] = sigma[3:].tolist()
                entry[f"{label}sigma_position_mm"] = self._position_sigma(c, block).tolist()
                entry[f"{label}covariance"] = block.tolist()
            poses.append(entry)
        clustered = self.covariance_clustered
        return {"sigma_px": self.sigma_px, "relative_poses": poses,
                "parameters": self.model.parameter_names(self.names),
                "covariance": self.covariance.tolist(),
                "covariance_clustered": None if clustered is None else clustered.tolist(),
                "covariance_jackknife": None if jk is None else jk.tolist(),
                "condition_number": self.condition_number}

    def _position_sigma(self, c: int, block: np.ndarray) -> np.ndarray:
        """σ (3,) mm of camera c's centre in the rig frame (rig_from_camera's translation,
        ``−Rᵀ t``), its covariance propagated from ``block`` (rvec, tvec) by a numeric Jacobian."""
        i = self.model.pose_index[c]
        x = self.a[i:i + 6]

        def centre(v):
            return -cv2.Rodrigues(v[:3])[0].T @ v[3:]

        J = np.empty((3, 6))
        for j in range(6):
            h = 1e-7 * max(1.0, abs(x[j]))
            e = np.zeros(6)
            e[j] = h
            J[:, j] = (centre(x + e) - centre(x - e)) / (2 * h)
        return np.sqrt(np.maximum(np.diag(J @ block @ J.T), 0.0))

    def validation_dict(self) -> dict | None:
        """The held-out prediction and the refits, for JSON."""
        v = self.validation
        if v is None:
            return None
        preds = [dict(p, placement=self.placements[p["placement"]], **{"from": self.names[p["from"]],
                                                                       "to": self.names[p["to"]]})
                 for p in v["predictions"]]
        headline = None if v["rms_px"] is None else \
            f"a board seen by one camera is placed in the others to within {v['rms_px']:.3g} px rms"
        return {"headline": headline, "rms_px": v["rms_px"], "points": v["points"], "predictions": preds,
                "left_out": [self.placements[k] for k in v["left_out"]],
                "skipped": [self.placements[k] for k in v["skipped"]]}

    def to_dict(self) -> dict:
        """The JSON result (docs/rig.md)."""
        rms = self.camera_rms()
        counts = np.bincount([o.camera for o in self.model.observations], minlength=len(self.names))
        cameras = []
        for c, name in enumerate(self.names):
            K, D = self.opencv_camera(c)
            cameras.append({"name": name, "camera_matrix": K.tolist(), "dist_coeffs": D.tolist(),
                            "rig_from_camera": self.rig_from_camera(c).tolist(),
                            "image_size": list(self.image_size(c)), "rms_px": rms[c], "views": int(counts[c]),
                            "intrinsics_estimated": list(self.model.names[c])})
        out = {"cameras": cameras, "reference": self.names[self.reference], "rms_px": self.rms_px,
               "sigma_px": self.sigma_px, "placements": len(self.placements),
               "views": self.view_rms(), "iterations": self.iterations,
               "uncertainty": self.uncertainty(), "validation": self.validation_dict(),
               "warnings": list(self.warnings)}
        stereo = self.stereo()
        if stereo is not None:
            out["stereo"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in stereo.items()}
        return out

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [f"rig of {len(self.names)} cameras, {len(self.placements)} placements, "
                 f"{len(self.model.observations)} views: rms {self.rms_px:.4f} px (sigma {self.sigma_px:.4f} px), "
                 f"rig frame = camera {self.names[self.reference]}"]
        sigmas = {e["camera"]: e for e in self.uncertainty()["relative_poses"]}
        for c, (name, rms) in enumerate(zip(self.names, self.camera_rms())):
            t = self.rig_from_camera(c)[:3, 3]
            text = f"  {name}: rms {rms:.4f} px; centre in the rig ({t[0]:.4g}, {t[1]:.4g}, {t[2]:.4g}) mm"
            if name in sigmas:
                s = sigmas[name]
                # the view-clustered σ first (robust to errors shared within a placement), as for intrinsics
                # and hand-eye; the iid model's without it
                key = "clustered_" if "clustered_sigma_position_mm" in s else ""
                text += (f" ± ({', '.join(f'{v:.2g}' for v in s[key + 'sigma_position_mm'])}) mm, rotation ± "
                         f"{max(s[key + 'sigma_rotation_deg']):.2g} deg, "
                         f"{'placement-clustered' if key else 'from the pixel noise'}")
                if "jackknife_sigma_position_mm" in s:
                    text += (f" (jackknife ± ({', '.join(f'{v:.2g}' for v in s['jackknife_sigma_position_mm'])}) mm, "
                             f"{max(s['jackknife_sigma_rotation_deg']):.2g} deg)")
            lines.append(text)
        v = self.validation_dict()
        if v and v["headline"]:
            lines.append(f"validation: {v['headline']} ({len(v['predictions'])} predictions, "
                         f"{len(v['left_out'])} placements left out in turn)")
        stereo = self.stereo()
        if stereo is not None:
            T = stereo["T"]
            lines.append(f"stereo: T = ({T[0]:.5g}, {T[1]:.5g}, {T[2]:.5g}) mm, baseline {np.linalg.norm(T):.5g} mm; "
                         f"average epipolar error {stereo['epipolar_error_px']:.4g} px, rectified |dy| mean "
                         f"{stereo['rectified_error_px']['mean_px']:.4g} px")
        return "\n".join(lines)

    def _pairs(self) -> list:
        """(uv₁, uv₂) of the placements both cameras saw, their common points in order."""
        by = {(o.camera, o.placement): o for o in self.model.observations}
        out = []
        for k in range(len(self.placements)):
            if (0, k) in by and (1, k) in by:
                o1, o2 = by[0, k], by[1, k]
                same = _common(o1.p_board_mm, o2.p_board_mm)
                out.append((o1.uv_px[same[0]], o2.uv_px[same[1]]))
        return out


def _common(p1: np.ndarray, p2: np.ndarray) -> tuple:
    """Indices of the board points that two views share, in the first view's order."""
    index = {tuple(np.round(p, 9)): i for i, p in enumerate(p2)}
    pairs = [(i, index[tuple(np.round(p, 9))]) for i, p in enumerate(p1) if tuple(np.round(p, 9)) in index]
    return tuple(np.array(x, dtype=int) for x in zip(*pairs)) if pairs else (np.zeros(0, int), np.zeros(0, int))


def epipolar_error(pairs: list, cam1: tuple, cam2: tuple, F: np.ndarray) -> float:
    """OpenCV's stereo sample's "average epipolar err", px: each point undistorted in its image
    (``cv2.undistortPoints`` with P = K), and the distance of each to the epipolar line of the
    other (``cv2.computeCorrespondEpilines``), summed over the pair and averaged over the points."""
    err, n = 0.0, 0
    for uv1, uv2 in pairs:
        x1 = cv2.undistortPoints(uv1.reshape(-1, 1, 2), *cam1, P=cam1[0]).reshape(-1, 2)
        x2 = cv2.undistortPoints(uv2.reshape(-1, 1, 2), *cam2, P=cam2[0]).reshape(-1, 2)
        l1 = cv2.computeCorrespondEpilines(x1.reshape(-1, 1, 2), 1, F).reshape(-1, 3)
        l2 = cv2.computeCorrespondEpilines(x2.reshape(-1, 1, 2), 2, F).reshape(-1, 3)
        err += float(np.abs((x2 * l1[:, :2]).sum(axis=1) + l1[:, 2]).sum()
                     + np.abs((x1 * l2[:, :2]).sum(axis=1) + l2[:, 2]).sum())
        n += len(x1)
    return err / n if n else float("nan")


def rectified_error(pairs: list, cam1: tuple, cam2: tuple) -> dict:
    """The rectified pair's vertical disparity, px: mean and rms of |y₁ − y₂| of the points
    rectified (``cv2.undistortPoints`` with R1, P1 and R2, P2)."""
    dy = []
    for uv1, uv2 in pairs:
        y1 = cv2.undistortPoints(uv1.reshape(-1, 1, 2), cam1[0], cam1[1], R=cam1[2], P=cam1[3]).reshape(-1, 2)[:, 1]
        y2 = cv2.undistortPoints(uv2.reshape(-1, 1, 2), cam2[0], cam2[1], R=cam2[2], P=cam2[3]).reshape(-1, 2)[:, 1]
        dy.append(y1 - y2)
    d = np.concatenate(dy) if dy else np.zeros(0)
    return {"mean_px": float(np.mean(np.abs(d))) if len(d) else None,
            "rms_px": float(np.sqrt(np.mean(d * d))) if len(d) else None}
