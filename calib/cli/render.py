"""Write a synthetic Tsai-like dataset with exact truth.

Render a preset with OpenCV: images of the mask through the exact plane homography and the
lens distortion, with blur, vignetting and sensor noise; plus camera.yaml, mask.yaml (with
shots for z-stage presets), truth.json and points.txt.
"""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np

from ..errors import UsageError
from ._output import Outputs
from ._parsing import add_command

EPILOG = """examples:
  calib render --preset tsai-ncc --out ncc/ --seed 1
  calib extrinsics --camera ncc/camera.yaml --mask ncc/mask.yaml ncc/*.png
  calib render --preset stereo --out pair/
  cd pair && calib rig --mask mask.yaml --camera left=left.yaml --images left='left-*.png' \\
                       --camera right=right.yaml --images right='right-*.png'
"""


def add_parser(sub) -> None:
    """Add ``calib render`` to the subcommands ``sub``."""
    ren = add_command(sub, "render", sys.modules[__name__], epilog=EPILOG)
    ren.add_argument("--preset", required=True,
                     help="tsai-ncc (z-stage, 3 images), tsai-cc (coplanar), or a camera rig: stereo (two cameras, "
                     "13 placements) or rig4 (four cameras around a station, 30 placements, partial overlap); or a "
                     "stereo rig on a robot: rig-handeye (12 stations, poses.csv, rig.json: calib handeye --rig)")
    ren.add_argument("--out", required=True, metavar="DIR", help="output folder (made if missing)")
    ren.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    ren.add_argument("--noise-px", type=float, default=0.0, metavar="S",
                     help="Gaussian noise (px) added to points.txt (default 0: exact)")
    ren.add_argument("--sensor-noise", type=float, default=None, metavar="G",
                     help="Gaussian grey-level noise of the images (default 2)")
    ren.add_argument("--blur", type=float, default=None, metavar="PX", help="Gaussian blur sigma, px (default 0.7)")
    ren.add_argument("--vignetting", type=float, default=None, metavar="V",
                     help="brightness loss at the corners, 0..1 (default 0.25)")
    ren.add_argument("--supersample", type=int, default=None, metavar="N", help="anti-aliasing factor (default 4)")
    ren.add_argument("--kappa1", type=float, default=None, metavar="K",
                     help="Tsai radial distortion, 1/mm^2 (default: the preset's, -6e-4)")
    ren.add_argument("--k1", type=float, default=None, help="OpenCV radial k1 instead of kappa1 (rendered by remap)")
    ren.add_argument("--k2", type=float, default=None, help="OpenCV radial k2 instead of kappa1")


def run(args) -> bool:
    """Run ``calib render``."""
    from calib_synth.presets import preset, render_dataset  # calib_synth is the validation kit: imported only here
    from calib_synth.rig import RIG_PRESETS

    if args.preset in RIG_PRESETS or args.preset == "rig-handeye":
        return _render_rig(args)
    p = preset(args.preset)
    for name in ("noise_px", "sensor_noise", "blur", "vignetting"):
        v = getattr(args, name)
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a number >= 0, got {v}")
    if args.vignetting is not None and args.vignetting >= 1:
        raise UsageError(f"--vignetting must be below 1, got {args.vignetting}")
    if args.supersample is not None and not 1 <= args.supersample <= 16:
        raise UsageError(f"--supersample must be 1..16, got {args.supersample}")
    if args.kappa1 is not None and (args.k1 is not None or args.k2 is not None):
        raise UsageError("give --kappa1 or --k1/--k2, not both")
    for name in ("kappa1", "k1", "k2"):
        v = getattr(args, name)
        if v is not None and not np.isfinite(v):
            raise UsageError(f"--{name} must be a finite number, got {v}")
    if args.kappa1 is not None:
        p = dataclasses.replace(p, camera=p.camera.replace(kappa1=args.kappa1))
    elif args.k1 is not None or args.k2 is not None:
        dist = (args.k1 or 0.0, args.k2 or 0.0, 0.0, 0.0, 0.0)
        p = dataclasses.replace(p, camera=p.camera.replace(kappa1=0.0, dist_coeffs=dist, distortion_matrix=None))
    outputs = Outputs.plan(args, [], folders=("out",))
    with outputs:
        staged = outputs.stage_folder(args.out)
        for path in render_dataset(p, staged, seed=args.seed, noise_px=args.noise_px, blur_px=args.blur,
                                   vignetting=args.vignetting, sensor_noise=args.sensor_noise,
                                   supersample=args.supersample):
            outputs.add_staged(os.path.join(args.out, os.path.relpath(path, staged)), path)
    return True


def _render_rig(args) -> bool:
    """``calib render --preset stereo``, ``rig4`` or ``rig-handeye``: the rig's images, camera files (or
    rig.json and poses.csv), mask and truth."""
    from calib_synth.presets import DEFAULTS
    from calib_synth.rig import render_rig, rig_preset
    from calib_synth.rig_cell import RIG_HANDEYE_SEED, RIG_HANDEYE_STATIONS, make_rig_cell, render_rig_cell

    for name in ("noise_px", "kappa1", "k1", "k2"):
        if getattr(args, name) not in (None, 0.0):
            raise UsageError(f"--{name.replace('_', '-')} is not an option of the rig presets")
    opts = {k: (DEFAULTS[k] if getattr(args, a) is None else getattr(args, a)) for k, a in
            (("blur_px", "blur"), ("vignetting", "vignetting"), ("sensor_noise", "sensor_noise"),
             ("supersample", "supersample"))}
    outputs = Outputs.plan(args, [], folders=("out",))
    with outputs:
        staged = outputs.stage_folder(args.out)
        if args.preset == "rig-handeye":  # a stereo rig on a robot's flange, with the robot poses
            rc = make_rig_cell(np.random.default_rng(RIG_HANDEYE_SEED), RIG_HANDEYE_STATIONS)
            paths = render_rig_cell(rc, staged, seed=args.seed, **{**opts, "supersample": args.supersample or 2})
        else:
            paths = render_rig(rig_preset(args.preset), staged, seed=args.seed, **opts)
        for path in paths:
            outputs.add_staged(os.path.join(args.out, os.path.relpath(path, staged)), path)
    return True
