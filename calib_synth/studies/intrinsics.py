"""Solve time of many-view intrinsics calibration: calib against cv2.calibrateCamera.

calib.calibrate_intrinsics (model opencv: fx, fy, cx, cy, k1, k2, p1, p2 free; Zhang's start,
then Levenberg-Marquardt with the Schur complement) and cv2.calibrateCamera (flags
CALIB_FIX_K3: the same terms; its default termination, 30 iterations or a step below
DBL_EPSILON) on the same points: K views (--views, default 20, 50, 100) of a 9 x 6 chessboard
(54 points, 30 mm pitch) at random tilts (15-35 deg) about 550 mm from a 1280 x 960 camera
(fx 1100, fy 1090 px, k1 -0.12, k2 0.08, p1 4e-4, p2 -3e-4), Gaussian pixel noise (--noise-px,
default 0.3), rounded to float32 (calibrateCamera's own input type). Every call starts from
nothing (calib from a nominal camera matrix with f 1000 px; OpenCV from its own
initialisation). The --repeat rounds interleave the two methods (the order alternates); a time
is the median over the rounds (time.perf_counter, one call per sample). Reports ms per
calibration, the ratio calib / calibrateCamera, the largest difference of the intrinsics
between the two in units of calib's standard deviation of each, their rms, and each method's
log-log growth exponent from the fewest to the most views (1: linear in the views). Goal
(stated): at 20 views calib at most 1.5 x calibrateCamera. The load average is recorded: other
processes on the machine disturb the numbers. --threads limits OpenCV and the BLAS libraries
(default 1). Nothing asserts a speed: the numbers depend on the machine.
"""

from __future__ import annotations

import math
import time

import numpy as np

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    goal_lines,
    int_list,
    limited_threads,
    load_average,
    print_table,
)

NAME = "intrinsics"

VIEW_COUNTS = (20, 50, 100)
IMAGE_SIZE = (1280, 960)
K_TRUE = ((1100.0, 0.0, 650.0), (0.0, 1090.0, 470.0), (0.0, 0.0, 1.0))
DIST_TRUE = (-0.12, 0.08, 4e-4, -3e-4, 0.0)
NOISE_PX = 0.3
#: calib at 20 views over calibrateCamera: at most this.
GOAL_RATIO = 1.5
GOAL_VIEWS = 20
TERMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def make_views(n_views: int, noise_px: float, rng) -> list:
    """(p_view (54, 3) mm, uv_px (54, 2)) pairs with every point inside the image."""
    import cv2

    from calib.transforms import matrix_from_rvec

    g = np.stack(np.meshgrid(np.arange(9) - 4.0, np.arange(6) - 2.5), -1).reshape(-1, 2) * 30.0
    p = np.column_stack([g, np.zeros(len(g))])
    K, dist = np.array(K_TRUE), np.array(DIST_TRUE)
    views = []
    while len(views) < n_views:
        axis = rng.normal(size=3)
        axis[2] *= 0.3
        R = matrix_from_rvec(np.radians(rng.uniform(15, 35)) * axis / np.linalg.norm(axis))
        t = np.array([rng.uniform(-100, 100), rng.uniform(-80, 80), rng.uniform(480, 620)])
        uv = cv2.projectPoints(p, cv2.Rodrigues(R)[0], t, K, dist)[0].reshape(-1, 2)
        if uv.min() < 0 or np.any(uv.max(axis=0) >= IMAGE_SIZE):
            continue
        # float32, the numbers calibrateCamera works on (it converts its input): both see the same
        views.append((p.astype(np.float32).astype(float), (uv + rng.normal(0, noise_px, uv.shape)).astype(np.float32)
                      .astype(float)))
    return views


def _calib(views):
    from calib import calibrate_intrinsics
    from calib.camera import Camera

    start = Camera.from_camera_matrix(np.array([[1000.0, 0, 640], [0, 1000.0, 480], [0, 0, 1]]))
    res = calibrate_intrinsics(views, start, image_size=IMAGE_SIZE, validation=False)  # as calibrateCamera: no check
    return np.array([res.values[n] for n in TERMS]), res.rms_px, np.array([res.sigma[n] for n in TERMS])


def _opencv(views):
    import cv2

    rms, K, dist, _, _ = cv2.calibrateCamera([v[0].astype(np.float32) for v in views],
                                             [v[1].astype(np.float32) for v in views], IMAGE_SIZE, None, None,
                                             flags=cv2.CALIB_FIX_K3)
    d = dist.ravel()
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], d[0], d[1], d[2], d[3]]), float(rms), None


