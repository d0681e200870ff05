"""RMSE of pose and f over the Cramer-Rao bound, calib and OpenCV.

The tsai-ncc camera and pose (kappa1 = 0) looking at an 8 x 7 x 3 target (168 points): per
pixel noise sigma, the RMSE over noisy trials of the rotation, camera centre and f of calib's
linear and refined methods, cv2.solvePnP and cv2.calibrateCamera, over the Cramer-Rao bound
at the truth (f-free or f-known).

The camera has f = 70 mm, kappa1 set to 0 so that every method sees the same model, about
2 m from a Tsai-like target: 8 x 7 dots at 20 mm pitch on z = 0, 20, 40 mm, centred where
the preset's 10 x 10 grid is. For each sigma, --trials noisy copies of the exact pixels are
solved by calib's linear method (all pairs, the paper's, and sparse pairs), calib refined
(f free, and f fixed at the truth), cv2.solvePnP ITERATIVE and SQPNP (true K) and
cv2.calibrateCamera on the one view (only f and the pose free; it needs an initial K, 1.1 x
the true f, and CALIB_USE_INTRINSIC_GUESS, which OpenCV requires for a non-planar rig).

The bound at the truth is sigma^2 (J^T J)^-1 with J the analytic Jacobian of the projections
(calib.extrinsics.ProjectionModel) with respect to (rvec, tvec, f) or (rvec, tvec); from it
the bounds on the RMSE of the rotation-vector error of camera_from_world (sqrt of the trace
of its block), of the camera centre c = -R^T t (propagated with its Jacobian) and of f. A
row divides the method's RMSEs over the trials by the f-free bound when it estimates f, by
the f-known bound when it is given f. Also reported: the largest pose difference between
refined f fixed and solvePnP ITERATIVE (the same maximum-likelihood problem), and between
refined f free and calibrateCamera. Goals (stated, not asserted): the refined methods within
1.10 x the bound; refined f fixed equal to solvePnP ITERATIVE.
"""

from __future__ import annotations

from calib.transforms import left_jacobian_so3
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, fail, fmt, positive_list, print_table

NAME = "crlb"

#: Pixel noise levels of the ``crlb`` study, px.
CRLB_SIGMAS = (0.1, 0.5, 1.0)
#: The ``crlb`` study's methods: (name, estimates f). f-free methods are compared with the
#: f-free bound, f-known ones (given the true f or K) with the f-known bound.
CRLB_METHODS = (("linear (paper, all pairs)", True), ("linear (sparse pairs)", True), ("refined f free", True),
                ("refined f fixed", False), ("solvePnP ITERATIVE", False), ("solvePnP SQPNP", False),
                ("calibrateCamera", True))
#: calibrateCamera's starting focal length, relative to the true one (it needs an initial K).
CALIBRATE_F0 = 1.1
#: Pose difference below which two methods count as giving the same minimum.
SAME_POSE_TOL = 1e-6
#: The refined methods' goal: RMSE within this factor of the bound.
CRLB_GOAL = 1.10


def crlb_target(name: str = "tsai-ncc"):
    """The ``crlb`` study's scene: (p_world (168, 3) mm, uv (168, 2) exact px, camera, camera_from_world).

    A Tsai-like 8 x 7 x 3 target: 8 x 7 dots at 20 mm pitch on the planes z = 0, 20, 40 mm,
    centred where the preset's 10 x 10 grid is (x, y = 10 ... 190 mm, centre (100, 100)): x =
    30 ... 170 mm, y = 40 ... 160 mm. The preset's camera (f = 70 mm) with kappa1 = 0 and its
    pose (about 2000 mm away).
    """
    import numpy as np

    from calib.transforms import apply_transform
    from calib_synth.presets import preset
    from calib_synth.scenes import tsai_target

    p = preset(name)
    camera = p.camera.replace(kappa1=0.0)
    grid = tsai_target(8, 7, 20.0, (0.0, 20.0, 40.0))
    big = tsai_target(10, 10, 20.0, (0.0,))
    centre = big[:, :2].mean(axis=0) - grid[:, :2].mean(axis=0)
    p_world = grid + np.array([centre[0], centre[1], 0.0])
    camera_from_world = p.camera_from_world.copy()
    return p_world, camera.project(apply_transform(camera_from_world, p_world)), camera, camera_from_world


