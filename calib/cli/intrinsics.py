"""Camera intrinsics from many views of a mask (images) or of known points (points files).

Calibrate the camera: OpenCV's model (fx, fy, cx, cy and dist_coeffs k1, k2, p1, p2, k3,
k4-k6) or Tsai's (f, S_x, C_x, C_y and kappa1), with every view's pose. The start is Zhang's
closed-form method on the planar views, or paper 2's linear method on a non-coplanar one; then
maximum-likelihood Levenberg-Marquardt on the pixels of all views together (docs/intrinsics.md).

--estimate lists the terms to estimate. Distortion terms are estimated only when listed
(default: k1,k2,p1,p2 for opencv, kappa1 for tsai); the projection terms (fx,fy,cx,cy or
f,sx,cx,cy) are all estimated unless some of them are listed. The camera file gives the pixel
pitch and the values of the terms that are kept. Tsai's S_x needs a non-coplanar view (a 3-D
target or z-stage shots).

With --mask, every image is one view, and the images listed in the mask's `shots` together
form one non-coplanar view; an image in which the mask is not found is reported and skipped
(exit code 1). --yaml writes the camera file (OpenCV FileStorage) that calib extrinsics and
calib handeye read.
"""

from __future__ import annotations

import os
import sys
from types import SimpleNamespace

import numpy as np

from ..camera import load_camera
from ..errors import DegenerateConfigurationError, InputError, UsageError
from ..intrinsics import MODELS, View, calibrate_intrinsics, parameter_names, views_from_detections
from ..intrinsics.pictures import coverage_warning, picture_names, write_pictures
from ..io import load_points, save_points, write_json
from ..targets import detect_all, load_mask, write_overlays
from ..targets.views import View as SolvedView
from ..targets.views import output_stems
from ..transforms import apply_transform, invert_transform
from . import _progress
from ._output import Outputs
from ._parsing import add_command, check_image_source, check_positive

EPILOG = """examples:
  calib intrinsics --camera start.yaml --mask board.yaml left*.jpg --yaml camera.yml --json result.json
  calib intrinsics --camera start.yaml --points view1.txt view2.txt view3.txt --model tsai
"""


def add_parser(sub) -> None:
    """Add ``calib intrinsics`` to the subcommands ``sub``."""
    p = add_command(sub, "intrinsics", sys.modules[__name__], epilog=EPILOG)
    p.add_argument("--camera", required=True, metavar="START.yaml",
                   help="start camera file (pixel pitch, and the values of the terms that are kept)")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--points", nargs="+", metavar="VIEW.txt",
                        help="points files, one per view: 'xw yw zw Xf Yf' lines (Tsai) or CSV x,y,z,u,v")
    source.add_argument("--mask", metavar="MASK.yaml", help="mask file; give the images after the options")
    p.add_argument("images", nargs="*", metavar="IMAGE", help="images of the mask (with --mask)")
    p.add_argument("--model", choices=MODELS, default="opencv",
                   help="opencv (default): fx, fy, cx, cy and dist_coeffs; tsai: f, sx, cx, cy, kappa1")
    p.add_argument("--estimate", default=None, metavar="LIST",
                   help="terms to estimate, comma-separated (default: the projection terms and k1,k2,p1,p2 for "
                   "opencv, kappa1 for tsai)")
    p.add_argument("--robust", action="store_true",
                   help="drop the views and points beyond 5 robust sigmas and fit again (JSON rejected)")
    p.add_argument("--distance", type=float, default=None, metavar="MM",
                   help="depth of the projection uncertainty (default: the median view distance)")
    p.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")
    p.add_argument("--yaml", metavar="OUT.yml", help="write the camera file (OpenCV FileStorage; '-' for stdout)")
    p.add_argument("--overlay", metavar="DIR", help="with --mask: write one reprojection PNG per image into DIR")
    p.add_argument("--points-out", metavar="DIR",
                   help="with --mask: write each view's correspondences as DIR/<image>.txt (Tsai format)")
    p.add_argument("--plot", metavar="DIR",
                   help="write residual, coverage and projection-uncertainty pictures (PNG) into DIR")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="with --mask: detect in N processes (default 1)")


