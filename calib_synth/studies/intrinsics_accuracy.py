"""Accuracy and uncertainty of many-view intrinsics calibration, on synthetic views.

For each model (opencv: fx, fy, cx, cy, k1, k2, p1, p2; tsai: f, S_x, C_x, C_y, kappa1, S_x
only with the non-coplanar target), target (planar: 9 x 7 points at 40 mm pitch; non-coplanar:
that grid on z = 0, 40, 80 mm) and number of views (--views, default 3, 10, 40), random tilted
poses (15-40 deg about an in-plane axis, any spin, 450-650 mm away, every point inside the
1280 x 960 image) are drawn, and the known points projected with the known camera.

(a) Noise-free: calib.intrinsics.calibrate_intrinsics on the exact pixels; the largest
relative error of the intrinsics, |estimate - truth| / |truth| (goal: every one within 1e-9).

(b) --trials copies with Gaussian pixel noise (--sigma, default 0.3 px) of the same views: per
intrinsic, the RMSE over the trials over the Cramer-Rao bound at the truth,
sqrt(diag((J^T J)^-1)) sigma with J the Jacobian of all the projections with respect to the intrinsics and
every pose (the projection Jacobians of calib.intrinsics.projection: OpenCV's
cv2.projectPoints, calib.extrinsics.ProjectionModel for tsai), goal at most 1.10; and the
observed standard deviation of the estimates over the solver's model sigma, sigma^2 (J^T J)^-1
of independent pixel errors (covariance="iid"; the RMS over the trials of sqrt(diag(cov))),
goal 0.8-1.25. (The default sigma is view-clustered, which these views of independent noise do
not need; intrinsics-sigma measures it; --covariance cr3 shows it here.) The same ratio for the
projection: the point at the views' median depth on the ray of the image centre and of the
corner where the predicted sigma is largest, held fixed in the views' frames (true poses),
reprojected through each trial's intrinsics and poses and averaged over the views; its observed
worst-direction sigma over the trials over the RMS of the reported
calib.intrinsics.projection_sigma_px.
"""

from __future__ import annotations

import datetime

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
    positive_int,
    print_table,
)

NAME = "intrinsics-accuracy"

IMAGE_SIZE = (1280, 960)
MODELS = ("opencv", "tsai")
TARGETS = ("planar", "non-coplanar")
VIEW_COUNTS = (3, 10, 40)
#: Noise-free goal: every intrinsic within this relative error.
EXACT_GOAL = 1e-9
#: RMSE over the bound: at most this.
CRLB_GOAL = 1.10
#: Observed sigma over predicted sigma: within these.
SIGMA_RATIO_GOAL = (0.8, 1.25)


def true_camera(model: str):
    """The known camera of a model (1280 x 960 px, 5 µm pixels, f 5.5 mm = 1100 px)."""
    from calib.camera import Camera

    if model == "opencv":
        K = np.array([[1100.0, 0.0, 650.0], [0.0, 1095.0, 470.0], [0.0, 0.0, 1.0]])
        return Camera.from_camera_matrix(K, [-0.12, 0.08, 4e-4, -3e-4, 0.0], pixel_size_mm=0.005)
    return Camera(ncx=1280, nfx=1280, sensor_dx_mm=0.005, sensor_dy_mm=0.005, cx=645.0, cy=478.0, sx=1.01,
                  focal_mm=5.5, kappa1=4e-3)


def estimated_names(model: str, target: str) -> tuple:
    if model == "opencv":
        return ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
    return ("f", "sx", "cx", "cy", "kappa1") if target == "non-coplanar" else ("f", "cx", "cy", "kappa1")


def target_points(target: str) -> np.ndarray:
    """The target's points in its own frame, (N, 3) mm, centred on the origin."""
    g = np.stack(np.meshgrid(np.arange(9) - 4.0, np.arange(7) - 3.0), -1).reshape(-1, 2) * 40.0
    levels = (0.0,) if target == "planar" else (0.0, 40.0, 80.0)
    return np.vstack([np.column_stack([g, np.full(len(g), z)]) for z in levels])


