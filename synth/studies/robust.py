"""Gross outliers: calib --robust against cv2.solvePnPRansac.

Scenes of 100 points with 10-40% gross outliers: rotation error, inlier agreement with the
truth and time of calib robust (MSAC, refined, f known) and cv2.solvePnPRansac on the same
points.

Each scene (synth.scenes.make_scene: a box, f = 25 mm, 0.3 px noise) has a fraction of its
pixels moved by 20-80 px; calib's inlier threshold is derived from the data, solvePnPRansac's
is 2 px. The times are those of one process on one machine, not asserted anywhere.
"""

from __future__ import annotations

import time

from synth.studies._common import add_json, add_seed, add_study, emit_json, float_list, table_stream

NAME = "robust"
ROBUST_FRACTIONS = (0.1, 0.2, 0.3, 0.4)


def add_parser(sub) -> None:
    rb = add_study(sub, NAME, __doc__)
    rb.add_argument("--trials", type=int, default=30, metavar="N", help="scenes per outlier fraction (default 30)")
    rb.add_argument("--fractions", type=float_list, default=list(ROBUST_FRACTIONS),
                    metavar="F1,F2,...", help="outlier fractions (default 0.1,0.2,0.3,0.4)")
    add_seed(rb)
    add_json(rb)


def run(args) -> int:
    """Gross outliers: calib robust (MSAC + refined, f fixed) against cv2.solvePnPRansac."""
    import cv2
    import numpy as np

    from calib import solve_extrinsics
    from calib.transforms import matrix_from_rvec, rotation_angle_deg
    from synth.scenes import make_scene

    out = table_stream(args)
    rng = np.random.default_rng(args.seed)
    rows = []
    print(f"robust: {args.trials} scenes of 100 points (box, f = 25 mm, 0.3 px noise), a fraction replaced by "
          "gross outliers (20-80 px); calib's threshold derived from the data, solvePnPRansac's 2 px; f known",
          file=out)
    print(f"{'outliers':>8s}  {'method':24s} {'rot med deg':>11s} {'rot max deg':>11s} {'inliers right':>13s} "
          f"{'ms med':>7s}", file=out)
    for frac in args.fractions:
        res = {"calib robust refined": [], "cv2.solvePnPRansac": []}
        for _trial in range(args.trials):
            scene = make_scene(np.random.default_rng(rng.integers(1 << 31)), n_points=100, noise_px=0.3,
                               focal_mm=25.0)
            uv = scene.uv_px.copy()
            bad = rng.choice(100, int(round(frac * 100)), replace=False)
            uv[bad] += rng.uniform(20, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
            truth = np.ones(100, bool)
            truth[bad] = False
            R_true = scene.world_from_camera[:3, :3]
            t0 = time.perf_counter()
            r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
            t1 = time.perf_counter()
            res["calib robust refined"].append((rotation_angle_deg(r.world_from_camera[:3, :3], R_true),
                                                float(np.mean(r.inliers == truth)), t1 - t0))
            t0 = time.perf_counter()
            ok, rvec, tvec, inl = cv2.solvePnPRansac(scene.p_world, uv, scene.camera.camera_matrix(), None,
                                                     reprojectionError=2.0, confidence=0.999, iterationsCount=2000)
            t1 = time.perf_counter()
            mask = np.zeros(100, bool)
            if inl is not None:
                mask[inl.ravel()] = True
            res["cv2.solvePnPRansac"].append((rotation_angle_deg(matrix_from_rvec(rvec).T, R_true) if ok else 180.0,
                                              float(np.mean(mask == truth)), t1 - t0))
        for method, vals in res.items():
            v = np.array(vals)
            row = {"outlier_fraction": frac, "method": method, "rot_err_deg_median": float(np.median(v[:, 0])),
                   "rot_err_deg_max": float(v[:, 0].max()), "inlier_agreement": float(v[:, 1].mean()),
                   "ms_median": float(np.median(v[:, 2]) * 1000)}
            rows.append(row)
            print(f"{frac:8.2f}  {method:24s} {row['rot_err_deg_median']:11.4f} {row['rot_err_deg_max']:11.4f} "
                  f"{row['inlier_agreement']:13.3f} {row['ms_median']:7.1f}", file=out)
    emit_json({"study": "robust", "trials": args.trials, "rows": rows}, args.json)
    return 0
