#!/usr/bin/env python
"""Robot hand-eye setup: find where the camera sits on the robot flange.

A sample of what a cell integrator writes around calib: plan the stations, drive the
robot and take the pictures, calibrate flange_from_camera (paper 2's ⁶ₛT), check it on
stations that the calibration did not see, and write the result files.

The robot is reached through the small :class:`Robot` interface. Two backends:

- :class:`SimulatedRobot` (the default, ``--simulate``): a cell from :mod:`calib_synth.cell`
  with a true hand-eye transform and mask pose; its reported poses are a little off the
  true ones, and it renders the image its camera would take.
- :class:`CsvRobot` (``--robot POSES.csv IMAGE...``): a controller export, one pose per
  image, replayed. The options are those of ``calib handeye`` (``--camera``, ``--mask``,
  ``--robot``, ``--robot-units``, ``--robot-rotation``, ``--eye-to-hand``, ``--fix-focal``,
  ``--estimate``, ``--json``, ``--yaml``).

For a real cell, write a backend whose methods call the robot controller and the camera
driver; the rest of the script stays as it is.
"""

from __future__ import annotations

import abc
import argparse
import os
import sys

import numpy as np
import yaml

from calib import load_camera, load_mask, solve_extrinsics
from calib.cli.main import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE
from calib.errors import CalibrationError, InputError
from calib.handeye import calibrate_hand_eye
from calib.io import ROBOT_ROTATIONS, load_robot_poses, poses_for_images, write_atomic, write_json
from calib.targets import ImageError, MaskNotFoundError, detect, read_image
from calib.transforms import apply_transform, invert_transform, rotation_angle_deg

EXAMPLES = """examples:
  python samples/handeye_setup.py --simulate
  python samples/handeye_setup.py --simulate --mask-known --stations 8 --holdout 2 --out he_out
  python samples/handeye_setup.py --camera tests/data/images/rosi_10x10/camera.yaml \\
      --mask tests/data/images/rosi_10x10/mask.yaml --robot tests/data/images/rosi_10x10/poses.csv \\
      --robot-units m --fix-focal --holdout 3 tests/data/images/rosi_10x10/*.png --json he.json
"""

#: Simulation: σ per axis (deg, mm) of the true flange pose about the one the robot reports.
SIM_ROBOT_NOISE = (0.02, 0.1)
#: Simulation: σ per axis (deg, mm) of the CAD hand-eye value and of the taught mask pose.
SIM_CAD_ERROR, SIM_TEACH_ERROR = (1.0, 5.0), (1.0, 10.0)
#: Planning: keep the nominal view of the mask this far inside the image (px); tilt range (deg).
PLAN_MARGIN_PX, PLAN_TILT_DEG = 150, (15.0, 30.0)


class Robot(abc.ABC):
    """What the script needs from a robot cell (poses are world_from_flange, 4×4, mm)."""

    @abc.abstractmethod
    def move_to(self, world_from_flange: np.ndarray) -> None:
        """Drive the flange to a pose and wait until the robot stands still."""

    @abc.abstractmethod
    def get_flange_pose(self) -> np.ndarray:
        """The flange pose the controller reports."""

    @abc.abstractmethod
    def capture(self) -> np.ndarray:
        """A greyscale image (H, W) uint8 from the camera at the current pose."""


class SimulatedRobot(Robot):
    """An eye-in-hand cell with exact truth.

    Parameters
    ----------
    cell : calib_synth.cell.Cell
        Gives the camera, the mask and the truth: ``X`` (flange_from_camera) and ``Y``
        (world_from_mask); its own stations are not used.
    noise : (float, float)
        σ (deg, mm) of the true flange pose about the reported one. The controller
        reports the pose it was sent to, so pure translations are reported as such.
    seed : int
    """

    def __init__(self, cell, noise=SIM_ROBOT_NOISE, seed: int = 0):
        self.cell, self.noise, self._rng = cell, noise, np.random.default_rng(seed)
        self._reported = self._true = cell.world_from_flange_true[0]

    def move_to(self, world_from_flange):
        from calib_synth.cell import perturb_pose

        self._reported = np.array(world_from_flange, float)
        self._true = perturb_pose(self._reported, *self.noise, self._rng)

    def get_flange_pose(self):
        return self._reported.copy()

    def true_camera_from_mask(self) -> np.ndarray:
        return invert_transform(self.cell.X) @ invert_transform(self._true) @ self.cell.Y

    def capture(self):
        from calib_synth.render import render_view

        # supersample 2 renders 4x faster than calib_synth's default of 4, with detections as accurate
        image, _ = render_view(self.cell.mask, self.cell.camera, self.true_camera_from_mask(), self.cell.image_size,
                               supersample=2, blur_px=0.8, vignetting=0.2, noise=2.0, rng=self._rng)
        return image


