"""Camera intrinsics from many views of a mask (images) or of known points (points files).

Calibrate the camera: OpenCV's model (fx, fy, cx, cy and dist_coeffs k1, k2, p1, p2, k3, the
rational k4-k6, the thin prism s1-s4, the tilted sensor's tau_x, tau_y) or Tsai's (f, S_x, C_x,
C_y and kappa1), with every view's pose. The start is Zhang's closed-form method on the planar
views, or paper 2's linear method on a non-coplanar one; then maximum-likelihood
Levenberg-Marquardt on the pixels of all views together (docs/intrinsics.md).

--estimate lists the terms to estimate. Distortion terms are estimated only when listed
(default: k1,k2,p1,p2 for opencv, kappa1 for tsai; "rational", "thin_prism" and "tilted" name
OpenCV's groups k4,k5,k6, s1,s2,s3,s4 and tau_x,tau_y); the projection terms (fx,fy,cx,cy or
f,sx,cx,cy) are all estimated unless some of them are listed. The camera file (optional for
opencv) gives the pixel pitch and the values of the terms that are kept; without one, the start
is Zhang's closed form with the centre at the image's centre. Tsai's S_x needs a non-coplanar
view (a 3-D target or z-stage shots).

Views and points beyond 5 robust sigmas are dropped and the fit repeated (--keep-outliers keeps
them); they are listed in the summary and the JSON's `rejected`. The board's bow in x and in y
(mm, mrcal's board-warp model) is estimated with the rest whenever every view is of a planar
board on z = 0 (--no-warp: the board is taken as flat).

The image size is the images' (with --mask); with --points it is --image-size W,H, or the start
camera file's (image_width, image_height as --yaml writes them).

With --mask, every image is one view, and the images listed in the mask's `shots` together
form one non-coplanar view; an image in which the mask is not found is reported and skipped
(exit code 1). --yaml writes the camera file (OpenCV FileStorage) that calib extrinsics and
calib handeye read.

The lens-model check runs by default (--no-validation skips it): the two halves of the views
(even and odd) are fitted alone and their projections compared over the image; when they differ
by more than twice their predicted sigma, a warning says the lens model (or the board) does not
fit the data. --compare A.yml B.yml instead compares two camera files of one image size: the
projection difference over the image (the implied rotation between the two camera frames fitted,
unless --no-fit-rotation), as a summary, --json and a --plot picture (projection_diff.png).

The reported sigma is view-clustered (--covariance; by default cr3, the linearised
leave-one-view-out jackknife: it holds when errors are shared within a view and when a few
views pull hard on the fit); the summary and the JSON give beside it the sigma of independent
pixel errors and the leave-one-view-out jackknife (refitted), with the prediction of a new view
(--no-validation skips the refits), and the valid radius of the distortion where it folds over.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import camera_image_size, load_camera
from ..errors import DegenerateConfigurationError, InputError, UsageError
from ..intrinsics import MODELS, calibrate_intrinsics, parameter_names
from ..intrinsics.compare import compare_camera_files
from ..intrinsics.covariance import COVARIANCE_METHODS, DEFAULT_COVARIANCE
from ..intrinsics.pictures import picture_names, projection_diff_picture, view_reprojections, write_pictures
from ..intrinsics.solver import resolve_image_size
from ..io import load_points, save_points, write_json
from ..pictures import write_overlays
from ..targets import DetectedView, load_mask, views_from_detections
from . import _progress
from ._batch import detect_images, plan_image_outputs, report_failures
from ._output import Outputs
from ._parsing import add_command, check_image_source, check_positive

EPILOG = """examples:
  calib intrinsics --mask board.yaml left*.jpg --yaml camera.yml --json result.json
  calib intrinsics --compare old.yml new.yml --json diff.json --plot diff/
  calib intrinsics --points view1.txt view2.txt view3.txt --image-size 1280,960
  calib intrinsics --camera start.yaml --points view1.txt view2.txt view3.txt --model tsai --image-size 1280,960
