"""flange_from_camera (eye-in-hand) or world_from_camera (eye-to-hand) from robot poses and mask images.

Robot hand-eye calibration (paper 2, eq 18). With the mask pose known (world_from_mask in the
mask file; eye-to-hand: flange_from_mask) each station's camera pose gives
flange_from_camera = inv(world_from_flange) @ world_from_camera, stations that differ by pure
translations are stacked into one non-coplanar target (Cartesian mode), and all stations are
then refined jointly on pixels. Without it the mask pose is estimated too, starting from
OpenCV's hand-eye solvers.

The robot's pose errors are estimated from the data and the estimate chosen by how well it
predicts left-out stations (--robot-model auto, the default); --robot-model exact takes the
robot poses as exact, --robot-model estimated corrects each station's pose with the estimated
robot-pose σ as its prior (the MAP), and --robot-sigma DEG,MM gives that σ instead. The
result is validated by leaving each station out in turn: the summary says how well a new
station is predicted. Robot-pose errors estimated above --robot-sigma-warn (default 0.1 deg and 1 mm
per axis, an industrial arm) are flagged with their likely causes.

Images are matched to POSES.csv rows by their path, file name or file stem, whatever the row's
extension (a row pos0.bmp names the image pos0.png); two images matched to one row are an
error naming both. An image in which
the mask is not found is reported and skipped (exit code 1 if the rest succeed).

--points VIEW.txt... gives the stations as detected correspondences instead of images: one
points file per station (Tsai's 'xw yw zw Xf Yf' lines in the mask frame, mm, or CSV x,y,z,u,v,
as --points-out writes them), matched to the rows by stem like images (a row pos0.png names
pos0.txt). --mask is then optional (it only gives a known mask pose); --overlay needs images.

--rig RIG.json (from calib rig --json) instead of --camera calibrates a rig of cameras on the robot:
each camera's images as --images NAME='GLOB' (quoted), the images of the cameras whose '*' parts
match one station (left*.png and right*.png make left03.png and right03.png station 03), its row
of POSES.csv the one that names one of its images or the station. One fit over every camera's
pixels gives flange_from_rig (world_from_rig with --eye-to-hand) and each camera's
flange_from_camera (world_from_camera), the rig's intrinsics and rig_from_camera held; the robot
model, the σ and the validation are as for one camera, a station's robot-pose correction shared
by all of its cameras (docs/rig.md, "A rig on a robot").

--overlay draws each station's detections and their reprojection through the joint hand-eye
solution (residuals magnified, the mask's axes); --points-out writes each station's detected
correspondences (mask frame, mm; pixels) in Tsai's points format. Both name the files by the
image's stem.
"""

from __future__ import annotations

import sys

import numpy as np
import yaml

from ..camera import load_camera
from ..errors import InputError, UsageError
from ..handeye import ROBOT_MODELS, ROBOT_SIGMA_WARN, calibrate_hand_eye, write_station_overlays, write_station_points
from ..io import ROBOT_ROTATIONS, load_points, load_robot_poses, poses_for_images, write_atomic, write_json
from ..targets import Detection, load_mask
from . import _workpoint
from ._batch import detect_images, plan_image_outputs, report_failures, split_detections
from ._output import Outputs
from ._parsing import add_command, check_jobs, parse_estimate
from ._rig_handeye import run_rig

EPILOG = """examples:
  calib handeye --camera camera.yaml --mask mask.yaml --robot poses.csv --robot-units m --fix-focal \\
                images/*.png --json handeye.json --yaml handeye.yaml --overlay overlays/ --points-out points/
  calib handeye --camera cam.yaml --mask board_on_flange.yaml --robot poses.csv --eye-to-hand img*.png
  calib handeye --camera cam.yaml --mask mask.yaml --robot poses.csv --robot-model estimated images/*.png
  calib handeye --camera cam.yaml --mask mask.yaml --robot poses.csv --robot-sigma 0.02,0.2 images/*.png
  calib handeye --camera cam.yaml --robot poses.csv --robot-units m --points points/*.txt --json handeye.json
  calib handeye --camera cam.yaml --mask mask.yaml --robot ur_poses.csv --robot-units m \\
                --robot-rotation rotvec images/*.png          # UR: image,x,y,z,rx,ry,rz (rotation vector, rad)
  calib handeye --rig rig.json --mask mask.yaml --robot poses.csv \\
                --images left='left*.png' --images right='right*.png' --json rig_handeye.json
"""


