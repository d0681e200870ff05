"""Finding mask points in images with OpenCV, in the order of :mod:`calib.targets.masks`.

- circles / acircles: a tuned ``SimpleBlobDetector``, run once, then the grid search of
  ``cv2.findCirclesGrid`` on its centres (:func:`grid_of_points`), tried for dark dots on a
  light ground and then light on dark;
- chessboard: the classic ``cv2.findChessboardCorners``, falling back to
  ``cv2.findChessboardCornersSB`` with OpenCV's default flags and then with its accuracy
  mode (:data:`CHESSBOARD_DETECTORS`); the corners are refined by ``cv2.cornerSubPix``;
- charuco: ``cv2.aruco.CharucoDetector``; partial boards give the corners seen.

Then the order is made unambiguous (see :mod:`calib.targets.masks`): handedness first
(a mirrored order is turned back), then the rotation fixed by the origin dot, the
colour of the chessboard's first square, or the image's top-left.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import CalibrationError, InputError
from .masks import Mask

#: Smallest number of ChArUco corners accepted from a partial board.
MIN_CHARUCO_CORNERS = 6
#: More blobs than this (or 8 per dot) are not a circle-grid image: the grid search
#: would take minutes on them (uniform noise gives thousands).
MAX_BLOBS = 400


class ImageError(InputError):
    """An image file cannot be read or decoded."""


class MaskNotFoundError(CalibrationError):
    """The mask was not found in an image."""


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
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return image


def detect(gray: np.ndarray, mask: Mask) -> Detection:
    """Find the mask's points in a greyscale image.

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
    if mask.type == "charuco":
        ids, uv = _detect_charuco(gray, mask)
    else:
        origin = None
        if mask.type == "chessboard":
            grid = chessboard_corners(gray, mask)
        else:
            grid, origin = _find_circles(gray, mask)
        if grid is None:
            raise MaskNotFoundError(f"no {mask.describe()} found")
        if mask.type != "acircles":
            grid = _canonical_grid(grid.reshape(mask.rows, mask.cols, 2), gray, mask, origin)
        uv = grid.reshape(-1, 2)
        ids = np.arange(len(uv))
    return Detection(ids, uv.astype(float), mask.points_mask()[ids], (gray.shape[1], gray.shape[0]))


def detect_file(path: str, mask: Mask) -> Detection:
    """:func:`read_image` then :func:`detect`; a MaskNotFoundError names the image."""
    gray = read_image(path)
    try:
        return detect(gray, mask)
    except MaskNotFoundError as exc:
        raise MaskNotFoundError(f"image {path}: {exc}") from None


# -- circles -----------------------------------------------------------------------------

def blob_detector(dark: bool, image_area: int) -> cv2.SimpleBlobDetector:
    """A SimpleBlobDetector for printed dots: many thresholds, round and convex blobs,
    from 8 px² up to 2% of the image (so that an origin dot is kept)."""
    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = 10, 230, 10
    p.minRepeatability = 2
    p.minDistBetweenBlobs = 3
    p.filterByColor, p.blobColor = True, 0 if dark else 255
    p.filterByArea, p.minArea, p.maxArea = True, 8, 0.02 * image_area
    p.filterByCircularity, p.minCircularity = True, 0.6
    p.filterByConvexity, p.minConvexity = True, 0.85
    p.filterByInertia, p.minInertiaRatio = True, 0.2
    return cv2.SimpleBlobDetector_create(p)


