"""Overlay pictures: what was detected, where the solved pose puts it, and the world axes.

Each PNG shows, on the image:

- detected points: green circles;
- reprojected points: red dots;
- residual vectors (reprojected − detected), magnified by ``gain``: yellow lines;
- the world frame's axes from its origin, ``axis_mm`` long: x red, y green, z blue;
- a caption with the image name, the view's RMS and the gain.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from ..io.safe import write_atomic
from ..transforms import apply_transform, invert_transform
from .detection import read_image
from .masks import Mask
from .views import View, output_stems

GAIN = 20.0


def draw_overlay(gray: np.ndarray, view: View, index: int, mask: Mask, *, gain: float = GAIN) -> np.ndarray:
    """The overlay of image ``index`` of ``view``, shape (H, W, 3), BGR uint8."""
    image = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    det = view.detections[index]
    res = view.result.residuals_px[view.point_slices()[index]]
    scale = max(1, round(max(image.shape[:2]) / 640))
    for uv, r in zip(det.uv_px, res):
        p = tuple(np.round(uv).astype(int))
        cv2.circle(image, p, 4 * scale, (0, 200, 0), scale, cv2.LINE_AA)
        q = tuple(np.round(uv + r).astype(int))
        cv2.circle(image, q, scale + 1, (0, 0, 255), -1, cv2.LINE_AA)
        tip = tuple(np.round(uv + gain * r).astype(int))
        cv2.line(image, p, tip, (0, 220, 255), scale, cv2.LINE_AA)
    axis_mm = 3 * mask.spacing_mm
    camera_from_world = invert_transform(view.result.world_from_camera)
    ends = apply_transform(camera_from_world, np.array([[0, 0, 0], [axis_mm, 0, 0], [0, axis_mm, 0], [0, 0, axis_mm]],
                                                       dtype=float))
    if np.all(ends[:, 2] > 0):
        uv = view.result.camera.project(ends)
        if np.all(np.isfinite(uv)) and np.all(np.abs(uv) < 1e5):
            o = tuple(np.round(uv[0]).astype(int))
            for k, colour in enumerate([(0, 0, 255), (0, 200, 0), (255, 0, 0)]):
                cv2.arrowedLine(image, o, tuple(np.round(uv[k + 1]).astype(int)), colour, 2 * scale, cv2.LINE_AA,
                                tipLength=0.15)
    caption = f"{os.path.basename(view.images[index])}  rms {view.result.rms_px:.3f} px  residuals x{gain:g}"
    cv2.putText(image, caption, (8, 20 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 0, 0), 3 * scale,
                cv2.LINE_AA)
    cv2.putText(image, caption, (8, 20 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (255, 255, 255), scale,
                cv2.LINE_AA)
    return image


def write_overlays(folder: str, views: list, mask: Mask, *, gain: float = GAIN, stems: dict | None = None,
                   write=write_atomic) -> list:
    """Write one PNG per image of every view into ``folder``.

    Parameters
    ----------
    folder : str
    views : list of View
    mask : Mask
    gain : float
        Magnification of the residual vectors.
    stems : dict or None
        Image path -> output stem; default :func:`calib.targets.views.output_stems` of the views' images.
    write : callable(path, bytes)
        How a file is written: :func:`calib.io.write_atomic`, or a run's
        :meth:`calib.outputs.Outputs.write_bytes`.

    Returns
    -------
    list of str
        The paths written, ``folder/<stem>.png``.
    """
    written = []
    if stems is None:
        stems = output_stems([p for view in views for p in view.images])
    for view in views:
        for index, path in enumerate(view.images):
            picture = draw_overlay(read_image(path), view, index, mask, gain=gain)
            ok, png = cv2.imencode(".png", picture)
            out = os.path.join(folder, stems[path] + ".png")
            write(out, png.tobytes())
            written.append(out)
    return written
