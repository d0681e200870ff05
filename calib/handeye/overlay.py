"""Per-station pictures and points files of a hand-eye calibration.

Each station is drawn with :func:`calib.targets.overlay.draw_overlay`, as a one-image
:class:`calib.targets.views.View` whose points are reprojected through the **joint hand-eye
solution** (the station's ``camera_from_mask`` from the calibrated chain
``inv(X) @ A_k @ Y``, with any robot-pose correction, and the refined intrinsics), not
through the station's own single-view pose. So the picture shows:

- detected points: green circles;
- reprojected points: red dots, ``detected + residual`` with the residuals of
  :attr:`calib.handeye.HandEyeResult.residuals_px`;
- residual vectors, magnified: yellow lines;
- the mask frame's axes, placed by the chain (x red, y green, z blue);
- a caption with the image name, the station's RMS and the gain.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

from ..camera import Camera
from ..io import save_points, write_atomic
from ..targets.detection import read_image
from ..targets.masks import Mask
from ..targets.overlay import GAIN, draw_overlay
from ..targets.views import View
from ..transforms import invert_transform
from .result import HandEyeResult


@dataclass(frozen=True)
class StationProjection:
    """A station as :func:`calib.targets.overlay.draw_overlay` reads a view's result.

    The station's points are in the mask frame, so the overlay's "world" is the mask.

    Attributes
    ----------
    world_from_camera : ndarray (4, 4)
        mask_from_camera = inv(camera_from_mask_k) of the calibrated chain, mm.
    camera : Camera
        The calibrated camera (refined f, S_x and extras).
    residuals_px : ndarray (N, 2)
        Reprojected through the chain minus detected, px, in detection order.
    rms_px : float
        The station's RMS, px.
    """

    world_from_camera: np.ndarray
    camera: Camera
    residuals_px: np.ndarray
    rms_px: float


def station_views(result: HandEyeResult, images: list, detections: list) -> list:
    """One :class:`~calib.targets.views.View` per station, reprojected through the solution.

    Parameters
    ----------
    result : HandEyeResult
        From :func:`calib.handeye.calibrate_hand_eye` with the views of ``detections``, in order.
    images : list of str
        The image of each station.
    detections : list of Detection
        The detections the stations were made of (``p_mask``, ``uv_px`` as passed).

    Returns
    -------
    list of View
        ``view.result`` is a :class:`StationProjection`.
    """
    if not len(images) == len(detections) == len(result.stations):
        raise ValueError(f"{len(result.stations)} stations, {len(images)} images and {len(detections)} detections")
    views = []
    for path, det, station, residuals in zip(images, detections, result.stations, result.residuals_px):
        fit = StationProjection(invert_transform(np.asarray(station["camera_from_mask"])), result.camera,
                                np.asarray(residuals), float(station["rms_px"]))
        views.append(View([path], [det], [None], fit))
    return views


def write_station_overlays(folder: str, result: HandEyeResult, images: list, detections: list, mask: Mask,
                           stems: dict, *, gain: float = GAIN, write=write_atomic) -> list:
    """Write ``folder/<stem>.png`` for every station (:func:`station_views`).

    Parameters
    ----------
    folder : str
    result, images, detections
        As for :func:`station_views`.
    mask : Mask
        For the axes' length (3 mask spacings).
    stems : dict
        Image path -> output stem (:func:`calib.targets.views.output_stems`).
    gain : float
        Magnification of the residual vectors.
    write : callable(path, bytes)
        :func:`calib.io.write_atomic`, or a run's ``Outputs.write_bytes``.

    Returns
    -------
    list of str
        The paths written.
    """
    written = []
    for view in station_views(result, images, detections):
        picture = draw_overlay(read_image(view.images[0]), view, 0, mask, gain=gain)
        _, png = cv2.imencode(".png", picture)
        out = os.path.join(folder, stems[view.images[0]] + ".png")
        write(out, png.tobytes())
        written.append(out)
    return written


def write_station_points(folder: str, images: list, detections: list, stems: dict, *, write=None) -> list:
    """Write each station's detected correspondences as ``folder/<stem>.txt`` (Tsai's
    ``xw yw zw Xf Yf`` format, :func:`calib.io.save_points`): mask-frame points (mm) and
    their detected pixels.

    ``write``: callable(path, writer, *args) that stages a file (a run's ``Outputs.write``);
    default: write directly.
    """
    written = []
    for path, det in zip(images, detections):
        out = os.path.join(folder, stems[path] + ".txt")
        header = f"calib handeye: {os.path.basename(path)}, mask frame"
        writer = partial(save_points, header=header)
        if write is None:
            writer(out, det.p_mask, det.uv_px)
        else:
            write(out, writer, det.p_mask, det.uv_px)
        written.append(out)
    return written
