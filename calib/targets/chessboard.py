"""Chessboards: the classic ``cv2.findChessboardCorners``, falling back to
``cv2.findChessboardCornersSB`` with OpenCV's default flags and then with its accuracy mode
(:data:`CHESSBOARD_DETECTORS`); the corners are refined by ``cv2.cornerSubPix`` and checked
(:func:`check_chessboard`)."""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import MaskNotFoundError
from .masks import Mask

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
        refined = refine_corners(gray, corners, mask)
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


def refine_corners(gray: np.ndarray, corners: np.ndarray, mask: Mask):
    """Chessboard corners refined by ``cv2.cornerSubPix`` with a window of a quarter square
    (2 to 10 px, inside the image).

    The window is sized again from the refined corners and, if that changes it, the corners
    are refined once more: so every detector's start ends with the same window.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    corners : ndarray, shape (rows * cols, 2) or (rows * cols, 1, 2), px
        A start within about the window of every corner, as a grid of ``mask`` (any of its
        symmetric orders).
    mask : Mask
        A chessboard mask.

    Returns
    -------
    ndarray, shape (rows * cols, 2), float, px, or None
        None when a corner lies outside the image.
    """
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
    side_levels = np.split(levels(np.concatenate(sides)), np.cumsum([len(c) for c in sides])[:-1])  # one pass
    for cells, edge, v in zip(sides, edges, side_levels):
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