def run(args) -> bool:
    """Run ``calib intrinsics``; True when every input gave a result."""
    check_image_source(args)
    check_positive("--distance", args.distance)
    try:
        parameter_names(args.model, args.estimate)
    except InputError as exc:
        raise UsageError(f"--estimate: {exc}") from None
    inputs = [("camera file", args.camera), ("mask file", args.mask), *(("image", p) for p in args.images),
              *(("points file", p) for p in args.points or ())]
    outputs = Outputs.plan(args, inputs, files=("json", "yaml"), folders=("overlay", "points_out", "plot"))
    camera = load_camera(args.camera)
    mask, stems, errors = None, {}, []
    if args.mask:
        mask = load_mask(args.mask)
        images = list(dict.fromkeys(args.images))
        shots = [p for p in images if mask.shot_offset(p) is not None]
        combined = len(shots) > 1
        stems = output_stems(images, reserved=("shots",) if combined else ())
        outputs.folder("--overlay", args.overlay, [stems[p] + ".png" for p in images])
        outputs.folder("--points-out", args.points_out, [stems[p] + ".txt" for p in images
                                                         if not (combined and p in shots)]
                       + (["shots.txt"] if combined else []))
        detected = detect_all(images, mask, jobs=args.jobs, progress=_progress.counter("detecting", "images"))
        by_path = {p: d for p, d, e in detected if e is None}
        views, errors = views_from_detections(detected, mask)
        if not views:  # nothing to calibrate: the command fails with the first error, each one said once
            for _, error in errors[1:]:
                print(f"calib: error: {' '.join(str(error).split())}", file=sys.stderr)
            raise errors[0][1]
        for _, error in errors:
            print(f"calib: error: {' '.join(str(error).split())}", file=sys.stderr)
    else:
        views = []
        for path in args.points:
            p, uv = load_points(path)
            views.append(View(p, uv, path))
    picture_stems = {v.name: _picture_stem(v, stems) for v in views}
    if args.plot:
        outputs.folder("--plot", args.plot, picture_names(list(picture_stems.values()), projection=True))
    _progress.stage(f"fitting {len(views)} views")
    try:
        result = calibrate_intrinsics(views, camera, model=args.model, estimate=args.estimate, robust=args.robust)
    except DegenerateConfigurationError as exc:
        n = len(views)
        what = f"the {n} view{'s' if n != 1 else ''} of the {'images' if mask is not None else 'points files'}"
        raise DegenerateConfigurationError(f"{what}: degenerate configuration: {exc}", rank=exc.rank,
                                           condition_number=exc.condition_number) from None
    data = result.to_dict(args.distance)
    if mask is not None:
        data["errors"] = [{"image": p, "error": " ".join(str(e).split())} for p, e in errors]
    uv_all = np.vstack([v.uv_px for v in result.views])
    for warning in [*result.warnings, coverage_warning(result.image_size, uv_all)]:
        if warning:
            print(f"calib: warning: {warning}", file=sys.stderr)
    if not outputs.to_stdout:
        print(result.summary())
        sigma = data["uncertainty"]["projection_sigma_px"]
        print(f"  projection sigma at {sigma['distance_mm']:.4g} mm: centre {sigma['center']:.3g} px, "
              f"max {sigma['max']:.3g} px")
        if mask is not None:
            print(f"{len(result.views)} views calibrated, {len(errors)} images failed")
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.yaml:
            outputs.write(args.yaml, lambda path: result.write_camera(path))
        if args.points_out:
            for fit in result.views:
                stem = "shots" if len(fit.images) > 1 else stems[fit.images[0]]
                outputs.write(os.path.join(args.points_out, stem + ".txt"), save_points, fit.p_view_mm, fit.uv_px)
        if args.overlay:
            solved = _overlay_views(result, mask, by_path)
            write_overlays(args.overlay, solved, mask, stems=stems, write=outputs.write_bytes)
        if args.plot:
            staged = outputs.stage_folder(args.plot)
            distance = data["uncertainty"]["projection_sigma_px"]["distance_mm"]
            us, vs, sigma = result.projection_sigma_map(distance)
            pictures = [{"name": picture_stems[v.name], "uv_px": v.uv_px, "residual_px": v.residuals_px}
                        for v in result.views]
            for path in write_pictures(staged, image_size=result.image_size, views=pictures,
                                       projection=(us, vs, sigma, distance)):
                outputs.add_staged(os.path.join(args.plot, os.path.basename(path)), path)
    return not errors


def _picture_stem(view, stems: dict) -> str:
    """The name of a view in the pictures: its image's output stem (as --overlay's), "shots",
    or its points file's name without the extension."""
    if len(view.images) > 1:
        return "shots"
    if view.images:
        return stems[view.images[0]]
    return os.path.splitext(os.path.basename(view.name))[0]


def _overlay_views(result, mask, by_path: dict) -> list:
    """The views as :func:`calib.targets.write_overlays` draws them: every detected point
    reprojected with the solved camera and the view's pose."""
    out = []
    for fit in result.views:
        detections = [by_path[p] for p in fit.images]
        p = np.vstack([mask.world_points(d.p_mask, mask.shot_offset(path)) for path, d in zip(fit.images, detections)])
        uv = np.vstack([d.uv_px for d in detections])
        residuals = result.camera.project(apply_transform(fit.camera_from_view, p)) - uv
        solved = SimpleNamespace(residuals_px=residuals, world_from_camera=invert_transform(fit.camera_from_view),
                                 camera=result.camera, rms_px=fit.rms_px)
        out.append(SolvedView(list(fit.images), detections, [mask.shot_offset(q) for q in fit.images], solved))
    return out

