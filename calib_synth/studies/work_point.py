"""Work-point σ of a hand-eye calibration against Monte Carlo, eye-in-hand and eye-to-hand.

One simulated cell per mount (calib_synth.cell.make_cell, --stations stations, fixed geometry),
calibrated --trials times with new pixel noise (--noise-px) and robot noise (--robot-noise
DEG,MM) each time. Work points lie on the camera's optical axis at --distances mm from its
centre (0: the camera centre itself), given in the flange frame (eye-in-hand) or the world frame
(eye-to-hand) through the true transform. For each, the error of the point located through the
estimate, X̂ X⁻¹ p − p, is compared per axis and in 3-D with the σ that calib.check.work_point_sigma
reports from the result's covariance (rms over trials): the ratio Monte Carlo / reported is to
lie within 0.8-1.25. Without --validation the calibrations skip their leave-one-out validation
(the same estimate, and with pixel noise alone the same covariance).
"""

from __future__ import annotations

import numpy as np

from calib.check.workpoint import work_point_sigma
from calib.handeye import calibrate_hand_eye
from calib.transforms import invert_transform
from calib_synth.cell import CELL_CAMERA, make_cell, perturb_pose
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    float_list,
    non_negative,
    positive_int,
    print_table,
)

NAME = "work-point"


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--trials", type=positive_int, default=200, help="noise draws per mount (default 200)")
    p.add_argument("--stations", type=positive_int, default=15, help="stations of the calibration (default 15)")
    p.add_argument("--distances", type=float_list, default=[0.0, 300.0, 1000.0, 3000.0],
                   help="work points on the optical axis, mm from the camera (default 0,300,1000,3000)")
    p.add_argument("--noise-px", type=non_negative, default=0.3, help="pixel noise σ (default 0.3)")
    p.add_argument("--robot-noise", type=deg_mm_levels, default=[(0.0, 0.0)], metavar="DEG,MM",
                   help="σ of the robot's reported rotation and position (default 0,0)")
    p.add_argument("--validation", action="store_true",
                   help="calibrate with the leave-one-out validation, as calib handeye does (with robot noise "
                   "the reported σ is then the station-cluster one)")
    add_seed(p)
    add_json(p)


def _mount(args, eye_in_hand: bool) -> list:
    """Rows per distance: MC σ and rms reported σ per axis and 3-D, ratios."""
    cell = make_cell(np.random.default_rng([args.seed, eye_in_hand]), args.stations, eye_in_hand=eye_in_hand,
                     robot_noise=(0.0, 0.0))
    points = [cell.X[:3, :3] @ np.array([0.0, 0.0, d]) + cell.X[:3, 3] for d in args.distances]
    errors, reported = [], []
    for t in range(args.trials):
        rng = np.random.default_rng([args.seed, eye_in_hand, t, 1])
        B = [_perturb(T, args.robot_noise[0], rng) for T in cell.world_from_flange_true]
        res = calibrate_hand_eye(B, cell.views(args.noise_px, rng), CELL_CAMERA, fix_focal=True,
                                 eye_to_hand=not eye_in_hand, validation=args.validation)
        cov = np.asarray(res.uncertainty["covariance"]["matrix"])[:6, :6]
        X = res.hand_eye
        move = X @ invert_transform(cell.X)
        errors.append([move[:3, :3] @ p + move[:3, 3] - p for p in points])
        reported.append([work_point_sigma(X, cov, p).covariance for p in points])
    errors, reported = np.array(errors), np.array(reported)          # (T, P, 3), (T, P, 3, 3)
    rows = []
    for i, d in enumerate(args.distances):
        mc = np.sqrt(np.mean(errors[:, i] ** 2, axis=0))
        rep = np.sqrt(np.mean(np.diagonal(reported[:, i], axis1=1, axis2=2), axis=0))
        mc3, rep3 = float(np.sqrt(np.sum(mc**2))), float(np.sqrt(np.sum(rep**2)))
        rows.append({"mount": "eye-in-hand" if eye_in_hand else "eye-to-hand", "distance_mm": round(d, 6),
                     "mc_mm": mc.tolist(), "reported_mm": rep.tolist(), "ratio": (mc / rep).tolist(),
                     "mc_3d_mm": mc3, "reported_3d_mm": rep3, "ratio_3d": mc3 / rep3})
    return rows


def _perturb(T, noise, rng):
    return perturb_pose(T, noise[0], noise[1], rng) if noise[0] > 0 or noise[1] > 0 else T


def run(args) -> int:
    rows = _mount(args, True) + _mount(args, False)
    lines = [f"work-point: {args.trials} calibrations of {args.stations} stations per mount, pixel noise "
             f"{args.noise_px} px, robot noise {args.robot_noise[0][0]:g} deg {args.robot_noise[0][1]:g} mm",
             "mount        distance mm   MC σ x,y,z mm            reported σ x,y,z mm      MC/reported x,y,z   "
             "3-D MC  3-D rep  ratio"]
    for r in rows:
        lines.append(f"{r['mount']:12s} {r['distance_mm']:11.0f}   " + ",".join(f"{v:.4f}" for v in r["mc_mm"])
                     + "   " + ",".join(f"{v:.4f}" for v in r["reported_mm"]) + "   "
                     + ",".join(f"{v:.2f}" for v in r["ratio"])
                     + f"   {r['mc_3d_mm']:6.4f}  {r['reported_3d_mm']:6.4f}  {r['ratio_3d']:.2f}")
    ratios = [v for r in rows for v in r["ratio"]]
    lines.append(f"ratios MC/reported: {min(ratios):.2f} .. {max(ratios):.2f} (goal 0.8 .. 1.25)")
    print_table("\n".join(lines), args)
    emit_json({"study": NAME, "trials": args.trials, "validation": args.validation,
               "stations": args.stations, "noise_px": args.noise_px,
               "robot_noise": list(args.robot_noise[0]), "seed": args.seed, "rows": rows}, args.json)
    return 0
