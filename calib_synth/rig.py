"""Synthetic camera rigs with exact truth: a stereo pair, and four cameras around a station with
partial overlap; their exact views for the studies, and the dataset writer behind ``calib
render --preset stereo`` and ``--preset rig4``.

- ``stereo``: two 640 × 480 cameras (f ≈ 540 px, OpenCV's k1, k2, p1, p2, k3 like OpenCV's
  sample pair), 100 mm apart, toed in by 2°; a 9 × 6 chessboard of 25 mm squares in 13
  placements 450-750 mm away that both see whole.
- ``rig4``: four 1024 × 768 cameras (f ≈ 900 px) on an arc of 135° around a station, 800 mm
  from its centre; the board in 30 placements that face one camera or two neighbours, each
  placement seen whole by every camera it faces (within 55° of the board's normal): most by two,
  none by all four, so the cameras chain 1-2-3-4 through shared placements.

Every camera is OpenCV's model; the pixels are ``cv2.projectPoints`` of the true
camera_from_board = camera_from_rig · rig_from_board (the rig frame is camera 1's).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from calib.camera import Camera
from calib.io import write_atomic
from calib.targets.masks import Mask
from calib.transforms import invert_transform, make_transform, matrix_from_euler_zyx
from calib_synth.render import render_view

__all__ = ["RigPreset", "RIG_PRESETS", "rig_preset", "rig_views", "render_rig", "random_placements", "OpenCVLens"]

RIG_MASK = Mask("chessboard", 6, 9, 25.0)


@dataclass(frozen=True)
class RigPreset:
    """A synthetic rig: cameras (name -> Camera), camera_from_rig (name -> (4, 4) mm), the
    mask, the image size (W, H) and the placements (rig_from_board (4, 4) mm each)."""

    name: str
    cameras: dict
    camera_from_rig: dict
    mask: Mask
    image_size: tuple
    placements: tuple

    def pixels(self, name: str, k: int):
        """The exact pixels (N, 2) of placement k in camera ``name``, or None when it does not see
        the whole board with a 10 px margin, facing it within 55°."""
        return _pixels(self.cameras[name], self.camera_from_rig[name] @ self.placements[k], self.mask,
                       self.image_size)

    def visible(self) -> dict:
        """name -> list of the placements it sees."""
        return {n: [k for k in range(len(self.placements)) if self.pixels(n, k) is not None] for n in self.cameras}


def _pixels(camera: Camera, camera_from_board: np.ndarray, mask: Mask, size: tuple, margin: float = 10.0):
    p = mask.points_mask()
    p_cam = p @ camera_from_board[:3, :3].T + camera_from_board[:3, 3]
    normal = camera_from_board[:3, 2]
    centre = p_cam.mean(axis=0)
    if (p_cam[:, 2] <= 0).any() or abs(normal @ centre) < np.cos(np.radians(55)) * np.linalg.norm(centre):
        return None
    uv = cv2.projectPoints(p, cv2.Rodrigues(camera_from_board[:3, :3])[0], camera_from_board[:3, 3],
                           camera.camera_matrix(), np.asarray(camera.dist_coeffs))[0].reshape(-1, 2)
    if (uv < margin).any() or (uv > np.array(size) - margin).any():
        return None
    return uv


def _camera(f: float, size: tuple, dist, shift=(0.0, 0.0)) -> Camera:
    K = np.array([[f, 0, (size[0] - 1) / 2 + shift[0]], [0, f * 1.001, (size[1] - 1) / 2 + shift[1]], [0, 0, 1]])
    return Camera.from_camera_matrix(K, dist)


def _looking(position: np.ndarray, target: np.ndarray, roll_deg: float = 0.0) -> np.ndarray:
    """camera_from_rig of a camera at ``position`` looking at ``target``, rolled about its axis."""
    R = _frame(target - position) @ matrix_from_euler_zyx(np.radians(roll_deg), 0.0, 0.0)
    return invert_transform(make_transform(R, position))


def _frame(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z`` (its first roughly along rig x)."""
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def random_placements(rng: np.random.Generator, n: int, centre: np.ndarray, facing: list, distance_mm: tuple,
                      tilt_deg: float, accept) -> tuple:
    """n rig_from_board (4, 4): the board's centre ``distance_mm`` from one of the ``facing``
    positions (in turn), towards ``centre`` ± 60 mm, its normal along the line of sight turned
    by up to ``tilt_deg`` about each axis (up to 180° about the normal); kept when ``accept(T)``."""
    out, tries = [], 0
    half = RIG_MASK.points_mask().mean(axis=0)
    while len(out) < n:
        tries += 1
        if tries > 500 * n:
            raise ValueError(f"only {len(out)} of {n} placements found")
        eye = facing[len(out) % len(facing)]
        towards = centre + rng.uniform(-60, 60, 3) - eye
        c = eye + towards / np.linalg.norm(towards) * rng.uniform(*distance_mm)
        tilt = matrix_from_euler_zyx(*np.radians(rng.uniform(-1, 1, 3) * [180.0, tilt_deg, tilt_deg]))
        R = _frame(towards) @ tilt
        T = make_transform(R, c - R @ half)
        if accept(T):
            out.append(T)
    return tuple(out)


