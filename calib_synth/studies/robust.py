"""Gross outliers: calib --robust against cv2.solvePnPRansac.

Scenes of 100 points with 10-40% gross outliers: the time of calib robust (MSAC, refined, f
known) and of cv2.solvePnPRansac on the same points, their ratio, the inlier recall (true
inliers kept) and precision (kept points that are true inliers), and the pose error of both.

Each scene (calib_synth.scenes.make_scene: a box, f = 25 mm, 0.3 px noise) has a fraction of its
pixels moved by 20-80 px; calib's inlier threshold is derived from the data, solvePnPRansac's
is 2 px (confidence 0.999, at most 2000 iterations). The two are timed interleaved on each
scene, the best of --repeat runs each; "ratio" is the median over the scenes of calib's time
over solvePnPRansac's. Times are of one process on one machine, not asserted anywhere; the load
average before and after the run is printed with them. Goal (stated): at 10% outliers calib at
most 3 x solvePnPRansac with an inlier recall of at least 0.99 in every scene.
"""

from __future__ import annotations

import time

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    float_list,
    goal_lines,
    limited_threads,
    load_average,
    positive_int,
    table_stream,
)

NAME = "robust"
ROBUST_FRACTIONS = (0.1, 0.2, 0.3, 0.4)
N_POINTS = 100
#: The goal: at GOAL_FRACTION outliers, calib's time at most GOAL_RATIO x solvePnPRansac's with the
#: inlier recall at least GOAL_RECALL in every scene.
GOAL_FRACTION, GOAL_RATIO, GOAL_RECALL = 0.1, 3.0, 0.99


def add_parser(sub) -> None:
    rb = add_study(sub, NAME, __doc__)
    rb.add_argument("--trials", type=int, default=30, metavar="N", help="scenes per outlier fraction (default 30)")
    rb.add_argument("--fractions", type=float_list, default=list(ROBUST_FRACTIONS),
                    metavar="F1,F2,...", help="outlier fractions (default 0.1,0.2,0.3,0.4)")
    rb.add_argument("--repeat", type=positive_int, default=3, metavar="R",
                    help="timed runs of each solver per scene, the best kept (default 3)")
    rb.add_argument("--threads", type=positive_int, default=1, metavar="T",
                    help="OpenCV and BLAS threads (default 1)")
    add_seed(rb)
    add_json(rb)


def run(args) -> int:
    """Gross outliers: calib robust (MSAC + refined, f fixed) against cv2.solvePnPRansac."""
    with limited_threads(args.threads):
        return _run(args)