METHODS = {"calib": _calib, "calibrateCamera": _opencv}


def intrinsics_speed(view_counts, repeat: int, noise_px: float, seed: int, threads) -> dict:
    rows = []
    with limited_threads(threads):
        for n in view_counts:
            views = make_views(n, noise_px, np.random.default_rng(seed + n))
            times = {m: [] for m in METHODS}
            out = {}
            for r in range(repeat + 1):  # round 0 warms up and is not counted
                order = list(METHODS) if r % 2 == 0 else list(METHODS)[::-1]
                for m in order:
                    t = time.perf_counter()
                    out[m] = METHODS[m](views)
                    if r:
                        times[m].append(time.perf_counter() - t)
            med = {m: float(np.median(v)) * 1e3 for m, v in times.items()}
            (a, rms_a, sigma), (b, rms_b, _) = out["calib"], out["calibrateCamera"]
            rows.append({"views": n, "points": 54 * n, "ms": med, "ratio": med["calib"] / med["calibrateCamera"],
                         "max_difference_sigma": float(np.max(np.abs(a - b) / sigma)),
                         "rms_px": {"calib": rms_a, "calibrateCamera": rms_b}, "load_average": load_average()})
    growth = {}
    if len(rows) > 1:
        lo, hi = rows[0], rows[-1]
        for m in METHODS:
            growth[m] = math.log(hi["ms"][m] / lo["ms"][m]) / math.log(hi["views"] / lo["views"])
    at_goal = next((r for r in rows if r["views"] == GOAL_VIEWS), None)
    goals = [{"goal": f"{GOAL_VIEWS} views: calib at most {GOAL_RATIO:g} x calibrateCamera",
              "met": None if at_goal is None else at_goal["ratio"] <= GOAL_RATIO,
              "value": None if at_goal is None else at_goal["ratio"]}]
    return {"study": NAME, "noise_px": noise_px, "repeat": repeat, "seed": seed, "threads": threads,
            "image_size": list(IMAGE_SIZE), "rows": rows, "growth_exponent": growth, "goals": goals,
            "load_average": load_average()}


def intrinsics_speed_table(data: dict) -> str:
    lines = [f"{'views':>6} {'points':>7} {'calib ms':>9} {'cv2 ms':>9} {'ratio':>6} {'max diff/sd':>12} "
             f"{'rms calib':>10} {'rms cv2':>9} {'load':>5}"]
    for r in data["rows"]:
        load = "" if r["load_average"] is None else f"{r['load_average']:.2f}"
        lines.append(f"{r['views']:>6} {r['points']:>7} {r['ms']['calib']:>9.2f} {r['ms']['calibrateCamera']:>9.2f} "
                     f"{r['ratio']:>6.2f} {r['max_difference_sigma']:>12.2e} {r['rms_px']['calib']:>10.5f} "
                     f"{r['rms_px']['calibrateCamera']:>9.5f} {load:>5}")
    for m, e in data["growth_exponent"].items():
        lines.append(f"growth exponent {m}: {e:.2f}")
    return "\n".join(lines + goal_lines(data["goals"], " x"))


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--views", type=int_list, default=list(VIEW_COUNTS), metavar="K1,K2,...",
                    help=f"numbers of views (default {','.join(map(str, VIEW_COUNTS))})")
    sp.add_argument("--repeat", type=int, default=7, metavar="R", help="timed rounds per number of views (default 7)")
    sp.add_argument("--noise-px", type=float, default=NOISE_PX, metavar="S", help=f"pixel noise (default {NOISE_PX})")
    add_seed(sp, "seed of the views (default 0)")
    sp.add_argument("--threads", type=int, default=1, metavar="T",
                    help="threads of OpenCV and of numpy's and scipy's OpenBLAS (default 1; 0: leave them)")
    add_json(sp)


def run(args) -> int:
    if args.repeat < 1:
        fail(f"--repeat must be at least 1, got {args.repeat}")
    if args.threads < 0:
        fail(f"--threads must be >= 0, got {args.threads}")
    if min(args.views) < 3:
        fail(f"--views: at least 3 views, got {min(args.views)}")
    if args.noise_px < 0:
        fail(f"--noise-px must be >= 0, got {args.noise_px}")
    data = intrinsics_speed(args.views, args.repeat, args.noise_px, args.seed,
                            None if args.threads == 0 else args.threads)
    print_table(intrinsics_speed_table(data), args)
    emit_json(data, args.json)
    return 0
