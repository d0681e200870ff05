"""2-D/3-D line correspondences (paper 2, eqs 3–8).

A world line r has a unit direction ``(l, m, n)`` in the world frame. Its image L is
``D x_i + E y_i + F = 0`` on the image plane (mm). The plane through the camera
centre and L has the camera-frame normal ``N = (D, E, F / f)`` (eqs 6–7), and
``r_wᵀ R N = 0`` (eq 4, with R the rotation of world_from_camera).

Image lines are stored normalised so that ``D² + E² = 1``; F is then the signed
distance of the line from the principal point, mm. This scaling is the only
row weighting of the linear system.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..checks import check_array
from ..errors import InputError


@dataclass(frozen=True)
class LineCorrespondences:
    """Matched world and image lines.

    Attributes
    ----------
    directions_world : ndarray, shape (M, 3)
        Unit directions (l, m, n) of the world lines, world frame.
    lines_image : ndarray, shape (M, 3)
        (D, E, F) of the image lines on the image plane (mm), with D² + E² = 1.
    points_world : ndarray, shape (M, 3) or None
        A point on each world line, world mm (used by the translation from lines).
    pairs : ndarray, shape (M, 2) or None
        For lines built from points, the indices (i, j) of the two points.
    """

    directions_world: np.ndarray
    lines_image: np.ndarray
    points_world: np.ndarray | None = None
    pairs: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.directions_world)


def image_lines_through(a_mm: np.ndarray, b_mm: np.ndarray) -> np.ndarray:
    """Image lines through pairs of image points.

    Parameters
    ----------
    a_mm, b_mm : ndarray, shape (M, 2)
        Two distinct points of each line on the image plane, mm.

    Returns
    -------
    lines : ndarray, shape (M, 3)
        (D, E, F) with D² + E² = 1: ``(D, E, F) ∝ (a, 1) × (b, 1)``.
    """
    a_mm, b_mm = np.asarray(a_mm, dtype=float), np.asarray(b_mm, dtype=float)
    return _lines_through(a_mm[:, 0], a_mm[:, 1], b_mm[:, 0], b_mm[:, 1])


def _lines_through(ax, ay, bx, by, pairs=None) -> np.ndarray:
    """(a, 1) × (b, 1) = (a_y − b_y, b_x − a_x, a_x b_y − a_y b_x), normalised; (M, 3),
    a transposed view of a (3, M) array. ``pairs`` (M, 2): the points of each line, named
    in the error where two of them have the same image."""
    out = np.empty((3, len(ax)))
    np.subtract(ay, by, out=out[0])
    np.subtract(bx, ax, out=out[1])
    np.multiply(ax, by, out=out[2])
    out[2] -= ay * bx
    norm = out[0] * out[0]
    norm += out[1] * out[1]
    np.sqrt(norm, out=norm)  # not np.hypot, which costs 4× more: D, E are image-plane mm, far from overflow
    if not norm.min() > 0:
        k = int(np.argmax(~(norm > 0)))
        if pairs is not None:
            raise InputError(f"points {pairs[k, 0]} and {pairs[k, 1]} have the same image position: the line "
                             "through them is undefined")
        raise InputError(f"image line {k} is undefined (its two points coincide, or D = E = 0)")
    out /= norm
    return out.T


def _normalise_lines(lines: np.ndarray) -> np.ndarray:
    norm = np.hypot(lines[:, 0], lines[:, 1])
    if not np.all(norm > 0):
        raise InputError(f"image line {int(np.argmax(~(norm > 0)))} is undefined (its two points coincide, "
                         "or D = E = 0)")
    return lines / norm[:, None]


def pair_indices(n: int) -> np.ndarray:
    """All pairs i < j of n points, shape (n(n−1)/2, 2), in the order (0,1), (0,2), …"""
    i, j = np.triu_indices(n, 1)
    return np.column_stack([i, j])


#: Lines per point used by ``pairs="sparse"``.
SPARSE_LINES_PER_POINT = 12
#: The linear method's default line set (``pairs`` not given, :func:`default_pairs`): all pairs, the
#: paper's, up to this many points (499,500 lines), above it LINEAR_LINES_PER_POINT per point, O(N).
LINEAR_ALL_PAIRS_POINTS = 1000
#: Lines per point of the linear method's default above LINEAR_ALL_PAIRS_POINTS points: the camera
#: centre's error is then within 10 % of all pairs' (docs/validation/extrinsics.md, "Scale").
LINEAR_LINES_PER_POINT = 100
#: Pairs per block of :func:`pair_blocks` (the line system is accumulated block by block).
BLOCK_PAIRS = 1 << 15


def sparse_pair_indices(n: int, per_point: int = SPARSE_LINES_PER_POINT) -> np.ndarray:
    """About ``per_point`` pairs for each of n points, O(n) in all (all pairs when that is fewer).

    Point i is paired with i + s (mod n) for strides s spread geometrically from 1 to n/2,
    so that every point has short and long baselines (long lines fix the directions best)
    and the pairs do not depend on the point order's meaning beyond index distance.

    Returns
    -------
    pairs : ndarray, shape (M, 2), each unordered pair once, M = n · (number of distinct strides) ≤ n · per_point
        Read-only: the same array is returned for the same n.
    """
    return _sparse_pairs(int(n), int(per_point))


def _strides(n: int, per_point: int) -> np.ndarray | None:
    """The strides of :func:`sparse_pair_indices`, or None where all pairs are fewer."""
    if n * (n - 1) // 2 <= n * per_point:
        return None
    # strides below n/2: the pairs (i, i + s mod n) are then all distinct, no dedup needed
    return np.unique(np.round(np.geomspace(1, (n - 1) // 2, per_point)).astype(int))


@functools.lru_cache(maxsize=64)
def _sparse_pairs(n: int, per_point: int) -> np.ndarray:
    strides = _strides(n, per_point)
    pairs = pair_indices(n) if strides is None else _stride_block(n, strides, 0, n)
    pairs = np.ascontiguousarray(pairs.T, dtype=np.intp).T  # (M, 2) with contiguous columns i and j
    pairs.setflags(write=False)
    return pairs


def _stride_block(n: int, strides: np.ndarray, start: int, stop: int) -> np.ndarray:
    """The pairs (i, i + s mod n) of the points start ≤ i < stop, i outer, s inner; (M, 2)."""
    i = np.repeat(np.arange(start, stop), len(strides))
    return np.column_stack([i, (i + np.tile(strides, stop - start)) % n])


def _row_block(n: int, start: int, stop: int) -> np.ndarray:
    """The pairs (i, j), start ≤ i < stop, i < j < n, in :func:`pair_indices`' order; (M, 2)."""
    counts = n - 1 - np.arange(start, stop)
    i = np.repeat(np.arange(start, stop), counts)
    first = np.cumsum(counts) - counts  # where each row's pairs begin
    j = np.arange(len(i)) - np.repeat(first, counts) + i + 1
    return np.column_stack([i, j])


