"""Camera position from points, given R and f (paper 2, eqs 11–16).

With ``p_w = R p_s + p`` (eq 10), ``p' = Rᵀ p`` and ``(x', y', z') = Rᵀ p_w``, each
point gives two linear equations in p' (eq 14)::

    [[-f, 0, x_i], [0, -f, y_i]] p' = [x_i z' − f x', y_i z' − f y']

Two distinct image points suffice: ``det(AᵀA) = 2 f⁴ [(x_i − x_i1)² + (y_i − y_i1)²]``
(eq 15). Then ``p = R p'`` (eq 16).
"""

from __future__ import annotations

import numpy as np

from ..errors import DegenerateConfigurationError


def translation_system(R: np.ndarray, focal_mm: float, p_world: np.ndarray, xy_mm: np.ndarray):
    """The stacked system of eq 14.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Rotation of world_from_camera.
    focal_mm : float
    p_world : ndarray, shape (N, 3)
        World points, mm.
    xy_mm : ndarray, shape (N, 2)
        Undistorted image-plane coordinates, mm.

    Returns
    -------
    A : ndarray, shape (2N, 3)
    b : ndarray, shape (2N,)
        Rows 2k and 2k+1 belong to point k.
    """
    f = focal_mm
    pr = p_world @ R  # rows (x', y', z') = Rᵀ p_w
    x, y = xy_mm[:, 0], xy_mm[:, 1]
    n = len(p_world)
    A = np.zeros((n, 2, 3))
    A[:, 0, 0] = -f
    A[:, 1, 1] = -f
    A[:, 0, 2] = x
    A[:, 1, 2] = y
    b = np.column_stack([x * pr[:, 2] - f * pr[:, 0], y * pr[:, 2] - f * pr[:, 1]])
    return A.reshape(2 * n, 3), b.reshape(2 * n)


def translation_from_points(R: np.ndarray, focal_mm: float, p_world: np.ndarray, xy_mm: np.ndarray) -> np.ndarray:
    """Least-squares camera position p in the world frame (eqs 14–16).

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Rotation of world_from_camera.
    focal_mm : float
    p_world : ndarray, shape (N, 3), world mm
    xy_mm : ndarray, shape (N, 2), image-plane mm (undistorted)

    Returns
    -------
    p : ndarray, shape (3,)
        Camera centre in the world frame, mm: the translation of world_from_camera.

    Raises
    ------
    DegenerateConfigurationError
        Fewer than two distinct image points (det AᵀA = 0, eq 15).
    """
    # The normal equations of eq 14 (A has the rows [-f, 0, x], [0, -f, y]; b = (u, v) with
    # u = x z' − f x', v = y z' − f y') eliminated in closed form: the first two give
    # p'_x = (x̄ p'_z − ū) / f and p'_y = (ȳ p'_z − v̄) / f, and the third then
    # p'_z = Σ((x − x̄) u + (y − ȳ) v) / Σ((x − x̄)² + (y − ȳ)²), whose denominator is
    # det(AᵀA) / (N f⁴) (eq 15): zero exactly when all image points coincide.
    n = len(xy_mm)
    f = focal_mm
    q = R.T @ p_world.T  # (x', y', z') of every point, (3, N)
    xyT = xy_mm.T
    b = xyT * q[2] - f * q[:2]  # (2, N): u, v
    ones = np.ones(n)  # sums as products: numpy's axis reductions cost more at this size
    mean = (xyT @ ones) / n
    centred = xyT - mean[:, None]
    spread = np.vdot(centred, centred)
    if n < 2 or not spread > 0:
        raise DegenerateConfigurationError(
            "the translation needs at least two distinct image points (eq 15: det AᵀA = 0)", rank=2)
    z = np.vdot(centred, b) / spread
    p_prime = np.empty(3)
    p_prime[:2] = (mean * z - (b @ ones) / n) / f
    p_prime[2] = z
    return R @ p_prime


def translation_from_lines(R: np.ndarray, focal_mm: float, points_world: np.ndarray,
                           lines_image: np.ndarray) -> np.ndarray:
    """Camera position from line correspondences alone (an extension of the paper).

    Each world line through ``P0`` lies in the plane through the camera centre with
    world normal ``R N``, ``N = (D, E, F/f)``, so ``(R N)·p = (R N)·P0``: one linear
    equation per line; three lines whose planes meet in one point fix p.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
    focal_mm : float
    points_world : ndarray, shape (M, 3)
        A point on each world line, mm.
    lines_image : ndarray, shape (M, 3)
        (D, E, F) on the image plane, mm.

    Returns
    -------
    p : ndarray, shape (3,), world mm.
    """
    N = lines_image / np.array([1.0, 1.0, focal_mm])
    n_world = N @ R.T
    n_world /= np.linalg.norm(n_world, axis=1, keepdims=True)
    b = np.sum(n_world * points_world, axis=1)
    s = np.linalg.svd(n_world, compute_uv=False)
    if len(s) < 3 or s[-1] < 1e-9 * s[0]:
        raise DegenerateConfigurationError(
            "the planes of the lines do not fix the camera position: give at least three lines whose "
            "interpretation planes meet in a single point", rank=int(np.sum(s > 1e-9 * s[0])))
    return np.linalg.lstsq(n_world, b, rcond=None)[0]