def _stereo() -> RigPreset:
    size = (640, 480)
    cams = {"left": _camera(540.0, size, (-0.28, 0.09, 0.001, -0.0005, 0.0), (3, -4)),
            "right": _camera(536.0, size, (-0.27, 0.08, -0.0008, 0.0004, 0.0), (-5, 6))}
    poses = {"left": np.eye(4), "right": make_transform(matrix_from_euler_zyx(*np.radians([0.3, -2.0, 0.2])),
                                                         [-100.0, 0.8, 0.5])}
    probe = RigPreset("stereo", cams, poses, RIG_MASK, size, ())
    rng = np.random.default_rng(25)

    def both(T):
        return all(_pixels(cams[n], poses[n] @ T, RIG_MASK, size) is not None for n in cams)

    placements = random_placements(rng, 13, np.array([50.0, 0.0, 600.0]), [np.array([50.0, 0.0, 0.0])],
                                   (450, 750), 12.0, both)
    return RigPreset(probe.name, cams, poses, RIG_MASK, size, placements)


def _rig4() -> RigPreset:
    size = (1024, 768)
    centre = np.array([0.0, 0.0, 800.0])
    angles = np.radians([0.0, 45.0, 90.0, 135.0])
    positions = [centre + 800.0 * np.array([-np.sin(a), 0.0, -np.cos(a)]) for a in angles]
    names = ("cam1", "cam2", "cam3", "cam4")
    dists = [(-0.12, 0.05, 0.0005, -0.0003, 0.0), (-0.10, 0.03, -0.0004, 0.0002, 0.0),
             (-0.14, 0.06, 0.0002, 0.0006, 0.0), (-0.11, 0.04, -0.0007, -0.0001, 0.0)]
    cams = {n: _camera(900.0 + 10 * i, size, d, (4 - 3 * i, 2 * i - 3)) for i, (n, d) in enumerate(zip(names, dists))}
    first = _looking(positions[0], centre)
    poses = {n: _looking(p, centre, 2.0 * i) @ invert_transform(first)
             for i, (n, p) in enumerate(zip(names, positions))}
    rng = np.random.default_rng(4)
    # a placement faces one camera or the midpoint of two neighbours
    facing = [positions[0], (positions[0] + positions[1]) / 2, positions[1], (positions[1] + positions[2]) / 2,
              positions[2], (positions[2] + positions[3]) / 2, positions[3]]
    facing = [(first @ np.append(f, 1.0))[:3] for f in facing]
    c_rig = (first @ np.append(centre, 1.0))[:3]

    def seen_by_one_at_least(T):
        return any(_pixels(cams[n], poses[n] @ T, RIG_MASK, size) is not None for n in cams)

    placements = random_placements(rng, 30, c_rig, facing, (650, 850), 8.0, seen_by_one_at_least)
    return RigPreset("rig4", cams, poses, RIG_MASK, size, placements)


#: The rig presets, built on first use (:func:`rig_preset`).
RIG_PRESETS = {"stereo": _stereo, "rig4": _rig4}
_BUILT = {}


def rig_preset(name: str) -> RigPreset:
    """The rig preset ``name`` (KeyError for another)."""
    if name not in _BUILT:
        _BUILT[name] = RIG_PRESETS[name]()
    return _BUILT[name]