def centre_jacobian(x6):
    """d c / d (rvec, t), shape (3, 6), of the camera centre c = −Rᵀ t of camera_from_world (rvec, t)."""
    import cv2
    import numpy as np

    rvec, t = np.asarray(x6[:3], float), np.asarray(x6[3:6], float)
    R, dR = cv2.Rodrigues(rvec)  # dR (3, 9): d vec(R) (row-major) / d rvec
    G = np.zeros((3, 6))
    for k, dRk in enumerate(dR.reshape(3, 3, 3)):
        G[:, k] = -dRk.T @ t
    G[:, 3:] = -R.T
    return G


def crlb_bounds(camera, camera_from_world, p_world, sigma: float) -> dict:
    """Cramér–Rao bounds at the truth for Gaussian pixel noise of ``sigma`` px per coordinate.

    ``cov = σ² (JᵀJ)⁻¹`` with J the Jacobian of the exact pixel projections (calib.extrinsics.refine's
    analytic one) with respect to (rvec, tvec, f) ("f_free") or (rvec, tvec) ("f_known");
    rvec, tvec are those of camera_from_world. The inverse is taken on the equilibrated
    matrix, as :func:`calib.extrinsics.refine` does.

    Returns
    -------
    dict
        Per key "f_free" and "f_known": ``names``, ``covariance`` (P, P), ``rot_rad`` =
        sqrt(trace) of the rotation block (the bound on the RMSE of |rvec − rvec_true|),
        ``rot_angle_rad`` (the same for the angle of R R_trueᵀ, through J_l), ``pos_mm`` =
        sqrt(trace) of the camera centre's covariance ``G cov G ᵀ`` (G from
        :func:`centre_jacobian`), ``position_sd_mm`` (its diagonal's square roots) and
        ``f_mm`` (None for "f_known").
    """
    import numpy as np

    from calib.camera.projection import ProjectionModel, parameter_names
    from calib.transforms import rvec_from_matrix

    p_world = np.asarray(p_world, float)
    x_true = np.concatenate([rvec_from_matrix(camera_from_world[:3, :3]), camera_from_world[:3, 3],
                             [camera.focal_mm]])
    uv = camera.project(p_world @ camera_from_world[:3, :3].T + camera_from_world[:3, 3])
    G = centre_jacobian(x_true[:6])
    Jl = left_jacobian_so3(x_true[:3])
    out = {}
    for key, fix in (("f_free", False), ("f_known", True)):
        names = parameter_names(fix, ())
        _, J = ProjectionModel(camera, names, p_world).residuals_and_jacobian(x_true[:len(names)], uv)
        JtJ = J.T @ J
        d = 1.0 / np.sqrt(np.diag(JtJ))
        cov = sigma**2 * (np.linalg.inv(JtJ * np.outer(d, d)) * np.outer(d, d))
        cov_c = G @ cov[:6, :6] @ G.T
        out[key] = {"names": list(names), "covariance": cov, "rot_rad": float(np.sqrt(np.trace(cov[:3, :3]))),
                    "rot_angle_rad": float(np.sqrt(np.trace(Jl @ cov[:3, :3] @ Jl.T))),
                    "pos_mm": float(np.sqrt(np.trace(cov_c))),
                    "position_sd_mm": np.sqrt(np.diag(cov_c)),
                    "f_mm": None if fix else float(np.sqrt(cov[6, 6]))}
    return out


def solver_context(camera, image_size) -> dict:
    """What the methods of ``crlb`` and ``speed`` are given: the camera with f unknown, with the
    true f, the true K, calibrateCamera's starting K and flags, the image size."""
    import cv2

    K = camera.camera_matrix()
    K0 = K.copy()
    K0[0, 0] *= CALIBRATE_F0
    K0[1, 1] *= CALIBRATE_F0
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
             | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3
             | cv2.CALIB_FIX_K4 | cv2.CALIB_FIX_K5 | cv2.CALIB_FIX_K6)
    return {"camera": camera, "free": camera.replace(focal_mm=None), "K": K, "K0": K0, "flags": flags,
            "image_size": tuple(int(v) for v in image_size)}


