"""Laser slit-light sensors: body pose and path correction (paper 1).

Pose of a body measured by laser slit-light sensors (paper 1): each sensor's light plane
crosses a straight corner line of the body; the corner points give the body pose (refined on
the exact model, the default, or the paper's linearised least squares, eq 63), and the pose
corrects a taught robot path (eqs 64-65).

Subcommands: example (the paper's section 5 numerical example, against its printed tables),
pose (the body pose ref_from_body), correct-path (the taught path corrected for the pose).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys

import numpy as np

from ..errors import InputError, UsageError
from ..io import write_json
from ..slit import (
    METHODS,
    correct_path,
    example_data,
    example_text,
    load_measurements,
    load_path,
    load_pose_json,
    load_setup,
    save_path,
)
from ._output import Outputs
from ._parsing import CommandParser, add_quiet

EXAMPLE_EPILOG = """examples:
  calib slit example
  calib slit example --json example.json
"""

POSE_EPILOG = """examples:
  calib slit pose --setup samples/slit/fig6_setup.yaml --measurements samples/slit/fig6_measurements.csv
  calib slit pose --setup samples/slit/fig6_setup.yaml --measurements samples/slit/fig6_measurements.csv \\
                  --method linear
  calib slit pose --setup samples/slit/car_setup.yaml --measurements samples/slit/car_measurements_yz.csv \\
                  --json pose.json

Setup YAML: each sensor has `line` (feature points a, b, body frame, mm) and one of `plane`
([a, b, c, d]: a X + b Y + c Z + d = 0, ref frame), `ref_from_sensor` (4x4) or
`calibration` (axis, theta_deg, phi_deg, point_sensor, point_ref: eqs 1-10); optional
`name`, and a top-level `robot_from_ref` (4x4). Measurements CSV: one row per sensor, header
sensor,X,Y,Z (ref frame, mm) or sensor,y,z (the sensor's own light-plane coordinates, mm;
needs ref_from_sensor or calibration).
"""

PATH_EPILOG = """examples:
  calib slit correct-path --setup samples/slit/fig6_setup.yaml \\
        --measurements samples/slit/fig6_measurements.csv --path samples/slit/fig6_path.csv --out corrected.csv
  calib slit pose --setup SETUP.yaml --measurements M.csv --json pose.json
  calib slit correct-path --pose pose.json --path taught.csv --out corrected.csv