class CsvRobot(Robot):
    """Replays a controller export: a robot-pose CSV (:func:`calib.io.load_robot_poses`)
    and the image of each station.

    Parameters
    ----------
    csv_path : str
    images : list of str or None
        The images, matched to the rows by path, file name or stem (as ``calib handeye``
        does); the stations are these images, in this order. None: every row, its image in
        ``image_dir``.
    image_dir : str or None
        With ``images`` None: the folder of the rows' images (default: the CSV's).
    units, rotation : str
        As for :func:`calib.io.load_robot_poses`.
    """

    def __init__(self, csv_path: str, images: list | None = None, image_dir: str | None = None,
                 units: str = "mm", rotation: str | None = None):
        self.poses = load_robot_poses(csv_path, units, rotation)
        if images:
            B = poses_for_images(images, self.poses, f"robot poses {csv_path}")
            self.stations = [(os.path.basename(path), pose, path) for path, pose in zip(images, B)]
        else:
            image_dir = image_dir or os.path.dirname(csv_path) or "."
            if not os.path.isdir(image_dir):
                raise InputError("not a folder", f"images {image_dir}")
            self.stations = [(name, pose, os.path.join(image_dir, name)) for name, pose in self.poses.items()]
        self._current = None

    def move_to(self, world_from_flange):
        # a recording cannot move: select the station recorded at this pose
        for station in self.stations:
            if np.allclose(station[1], world_from_flange, atol=1e-6):
                self._current = station
                return
        raise InputError("no recorded station at the requested pose: the CSV backend only replays its rows")

    def get_flange_pose(self):
        return self._current[1].copy()

    def capture(self):
        return read_image(self._current[2])


def plan_stations(mask, camera, image_size, world_from_mask, flange_from_camera, n, n_cartesian, rng):
    """Flange poses for ``n`` views of the mask, from nominal mask and hand-eye poses.

    Station 0 looks at the mask nearly square on; the next ``n_cartesian`` are pure
    translations of it (the paper's Cartesian mode: sideways and away from the mask, so
    that together they make a non-coplanar target); the rest are tilted by PLAN_TILT_DEG
    from all round (golden-angle azimuths) with the camera rolled by quarter turns. Each
    view backs off until the mask fits in the image with PLAN_MARGIN_PX to spare.

    Returns
    -------
    list of (kind, world_from_flange)
    """
    from calib_synth.render import camera_from_mask_looking_at

    high = np.subtract(image_size, PLAN_MARGIN_PX)

    def fits(B):
        cm = invert_transform(flange_from_camera) @ invert_transform(B) @ world_from_mask
        uv = camera.project(apply_transform(cm, mask.points_mask()))
        return bool((uv.min(axis=0) > PLAN_MARGIN_PX).all() and (uv.max(axis=0) < high).all())

    def view(tilt, roll, azimuth):  # world_from_flange = world_from_mask @ mask_from_camera @ camera_from_flange
        for distance in range(700, 1101, 25):
            cm = camera_from_mask_looking_at(mask, distance, tilt, roll, azimuth)
            B = world_from_mask @ invert_transform(cm) @ invert_transform(flange_from_camera)
            if fits(B):
                break
        return B

    plan = [("first", view(5.0, 0.0, 0.0))]
    first = plan[0][1]
    away = first[:3, 3] - apply_transform(world_from_mask, mask.points_mask().mean(axis=0))
    away /= np.linalg.norm(away)
    along = np.linalg.svd(away[None])[2][1:]  # two directions along the mask
    for k in range(n_cartesian):
        for _ in range(20):  # a random sideways step that keeps the mask in view
            B = first.copy()
            B[:3, 3] += 30.0 * rng.uniform(-1, 1, 2) @ along + 60.0 * (k + 1) * away
            if fits(B):
                break
        plan.append(("cartesian", B))
    for k in range(n - len(plan)):
        plan.append(("tilted", view(rng.uniform(*PLAN_TILT_DEG), 90.0 * (k % 4) + rng.uniform(-5, 5), 137.5 * k)))
    return plan


