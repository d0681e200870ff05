"""Camera rigs: calib rig against OpenCV's stereoCalibrate and calibrateMultiview, and against truth.

1. OpenCV's 13 stereo pairs (tests/data/images/opencv_chessboard_9x6, left*/right*): each camera's
   intrinsics from calib.calibrate_intrinsics, then held (stereoCalibrate CALIB_FIX_INTRINSIC) or
   estimated jointly (fx, fy, cx, cy, k1, k2, p1, p2: CALIB_USE_INTRINSIC_GUESS | CALIB_FIX_K3), on
   the same corners; the epipolar error as OpenCV's stereo sample computes it.
2. The renders (calib_synth.rig: stereo, and rig4, four cameras with partial overlap): noise-free
   recovery; RMSE / CRLB and Monte Carlo sigma / reported sigma of every camera's pose over noisy
   trials; calibrateMultiview on the same points of rig4 (both against the truth).
3. rig4 with the intrinsics free in both (fx, fy, cx, cy, k1, k2, p1, p2), from the same camera files:
   calib's joint fit against calibrateMultiview (which calibrates each camera alone on its own views,
   then holds those intrinsics while it fits the poses); RMSE against the truth of every camera pose
   and fx, fy, cx, cy, and both sums of squares.
4. Speed, as ratios measured in this run (median of interleaved rounds, one thread): calib.calibrate_rig
   (without the leave-one-out refits) over stereoCalibrate at the 13 pairs, and over
   calibrateMultiview at rig4's 4 cameras x 30 placements.
"""

from __future__ import annotations

import glob
import os
import time

import cv2
import numpy as np

from calib_synth.studies._common import (
    IMAGES_IN_CHECKOUT,
    MissingDataError,
    add_data,
    add_json,
    add_seed,
    data_folder,
    emit_json,
    fail,
    limited_threads,
    print_table,
    report_missing,
)

NAME = "rig"
PAIRS = "opencv_chessboard_9x6"
NEEDS = (f"OpenCV's 13 stereo pairs {PAIRS}/left*.jpg, right*.jpg with mask.yaml ({IMAGES_IN_CHECKOUT}/{PAIRS} "
         f"in a calib checkout; give their parent folder as --data DIR)")
TIGHT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-16)


def _pairs(folder):
    """OpenCV's pairs in ``folder``: each side's cameras (calib intrinsics) and views by placement key;
    MissingDataError when they are not there."""
    from calib import calibrate_intrinsics
    from calib.targets import detect_all, load_mask, views_from_detections

    if not (folder / "mask.yaml").is_file():
        raise MissingDataError(f"no mask.yaml in {folder}")
    mask = load_mask(folder / "mask.yaml")
    cameras, views = {}, {}
    for side in ("left", "right"):
        images = sorted(glob.glob(str(folder / f"{side}*.jpg")))
        if not images:
            raise MissingDataError(f"no {side}*.jpg photos in {folder}")
        found = views_from_detections(detect_all(images, mask), mask)[0]
        views[side] = {os.path.basename(v.name)[len(side):-4]: v for v in found}
        cameras[side] = calibrate_intrinsics(found).camera
    return cameras, views


def _stereo_calibrate(cameras, views, flags, criteria=TIGHT):
    keys = sorted(views["left"])
    obj = [views["left"][k].p_view_mm.astype(np.float32) for k in keys]
    uv = [[np.asarray(views[s][k].uv_px if hasattr(views[s][k], "uv_px") else views[s][k][1], np.float32)
           for k in keys] for s in cameras]
    K = [cameras[s].camera_matrix() for s in cameras]
    D = [np.array(cameras[s].dist_coeffs, float) for s in cameras]
    return cv2.stereoCalibrate(obj, uv[0], uv[1], K[0], D[0], K[1], D[1], (640, 480), flags=flags, criteria=criteria)