def _find_circles(gray: np.ndarray, mask: Mask):
    """(centres, origin_uv): the grid as OpenCV orders it, and for origin_dot masks the
    pixel of the big dot (None otherwise); (None, None) when not found.

    The blobs are detected once per polarity (dark dots, then light); the grid search of
    ``cv2.findCirclesGrid`` (:func:`grid_of_points`) runs on all of them and, if that fails
    or gives a grid that is not a plane's image (a homography misses a point by over a
    quarter pitch) or an origin_dot grid without the big dot at a corner, on those of about
    the dots' size only (so that text, the big dot's size and faint dots do not mislead it).
    With an origin dot, whose size misleads the search on all the blobs in most photos, the
    two are tried the other way round.
    """
    flag = cv2.CALIB_CB_ASYMMETRIC_GRID if mask.type == "acircles" else cv2.CALIB_CB_SYMMETRIC_GRID
    for dark in (True, False):
        keypoints = blob_detector(dark, gray.size).detect(gray)
        if not mask.n_points <= len(keypoints) <= max(MAX_BLOBS, 8 * mask.n_points):
            continue
        pts = np.array([k.pt for k in keypoints])
        sizes = np.array([k.size for k in keypoints])
        subsets = [np.ones(len(pts), bool), _of_dot_size(sizes, mask)]
        for keep in (subsets[::-1] if mask.origin_dot else subsets):
            result = _accept(*grid_of_points(pts[keep], gray.shape, mask.pattern_size, flag), mask, pts, sizes)
            if result is not None:
                return result
    return None, None


def _of_dot_size(sizes: np.ndarray, mask: Mask) -> np.ndarray:
    """Which blobs are of about the dots' size (0.6 to 3 times the median of the largest n_points)."""
    typical = np.median(np.sort(sizes)[-mask.n_points:])
    return (sizes > 0.6 * typical) & (sizes < 3.0 * typical)


def _point_detector() -> cv2.SimpleBlobDetector:
    """A blob detector for small dark discs drawn on white: one threshold, no shape filter."""
    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = 127, 128, 10
    p.minRepeatability, p.minDistBetweenBlobs = 1, 1
    p.filterByColor, p.blobColor = True, 0
    p.filterByArea, p.minArea, p.maxArea = True, 1, 1000
    p.filterByCircularity = p.filterByConvexity = p.filterByInertia = False
    return cv2.SimpleBlobDetector_create(p)


_POINT_DETECTOR = _point_detector()


def grid_of_points(pts: np.ndarray, shape, pattern_size, flags: int):
    """``cv2.findCirclesGrid`` on given blob centres, without detecting the blobs again.

    findCirclesGrid's grid search uses only the centres of the blobs its detector returns;
    the centres are drawn as small discs (radius 2 px) on a white canvas, which a one-threshold
    detector reads back in well under a millisecond, and each grid point is snapped back to
    its centre in ``pts``.

    Parameters
    ----------
    pts : ndarray, shape (N, 2), px
        Blob centres.
    shape : (int, int)
        (height, width) of the image, px.
    pattern_size : (int, int)
        (points per row, rows), as for findCirclesGrid.
    flags : int
        ``cv2.CALIB_CB_SYMMETRIC_GRID`` or ``cv2.CALIB_CB_ASYMMETRIC_GRID``.

    Returns
    -------
    (bool, ndarray of shape (M, 1, 2) float32 or None)
        As findCirclesGrid: found, and the grid points (exact entries of ``pts``).
    """
    canvas = np.full(shape, 255, np.uint8)
    for x, y in pts:  # coordinates in 1/16 px (shift = 4)
        cv2.circle(canvas, (int(round(x * 16)), int(round(y * 16))), 32, 0, -1, cv2.LINE_AA, 4)
    found, centres = cv2.findCirclesGrid(canvas, pattern_size, flags=flags, blobDetector=_POINT_DETECTOR)
    if not found:
        return False, None
    c = centres.reshape(-1, 2)
    d = np.linalg.norm(c[:, None] - pts[None], axis=2)
    nearest = np.argmin(d, axis=1)
    if len(set(nearest.tolist())) != len(c) or d[np.arange(len(c)), nearest].max() > 1.0:
        return False, None
    return True, pts[nearest].astype(np.float32).reshape(-1, 1, 2)


