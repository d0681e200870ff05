"""Pose, focal length and S_x of one view, from a points file or from images of a mask.

Estimate world_from_camera, the focal length f and the scale factor S_x of one view:
paper 2's line system (eq 9), then the translation by point least squares (eqs 11-16), then
(method refined, the default) maximum-likelihood refinement on the pixels with the
uncertainty of every estimate. Planar targets use the coplanar reduced system.

f follows the camera file: an opencv camera matrix (or an OpenCV FileStorage calibration) is
a calibration, so f is kept (solvePnP's answer); a tsai camera's focal_mm is a nominal value,
so f is estimated from it (paper 2). --estimate f or --fix-focal overrides it. f is in mm, or
in px for an opencv camera file without pixel_size_mm (JSON focal_length and
focal_length_unit). The orientation is given as world_from_camera's z-y-x Euler angles tilt,
swing and spin, R = Rz(tilt) Ry(swing) Rx(spin) (JSON euler_zyx_deg).

With --mask, one image gives one view; images listed in the mask's `shots` together give one
non-coplanar view; any other images are a batch, in which a failed image is reported and
skipped (exit code 1).
"""

from __future__ import annotations

import os
import sys

import numpy as np

from ..camera import load_camera
from ..errors import DegenerateConfigurationError, InputError, UsageError
from ..extrinsics import METHODS, solve_extrinsics, solve_views
from ..extrinsics.robust import THRESHOLD_SIGMAS
from ..io import load_points, save_points, write_json, write_opencv_yaml
from ..pictures import write_overlays
from ..targets import load_mask
from . import _progress, _workpoint
from ._batch import detect_images, plan_image_outputs, report_failures
from ._output import Outputs
from ._parsing import add_command, check_image_source, check_positive, parse_estimate

EPILOG = """examples:
  calib extrinsics --camera camera.yaml --points NCC_CD.DAT
  calib extrinsics --camera camera.yaml --points pts.csv --fix-focal --json pose.json
  calib extrinsics --camera left_intrinsics.yml --mask board.yaml left*.jpg \\
                   --json poses.json --yaml poses.yml --overlay overlays/ --jobs 2
"""


def add_parser(sub) -> None:
    """Add ``calib extrinsics`` to the subcommands ``sub``."""
    ext = add_command(sub, "extrinsics", sys.modules[__name__], epilog=EPILOG)
    ext.add_argument("--camera", required=True, metavar="CAMERA.yaml",
                     help="camera file: model tsai, model opencv, or an OpenCV FileStorage calibration")
    source = ext.add_mutually_exclusive_group(required=True)
    source.add_argument("--points", metavar="FILE",
                        help="points file: 'xw yw zw Xf Yf' lines (Tsai) or CSV with header x,y,z,u,v")
    source.add_argument("--mask", metavar="MASK.yaml", help="mask file; give the images after the options")
    ext.add_argument("images", nargs="*", metavar="IMAGE", help="images of the mask (with --mask)")
    ext.add_argument("--method", choices=METHODS, default="refined",
                     help="refined (default): the paper's linear solution, then maximum-likelihood "
                     "Levenberg-Marquardt with uncertainty; linear: the paper's method alone")
    ext.add_argument("--estimate", default="", metavar="LIST",
                     help="f: estimate f even from a calibrated (opencv) camera file; with refined, also any "
                     "of sx,center,kappa1,k1,k2 (comma-separated)")
    ext.add_argument("--pixel-sigma", type=float, default=None, metavar="PX",
                     help="known pixel noise for the covariance (default: from the residuals)")
    ext.add_argument("--robust", action="store_true",
                     help="MSAC with minimal sets, then the method on the inliers (JSON key inliers)")
    ext.add_argument("--ransac-threshold", type=float, default=None, metavar="PX",
                     help="inlier threshold on the reprojection error with --robust (default: derived from "
                     f"the data, {THRESHOLD_SIGMAS:g} robust standard deviations of the residuals)")
    ext.add_argument("--fix-focal", action="store_true",
                     help="keep f from the camera file (focal_mm), also for a tsai camera")
    ext.add_argument("--fix-sx", action="store_true", help="keep S_x from the camera file")
    ext.add_argument("--pivot", default="auto", choices=("auto", "r22"),
                     help="normalisation of eq 9: r22 as in the paper, or auto (r22 unless it is near 0)")
    ext.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")
    ext.add_argument("--yaml", metavar="OUT.yml",
                     help="write camera_matrix, distortion_coefficients and per-view poses as OpenCV FileStorage "
                     "('-' for stdout)")
    ext.add_argument("--overlay", metavar="DIR", help="with --mask: write one PNG per image into DIR "
                     "(detected, reprojected, residuals x20, world axes)")
    ext.add_argument("--points-out", metavar="DIR",
                     help="with --mask: write each view's detected correspondences as DIR/<image>.txt (Tsai format)")
    ext.add_argument("--jobs", type=int, default=1, metavar="N", help="with --mask: detect in N processes (default 1)")
    _workpoint.add_arguments(ext, "the world frame (of the points or the mask)")


