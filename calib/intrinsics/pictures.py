"""Pictures of an intrinsics calibration, drawn with :mod:`calib.pictures.kit`: residuals, coverage,
projection σ; and the reprojection records of a calibration's views.

Every picture is a BGR uint8 image. Those of the image (all but the histogram) are laid out as
:class:`calib.pictures.kit.Layout` says (the image area's longer side
:data:`~calib.pictures.kit.PICTURE_SIDE_PX` px, under a title band and over a legend band). Values in the
legends, colour bars and labels are in px of the camera's image.
"""

from __future__ import annotations

import html
import math
import os
import re

import cv2
import numpy as np

from ..checks import check_array, check_image_size
from ..errors import CalibrationError, InputError
from ..io.safe import write_atomic
from ..pictures import Reprojection, kit
from ..transforms import apply_transform, invert_transform

__all__ = ["CORNER_FRACTION", "CORNERS", "arrow_gain", "binned_residual_magnitude", "coverage_picture",
           "coverage_warning", "empty_corners", "index_page", "picture_names", "projection_diff_picture",
           "projection_sigma_picture", "residual_histogram", "residual_histogram_picture", "residual_magnitude_picture",
           "residual_vectors_picture", "view_reprojections", "write_pictures"]

#: A corner of the image is this fraction of its width by this fraction of its height.
CORNER_FRACTION = 0.2
#: The corners, in the order of :func:`calib.intrinsics.projection.projection_sigma_summary`.
CORNERS = ("top-left", "top-right", "bottom-right", "bottom-left")


# -- residuals ---------------------------------------------------------------------------------

def arrow_gain(image_size, residual_px) -> float:
    """The arrows' magnification of :func:`residual_vectors_picture`: 1, 2 or 5 × 10^k making the
    95th percentile of |residual| about 5% of the image's longer side (1 without residuals).

    Parameters
    ----------
    image_size : (int, int)
    residual_px : ndarray (N, 2)
        The residuals (of every view, for one scale across the views' pictures), px.
    """
    w, h = check_image_size(image_size)
    r = check_array(residual_px, "residual_px", (None, 2))
    p95 = float(np.percentile(np.hypot(r[:, 0], r[:, 1]), 95)) if len(r) else 0.0
    return kit.nice_floor(0.05 * max(w, h) / p95 if p95 > 0 else 1.0)


def residual_vectors_picture(image_size, uv_px, residual_px, *, gain: float | None = None, background=None,
                             title: str = "Residuals (projected - observed)", scale_note: str = "") -> np.ndarray:
    """The residual of each point as an arrow from the observed point, magnified ``gain`` times.

    Parameters
    ----------
    image_size : (int, int)
        (width, height) of the camera's image, px.
    uv_px : ndarray, shape (N, 2)
        The observed points, px.
    residual_px : ndarray, shape (N, 2)
        Projected minus observed, px.
    gain : float, optional
        Arrow length over residual; by default :func:`arrow_gain` of these residuals.
    background : ndarray, optional
        The view's image (gray or BGR, the camera's size), drawn faded under the arrows.
    title : str
    scale_note : str
        Written after the arrow scale (e.g. "the same in every view's picture").

    Returns
    -------
    ndarray, uint8 (H, W, 3), BGR; the size is that of the module docstring.
    """
    uv, r = kit.check_points(uv_px, residual_px)
    lay = kit.Layout(image_size, title)
    mag = np.hypot(r[:, 0], r[:, 1])
    if gain is None:
        gain = arrow_gain(image_size, r)
    if not (isinstance(gain, (int, float, np.integer, np.floating)) and math.isfinite(gain) and gain > 0):
        raise InputError(f"`gain` must be a number > 0, got {gain!r}")
    area = lay.area
    if background is not None:
        bg = np.asarray(background)
        if bg.ndim not in (2, 3) or bg.shape[:2] != (lay.h, lay.w) or bg.dtype != np.uint8:
            raise InputError(f"Expected `background` to be a uint8 image of {lay.w} x {lay.h} px, got "
                             f"{bg.dtype} {bg.shape}")
        bg = cv2.cvtColor(bg, cv2.COLOR_GRAY2BGR) if bg.ndim == 2 else bg[:, :, :3]
        bg = cv2.resize(bg, (lay.aw, lay.ah), interpolation=cv2.INTER_AREA)
        area[:] = (0.45 * bg + 0.55 * 255).astype(np.uint8)
    else:
        area[:] = 248
    lay.frame()
    a = lay.to_canvas(uv)
    b = a + gain * lay.z * r
    for (x0, y0), (x1, y1) in zip(a, b):
        cv2.circle(lay.canvas, (round(x0), round(y0)), 2, (160, 80, 0), -1, cv2.LINE_AA)
        if math.hypot(x1 - x0, y1 - y0) >= 2:
            cv2.arrowedLine(lay.canvas, (round(x0), round(y0)), (round(x1), round(y1)), (30, 30, 220), 1,
                            cv2.LINE_AA, tipLength=0.25)
    n = len(r)
    rms = float(np.sqrt(np.mean(mag**2))) if n else 0.0
    lay.line(0, f"{n} points   RMS |r| {kit.fmt(rms)} px   max |r| {kit.fmt(float(mag.max()) if n else 0.0)} px")
    # the scale arrow: a nice residual drawn about 80 px long
    ref = kit.nice_floor(100.0 / (gain * lay.z))
    y = lay.legend_y + 26 + 26 * 1 - 5
    length = ref * gain * lay.z
    cv2.arrowedLine(lay.canvas, (14, y), (14 + round(length), y), (30, 30, 220), 2, cv2.LINE_AA,
                    tipLength=min(0.3, 12 / max(length, 1)))
    kit.text(lay.canvas, f"= {ref:g} px residual   (arrows x{gain:g}{', ' + scale_note if scale_note else ''})",
             (24 + round(length), y + 5), 0.5 if scale_note else 0.55)
    lay.line(2, "dots: observed points; arrows: from the observed to the projected point")
    return lay.canvas


