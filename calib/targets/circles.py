"""Circle grids (``circles``, ``acircles``): a tuned ``SimpleBlobDetector``, run at two ranges of
thresholds per polarity (dark dots on a light ground, then light on dark; :func:`detect_blobs`),
then the grid search of
``cv2.findCirclesGrid`` on its centres (:func:`grid_of_points`), with checks that the grid
is a plane's image, carries its origin dot and is not a part of a larger grid."""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import MaskNotFoundError
from .masks import Mask

#: More blobs than this (or 8 per dot) are not a circle-grid image: the grid search
#: would take minutes on them (uniform noise gives thousands).
MAX_BLOBS = 400

#: The blob detector's thresholds (first, end (not included), step), grey levels, for dark dots, in two
#: runs: the dark levels 10 to 40, then OpenCV's 50 up to 220. Light dots are found as dark dots of the
#: inverted image, with the same thresholds.
DARK_THRESHOLDS = (10, 50, 10)
THRESHOLDS = (50, 230, 10)
#: The smallest dot, px².
MIN_AREA_PX2 = 25
#: Where a dot's grey levels are sampled, in dot radii from its centre: its interior (the centre and
#: 8 points on a circle) and its ground (8 points on a circle).
INTERIOR_RADII, GROUND_RADII = 0.5, 1.6


def blob_detector(dark: bool, image_area: int, thresholds=THRESHOLDS) -> cv2.SimpleBlobDetector:
    """A SimpleBlobDetector for printed dots: OpenCV's default shape filters (blobs from
    MIN_AREA_PX2, convexity 0.95, inertia ratio 0.1, no circularity filter, each blob seen at 2
    thresholds at least), the given thresholds (first, end, step; default THRESHOLDS, 50 to 220),
    an area of up to 2% of the image (so that an origin dot is kept) and blobs 3 px apart.

    A blob's centre is the mean of its contours' centroids over the thresholds. With the filters
    calib had before (circularity 0.6, convexity 0.85, inertia 0.2, from 8 px²) the centres on the
    camcalibAPI photos fitted a homography worse than OpenCV's (per-view RMS 0.403 against 0.352 px,
    symmetric grid); see :func:`detect_blobs` for the thresholds and
    docs/validation/real-photos.md for the figures.
    """
    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = thresholds
    p.minRepeatability = 2
    p.minDistBetweenBlobs = 3
    p.filterByColor, p.blobColor = True, 0 if dark else 255
    p.filterByArea, p.minArea, p.maxArea = True, MIN_AREA_PX2, 0.02 * image_area
    p.filterByCircularity = False
    p.filterByConvexity, p.minConvexity = True, 0.95
    p.filterByInertia, p.minInertiaRatio = True, 0.1
    return cv2.SimpleBlobDetector_create(p)


def _levels(thresholds) -> np.ndarray:
    """The grey levels of (first, end, step) thresholds, as the blob detector runs them."""
    return np.arange(*thresholds, dtype=float)


