"""Run the main job on the bundled sample (a rendered tsai-ncc z-stage set).

Find the mask in the bundled rendered images (three z-stage shots of Willson's non-coplanar
Tsai setup), solve them as one view with the paper's linear method and with refinement, and
print the result beside the exact truth; then the same on Willson's own NCC_CD.DAT.
"""

from __future__ import annotations

import json
import os
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from ..camera import load_camera
from ..extrinsics import solve_extrinsics, solve_views
from ..io import load_points
from ..targets import detect_all, load_mask
from ..transforms import euler_zyx_from_matrix
from ._parsing import add_command


def add_parser(sub) -> None:
    """Add ``calib demo`` to the subcommands ``sub``."""
    add_command(sub, "demo", sys.modules[__name__])


def _willson_pose(result) -> tuple[np.ndarray, np.ndarray]:
    """T (mm) and (Rx, Ry, Rz) in degrees in Willson's convention P_cam = R P_world + T, R = Rz Ry Rx."""
    cam_from_world = result.camera_from_world
    a, b, g = np.degrees(euler_zyx_from_matrix(cam_from_world[:3, :3]))
    return cam_from_world[:3, 3], np.array([g, b, a])


def sample_path(name: str) -> Path:
    """A bundled sample file: installed as the package ``calib.samples``, or the
    repository's ``samples/`` folder when calib is imported from a source tree."""
    try:
        folder = Path(str(resources.files("calib.samples")))
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parents[2] / "samples"
    return folder / name


def run(args) -> bool:
    """Run ``calib demo``."""
    folder = sample_path("ncc")
    camera = load_camera(folder / "camera.yaml")
    mask = load_mask(folder / "mask.yaml")
    truth = json.loads((folder / "truth.json").read_text())
    images = [str(folder / name) for name in truth["images"]]
    free = camera.replace(focal_mm=None)
    batch = solve_views(detect_all(images, mask), mask, free, method="linear")
    if not batch.views:
        raise batch.errors[0].error
    for failure in batch.errors:
        print(f"calib: error: {failure.message}", file=sys.stderr)

    header = f"{'':36s}{'f mm':>9s}{'Tx mm':>10s}{'Ty mm':>10s}{'Tz mm':>10s}{'Rx deg':>9s}{'Ry deg':>9s}" \
             f"{'Rz deg':>9s}{'sx':>10s}{'rms px':>8s}"

    def row(name, f, T, Rdeg, sx, rms=None):
        rms_s = f"{rms:8.3f}" if rms is not None else f"{'':8s}"
        print(f"{name:36s}{f:9.3f}{T[0]:10.3f}{T[1]:10.3f}{T[2]:10.3f}{Rdeg[0]:9.4f}{Rdeg[1]:9.4f}{Rdeg[2]:9.4f}"
              f"{sx:10.6f}{rms_s}")

    view = batch.views[0]
    res = view.result
    true_cw = np.linalg.inv(np.array(truth["world_from_camera"]))
    a, b, g = np.degrees(euler_zyx_from_matrix(true_cw[:3, :3]))
    print("calib demo: three rendered z-stage shots (samples/ncc, made by `calib render --preset tsai-ncc "
          f"--seed {truth['seed']}`) of a 10x10 dot mask, Willson's Tsai setup with kappa1 = {truth['kappa1']:g}")
    print(f"detected {', '.join(f'{len(d.ids)}' for d in view.detections)} dots in "
          f"{', '.join(os.path.basename(i) for i in view.images)}; the shots make one non-coplanar view "
          f"({res.n_points} points, {res.n_lines} lines); f free, kappa1 known (camera.yaml)")
    print("linear: paper 2's method; refined: maximum likelihood. Willson's convention: "
          "P_cam = R P_world + T, R = Rz Ry Rx\n")
    print(header)
    print("-" * len(header))
    T, Rdeg = _willson_pose(res)
    row("calib linear, from the images", res.focal_length_mm, T, Rdeg, res.sx, res.rms_px)
    refined = solve_views(detect_all(images, mask), mask, free, method="refined").views[0].result
    T, Rdeg = _willson_pose(refined)
    row("calib refined, from the images", refined.focal_length_mm, T, Rdeg, refined.sx, refined.rms_px)
    row("truth (truth.json)", truth["focal_length_mm"], true_cw[:3, 3], [g, b, a], truth["sx"])

    print("\nWillson's own synthetic data NCC_CD.DAT (300 points, with his noise), the same setup:\n")
    ref = yaml.safe_load(sample_path("willson_ncc.yaml").read_text())
    gen, basic = ref["generating"], ref["basic"]
    p_world, uv_px = load_points(sample_path("NCC_CD.DAT"))
    star = load_camera(sample_path("camera_star1.yaml"))
    print(header)
    print("-" * len(header))
    for name, cam in (("calib linear (distortion ignored)", star), ("calib linear (kappa1 known)",
                                                                    star.replace(kappa1=gen["kappa1"]))):
        r = solve_extrinsics(p_world, uv_px, cam, method="linear")
        T, Rdeg = _willson_pose(r)
        row(name, r.focal_length_mm, T, Rdeg, r.sx, r.rms_px)
    r = solve_extrinsics(p_world, uv_px, star, method="refined", estimate=("kappa1", "center", "sx"))
    T, Rdeg = _willson_pose(r)
    row("calib refined (kappa1, centre, sx)", r.focal_length_mm, T, Rdeg, r.sx, r.rms_px)
    row("Willson generating values", gen["f_mm"], gen["T_mm"], gen["R_deg"], gen["sx"])
    row("Willson basic Tsai (Cx,Cy=258,204)", basic["f_mm"], basic["T_mm"], basic["R_deg"], basic["sx"])
    full = ref["full"]
    row("Willson full optimisation", full["f_mm"], full["T_mm"], full["R_deg"], full["sx"])
    print("\nworld_from_camera from the images (refined), the camera pose in the world frame:")
    print(refined.summary())
    return True