def binned_residual_magnitude(image_size, uv_px, residual_px, cells: int = 16):
    """RMS of |residual| in the cells of a grid over the image.

    Parameters
    ----------
    image_size : (int, int)
        (width, height), px.
    uv_px, residual_px : ndarray, shape (N, 2)
        Observed points and their residuals, px; points outside the image are left out.
    cells : int
        Cells along the longer side (square cells).

    Returns
    -------
    u_edges : ndarray (nx + 1,), px
    v_edges : ndarray (ny + 1,), px
    rms : ndarray (ny, nx)
        sqrt(mean |r|²) of the points in each cell, px; NaN where a cell has none.
    counts : ndarray (ny, nx), int
    """
    w, h = check_image_size(image_size)
    uv, r = kit.check_points(uv_px, residual_px)
    side = max(w, h) / cells
    nx, ny = max(1, round(w / side)), max(1, round(h / side))
    u_edges, v_edges = np.linspace(0.0, w, nx + 1), np.linspace(0.0, h, ny + 1)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    i = np.minimum((uv[inside, 0] * nx / w).astype(int), nx - 1)
    j = np.minimum((uv[inside, 1] * ny / h).astype(int), ny - 1)
    counts = np.zeros((ny, nx), int)
    sq = np.zeros((ny, nx))
    np.add.at(counts, (j, i), 1)
    np.add.at(sq, (j, i), np.sum(r[inside] ** 2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(counts > 0, np.sqrt(sq / np.maximum(counts, 1)), np.nan)
    return u_edges, v_edges, rms, counts


def residual_magnitude_picture(image_size, uv_px, residual_px, *,
                               title: str = "Residual magnitude, all views (RMS |r| per cell)") -> np.ndarray:
    """Map of the RMS |residual| per cell of :func:`binned_residual_magnitude`, its value written in
    each cell, with a colour bar (px); cells without points are grey.

    Parameters
    ----------
    image_size : (int, int)
        (width, height), px.
    uv_px, residual_px : ndarray, shape (N, 2)
        Observed points of all views and their residuals, px.

    Returns
    -------
    ndarray, uint8 (H, W, 3), BGR.
    """
    u_edges, v_edges, rms, counts = binned_residual_magnitude(image_size, uv_px, residual_px)
    lay = kit.Layout(image_size, title, colour_bar=True)
    top = kit.nice_max(float(np.nanmax(rms)) if np.isfinite(rms).any() else 1.0)[0]
    cu = [lay.edge(u, 0)[0] for u in u_edges]
    cv = [lay.edge(0, v)[1] for v in v_edges]
    cell_px = min(np.diff(cu).min(), np.diff(cv).min())
    scale = min(0.5, cell_px / 110)
    for j in range(len(cv) - 1):
        for i in range(len(cu) - 1):
            p0, p1 = (cu[i], cv[j]), (cu[i + 1] - 1, cv[j + 1] - 1)
            if counts[j, i] == 0:
                cv2.rectangle(lay.canvas, p0, p1, kit.EMPTY, -1)
                continue
            colour = tuple(int(c) for c in kit.colours([rms[j, i]], 0.0, top, False)[0])
            cv2.rectangle(lay.canvas, p0, p1, colour, -1)
            ink = (0, 0, 0) if sum(colour) > 380 else (255, 255, 255)
            kit.text(lay.canvas, kit.fmt(float(rms[j, i])), ((p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2 + 5), scale, ink,
                  anchor="center")
    lay.frame()
    n = int(counts.sum())
    r = kit.check_points(uv_px, residual_px)[1]
    lay.line(0, f"{n} points in {int((counts > 0).sum())} of {counts.size} cells")
    lay.line(1, f"overall RMS |r| {kit.fmt(float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if len(r) else 0.0)} px")
    cv2.rectangle(lay.canvas, (12, lay.legend_y + 66), (30, lay.legend_y + 80), kit.EMPTY, -1)
    kit.text(lay.canvas, "no points", (38, lay.legend_y + 79))
    kit.colour_bar(lay, 0.0, top, False, "RMS |r| (px)")
    return lay.canvas


def residual_histogram(residual_px, bins: int | None = None) -> dict:
    """Histogram of the residual components (u and v pooled) and the fitted Gaussian.

    The Gaussian is fitted by its moments: mean and sample standard deviation (ddof 1) of the
    2N components. The histogram spans ±max(4.5 σ, ...) about 0, rounded to a nice number.

    Returns
    -------
    dict
        ``mean``, ``sigma`` (px), ``n`` (2N), ``edges`` (B + 1,) px, ``counts`` (B,), ``outside``
        (components beyond the edges), ``expected`` (B,): the fitted Gaussian's count per bin.
    """
    r = check_array(residual_px, "residual_px", (None, 2))
    c = r.ravel()
    if len(c) < 4:
        raise InputError(f"Expected `residual_px` to have at least 2 points for a histogram, got {len(r)}")
    mean, sigma = float(c.mean()), float(c.std(ddof=1))
    half = kit.nice_max(4.5 * sigma + abs(mean))[0] if sigma > 0 else 1.0
    bins = int(np.clip(round(math.sqrt(len(c))), 15, 60)) if bins is None else int(bins)
    edges = np.linspace(-half, half, bins + 1)
    counts = np.histogram(c, edges)[0]
    cdf = np.array([0.5 * (1 + math.erf((e - mean) / (sigma * math.sqrt(2)))) for e in edges]) if sigma > 0 \
        else (edges >= mean).astype(float)
    return {"mean": mean, "sigma": sigma, "n": len(c), "edges": edges, "counts": counts,
            "outside": int(len(c) - counts.sum()), "expected": len(c) * np.diff(cdf)}


def residual_histogram_picture(residual_px, *, title: str = "Residual histogram, all views") -> np.ndarray:
    """Histogram of :func:`residual_histogram` (bars) with its fitted Gaussian (red curve).

    Returns
    -------
    ndarray, uint8 (600, 900, 3), BGR.
    """
    hist = residual_histogram(residual_px)
    W, H = 900, 600
    img = np.full((H, W, 3), 255, np.uint8)
    kit.title(img, title)
    x0, x1, y0, y1 = 80, W - 30, 70, H - 90  # plot box
    edges, counts, mean, sigma = hist["edges"], hist["counts"], hist["mean"], hist["sigma"]
    top, ystep = kit.nice_max(max(counts.max(), hist["expected"].max()) * 1.08)

    def X(v):
        return x0 + (v - edges[0]) / (edges[-1] - edges[0]) * (x1 - x0)

    def Y(c):
        return y1 - c / top * (y1 - y0)

    for k, c in enumerate(counts):
        cv2.rectangle(img, (round(X(edges[k])), round(Y(c))), (round(X(edges[k + 1])), y1), (235, 200, 160), -1)
        cv2.rectangle(img, (round(X(edges[k])), round(Y(c))), (round(X(edges[k + 1])), y1), (150, 110, 70), 1)
    t = np.linspace(edges[0], edges[-1], 400)
    if sigma > 0:
        density = np.exp(-0.5 * ((t - mean) / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
        pdf = hist["n"] * (edges[1] - edges[0]) * density
        pts = np.column_stack([X(t), Y(pdf)]).round().astype(np.int32)
        cv2.polylines(img, [pts], False, (30, 30, 220), 2, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1, y1), kit.INK, 1)
    xstep = kit.nice_step(edges[-1] - edges[0], 8)
    for k in range(int(math.ceil(edges[0] / xstep - 1e-9)), int(math.floor(edges[-1] / xstep + 1e-9)) + 1):
        x = round(X(k * xstep))
        cv2.line(img, (x, y1), (x, y1 + 6), kit.INK, 1)
        kit.text(img, f"{k * xstep:g}", (x, y1 + 24), 0.5, anchor="center")
    for k in range(int(round(top / ystep)) + 1):
        y = round(Y(k * ystep))
        cv2.line(img, (x0 - 6, y), (x0, y), kit.INK, 1)
        kit.text(img, f"{k * ystep:g}", (x0 - 10, y + 5), 0.5, anchor="right")
    kit.text(img, "residual component u or v (px)", ((x0 + x1) / 2, H - 45), 0.55, anchor="center")
    kit.text(img, "count", (x0 - 10, y0 - 14), 0.5, anchor="right")
    lines = [f"fitted Gaussian: mean {kit.fmt(mean)} px, sigma {kit.fmt(sigma)} px",
             f"{hist['n']} components (u and v of {hist['n'] // 2} points)"]
    if hist["outside"]:
        lines.append(f"{hist['outside']} beyond +-{kit.fmt(edges[-1])} px, not shown")
    for k, s in enumerate(lines):
        kit.text(img, s, (x1 - 12, y0 + 26 + 24 * k), 0.52, anchor="right", halo=(255, 255, 255))
    cv2.line(img, (x0 + 14, y0 + 20), (x0 + 44, y0 + 20), (30, 30, 220), 2, cv2.LINE_AA)
    kit.text(img, "Gaussian", (x0 + 50, y0 + 25), 0.5)
    cv2.rectangle(img, (x0 + 14, y0 + 36), (x0 + 44, y0 + 48), (235, 200, 160), -1)
    kit.text(img, "histogram", (x0 + 50, y0 + 48), 0.5)
    kit.text(img, f"{len(edges) - 1} bins of {kit.fmt(edges[1] - edges[0])} px", (x0, H - 12), 0.45)
    return img


# -- coverage ----------------------------------------------------------------------------------

def empty_corners(image_size, uv_px) -> list[str]:
    """The names (:data:`CORNERS` order) of the image corners holding none of the points.

    A corner is the :data:`CORNER_FRACTION` of the width by that of the height at a corner of
    the image; points outside the image count for none.
    """
    w, h = check_image_size(image_size)
    uv = kit.check_points(uv_px)
    u, v = uv[:, 0], uv[:, 1]
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    left, right = u < CORNER_FRACTION * w, u >= (1 - CORNER_FRACTION) * w
    upper, lower = v < CORNER_FRACTION * h, v >= (1 - CORNER_FRACTION) * h
    full = [(upper & left), (upper & right), (lower & right), (lower & left)]
    return [name for name, m in zip(CORNERS, full) if not np.any(m & inside)]


def coverage_warning(image_size, uv_px) -> str | None:
    """A warning naming the image corners without calibration points, or None when all have some."""
    empty = empty_corners(image_size, uv_px)
    if not empty:
        return None
    which = empty[0] if len(empty) == 1 else ", ".join(empty[:-1]) + " and " + empty[-1]
    pct = round(100 * CORNER_FRACTION)
    return (f"no calibration points in the {which} corner{'s' if len(empty) > 1 else ''} of the image (the outer "
            f"{pct}% of its width and height): the lens distortion there is extrapolated; add views with the "
            "target there")


def coverage_picture(image_size, uv_px, *, title: str = "Coverage of the image, all views") -> np.ndarray:
    """The observed points of all views, the four corners (:data:`CORNER_FRACTION`) outlined in
    green when they hold points and filled in red when they do not.

    Returns
    -------
    ndarray, uint8 (H, W, 3), BGR.
    """
    uv = kit.check_points(uv_px)
    lay = kit.Layout(image_size, title)
    area = lay.area
    area[:] = 248
    empty = set(empty_corners(image_size, uv))
    cw, ch = CORNER_FRACTION * lay.w, CORNER_FRACTION * lay.h
    boxes = {"top-left": (0, 0), "top-right": (lay.w - cw, 0), "bottom-right": (lay.w - cw, lay.h - ch),
             "bottom-left": (0, lay.h - ch)}
    for name, (u0, v0) in boxes.items():
        p0 = lay.edge(u0, v0)
        p1 = tuple(c - 1 for c in lay.edge(u0 + cw, v0 + ch))
        if name in empty:
            cv2.rectangle(lay.canvas, p0, p1, (190, 190, 255), -1)
            cv2.rectangle(lay.canvas, p0, p1, (0, 0, 200), 2)
            kit.text(lay.canvas, "no points", ((p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2 + 6), 0.6, (0, 0, 170),
                  anchor="center", thickness=2)
        else:
            cv2.rectangle(lay.canvas, p0, p1, (40, 160, 40), 2)
    for x, y in lay.to_canvas(uv):
        if lay.x0 <= x < lay.x0 + lay.aw and lay.y0 <= y < lay.y0 + lay.ah:
            cv2.circle(lay.canvas, (round(x), round(y)), 2, (150, 70, 0), -1, cv2.LINE_AA)
    lay.frame()
    counts = binned_residual_magnitude(image_size, uv, np.zeros_like(uv), cells=16)[3]
    lay.line(0, f"{len(uv)} points; {int((counts > 0).sum())} of {counts.size} cells of a "
                f"{counts.shape[1]} x {counts.shape[0]} grid hold points")
    pct = round(100 * CORNER_FRACTION)
    lay.line(1, f"corners ({pct}% of width and height): green = points, red = none")
    lay.line(2, "empty corners: " + (", ".join(c for c in CORNERS if c in empty) if empty else "none"),
             0.55)
    return lay.canvas


# -- projection uncertainty --------------------------------------------------------------------

def projection_sigma_picture(image_size, us, vs, sigma, *, distance_mm: float, title: str | None = None):
    """Colour map of the projection σ of :func:`calib.intrinsics.projection.projection_sigma_map`,
    with contour lines at the colour bar's ticks, σ written at the centre and corners, and the
    colour bar (px). The scale is logarithmic when the σ span a factor over 20, linear otherwise.

    Parameters
    ----------
    image_size : (int, int)
        (width, height), px.
    us : ndarray (nx,), vs : ndarray (ny,)
        The grid, px, increasing.
    sigma : ndarray (ny, nx)
        σ at the grid, px.
    distance_mm : float
        The distance the σ are for, mm (for the title).

    Returns
    -------
    ndarray, uint8 (H, W, 3), BGR.
    """
    us, vs, sigma = _check_map(us, vs, sigma, "sigma")
    lay = kit.Layout(image_size, title or f"Projection uncertainty at {kit.fmt(float(distance_mm))} mm "
                                       "(sigma, worst direction)", colour_bar=True)
    log, vmin, vmax = _draw_map(lay, us, vs, sigma)
    values = _write_probes(lay, us, vs, [sigma])
    lay.line(0, f"distance {kit.fmt(float(distance_mm))} mm   centre {kit.fmt(values['centre'][0])} px   "
                f"max {kit.fmt(float(np.nanmax(sigma)))} px")
    lay.line(1, "worst corner " + kit.fmt(max(values[k][0] for k in ("tl", "tr", "br", "bl"))) + " px"
             + ("   (log scale)" if log else ""))
    lay.line(2, "white lines: contours at the colour bar's ticks", 0.5)
    kit.colour_bar(lay, vmin, vmax, log, "sigma (px)")
    return lay.canvas


def projection_diff_picture(image_size, us, vs, diff_px, predicted_px=None, *, title: str | None = None,
                            lines=()) -> np.ndarray:
    """Colour map of a projection difference |diff| (:mod:`calib.intrinsics.compare`), px, with
    contours at the colour bar's ticks and the values at the centre and corners; with
    ``predicted_px`` (its predicted rms, :mod:`calib.intrinsics.crossval`) a red line where the
    difference is twice its prediction, and "observed / predicted" at the centre and corners.

    Parameters
    ----------
    image_size : (int, int)
        (width, height), px.
    us : ndarray (nx,), vs : ndarray (ny,)
        The grid, px, increasing.
    diff_px : ndarray (ny, nx)
        |diff| at the grid, px (NaN: no ray there, drawn grey).
    predicted_px : ndarray (ny, nx), optional
        The predicted rms of the difference, px.
    title : str, optional
    lines : sequence of str
        Up to two legend lines (default: the rms and largest difference).

    Returns
    -------
    ndarray, uint8 (H, W, 3), BGR.
    """
    us, vs, diff = _check_map(us, vs, diff_px, "diff_px")
    maps = [diff]
    if predicted_px is not None:
        maps.append(_check_map(us, vs, predicted_px, "predicted_px")[2])
    lay = kit.Layout(image_size, title or "Projection difference |diff| (px)", colour_bar=True)
    # the colours span three decades at most: the difference vanishes at the rotation's fixed point
    log, vmin, vmax = _draw_map(lay, us, vs, np.maximum(diff, 1e-3 * np.nanmax(diff)))
    if predicted_px is not None:
        ratio = np.where(maps[1] > 0, diff / np.where(maps[1] > 0, maps[1], 1.0), np.nan)
        _contour(lay, _resample(lay, us, vs, ratio), 2.0, (40, 40, 230), 2)
    _write_probes(lay, us, vs, maps)
    ok = np.isfinite(diff)
    rms = float(np.sqrt(np.mean(diff[ok] ** 2))) if ok.any() else float("nan")
    lines = list(lines) or [f"rms {kit.fmt(rms)} px   max {kit.fmt(float(np.nanmax(diff)))} px over the grid"]
    for k, s in enumerate(lines[:2]):
        lay.line(k, s)
    lay.line(2, "red line: |diff| = 2 x predicted; numbers: observed / predicted px" if predicted_px is not None
             else "white lines: contours at the colour bar's ticks", 0.5)
    kit.colour_bar(lay, vmin, vmax, log, "|diff| (px)")
    return lay.canvas


def _check_map(us, vs, values, name):
    us = check_array(us, "us", (None,))
    vs = check_array(vs, "vs", (None,))
    values = np.asarray(values, dtype=float)
    if values.shape != (len(vs), len(us)):
        raise InputError(f"Expected `{name}` to have shape {(len(vs), len(us))}, got {values.shape}")
    if len(us) < 2 or len(vs) < 2 or np.any(np.diff(us) <= 0) or np.any(np.diff(vs) <= 0) \
            or np.nanmin(values, initial=0.0) < 0 or not np.isfinite(values).any():
        raise InputError(f"Expected increasing `us`, `vs` of at least 2 values and `{name}` >= 0")
    return us, vs, values


def _resample(lay, us, vs, values):
    """The grid's values at each pixel of the image area (bilinear; NaN where a neighbour is)."""
    xs = (np.arange(lay.aw) + 0.5) / lay.z - 0.5
    ys = (np.arange(lay.ah) + 0.5) / lay.z - 0.5
    mx = np.interp(xs, us, np.arange(len(us))).astype(np.float32)
    my = np.interp(ys, vs, np.arange(len(vs))).astype(np.float32)
    return cv2.remap(values.astype(np.float32), np.broadcast_to(mx, (lay.ah, lay.aw)).copy(),
                     np.broadcast_to(my[:, None], (lay.ah, lay.aw)).copy(), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(float)


def _contour(lay, img, level, colour, thickness=1, label=None, placed=None):
    mask = np.nan_to_num(img > level).astype(np.uint8)
    if not mask.any() or mask.all():
        return
    contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(lay.area, contours, -1, colour, thickness, cv2.LINE_AA)
    if label is not None:  # at the contour's point farthest from the image's border
        c = np.vstack(contours).reshape(-1, 2)
        inner = np.minimum(np.minimum(c[:, 0], lay.aw - 1 - c[:, 0]), np.minimum(c[:, 1], lay.ah - 1 - c[:, 1]))
        x, y = c[int(np.argmax(inner))]
        at = (min(max(x, 20), lay.aw - 20), min(max(y + 5, 16), lay.ah - 6))
        if placed is not None:  # not over another contour's label
            if any(abs(at[0] - u) < 60 and abs(at[1] - v) < 20 for u, v in placed):
                return
            placed.append(at)
        kit.text(lay.area, label, at, 0.5, (255, 255, 255), anchor="center", halo=(0, 0, 0))


def _draw_map(lay, us, vs, values):
    """Colour the image area by ``values`` (grey where NaN), contours at the ticks; (log, vmin, vmax)."""
    img = _resample(lay, us, vs, values)
    vmax_v, vmin_v = float(np.nanmax(values)), float(np.nanmin(values))
    log = vmin_v > 0 and vmax_v / vmin_v > 20
    if log:
        vmin, vmax = 10.0 ** math.floor(math.log10(vmin_v)), 10.0 ** math.ceil(math.log10(vmax_v))
    else:
        vmin, vmax = 0.0, kit.nice_max(vmax_v)[0]
    lay.area[:] = kit.colours(img, vmin, vmax, log)
    lay.area[np.isnan(img)] = kit.EMPTY
    placed = []
    for level in kit.ticks(vmin, vmax, log)[1:]:
        _contour(lay, img, level, (255, 255, 255), 1, f"{level:g}", placed)
    lay.frame()
    return log, vmin, vmax


def _write_probes(lay, us, vs, maps) -> dict:
    """The maps' values at the centre and corners (bilinear), written there ("a / b" for two maps)."""
    pts = {"centre": ((lay.w - 1) / 2, (lay.h - 1) / 2), "tl": (0, 0), "tr": (lay.w - 1, 0),
           "br": (lay.w - 1, lay.h - 1), "bl": (0, lay.h - 1)}
    values = {}
    for name, (u, v) in pts.items():
        gx = np.float32([[np.interp(u, us, np.arange(len(us)))]])
        gy = np.float32([[np.interp(v, vs, np.arange(len(vs)))]])
        values[name] = [float(cv2.remap(m.astype(np.float32), gx, gy, cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REPLICATE)[0, 0]) for m in maps]
        x, y = lay.to_canvas([[u, v]])[0]
        label = " / ".join(kit.fmt(x) for x in values[name])
        half = cv2.getTextSize(label, kit.FONT, 0.6, 2)[0][0] / 2 + 6
        x = min(max(x, lay.x0 + half), lay.x0 + lay.aw - half)
        y = min(max(y + 6, lay.y0 + 22), lay.y0 + lay.ah - 10)
        kit.text(lay.canvas, label, (x, y), 0.6, (255, 255, 255), anchor="center", thickness=2, halo=(0, 0, 0))
    return values


# -- files -------------------------------------------------------------------------------------

def picture_names(view_names, projection: bool = False, diff: bool = False) -> list[str]:
    """The file names :func:`write_pictures` writes, in its order.

    ``residuals_<name>.png`` per view (characters other than letters, digits, ``.``, ``_`` and
    ``-`` replaced by ``_``), then ``residual_magnitude.png``, ``residual_histogram.png``,
    ``coverage.png``, with ``projection`` ``projection_sigma.png``, with ``diff``
    ``cross_validation.png``, and ``index.html`` (:func:`index_page`).

    Raises
    ------
    InputError
        An empty view name, or two views giving the same file name.
    """
    names, seen = [], {}
    for name in view_names:
        safe = re.sub(r"[^A-Za-z0-9._-]", "_", str(name))
        if not name or safe in ("", ".", ".."):
            raise InputError(f"a view name {name!r} cannot name a picture file")
        if safe in seen:
            raise InputError(f"views {seen[safe]!r} and {name!r} would both write residuals_{safe}.png")
        seen[safe] = name
        names.append(f"residuals_{safe}.png")
    names += ["residual_magnitude.png", "residual_histogram.png", "coverage.png"]
    return names + (["projection_sigma.png"] if projection else []) + (["cross_validation.png"] if diff else []) \
        + ["index.html"]


def index_page(views, files: list, gain: float) -> str:
    """``index.html``: the views' pictures ranked by rms (largest first) with their rms, largest
    residual and points, each linked and shown small, then the other pictures.

    Parameters
    ----------
    views : list of Reprojection
    files : list of str
        :func:`picture_names` of the views (and the rest after them).
    gain : float
        The arrows' magnification, the same in every view's picture.
    """
    rows = []
    order = sorted(range(len(views)), key=lambda k: -float(views[k].rms_px))
    for rank, k in enumerate(order, 1):
        v = views[k]
        e = np.hypot(*np.asarray(v.residual_px, dtype=float).T)
        f = html.escape(files[k])
        rows.append(f"<tr><td>{rank}</td><td>{html.escape(str(v.name))}</td><td>{float(v.rms_px):.4f}</td>"
                    f"<td>{e.max() if len(e) else 0.0:.4f}</td><td>{len(e)}</td>"
                    f'<td><a href="{f}"><img src="{f}" width="240"></a></td></tr>')
    rest = "".join(f'<p><a href="{html.escape(f)}">{html.escape(f)}</a><br><img src="{html.escape(f)}" width="600"></p>'
                   for f in files[len(views):] if f != "index.html")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>calib intrinsics pictures</title></head>"
            "<body><h1>Views ranked by rms residual</h1>"
            f"<p>{len(views)} views; residual arrows magnified {gain:g} times in every view's picture.</p>"
            "<table border=\"1\" cellpadding=\"4\"><tr><th>rank</th><th>view</th><th>rms px</th><th>max px</th>"
            "<th>points</th><th>residuals</th></tr>" + "".join(rows) + "</table><h1>All views</h1>" + rest
            + "</body></html>\n")


def write_pictures(folder, *, image_size, views, projection=None, diff=None) -> list[str]:
    """Write the pictures of a calibration into ``folder`` (made if missing).

    Parameters
    ----------
    folder : str or PathLike
    image_size : (int, int)
        (width, height), px.
    views : list of Reprojection
        One per view (:class:`calib.pictures.Reprojection`: ``name``, ``uv_px``, ``residual_px``, px),
        e.g. :func:`view_reprojections` with ``stems``. Their arrows share one scale
        (:func:`arrow_gain` of all the residuals), and each title gives the view's rank by rms
        (1: the largest), as ``index.html`` lists them.
    projection : tuple, optional
        ``(us, vs, sigma, distance_mm)`` of :func:`calib.intrinsics.projection.projection_sigma_map`.
    diff : dict, optional
        The keywords of :func:`projection_diff_picture` but ``image_size`` (the cross-validation's
        difference: ``us``, ``vs``, ``diff_px``, ``predicted_px``, ``title``, ``lines``).

    Returns
    -------
    list of str
        The paths written, in :func:`picture_names` order. Every picture is drawn before the first
        is written; each file is written atomically (the caller has planned the paths: it
        overwrites what is there).
    """
    if not views:
        raise InputError("Expected `views` to hold at least one view")
    files = picture_names([v.name for v in views], projection is not None, diff is not None)
    uv = np.vstack([kit.check_points(v.uv_px, v.residual_px)[0] for v in views])
    r = np.vstack([check_array(v.residual_px, "residual_px", (None, 2)) for v in views])
    gain = arrow_gain(image_size, r)
    order = sorted(range(len(views)), key=lambda k: -float(views[k].rms_px))
    rank = {k: i + 1 for i, k in enumerate(order)}
    images = [residual_vectors_picture(image_size, v.uv_px, v.residual_px, gain=gain,
                                       scale_note="the same in every view's picture",
                                       title=f"Residuals (projected - observed), view {v.name}, rms rank {rank[k]} "
                                             f"of {len(views)}") for k, v in enumerate(views)]
    images += [residual_magnitude_picture(image_size, uv, r), residual_histogram_picture(r),
               coverage_picture(image_size, uv)]
    if projection is not None:
        us, vs, sigma, distance_mm = projection
        images.append(projection_sigma_picture(image_size, us, vs, sigma, distance_mm=distance_mm))
    if diff is not None:
        images.append(projection_diff_picture(image_size, **diff))
    encoded = []
    for name, img in zip(files, images):
        ok, data = cv2.imencode(".png", img)
        if not ok:
            raise CalibrationError(f"could not encode the picture {name}")
        encoded.append(data.tobytes())
    encoded.append(index_page(views, files, gain).encode())
    os.makedirs(folder, exist_ok=True)
    paths = []
    for name, data in zip(files, encoded):
        path = os.path.join(os.fspath(folder), name)
        write_atomic(path, data)
        paths.append(path)
    return paths


def view_reprojections(result, names=None, *, mask=None, detections=None) -> list:
    """The reprojection records of a calibration's views.

    Parameters
    ----------
    result : IntrinsicsResult
    names : dict or None
        View name -> the record's name (a picture's file stem); default the view's name.
    mask : Mask, optional
        With ``detections``: one record per **image**, for the overlays: every point detected in
        it (also those a robust fit rejected) reprojected with the solved camera and the view's
        pose, with the mask's axes (3 spacings long).
    detections : dict, optional
        Image path -> its :class:`~calib.targets.Detection`.

    Returns
    -------
    list of Reprojection
        Without ``mask``: one per view, of the points the fit used (``uv_px``, ``residuals_px``).
    """
    if mask is None:
        names = names or {}
        return [Reprojection(names.get(v.name, v.name), v.uv_px, v.residuals_px, v.rms_px) for v in result.views]
    out = []
    for fit in result.views:
        dets = [detections[p] for p in fit.images]
        p = np.vstack([mask.world_points(d.p_mask, mask.shot_offset(path)) for path, d in zip(fit.images, dets)])
        uv = np.vstack([d.uv_px for d in dets])
        residuals = result.camera.project(apply_transform(fit.camera_from_view, p)) - uv
        world_from_camera = invert_transform(fit.camera_from_view)
        start = 0
        for path, d in zip(fit.images, dets):
            piece = slice(start, start + len(d.ids))
            start = piece.stop
            out.append(Reprojection(path, d.uv_px, residuals[piece], fit.rms_px, image=path,
                                    world_from_camera=world_from_camera, camera=result.camera,
                                    axis_mm=3 * mask.spacing_mm))
    return out
