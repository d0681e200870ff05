"""Validation of a hand-eye calibration: leave one station out, predict it through the
chain, and the station jackknife of the transforms (``HandEyeResult.validation``)."""

from __future__ import annotations

import numpy as np

from ..camera.points import rms_px
from ..errors import DegenerateConfigurationError
from ..transforms import (
    apply_transform,
    invert_transform,
    make_transform,
    matrix_from_rvec,
    rotation_angle_deg,
    rvec_from_matrix,
    skew,
)
from .model import JointFit, apply_whitening, fit_joint, pose_jacobian, station_residuals
from .uncertainty import SIGMA_BOUNDS, scaled_blocks, whitening

# --- leave one station out -----------------------------------------------------------------

#: At most this many full leave-one-out refits; above it, every station is still left out when
#: the refits are Gauss–Newton steps (cheap at any n), else an evenly spaced subset.
MAX_LOO_FOLDS = 50
#: Each left-out solution starts from the full fit with one Gauss–Newton step that reuses the
#: full fit's linearisation (:func:`one_step_refits`, the influence-function step). Up to this
#: many stations a second step follows, relinearised at the first (:func:`two_step_refits`):
#: with few stations leaving one out moves the solution by a larger fraction of its σ, and the
#: first step alone is off by up to 0.3 of the spread of the refits at 12 stations, the second
#: by 1e-3 of it (tests/handeye/test_handeye_refits.py). Above it one step is already that close
#: (the move shrinks as 1/n, what the step leaves as 1/n²), and a second would cost n² station
#: evaluations.
LOO_REFIT_MAX_STATIONS = 50
#: Full Levenberg–Marquardt refits instead of the Gauss–Newton steps (for tests and studies).
EXACT_LOO_REFITS = False


def loo_method(n_stations: int) -> str:
    """How the left-out solutions are found at ``n_stations``: "refit" (EXACT_LOO_REFITS),
    "two-step" (up to LOO_REFIT_MAX_STATIONS stations) or "one-step"."""
    if EXACT_LOO_REFITS:
        return "refit"
    return "two-step" if n_stations <= LOO_REFIT_MAX_STATIONS else "one-step"


def loo_folds(n_stations: int) -> list:
    """Indices of the stations left out in turn: all of them unless the refits are full ones
    (EXACT_LOO_REFITS) and there are more than MAX_LOO_FOLDS stations, then MAX_LOO_FOLDS evenly
    spaced (:func:`jackknife` scales for the subsample)."""
    if n_stations <= MAX_LOO_FOLDS or loo_method(n_stations) != "refit":
        return list(range(n_stations))
    return sorted(set(np.rint(np.linspace(0, n_stations - 1, MAX_LOO_FOLDS)).astype(int).tolist()))