The path CSV has the columns x,y,z (robot frame, mm; other columns are copied through). The
corrected path is robot_P' = robot_from_ref @ ref_from_body @ ref_from_robot @ robot_P
(eqs 64-65), with robot_from_ref from the setup file (identity when the setup has none).
With --pose and no --setup, the setup is the one named in POSE.json (key "setup", relative
to POSE.json's folder, as calib slit pose --json writes it). A name that is absolute, leaves
that folder (../, or a link out of it) or is not found is refused unread: give --setup.
"""

METHOD_HELP = ("refined (default): Gauss-Newton on the exact model (eqs 47-49) from the linear solution "
               "(the linear solution, with a warning, should it not converge); linear: the paper's u = A+ v "
               "(eq 63)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``slit`` command and its subcommands to ``calib``'s subparsers.

    The module docstring is ``calib slit --help``'s description; each subcommand's description
    is its ``cmd_*`` function's docstring (first line: its one-line help), with examples in
    its epilog. Each subcommand sets ``func``: ``args.func(args)`` runs it (see :func:`run`).
    """
    doc = sys.modules[__name__].__doc__.strip()
    slit = subparsers.add_parser(
        "slit", help=doc.splitlines()[0].rstrip("."), description=doc,
        epilog="run 'calib slit COMMAND --help' for the options of one command; 'calib slit example' "
        "reproduces the paper's numerical example", formatter_class=argparse.RawDescriptionHelpFormatter)
    slit.set_defaults(subcommand_missing=slit)
    add_quiet(slit)
    sub = slit.add_subparsers(dest="slit_command", metavar="COMMAND", parser_class=CommandParser)

    ex = add_subcommand(sub, "example", cmd_example, EXAMPLE_EPILOG)
    ex.add_argument("--json", metavar="OUT", help="write A, A_pinv, rank and the comparison as JSON ('-' for stdout)")

    po = add_subcommand(sub, "pose", cmd_pose, POSE_EPILOG)
    po.add_argument("--setup", required=True, metavar="SETUP.yaml", help="sensors and feature lines")
    po.add_argument("--measurements", required=True, metavar="M.csv", help="one measured point per sensor")
    po.add_argument("--method", choices=METHODS, default="refined", help=METHOD_HELP)
    po.add_argument("--json", metavar="OUT", help="write the pose as JSON to OUT ('-' for stdout)")

    cp = add_subcommand(sub, "correct-path", cmd_correct_path, PATH_EPILOG)
    cp.add_argument("--setup", metavar="SETUP.yaml", help="sensors, feature lines and robot_from_ref "
                    "(with --pose: default the setup named in POSE.json)")
    source = cp.add_mutually_exclusive_group(required=True)
    source.add_argument("--measurements", metavar="M.csv", help="estimate the pose from these (needs --setup)")
    source.add_argument("--pose", metavar="POSE.json", help="read ref_from_body from this JSON")
    cp.add_argument("--method", choices=METHODS, default="refined", help="with --measurements: " + METHOD_HELP)
    cp.add_argument("--path", required=True, metavar="PATH.csv", help="taught path: columns x,y,z (robot, mm)")
    cp.add_argument("--out", required=True, metavar="OUT.csv", help="the corrected path (same columns; '-' for stdout)")
    return slit


def add_subcommand(sub, name: str, func, epilog: str) -> argparse.ArgumentParser:
    """Add ``calib slit NAME``, run by ``func``, whose docstring is its ``--help`` description
    (the first line is its one-line help in ``calib slit --help``)."""
    doc = inspect.getdoc(func)
    parser = sub.add_parser(name, help=doc.splitlines()[0].rstrip("."), description=doc, epilog=epilog,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.set_defaults(func=func, subcommand_missing=None)
    add_quiet(parser)
    return parser


def run(args) -> bool:
    """Run the ``calib slit`` subcommand that ``args`` names; True on success."""
    return args.func(args)


def cmd_example(args) -> bool:
    """The paper's section 5 example: A, A+ and rank(A), against the printed tables.

    Reproduces paper 1's numerical example (section 5, Fig 6: four sensors on the corner lines
    of a box): A derived from the geometry (never typed in), A+ = (A^T A)^-1 A^T and rank(A),
    and which entries of the printed eqs 66-67 the derivation confirms and which it
    contradicts, and why. The columns of A are the paper's alpha, beta, gamma (the z-y-x Euler
    angles tilt, swing, spin) and dx, dy, dz.
    """
    outputs = Outputs.plan(args, [], files=("json",))
    data = example_data()
    if not outputs.to_stdout:
        print(example_text(data))
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
    return True


def estimate(setup_path: str, measurements_path: str, method: str):
    """(setup, pose) from the two files, the pose's warnings printed on stderr."""
    setup = load_setup(setup_path)
    points = load_measurements(measurements_path, setup)
    pose = setup.estimate(points, method)
    for w in pose.warnings:
        print(f"calib: warning: {measurements_path}: {w}", file=sys.stderr)
    return setup, pose


def cmd_pose(args) -> bool:
    """The body pose ref_from_body from one measured point per sensor.

    Estimates the body pose ref_from_body from the sensors' measured corner points:
    refined (the default: Gauss-Newton on the exact line-plane intersections, eqs 47-49,
    started from the linear solution) or linear (the paper's u = A+ v, eq 63, with A+ computed
    once per setup). Should the refinement not converge, the linear solution is reported with
    a warning, and the JSON `method` says so: it is always the method whose result is shown.

    The pose's rotation is given as z-y-x Euler angles, R = Rz(tilt) Ry(swing) Rx(spin), the
    paper's alpha, beta, gamma (eq 29); the JSON key euler_zyx_deg holds tilt, swing, spin.
    """
    outputs = Outputs.plan(args, [("setup file", args.setup), ("measurements file", args.measurements)],
                           files=("json",))
    _, pose = estimate(args.setup, args.measurements, args.method)
    data = {"setup": _relative_to(args.setup, None if outputs.to_stdout else args.json),
            "measurements": args.measurements, **pose.to_dict()}
    if not outputs.to_stdout:
        print(f"sensors: {', '.join(pose.sensors)}")
        print(pose.summary())
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
    return True


def _relative_to(path: str, json_path: str | None) -> str:
    """``path`` as the JSON file ``json_path`` names it: relative to that file's folder (as
    :func:`_setup_named_in` reads it); as given when the JSON is standard output (None)."""
    if json_path is None:
        return path
    return os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(json_path)))