def opencv_equality(cameras, views) -> list:
    """One row per intrinsics choice: calib against stereoCalibrate on the pairs."""
    from calib.rig import calibrate_rig

    rows = []
    for label, estimate, flags in (("held", False, cv2.CALIB_FIX_INTRINSIC),
                                   ("estimated", True, cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3)):
        r = calibrate_rig(cameras, views, estimate_intrinsics=estimate, validation=not estimate)
        rms, K1, _, K2, _, R, T, E, F = _stereo_calibrate(cameras, views, flags)
        s = r.stereo()
        rows.append({"intrinsics": label, "calib_rms_px": r.rms_px, "opencv_rms_px": float(rms),
                     "R_max_abs_diff": float(np.abs(s["R"] - R).max()),
                     "T_rel_diff": float(np.linalg.norm(s["T"] - T.ravel()) / np.linalg.norm(T)),
                     "E_rel_diff": float(np.abs(s["E"] - E).max() / np.abs(E).max()),
                     "F_rel_diff": float(np.abs(s["F"] - F).max() / np.abs(F).max()),
                     "K_rel_diff": float(max(np.abs(r.opencv_camera(0)[0] - K1).max() / K1.max(),
                                             np.abs(r.opencv_camera(1)[0] - K2).max() / K2.max())),
                     "T_mm": s["T"].tolist(), "epipolar_error_px": s["epipolar_error_px"],
                     "rectified_dy_mean_px": s["rectified_error_px"]["mean_px"],
                     "validation_rms_px": (r.validation or {}).get("rms_px")})
    return rows


def opencv_sample(views) -> dict:
    """OpenCV's stereo sample (samples/cpp/stereo_calib.cpp) on the same corners: its start
    (initCameraMatrix2D), its flags (one focal length for both cameras, no tangential terms, the
    rational model with k3-k5 fixed) and its criteria; its rms and its average epipolar error."""
    from calib.rig.result import epipolar_error

    keys = sorted(views["left"])
    obj = [views["left"][k].p_view_mm.astype(np.float32) for k in keys]
    uv = [[views[s][k].uv_px.astype(np.float32) for k in keys] for s in ("left", "right")]
    K = [cv2.initCameraMatrix2D(obj, points, (640, 480), 0) for points in uv]
    flags = (cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_USE_INTRINSIC_GUESS
             | cv2.CALIB_SAME_FOCAL_LENGTH | cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_FIX_K3 | cv2.CALIB_FIX_K4
             | cv2.CALIB_FIX_K5)
    rms, K1, D1, K2, D2, _, T, _, F = cv2.stereoCalibrate(
        obj, uv[0], uv[1], K[0], np.zeros(8), K[1], np.zeros(8), (640, 480), flags=flags,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5))
    pairs = [(views["left"][k].uv_px, views["right"][k].uv_px) for k in keys]
    return {"rms_px": float(rms), "epipolar_error_px": epipolar_error(pairs, (K1, D1.ravel()), (K2, D2.ravel()), F),
            "T_mm": T.ravel().tolist()}


def _pose_vector(T: np.ndarray) -> np.ndarray:
    return np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])


def noise_free(presets) -> list:
    """Noise-free recovery of each preset, intrinsics held and estimated (from a start 1 % off)."""
    from calib.rig import calibrate_rig
    from calib_synth.rig import rig_preset, rig_views

    rows = []
    for name in presets:
        p = rig_preset(name)
        for estimate in (False, True):
            cams = {n: off_start(c, 0.01) for n, c in p.cameras.items()} if estimate else p.cameras
            r = calibrate_rig(cams, rig_views(p), estimate_intrinsics=estimate, validation=False)
            err = max(np.abs(r.camera_from_rig(c) - p.camera_from_rig[n]).max() for c, n in enumerate(p.cameras))
            k_err = max(np.abs(r.opencv_camera(c)[0] - p.cameras[n].camera_matrix()).max()
                        for c, n in enumerate(p.cameras))
            rows.append({"preset": name, "intrinsics": "estimated" if estimate else "held", "rms_px": r.rms_px,
                         "pose_max_abs_err": float(err), "K_max_abs_err_px": float(k_err)})
    return rows


def off_start(camera, scale):
    K = camera.camera_matrix() * [[1 + scale, 1, 1], [1, 1 - scale, 1], [1, 1, 1]]
    return camera.from_camera_matrix(K, np.array(camera.dist_coeffs) * (1 + scale))


