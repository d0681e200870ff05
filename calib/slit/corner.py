"""The corner algorithm (paper 1, section 2.1, Fig 2): the measured point of a sensor is the
apex of the stripe's corner, the intersection of two lines fitted to the stripe's branches.

:func:`fit_corner` works on a stripe profile (points in the light plane); :func:`stripe_centres`
finds the stripe's sub-pixel centre in each column of a stripe image, and
:func:`corner_from_image` does both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import check_array
from ..errors import DegenerateConfigurationError, InputError


class NoCornerError(DegenerateConfigurationError):
    """A stripe profile has no corner: its two branches are (nearly) parallel, or too few
    stripe points were found."""


@dataclass(frozen=True)
class Corner:
    """The corner of a stripe profile: the intersection of two fitted lines (Fig 2 b).

    Attributes
    ----------
    point : ndarray, shape (2,)
        The corner, in the profile's coordinates: (y, z) mm in the light plane (or (u, v)
        px when a stripe image was not mapped to the plane).
    lines : ndarray, shape (2, 3)
        The two branches as ``(n1, n2, c)`` with ``n1 p1 + n2 p2 + c = 0`` and (n1, n2) a
        unit normal; first the branch of the profile's first points.
    angle : float
        Angle between the two branches at the corner, rad (π/2 for an L, less for a V).
    split : int
        Index of the first point of the second branch.
    weights : ndarray, shape (N,)
        Robust weights in [0, 1] of the final fit (Tukey's biweight); 0 marks an outlier.
    rms : float
        Weighted RMS orthogonal distance of the points to their branch, profile units.
    """

    point: np.ndarray
    lines: np.ndarray
    angle: float
    split: int
    weights: np.ndarray
    rms: float


def _weighted_line(p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Total least squares line (n1, n2, c), |n| = 1, of points p (N, 2) with weights w (N,)."""
    sw = w.sum()
    if sw <= 0:
        w, sw = np.ones(len(p)), float(len(p))
    m = (w[:, None] * p).sum(axis=0) / sw
    d = p - m
    C = (w[:, None] * d).T @ d
    _, evecs = np.linalg.eigh(C)
    n = evecs[:, 0]
    return np.array([n[0], n[1], -n @ m])


def _best_split(p: np.ndarray, min_branch: int) -> int:
    """Split index minimising the summed smallest scatter eigenvalues of the two branches (O(N))."""
    q = (p - p.mean(axis=0)) / max(np.ptp(p, axis=0).max(), 1e-300)
    cols = np.column_stack([np.ones(len(q)), q[:, 0], q[:, 1], q[:, 0] ** 2, q[:, 0] * q[:, 1], q[:, 1] ** 2])
    cum = np.vstack([np.zeros(6), np.cumsum(cols, axis=0)])
    total = cum[-1]

    def small_eig(s):  # smallest eigenvalue of the centred scatter of each prefix/suffix
        n = s[:, 0]
        mx, my = s[:, 1] / n, s[:, 2] / n
        sxx = s[:, 3] - n * mx * mx
        sxy = s[:, 4] - n * mx * my
        syy = s[:, 5] - n * my * my
        tr, det = sxx + syy, sxx * syy - sxy * sxy
        return 0.5 * tr - np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))

    ks = np.arange(min_branch, len(p) - min_branch + 1)
    cost = small_eig(cum[ks]) + small_eig(total - cum[ks])
    return int(ks[np.argmin(cost)])