def _accept(found, centres, mask: Mask, pts: np.ndarray, sizes: np.ndarray):
    """(grid, origin_uv) when a findCirclesGrid result is plausible, else None."""
    if not found:
        return None
    grid = centres.reshape(-1, 2).astype(float)
    H, _ = cv2.findHomography(mask.points_mask()[:, :2], grid, 0)
    if H is None:
        return None
    proj = cv2.perspectiveTransform(mask.points_mask()[None, :, :2], H)[0]
    pitch = np.median(np.linalg.norm(np.diff(grid.reshape(mask.rows, mask.cols, 2), axis=1), axis=2))
    if np.max(np.linalg.norm(proj - grid, axis=1)) > 0.25 * pitch:
        return None
    _check_circles_end(grid, H, pitch, mask, pts, sizes)
    if not mask.origin_dot:
        return grid, None
    origin = _origin_dot(grid.reshape(mask.rows, mask.cols, 2), pts, sizes)
    return None if origin is None else (grid, origin)


def _origin_dot(grid: np.ndarray, pts: np.ndarray, sizes: np.ndarray):
    """Pixel of the corner dot that is clearly larger than the other three, or None."""
    corners = [grid[0, 0], grid[0, -1], grid[-1, -1], grid[-1, 0]]
    corner_sizes = np.array([sizes[np.argmin(np.linalg.norm(pts - c, axis=1))] for c in corners])
    order = np.argsort(corner_sizes)
    if corner_sizes[order[-1]] < 1.3 * corner_sizes[order[-2]]:
        return None
    return corners[order[-1]]


def _ring(mask: Mask, step: int) -> list:
    """Mask-plane (x, y) positions, mm, of the points ``step`` rows or columns beyond each
    of the four sides of the grid, as the grid's layout would continue: one array a side."""
    s = mask.spacing_mm
    rows, cols = mask.rows, mask.cols

    def xy(r, c):
        r, c = np.asarray(r, float), np.asarray(c, float)
        x = (2 * c + np.mod(r, 2)) * s if mask.type == "acircles" else c * s
        shape = np.broadcast(r, c).shape
        return np.column_stack([np.broadcast_to(x, shape), np.broadcast_to(r * s, shape)])

    c, r = np.arange(cols), np.arange(rows)
    return [xy(-step, c), xy(rows - 1 + step, c), xy(r, -step), xy(r, cols - 1 + step)]


def _check_circles_end(grid, H, pitch, mask: Mask, pts, sizes) -> None:
    """Raise when dots like the grid's continue beyond one of its sides: the mask file's
    rows × cols is then smaller than the printed grid, and a sub-grid was found."""
    nearest = np.argmin(np.linalg.norm(grid[:, None] - pts[None], axis=2), axis=1)
    typical = np.median(sizes[nearest])
    similar = pts[(sizes > 0.5 * typical) & (sizes < 2.0 * typical)]
    for side in _ring(mask, 1):
        uv = cv2.perspectiveTransform(side[None], H)[0]
        if len(similar) == 0:
            return
        d = np.min(np.linalg.norm(uv[:, None] - similar[None], axis=2), axis=1)
        if np.mean(d < 0.3 * pitch) >= 0.5:
            raise MaskNotFoundError(f"the {mask.describe()} found is part of a larger grid of dots: "
                                    "check rows and cols in the mask file")


# -- chessboard --------------------------------------------------------------------------

#: The chessboard detectors :func:`chessboard_corners` tries in turn, fastest first: the
#: classic detector (a few ms), then ``findChessboardCornersSB`` with OpenCV's default flags
#: (so that every board it finds is found), then SB with normalisation, the exhaustive search
#: and the accuracy mode (the slowest, for boards the others miss).
CHESSBOARD_DETECTORS = ("classic", "sb", "sb_accurate")
_CHESSBOARD_FLAGS = {
    "classic": cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE,
    "sb": 0,
    "sb_accurate": cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY,
}