def _run(args) -> int:
    import cv2
    import numpy as np

    from calib import solve_extrinsics
    from calib.transforms import matrix_from_rvec, rotation_angle_deg
    from calib_synth.scenes import make_scene

    out = table_stream(args)
    load_before = load_average()
    rng = np.random.default_rng(args.seed)
    rows = []
    n = N_POINTS
    print(f"robust: {args.trials} scenes of {n} points (box, f = 25 mm, 0.3 px noise), a fraction replaced by "
          "gross outliers (20-80 px); calib's threshold derived from the data, solvePnPRansac's 2 px; f known; "
          f"best of {args.repeat} interleaved runs, {args.threads} thread(s)", file=out)
    print(f"{'outliers':>8s}  {'method':24s} {'rot med deg':>11s} {'rot max deg':>11s} {'pos med mm':>10s} "
          f"{'recall min':>10s} {'precision min':>13s} {'ms med':>7s} {'ratio':>6s}", file=out)
    for frac in args.fractions:
        res = {"calib robust refined": [], "cv2.solvePnPRansac": []}
        for _trial in range(args.trials):
            scene = make_scene(np.random.default_rng(rng.integers(1 << 31)), n_points=n, noise_px=0.3,
                               focal_mm=25.0)
            uv = scene.uv_px.copy()
            bad = rng.choice(n, int(round(frac * n)), replace=False)
            uv[bad] += rng.uniform(20, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
            truth = np.ones(n, bool)
            truth[bad] = False
            R_true, t_true = scene.world_from_camera[:3, :3], scene.world_from_camera[:3, 3]
            K = scene.camera.camera_matrix()
            times = {"calib robust refined": [], "cv2.solvePnPRansac": []}
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
                t1 = time.perf_counter()
                ok, rvec, tvec, inl = cv2.solvePnPRansac(scene.p_world, uv, K, None, reprojectionError=2.0,
                                                         confidence=0.999, iterationsCount=2000)
                t2 = time.perf_counter()
                times["calib robust refined"].append(t1 - t0)
                times["cv2.solvePnPRansac"].append(t2 - t1)
            mask = np.zeros(n, bool)
            if inl is not None:
                mask[inl.ravel()] = True
            if ok:
                R_cv = matrix_from_rvec(rvec).T  # world_from_camera
                pose_cv = (rotation_angle_deg(R_cv, R_true), float(np.linalg.norm(-R_cv @ tvec.ravel() - t_true)))
            else:
                pose_cv = (180.0, float("inf"))
            pose_calib = (rotation_angle_deg(r.world_from_camera[:3, :3], R_true),
                          float(np.linalg.norm(r.world_from_camera[:3, 3] - t_true)))
            for method, kept, pose in (("calib robust refined", r.inliers, pose_calib),
                                       ("cv2.solvePnPRansac", mask, pose_cv)):
                right = int(np.count_nonzero(kept & truth))
                res[method].append((*pose, float(np.mean(kept == truth)), right / truth.sum(),
                                    right / max(int(kept.sum()), 1), min(times[method])))
        t_cv = np.array([v[-1] for v in res["cv2.solvePnPRansac"]])
        for method, vals in res.items():
            v = np.array(vals)
            ratio = float(np.median(v[:, 5] / t_cv))
            row = {"outlier_fraction": frac, "method": method, "n_points": n,
                   "rot_err_deg_median": float(np.median(v[:, 0])), "rot_err_deg_max": float(v[:, 0].max()),
                   "pos_err_mm_median": float(np.median(v[:, 1])), "pos_err_mm_max": float(v[:, 1].max()),
                   "inlier_agreement": float(v[:, 2].mean()),
                   "recall_mean": float(v[:, 3].mean()), "recall_min": float(v[:, 3].min()),
                   "precision_mean": float(v[:, 4].mean()), "precision_min": float(v[:, 4].min()),
                   "ms_median": float(np.median(v[:, 5]) * 1000), "ratio_to_cv2_median": ratio}
            rows.append(row)
            print(f"{frac:8.2f}  {method:24s} {row['rot_err_deg_median']:11.4f} {row['rot_err_deg_max']:11.4f} "
                  f"{row['pos_err_mm_median']:10.3f} {row['recall_min']:10.3f} {row['precision_min']:13.3f} "
                  f"{row['ms_median']:7.2f} {ratio:6.2f}", file=out)
    load = {"before": load_before, "after": load_average()}
    print(f"load average (1 min) before / after: {_fmt_load(load['before'])} / {_fmt_load(load['after'])} "
          "(other processes on the machine disturb these times)", file=out)
    goals = robust_goals(rows)
    for line in goal_lines(goals, unit="x"):
        print(line, file=out)
    emit_json({"study": "robust", "trials": args.trials, "repeat": args.repeat, "threads": args.threads,
               "rows": rows, "load_average": load, "goals": goals}, args.json)
    return 0


def _fmt_load(value) -> str:
    return "unknown" if value is None else f"{value:.2f}"


def robust_goals(rows: list) -> list:
    """The study's goal (GOAL_FRACTION, GOAL_RATIO, GOAL_RECALL) from its rows: met when calib's
    median ratio to solvePnPRansac is at most GOAL_RATIO and its smallest recall at least
    GOAL_RECALL; not measured when GOAL_FRACTION was not run."""
    row = next((r for r in rows if r["method"] == "calib robust refined"
                and abs(r["outlier_fraction"] - GOAL_FRACTION) < 1e-9), None)
    text = (f"at {100 * GOAL_FRACTION:.0f}% outliers calib robust at most {GOAL_RATIO:g}x cv2.solvePnPRansac "
            f"with inlier recall >= {GOAL_RECALL:g}")
    if row is None:
        return [{"goal": text, "value": None, "met": None}]
    met = row["ratio_to_cv2_median"] <= GOAL_RATIO and row["recall_min"] >= GOAL_RECALL
    return [{"goal": text, "value": row["ratio_to_cv2_median"], "met": bool(met)}]
