"""Willson's cameras and his Tsai generating setups as render presets, and the dataset
writer behind ``calib render``.

Presets (from Willson's NCCAL.LOG and CCAL.LOG; his convention
``P_cam = R P_world + T``, ``R = Rz Ry Rx``, is our camera_from_world):

- ``tsai-ncc``: Photometrics Star I, f = 70 mm, κ1 = −6e-4 /mm², C = (262, 212),
  T = (−100, −85, 2000) mm, Rx, Ry, Rz = 30°, 1°, 2°. A 10 × 10 dot mask at 20 mm
  pitch (an origin dot marks world (10, 190, 0); the dots cover x, y = 10 … 190 mm),
  shot on a z-stage at z = 0, 20 and 40 mm:
  three images that ``mask.yaml``'s ``shots`` combine into one non-coplanar view
  (Willson's NCC_CD.DAT without its noise).
- ``tsai-cc``: the same camera, f = 270 mm, T = (150, −75, 6600) mm,
  Rx, Ry, Rz = 20°, 5°, 88°; the mask at z = 0 only (CC_CD.DAT).

Images are 576 × 480 px (Willson gives no line count); dots are 10 mm across.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from calib.camera import Camera
from calib.io import save_points, write_atomic
from calib.targets.masks import Mask
from calib.transforms import make_transform, matrix_from_euler_zyx, rvec_from_matrix
from calib_synth.render import render_view
from calib_synth.scenes import CAMERAS


@dataclass(frozen=True)
class Preset:
    """A rendered dataset's setup.

    Attributes
    ----------
    name : str
    camera : Camera
        True intrinsics (f, S_x, C, κ1).
    camera_from_world : ndarray (4, 4)
    mask : Mask
        With world_from_mask and, for a z-stage, ``shots`` (image name → offset, mm).
    image_size : (int, int)
        (width, height), px.
    images : tuple of str
        Image file names, in shot order.
    """

    name: str
    camera: Camera
    camera_from_world: np.ndarray
    mask: Mask
    image_size: tuple
    images: tuple

    def offsets(self) -> list:
        """World translation (3,) of the mask in each image."""
        return [self.mask.shots.get(name, np.zeros(3)) for name in self.images]


def _willson_pose(rx, ry, rz, T) -> np.ndarray:
    return make_transform(matrix_from_euler_zyx(*np.radians([rz, ry, rx])), T)


def _grid_mask(shots: dict) -> Mask:
    """Willson's 10 × 10 grid (world x, y = 10 … 190 mm, z = 0) as a dot mask with an
    origin dot, so that every view is unambiguous (a plain square grid looks the same
    turned by 90°). The origin-dot frame has z out of the printed face, towards the
    camera, so world_from_mask turns it over: the big dot is at world (10, 190, 0),
    mask x = world x, mask y = −world y, mask z = −world z."""
    world_from_mask = make_transform(np.diag([1.0, -1.0, -1.0]), [10.0, 190.0, 0.0])
    return Mask("circles", 10, 10, 20.0, origin_dot=True, world_from_mask=world_from_mask,
                shots={k: np.asarray(v, float) for k, v in shots.items()})


_STAR_I = CAMERAS["photometrics-star-i"].replace(cx=262.0, cy=212.0, kappa1=-6.0e-4)
_NCC_SHOTS = {"z00.png": [0, 0, 0], "z20.png": [0, 0, 20], "z40.png": [0, 0, 40]}

PRESETS = {
    "tsai-ncc": Preset("tsai-ncc", _STAR_I.replace(focal_mm=70.0), _willson_pose(30, 1, 2, [-100, -85, 2000]),
                       _grid_mask(_NCC_SHOTS), (576, 480), tuple(_NCC_SHOTS)),
    "tsai-cc": Preset("tsai-cc", _STAR_I.replace(focal_mm=270.0), _willson_pose(20, 5, 88, [150, -75, 6600]),
                      _grid_mask({}), (576, 480), ("cc.png",)),
}

#: Render defaults of ``calib render`` (they look like a real mask photo).
DEFAULTS = {"blur_px": 0.7, "vignetting": 0.25, "sensor_noise": 2.0, "supersample": 4}


def preset(name: str) -> Preset:
    from calib.errors import InputError
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r}: expected one of {', '.join(PRESETS)}", "--preset")
    return PRESETS[name]


def exact_points(p: Preset) -> list:
    """Per image: (ids (N,), p_world (N, 3) mm, uv (N, 2) exact px with distortion)."""
    out = []
    for offset in p.offsets():
        p_world = p.mask.world_points(p.mask.points_mask(), offset)
        p_cam = p_world @ p.camera_from_world[:3, :3].T + p.camera_from_world[:3, 3]
        out.append((np.arange(len(p_world)), p_world, p.camera.project(p_cam)))
    return out


def render_dataset(p: Preset, out_dir: str, *, seed: int = 0, noise_px: float = 0.0, blur_px: float | None = None,
                   vignetting: float | None = None, sensor_noise: float | None = None,
                   supersample: int | None = None) -> list:
    """Write a preset's dataset into ``out_dir`` (which must exist); return the paths written.

    Files: the images; ``camera.yaml`` (the true camera, model tsai); ``mask.yaml``
    (with ``shots`` for a z-stage); ``truth.json`` (world_from_camera,
    camera_from_world, focal_length_mm, sx, kappa1, and for every image the id, world
    point and exact pixel of every point); ``points.txt`` (all points in Tsai's format,
    exact, or with Gaussian noise of ``noise_px`` px). The same arguments give
    byte-identical files.
    """
    opts = {k: (DEFAULTS[k] if v is None else v) for k, v in
            dict(blur_px=blur_px, vignetting=vignetting, sensor_noise=sensor_noise, supersample=supersample).items()}
    rng = np.random.default_rng(seed)
    written = []
    points = exact_points(p)
    world_from_mask = p.mask.world_from_mask
    for name, offset in zip(p.images, p.offsets()):
        world_from_view = make_transform(world_from_mask[:3, :3], world_from_mask[:3, 3] + offset)
        camera_from_mask = p.camera_from_world @ world_from_view
        image, _ = render_view(p.mask, p.camera, camera_from_mask, p.image_size, supersample=opts["supersample"],
                               blur_px=opts["blur_px"], vignetting=opts["vignetting"], noise=opts["sensor_noise"],
                               rng=rng, background=60)
        ok, png = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        path = os.path.join(out_dir, name)
        write_atomic(path, png.tobytes())
        written.append(path)
    cam = p.camera
    camera_doc = {"model": "tsai", "ncx": cam.ncx, "nfx": cam.nfx, "sensor_dx_mm": cam.sensor_dx_mm,
                  "sensor_dy_mm": cam.sensor_dy_mm, "sx": cam.sx, "cx": cam.cx, "cy": cam.cy,
                  "focal_mm": cam.focal_mm, "kappa1": cam.kappa1}
    if cam.dist_coeffs is not None:
        camera_doc["dist_coeffs"] = [float(v) for v in cam.dist_coeffs]
    mask_doc = {"type": p.mask.type, "rows": p.mask.rows, "cols": p.mask.cols, "spacing_mm": p.mask.spacing_mm,
                "origin_dot": p.mask.origin_dot, "world_from_mask": world_from_mask.tolist()}
    if p.mask.shots:
        mask_doc["shots"] = {k: [float(x) for x in v] for k, v in p.mask.shots.items()}
    header = f"# calib render --preset {p.name} --seed {seed}: the true camera\n"
    mask_header = f"# calib render --preset {p.name}\n"
    for name, text in (("camera.yaml", header + yaml.safe_dump(camera_doc, sort_keys=False)),
                       ("mask.yaml", mask_header + yaml.safe_dump(mask_doc, sort_keys=False))):
        path = os.path.join(out_dir, name)
        write_atomic(path, text)
        written.append(path)
    world_from_camera = np.linalg.inv(p.camera_from_world)
    truth = {"preset": p.name, "seed": seed, "noise_px": noise_px, "render": opts,
             "world_from_camera": world_from_camera.tolist(),
             "camera_from_world": {"rvec": rvec_from_matrix(p.camera_from_world[:3, :3]).tolist(),
                                   "tvec": p.camera_from_world[:3, 3].tolist()},
             "focal_length_mm": cam.focal_mm, "sx": cam.sx, "kappa1": cam.kappa1,
             "dist_coeffs": None if cam.dist_coeffs is None else list(cam.dist_coeffs),
             "images": {name: {"ids": ids.tolist(), "p_world": pw.tolist(), "uv_px": uv.tolist()}
                        for name, (ids, pw, uv) in zip(p.images, points)}}
    path = os.path.join(out_dir, "truth.json")
    write_atomic(path, json.dumps(truth, indent=1) + "\n")
    written.append(path)
    p_all = np.vstack([pw for _, pw, _ in points])
    uv_all = np.vstack([uv for _, _, uv in points])
    if noise_px > 0:
        uv_all = uv_all + rng.normal(0.0, noise_px, uv_all.shape)
    path = os.path.join(out_dir, "points.txt")
    save_points(path, p_all, uv_all, header=f"calib render --preset {p.name} --seed {seed}, "
                f"pixel noise {noise_px} px (exact pixels are in truth.json)")
    written.append(path)
    return written


def load_truth(path: str) -> dict:
    """Read ``truth.json`` back, with arrays as numpy arrays."""
    with open(path, encoding="utf-8") as fh:
        t = json.load(fh)
    t["world_from_camera"] = np.array(t["world_from_camera"])
    for im in t["images"].values():
        for k in ("ids", "p_world", "uv_px"):
            im[k] = np.array(im[k])
    return t
