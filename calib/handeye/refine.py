"""The joint refinement of a hand-eye calibration under each robot model, and its validation.

Every run first fits the robot poses taken as exact (:func:`calib.handeye.model.fit_joint`),
linearises the problem there and estimates the robot-pose error model from it (REML,
:func:`calib.handeye.uncertainty.estimate_error_model`). Then one small function per robot
model (:data:`ROBOT_MODEL_FITS`) decides the estimate:

- ``"given"`` (``robot_sigma``): the MAP with that robot prior, the pixel σ re-estimated;
- ``"exact"``: the robot-exact fit, σ from the pixels alone;
- ``"auto"``: the robot-exact fit when the error model finds no robot error; else the MAP of
  the estimated error model when the robot errors behave as that model says, independent from
  station to station (:func:`map_checks`), or else the robot-exact estimate with the
  station-cluster covariance (``"exact+robot"``): a robot's systematic (kinematic) errors;
- ``"estimated"``: the MAP of the estimated error model.

:func:`refine` runs the chosen one, the leave-one-station-out validation and the
cluster-robust covariance, and returns a :class:`HandEyeFit`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera.points import rms_px
from ..lsq import equilibrated_inverse
from ..transforms import rvec_from_matrix
from .model import JointFit, JointProblem, fit_joint, uncertainty_summary
from .uncertainty import (
    ROBOT_LR_THRESHOLD,
    cluster_covariance,
    correction_structure,
    correction_trend,
    estimate_error_model,
    ols_covariance_parts,
    robot_weighted_blocks,
    scaled_blocks,
    station_corrections,
)
from .validation import leave_one_out, loo_comparison, loo_folds, observed_poses

#: ``robot_model`` values of :func:`calib.handeye.calibrate_hand_eye`.
ROBOT_MODELS = ("auto", "exact", "estimated")
#: robot_model="auto" takes the robot corrections for systematic when stations with nearby poses
#: have alike corrections with a permutation p-value below AUTO_STRUCTURE_P / K (K stations),
#: within AUTO_STRUCTURE_P_RANGE (:func:`calib.handeye.uncertainty.correction_structure`): a
#: loose level with few stations, where the test has little power and a wrong MAP costs its σ,
#: and a strict one with many, where it has power to spare. The same level applies to the trend
#: test (:func:`calib.handeye.uncertainty.correction_trend`: corrections that grow with the flange
#: position, as link-length errors make them): either test below it sets the MAP aside. On the
#: handeye-sigma study's kinematic arm it sets aside cells whose corrections show no likeness
#: between nearby stations (the MAP kept on 4 of 40 instead of 7 at 25 stations eye-in-hand, 13
#: instead of 20 eye-to-hand at 12), at the cost of 0-10 points of the MAP's share on
#: independent errors (most at 12 stations eye-in-hand, none at 100 and 300).
AUTO_STRUCTURE_P = 6.0
AUTO_STRUCTURE_P_RANGE = (0.05, 0.25)
#: ... and when that structure is not too weak to matter: the neighbour correlation above its mean
#: under independence, −1/(K−1), by at least this (``structure_excess``). With hundreds of
#: stations the test finds the faint likeness (0.04) that the fitted transforms' own error leaves
#: in independent corrections; a robot's kinematic errors show 0.07–0.85 at 300 stations.
AUTO_STRUCTURE_MIN_EXCESS = 0.05
#: ... or when the MAP and the robot-exact estimate differ by more than their σ allow: the mean
#: over the transforms' axes of (difference / its σ)² above this (:func:`estimate_disagreement`).
AUTO_DISAGREEMENT = 3.0
#: ... or when the MAP predicts left-out stations' pixels worse than the robot-exact fit (the paired
#: z of their per-station squared errors above 0: :func:`calib.handeye.validation.loo_comparison`).
#: The two predict about equally on independent errors (each held-out station carries its own
#: robot error, which neither can predict), so that alone sets a right MAP aside on a coin toss;
#: a worse prediction that is not significant (z up to AUTO_LOO_Z) is let pass when the structure
#: test finds the corrections as unstructured as independent ones are half of the time
#: (``structure_p`` ≥ AUTO_LOO_TIE_P). On the kinematic arm the ties come with less.
AUTO_LOO_Z = 2.0
AUTO_LOO_TIE_P = 0.5
#: The outcome's guard: when the estimate that "auto" keeps predicts left-out stations' pixels with
#: an rms over this many times the other estimate's, the choice contradicts the data (a warning).
AUTO_GUARD_RATIO = 1.25
#: The MAP and the error model estimated at it are iterated (:meth:`Refinement.map_fit`) at most this
#: many times, until no σ changes by more than MAP_SIGMA_TOL (relative).
MAP_REML_ITERATIONS = 8
MAP_SIGMA_TOL = 0.02


@dataclass(frozen=True)
class RefineOptions:
    """How the robot poses are treated (:func:`calib.handeye.calibrate_hand_eye`'s arguments).

    Attributes
    ----------
    robot_model : {"auto", "exact", "estimated"}
    robot_sigma : (float, float) or None
        A given robot prior (deg, mm): the "given" model, whatever ``robot_model`` says.
    pixel_sigma : float or None
        A known pixel σ (px).
    validation : bool
        Leave each station out in turn (always done when "auto" finds robot errors).
    """

    robot_model: str = "auto"
    robot_sigma: tuple | None = None
    pixel_sigma: float | None = None
    validation: bool = True

    @property
    def model_key(self) -> str:
        """The key of :data:`ROBOT_MODEL_FITS` these options choose."""
        return "given" if self.robot_sigma is not None else self.robot_model


@dataclass
class HandEyeFit:
    """The refined hand-eye calibration, under the chosen robot model (:func:`refine`).

    Attributes
    ----------
    joint : JointFit
        The estimate: X, Y, the camera, residuals, per-station poses and robot corrections.
    kind : str
        The robot model behind it: "exact", "exact+robot", "estimated" or "given"
        (:attr:`calib.handeye.HandEyeResult.robot_model`).
    uncertainty : dict
        The reported σ (:func:`calib.handeye.model.uncertainty_summary`): the joint fit's, or
        for "exact+robot" the station-cluster one.
    components : dict
        The estimated robot-pose error model (:func:`calib.handeye.uncertainty.estimate_error_model`).
    robot_exact_rms : float
        Pixel RMS of the robot-exact fit.
    loo, loo_exact : dict or None
        :func:`calib.handeye.validation.leave_one_out` of the estimate and of the robot-exact fit.
    sandwich : dict or None
        The station-cluster σ of the estimate.
    """

    joint: JointFit
    kind: str
    uncertainty: dict
    components: dict
    robot_exact_rms: float
    loo: dict | None = None
    loo_exact: dict | None = None
    sandwich: dict | None = None


@dataclass
class Refinement:
    """What every robot model starts from: the problem, its robot-exact fit, the linearisation
    there, the estimated error model and the leave-one-out folds."""

    problem: JointProblem
    options: RefineOptions
    exact: JointFit
    lin: dict
    components: dict
    folds: list
    observed: list | None

    @classmethod
    def start(cls, problem: JointProblem, options: RefineOptions) -> Refinement:
        """The robot-exact fit (a given pixel σ only scales the weights and the covariance) and the rest. When
        robot errors are found, the error model is estimated again linearised at each station's likely
        robot correction (:func:`calib.handeye.uncertainty.station_corrections`): at the reported poses
        errors of 1 deg and 10 mm per axis are far from linear, and their estimate 10-100% too large."""
        px = options.pixel_sigma
        exact = fit_joint(problem, None, px or 1.0, given_sigma=px is not None)
        lin = problem.restart(exact).linearise()
        with np.errstate(all="ignore"):
            components = estimate_error_model(lin)
            if components["lr"] > ROBOT_LR_THRESHOLD:
                components = _relinearised(problem.restart(exact), lin, components)
        K = len(problem.stations)
        folds = loo_folds(K) if K >= (3 if problem.fix_y else 4) else []
        observed = observed_poses(problem.stations, exact.sensor) if folds else None
        return cls(problem, options, exact, lin, components, folds, observed)

    def loo(self, fit: JointFit, sigma_r, sigma_px) -> dict:
        """Leave-one-out refits from ``fit`` (robot σ ``sigma_r`` integrated out, or None)."""
        return leave_one_out(self.problem, fit, sigma_r, sigma_px, self.observed, self.folds,
                             self.lin if fit is self.exact else None)

    def map_fit(self, c: dict) -> tuple:
        """The MAP of the estimated error model c, and the error model re-estimated at the MAP's solution and
        its robot corrections (:meth:`~calib.handeye.model.JointProblem.linearise`), in turn until the σ
        agree to MAP_SIGMA_TOL (Lindstrom and Bates 1990): the first estimate is linearised at the
        robot-exact fit, where large robot errors are far from linear, and falls short of them."""
        f = self.exact
        for _ in range(MAP_REML_ITERATIONS):
            f = fit_joint(self.problem.restart(f), *model_sigma_of(c), light=True)
            with np.errstate(all="ignore"):
                c_new = estimate_error_model(self.problem.restart(f).linearise(f.robot), c)
            change, c = _sigma_change(c, c_new), c_new
            if change < MAP_SIGMA_TOL:
                break
        return fit_joint(self.problem.restart(f), *model_sigma_of(c)), c


def _sigma_change(a: dict, b: dict) -> float:
    """The largest relative change (log) of the σ of two error models."""
    return max(abs(np.log(b[k] / a[k])) for k in ("pixel_sigma_px", "rotation_deg", "position_mm"))


def _relinearised(problem: JointProblem, lin: dict, c: dict) -> dict:
    """The error model estimated again linearised at each station's likely robot correction under it
    (:func:`calib.handeye.uncertainty.station_corrections`, a Gauss–Newton step of the corrections
    from the working residual each time), in turn until the σ agree to MAP_SIGMA_TOL, at most
    MAP_REML_ITERATIONS times; the calibration stays at ``problem``'s start."""
    for _ in range(MAP_REML_ITERATIONS):
        lin = problem.linearise(station_corrections(lin, c))
        c_new = estimate_error_model(lin, c)
        change, c = _sigma_change(c, c_new), c_new
        if change < MAP_SIGMA_TOL:
            break
    return c


@dataclass
class ModelChoice:
    """One robot model's estimate: the fit, its model's name, the error model, the σ it weighs
    with ((rotation deg, position mm) or None, pixel px), the leave-one-out runs it made and its
    station-cluster σ (σ summary, covariance), when it computed them."""

    fit: JointFit
    kind: str
    components: dict
    model_sigma: tuple
    loo_model: dict | None = None
    loo_exact: dict | None = None
    robust: tuple | None = None


def model_sigma_of(c: dict) -> tuple:
    """((rotation deg, position mm), pixel px) of an estimated error model."""
    return (c["rotation_deg"], c["position_mm"]), c["pixel_sigma_px"]


def _given(ref: Refinement) -> ModelChoice:
    """MAP with the robot prior; an unknown pixel σ is re-estimated from the pixel residuals of each
    fit (the first, robot-exact fit overstates it: it absorbs the robot errors)."""
    px, robot_sigma = ref.options.pixel_sigma, ref.options.robot_sigma
    sigma = px if px is not None else ref.exact.sigma_px
    fit = ref.exact
    for _ in range(1 if px is not None else 4):
        fit = fit_joint(ref.problem.restart(fit), robot_sigma, sigma)
        if px is not None or abs(fit.sigma_px / sigma - 1) < 0.02:
            break
        sigma = fit.sigma_px
    return ModelChoice(fit, "given", ref.components, (tuple(robot_sigma), sigma),
                       loo_exact=ref.loo(ref.exact, None, 1.0) if ref.folds else None)


def _exact(ref: Refinement) -> ModelChoice:
    """The robot poses taken as exact: σ from the pixels alone."""
    return ModelChoice(ref.exact, "exact", ref.components, (None, ref.exact.uncertainty["pixel_sigma_px"]))


def _auto(ref: Refinement) -> ModelChoice:
    """The robot-exact fit when no robot error is found. Else two estimates: the MAP of the estimated
    error model (station weights from the robot-pose σ), and the robot-exact one with a covariance
    robust to errors shared within a station ("exact+robot"). With independent robot errors the
    MAP is much more exact and its σ holds; with a robot's systematic (kinematic) errors its σ is
    several times too small, and the robot-exact estimate is the one that predicts from the
    poses the robot reports. :func:`map_checks` tells the two apart: the MAP is kept when it
    passes them all."""
    c = ref.components
    if c["lr"] <= ROBOT_LR_THRESHOLD:
        return _exact(ref)
    choice = ModelChoice(ref.exact, "exact+robot", c, ((c["rotation_deg"], c["position_mm"]), c["pixel_sigma_px"]))
    if not ref.folds:
        return choice
    choice.loo_exact = ref.loo(ref.exact, None, 1.0)
    choice.robust = _cluster_sigma(ref, choice)
    m, c2 = ref.map_fit(c)
    checks = map_checks(ref, m, c2, _robust_uncertainty(ref, choice, *choice.robust))
    choice.components = {**c, "auto_checks": checks}
    loo_m = ref.loo(m, *model_sigma_of(c2))
    checks.update(loo_comparison(loo_m, choice.loo_exact))
    tie = checks["loo_z"] <= AUTO_LOO_Z and checks["structure_p"] >= AUTO_LOO_TIE_P
    keep_map = (not structured(checks) and checks["disagreement"] <= AUTO_DISAGREEMENT
                and (checks["loo_z"] <= 0.0 or tie))
    # the guard: the kept estimate's held-out px rms over the other's
    ratio = checks["loo_rms_px"] / max(checks["loo_exact_rms_px"], 1e-300)
    checks["guard_ratio"] = ratio if keep_map else 1.0 / max(ratio, 1e-300)
    if keep_map:
        return ModelChoice(m, "estimated", {**c2, "auto_checks": checks}, model_sigma_of(c2), loo_m, choice.loo_exact)
    return choice


def map_checks(ref: Refinement, m: JointFit, c: dict, robust: dict) -> dict:
    """Whether the robot errors behave as the MAP's error model says (independent per station):

    - ``structure_p``: the permutation p-value of alike corrections at nearby poses
      (:func:`calib.handeye.uncertainty.correction_structure`; small for systematic errors);
    - ``trend_p``, ``trend_share``: the permutation p-value and R² of the corrections' linear
      trend in the flange position (:func:`calib.handeye.uncertainty.correction_trend`);
    - ``disagreement``: :func:`estimate_disagreement` of the MAP ``m`` against the robot-exact
      estimate with its station-cluster σ ``robust`` (under the model both estimate the same
      transforms; with systematic errors the robot-exact one converges elsewhere).

    ``"auto"`` keeps the MAP when the corrections show no structure (:func:`structured`:
    ``structure_p`` ≥ ``structure_level``, AUTO_STRUCTURE_P / K within AUTO_STRUCTURE_P_RANGE,
    or a ``structure_excess`` under AUTO_STRUCTURE_MIN_EXCESS; and ``trend_p`` ≥
    ``structure_level``), ``disagreement`` ≤
    AUTO_DISAGREEMENT and it predicts left-out stations in px no worse than the robot-exact fit,
    ``loo_z`` ≤ 0, or not significantly worse, ``loo_z`` ≤ AUTO_LOO_Z, with ``structure_p`` ≥
    AUTO_LOO_TIE_P (``loo_rms_px``, ``loo_exact_rms_px``, ``loo_z``:
    :func:`calib.handeye.validation.loo_comparison`, added by :func:`_auto` with
    ``guard_ratio``, the kept estimate's ``loo_rms_px`` over the other's).
    """
    B = [st.B for st in ref.problem.stations]
    s = correction_structure(m.robot, B, c["rotation_deg"], c["position_mm"])
    t = correction_trend(m.robot, B, c["rotation_deg"], c["position_mm"])
    K = len(ref.problem.stations)
    level = float(np.clip(AUTO_STRUCTURE_P / K, *AUTO_STRUCTURE_P_RANGE))
    return {"structure_p": s["p_value"], "structure_level": level, "neighbour_correlation": s["neighbour_correlation"],
            "structure_excess": s["neighbour_correlation"] + 1.0 / (K - 1),
            "trend_p": t["p_value"], "trend_share": t["trend_share"],
            "disagreement": estimate_disagreement(m, ref.exact, m.uncertainty, robust, ref.problem.eye_in_hand)}


def structured(checks: dict) -> bool:
    """Whether :func:`map_checks` found the corrections following the poses: ``structure_p`` below
    ``structure_level`` and ``structure_excess`` (the neighbour correlation over its mean −1/(K−1)
    for K independent corrections under the permutations) at least AUTO_STRUCTURE_MIN_EXCESS, or
    ``trend_p`` below ``structure_level`` (checks without it, from older results, count on the first)."""
    level = checks["structure_level"]
    nearby = checks["structure_p"] < level and checks["structure_excess"] >= AUTO_STRUCTURE_MIN_EXCESS
    return bool(nearby or checks.get("trend_p", 1.0) < level)


def estimate_disagreement(a: JointFit, b: JointFit, sigma_a: dict, sigma_b: dict, eye_in_hand: bool) -> float:
    """Mean over the axes of X (and Y, when estimated) of ``(a − b)² / (σ_b² − σ_a²)``: a Hausman
    test of an efficient estimate ``a`` (the MAP) against a robust one ``b`` (robot-exact), with
    the variance of their difference floored at σ_b²/4. About 1 or less when both models hold.

    ``sigma_a``, ``sigma_b``: σ summaries (``rotation_deg``, ``position_mm`` per transform name).
    """
    names = ("flange_from_camera", "world_from_mask") if eye_in_hand else ("world_from_camera", "flange_from_mask")
    t2 = []
    for name, Ta, Tb in ((names[0], a.X, b.X), (names[1], a.Y, b.Y)):
        if name not in sigma_a or name not in sigma_b:
            continue
        d = np.r_[np.degrees(rvec_from_matrix(Ta[:3, :3] @ Tb[:3, :3].T)), Ta[:3, 3] - Tb[:3, 3]]
        va = np.square(np.r_[sigma_a[name]["rotation_deg"], sigma_a[name]["position_mm"]])
        vb = np.square(np.r_[sigma_b[name]["rotation_deg"], sigma_b[name]["position_mm"]])
        t2.append(d**2 / np.maximum(np.maximum(vb - va, vb / 4), 1e-300))
    return float(np.mean(np.concatenate(t2)))


def _estimated(ref: Refinement) -> ModelChoice:
    """The MAP of the estimated error model, with the held-out check: its and the robot-exact fit's
    left-out predictions."""
    fit, c = ref.map_fit(ref.components)
    choice = ModelChoice(fit, "estimated", c, model_sigma_of(c))
    if ref.folds:
        choice.loo_model, choice.loo_exact = ref.loo(fit, *choice.model_sigma), ref.loo(ref.exact, None, 1.0)
    return choice


#: One function per robot model (RefineOptions.model_key).
ROBOT_MODEL_FITS = {"given": _given, "exact": _exact, "auto": _auto, "estimated": _estimated}


def refine(problem: JointProblem, options: RefineOptions) -> HandEyeFit:
    """Joint Levenberg–Marquardt over X, Y, intrinsics (and robot corrections) under the robot model
    of ``options``, the robot-pose error model, the leave-one-station-out validation and the
    station-cluster covariance (module docstring)."""
    ref = Refinement.start(problem, options)
    choice = ROBOT_MODEL_FITS[options.model_key](ref)
    loo, loo_exact = _validation(ref, choice)
    sandwich, cov = choice.robust if choice.robust is not None else _cluster_sigma(ref, choice)
    uncertainty = choice.fit.uncertainty
    if choice.kind == "exact+robot":
        uncertainty = _robust_uncertainty(ref, choice, sandwich, cov)
    elif choice.kind == "estimated":
        uncertainty = {**uncertainty, **_map_robot_parts(ref, choice, uncertainty)}
    return HandEyeFit(choice.fit, choice.kind, uncertainty, choice.components,
                      rms_px(np.concatenate(ref.exact.residuals)), loo, loo_exact, sandwich)


def _validation(ref: Refinement, choice: ModelChoice) -> tuple:
    """(loo, loo_exact): the leave-one-out runs of the estimate and of the robot-exact fit, reusing
    those the model made; none without folds, or without validation unless the model needs it."""
    kind = choice.kind
    if not ref.folds or not (ref.options.validation or kind in ("estimated", "exact+robot")):
        return None, None
    fold_fit = choice.loo_model if kind == "estimated" else choice.loo_exact if kind in ("exact", "exact+robot") \
        else None
    if fold_fit is None:
        fold_fit = ref.loo(choice.fit, choice.model_sigma[0], choice.model_sigma[1] if kind != "exact" else 1.0)
    return fold_fit, (choice.loo_exact if kind != "exact" else fold_fit)


def _cluster_sigma(ref: Refinement, choice: ModelChoice) -> tuple:
    """(σ summary, covariance) of the cluster-robust (sandwich) covariance of the estimate, stations
    as clusters; (None, None) without folds or when it is singular."""
    if not ref.folds:
        return None, None
    if choice.kind in ("estimated", "given"):
        (deg, mm), px = choice.model_sigma
        lin_fit = ref.problem.restart(choice.fit).linearise()
        JVJ, JVr, _, _ = scaled_blocks(lin_fit, px, np.radians(deg), mm)
    else:
        JVJ, JVr = ref.lin["JtJ"], ref.lin["Jtr"]
    try:
        with np.errstate(all="ignore"):
            cov = cluster_covariance(JVr, JVJ)
    except np.linalg.LinAlgError:  # a station without which the problem is singular
        return None, None
    if not np.all(np.isfinite(cov)):
        return None, cov
    p = ref.problem
    return uncertainty_summary(cov, ref.exact.lay, list(p.intr), p.eye_in_hand, None), cov


def _map_robot_parts(ref: Refinement, choice: ModelChoice, uncertainty: dict) -> dict:
    """``model_covariance_robot`` of the MAP: the derivatives of its covariance Σ = (Σ_k J_kᵀV_k⁻¹J_k)⁻¹
    with respect to log σ_r² and log σ_t², ``Σ P_j Σ``, ``P_j = Σ_k J_kᵀV_k⁻¹ G_kj D_j G_kjᵀ V_k⁻¹ J_k``
    (j the rotation or the position block), the first-order share of each robot variance in Σ;
    and ``kenward_roger``, what the estimated weights add to the MAP's covariance (Kenward and
    Roger 1997, eq. 5; the covariance is linear in σ², so no second-derivative term):
    ``2 Σ [Σ_ij W_ij (Q_ij − P_i Σ P_j)] Σ``, ``Q_ij = Σ_k J_kᵀV_k⁻¹V_kiV_k⁻¹V_kjV_k⁻¹J_k``, W the
    covariance of (log σ̂_r², log σ̂_t²). Nothing when the covariance is not over the fit's parameters."""
    (deg, mm), px = choice.model_sigma
    lin = ref.problem.restart(choice.fit).linearise()
    names = (uncertainty.get("covariance") or {}).get("parameters")
    if names is None or len(names) != lin["JtJ"].shape[1]:
        return {}
    W, GVG = robot_weighted_blocks(lin, px, np.radians(deg), mm)     # G_sᵀ V⁻¹ J, G_sᵀ V⁻¹ G_s per station
    JVJ, _, _, _ = scaled_blocks(lin, px, np.radians(deg), mm)
    S = equilibrated_inverse(JVJ.sum(axis=0))
    blocks = (slice(0, 3), slice(3, 6))
    P = [np.einsum("kip,kiq->pq", W[:, a], W[:, a]) for a in blocks]  # −∂(JᵀV⁻¹J)/∂ log σ_j²
    out = {"parameters": names, "rotation": (S @ P[0] @ S).tolist(), "position": (S @ P[1] @ S).tolist()}
    logc = choice.components.get("log_sigma_covariance")
    if logc is not None:
        # Kackar–Harville: the MAP's weights are estimated; Cov(log σ̂_j²) = 4 Cov(log σ̂_j)
        Wc = 4.0 * np.asarray(logc)
        inner = sum(Wc[i, j] * (np.einsum("kap,kab,kbq->pq", W[:, a], GVG[:, a][:, :, b], W[:, b]) - P[i] @ S @ P[j])
                    for i, a in enumerate(blocks) for j, b in enumerate(blocks))
        out["kenward_roger"] = (2.0 * S @ inner @ S).tolist()
    return {"model_covariance_robot": out}


def _robust_uncertainty(ref: Refinement, choice: ModelChoice, sandwich, cov) -> dict:
    """The reported σ of "exact+robot": the station-cluster one, or without it the model's
    covariance of the robot-exact estimate."""
    (deg, mm), px = choice.model_sigma
    p = ref.problem
    parts = ols_covariance_parts(ref.lin, deg, mm, px)
    model = sum(parts)
    names = ref.exact.uncertainty["covariance"]["parameters"]
    # the robot σ's share of it, for calib check's allowance of their estimation error
    robot = {"model_covariance_robot": {"parameters": names, "rotation": parts[1].tolist(),
                                        "position": parts[2].tolist()}}
    if sandwich is None:
        return {**uncertainty_summary(model, ref.exact.lay, list(p.intr), p.eye_in_hand, px), **robot}
    # the cluster matrix holds per axis, but from K stations it is near rank K - 1: a test of all
    # parameters jointly (calib check) needs the error model's full-rank one
    return {**sandwich, "pixel_sigma_px": px, "covariance": {"parameters": names, "matrix": cov.tolist()},
            "model_covariance": {"parameters": names, "matrix": model.tolist()}, **robot}