def detect_blobs(image: np.ndarray, max_blobs: int):
    """The dark blobs of ``image``, centred on the thresholds at which each dot is whole.

    The blob detector (:func:`blob_detector`) runs at the dark thresholds 10 to 40 and at OpenCV's 50
    to 220; a blob of one run is the same as the nearest of the other when their centres are closer
    than 3 px or than either's radius (the detector's own rule across thresholds). A blob of both
    is centred at the mean of the two centres, each weighted by the number of its thresholds at which
    the dot is whole: above the lightest of its interior samples (its centre and 8 points at half its
    radius) and below its ground (the median of 8 points at 1.6 radii). A dark threshold counts only
    when two of them do (a dot must be seen at two thresholds), so that a dot whose inside is not dark
    (print texture, a grey core) takes its centre from the thresholds 50 to 220, as OpenCV's does:
    at a threshold below some of its inside's grey levels the dot falls apart and its centroid is
    that of a part. Its diameter is that of the run at 50 to 220.

    With all thresholds 10 to 220 in one run, calib's centres fitted a homography better than
    OpenCV's (thresholds 50 to 210) on the symmetric and ROS-I photos but not on the asymmetric
    ones, where one dot's striped inside gave a part at 40 (docs/validation/real-photos.md); with
    OpenCV's 50 to 220 alone, the dark or low-contrast renders are seen at too few thresholds.

    Parameters
    ----------
    image : ndarray, shape (H, W), uint8
        Dark dots on a light ground (light dots: pass the inverted image).
    max_blobs : int
        The most blobs either run may give.

    Returns
    -------
    (ndarray (N, 2) float px, ndarray (N,) float px) or None
        The blobs' centres and diameters; None when a run gives more than ``max_blobs``.
    """
    runs = []
    for thresholds in (DARK_THRESHOLDS, THRESHOLDS):
        keypoints = blob_detector(True, image.size, thresholds).detect(image)
        if len(keypoints) > max_blobs:
            return None
        runs.append((np.array([k.pt for k in keypoints], float).reshape(-1, 2),
                     np.array([k.size for k in keypoints], float)))
    (dark_pts, dark_sizes), (pts, sizes) = runs
    if len(dark_pts) == 0 or len(pts) == 0:
        return np.vstack([dark_pts, pts]), np.concatenate([dark_sizes, sizes])
    d = np.linalg.norm(dark_pts[:, None] - pts[None], axis=2)
    nearest = np.argmin(d, axis=1)
    gap = d[np.arange(len(dark_pts)), nearest]
    same = (gap < 3) | (gap < 0.5 * dark_sizes) | (gap < 0.5 * sizes[nearest])
    partner = np.full(len(pts), -1)  # the dark-run blob of each blob, -1 for none
    for i in sorted(np.nonzero(same)[0], key=lambda i: -gap[i]):  # the nearest last, so that it stays
        partner[nearest[i]] = i
    both = np.nonzero(partner >= 0)[0]
    centres = pts.copy()
    if len(both):
        whole = _whole_levels(image, pts[both], 0.5 * sizes[both])
        n_dark, n = whole(_levels(DARK_THRESHOLDS)), whole(_levels(THRESHOLDS))
        n_dark = np.where(n_dark >= 2, n_dark, 0)
        n = np.where(n_dark + n > 0, n, 1)
        centres[both] = (n_dark[:, None] * dark_pts[partner[both]] + n[:, None] * pts[both]) / (n_dark + n)[:, None]
    alone = np.setdiff1d(np.arange(len(dark_pts)), partner[both])
    return np.vstack([centres, dark_pts[alone]]), np.concatenate([sizes, dark_sizes[alone]])


def _whole_levels(image: np.ndarray, uv: np.ndarray, radius_px: np.ndarray):
    """A function of grey levels (L,) giving, for each dark dot at ``uv`` (N, 2) px of radius
    ``radius_px`` (N,), how many of the levels lie above its lightest interior sample and below its
    ground (the median of its ground samples): (N,) counts."""
    h, w = image.shape
    angles = np.arange(8) * np.pi / 4
    ring = np.column_stack([np.cos(angles), np.sin(angles)])

    def grey(offsets):  # (N, K) grey levels at uv + offsets * radius, nearest pixel, clipped to the image
        xy = np.rint(uv[:, None] + offsets[None] * radius_px[:, None, None]).astype(int)
        return image[np.clip(xy[..., 1], 0, h - 1), np.clip(xy[..., 0], 0, w - 1)].astype(float)

    interior = grey(np.vstack([[0.0, 0.0], INTERIOR_RADII * ring])).max(axis=1)
    ground = np.median(grey(GROUND_RADII * ring), axis=1)

    def count(levels):
        return ((levels[None] > interior[:, None]) & (levels[None] < ground[:, None])).sum(axis=1)
    return count


def find_circles(gray: np.ndarray, mask: Mask):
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
    bound = max(MAX_BLOBS, 8 * mask.n_points)
    for dark in (True, False):
        blobs = detect_blobs(gray if dark else 255 - gray, bound)
        if blobs is None or not mask.n_points <= len(blobs[0]) <= bound:
            continue
        pts, sizes = blobs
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


#: The grid search's parameters: OpenCV's defaults (those of findCirclesGrid without them).
GRID_PARAMETERS = cv2.CirclesGridFinderParameters()


def grid_of_points(pts: np.ndarray, shape, pattern_size, flags: int):
    """``cv2.findCirclesGrid`` on given blob centres, without detecting the blobs again.

    findCirclesGrid's grid search uses only the centres of the blobs its detector returns;
    given no detector, it takes the centres themselves (an (N, 1, 2) float32 array in place
    of the image), and each grid point it returns is checked to be one of ``pts``.

    Parameters
    ----------
    pts : ndarray, shape (N, 2), px
        Blob centres.
    shape : (int, int)
        (height, width) of the image, px (unused by the search; kept for the callers).
    pattern_size : (int, int)
        (points per row, rows), as for findCirclesGrid.
    flags : int
        ``cv2.CALIB_CB_SYMMETRIC_GRID`` or ``cv2.CALIB_CB_ASYMMETRIC_GRID``.

    Returns
    -------
    (bool, ndarray of shape (M, 1, 2) float32 or None)
        As findCirclesGrid: found, and the grid points (exact entries of ``pts``).
    """
    candidates = np.asarray(pts, np.float32).reshape(-1, 1, 2)
    found, centres = cv2.findCirclesGrid(candidates, tuple(pattern_size), flags=flags, blobDetector=None,
                                         parameters=GRID_PARAMETERS)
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