def transform_delta(T: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """(6,) small left rotation (deg, about the left frame's axes) and position change (mm) of T from T_ref."""
    return np.r_[np.degrees(rvec_from_matrix(T[:3, :3] @ T_ref[:3, :3].T)), T[:3, 3] - T_ref[:3, 3]]


def leave_one_out(problem, fit, robot_sigma, sigma_px, observed, folds, lin=None) -> dict:
    """Refit without each station of ``folds`` (from the full fit), predict its mask pose.

    ``problem``: the :class:`~calib.handeye.model.JointProblem` (its start is not used: the
    refits start from ``fit``, a :class:`~calib.handeye.model.JointFit`). ``observed[k]``:
    station k's own single-view camera_from_mask (or None). With ``robot_sigma`` the refits
    integrate the robot-pose errors out (:func:`whitening`, at the full fit) rather than
    estimate a correction per station: the same estimate to first order, at the cost of a
    robot-exact fit. The refits are Gauss–Newton steps from the full fit (:func:`loo_method`:
    :func:`two_step_refits` or :func:`one_step_refits`) or full refits (:func:`exact_refits`).
    Returns per-fold rows, the refits' X and Y (for the jackknife), the ``method``, and the
    ``observed`` poses and ``stations`` they were measured on.
    ``lin``: the linearisation at ``fit``, when the caller has it.
    """
    stations, at_fit = problem.stations, problem.restart(fit)
    method = loo_method(len(stations))
    if method == "refit":
        solutions = exact_refits(at_fit, robot_sigma, sigma_px, folds, lin)
    elif method == "two-step":
        solutions = two_step_refits(at_fit, robot_sigma, sigma_px, folds, lin)
    else:
        solutions = one_step_refits(at_fit, robot_sigma, sigma_px, folds, lin)
    rows, Xs, Ys = [], [], []
    for k in folds:
        if k in solutions:  # else singular without station k
            f = solutions[k]
            Xs.append(f.X)
            Ys.append(f.Y)
            rows.append(predicted_row(k, stations[k], f, observed[k]))
    return {"rows": rows, "X": Xs, "Y": Ys, "method": method, "observed": observed, "stations": stations}


def predicted_row(k, s, f, observed) -> dict:
    """A left-out station's prediction through the refit f: pixels, and the pose against its own."""
    pred = invert_transform(f.X) @ s.A @ f.Y
    r = station_residuals(f.sensor, pred, s)
    row = {"station": k, "name": s.name, "rms_px": rms_px(r), "sq_px": float(np.sum(r**2)), "n_points": len(s.uv)}
    if observed is not None:
        c = s.p_mask.mean(axis=0)
        row["rotation_deg"] = rotation_angle_deg(pred[:3, :3], observed[:3, :3])
        row["translation_mm"] = float(np.linalg.norm(apply_transform(pred, c) - apply_transform(observed, c)))
    return row


def single_view_noise(s, observed: np.ndarray, sensor) -> tuple:
    """The noise of station s's own single-view pose ``observed`` (sensor_from_mask: camera_from_mask,
    a rig's rig_from_mask; the intrinsics of ``sensor``, :mod:`calib.handeye.sensor`, kept) at a
    pixel σ of 1 px: (E|δc|² mm², E θ² rad²) of the position of the mask points' centroid c and
    of the rotation angle, from the pose's covariance ``(JᵀJ)⁻¹`` (J: the station's pixels by a
    left rotation increment and a translation of the pose, :func:`calib.handeye.model.pose_jacobian`).
    Times σ_p² they are what this pose's noise adds to the squared errors of a prediction
    measured against it (:func:`predicted_row`)."""
    R = observed[:3, :3]
    _, J = pose_jacobian(sensor, observed, s)
    try:
        cov = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.inf, np.inf
    A = np.hstack([-skew(R @ s.p_mask.mean(axis=0)), np.eye(3)])  # δc = −[R c]× δφ + δt
    return float(np.trace(A @ cov @ A.T)), float(np.trace(cov[:3, :3]))


def _whitening_of(problem, robot_sigma, sigma_px, lin) -> list | None:
    """The refits' fixed weights (:func:`whitening` at the start of ``problem``), or None without robot_sigma."""
    if robot_sigma is None:
        return None
    return whitening(problem.linearise() if lin is None else lin, sigma_px, *robot_sigma)


def exact_refits(problem, robot_sigma, sigma_px, folds, lin=None) -> dict:
    """The leave-one-out solutions of :func:`leave_one_out` by full Levenberg–Marquardt refits from
    the start of ``problem`` (the full fit): {k: JointFit (X, Y, sensor)}."""
    whiten = _whitening_of(problem, robot_sigma, sigma_px, lin)
    out = {}
    for k in folds:
        try:
            out[k] = fit_joint(problem.without(k), None, sigma_px, given_sigma=True, light=True,
                               whiten=None if whiten is None else [w for i, w in enumerate(whiten) if i != k])
        except DegenerateConfigurationError:
            continue
    return out


def one_step_refits(problem, robot_sigma, sigma_px, folds, lin=None) -> dict:
    """The leave-one-out solutions of :func:`leave_one_out` by one Gauss–Newton step each.

    Linearised at the start of ``problem`` (the full fit; robot poses as reported), station j's
    weighted residuals are ``r_j + J_j δ``; without station k the least-squares step is
    ``δ_k = −(H − H_k)⁻¹ (g − g_k)``, ``H_k = J_kᵀ V_k⁻¹ J_k``, ``g_k = J_kᵀ V_k⁻¹ r_k``
    (``V_k = σ_p² I``, or with ``robot_sigma`` the robot-pose errors integrated out as in the
    refits' whitening): the full fit's normal blocks serve every fold. Returns {k: JointFit
    (X, Y, sensor)} for the folds whose problem stays non-singular. ``lin``:
    ``problem.linearise()``, when the caller has it.
    """
    if lin is None:
        lin = problem.linearise()
    if robot_sigma is None:
        Hk, gk = lin["JtJ"], lin["Jtr"]
    else:
        Hk, gk, _, _ = scaled_blocks(lin, sigma_px, np.radians(robot_sigma[0]), robot_sigma[1])
    H, g = Hk.sum(axis=0), gk.sum(axis=0)
    out = {}
    for k in folds:
        delta = _gauss_newton_delta(H - Hk[k], g - gk[k])
        if delta is not None:
            out[k] = _stepped(problem, delta)
    return out


def two_step_refits(problem, robot_sigma, sigma_px, folds, lin=None) -> dict:
    """:func:`one_step_refits`, then a second Gauss–Newton step on each left-out problem,
    relinearised at its first step (its own Jacobian and residuals; with ``robot_sigma`` the
    weights of the refits' whitening, fixed at the full fit as in :func:`exact_refits`).
    {k: JointFit (X, Y, sensor)}."""
    if lin is None:
        lin = problem.linearise()
    whiten = _whitening_of(problem, robot_sigma, sigma_px, lin)
    out = {}
    for k, first in one_step_refits(problem, robot_sigma, sigma_px, folds, lin).items():
        p = problem.without(k).restart(first)
        lay = p.layout()
        r, J = p.stacked(p.start_vector(lay), lay, 1.0)
        if whiten is not None:
            apply_whitening(r, J, p.stations, [w for i, w in enumerate(whiten) if i != k])
        delta = _gauss_newton_delta(J.T @ J, J.T @ r)
        if delta is not None:
            out[k] = _stepped(p, delta)
    return out


def _gauss_newton_delta(H: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """``−H⁻¹ g`` on the equilibrated normal matrix; None when it is singular (condition over 1e14)."""
    d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    with np.errstate(all="ignore"):
        eq = H * np.outer(d, d)
        cond = np.linalg.cond(eq)
        if not np.isfinite(cond) or cond > 1e14:
            return None
        return -d * np.linalg.solve(eq, d * g)


def _stepped(problem, delta: np.ndarray) -> JointFit:
    """The solution (X, Y, sensor) at the start of ``problem`` moved by the increments ``delta``
    (X's, Y's when estimated, the intrinsics: :func:`~calib.handeye.model.parameter_layout`)."""
    lay = problem.layout()
    x_intr = problem.sensor.intrinsic_values(problem.intr)
    X0, Y0 = problem.X0, problem.Y0
    X = make_transform(matrix_from_rvec(delta[0:3]) @ X0[:3, :3], X0[:3, 3] + delta[3:6])
    Y = Y0 if lay["y"] is None else make_transform(matrix_from_rvec(delta[6:9]) @ Y0[:3, :3],
                                                   Y0[:3, 3] + delta[9:12])
    return JointFit(X, Y, problem.sensor_at(x_intr + delta[lay["intr"]:lay["intr"] + len(problem.intr)]))


def loo_summary(loo: dict, n_stations: int, n_folds: int) -> dict:
    """``validation.loo`` of :class:`calib.handeye.HandEyeResult` from :func:`leave_one_out`'s rows."""
    rows = loo["rows"]
    pose = [r for r in rows if "rotation_deg" in r]
    out = {"rms_px": float(np.sqrt(sum(r["sq_px"] for r in rows) / sum(r["n_points"] for r in rows))),
           "translation_mm": float(np.sqrt(np.mean([r["translation_mm"] ** 2 for r in pose]))) if pose else None,
           "rotation_deg": float(np.sqrt(np.mean([r["rotation_deg"] ** 2 for r in pose]))) if pose else None,
           "translation_mm_max": max((r["translation_mm"] for r in pose), default=None),
           "rotation_deg_max": max((r["rotation_deg"] for r in pose), default=None),
           "rms_px_max": max(r["rms_px"] for r in rows),
           "n_folds": len(rows), "n_stations": n_stations, "subsampled": n_folds < n_stations,
           "one_step": loo.get("method") == "one-step", "method": loo.get("method"),
           "stations": [{k: v for k, v in r.items() if k != "sq_px"} for r in rows]}
    return out


def jackknife(transforms: list, full: np.ndarray, n_stations: int | None = None) -> dict:
    """σ_J (rotation deg about the left frame's axes, position mm) over leave-one-out refits.

    ``transforms``: the K refits θ_(k), each without one station, of a fit on
    ``n_stations`` = n stations (default K: every station left out once). With all n
    single deletions this is the full jackknife (Efron and Tibshirani 1993, eq. 11.5),
    ``σ_J² = (n−1)/n Σ_{i=1..n} (θ_(i) − θ̄)² = (n−1)²/n · S²`` per axis, where
    ``S² = Σ_i (θ_(i) − θ̄)² / (n−1)`` is the spread of the n leave-one-out values. When
    only K < n of them are computed (a subsample of the single deletions), S² is
    estimated without bias, as for a simple random sample drawn without replacement, by
    ``s² = Σ_{k=1..K} (θ_(k) − θ̄_K)² / (K−1)``, so

        ``σ_J² = (n−1)² / (n (K−1)) · Σ_k (θ_(k) − θ̄_K)²``,

    which is the full formula at K = n. Using the subsample's own (K−1)/K instead
    understates σ_J by sqrt((K−1)/(n−1)) (0.48 for 50 folds of 214 stations).
    """
    d = np.array([transform_delta(T, full) for T in transforms])
    K = len(d)
    n = K if n_stations is None else n_stations
    sd = np.sqrt((n - 1) ** 2 / (n * max(K - 1, 1)) * np.sum((d - d.mean(axis=0)) ** 2, axis=0))
    return {"rotation_deg": sd[:3].tolist(), "position_mm": sd[3:].tolist()}


def loo_rms(loo: dict) -> float:
    """RMS held-out pixel error of leave-one-out refits."""
    return float(np.sqrt(sum(r["sq_px"] for r in loo["rows"]) / max(sum(r["n_points"] for r in loo["rows"]), 1)))


def loo_comparison(loo_a: dict, loo_b: dict) -> dict:
    """Held-out pixel prediction of two estimates, paired by station (:func:`leave_one_out` runs).

    ``loo_rms_px``, ``loo_exact_rms_px``: the rms of ``loo_a`` and of ``loo_b`` over the
    stations both left out; ``loo_z``: the paired z of ``d_k = e_a,k − e_b,k`` (``e`` a station's
    sum of squared held-out pixel errors), ``mean(d) / (sd(d) / √n)`` over those n stations:
    above 2, ``loo_a`` predicts significantly worse (about N(0, 1) when both predict alike;
    0 with fewer than 3 stations or no spread).
    """
    a = {r["station"]: r for r in loo_a["rows"]}
    b = {r["station"]: r for r in loo_b["rows"]}
    both = [k for k in a if k in b]
    n_points = max(sum(a[k]["n_points"] for k in both), 1)
    d = np.array([a[k]["sq_px"] - b[k]["sq_px"] for k in both])
    sd = float(np.std(d, ddof=1)) if len(d) >= 3 else 0.0
    z = float(np.mean(d) / (sd / np.sqrt(len(d)))) if sd > 0 else 0.0
    return {"loo_rms_px": float(np.sqrt(sum(a[k]["sq_px"] for k in both) / n_points)),
            "loo_exact_rms_px": float(np.sqrt(sum(b[k]["sq_px"] for k in both) / n_points)), "loo_z": z}


def observed_poses(stations, sensor) -> list:
    """Each station's own single-view sensor_from_mask (4, 4) or None, with the calibrated intrinsics
    of ``sensor`` kept (its ``observed_pose``, :mod:`calib.handeye.sensor`)."""
    return [sensor.observed_pose(s) for s in stations]


def validation_summary(fit, eye_in_hand) -> dict:
    """``result.validation`` (HandEyeResult) from a :class:`calib.handeye.refine.HandEyeFit`."""
    c = fit.components
    X_name, Y_name = ("flange_from_camera", "world_from_mask") if eye_in_hand else \
        ("world_from_camera", "flange_from_mask")
    out = {"robot_model": fit.kind,
           "robot_sigma": {"rotation_deg": c["rotation_deg"], "position_mm": c["position_mm"]},
           "robot_sigma_log_covariance": c.get("log_sigma_covariance"),
           "pixel_sigma_px": c["pixel_sigma_px"], "robot_lr": c["lr"], "auto_checks": c.get("auto_checks"),
           "at_bound": {k: _at_bound(c[k], b) for k, b in (("rotation_deg", "deg"), ("position_mm", "mm"),
                                                            ("pixel_sigma_px", "px"))},
           "loo": None, "loo_robot_exact": None, "jackknife": None, "jackknife_ratio": None,
           "sandwich": None if fit.sandwich is None else
           {k: v for k, v in fit.sandwich.items() if k in (X_name, Y_name)}, "sentence": None}
    loo = fit.loo
    if loo is None or len(loo["rows"]) < 3:
        return out
    K = len(fit.joint.residuals)
    n_folds = len(loo_folds(K))
    out["loo"] = loo_summary(loo, K, n_folds)
    if fit.loo_exact is not None and fit.kind != "exact":
        out["loo_robot_exact"] = loo_summary(fit.loo_exact, K, n_folds)
        out["loo_robot_exact"].pop("stations")
    out["jackknife"] = {X_name: jackknife(loo["X"], fit.joint.X, K)}
    out["refits"] = {X_name: [np.asarray(T).tolist() for T in loo["X"]]}  # e.g. a work point's jackknife
    if fit.joint.lay["y"] is not None:
        out["jackknife"][Y_name] = jackknife(loo["Y"], fit.joint.Y, K)
    out["jackknife_ratio"] = {}
    for name, jk in out["jackknife"].items():
        u = fit.uncertainty[name]
        out["jackknife_ratio"][name] = {
            k: float(np.sqrt(np.mean(np.square(jk[k]))) / max(np.sqrt(np.mean(np.square(u[k]))), 1e-300))
            for k in ("rotation_deg", "position_mm")}
    out["loo"]["single_view_noise"] = _single_view_noise(fit, out["loo"], loo["stations"], loo["observed"])
    out["sentence"] = _sentence(out["loo"], K)
    return out


def _single_view_noise(fit, loo: dict, stations: list, observed: list | None) -> dict | None:
    """How much of ``loo``'s errors the noise alone explains: the rms over the left-out stations
    of their single-view poses' noise (:func:`single_view_noise`) at the estimated pixel σ
    (``translation_mm``, ``rotation_deg``), that σ per axis (``pixel_sigma_px``), and the rms
    length per point of pixel noise of that σ, √2 σ (``pixel_noise_px``), the floor of ``rms_px``."""
    px = fit.components["pixel_sigma_px"]
    rows = [r for r in loo["stations"] if "rotation_deg" in r]
    if observed is None or not rows:
        return None
    v = np.array([single_view_noise(stations[r["station"]], observed[r["station"]], fit.joint.sensor)
                  for r in rows])
    mm, rad = np.sqrt(np.mean(v, axis=0)) * px
    return {"translation_mm": float(mm), "rotation_deg": float(np.degrees(rad)), "pixel_sigma_px": px,
            "pixel_noise_px": float(np.sqrt(2.0) * px)}


def _at_bound(value: float, key: str) -> str | None:
    """"lower" or "upper" when an estimated σ sits at that bound of SIGMA_BOUNDS[key] (the data put
    it there or beyond: it is a bound, not an estimate), else None."""
    lo, hi = SIGMA_BOUNDS[key]
    return "lower" if value <= lo * (1 + 1e-9) else "upper" if value >= hi * (1 - 1e-9) else None


def _sentence(v, K) -> str:
    """What the leave-one-out summary ``v`` means, in one line: the rms of the left-out stations'
    prediction errors, and the part of it (in quadrature) that the noise of the single-view poses
    they are measured against explains, and the pixel noise for the px figure."""
    sub = f", every {K / v['n_folds']:.3g}th station" if v["subsampled"] else ""
    out = f"each of {v['n_folds']} stations left out in turn{sub}"
    noise = v.get("single_view_noise")
    if v["translation_mm"] is None:
        out = f"left-out stations' pixels are predicted with an rms of {v['rms_px']:.3g} px ({out})"
    else:
        out = (f"left-out stations are predicted with an rms of {v['translation_mm']:.3g} mm / "
               f"{v['rotation_deg']:.3g} deg / {v['rms_px']:.3g} px ({out})")
    if noise is None:
        return out
    if v["translation_mm"] is not None:
        out += (f"; the single-view pose noise alone accounts for about {noise['translation_mm']:.2g} mm / "
                f"{noise['rotation_deg']:.2g} deg of it, the pixel noise for {noise['pixel_noise_px']:.2g} px")
    else:
        out += f"; the pixel noise alone accounts for about {noise['pixel_noise_px']:.2g} px of it"
    return out + " (in quadrature)"
