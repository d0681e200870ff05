"""Overlay pictures: what was detected, where the fit puts it, and the points' frame's axes.

Each PNG shows, on the image:

- detected points: green circles;
- reprojected points: red dots;
- residual vectors (reprojected − detected), magnified by ``gain``: yellow lines;
- the frame's axes from its origin, ``axis_mm`` long: x red, y green, z blue;
- a caption with the image name, the RMS and the gain.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from ..io.safe import write_atomic
from ..targets.detection import read_image
from . import kit
from .record import Reprojection

GAIN = 20.0


def draw_overlay(gray: np.ndarray, record: Reprojection, *, gain: float = GAIN) -> np.ndarray:
    """The overlay of ``record`` on its image ``gray`` (H, W), shape (H, W, 3), BGR uint8."""
    image = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    scale = kit.overlay_scale(image)
    kit.draw_residuals(image, record.uv_px, record.residual_px, gain, scale)
    if record.world_from_camera is not None and record.camera is not None and record.axis_mm is not None:
        kit.draw_axes(image, record.world_from_camera, record.camera, record.axis_mm, scale)
    name = os.path.basename(record.image) if record.image else record.name
    kit.caption(image, f"{name}  rms {record.rms_px:.3f} px  residuals x{gain:g}", scale)
    return image


def write_overlays(folder: str, records: list, stems: dict, *, gain: float = GAIN, write=write_atomic) -> list:
    """Write one PNG per record into ``folder``, drawn on the record's image.

    Parameters
    ----------
    folder : str
    records : list of Reprojection
        Each with its ``image``.
    stems : dict
        Image path -> output stem (:func:`calib.targets.views.output_stems`).
    gain : float
        Magnification of the residual vectors.
    write : callable(path, bytes)
        How a file is written: :func:`calib.io.write_atomic`, or a run's staging writer.

    Returns
    -------
    list of str
        The paths written, ``folder/<stem>.png``.
    """
    written = []
    for record in records:
        picture = draw_overlay(read_image(record.image), record, gain=gain)
        _, png = cv2.imencode(".png", picture)
        out = os.path.join(folder, stems[record.image] + ".png")
        write(out, png.tobytes())
        written.append(out)
    return written