def pose_errors(a, b, point=(0.0, 0.0, 0.0)) -> dict:
    """Rotation angle (deg) between two transforms and the distance (mm) between their images of ``point``."""
    point = np.asarray(point, float)
    return {"rotation_deg": rotation_angle_deg(a[:3, :3], b[:3, :3]),
            "translation_mm": float(np.linalg.norm(apply_transform(a, point) - apply_transform(b, point)))}



def validate(result, held) -> dict:
    """Predicted against observed mask pose on held-out stations.

    ``held``: (name, world_from_flange, detection, true camera_from_mask or None). The
    observed pose is the station's own single-view solve, the translation that of the
    mask centre in the camera frame, and the rms that of the station's detections
    reprojected through the calibrated chain.
    """
    rows, sq, n = [], 0.0, 0
    for name, B, det, truth in held:
        predicted = result.predict_camera_from_mask(B)
        observed = solve_extrinsics(det.p_mask, det.uv_px, result.camera, method="refined", fix_focal=True,
                                    fix_sx=True).camera_from_world
        check = result.validate(B, det.p_mask, det.uv_px)  # reprojection through the calibrated chain
        sq, n = sq + check["rms_px"] ** 2 * len(det.uv_px), n + len(det.uv_px)
        centre = det.p_mask.mean(axis=0)
        row = {"station": name, **pose_errors(predicted, observed, centre), "rms_px": check["rms_px"]}
        line = (f"  {name:<14} rotation {row['rotation_deg']:.3f} deg  translation {row['translation_mm']:.2f} mm  "
                f"rms {row['rms_px']:.2f} px")
        if truth is not None:
            row["truth"] = pose_errors(predicted, truth, centre)
            line += "   (against the truth: {rotation_deg:.3f} deg, {translation_mm:.2f} mm)".format(**row["truth"])
        print(line)
        rows.append(row)
    if not rows:
        print("  no held-out station: nothing to validate (see --holdout)")
        return {"stations": []}
    out = {"stations": rows, "rms_px": float(np.sqrt(sq / n)),
           "rotation_deg_max": max(r["rotation_deg"] for r in rows),
           "translation_mm_max": max(r["translation_mm"] for r in rows)}
    print(f"  held out: rms {out['rms_px']:.3f} px; predicted mask pose off the observed by up to "
          f"{out['rotation_deg_max']:.3f} deg, {out['translation_mm_max']:.2f} mm")
    return out


