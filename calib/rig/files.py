"""The files of a rig: the OpenCV FileStorage of the pair that ``cv2.stereoRectify`` users read
(M1, D1, M2, D2, R, T, E, F, R1, R2, P1, P2, Q), or of N cameras, and one camera file per
camera (:func:`calib.io.opencv_yaml.write_camera_yaml`) for ``calib extrinsics`` and ``calib
handeye``."""

from __future__ import annotations

import os

import cv2
import numpy as np

from ..io.opencv_yaml import write_camera_yaml
from ..io.safe import write_atomic

__all__ = ["write_rig_yaml", "camera_file_paths", "write_camera_files"]


def write_rig_yaml(path: str | os.PathLike, result) -> None:
    """Write the rig as an OpenCV FileStorage YAML file, atomically.

    Every camera i (1-based, in input order): ``M<i>`` (3 × 3), ``D<i>`` (OpenCV's
    dist_coeffs), ``rig_from_camera<i>`` (4 × 4, mm) and ``camera_name<i>``; ``image_width``,
    ``image_height`` of camera 1; for two cameras also ``R``, ``T`` (x₂ = R x₁ + T, mm), ``E``,
    ``F`` as ``cv2.stereoCalibrate`` returns them and ``R1``, ``R2``, ``P1``, ``P2``, ``Q`` of
    ``cv2.stereoRectify`` (its defaults: CALIB_ZERO_DISPARITY, alpha −1), and the average
    epipolar error in px.
    """
    fs = cv2.FileStorage(os.fspath(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    w, h = result.image_size(0)
    fs.write("image_width", int(w))
    fs.write("image_height", int(h))
    fs.write("n_cameras", len(result.names))
    fs.write("reference", result.names[result.reference])
    for c, name in enumerate(result.names):
        K, D = result.opencv_camera(c)
        fs.write(f"camera_name{c + 1}", name)
        fs.write(f"M{c + 1}", K)
        fs.write(f"D{c + 1}", np.asarray(D, float).reshape(1, -1))
        fs.write(f"rig_from_camera{c + 1}", result.rig_from_camera(c))
    stereo = result.stereo()
    if stereo is not None:
        for key in ("R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q"):
            fs.write(key, np.asarray(stereo[key], float).reshape(3, 1) if key == "T" else np.asarray(stereo[key]))
        fs.write("epipolar_error_px", float(stereo["epipolar_error_px"]))
    fs.write("rms_px", float(result.rms_px))
    write_atomic(path, fs.releaseAndGetString())


def camera_file_paths(path: str, names: list) -> list:
    """The camera files beside the rig file ``path``: ``rig.yml`` -> ``rig-left.yml``, ``rig-right.yml``."""
    stem, ext = os.path.splitext(path)
    return [f"{stem}-{name}{ext or '.yml'}" for name in names]


def write_camera_files(paths: list, result, write=None) -> None:
    """Write one camera file per camera (``write(path, writer, *args)``, default direct)."""
    write = write or (lambda p, f, *a: f(p, *a))
    for c, path in enumerate(paths):
        write(path, lambda p, c=c: write_camera_yaml(p, result.cameras[c], image_size=result.image_size(c),
                                                     extra={"rms_px": float(result.camera_rms()[c])}))