def monte_carlo(name: str, trials: int, noise_px: float, seed: int, multiview: bool) -> dict:
    """RMSE / CRLB and MC sigma / reported sigma of every camera pose (rvec, tvec of camera_from_rig)."""
    from calib.rig import calibrate_rig
    from calib_synth.rig import rig_preset, rig_views

    p = rig_preset(name)
    names = list(p.cameras)
    truth = np.concatenate([_pose_vector(p.camera_from_rig[n]) for n in names[1:]])
    exact = calibrate_rig(p.cameras, rig_views(p), validation=False)
    P = len(truth)
    crlb = np.sqrt(np.diag(exact.covariance)[:P] / exact.sigma_px**2) * noise_px
    rng = np.random.default_rng(seed)
    est, rep, jk, cv_est = [], [], [], []
    for i in range(trials):
        views = rig_views(p, noise_px, rng)
        r = calibrate_rig(p.cameras, views, validation=i < max(trials // 5, 5))
        est.append(r.a[:P].copy())
        rep.append(np.sqrt(np.diag(r.covariance)[:P]))
        if r.validation is not None:
            jk.append((np.sqrt(np.diag(r.validation["covariance_jackknife"])[:P]), est[-1]))
        if multiview:
            cv_est.append(_multiview(p, views))
    est, rep = np.array(est), np.array(rep)
    rmse = np.sqrt(np.mean((est - truth) ** 2, axis=0))
    mc = np.std(est, axis=0, ddof=1)
    out = {"preset": name, "trials": trials, "noise_px": noise_px,
           "rmse_over_crlb": (rmse / crlb).tolist(), "mc_sigma_over_reported": (mc / rep.mean(axis=0)).tolist(),
           "jackknife_over_mc": (np.mean([s for s, _ in jk], axis=0) / mc).tolist() if jk else None}
    if multiview:
        cv_est = np.array(cv_est)
        out["multiview_rmse_over_crlb"] = (np.sqrt(np.mean((cv_est - truth) ** 2, axis=0)) / crlb).tolist()
        out["multiview_minus_calib_in_sigma_max"] = float(np.max(np.abs(cv_est - est) / rep))
    return out


def multiview_inputs(p, views):
    names = list(p.cameras)
    keys = sorted({k for n in names for k in views[n]})
    mask = np.array([[k in views[n] for k in keys] for n in names], np.uint8)
    empty = np.full((len(p.mask.points_mask()), 2), -1.0, np.float32)
    uv = [[np.asarray(views[n][k][1], np.float32) if k in views[n] else empty for k in keys] for n in names]
    obj = [(p.mask.points_mask() / 1000.0).astype(np.float32)] * len(keys)  # metres: OpenCV normalises by D²
    Ks = [p.cameras[n].camera_matrix() for n in names]
    Ds = [np.array(p.cameras[n].dist_coeffs, float).reshape(1, -1) for n in names]
    return obj, uv, [p.image_size] * len(names), mask, Ks, Ds


def _multiview(p, views, inputs=None) -> np.ndarray:
    """calibrateMultiview's camera poses (rvec, tvec mm of camera c ≥ 2 from camera 1), intrinsics held."""
    obj, uv, sizes, mask, Ks, Ds = inputs or multiview_inputs(p, views)
    n = len(Ks)
    _, _, _, Rs, Ts = cv2.calibrateMultiview(obj, uv, sizes, mask, np.zeros(n, np.uint8), [K.copy() for K in Ks],
                                             [D.copy() for D in Ds], None, None,
                                             np.full(n, cv2.CALIB_FIX_INTRINSIC, np.int32),
                                             cv2.CALIB_USE_INTRINSIC_GUESS)
    return np.concatenate([np.concatenate([np.asarray(Rs[c]).ravel(), 1000.0 * np.asarray(Ts[c]).ravel()])
                           for c in range(1, n)])


FREE_FLAGS = cv2.CALIB_FIX_K3  # fx, fy, cx, cy, k1, k2, p1, p2 free, as calib's estimate_intrinsics


def multiview_free(p, views):
    """calibrateMultiview with the intrinsics free: without CALIB_USE_INTRINSIC_GUESS it calibrates each
    camera alone (calibrateCamera on that camera's views, CALIB_FIX_K3, its own start; OpenCV 5.1 refuses
    a guess there), then holds those intrinsics in its joint fit of the poses. Returns each camera's
    (K, D) and camera_from_rig (4, 4) mm."""
    obj, uv, sizes, mask, Ks, Ds = multiview_inputs(p, views)
    n = len(Ks)
    _, Ks, Ds, Rs, Ts = cv2.calibrateMultiview(obj, uv, sizes, mask, np.zeros(n, np.uint8), Ks, Ds, None, None,
                                               np.full(n, FREE_FLAGS, np.int32), 0, TIGHT)
    poses = [np.eye(4)] + [np.vstack([np.hstack([cv2.Rodrigues(np.asarray(Rs[c]).ravel())[0],
                                                 1000.0 * np.asarray(Ts[c]).reshape(3, 1)]), [0, 0, 0, 1]])
                           for c in range(1, n)]
    return [(np.asarray(Ks[c], float), np.asarray(Ds[c], float).ravel()) for c in range(n)], poses


def multiview_guess_moves(p, views, start) -> float:
    """How far calibrateMultiview moves the intrinsics from a guess (CALIB_USE_INTRINSIC_GUESS in both
    its flags and the cameras' flags, CALIB_FIX_K3): the largest change of any K entry, px."""
    obj, uv, sizes, mask, _, _ = multiview_inputs(p, views)
    Ks = [c.camera_matrix() for c in start]
    Ds = [np.array(c.dist_coeffs, float).reshape(1, -1) for c in start]
    flags = np.full(len(Ks), FREE_FLAGS | cv2.CALIB_USE_INTRINSIC_GUESS, np.int32)
    out = cv2.calibrateMultiview(obj, uv, sizes, mask, np.zeros(len(Ks), np.uint8), [K.copy() for K in Ks],
                                 [D.copy() for D in Ds], None, None, flags, cv2.CALIB_USE_INTRINSIC_GUESS, TIGHT)[1]
    return float(max(np.abs(np.asarray(K) - K0).max() for K, K0 in zip(out, Ks)))


def sum_of_squares(cameras, poses, views) -> float:
    """The sum of squared pixel residuals (px²) of a rig's cameras ((K, D) each) and camera_from_rig
    poses, every placement's rig_from_board at its least-squares best for them (so at most the
    sum at the solver's own placements)."""
    from scipy.optimize import least_squares

    names = list(views)
    total = 0.0
    for key in sorted({k for n in names for k in views[n]}):
        seen = [(c, views[n][key]) for c, n in enumerate(names) if key in views[n]]
        c0, (p_board, uv0) = seen[0]
        _, r0, t0 = cv2.solvePnP(p_board, uv0, *cameras[c0])
        T0 = np.linalg.inv(poses[c0]) @ np.vstack([np.hstack([cv2.Rodrigues(r0)[0], t0]), [0, 0, 0, 1]])

        x = least_squares(_placement_residuals, np.concatenate([cv2.Rodrigues(T0[:3, :3])[0].ravel(), T0[:3, 3]]),
                          method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, args=(seen, cameras, poses)).x
        total += float(np.sum(_placement_residuals(x, seen, cameras, poses) ** 2))
    return total


def _placement_residuals(x, seen, cameras, poses):
    """Pixel residuals of one placement (rig_from_board as rvec, tvec mm) in every camera that sees it."""
    rig_from_board = np.vstack([np.hstack([cv2.Rodrigues(x[:3])[0], x[3:, None]]), [0, 0, 0, 1]])
    return np.concatenate([(cv2.projectPoints(p_board, *_pose_rt(poses[c] @ rig_from_board), *cameras[c])[0]
                            .reshape(-1, 2) - uv).ravel() for c, (p_board, uv) in seen])


def _pose_rt(T):
    return cv2.Rodrigues(T[:3, :3])[0], T[:3, 3].copy()


def intrinsics_free(trials: int, noise_px: float, seed: int) -> dict:
    """rig4 with the intrinsics free in both, from the same camera files (the truth 1 % off): calib's
    joint fit against calibrateMultiview (each camera's intrinsics from its own views, then held);
    RMSE against the truth of every camera pose and of fx, fy, cx, cy; both sums of squares."""
    from calib.rig import calibrate_rig
    from calib_synth.rig import rig_preset, rig_views

    p = rig_preset("rig4")
    names = list(p.cameras)
    start = {n: off_start(c, 0.01) for n, c in p.cameras.items()}
    truth_K = np.array([_kvec(p.cameras[n].camera_matrix()) for n in names])
    rng = np.random.default_rng(seed)
    err = {"calib": [], "opencv": []}  # per trial: (cameras, 6) rot deg, pos mm, fx, fy, cx, cy errors
    ss = {"calib": [], "opencv": []}
    for _ in range(trials):
        views = rig_views(p, noise_px, rng)
        r = calibrate_rig(start, views, estimate_intrinsics=True, validation=False)
        ours = ([r.opencv_camera(c) for c in range(len(names))], [r.camera_from_rig(c) for c in range(len(names))])
        for label, (cams, poses) in (("calib", ours), ("opencv", multiview_free(p, views))):
            ss[label].append(sum_of_squares(cams, poses, views))
            err[label].append([[_rotation_deg(T, p.camera_from_rig[n]),
                                float(np.linalg.norm(T[:3, 3] - p.camera_from_rig[n][:3, 3])),
                                *(_kvec(K) - truth_K[c])] for c, (n, (K, _), T) in enumerate(zip(names, cams, poses))])
    seen = {n: len(v) for n, v in rig_views(p).items()}
    rows = []
    for c, n in enumerate(names):
        row = {"camera": n, "placements": seen[n]}
        for label in err:
            e = np.array(err[label])[:, c]
            for j, key in enumerate(("rotation_deg", "position_mm", "fx_px", "fy_px", "cx_px", "cy_px")):
                row[f"{label}_{key}"] = float(np.sqrt(np.mean(e[:, j] ** 2)))
        rows.append(row)
    a, b = np.array(ss["calib"]), np.array(ss["opencv"])
    return {"preset": "rig4", "trials": trials, "noise_px": noise_px, "rows": rows,
            "opencv_guess_K_moved_px": multiview_guess_moves(p, views, [start[n] for n in names]),
            "calib_ss_mean_px2": float(a.mean()), "opencv_ss_mean_px2": float(b.mean()),
            "ss_calib_minus_opencv_max_px2": float((a - b).max()),
            "calib_at_or_below": int(np.sum(a <= b * (1 + 1e-9)))}


def _kvec(K):
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])