def draw_views(camera, p_view: np.ndarray, n_views: int, rng) -> list:
    """``n_views`` random tilted poses camera_from_view (4, 4) with every point in the image."""
    from calib.transforms import make_transform, matrix_from_rvec, rot_z

    w, h = IMAGE_SIZE
    poses = []
    while len(poses) < n_views:
        a = rng.uniform(0, 2 * np.pi)
        tilt = np.radians(rng.uniform(15, 40)) * np.array([np.cos(a), np.sin(a), 0.0])
        R = matrix_from_rvec(tilt) @ rot_z(rng.uniform(-np.pi, np.pi))
        z = rng.uniform(450, 650)
        t = np.array([rng.uniform(-0.25, 0.25) * z, rng.uniform(-0.2, 0.2) * z, z])
        T = make_transform(R, t)
        p_cam = p_view @ R.T + t
        if p_cam[:, 2].min() <= 50:
            continue
        uv = camera.project(p_cam)
        if uv.min() >= 2 and uv[:, 0].max() <= w - 3 and uv[:, 1].max() <= h - 3:
            poses.append(T)
    return poses


def crlb(camera, model, names, p_view, poses, sigma_px) -> tuple[np.ndarray, np.ndarray]:
    """(the bound on each intrinsic's σ at the truth, the full covariance σ² (JᵀJ)⁻¹)."""
    from calib.intrinsics.projection import project_with_jacobian

    ni, k = len(names), len(poses)
    rows = []
    for j, T in enumerate(poses):
        _, d_intr, d_pose = project_with_jacobian(camera, model, names, T, p_view)
        J = np.zeros((2 * len(p_view), ni + 6 * k))
        J[:, :ni] = d_intr.reshape(-1, ni)
        J[:, ni + 6 * j:ni + 6 * j + 6] = d_pose.reshape(-1, 6)
        rows.append(J)
    J = np.vstack(rows)
    cov = sigma_px**2 * np.linalg.inv(J.T @ J)
    return np.sqrt(np.diag(cov)[:ni]), cov


def probe_points(camera, model, names, cov, poses) -> dict:
    """The image centre and the corner of largest predicted σ at the views' median depth."""
    from calib.intrinsics.projection import projection_sigma_px

    w, h = IMAGE_SIZE
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
    depth = float(np.median([T[2, 3] for T in poses]))
    s = projection_sigma_px(camera, model, names, cov, poses, corners, depth)
    return {"centre": np.array([(w - 1) / 2, (h - 1) / 2]), "corner": corners[int(np.argmax(s))], "depth_mm": depth}


def reprojected(camera, model, names, values, poses_true, poses_est, uv, depth):
    """The pixels ``uv`` (M, 2): unprojected at ``depth`` with the true camera, held fixed in the
    true views' frames, reprojected through the estimated camera and poses, averaged over views."""
    from calib.intrinsics.projection import camera_with
    from calib.transforms import apply_transform, invert_transform

    xy = camera.pixels_to_image_mm(uv) / camera.focal_mm
    p_cam = depth * np.column_stack([xy, np.ones(len(uv))])
    est = camera_with(camera, model, names, values)
    out = 0.0
    for T, E in zip(poses_true, poses_est):
        out = out + est.project(apply_transform(E @ invert_transform(T), p_cam))
    return out / len(poses_true)


def worst_sigma(e: np.ndarray) -> float:
    """sqrt of the largest eigenvalue of the covariance (about the mean) of ``e`` (n, 2)."""
    d = e - e.mean(axis=0)
    return float(np.sqrt(np.linalg.eigvalsh(d.T @ d / max(len(d) - 1, 1))[-1]))


