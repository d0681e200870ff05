"""Has the cell drifted? Test new robot stations against a stored hand-eye calibration.

Give the JSON that calib handeye --json wrote (--calibration) and the inputs of that command for
three or more NEW stations: the camera file, the robot poses and the images of the mask (with
--mask) or their --points files. Eye-in-hand or eye-to-hand follows the calibration. Each
station's view is predicted through the stored chain (its robot pose, the hand-eye transform and
the mask pose) and compared with what the camera sees.

The verdict is a χ² test of the change of the calibration that the new stations ask for (the
rotation and translation of the hand-eye transform and of the mask pose, jointly): its
covariance is the stored calibration's plus the new views' own noise (the calibration's pixel
σ and robot-pose σ), compared at --confidence (default 0.99: an untouched cell is called drifted
1 time in 100). It is valid only for new shots taken independently of the calibration's: the
calibration's own images would pass far too easily. docs/check.md derives it.

Exit 0 when the cell matches, 5 when it has drifted: the summary then gives the change at the
camera (mm, deg) and at --work-point, and which part moved (the camera, or the mask / robot
base). Exit 1 when some images failed but the rest matched; the usual codes otherwise.
"""

from __future__ import annotations

import sys

from ..camera import load_camera
from ..check import MIN_CHECK_STATIONS, check_drift, load_calibration
from ..errors import DegenerateConfigurationError, UsageError
from ..io import ROBOT_ROTATIONS, load_robot_poses, poses_for_images, write_json
from ..targets import load_mask
from . import _workpoint
from ._batch import detect_images, report_failures, split_detections
from ._output import Outputs
from ._parsing import add_command
from .handeye import check_station_source, load_station_points

#: What ``run`` returns when the cell has drifted (calib.cli.main turns it into EXIT_DRIFT).
DRIFT = "drift"

EPILOG = """examples:
  calib check --calibration handeye.json --camera camera.yaml --mask mask.yaml --robot today.csv \\
              --robot-units m today/*.png --json check.json
  calib check --calibration handeye.json --camera cam.yaml --robot today.csv --points today/*.txt \\
              --work-point 0,0,250 --confidence 0.999
exit codes: 0 the cell matches, 5 it has drifted (1 some images failed, the rest matched)
"""


def add_parser(sub) -> None:
    """Add ``calib check`` to the subcommands ``sub``."""
    ck = add_command(sub, "check", sys.modules[__name__], epilog=EPILOG)
    ck.add_argument("--calibration", required=True, metavar="RESULT.json", help="the JSON of calib handeye --json")
    ck.add_argument("--camera", required=True, metavar="CAMERA.yaml", help="the camera file of that calibration")
    ck.add_argument("--mask", metavar="MASK.yaml", help="mask file (needed with images)")
    ck.add_argument("--robot", required=True, metavar="POSES.csv",
                    help="world_from_flange of each new station (the forms of calib handeye --robot)")
    ck.add_argument("images", nargs="*", metavar="IMAGE", help=f"images of the mask, {MIN_CHECK_STATIONS} or more "
                    "new stations")
    ck.add_argument("--points", nargs="+", metavar="VIEW.txt",
                    help="instead of images: one points file per station (as for calib handeye --points)")
    ck.add_argument("--robot-units", choices=("mm", "m"), default="mm", help="unit of x, y, z in POSES.csv")
    ck.add_argument("--robot-rotation", choices=ROBOT_ROTATIONS, default=None,
                    help="rotation form of POSES.csv (as for calib handeye)")
    ck.add_argument("--confidence", type=float, default=0.99, metavar="P",
                    help="confidence of the test, between 0 and 1 (default 0.99: 1%% false alarms)")
    _workpoint.add_arguments(ck, "the flange frame (eye-in-hand) or the world frame (eye-to-hand)")
    ck.add_argument("--json", metavar="OUT", help="write {check, work_point} as JSON to OUT ('-' for stdout)")
    ck.add_argument("--jobs", type=int, default=1, metavar="N", help="detect in N processes (default 1)")
    ck.set_defaults(overlay=None)


def run(args):
    """Run ``calib check``: True (exit 0) when the cell matches and every input gave a station,
    False when some failed, DRIFT when it has drifted."""
    files = check_station_source(args)
    if not 0.0 < args.confidence < 1.0:
        raise UsageError(f"--confidence must be between 0 and 1 (e.g. 0.99), got {args.confidence:g}")
    if len(files) < MIN_CHECK_STATIONS:
        raise UsageError(f"a check needs at least {MIN_CHECK_STATIONS} new stations, got {len(files)}")
    kind = "points file" if args.points else "image"
    outputs = Outputs.plan(args, [("calibration", args.calibration), ("camera file", args.camera),
                                  *([("mask file", args.mask)] if args.mask else []), ("robot poses", args.robot),
                                  *((kind, p) for p in files)], files=("json", "plot"))
    camera = load_camera(args.camera)
    cal = load_calibration(args.calibration, camera)
    frame = "flange" if cal.eye_in_hand else "world"
    _workpoint.check_arguments(args, frame, "an eye-in-hand camera" if cal.eye_in_hand else "an eye-to-hand camera")
    mask = load_mask(args.mask) if args.mask else None
    poses = load_robot_poses(args.robot, args.robot_units, args.robot_rotation)
    flange_of = dict(zip(files, poses_for_images(files, poses, f"robot poses {args.robot}")))
    detected = load_station_points(files) if args.points else detect_images(files, mask, args.jobs)
    found, failures = split_detections(detected)
    report_failures(failures, fatal=not found)
    if len(found) < MIN_CHECK_STATIONS:
        raise DegenerateConfigurationError(f"a check needs at least {MIN_CHECK_STATIONS} new stations; only "
                                           f"{len(found)} of {len(files)} gave one")
    names = [p for p, _ in found]
    wp = _workpoint.work_point(args, cal.X, cal.covariance_x, frame, refits=cal.refits, n_stations=cal.n_stations)
    result = check_drift(cal, [flange_of[p] for p in names], [(d.p_mask, d.uv_px) for _, d in found],
                         confidence=args.confidence, names=names, work_point=None if wp is None else wp.point_mm)
    if not outputs.to_stdout:
        print(result.summary())
        if wp is not None:
            print(wp.summary())
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, {"check": result.to_dict(), "calibration": args.calibration,
                                                  "work_point": None if wp is None else wp.to_dict()})
        _workpoint.write_plot(args, outputs, cal.X, cal.covariance_x, frame, cal.names[0])
    for w in result.warnings:
        print(f"calib: warning: {w}", file=sys.stderr)
    if result.verdict == "drift":
        return DRIFT
    return not failures