def default_pairs(n: int) -> str | int:
    """The linear method's default line set for n points: "all" up to LINEAR_ALL_PAIRS_POINTS,
    LINEAR_LINES_PER_POINT per point above (O(n) lines)."""
    return "all" if n <= LINEAR_ALL_PAIRS_POINTS else LINEAR_LINES_PER_POINT


def choose_pairs(n: int, pairs: str | int = "all") -> np.ndarray:
    """Pair indices for ``pairs="all"`` (the paper: N(N−1)/2 lines), ``"sparse"`` (about
    SPARSE_LINES_PER_POINT per point, O(N)) or an int k ≥ 1 (about k lines per point)."""
    k = _lines_per_point(pairs)
    return pair_indices(n) if k is None else sparse_pair_indices(n, k)


def _lines_per_point(pairs) -> int | None:
    """k of ``pairs`` ("sparse" or an int ≥ 1), None for "all"; InputError otherwise."""
    if isinstance(pairs, str):
        if pairs == "all":
            return None
        if pairs == "sparse":
            return SPARSE_LINES_PER_POINT
    elif isinstance(pairs, (int, np.integer)) and not isinstance(pairs, bool) and pairs >= 1:
        return int(pairs)
    raise InputError(f"Expected `pairs` to be 'all', 'sparse' or a number of lines per point ≥ 1, got {pairs!r}")