def add_parser(sub) -> None:
    """Add ``calib handeye`` to the subcommands ``sub``."""
    he = add_command(sub, "handeye", sys.modules[__name__], epilog=EPILOG)
    he.add_argument("--camera", metavar="CAMERA.yaml", help="camera file (as for extrinsics); or --rig")
    he.add_argument("--rig", metavar="RIG.json",
                    help="instead of --camera: a rig of cameras (calib rig --json), each camera's images given as "
                    "--images NAME='GLOB'; gives flange_from_rig (world_from_rig with --eye-to-hand) and each "
                    "camera's flange_from_camera from one fit over every camera's pixels")
    he.add_argument("--images", dest="rig_images", action="append", metavar="NAME=GLOB",
                    help="with --rig: a camera's images as a quoted glob with a '*' (once per camera); images of "
                    "the cameras whose '*' parts match are one station")
    he.add_argument("--mask", metavar="MASK.yaml",
                    help="mask file (needed with images); world_from_mask (eye-in-hand) or flange_from_mask "
                    "(eye-to-hand) in it makes the mask pose known")
    he.add_argument("--robot", required=True, metavar="POSES.csv",
                    help="world_from_flange per image: CSV image,x,y,z,qx,qy,qz,qw; image,x,y,z,rz,ry,rx or "
                    "image,x,y,z,a,b,c (z-y-x, deg); image,m00..m33; see --robot-rotation; or image,pose: KUKA "
                    "{X ...}, ABB [[x,y,z],[q]], UR p[...] or FANUC X ... R ... as the controller writes them")
    he.add_argument("images", nargs="*", metavar="IMAGE", help="images of the mask, one per robot station")
    he.add_argument("--points", nargs="+", metavar="VIEW.txt",
                    help="instead of images: one points file per station (Tsai 'xw yw zw Xf Yf' in the mask "
                    "frame, or CSV x,y,z,u,v), matched to the rows by stem")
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
    he.add_argument("--robot-model", choices=ROBOT_MODELS, default=None,
                    help="how the robot's reported poses are treated: auto (default): their errors are estimated "
                    "from the data, and the robot-exact estimate with a σ robust to them is kept unless the "
                    "corrected (MAP) fit predicts left-out stations clearly better; exact: the poses are exact, "
                    "σ from the pixels alone; estimated: the MAP, each station's pose corrected with the "
                    "estimated robot-pose σ (or --robot-sigma) as its prior")
    he.add_argument("--robot-sigma", default=None, metavar="DEG,MM",
                    help="std of the robot's reported rotation (deg) and position (mm): the MAP with this given "
                    "robot-pose σ as the prior (alone or with --robot-model estimated; default: estimated from "
                    "the data)")
    he.add_argument("--robot-exact", action="store_true", help="the same as --robot-model exact")
    he.add_argument("--robot-sigma-warn", default=None, metavar="DEG,MM",
                    help="warn when the robot-pose σ per axis estimated from the data exceeds DEG or MM, with the "
                    "likely causes (pose/image timing, units, the robot's calibration, a loose mount); default "
                    f"{ROBOT_SIGMA_WARN[0]:g},{ROBOT_SIGMA_WARN[1]:g}, an industrial arm")
    he.add_argument("--pixel-sigma", type=float, default=None, metavar="PX",
                    help="known pixel noise (default: from the residuals)")
    he.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")
    he.add_argument("--yaml", metavar="OUT.yaml",
                    help="write an easy_handeye-style YAML (metres, quaternion; '-' for stdout)")
    he.add_argument("--overlay", metavar="DIR",
                    help="write one PNG per image into DIR: detected points, their reprojection through the "
                    "hand-eye solution, residuals x20, the mask's axes")
    he.add_argument("--points-out", metavar="DIR",
                    help="write each station's detected correspondences as DIR/<image>.txt (Tsai format, mask "
                    "frame)")
    he.add_argument("--jobs", type=int, default=1, metavar="N", help="detect in N processes (default 1)")
    _workpoint.add_arguments(he, "the flange frame (eye-in-hand) or the world frame (--eye-to-hand)")


