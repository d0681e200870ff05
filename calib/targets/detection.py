"""Finding mask points in images with OpenCV, in the order of :mod:`calib.targets.masks`.

- circles / acircles (:mod:`.circles`): a tuned ``SimpleBlobDetector`` (:func:`~.circles.detect_blobs`),
  then the grid search of ``cv2.findCirclesGrid`` on its centres (:func:`grid_of_points`), tried
  for dark dots on a light ground and then light on dark;
- chessboard (:mod:`.chessboard`): the classic ``cv2.findChessboardCorners``, falling back to
  ``cv2.findChessboardCornersSB`` with OpenCV's default flags and then with its accuracy
  mode (:data:`CHESSBOARD_DETECTORS`); the corners are refined by ``cv2.cornerSubPix``;
- charuco (:mod:`.charuco`): ``cv2.aruco.CharucoDetector``; partial boards give the corners seen.

Then the order is made unambiguous (see :mod:`calib.targets.masks`): handedness first
(a mirrored order is turned back), then the rotation fixed by the origin dot, the
colour of the chessboard's first square, or the image's top-left (:mod:`.ordering`).

An image of more than :data:`DETECT_MAX_PIXELS` pixels is searched on a reduced copy and
its points are refined on the full image (:func:`detect_reduced`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ImageError, MaskNotFoundError
from .charuco import MIN_CHARUCO_CORNERS, detect_charuco, refine_charuco_corners
from .chessboard import CHESSBOARD_DETECTORS, check_chessboard, chessboard_corners, refine_corners
from .circles import MAX_BLOBS, blob_detector, find_circles, grid_of_points, refine_centres
from .markers import detect_markers, refine_marker_corners
from .masks import MARKER_TYPES, Mask
from .ordering import canonical_grid

#: The errors and the detectors' public names, given here as before they had modules of their own.
__all__ = [
    "ImageError", "MaskNotFoundError", "Detection", "read_image", "detect", "detect_file", "image_name",
    "DETECT_MAX_PIXELS", "detect_reduced",
    "MIN_CHARUCO_CORNERS", "MAX_BLOBS", "CHESSBOARD_DETECTORS", "blob_detector", "grid_of_points",
    "chessboard_corners", "check_chessboard",
]

#: Images of more pixels than this (4 MP; a 20 MP photo, 5472 x 3648, has 20) are searched for
#: the mask on a copy reduced to about this size, and the points found are refined on the full
#: image (:func:`detect_reduced`): the detectors' time and memory grow with the pixel count
#: (on the full image, a 640 x 480 chessboard photo enlarged to 5472 x 3648 took 71 s and
#: 4.1 GB, to 8000 x 8000 216 s and 12 GB, and 8000 x 8000 px of noise 18 minutes), and a
#: board that a calibration can use has corners or dots many pixels apart at 4 MP too.
DETECT_MAX_PIXELS = 4_000_000


@dataclass
class Detection:
    """Mask points found in one image.

    Attributes
    ----------
    ids : ndarray, shape (N,), int
        Indices into ``mask.points_mask()``.
    uv_px : ndarray, shape (N, 2), px
        Their pixel coordinates (distorted, as observed).
    p_mask : ndarray, shape (N, 3), mm
        Their mask-frame coordinates.
    image_size : (int, int)
        (width, height) of the image, px.
    """

    ids: np.ndarray
    uv_px: np.ndarray
    p_mask: np.ndarray
    image_size: tuple


def read_image(path: str) -> np.ndarray:
    """Read an image as 8-bit greyscale.

    Raises
    ------
    ImageError
        Missing or empty file, a truncated PNG or JPEG, or a file that is not an image.
    """
    source = f"image {path}"
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise ImageError(f"cannot read: {exc.strerror}", source) from None
    if not data:
        raise ImageError("the file is empty (0 bytes)", source)
    # A truncated file decodes partly, with libjpeg's warnings on stderr, so check first.
    # JPEG: the last end-of-image marker must follow the last start-of-scan (an EXIF
    # thumbnail has its own EOI; bytes after the image's EOI are allowed). PNG: IEND.
    if data[:2] == b"\xff\xd8" and data.rfind(b"\xff\xd9") < data.rfind(b"\xff\xda"):
        raise ImageError("truncated JPEG (no end-of-image marker after the image data)", source)
    if data[:8] == b"\x89PNG\r\n\x1a\n" and b"IEND" not in data:
        raise ImageError("truncated PNG (no IEND chunk)", source)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError("not an image OpenCV can decode", source)
    if np.issubdtype(image.dtype, np.integer) and image.dtype != np.uint8:
        # straight to 8 bits: the values of normalising in 16 bits and casting, one copy fewer
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX, dtype=cv2.CV_8U)
    elif image.dtype != np.uint8:  # floating point: normalised, then truncated as before
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return image


def detect(gray: np.ndarray, mask: Mask) -> Detection:
    """Find the mask's points in a greyscale image.

    An image of more than :data:`DETECT_MAX_PIXELS` pixels is searched on a copy reduced to
    about that many (:func:`detect_reduced`), and the points found are refined on the image.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    mask : Mask

    Returns
    -------
    Detection
        Points in the canonical order of :mod:`calib.targets.masks`.

    Raises
    ------
    MaskNotFoundError
    """
    if gray.size > DETECT_MAX_PIXELS:
        ids, uv = detect_reduced(gray, mask)
    else:
        ids, uv = _find_points(gray, mask)
    return Detection(ids, uv.astype(float), mask.points_mask()[ids], (gray.shape[1], gray.shape[0]))


def _find_points(gray: np.ndarray, mask: Mask, chessboard_detectors=CHESSBOARD_DETECTORS):
    """(ids (N,), uv_px (N, 2)) of the mask's points in ``gray``, in the canonical order."""
    if mask.type == "charuco":
        return detect_charuco(gray, mask)
    if mask.type in MARKER_TYPES:
        return detect_markers(gray, mask)
    origin = None
    if mask.type == "chessboard":
        grid = chessboard_corners(gray, mask, chessboard_detectors)
    else:
        grid, origin = find_circles(gray, mask)
    if grid is None:
        raise MaskNotFoundError(f"no {mask.describe()} found")
    if mask.type != "acircles":
        grid = canonical_grid(grid.reshape(mask.rows, mask.cols, 2), gray, mask, origin)
    uv = grid.reshape(-1, 2)
    return np.arange(len(uv)), uv


