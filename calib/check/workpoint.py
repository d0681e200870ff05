"""What a calibration means at the tool: the σ of a work point located through it.

A work point p (mm) is a point of the frame on the left of a calibrated transform T = left_from_camera
(flange_from_camera for an eye-in-hand camera, world_from_camera for an eye-to-hand one or a
world-frame extrinsics result): the camera sees it at ``p_camera = T⁻¹ p``, and the calibration
puts it at ``T p_camera``. An error (ω, τ) of T, the left increment ``R = Exp(ω) R0``,
``t = t0 + τ`` (rotation about the left frame's axes through its origin, rad, then a translation,
mm), moves it by

    δp = ω × (R0 p_camera) + τ = −[p − t]× ω + τ,   J = [−[p − t]×, I₃]   (3 × 6),

so Cov p = J Σ Jᵀ with Σ the transform's 6 × 6 covariance. The lever arm is d = p − t, the work
point seen from the camera's centre: the rotation term grows linearly with |d|, so
``σ(p)² = σ_t² + 2 cross terms + tr([d]× Σ_ωω [d]×ᵀ)``, about ``σ_t² + 2 σ_ω² |d|²`` for an isotropic
rotation σ_ω per axis (rad). A calibration quoted in angles alone hides this: 0.01° is 0.17 mm at
1 m from the camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import check_array, check_transform
from ..errors import InputError
from ..transforms import invert_transform, left_jacobian_so3, skew


def point_jacobian(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d p / d(ω, τ) (3, 6), or (N, 3, 6) for points (N, 3): the move of a point p of T's left
    frame, held fixed in the camera frame, under T's left increment (module docstring)."""
    d = np.asarray(p, dtype=float) - T[:3, 3]
    J = np.zeros(d.shape[:-1] + (3, 6))
    J[..., :3] = -skew_stack(d)
    J[..., 3:] = np.eye(3)
    return J


def skew_stack(v: np.ndarray) -> np.ndarray:
    """[v]× of a vector (3,) or of each row of (N, 3)."""
    v = np.asarray(v, dtype=float)
    if v.ndim == 1:
        return skew(v)
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    return out - np.swapaxes(out, -1, -2)


@dataclass
class WorkPointSigma:
    """The σ of a work point (:func:`work_point_sigma`).

    Attributes
    ----------
    point_mm : ndarray (3,)
        The work point, left frame of the transform, mm.
    frame : str
        That frame's name ("flange", "world").
    covariance : ndarray (3, 3)
        Of the point as located through the calibration, mm².
    sigma_mm : ndarray (3,)
        Per axis of the frame, mm.
    ellipsoid : dict
        ``semi_axes_mm`` (3,), largest first (1 σ), and ``axes`` (3, 3): the unit direction of
        each semi-axis as a row.
    distance_mm : float
        The lever arm: the point's distance from the camera's centre.
    sigma_at_camera_mm : float
        3-D σ (root of the trace) at the camera's centre, from the translation alone.
    sigma_3d_mm : float
        3-D σ at the point.
    growth_mm_per_m : float
        How much the 3-D σ grows per metre of lever arm along the camera-to-point direction at
        long range (the rotation σ about the axes across it).
    jackknife_mm : ndarray (3,) or None
        Leave-one-station-out jackknife σ of the point per axis (from the refits), mm.
    loo_max_mm : float or None
        The largest move of the point between the full fit and a refit without one station.
    """

    point_mm: np.ndarray
    frame: str
    covariance: np.ndarray
    sigma_mm: np.ndarray
    ellipsoid: dict
    distance_mm: float
    sigma_at_camera_mm: float
    sigma_3d_mm: float
    growth_mm_per_m: float
    jackknife_mm: np.ndarray | None = None
    loo_max_mm: float | None = None

    def to_dict(self) -> dict:
        """JSON ``work_point`` mapping."""
        return {"point_mm": self.point_mm.tolist(), "frame": self.frame, "sigma_mm": self.sigma_mm.tolist(),
                "covariance_mm2": self.covariance.tolist(),
                "ellipsoid": {"semi_axes_mm": self.ellipsoid["semi_axes_mm"].tolist(),
                              "axes": self.ellipsoid["axes"].tolist()},
                "distance_mm": self.distance_mm, "sigma_3d_mm": self.sigma_3d_mm,
                "sigma_at_camera_mm": self.sigma_at_camera_mm, "growth_mm_per_m": self.growth_mm_per_m,
                "jackknife_mm": None if self.jackknife_mm is None else self.jackknife_mm.tolist(),
                "loo_max_mm": self.loo_max_mm}

    def summary(self) -> str:
        """Two or three lines: σ per axis, the ellipsoid, the lever arm, the jackknife."""
        p, s, e = self.point_mm, self.sigma_mm, self.ellipsoid["semi_axes_mm"]
        lines = [f"work point ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm in the {self.frame} frame: σ "
                 f"x {s[0]:.3f}, y {s[1]:.3f}, z {s[2]:.3f} mm; ellipsoid semi-axes {e[0]:.3f}, {e[1]:.3f}, "
                 f"{e[2]:.3f} mm (1 σ)",
                 f"  {self.distance_mm:.0f} mm from the camera: 3-D σ {self.sigma_3d_mm:.3f} mm there against "
                 f"{self.sigma_at_camera_mm:.3f} mm at the camera; the rotation's σ adds about "
                 f"{self.growth_mm_per_m:.3g} mm per metre of lever arm"]
        if self.jackknife_mm is not None:
            j = self.jackknife_mm
            lines.append(f"  leave one station out: jackknife σ x {j[0]:.3f}, y {j[1]:.3f}, z {j[2]:.3f} mm; the "
                         f"point moves at most {self.loo_max_mm:.3f} mm between refits")
        return "\n".join(lines)