def chessboard_corners(gray: np.ndarray, mask: Mask, detectors=CHESSBOARD_DETECTORS) -> np.ndarray | None:
    """The chessboard's inner corners as the first detector that finds an acceptable board
    orders them, refined by ``cv2.cornerSubPix`` with a window of a quarter square.

    Each detector's board is checked by :func:`check_chessboard` (the image of a plane grid,
    X-junctions, not a part of a larger board); a board that fails goes on to the next
    detector, and when all fail the last failure is raised.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    mask : Mask
        A chessboard mask.
    detectors : sequence of str
        Names from :data:`CHESSBOARD_DETECTORS`, tried in this order.

    Returns
    -------
    ndarray, shape (rows * cols, 2), px, or None
        In OpenCV's order (not yet the canonical order); None when no detector finds a board.

    Raises
    ------
    MaskNotFoundError
        A board was found but none passed the checks.
    ValueError
        An unknown detector name.
    """
    failure = None
    for name in detectors:
        if name not in _CHESSBOARD_FLAGS:
            raise ValueError(f"unknown chessboard detector {name!r}; expected one of {CHESSBOARD_DETECTORS}")
        finder = cv2.findChessboardCorners if name == "classic" else cv2.findChessboardCornersSB
        found, corners = finder(gray, mask.pattern_size, flags=_CHESSBOARD_FLAGS[name])
        if not found:
            continue
        refined = _refine_corners(gray, corners, mask)
        if refined is None:
            continue
        try:
            check_chessboard(gray, refined, mask)
        except MaskNotFoundError as exc:
            failure = exc
            continue
        return refined
    if failure is not None:
        raise failure
    return None


def _refine_corners(gray: np.ndarray, corners: np.ndarray, mask: Mask):
    """cornerSubPix with a window of a quarter square (2 to 10 px, inside the image);
    (N, 2) float, or None when a corner lies outside the image.

    The window is sized again from the refined corners and, if that changes it, the corners
    are refined once more: so every detector's start ends with the same window."""
    pts = corners.reshape(-1, 2).astype(np.float32)
    h, w = gray.shape
    if np.min(np.concatenate([pts.ravel(), w - 1 - pts[:, 0], h - 1 - pts[:, 1]])) < 0:
        return None  # a corner outside the image: not a real detection
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    used = None
    for _ in range(2):
        half = _subpix_half_window(pts, mask, gray.shape)
        if half < 1 or half == used:
            break
        pts = cv2.cornerSubPix(gray, pts.reshape(-1, 1, 2), (half, half), (-1, -1), criteria).reshape(-1, 2)
        used = half
    return pts.astype(float)


def _subpix_half_window(pts: np.ndarray, mask: Mask, shape) -> int:
    """Half-size of the cornerSubPix window: a quarter of the smallest square side, 2 to 10 px,
    and at least 1 px inside the image."""
    grid = pts.reshape(mask.rows, mask.cols, 2)
    square_px = min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(), np.linalg.norm(np.diff(grid, axis=1),
                                                                                           axis=2).min())
    h, w = shape
    border = np.min(np.concatenate([pts.ravel(), w - 1 - pts[:, 0], h - 1 - pts[:, 1]]))
    return int(min(np.clip(square_px / 4, 2, 10), np.floor(border) - 1))