def refine_centres(gray: np.ndarray, uv_px: np.ndarray, *, radius_px=None) -> np.ndarray:
    """Dot centres refined on ``gray``: the grey-level centroid of each dot, in a disc around a
    start within a few pixels of it (the centres found on a reduced copy of a large image).

    In a disc of ``radius_px`` about each start, the dot is the connected region of pixels on
    the dot's side of the mid level between the disc's darkest and lightest pixels that holds
    the start (dark or light dots: whichever the start's pixel is); around it, grown by a
    tenth of the disc radius (at least 2 px) for the anti-aliased or blurred edge, each pixel
    weighs its coverage ``(ground - I) / (ground - dot)``, clipped to [0, 1] (ground: the
    median grey level just outside that region; dot: the median inside the region shrunk by the
    same margin). For a dot with a sharp or symmetric blurred edge this is its area centroid,
    as the blob detector's centre is on a small image.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    uv_px : ndarray, shape (N, 2), px
        Starts, one per dot.
    radius_px : float or ndarray (N,), optional
        Disc radius about each start, px: larger than the dot, smaller than the distance to
        its neighbours' edges (default: 0.6 of the distance to the nearest other start, which
        holds a circle grid's dots, the origin dot included, and none of their neighbours).

    Returns
    -------
    ndarray, shape (N, 2), float, px
        The refined centres; a start whose disc leaves the image or holds no dot is kept.
    """
    uv = np.asarray(uv_px, float).reshape(-1, 2)
    if radius_px is None:
        d = np.linalg.norm(uv[:, None] - uv[None], axis=2)
        np.fill_diagonal(d, np.inf)
        radius_px = 0.6 * d.min(axis=1)
    radius = np.broadcast_to(np.asarray(radius_px, float), (len(uv),))
    h, w = gray.shape
    out = uv.copy()
    for k, ((u, v), r) in enumerate(zip(uv, radius)):
        x0, y0, x1, y1 = int(np.floor(u - r)), int(np.floor(v - r)), int(np.ceil(u + r)) + 1, int(np.ceil(v + r)) + 1
        if not (np.isfinite(r) and r >= 2 and x0 >= 0 and y0 >= 0 and x1 <= w and y1 <= h):
            continue
        patch = gray[y0:y1, x0:x1]
        yy, xx = np.ogrid[y0:y1, x0:x1]
        disc = (xx - u) ** 2 + (yy - v) ** 2 <= r * r
        lo, hi = float(patch[disc].min()), float(patch[disc].max())
        if hi - lo < 10:
            continue
        mid = 0.5 * (lo + hi)
        iu, iv = int(round(u)) - x0, int(round(v)) - y0
        dark = patch[iv, iu] < mid
        inside = ((patch < mid) if dark else (patch > mid)) & disc
        _, labels, stats, _ = cv2.connectedComponentsWithStats(inside.astype(np.uint8), connectivity=8)
        label = labels[iv, iu]
        if label == 0:
            continue
        grow = max(2, int(np.ceil(0.1 * r)))
        # the dot's bounding box with a margin of two grows: the pixels that matter
        bx, by, bw, bh = stats[label, :4]
        cx0, cy0 = max(0, bx - 2 * grow - 1), max(0, by - 2 * grow - 1)
        cx1, cy1 = min(patch.shape[1], bx + bw + 2 * grow + 1), min(patch.shape[0], by + bh + 2 * grow + 1)
        dot = (labels[cy0:cy1, cx0:cx1] == label).astype(np.uint8)
        crop = patch[cy0:cy1, cx0:cx1].astype(float)
        near = disc[cy0:cy1, cx0:cx1]
        outside_px = cv2.distanceTransform(1 - dot, cv2.DIST_L2, 5)  # distance to the dot
        region = (outside_px <= grow) & near
        rim = (outside_px > grow) & (outside_px <= 2 * grow) & near
        if rim.sum() < 8:
            continue
        interior = cv2.distanceTransform(dot, cv2.DIST_L2, 5) > grow  # the dot shrunk by grow
        ground = np.median(crop[rim])
        core = np.median(crop[interior] if interior.any() else crop[dot.astype(bool)])
        span = ground - core
        if abs(span) < 5:
            continue
        weight = np.clip((ground - crop) / span, 0.0, 1.0) * region
        total = weight.sum()
        if total > 0:
            out[k] = ((weight.sum(axis=0) * np.arange(x0 + cx0, x0 + cx1)).sum() / total,
                      (weight.sum(axis=1) * np.arange(y0 + cy0, y0 + cy1)).sum() / total)
    return out
