"""OpenCV FileStorage YAML output: cameras as OpenCV's ``camera_matrix`` and
``distortion_coefficients`` (fitted where the camera's distortion model is not OpenCV's) plus
the exact camera (``tsai_camera``), and the poses of solved views."""

from __future__ import annotations

import os

import cv2
import numpy as np

from .safe import write_atomic

#: Grid of the κ1 → OpenCV fit: points per side over the image.
DISTORTION_FIT_GRID = 41


def opencv_distortion(camera) -> tuple[np.ndarray, dict | None]:
    """OpenCV distortion coefficients of ``camera``, relative to ``camera.camera_matrix()``.

    Exact when the camera has none, or OpenCV coefficients of that same matrix. Otherwise
    (Tsai's κ1, or coefficients of another matrix) ``(k1, k2, p1, p2, k3)`` are fitted by
    linear least squares on the pixels of a 41 × 41 grid over the image (taken as
    ``[0, 2 C_x] × [0, 2 C_y]``); κ1 is radially symmetric, so its p1 = p2 = 0.

    Parameters
    ----------
    camera : Camera
        With ``focal_mm``.

    Returns
    -------
    dist : ndarray, shape (n,)
        OpenCV's coefficients.
    fit : dict or None
        For a fit: ``rms_px`` and ``max_px``, the distance on the grid between the pixels of
        OpenCV's model with ``dist`` and those of the camera's own model; ``points``; None
        when exact.
    """
    K = camera.camera_matrix()
    if not camera.has_distortion:
        return np.zeros(5), None
    if camera.dist_coeffs is not None and np.allclose(camera.distortion_matrix, K.ravel(), rtol=1e-12, atol=0):
        return np.array(camera.dist_coeffs, dtype=float), None
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    half = [c if abs(c) >= 1.0 else 100.0 for c in (abs(cx), abs(cy))]
    g = np.linspace(-1.0, 1.0, DISTORTION_FIT_GRID)
    uv_d = np.column_stack([a.ravel() for a in np.meshgrid(cx + half[0] * g, cy + half[1] * g)])
    ideal = camera.undistort_pixels(uv_d)
    x, y = (ideal[:, 0] - cx) / fx, (ideal[:, 1] - cy) / fy
    r2 = x * x + y * y
    # u_d - (fx x + cx) = fx [x r2, x r4, 2xy, r2 + 2x², x r6] . (k1, k2, p1, p2, k3), and v likewise
    A = np.vstack([fx * np.column_stack([x * r2, x * r2**2, 2 * x * y, r2 + 2 * x * x, x * r2**3]),
                   fy * np.column_stack([y * r2, y * r2**2, r2 + 2 * y * y, 2 * x * y, y * r2**3])])
    b = np.concatenate([uv_d[:, 0] - (fx * x + cx), uv_d[:, 1] - (fy * y + cy)])
    cols = [0, 1, 4] if camera.dist_coeffs is None else [0, 1, 2, 3, 4]  # κ1: radial only
    scale = np.linalg.norm(A[:, cols], axis=0)
    scale[scale == 0] = 1.0
    dist = np.zeros(5)
    dist[cols] = np.linalg.lstsq(A[:, cols] / scale, b, rcond=None)[0] / scale
    model, _ = cv2.projectPoints(np.column_stack([x, y, np.ones_like(x)]), np.zeros(3), np.zeros(3), K, dist)
    err = np.linalg.norm(model.reshape(-1, 2) - uv_d, axis=1)
    return dist, {"rms_px": float(np.sqrt(np.mean(err**2))), "max_px": float(err.max()), "points": len(err)}