def check_chessboard(gray: np.ndarray, corners: np.ndarray, mask: Mask) -> None:
    """Raise when the corners are not the image of a plane grid (a homography misses one
    by over a quarter square), or when the chessboard pattern goes on beyond the ring of
    outer squares on some side: the mask file's rows × cols is then smaller than the
    printed board.

    Through the homography of the found corners, the cells one beyond the outer ring are
    sampled; on a board of this size they are margin (one grey level), on a larger board
    they keep the alternation of the inner cells."""
    s = mask.spacing_mm
    model = mask.points_mask()[:, :2]
    H, _ = cv2.findHomography(model, corners.astype(float), 0)
    grid = corners.reshape(mask.rows, mask.cols, 2)
    square_px = np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2))
    if H is None or np.max(np.linalg.norm(cv2.perspectiveTransform(model[None], H)[0] - corners, axis=1)) \
            > 0.25 * square_px:
        raise MaskNotFoundError(f"no {mask.describe()} found (the corners found are not the image of a plane grid)")
    h, w = gray.shape
    # every found corner must be an X-junction: of the four quadrants around it, the two
    # diagonal pairs differ in colour (an outer board corner against the margin does not)
    offsets = np.array([[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.3, -0.3]]) * s

    def x_contrast(points):  # points: (N, 2) mask-plane mm; per point the X-junction contrast (> 0: an X)
        quads = cv2.perspectiveTransform((points[:, None, :] + offsets[None]).reshape(1, -1, 2), H)[0]
        ix = np.clip(np.round(quads[:, 0]).astype(int), 0, w - 1)
        iy = np.clip(np.round(quads[:, 1]).astype(int), 0, h - 1)
        q = gray[iy, ix].astype(float).reshape(-1, 4)
        return np.maximum(np.minimum(q[:, 0], q[:, 2]) - np.maximum(q[:, 1], q[:, 3]),
                          np.minimum(q[:, 1], q[:, 3]) - np.maximum(q[:, 0], q[:, 2]))

    # an X stands out by half the typical X contrast (at a T-junction against the
    # margin, the margin and the light squares differ only by noise); and every outer row
    # and column of the grid is mostly X-junctions (SB may add a row along the board's edge)
    q_model = x_contrast(model)
    is_x = (q_model > 0.5 * np.median(np.abs(q_model))).reshape(mask.rows, mask.cols)
    if np.mean(is_x) < 0.9 or min(is_x[0].mean(), is_x[-1].mean(), is_x[:, 0].mean(), is_x[:, -1].mean()) < 0.5:
        raise MaskNotFoundError(f"no {mask.describe()} found (the corners found are not all chessboard "
                                "X-junctions: check rows and cols in the mask file)")

    def levels(cells):  # cells: (N, 2) integer (c, r); brightness at their centres, NaN outside
        centre = cv2.perspectiveTransform(((cells + 0.5) * s)[None].astype(float), H)[0]
        out = np.full(len(cells), np.nan)
        ok = (centre[:, 0] >= 2) & (centre[:, 0] < w - 2) & (centre[:, 1] >= 2) & (centre[:, 1] < h - 2)
        ix, iy = np.round(centre[ok]).astype(int).T
        patch = np.stack([gray[iy + dy, ix + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)]).astype(float)
        out[ok] = patch.mean(axis=0)
        return out

    ci, ri = np.meshgrid(np.arange(mask.cols - 1), np.arange(mask.rows - 1))
    inner = np.column_stack([ci.ravel(), ri.ravel()])
    b = levels(inner)
    even = (inner.sum(axis=1) % 2 == 0)
    dark_even = np.nanmean(b[even]) < np.nanmean(b[~even])
    mid = 0.5 * (np.nanmean(b[even]) + np.nanmean(b[~even]))
    c_all, r_all = np.arange(-1, mask.cols), np.arange(-1, mask.rows)
    sides = [np.column_stack([c_all, np.full_like(c_all, -2)]),
             np.column_stack([c_all, np.full_like(c_all, mask.rows)]),
             np.column_stack([np.full_like(r_all, -2), r_all]),
             np.column_stack([np.full_like(r_all, mask.cols), r_all])]
    contrast = abs(np.nanmean(b[even]) - np.nanmean(b[~even]))
    c_in, r_in = np.arange(mask.cols), np.arange(mask.rows)
    # the corners on each side's outer edge (between the ring of outer squares and the
    # cells beyond): X-junctions on a larger board, T-junctions against a margin or a gap
    edges = [np.column_stack([c_in, np.full_like(c_in, -1)]), np.column_stack([c_in, np.full_like(c_in, mask.rows)]),
             np.column_stack([np.full_like(r_in, -1), r_in]), np.column_stack([np.full_like(r_in, mask.cols), r_in])]
    for cells, edge in zip(sides, edges):
        v = levels(cells)
        inside = ~np.isnan(v)
        if inside.sum() < 3:
            continue
        expect_dark = (cells[inside].sum(axis=1) % 2 == 0) == dark_even
        if np.mean((v[inside] < mid) == expect_dark) < 0.85:
            continue
        # the alternation goes on; it is the same board only if the squares beyond meet the
        # outer ones at X-junctions where the grid puts them (a board beside, past a margin
        # or on another wall, does not)
        centre = cv2.perspectiveTransform((edge * s)[None].astype(float), H)[0]
        seen = (centre[:, 0] >= 0) & (centre[:, 0] < w) & (centre[:, 1] >= 0) & (centre[:, 1] < h)
        if seen.sum() >= 2 and np.mean(x_contrast(edge[seen] * s) > 0.25 * contrast) >= 0.7:
            raise MaskNotFoundError(f"the {mask.describe()} found is part of a larger chessboard: "
                                    "check rows and cols in the mask file")


