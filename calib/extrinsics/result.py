"""The result of an extrinsics solve, and its JSON form (README, "JSON result")."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.intrinsics import Camera
from ..io import strict_json
from ..transforms import euler_zyx_from_matrix, invert_transform, rvec_from_matrix


@dataclass
class ExtrinsicsResult:
    """Pose, focal length and scale factor of one view.

    Attributes
    ----------
    world_from_camera : ndarray, shape (4, 4)
        ʷₛT of paper 2 (eq 17): ``p_world = world_from_camera @ p_camera``, mm.
    focal_length : float
        Effective focal length f, in :attr:`focal_length_unit`: mm for a camera whose pixel
        pitch is known (``tsai``, or ``opencv`` with ``pixel_size_mm``), else px (an ``opencv``
        camera matrix alone: f is then its fy, and fx = S_x f). :attr:`focal_length_mm` is f
        in mm, or None when the camera has no pixel pitch.
    sx : float
        Horizontal scale factor S_x.
    camera : Camera
        The camera with the solved f and S_x.
    rms_px : float
        RMS reprojection error over all points, px (distorted pixel space).
    n_points : int
    n_lines : int
        Line equations used by the rotation solver.
    method : str
        The method that ran: "linear" (paper 2's line system and translation), "refined"
        (the linear solution, then maximum-likelihood refinement), or "linear-rls" (the
        linear method solved by recursive least squares, from :class:`IncrementalExtrinsics`).
        With ``robust=True`` it is the method of the final solve on the inliers (the
        minimal sets are always solved by the linear method); "refined" then starts from
        the best minimal set's solution, and ``n_lines``, ``condition_number`` and ``pivot``
        are those of that set's line system.
    system : str
        "general" (eq 9, 8 unknowns) or "coplanar" (the reduced system).
    condition_number : float
        Of the column-equilibrated line system.
    pivot : str
        The unknown the line system was divided by (the paper uses r22).
    fixed : tuple of str
        Parameters held at the camera file's value ("focal", "sx").
    residuals_px : ndarray, shape (N, 2)
        Reprojected minus observed pixels.
    uncertainty : dict or None
        Standard deviations from the refinement (``method="refined"``): ``rotation_deg``
        (3, of world_from_camera's rotation vector), ``position_mm`` (3, camera centre),
        ``focal_length`` (in :attr:`focal_length_unit`) and any other estimated parameter, ``pixel_sigma_px``, and
        ``covariance`` {``parameters``, ``matrix``}.
    warnings : list of str
        E.g. a near-singular linear system, with its condition number.
    estimated : tuple of str
        Extra parameters the refinement estimated (``sx``, ``center``, ``kappa1``, ``k1``, ``k2``).
    inliers : ndarray (N,) of bool or None
        With ``robust=True``: which points are inliers (``residuals_px`` then covers all N
        points; ``rms_px`` and ``n_points`` the inliers).
    inlier_threshold_px : float or None
        With ``robust=True``: the inlier threshold used, px (given, or derived from the data).
    """

    world_from_camera: np.ndarray
    focal_length: float
    sx: float
    camera: Camera
    rms_px: float
    n_points: int
    n_lines: int
    method: str
    system: str
    condition_number: float
    pivot: str
    fixed: tuple = ()
    residuals_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    uncertainty: dict | None = None
    warnings: list = field(default_factory=list)
    estimated: tuple = ()
    inliers: np.ndarray | None = field(default=None, repr=False)
    inlier_threshold_px: float | None = None

    @property
    def focal_length_mm(self) -> float | None:
        """Effective focal length f in mm; None for a camera without pixel pitch, whose f is
        known in px only (:attr:`focal_length`)."""
        return float(self.focal_length) if self.camera.pitch_known else None

    @property
    def focal_length_unit(self) -> str:
        """"mm" or "px": the unit of :attr:`focal_length` (px when the camera has no pixel pitch)."""
        return "mm" if self.camera.pitch_known else "px"

    @property
    def focal_estimated(self) -> bool:
        """Whether f was estimated (False: kept from the camera file)."""
        return "focal" not in self.fixed

    @property
    def camera_from_world(self) -> np.ndarray:
        """Inverse of world_from_camera, shape (4, 4): OpenCV's [R | t]."""
        return invert_transform(self.world_from_camera)

    @property
    def rvec(self) -> np.ndarray:
        """OpenCV rotation vector of camera_from_world, shape (3,), rad."""
        return rvec_from_matrix(self.camera_from_world[:3, :3])

    @property
    def tvec(self) -> np.ndarray:
        """OpenCV translation of camera_from_world, shape (3,), mm."""
        return self.camera_from_world[:3, 3].copy()

    @property
    def euler_zyx_deg(self) -> dict:
        """z-y-x Euler angles of world_from_camera's rotation, degrees:
        ``R = Rz(tilt) Ry(swing) Rx(spin)`` (paper 2, eq 5)."""
        a, b, g = np.degrees(euler_zyx_from_matrix(self.world_from_camera[:3, :3]))
        return {"tilt": float(a), "swing": float(b), "spin": float(g)}

    @property
    def camera_matrix(self) -> np.ndarray:
        """OpenCV matrix of the solved camera, shape (3, 3), px."""
        return self.camera.camera_matrix()

    def to_dict(self) -> dict:
        """The JSON mapping of the README's "JSON result" (docs/file-formats.md, "JSON result").

        ``focal_length`` and ``focal_length_unit`` ("mm" or "px") give f; ``focal_length_mm``
        is f in mm, null for a camera without pixel pitch.
        """
        d = {
            "world_from_camera": self.world_from_camera.tolist(),
            "camera_from_world": {"rvec": self.rvec.tolist(), "tvec": self.tvec.tolist()},
            "focal_length": float(self.focal_length),
            "focal_length_unit": self.focal_length_unit,
            "focal_length_mm": self.focal_length_mm,
            "sx": float(self.sx),
            "euler_zyx_deg": self.euler_zyx_deg,
            "camera_matrix": self.camera_matrix.tolist(),
            "rms_px": float(self.rms_px),
            "n_points": int(self.n_points),
            "n_lines": int(self.n_lines),
            "method": self.method,
            "uncertainty": self.uncertainty,
            "system": self.system,
            "condition_number": float(self.condition_number),
            "pivot": self.pivot,
            "fixed": list(self.fixed),
            "focal_estimated": self.focal_estimated,
            "warnings": list(self.warnings),
        }
        if self.inliers is not None:
            d["inliers"] = [bool(v) for v in self.inliers]
            d["inlier_fraction"] = float(np.mean(self.inliers)) if len(self.inliers) else float("nan")
            d["inlier_threshold_px"] = self.inlier_threshold_px
        if self.estimated:
            d["estimated"] = list(self.estimated)
            d["center_px"] = [float(self.camera.cx), float(self.camera.cy)]
            if "kappa1" in self.estimated:
                d["kappa1"] = float(self.camera.kappa1)
            if {"k1", "k2"} & set(self.estimated):
                d["dist_coeffs"] = list(self.camera.dist_coeffs)
        return d

    def to_json(self, indent: int = 2) -> str:
        return strict_json.dumps(self.to_dict(), indent=indent)

    def summary(self) -> str:
        """A human-readable, multi-line summary."""
        T = self.world_from_camera
        e = self.euler_zyx_deg
        unit = self.focal_length_unit
        fx = " (fixed)" if "focal" in self.fixed else " (estimated)"
        sxf = " (fixed)" if "sx" in self.fixed else ""
        system = f"{self.n_lines} lines, pivot {self.pivot}, condition {self.condition_number:.3g}"
        if self.inliers is not None and self.method == "refined":  # MSAC's fit started from its best minimal set
            head = f"{self.system} system, {self.n_points} points; started from the best minimal set: {system}"
        else:
            head = f"{self.system} system, {self.n_points} points, {system}"
        lines = [
            f"method {self.method} ({head})",
            f"focal length   f  = {self.focal_length:.6f} {unit}{fx}",
            f"scale factor   sx = {self.sx:.6f}{sxf}",
            "camera position in world (mm):  " + "  ".join(f"{v:.4f}" for v in T[:3, 3]),
            f"world_from_camera z-y-x Euler (deg): tilt {e['tilt']:.5f}  swing {e['swing']:.5f}  spin {e['spin']:.5f}",
            "world_from_camera:",
            *("  [" + "  ".join(f"{v:12.6f}" for v in row) + "]" for row in T),
            f"rms reprojection error: {self.rms_px:.4f} px",
        ]
        if self.uncertainty:
            u = self.uncertainty
            lines.append("1-sigma: rotation (deg) " + "  ".join(f"{v:.3g}" for v in u["rotation_deg"])
                         + "   position (mm) " + "  ".join(f"{v:.3g}" for v in u["position_mm"])
                         + (f"   f {u['focal_length']:.3g} {unit}" if "focal_length" in u else ""))
        if self.inliers is not None:
            n = len(self.inliers)
            k = int(np.count_nonzero(self.inliers))
            lines.append(f"robust: {k} of {n} points are inliers ({100 * k / max(n, 1):.1f}%), threshold "
                         f"{self.inlier_threshold_px:.3g} px")
        if self.estimated:
            c = self.camera
            lines.append(f"estimated: centre ({c.cx:.3f}, {c.cy:.3f}) px, kappa1 {c.kappa1:.6g}"
                         + (f", dist_coeffs {list(np.round(c.dist_coeffs, 6))}" if c.dist_coeffs else ""))
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)