def _write_camera(fs, camera) -> None:
    """camera_matrix, distortion_coefficients (with the fit's residual) and the exact camera."""
    dist, fit = opencv_distortion(camera)
    fs.write("camera_matrix", camera.camera_matrix())
    fs.write("distortion_coefficients", dist.reshape(-1, 1))
    if fit is not None:
        what = "Tsai's kappa1" if camera.kappa1 else "the coefficients of another camera matrix"
        fs.writeComment(f"distortion_coefficients (k1, k2, p1, p2, k3) fitted to {what} on {fit['points']} "
                        f"points over the image: residual rms {fit['rms_px']:.3g} px, max {fit['max_px']:.3g} px")
        fs.write("distortion_fit_rms_px", fit["rms_px"])
        fs.write("distortion_fit_max_px", fit["max_px"])
    fs.startWriteStruct("tsai_camera", cv2.FILE_NODE_MAP)
    fs.write("model", camera.model)
    for key in ("ncx", "nfx", "sensor_dx_mm", "sensor_dy_mm", "cx", "cy", "sx", "focal_mm", "kappa1"):
        fs.write(key, float(getattr(camera, key)))
    fs.write("pitch_known", int(camera.pitch_known))
    if camera.dist_coeffs is not None:
        fs.write("dist_coeffs", np.array(camera.dist_coeffs, dtype=float).reshape(-1, 1))
        fs.write("distortion_matrix", np.reshape(camera.distortion_matrix, (3, 3)))
    fs.endWriteStruct()


def write_camera_yaml(path: str | os.PathLike, camera, *, image_size=None, extra: dict | None = None) -> None:
    """Write one camera as an OpenCV FileStorage YAML camera file, atomically.

    ``image_width``, ``image_height`` (with ``image_size``, px), the camera as
    :func:`write_opencv_yaml` writes it (``camera_matrix``, ``distortion_coefficients``,
    ``tsai_camera``), then the numbers of ``extra`` (name: float or int).
    """
    fs = cv2.FileStorage(os.fspath(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    if image_size is not None:
        fs.write("image_width", int(image_size[0]))
        fs.write("image_height", int(image_size[1]))
    _write_camera(fs, camera)
    for key, value in (extra or {}).items():
        fs.write(key, value)
    write_atomic(path, fs.releaseAndGetString())


def write_opencv_yaml(path: str | os.PathLike, views: list, camera=None) -> None:
    """Write poses and their cameras as an OpenCV FileStorage YAML file, atomically.

    The top level holds one camera; each view holds its own. A camera is written as
    OpenCV's ``camera_matrix`` and ``distortion_coefficients`` (fitted where the model is
    not OpenCV's, with ``distortion_fit_rms_px`` / ``distortion_fit_max_px``: see
    :func:`opencv_distortion`), and as ``tsai_camera``: N_cx, N_fx, the pitches d_x', d_y,
    C_x, C_y, S_x, f and κ1, from which :func:`calib.load_camera` reads the same camera back.

    Parameters
    ----------
    views : list of (str, ExtrinsicsResult)
        Written as the sequence ``views`` of maps with image, rvec, tvec (camera_from_world,
        mm), the view's solved camera, focal_length and focal_length_unit ("mm" or "px"),
        focal_length_mm (when the camera's pixel pitch is known), sx, rms_px, n_points.
    camera : Camera, optional
        The top-level camera; default the first view's solved camera.
    """
    camera = views[0][1].camera if camera is None else camera
    fs = cv2.FileStorage(os.fspath(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    if len(views) > 1 and any(r.camera != camera for _, r in views):
        fs.writeComment(f"the top-level camera is that of the view {views[0][0]}; each view holds its own")
    _write_camera(fs, camera)
    fs.write("n_views", len(views))
    fs.startWriteStruct("views", cv2.FILE_NODE_SEQ)
    for name, result in views:
        fs.startWriteStruct("", cv2.FILE_NODE_MAP)
        fs.write("image", name)
        fs.write("rvec", result.rvec.reshape(3, 1))
        fs.write("tvec", result.tvec.reshape(3, 1))
        _write_camera(fs, result.camera)
        fs.write("focal_length", float(result.focal_length))
        fs.write("focal_length_unit", result.focal_length_unit)
        if result.focal_length_mm is not None:
            fs.write("focal_length_mm", result.focal_length_mm)
        fs.write("sx", float(result.sx))
        fs.write("rms_px", float(result.rms_px))
        fs.write("n_points", int(result.n_points))
        fs.endWriteStruct()
    fs.endWriteStruct()
    write_atomic(path, fs.releaseAndGetString())
