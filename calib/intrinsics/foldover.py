"""Where a fitted radial distortion folds over: the valid radius of the lens model.

A polynomial distortion fitted to the views is only constrained where the views' points are.
Beyond them it may turn back: the distorted radius of a ray stops growing with its angle, so
pixels past that radius are reached by no ray (or by two), and an unprojection or a
projection σ there means nothing.

OpenCV's radial map of the normalised undistorted radius r (``s = r²``)::

    ρ(r) = r N(s) / D(s),   N = 1 + k1 s + k2 s² + k3 s³,   D = 1 + k4 s + k5 s² + k6 s³

is monotonic until ``dρ/dr = (N D + 2 s (N' D − N D')) / D² = 0`` (N', D' by s), a polynomial
in s whose smallest positive root, or D's, ends it: the valid radius is r* there and ρ* = ρ(r*)
in the distorted normalised coordinates ((u − cx)/fx, (v − cy)/fy), a pixel being valid when
its distorted radius is below ρ*. Tangential, thin-prism and tilt terms are left out of the
radial map (they are small next to it where the model holds).

Tsai's κ1 maps the distorted radius r_d (mm) to the undistorted ``r_u = r_d (1 + κ1 r_d²)``,
which turns back at ``r_d* = (−3 κ1)^(−1/2)`` when κ1 < 0 (normalised: over f).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as poly

from ..camera.intrinsics import Camera

__all__ = ["radial_fold", "beyond_fold", "fold_report"]


def _opencv_fold(dist) -> tuple[float, float] | None:
    """(r*, ρ*) of OpenCV's radial map (module docstring), or None when it never folds."""
    d = np.zeros(8)
    d[:min(8, len(dist))] = np.asarray(dist, dtype=float)[:8]
    N = np.array([1.0, d[0], d[1], d[4]])
    D = np.array([1.0, d[5], d[6], d[7]])
    s_poly = np.array([0.0, 2.0])
    Q = poly.polyadd(poly.polymul(N, D),
                     poly.polymul(s_poly, poly.polysub(poly.polymul(poly.polyder(N), D),
                                                       poly.polymul(N, poly.polyder(D)))))
    roots = []
    for p in (Q, D):
        p = np.trim_zeros(p, "b")
        if len(p) > 1:
            z = poly.polyroots(p)
            roots += [float(v.real) for v in z if abs(v.imag) <= 1e-9 * max(1.0, abs(v)) and v.real > 0]
    if not roots:
        return None
    s = min(roots)
    r = float(np.sqrt(s))
    return r, float(r * poly.polyval(s, N) / poly.polyval(s, D))


def radial_fold(camera: Camera) -> dict | None:
    """The valid radius of ``camera``'s radial distortion, or None when the map never folds.

    Returns
    -------
    dict or None
        ``normalised``: r*, the undistorted radius (tan of the angle off the axis) where the map
        turns back; ``distorted``: ρ*, the distorted normalised radius there; ``px``: [ρ* fx,
        ρ* fy], the valid radius in pixels from the centre along u and v.
    """
    if camera.dist_coeffs is not None:
        K = np.reshape(camera.distortion_matrix, (3, 3))
        found = _opencv_fold(camera.dist_coeffs)
        if found is None:
            return None
        r, rho = found
        return {"normalised": r, "distorted": rho, "px": [rho * K[0, 0], rho * K[1, 1]]}
    if camera.kappa1 >= 0 or camera.focal_mm is None:
        return None
    r_d = (-3.0 * camera.kappa1) ** -0.5  # mm
    f = camera.focal_mm
    return {"normalised": r_d * (1 + camera.kappa1 * r_d**2) / f, "distorted": r_d / f,
            "px": [r_d * camera.sx / camera.dx_mm, r_d / camera.sensor_dy_mm]}


def beyond_fold(camera: Camera, uv_px: np.ndarray, fold: dict | None = None) -> np.ndarray:
    """True for each pixel (N, 2) whose distorted radius is at or beyond the valid radius."""
    fold = radial_fold(camera) if fold is None else fold
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    if fold is None:
        return np.zeros(len(uv), dtype=bool)
    if camera.dist_coeffs is not None:
        K = np.reshape(camera.distortion_matrix, (3, 3))
        x, y = (uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1]
    else:
        fx, fy = fold["px"][0] / fold["distorted"], fold["px"][1] / fold["distorted"]
        x, y = (uv[:, 0] - camera.cx) / fx, (uv[:, 1] - camera.cy) / fy
    return np.hypot(x, y) >= fold["distorted"]


def fold_report(camera: Camera, image_size) -> tuple[dict, list]:
    """The JSON of the valid radius and the warning when image corners lie beyond it.

    Returns
    -------
    report : dict
        ``folds`` (bool), and when it folds ``normalised``, ``distorted``, ``px`` (:func:`radial_fold`)
        and ``corners_beyond``: how many of the 4 image corners lie beyond it.
    warnings : list of str
    """
    fold = radial_fold(camera)
    if fold is None:
        return {"folds": False}, []
    w, h = image_size
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=float)
    n = int(beyond_fold(camera, corners, fold).sum())
    report = {"folds": True, **fold, "corners_beyond": n}
    if not n:
        return report, []
    return report, [f"the fitted radial distortion folds over at {fold['px'][0]:.0f} px from the centre (normalised "
                    f"radius {fold['normalised']:.3g}): {n} of the 4 image corners lie beyond it, where no ray reaches "
                    f"and the projection sigma is null; estimate fewer distortion terms, or add views that reach the "
                    f"corners"]