def _rotation_deg(A, B):
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(A[:3, :3] @ B[:3, :3].T)[0])))


def speed(cameras, views, repeat: int) -> list:
    """Median times (ms) of calib and OpenCV, interleaved, and their ratio."""
    from calib.rig import calibrate_rig
    from calib_synth.rig import rig_preset, rig_views

    p = rig_preset("rig4")
    v4 = rig_views(p, 0.3, np.random.default_rng(1))
    inputs = multiview_inputs(p, v4)
    default = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-6)  # stereoCalibrate's own
    cases = [("13 stereo pairs, intrinsics held", lambda: calibrate_rig(cameras, views, validation=False),
              "stereoCalibrate", lambda: _stereo_calibrate(cameras, views, cv2.CALIB_FIX_INTRINSIC, default)),
             ("4 cameras x 30 placements, intrinsics held", lambda: calibrate_rig(p.cameras, v4, validation=False),
              "calibrateMultiview", lambda: _multiview(p, v4, inputs))]
    rows = []
    for label, ours, peer_name, peer in cases:
        ours(), peer()  # warm
        t_ours, t_peer = [], []
        for _ in range(repeat):
            t = time.perf_counter()
            ours()
            t_ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            peer()
            t_peer.append(time.perf_counter() - t)
        a, b = float(np.median(t_ours)) * 1e3, float(np.median(t_peer)) * 1e3
        rows.append({"case": label, "peer": peer_name, "calib_ms": a, "peer_ms": b, "ratio": a / b})
    return rows


