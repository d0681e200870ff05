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
import os
import re
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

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


# ---------------------------------------------------------------------------
# Camera files (docs/file-formats.md)

_TSAI_REQUIRED = ("ncx", "nfx", "sensor_dx_mm", "sensor_dy_mm", "cx", "cy")
_TSAI_OPTIONAL = ("sx", "focal_mm", "kappa1", "dist_coeffs", "image_size", "name")
_OPENCV_OPTIONAL = ("dist_coeffs", "pixel_size_mm", "image_size", "name")


def load_camera(path: str | os.PathLike) -> Camera:
    """Read a camera file.

    Three forms are accepted (README, "Camera file"):

    - YAML with ``model: tsai`` and the keys ncx, nfx, sensor_dx_mm, sensor_dy_mm,
      cx, cy, and optionally sx (default 1), focal_mm, kappa1, dist_coeffs;
    - YAML with ``model: opencv``, ``camera_matrix`` (3×3) and optionally
      ``dist_coeffs`` and ``pixel_size_mm``;
    - an OpenCV FileStorage file (``%YAML:1.0`` or XML) with ``camera_matrix`` and
      optionally ``distortion_coefficients``, as OpenCV's calibration sample writes; one
      that ``calib extrinsics --yaml`` wrote also holds the exact camera in ``tsai_camera``.

    Numbers follow YAML 1.2 (``-6e-4`` and ``1e10`` are numbers), and every value must be
    in its plausible range (:data:`PLAUSIBLE`).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Camera

    Raises
    ------
    InputError
        Missing or unreadable file, unknown model, missing, unknown or invalid keys, a
        value out of its plausible range, a malformed FileStorage file. The message names
        the file (and the key).
    """
    from ..io.files import safe_load_yaml

    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", f"camera file {path}") from None
    text = raw.decode("utf-8-sig", errors="replace")
    if not text.strip():
        raise InputError("the file is empty", f"camera file {path}")
    try:
        if text.lstrip().startswith(("%YAML:1.0", "<?xml", "<opencv_storage")) or "!!opencv-matrix" in text:
            return _camera_from_filestorage(path)
        try:
            data = safe_load_yaml(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            raise InputError(f"not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
        if not isinstance(data, dict):
            raise InputError(f"expected a YAML mapping of camera keys, got {type(data).__name__}")
        return camera_from_dict(data)
    except InputError as exc:
        raise exc.with_source(f"camera file {path}") from None


def camera_from_dict(data: dict) -> Camera:
    """Build a :class:`Camera` from a camera-file mapping (see :func:`load_camera`).

    Raises
    ------
    InputError
        Missing, unknown or non-numeric keys, or a value out of its plausible range
        (:data:`PLAUSIBLE`), naming the key.
    """
    model = data.get("model")
    if model not in ("tsai", "opencv"):
        raise InputError(f"key 'model' must be 'tsai' or 'opencv', got {model!r}")
    if model == "tsai":
        _check_keys(data, _TSAI_REQUIRED, _TSAI_OPTIONAL, model)
        values = {k: _plausible(_number(data[k], k), k) for k in _TSAI_REQUIRED}
        for k in ("sx", "focal_mm", "kappa1"):
            if data.get(k) is not None:
                values[k] = _plausible(_number(data[k], k), k)
        if data.get("dist_coeffs") is not None:
            values["dist_coeffs"] = tuple(_plausible(v, "dist_coeffs")
                                          for v in _number_list(data["dist_coeffs"], "dist_coeffs"))
        camera = Camera(**values)
        _check_kappa1_over_image(camera)
        return camera
    _check_keys(data, ("camera_matrix",), _OPENCV_OPTIONAL, model)
    K = _matrix(data["camera_matrix"], "camera_matrix")
    dist = _number_list(data["dist_coeffs"], "dist_coeffs") if data.get("dist_coeffs") is not None else None
    pitch = data.get("pixel_size_mm")
    if pitch is not None:
        if isinstance(pitch, (list, tuple)):
            pitch = _number_list(pitch, "pixel_size_mm")
        else:
            pitch = [_number(pitch, "pixel_size_mm")]
        if len(pitch) not in (1, 2) or min(pitch) <= 0:
            raise InputError(f"`pixel_size_mm` must be one or two numbers > 0, got {data.get('pixel_size_mm')!r}")
    return _from_opencv(K, dist, pitch, "camera_matrix", "dist_coeffs")


#: Plausible range of each camera-file key (inclusive; lengths mm, centres px, κ1 1/mm²).
#: A value outside it is a typing or unit error in the camera file, reported as such.
PLAUSIBLE = {"ncx": (1.0, 1e6), "nfx": (1.0, 1e6), "sensor_dx_mm": (1e-5, 10.0), "sensor_dy_mm": (1e-5, 10.0),
             "pixel_size_mm": (1e-5, 10.0), "cx": (-1e5, 1e5), "cy": (-1e5, 1e5), "sx": (0.1, 10.0),
             "focal_mm": (1e-3, 1e5), "kappa1": (-1.0, 1.0), "dist_coeffs": (-1e4, 1e4),
             "fx": (1e-3, 1e8), "fy": (1e-3, 1e8)}
_PLAUSIBLE_UNITS = {"cx": "px", "cy": "px", "fx": "px", "fy": "px", "kappa1": "1/mm^2", "sx": "", "ncx": "",
                    "nfx": "", "dist_coeffs": ""}


def _plausible(v: float, name: str, key: str | None = None) -> float:
    """``v`` if it is in the plausible range of ``name`` (:data:`PLAUSIBLE`), else an InputError
    naming ``key`` (default ``name``) and the range."""
    lo, hi = PLAUSIBLE[name]
    if not (math.isfinite(v) and lo <= v <= hi):
        label = f"`{name}`" if key is None or key == name else f"`{key}` {name}"
        if lo > 0 and not v > 0:
            raise InputError(f"{label} must be a number > 0, got {v!r}")
        unit = _PLAUSIBLE_UNITS.get(name, "mm")
        unit = f" {unit}" if unit else ""
        raise InputError(f"{label} = {v:g}{unit} is outside the plausible range [{lo:g}, {hi:g}]{unit}")
    return v


#: Plausible κ1 r² at the image corner: -1/3 is where Tsai's r_u = r_d (1 + κ1 r_d²) stops growing
#: with r_d (beyond it two distorted radii give one undistorted radius); +1 doubles the corner's radius.
KAPPA1_CORNER_RANGE = (-1.0 / 3.0, 1.0)


def _check_kappa1_over_image(camera: Camera) -> None:
    """κ1 r² at the image corner (the image taken as [0, 2 C_x] × [0, 2 C_y]) in :data:`KAPPA1_CORNER_RANGE`."""
    if not camera.kappa1:
        return
    r2 = (camera.cx * camera.dx_mm / camera.sx) ** 2 + (camera.cy * camera.sensor_dy_mm) ** 2
    lo, hi = KAPPA1_CORNER_RANGE
    if not lo <= camera.kappa1 * r2 <= hi:
        raise InputError(f"`kappa1` = {camera.kappa1:g} 1/mm^2 is implausible for this sensor: kappa1 r^2 = "
                         f"{camera.kappa1 * r2:.3g} at the image corner (r = {math.sqrt(r2):.3g} mm from cx, cy), "
                         f"expected within [{lo:.3g}, {hi:g}]")


def _from_opencv(K, dist, pitch, k_key: str, dist_key: str) -> Camera:
    """:meth:`Camera.from_camera_matrix` after range checks that name the file's keys."""
    K = check_array(K, k_key, (3, 3))
    for name, (i, j) in (("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))):
        _plausible(float(K[i, j]), name, k_key)
    if dist is not None:
        for v in np.ravel(dist):
            _plausible(float(v), "dist_coeffs", dist_key)
    if pitch is not None:
        for v in pitch:
            _plausible(float(v), "pixel_size_mm")
    return Camera.from_camera_matrix(K, dist, pitch)


_FS_PREFIX = "OpenCV could not parse this FileStorage file"


def _camera_from_filestorage(path: str) -> Camera:
    try:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # a parse error: cv2 raises SystemError with the cv2.error inside
        raise InputError(f"{_FS_PREFIX}: {_cv_message(exc)}") from None
    try:
        if not fs.isOpened():
            raise InputError(_FS_PREFIX)
        if not fs.root().isMap():
            raise InputError("expected a FileStorage mapping of camera keys")
        K = _fs_matrix(fs, "camera_matrix", required=True)
        dist, dist_key = None, "distortion_coefficients"
        for key in ("distortion_coefficients", "dist_coeffs"):
            if not fs.getNode(key).empty():
                dist, dist_key = _fs_matrix(fs, key), key
                break
        pitch_node = fs.getNode("pixel_size_mm")
        if not pitch_node.empty() and not pitch_node.isReal() and not pitch_node.isInt():
            raise InputError("'pixel_size_mm' must be a number")
        pitch = None if pitch_node.empty() else [pitch_node.real()]
        camera = _from_opencv(K, None if dist is None else dist.ravel(), pitch, "camera_matrix", dist_key)
        if not fs.getNode("tsai_camera").empty():
            camera = _tsai_camera_node(fs, camera)
        return camera
    finally:
        fs.release()


def _cv_message(exc: BaseException) -> str:
    """The one-line gist of a cv2.error (which may be chained inside a SystemError)."""
    err = exc if isinstance(exc, cv2.error) else (exc.__cause__ or exc.__context__ or exc)
    text = " ".join(str(err).split())
    m = re.search(r"\((\d+)\): (.*?)'?$", text)  # a parse error: "... in function 'FILE(LINE): PROBLEM'"
    if m:
        return f"line {m[1]}: {m[2]} (truncated or malformed)"
    m = re.search(r"error: \([-\d]+:([^)]*)\) (.*?)(?: in function .*)?$", text)
    return f"{m[1]}: {m[2]}" if m else text


def _fs_matrix(fs, key: str, required: bool = False):
    """An ``!!opencv-matrix`` node as an array, checked before OpenCV reads it."""
    node = fs.getNode(key)
    if node.empty():
        if required:
            raise InputError(f"missing matrix '{key}' (an OpenCV FileStorage camera file needs it)")
        return None
    if not node.isMap():
        raise InputError(f"'{key}' must be an !!opencv-matrix (rows, cols, dt, data), got a "
                         f"{'plain list' if node.isSeq() else 'scalar'}")
    parts = {k: node.getNode(k) for k in ("rows", "cols", "data")}
    missing = [k for k, n in parts.items() if n.empty()]
    if missing:
        raise InputError(f"'{key}' has no '{missing[0]}' (an !!opencv-matrix needs rows, cols, dt, data)")
    if not (parts["rows"].isInt() and parts["cols"].isInt() and parts["data"].isSeq()):
        raise InputError(f"'{key}': rows and cols must be integers and data a list")
    rows, cols, n = int(parts["rows"].real()), int(parts["cols"].real()), parts["data"].size()
    if rows * cols != n:
        raise InputError(f"'{key}': rows x cols = {rows} x {cols} = {rows * cols}, but data has {n} values")
    try:
        m = node.mat()
    except cv2.error as exc:
        raise InputError(f"'{key}' is not a valid !!opencv-matrix: {_cv_message(exc)}") from None
    if m is None:
        raise InputError(f"'{key}' is not an !!opencv-matrix")
    return np.asarray(m, dtype=float)


#: The keys of the ``tsai_camera`` node that ``calib extrinsics --yaml`` writes.
_TSAI_NODE_KEYS = ("ncx", "nfx", "sensor_dx_mm", "sensor_dy_mm", "cx", "cy", "sx", "focal_mm", "kappa1")


def _tsai_camera_node(fs, opencv_camera: Camera) -> Camera:
    """The exact camera of a ``tsai_camera`` node, checked against the file's ``camera_matrix``."""
    node = fs.getNode("tsai_camera")
    if not node.isMap():
        raise InputError("'tsai_camera' must be a mapping")
    values = {}
    for k in _TSAI_NODE_KEYS:
        n = node.getNode(k)
        if n.empty():
            if k == "focal_mm":
                continue
            raise InputError(f"'tsai_camera' has no '{k}'")
        if not (n.isReal() or n.isInt()):
            raise InputError(f"'tsai_camera' key '{k}' must be a number")
        values[k] = _plausible(n.real(), k, f"tsai_camera {k}")
    model = node.getNode("model").string() or "tsai"
    if model not in ("tsai", "opencv"):
        raise InputError(f"'tsai_camera' key 'model' must be tsai or opencv, got {model!r}")
    for k in ("dist_coeffs", "distortion_matrix"):
        if not node.getNode(k).empty():
            m = node.getNode(k).mat()
            if m is None:
                raise InputError(f"'tsai_camera' key '{k}' must be an !!opencv-matrix")
            values[k] = tuple(float(v) for v in np.ravel(m))
    pitch = node.getNode("pitch_known")
    camera = Camera(**values, model=model, pitch_known=bool(pitch.real()) if not pitch.empty() else True)
    if camera.focal_mm is not None:
        K, K_file = camera.camera_matrix(), opencv_camera.camera_matrix()
        diff = np.abs(K - K_file)
        if diff.max() > 1e-9 * np.abs(K_file).max():
            i, j = np.unravel_index(np.argmax(diff), diff.shape)
            raise InputError(f"'camera_matrix' and 'tsai_camera' disagree (was one of them edited?): camera_matrix"
                             f"[{i}][{j}] = {K_file[i, j]:.10g}, tsai_camera gives {K[i, j]:.10g}")
    return camera


def _check_keys(data: dict, required, optional, model):
    missing = [k for k in required if data.get(k) is None]
    if missing:
        raise InputError(f"missing key '{missing[0]}' (model: {model} needs {', '.join(required)})")
    unknown = sorted(set(data) - set(required) - set(optional) - {"model"})
    if unknown:
        raise InputError(f"unknown key '{unknown[0]}' for model: {model} "
                         f"(allowed: {', '.join(required + optional)})")


def _number(v, name) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"`{name}` must be a number, got {v!r}")
    return float(v)


def _number_list(v, name) -> list:
    if not isinstance(v, (list, tuple)):
        raise InputError(f"`{name}` must be a list of numbers, got {v!r}")
    return [_number(x, name) for x in np.ravel(np.array(v, dtype=object))]


def _matrix(v, name) -> np.ndarray:
    if isinstance(v, dict) and {"rows", "cols", "data"} <= set(v):
        rows, cols, data = v["rows"], v["cols"], _number_list(v["data"], name)
        if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in (rows, cols)):
            raise InputError(f"`{name}`: rows and cols must be integers > 0, got {rows!r} and {cols!r}")
        if rows * cols != len(data):
            raise InputError(f"`{name}`: rows x cols = {rows} x {cols} = {rows * cols}, "
                             f"but data has {len(data)} values")
        return check_array(np.reshape(data, (rows, cols)), name, (3, 3))
    return check_array(v, name, (3, 3))
