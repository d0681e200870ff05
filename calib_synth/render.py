"""Simple renders of calibration masks with OpenCV, with exact truth.

The mask is drawn at high resolution in its own frame (``px_per_mm``) and mapped
into the camera image through the exact homography of its plane
(``K [r1 r2 t]`` of camera_from_mask) and the camera's lens distortion, on a
supersampled canvas that is then reduced by area averaging (anti-aliasing);
blur, vignetting and sensor noise are optional (:func:`render_view`).
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.camera import Camera
from calib.targets.masks import MARKER_TYPES, Mask
from calib.transforms import apply_transform, invert_transform


def draw_mask(mask: Mask, px_per_mm: float, *, light_on_dark: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The printed mask as an image, and the mm → pixel map of that image.

    Returns
    -------
    sheet : ndarray (h, w), uint8
    sheet_from_mask : ndarray (3, 3)
        Maps mask-plane (x, y, 1) in mm to sheet pixels.
    """
    if mask.type in MARKER_TYPES:
        sheet, T = _draw_markers(mask, px_per_mm)
        return (255 - sheet if light_on_dark else sheet), T
    s = mask.spacing_mm
    p = mask.points_mask()[:, :2]
    margin = 1.5 * s
    if mask.type == "charuco":
        w_mm, h_mm = mask.cols * mask.square_mm, mask.rows * mask.square_mm
        w, h = int(round(w_mm * px_per_mm)), int(round(h_mm * px_per_mm))
        board = mask.charuco_board().generateImage((w, h), marginSize=0, borderBits=1)
        pad = int(round(margin * px_per_mm))
        sheet = cv2.copyMakeBorder(board, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
        k = w / w_mm  # generateImage puts the board's edge (0 mm) on the first pixel's edge
        return sheet, np.array([[k, 0, pad - 0.5], [0, k, pad - 0.5], [0, 0, 1]])
    lo, hi = p.min(axis=0) - margin, p.max(axis=0) + margin
    if mask.type == "chessboard":
        lo, hi = p.min(axis=0) - s - margin / 2, p.max(axis=0) + s + margin / 2
    size = np.ceil((hi - lo) * px_per_mm).astype(int)
    sheet = np.full((size[1], size[0]), 255, np.uint8)
    T = np.array([[px_per_mm, 0, -lo[0] * px_per_mm], [0, px_per_mm, -lo[1] * px_per_mm], [0, 0, 1]])
    def to_px(xy):
        return tuple(np.round((np.asarray(xy) * px_per_mm - lo * px_per_mm) * 16).astype(int))

    if mask.type == "chessboard":
        for i in range(-1, mask.cols):
            for j in range(-1, mask.rows):
                if (i + j) % 2 == 0:  # the first square, (0..s, 0..s), is dark
                    # rectangle() fills the pixels whose centres lie in [pt1, pt2]: inset by
                    # half a pixel (8/16) so that the square's edges fall where they should
                    a, b = np.array(to_px((i * s, j * s))) + 8, np.array(to_px(((i + 1) * s, (j + 1) * s))) - 8
                    cv2.rectangle(sheet, tuple(int(v) for v in a), tuple(int(v) for v in b), 0, -1, cv2.LINE_8, 4)
    else:
        radius = 0.25 * s if mask.type == "circles" else 0.35 * s
        for k, xy in enumerate(p):
            r = 2 * radius if (mask.origin_dot and k == 0) else radius
            cv2.circle(sheet, to_px(xy), int(round(r * px_per_mm * 16)), 0, -1, cv2.LINE_AA, 4)
    if light_on_dark:
        sheet = 255 - sheet
    return sheet, T


def _draw_markers(mask: Mask, px_per_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """An aruco or apriltag sheet (``cv2.aruco.generateImageMarker`` for each marker of the
    layout, on white with a quiet zone of one marker side) and its sheet_from_mask.

    The resolution is raised to a whole number n of sheet pixels per marker bit, and, when
    some n up to twice that makes the marker pitch a whole number of pixels too, to that n:
    every edge of every marker then lies on a pixel boundary, where the bilinear sampling
    of :func:`render_view` puts it exactly. Otherwise the markers after the first are
    placed to the nearest sheet pixel (an error of at most half a sheet pixel)."""
    dictionary = mask.marker_dictionary()
    cells = dictionary.markerSize + 2  # the bits and the one-bit black border
    bit_mm = mask.marker_mm / cells
    n0 = max(1, int(np.ceil(px_per_mm * bit_mm)))
    n = next((m for m in range(n0, 2 * n0 + 1) if abs(m * mask.spacing_mm / bit_mm - round(m * mask.spacing_mm
                                                                                         / bit_mm)) < 1e-6), n0)
    k = n / bit_mm  # sheet px per mm
    side, pad = cells * n, cells * n
    step = mask.spacing_mm * k
    w, h = pad * 2 + int(round((mask.cols - 1) * step)) + side, pad * 2 + int(round((mask.rows - 1) * step)) + side
    sheet = np.full((h, w), 255, np.uint8)
    for m, marker_id in enumerate(mask.marker_ids):
        r, c = divmod(m, mask.cols)
        x0, y0 = pad + int(round(c * step)), pad + int(round(r * step))
        sheet[y0:y0 + side, x0:x0 + side] = cv2.aruco.generateImageMarker(dictionary, marker_id, side, borderBits=1)
    # pixel i covers [i - 0.5, i + 0.5]: the black square's edge (0 mm) is the edge of pixel pad
    return sheet, np.array([[k, 0, pad - 0.5], [0, k, pad - 0.5], [0, 0, 1]])


def render_view(mask: Mask, camera: Camera, camera_from_mask: np.ndarray, image_size: tuple[int, int], *,
                supersample: int = 4, px_per_mm: float | None = None, light_on_dark: bool = False,
                blur_px: float = 0.0, vignetting: float = 0.0, noise: float = 0.0,
                rng: np.random.Generator | None = None, background: int = 128) -> tuple:
    """Render a view of the mask, with the camera's lens distortion.

    Every supersampled output pixel centre (distorted, as the camera records it) is
    mapped to its ideal pinhole pixel by ``camera.undistort_pixels`` (Tsai κ1 in closed
    form, OpenCV k1, k2, … iteratively), then through the inverse plane homography
    ``K [r1 r2 t]`` to the drawn sheet, and sampled there (``cv2.remap``); the
    supersampled image is reduced by area averaging. Then, in this order: Gaussian blur,
    vignetting, Gaussian sensor noise, rounding to 8 bits.

    Parameters
    ----------
    mask : Mask
    camera : Camera
        Intrinsics with ``focal_mm`` set; its ``kappa1`` or ``dist_coeffs`` are rendered.
    camera_from_mask : ndarray (4, 4)
    image_size : (width, height), px
    supersample : int
        Canvas oversampling before area reduction.
    px_per_mm : float, optional
        Resolution of the drawn sheet (default: about 3 sheet pixels per supersampled pixel).
    light_on_dark : bool
        Draw light dots/squares on a dark ground.
    blur_px : float
        Standard deviation of a Gaussian blur, px (optics and sensor).
    vignetting : float
        Brightness falls to ``1 − vignetting`` at the image corners, as ``1 − v (r / r_corner)²``
        about the image centre (C_x, C_y).
    noise : float
        Standard deviation of Gaussian grey-level noise (0–255 scale).
    rng : numpy.random.Generator, optional
        For the noise (default: seed 0).
    background : int
        Grey level outside the sheet.

    Returns
    -------
    image : ndarray (height, width), uint8
    uv_true : ndarray (N, 2)
        Exact projections of ``mask.points_mask()`` with distortion, px.
    """
    K = camera.camera_matrix()
    R, t = camera_from_mask[:3, :3], camera_from_mask[:3, 3]
    H_img_from_mask = K @ np.column_stack([R[:, 0], R[:, 1], t])
    if px_per_mm is None:  # about 3 sheet pixels per supersampled pixel at the nearest point
        depth = apply_transform(camera_from_mask, mask.points_mask())[:, 2].min()
        px_per_mm = 3.0 * supersample * K[1, 1] / depth
    sheet, sheet_from_mask = draw_mask(mask, px_per_mm, light_on_dark=light_on_dark)
    w, h = image_size
    ss = supersample
    # centres of the supersampled pixels, in output pixel coordinates
    u = (np.arange(w * ss) - (ss - 1) / 2) / ss
    v = (np.arange(h * ss) - (ss - 1) / 2) / ss
    uu, vv = np.meshgrid(u, v)
    grid = np.column_stack([uu.ravel(), vv.ravel()])
    ideal = camera.undistort_pixels(grid) if camera.has_distortion else grid
    sheet_pts = cv2.perspectiveTransform(ideal[None], sheet_from_mask @ np.linalg.inv(H_img_from_mask))[0]
    map_x = sheet_pts[:, 0].reshape(h * ss, w * ss).astype(np.float32)
    map_y = sheet_pts[:, 1].reshape(h * ss, w * ss).astype(np.float32)
    big = cv2.remap(sheet, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    image = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(float)
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_px)
    if vignetting > 0:
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = (xx - camera.cx) ** 2 + (yy - camera.cy) ** 2
        corner2 = max((cx - camera.cx) ** 2 + (cy - camera.cy) ** 2 for cx in (0, w - 1) for cy in (0, h - 1))
        image *= 1.0 - vignetting * r2 / corner2
    if noise > 0:
        image += (rng or np.random.default_rng(0)).normal(0, noise, image.shape)
    uv = camera.project(apply_transform(camera_from_mask, mask.points_mask()))
    return np.clip(np.round(image), 0, 255).astype(np.uint8), uv


def camera_from_mask_looking_at(mask: Mask, distance_mm: float, tilt_deg: float, roll_deg: float,
                                azimuth_deg: float = 0.0) -> np.ndarray:
    """camera_from_mask (4, 4) of a camera at ``distance_mm`` from the mask centre, its
    axis ``tilt_deg`` off the mask normal, seeing the printed face (z into the board
    points away from the camera), rolled by ``roll_deg`` about its axis."""
    from calib_synth.scenes import look_at

    centre = mask.points_mask().mean(axis=0)
    tilt, az = np.radians(tilt_deg), np.radians(azimuth_deg)
    normal_to_camera = -1.0 if not mask.origin_dot else 1.0  # side of the printed face
    direction = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), normal_to_camera * np.cos(tilt)])
    mask_from_camera = look_at(centre + distance_mm * direction, centre, np.radians(roll_deg))
    return invert_transform(mask_from_camera)
