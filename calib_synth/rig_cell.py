"""A rig of cameras on a robot with exact truth: the cell of :func:`calib_synth.cell.make_cell`
with its camera as the rig's first, and more cameras beside it on the same mount.

Eye-in-hand the rig is on the flange (truth flange_from_rig, world_from_mask); eye-to-hand it is
fixed and the mask is on the flange (world_from_rig, flange_from_mask). The first camera is the
rig frame and sees the whole mask at every station (the cell's stations); the others, 250 mm to
its side (and 130 mm above it with three cameras), toed in towards the mask, see it where the
whole mask falls in their image with a 30 px margin: any subset of the cameras sees a station,
each camera some. Pixels are each camera's projection of the true
``camera_from_rig @ rig_from_mask_k`` at the true robot pose.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from calib.handeye.rig_model import RigCameras
from calib.io import write_atomic
from calib.transforms import apply_transform, invert_transform, make_transform, matrix_from_euler_zyx
from calib_synth.cell import CELL_CAMERA, Cell, make_cell

__all__ = ["RigCell", "make_rig_cell", "RIG_CELL_OFFSETS", "render_rig_cell"]

#: rig_from_camera of the cameras after the first: (z-y-x Euler deg, position mm).
RIG_CELL_OFFSETS = (((0.0, -12.0, 0.0), (250.0, 0.0, 0.0)), ((0.0, 0.0, -9.0), (0.0, -130.0, 0.0)))


@dataclass
class RigCell:
    """A cell (:class:`calib_synth.cell.Cell`, its camera the rig's first) and the rig on it.

    Attributes
    ----------
    cell : Cell
        X is flange_from_rig (eye-in-hand) or world_from_rig (eye-to-hand), Y the mask pose.
    rig : RigCameras
        The true cameras and camera_from_rig.
    """

    cell: Cell
    rig: RigCameras

    def rig_from_mask(self, k: int) -> np.ndarray:
        """True rig_from_mask (4, 4) at station k."""
        return self.cell.camera_from_mask(k)

    def pixels(self, c: int, k: int) -> np.ndarray | None:
        """Exact pixels (N, 2) of the mask in camera c at station k, or None when the whole mask is
        not in its image with a 30 px margin (or behind it)."""
        cm = self.rig.camera_from_rig[c] @ self.rig_from_mask(k)
        p = apply_transform(cm, self.cell.mask.points_mask())
        if np.any(p[:, 2] <= 0):
            return None
        uv = self.rig.cameras[c].project(p)
        if (uv.min(axis=0) > 30).all() and (uv.max(axis=0) < np.array(self.cell.image_size) - 30).all():
            return uv
        return None

    def views(self, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> list:
        """Per station {camera name: (points_mask (N, 3), pixels (N, 2))} (calibrate_rig_hand_eye's
        ``views``), exact or with Gaussian pixel noise of σ ``noise_px`` per axis."""
        rng = rng or np.random.default_rng(0)
        p = self.cell.mask.points_mask()
        out = []
        for k in range(self.cell.n_stations):
            view = {}
            for c, name in enumerate(self.rig.names):
                uv = self.pixels(c, k)
                if uv is not None:
                    view[name] = (p, uv + rng.normal(0.0, noise_px, uv.shape) if noise_px > 0 else uv)
            out.append(view)
        return out

    def rig_json(self) -> dict:
        """The rig as ``calib rig --json`` writes it (``cameras``, ``reference``): what ``calib handeye
        --rig`` reads."""
        cams = []
        for c, (name, cam) in enumerate(zip(self.rig.names, self.rig.cameras)):
            cams.append({"name": name, "camera_matrix": cam.camera_matrix().tolist(),
                         "dist_coeffs": [float(v) for v in (cam.dist_coeffs or ())],
                         "rig_from_camera": self.rig.rig_from_camera(c).tolist(),
                         "image_size": list(self.cell.image_size)})
        return {"cameras": cams, "reference": self.rig.names[0]}

    def truth(self) -> dict:
        """JSON-ready truth: the cell's, X named flange_from_rig / world_from_rig, every camera's
        rig_from_camera and its hand-eye transform."""
        out = self.cell.truth()
        x_old, x_new = ("flange_from_camera", "flange_from_rig") if self.cell.eye_in_hand else \
            ("world_from_camera", "world_from_rig")
        out[x_new] = out.pop(x_old)
        out["cameras"] = {n: {"rig_from_camera": self.rig.rig_from_camera(c).tolist(),
                              x_old: (self.cell.X @ self.rig.rig_from_camera(c)).tolist()}
                          for c, n in enumerate(self.rig.names)}
        return out


def make_rig_cell(rng: np.random.Generator, n_stations: int = 20, *, n_cameras: int = 2, eye_in_hand: bool = True,
                  **cell_options) -> RigCell:
    """A random rig cell (module docstring): ``n_cameras`` (2 or 3) cameras, ``n_stations`` robot
    stations; ``cell_options`` go to :func:`calib_synth.cell.make_cell` (robot_noise,
    kinematic_errors, distance_mm, max_tilt_deg ...). The cameras are OpenCV models
    (the cell camera's pixel grid, no distortion, each centre a little off)."""
    if n_cameras not in (2, 3):
        raise ValueError(f"n_cameras must be 2 or 3, got {n_cameras}")
    cell = make_cell(rng, n_stations, eye_in_hand=eye_in_hand, camera=CELL_CAMERA, **cell_options)
    K = CELL_CAMERA.camera_matrix()
    cameras, poses = [], [np.eye(4)]
    for c in range(n_cameras):
        Kc = K.copy()
        Kc[:2, 2] += (4.0 * c - 3.0, 2.0 - 3.0 * c)
        cameras.append(type(CELL_CAMERA).from_camera_matrix(Kc, (-0.05 + 0.01 * c, 0.02, 0.0, 0.0)))
    for euler, t in RIG_CELL_OFFSETS[:n_cameras - 1]:
        poses.append(invert_transform(make_transform(matrix_from_euler_zyx(*np.radians(euler)), t)))
    names = ("left", "right", "top")[:n_cameras]
    cell = Cell(cameras[0], cell.mask, cell.eye_in_hand, cell.X, cell.Y, cell.world_from_flange_true,
                cell.world_from_flange, cell.image_size, cell.cartesian, cell.robot_nominal, cell.robot_true,
                cell.joints_rad, cell.joints_reported_rad, cell.kinematic_errors)
    return RigCell(cell, RigCameras(names, tuple(cameras), np.array(poses), names[0]))


#: ``calib render --preset rig-handeye``: the seed of its cell and its stations.
RIG_HANDEYE_SEED, RIG_HANDEYE_STATIONS = 25, 12


def render_rig_cell(rc: RigCell, out_dir: str, *, seed: int = 0, blur_px: float = 0.7, vignetting: float = 0.25,
                    sensor_noise: float = 2.0, supersample: int = 2) -> list:
    """Write a rig cell's dataset into ``out_dir`` (which must exist) for ``calib handeye --rig``; return
    the paths written: ``NAME-KK.png`` for every station KK that camera NAME sees, ``poses.csv`` (one row
    ``KK`` per station, world_from_flange as the robot reports it, 4 × 4 row-major, mm), ``rig.json``
    (the rig as ``calib rig --json`` writes it), ``mask.yaml`` and ``truth.json``."""
    from calib_synth.render import render_view
    from calib_synth.rig import OpenCVLens

    rng = np.random.default_rng(seed)
    written = []
    for k in range(rc.cell.n_stations):
        for c, name in enumerate(rc.rig.names):
            if rc.pixels(c, k) is None:
                continue
            image, _ = render_view(rc.cell.mask, OpenCVLens(rc.rig.cameras[c]),
                                   rc.rig.camera_from_rig[c] @ rc.rig_from_mask(k), rc.cell.image_size,
                                   supersample=supersample, blur_px=blur_px, vignetting=vignetting,
                                   noise=sensor_noise, rng=rng)
            path = os.path.join(out_dir, f"{name}-{k + 1:02d}.png")
            write_atomic(path, cv2.imencode(".png", image)[1].tobytes())
            written.append(path)
    rows = ["image," + ",".join(f"m{i}{j}" for i in range(4) for j in range(4))]
    rows += [f"{k + 1:02d}," + ",".join(f"{v:.12g}" for v in B.ravel())
             for k, B in enumerate(rc.cell.world_from_flange)]
    m = rc.cell.mask
    mask = {"type": m.type, "rows": m.rows, "cols": m.cols, "spacing_mm": m.spacing_mm, "origin_dot": m.origin_dot}
    side = "eye-in-hand" if rc.cell.eye_in_hand else "--eye-to-hand"
    command = ("calib handeye --rig rig.json --mask mask.yaml --robot poses.csv "
               + " ".join(f"--images {n}='{n}-*.png'" for n in rc.rig.names)
               + ("" if rc.cell.eye_in_hand else " --eye-to-hand"))
    for name, text in (("poses.csv", "\n".join(rows) + "\n"),
                       ("rig.json", json.dumps(rc.rig_json(), indent=1) + "\n"),
                       ("mask.yaml", f"# calib render --preset rig-handeye ({side})\n"
                        + yaml.safe_dump(mask, sort_keys=False)),
                       ("truth.json", json.dumps({**rc.truth(), "command": command}, indent=1) + "\n")):
        path = os.path.join(out_dir, name)
        write_atomic(path, text)
        written.append(path)
    return written