def solve_view(method: str, p_world, uv, ctx: dict):
    """One view by ``method``: (camera_from_world (4, 4), f mm or None), or None when it fails."""
    import cv2
    import numpy as np

    from calib import DegenerateConfigurationError, solve_extrinsics
    from calib.transforms import make_transform, matrix_from_rvec

    try:
        if method == "linear (paper, all pairs)":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="linear", pairs="all")
        elif method == "linear (sparse pairs)":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="linear", pairs="sparse")
        elif method == "refined f free":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="refined")
        elif method == "refined f fixed":
            r = solve_extrinsics(p_world, uv, ctx["camera"], method="refined", fix_focal=True)
            return r.camera_from_world, None
        else:
            r = None
    except DegenerateConfigurationError:
        return None
    if r is not None:
        return r.camera_from_world, float(r.focal_length)
    if method in ("solvePnP ITERATIVE", "solvePnP SQPNP"):
        flag = cv2.SOLVEPNP_ITERATIVE if method == "solvePnP ITERATIVE" else cv2.SOLVEPNP_SQPNP
        try:
            ok, rvec, tvec = cv2.solvePnP(p_world, uv, ctx["K"], None, flags=flag)
        except cv2.error:
            return None
        return (make_transform(matrix_from_rvec(rvec), tvec), None) if ok else None
    if method == "calibrateCamera":
        try:
            _, K, _, rvecs, tvecs = cv2.calibrateCamera([p_world], [uv], ctx["image_size"], ctx["K0"].copy(),
                                                        np.zeros(5), flags=ctx["flags"])
        except cv2.error:
            return None
        return make_transform(matrix_from_rvec(rvecs[0]), tvecs[0]), float(K[1, 1] * ctx["camera"].sensor_dy_mm)
    raise ValueError(f"unknown method {method!r}")


def pose_diff(cfw_a, cfw_b) -> tuple[float, float]:
    """(rotation angle of R_a R_bᵀ, rad; |t_a − t_b| / |t_b|) of two camera_from_world."""
    import numpy as np

    from calib.transforms import rotation_angle_deg

    return (float(np.radians(rotation_angle_deg(cfw_a[:3, :3], cfw_b[:3, :3]))),
            float(np.linalg.norm(cfw_a[:3, 3] - cfw_b[:3, 3]) / np.linalg.norm(cfw_b[:3, 3])))


