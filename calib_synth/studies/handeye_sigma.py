"""Reported sigma of the hand-eye transform against Monte Carlo and jackknife, robot with kinematic errors.

Eye-in-hand cells (or --eye-to-hand: a fixed camera beside the arm, the mask on the flange) on a
6-axis arm whose true joint offsets and link lengths differ from the nominal model it reports its
poses with (a new robot each trial): the hand-eye transform's reported sigma against the Monte
Carlo spread of its error and a station jackknife, and the prediction of held-out stations, for
the robot poses taken as exact (with the pixel-only sigma, "exact", and with the station-cluster
sigma, "exact+robot"), a per-station prior (--robot-sigma) and calibrate_hand_eye's default.

The arm is calib_synth.cell's IRB4600 with KinematicErrors (--joint-deg, --link-mm, --encoder-deg):
smooth, station-correlated pose errors, as a real robot's. The error is measured against the
true transform and against the best one for the robot's reported poses (over
--effective-stations further stations): the part of the error that data can show.
"""

from __future__ import annotations

import argparse
import inspect

import numpy as np

from calib.errors import CalibrationError
from calib.handeye import calibrate_hand_eye
from calib.transforms import (
    apply_transform,
    invert_transform,
    make_transform,
    matrix_from_rvec,
    rotation_angle_deg,
    rvec_from_matrix,
)
from calib_synth.cell import CELL_MASK, IRB4600, KinematicErrors, draw_camera_from_mask, make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    non_negative,
    positive_int,
    print_table,
)

NAME = "handeye-sigma"

SIGMA_DEFAULTS = {"trials": 100, "stations": 12, "heldout": 6, "noise_px": 0.3, "joint_deg": 0.03, "link_mm": 0.3,
                  "encoder_deg": 0.002, "robot_sigma": (0.04, 0.7), "jackknife_trials": 5,
                  "effective_stations": None}
#: Without --effective-stations, the best transform is found over this many stations per fitted
#: station (at least EFFECTIVE_MIN): its own error then adds at most about 5% to the Monte Carlo σ.
EFFECTIVE_PER_STATION, EFFECTIVE_MIN = 10, 200
#: The robot models compared: the reported poses taken as exact, the robot-exact estimate with its
#: station-cluster σ (``result.validation["sandwich"]``, what the default reports when it keeps the
#: robot-exact estimate with robot errors), the per-station prior ``robot_sigma``, and
#: calibrate_hand_eye's default.
SIGMA_MODELS = ("exact", "exact+robot", "robot-sigma", "default")
#: Further models on request (--models): the MAP of the estimated robot-error model
#: (``robot_model="estimated"``) with its own model σ, and "+cluster": a model's fit with the
#: station-cluster sandwich of its own estimator instead (``result.validation["sandwich"]``: for
#: the MAP, CR2 about the MAP with its station weights; for the default, that of the estimate it keeps).
EXTRA_MODELS = ("estimated", "estimated+cluster", "default+cluster")
#: Camera-to-mask distances (mm) of the eye-to-hand cells: a camera beside the arm (:func:`side_camera`).
EYE_TO_HAND_DISTANCE_MM = (700.0, 1200.0)
AXES = ("rx_deg", "ry_deg", "rz_deg", "x_mm", "y_mm", "z_mm")


def _supports_robot_model() -> bool:
    return "robot_model" in inspect.signature(calibrate_hand_eye).parameters


def model_kwargs(model: str, robot_sigma: tuple) -> dict:
    """calibrate_hand_eye's keyword arguments for one of :data:`SIGMA_MODELS`."""
    if model in ("exact", "exact+robot"):
        # before calibrate_hand_eye had robot_model, no robot_sigma meant the poses were exact
        return {"robot_model": "exact"} if _supports_robot_model() else {}
    if model == "robot-sigma":
        return {"robot_sigma": tuple(robot_sigma)}
    if model in ("default", "default+cluster"):
        return {}
    if model in ("estimated", "estimated+cluster"):
        return {"robot_model": "estimated"}
    raise ValueError(f"unknown robot model {model!r}: expected one of {', '.join(SIGMA_MODELS + EXTRA_MODELS)}")


def _cluster_sigma_model(model: str) -> bool:
    """Whether ``model`` reports the station-cluster sandwich of its estimate (not its own σ)."""
    return model == "exact+robot" or model.endswith("+cluster")


def side_camera(rng: np.random.Generator, mask=CELL_MASK) -> tuple:
    """A fixed camera beside the arm for eye-to-hand cells: world_from_camera (4, 4), mm, 2.0-2.2 m
    out along the base x axis at 0.8-1.0 m height, looking back at the arm (its axis along -x,
    within 10 deg), and flange_from_mask (4, 4), mm: the mask 60-120 mm out along the flange z
    axis, within 15 deg of it. The flange then points at the camera, ahead of the arm and within
    its reach (make_cell's camera above the arm turns the flange back towards the base)."""
    R0 = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # camera x, y, z in the world
    X = make_transform(matrix_from_rvec(np.radians(rng.uniform(-10, 10, 3))) @ R0,
                       rng.uniform([2000, -200, 800], [2200, 200, 1000]))
    R = matrix_from_rvec(np.radians(rng.uniform(-15, 15, 3)))
    centre = mask.points_mask().mean(axis=0)
    return X, make_transform(R, rng.uniform([-60, -60, 60], [60, 60, 120]) - R @ centre * [1, 1, 0])