def run_case(model: str, target: str, n_views: int, trials: int, sigma_px: float, rng, covariance: str = "iid") -> dict:
    from calib.intrinsics.projection import intrinsic_values, projection_sigma_px
    from calib.intrinsics.solver import calibrate_intrinsics

    camera, names = true_camera(model), estimated_names(model, target)
    p_view = target_points(target)
    poses = draw_views(camera, p_view, n_views, rng)
    exact = [camera.project(p_view @ T[:3, :3].T + T[:3, 3]) for T in poses]
    truth = intrinsic_values(camera, model, names)
    res = calibrate_intrinsics([(p_view, uv) for uv in exact], camera, model=model, estimate=names,
                               image_size=IMAGE_SIZE, warp=False, covariance="iid", validation=False)
    est0 = np.array([res.values[n] for n in names])
    rel = np.abs(est0 - truth) / np.abs(truth)
    bound, cov_true = crlb(camera, model, names, p_view, poses, sigma_px)
    probes = probe_points(camera, model, names, cov_true, poses)
    pts = np.array([probes["centre"], probes["corner"]])
    estimates, reported, proj_err, proj_pred, failures = [], [], [], [], 0
    for _ in range(trials):
        noisy = [(p_view, uv + rng.normal(0.0, sigma_px, uv.shape)) for uv in exact]
        try:
            r = calibrate_intrinsics(noisy, camera, model=model, estimate=names, image_size=IMAGE_SIZE, warp=False,
                                     covariance=covariance, validation=False)
        except Exception:  # noqa: BLE001 - a failed trial is counted, not fatal
            failures += 1
            continue
        if len(r.views) != n_views:
            failures += 1
            continue
        est = np.array([r.values[n] for n in names])
        estimates.append(est)
        reported.append([r.sigma[n] for n in names])
        proj_err.append(reprojected(camera, model, names, est, poses, r.camera_from_view, pts, probes["depth_mm"])
                        - pts)
        proj_pred.append(projection_sigma_px(r.camera, model, names, r.covariance, r.camera_from_view, pts,
                                             probes["depth_mm"]))
    estimates, reported = np.array(estimates), np.array(reported)
    proj_err, proj_pred = np.array(proj_err), np.array(proj_pred)
    rmse = np.sqrt(np.mean((estimates - truth) ** 2, axis=0))
    observed = estimates.std(axis=0, ddof=1)
    predicted = np.sqrt(np.mean(reported**2, axis=0))
    params = {n: {"truth": float(truth[i]), "noise_free_relative_error": float(rel[i]), "crlb": float(bound[i]),
                  "rmse": float(rmse[i]), "rmse_over_crlb": float(rmse[i] / bound[i]),
                  "observed_sigma": float(observed[i]), "predicted_sigma": float(predicted[i]),
                  "observed_over_predicted": float(observed[i] / predicted[i])} for i, n in enumerate(names)}
    projection = {}
    for j, where in enumerate(("centre", "corner")):
        obs = worst_sigma(proj_err[:, j])
        pred = float(np.sqrt(np.mean(proj_pred[:, j] ** 2)))
        projection[where] = {"uv_px": pts[j].tolist(), "observed_sigma_px": obs, "predicted_sigma_px": pred,
                             "observed_over_predicted": obs / pred}
    return {"model": model, "target": target, "views": n_views, "names": list(names), "trials": len(estimates),
            "failed_trials": failures, "depth_mm": probes["depth_mm"],
            "noise_free_max_relative_error": float(rel.max()), "parameters": params, "projection": projection}


