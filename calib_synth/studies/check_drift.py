"""Drift test of calib check on simulated cells: false alarms and power against bump size and stations.

Each trial is a new random cell (calib_synth.cell.make_cell), calibrated by calibrate_hand_eye on
--cal-stations stations (points with --noise-px pixel noise, the robot reporting its poses with
--robot-noise DEG,MM), then checked by calib.check.check_drift on --sets independent sets of new
stations of every size in --stations: untouched (the false alarms, to be 1 - confidence) and with
the camera bumped on the flange by each of --bumps-mm (the camera centre moved in a random
direction) and --bumps-deg (the camera turned about its centre, about a random axis). Power is
the fraction of bumped sets called "drift"; "camera" the fraction of those calls that named the
camera as what moved. The new stations' noise is drawn once per set (common to every bump). The
calibrations run without their leave-one-out validation (calibrate_hand_eye validation=False:
the same estimate and covariance as calib handeye's default on these cells, at a fraction of
the time).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from calib.check import calibration_from_dict, check_drift
from calib.handeye import calibrate_hand_eye
from calib.transforms import make_transform, matrix_from_rvec
from calib_synth.cell import CELL_CAMERA, make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    int_list,
    non_negative,
    positive_int,
    positive_list,
    print_table,
)

NAME = "check-drift"


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--calibrations", type=positive_int, default=250, help="calibrated cells (default 250)")
    p.add_argument("--sets", type=positive_int, default=4, help="sets of new stations per cell (default 4)")
    p.add_argument("--cal-stations", type=positive_int, default=20, help="stations of each calibration (default 20)")
    p.add_argument("--stations", type=int_list, default=[3, 5, 10], help="new stations per check (default 3,5,10)")
    p.add_argument("--bumps-mm", type=positive_list, default=[0.05, 0.1, 0.2, 0.5, 1.0, 2.0],
                   help="camera moves, mm (default 0.05,0.1,0.2,0.5,1,2)")
    p.add_argument("--bumps-deg", type=positive_list, default=[0.005, 0.01, 0.02, 0.05, 0.1],
                   help="camera turns, deg (default 0.005,0.01,0.02,0.05,0.1)")
    p.add_argument("--no-bumps", action="store_true", help="only the untouched cell (the false alarms)")
    p.add_argument("--noise-px", type=non_negative, default=0.3, help="pixel noise σ (default 0.3)")
    p.add_argument("--robot-noise", type=deg_mm_levels, default=[(0.0, 0.0)], metavar="DEG,MM",
                   help="σ of the robot's reported rotation and position per axis (default 0,0)")
    p.add_argument("--eye-to-hand", action="store_true", help="a fixed camera, the mask on the flange")
    p.add_argument("--confidence", type=float, default=0.99, help="of the test (default 0.99)")
    add_seed(p)
    add_json(p)


def bumped(X: np.ndarray, kind: str, size: float, rng: np.random.Generator) -> np.ndarray:
    """X with the camera moved by ``size`` mm in a random direction ("mm") or turned by ``size`` deg
    about a random axis through its centre ("deg"), in X's left frame."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    if kind == "mm":
        return make_transform(X[:3, :3], X[:3, 3] + size * u)
    return make_transform(matrix_from_rvec(np.radians(size) * u) @ X[:3, :3], X[:3, 3])


def _one_cell(args, trial: int, robot_noise: tuple) -> list:
    """Rows (stations, bump kind, size, verdict, moved, chi2, the calibration's robot model) of one calibrated cell."""
    rng = np.random.default_rng([args.seed, trial])
    n_max = max(args.stations)
    cell = make_cell(rng, args.cal_stations + args.sets * n_max, eye_in_hand=not args.eye_to_hand,
                     robot_noise=robot_noise)
    n = args.cal_stations
    views = cell.views(args.noise_px, rng)
    res = calibrate_hand_eye(cell.world_from_flange[:n], views[:n], CELL_CAMERA, fix_focal=True,
                             eye_to_hand=args.eye_to_hand, validation=False)
    cal = calibration_from_dict(res.to_dict(), CELL_CAMERA)
    bumps = [("none", 0.0)] + _bumps(args)
    rows = []
    for j in range(args.sets):
        directions = np.random.default_rng([args.seed, trial, j, 1])
        for kind, size in bumps:
            X = cell.X if kind == "none" else bumped(cell.X, kind, size, directions)
            c = dataclasses.replace(cell, X=X)
            noise = np.random.default_rng([args.seed, trial, j])
            ks = range(n + j * n_max, n + (j + 1) * n_max)
            new = [c.pixels(k, args.noise_px, noise) for k in ks]
            B = [cell.world_from_flange[k] for k in ks]
            for m in args.stations:
                r = check_drift(cal, B[:m], new[:m], confidence=args.confidence)
                rows.append((m, kind, size, r.verdict, r.moved, r.chi2, res.robot_model))
    return rows