def draw_cell(rng: np.random.Generator, n: int, errors: KinematicErrors, independent=None, eye_to_hand: bool = False):
    """A cell of ``n`` stations (:func:`make_cell`): an arm with kinematic ``errors``, or with
    ``independent`` (deg, mm) pose errors and no arm; eye-to-hand with :func:`side_camera`. A cell
    with a station out of the arm's reach is drawn again. Returns (cell, redraws)."""
    for redraws in range(100):
        kw = {"kinematic_errors": errors} if independent is None else {"robot_noise": tuple(independent)}
        if eye_to_hand:
            X, Y = side_camera(rng)
            kw.update(eye_in_hand=False, world_from_camera=X, flange_from_mask=Y, distance_mm=EYE_TO_HAND_DISTANCE_MM)
        try:
            return make_cell(rng, n, **kw), redraws
        except ValueError:
            continue
    raise RuntimeError("100 cells in a row had a station out of the arm's reach")


def transform_error(T: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """(6,) error of a transform (4, 4): the small rotation ``Exp(δ) R_true = R`` (deg, about the
    axes of the transform's left-hand frame, as ``result.uncertainty`` gives its σ) and the
    translation difference (mm)."""
    return np.r_[np.degrees(rvec_from_matrix(T[:3, :3] @ T_true[:3, :3].T)), T[:3, 3] - T_true[:3, 3]]


def station_jackknife(world_from_flange: list, views: list, camera, full: np.ndarray, **kwargs) -> np.ndarray:
    """Leave-one-station-out jackknife σ (6,) of the hand-eye transform (deg, mm per axis, as
    :func:`transform_error`), from n refits of n − 1 stations about the full fit ``full`` (4, 4)."""
    n = len(views)
    d = []
    if _supports_robot_model():
        kwargs = {**kwargs, "validation": False}  # the refits' own leave-one-out is not needed
    for i in range(n):
        keep = [k for k in range(n) if k != i]
        r = calibrate_hand_eye([world_from_flange[k] for k in keep], [views[k] for k in keep], camera, **kwargs)
        d.append(transform_error(r.hand_eye, full))
    d = np.array(d)
    return np.sqrt((n - 1) / n * np.sum((d - d.mean(axis=0)) ** 2, axis=0))


def _flange_pose(cell, camera_from_mask: np.ndarray) -> np.ndarray:
    """The true world_from_flange (4, 4), mm, at which the cell's camera sees the mask at ``camera_from_mask``."""
    X, Y = cell.X, cell.Y
    if cell.eye_in_hand:
        return Y @ invert_transform(camera_from_mask) @ invert_transform(X)
    return X @ camera_from_mask @ invert_transform(Y)


def best_transforms(cell, world_from_flange: list, camera_from_mask: list, n_points: int | None = None, *,
                    mask_known: bool = False) -> tuple:
    """The hand-eye transform X and mask pose Y (as ``cell.X``, ``cell.Y``; (4, 4), mm) that best predict
    the true ``camera_from_mask`` (list of (4, 4)) from the ``world_from_flange`` (list of (4, 4),
    mm) the robot reports at the same stations: least squares in pixels over ``n_points`` of the
    mask's points (evenly spread; default all), the poses taken as exact, from the truth. With
    ``mask_known`` Y stays at the truth."""
    from scipy.optimize import least_squares

    X, Y = cell.X, cell.Y
    p = cell.mask.points_mask()
    if n_points is not None:
        p = p[np.linspace(0, len(p) - 1, min(n_points, len(p))).round().astype(int)]
    # camera_from_mask = X⁻¹ F Y with F = B⁻¹ (eye-in-hand) or B (eye-to-hand)
    F = np.array([invert_transform(B) if cell.eye_in_hand else B for B in world_from_flange])
    uv_true = np.concatenate([cell.camera.project(apply_transform(cm, p)) for cm in camera_from_mask])

    def transforms(x):
        if mask_known:
            x = np.r_[x, np.zeros(6)]
        return (make_transform(matrix_from_rvec(x[:3]) @ X[:3, :3], X[:3, 3] + x[3:6]),
                make_transform(matrix_from_rvec(x[6:9]) @ Y[:3, :3], Y[:3, 3] + x[9:]))

    def residuals(x):
        Xe, Ye = transforms(x)
        p_y = apply_transform(Ye, p)
        p_f = np.einsum("kij,mj->kmi", F[:, :3, :3], p_y) + F[:, None, :3, 3]
        p_camera = apply_transform(invert_transform(Xe), p_f.reshape(-1, 3))
        return (cell.camera.project(p_camera) - uv_true).ravel()

    scale = np.tile(np.r_[np.full(3, 1e-3), np.ones(3)], 1 if mask_known else 2)
    return transforms(least_squares(residuals, np.zeros(len(scale)), x_scale=scale, xtol=1e-12, ftol=1e-12).x)


def whole_chains(cell, rng: np.random.Generator, n_chains: int, n: int, distance_mm: tuple) -> list:
    """``n_chains`` further station sets of ``n`` stations each, drawn as :func:`make_cell` draws a
    cell's, for the cell's own robot and transforms: random views (camera-to-mask distances
    ``distance_mm``, the first tilted from 0 deg), and the true arm's joints found along one chain
    of inverse kinematics (each station seeded from the one before, the first from the arm's
    default seeds), a pose out of reach drawn again. The arm's wrist configuration then persists
    along a chain, as in the cell. Returns ``[(joints_rad (n, 6), [camera_from_mask (4, 4)] * n)]``."""
    arm, out = cell.robot_true, []
    for _ in range(n_chains):
        joints, cms = [], []
        while len(cms) < n:
            cm = draw_camera_from_mask(rng, cell.mask, cell.camera, cell.image_size, distance_mm, first=not cms)
            B = _flange_pose(cell, cm)
            try:
                joints.append(arm.inverse(B, joints[-1:] + arm.seeds(B)))
            except ValueError:
                continue
            cms.append(cm)
        out.append((np.array(joints), cms))
    return out


def chain_spread(cell, rng: np.random.Generator, n_chains: int, n_fitted: int, distance_mm: tuple, *,
                 mask_known: bool = False, n_points: int | None = None) -> dict:
    """The spread of a K-station calibration over station sets of the cell's own kind: the
    noise-free :func:`best_transforms` of ``n_chains`` (at least 3) :func:`whole_chains` of
    ``n_fitted`` stations, reported by the nominal arm without encoder noise: the Monte Carlo σ of
    the robot-error part of the error for this robot, which a station-cluster σ of the cell should
    match (the pixel and encoder noise add the cell's fit minus ``"own"``).

    Returns ``{"sd": (6,), "sd_given_mix": (6,), "mix_sd": float, "own": (X, Y)}``: the per-axis sd
    (deg, mm, as :func:`transform_error`) of the chains' X; the same about a straight-line fit in
    each chain's fraction of stations with the wrist flipped (the spread at a given mix of wrist
    configurations); the sd of that fraction; and the noise-free best transforms for the cell's own
    first ``n_fitted`` stations.
    """
    if n_chains < 3:
        raise ValueError(f"chain_spread needs at least 3 chains, got {n_chains}")
    nominal = cell.robot_nominal

    def fit(joints, cms):
        return best_transforms(cell, [nominal.forward(q) for q in joints], cms, n_points, mask_known=mask_known)

    chains = whole_chains(cell, rng, n_chains, n_fitted, distance_mm)
    d = np.array([transform_error(fit(q, cms)[0], cell.X) for q, cms in chains])
    mix = np.array([np.mean(np.sin(q[:, 4]) < 0) for q, _ in chains])
    A = np.c_[np.ones(n_chains), mix]
    coef, _, rank, _ = np.linalg.lstsq(A, d, rcond=None)
    resid = d - A @ coef
    own = fit(cell.joints_rad[:n_fitted], [cell.camera_from_mask(k) for k in range(n_fitted)])
    return {"sd": d.std(axis=0, ddof=1), "sd_given_mix": np.sqrt(np.sum(resid ** 2, axis=0) / (n_chains - rank)),
            "mix_sd": float(mix.std(ddof=1)), "own": own}


def effective_transforms(cell, rng: np.random.Generator, n: int = 200, n_points: int | None = None, *,
                         mask_known: bool = False, distance_mm: tuple = (700.0, 950.0),
                         n_fitted: int | None = None) -> dict:
    """The identifiable truth of a cell whose robot has kinematic errors: the hand-eye transform
    X and the mask pose Y (flange_from_camera and world_from_mask, or eye-to-hand
    world_from_camera and flange_from_mask; (4, 4), mm) that best predict the true
    camera_from_mask from the poses the robot REPORTS, over ``n`` further stations drawn like
    the cell's (:func:`make_cell`, camera-to-mask distances ``distance_mm``), reached by the true
    arm and reported by the nominal one without encoder noise. The arm reaches some stations
    with its wrist flipped (sin of joint 5 negative), where its kinematic errors move the
    flange differently: the further stations are in each wrist configuration in the
    proportion of the cell's first ``n_fitted`` stations (default all), those the calibration
    sees.

    "Best" is least squares in pixels over ``n_points`` of the mask's points (evenly spread;
    default all, as the calibration sees them) at every station, the poses taken as exact: the
    limit of calibrate_hand_eye's robot-exact estimate for exact pixels and ever more stations.
    It differs from the true transforms by the part of the robot's error that is the same rigid
    change of the flange frame at every station (eye-in-hand ``B_reported = B_true E`` gives
    ``X_eff = E⁻¹ X``): no data set can tell it from the hand-eye transform, and it does no harm
    to predictions from the reported poses. Stations out of the true arm's reach are skipped.
    With ``mask_known`` the mask pose is kept at the truth (the calibration is given it). The
    fit from ``n`` stations is itself off the limit by about sqrt(K / n) of the spread of a
    K-station calibration's robot-error part.

    Returns ``{"pixels": (X, Y), "constant": (...)}``: the fit above, and the constant part of
    the robot's error alone: ``W`` and ``E`` with ``B_reported ≈ W B_true E`` in least squares
    over the same stations (flange-frame pose difference, 1 rad = 1000 mm), giving
    ``(E⁻¹ X, W Y)`` eye-in-hand and ``(W X, E⁻¹ Y)`` eye-to-hand. Where the error is not the
    same rigid change at every station the two differ, and the first depends on how a fit
    weighs the stations. ``"wrist_flipped"``: the fraction of the further stations with the
    wrist flipped; ``"joints_rad"`` (n, 6): the true arm's joints at the further stations.
    """
    from scipy.optimize import least_squares

    X, Y, true_arm, eih = cell.X, cell.Y, cell.robot_true, cell.eye_in_hand
    reported, world_from_flange_true, cms, joints = [], [], [], []
    q_prev = cell.joints_rad[-1]
    flipped = int(round(n * float(np.mean(np.sin(cell.joints_rad[:n_fitted, 4]) < 0))))
    quota = {True: flipped, False: n - flipped}  # stations still wanted with the wrist flipped or not
    while len(cms) < n:
        cm = draw_camera_from_mask(rng, cell.mask, cell.camera, cell.image_size, distance_mm)
        B = _flange_pose(cell, cm)
        try:
            q = true_arm.inverse(B, [q_prev] + true_arm.seeds(B))
        except ValueError:
            continue
        q_prev = q
        flip = bool(np.sin(q[4]) < 0)
        if quota[flip] == 0:  # enough in this wrist configuration
            continue
        quota[flip] -= 1
        joints.append(q)
        reported.append(cell.robot_nominal.forward(q))
        world_from_flange_true.append(B)
        cms.append(cm)
    pixels = best_transforms(cell, reported, cms, n_points, mask_known=mask_known)
    Bt, Br = np.array(world_from_flange_true), np.array([invert_transform(B) for B in reported])

    def constant_residuals(x):
        W = make_transform(matrix_from_rvec(x[:3]), x[3:6])
        E = make_transform(matrix_from_rvec(x[6:9]), x[9:])
        D = Br @ W @ Bt @ E  # B_reported⁻¹ W B_true E: identity when the error is W, E
        return np.concatenate([1000.0 * np.array([rvec_from_matrix(d[:3, :3]) for d in D]).ravel(),
                               D[:, :3, 3].ravel()])

    c = least_squares(constant_residuals, np.zeros(12), xtol=1e-12, ftol=1e-12).x
    E = make_transform(matrix_from_rvec(c[6:9]), c[9:])
    W = make_transform(matrix_from_rvec(c[:3]), c[3:6])
    if eih:
        constant = (invert_transform(E) @ X, Y if mask_known else W @ Y)
    else:
        constant = (W @ X, Y if mask_known else invert_transform(E) @ Y)
    return {"pixels": pixels, "constant": constant, "wrist_flipped": flipped / n,
            "joints_rad": np.array(joints)}


def heldout_errors(result, cell, stations: list) -> dict:
    """Prediction of held-out stations through the calibrated chain from the robot's reported
    poses: per station the camera_from_mask rotation (deg) and translation (mm) error against
    the truth, and the RMS (px) of the predicted against the exact pixels of the mask points."""
    rot, mm, px = [], [], []
    p = cell.mask.points_mask()
    for k in stations:
        predicted = result.predict_camera_from_mask(cell.world_from_flange[k])
        true = cell.camera_from_mask(k)
        rot.append(rotation_angle_deg(predicted[:3, :3], true[:3, :3]))
        mm.append(float(np.linalg.norm(predicted[:3, 3] - true[:3, 3])))
        uv = result.camera.project(apply_transform(predicted, p)) - cell.camera.project(apply_transform(true, p))
        px.append(float(np.sqrt(np.mean(np.sum(uv**2, axis=1)))))
    return {"rotation_deg": rot, "translation_mm": mm, "rms_px": px}


def _rms(a, axis=None):
    return np.sqrt(np.mean(np.square(a), axis=axis))


#: Bootstrap resamples of the trials for the 90% interval of a Monte Carlo / reported ratio.
BOOTSTRAP = 1000


def ratio_interval(err: np.ndarray, sig: np.ndarray) -> list:
    """The 5% and 95% points (2, 6) of rms(err) / rms(sig) per axis over BOOTSTRAP resamples of the
    trials (rows of ``err`` and ``sig``, (n, 6)): how well the trials pin the ratio down."""
    i = np.random.default_rng(0).integers(0, len(err), (BOOTSTRAP, len(err)))
    r = _rms(err[i], 1) / _rms(sig[i], 1)
    return np.percentile(r, [5, 95], axis=0).tolist()


def sigma_summary(records: list) -> dict:
    """Per-model figures from the per-trial ``records`` of :func:`handeye_sigma` (the test
    recomputes them from the same records)."""
    ok = [r for r in records if r is not None]
    if not ok:
        return {"trials": 0}
    err = np.array([r["error"] for r in ok])
    sig = np.array([r["reported_sigma"] for r in ok])
    mc, rep = _rms(err, 0), _rms(sig, 0)
    out = {"trials": len(ok), "monte_carlo_sigma": mc.tolist(), "reported_sigma": rep.tolist(),
           "mc_over_reported": (mc / rep).tolist(), "z_rms": _rms(err / sig, 0).tolist()}
    if all(r.get("error_effective") is not None for r in ok):
        eff = _rms(np.array([r["error_effective"] for r in ok]), 0)
        out["monte_carlo_sigma_effective"] = eff.tolist()
        out["mc_effective_over_reported"] = (eff / rep).tolist()
        e_eff = np.array([r["error_effective"] for r in ok])
        out["mc_effective_over_reported_90"] = ratio_interval(e_eff, sig)
        # per trial: error over that trial's σ (the rms ratio above weighs the trials by σ²)
        out["z_rms_effective"] = _rms(e_eff / sig, 0).tolist()
        const = _rms(np.array([r["error_constant"] for r in ok]), 0)
        out["monte_carlo_sigma_constant"] = const.tolist()
        out["mc_constant_over_reported"] = (const / rep).tolist()
    if all(r.get("chain_sd") is not None for r in ok):
        # the robot-error part's spread over whole chains of this robot, plus the Monte Carlo of the
        # pixel and encoder noise alone (the fit against the noise-free fit to its own stations)
        noise = _rms(np.array([r["error_own"] for r in ok]), 0)
        for key in ("chain_sd", "chain_sd_given_mix"):
            out[f"{key}_over_reported"] = (np.hypot(_rms(np.array([r[key] for r in ok]), 0), noise) / rep).tolist()
        out["chain_mix_sd_median"] = float(np.median([r["chain_mix_sd"] for r in ok]))
    lib = [r for r in ok if r.get("library_jackknife_sigma") is not None]
    if lib:
        jks = _rms(np.array([r["library_jackknife_sigma"] for r in lib]), 0)
        out["library_jackknife_trials"] = len(lib)
        out["library_jackknife_sigma"] = jks.tolist()
        out["library_jackknife_over_reported"] = (jks / _rms(np.array([r["reported_sigma"] for r in lib]), 0)).tolist()
        out["mc_over_library_jackknife"] = (mc / jks).tolist()
    used = [r.get("robot_model_used") for r in ok if r.get("robot_model_used")]
    if used:
        out["robot_model_used"] = {k: used.count(k) for k in sorted(set(used))}
    jk = [r for r in ok if r["jackknife_sigma"] is not None]
    if jk:
        jks = _rms(np.array([r["jackknife_sigma"] for r in jk]), 0)
        out["jackknife_trials"] = len(jk)
        out["jackknife_sigma"] = jks.tolist()
        out["jackknife_over_reported"] = (jks / _rms(np.array([r["reported_sigma"] for r in jk]), 0)).tolist()
        out["mc_over_jackknife"] = (mc / jks).tolist()
    for key in ("rotation_deg", "translation_mm", "rms_px"):
        v = np.concatenate([r["heldout"][key] for r in ok])
        out[f"heldout_{key}_rms"] = float(_rms(v))
        out[f"heldout_{key}_median"] = float(np.median(v))
    out["fit_rms_px_median"] = float(np.median([r["rms_px"] for r in ok]))
    return out


def _record(r, cell, model: str, stations: int, heldout: int, X_eff, X_const, jk, spread=None) -> dict:
    """One trial's figures of one model's result ``r``: its hand-eye transform's error against the
    truth, the best transform ``X_eff`` and the constant-error one ``X_const``, its reported σ (for
    "exact+robot" and the "+cluster" models the station-cluster one), the jackknife σ and the held-out
    prediction; with the :func:`chain_spread` ``spread``, its sd and the error against its ``"own"``."""
    X_name = "flange_from_camera" if cell.eye_in_hand else "world_from_camera"
    v = getattr(r, "validation", None) or {}
    u = (v.get("sandwich") or {}).get(X_name) if _cluster_sigma_model(model) else r.uncertainty[X_name]
    if u is None:
        return None
    lib = (v.get("jackknife") or {}).get(X_name)
    return {"error": transform_error(r.hand_eye, cell.X).tolist(),
            "error_effective": None if X_eff is None else transform_error(r.hand_eye, X_eff).tolist(),
            "error_constant": None if X_const is None else transform_error(r.hand_eye, X_const).tolist(),
            "reported_sigma": list(u["rotation_deg"]) + list(u["position_mm"]),
            "jackknife_sigma": None if jk is None else jk.tolist(),
            "library_jackknife_sigma": None if lib is None else list(lib["rotation_deg"]) + list(lib["position_mm"]),
            "robot_model_used": "exact+robot" if model == "exact+robot" else v.get("robot_model"),
            "heldout": heldout_errors(r, cell, range(stations, stations + heldout)),
            "rms_px": r.rms_px, "warnings": len(r.warnings),
            **({} if spread is None else {"chain_sd": spread["sd"].tolist(),
                                          "chain_sd_given_mix": spread["sd_given_mix"].tolist(),
                                          "chain_mix_sd": spread["mix_sd"],
                                          "error_own": transform_error(r.hand_eye, spread["own"][0]).tolist()})}


def handeye_sigma(trials: int = 100, stations: int = 12, heldout: int = 6, noise_px: float = 0.3,
                  joint_deg: float = 0.03, link_mm: float = 0.3, encoder_deg: float = 0.002,
                  robot_sigma: tuple = (0.04, 0.7), jackknife_trials: int = 20, mask_known: bool = False,
                  models=SIGMA_MODELS, seed: int = 0, effective_stations: int | None = None,
                  independent: tuple | None = None, eye_to_hand: bool = False, chains: int = 0) -> dict:
    """Reported σ of the hand-eye transform against its Monte Carlo and jackknife σ, and held-out
    prediction, on cells whose robot has kinematic errors (``calib_synth.cell``).

    Each trial draws a new robot (joint-offset σ ``joint_deg``, DH-length σ ``link_mm``,
    encoder noise ``encoder_deg``), ``stations`` + ``heldout`` stations (:func:`draw_cell`:
    eye-in-hand, or eye-to-hand with a camera beside the arm) and Gaussian pixel noise, and
    calibrates with each robot model (f fixed at the truth; the mask pose estimated unless
    ``mask_known``). The first ``jackknife_trials`` trials also get the study's own
    leave-one-station-out jackknife; the library's (``result.validation["jackknife"]``) is
    recorded on every trial that has it.

    The error is measured against the true transform and, with ``effective_stations`` > 0,
    against the best one for the robot's reported poses (:func:`effective_transforms` over that
    many stations; default EFFECTIVE_PER_STATION per fitted station, at least EFFECTIVE_MIN): the
    part of the error that data can show.

    With ``independent`` (deg, mm) the robot has no kinematic errors: its reported poses are the
    true ones with independent Gaussian errors of that σ per axis at each station (the truth is
    then the best transform, and ``effective_stations`` is not used).

    With ``chains`` (at least 3) each trial also draws that many further station sets of the
    cell's own kind for the same robot (:func:`chain_spread`): the Monte Carlo σ of a calibration
    of this robot over many more station sets than trials, at any mix of wrist configurations
    and at the cell's.
    """
    errors = KinematicErrors(joint_deg=joint_deg, link_mm=link_mm, encoder_deg=encoder_deg)
    if effective_stations is None:
        effective_stations = max(EFFECTIVE_MIN, EFFECTIVE_PER_STATION * stations)
    rng = np.random.default_rng(seed)
    records = {m: [] for m in models}
    failures = {m: 0 for m in models}
    robot_err, redraws, true_minus_effective, true_minus_constant = [], 0, [], []
    for t in range(trials):
        cell, n_redraws = draw_cell(rng, stations + heldout, errors, independent, eye_to_hand)
        redraws += n_redraws
        views = cell.views(noise_px, rng)
        fit = list(range(stations))
        B = [cell.world_from_flange[k] for k in fit]
        V = [views[k] for k in fit]
        robot_err += [transform_error(cell.world_from_flange[k], cell.world_from_flange_true[k])
                      for k in range(cell.n_stations)]
        X_eff = X_const = None
        if effective_stations and independent is None:  # its own random stream: the trials' draws do not depend on it
            eff = effective_transforms(cell, np.random.default_rng([seed, t]), effective_stations,
                                       mask_known=mask_known, n_fitted=stations,
                                       distance_mm=EYE_TO_HAND_DISTANCE_MM if eye_to_hand else (700.0, 950.0))
            X_eff, X_const = eff["pixels"][0], eff["constant"][0]
            true_minus_effective.append(transform_error(cell.X, X_eff))
            true_minus_constant.append(transform_error(cell.X, X_const))
        spread = None if not chains or independent is not None else chain_spread(
            cell, np.random.default_rng([seed, t, 1]), chains, stations, mask_known=mask_known,
            distance_mm=EYE_TO_HAND_DISTANCE_MM if eye_to_hand else (700.0, 950.0))
        done = {}
        mask = {"flange_from_mask" if eye_to_hand else "world_from_mask": cell.Y if mask_known else None}
        for m in models:
            kw = {"fix_focal": True, "eye_to_hand": eye_to_hand, **mask, **model_kwargs(m, robot_sigma)}
            key = repr(sorted(_jsonable(model_kwargs(m, robot_sigma)).items()))
            if key in done:  # the same fit under another name (its σ read as this model's)
                r, jk = done[key]
            else:
                try:
                    r = calibrate_hand_eye(B, V, cell.camera, **kw)
                    jk = station_jackknife(B, V, cell.camera, r.hand_eye, **kw) if t < jackknife_trials else None
                except CalibrationError:
                    r = jk = None
                done[key] = r, jk
            rec = None if r is None else _record(r, cell, m, stations, heldout, X_eff, X_const, jk, spread)
            failures[m] += rec is None
            records[m].append(rec)
    rows = {m: {**sigma_summary(records[m]), "failures": failures[m], "kwargs": _jsonable(model_kwargs(m, robot_sigma))}
            for m in models}
    return {"study": "handeye-sigma", "trials": trials, "stations": stations, "heldout": heldout,
            "noise_px": noise_px, "mask_known": mask_known, "seed": seed, "axes": list(AXES),
            "mount": "eye-to-hand" if eye_to_hand else "eye-in-hand",
            "kinematic_errors": None if independent is not None else errors.to_dict(),
            "independent": None if independent is None else list(independent),
            "robot": IRB4600.name if independent is None else "no arm: independent pose errors",
            "robot_pose_error_rms": _rms(np.array(robot_err), 0).tolist(), "unreachable_redraws": redraws,
            "effective_stations": effective_stations,
            "true_minus_effective_rms": _rms(np.array(true_minus_effective), 0).tolist() if true_minus_effective
            else None,
            "true_minus_constant_rms": _rms(np.array(true_minus_constant), 0).tolist() if true_minus_constant
            else None,
            "robot_sigma": list(robot_sigma), "jackknife_trials": min(jackknife_trials, trials), "chains": chains,
            "default_has_robot_model": _supports_robot_model(), "rows": rows, "goals": sigma_goals(rows),
            "records": records}


def _jsonable(kw: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in kw.items()}


def sigma_goals(rows: dict) -> list:
    """The goals: Monte Carlo σ / reported σ within 0.7-1.4 on every axis with the default model and
    with the robot-exact estimate's station-cluster σ, and the default's held-out prediction no
    worse than with the poses taken as exact."""
    out = []
    d, e = rows.get("default"), rows.get("exact")
    for name in ("exact+robot", "default"):
        r = rows.get(name)
        if not (r and r.get("trials")):
            continue
        # judged on the identifiable error: against the best transform for the reported poses
        key = "mc_effective_over_reported" if "mc_effective_over_reported" in r else "mc_over_reported"
        against = "the best transform for the reported poses" if key != "mc_over_reported" else "the truth"
        lo, hi = min(r[key]), max(r[key])
        out.append({"goal": f"{name}: Monte Carlo (against {against}) / reported sigma within 0.7-1.4 on every "
                    "axis", "value": [lo, hi], "met": 0.7 <= lo and hi <= 1.4})
    if d and e and d.get("trials") and e.get("trials"):
        for key, unit in (("rms_px", "px"), ("translation_mm", "mm"), ("rotation_deg", "deg")):
            a, b = d[f"heldout_{key}_rms"], e[f"heldout_{key}_rms"]
            out.append({"goal": f"default: held-out {unit} rms <= exact", "value": [a, b], "met": a <= b})
    return out


def handeye_sigma_table(data: dict) -> str:
    """Markdown tables of :func:`handeye_sigma`."""
    ke, pe = data["kinematic_errors"], data["robot_pose_error_rms"]
    robot = (f"{data['robot']}, joint offsets {ke['joint_deg']} deg, DH lengths {ke['link_mm']} mm, encoder "
             f"{ke['encoder_deg']} deg" if ke else
             f"independent pose errors {data['independent'][0]} deg, {data['independent'][1]} mm per axis")
    lines = [f"{data['trials']} robots ({robot}), {data['stations']} stations + "
             f"{data['heldout']} held out, {data['noise_px']} px noise, mask pose "
             f"{'known' if data['mask_known'] else 'estimated'}, f fixed; reported-minus-true flange pose rms "
             f"per axis {', '.join(f'{v:.3f}' for v in pe[:3])} deg, {', '.join(f'{v:.2f}' for v in pe[3:])} mm; "
             f"robot-sigma model: {data['robot_sigma'][0]} deg, {data['robot_sigma'][1]} mm"
             + ("" if data["default_has_robot_model"] else "; calibrate_hand_eye has no robot_model yet: "
                "its default is the exact model"), "",
             f"{data.get('mount', 'eye-in-hand')}: "
             f"{'world_from_camera' if data.get('mount') == 'eye-to-hand' else 'flange_from_camera'} σ per axis "
             "(rx ry rz deg, x y z mm): reported (rms over trials), Monte Carlo "
             "(rms error against the truth, and against the best transform for the robot's reported poses), "
             "calib's station jackknife (result.validation, every trial), and the "
             f"study's own jackknife (first {data['jackknife_trials']} trials)"
             + ("" if not data.get("true_minus_effective_rms") else
                "; the best transform is the one that best predicts the true camera poses from the reported robot "
                f"poses over {data['effective_stations']} further stations (pixel least squares), and differs from "
                "the true one by (rms, true minus best) "
                + " ".join(f"{v:.4f}" for v in data["true_minus_effective_rms"])
                + "; the constant part of the robot error (reported = W true E) moves it by "
                + " ".join(f"{v:.4f}" for v in data["true_minus_constant_rms"])), "",
             "| model | figure | rx | ry | rz | x | y | z |", "|---|---|---|---|---|---|---|---|"]
    for m, r in data["rows"].items():
        if not r.get("trials"):
            lines.append(f"| {m} | all {r['failures']} fits failed | | | | | | |")
            continue
        figs = [("reported σ", r["reported_sigma"], "{:.4f}"), ("Monte Carlo σ", r["monte_carlo_sigma"], "{:.4f}"),
                ("MC σ / reported (against the true transform)", r["mc_over_reported"], "{:.2f}")]
        if "monte_carlo_sigma_effective" in r:
            figs.append(("Monte Carlo σ, against the best transform", r["monte_carlo_sigma_effective"], "{:.4f}"))
            figs.append(("MC σ / reported (against the best transform for this robot's reported poses)",
                         r["mc_effective_over_reported"], "{:.2f}"))
            lo, hi = r["mc_effective_over_reported_90"]
            lines_ci = [f"{a:.2f}-{b:.2f}" for a, b in zip(lo, hi)]
            figs.append(("the same, 90% bootstrap interval over the trials", lines_ci, "{}"))
            figs.append(("rms over the trials of error / that trial's reported σ (against the best transform)",
                         r["z_rms_effective"], "{:.2f}"))
            figs.append(("MC σ / reported (against the truth with the constant part of the robot error removed)",
                         r["mc_constant_over_reported"], "{:.2f}"))
        if "chain_sd_over_reported" in r:
            figs.append((f"{data['chains']} whole chains of the cell's kind per robot: spread / reported",
                         r["chain_sd_over_reported"], "{:.2f}"))
            figs.append(("the same at the cell's mix of wrist configurations", r["chain_sd_given_mix_over_reported"],
                         "{:.2f}"))
        if "library_jackknife_sigma" in r:
            figs.append(("calib jackknife σ", r["library_jackknife_sigma"], "{:.4f}"))
            figs.append(("calib jackknife / reported", r["library_jackknife_over_reported"], "{:.2f}"))
        if "jackknife_sigma" in r:
            figs.append(("study jackknife / reported", r["jackknife_over_reported"], "{:.2f}"))
        for label, v, f in figs:
            lines.append(f"| {m} | {label} | " + " | ".join(f.format(x) for x in v) + " |")
    lines += ["", "held-out stations predicted from the reported robot poses (rms over all; median):", "",
              "| model | camera_from_mask rot deg | translation mm | reprojection px | fit rms px | failed | "
              "robot model used |", "|---|---|---|---|---|---|---|"]
    for m, r in data["rows"].items():
        if r.get("trials"):
            lines.append(f"| {m} | {r['heldout_rotation_deg_rms']:.4f} ({r['heldout_rotation_deg_median']:.4f}) | "
                         f"{r['heldout_translation_mm_rms']:.3f} ({r['heldout_translation_mm_median']:.3f}) | "
                         f"{r['heldout_rms_px_rms']:.2f} ({r['heldout_rms_px_median']:.2f}) | "
                         f"{r['fit_rms_px_median']:.2f} | {r['failures']} | "
                         + ", ".join(f"{k} {n}" for k, n in r.get("robot_model_used", {}).items()) + " |")
    if data["goals"]:
        lines.append("")
    for g in data["goals"]:
        lines.append(f"- {g['goal']}: {', '.join(f'{v:.3g}' for v in g['value'])} ({'met' if g['met'] else 'NOT met'})")
    return "\n".join(lines)


def run(args) -> int:
    data = handeye_sigma(args.trials, args.stations, args.heldout, args.noise_px, args.joint_deg, args.link_mm,
                         args.encoder_deg, args.robot_sigma, args.jackknife_trials, args.mask_known, args.models,
                         args.seed, args.effective_stations, args.independent, args.eye_to_hand, args.chains)
    print_table(handeye_sigma_table(data), args)
    if not args.records:
        data.pop("records")
    emit_json(data, args.json)
    return 0


def robot_sigma_pair(text: str) -> tuple:
    """argparse type: two positive numbers DEG,MM."""
    levels = deg_mm_levels(text)
    if len(levels) != 1 or min(levels[0]) <= 0:
        raise argparse.ArgumentTypeError(f"expected two positive numbers DEG,MM, got {text!r}")
    return levels[0]


def chain_count(text: str) -> int:
    """argparse type: 0 or an integer of at least 3."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n != 0 and n < 3:
        raise argparse.ArgumentTypeError(f"expected 0 or an integer of at least 3, got {text!r}")
    return n


def model_list(text: str) -> list:
    """argparse type: a comma-separated list of :data:`SIGMA_MODELS`."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in SIGMA_MODELS + EXTRA_MODELS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of "
                                         f"{', '.join(SIGMA_MODELS + EXTRA_MODELS)}, got {text!r}")
    return names


