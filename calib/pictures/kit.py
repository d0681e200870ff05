"""The drawing kit of calib's pictures (OpenCV, BGR uint8): text, numbers for labels, the canvas of a
picture of the image (title band, image area, legend band), colour maps and bars, and the marks of an
overlay (detected and reprojected points, residual vectors, a frame's axes, a caption).

A picture of the image draws the image area scaled so that its longer side is
:data:`PICTURE_SIDE_PX` px, under a title band and over a legend band: the canvas is
``TITLE_PX + round(h z) + LEGEND_PX`` high and ``max(round(w z), MIN_WIDTH_PX)`` wide,
``z = PICTURE_SIDE_PX / max(w, h)``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..checks import check_array, check_image_size
from ..errors import InputError
from ..transforms import apply_transform, invert_transform

__all__ = ["FONT", "INK", "EMPTY", "LUT", "PICTURE_SIDE_PX", "TITLE_PX", "LEGEND_PX", "MIN_WIDTH_PX",
           "text", "title", "fmt", "nice_step", "nice_floor", "nice_max", "Layout", "colours", "ticks", "colour_bar",
           "check_points", "overlay_scale", "draw_residuals", "draw_axes", "caption"]

#: Longer side of the image area of a picture, px.
PICTURE_SIDE_PX = 1000
#: Heights of the title band above the image area and of the legend band below it, px.
TITLE_PX, LEGEND_PX = 44, 96
#: Smallest canvas width (room for the legend), px.
MIN_WIDTH_PX = 820

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
EMPTY = (215, 215, 215)
LUT = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_VIRIDIS).reshape(256, 3)


# -- text and numbers ----------------------------------------------------------------------------

def text(img, s, org, scale=0.55, color=INK, thickness=1, anchor="left", halo=None):
    """Draw ``s`` with its baseline at ``org``; anchor "left", "center" or "right". Returns its width."""
    (tw, th), _ = cv2.getTextSize(s, FONT, scale, thickness)
    x = int(round(org[0] - {"left": 0, "center": tw / 2, "right": tw}[anchor]))
    y = int(round(org[1]))
    if halo is not None:
        cv2.putText(img, s, (x, y), FONT, scale, halo, thickness + 2, cv2.LINE_AA)
    cv2.putText(img, s, (x, y), FONT, scale, color, thickness, cv2.LINE_AA)
    return tw


def title(img, s):
    """The title, centred in the top band, shrunk to fit the width."""
    scale, width = 0.75, img.shape[1] - 20
    while scale > 0.35 and cv2.getTextSize(s, FONT, scale, 2)[0][0] > width:
        scale -= 0.05
    text(img, s, (img.shape[1] / 2, TITLE_PX - 14), scale, anchor="center", thickness=2)


def fmt(v: float) -> str:
    """A number for a label: 3 significant digits, no exponent between 1e-3 and 1e5."""
    if v == 0:
        return "0"
    if 1e-3 <= abs(v) < 1e5:
        digits = max(0, 2 - int(math.floor(math.log10(abs(v)))))
        return f"{v:.{digits}f}"
    return f"{v:.2e}"


def nice_step(span: float, n: int = 5) -> float:
    """A step of 1, 2 or 5 × 10^k giving about ``n`` intervals over ``span``."""
    raw = max(span, 1e-300) / n
    e = 10.0 ** math.floor(math.log10(raw))
    return next(m * e for m in (1, 2, 5, 10) if m * e >= raw)


def nice_floor(v: float) -> float:
    """The largest 1, 2 or 5 × 10^k not over ``v`` (> 0)."""
    e = 10.0 ** math.floor(math.log10(v))
    return max(m * e for m in (1, 2, 5) if m * e <= v * (1 + 1e-12))


def nice_max(v: float) -> tuple[float, float]:
    """(top, step): ``v`` rounded up to a multiple of a nice step."""
    v = v if v > 0 and math.isfinite(v) else 1.0
    step = nice_step(v)
    return math.ceil(v / step - 1e-9) * step, step


class Layout:
    """The canvas of a picture of the image: title band, image area, legend band.

    With ``colour_bar``, the legend band's right part, from :attr:`bar_left`, holds the colour bar
    (:func:`colour_bar`) and the legend lines (:meth:`line`) are shrunk to end before it, so that
    they never overlap on a narrow (portrait) canvas.
    """

    def __init__(self, image_size, heading: str, colour_bar: bool = False):
        self.w, self.h = check_image_size(image_size)
        self.z = PICTURE_SIDE_PX / max(self.w, self.h)
        self.aw, self.ah = max(1, round(self.w * self.z)), max(1, round(self.h * self.z))
        self.width = max(self.aw, MIN_WIDTH_PX)
        self.x0, self.y0 = (self.width - self.aw) // 2, TITLE_PX
        self.canvas = np.full((TITLE_PX + self.ah + LEGEND_PX, self.width, 3), 255, np.uint8)
        title(self.canvas, heading)
        self.legend_y = TITLE_PX + self.ah
        self.bar_left = max(self.width // 2, self.width - 30 - 420)
        self.text_right = self.bar_left - 24 if colour_bar else self.width - 12

    @property
    def area(self) -> np.ndarray:
        return self.canvas[self.y0:self.y0 + self.ah, self.x0:self.x0 + self.aw]

    def to_canvas(self, uv: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) to canvas coordinates (pixel centres kept at centres)."""
        return (np.asarray(uv, dtype=float) + 0.5) * self.z - 0.5 + (self.x0, self.y0)

    def edge(self, u: float, v: float) -> tuple[int, int]:
        """A boundary between pixels (u, v continuous, pixel i spanning [i, i + 1)) on the canvas."""
        return int(round(self.x0 + u * self.z)), int(round(self.y0 + v * self.z))

    def frame(self):
        cv2.rectangle(self.canvas, (self.x0 - 1, self.y0 - 1), (self.x0 + self.aw, self.y0 + self.ah), INK, 1)

    def line(self, k: int, s: str, scale=0.55):
        """Text on line k (0, 1, 2) of the legend band, from the left, shrunk (to 0.4) and then cut
        ("...") to end before :attr:`text_right`."""
        def fits(t):
            return 12 + cv2.getTextSize(t, FONT, scale, 1)[0][0] <= self.text_right

        while scale > 0.4 and not fits(s):
            scale -= 0.025
        while len(s) > 4 and not fits(s):  # still too long: cut
            s = s[:-4].rstrip() + "..."
        text(self.canvas, s, (12, self.legend_y + 26 + 26 * k), scale)