def tables(data: dict) -> str:
    """The study's tables, as Markdown."""
    out = ["OpenCV's 13 stereo pairs: calib rig against cv2.stereoCalibrate (same corners, criteria 1000 "
           "iterations / eps 1e-16)", "",
           "| intrinsics | calib rms px | OpenCV rms px | max abs dR | rel dT | rel dE | rel dF | rel dK | "
           "epipolar err px | rectified dy mean px | held-out px |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["opencv_pairs"]:
        held = "-" if r["validation_rms_px"] is None else f"{r['validation_rms_px']:.3f}"
        out.append(f"| {r['intrinsics']} | {r['calib_rms_px']:.9f} | {r['opencv_rms_px']:.9f} | "
                   f"{r['R_max_abs_diff']:.1e} | {r['T_rel_diff']:.1e} | {r['E_rel_diff']:.1e} | "
                   f"{r['F_rel_diff']:.1e} | {r['K_rel_diff']:.1e} | {r['epipolar_error_px']:.4f} | "
                   f"{r['rectified_dy_mean_px']:.4f} | {held} |")
    o = data["opencv_sample"]
    out += ["", f"OpenCV's stereo sample itself (its start, flags and criteria) on the same corners: rms "
            f"{o['rms_px']:.4f} px, average epipolar error {o['epipolar_error_px']:.4f} px"]
    out += ["", "Noise-free renders", "", "| preset | intrinsics | rms px | max abs error of camera_from_rig | "
            "max abs error of K px |", "|---|---|---|---|---|"]
    for r in data["noise_free"]:
        out.append(f"| {r['preset']} | {r['intrinsics']} | {r['rms_px']:.1e} | {r['pose_max_abs_err']:.1e} | "
                   f"{r['K_max_abs_err_px']:.1e} |")
    out += ["", "Monte Carlo (intrinsics held): the worst of every camera pose's 6 parameters", "",
            "| preset | trials | noise px | RMSE/CRLB max | MC sigma / reported min-max | jackknife / MC min-max | "
            "calibrateMultiview RMSE/CRLB max | calibrateMultiview - calib, max in sigma |",
            "|---|---|---|---|---|---|---|---|"]
    for r in data["monte_carlo"]:
        ratio, jk = r["mc_sigma_over_reported"], r["jackknife_over_mc"]
        mv = r.get("multiview_rmse_over_crlb")
        out.append(f"| {r['preset']} | {r['trials']} | {r['noise_px']} | {max(r['rmse_over_crlb']):.3f} | "
                   f"{min(ratio):.3f}-{max(ratio):.3f} | "
                   + (f"{min(jk):.2f}-{max(jk):.2f}" if jk else "-") + " | "
                   + (f"{max(mv):.3f} | {r['multiview_minus_calib_in_sigma_max']:.3f} |" if mv else "- | - |"))
    out += _free_table(data["intrinsics_free"])
    out += ["", "Speed (median of interleaved rounds, one thread)", "",
            "| case | calib ms | peer | peer ms | ratio |", "|---|---|---|---|---|"]
    for r in data["speed"]:
        out.append(f"| {r['case']} | {r['calib_ms']:.1f} | {r['peer']} | {r['peer_ms']:.1f} | {r['ratio']:.2f} |")
    return "\n".join(out)


def _free_table(d: dict) -> list:
    keys = ("rotation_deg", "position_mm", "fx_px", "fy_px", "cx_px", "cy_px")
    out = ["", f"{d['preset']}, intrinsics free in both ({d['trials']} trials, {d['noise_px']} px): RMSE against "
           "the truth, calib rig --estimate-intrinsics / calibrateMultiview", "",
           "| camera | placements seen | rotation deg | position mm | fx px | fy px | cx px | cy px |",
           "|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        out.append(f"| {r['camera']} | {r['placements']} | "
                   + " | ".join(f"{r['calib_' + k]:.3f} / {r['opencv_' + k]:.3f}" for k in keys) + " |")
    out += ["", f"Sum of squares px² (mean over trials): calib {d['calib_ss_mean_px2']:.2f}, calibrateMultiview "
            f"{d['opencv_ss_mean_px2']:.2f}; calib at or below in {d['calib_at_or_below']} of {d['trials']} "
            f"(largest calib - OpenCV {d['ss_calib_minus_opencv_max_px2']:.3f}); calibrateMultiview with "
            f"CALIB_USE_INTRINSIC_GUESS moves K from the start by {d['opencv_guess_K_moved_px']:.1e} px"]
    return out


def add_parser(sub) -> None:
    from calib_synth.studies._common import add_study

    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--trials", type=int, default=200, metavar="N", help="Monte Carlo trials per preset (default 200)")
    sp.add_argument("--noise-px", type=float, default=0.3, metavar="S", help="pixel noise of the trials (default 0.3)")
    sp.add_argument("--free-trials", type=int, default=40, metavar="N",
                    help="trials of rig4 with the intrinsics free (default 40)")
    sp.add_argument("--repeat", type=int, default=9, metavar="R", help="timed rounds (default 9)")
    add_seed(sp, "seed of the trials (default 0)")
    add_data(sp, f"{PAIRS}/ (OpenCV's stereo pairs)")
    add_json(sp, "the results")


def run(args) -> int:
    if args.trials < 5 or args.free_trials < 2 or args.repeat < 1 or not args.noise_px > 0:
        fail("--trials must be >= 5, --free-trials >= 2, --repeat >= 1 and --noise-px > 0")
    try:
        folder = data_folder(args.data) / PAIRS
        with limited_threads(1):
            cameras, views = _pairs(folder)
    except MissingDataError as exc:
        return report_missing(NAME, NEEDS, exc)
    with limited_threads(1):
        data = {"study": NAME, "opencv_version": cv2.__version__, "opencv_pairs": opencv_equality(cameras, views),
                "opencv_sample": opencv_sample(views),
                "noise_free": noise_free(("stereo", "rig4")),
                "monte_carlo": [monte_carlo("stereo", args.trials, args.noise_px, args.seed, False),
                                monte_carlo("rig4", args.trials, args.noise_px, args.seed + 1, True)],
                "intrinsics_free": intrinsics_free(args.free_trials, args.noise_px, args.seed + 2),
                "speed": speed(cameras, views, args.repeat)}
    print_table(tables(data), args)
    emit_json(data, args.json)
    return 0