def crlb(trials: int = 200, sigmas=CRLB_SIGMAS, seed: int = 0, preset_name: str = "tsai-ncc") -> dict:
    """RMSE of each method's pose and f over the Cramér–Rao bound, on the 8 x 7 x 3 target.

    For every sigma, ``trials`` copies of the exact pixels with Gaussian noise of sigma px
    (one seeded numpy Generator for the whole run; every method solves the same copies).
    Errors: the rotation-vector error of camera_from_world, rvec − rvec_true (rad; and the
    angle of R R_trueᵀ), the camera centre c − c_true (mm), f − f_true (mm). A row's RMSEs
    are over the trials the method solved; its ratios divide them by the f-free bound
    (methods that estimate f) or the f-known bound (methods given the true f or K).
    Also: the largest pose difference between "refined f fixed" and "solvePnP ITERATIVE"
    (both maximum likelihood with f known) and between "refined f free" and
    "calibrateCamera" (both with f free) over all trials.

    Returns
    -------
    dict
        ``{"study": "crlb", "preset", "n_points", "trials", "sigmas", "seed", "focal_true_mm",
        "distance_mm", "calibrate_f0", "bounds": [{"sigma", "f_free": {...}, "f_known": {...}}],
        "rows": [...], "agreement": [...], "goals": [...]}``. A row: ``sigma``, ``method``,
        ``estimates_f``, ``bound`` ("f free" or "f known"), ``trials``, ``failures``,
        ``rot_rmse_rad``, ``rot_angle_rmse_rad``, ``pos_rmse_mm``, ``f_rmse_mm`` (None when f is
        given), and ``rot_ratio``, ``rot_angle_ratio``, ``pos_ratio``, ``f_ratio`` (RMSE / bound).
        ``agreement``: per sigma and pair, ``max_rot_rad``, ``max_trans_rel``, ``max_pose_diff``
        (the larger of the two) and ``compared`` (trials both solved).
    """
    import numpy as np

    from calib.transforms import rotation_angle_deg, rvec_from_matrix
    from calib_synth.presets import preset

    sigmas = [float(s) for s in sigmas]
    p_world, uv_exact, camera, cfw_true = crlb_target(preset_name)
    ctx = solver_context(camera, preset(preset_name).image_size)
    rvec_true = rvec_from_matrix(cfw_true[:3, :3])
    c_true = -cfw_true[:3, :3].T @ cfw_true[:3, 3]
    f_true = camera.focal_mm
    rng = np.random.default_rng(seed)
    pairs = (("refined f fixed", "solvePnP ITERATIVE"), ("refined f free", "calibrateCamera"))
    bounds, rows, agreement = [], [], []
    for sigma in sigmas:
        b = crlb_bounds(camera, cfw_true, p_world, sigma)
        bounds.append({"sigma": sigma, **{k: {q: b[k][q] for q in ("rot_rad", "rot_angle_rad", "pos_mm", "f_mm")}
                                          for k in ("f_free", "f_known")}})
        errs = {m: [] for m, _ in CRLB_METHODS}
        diffs = {pair: [] for pair in pairs}
        for _ in range(trials):
            uv = uv_exact + rng.normal(0.0, sigma, uv_exact.shape)
            solved = {m: solve_view(m, p_world, uv, ctx) for m, _ in CRLB_METHODS}
            for m, _ in CRLB_METHODS:
                if solved[m] is None:
                    errs[m].append(None)
                    continue
                cfw, f = solved[m]
                R, t = cfw[:3, :3], cfw[:3, 3]
                drot = rvec_from_matrix(R) - rvec_true
                angle = np.radians(rotation_angle_deg(R, cfw_true[:3, :3]))
                errs[m].append((float(drot @ drot), angle**2, float(np.sum((-R.T @ t - c_true) ** 2)),
                                None if f is None else (f - f_true) ** 2))
            for a, c in pairs:
                if solved[a] is not None and solved[c] is not None:
                    diffs[a, c].append(pose_diff(solved[a][0], solved[c][0]))
        for m, estimates_f in CRLB_METHODS:
            bound = b["f_free" if estimates_f else "f_known"]
            ok = [e for e in errs[m] if e is not None]
            row = {"sigma": sigma, "method": m, "estimates_f": estimates_f,
                   "bound": "f free" if estimates_f else "f known", "trials": trials,
                   "failures": trials - len(ok)}
            for j, (key, bkey) in enumerate((("rot", "rot_rad"), ("rot_angle", "rot_angle_rad"), ("pos", "pos_mm"),
                                             ("f", "f_mm"))):
                unit = "mm" if key in ("pos", "f") else "rad"
                vals = [e[j] for e in ok if e[j] is not None]
                rmse = float(np.sqrt(np.mean(vals))) if vals else None
                row[f"{key}_rmse_{unit}"] = rmse
                row[f"{key}_ratio"] = rmse / bound[bkey] if rmse is not None and bound[bkey] else None
            rows.append(row)
        for (a, c), d in diffs.items():
            d = np.array(d, float).reshape(-1, 2)
            agreement.append({"sigma": sigma, "methods": [a, c], "compared": len(d),
                              "max_rot_rad": float(d[:, 0].max()) if len(d) else None,
                              "max_trans_rel": float(d[:, 1].max()) if len(d) else None,
                              "max_pose_diff": float(d.max()) if len(d) else None})
    data = {"study": "crlb", "preset": preset_name, "n_points": len(p_world), "trials": trials, "sigmas": sigmas,
            "seed": seed, "focal_true_mm": f_true, "distance_mm": float(np.linalg.norm(c_true - p_world.mean(axis=0))),
            "calibrate_f0": CALIBRATE_F0, "bounds": bounds, "rows": rows, "agreement": agreement}
    data["goals"] = crlb_goals(data)
    return data


