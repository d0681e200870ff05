"""A picture of the work-point σ over a workspace: a plane as one map, a box as its three central
slices (the planes through its centre across x, y and z), coloured by the 3-D σ
(:func:`calib.check.workpoint.sigma_over_points`), with the camera's centre marked where it falls
inside a slice's extent."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np

from ..pictures.kit import INK, colour_bar, colours, text, title
from .workpoint import sigma_over_points

#: Side of one slice's map, px.
SLICE_PX = 360
_AXIS = "xyz"


def _slices(box: np.ndarray) -> list:
    """(fixed axis, value, the two free axes) of each slice of a workspace box (2, 3)."""
    lo, hi = box.min(axis=0), box.max(axis=0)
    flat = [a for a in range(3) if hi[a] - lo[a] <= 0]
    fixed = flat if flat else [2, 1, 0]
    return [(a, (lo[a] + hi[a]) / 2, [b for b in range(3) if b != a]) for a in fixed]


def _grid(box, a, value, free, n) -> tuple:
    lo, hi = box.min(axis=0), box.max(axis=0)
    u = np.linspace(lo[free[0]], hi[free[0]], n)
    v = np.linspace(hi[free[1]], lo[free[1]], n)  # image rows go down: the second axis up
    U, V = np.meshgrid(u, v)
    P = np.zeros((n, n, 3))
    P[..., free[0]], P[..., free[1]], P[..., a] = U, V, value
    return P.reshape(-1, 3)


def sigma_map_png(T, covariance, box, *, frame: str, heading: str) -> bytes:
    """The PNG (bytes) of the σ map of a work point over the workspace ``box`` (2, 3), mm, in the
    left frame of T (module docstring)."""
    slices = _slices(np.asarray(box, dtype=float))
    maps = [sigma_over_points(T, covariance, _grid(box, a, v, f, SLICE_PX)).reshape(SLICE_PX, SLICE_PX)
            for a, v, f in slices]
    vmin = max(min(float(m.min()) for m in maps), 1e-6)
    vmax = max(max(float(m.max()) for m in maps), vmin * 1.001)
    top = vmax
    margin, band, legend = 60, 44, 90
    width = max(len(maps) * (SLICE_PX + margin) + margin, 820)
    canvas = np.full((band + SLICE_PX + 50 + legend, width, 3), 255, np.uint8)
    title(canvas, heading)
    lo, hi = np.min(box, axis=0), np.max(box, axis=0)
    for i, ((a, value, free), m) in enumerate(zip(slices, maps)):
        x0, y0 = margin + i * (SLICE_PX + margin), band
        canvas[y0:y0 + SLICE_PX, x0:x0 + SLICE_PX] = colours(m, vmin, top, False)
        cv2.rectangle(canvas, (x0 - 1, y0 - 1), (x0 + SLICE_PX, y0 + SLICE_PX), INK, 1)
        fa, fb = _AXIS[free[0]], _AXIS[free[1]]
        text(canvas, f"{_AXIS[a]} = {value:.0f} mm: {fa} {lo[free[0]]:.0f}..{hi[free[0]]:.0f} (right), "
             f"{fb} {lo[free[1]]:.0f}..{hi[free[1]]:.0f} (up)", (x0, y0 + SLICE_PX + 20), 0.42)
        text(canvas, f"σ {m.min():.3f}..{m.max():.3f} mm".replace("σ", "sigma"), (x0, y0 + SLICE_PX + 40), 0.42)
        c = T[:3, 3]
        if all(lo[b] <= c[b] <= hi[b] for b in free):
            px = x0 + (c[free[0]] - lo[free[0]]) / max(hi[free[0]] - lo[free[0]], 1e-9) * (SLICE_PX - 1)
            py = y0 + (hi[free[1]] - c[free[1]]) / max(hi[free[1]] - lo[free[1]], 1e-9) * (SLICE_PX - 1)
            cv2.drawMarker(canvas, (int(px), int(py)), (255, 255, 255), cv2.MARKER_CROSS, 14, 2)

    # colour_bar needs only a Layout's canvas, width, legend_y and bar_left
    bar = SimpleNamespace(canvas=canvas, width=width, legend_y=band + SLICE_PX + 50,
                          bar_left=max(width // 2, width - 30 - 420))
    colour_bar(bar, vmin, top, False, f"3-D sigma (mm), {frame} frame")
    _, png = cv2.imencode(".png", canvas)
    return png.tobytes()