def _cell_brightness(gray: np.ndarray, quad: np.ndarray) -> float:
    """Mean grey level in a small disc at the centre of a chessboard cell."""
    centre = quad.reshape(-1, 2).mean(axis=0)
    size = max(1.0, 0.15 * np.min(np.linalg.norm(quad[1:] - quad[0], axis=1)))
    x0, y0 = np.clip(np.round(centre - size).astype(int), 0, [gray.shape[1] - 1, gray.shape[0] - 1])
    x1, y1 = np.clip(np.round(centre + size).astype(int) + 1, 1, [gray.shape[1], gray.shape[0]])
    return float(gray[y0:y1, x0:x1].mean())


# -- common ordering ---------------------------------------------------------------------

def _canonical_grid(grid: np.ndarray, gray: np.ndarray, mask: Mask, origin_uv=None) -> np.ndarray:
    """The symmetry of the detected (rows, cols, 2) grid that gives the order of
    :mod:`calib.targets.masks`: the right handedness, then point 0 at the origin dot, on the dark
    first square of a chessboard with rows + cols odd, or nearest the image's top-left."""
    flips = [grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]]
    if mask.rows == mask.cols:
        flips += [g.transpose(1, 0, 2) for g in flips]
    candidates = [g for g in flips if _clockwise(g) != mask.origin_dot]
    if origin_uv is not None:
        return min(candidates, key=lambda g: np.linalg.norm(g[0, 0] - origin_uv))
    if mask.type == "chessboard" and (mask.rows + mask.cols) % 2 == 1:
        return min(candidates, key=lambda g: _cell_brightness(gray, g[:2, :2].reshape(4, 2)))
    return min(candidates, key=lambda g: g[0, 0].sum())


def _clockwise(grid: np.ndarray) -> bool:
    """Whether x (along a row) → y (down the columns) turns clockwise in the image (v down)."""
    a = grid[0, -1] - grid[0, 0]
    b = grid[-1, 0] - grid[0, 0]
    return a[0] * b[1] - a[1] * b[0] > 0


# -- charuco -----------------------------------------------------------------------------

def _detect_charuco(gray: np.ndarray, mask: Mask):
    board = mask.charuco_board()
    params = cv2.aruco.CharucoParameters()
    params.tryRefineMarkers = True  # recovers markers the first pass misses (ROS-I set: 297 -> 382 corners)
    detector = cv2.aruco.CharucoDetector(board, params)
    corners, ids, _, marker_ids = detector.detectBoard(gray)
    n = 0 if ids is None else len(ids)
    if n < MIN_CHARUCO_CORNERS:
        markers = 0 if marker_ids is None else len(marker_ids)
        raise MaskNotFoundError(f"no {mask.describe()} found ({markers} markers, {n} ChArUco corners; "
                                f"at least {MIN_CHARUCO_CORNERS} corners are needed)")
    return ids.ravel().astype(int), corners.reshape(-1, 2)


def image_name(path: str) -> str:
    """File name without folder, for messages and output names."""
    return os.path.basename(path)
