"""The ``calib`` command line: a thin layer over the library.

Exit codes:

==  =====================================================================
0   success
1   a batch in which some inputs failed (the others are still written)
2   usage error (bad or missing options)
3   bad input: a missing, empty or malformed file, or invalid values
4   the data cannot determine the pose (degenerate geometry)
==  =====================================================================

Every error is one line on stderr, ``calib: error: <input>: <problem>``; no
traceback is shown and no partial output file is left behind.

Outputs (see :mod:`calib.outputs`): every command plans its outputs before any work. An output
that is one of the inputs, two outputs that are one file, or ``-`` (standard output) given
twice or to a folder option is a usage error (2); an output that cannot be written is an
input error (3). Files are staged and put in place only when the command succeeds, so a failed
run leaves no file and no new folder; each file put in place is announced by ``wrote PATH``
(on stderr when an output is ``-``, so that stdout holds that output alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from .. import __version__
from ..camera.model import load_camera
from ..errors import (
    EXIT_DEGENERATE,
    EXIT_INPUT,
    EXIT_OK,
    EXIT_PARTIAL,
    EXIT_USAGE,
    CalibrationError,
    DegenerateConfigurationError,
    InputError,
    UsageError,
)
from ..extrinsics.solve import METHODS, solve_extrinsics
from ..io.files import ROBOT_ROTATIONS, load_points, save_points, write_json, write_opencv_yaml
from ..targets.masks import load_mask
from ._output import Outputs
from ..transforms import euler_zyx_from_matrix

EXTRINSICS_EXAMPLE = """examples:
  calib extrinsics --camera camera.yaml --points NCC_CD.DAT
  calib extrinsics --camera camera.yaml --points pts.csv --fix-focal --json pose.json
  calib extrinsics --camera left_intrinsics.yml --mask board.yaml left*.jpg \\
                   --json poses.json --yaml poses.yml --overlay overlays/ --jobs 2

f follows the camera file: an opencv camera matrix (or OpenCV FileStorage calibration)
keeps f; a tsai camera's focal_mm is a start and f is estimated. --estimate f or
--fix-focal overrides it.

