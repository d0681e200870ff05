"""Per-station pictures and points files of a hand-eye calibration.

Each station is drawn with :func:`calib.pictures.draw_overlay` from a
:class:`calib.pictures.Reprojection` whose points are reprojected through the **joint hand-eye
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
from functools import partial

import numpy as np

from ..io import save_points, write_atomic
from ..pictures import GAIN, Reprojection, write_overlays
from ..targets.masks import Mask
from ..transforms import invert_transform
from .result import HandEyeResult


def station_reprojections(result: HandEyeResult, images: list, detections: list, mask: Mask) -> list:
    """One :class:`~calib.pictures.Reprojection` per station, reprojected through the solution.

    The station's points are in the mask frame, so the record's "world" is the mask:
    ``world_from_camera`` is mask_from_camera = inv(camera_from_mask_k) of the calibrated chain.

    Parameters
    ----------
    result : HandEyeResult
        From :func:`calib.handeye.calibrate_hand_eye` with the views of ``detections``, in order.
    images : list of str
        The image of each station.
    detections : list of Detection
        The detections the stations were made of (``p_mask``, ``uv_px`` as passed).
    mask : Mask
        For the axes' length (3 mask spacings).

    Returns
    -------
    list of Reprojection
        The calibrated camera, the station's residuals (px, detection order) and RMS.
    """
    if not len(images) == len(detections) == len(result.stations):
        raise ValueError(f"{len(result.stations)} stations, {len(images)} images and {len(detections)} detections")
    return [Reprojection(path, det.uv_px, np.asarray(residuals), float(station["rms_px"]), image=path,
                         world_from_camera=invert_transform(np.asarray(station["camera_from_mask"])),
                         camera=result.camera, axis_mm=3 * mask.spacing_mm)
            for path, det, station, residuals in zip(images, detections, result.stations, result.residuals_px)]


def write_station_overlays(folder: str, result: HandEyeResult, images: list, detections: list, mask: Mask,
                           stems: dict, *, gain: float = GAIN, write=write_atomic) -> list:
    """Write ``folder/<stem>.png`` for every station (:func:`station_reprojections`).

    Parameters
    ----------
    folder : str
    result, images, detections, mask
        As for :func:`station_reprojections`.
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
    return write_overlays(folder, station_reprojections(result, images, detections, mask), stems, gain=gain,
                          write=write)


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
