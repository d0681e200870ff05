"""Laser slit-light sensors: body pose and path correction (paper 1).

Pose of a body measured by laser slit-light sensors (paper 1): each sensor's light plane
crosses a straight corner line of the body; the corner points give the body pose (linearised
least squares, eq 63, or iterated to the exact model), and the pose corrects a taught robot
path (eqs 64-65).

Subcommands: example (the paper's section 5 numerical example, against its printed tables),
pose (the body pose ref_from_body), correct-path (the taught path corrected for the pose).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys

import numpy as np

from ..errors import DegenerateConfigurationError, InputError, UsageError
from ..io.files import write_json
from ..slit.core import (
    PAPER_EQ66_A,
    PAPER_EQ66_V,
    PARAMETERS,
    SlitSetup,
    compare_with_paper,
    correct_path,
    load_measurements,
    load_path,
    load_pose_json,
    load_setup,
    paper_example_setup,
    row_labels,
    save_path,
)
from ._output import Outputs
from ._parsing import CommandParser

EXAMPLE_EPILOG = """example:
  calib slit example
  calib slit example --json example.json
"""

POSE_EPILOG = """examples:
  calib slit pose --setup samples/slit/fig6_setup.yaml --measurements samples/slit/fig6_measurements.csv
  calib slit pose --setup samples/slit/car_setup.yaml --measurements samples/slit/car_measurements_yz.csv \\
                  --method iterated --json pose.json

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
With --pose and no --setup, the setup is the one named in POSE.json (key "setup"), looked for
in the current folder and beside POSE.json; without it the command refuses.
"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``slit`` command and its subcommands to ``calib``'s subparsers.

    Each subcommand sets ``func``: ``args.func(args)`` runs it (see :func:`run`).
    """
    doc = sys.modules[__name__].__doc__.strip()
    slit = subparsers.add_parser(
        "slit", help=doc.splitlines()[0].rstrip("."), description=doc,
        epilog="run 'calib slit COMMAND --help' for the options of one command; 'calib slit example' "
        "reproduces the paper's numerical example", formatter_class=argparse.RawDescriptionHelpFormatter)
    slit.set_defaults(subcommand_missing=slit)
    sub = slit.add_subparsers(dest="slit_command", metavar="COMMAND", parser_class=CommandParser)

    ex = sub.add_parser("example", help="the paper's section 5: A, A+ and rank, against the printed tables",
                        description="Reproduce the paper's numerical example (section 5, Fig 6): A derived from "
                        "the geometry, A+ = (A^T A)^-1 A^T and rank(A), and which entries of the printed "
                        "eqs 66-67 the derivation confirms and which it contradicts.",
                        epilog=EXAMPLE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ex.add_argument("--json", metavar="OUT", help="write A, A_pinv, rank and the comparison as JSON ('-' for stdout)")
    ex.set_defaults(func=cmd_example, subcommand_missing=None)

    po = sub.add_parser("pose", help="body pose ref_from_body from one measurement per sensor",
                        description="Estimate the body pose ref_from_body from the sensors' measured corner "
                        "points: linear (the paper's u = A+ v, eq 63, A+ computed once per setup) or iterated "
                        "(Gauss-Newton on the exact line-plane intersections, eqs 47-49).",
                        epilog=POSE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    po.add_argument("--setup", required=True, metavar="SETUP.yaml", help="sensors and feature lines")
    po.add_argument("--measurements", required=True, metavar="M.csv", help="one measured point per sensor")
    po.add_argument("--method", choices=("linear", "iterated"), default="linear",
                    help="linear (default): the paper's method; iterated: exact to convergence")
    po.add_argument("--json", metavar="OUT", help="write the pose as JSON to OUT ('-' for stdout)")
    po.set_defaults(func=cmd_pose, subcommand_missing=None)

    cp = sub.add_parser("correct-path", help="correct a taught robot path for the measured body pose",
                        description="Correct a robot path taught at the nominal body pose (eqs 64-65), with "
                        "the pose estimated from measurements or read from a `calib slit pose --json` file.",
                        epilog=PATH_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    cp.add_argument("--setup", metavar="SETUP.yaml", help="sensors, feature lines and robot_from_ref "
                    "(with --pose: default the setup named in POSE.json)")
    source = cp.add_mutually_exclusive_group(required=True)
    source.add_argument("--measurements", metavar="M.csv", help="estimate the pose from these (needs --setup)")
    source.add_argument("--pose", metavar="POSE.json", help="read ref_from_body from this JSON")
    cp.add_argument("--method", choices=("linear", "iterated"), default="linear",
                    help="with --measurements: linear (default) or iterated")
    cp.add_argument("--path", required=True, metavar="PATH.csv", help="taught path: columns x,y,z (robot, mm)")
    cp.add_argument("--out", required=True, metavar="OUT.csv", help="the corrected path (same columns; '-' for stdout)")
    cp.set_defaults(func=cmd_correct_path, subcommand_missing=None)
    return slit


def run(args) -> bool:
    """Run the ``calib slit`` subcommand that ``args`` names; True on success."""
    return args.func(args)


def _format_row(label: str, values, width: int = 8, decimals: int = 4) -> str:
    return f"{label:6s}" + "".join(f"{v:{width}.{decimals}f}" for v in values)


def example_data() -> dict:
    """Everything ``calib slit example`` reports, as a JSON-ready dict."""
    setup = paper_example_setup()
    triples = []
    for idx in itertools.combinations(range(len(setup)), 3):
        try:
            rank = SlitSetup(setup.planes[list(idx)], setup.lines[list(idx)]).rank
        except DegenerateConfigurationError as exc:
            rank = exc.rank
        triples.append({"sensors": [i + 1 for i in idx], "rank": rank})
    return {"A": setup.A.tolist(), "A_pinv": setup.A_pinv.tolist(), "rank": setup.rank,
            "rows": row_labels(len(setup)), "columns": list(PARAMETERS),
            "points_nominal": setup.points_nominal.tolist(), "condition_number": setup.condition_number,
            "sensor_block_ranks": [int(np.linalg.matrix_rank(setup.A[3 * i:3 * i + 3])) for i in range(len(setup))],
            "three_sensor_ranks": triples, "comparison": compare_with_paper(setup)}


def example_text(data: dict) -> str:
    """The terminal report of ``calib slit example``."""
    A, Ap = np.array(data["A"]), np.array(data["A_pinv"])
    v = np.array(data["points_nominal"]).ravel()
    rows, cols = data["rows"], data["columns"]
    out = ["calib slit example: paper 1, section 5 (Fig 6): four slit sensors on the corner lines of a box",
           ("feature lines (body frame): a1(2, 1/2, 0)-b1(2, 3/2, 0), a2(1/2, 2, 0)-b2(3/2, 2, 0), "
            "a3(1/2, 0, 0)-b3(3/2, 0, 0), a4(2, 0, -3/2)-b4(2, 0, -1/2)"),
           "light planes (ref frame): Y = 1, X = 1, X = 1, Z = -1",
           "",
           "A (eq 66), derived from the geometry (d point / d pose at the nominal pose), beside the printed A and v:",
           f"{'':6s}" + "".join(f"{c:>7s}" for c in cols) + f"{'v':>7s}   | printed A            v",
           ]
    for i, r in enumerate(rows):
        mark = "" if np.allclose(A[i], PAPER_EQ66_A[i]) and abs(v[i] - PAPER_EQ66_V[i]) < 1e-9 else "  <- differs"
        out.append(f"{r:6s}" + "".join(f"{a:7.0f}" for a in A[i]) + f"{v[i]:7.0f}   | "
                   + " ".join(f"{a:2.0f}" for a in PAPER_EQ66_A[i]) + f"  {PAPER_EQ66_V[i]:2.0f}" + mark)
    out.append(f"rank(A) = {data['rank']} ({A.shape[0]} x {A.shape[1]}; independent rows per sensor: "
               f"{', '.join(map(str, data['sensor_block_ranks']))}), condition number "
               f"{data['condition_number']:.4g} (column-equilibrated)")
    out += ["", "A+ = (A^T A)^-1 A^T (eq 67), derived:",
            f"{'':6s}" + "".join(f"{r:>8s}" for r in rows)]
    out += [_format_row(c, Ap[j]) for j, c in enumerate(cols)]
    cmp = data["comparison"]
    out += ["", "the printed tables against the derivation:",
            f"{'table':10s} {'entries':>7s} {'confirmed':>9s}  contradicted (printed -> derived: why)"]
    for key, name in (("A", "A (66)"), ("v", "v (66)"), ("A_pinv", "A+ (67)")):
        c = cmp[key]
        bad = c["contradicted"]
        first = (f"{bad[0].get('row')}{'/' + bad[0]['column'] if 'column' in bad[0] else ''}: "
                 f"{bad[0]['printed']:+g} -> {bad[0]['derived']:+g}: {bad[0]['why']}") if bad else "none"
        out.append(f"{name:10s} {c['entries']:7d} {c['confirmed']:9d}  {first}")
        for b in bad[1:]:
            out.append(f"{'':30s}{b.get('row')}{'/' + b['column'] if 'column' in b else ''}: "
                       f"{b['printed']:+g} -> {b['derived']:+g}: {b['why']}")
    pp = cmp["pinv_of_printed_A"]
    out.append(f"the pseudo-inverse of the printed A (rank {pp['rank']}) reproduces only {pp['reproduced']} of the "
               f"{pp['entries']} printed A+ entries: the printed A+ was computed from the derived A, and the printed "
               "A's two differing signs are misprints")
    full = [t["sensors"] for t in data["three_sensor_ranks"] if t["rank"] == 6]
    out.append("three of the four sensors: rank(A) = " + ", ".join(
        f"{'+'.join(map(str, t['sensors']))}: {t['rank']}" for t in data["three_sensor_ranks"])
        + ("; the paper adds a fourth sensor because three lose rank, which holds for all triples but "
           + " and ".join("+".join(map(str, f)) for f in full) if full else "; no three of them reach rank 6"))
    return "\n".join(out)


def cmd_example(args) -> bool:
    """``calib slit example``."""
    outputs = Outputs.plan(args, [], files=("json",))
    data = example_data()
    if not outputs.to_stdout:
        print(example_text(data))
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
    return True


def _estimate(setup_path: str, measurements_path: str, method: str):
    setup = load_setup(setup_path)
    points = load_measurements(measurements_path, setup)
    pose = setup.estimate(points, method)
    for w in pose.warnings:
        print(f"calib: warning: {measurements_path}: {w}", file=sys.stderr)
    return setup, pose


def cmd_pose(args) -> bool:
    """``calib slit pose``."""
    outputs = Outputs.plan(args, [("setup file", args.setup), ("measurements file", args.measurements)],
                           files=("json",))
    _, pose = _estimate(args.setup, args.measurements, args.method)
    data = {"setup": args.setup, "measurements": args.measurements, **pose.to_dict()}
    if not outputs.to_stdout:
        print(f"sensors: {', '.join(pose.sensors)}")
        print(pose.summary())
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
    return True


def _setup_named_in(pose_path: str) -> str:
    """The setup file that a pose JSON names (key ``setup``, as ``calib slit pose --json`` writes it).

    A relative name is looked for in the current folder and beside the pose file; when it is
    missing, or names two different files, there is no setup to take robot_from_ref from, and
    the user must give ``--setup``: the identity is never assumed.
    """
    import os

    source = f"pose file {pose_path}"
    with open(pose_path, encoding="utf-8") as fh:  # already read and checked by load_pose_json
        named = json.load(fh).get("setup")
    if not isinstance(named, str) or not named.strip():
        raise InputError("names no setup (key `setup`), so robot_from_ref is unknown: give --setup SETUP.yaml",
                         source)
    places = [named] if os.path.isabs(named) else [named, os.path.join(os.path.dirname(pose_path), named)]
    found = []
    for p in places:
        if os.path.isfile(p) and not any(os.path.samefile(p, q) for q in found):
            found.append(p)
    if not found:
        raise InputError(f"names the setup {named!r}, which is not found (looked in the current folder and beside "
                         "the pose file): give --setup SETUP.yaml", source)
    if len(found) > 1:
        with open(found[0], "rb") as a, open(found[1], "rb") as b:
            if a.read() != b.read():
                raise InputError(f"names the setup {named!r}, which could be {found[0]} or {found[1]} (they differ): "
                                 "give --setup SETUP.yaml", source)
    return found[0]


def cmd_correct_path(args) -> bool:
    """``calib slit correct-path``."""
    if args.measurements and not args.setup:
        raise UsageError("--measurements needs --setup")
    outputs = Outputs.plan(args, [("setup file", args.setup), ("measurements file", args.measurements),
                                  ("pose file", args.pose), ("path file", args.path)], files=("out",))
    if args.measurements:
        setup, pose = _estimate(args.setup, args.measurements, args.method)
        ref_from_body, robot_from_ref = pose.ref_from_body, setup.robot_from_ref
        if not outputs.to_stdout:
            print(pose.summary())
    else:
        ref_from_body = load_pose_json(args.pose)
        setup_path = args.setup or _setup_named_in(args.pose)
        if not args.setup:
            print(f"setup {setup_path} (named in {args.pose})")
        robot_from_ref = load_setup(setup_path).robot_from_ref
    points, header, rows = load_path(args.path)
    corrected = correct_path(points, ref_from_body, robot_from_ref)
    shift = np.linalg.norm(corrected - points, axis=1)
    if not outputs.to_stdout:
        print(f"{len(points)} path points moved by {shift.min():.4f} to {shift.max():.4f} mm")
    with outputs:
        outputs.write(args.out, save_path, corrected, header, rows)
    return True