def detect_reduced(gray: np.ndarray, mask: Mask, max_pixels: int = DETECT_MAX_PIXELS):
    """The mask's points found on a copy of ``gray`` reduced to at most ``max_pixels`` pixels,
    then refined on ``gray`` itself.

    The copy is made by area averaging (``cv2.resize``, ``INTER_AREA``), by the same factor
    along both axes (rounded to whole pixels). Everything that decides whether and which board
    was found runs on the copy: the detectors, the checks that it is a plane's grid and not a
    part of a larger board, and the canonical order. Two guards:

    - the classic chessboard detector runs only when ``cv2.checkChessboard`` sees a chessboard
      in the copy (the SB detectors always run): on a copy of uniform noise, which area
      averaging smooths into blobs, it took 5 minutes (2000 x 2000 px; checkChessboard 1.2 s,
      SB 0.9 s, SB's accuracy mode 5.3 s);
    - a circle grid not found on the copy is searched again on copies 2 and 4 times smaller:
      the grid search of ``cv2.findCirclesGrid`` fails on dots far apart in pixels (measured on
      a 20 MP render with dots 322 to 439 px apart: found with the centres scaled by 0.447 or
      less, not by 0.448, the scale of the 4 MP copy).

    The points are then mapped to the full image (pixel centres: ``u = (u' + 0.5) W / W' - 0.5``)
    and refined there: chessboard corners by :func:`~calib.targets.chessboard.refine_corners`
    (cornerSubPix, the window a quarter square of the full image, at most 10 px), ChArUco corners
    by :func:`~calib.targets.charuco.refine_charuco_corners`, marker corners by
    :func:`~calib.targets.markers.refine_marker_corners`, dot centres by
    :func:`~calib.targets.circles.refine_centres` (the grey-level centroid of each dot).

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    mask : Mask
    max_pixels : int
        Pixel count of the reduced copy, at most.

    Returns
    -------
    (ids (N,) int, uv_px (N, 2) float, px of ``gray``)

    Raises
    ------
    MaskNotFoundError
    """
    h, w = gray.shape
    scale = min(1.0, np.sqrt(max_pixels / gray.size))
    failure = None
    for reduce in (1, 2, 4) if mask.type in ("circles", "acircles") else (1,):
        size = (max(1, int(w * scale / reduce)), max(1, int(h * scale / reduce)))
        small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        detectors = CHESSBOARD_DETECTORS
        if mask.type == "chessboard" and not cv2.checkChessboard(small, mask.pattern_size):
            detectors = tuple(d for d in CHESSBOARD_DETECTORS if d != "classic")
        try:
            ids, uv_small = _find_points(small, mask, detectors)
            break
        except MaskNotFoundError as exc:
            failure = failure or exc
    else:
        raise failure
    uv = (np.asarray(uv_small, float).reshape(-1, 2) + 0.5) * (w / size[0], h / size[1]) - 0.5
    if mask.type == "chessboard":
        refined = refine_corners(gray, uv, mask)
        if refined is None:
            raise MaskNotFoundError(f"no {mask.describe()} found (a corner lies outside the image)")
        return ids, refined
    if mask.type == "charuco":
        return ids, refine_charuco_corners(gray, uv)
    if mask.type in MARKER_TYPES:
        cells = mask.marker_dictionary().markerSize + 2
        return ids, refine_marker_corners(gray, uv.reshape(-1, 4, 2), cells).reshape(-1, 2)
    return ids, refine_centres(gray, uv)


def detect_file(path: str, mask: Mask, *, gray: np.ndarray | None = None) -> Detection:
    """:func:`read_image` then :func:`detect`; a MaskNotFoundError names the image.

    ``gray``: the image, when it has been read already (``read_image(path)``)."""
    gray = read_image(path) if gray is None else gray
    try:
        return detect(gray, mask)
    except MaskNotFoundError as exc:
        raise MaskNotFoundError(f"image {path}: {exc}") from None


def image_name(path: str) -> str:
    """File name without folder, for messages and output names."""
    return os.path.basename(path)