def parse_deg_mm(text: str, option: str) -> list:
    """``DEG,MM`` of ``option`` as two positive numbers."""
    try:
        sigma = [float(v) for v in text.split(",")]
    except ValueError:
        sigma = []
    if len(sigma) != 2 or not all(np.isfinite(v) and v > 0 for v in sigma):
        raise UsageError(f"{option} must be two numbers > 0, DEG,MM (got {text!r})")
    return sigma


def parse_robot_sigma(text: str | None, robot_exact: bool) -> list | None:
    """``--robot-sigma DEG,MM`` as two numbers, or None."""
    if text is None:
        return None
    sigma = parse_deg_mm(text, "--robot-sigma")
    if robot_exact:
        raise UsageError("give --robot-sigma or --robot-exact, not both")
    return sigma


def robot_model_arguments(args) -> dict:
    """``robot_model`` and ``robot_sigma`` of :func:`calib.calibrate_hand_eye` from --robot-model,
    --robot-sigma and --robot-exact; contradictions are a UsageError."""
    robot_sigma = parse_robot_sigma(args.robot_sigma, args.robot_exact)
    model = args.robot_model
    if args.robot_exact and model not in (None, "exact"):
        raise UsageError(f"--robot-exact is --robot-model exact: give one of them, not --robot-model {model}")
    if robot_sigma is not None and model in ("auto", "exact"):
        raise UsageError(f"--robot-sigma gives the robot-pose σ of the corrected (MAP) fit: it cannot be combined "
                         f"with --robot-model {model} (give --robot-model estimated, or leave it out)")
    if args.robot_exact:
        model = "exact"
    out = {"robot_model": model or "auto", "robot_sigma": robot_sigma}
    if args.robot_sigma_warn is not None:
        out["robot_sigma_warn"] = parse_deg_mm(args.robot_sigma_warn, "--robot-sigma-warn")
    return out


#: The API's words in calibrate_hand_eye's warnings, and the command line's for them.
CLI_WORDS = {"robot_model='auto'": "--robot-model auto", "robot_model='exact'": "--robot-model exact",
             "robot_model='estimated'": "--robot-model estimated", "fix_focal=True": "--fix-focal",
             "load them with units='m' (load_robot_poses)": "give --robot-units m",
             "load them with units='mm' (load_robot_poses, the default)": "give --robot-units mm (the default)",
             "the robot_sigma_warn limits": "the --robot-sigma-warn limits",
             "the given robot_sigma": "the given --robot-sigma",
             "(result.validation['jackknife'])": "(the summary's jackknife line; validation.jackknife in --json)"}


def in_cli_words(message: str, one_line: bool = True) -> str:
    """A warning (or the summary) of the API in the command line's words (CLI_WORDS), a warning on one line."""
    for api, cli in CLI_WORDS.items():
        message = message.replace(api, cli)
    return " ".join(message.split()) if one_line else message


def check_station_source(args) -> list:
    """The stations' files, images (with --mask) or --points files, never both; --overlay and
    --jobs only with images."""
    if args.points and args.images:
        raise UsageError(f"give images or --points, not both (got the image {args.images[0]!r})")
    if not args.points and not args.images:
        raise UsageError("give the images of the mask after the options, or --points VIEW.txt...")
    if args.images and not args.mask:
        raise UsageError("images need --mask MASK.yaml (the mask to detect in them)")
    if args.points and args.overlay:
        raise UsageError("--overlay draws on the images: it cannot be given with --points (no image to draw on)")
    if args.points and args.jobs != 1:
        raise UsageError("--jobs sets the processes that detect in images: it does nothing with --points")
    check_jobs(args.jobs)
    return args.points or args.images