def colours(values: np.ndarray, vmin: float, vmax: float, log: bool) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if log:
        t = (np.log(np.maximum(v, vmin)) - math.log(vmin)) / (math.log(vmax) - math.log(vmin))
    else:
        t = (v - vmin) / (vmax - vmin)
    return LUT[np.clip(np.round(np.nan_to_num(t) * 255), 0, 255).astype(int)]


def ticks(vmin, vmax, log):
    if not log:
        step = nice_step(vmax - vmin)
        return [k * step for k in range(int(math.ceil(vmin / step - 1e-9)), int(math.floor(vmax / step + 1e-9)) + 1)]
    decades = range(math.floor(math.log10(vmin)), math.ceil(math.log10(vmax)) + 1)
    mantissas = (1, 2, 5) if len(decades) <= 3 else (1, 3) if len(decades) <= 5 else (1,)
    return [m * 10.0**e for e in decades for m in mantissas if vmin * (1 - 1e-9) <= m * 10.0**e <= vmax * (1 + 1e-9)]


def colour_bar(lay: Layout, vmin, vmax, log, label, row=1):
    """Horizontal colour bar in the legend band, right part (from ``lay.bar_left``), with ticks and
    numbers (px), its label under them."""
    img, x1 = lay.canvas, lay.width - 30
    x0 = lay.bar_left
    y = lay.legend_y + 14 + 26 * (row - 1)
    t = np.linspace(0.0, 1.0, x1 - x0)
    vals = vmin * (vmax / vmin) ** t if log else vmin + (vmax - vmin) * t
    img[y:y + 16, x0:x1] = colours(vals, vmin, vmax, log)[None]
    cv2.rectangle(img, (x0 - 1, y - 1), (x1, y + 16), INK, 1)
    for v in ticks(vmin, vmax, log):
        f = (math.log(v / vmin) / math.log(vmax / vmin)) if log else (v - vmin) / (vmax - vmin)
        x = int(round(x0 + f * (x1 - x0 - 1)))
        cv2.line(img, (x, y + 16), (x, y + 21), INK, 1)
        text(img, f"{v:g}", (x, y + 36), 0.45, anchor="center")
    text(img, label, ((x0 + x1) / 2, y + 56), 0.5, anchor="center")