With --mask, one image gives one view; images listed in the mask's `shots` together
give one non-coplanar view; any other images are a batch, in which a failed image is
reported and skipped (exit code 1).
"""

HANDEYE_EXAMPLE = """examples:
  calib handeye --camera camera.yaml --mask mask.yaml --robot poses.csv --robot-units m --fix-focal \\
                images/*.png --json handeye.json --yaml handeye.yaml
  calib handeye --camera cam.yaml --mask board_on_flange.yaml --robot poses.csv --eye-to-hand img*.png
  calib handeye --camera cam.yaml --mask mask.yaml --robot ur_poses.csv --robot-units m \\
                --robot-rotation rotvec images/*.png          # UR: image,x,y,z,rx,ry,rz (rotation vector, rad)

Images are matched to POSES.csv rows by their path, file name or file stem. An image in
which the mask is not found is reported and skipped (exit code 1 if the rest succeed).
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, naming the (sub)command's own help
        self.exit(EXIT_USAGE, f"calib: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="calib", description="Camera extrinsics from 2-D/3-D line correspondences "
                     "(Tsai's camera model; paper 2) and robot hand-eye calibration.",
                     epilog="run 'calib COMMAND --help' for the options of one command; 'calib demo' to try it")
    parser.add_argument("--version", action="version", version=f"calib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    from . import slit as cli_slit

    ext = sub.add_parser("extrinsics", help="pose, focal length and S_x of one view from a points file",
                         description="Estimate world_from_camera, the focal length f and the scale factor "
                         "S_x of one view: paper 2's line system (eq 9), then the translation by point "
                         "least squares (eqs 11-16). Planar targets use the coplanar reduced system. "
                         "f follows the camera file: an opencv camera matrix is a calibration, so f is kept "
                         "(solvePnP's answer); a tsai camera's focal_mm is a nominal value, so f is estimated "
                         "from it (paper 2). --estimate f or --fix-focal overrides it.",
                         epilog=EXTRINSICS_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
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
                     "the data, 4 robust standard deviations of the residuals)")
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

    ren = sub.add_parser("render", help="write a synthetic Tsai-like dataset with exact truth",
                         description="Render a preset with OpenCV: images of the mask through the exact plane "
                         "homography and the lens distortion, with blur, vignetting and sensor noise; plus "
                         "camera.yaml, mask.yaml (with shots for z-stage presets), truth.json and points.txt.",
                         epilog="example:\n  calib render --preset tsai-ncc --out ncc/ --seed 1\n"
                         "  calib extrinsics --camera ncc/camera.yaml --mask ncc/mask.yaml ncc/*.png",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    ren.add_argument("--preset", required=True, help="tsai-ncc (z-stage, 3 images) or tsai-cc (coplanar)")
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

    he = sub.add_parser("handeye", help="flange_from_camera (eye-in-hand) or base_from_camera (eye-to-hand) "
                        "from robot poses and mask images",
                        description="Robot hand-eye calibration (paper 2, eq 18). With the mask pose known "
                        "(world_from_mask in the mask file; eye-to-hand: flange_from_mask) each station's camera "
                        "pose gives flange_from_camera = inv(world_from_flange) @ world_from_camera, stations "
                        "that differ by pure translations are stacked into one non-coplanar target (Cartesian "
                        "mode), and all stations are then refined jointly on pixels. Without it the mask pose "
                        "is estimated too, starting from OpenCV's hand-eye solvers.",
                        epilog=HANDEYE_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    he.add_argument("--camera", required=True, metavar="CAMERA.yaml", help="camera file (as for extrinsics)")
    he.add_argument("--mask", required=True, metavar="MASK.yaml",
                    help="mask file; world_from_mask (eye-in-hand) or flange_from_mask (eye-to-hand) in it "
                    "makes the mask pose known")
    he.add_argument("--robot", required=True, metavar="POSES.csv",
                    help="world_from_flange per image: CSV image,x,y,z,qx,qy,qz,qw; image,x,y,z,rz,ry,rx or "
                    "image,x,y,z,a,b,c (z-y-x, deg); image,m00..m33; see --robot-rotation")
    he.add_argument("images", nargs="+", metavar="IMAGE", help="images of the mask, one per robot station")
    he.add_argument("--robot-units", choices=("mm", "m"), default="mm", help="unit of x, y, z in POSES.csv")
    he.add_argument("--robot-rotation", choices=ROBOT_ROTATIONS, default=None,
                    help="rotation form of POSES.csv, needed when the header does not say it (e.g. rx,ry,rz): "
                    "quaternion (qx,qy,qz,qw), zyx-deg or zyx-rad (rz,ry,rx or a,b,c: R = Rz Ry Rx), "
                    "rotvec (rx,ry,rz: UR rotation vector, rad), matrix (m00..m33, row-major)")
    he.add_argument("--eye-to-hand", action="store_true", help="the camera is fixed and the mask is on the flange")
    he.add_argument("--fix-focal", action="store_true",
                    help="keep f from the camera file (the default for an opencv camera matrix; a tsai focal_mm is "
                    "a start and f is estimated)")
    he.add_argument("--estimate", default=None, metavar="LIST",
                    help="also estimate any of f,sx,center,kappa1,k1,k2 (default: sx in Cartesian mode, else none; "
                    "f follows the camera file)")
    he.add_argument("--robot-sigma", default=None, metavar="DEG,MM",
                    help="std of the robot's reported rotation (deg) and position (mm): impose this robot-pose "
                    "error model (default: estimated from the data)")
    he.add_argument("--robot-exact", action="store_true",
                    help="take the robot poses as exact: pixel-only σ (default: robot-pose errors estimated)")
    he.add_argument("--pixel-sigma", type=float, default=None, metavar="PX",
                    help="known pixel noise (default: from the residuals)")
    he.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")
    he.add_argument("--yaml", metavar="OUT.yaml",
                    help="write an easy_handeye-style YAML (metres, quaternion; '-' for stdout)")
    he.add_argument("--jobs", type=int, default=1, metavar="N", help="detect in N processes (default 1)")

    cli_slit.add_parser(sub)

    sub.add_parser("demo", help="run the main job on the bundled sample (a rendered tsai-ncc z-stage set)",
                   description="Find the mask in the bundled rendered images (three z-stage shots of "
                   "Willson's non-coplanar Tsai setup), solve them as one view with the paper's linear "
                   "method, and print the result beside the exact truth; then the same on Willson's "
                   "own NCC_CD.DAT.")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    command = " ".join(c for c in ("calib", args.command, getattr(args, "slit_command", None)) if c)
    if extra:  # named with the command they were given to, not the top-level parser
        parser.exit(EXIT_USAGE, f"calib: error: unrecognized arguments: {' '.join(extra)} (see {command} --help)\n")
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        if args.command == "slit":
            return args.func(args)
        return {"extrinsics": _cmd_extrinsics, "render": _cmd_render, "demo": _cmd_demo,
                "handeye": _cmd_handeye}[args.command](args)
    except UsageError as exc:
        return _fail(f"{exc} (see {command} --help)", EXIT_USAGE)
    except InputError as exc:
        return _fail(str(exc), EXIT_INPUT)
    except DegenerateConfigurationError as exc:
        return _fail(str(exc), EXIT_DEGENERATE)
    except CalibrationError as exc:
        return _fail(str(exc), EXIT_DEGENERATE)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except BrokenPipeError:  # e.g. `calib demo | head -1`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


def _fail(message: str, code: int) -> int:
    print(f"calib: error: {' '.join(message.split())}", file=sys.stderr)
    return code


def _cmd_extrinsics(args) -> int:
    if args.points and args.images:
        raise UsageError(f"images are given with --mask, not with --points (got {args.images[0]!r})")
    if args.mask and not args.images:
        raise UsageError("--mask needs at least one IMAGE after the options")
    for name in ("overlay", "points_out", "jobs"):
        if args.points and getattr(args, name) not in (None, 1):
            raise UsageError(f"--{name.replace('_', '-')} applies to --mask images only")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    outputs = Outputs.plan(args, [("camera file", args.camera), ("points file", args.points),
                                  ("mask file", args.mask), *(("image", p) for p in args.images)],
                           files=("json", "yaml"), folders=("overlay", "points_out"))
    if args.pixel_sigma is not None and not (np.isfinite(args.pixel_sigma) and args.pixel_sigma > 0):
        raise UsageError(f"--pixel-sigma must be a number > 0, got {args.pixel_sigma}")
    estimate = tuple(e.strip() for e in args.estimate.split(",") if e.strip())
    from ..extrinsics.refine import ESTIMABLE
    unknown = [e for e in estimate if e not in ("f", *ESTIMABLE)]
    if unknown:
        raise UsageError(f"--estimate: cannot estimate {unknown[0]!r}; expected any of f,{','.join(ESTIMABLE)}")
    if any(e != "f" for e in estimate) and args.method != "refined":
        raise UsageError("--estimate " + ",".join(e for e in estimate if e != "f") + " needs --method refined")
    if args.fix_focal and "f" in estimate:
        raise UsageError("--fix-focal and --estimate f contradict each other: give one of them")
    if args.ransac_threshold is not None and not (np.isfinite(args.ransac_threshold) and args.ransac_threshold > 0):
        raise UsageError(f"--ransac-threshold must be a number > 0, got {args.ransac_threshold}")
    camera = load_camera(args.camera)
    if args.fix_focal and camera.focal_mm is None:
        raise InputError("--fix-focal needs focal_mm in the camera file", f"camera file {args.camera}")
    # f follows the camera file (kept for an opencv camera matrix, estimated for tsai) unless overridden
    options = dict(method=args.method, fix_focal=True if args.fix_focal else None, fix_sx=args.fix_sx,
                   pivot=args.pivot,
                   estimate=estimate, pixel_sigma=args.pixel_sigma, robust=args.robust,
                   ransac_threshold_px=args.ransac_threshold)
    if args.mask:
        return _extrinsics_from_images(args, camera, options, outputs)
    p_world, uv_px = load_points(args.points)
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
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, result.to_dict())
        if args.yaml:
            outputs.write(args.yaml, write_opencv_yaml, [(args.points, result)])
    return EXIT_OK


def _extrinsics_from_images(args, camera, options, outputs) -> int:
    from ..targets.overlay import write_overlays
    from ..targets.views import detect_all, output_stems, progress_bar, solve_views

    mask = load_mask(args.mask)
    single = len(args.images) == 1 or all(mask.shot_offset(p) is not None for p in args.images)
    # every per-image output is planned before detection: one stem per image, shared by
    # --overlay (<stem>.png, every image) and --points-out (<stem>.txt, every view)
    images = list(dict.fromkeys(args.images))
    shots = [p for p in images if mask.shot_offset(p) is not None]
    combined = len(shots) > 1
    stems = output_stems(images, reserved=("shots",) if combined else ())
    outputs.folder("--overlay", args.overlay, [stems[p] + ".png" for p in images])
    outputs.folder("--points-out", args.points_out, [stems[p] + ".txt" for p in images
                                                     if not (combined and p in shots)]
                   + (["shots.txt"] if combined else []))
    detected = detect_all(args.images, mask, jobs=args.jobs, progress=progress_bar())
    batch = solve_views(detected, mask, camera, **options)
    for _, message, _ in batch.errors:
        print(f"calib: error: {' '.join(message.split())}", file=sys.stderr)
    for view in batch.views:
        for w in view.result.warnings:
            print(f"calib: warning: {view.name}: {w}", file=sys.stderr)
    if single and not batch.views:
        return batch.errors[0][2]
    if not outputs.to_stdout:
        for view in batch.views:
            print(f"== {view.name}: {view.result.n_points} points detected")
            print(view.result.summary())
        if not single:
            print(f"{len(batch.views)} views solved, {len(batch.errors)} failed")
    data = batch.views[0].to_dict() if single else batch.to_dict()
    with outputs:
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
            write_overlays(args.overlay, batch.views, mask, stems=stems, write=outputs.write_bytes)
    return EXIT_OK if not batch.errors else EXIT_PARTIAL


def _robot_pose_for(path: str, poses: dict, source: str) -> tuple[str, np.ndarray]:
    """(row name, world_from_flange) of the row that names image ``path``: by its path, file name or stem."""
    name = os.path.basename(path)
    for key in (path, name, os.path.splitext(name)[0]):
        if key in poses:
            return key, poses[key]
    raise InputError(f"no row for image {path!r} (rows name e.g. {next(iter(poses))!r})", source)


def _robot_poses_for(paths: list, poses: dict, source: str) -> list:
    """world_from_flange of each image; two images matched to one row (the same file name in two
    folders, or an image given twice) are an error, not two stations at one pose."""
    rows, out = {}, []
    for path in paths:
        key, pose = _robot_pose_for(path, poses, source)
        if key in rows:
            raise InputError(f"images {rows[key]!r} and {path!r} both match the row {key!r}: one row is one "
                             "station (name the rows by the images' paths to tell them apart)", source)
        rows[key] = path
        out.append(pose)
    return out


def _cmd_handeye(args) -> int:
    from ..handeye.solver import calibrate_hand_eye
    from ..io.files import load_robot_poses, write_atomic
    from ..targets.views import detect_all, progress_bar

    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    robot_sigma = None
    if args.robot_sigma is not None:
        try:
            robot_sigma = [float(v) for v in args.robot_sigma.split(",")]
        except ValueError:
            robot_sigma = []
        if len(robot_sigma) != 2 or not all(np.isfinite(v) and v > 0 for v in robot_sigma):
            raise UsageError(f"--robot-sigma must be two numbers > 0, DEG,MM (got {args.robot_sigma!r})")
        if args.robot_exact:
            raise UsageError("give --robot-sigma or --robot-exact, not both")
    estimate = None
    if args.estimate is not None:
        from ..extrinsics.refine import ESTIMABLE

        estimate = tuple(e.strip() for e in args.estimate.split(",") if e.strip())
        unknown = [e for e in estimate if e not in ("f", *ESTIMABLE)]
        if unknown:
            raise UsageError(f"--estimate: cannot estimate {unknown[0]!r}; expected any of f,{','.join(ESTIMABLE)}")
        if "f" in estimate and args.fix_focal:
            raise UsageError("--fix-focal and --estimate f contradict each other: give one")
    outputs = Outputs.plan(args, [("camera file", args.camera), ("mask file", args.mask),
                                  ("robot poses", args.robot), *(("image", p) for p in args.images)],
                           files=("json", "yaml"))
    camera = load_camera(args.camera)
    mask = load_mask(args.mask)
    poses = load_robot_poses(args.robot, args.robot_units, args.robot_rotation)
    flanges = _robot_poses_for(args.images, poses, f"robot poses {args.robot}")
    detected = detect_all(args.images, mask, jobs=args.jobs, progress=progress_bar())
    views, world_from_flange, names, failed = [], [], [], 0
    for (path, det, err), B in zip(detected, flanges):
        if err is not None:
            print(f"calib: error: {' '.join(err[0].split())}", file=sys.stderr)
            failed += 1
            continue
        views.append((det.p_mask, det.uv_px))
        world_from_flange.append(B)
        names.append(path)
    if not views:
        raise DegenerateConfigurationError("the mask was found in none of the images")
    known = {}
    if args.eye_to_hand and mask.flange_from_mask is not None:
        known["flange_from_mask"] = mask.flange_from_mask
    if not args.eye_to_hand and mask.world_from_mask_known:
        known["world_from_mask"] = mask.world_from_mask
    result = calibrate_hand_eye(world_from_flange, views, camera, eye_to_hand=args.eye_to_hand,
                                fix_focal=True if args.fix_focal else None, estimate=estimate,
                                robot_model="exact" if args.robot_exact else "auto", robot_sigma=robot_sigma,
                                pixel_sigma=args.pixel_sigma, names=names, **known)
    if not outputs.to_stdout:
        print(result.summary())
    data = result.to_dict()
    data["robot_poses"] = args.robot
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.yaml:
            text = ("# calib handeye: easy_handeye-style calibration (transformation in metres, quaternion x y z w)\n"
                    + yaml.safe_dump(result.to_easy_handeye(), sort_keys=False))
            outputs.write(args.yaml, write_atomic, text)
    # after the outputs: a run that fails to write prints its one error line and nothing else
    for w in result.warnings:
        print(f"calib: warning: {' '.join(w.split())}", file=sys.stderr)
    return EXIT_OK if not failed else EXIT_PARTIAL


def _cmd_render(args) -> int:
    from synth.presets import preset, render_dataset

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
    return EXIT_OK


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
        folder = Path(__file__).resolve().parent.parent / "samples"
    return folder / name


def _cmd_demo(args) -> int:
    from ..targets.views import detect_all, solve_views

    folder = sample_path("ncc")
    camera = load_camera(folder / "camera.yaml")
    mask = load_mask(folder / "mask.yaml")
    truth = json.loads((folder / "truth.json").read_text())
    images = [str(folder / name) for name in truth["images"]]
    free = camera.replace(focal_mm=None)
    batch = solve_views(detect_all(images, mask), mask, free)
    for _, message, _ in batch.errors:
        print(f"calib: error: {message}", file=sys.stderr)
    if not batch.views:
        return EXIT_DEGENERATE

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
        r = solve_extrinsics(p_world, uv_px, cam)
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
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