def run(args) -> bool:
    """Run ``calib extrinsics``; True when every input gave a result."""
    check_image_source(args)
    _workpoint.check_arguments(args, "world", "an extrinsics result (world_from_camera)")
    if (args.work_point or args.plot) and args.method != "refined":
        raise UsageError("--work-point and --plot need the uncertainty of --method refined")
    outputs = Outputs.plan(args, [("camera file", args.camera), ("points file", args.points),
                                  ("mask file", args.mask), *(("image", p) for p in args.images)],
                           files=("json", "yaml", "plot"), folders=("overlay", "points_out"))
    check_positive("--pixel-sigma", args.pixel_sigma)
    estimate = parse_estimate(args.estimate, fix_focal=args.fix_focal)
    if any(e != "f" for e in estimate) and args.method != "refined":
        raise UsageError("--estimate " + ",".join(e for e in estimate if e != "f") + " needs --method refined")
    check_positive("--ransac-threshold", args.ransac_threshold)
    camera = load_camera(args.camera)
    if args.fix_focal and camera.focal_mm is None:
        raise InputError("--fix-focal needs focal_mm in the camera file", f"camera file {args.camera}")
    # f follows the camera file (kept for an opencv camera matrix, estimated for tsai) unless overridden
    options = dict(method=args.method, fix_focal=True if args.fix_focal else None, fix_sx=args.fix_sx,
                   pivot=args.pivot, estimate=estimate, pixel_sigma=args.pixel_sigma, robust=args.robust,
                   ransac_threshold_px=args.ransac_threshold)
    if args.mask:
        return _from_images(args, camera, options, outputs)
    p_world, uv_px = load_points(args.points)
    _progress.stage(f"solving {len(p_world)} points")
    try:
        result = solve_extrinsics(p_world, uv_px, camera, **options)
    except InputError as exc:
        raise exc.with_source(f"points file {args.points}") from None
    except DegenerateConfigurationError as exc:
        raise DegenerateConfigurationError(f"points file {args.points}: degenerate configuration: {exc}",
                                           rank=exc.rank, condition_number=exc.condition_number) from None
    for w in result.warnings:
        print(f"calib: warning: points file {args.points}: {w}", file=sys.stderr)
    if not outputs.to_stdout:
        print(result.summary())
    data = result.to_dict()
    with outputs:
        _workpoint.extrinsics_report(args, result, outputs, data)
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.yaml:
            outputs.write(args.yaml, write_opencv_yaml, [(args.points, result)])
    return True


def _from_images(args, camera, options, outputs) -> bool:
    mask = load_mask(args.mask)
    single = len(args.images) == 1 or all(mask.shot_offset(p) is not None for p in args.images)
    if args.plot and not single:
        raise UsageError("--plot maps the σ of one view: give one image (or the mask's shots)")
    stems = plan_image_outputs(outputs, args.images, overlay=args.overlay, points_out=args.points_out, mask=mask)
    batch = solve_views(detect_images(args.images, mask, args.jobs), mask, camera, **options)
    report_failures(batch.errors, fatal=single and not batch.views)  # a single view: nothing to write
    for view in batch.views:
        for w in view.result.warnings:
            print(f"calib: warning: {view.name}: {w}", file=sys.stderr)
    if not outputs.to_stdout:
        for view in batch.views:
            print(f"== {view.name}: {view.result.n_points} points detected")
            print(view.result.summary())
        if not single:
            print(f"{len(batch.views)} views solved, {len(batch.errors)} failed")
    data = batch.views[0].to_dict() if single else batch.to_dict()
    with outputs:
        for i, view in enumerate(batch.views):  # each view's work point into its JSON
            _workpoint.extrinsics_report(args, view.result, outputs, data if single else data["views"][i],
                                         "" if single else view.name)
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.yaml and batch.views:
            outputs.write(args.yaml, write_opencv_yaml, [(v.name, v.result) for v in batch.views])
        if args.points_out:
            for view in batch.views:
                stem = "shots" if len(view.images) > 1 else stems[view.images[0]]
                uv = np.vstack([d.uv_px for d in view.detections])
                outputs.write(os.path.join(args.points_out, stem + ".txt"), save_points, view.world_points(mask), uv)
        if args.overlay:
            records = [r for view in batch.views for r in view.reprojections(mask)]
            write_overlays(args.overlay, records, stems, write=outputs.write_bytes)
    return not batch.errors
