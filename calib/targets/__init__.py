"""Calibration targets: mask files (:mod:`.masks`), their detection in images
(:mod:`.detection`, with one module per target kind: :mod:`.circles`, :mod:`.chessboard`,
:mod:`.charuco`; the canonical order in :mod:`.ordering`) and the images' views as detected
(:mod:`.views`: the mask's shots together, every other image alone). Solving them is the
solvers' part (the single-view solver's ``solve_views``, :func:`calib.calibrate_intrinsics`): this
package imports none."""

from .detection import Detection, ImageError, MaskNotFoundError, detect, detect_file, read_image
from .masks import TYPES, Mask, load_mask, mask_from_dict
from .views import DetectedView, Failure, detect_all, views_from_detections

__all__ = [
    "TYPES", "Mask", "load_mask", "mask_from_dict",
    "Detection", "ImageError", "MaskNotFoundError", "detect", "detect_file", "read_image",
    "DetectedView", "Failure", "detect_all", "views_from_detections",
]
