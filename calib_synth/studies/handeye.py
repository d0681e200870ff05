"""Hand-eye error of calib against the five cv2.calibrateHandEye methods.

Simulated robot cells (eye-in-hand, 12 stations): rotation and translation error of
flange_from_camera for cv2.calibrateHandEye (TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS;
per-station solvePnP, f known) and calib with the mask pose known and unknown, with and
without the robot-noise model, on the same detections.

Each trial draws a cell (calib_synth.cell.make_cell), noisy detections (Gaussian pixel noise) and
noisy robot poses, and solves it with each of OpenCV's five AX = XB methods, given the
per-station poses from cv2.solvePnP (ITERATIVE) with the true intrinsics, and with calib with
the mask pose known (paper 2's set-up) and unknown, f fixed at the truth as OpenCV's is,
with and without the robot-noise model (robot_sigma = the true sigma). Errors are of the
hand-eye transform: the rotation angle (deg) and the translation distance (mm) from the
truth. --robot-noise takes several levels, one table each.
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.errors import CalibrationError
from calib.handeye import HAND_EYE_METHODS, calibrate_hand_eye, quiet_opencv
from calib.transforms import make_transform, rotation_angle_deg
from calib_synth.cell import make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    positive_int,
    table_stream,
)

NAME = "handeye"

HANDEYE_DEFAULTS = {"trials": 100, "stations": 12, "noise_px": 0.3, "robot_deg": 0.002, "robot_mm": 0.01}


def hand_eye_errors(X, X_true) -> tuple[float, float]:
    """(rotation angle, deg; translation distance, mm) of a transform (4, 4) from the truth."""
    return rotation_angle_deg(X[:3, :3], X_true[:3, :3]), float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]))


def opencv_hand_eye(cell, views) -> dict:
    """flange_from_camera from each cv2.calibrateHandEye method, on solvePnP poses with the true K."""
    K = cell.camera.camera_matrix()
    Rg, tg, Rc, tc = [], [], [], []
    for B, (p, uv) in zip(cell.world_from_flange, views):
        ok, rvec, tvec = cv2.solvePnP(p, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        Rg.append(B[:3, :3])
        tg.append(B[:3, 3].reshape(3, 1))
        Rc.append(cv2.Rodrigues(rvec)[0])
        tc.append(tvec)
    out = {}
    for name, flag in HAND_EYE_METHODS.items():
        try:
            with quiet_opencv():
                R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=flag)
            X = make_transform(R, t.ravel())
            out[name] = X if np.all(np.isfinite(X)) else None
        except cv2.error:
            out[name] = None
    return out


def handeye(trials: int = 100, stations: int = 12, noise_px: float = 0.3, robot_deg: float = 0.002,
            robot_mm: float = 0.01, seed: int = 0) -> dict:
    """Errors of calib and OpenCV over ``trials`` cells (see the module docstring)."""
    methods = [f"cv2.{m}" for m in HAND_EYE_METHODS] + [
        "calib, mask known", "calib, mask known, robot noise modelled",
        "calib, mask unknown", "calib, mask unknown, robot noise modelled"]
    errs = {m: [] for m in methods}
    failures = {m: 0 for m in methods}
    rng = np.random.default_rng(seed)
    for _ in range(trials):
        cell = make_cell(rng, stations, robot_noise=(robot_deg, robot_mm))
        views = cell.views(noise_px, rng)
        for name, X in opencv_hand_eye(cell, views).items():
            if X is None:
                failures[f"cv2.{name}"] += 1
            else:
                errs[f"cv2.{name}"].append(hand_eye_errors(X, cell.X))
        for label, known, model in (("calib, mask known", True, False),
                                    ("calib, mask known, robot noise modelled", True, True),
                                    ("calib, mask unknown", False, False),
                                    ("calib, mask unknown, robot noise modelled", False, True)):
            try:
                r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                                       world_from_mask=cell.Y if known else None,
                                       robot_sigma=(robot_deg, robot_mm) if model and robot_deg > 0 else None)
                errs[label].append(hand_eye_errors(r.flange_from_camera, cell.X))
            except CalibrationError:
                failures[label] += 1
    rows = {}
    for m in methods:
        e = np.array(errs[m]) if errs[m] else np.full((1, 2), np.nan)
        rows[m] = {"rot_deg_median": float(np.median(e[:, 0])), "rot_deg_rms": float(np.sqrt(np.mean(e[:, 0]**2))),
                   "trans_mm_median": float(np.median(e[:, 1])),
                   "trans_mm_rms": float(np.sqrt(np.mean(e[:, 1]**2))), "failures": failures[m]}
    best_rot = min(rows[f"cv2.{m}"]["rot_deg_rms"] for m in HAND_EYE_METHODS)
    best_trans = min(rows[f"cv2.{m}"]["trans_mm_rms"] for m in HAND_EYE_METHODS)
    for m in methods:
        rows[m]["rot_vs_best_cv2"] = rows[m]["rot_deg_rms"] / best_rot
        rows[m]["trans_vs_best_cv2"] = rows[m]["trans_mm_rms"] / best_trans
    return {"study": "handeye", "trials": trials, "stations": stations, "noise_px": noise_px,
            "robot_noise": {"rotation_deg": robot_deg, "translation_mm": robot_mm}, "seed": seed, "rows": rows,
            "goals": handeye_goals(rows)}


def handeye_goals(rows: dict) -> list:
    """The accuracy targets, checked on RMS errors (ratios to the best OpenCV method)."""
    known = rows["calib, mask known, robot noise modelled"]
    unknown = rows["calib, mask unknown, robot noise modelled"]
    return [{"goal": "mask known: rotation <= 0.4x best cv2", "ratio": known["rot_vs_best_cv2"],
             "met": known["rot_vs_best_cv2"] <= 0.4},
            {"goal": "mask known: translation <= 0.5x best cv2", "ratio": known["trans_vs_best_cv2"],
             "met": known["trans_vs_best_cv2"] <= 0.5},
            {"goal": "mask unknown: rotation <= 1x best cv2", "ratio": unknown["rot_vs_best_cv2"],
             "met": unknown["rot_vs_best_cv2"] <= 1.0},
            {"goal": "mask unknown: translation <= 0.5x best cv2", "ratio": unknown["trans_vs_best_cv2"],
             "met": unknown["trans_vs_best_cv2"] <= 0.5}]


def handeye_table(data: dict) -> str:
    """Markdown table of :func:`handeye`."""
    rn = data["robot_noise"]
    lines = [f"{data['trials']} cells, {data['stations']} stations, {data['noise_px']} px noise, robot noise "
             f"{rn['rotation_deg']} deg / {rn['translation_mm']} mm per axis; f known to all methods", "",
             "| method | rot median deg | rot rms deg | trans median mm | trans rms mm | rot / best cv2 | "
             "trans / best cv2 | failed |", "|---|---|---|---|---|---|---|---|"]
    for m, r in data["rows"].items():
        lines.append(f"| {m} | {r['rot_deg_median']:.4f} | {r['rot_deg_rms']:.4f} | {r['trans_mm_median']:.3f} | "
                     f"{r['trans_mm_rms']:.3f} | {r['rot_vs_best_cv2']:.2f} | {r['trans_vs_best_cv2']:.2f} | "
                     f"{r['failures']} |")
    lines.append("")
    for g in data["goals"]:
        lines.append(f"- {g['goal']}: {g['ratio']:.2f} ({'met' if g['met'] else 'NOT met'})")
    return "\n".join(lines)


def add_parser(sub) -> None:
    he = add_study(sub, NAME, __doc__)
    he.add_argument("--trials", type=positive_int, default=HANDEYE_DEFAULTS["trials"], metavar="N",
                    help="cells (default 100)")
    he.add_argument("--stations", type=positive_int, default=HANDEYE_DEFAULTS["stations"], metavar="K",
                    help="stations per cell (default 12)")
    he.add_argument("--noise-px", type=float, default=HANDEYE_DEFAULTS["noise_px"], metavar="S",
                    help="pixel noise (default 0.3)")
    he.add_argument("--robot-noise", type=deg_mm_levels, default=None, metavar="DEG,MM[;DEG,MM]",
                    help="robot pose noise per axis, one or more levels (default 0.002,0.01)")
    add_seed(he)
    add_json(he)


def run(args) -> int:
    levels = args.robot_noise or [(HANDEYE_DEFAULTS["robot_deg"], HANDEYE_DEFAULTS["robot_mm"])]
    out = table_stream(args)  # keep stdout pure JSON with --json -
    runs = []
    for deg, mm in levels:
        data = handeye(args.trials, args.stations, args.noise_px, deg, mm, args.seed)
        print(handeye_table(data) + "\n", file=out)
        runs.append(data)
    emit_json(runs[0] if len(runs) == 1 else {"study": "handeye", "runs": runs}, args.json)
    return 0