def add_parser(sub) -> None:
    d = SIGMA_DEFAULTS
    hs = add_study(sub, NAME, __doc__)
    hs.add_argument("--trials", type=positive_int, default=d["trials"], metavar="N", help="robots (default 100)")
    hs.add_argument("--stations", type=positive_int, default=d["stations"], metavar="K",
                    help="stations in the fit (default 12)")
    hs.add_argument("--heldout", type=positive_int, default=d["heldout"], metavar="H",
                    help="held-out stations per robot (default 6)")
    hs.add_argument("--noise-px", type=non_negative, default=d["noise_px"], metavar="S",
                    help="pixel noise (default 0.3)")
    hs.add_argument("--joint-deg", type=non_negative, default=d["joint_deg"], metavar="DEG",
                    help="sigma of each joint's zero offset (default 0.03)")
    hs.add_argument("--link-mm", type=non_negative, default=d["link_mm"], metavar="MM",
                    help="sigma of each Denavit-Hartenberg length a, d (default 0.3)")
    hs.add_argument("--encoder-deg", type=non_negative, default=d["encoder_deg"], metavar="DEG",
                    help="sigma of each joint reading, independent per station (default 0.002)")
    hs.add_argument("--robot-sigma", type=robot_sigma_pair, default=d["robot_sigma"], metavar="DEG,MM",
                    help="the robot-sigma model's prior (default 0.04,0.7: about the simulated robot's pose error "
                    "per axis)")
    hs.add_argument("--jackknife-trials", type=int, default=d["jackknife_trials"], metavar="J",
                    help="trials that also get the study's own leave-one-station-out jackknife (default 5; 0: none)")
    hs.add_argument("--models", type=model_list, default=list(SIGMA_MODELS), metavar="M1,M2",
                    help="robot models to compare (default exact,exact+robot,robot-sigma,default; also estimated, "
                    "estimated+cluster, default+cluster: the MAP fit, and a fit with its own station-cluster sigma)")
    hs.add_argument("--effective-stations", type=int, default=d["effective_stations"], metavar="S",
                    help="stations over which the best transform for each robot's reported poses is found (default "
                    f"{EFFECTIVE_PER_STATION} per fitted station, at least {EFFECTIVE_MIN}; 0: errors against the true "
                    "transform only)")
    hs.add_argument("--mask-known", action="store_true", help="give the calibration the true mask pose")
    hs.add_argument("--eye-to-hand", action="store_true",
                    help="eye-to-hand cells: a fixed camera beside the arm, the mask on the flange")
    hs.add_argument("--independent", type=robot_sigma_pair, default=None, metavar="DEG,MM",
                    help="a robot without kinematic errors, its reported poses off by independent errors of this "
                    "sigma per axis at each station (instead of --joint-deg, --link-mm, --encoder-deg)")
    hs.add_argument("--chains", type=chain_count, default=0, metavar="N",
                    help="per robot, N further station sets of the cell's kind (whole inverse-kinematics chains of "
                    "the same robot), fitted noise-free: their spread against the reported sigma (default 0: none; "
                    "at least 3)")
    add_seed(hs)
    hs.add_argument("--records", action="store_true", help="include the per-trial records in the JSON")
    add_json(hs)
