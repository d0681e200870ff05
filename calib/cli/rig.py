"""The extrinsics between the cameras of a rig (a stereo pair, or N cameras) from images of a mask.

Each camera is named, with its camera file (--camera NAME=CAMERA.yaml, e.g. from calib
intrinsics --yaml) and a glob of its images (--images NAME='GLOB', quoted so that calib expands
it). Images of different cameras are views of one placement of the mask when their file names
match the same part under the glob's `*`: left*.jpg and right*.jpg pair left03.jpg with
right03.jpg. A placement may be seen by any subset of the cameras.

The start chains the cameras through a spanning tree of shared placements; then one
maximum-likelihood fit of every camera's pose, every placement of the mask and, with
--estimate-intrinsics, every camera's intrinsics (fx, fy, cx, cy, k1, k2, p1, p2; held at the
camera files otherwise). The rig frame is the first camera's unless --reference NAME. Each
placement is then left out in turn: the jackknife sigma beside the model's, and the held-out
prediction ("a board seen by one camera is placed in the others to within X px rms").

For two cameras the JSON holds `stereo` (R, T, E, F as cv2.stereoCalibrate returns them,
x2 = R x1 + T in mm, and the epipolar error), and --yaml writes the OpenCV FileStorage of
cv2.stereoRectify (M1, D1, M2, D2, R, T, E, F, R1, R2, P1, P2, Q) plus one camera file per
camera beside it (OUT-NAME.yml) that calib extrinsics and calib handeye read (docs/rig.md).
"""

from __future__ import annotations

import os
import sys

from ..camera import load_camera
from ..errors import UsageError
from ..intrinsics.pictures import picture_names, write_pictures
from ..io import write_json
from ..pictures import write_overlays
from ..rig import calibrate_rig
from ..rig.files import camera_file_paths, write_camera_files, write_rig_yaml
from ..rig.matching import match_images
from ..targets import load_mask, views_from_detections
from . import _progress, _workpoint
from ._batch import detect_images, plan_image_outputs, report_failures, split_detections
from ._output import Outputs
from ._parsing import add_command, check_jobs

EPILOG = """example:
  calib intrinsics --mask board.yaml left*.jpg --yaml left.yml
  calib intrinsics --mask board.yaml right*.jpg --yaml right.yml
  calib rig --mask board.yaml --camera left=left.yml --images left='left*.jpg' \\
            --camera right=right.yml --images right='right*.jpg' --json rig.json --yaml stereo.yml
"""


def add_parser(sub) -> None:
    """Add ``calib rig`` to the subcommands ``sub``."""
    p = add_command(sub, "rig", sys.modules[__name__], epilog=EPILOG)
    p.add_argument("--mask", required=True, metavar="MASK.yaml", help="mask file")
    p.add_argument("--camera", action="append", required=True, metavar="NAME=CAMERA.yaml",
                   help="a camera's name and camera file (once per camera, two or more)")
    p.add_argument("--images", action="append", required=True, metavar="NAME=GLOB",
                   help="a camera's images, as a quoted glob with a '*' (once per camera)")
    p.add_argument("--reference", metavar="NAME", help="the camera whose frame is the rig's (default the first)")
    p.add_argument("--estimate-intrinsics", action="store_true",
                   help="fit every camera's intrinsics too (fx, fy, cx, cy, k1, k2, p1, p2)")
    p.add_argument("--no-validation", action="store_true",
                   help="skip the refits without each placement (jackknife sigma, held-out prediction)")
    p.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")
    p.add_argument("--yaml", metavar="OUT.yml",
                   help="write the OpenCV FileStorage of the rig (stereoRectify's for two cameras) and OUT-NAME.yml, "
                   "one camera file per camera")
    p.add_argument("--plot", metavar="DIR", help="write residual pictures (PNG) into DIR/NAME/ per camera")
    p.add_argument("--overlay", metavar="DIR", help="write one reprojection PNG per image into DIR")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="detect in N processes (default 1)")
    _workpoint.add_arguments(p, "the rig frame (the reference camera's), located through each other camera",
                             picture=False, per_camera=True)


def _named(option: str, values: list) -> dict:
    """NAME=VALUE pairs of a repeated option, in order; a usage error for a bad or repeated name."""
    out = {}
    for text in values:
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep or not name or not value:
            raise UsageError(f"{option} {text!r}: expected NAME=VALUE")
        if name in out:
            raise UsageError(f"{option}: the camera name {name!r} is given twice")
        out[name] = value
    return out