def _distances(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    return p @ line[:2] + line[2]


def fit_corner(profile, *, min_branch: int = 3, min_angle: float = np.radians(5.0),
               iterations: int = 20) -> Corner:
    """The corner algorithm (section 2.1, Fig 2): fit two lines to the branches of a stripe profile
    and intersect them.

    The split between the branches is the one that minimises the total squared orthogonal
    distance of the points to two total-least-squares lines (all splits are tried). The
    fit is then made robust by iteratively reweighted least squares with Tukey's biweight
    (scale from the median absolute residual), re-choosing the split with the robust cost
    at each round, so that outliers (reflections, spatter) and the rounded apex of a blurred
    stripe do not pull the lines.

    Parameters
    ----------
    profile : array_like, shape (N, 2)
        Stripe points in the light plane, (y, z) mm in the sensor frame (or any 2-D
        coordinates, e.g. pixels), **ordered along the stripe**, as a sensor reports them
        (one branch first, then the other). V and L corners both work.
    min_branch : int
        Fewest points per branch (>= 2).
    min_angle : float
        Smallest angle between the branch lines, rad, for the corner to count as found.
    iterations : int
        Most robust reweighting rounds.

    Returns
    -------
    Corner

    Raises
    ------
    InputError
        Wrong shape or too few points.
    NoCornerError
        The two branches are parallel to within ``min_angle``.
    """
    p = check_array(profile, "profile", (None, 2))
    if min_branch < 2:
        raise InputError(f"Expected `min_branch` >= 2, got {min_branch}")
    if len(p) < 2 * min_branch:
        raise NoCornerError(f"a corner needs at least {2 * min_branch} stripe points ({min_branch} per branch), "
                            f"got {len(p)}")
    extent = float(np.ptp(p, axis=0).max())
    if extent == 0:
        raise NoCornerError("all stripe points coincide")
    k = _best_split(p, min_branch)
    w = np.ones(len(p))
    ks = np.arange(min_branch, len(p) - min_branch + 1)
    for _ in range(iterations):
        lines = np.array([_weighted_line(p[:k], w[:k]), _weighted_line(p[k:], w[k:])])
        d1, d2 = np.abs(_distances(p, lines[0])), np.abs(_distances(p, lines[1]))
        # Tukey cut-off from each branch's own median absolute residual, so that an exactly
        # straight branch (all residuals 0) does not make the other branch's scale 0 too
        floor = 1e-9 * extent
        c1 = 4.685 * max(1.4826 * np.median(d1[:k]), floor)
        c2 = 4.685 * max(1.4826 * np.median(d2[k:]), floor)
        rho1 = np.minimum(d1 / c1, 1.0) ** 2  # truncated quadratic: a robust split cost
        rho2 = np.minimum(d2 / c2, 1.0) ** 2
        cum1 = np.concatenate([[0.0], np.cumsum(rho1)])
        cum2 = np.concatenate([[0.0], np.cumsum(rho2[::-1])])[::-1]
        k_new = int(ks[np.argmin(cum1[ks] + cum2[ks])])
        u = np.concatenate([d1[:k_new] / c1, d2[k_new:] / c2])
        w_new = np.where(u < 1, (1 - u ** 2) ** 2, 0.0)
        done = k_new == k and np.allclose(w_new, w, atol=1e-9)
        k, w = k_new, w_new
        if done:
            break
    lines = np.array([_weighted_line(p[:k], w[:k]), _weighted_line(p[k:], w[k:])])
    N = lines[:, :2]
    sin_angle = abs(N[0, 0] * N[1, 1] - N[0, 1] * N[1, 0])
    if sin_angle < np.sin(min_angle):
        raise NoCornerError("the stripe has no corner: its two branches are "
                            f"{np.degrees(np.arcsin(min(sin_angle, 1))):.3g}"
                            f" deg apart (less than {np.degrees(min_angle):.3g} deg)")
    point = np.linalg.solve(N, -lines[:, 2])
    # angle at the corner between the branches, each taken from the corner towards its points
    dirs = []
    for sl, line in ((slice(None, k), lines[0]), (slice(k, None), lines[1])):
        t = np.array([-line[1], line[0]])
        ww = w[sl] if w[sl].sum() > 0 else np.ones(len(p[sl]))
        if ((p[sl] - point) @ t * ww).sum() < 0:
            t = -t
        dirs.append(t)
    angle = float(np.arccos(np.clip(dirs[0] @ dirs[1], -1.0, 1.0)))
    r = np.concatenate([_distances(p[:k], lines[0]), _distances(p[k:], lines[1])])
    rms = float(np.sqrt((w * r * r).sum() / max(w.sum(), 1e-300)))
    return Corner(point=point, lines=lines, angle=angle, split=k, weights=w, rms=rms)


STRIPE_METHODS = ("centroid", "gaussian", "parabola")


def stripe_centres(image, *, method: str = "centroid", threshold: float | None = None,
                   window: int | None = None) -> np.ndarray:
    """Sub-pixel centre of the laser stripe in every column of a stripe image.

    Each column's background (its median) is subtracted; the brightest pixel gives the
    stripe to the pixel, and the sub-pixel offset comes from its neighbours.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        Grey-level image of the stripe (a colour image is read as BGR and its red channel
        used: the laser is red). Pixel (u, v) = (column, row), integers at pixel centres.
    method : {"centroid", "gaussian", "parabola"}
        "centroid" (default): the centre of gravity of the background-subtracted grey levels
        within ``window`` pixels of the peak; "gaussian": the vertex of the parabola through
        the logarithms of the peak and its two neighbours (exact for a sampled Gaussian
        profile); "parabola": the same on the grey levels. On rendered stripes (1.5 px blur,
        README) the centroid is the most accurate, with noise most of all, as it uses the
        most pixels.
    threshold : float, optional
        Least background-subtracted peak, grey levels, for a column to count as lit
        (default: 30 % of the brightest column's).
    window : int, optional
        Half-width of the centroid window, px (default: per column, 1.5 × the stripe's
        full width at half maximum on each side, about 3.5 σ of a Gaussian stripe).

    Returns
    -------
    centres : ndarray, shape (M, 2)
        (u, v) px of the stripe centre in each lit column (peak not on the image border),
        in column order.
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        img = img[:, :, 2]
    img = check_array(img, "image", (None, None))
    if method not in STRIPE_METHODS:
        raise InputError(f"Expected `method` to be one of {', '.join(STRIPE_METHODS)}, got {method!r}")
    if window is not None and window < 1:
        raise InputError(f"Expected `window` >= 1, got {window}")
    H, W = img.shape
    if H < 3:
        raise InputError(f"Expected `image` to have at least 3 rows, got shape {img.shape}")
    s = img - np.median(img, axis=0)
    v0 = np.argmax(s, axis=0)
    cols = np.arange(W)
    peak = s[v0, cols]
    if threshold is None:
        threshold = 0.3 * float(peak.max())
    lit = (peak > max(threshold, 0.0)) & (v0 > 0) & (v0 < H - 1)
    cols, v0 = cols[lit], v0[lit]
    a, b, c = s[v0 - 1, cols], s[v0, cols], s[v0 + 1, cols]
    if method == "centroid":
        if window is None:  # about 3.5 sigma: 1.5 x the full width at half maximum, per column
            offs = np.arange(1, H)
            up = np.cumprod(s[np.clip(v0[None, :] - offs[:, None], 0, H - 1), cols[None, :]] > 0.5 * b, axis=0)
            down = np.cumprod(s[np.clip(v0[None, :] + offs[:, None], 0, H - 1), cols[None, :]] > 0.5 * b, axis=0)
            half = np.ceil(1.5 * (1 + up.sum(axis=0) + down.sum(axis=0))).astype(int)
        else:
            half = np.full(len(cols), int(window))
        offs = np.arange(-half.max(), half.max() + 1)
        rows = v0[None, :] + offs[:, None]
        inside = (rows >= 0) & (rows < H) & (np.abs(offs)[:, None] <= half[None, :])
        rows = np.clip(rows, 0, H - 1)
        vals = np.where(inside, np.clip(s[rows, cols[None, :]], 0.0, None), 0.0)
        v = (rows * vals).sum(axis=0) / vals.sum(axis=0)
    else:
        if method == "gaussian":
            floor = 1e-3 * b
            a, b, c = np.log(np.maximum(a, floor)), np.log(b), np.log(np.maximum(c, floor))
        den = a - 2 * b + c
        delta = np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
        v = v0 + np.clip(delta, -0.5, 0.5)
    return np.column_stack([cols.astype(float), v])


def corner_from_image(image, plane_from_pixel=None, *, method: str = "centroid", threshold: float | None = None,
                      **fit_options) -> Corner:
    """The corner algorithm on a stripe image: per-column sub-pixel centres
    (:func:`stripe_centres`), mapped into the light plane, then :func:`fit_corner`.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        The sensor's CCD image of the stripe.
    plane_from_pixel : array_like, shape (3, 3), optional
        Homography from pixels (u, v, 1) to light-plane coordinates (y, z, 1) in mm, the
        sensor's own CCD-to-field-of-view calibration (section 2.1). Without it the corner is
        returned in pixels.
    method, threshold
        As for :func:`stripe_centres`.
    **fit_options
        Passed to :func:`fit_corner`.

    Returns
    -------
    Corner
        In mm in the light plane (y, z), or in px without ``plane_from_pixel``.
    """
    centres = stripe_centres(image, method=method, threshold=threshold)
    if plane_from_pixel is not None:
        Hm = check_array(plane_from_pixel, "plane_from_pixel", (3, 3))
        q = np.column_stack([centres, np.ones(len(centres))]) @ Hm.T
        centres = q[:, :2] / q[:, 2:]
    return fit_corner(centres, **fit_options)