def _bumps(args) -> list:
    return [] if args.no_bumps else [("mm", b) for b in args.bumps_mm] + [("deg", b) for b in args.bumps_deg]


def _rate(hits: int, n: int) -> dict:
    """A rate with its 95% Wilson interval."""
    if n == 0:
        return {"rate": None, "n": 0, "low": None, "high": None}
    p, z = hits / n, 1.959964
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return {"rate": p, "n": n, "low": centre - half, "high": centre + half}


def summarise(rows: list, stations: list, bumps: list) -> dict:
    """False alarms per station count and power (with the 'camera' attribution) per bump and count."""
    out = {"false_alarms": {}, "power": {}}
    for m in stations:
        null = [r for r in rows if r[0] == m and r[1] == "none"]
        out["false_alarms"][str(m)] = _rate(sum(r[3] == "drift" for r in null), len(null))
        out["false_alarms"][str(m)]["mean_chi2"] = float(np.mean([r[5] for r in null]))
        out["false_alarms"][str(m)]["by_robot_model"] = {
            model: _rate(sum(r[3] == "drift" for r in null if r[6] == model), sum(r[6] == model for r in null))
            for model in sorted({r[6] for r in null})}
    for kind, size in bumps:
        key = f"{size:g} {kind}"
        out["power"][key] = {}
        for m in stations:
            sel = [r for r in rows if r[0] == m and r[1] == kind and r[2] == size]
            calls = [r for r in sel if r[3] == "drift"]
            entry = _rate(len(calls), len(sel))
            entry["camera_named"] = (sum(r[4] == "camera" for r in calls) / len(calls)) if calls else None
            out["power"][key][str(m)] = entry
    return out


def table(summary: dict, stations: list, confidence: float) -> str:
    lines = [f"false alarms at {100 * confidence:g}% confidence (expected {100 * (1 - confidence):g}%):",
             "stations  rate %   95% interval     trials  mean chi2  (by the calibration's robot model)"]
    for m in stations:
        f = summary["false_alarms"][str(m)]
        by = ", ".join(f"{k} {100 * v['rate']:.2f}% of {v['n']}" for k, v in f["by_robot_model"].items())
        lines.append(f"{m:8d} {100 * f['rate']:6.2f}   {100 * f['low']:5.2f} .. {100 * f['high']:5.2f}  {f['n']:8d}"
                     f"  {f['mean_chi2']:9.2f}  ({by})")
    if not summary["power"]:
        return "\n".join(lines)
    lines.append("power (fraction of bumped cells called drift; in brackets: the fraction of those naming the camera):")
    lines.append("bump      " + "".join(f"{m:>6d} stations " for m in stations))
    for key, per in summary["power"].items():
        cells = []
        for m in stations:
            e = per[str(m)]
            cam = "-" if e["camera_named"] is None else f"{e['camera_named']:.2f}"
            cells.append(f"{100 * e['rate']:6.1f}% ({cam})")
        lines.append(f"{key:9s} " + " ".join(f"{c:>15s}" for c in cells))
    return "\n".join(lines)


def run(args) -> int:
    if not 0 < args.confidence < 1:
        raise SystemExit("calib_synth.study: error: --confidence must be between 0 and 1")
    robot_noise = tuple(args.robot_noise[0])
    rows = []
    for trial in range(args.calibrations):
        rows += _one_cell(args, trial, robot_noise)
    summary = summarise(rows, args.stations, _bumps(args))
    print_table(f"check-drift: {'eye-to-hand' if args.eye_to_hand else 'eye-in-hand'}, {args.calibrations} "
                f"calibrations of {args.cal_stations} stations x {args.sets} sets, pixel noise {args.noise_px} px, "
                f"robot noise {robot_noise[0]:g} deg {robot_noise[1]:g} mm\n"
                + table(summary, args.stations, args.confidence), args)
    emit_json({"study": NAME, "calibrations": args.calibrations, "sets": args.sets, "cal_stations": args.cal_stations,
               "noise_px": args.noise_px, "robot_noise": list(robot_noise), "eye_in_hand": not args.eye_to_hand,
               "confidence": args.confidence, "seed": args.seed, **summary}, args.json)
    return 0
