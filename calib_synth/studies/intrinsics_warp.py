"""The board warp of many-view intrinsics calibration on renders of a bent board, and on real sets.

Renders: a 9 x 7 board (30 mm pitch) bent by mrcal's two-parameter bow, z offset
warp_x (1 - u_x^2) + warp_y (1 - u_y^2) with u the board coordinate scaled to [-1, 1]
(--bow, default 0.8,-0.3 mm), seen in K views (--views, default 10, 20) at random tilts
(15-35 deg) about 550 mm from a 1280 x 960 camera (fx 1100, fy 1090, cx 650, cy 470 px, k1 -0.12,
k2 0.08, p1 4e-4, p2 -3e-4). calib.calibrate_intrinsics (model opencv, default terms, the warp
estimated, outliers dropped: its defaults).

(a) Noise-free: the largest error of the warp (mm) and the largest relative error of fx, fy,
cx, cy (goal: warp within 1e-9 mm, intrinsics within 1e-9).

(b) --trials noisy copies (Gaussian, --sigma, default 0.3 px) of the same views: per parameter
(warp_x, warp_y, fx, fy, cx, cy) the RMSE over the trials over the Cramer-Rao bound at the truth,
sqrt(diag((J^T J)^-1)) sigma with J the Jacobian of every projection by the intrinsics, the warp
and every pose (goal at most 1.10), and the observed sd over the reported sigma (goal 0.8-1.25).
The points the default outlier rejection dropped are counted over all trials (false rejections:
every point is clean; goal at most 1e-4 of the points). The flat fit (warp=False) on the same
noisy views gives the bias a flat board model leaves, in units of the bound.

(c) With --real DATA (the folder of the upstream sets: opencv_stereo_chessboard_9x6,
rosi_industrial_calibration_10x10 and _charuco, camcalibAPI_asymmetric_grid_circles and
_symmetric_grid_circles; the mask files from tests/data/images of the calib checkout): each
set calibrated flat (warp=False) and with the warp, both with the outliers dropped: the rms, the
warp and its sigma (mm), the shift of fx, fy, cx, cy in px and in the flat fit's sigma.
"""

from __future__ import annotations

import glob

import numpy as np

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    checkout_images,
    emit_json,
    fail,
    float_list,
    goal_lines,
    int_list,
    positive_int,
    print_table,
)

NAME = "intrinsics-warp"

SIZE = (1280, 960)
K_TRUE = ((1100.0, 0.0, 650.0), (0.0, 1090.0, 470.0), (0.0, 0.0, 1.0))
DIST_TRUE = (-0.12, 0.08, 4e-4, -3e-4, 0.0)
BOW_MM = (0.8, -0.3)
TERMS = ("warp_x", "warp_y", "fx", "fy", "cx", "cy")
EXACT_GOAL = 1e-9
CRLB_GOAL = 1.10
SIGMA_RATIO_GOAL = (0.8, 1.25)
FALSE_REJECTION_GOAL = 1e-4
#: set -> (image glob under --real, mask folder under tests/data/images)
REAL_SETS = {
    "OpenCV left 13": ("opencv_stereo_chessboard_9x6/left*.jpg", "opencv_chessboard_9x6"),
    "OpenCV right 13": ("opencv_stereo_chessboard_9x6/right*.jpg", "opencv_chessboard_9x6"),
    "ROS-I 10x10 circles": ("rosi_industrial_calibration_10x10/images/*.png", "rosi_10x10"),
    "camcalibAPI asymmetric": ("camcalibAPI_asymmetric_grid_circles/*.png", "circles_asymmetric_4x11"),
    "camcalibAPI symmetric": ("camcalibAPI_symmetric_grid_circles/*.png", "circles_symmetric_5x6"),
    "ROS-I ChArUco": ("rosi_industrial_calibration_charuco/images/*", "rosi_charuco"),
}


def bent_views(n_views: int, bow, rng) -> tuple[list, list, np.ndarray]:
    """Noise-free views of the bent board (every point inside the image), their poses
    (rvec, tvec rows) and the board's points (63, 3), mm."""
    import cv2

    from calib.intrinsics.model import board_extent, warped_points
    from calib.transforms import matrix_from_rvec

    g = np.stack(np.meshgrid(np.arange(9) - 4.0, np.arange(7) - 3.0), -1).reshape(-1, 2) * 30.0
    p = np.column_stack([g, np.zeros(len(g))])
    bent = warped_points(p, board_extent([p]), bow)
    K, dist = np.array(K_TRUE), np.array(DIST_TRUE)
    views, poses = [], []
    while len(views) < n_views:
        axis = rng.normal(size=3)
        axis[2] *= 0.3
        rvec = cv2.Rodrigues(matrix_from_rvec(np.radians(rng.uniform(15, 35)) * axis / np.linalg.norm(axis)))[0]
        t = np.array([rng.uniform(-100, 100), rng.uniform(-80, 80), rng.uniform(480, 620)])
        uv = cv2.projectPoints(bent, rvec, t, K, dist)[0].reshape(-1, 2)
        if uv.min() >= 0 and np.all(uv.max(axis=0) < SIZE):
            views.append(uv)
            poses.append(np.concatenate([rvec.ravel(), t]))
    return views, np.array(poses), p