"""


def add_parser(sub) -> None:
    """Add ``calib intrinsics`` to the subcommands ``sub``."""
    p = add_command(sub, "intrinsics", sys.modules[__name__], epilog=EPILOG)
    p.add_argument("--camera", metavar="START.yaml",
                   help="start camera file (pixel pitch, and the values of the terms that are kept); required for "
                   "tsai; default (opencv): the centre at the image's centre, f from Zhang's closed form")
    p.add_argument("--image-size", metavar="W,H",
                   help="image width and height, px; required with --points unless the start camera file gives them")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--points", nargs="+", metavar="VIEW.txt",
                        help="points files, one per view: 'xw yw zw Xf Yf' lines (Tsai) or CSV x,y,z,u,v")
    source.add_argument("--mask", metavar="MASK.yaml", help="mask file; give the images after the options")
    source.add_argument("--compare", nargs=2, metavar=("A.yml", "B.yml"),
                        help="compare two camera files instead: their projection difference over the image")
    p.add_argument("--no-fit-rotation", action="store_true",
                   help="with --compare: take the two camera frames as one (default: fit the rotation between them)")
    p.add_argument("images", nargs="*", metavar="IMAGE", help="images of the mask (with --mask)")
    p.add_argument("--model", choices=MODELS, default="opencv",
                   help="opencv (default): fx, fy, cx, cy and dist_coeffs; tsai: f, sx, cx, cy, kappa1")
    p.add_argument("--estimate", default=None, metavar="LIST",
                   help="terms to estimate, comma-separated (default: the projection terms and k1,k2,p1,p2 for "
                   "opencv, kappa1 for tsai)")
    p.add_argument("--keep-outliers", action="store_true",
                   help="keep the views and points beyond 5 robust sigmas in the fit (default: they are dropped and "
                   "the fit repeated; either way they are listed in the summary and JSON rejected)")
    p.add_argument("--robust", action="store_true",
                   help="accepted for old scripts: dropping the outliers is the default now (see --keep-outliers)")
    warp = p.add_mutually_exclusive_group()
    warp.add_argument("--warp", action="store_true", default=None,
                      help="estimate the board's warp, a bow in x and in y of the planar board (mm, with its sigma; "
                      "JSON board_warp): the default whenever every view is of a planar board on z = 0; with --warp "
                      "views that are not are an error")
    warp.add_argument("--no-warp", dest="warp", action="store_false",
                      help="take the board as flat (OpenCV's model, as cv2.calibrateCamera)")
    p.add_argument("--no-validation", action="store_true",
                   help="skip the validation: the leave-one-view-out refits (the jackknife sigma beside the "
                   "reported sigma, the prediction of a new view) and the lens-model check (two halves of the views "
                   "fitted alone and compared)")
    p.add_argument("--covariance", choices=COVARIANCE_METHODS, default=DEFAULT_COVARIANCE,
                   help=f"how the sigma of the intrinsics is estimated (default {DEFAULT_COVARIANCE}): cr3, the "
                   "linearised leave-one-view-out jackknife (view-clustered); cr2, the view-clustered sandwich with "
                   "the CR2 correction; iid, independent pixel errors; vc, a variance-component model of view jitter "
                   "(docs/intrinsics.md)")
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


@dataclass
class _Images:
    """The image side of a run: the mask, each image's output stem, its detection, the failures."""

    mask: object
    stems: dict
    detections: dict
    failures: list


def run(args) -> bool:
    """Run ``calib intrinsics``; True when every input gave a result."""
    if args.compare:
        return _compare(args)
    if args.no_fit_rotation:
        raise UsageError("--no-fit-rotation applies to --compare only")
    check_image_source(args)
    check_positive("--distance", args.distance)
    if args.robust and args.keep_outliers:
        raise UsageError("--robust and --keep-outliers contradict each other (dropping the outliers is the default)")
    try:
        parameter_names(args.model, args.estimate)
    except InputError as exc:
        raise UsageError(f"--estimate: {exc}") from None
    inputs = [("camera file", args.camera), ("mask file", args.mask), *(("image", p) for p in args.images),
              *(("points file", p) for p in args.points or ())]
    outputs = Outputs.plan(args, inputs, files=("json", "yaml"), folders=("overlay", "points_out", "plot"))
    camera = load_camera(args.camera) if args.camera else None
    size = _image_size(args, camera)
    views, images = _image_views(args, outputs) if args.mask else (_points_views(args.points), None)
    try:
        size = resolve_image_size(views, camera, size)[0]
    except InputError as exc:
        raise UsageError(f"--image-size: {exc}") from None
    stems = {v.name: _picture_stem(v, images.stems if images is not None else {}) for v in views}
    if args.plot:
        outputs.folder("--plot", args.plot, picture_names(list(stems.values()), projection=True,
                                                          diff=not args.no_validation))
    result = _calibrate(args, views, camera, images is not None, size)
    data = result.to_dict(args.distance)
    if images is not None:
        data["errors"] = [{"image": f.image, "error": f.message} for f in images.failures]
    _report(result, data, images, outputs)
    with outputs:
        _write(args, outputs, result, data, images, stems)
    return images is None or not images.failures