def load_station_points(paths: list) -> list:
    """(path, Detection, error) of each --points file, as :func:`detect_images` gives for images:
    a file that cannot be read is one failure, not the end of the batch."""
    out = []
    for path in paths:
        try:
            p_mask, uv_px = load_points(path)
        except InputError as exc:
            out.append((path, None, exc))
            continue
        out.append((path, Detection(np.arange(len(p_mask)), uv_px, p_mask, None), None))
    return out


def run(args) -> bool:
    """Run ``calib handeye``; True when every image (or points file) gave a station."""
    robot = robot_model_arguments(args)
    if args.rig:
        return run_rig(args, robot)
    if not args.camera:
        raise UsageError("give --camera CAMERA.yaml (one camera) or --rig RIG.json (a rig of cameras)")
    if args.rig_images:
        raise UsageError("--images NAME=GLOB gives a rig camera's images: it needs --rig RIG.json")
    files = check_station_source(args)
    estimate = parse_estimate(args.estimate, fix_focal=args.fix_focal)
    _workpoint.check_arguments(args, *_workpoint.mount_frame(args.eye_to_hand))
    kind = "points file" if args.points else "image"
    outputs = Outputs.plan(args, [("camera file", args.camera), *([("mask file", args.mask)] if args.mask else []),
                                  ("robot poses", args.robot), *((kind, p) for p in files)],
                           files=("json", "yaml", "plot"), folders=("overlay", "points_out"))
    stems = plan_image_outputs(outputs, files, overlay=args.overlay, points_out=args.points_out)
    camera = load_camera(args.camera)
    mask = load_mask(args.mask) if args.mask else None
    poses = load_robot_poses(args.robot, args.robot_units, args.robot_rotation)
    flange_of = dict(zip(files, poses_for_images(files, poses, f"robot poses {args.robot}")))
    detected = load_station_points(files) if args.points else detect_images(files, mask, args.jobs)
    found, failures = split_detections(detected)
    report_failures(failures, fatal=not found)  # nothing to calibrate: the first file's error
    names, detections = [p for p, _ in found], [d for _, d in found]
    views = [(d.p_mask, d.uv_px) for d in detections]
    world_from_flange = [flange_of[p] for p in names]
    known = {}
    if mask is not None and args.eye_to_hand and mask.flange_from_mask is not None:
        known["flange_from_mask"] = mask.flange_from_mask
    if mask is not None and not args.eye_to_hand and mask.world_from_mask_known:
        known["world_from_mask"] = mask.world_from_mask
    result = calibrate_hand_eye(world_from_flange, views, camera, eye_to_hand=args.eye_to_hand,
                                fix_focal=True if args.fix_focal else None, estimate=estimate,
                                pixel_sigma=args.pixel_sigma, names=names, **robot, **known)
    X, cov, frame, x_name, refits = _workpoint.hand_eye_transform(result)
    wp = _workpoint.work_point(args, X, cov, frame, refits=refits, n_stations=len(result.stations))
    if not outputs.to_stdout:
        print(in_cli_words(result.summary(), one_line=False))
        if wp is not None:
            print(wp.summary())
    data = result.to_dict()
    data["robot_poses"] = args.robot
    if wp is not None:
        data["work_point"] = wp.to_dict()
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
        if args.yaml:
            text = ("# calib handeye: easy_handeye-style calibration (transformation in metres, quaternion x y z w)\n"
                    + yaml.safe_dump(result.to_easy_handeye(), sort_keys=False))
            outputs.write(args.yaml, write_atomic, text)
        if args.points_out:
            write_station_points(args.points_out, names, detections, stems, write=outputs.write)
        if args.overlay:
            write_station_overlays(args.overlay, result, names, detections, mask, stems, write=outputs.write_bytes)
        _workpoint.write_plot(args, outputs, X, cov, frame, x_name)
    # after the outputs: a run that fails to write prints its one error line and nothing else
    for w in result.warnings:
        print(f"calib: warning: {in_cli_words(w)}", file=sys.stderr)
    return not failures