def _parse(args) -> tuple[dict, dict]:
    """The camera files and globs by camera name, checked against each other."""
    cameras, globs = _named("--camera", args.camera), _named("--images", args.images)
    for name in cameras:
        if name not in globs:
            raise UsageError(f"--images: camera {name!r} has no images (give --images {name}=GLOB)")
    for name in globs:
        if name not in cameras:
            raise UsageError(f"--camera: the images of {name!r} have no camera file (give --camera {name}=FILE)")
    if len(cameras) < 2:
        raise UsageError(f"a rig needs at least two cameras, got {len(cameras)}")
    if args.reference is not None and args.reference not in cameras:
        raise UsageError(f"--reference {args.reference!r} is not one of the cameras: {', '.join(cameras)}")
    if args.yaml == "-":
        raise UsageError("--yaml writes a file and one camera file beside it per camera: give a file name, not '-'")
    check_jobs(args.jobs)
    _workpoint.check_arguments(args, "rig", "a rig")
    return cameras, globs


def run(args) -> bool:
    """Run ``calib rig``; True when every image gave a view."""
    files, globs = _parse(args)
    images = {name: match_images(pattern) for name, pattern in globs.items()}
    every = [p for name in images for p in images[name].values()]
    inputs = [("mask file", args.mask), *(("camera file", f) for f in files.values()), *(("image", p) for p in every)]
    outputs = Outputs.plan(args, inputs, files=("json", "yaml"), folders=("overlay", "plot"))
    outputs.folder("--work-point-plot", args.work_point_plot, _workpoint.rig_picture_names(list(files), args.reference))
    camera_files = camera_file_paths(args.yaml, list(files)) if args.yaml else []
    for path in camera_files:
        outputs.file("--yaml", path)
    mask = load_mask(args.mask)
    cameras = {name: load_camera(path) for name, path in files.items()}
    stems = plan_image_outputs(outputs, every, overlay=args.overlay, points_out=None)
    if args.plot:
        outputs.folder("--plot", args.plot, [os.path.join(name, n) for name in images
                                             for n in picture_names([stems[p] for p in images[name].values()])])
    detected = detect_images(every, mask, args.jobs)
    found, failures = split_detections(detected)
    report_failures(failures, fatal=not found)
    views = _views(images, found, mask)
    _progress.stage(f"fitting {sum(len(v) for v in views.values())} views of {len(cameras)} cameras")
    result = calibrate_rig(cameras, views, reference=args.reference, estimate_intrinsics=args.estimate_intrinsics,
                           validation=not args.no_validation)
    data = result.to_dict()
    data["errors"] = [{"image": f.image, "error": f.message} for f in failures]
    for warning in result.warnings:
        print(f"calib: warning: {warning}", file=sys.stderr)
    if not outputs.to_stdout:
        print(result.summary())
        print(f"{len(result.model.observations)} views calibrated, {len(failures)} images failed")
    _workpoint.rig_report(args, result, data, bool(outputs.to_stdout))
    with outputs:
        _write(args, outputs, result, data, camera_files, stems, mask)
    return not failures


def _views(images: dict, found: list, mask) -> dict:
    """camera name -> {placement key -> DetectedView} of the images in which the mask was found."""
    by_path = {}
    for view in views_from_detections([(p, d, None) for p, d in found], mask)[0]:
        by_path[view.images[0]] = view
    return {name: {key: by_path[p] for key, p in keyed.items() if p in by_path} for name, keyed in images.items()}


def _write(args, outputs, result, data: dict, camera_files: list, stems: dict, mask) -> None:
    """Stage every output file in ``outputs``."""
    if args.json:
        outputs.write(args.json, write_json, data)
    if args.yaml:
        outputs.write(args.yaml, write_rig_yaml, result)
        write_camera_files(camera_files, result, outputs.write)
    _workpoint.write_rig_plots(args, outputs, result)
    if args.overlay:
        records = result.reprojections(axis_mm=3 * mask.spacing_mm)
        write_overlays(args.overlay, records, stems, write=outputs.write_bytes)
    if args.plot:
        staged = outputs.stage_folder(args.plot)
        records = result.reprojections(stems)
        for c, name in enumerate(result.names):
            mine = [r for r, o in zip(records, result.model.observations) if o.camera == c]
            for path in write_pictures(os.path.join(staged, name), image_size=result.image_size(c), views=mine):
                outputs.add_staged(os.path.join(args.plot, name, os.path.basename(path)), path)
