"""Tsai's pinhole camera with frame-buffer scaling (paper 2, eqs 1–2).

Pinhole (eq 1), camera frame (x right, y down, z along the optical axis)::

    x_i = f x_s / z_s,   y_i = f y_s / z_s          (image plane, mm)

Frame buffer (eq 2)::

    x_f = S_x x_i / d_x + C_x,   y_f = y_i / d_y + C_y,   d_x = d_x' N_cx / N_fx

Lens distortion (not in paper 2) is removed before solving:

- Tsai's κ1, as in Willson's code: ``x_u = x_d (1 + κ1 r_d²)``, r_d in mm on the
  image plane (of the distorted point).
- OpenCV's ``dist_coeffs`` (k1, k2, p1, p2[, k3[, k4, k5, k6]]) defined on the
  normalised coordinates of the camera file's own matrix.

The OpenCV matrix equivalent to a Tsai camera is ``fx = f S_x / d_x``,
``fy = f / d_y``, ``cx = C_x``, ``cy = C_y``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..checks import check_array
from ..errors import InputError

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)


@dataclass(frozen=True)
class Camera:
    """Intrinsics of a Tsai frame-buffer camera.

    Attributes
    ----------
    ncx : float
        N_cx, sensor elements per line.
    nfx : float
        N_fx, pixels the frame grabber samples per line.
    sensor_dx_mm : float
        d_x', centre spacing of sensor elements along a line, mm.
    sensor_dy_mm : float
        d_y, spacing between lines, mm.
    cx, cy : float
        Image centre (C_x, C_y), px.
    sx : float
        Horizontal scale factor S_x (the initial value where it is estimated).
    focal_mm : float or None
        Effective focal length f, mm; None when unknown.
    kappa1 : float
        Tsai's radial distortion κ1, 1/mm².
    dist_coeffs : tuple of float or None
        OpenCV distortion coefficients, relative to :meth:`camera_matrix` of this
        file's own f and S_x.
    pitch_known : bool
        False for an OpenCV camera file without ``pixel_size_mm``: the pitch is then
        taken as 1 so that "mm" on the image plane are pixel units, and focal lengths
        are in px.
    model : str
        "tsai" or "opencv", the form it was read from.
    distortion_matrix : tuple of 9 float or None
        The OpenCV matrix that ``dist_coeffs`` were calibrated with (row-major),
        set from the file's own f and S_x; it does not change when f or S_x are
        re-solved.
    """

    ncx: float
    nfx: float
    sensor_dx_mm: float
    sensor_dy_mm: float
    cx: float
    cy: float
    sx: float = 1.0
    focal_mm: float | None = None
    kappa1: float = 0.0
    dist_coeffs: tuple | None = None
    pitch_known: bool = True
    model: str = "tsai"
    distortion_matrix: tuple | None = None

    def __post_init__(self):
        for name in ("ncx", "nfx", "sensor_dx_mm", "sensor_dy_mm", "sx"):
            _check_positive(getattr(self, name), name)
        for name in ("cx", "cy", "kappa1"):
            _check_finite(getattr(self, name), name)
        if self.focal_mm is not None:
            _check_positive(self.focal_mm, "focal_mm")
        if self.dist_coeffs is not None:
            d = tuple(float(v) for v in np.ravel(self.dist_coeffs))
            if len(d) not in (4, 5, 8, 12, 14) or not all(map(math.isfinite, d)):
                raise InputError(f"Expected `dist_coeffs` to have 4, 5, 8, 12 or 14 finite values, got {len(d)}")
            object.__setattr__(self, "dist_coeffs", d if any(d) else None)
            if self.dist_coeffs is not None and self.kappa1 != 0.0:
                raise InputError("give either Tsai's kappa1 or OpenCV dist_coeffs, not both")
            if self.dist_coeffs is not None and self.focal_mm is None and self.distortion_matrix is None:
                raise InputError("OpenCV dist_coeffs need the camera matrix they were calibrated with (focal_mm)")
            if self.dist_coeffs is not None and self.distortion_matrix is None:
                # The coefficients belong to this file's matrix; keep it when f or S_x are re-solved.
                object.__setattr__(self, "distortion_matrix", tuple(self.camera_matrix().ravel()))

    # -- eq 2 -------------------------------------------------------------
    @property
    def dx_mm(self) -> float:
        """d_x = d_x' N_cx / N_fx, the frame-buffer pixel spacing along x, mm (eq 2)."""
        return self.sensor_dx_mm * self.ncx / self.nfx

    @property
    def has_distortion(self) -> bool:
        return self.kappa1 != 0.0 or self.dist_coeffs is not None

    @property
    def focal_is_calibrated(self) -> bool:
        """True when this camera's f is a calibration to keep, False when it is a nominal start.

        The default of every solver follows it: an ``opencv`` camera file holds a calibrated
        camera matrix, so f is kept (solvePnP's answer); a ``tsai`` file's ``focal_mm`` is the
        nominal lens value, so f is estimated from it, as in paper 2. ``fix_focal`` (CLI
        ``--fix-focal``) and ``estimate=("f",)`` (``--estimate f``) override it either way.
        """
        return self.model == "opencv" and self.focal_mm is not None

    def replace(self, **changes) -> Camera:
        """A copy with some fields changed (e.g. ``focal_mm``, ``sx``)."""
        return dataclasses.replace(self, **changes)

    def camera_matrix(self, focal_mm: float | None = None, sx: float | None = None) -> np.ndarray:
        """OpenCV camera matrix, shape (3, 3), px: fx = f S_x / d_x, fy = f / d_y.

        Parameters
        ----------
        focal_mm, sx : float, optional
            Override this camera's f and S_x (for a solved camera).
        """
        f = self.focal_mm if focal_mm is None else focal_mm
        if f is None:
            raise InputError("the camera has no focal length (focal_mm) to build a camera matrix from")
        s = self.sx if sx is None else sx
        return np.array([[f * s / self.dx_mm, 0.0, self.cx], [0.0, f / self.sensor_dy_mm, self.cy], [0.0, 0.0, 1.0]])

    def undistort_pixels(self, uv_px: np.ndarray) -> np.ndarray:
        """Remove lens distortion, returning ideal pinhole pixels of this camera (N, 2), px."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        if self.dist_coeffs is not None:
            K = np.reshape(self.distortion_matrix, (3, 3))
            out = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, np.array(self.dist_coeffs), None, K,
                                      criteria=_UNDISTORT_CRITERIA)
            return out.reshape(-1, 2)
        if self.kappa1 != 0.0:
            return self.image_mm_to_pixels(self.pixels_to_image_mm(uv), distort=False)
        return uv.copy()

    def pixels_to_image_mm(self, uv_px: np.ndarray, sx: float | None = None) -> np.ndarray:
        """Frame-buffer pixels to undistorted image-plane coordinates (inverse of eq 2).

        Parameters
        ----------
        uv_px : ndarray, shape (N, 2)
            (x_f, y_f), px, as observed (distorted).
        sx : float, optional
            S_x to use instead of ``self.sx``.

        Returns
        -------
        xy_mm : ndarray, shape (N, 2)
            (x_i, y_i) on the image plane, mm, lens distortion removed.
        """
        s = self.sx if sx is None else sx
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        if self.dist_coeffs is not None:
            uv = self.undistort_pixels(uv)
        xy = (uv - (self.cx, self.cy)) * (self.dx_mm / s, self.sensor_dy_mm)
        if self.kappa1 != 0.0:
            xy = xy * (1.0 + self.kappa1 * np.sum(xy**2, axis=1))[:, None]
        return xy

    def image_mm_to_pixels(self, xy_mm: np.ndarray, sx: float | None = None, distort: bool = True) -> np.ndarray:
        """Undistorted image-plane coordinates to frame-buffer pixels (eq 2).

        Parameters
        ----------
        xy_mm : ndarray, shape (N, 2)
            (x_i, y_i), mm, undistorted.
        sx : float, optional
            S_x to use instead of ``self.sx``.
        distort : bool
            Apply this camera's lens distortion (default True).

        Returns
        -------
        uv_px : ndarray, shape (N, 2), px.
        """
        s = self.sx if sx is None else sx
        xy = np.asarray(xy_mm, dtype=float).reshape(-1, 2)
        if distort and self.kappa1 != 0.0:
            xy = xy * tsai_distortion_factor(np.hypot(xy[:, 0], xy[:, 1]), self.kappa1)[:, None]
        uv = np.column_stack([xy[:, 0] * s / self.dx_mm + self.cx, xy[:, 1] / self.sensor_dy_mm + self.cy])
        if distort and self.dist_coeffs is not None:
            K = np.reshape(self.distortion_matrix, (3, 3))
            norm = np.column_stack([(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(uv))])
            uv, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), K, np.array(self.dist_coeffs))
            uv = uv.reshape(-1, 2)
        return uv

    def project(self, p_camera: np.ndarray, focal_mm: float | None = None, sx: float | None = None,
                distort: bool = True) -> np.ndarray:
        """Project points in the camera frame to pixels (eqs 1–2).

        Parameters
        ----------
        p_camera : ndarray, shape (N, 3)
            Points in the camera frame, mm; z > 0 in front of the camera.
        focal_mm, sx : float, optional
            Override f and S_x.
        distort : bool
            Apply lens distortion.

        Returns
        -------
        uv_px : ndarray, shape (N, 2), px.
        """
        f = self.focal_mm if focal_mm is None else focal_mm
        if f is None:
            raise InputError("the camera has no focal length (focal_mm) to project with")
        p = np.asarray(p_camera, dtype=float).reshape(-1, 3)
        xy = f * p[:, :2] / p[:, 2:3]
        return self.image_mm_to_pixels(xy, sx=sx, distort=distort)

    @classmethod
    def from_camera_matrix(cls, camera_matrix, dist_coeffs=None, pixel_size_mm=None) -> Camera:
        """Tsai camera equivalent to an OpenCV camera matrix.

        Parameters
        ----------
        camera_matrix : array_like, shape (3, 3)
            [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], px. Skew must be zero.
        dist_coeffs : array_like, optional
            OpenCV distortion coefficients.
        pixel_size_mm : float or (float, float), optional
            Pixel pitch (d_x, d_y) in mm. Without it the pitch is 1, so f is in px.

        Returns
        -------
        Camera
            With N_cx = N_fx, d_y = pitch, f = fy d_y and S_x = fx d_x / f.
        """
        K = check_array(camera_matrix, "camera_matrix", (3, 3))
        if (abs(K[0, 1]) > 1e-9 * abs(K[0, 0]) or np.any(np.abs(K[2] - [0, 0, 1]) > 1e-12) or K[1, 0]
                or K[0, 0] <= 0 or K[1, 1] <= 0):
            raise InputError("Expected `camera_matrix` of the form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                             f"with fx, fy > 0, got {np.array2string(K, separator=', ')}")
        pitch_known = pixel_size_mm is not None
        px, py = np.broadcast_to(np.asarray(1.0 if pixel_size_mm is None else pixel_size_mm, dtype=float), (2,))
        f = K[1, 1] * py
        return cls(ncx=1.0, nfx=1.0, sensor_dx_mm=float(px), sensor_dy_mm=float(py), cx=float(K[0, 2]),
                   cy=float(K[1, 2]), sx=float(K[0, 0] * px / f), focal_mm=float(f),
                   dist_coeffs=None if dist_coeffs is None else tuple(np.ravel(dist_coeffs)),
                   pitch_known=pitch_known, model="opencv")

    def to_dict(self) -> dict:
        """The camera as the ``model: tsai`` YAML mapping (docs/file-formats.md)."""
        d = {"model": "tsai", "ncx": self.ncx, "nfx": self.nfx, "sensor_dx_mm": self.sensor_dx_mm,
             "sensor_dy_mm": self.sensor_dy_mm, "sx": self.sx, "cx": self.cx, "cy": self.cy}
        if self.focal_mm is not None:
            d["focal_mm"] = self.focal_mm
        if self.kappa1:
            d["kappa1"] = self.kappa1
        if self.dist_coeffs is not None:
            d["dist_coeffs"] = list(self.dist_coeffs)
        return {k: (float(v) if isinstance(v, (int, float, np.floating)) and k != "model" else v) for k, v in d.items()}


def tsai_distortion_factor(r_u: np.ndarray, kappa1: float) -> np.ndarray:
    """r_d / r_u for Tsai's model r_u = r_d (1 + κ1 r_d²), solved by Newton's method."""
    r_d = r_u.copy()
    for _ in range(50):
        g = r_d * (1.0 + kappa1 * r_d**2) - r_u
        r_d = r_d - g / (1.0 + 3.0 * kappa1 * r_d**2)
        if np.all(np.abs(g) <= 1e-15 * (1.0 + r_u)):
            break
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(r_u > 0, r_d / np.where(r_u > 0, r_u, 1.0), 1.0)


def _check_positive(v, name):
    if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0):
        raise InputError(f"`{name}` must be a number > 0, got {v!r}")


def _check_finite(v, name):
    if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v)):
        raise InputError(f"`{name}` must be a finite number, got {v!r}")
