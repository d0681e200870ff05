"""Synthetic scenes: cameras, poses, targets and their exact projections.

Everything is drawn from a ``numpy.random.Generator`` so that a seed fixes a scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import Camera
from calib.transforms import apply_transform, invert_transform, make_transform

#: Willson's camera presets (from his Tsai code): Ncx, Nfx, dx', dy, Cx, Cy, sx.
CAMERAS = {
    "photometrics-star-i": Camera(ncx=576, nfx=576, sensor_dx_mm=0.023, sensor_dy_mm=0.023, cx=258, cy=204, sx=1.0),
    "mos5300-matrox": Camera(ncx=649, nfx=512, sensor_dx_mm=0.015, sensor_dy_mm=0.015, cx=256, cy=240, sx=1.0),
    "panasonic-gp-mf702-matrox": Camera(ncx=649, nfx=512, sensor_dx_mm=0.015, sensor_dy_mm=0.015, cx=268, cy=248,
                                        sx=1.078647),
    "sony-xc75-matrox": Camera(ncx=768, nfx=512, sensor_dx_mm=0.0084, sensor_dy_mm=0.0098, cx=256, cy=240, sx=1.0),
    "sony-xc77-matrox": Camera(ncx=768, nfx=512, sensor_dx_mm=0.011, sensor_dy_mm=0.013, cx=256, cy=240, sx=1.0),
    "sony-xc57-androx": Camera(ncx=510, nfx=512, sensor_dx_mm=0.017, sensor_dy_mm=0.013, cx=256, cy=240,
                               sx=1.107914),
}


@dataclass
class Scene:
    """A camera looking at known points, with its exact truth.

    Attributes
    ----------
    camera : Camera
        True intrinsics (focal_mm and sx are the truth).
    world_from_camera : ndarray, shape (4, 4)
    p_world : ndarray, shape (N, 3), mm
    uv_exact : ndarray, shape (N, 2), px
        Exact projections (with the camera's distortion, no noise).
    uv_px : ndarray, shape (N, 2), px
        Observed: exact plus Gaussian noise of ``noise_px`` per coordinate.
    noise_px : float
    """

    camera: Camera
    world_from_camera: np.ndarray
    p_world: np.ndarray
    uv_exact: np.ndarray
    uv_px: np.ndarray
    noise_px: float


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation (3, 3), from a normalised Gaussian quaternion."""
    q = rng.normal(size=4)
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def look_at(eye_world: np.ndarray, target_world: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """world_from_camera (4, 4) of a camera at ``eye_world`` whose optical axis (z)
    points at ``target_world``, rolled by ``roll_rad`` about that axis."""
    z = np.asarray(target_world, float) - np.asarray(eye_world, float)
    z /= np.linalg.norm(z)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    R = np.column_stack([x, y, z]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return make_transform(R, eye_world)


def tsai_target(nx: int = 10, ny: int = 10, pitch_mm: float = 20.0, z_levels_mm=(0.0, 20.0, 40.0)) -> np.ndarray:
    """Willson's target: an nx × ny grid of dots at ``pitch_mm``, first dot at
    (pitch/2, pitch/2), repeated on each z level (a planar mask on a z-stage).

    Returns
    -------
    p_world : ndarray, shape (nx·ny·len(z_levels), 3), mm; x fastest within a row
        of the file order of NCC_CD.DAT (x outer, y inner).
    """
    g = pitch_mm * (np.arange(max(nx, ny)) + 0.5)
    pts = [(x, y, z) for z in z_levels_mm for x in g[:nx] for y in g[:ny]]
    return np.array(pts, dtype=float)


def make_scene(rng: np.random.Generator, *, n_points: int = 30, coplanar: bool = False, noise_px: float = 0.0,
               camera: Camera | None = None, focal_mm: float | None = None, sx: float | None = None,
               distance_mm: float | None = None, extent_mm: float = 200.0) -> Scene:
    """A random camera pose looking at random points of a box (or a plane) that fill
    much of the image.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_points : int
    coplanar : bool
        Points on a randomly oriented plane instead of in a box.
    noise_px : float
        Standard deviation of the pixel noise, px.
    camera : Camera, optional
        Default: a random Willson preset.
    focal_mm, sx : float, optional
        Default: f uniform in [8, 50] mm, S_x of the preset.
    distance_mm : float, optional
        Default: chosen so that the target fills about half the image width.
    extent_mm : float
        Size of the target box.
    """
    if camera is None:
        camera = list(CAMERAS.values())[rng.integers(len(CAMERAS))]
    f = float(rng.uniform(8.0, 50.0)) if focal_mm is None else focal_mm
    camera = camera.replace(focal_mm=f, sx=camera.sx if sx is None else sx)
    half = extent_mm / 2
    if coplanar:
        local = np.column_stack([rng.uniform(-half, half, (n_points, 2)), np.zeros(n_points)])
        R = random_rotation(rng)
        p_world = local @ R.T + rng.uniform(-100, 100, 3)
    else:
        p_world = rng.uniform(-half, half, (n_points, 3)) + rng.uniform(-100, 100, 3)
    centre = p_world.mean(axis=0)
    width_mm = camera.nfx * camera.dx_mm
    if distance_mm is None:
        distance_mm = f * extent_mm / (0.5 * width_mm)
    direction = rng.normal(size=3)
    if coplanar:  # view the plane obliquely, 15°–60° from its normal
        normal = R[:, 2]
        tilt = np.radians(rng.uniform(15, 60))
        side = np.cross(normal, rng.normal(size=3))
        side /= np.linalg.norm(side)
        direction = np.cos(tilt) * normal + np.sin(tilt) * side
    direction /= np.linalg.norm(direction)
    world_from_camera = look_at(centre + distance_mm * direction, centre, rng.uniform(-np.pi, np.pi))
    p_cam = apply_transform(invert_transform(world_from_camera), p_world)
    uv_exact = camera.project(p_cam)
    uv = uv_exact + rng.normal(0.0, noise_px, uv_exact.shape) if noise_px > 0 else uv_exact.copy()
    return Scene(camera, world_from_camera, p_world, uv_exact, uv, noise_px)