def _image_views(args, outputs) -> tuple[list, _Images]:
    """The views of the mask images (the mask's shots together), their per-image outputs planned;
    fails with the first image's error when the mask is found in none."""
    mask = load_mask(args.mask)
    images = list(dict.fromkeys(args.images))
    stems = plan_image_outputs(outputs, images, overlay=args.overlay, points_out=args.points_out, mask=mask)
    detected = detect_images(images, mask, args.jobs)
    views, failures = views_from_detections(detected, mask)
    report_failures(failures, fatal=not views)  # nothing to calibrate: each error said once
    return views, _Images(mask, stems, {p: d for p, d, e in detected if e is None}, failures)


def _points_views(paths: list) -> list:
    """One view per points file, named by its path."""
    return [DetectedView(*load_points(path), path) for path in paths]


def _image_size(args, camera) -> tuple | None:
    """--image-size as (W, H), else the start camera file's; a usage error when neither gives it
    with --points, or for tsai without --camera."""
    if camera is None and args.model == "tsai":
        raise UsageError("--camera: the tsai model needs a start camera file (the pixel pitch)")
    if args.image_size is not None:
        parts = args.image_size.split(",")
        try:
            size = tuple(int(p) for p in parts)
        except ValueError:
            size = ()
        if len(size) != 2 or min(size) <= 0:
            raise UsageError(f"--image-size must be W,H, two integers > 0 px, got {args.image_size!r}")
        return size
    size = camera_image_size(args.camera) if args.camera else None
    if size is None and args.points:
        raise UsageError("--image-size: needed with --points (W,H px), as the start camera file gives no image size")
    return size


def _calibrate(args, views: list, camera, from_images: bool, size):
    """:func:`calib.calibrate_intrinsics`, a degenerate configuration named by the inputs."""
    _progress.stage(f"fitting {len(views)} views")
    try:
        return calibrate_intrinsics(views, camera, model=args.model, estimate=args.estimate,
                                    robust=not args.keep_outliers, image_size=size, warp=args.warp,
                                    covariance=args.covariance, validation=not args.no_validation)
    except DegenerateConfigurationError as exc:
        n = len(views)
        what = f"the {n} view{'s' if n != 1 else ''} of the {'images' if from_images else 'points files'}"
        raise DegenerateConfigurationError(f"{what}: degenerate configuration: {exc}", rank=exc.rank,
                                           condition_number=exc.condition_number) from None


def _report(result, data: dict, images: _Images | None, outputs) -> None:
    """The warnings on stderr, and the summary (unless the JSON goes to stdout)."""
    for warning in result.warnings:
        print(f"calib: warning: {warning}", file=sys.stderr)
    if outputs.to_stdout:
        return
    print(result.summary())
    sigma = data["uncertainty"]["projection_sigma_px"]
    print(f"  projection sigma at {sigma['distance_mm']:.4g} mm: centre {_px(sigma['center'])}, "
          f"max {_px(sigma['max'])}")
    if result.validation is not None and "time_s" in result.validation:
        print(f"  validation: {len(result.views)} leave-one-view-out refits in {result.validation['time_s']:.2g} s "
              "(--no-validation skips them)")
    if result.cross_validation is not None:
        print(f"  lens-model check took {result.cross_validation.seconds:.2g} s (--no-validation skips it)")
    if images is not None:
        print(f"{len(result.views)} views calibrated, {len(images.failures)} images failed")


def _px(value) -> str:
    """A σ in px for the summary; "null" beyond the distortion's valid radius."""
    return "null (beyond the distortion's valid radius)" if value is None else f"{value:.3g} px"


def _write(args, outputs, result, data: dict, images: _Images | None, stems: dict) -> None:
    """Stage every output file in ``outputs``; ``stems``: view name -> its pictures' name."""
    if args.json:
        outputs.write(args.json, write_json, data)
    if args.yaml:
        outputs.write(args.yaml, lambda path: result.write_camera(path))
    if args.points_out:
        for fit in result.views:
            stem = "shots" if len(fit.images) > 1 else images.stems[fit.images[0]]
            outputs.write(os.path.join(args.points_out, stem + ".txt"), save_points, fit.p_view_mm, fit.uv_px)
    if args.overlay:
        records = view_reprojections(result, mask=images.mask, detections=images.detections)
        write_overlays(args.overlay, records, images.stems, write=outputs.write_bytes)
    if args.plot:
        staged = outputs.stage_folder(args.plot)
        distance = data["uncertainty"]["projection_sigma_px"]["distance_mm"]
        us, vs, sigma = result.projection_sigma_map(distance)
        for path in write_pictures(staged, image_size=result.image_size, views=view_reprojections(result, stems),
                                   projection=(us, vs, sigma, distance), diff=_diff_picture(result)):
            outputs.add_staged(os.path.join(args.plot, os.path.basename(path)), path)