def crlb_goals(data: dict) -> list:
    """The study's goals, each ``{"goal", "value", "met"}`` (stated, not asserted)."""
    goals = []
    refined = [r for r in data["rows"] if r["method"] in ("refined f free", "refined f fixed")]
    worst = max((r[k] for r in refined for k in ("rot_ratio", "pos_ratio", "f_ratio") if r[k] is not None),
                default=None)
    goals.append({"goal": f"refined (f free and f fixed) within {CRLB_GOAL:.2f}x the CRLB (rotation, position, f)",
                  "value": worst, "met": worst is not None and worst <= CRLB_GOAL})
    diff = [a["max_pose_diff"] for a in data["agreement"] if a["methods"] == ["refined f fixed", "solvePnP ITERATIVE"]]
    worst = max((d for d in diff if d is not None), default=None)
    goals.append({"goal": f"refined f fixed equals solvePnP ITERATIVE (max pose difference < {SAME_POSE_TOL:g})",
                  "value": worst, "met": worst is not None and worst < SAME_POSE_TOL})
    return goals


def crlb_table(data: dict) -> str:
    lines = [f"crlb: {data['preset']} camera and pose (f = {data['focal_true_mm']:g} mm, kappa1 = 0), 8 x 7 x 3 target "
             f"({data['n_points']} points, 20 mm pitch, z = 0, 20, 40 mm) at {data['distance_mm']:.0f} mm; "
             f"{data['trials']} trials per sigma, seed {data['seed']}",
             "ratio = RMSE over trials / Cramer-Rao bound at the truth (f-free bound for methods that estimate f, "
             "f-known bound for those given the true f or K); rot: rotation vector of camera_from_world, rad; "
             "pos: camera centre, mm; f: mm; calibrateCamera: one view, only f and the pose free, "
             f"started at {data['calibrate_f0']:g} x the true f",
             ""]
    for b in data["bounds"]:
        ff, fk = b["f_free"], b["f_known"]
        lines.append(f"sigma {b['sigma']:g} px: CRLB f free: rot {ff['rot_rad']:.3e} rad, pos {ff['pos_mm']:.3e} mm, "
                     f"f {ff['f_mm']:.3e} mm; f known: rot {fk['rot_rad']:.3e} rad, pos {fk['pos_mm']:.3e} mm")
    lines += ["", f"{'sigma':>5s}  {'method':26s}  {'bound':7s}  {'fail':>4s}  {'rot/CRLB':>8s}  {'pos/CRLB':>8s}  "
              f"{'f/CRLB':>8s}  {'rot RMSE rad':>12s}  {'pos RMSE mm':>11s}  {'f RMSE mm':>9s}"]
    for r in data["rows"]:
        lines.append(f"{r['sigma']:5g}  {r['method']:26s}  {r['bound']:7s}  {r['failures']:4d}  "
                     f"{fmt(r['rot_ratio'], '8.3f')}  {fmt(r['pos_ratio'], '8.3f')}  {fmt(r['f_ratio'], '8.3f')}  "
                     f"{fmt(r['rot_rmse_rad'], '12.3e')}  {fmt(r['pos_rmse_mm'], '11.3e')}  "
                     f"{fmt(r['f_rmse_mm'], '9.3e')}")
    lines.append("")
    for a in data["agreement"]:
        lines.append(f"sigma {a['sigma']:g} px: {a['methods'][0]} vs {a['methods'][1]}: max pose difference over "
                     f"{a['compared']} trials: rotation {fmt(a['max_rot_rad'], '.2e')} rad, translation "
                     f"{fmt(a['max_trans_rel'], '.2e')} relative")
    lines.append("")
    for g in data["goals"]:
        lines.append(f"goal: {g['goal']}: {'met' if g['met'] else 'NOT met'} "
                     f"(worst {fmt(g['value'], '.3g')})")
    return "\n".join(lines)


def add_parser(sub) -> None:
    cr = add_study(sub, NAME, __doc__)
    cr.add_argument("--trials", type=int, default=200, metavar="N", help="noisy trials per sigma (default 200)")
    cr.add_argument("--sigmas", type=positive_list, default=list(CRLB_SIGMAS), metavar="S1,S2,...",
                    help="pixel noise levels, px (default 0.1,0.5,1)")
    add_seed(cr, "seed of the numpy Generator (default 0)")
    add_json(cr)


def run(args) -> int:
    if args.trials < 1:
        fail(f"--trials must be at least 1, got {args.trials}")
    data = crlb(trials=args.trials, sigmas=args.sigmas, seed=args.seed)
    print_table(crlb_table(data), args)
    emit_json(data, args.json)
    return 0
