"""Pose of a body measured by laser slit-light sensors (paper 1, Kim & Han).

A slit sensor projects a plane of laser light onto the body and returns 2-D points of
the stripe in that plane. Where the light crosses a straight corner line of the body
(a *feature line* a–b, fixed in the body frame), the stripe has a corner; its apex is the
*measured point*. Several sensors give several such points, and from them the pose of the
body relative to its nominal pose.

Frames (docs/conventions.md, docs/slit.md)
----------------------
- ``ref`` ({r}): the fixed reference frame, Z up (against gravity).
- ``body`` ({b}): fixed to the body; equal to ``ref`` at the nominal pose.
- ``sensor`` ({s}): z along the light, x along the sensor's long side, y = z × x; the
  origin at the centre of the field of view. The light plane is x = 0, so a measurement is
  a pair (y, z), mm.
- ``robot``: the robot base frame of the path to correct (eqs 64–65).

Transforms are 4×4 arrays ``a_from_b`` with ``p_a = a_from_b @ p_b``; lengths in mm,
angles in rad. Euler angles are z-y-x, ``R = Rz(alpha) Ry(beta) Rx(gamma)`` (eq 29).

Contents
--------
- Sensor calibration (eqs 1–10): :func:`sensor_rotation`, :func:`sensor_translation`,
  :func:`sensor_transform`, :func:`sensor_to_ref`, :func:`light_plane`.
- The corner algorithm (§2.1, Fig 2): :func:`fit_corner` on a stripe profile,
  :func:`stripe_centres` and :func:`corner_from_image` on a stripe image.
- 2-D pose (§3, eqs 11–28): :func:`estimate_pose_2d`.
- 3-D pose (§4, eqs 29–63): :func:`intersect` (the exact model), :func:`jacobian` (A),
  :class:`SlitSetup` (A⁺ computed once), :func:`estimate_pose_3d`, :class:`SlitPose`.
- Path correction (eqs 64–65): :func:`correct_path`.
- Files: :func:`load_setup`, :func:`load_measurements`, :func:`load_path`, :func:`save_path`.
- The paper's §5 example: :func:`paper_example_setup`, :func:`compare_with_paper`.

Sign of eq 6 (z-axis sweep)
---------------------------
Eq 6 prints ``R = Ry(90°) Rz(90°) Ry(φ) Rx(θ3) Rz(θ')``. Its sensor z axis is
``(cos θ3 cos φ, cos θ3 sin φ, −sin θ3)``: inclined by −θ3, i.e. *below* the horizontal
plane for a positive (upward, as the paper defines it) θ3. :func:`sensor_rotation` uses
``Rx(−θ3)``, the same sign correction that eq 1 makes with ``Ry(−θ1)``; then every axis has
its measured inclination. θ' = asin(sin θ1 / cos θ3) is unchanged by this.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..checks import check_array, check_transform
from ..errors import DegenerateConfigurationError, InputError
from ..io.files import safe_load_yaml
from ..transforms import (
    apply_transform,
    euler_zyx_from_matrix,
    invert_transform,
    make_transform,
    matrix_from_euler_zyx,
    rot_x,
    rot_y,
    rot_z,
    skew,
)

#: Names of the six pose parameters, in the order of the columns of A (eq 62).
PARAMETERS = ("alpha", "beta", "gamma", "dx", "dy", "dz")
METHODS = ("linear", "iterated")
#: Singular values of the column-equilibrated A below this fraction of the largest count as zero.
RANK_TOLERANCE = 1e-10
#: Condition number of the column-equilibrated A above which a setup carries a warning.
CONDITION_WARNING = 1e4
#: |cos| of the angle between a feature line and its light plane's normal below which the
#: line counts as parallel to the plane (the intersection does not exist).
PARALLEL_TOLERANCE = 1e-9


class HorizontalFeatureLineError(DegenerateConfigurationError):
    """2-D pose: a feature line is horizontal (z_a = z_b), so under planar motion the
    measured Z does not fix the point on the line (§3, the assumption under eqs 16, 18)."""


class LineParallelToPlaneError(DegenerateConfigurationError):
    """A feature line is parallel to its sensor's light plane: they do not intersect (eq 43
    divides by zero)."""


class NoCornerError(DegenerateConfigurationError):
    """A stripe profile has no corner: its two branches are (nearly) parallel, or too few
    stripe points were found."""


# -- sensor calibration (eqs 1-10) ----------------------------------------------------------

def _check_angle(x, name: str) -> float:
    a = check_array(x, name, ())
    return float(a)


def sensor_rotation(theta1: float, theta2: float, theta3: float, phi: float, axis: str = "x", *,
                    tol: float = np.radians(1.0)) -> np.ndarray:
    """Rotation of ref_from_sensor from the measured axis inclinations and one sweep angle (eqs 1–6).

    Parameters
    ----------
    theta1, theta2, theta3 : float
        Inclinations of the sensor x, y and z axes above the horizontal plane (the ref XY
        plane), rad, upward positive: ``sin θ_i`` is the ref Z component of sensor axis i.
    phi : float
        Sweep angle, rad: the angle from the ref X axis to the horizontal projection of the
        sensor axis named by ``axis`` (counter-clockwise about ref Z).
    axis : {"x", "y", "z"}
        The sensor axis whose sweep was measured:

        - "x": eqs 1–4, ``R = Rz(φ) Ry(−θ1) Rx(θ')``, ``θ' = asin(sin θ2 / cos θ1)``;
        - "y": eq 5, ``R = Rz(φ − 90°) Rx(θ2) Ry(θ')``, ``θ' = −asin(sin θ1 / cos θ2)``;
        - "z": eq 6 with its sign corrected (module docstring),
          ``R = Ry(90°) Rz(90°) Ry(φ) Rx(−θ3) Rz(θ')``, ``θ' = asin(sin θ1 / cos θ3)``.
    tol : float
        The three inclinations are not independent: the Z components of three orthonormal
        axes satisfy ``sin²θ1 + sin²θ2 + sin²θ3 = 1``. Two of them and the sweep fix R up to
        one sign; the third angle (θ3 for "x" and "y", θ2 for "z") must agree with the other
        two to ``tol`` rad, and its sign chooses the branch ``θ'`` or ``π − θ'`` of the
        arcsine (the paper takes the principal branch, which makes that axis point upward).

    Returns
    -------
    R : ndarray, shape (3, 3)
        Rotation of ref_from_sensor: column i is sensor axis i in the ref frame. Its third row
        is ``(sin θ1, sin θ2, sin θ3)`` and the chosen column's horizontal part points at φ.

    Raises
    ------
    InputError
        An unknown ``axis``; impossible inclinations (``sin²`` of the two used exceeding 1);
        the third inclination disagreeing with them by more than ``tol``; or a vertical
        sweep axis (its sweep angle is undefined).
    """
    t1, t2, t3, ph = (_check_angle(v, n) for v, n in ((theta1, "theta1"), (theta2, "theta2"),
                                                        (theta3, "theta3"), (phi, "phi")))
    if axis not in ("x", "y", "z"):
        raise InputError(f"Expected `axis` to be 'x', 'y' or 'z', got {axis!r}")
    # (sweep axis, the other used angle, the dependent angle) for each variant
    used, other, dep, dep_name = {"x": (t1, t2, t3, "theta3"), "y": (t2, t1, t3, "theta3"),
                                  "z": (t3, t1, t2, "theta2")}[axis]
    c_used = np.cos(used)
    if abs(c_used) < 1e-9:
        raise InputError(f"the sweep axis {axis} is vertical (inclination {np.degrees(used):.6g} deg): "
                         "its sweep angle is undefined; measure the sweep of another axis")
    ratio = np.sin(other) / c_used
    if abs(ratio) > 1 + 1e-12:
        raise InputError(f"impossible inclinations: sin^2 of {np.degrees(used):.6g} deg and "
                         f"{np.degrees(other):.6g} deg add up to more than 1")
    ratio = float(np.clip(ratio, -1.0, 1.0))
    implied = float(np.arcsin(np.sqrt(max(0.0, 1.0 - np.sin(used) ** 2 - np.sin(other) ** 2))))
    if abs(abs(dep) - implied) > tol:
        raise InputError(f"`{dep_name}` = {np.degrees(dep):.6g} deg disagrees with the other inclinations, "
                         f"which imply |{dep_name}| = {np.degrees(implied):.6g} deg (sin^2 of the three "
                         "inclinations must add up to 1)")
    principal = np.arcsin(ratio)
    down = dep < 0  # the dependent axis points below the horizontal plane: other branch of asin
    if axis == "x":  # eqs 1-4
        tp = np.pi - principal if down else principal
        return rot_z(ph) @ rot_y(-t1) @ rot_x(tp)
    if axis == "y":  # eq 5
        tp = -principal
        tp = np.pi - tp if down else tp
        return rot_z(ph - np.pi / 2) @ rot_x(t2) @ rot_y(tp)
    tp = np.pi - principal if down else principal  # eq 6, with Rx(-theta3)
    return rot_y(np.pi / 2) @ rot_z(np.pi / 2) @ rot_y(ph) @ rot_x(-t3) @ rot_z(tp)


def sensor_translation(rotation, point_sensor, point_ref) -> np.ndarray:
    """Translation of ref_from_sensor from one known point measured by the sensor (eqs 7–10).

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        Rotation of ref_from_sensor (:func:`sensor_rotation`).
    point_sensor : array_like, shape (2,)
        The sensor's measurement (y, z) of the point, sensor frame, mm (x is always 0).
    point_ref : array_like, shape (3,)
        The point's known coordinates (X, Y, Z), ref frame, mm.

    Returns
    -------
    t : ndarray, shape (3,)
        (dx, dy, dz), mm: ``dx = X − r11 x − r12 y − r13 z`` and so on (eqs 8–10; eq 7 prints
        r31 where r13 is meant).
    """
    R = check_array(rotation, "rotation", (3, 3))
    yz = check_array(point_sensor, "point_sensor", (2,))
    P = check_array(point_ref, "point_ref", (3,))
    return P - R @ np.array([0.0, yz[0], yz[1]])


def sensor_transform(theta1: float, theta2: float, theta3: float, phi: float, point_sensor, point_ref, *,
                     axis: str = "x", tol: float = np.radians(1.0)) -> np.ndarray:
    """ref_from_sensor (eq 7) from the measured angles and one known point (eqs 1–10).

    Parameters are those of :func:`sensor_rotation` (angles in rad) and
    :func:`sensor_translation` (``point_sensor`` (2,) = (y, z) mm in the sensor frame,
    ``point_ref`` (3,) mm in the ref frame).

    Returns
    -------
    ref_from_sensor : ndarray, shape (4, 4)
    """
    R = sensor_rotation(theta1, theta2, theta3, phi, axis, tol=tol)
    return make_transform(R, sensor_translation(R, point_sensor, point_ref))


def sensor_to_ref(ref_from_sensor, points_sensor) -> np.ndarray:
    """Map sensor measurements (y, z), with x = 0, into the ref frame (eq 7).

    Parameters
    ----------
    ref_from_sensor : array_like, shape (4, 4)
    points_sensor : array_like, shape (N, 2)
        (y, z) in the light plane, sensor frame, mm.

    Returns
    -------
    points_ref : ndarray, shape (N, 3)
        (X, Y, Z), ref frame, mm.
    """
    T = check_transform(ref_from_sensor, "ref_from_sensor")
    yz = check_array(points_sensor, "points_sensor", (None, 2))
    return apply_transform(T, np.column_stack([np.zeros(len(yz)), yz]))


def light_plane(ref_from_sensor) -> np.ndarray:
    """The sensor's light plane (sensor x = 0) in the ref frame, as in eq 31.

    Parameters
    ----------
    ref_from_sensor : array_like, shape (4, 4)

    Returns
    -------
    plane : ndarray, shape (4,)
        (a, b, c, d) with ``a X + b Y + c Z + d = 0`` for ref points (X, Y, Z) in mm;
        (a, b, c) is the sensor x axis (a unit vector).
    """
    T = check_transform(ref_from_sensor, "ref_from_sensor")
    n = T[:3, 0]
    return np.append(n, -n @ T[:3, 3])


# -- corner algorithm (section 2.1, Fig 2) -----------------------------------------------------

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
    """The corner algorithm (§2.1, Fig 2): fit two lines to the branches of a stripe profile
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
        sensor's own CCD-to-field-of-view calibration (§2.1). Without it the corner is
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


# -- 2-D pose (section 3, eqs 11-28) -----------------------------------------------------------

@dataclass(frozen=True)
class Pose2D:
    """Planar pose of the body: rotation θ about ref Z and translation (dx, dy) (eqs 23–24).

    Unpacks as ``theta, dx, dy`` (rad, mm, mm).
    """

    theta: float
    dx: float
    dy: float

    def __iter__(self):
        return iter((self.theta, self.dx, self.dy))

    @property
    def ref_from_body(self) -> np.ndarray:
        """ref_from_body (4, 4) of eq 23."""
        return make_transform(rot_z(self.theta), [self.dx, self.dy, 0.0])


def estimate_pose_2d(lines, points_ref) -> Pose2D:
    """Planar pose from two sensors that each see a feature line (§3, eqs 11–28).

    Planar motion keeps Z, so the measured point of sensor i lies on its feature line at
    body height ``z_i = Z_i`` (eqs 13–22, with the cases ``y_a = y_b`` included); the two
    body points and the two measured points then give θ, dx, dy in closed form (eqs 25–28,
    with eq 26 corrected: ``sθ = [(x1−x2)(Y1−Y2) − (y1−y2)(X1−X2)] / [(x1−x2)² + (y1−y2)²]``).
    θ is ``atan2(sθ, cθ)``, and dx, dy follow from point 1 (eqs 27–28).

    Parameters
    ----------
    lines : array_like, shape (2, 2, 3)
        Feature points a–b (sensor 1) and c–d (sensor 2), body frame, mm.
    points_ref : array_like, shape (2, 3)
        The measured points (X, Y, Z), ref frame, mm (eq 11).

    Returns
    -------
    Pose2D
        θ (rad), dx, dy (mm): ``P_ref = Rz(θ) p_body + (dx, dy, 0)``.

    Raises
    ------
    HorizontalFeatureLineError
        A feature line has z_a = z_b.
    DegenerateConfigurationError
        The two body points coincide in XY (θ undefined).
    """
    L = check_array(lines, "lines", (2, 2, 3))
    P = check_array(points_ref, "points_ref", (2, 3))
    body = np.empty((2, 3))
    for i in range(2):
        a, b = L[i]
        dz = b[2] - a[2]
        if abs(dz) <= 1e-12 * max(1.0, np.abs(L[i]).max()):
            raise HorizontalFeatureLineError(
                f"feature line {i + 1} is horizontal (z_a = z_b = {a[2]:.6g} mm): under planar motion the "
                "measured Z does not fix the point on it; choose a feature line that is not parallel to the XY plane")
        body[i] = a + (P[i, 2] - a[2]) / dz * (b - a)  # eqs 15-16 (and 19-22): the point at z = Z_i
    d_body, d_ref = body[0] - body[1], P[0] - P[1]
    den = d_body[0] ** 2 + d_body[1] ** 2
    if den <= 1e-24 * max(1.0, np.abs(body).max()) ** 2:
        raise DegenerateConfigurationError("the two measured body points coincide in XY: the rotation is undefined; "
                                           "use feature lines farther apart")
    c = (d_body[0] * d_ref[0] + d_body[1] * d_ref[1]) / den  # eq 25
    s = (d_body[0] * d_ref[1] - d_body[1] * d_ref[0]) / den  # eq 26, corrected
    theta = float(np.arctan2(s, c))
    ct, st = np.cos(theta), np.sin(theta)
    x1, y1 = body[0, 0], body[0, 1]
    return Pose2D(theta=theta, dx=float(P[0, 0] - ct * x1 + st * y1),  # eq 27
                  dy=float(P[0, 1] - st * x1 - ct * y1))  # eq 28


# -- 3-D pose (section 4, eqs 29-63) -----------------------------------------------------------

def _check_planes_lines(planes, lines) -> tuple[np.ndarray, np.ndarray]:
    pl = check_array(planes, "planes", (None, 4))
    L = check_array(lines, "lines", (None, 2, 3))
    if len(pl) != len(L):
        raise InputError(f"Expected `planes` and `lines` to have the same number of sensors S, "
                         f"got {len(pl)} and {len(L)}")
    if len(pl) == 0:
        raise InputError("Expected at least one sensor, got S = 0")
    norms = np.linalg.norm(pl[:, :3], axis=1)
    if (norms == 0).any():
        i = int(np.flatnonzero(norms == 0)[0])
        raise InputError(f"plane {i + 1} has a zero normal (a, b, c) = (0, 0, 0)")
    lengths = np.linalg.norm(L[:, 1] - L[:, 0], axis=1)
    if (lengths == 0).any():
        i = int(np.flatnonzero(lengths == 0)[0])
        raise InputError(f"feature line {i + 1} has a = b = {L[i, 0].tolist()}: the two feature points must differ")
    return pl / norms[:, None], L


def _pose_parts(ref_from_body):
    if ref_from_body is None:
        return np.eye(3), np.zeros(3)
    T = check_transform(ref_from_body, "ref_from_body")
    return T[:3, :3], T[:3, 3]


def _intersect(pl: np.ndarray, L: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Eqs 36-46: body points (S, 3) and line parameters k (S,), with w = R u (S, 3)."""
    n, d = pl[:, :3], pl[:, 3]
    a, u = L[:, 0], L[:, 1] - L[:, 0]
    n_body = n @ R  # (a', b', c') of eq 37: Rᵀ n
    d_body = n @ t + d  # d' of eq 37
    den = np.einsum("ij,ij->i", n_body, u)
    cosang = np.abs(den) / np.linalg.norm(u, axis=1)
    if (cosang < PARALLEL_TOLERANCE).any():
        i = int(np.flatnonzero(cosang < PARALLEL_TOLERANCE)[0])
        raise LineParallelToPlaneError(
            f"feature line {i + 1} is parallel to the light plane of sensor {i + 1} "
            f"(angle {np.degrees(np.arcsin(min(1.0, cosang[i]))):.3g} deg): they do not intersect; "
            "turn the sensor so that its light crosses the line")
    k = -(np.einsum("ij,ij->i", n_body, a) + d_body) / den  # eq 43
    return a + k[:, None] * u, k  # eqs 44-46


def intersect(planes, lines, ref_from_body=None) -> np.ndarray:
    """The exact measurement model: where each moved feature line meets its light plane (eqs 31–49).

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d), ``a X + b Y + c Z + d = 0`` in the ref frame, mm (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b of each sensor's feature line, body frame, mm (eq 38).
    ref_from_body : array_like, shape (4, 4), optional
        The body pose (eq 30); the nominal pose (identity) by default.

    Returns
    -------
    points_ref : ndarray, shape (S, 3)
        The measured points (X_i, Y_i, Z_i), ref frame, mm (eqs 47–49).

    Raises
    ------
    LineParallelToPlaneError
        A moved feature line is parallel to its light plane.
    """
    pl, L = _check_planes_lines(planes, lines)
    R, t = _pose_parts(ref_from_body)
    p_body, _ = _intersect(pl, L, R, t)
    return p_body @ R.T + t


def _euler_derivatives(e: np.ndarray) -> np.ndarray:
    """∂R/∂(alpha, beta, gamma), shape (3, 3, 3), of R = Rz(alpha) Ry(beta) Rx(gamma)."""
    Rz, Ry, Rx = rot_z(e[0]), rot_y(e[1]), rot_x(e[2])
    ex, ey, ez = np.eye(3)
    return np.array([skew(ez) @ Rz @ Ry @ Rx, Rz @ Ry @ skew(ey) @ Rx, Rz @ Ry @ Rx @ skew(ex)])


def _jacobian_at(pl: np.ndarray, L: np.ndarray, e: np.ndarray, t: np.ndarray) -> np.ndarray:
    R = matrix_from_euler_zyx(*e)
    p_body, _ = _intersect(pl, L, R, t)
    n = pl[:, :3]
    w = (L[:, 1] - L[:, 0]) @ R.T  # moved line directions, ref frame
    dR = _euler_derivatives(e)
    rows = []
    for i in range(len(pl)):
        M = np.eye(3) - np.outer(w[i], n[i]) / (n[i] @ w[i])  # projection onto the plane along the line
        J_rot = np.column_stack([M @ (dR[j] @ p_body[i]) for j in range(3)])
        rows.append(np.hstack([J_rot, M]))
    return np.vstack(rows)


def jacobian(planes, lines, ref_from_body=None) -> np.ndarray:
    """A of eq 62: the derivatives of the measured points with respect to the pose, derived
    from the geometry.

    Differentiating eqs 43–49: the measured point is ``P = R (a + k u) + t`` with
    ``n·P + d = 0``. A change (dR, dt) moves the body point p_b = a + k u to
    ``dR p_b + dt`` and changes k so that P stays in the plane, which gives

        dP = M (dR p_b + dt),   M = I − w nᵀ / (n·w),   w = R u,

    the projection onto the light plane along the moved line. At the nominal pose,
    ``dR p_b = ω × p_b`` with ω = (γ, β, α) for the z-y-x angles. Each sensor contributes
    three rows (dX_i, dY_i, dZ_i), of which only two are independent (eqs 53–61): the
    point stays in its plane.

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes, ref frame (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b, body frame, mm.
    ref_from_body : array_like, shape (4, 4), optional
        Pose at which to differentiate (default: the nominal pose, as in the paper). Its
        rotation is parameterised by its z-y-x Euler angles.

    Returns
    -------
    A : ndarray, shape (3 S, 6)
        Rows X_1, Y_1, Z_1, X_2, ...; columns alpha, beta, gamma (mm/rad) and dx, dy, dz (mm/mm).
    """
    pl, L = _check_planes_lines(planes, lines)
    R, t = _pose_parts(ref_from_body)
    return _jacobian_at(pl, L, np.array(euler_zyx_from_matrix(R)), t)


def _rank_and_condition(A: np.ndarray) -> tuple[int, float, np.ndarray, np.ndarray]:
    """Numerical rank and 2-norm condition number of the column-equilibrated A, its
    singular values, and the null direction (6,) of A (unit, in the original columns)."""
    scale = np.linalg.norm(A, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    _, s, Vt = np.linalg.svd(A / scale, full_matrices=False)
    rank = int(np.sum(s > s[0] * RANK_TOLERANCE)) if s[0] > 0 else 0
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    null = Vt[-1] / scale
    return rank, cond, s, null / np.linalg.norm(null)


def _parallel_pairs(L: np.ndarray) -> list:
    u = L[:, 1] - L[:, 0]
    u = u / np.linalg.norm(u, axis=1)[:, None]
    return [(i, j) for i, j in itertools.combinations(range(len(u)), 2) if np.linalg.norm(np.cross(u[i], u[j])) < 1e-9]


@dataclass
class SlitPose:
    """The body pose from slit sensors (eq 63, or its iterated form).

    Attributes
    ----------
    ref_from_body : ndarray, shape (4, 4)
        ʳ_bT: ``p_ref = ref_from_body @ p_body``, mm. The identity at the nominal pose.
    euler_zyx : ndarray, shape (3,)
        (alpha, beta, gamma), rad: ``R = Rz(alpha) Ry(beta) Rx(gamma)`` (eq 29).
    translation : ndarray, shape (3,)
        (dx, dy, dz), ref frame, mm.
    method : str
        "linear" (the paper's ``u = A⁺ v``) or "iterated" (Gauss–Newton on eqs 47–49).
    rank : int
        Of A at the nominal pose (6).
    condition_number : float
        Of A after column equilibration (unit-free).
    noise_gain : ndarray, shape (6,)
        Row norms of A⁺: the standard deviation of each parameter (rad, rad, rad, mm, mm, mm)
        per mm of independent noise on every measured coordinate.
    residuals : ndarray, shape (S, 3)
        Measured minus modelled points at the estimate (exact model, eqs 47–49), ref frame, mm.
        For "linear" they include the linearisation error.
    rms_mm : float
        RMS of the residual vectors' lengths, mm.
    iterations : int
        Gauss–Newton steps (0 for "linear").
    converged : bool
        "iterated": the last step was below the tolerance; always True for "linear".
    sensors : list of str
    warnings : list of str
    """

    ref_from_body: np.ndarray
    euler_zyx: np.ndarray
    translation: np.ndarray
    method: str
    rank: int
    condition_number: float
    noise_gain: np.ndarray
    residuals: np.ndarray
    rms_mm: float
    iterations: int
    converged: bool
    sensors: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready dict: lengths in mm, angles in degrees."""
        deg = np.degrees(self.euler_zyx)
        gain = {f"{p}_deg_per_mm": float(np.degrees(g)) for p, g in zip(PARAMETERS[:3], self.noise_gain[:3])}
        gain.update({f"{p}_mm_per_mm": float(g) for p, g in zip(PARAMETERS[3:], self.noise_gain[3:])})
        return {"ref_from_body": self.ref_from_body.tolist(),
                "euler_zyx_deg": {"alpha": float(deg[0]), "beta": float(deg[1]), "gamma": float(deg[2])},
                "translation_mm": self.translation.tolist(), "method": self.method, "rank": self.rank,
                "condition_number": self.condition_number, "noise_gain": gain,
                "residuals_mm": self.residuals.tolist(), "rms_mm": self.rms_mm, "iterations": self.iterations,
                "converged": self.converged, "sensors": list(self.sensors), "warnings": list(self.warnings)}

    def summary(self) -> str:
        """A few lines for the terminal."""
        deg = np.degrees(self.euler_zyx)
        lines = [f"method {self.method}" + (f" ({self.iterations} Gauss-Newton steps"
                                             f"{'' if self.converged else ', NOT converged'})"
                                             if self.method == "iterated" else " (u = A+ v, eq 63)"),
                 f"euler z-y-x deg: alpha {deg[0]:.6f}  beta {deg[1]:.6f}  gamma {deg[2]:.6f}",
                 "translation mm:  dx {:.6f}  dy {:.6f}  dz {:.6f}".format(*self.translation),
                 f"rank(A) {self.rank}, condition number {self.condition_number:.4g} (column-equilibrated)",
                 "noise gain per mm: alpha {:.4g} deg, beta {:.4g} deg, gamma {:.4g} deg, dx {:.4g}, dy {:.4g}, "
                 "dz {:.4g} mm".format(*np.degrees(self.noise_gain[:3]), *self.noise_gain[3:]),
                 f"residuals (measured - model) rms {self.rms_mm:.3g} mm",
                 "ref_from_body:"]
        lines += ["  " + " ".join(f"{v:12.6f}" for v in row) for row in self.ref_from_body]
        return "\n".join(lines)


class SlitSetup:
    """The sensors of a cell and their feature lines, with A and A⁺ computed once (§4).

    The paper computes A⁺ off-line, once per setup (after eq 63); :meth:`estimate` then
    costs one matrix-vector product per measurement (``method="linear"``).

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d) in the ref frame (eq 31); stored with unit normals.
    lines : array_like, shape (S, 2, 3)
        Feature points a, b of each sensor's feature line, body frame, mm.
    names : list of str, optional
        Sensor names (default s1, s2, ...).
    ref_from_sensor : list of (4, 4) arrays or None, optional
        Each sensor's calibration, where known (needed to map (y, z) measurements).
    robot_from_ref : array_like, shape (4, 4), optional
        The robot base frame's relation to ref (eqs 64–65), identity by default.

    Attributes
    ----------
    planes : ndarray (S, 4)
    lines : ndarray (S, 2, 3)
    points_nominal : ndarray (S, 3)
        The measured points at the nominal pose, ref mm (the k_i10 terms of eqs 53–61).
    A : ndarray (3 S, 6)
        :func:`jacobian` at the nominal pose.
    A_pinv : ndarray (6, 3 S)
        ``(Aᵀ A)⁻¹ Aᵀ`` (eq 63).
    rank : int
    condition_number : float
        Of A after column equilibration.
    singular_values : ndarray (6,)
        Of the column-equilibrated A.
    noise_gain : ndarray (6,)
        Row norms of A⁺ (see :class:`SlitPose`).
    warnings : list of str

    Raises
    ------
    DegenerateConfigurationError
        rank(A) < 6: the sensors do not determine the pose.
    LineParallelToPlaneError
        A feature line is parallel to its light plane.
    """

    def __init__(self, planes, lines, *, names=None, ref_from_sensor=None, robot_from_ref=None):
        self.planes, self.lines = _check_planes_lines(planes, lines)
        S = len(self.planes)
        self.names = [f"s{i + 1}" for i in range(S)] if names is None else [str(n) for n in names]
        if len(self.names) != S:
            raise InputError(f"Expected {S} sensor names, got {len(self.names)}")
        if len(set(self.names)) != S:
            raise InputError(f"sensor names must be distinct, got {self.names}")
        self.ref_from_sensor = [None] * S if ref_from_sensor is None else [
            None if T is None else check_transform(T, f"ref_from_sensor[{i}]") for i, T in enumerate(ref_from_sensor)]
        if len(self.ref_from_sensor) != S:
            raise InputError(f"Expected {S} ref_from_sensor entries, got {len(self.ref_from_sensor)}")
        self.robot_from_ref = np.eye(4) if robot_from_ref is None else check_transform(robot_from_ref,
                                                                                        "robot_from_ref")
        self.points_nominal = _intersect(self.planes, self.lines, np.eye(3), np.zeros(3))[0]
        self.A = _jacobian_at(self.planes, self.lines, np.zeros(3), np.zeros(3))
        self.rank, self.condition_number, self.singular_values, null = _rank_and_condition(self.A)
        if self.rank < 6:
            pairs = _parallel_pairs(self.lines)
            par = ("; feature lines " + ", ".join(f"{self.names[i]}-{self.names[j]}" for i, j in pairs)
                   + " are parallel") if pairs else ""
            motion = ", ".join(f"{v:+.3f}" for v in np.round(null, 3) + 0.0)
            raise DegenerateConfigurationError(
                f"rank(A) = {self.rank} < 6 with {S} sensors: the feature lines do not fix the body pose{par}; "
                f"the motion (alpha, beta, gamma, dx, dy, dz) ~ ({motion}) (rad, mm) changes no measurement. "
                "Parallel or symmetric feature lines lose rank (paper 1, section 4): add a sensor whose "
                "feature line is not parallel to the others, or choose other feature lines",
                rank=self.rank, condition_number=self.condition_number)
        self.A_pinv = np.linalg.solve(self.A.T @ self.A, self.A.T)  # eq 63
        self.noise_gain = np.linalg.norm(self.A_pinv, axis=1)
        self.warnings = []
        if self.condition_number > CONDITION_WARNING:
            self.warnings.append(f"A is near-singular (condition number {self.condition_number:.3g}): the pose is "
                                 "sensitive to noise; move the sensors or add one")

    def __len__(self) -> int:
        return len(self.planes)

    def predict(self, ref_from_body) -> np.ndarray:
        """The exact measured points (S, 3), ref mm, for a body pose (4, 4) (:func:`intersect`)."""
        R, t = _pose_parts(ref_from_body)
        p_body, _ = _intersect(self.planes, self.lines, R, t)
        return p_body @ R.T + t

    def points_from_sensor(self, measurements_yz) -> np.ndarray:
        """Sensor measurements (S, 2) = (y, z) mm, one per sensor, mapped to the ref frame (S, 3)."""
        yz = check_array(measurements_yz, "measurements_yz", (len(self), 2))
        out = np.empty((len(self), 3))
        for i, T in enumerate(self.ref_from_sensor):
            if T is None:
                raise InputError(f"sensor {self.names[i]} has no ref_from_sensor: its (y, z) measurement cannot be "
                                 "mapped to the ref frame")
            out[i] = sensor_to_ref(T, yz[i:i + 1])[0]
        return out

    def estimate(self, points_ref, method: str = "linear", *, max_iterations: int = 50,
                 tol: float = 1e-12) -> SlitPose:
        """The body pose from the measured points.

        Parameters
        ----------
        points_ref : array_like, shape (S, 3)
            The measured points, ref frame, mm, in the order of the sensors.
        method : {"linear", "iterated"}
            "linear": the paper's ``u = A⁺ v`` with ``v = P − P_nominal`` (eqs 62–63);
            "iterated": Gauss–Newton on the exact model (eqs 47–49), started from the linear
            solution, with the Jacobian of :func:`jacobian` at the current pose, until the
            largest step is below ``tol`` (rad, and mm relative to the body size).
        max_iterations : int
        tol : float

        Returns
        -------
        SlitPose
        """
        if method not in METHODS:
            raise InputError(f"Expected `method` to be one of {', '.join(METHODS)}, got {method!r}")
        P = check_array(points_ref, "points_ref", (len(self), 3))
        warnings = list(self.warnings)
        off = np.abs(np.einsum("ij,ij->i", P, self.planes[:, :3]) + self.planes[:, 3])
        size = max(1.0, float(np.abs(self.points_nominal).max()))
        for i in np.flatnonzero(off > 1e-6 * size + 1e-3):
            warnings.append(f"the point of sensor {self.names[i]} is {off[i]:.3g} mm off its light plane")
        u = self.A_pinv @ (P - self.points_nominal).ravel()  # eq 63
        e, t = u[:3].copy(), u[3:].copy()
        iterations, converged = 0, True
        if method == "iterated":
            converged = False
            scale = np.concatenate([np.ones(3), np.full(3, size)])
            for iterations in range(1, max_iterations + 1):  # noqa: B007 -- the count is reported below
                R = matrix_from_euler_zyx(*e)
                p_body, _ = _intersect(self.planes, self.lines, R, t)
                r = (P - (p_body @ R.T + t)).ravel()
                J = _jacobian_at(self.planes, self.lines, e, t)
                step = np.linalg.lstsq(J, r, rcond=None)[0]
                e, t = e + step[:3], t + step[3:]
                if np.max(np.abs(step) / scale) < tol:
                    converged = True
                    break
            if not converged:
                warnings.append(f"Gauss-Newton did not converge in {max_iterations} steps")
        T = make_transform(matrix_from_euler_zyx(*e), t)
        residuals = P - self.predict(T)
        return SlitPose(ref_from_body=T, euler_zyx=e, translation=t, method=method, rank=self.rank,
                        condition_number=self.condition_number, noise_gain=self.noise_gain.copy(),
                        residuals=residuals, rms_mm=float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=1)))),
                        iterations=iterations, converged=converged, sensors=list(self.names), warnings=warnings)


def estimate_pose_3d(planes, lines, points_ref, method: str = "linear", **options) -> SlitPose:
    """The 3-D body pose from S slit sensors (§4): ``SlitSetup(planes, lines).estimate(points_ref, method)``.

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d), ref frame (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b, body frame, mm.
    points_ref : array_like, shape (S, 3)
        Measured points, ref frame, mm.
    method : {"linear", "iterated"}
    **options
        ``max_iterations``, ``tol`` of :meth:`SlitSetup.estimate`.

    Returns
    -------
    SlitPose

    Raises
    ------
    DegenerateConfigurationError
        rank(A) < 6.
    """
    return SlitSetup(planes, lines).estimate(points_ref, method, **options)


# -- path correction (eqs 64-65) ---------------------------------------------------------------

def correct_path(path_robot, ref_from_body, robot_from_ref=None) -> np.ndarray:
    """Correct a robot path taught at the nominal pose for the measured body pose (eqs 64–65).

    Taught at the nominal pose, the path's body-frame points are its ref-frame points
    (eq 64: ``body_P = ref_P = ref_from_robot @ robot_P``). With the body moved,

        robot_P' = robot_from_ref @ ref_from_body @ body_P.

    (Eq 65 prints ʳ_RT, the ref_from_robot of eq 64, in front, where its inverse is meant.)

    Parameters
    ----------
    path_robot : array_like, shape (N, 3)
        Taught path, robot frame, mm.
    ref_from_body : array_like, shape (4, 4)
        Measured body pose (:class:`SlitPose`).
    robot_from_ref : array_like, shape (4, 4), optional
        Identity by default (robot frame = ref frame).

    Returns
    -------
    path_corrected : ndarray, shape (N, 3)
        Robot frame, mm.
    """
    p = check_array(path_robot, "path_robot", (None, 3))
    T = check_transform(ref_from_body, "ref_from_body")
    robot_from_ref = np.eye(4) if robot_from_ref is None else check_transform(robot_from_ref, "robot_from_ref")
    body_p = apply_transform(invert_transform(robot_from_ref), p)
    return apply_transform(robot_from_ref @ T, body_p)


# -- files ------------------------------------------------------------------------------------

SETUP_KEYS = ("name", "plane", "ref_from_sensor", "calibration", "line")
CALIBRATION_KEYS = ("axis", "theta_deg", "phi_deg", "point_sensor", "point_ref", "tol_deg")


def setup_from_dict(data, source: str | None = None) -> SlitSetup:
    """A :class:`SlitSetup` from the parsed setup YAML (see :func:`load_setup`).

    Raises
    ------
    InputError
        Missing or unknown keys, wrong shapes, inconsistent calibration angles; the message
        names the sensor (and ``source``, when given).
    DegenerateConfigurationError
        rank(A) < 6, or a feature line parallel to its light plane.
    """
    try:
        return _setup_from_dict(data)
    except InputError as exc:
        raise (exc.with_source(source) if source else exc) from None
    except DegenerateConfigurationError as exc:
        if not source:
            raise
        raise type(exc)(f"{source}: {exc}", rank=exc.rank, condition_number=exc.condition_number) from None


def _setup_from_dict(data) -> SlitSetup:
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping with the key `sensors`, got {type(data).__name__}")
    unknown = set(data) - {"sensors", "robot_from_ref", "description", "units"}
    if unknown:
        raise InputError(f"unknown key {min(unknown)!r}; expected sensors, robot_from_ref, description, units")
    if data.get("units", "mm") != "mm":
        raise InputError(f"`units` must be mm, got {data['units']!r}")
    sensors = data.get("sensors")
    if not isinstance(sensors, list) or not sensors:
        raise InputError("`sensors` must be a non-empty list of sensors (each with `line` and one of "
                         "`plane`, `ref_from_sensor`, `calibration`)")
    planes, lines, names, transforms = [], [], [], []
    for i, s in enumerate(sensors):
        where = f"sensor {i + 1}"
        if not isinstance(s, dict):
            raise InputError(f"{where}: expected a mapping, got {type(s).__name__}")
        name = str(s.get("name", f"s{i + 1}"))
        where = f"sensor {i + 1} ({name})"
        bad = set(s) - set(SETUP_KEYS)
        if bad:
            raise InputError(f"{where}: unknown key {min(bad)!r}; expected {', '.join(SETUP_KEYS)}")
        given = [k for k in ("plane", "ref_from_sensor", "calibration") if k in s]
        if len(given) != 1:
            raise InputError(f"{where}: give exactly one of `plane`, `ref_from_sensor`, `calibration`, got "
                             f"{', '.join(given) if given else 'none'}")
        if "line" not in s:
            raise InputError(f"{where}: missing key `line` (the feature points a, b in the body frame, mm)")
        try:
            line = check_array(s["line"], "line", (2, 3))
            if np.array_equal(line[0], line[1]):
                raise InputError(f"`line` has a = b = {line[0].tolist()}: the two feature points must differ")
            lines.append(line)
            T = None
            if "plane" in s:
                planes.append(check_array(s["plane"], "plane", (4,)))
                if not np.any(planes[-1][:3]):
                    raise InputError("`plane` has a zero normal (a, b, c) = (0, 0, 0)")
            else:
                if "ref_from_sensor" in s:
                    T = check_transform(s["ref_from_sensor"], "ref_from_sensor")
                else:
                    T = _calibration(s["calibration"])
                planes.append(light_plane(T))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        names.append(name)
        transforms.append(T)
    robot_from_ref = None
    if "robot_from_ref" in data:
        robot_from_ref = check_transform(data["robot_from_ref"], "robot_from_ref")
    return SlitSetup(np.array(planes), np.array(lines), names=names, ref_from_sensor=transforms,
                     robot_from_ref=robot_from_ref)


def _calibration(c) -> np.ndarray:
    if not isinstance(c, dict):
        raise InputError(f"`calibration` must be a mapping with keys {', '.join(CALIBRATION_KEYS)}")
    bad = set(c) - set(CALIBRATION_KEYS)
    if bad:
        raise InputError(f"`calibration`: unknown key {min(bad)!r}; expected {', '.join(CALIBRATION_KEYS)}")
    missing = [k for k in CALIBRATION_KEYS[:5] if k not in c]
    if missing:
        raise InputError(f"`calibration`: missing key `{missing[0]}`")
    th = np.radians(check_array(c["theta_deg"], "calibration.theta_deg", (3,)))
    phi = np.radians(float(check_array(c["phi_deg"], "calibration.phi_deg", ())))
    tol = np.radians(float(check_array(c.get("tol_deg", 1.0), "calibration.tol_deg", ())))
    return sensor_transform(th[0], th[1], th[2], phi, c["point_sensor"], c["point_ref"], axis=str(c["axis"]), tol=tol)


def load_setup(path) -> SlitSetup:
    """Read a setup YAML file.

    Format (lengths mm, angles degrees)::

        description: free text                      # optional
        robot_from_ref: [[1,0,0,0], ...]           # optional 4x4, identity by default
        sensors:
          - name: s1                               # optional, default s1, s2, ...
            plane: [0, 1, 0, -100]                 # light plane a X + b Y + c Z + d = 0, ref frame
            line: [[200, 50, 0], [200, 150, 0]]    # feature points a, b, body frame
          - name: s2
            ref_from_sensor: [[...], ...]          # or: the sensor's calibration (4x4); plane = sensor x = 0
            line: ...
          - name: s3
            calibration:                           # or: eqs 1-10
              axis: x                              # the axis whose sweep phi was measured
              theta_deg: [t1, t2, t3]              # inclinations of the sensor x, y, z axes, up positive
              phi_deg: 30
              point_sensor: [y, z]                 # a known point as the sensor measures it
              point_ref: [X, Y, Z]                 # and in the ref frame
              tol_deg: 1.0                         # optional: consistency of the three inclinations
            line: ...

    Raises
    ------
    InputError, DegenerateConfigurationError
        The message starts with ``setup file PATH:``.
    """
    import yaml

    path = os.fspath(path)
    source = f"setup file {path}"
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", source) from None
    if not text.strip():
        raise InputError("the file is empty", source)
    try:
        data = safe_load_yaml(text)
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML: {' '.join(str(exc).split())}", source) from None
    return setup_from_dict(data, source)


def _read_csv(path, source: str) -> tuple[list, list]:
    """(header names, [(line number, fields)]) of a CSV file; '#' starts a comment."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", source) from None
    lines = [(i + 1, line.split("#", 1)[0].strip()) for i, line in enumerate(text.splitlines())]
    lines = [(no, line) for no, line in lines if line]
    if not lines:
        raise InputError("the file is empty", source)
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    rows = []
    for no, line in lines[1:]:
        fields = [f.strip() for f in next(csv.reader([line]))]
        if len(fields) != len(header):
            raise InputError(f"line {no}: expected {len(header)} columns as in the header, got {len(fields)}", source)
        rows.append((no, fields))
    if not rows:
        raise InputError("no rows (only a header)", source)
    return header, rows


def _number(text: str, no: int, source: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"line {no}: {text!r} is not a number", source) from None
    if not np.isfinite(v):
        raise InputError(f"line {no}: non-finite value {text!r}", source)
    return v


def load_measurements(path, setup: SlitSetup) -> np.ndarray:
    """Read a measurements CSV: one row per sensor.

    Header ``sensor,X,Y,Z``: the measured point in the ref frame, mm; or ``sensor,y,z``: the
    sensor's own measurement in its light plane, mm, mapped through the sensor's
    ref_from_sensor (which the setup must give, directly or by calibration). The sensor
    column names the setup's sensors, in any order; every sensor needs exactly one row.

    Returns
    -------
    points_ref : ndarray, shape (S, 3)
        In the order of ``setup.names``.
    """
    path = os.fspath(path)
    source = f"measurements file {path}"
    header, rows = _read_csv(path, source)
    if "sensor" not in header:
        raise InputError(f"the header must have a `sensor` column (then X,Y,Z or y,z), got {','.join(header)}", source)
    ref_cols, sensor_cols = all(c in header for c in "XYZ"), all(c in header for c in "yz")
    if ref_cols == sensor_cols:
        raise InputError("the header must have either the columns X,Y,Z (ref frame) or y,z (sensor frame), "
                         f"got {','.join(header)}", source)
    cols = "XYZ" if ref_cols else "yz"
    idx = [header.index(c) for c in cols]
    si = header.index("sensor")
    values, seen = {}, {}
    for no, fields in rows:
        name = fields[si]
        if name not in setup.names:
            raise InputError(f"line {no}: unknown sensor {name!r}; the setup has {', '.join(setup.names)}", source)
        if name in seen:
            raise InputError(f"line {no}: sensor {name!r} again (also on line {seen[name]}): one row per sensor",
                             source)
        seen[name] = no
        values[name] = [_number(fields[j], no, source) for j in idx]
    missing = [n for n in setup.names if n not in values]
    if missing:
        raise InputError(f"{len(values)} rows for {len(setup)} sensors: no row for sensor "
                         f"{', '.join(missing)}", source)
    data = np.array([values[n] for n in setup.names])
    if cols == "XYZ":
        return data
    try:
        return setup.points_from_sensor(data)
    except InputError as exc:
        raise exc.with_source(source) from None


def load_path(path) -> tuple[np.ndarray, list, list]:
    """Read a path CSV with the columns x, y, z (robot frame, mm); other columns are kept.

    Returns
    -------
    points : ndarray, shape (N, 3)
    header : list of str
    rows : list of list of str
        The fields of every row, as read (for :func:`save_path`).
    """
    path = os.fspath(path)
    source = f"path file {path}"
    header, rows = _read_csv(path, source)
    missing = [c for c in "xyz" if c not in header]
    if missing:
        raise InputError(f"the header must name the columns x,y,z; missing {','.join(missing)} in {','.join(header)}",
                         source)
    idx = [header.index(c) for c in "xyz"]
    pts = np.array([[_number(f[j], no, source) for j in idx] for no, f in rows])
    return pts, header, [f for _, f in rows]


def save_path(path, points, header: list, rows: list) -> None:
    """Write a path CSV atomically: ``rows`` with their x, y, z replaced by ``points`` (N, 3) mm."""
    from ..io.files import write_atomic

    idx = [header.index(c) for c in "xyz"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for p, fields in zip(points, rows):
        out = list(fields)
        for j, v in zip(idx, p):
            out[j] = f"{v:.9f}"
        w.writerow(out)
    write_atomic(path, buf.getvalue())


def load_pose_json(path) -> np.ndarray:
    """ref_from_body (4, 4) from a JSON file with the key ``ref_from_body`` (as ``calib slit pose --json`` writes)."""
    path = os.fspath(path)
    source = f"pose file {path}"
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", source) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc}", source) from None
    if not isinstance(data, dict) or "ref_from_body" not in data:
        raise InputError("missing key `ref_from_body`", source)
    try:
        return check_transform(data["ref_from_body"], "ref_from_body")
    except InputError as exc:
        raise exc.with_source(source) from None


# -- the paper's example (section 5, Fig 6) -----------------------------------------------------

def paper_example_setup(scale: float = 1.0) -> SlitSetup:
    """The setup of §5 (Fig 6): four sensors on the corner lines of a box.

    Feature lines a1(2, ½, 0)–b1(2, 3/2, 0), a2(½, 2, 0)–b2(3/2, 2, 0), a3(½, 0, 0)–b3(3/2, 0, 0),
    a4(2, 0, −3/2)–b4(2, 0, −½); light planes Y = 1, X = 1, X = 1, Z = −1 (ref frame).

    Parameters
    ----------
    scale : float
        Multiplies every coordinate (the paper gives no unit; 1 reproduces eqs 66–67,
        whose angle columns scale with it).
    """
    lines = np.array([[[2, .5, 0], [2, 1.5, 0]], [[.5, 2, 0], [1.5, 2, 0]], [[.5, 0, 0], [1.5, 0, 0]],
                      [[2, 0, -1.5], [2, 0, -.5]]]) * scale
    planes = np.array([[0, 1, 0, -1], [1, 0, 0, -1], [1, 0, 0, -1], [0, 0, 1, 1]], float)
    planes[:, 3] *= scale
    return SlitSetup(planes, lines)


# The paper's printed tables (eqs 66, 67), typed in from the paper FOR COMPARISON ONLY:
# nothing in the derivation (jacobian, SlitSetup) uses them.
PAPER_EQ66_A = np.array([
    [1, 0, 0, 1, 0, 0], [0, 0, 0, 0, 0, 0], [0, -2, 1, 0, 0, 1],
    [0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0], [0, -1, 2, 0, 0, 1],
    [0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0], [0, -1, 0, 0, 0, 1],
    [0, 1, 0, 1, 0, 0], [2, 0, 1, 0, 1, 0], [0, 0, 0, 0, 0, 0]], float)
#: The right-hand column of eq 66: the nominal points X1, Y1, Z1, ..., Z4 (printed).
PAPER_EQ66_V = np.array([2, 1, 0, 1, 2, 0, 1, 0, 0, 2, 0, 1], float)
#: Eq 67, printed in two blocks of six columns (X1..Z2, then X3..Z4).
PAPER_EQ67_A_PINV = np.hstack([
    np.array([[-0.3636, 0, -0.3636, 0, -0.3182, -0.1364],
              [0.2727, 0, -0.7273, 0, -0.1364, 0.2273],
              [0.0909, 0, 0.0909, 0, -0.0455, 0.4091],
              [0.4545, 0, -0.5455, 0, -0.2273, 0.0455],
              [0.4545, 0, 0.4545, 0, 0.7727, 0.0455],
              [0.2727, 0, -0.7273, 0, -0.1364, 0.2273]]),
    np.array([[0, -0.3182, 0.500, 0.3636, 0.6364, 0],
              [0, -0.1364, 0.500, 0.2727, 0.2727, 0],
              [0, -0.0455, 0.500, -0.0909, 0.0909, 0],
              [0, -0.2273, 0.500, 0.5455, 0.4545, 0],
              [0, 0.7727, -0.500, -0.4545, -0.5455, 0],
              [0, -0.1364, 1.500, -0.2727, 0.2727, 0]])])


def row_labels(n_sensors: int) -> list:
    """``["X1", "Y1", "Z1", "X2", ...]``: the rows of A (eq 62)."""
    return [f"{c}{i + 1}" for i in range(n_sensors) for c in "XYZ"]


def compare_with_paper(setup: SlitSetup | None = None, decimals: int = 4) -> dict:
    """Compare the derived A, nominal points and A⁺ of §5 with the printed eqs 66–67.

    Returns
    -------
    dict
        For each of ``"A"``, ``"v"`` (nominal points) and ``"A_pinv"``: ``{"entries",
        "confirmed", "contradicted": [{"row", "column", "printed", "derived", "why"}]}``;
        A⁺ entries are compared after rounding to ``decimals``. Plus ``"pinv_of_printed_A"``:
        how many printed A⁺ entries the pseudo-inverse of the *printed* A would reproduce.
    """
    setup = paper_example_setup() if setup is None else setup
    rows = row_labels(len(setup))
    out = {}
    contradicted = []
    for i, j in zip(*np.nonzero(np.abs(setup.A - PAPER_EQ66_A) > 1e-9)):
        T = make_transform(matrix_from_euler_zyx(*([1e-6 if j == m else 0.0 for m in range(3)])),
                           [1e-6 if j == m + 3 else 0.0 for m in range(3)])
        fd = (setup.predict(T) - setup.points_nominal).ravel()[i] / 1e-6
        contradicted.append({"row": rows[i], "column": PARAMETERS[j], "printed": float(PAPER_EQ66_A[i, j]),
                             "derived": float(setup.A[i, j]),
                             "why": f"a finite difference of the exact model (eqs 47-49) gives {fd:+.4f}"})
    out["A"] = {"entries": int(setup.A.size), "confirmed": int(setup.A.size - len(contradicted)),
                "contradicted": contradicted}
    v = setup.points_nominal.ravel()
    bad_v = [{"row": rows[i], "printed": float(PAPER_EQ66_V[i]), "derived": float(v[i]),
              "why": f"the point lies on its light plane ({'XYZ'[i % 3]} = {v[i]:g})"}
             for i in np.flatnonzero(np.abs(v - PAPER_EQ66_V) > 1e-9)]
    out["v"] = {"entries": int(v.size), "confirmed": int(v.size - len(bad_v)), "contradicted": bad_v}
    derived = np.round(setup.A_pinv, decimals)
    bad = []
    for i, j in zip(*np.nonzero(np.abs(derived - PAPER_EQ67_A_PINV) > 0.5 * 10.0 ** -decimals)):
        trial = setup.A_pinv.copy()
        trial[i, j] = PAPER_EQ67_A_PINV[i, j]
        dev = trial @ setup.A - np.eye(6)
        k = int(np.argmax(np.abs(dev[i])))
        bad.append({"row": PARAMETERS[i], "column": rows[j], "printed": float(PAPER_EQ67_A_PINV[i, j]),
                    "derived": float(derived[i, j]),
                    "why": f"with the printed value (A+ A)[{PARAMETERS[i]}, {PARAMETERS[k]}] = "
                           f"{trial[i] @ setup.A[:, k]:.4f} instead of {float(i == k):.0f}"})
    out["A_pinv"] = {"entries": int(derived.size), "confirmed": int(derived.size - len(bad)), "contradicted": bad}
    from_printed = np.round(np.linalg.pinv(PAPER_EQ66_A), decimals)
    out["pinv_of_printed_A"] = {"entries": int(derived.size),
                                "reproduced": int(np.sum(np.abs(from_printed - PAPER_EQ67_A_PINV)
                                                         <= 0.5 * 10.0 ** -decimals)),
                                "rank": int(np.linalg.matrix_rank(PAPER_EQ66_A))}
    return out
