"""A simulated robot cell for hand-eye calibration, with exact truth.

Eye-in-hand (paper 2): a camera on the robot flange looks at a calibration mask fixed
in the world (robot base) frame. Eye-to-hand: a fixed camera looks at a mask carried on
the flange. Stations are chosen as camera views of the mask (distance, tilt off the
mask normal, azimuth, roll), and the flange poses follow from the true transforms;
"Cartesian" stations are pure translations of a first station (the paper's set-up).

The robot reports each flange pose with optional noise (``robot_noise``: rotation deg,
translation mm, Gaussian per axis); the calibration sees only the reported poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import Camera
from calib.masks import Mask
from calib.transforms import apply_transform, invert_transform, make_transform, matrix_from_euler_zyx, matrix_from_rvec
from synth.render import camera_from_mask_looking_at, render_view

#: A 1280×1024 industrial camera with a 12 mm lens (4.8 µm pixels).
CELL_CAMERA = Camera(ncx=1280, nfx=1280, sensor_dx_mm=0.0048, sensor_dy_mm=0.0048, cx=652.0, cy=509.0, sx=1.0,
                     focal_mm=12.0)
CELL_IMAGE_SIZE = (1280, 1024)
#: A 10×10 circle grid of 25 mm pitch with the ROS-Industrial origin dot.
CELL_MASK = Mask("circles", 10, 10, 25.0, origin_dot=True)


@dataclass
class Cell:
    """A robot cell and its stations.

    Attributes
    ----------
    camera : Camera
        True intrinsics.
    mask : Mask
    eye_in_hand : bool
    X : ndarray (4, 4)
        True flange_from_camera (eye-in-hand) or world_from_camera (eye-to-hand), mm.
    Y : ndarray (4, 4)
        True world_from_mask (eye-in-hand) or flange_from_mask (eye-to-hand), mm.
    world_from_flange_true : list of ndarray (4, 4)
    world_from_flange : list of ndarray (4, 4)
        As the robot reports them (with ``robot_noise``).
    image_size : (int, int)
    cartesian : list of int
        Stations that are pure translations of station 0.
    """

    camera: Camera
    mask: Mask
    eye_in_hand: bool
    X: np.ndarray
    Y: np.ndarray
    world_from_flange_true: list
    world_from_flange: list
    image_size: tuple
    cartesian: list

    @property
    def n_stations(self) -> int:
        return len(self.world_from_flange)

    def camera_from_mask(self, k: int) -> np.ndarray:
        """True camera_from_mask (4, 4) at station k."""
        B = self.world_from_flange_true[k]
        if self.eye_in_hand:
            return invert_transform(self.X) @ invert_transform(B) @ self.Y
        return invert_transform(self.X) @ B @ self.Y

    def pixels(self, k: int, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> tuple:
        """Mask points (N, 3) mm and their exact (or noisy) pixels (N, 2) at station k."""
        p = self.mask.points_mask()
        uv = self.camera.project(apply_transform(self.camera_from_mask(k), p))
        if noise_px > 0:
            uv = uv + (rng or np.random.default_rng(k)).normal(0, noise_px, uv.shape)
        return p, uv

    def views(self, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> list:
        """``[(points_mask, pixels)]`` for every station (calib.calibrate_hand_eye's ``views``)."""
        rng = rng or np.random.default_rng(0)
        return [self.pixels(k, noise_px, rng) for k in range(self.n_stations)]

    def render(self, k: int, *, blur_px: float = 0.8, noise: float = 2.0, seed: int = 0,
               supersample: int = 2) -> np.ndarray:
        """The image (h, w) uint8 the camera takes at station k (synth.render.render_view)."""
        image, _ = render_view(self.mask, self.camera, self.camera_from_mask(k), self.image_size, blur_px=blur_px,
                               vignetting=0.2, noise=noise, rng=np.random.default_rng(seed + 1000 * k),
                               supersample=supersample)
        return image

    def truth(self) -> dict:
        """JSON-ready truth."""
        x_name, y_name = ("flange_from_camera", "world_from_mask") if self.eye_in_hand else \
            ("world_from_camera", "flange_from_mask")
        return {"eye_in_hand": self.eye_in_hand, x_name: self.X.tolist(), y_name: self.Y.tolist(),
                "focal_mm": self.camera.focal_mm, "world_from_flange_true": [B.tolist() for B in
                                                                             self.world_from_flange_true]}


def perturb_pose(T: np.ndarray, rot_deg: float, trans_mm: float, rng: np.random.Generator) -> np.ndarray:
    """T with a random rotation (about the base axes, σ ``rot_deg`` per axis) and translation
    (σ ``trans_mm`` per axis): the error model of a robot's reported pose."""
    R = matrix_from_rvec(rng.normal(0, np.radians(rot_deg), 3)) @ T[:3, :3] if rot_deg > 0 else T[:3, :3]
    t = T[:3, 3] + (rng.normal(0, trans_mm, 3) if trans_mm > 0 else 0.0)
    return make_transform(R, t)


def make_cell(rng: np.random.Generator, n_stations: int = 12, *, eye_in_hand: bool = True, n_cartesian: int = 0,
              robot_noise: tuple = (0.0, 0.0), distance_mm: tuple = (700.0, 950.0), max_tilt_deg: float = 35.0,
              camera: Camera = CELL_CAMERA, mask: Mask = CELL_MASK, image_size: tuple = CELL_IMAGE_SIZE,
              cartesian_step_mm: float = 60.0) -> Cell:
    """A random cell whose stations all see the whole mask.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_stations : int
        Stations in all.
    eye_in_hand : bool
    n_cartesian : int
        How many of them (after station 0) are pure translations of station 0, each
        moved by up to ``cartesian_step_mm`` along x, y and the mask normal.
    robot_noise : (float, float)
        σ of the reported flange rotation (deg) and position (mm).
    distance_mm : (float, float)
        Range of camera-to-mask-centre distances.
    max_tilt_deg : float
        Largest angle between the camera axis and the mask normal.
    """
    centre = mask.points_mask().mean(axis=0)
    # the hand-eye transform: camera 80-120 mm out on the flange, looking roughly along flange z
    X_hand = make_transform(matrix_from_euler_zyx(*np.radians(rng.uniform(-15, 15, 3) + [90, 0, 0])),
                            rng.uniform([-60, -40, 80], [60, 40, 120]))
    # the mask, somewhere in front of the robot, face up (its z axis, out of the printed face, near world +z)
    Y_world = make_transform(matrix_from_euler_zyx(*np.radians([rng.uniform(-180, 180), rng.uniform(-5, 5),
                                                                rng.uniform(-5, 5)])),
                             rng.uniform([700, -300, 0], [1000, 300, 100]))
    poses_cm = []
    for k in range(n_stations):
        for _ in range(100):
            tilt = rng.uniform(min(8.0, max_tilt_deg) if k else 0.0, max_tilt_deg)
            cm = camera_from_mask_looking_at(mask, rng.uniform(*distance_mm), tilt, rng.uniform(-180, 180),
                                             rng.uniform(-180, 180))
            uv = camera.project(apply_transform(cm, mask.points_mask()))
            margin = 40
            if (uv.min(axis=0) > margin).all() and (uv.max(axis=0) < np.array(image_size) - margin).all():
                break
        else:
            raise ValueError(f"no view of the whole mask found for station {k} in 100 draws: widen distance_mm")
        poses_cm.append(cm)
    if eye_in_hand:
        X, Y = X_hand, Y_world
        # world_from_flange = world_from_mask @ mask_from_camera @ camera_from_flange
        B = [Y @ invert_transform(cm) @ invert_transform(X) for cm in poses_cm]
    else:
        # a fixed camera 1.2-1.6 m from the base, looking at the working volume; the mask on the flange
        X = make_transform(matrix_from_euler_zyx(*np.radians([rng.uniform(-30, 30), rng.uniform(-10, 10), -120])),
                           rng.uniform([600, -200, 1200], [900, 200, 1500]))
        Y = make_transform(matrix_from_euler_zyx(*np.radians(rng.uniform(-20, 20, 3))),
                           rng.uniform([-80, -80, 60], [80, 80, 120]) - centre * [1, 1, 0])
        B = [X @ cm @ invert_transform(Y) for cm in poses_cm]
    cartesian = []
    for k in range(1, min(n_cartesian, n_stations - 1) + 1):
        for _ in range(100):
            delta = rng.uniform(-1, 1, 3) * cartesian_step_mm
            Bk = B[0].copy()
            Bk[:3, 3] += delta
            cm = (invert_transform(X) @ invert_transform(Bk) @ Y) if eye_in_hand else (invert_transform(X) @ Bk @ Y)
            uv = camera.project(apply_transform(cm, mask.points_mask()))
            if (uv.min(axis=0) > 20).all() and (uv.max(axis=0) < np.array(image_size) - 20).all():
                break
        else:
            raise ValueError(f"no pure translation of station 0 keeps the mask in view (station {k})")
        B[k] = Bk
        cartesian.append(k)
    reported = [perturb_pose(T, robot_noise[0], robot_noise[1], rng) for T in B]
    return Cell(camera, mask, eye_in_hand, X, Y, B, reported, tuple(image_size), cartesian)