def work_point_sigma(T, covariance, point_mm, *, frame: str = "flange", refits=(), n_stations: int | None = None
                     ) -> WorkPointSigma:
    """The σ of a work point located through a calibrated transform (module docstring).

    Parameters
    ----------
    T : ndarray (4, 4)
        left_from_camera (flange_from_camera, world_from_camera), mm.
    covariance : ndarray (6, 6)
        Of T's left increment (ω rad, τ mm).
    point_mm : ndarray (3,)
        The work point in T's left frame, mm.
    frame : str
        The left frame's name, for the summary.
    refits : sequence of ndarray (4, 4)
        T of leave-one-station-out refits (for the jackknife), of a fit on ``n_stations``.
    n_stations : int, optional
        Default: the number of refits.
    """
    T = check_transform(T, "transform")
    S = check_array(covariance, "covariance", (6, 6))
    p = check_array(point_mm, "work point", (3,))
    J = point_jacobian(T, p)
    C = J @ S @ J.T
    w, V = np.linalg.eigh((C + C.T) / 2)
    order = np.argsort(w)[::-1]
    d = p - T[:3, 3]
    dist = float(np.linalg.norm(d))
    u = d / dist if dist > 0 else np.array([0.0, 0.0, 1.0])
    growth = float(np.sqrt(max(np.trace(skew(u) @ S[:3, :3] @ skew(u).T), 0.0))) * 1000.0
    jk = loo = None
    if len(refits) >= 2:
        moved = np.array([R @ invert_transform(T) @ np.r_[p, 1.0] for R in refits])[:, :3]
        K = len(moved)
        n = K if n_stations is None else n_stations
        jk = np.sqrt((n - 1) ** 2 / (n * (K - 1)) * np.sum((moved - moved.mean(axis=0)) ** 2, axis=0))
        loo = float(np.linalg.norm(moved - p, axis=1).max())
    return WorkPointSigma(p, frame, C, np.sqrt(np.maximum(np.diag(C), 0.0)),
                          {"semi_axes_mm": np.sqrt(np.maximum(w[order], 0.0)), "axes": V[:, order].T}, dist,
                          float(np.sqrt(max(np.trace(S[3:, 3:]), 0.0))), float(np.sqrt(max(np.trace(C), 0.0))),
                          growth, jk, loo)


def sigma_over_points(T, covariance, points_mm) -> np.ndarray:
    """3-D σ (root of the trace of Cov p), mm, at each of the points (N, 3) of T's left frame."""
    J = point_jacobian(check_transform(T, "transform"), check_array(points_mm, "points", (None, 3)))
    C = J @ np.asarray(covariance, dtype=float) @ np.swapaxes(J, -1, -2)
    return np.sqrt(np.maximum(np.trace(C, axis1=-2, axis2=-1), 0.0))


def world_from_camera_covariance(camera_from_world, covariance) -> np.ndarray:
    """The (6, 6) covariance of world_from_camera's left increment from that of camera_from_world's
    OpenCV parameters (rx, ry, rz rad, tx, ty, tz mm), as ``calib extrinsics`` reports it.

    With C = (R, t) = camera_from_world, R = Exp(r): δφ_C = J_l(r) δr, δt_C = δt; the inverse
    W = (Rᵀ, −Rᵀ t) moves by ``δφ_W = −Rᵀ δφ_C`` and ``δt_W = −Rᵀ [t]× δφ_C − Rᵀ δt_C``.
    """
    from ..transforms import rvec_from_matrix

    C = check_transform(camera_from_world, "camera_from_world")
    S = check_array(covariance, "covariance", (6, 6))
    R, t = C[:3, :3], C[:3, 3]
    Jl = left_jacobian_so3(rvec_from_matrix(R))
    M = np.zeros((6, 6))
    M[:3, :3] = -R.T @ Jl
    M[3:, :3] = -R.T @ skew(t) @ Jl
    M[3:, 3:] = -R.T
    return M @ S @ M.T


def parse_workspace(text: str) -> np.ndarray:
    """``X0,Y0,Z0,X1,Y1,Z1`` (mm): the corners of a box, or a plane when one extent is zero; (2, 3)."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.array([])
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise InputError(f"a workspace is six numbers X0,Y0,Z0,X1,Y1,Z1 (mm), got {text!r}")
    box = v.reshape(2, 3)
    if np.sum(np.abs(box[1] - box[0]) > 0) < 2:
        raise InputError(f"a workspace must span at least two axes (a plane or a box), got {text!r}")
    return box