def crlb(p, poses, bow, sigma_px) -> dict:
    """sqrt(diag(sigma^2 (J^T J)^-1)) at the truth of each of TERMS (the poses and the other
    intrinsics free)."""
    from calib.camera import Camera
    from calib.intrinsics.model import WARP_TERMS, ViewModel, board_extent, parameter_names, start_values
    from calib.intrinsics.solver import covariance_blocks, linearise

    camera = Camera.from_camera_matrix(np.array(K_TRUE), np.array(DIST_TRUE))
    names = parameter_names("opencv", None) + WARP_TERMS
    fixed = start_values("opencv", camera)
    models = [ViewModel("opencv", names, fixed, camera, p, np.zeros((len(p), 2)), board_extent([p])) for _ in poses]
    a = np.array([fixed[n] for n in names[:-2]] + list(bow))
    cov = covariance_blocks(linearise(models, a, poses)[1], names, sigma_px)[0].intrinsics
    return {n: float(np.sqrt(cov[names.index(n), names.index(n)])) for n in TERMS}


def _values(res) -> np.ndarray:
    return np.array([res.values.get(n, 0.0) for n in TERMS])


def render_row(n_views: int, bow, trials: int, sigma_px: float, rng) -> dict:
    """(a) and (b) at one number of views."""
    from calib import calibrate_intrinsics

    uvs, poses, p = bent_views(n_views, bow, rng)
    truth = np.array(list(bow) + [1100.0, 1090.0, 650.0, 470.0])
    exact = calibrate_intrinsics([(p, uv) for uv in uvs], image_size=SIZE, validation=False)
    err = np.abs(_values(exact) - truth)
    bound = crlb(p, poses, bow, sigma_px)
    est, flat, reported, dropped = [], [], [], 0
    for _ in range(trials):
        noisy = [(p, uv + rng.normal(0.0, sigma_px, uv.shape)) for uv in uvs]
        r = calibrate_intrinsics(noisy, image_size=SIZE, validation=False)
        est.append(_values(r))
        reported.append([r.sigma[n] for n in TERMS])
        dropped += len(r.rejected["points"]) + len(p) * len(r.rejected["views"])
        flat.append(_values(calibrate_intrinsics(noisy, image_size=SIZE, warp=False, validation=False)))
    est, flat, reported = np.array(est), np.array(flat), np.array(reported)
    b = np.array([bound[n] for n in TERMS])
    rmse = np.sqrt(np.mean((est - truth) ** 2, axis=0))
    flat_bias = (np.mean(flat, axis=0) - truth)[2:] / b[2:]
    return {"views": n_views, "points": n_views * len(p), "exact_warp_error_mm": float(err[:2].max()),
            "exact_relative_error": float((err[2:] / truth[2:]).max()), "crlb": bound,
            "rmse_over_crlb": dict(zip(TERMS, (rmse / b).tolist())),
            "sd_over_sigma": dict(zip(TERMS, (est.std(axis=0) / np.sqrt(np.mean(reported**2, axis=0))).tolist())),
            "false_rejections": dropped, "false_rejection_rate": dropped / (trials * n_views * len(p)),
            "flat_bias_over_crlb": dict(zip(TERMS[2:], flat_bias.tolist()))}


def real_rows(data: str) -> list:
    """(c): each real set flat and with the warp."""
    from calib import calibrate_intrinsics
    from calib.targets import load_mask
    from calib.targets.views import detect_all, views_from_detections

    masks = checkout_images()
    if masks is None:
        fail("--real needs the mask files of a calib checkout (tests/data/images)")
    rows = []
    for name, (pattern, mask_dir) in REAL_SETS.items():
        paths = sorted(glob.glob(f"{data}/{pattern}"))
        if not paths:
            continue
        mask = load_mask(str(masks / mask_dir / "mask.yaml"))
        views = views_from_detections(detect_all(paths, mask), mask)[0]
        flat = calibrate_intrinsics(views, warp=False, validation=False)
        bent = calibrate_intrinsics(views, warp=True, validation=False)
        w = bent.board_warp
        shift = {n: bent.values[n] - flat.values[n] for n in TERMS[2:]}
        rows.append({"set": name, "views": len(views), "rms_flat_px": flat.rms_px, "rms_warp_px": bent.rms_px,
                     "warp_mm": [w["x_mm"], w["y_mm"]], "warp_sigma_mm": [w["sigma_x_mm"], w["sigma_y_mm"]],
                     "rejected_points": [len(flat.rejected["points"]), len(bent.rejected["points"])],
                     "shift_px": shift, "shift_over_sigma": {n: shift[n] / flat.sigma[n] for n in shift},
                     "flat": {n: flat.values[n] for n in TERMS[2:]}, "warp": {n: bent.values[n] for n in TERMS[2:]}})
    return rows


