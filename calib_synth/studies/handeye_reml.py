"""The robot-pose error model (REML) that calibrate_hand_eye estimates, against the true robot error.

Simulated cells (calib_synth.cell.make_cell, as the handeye-sigma study draws them) of K stations
each (--k-list), eye-in-hand and eye-to-hand, --noise-px pixel noise, --cells cells per case, the
robot's reported poses off by independent errors of σ DEG per axis in rotation and MM per axis in
position at each station (--levels, from a precise arm to a robot whose poses are far off).

calib solves each cell three times, f fixed at the truth:

- robot_model="exact": its error model is the first estimate, linearised at the robot-exact fit;
- robot_model="estimated": the MAP fit; its error model is re-estimated at the MAP's solution;
- the default ("auto"): the robot σ it reports (``result.validation["robot_sigma"]``), and
  whether the robot-plausibility warning fired (ROBOT_SIGMA_WARN: 0.1 deg, 1 mm per axis).

Reports per case the median over the cells of each estimate over the truth (the rms per axis of
the robot's actual pose errors at the cell's stations), with the smallest and largest ratio, the
share of the cells where the warning fired, and, for the MAP, the rms over the cells of the hand-
eye transform's error over its reported σ (rotation, position: about 1 when that σ is right).
"""

from __future__ import annotations

import numpy as np

from calib.handeye import ROBOT_SIGMA_WARN, calibrate_hand_eye
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    int_list,
    non_negative,
    positive_int,
    print_table,
)
from calib_synth.studies.handeye_sigma import draw_cell, transform_error

NAME = "handeye-reml"

LEVELS = ((0.005, 0.05), (0.02, 0.2), (0.05, 0.5), (0.1, 1.0), (0.2, 2.0), (0.5, 5.0), (1.0, 10.0))
REML_K = (25, 100)
MOUNTS = ("eye-in-hand", "eye-to-hand")
ESTIMATES = ("first", "map", "default")
MODELS = {"first": "exact", "map": "estimated", "default": "auto"}
WARNING = "the robot's reported poses are off"


def _cell_record(rng: np.random.Generator, K: int, level: tuple, eye_to_hand: bool, noise_px: float) -> dict:
    """One cell's estimates over its true robot error (rms per axis over its stations), the warning,
    and the MAP's hand-eye error over its σ (rotation, position; per axis)."""
    cell, _ = draw_cell(rng, K, None, level, eye_to_hand)
    views = cell.views(noise_px, rng)
    err = np.array([transform_error(B, T) for B, T in zip(cell.world_from_flange, cell.world_from_flange_true)])
    truth = np.sqrt(np.mean(err[:, :3] ** 2)), np.sqrt(np.mean(err[:, 3:] ** 2))
    rec = {"truth_deg": float(truth[0]), "truth_mm": float(truth[1])}
    for est, model in MODELS.items():
        r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, eye_to_hand=eye_to_hand,
                               robot_model=model)
        s = r.validation["robot_sigma"]
        rec[est] = [s["rotation_deg"] / truth[0], s["position_mm"] / truth[1]]
        if est == "default":
            rec["warned"] = any(WARNING in w for w in r.warnings)
            rec["default_model"] = r.validation["robot_model"]
        if est == "map":
            name = "world_from_camera" if eye_to_hand else "flange_from_camera"
            u = r.uncertainty[name]
            e = transform_error(r.hand_eye, cell.X)
            rec["map_z"] = (e / np.r_[u["rotation_deg"], u["position_mm"]]).tolist()
    return rec


def handeye_reml(levels=LEVELS, k_list=REML_K, cells: int = 5, noise_px: float = 0.2, seed: int = 0) -> dict:
    """The rows of the study (module docstring), one per mount, K and level."""
    rows = []
    for mount in MOUNTS:
        for K in k_list:
            for deg, mm in levels:
                rng = np.random.default_rng([seed, K, MOUNTS.index(mount), round(1e4 * deg), round(1e3 * mm)])
                recs = [_cell_record(rng, K, (deg, mm), mount == "eye-to-hand", noise_px) for _ in range(cells)]
                row = {"mount": mount, "stations": K, "deg": deg, "mm": mm, "cells": recs,
                       "warned": float(np.mean([r["warned"] for r in recs])),
                       "default_kept_map": float(np.mean([r["default_model"] == "estimated" for r in recs])),
                       "map_z_rms": np.sqrt(np.mean([np.square(r["map_z"]).reshape(2, 3).mean(axis=1) for r in recs],
                                                    axis=0)).tolist()}
                for est in ESTIMATES:
                    a = np.array([r[est] for r in recs])
                    row[est] = {"median": np.median(a, axis=0).tolist(), "min": a.min(axis=0).tolist(),
                                "max": a.max(axis=0).tolist()}
                rows.append(row)
    return {"study": NAME, "noise_px": noise_px, "cells": cells, "seed": seed,
            "robot_sigma_warn": list(ROBOT_SIGMA_WARN), "rows": rows}


def handeye_reml_table(data: dict) -> str:
    """Markdown: per row the median estimate/truth (rotation, position) of each estimate with its range,
    the warning's share and the MAP's error/σ."""
    head = ("| mount | K | robot σ deg, mm | first estimate | MAP's re-estimate | default's robot σ | warned "
            "| default kept the MAP | MAP error/σ rot, pos |")
    lines = [head, "|---" * 9 + "|"]

    def cell(v):
        return (f"{v['median'][0]:.2f}, {v['median'][1]:.2f} ({v['min'][0]:.2f}-{v['max'][0]:.2f}, "
                f"{v['min'][1]:.2f}-{v['max'][1]:.2f})")
    for r in data["rows"]:
        lines.append(f"| {r['mount']} | {r['stations']} | {r['deg']:g}, {r['mm']:g} | {cell(r['first'])} | "
                     f"{cell(r['map'])} | {cell(r['default'])} | {r['warned']:.0%} | "
                     f"{r['default_kept_map']:.0%} | "
                     f"{r['map_z_rms'][0]:.2f}, {r['map_z_rms'][1]:.2f} |")
    lines.append(f"\nestimate / truth, rotation and position: median over {data['cells']} cells (smallest-largest); "
                 f"{data['noise_px']:g} px pixel noise; warned: the share of cells the default flags as more than "
                 f"{data['robot_sigma_warn'][0]:g} deg, {data['robot_sigma_warn'][1]:g} mm per axis; MAP error/σ: the "
                 "rms over the cells and axes of the MAP's hand-eye error over its reported σ")
    return "\n".join(lines)


def run(args) -> int:
    data = handeye_reml(args.levels, args.k_list, args.cells, args.noise_px, args.seed)
    print_table(handeye_reml_table(data), args)
    emit_json(data, args.json)
    return 0


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--levels", type=deg_mm_levels, default=list(LEVELS), metavar="DEG,MM[;DEG,MM...]",
                   help="the robot's independent pose errors per axis (default "
                   + ";".join(f"{d:g},{m:g}" for d, m in LEVELS) + ")")
    p.add_argument("--k-list", type=int_list, default=list(REML_K), metavar="K1,K2",
                   help="stations per cell (default 25,100)")
    p.add_argument("--cells", type=positive_int, default=5, metavar="N", help="cells per case (default 5)")
    p.add_argument("--noise-px", type=non_negative, default=0.2, metavar="S", help="pixel noise (default 0.2)")
    add_seed(p)
    add_json(p)
