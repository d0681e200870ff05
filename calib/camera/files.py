"""Camera files (docs/file-formats.md): ``model: tsai`` and ``model: opencv`` YAML, and OpenCV
FileStorage calibrations (``%YAML:1.0`` or XML, as OpenCV's calibration sample writes them, or
as ``calib extrinsics --yaml`` writes them with the exact camera in ``tsai_camera``).

Every value is checked against its plausible range (:data:`PLAUSIBLE`), and every error
names the file and the key.
"""

from __future__ import annotations

import math
import os
import re

import cv2
import numpy as np

from ..checks import brief, check_array, check_image_size
from ..errors import InputError
from ..io.read import MAX_DOCUMENT_BYTES, MAX_FILESTORAGE_BYTES, decode_utf8, parse_yaml, read_bytes
from .intrinsics import Camera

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
    path = os.fspath(path)
    source = f"camera file {path}"
    text = decode_utf8(read_bytes(path, source, MAX_FILESTORAGE_BYTES), source)
    if not text.strip():
        raise InputError("the file is empty", source)
    try:
        if text.lstrip().startswith(("%YAML:1.0", "<?xml", "<opencv_storage")) or "!!opencv-matrix" in text:
            return _camera_from_filestorage(text)
        if len(text.encode("utf-8")) > MAX_DOCUMENT_BYTES:
            raise InputError(f"the file is over the limit of {MAX_DOCUMENT_BYTES:,} bytes for a YAML camera file")
        data = parse_yaml(text)
        if not isinstance(data, dict):
            raise InputError(f"expected a YAML mapping of camera keys, got {type(data).__name__}")
        return camera_from_dict(data)
    except InputError as exc:
        raise exc.with_source(source) from None


def camera_image_size(path: str | os.PathLike) -> tuple | None:
    """The image size (width, height) px that a camera file holds (``image_size: [W, H]`` in
    YAML, ``image_width`` and ``image_height`` in FileStorage, as ``calib intrinsics --yaml``
    writes them), or None. The file is read as :func:`load_camera` reads it (call that first:
    its errors are the file's)."""
    path = os.fspath(path)
    source = f"camera file {path}"
    text = decode_utf8(read_bytes(path, source, MAX_FILESTORAGE_BYTES), source)
    try:
        if text.lstrip().startswith(("%YAML:1.0", "<?xml", "<opencv_storage")) or "!!opencv-matrix" in text:
            fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
            try:
                w, h = fs.getNode("image_width"), fs.getNode("image_height")
                size = None if w.empty() or h.empty() else (w.real(), h.real())
            finally:
                fs.release()
        else:
            size = parse_yaml(text).get("image_size")
        return None if size is None else check_image_size(size)
    except (InputError, AttributeError, cv2.error, SystemError) as exc:
        raise InputError(f"image size: {exc}", source) from None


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
        raise InputError(f"key 'model' must be 'tsai' or 'opencv', got {brief(model)}")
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
            raise InputError(f"`pixel_size_mm` must be one or two numbers > 0, got {brief(data.get('pixel_size_mm'))}")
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
            raise InputError(f"{label} must be a number > 0, got {brief(v)}")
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


def _camera_from_filestorage(text: str) -> Camera:
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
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
        raise InputError(f"'tsai_camera' key 'model' must be tsai or opencv, got {brief(model)}")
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
        raise InputError(f"unknown key {brief(unknown[0])} for model: {model} "
                         f"(allowed: {', '.join(required + optional)})")


def _number(v, name) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"`{name}` must be a number, got {brief(v)}")
    return float(v)


def _number_list(v, name) -> list:
    if not isinstance(v, (list, tuple)):
        raise InputError(f"`{name}` must be a list of numbers, got {brief(v)}")
    return [_number(x, name) for x in np.ravel(np.array(v, dtype=object))]


def _matrix(v, name) -> np.ndarray:
    if isinstance(v, dict) and {"rows", "cols", "data"} <= set(v):
        rows, cols, data = v["rows"], v["cols"], _number_list(v["data"], name)
        if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in (rows, cols)):
            raise InputError(f"`{name}`: rows and cols must be integers > 0, got {brief(rows)} and {brief(cols)}")
        if rows * cols != len(data):
            raise InputError(f"`{name}`: rows x cols = {rows} x {cols} = {rows * cols}, "
                             f"but data has {len(data)} values")
        return check_array(np.reshape(data, (rows, cols)), name, (3, 3))
    return check_array(v, name, (3, 3))