def study(view_counts, bow, trials: int, sigma_px: float, seed: int, real: str | None) -> dict:
    rows = [render_row(n, bow, trials, sigma_px, np.random.default_rng(seed + n)) for n in view_counts]
    worst = max(v for r in rows for v in r["rmse_over_crlb"].values())
    ratios = [v for r in rows for v in r["sd_over_sigma"].values()]
    rate = max(r["false_rejection_rate"] for r in rows)
    goals = [{"goal": f"noise-free: warp within {EXACT_GOAL:g} mm, intrinsics within {EXACT_GOAL:g}",
              "met": all(r["exact_warp_error_mm"] <= EXACT_GOAL and r["exact_relative_error"] <= EXACT_GOAL
                         for r in rows), "value": None},
             {"goal": f"RMSE / CRLB at most {CRLB_GOAL:g}", "met": worst <= CRLB_GOAL, "value": worst},
             {"goal": f"sd / reported sigma within {SIGMA_RATIO_GOAL[0]:g}-{SIGMA_RATIO_GOAL[1]:g}",
              "met": SIGMA_RATIO_GOAL[0] <= min(ratios) and max(ratios) <= SIGMA_RATIO_GOAL[1], "value": None},
             {"goal": f"false rejections at most {FALSE_REJECTION_GOAL:g} of the points", "met":
              rate <= FALSE_REJECTION_GOAL, "value": None}]
    return {"study": NAME, "bow_mm": list(bow), "sigma_px": sigma_px, "trials": trials, "seed": seed,
            "rows": rows, "real": real_rows(real) if real else [], "goals": goals}


def table(data: dict) -> str:
    lines = [f"renders: bow {data['bow_mm'][0]:g}, {data['bow_mm'][1]:g} mm; {data['trials']} trials at "
             f"{data['sigma_px']:g} px", f"{'views':>5} {'exact warp mm':>13} {'exact rel':>9}  "
             + " ".join(f"{n:>7}" for n in TERMS) + "  (RMSE/CRLB)  false rej"]
    for r in data["rows"]:
        lines.append(f"{r['views']:>5} {r['exact_warp_error_mm']:>13.1e} {r['exact_relative_error']:>9.1e}  "
                     + " ".join(f"{r['rmse_over_crlb'][n]:>7.3f}" for n in TERMS)
                     + f"  {'':>11}  {r['false_rejections']}/{r['points'] * data['trials']}")
        lines.append(f"{'':>30}" + " ".join(f"{r['sd_over_sigma'][n]:>7.3f}" for n in TERMS) + "  (sd/sigma)")
        lines.append(f"{'':>46}" + " ".join(f"{r['flat_bias_over_crlb'][n]:>7.2f}" for n in TERMS[2:])
                     + "  (flat fit's bias / CRLB)")
    if data["real"]:
        lines.append(f"{'real set':<24} {'views':>5} {'rms flat':>8} {'rms warp':>8} {'warp x mm':>15} "
                     f"{'warp y mm':>15}  shift fx, fy, cx, cy px (flat sigmas)")
        for r in data["real"]:
            (wx, wy), (sx, sy) = r["warp_mm"], r["warp_sigma_mm"]
            shift = ", ".join(f"{r['shift_px'][n]:+.2f} ({r['shift_over_sigma'][n]:+.1f})" for n in TERMS[2:])
            lines.append(f"{r['set']:<24} {r['views']:>5} {r['rms_flat_px']:>8.4f} {r['rms_warp_px']:>8.4f} "
                         f"{wx:>7.3f} ± {sx:.3f} {wy:>7.3f} ± {sy:.3f}  {shift}")
    return "\n".join(lines + goal_lines(data["goals"]))


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--views", type=int_list, default=[10, 20], metavar="K1,K2,...",
                    help="numbers of views (default 10,20)")
    sp.add_argument("--bow", type=float_list, default=list(BOW_MM), metavar="X,Y",
                    help="the bow warp_x,warp_y, mm (default 0.8,-0.3)")
    sp.add_argument("--trials", type=positive_int, default=200, metavar="N", help="noisy trials (default 200)")
    sp.add_argument("--sigma", type=float, default=0.3, metavar="PX", help="pixel noise (default 0.3)")
    sp.add_argument("--real", metavar="DATA", help="folder of the upstream real sets (part c)")
    add_seed(sp, "seed of the views and the noise (default 0)")
    add_json(sp)


def run(args) -> int:
    if len(args.bow) != 2:
        fail(f"--bow must be X,Y (two numbers, mm), got {args.bow}")
    if args.sigma <= 0:
        fail(f"--sigma must be > 0, got {args.sigma}")
    if min(args.views) < 3:
        fail(f"--views: at least 3 views, got {min(args.views)}")
    data = study(args.views, tuple(args.bow), args.trials, args.sigma, args.seed, args.real)
    print_table(table(data), args)
    emit_json(data, args.json)
    return 0