def _diff_picture(result) -> dict | None:
    """The keywords of the cross-validation picture, or None (not run, or --no-validation)."""
    check = result.cross_validation
    if check is None:
        return None
    if check.diff is None:  # not run (too few views): the picture says why
        w, h = result.image_size
        us, vs = [0.0, w - 1.0], [0.0, h - 1.0]
        return {"us": us, "vs": vs, "diff_px": np.full((2, 2), np.nan), "title": "Lens-model check: not run",
                "lines": [check.reason]}
    return {"us": check.diff.us, "vs": check.diff.vs, "diff_px": check.diff.magnitude_px,
            "predicted_px": check.predicted_px,
            "title": "Lens-model check: two halves of the views, projection difference |diff| (px)",
            "lines": [f"observed {check.observed_rms_px:.3g} px rms, predicted {check.predicted_rms_px:.3g} px: "
                      f"ratio {check.ratio:.3g} (limit 2)",
                      f"rotation between the halves' frames {'fitted' if check.fit_rotation else 'not fitted'}"]}


_NOT_WITH_COMPARE = ("camera", "image_size", "images", "yaml", "overlay", "points_out", "distance", "robust",
                     "estimate", "no_validation")


def _compare(args) -> bool:
    """``--compare A.yml B.yml``: the projection difference of two camera files."""
    for name in _NOT_WITH_COMPARE:
        if getattr(args, name) not in (None, False, []):
            raise UsageError(f"--{name.replace('_', '-')} does not apply to --compare" if name != "images" else
                             f"--compare takes no images (got {args.images[0]!r})")
    if args.model != "opencv":
        raise UsageError("--model does not apply to --compare (each camera file gives its own)")
    a, b = args.compare
    outputs = Outputs.plan(args, [("camera file", a), ("camera file", b)], files=("json",), folders=("plot",))
    if args.plot:
        outputs.folder("--plot", args.plot, ["projection_diff.png"])
    diff = compare_camera_files(a, b, fit_rotation=not args.no_fit_rotation)
    data = {"a": a, "b": b, "image_size": list(diff.image_size), **diff.summary()}
    if not outputs.to_stdout:
        print(_compare_summary(data))
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.plot:
            rotation = f"fitted: {data['rotation_deg']:.3g} deg" if data["fit_rotation"] else "not fitted"
            img = projection_diff_picture(diff.image_size, diff.us, diff.vs, diff.magnitude_px,
                                          title=f"Projection difference, {os.path.basename(b)} against "
                                                f"{os.path.basename(a)} (px)",
                                          lines=[f"rms {data['rms_px']:.3g} px   max {data['max_px']:.3g} px over the "
                                                 f"grid", f"rotation between the camera frames {rotation}"])
            ok, png = cv2.imencode(".png", img)
            outputs.write_bytes(os.path.join(args.plot, "projection_diff.png"), png.tobytes())
    return True


def _compare_summary(d: dict) -> str:
    def f(v):
        return "n/a" if v is None else f"{v:.4g}"
    rotation = f"rotation between the frames fitted: {d['rotation_deg']:.4g} deg" if d["fit_rotation"] else \
        "rotation not fitted"
    lines = [f"projection difference of {d['b']} against {d['a']} ({d['image_size'][0]}x{d['image_size'][1]}, "
             f"{rotation})",
             f"  rms {f(d['rms_px'])} px, max {f(d['max_px'])} px over a {d['grid'][0]} x {d['grid'][1]} grid; "
             f"centre {f(d['center_px'])} px",
             "  corners (top-left, top-right, bottom-right, bottom-left) " + ", ".join(f(c) for c in d["corners_px"])
             + " px"]
    if d["left_out"]:
        lines.append(f"  {d['left_out']} grid pixels left out: no ray through {d['a']} (its distortion folds over)")
    return "\n".join(lines)


def _picture_stem(view, stems: dict) -> str:
    """The name of a view in the pictures: its image's output stem (as --overlay's), "shots",
    or its points file's name without the extension."""
    if len(view.images) > 1:
        return "shots"
    if view.images:
        return stems[view.images[0]]
    return os.path.splitext(os.path.basename(view.name))[0]