def setup_simulation(args):
    """A simulated cell, its robot, the stations planned from nominal values, and the truth."""
    from calib_synth.cell import make_cell, perturb_pose

    rng = np.random.default_rng(args.seed)
    cell = make_cell(rng, 1)
    cad = perturb_pose(cell.X, *SIM_CAD_ERROR, rng)       # the hand-eye value from the CAD model
    taught = perturb_pose(cell.Y, *SIM_TEACH_ERROR, rng)  # the mask pose, roughly taught with the robot
    known = cell.Y if args.mask_known else None           # surveyed, as in paper 2
    n = args.stations or 12
    plan = plan_stations(cell.mask, cell.camera, cell.image_size, taught if known is None else known, cad,
                         n + args.holdout, min(3, max(0, (n - 3) // 2)), rng)
    stations = [(f"s{i:02d}-{kind}", B, i >= n) for i, (kind, B) in enumerate(plan)]  # the last (tilted) held out
    truth = {"flange_from_camera": cell.X.tolist(), "world_from_mask": cell.Y.tolist(),
             "focal_mm": cell.camera.focal_mm, "cad_flange_from_camera": cad.tolist(),
             "robot_noise": dict(zip(("rotation_deg", "translation_mm"), SIM_ROBOT_NOISE))}
    return SimulatedRobot(cell, seed=args.seed + 1), cell.camera, cell.mask, known, stations, truth


def setup_csv(args):
    """The recorded cell: its images (or rows) are the stations, the held-out ones spread over them."""
    for opt in ("camera", "mask"):
        if getattr(args, opt) is None:
            raise UsageError(f"--robot needs --{opt}")
    camera, mask = load_camera(args.camera), load_mask(args.mask)
    if args.eye_to_hand:
        has, what = mask.flange_from_mask is not None, "flange_from_mask"
        pose = mask.flange_from_mask
    else:
        has, what = mask.world_from_mask_known, "world_from_mask"
        pose = mask.world_from_mask
    if args.mask_known and not has:
        raise UsageError(f"--mask-known: the mask file {args.mask} gives no {what}")
    known = pose if has and args.mask_known is not False else None
    robot = CsvRobot(args.robot, args.image_files, units=args.robot_units, rotation=args.robot_rotation)
    rows = robot.stations[:args.stations + args.holdout if args.stations else None]
    held = {round(i) for i in np.linspace(0, len(rows) - 1, args.holdout + 2)[1:-1]} if args.holdout else set()
    return robot, camera, mask, known, [(n, B, i in held) for i, (n, B, _) in enumerate(rows)], None


class UsageError(Exception):
    """Options that do not go together."""


def output_paths(args) -> list:
    """(what, path) of the result files: --json and --yaml, and --out's two files (--out is
    the default, handeye_out/, when neither --json nor --yaml is given)."""
    out = args.out if args.out is not None or args.json or args.yaml else "handeye_out"
    paths = []
    if out is not None:
        if os.path.exists(out) and not (os.path.isdir(out) and os.access(out, os.W_OK)):
            raise InputError("not a writable folder", f"--out {out}")
        paths += [("json", os.path.join(out, "handeye.json")), ("yaml", os.path.join(out, "handeye.yaml"))]
    for what in ("json", "yaml"):
        path = getattr(args, what)
        if path is not None:
            if path == "-":
                raise UsageError(f"--{what} takes a file (this script prints its steps on standard output)")
            folder = os.path.dirname(os.path.abspath(path))
            if os.path.isdir(path) or not os.path.isdir(folder):
                raise InputError("not a file in an existing folder", f"--{what} {path}")
            paths.append((what, path))
    return paths


def run(args) -> int:
    paths = output_paths(args)
    if args.eye_to_hand and not args.robot:
        raise UsageError("--eye-to-hand needs --robot: the simulated cell is eye-in-hand")
    robot, camera, mask, known_mask, stations, truth = (setup_csv if args.robot else setup_simulation)(args)

    print(f"== 1. plan stations ({'simulated cell' if truth else 'controller export ' + args.robot}) ==")
    for name, B, holdout in stations:
        print(f"  {name:<14} flange at ({B[0, 3]:7.1f}, {B[1, 3]:7.1f}, {B[2, 3]:7.1f}) mm"
              + ("  held out for validation" if holdout else ""))

    print("\n== 2. capture ==")
    calibration, held, skipped = [], [], []
    for name, B_planned, holdout in stations:
        robot.move_to(B_planned)
        B = robot.get_flange_pose()
        try:
            det = detect(robot.capture(), mask)
        except (MaskNotFoundError, ImageError) as exc:
            print(f"  {name:<14} skipped: {exc}")
            skipped.append({"station": name, "error": str(exc)})
            continue
        print(f"  {name:<14} {len(det.uv_px)} points")
        (held if holdout else calibration).append((name, B, det, robot.true_camera_from_mask() if truth else None))

    sigma = args.robot_sigma
    print(f"\n== 3. calibrate on {len(calibration)} stations, robot-pose errors "
          + ("taken as exact" if sigma == () else "estimated from the data" if sigma is None else
             f"modelled with σ {sigma[0]:g} deg, {sigma[1]:g} mm") + " ==")
    known = {("flange_from_mask" if args.eye_to_hand else "world_from_mask"): known_mask}
    result = calibrate_hand_eye([c[1] for c in calibration], [(c[2].p_mask, c[2].uv_px) for c in calibration],
                                camera, **known, eye_to_hand=args.eye_to_hand, estimate=args.estimate,
                                fix_focal=True if args.fix_focal else None,
                                robot_model="exact" if sigma == () else "auto", robot_sigma=sigma or None,
                                names=[c[0] for c in calibration])
    print(result.summary())
    for w in result.warnings:
        print(f"  warning: {w}")

    print(f"\n== 4. validate: leave-one-station-out, then {len(held)} held-out stations (predicted against "
          "observed mask pose) ==")
    loo = result.validation.get("loo")
    if loo:
        print(f"  headline: {result.validation['sentence']}")
    else:
        print("  too few stations to leave one out")
    data = {**result.to_dict(), "skipped": skipped}
    data["validation"] = {**result.validation, **validate(result, held)}
    if truth:
        line = "  against the simulated truth:"
        for key in ("flange_from_camera", "world_from_mask"):
            e = truth[f"{key}_error"] = pose_errors(getattr(result, key), np.array(truth[key]))
            line += f" {key} {e['rotation_deg']:.4f} deg, {e['translation_mm']:.3f} mm;"
        print(line[:-1])
        data["simulation"] = truth

    print("\n== 5. write the results ==")
    easy = ("# easy_handeye-style calibration (transformation in metres, quaternion x y z w)\n"
            + yaml.safe_dump(result.to_easy_handeye(), sort_keys=False))
    try:
        for what, path in paths:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            if what == "json":
                write_json(path, data)
            else:
                write_atomic(path, easy)
            print(f"wrote {path}")
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror}", f"output {exc.filename or path}") from None
    return 0


def robot_sigma(text: str) -> tuple:
    """``--robot-sigma``: "DEG,MM" → (deg, mm); "off" → ()."""
    if text.strip().lower() == "off":
        return ()
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 2 or not all(np.isfinite(x) and x > 0 for x in v):
        raise argparse.ArgumentTypeError(f"expected DEG,MM (two numbers > 0) or off, got {text!r}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, as calib's own command line
        self.exit(EXIT_USAGE, f"handeye_setup: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="handeye_setup", description="Robot hand-eye setup: plan stations, capture, calibrate "
                "flange_from_camera (eye-to-hand: world_from_camera), validate on held-out stations, write "
                "handeye.json and handeye.yaml. The options of a recorded cell are those of calib handeye.",
                epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--simulate", action="store_true", help="a simulated robot cell (the default)")
    src.add_argument("--robot", metavar="POSES.csv",
                     help="replay a controller export: world_from_flange per image (CSV as for calib handeye)")
    p.add_argument("image_files", nargs="*", metavar="IMAGE",
                   help="with --robot: the images, one per station, matched to the rows by path, file name or stem "
                   "(default: every row's image in the CSV's folder)")
    p.add_argument("--camera", metavar="CAMERA.yaml", help="with --robot: the camera file")
    p.add_argument("--mask", metavar="MASK.yaml", help="with --robot: the mask file")
    p.add_argument("--robot-units", choices=("mm", "m"), default="mm", help="unit of x, y, z in the CSV (default mm)")
    p.add_argument("--robot-rotation", choices=ROBOT_ROTATIONS, default=None,
                   help="how the CSV writes the rotation, when its header does not say (as for calib handeye)")
    p.add_argument("--eye-to-hand", action="store_true",
                   help="with --robot: the camera is fixed and the mask is on the flange")
    p.add_argument("--estimate", default=None, metavar="LIST",
                   help="also estimate any of f,sx,center,kappa1,k1,k2 (as for calib handeye)")
    p.add_argument("--json", metavar="OUT.json", help="write the result as JSON to this file")
    p.add_argument("--yaml", metavar="OUT.yaml", help="write the easy_handeye-style YAML to this file")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write handeye.json and handeye.yaml into DIR (default, without --json and --yaml: "
                   "handeye_out/)")
    p.add_argument("--stations", type=int, metavar="N",
                   help="calibration stations (default: 12 in simulation, all rows but the held-out ones for --robot)")
    p.add_argument("--holdout", type=int, default=3, metavar="K", help="stations kept for validation (default 3)")
    p.add_argument("--seed", type=int, default=0, help="simulation: random seed (default 0)")
    known = p.add_mutually_exclusive_group()
    known.add_argument("--mask-known", dest="mask_known", action="store_true", default=None,
                       help="the mask pose in the world is known, as in paper 2 (simulation: surveyed; --robot: "
                       "world_from_mask in the mask file, used by default when there)")
    known.add_argument("--mask-unknown", dest="mask_known", action="store_false",
                       help="estimate the mask pose too (the default in simulation)")
    p.add_argument("--fix-focal", action="store_true",
                   help="keep f from the camera file (default: kept for an opencv camera matrix, estimated from a "
                   "tsai focal_mm)")
    p.add_argument("--robot-sigma", metavar="DEG,MM", type=robot_sigma,
                   help="model robot-pose errors of this σ, or 'off' to take the poses as exact (default: their σ "
                   "is estimated from the data)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.image_files and not args.robot:
        return _fail("IMAGE arguments need --robot POSES.csv (see --help)", EXIT_USAGE)
    if (args.stations is not None and args.stations < 1) or args.holdout < 0:
        return _fail("--stations must be at least 1 and --holdout at least 0 (see --help)", EXIT_USAGE)
    try:
        return run(args)
    except UsageError as exc:
        return _fail(f"{exc} (see --help)", EXIT_USAGE)
    except InputError as exc:
        return _fail(str(exc), EXIT_INPUT)
    except CalibrationError as exc:
        return _fail(str(exc), EXIT_DEGENERATE)


def _fail(message: str, code: int) -> int:
    print(f"handeye_setup: error: {' '.join(message.split())}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