def pair_blocks(n: int, pairs: str | int = "all", block: int = BLOCK_PAIRS):
    """The pairs of :func:`choose_pairs` in consecutive blocks of about ``block``, in the same
    order, each made when it is asked for: the memory is O(block + n), whatever the number of pairs.

    Yields
    ------
    ndarray, shape (M_b, 2)
        Whole rows of points: a block of all pairs holds every pair (i, j > i) of its points i
        (at least one point, so up to n − 1 pairs), one of k per point every stride of its points.
    """
    k = _lines_per_point(pairs)
    strides = None if k is None else _strides(n, k)
    if strides is None:
        counts = np.cumsum(np.arange(n - 1, 0, -1))  # pairs of the points 0 … i
        start = 0
        while start < n - 1:
            done = counts[start - 1] if start else 0
            stop = max(start + 1, int(np.searchsorted(counts, done + block, side="right")))
            yield _row_block(n, start, min(stop, n - 1))
            start = stop
    else:
        step = max(1, block // len(strides))
        for start in range(0, n, step):
            yield _stride_block(n, strides, start, min(start + step, n))


def lines_from_points(p_world: np.ndarray, xy_mm: np.ndarray, pairs: np.ndarray | None = None) -> LineCorrespondences:
    """The line through every pair of points, in the world and on the image (eqs 3–8).

    Parameters
    ----------
    p_world : ndarray, shape (N, 3)
        World points, mm.
    xy_mm : ndarray, shape (N, 2)
        Their undistorted image-plane coordinates (x_i, y_i), mm.
    pairs : ndarray, shape (M, 2), optional
        Which pairs to use; default all N(N−1)/2 pairs (:func:`pair_indices`).

    Returns
    -------
    LineCorrespondences
        One line per pair, built without a Python loop.
    """
    pairs = pair_indices(len(p_world)) if pairs is None else np.asarray(pairs, dtype=int).reshape(-1, 2)
    # Computed as (3, M) rows, so that every operation runs over contiguous lines; the
    # (M, 3) fields are transposed views of them.
    i, j = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    pT = np.ascontiguousarray(np.asarray(p_world, dtype=float).T)
    p_i = pT.take(i, axis=1)
    dT = pT.take(j, axis=1)
    dT -= p_i
    length = np.sqrt(np.einsum("ij,ij->j", dT, dT))
    if not length.min() > 0:
        k = int(np.argmin(length))
        raise InputError(f"world points {i[k]} and {j[k]} coincide: every point must be distinct")
    dT /= length
    xyT = np.ascontiguousarray(np.asarray(xy_mm, dtype=float).T)
    a, b = xyT.take(i, axis=1), xyT.take(j, axis=1)
    return LineCorrespondences(dT.T, _lines_through(a[0], a[1], b[0], b[1], pairs), p_i.T, pairs)


def lines_from_explicit(points_world, directions_world, *, image_points_a=None, image_points_b=None,
                        image_lines=None) -> LineCorrespondences:
    """Line correspondences given directly, for users who measured edges rather than dots.

    Parameters
    ----------
    points_world : array_like, shape (M, 3)
        A point on each world line, world mm.
    directions_world : array_like, shape (M, 3)
        Direction of each world line (any length > 0), world frame.
    image_points_a, image_points_b : array_like, shape (M, 2), optional
        Two points of each image line, on the image plane, mm (undistorted; see
        :meth:`calib.camera.Camera.pixels_to_image_mm`).
    image_lines : array_like, shape (M, 3), optional
        (D, E, F) of each image line on the image plane, mm: ``D x_i + E y_i + F = 0``.
        Give either this or the two point arrays.

    Returns
    -------
    LineCorrespondences
    """
    P = check_array(points_world, "points_world", (None, 3))
    d = check_array(directions_world, "directions_world", (len(P), 3))
    norm = np.linalg.norm(d, axis=1)
    if np.any(norm == 0):
        raise InputError(f"world line {int(np.argmin(norm))} has a zero direction vector")
    if image_lines is not None:
        if image_points_a is not None or image_points_b is not None:
            raise InputError("give image lines either as (D, E, F) or as two points each, not both")
        lines = _normalise_lines(check_array(image_lines, "image_lines", (len(P), 3)))
    else:
        if image_points_a is None or image_points_b is None:
            raise InputError("give the image lines as `image_lines` (D, E, F) "
                             "or as `image_points_a` and `image_points_b`")
        lines = image_lines_through(check_array(image_points_a, "image_points_a", (len(P), 2)),
                                    check_array(image_points_b, "image_points_b", (len(P), 2)))
    return LineCorrespondences(d / norm[:, None], lines, P)


def image_lines_px_to_mm(lines_px, camera) -> np.ndarray:
    """Convert image lines ``D u + E v + F = 0`` in pixels to image-plane mm (eq 2).

    Parameters
    ----------
    lines_px : array_like, shape (M, 3)
        (D, E, F) in frame-buffer pixels.
    camera : calib.camera.Camera
        Must have no lens distortion (a straight line in pixels is not straight on
        the undistorted image plane): give two points per line instead.

    Returns
    -------
    lines_mm : ndarray, shape (M, 3), normalised so that D² + E² = 1.
    """
    L = check_array(lines_px, "lines_px", (None, 3))
    if camera.has_distortion:
        raise InputError("the camera has lens distortion, so a pixel line is curved on the image plane: "
                         "give two image points per line instead")
    # u = S_x x / d_x + C_x, v = y / d_y + C_y
    D = L[:, 0] * camera.sx / camera.dx_mm
    E = L[:, 1] / camera.sensor_dy_mm
    F = L[:, 0] * camera.cx + L[:, 1] * camera.cy + L[:, 2]
    return _normalise_lines(np.column_stack([D, E, F]))