def check_points(uv_px, residual_px=None):
    uv = check_array(uv_px, "uv_px", (None, 2))
    if residual_px is None:
        return uv
    r = check_array(residual_px, "residual_px", (None, 2))
    if len(r) != len(uv):
        raise InputError(f"Expected `uv_px` and `residual_px` to have the same N, got {len(uv)} and {len(r)}")
    return uv, r


# -- the marks of an overlay -------------------------------------------------------------------

def overlay_scale(image: np.ndarray) -> int:
    """Line width and size unit of an overlay's marks: 1 up to a 640 px image side, more on larger ones."""
    return max(1, round(max(image.shape[:2]) / 640))


def draw_residuals(image: np.ndarray, uv_px: np.ndarray, residual_px: np.ndarray, gain: float, scale: int) -> None:
    """Detected points (green circles), reprojected points (red dots, ``uv + residual``) and the
    residual vectors magnified ``gain`` times (yellow lines), drawn on ``image`` (BGR)."""
    for uv, r in zip(uv_px, residual_px):
        p = tuple(np.round(uv).astype(int))
        cv2.circle(image, p, 4 * scale, (0, 200, 0), scale, cv2.LINE_AA)
        q = tuple(np.round(uv + r).astype(int))
        cv2.circle(image, q, scale + 1, (0, 0, 255), -1, cv2.LINE_AA)
        tip = tuple(np.round(uv + gain * r).astype(int))
        cv2.line(image, p, tip, (0, 220, 255), scale, cv2.LINE_AA)


def draw_axes(image: np.ndarray, world_from_camera: np.ndarray, camera, axis_mm: float, scale: int) -> None:
    """The world frame's axes from its origin, ``axis_mm`` long (x red, y green, z blue), projected
    by ``camera`` (anything with ``project(p_camera (N, 3)) -> uv_px (N, 2)``); left out when an
    end is behind the camera or projects far outside the image."""
    camera_from_world = invert_transform(world_from_camera)
    ends = apply_transform(camera_from_world, np.array([[0, 0, 0], [axis_mm, 0, 0], [0, axis_mm, 0], [0, 0, axis_mm]],
                                                       dtype=float))
    if not np.all(ends[:, 2] > 0):
        return
    uv = camera.project(ends)
    if np.all(np.isfinite(uv)) and np.all(np.abs(uv) < 1e5):
        o = tuple(np.round(uv[0]).astype(int))
        for k, colour in enumerate([(0, 0, 255), (0, 200, 0), (255, 0, 0)]):
            cv2.arrowedLine(image, o, tuple(np.round(uv[k + 1]).astype(int)), colour, 2 * scale, cv2.LINE_AA,
                            tipLength=0.15)


def caption(image: np.ndarray, s: str, scale: int) -> None:
    """White text on a black halo at the top left of an overlay."""
    cv2.putText(image, s, (8, 20 * scale), FONT, 0.5 * scale, (0, 0, 0), 3 * scale, cv2.LINE_AA)
    cv2.putText(image, s, (8, 20 * scale), FONT, 0.5 * scale, (255, 255, 255), scale, cv2.LINE_AA)
