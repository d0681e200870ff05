"""Pure-translation stations (paper 2's Cartesian mode), mask pose known.

Cells whose stations are pure translations of one view square to the mask: calib's error with
f and S_x free, and how often cv2.calibrateHandEye fails on them.

Station 0 looks straight down at the mask (so no single view determines f), the others are
pure translations of it. OpenCV's AX = XB methods get no rotation and are degenerate here;
calib stacks the stations into one non-coplanar target. calib starts from f 10 % low and S_x
2 % high.
"""

from __future__ import annotations

import numpy as np

from calib.handeye import HAND_EYE_METHODS, calibrate_hand_eye
from calib_synth.cell import make_cell
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, positive_int, print_table
from calib_synth.studies.handeye import hand_eye_errors, opencv_hand_eye

NAME = "cartesian"


def cartesian(trials: int = 50, stations: int = 6, noise_px: float = 0.3, seed: int = 0) -> dict:
    """Pure-translation stations (paper 2's Cartesian mode), mask pose known, f and S_x free.

    Station 0 looks straight down at the mask (so no single view determines f), the
    others are pure translations of it. OpenCV's AX = XB methods get no rotation and
    are degenerate here; calib stacks the stations into one non-coplanar target.
    """
    rng = np.random.default_rng(seed)
    rot, trans, f_err, sx_err, cv_fail = [], [], [], [], 0
    for _ in range(trials):
        cell = make_cell(rng, stations, n_cartesian=stations - 1, max_tilt_deg=1e-6)
        views = cell.views(noise_px, rng)
        start = cell.camera.replace(focal_mm=cell.camera.focal_mm * 0.9, sx=1.02)
        r = calibrate_hand_eye(cell.world_from_flange, views, start, world_from_mask=cell.Y)
        a, b = hand_eye_errors(r.flange_from_camera, cell.X)
        rot.append(a)
        trans.append(b)
        f_err.append(abs(r.focal_length - cell.camera.focal_mm))
        sx_err.append(abs(r.sx - cell.camera.sx))
        cv = opencv_hand_eye(cell, views)
        cv_fail += sum(X is None or hand_eye_errors(X, cell.X)[1] > 50 for X in cv.values())
    q = {"rot_deg": rot, "trans_mm": trans, "f_mm": f_err, "sx": sx_err}
    return {"study": "cartesian", "trials": trials, "stations": stations, "noise_px": noise_px, "seed": seed,
            "median": {k: float(np.median(v)) for k, v in q.items()},
            "rms": {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in q.items()},
            "cv2_failed_or_off_by_50mm": cv_fail, "cv2_runs": trials * len(HAND_EYE_METHODS)}


def cartesian_table(data: dict) -> str:
    lines = [f"{data['trials']} cells, {data['stations']} pure-translation stations (station 0 square to the mask), "
             f"{data['noise_px']} px noise, mask pose known, f and S_x free (start f -10%, S_x +2%)", "",
             "| | rotation deg | translation mm | abs f error mm | abs S_x error |", "|---|---|---|---|---|"]
    for k in ("median", "rms"):
        v = data[k]
        lines.append(f"| {k} | {v['rot_deg']:.4f} | {v['trans_mm']:.3f} | {v['f_mm']:.4f} | {v['sx']:.2e} |")
    lines.append("")
    lines.append(f"cv2.calibrateHandEye on the same stations: {data['cv2_failed_or_off_by_50mm']} of "
                 f"{data['cv2_runs']} runs failed or were more than 50 mm off")
    return "\n".join(lines)


def add_parser(sub) -> None:
    ca = add_study(sub, NAME, __doc__)
    ca.add_argument("--trials", type=positive_int, default=50, metavar="N", help="cells (default 50)")
    ca.add_argument("--stations", type=positive_int, default=6, metavar="K", help="stations per cell (default 6)")
    ca.add_argument("--noise-px", type=float, default=0.3, metavar="S", help="pixel noise (default 0.3)")
    add_seed(ca)
    add_json(ca)


def run(args) -> int:
    data = cartesian(args.trials, args.stations, args.noise_px, args.seed)
    print_table(cartesian_table(data), args)
    emit_json(data, args.json)
    return 0