def rig_views(p: RigPreset, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> dict:
    """The views of every camera (name -> {placement key -> (p_board (N, 3), uv (N, 2))}), exact or
    with Gaussian pixel noise, the keys ``01``, ``02``..."""
    rng = rng or np.random.default_rng(0)
    out = {}
    for n in p.cameras:
        out[n] = {}
        for k in range(len(p.placements)):
            uv = p.pixels(n, k)
            if uv is not None:
                noisy = uv + rng.normal(0.0, noise_px, uv.shape) if noise_px > 0 else uv
                out[n][f"{k + 1:02d}"] = (p.mask.points_mask(), noisy)
    return out


class OpenCVLens:
    """A camera for :func:`calib_synth.render.render_view` whose ``undistort_pixels`` is OpenCV's
    (``cv2.undistortPoints`` iterated to 1e-12: the image grid's 10⁶ points in a fraction of a
    second, against seconds for the general iteration); everything else is the camera's."""

    def __init__(self, camera: Camera):
        self._camera = camera

    def __getattr__(self, name):
        return getattr(self._camera, name)

    def undistort_pixels(self, uv_px: np.ndarray) -> np.ndarray:
        K, d = self._camera.camera_matrix(), np.asarray(self._camera.dist_coeffs, float)
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        pts = np.ascontiguousarray(uv_px, dtype=np.float64).reshape(-1, 1, 2)
        return cv2.undistortPoints(pts, K, d, R=None, P=K, criteria=criteria).reshape(-1, 2)


def render_rig(p: RigPreset, out_dir: str, *, seed: int = 0, blur_px: float = 0.7, vignetting: float = 0.25,
               sensor_noise: float = 2.0, supersample: int = 4) -> list:
    """Write a rig preset's dataset into ``out_dir`` (which must exist); return the paths written.

    Files: ``NAME-KK.png`` for every placement KK that camera NAME sees; ``NAME.yaml`` (its true
    camera, model opencv); ``mask.yaml``; ``truth.json`` (every camera's camera_matrix,
    dist_coeffs and rig_from_camera, the reference, every placement's rig_from_board, and the
    exact pixels of every view).
    """
    rng = np.random.default_rng(seed)
    written, truth_views = [], {}
    for n, cam in p.cameras.items():
        truth_views[n] = {}
        for k, T in enumerate(p.placements):
            uv = p.pixels(n, k)
            if uv is None:
                continue
            image, _ = render_view(p.mask, OpenCVLens(cam), p.camera_from_rig[n] @ T, p.image_size,
                                   supersample=supersample,
                                   blur_px=blur_px, vignetting=vignetting, noise=sensor_noise, rng=rng, background=60)
            path = os.path.join(out_dir, f"{n}-{k + 1:02d}.png")
            write_atomic(path, cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes())
            written.append(path)
            truth_views[n][f"{k + 1:02d}"] = uv.tolist()
        doc = {"model": "opencv", "camera_matrix": cam.camera_matrix().tolist(),
               "dist_coeffs": [float(v) for v in cam.dist_coeffs], "image_size": list(p.image_size)}
        path = os.path.join(out_dir, f"{n}.yaml")
        header = f"# calib render --preset {p.name}: the true camera {n}\n"
        write_atomic(path, header + yaml.safe_dump(doc, sort_keys=False))
        written.append(path)
    mask = {"type": p.mask.type, "rows": p.mask.rows, "cols": p.mask.cols, "spacing_mm": p.mask.spacing_mm}
    path = os.path.join(out_dir, "mask.yaml")
    write_atomic(path, f"# calib render --preset {p.name}\n" + yaml.safe_dump(mask, sort_keys=False))
    written.append(path)
    first = next(iter(p.cameras))
    truth = {"preset": p.name, "seed": seed, "reference": first,
             "cameras": {n: {"camera_matrix": c.camera_matrix().tolist(), "dist_coeffs": list(c.dist_coeffs),
                             "rig_from_camera": invert_transform(p.camera_from_rig[n]).tolist()}
                         for n, c in p.cameras.items()},
             "placements": {f"{k + 1:02d}": T.tolist() for k, T in enumerate(p.placements)},
             "p_board_mm": p.mask.points_mask().tolist(), "views": truth_views,
             "command": "calib rig --mask mask.yaml " + " ".join(f"--camera {n}={n}.yaml --images {n}='{n}-*.png'"
                                                               for n in p.cameras)}
    path = os.path.join(out_dir, "truth.json")
    write_atomic(path, json.dumps(truth, indent=1) + "\n")
    written.append(path)
    return written