def intrinsics_accuracy(trials: int = 200, sigma_px: float = 0.3, views=VIEW_COUNTS, models=MODELS,
                        targets=TARGETS, seed: int = 0, covariance: str = "iid") -> dict:
    """Run every case (module docstring); returns the JSON document."""
    rng = np.random.default_rng(seed)
    with limited_threads(1):
        cases = [run_case(m, t, k, trials, sigma_px, rng, covariance) for m in models for t in targets for k in views]
    ratios = [p["rmse_over_crlb"] for c in cases for p in c["parameters"].values()]
    sig = [p["observed_over_predicted"] for c in cases for p in c["parameters"].values()]
    sig += [p["observed_over_predicted"] for c in cases for p in c["projection"].values()]
    exact = max(c["noise_free_max_relative_error"] for c in cases)
    lo, hi = SIGMA_RATIO_GOAL
    goals = [
        {"goal": f"noise-free: every intrinsic within {EXACT_GOAL:g} relative", "met": exact <= EXACT_GOAL,
         "value": None, "worst": exact},
        {"goal": f"RMSE / CRLB <= {CRLB_GOAL:.2f} for every intrinsic", "met": max(ratios) <= CRLB_GOAL,
         "value": max(ratios)},
        {"goal": f"observed / predicted sigma within {lo}-{hi} (intrinsics and projection)",
         "met": lo <= min(sig) and max(sig) <= hi, "value": None, "range": [min(sig), max(sig)]},
    ]
    return {"study": NAME, "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "load_average": load_average(), "trials": trials, "sigma_px": sigma_px, "seed": seed,
            "covariance": covariance, "image_size": list(IMAGE_SIZE), "cases": cases, "goals": goals}


def table(data: dict) -> str:
    lines = [f"intrinsics-accuracy: {data['trials']} trials, pixel noise {data['sigma_px']} px, seed {data['seed']}, "
             f"sigma {data['covariance']}, load average {data['load_average']}",
             "case                          param    noise-free   RMSE/CRLB   obs/pred sigma"]
    for c in data["cases"]:
        head = f"{c['model']:6s} {c['target']:12s} {c['views']:2d} views"
        if c["failed_trials"]:
            head += f" ({c['failed_trials']} failed)"
        for k, (n, p) in enumerate(c["parameters"].items()):
            lines.append(f"{head if k == 0 else '':29s} {n:7s}  {p['noise_free_relative_error']:10.1e}   "
                         f"{p['rmse_over_crlb']:9.3f}   {p['observed_over_predicted']:8.3f}")
        for where, p in c["projection"].items():
            lines.append(f"{'':29s} {'q ' + where:7s}  {'':10s}   {'':9s}   {p['observed_over_predicted']:8.3f}"
                         f"   (predicted {p['predicted_sigma_px']:.3f} px at {c['depth_mm']:.0f} mm)")
    g = data["goals"]
    lines += goal_lines(g[1:2])
    lines.append(f"goal: {g[0]['goal']}: {'met' if g[0]['met'] else 'NOT met'} (worst {g[0]['worst']:.1e})")
    lines.append(f"goal: {g[2]['goal']}: {'met' if g[2]['met'] else 'NOT met'} "
                 f"({g[2]['range'][0]:.3f}-{g[2]['range'][1]:.3f})")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--trials", type=positive_int, default=200, metavar="N", help="noisy trials per case (default 200)")
    p.add_argument("--sigma", type=float, default=0.3, metavar="PX", help="pixel noise sigma, px (default 0.3)")
    p.add_argument("--views", type=int_list, default=list(VIEW_COUNTS), metavar="K1,K2,...",
                   help="numbers of views (default 3,10,40)")
    p.add_argument("--covariance", choices=("iid", "cr2", "cr3", "vc"), default="iid",
                   help="the predicted sigma: iid (default), the model sigma the bound is; or a view-clustered one")
    add_seed(p)
    add_json(p)


def run(args) -> int:
    if not args.sigma > 0:
        fail(f"--sigma must be a number > 0, got {args.sigma}")
    data = intrinsics_accuracy(trials=args.trials, sigma_px=args.sigma, views=args.views, seed=args.seed,
                               covariance=args.covariance)
    print_table(table(data), args)
    emit_json(data, args.json)
    return 0