def _setup_named_in(pose_path: str) -> str:
    """The setup file that a pose JSON names (key ``setup``, as ``calib slit pose --json`` writes it).

    The name is read relative to the pose file's folder, and must stay in it: an absolute
    name, or one that leaves the folder (``../``, or a symbolic link that leads out of it), is
    refused unread, as is a name that is not found: the user must then give ``--setup``, and
    the identity is never assumed for robot_from_ref. The messages show at most the first 40
    characters of the name, never the content of the file it names.
    """
    source = f"pose file {pose_path}"
    with open(pose_path, encoding="utf-8") as fh:  # already read and checked by load_pose_json
        named = json.load(fh).get("setup")
    if not isinstance(named, str) or not named.strip():
        raise InputError("names no setup (key `setup`), so robot_from_ref is unknown: give --setup SETUP.yaml",
                         source)
    shown = _shown(named)
    if os.path.isabs(named):
        raise InputError(f"names the setup by an absolute path ({shown}); a setup named in a pose file must be "
                         "in the pose file's folder: give --setup SETUP.yaml", source)
    folder = os.path.dirname(pose_path)
    path = os.path.join(folder, named)
    root, real = os.path.realpath(folder or os.curdir), os.path.realpath(path)
    if os.path.commonpath([root, real]) != root:
        raise InputError(f"names the setup {shown}, which is outside the pose file's folder: give --setup "
                         "SETUP.yaml", source)
    if not os.path.isfile(real):
        raise InputError(f"names the setup {shown}, which is not found beside the pose file: give --setup "
                         "SETUP.yaml", source)
    return path


def _shown(text: str, limit: int = 40) -> str:
    """``text`` as a message may show it: quoted, unprintable characters as ``?``, cut at ``limit``."""
    cut = "".join(c if c.isprintable() else "?" for c in text[:limit])
    return repr(cut + ("..." if len(text) > limit else ""))


def cmd_correct_path(args) -> bool:
    """Correct a taught robot path for the measured body pose.

    Corrects a robot path taught at the nominal body pose (eqs 64-65), with the pose estimated
    from measurements (as calib slit pose does, by --method) or read from a
    `calib slit pose --json` file.
    """
    if args.measurements and not args.setup:
        raise UsageError("--measurements needs --setup")
    outputs = Outputs.plan(args, [("setup file", args.setup), ("measurements file", args.measurements),
                                  ("pose file", args.pose), ("path file", args.path)], files=("out",))
    if args.measurements:
        setup, pose = estimate(args.setup, args.measurements, args.method)
        ref_from_body, robot_from_ref = pose.ref_from_body, setup.robot_from_ref
        if not outputs.to_stdout:
            print(pose.summary())
    else:
        ref_from_body = load_pose_json(args.pose)
        setup_path = args.setup or _setup_named_in(args.pose)
        if not args.setup:  # an input too, which no output may overwrite
            outputs.add_input("setup file", setup_path)
            print(f"setup {setup_path} (named in {args.pose})", file=sys.stderr if outputs.to_stdout else sys.stdout)
        robot_from_ref = load_setup(setup_path).robot_from_ref
    points, header, rows = load_path(args.path)
    corrected = correct_path(points, ref_from_body, robot_from_ref)
    shift = np.linalg.norm(corrected - points, axis=1)
    if not outputs.to_stdout:
        print(f"{len(points)} path points moved by {shift.min():.4f} to {shift.max():.4f} mm")
    with outputs:
        outputs.write(args.out, save_path, corrected, header, rows)
    return True
