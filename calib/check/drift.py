"""Has the cell drifted? A χ² test of a stored hand-eye calibration against new stations.

The test (docs/check.md derives it). Linearised at the stored calibration θ̂ = (X, Y,
intrinsics), the pixel residuals of new station k (predicted through the stored chain minus
observed) are

    r_k = J_k (θ̂ − θ_now) − G_k b_k − e_k,   e_k ~ N(0, σ_p² I),   b_k ~ N(0, D),

with J_k the Jacobian in θ, G_k the one in a correction b_k of the station's reported robot pose,
σ_p the calibration's pixel σ and D = diag(σ_r² I₃, σ_t² I₃) its robot-pose σ. Let
V_k = σ_p² I + G_k D G_kᵀ, H = Σ_k J_kᵀ V_k⁻¹ J_k and g = Σ_k J_kᵀ V_k⁻¹ r_k restricted to the 12
rows of X and Y. The change of (X, Y) that the new stations ask for, with the intrinsics held, is
the Gauss–Newton step Δ = −A⁻¹ g, A = H_XY,XY. When the cell has not moved, θ̂ − θ_now = ε is the
calibration's own error, Cov ε = Σ_cal (the stored covariance), independent of the new shots, so

    Cov g = A + M Σ_cal Mᵀ,   M = H_XY,:   (12 × P),

and χ² = gᵀ (Cov g)⁻¹ g = Δᵀ (Cov Δ)⁻¹ Δ ~ χ²(12): the score test of "no change", the same number
as the Wald test of Δ with Cov Δ = A⁻¹ + L Σ_cal Lᵀ (L = A⁻¹ M). It tests the rotation and
translation of both X and Y jointly. With stations that cannot separate X from Y (e.g. pure
translations) Cov g is rank deficient and the test has that rank's degrees of freedom. It is
valid only for new shots whose noise is independent of the calibration's: the images the
calibration used are already fitted by it, so their χ² is far too small.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..checks import check_array, check_transform
from ..errors import DegenerateConfigurationError, InputError
from ..handeye.model import JointProblem, Station
from ..handeye.sensor import CameraSensor
from ..handeye.uncertainty import robot_weighted_blocks, scaled_blocks
from ..transforms import invert_transform, make_transform, matrix_from_rvec, rotation_angle_deg
from .stored import StoredCalibration

#: Fewest new stations a check takes.
MIN_CHECK_STATIONS = 3
#: The default confidence of the test.
DEFAULT_CONFIDENCE = 0.99
#: The new stations' pixel noise over this multiple of the calibration's is warned about.
NOISE_RATIO_WARNING = 1.5
#: Measured false alarms at 99% of checks of a robot-exact calibration with a station-cluster σ
#: (robot_model "exact+robot") on simulated cells with independent robot errors (docs/validation/check.md).
EXACT_ROBOT_FALSE_ALARMS = "1-2%"
#: Parts of the cell by mount (True: eye-in-hand): what X and Y moving means.
PARTS = {True: ("the camera on the flange", "the mask or the robot base"),
         False: ("the camera or the robot base", "the mask on the flange")}


@dataclass
class DriftCheck:
    """Outcome of :func:`check_drift`.

    Attributes
    ----------
    verdict : str
        "pass" (the new stations agree with the calibration) or "drift".
    chi2, dof, p_value, confidence, threshold : float, int, float, float, float
        The test statistic, its degrees of freedom, its p value, the confidence and the quantile
        of the reference it is compared with: χ²(dof), or, when the calibration estimated the
        robot-pose σ, the statistic's distribution averaged over the true σ (:func:`_scale_nodes`).
    rotation_deg, position_mm : float
        The estimated change at the camera: rms over the new stations of the rotation of
        camera_from_mask and of the move of the camera centre in the mask frame.
    work_point_mm : float or None
        The estimated change of the work point as located through the calibration.
    moved : str
        "none", "camera" (X moved), "mask" (Y moved), "both" or "unresolved".
    parts : dict
        Per transform (X's and Y's name): estimated change ``rotation_deg`` (3,) and
        ``position_mm`` (3,) (left increments), ``angle_deg``, ``shift_mm``, and the Wald test of
        that part alone, ``chi2`` and ``p_value`` (6 dof; None when X and Y are not separable).
    per_station : list of dict
        ``name``, ``n_points``, ``rms_px`` and ``max_px`` (through the stored calibration) and the
        camera move that station alone implies, ``shift_mm`` and ``turn_deg``.
    warnings : list of str
    effective_dof : float
        Satterthwaite's ν for the estimated robot σ's own spread (:func:`effective_dof`): a summary
        of how much that spread widens the reference (the F(dof, ν) it would be to two moments);
        infinite (the χ² reference) without robot errors.
    """

    verdict: str
    chi2: float
    dof: int
    p_value: float
    confidence: float
    threshold: float
    rotation_deg: float
    position_mm: float
    work_point_mm: float | None
    moved: str
    parts: dict
    per_station: list
    eye_in_hand: bool = True
    warnings: list = field(default_factory=list)
    effective_dof: float = float("inf")

    def to_dict(self) -> dict:
        """The JSON ``check`` mapping."""
        return {"verdict": self.verdict, "chi2": self.chi2, "dof": self.dof, "p_value": self.p_value,
                "confidence": self.confidence, "threshold": self.threshold, "rotation_deg": self.rotation_deg,
                "position_mm": self.position_mm, "work_point_mm": self.work_point_mm, "moved": self.moved,
                "parts": self.parts, "per_station": self.per_station, "warnings": list(self.warnings),
                "effective_dof": self.effective_dof if np.isfinite(self.effective_dof) else None}

    def summary(self) -> str:
        """The verdict, the change at the camera and the work point, which part moved, per station."""
        head = "PASS: the cell matches the calibration" if self.verdict == "pass" else \
            "DRIFT: the cell no longer matches the calibration"
        ref = "" if not np.isfinite(self.effective_dof) else \
            f", reference widened for the estimated robot sigma (effective dof {self.effective_dof:.0f})"
        lines = [f"{head} (chi2 {self.chi2:.2f} on {self.dof} dof, p = {self.p_value:.3g}; "
                 f"threshold {self.threshold:.2f} at {100 * self.confidence:g}% confidence{ref})",
                 f"estimated change at the camera: {self.position_mm:.3f} mm, {self.rotation_deg:.4f} deg "
                 "(rms over the new stations)"]
        if self.work_point_mm is not None:
            lines.append(f"estimated change at the work point: {self.work_point_mm:.3f} mm")
        if self.verdict == "drift":
            lines.append(_moved_sentence(self.moved, self.eye_in_hand))
        for name, p in (self.parts.items() if self.dof == 12 else ()):
            test = "" if p["chi2"] is None else f" (alone: chi2 {p['chi2']:.2f} on 6 dof, p = {p['p_value']:.3g})"
            lines.append(f"  {name}: moved {p['shift_mm']:.3f} mm, turned {p['angle_deg']:.4f} deg{test}")
        lines.append("station  rms px  max px  points  camera shift mm  turn deg  name")
        for k, s in enumerate(self.per_station):
            lines.append(f"{k:7d} {s['rms_px']:7.3f} {s['max_px']:7.3f} {s['n_points']:7d} {s['shift_mm']:16.3f} "
                         f"{s['turn_deg']:9.4f}  {s['name']}")
        return "\n".join(lines)


def _moved_sentence(moved: str, eye_in_hand: bool) -> str:
    x_part, y_part = PARTS[eye_in_hand]
    return {"camera": f"what moved: {x_part}", "mask": f"what moved: {y_part}",
            "both": f"what moved: both {x_part} and {y_part}",
            "unresolved": "what moved: the new stations cannot tell the camera from the mask (give stations that "
                          "turn the flange about different axes)",
            "none": "what moved: nothing significant on its own"}[moved]


def new_stations(cal: StoredCalibration, world_from_flange, views, names=None) -> list:
    """The new stations (:class:`calib.handeye.model.Station`), checked: one robot pose per view,
    at least MIN_CHECK_STATIONS of them, 4 points each."""
    B, V = list(world_from_flange), list(views)
    if len(B) != len(V):
        raise InputError(f"Expected one world_from_flange per view, got {len(B)} poses and {len(V)} views")
    if len(V) < MIN_CHECK_STATIONS:
        raise DegenerateConfigurationError(f"a check needs at least {MIN_CHECK_STATIONS} new stations, got {len(V)}")
    names = [f"#{k}" for k in range(len(V))] if names is None else [str(n) for n in names]
    out = []
    for k, (T, (p, uv)) in enumerate(zip(B, V)):
        T = check_transform(T, f"world_from_flange[{k}]")
        p, uv = check_array(p, f"views[{k}] points_mask", (None, 3)), check_array(uv, f"views[{k}] pixels", (None, 2))
        if len(p) != len(uv) or len(p) < 4:
            raise InputError(f"views[{k}] ({names[k]}): {len(p)} mask points and {len(uv)} pixels (4 or more each)")
        out.append(Station(names[k], p, uv, T, invert_transform(T) if cal.eye_in_hand else T, cal.eye_in_hand))
    return out


def _score_test(g: np.ndarray, cov: np.ndarray) -> tuple:
    """(gᵀ cov⁺ g, rank) on the equilibrated matrix (rank at 1e-10 of the largest eigenvalue)."""
    d = 1.0 / np.sqrt(np.maximum(np.diag(cov), 1e-300))
    w, V = np.linalg.eigh(cov * np.outer(d, d))
    keep = w > w.max() * 1e-10
    z = V[:, keep].T @ (d * g)
    return float(np.sum(z**2 / w[keep])), int(keep.sum())


def _inverse(A: np.ndarray, rank: int) -> np.ndarray:
    """Pseudo-inverse of a symmetric positive semi-definite matrix on its ``rank`` largest
    equilibrated eigenvalues: the minimum-norm change when the stations see fewer than 12
    directions (the rest is what they cannot tell apart)."""
    d = 1.0 / np.sqrt(np.maximum(np.diag(A), 1e-300))
    w, V = np.linalg.eigh(A * np.outer(d, d))
    V, w = V[:, -rank:], w[-rank:]
    return (V / w) @ V.T * np.outer(d, d)


def increment(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    """T (4, 4) moved by the left increment d = (ω rad, τ mm): ``R = Exp(ω) R``, ``t = t + τ``."""
    return make_transform(matrix_from_rvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:6])


def check_drift(cal: StoredCalibration, world_from_flange, views, *, confidence: float = DEFAULT_CONFIDENCE,
                names=None, work_point=None) -> DriftCheck:
    """Test whether new stations agree with a stored calibration (module docstring).

    Parameters
    ----------
    cal : StoredCalibration
        :func:`calib.check.load_calibration`.
    world_from_flange : sequence of ndarray (4, 4)
        The robot's reported pose at each new station, mm.
    views : sequence of (ndarray (N, 3), ndarray (N, 2))
        Each station's detected mask points (mask frame, mm) and their pixels.
    confidence : float
        Of the test, in (0, 1); default 0.99 (a 1% false-alarm rate on an untouched cell).
    names : sequence of str, optional
    work_point : ndarray (3,), optional
        In the flange frame (eye-in-hand) or the world frame (eye-to-hand), mm.

    Returns
    -------
    DriftCheck
    """
    if not 0.0 < confidence < 1.0:
        raise InputError(f"confidence must be between 0 and 1, got {confidence!r}")
    stations = new_stations(cal, world_from_flange, views, names)
    lin = JointProblem(stations, CameraSensor(cal.camera), cal.X, cal.Y, False, cal.intrinsics).linearise()
    JVJ, JVr, rVr, A, cov_g = _score_covariance(cal, lin)
    g = JVr.sum(axis=0)[:12]
    stat, dof = _score_test(g, cov_g)
    M = JVJ.sum(axis=0)[:12, :]
    nu = effective_dof(cal, lin, M, cov_g, dof)
    p_value, threshold = _reference(stat, dof, confidence, _scale_nodes(cal, lin, M, cov_g, dof))
    Ai = _inverse(A, dof)
    delta = -Ai @ g
    cov_delta = Ai @ cov_g @ Ai
    parts, moved = _parts(cal, delta, cov_delta, dof, confidence, stat > threshold)
    rot, pos = _camera_change(cal, stations, delta)
    wp, warnings = None, []
    if dof < 12:
        warnings.append(f"the new stations see only {dof} of the 12 directions of a change of the camera and the "
                        "mask (their flange rotations are too alike): the test covers those, but cannot say which "
                        "part moved nor the change at the work point; add stations turned about other axes")
    elif work_point is not None:
        p = np.asarray(work_point, dtype=float)
        wp = float(np.linalg.norm(increment(cal.X, delta[:6]) @ invert_transform(cal.X) @ np.r_[p, 1.0] - np.r_[p, 1]))
    warnings += _fit_warnings(cal, lin, rVr, g, delta, dof)
    return DriftCheck("drift" if stat > threshold else "pass", stat, dof, p_value, confidence, threshold, rot, pos,
                      wp, moved, parts, _per_station(stations, lin, JVJ, JVr), cal.eye_in_hand, warnings, nu)


def _fit_warnings(cal: StoredCalibration, lin, rVr, g, delta, dof) -> list:
    """The warnings on the calibration's robot model and on the new stations' fit after the change Δ."""
    out = []
    if cal.robot_model == "exact+robot":
        out.append("the calibration took the robot poses as exact with robot errors beside them (robot model "
                   "exact+robot): calib handeye chooses it where the robot-exact estimate is further off than its "
                   f"covariance says, so an untouched cell is called drifted more often ({EXACT_ROBOT_FALSE_ALARMS} at "
                   "99% on simulated cells) than 1 - confidence")
    n = float(lin["n"].sum())
    ratio = np.sqrt(max(float(rVr.sum()) + float(g @ delta), 0.0) / max(n - dof, 1.0))
    if ratio > NOISE_RATIO_WARNING:
        out.append(f"the new stations fit {ratio:.2g}x worse than the calibration's pixel noise even after the "
                   "best rigid change: either their detection is noisier (then the test calls drift on noise) "
                   "or the cell changed in a way a move of the camera or the mask does not explain")
    return out


def _score_covariance(cal: StoredCalibration, lin) -> tuple:
    """(JᵀV⁻¹J (K,P,P), JᵀV⁻¹r (K,P), rᵀV⁻¹r (K,), A (12,12), Cov g (12,12)) at the calibration's σ."""
    sr, st = np.radians(max(cal.robot_sigma[0], 0.0)), max(cal.robot_sigma[1], 0.0)
    JVJ, JVr, rVr, _ = scaled_blocks(lin, cal.pixel_sigma_px, sr, st)
    H = JVJ.sum(axis=0)
    M = H[:12, :]
    return JVJ, JVr, rVr, H[:12, :12], H[:12, :12] + M @ _stored_covariance(cal) @ M.T


def _stored_covariance(cal: StoredCalibration) -> np.ndarray:
    """Σ_cal: the stored covariance, with Kenward–Roger's addition when stored."""
    return cal.covariance if cal.covariance_adjustment is None else cal.covariance + cal.covariance_adjustment


def score_covariance_derivatives(cal: StoredCalibration, lin, M: np.ndarray) -> np.ndarray:
    """∂ Cov g / ∂ log σ_j² (2, 12, 12), j = robot rotation, position, the weights V̂_k held.

    g = Σ_k J_kᵀ V̂_k⁻¹ r_k is computed with the calibration's σ̂ (V̂_k), so with the true σ its
    covariance is ``C = Σ_k J_kᵀ V̂_k⁻¹ V_k V̂_k⁻¹ J_k + M Σ_cal(σ) Mᵀ``: at σ = σ̂ its derivative is
    ``Σ_k W_k[j]ᵀ W_k[j] + M ∂Σ_cal/∂ log σ_j² Mᵀ`` (M (12, P) = Σ_k J_XYᵀ V̂_k⁻¹ J_k; W_k of
    :func:`calib.handeye.uncertainty.robot_weighted_blocks`, X and Y columns; the second term from
    the calibration's stored robot parts, each proportional to its σ_j²)."""
    sr, st = np.radians(max(cal.robot_sigma[0], 0.0)), max(cal.robot_sigma[1], 0.0)
    W, _ = robot_weighted_blocks(lin, cal.pixel_sigma_px, sr, st)
    out = []
    for j, rows in enumerate((slice(0, 3), slice(3, 6))):
        Wj = W[:, rows, :12]
        D = np.einsum("kip,kiq->pq", Wj, Wj)
        out.append(D + M @ cal.covariance_robot[j] @ M.T)
    return np.array(out)


def effective_dof(cal: StoredCalibration, lin, M: np.ndarray, cov_g: np.ndarray, dof: int) -> float:
    """Satterthwaite's denominator degrees of freedom ν of the test (docs/check.md), reported: to two
    moments the statistic over ``dof`` is F(dof, ν) rather than χ²(dof)/dof, for the spread of the
    estimated robot variances (the test's reference is :func:`_scale_nodes`' average).

    With s = (log σ_r², log σ_t²) and Cov ŝ = 4 Cov(log σ̂) (REML, stored by the calibration), the
    scale u = tr(Ĉ⁻¹ C)/dof of the true Cov g, C, against the one the test uses, Ĉ, has
    ``∂u/∂s_j = tr(Ĉ⁻¹ ∂C/∂s_j)/dof`` (:func:`score_covariance_derivatives`), and ν = 2 / Var u.
    Infinite (χ²) when the calibration stored no robot σ uncertainty or no robot parts of its
    covariance (it found no robot errors, or an older result)."""
    if cal.robot_log_covariance is None or cal.covariance_robot is None:
        return float("inf")
    P = _inverse(cov_g, dof)
    d = np.array([np.sum(P * D) / dof for D in score_covariance_derivatives(cal, lin, M)])
    var_u = float(d @ (4.0 * cal.robot_log_covariance) @ d)
    return 2.0 / var_u if var_u > 0 else float("inf")


#: Gauss–Hermite nodes per robot variance in the reference's average over the true σ (:func:`_scale_nodes`),
#: and the largest |log σ² − log σ̂²| taken there.
_REFERENCE_NODES = 12
_REFERENCE_LOG_RANGE = 5.0


def _psd(E: np.ndarray) -> np.ndarray:
    """The symmetric positive semi-definite part of E (its negative eigenvalues, rounding, set to 0)."""
    w, V = np.linalg.eigh((E + E.T) / 2.0)
    return (V * np.maximum(w, 0.0)) @ V.T


def _scale_nodes(cal: StoredCalibration, lin, M: np.ndarray, cov_g: np.ndarray, dof: int) -> tuple | None:
    """The reference's average over the true robot variances (docs/check.md): (weights (n,), λ (n, dof)),
    or None without robot σ uncertainty (then χ²(dof)).

    Cov g is linear in σ_r², σ_t²: ``C(s) = Ĉ + Σ_j (exp(s_j − ŝ_j) − 1) D_j`` exactly (D_j of
    :func:`score_covariance_derivatives`; s = log σ², the weights held at ŝ), so with Z (12, dof),
    ``Zᵀ Ĉ Z = I``, the statistic |Zᵀg|² is Σ_i λ_i χ²₁ with λ the eigenvalues of
    ``I + Σ_j (exp(x_j) − 1) Zᵀ D_j Z`` at x = s − ŝ. x is taken as N(w/2, W), W = 4 Cov log σ̂
    (REML), w its diagonal (σ̂² is unbiased, so log σ̂² is low by half its variance), and integrated
    by Gauss–Hermite quadrature, _REFERENCE_NODES per dimension. Only for a
    calibration whose covariance carries the robot errors (its robot parts stored: the MAP or
    the robot-exact estimate with robot errors); one that found none keeps χ²."""
    if cal.robot_log_covariance is None or cal.covariance_robot is None:
        return None
    d = 1.0 / np.sqrt(np.maximum(np.diag(cov_g), 1e-300))
    w, V = np.linalg.eigh(cov_g * np.outer(d, d))
    Z = d[:, None] * V[:, -dof:] / np.sqrt(w[-dof:])
    E = np.array([_psd(Z.T @ D @ Z) for D in score_covariance_derivatives(cal, lin, M)])
    u, hw = np.polynomial.hermite.hermgauss(_REFERENCE_NODES)
    ww, vv = np.linalg.eigh(4.0 * cal.robot_log_covariance)
    L = vv * np.sqrt(np.maximum(ww, 0.0))
    grid = np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)
    weights = np.outer(hw, hw).ravel() / np.pi
    # (n, 2): s − ŝ at each node, within ±_REFERENCE_LOG_RANGE (a flat REML, robot σ at its bound)
    centre = np.diag(4.0 * cal.robot_log_covariance) / 2.0
    x = np.clip(np.sqrt(2.0) * grid @ L.T + centre, -_REFERENCE_LOG_RANGE, _REFERENCE_LOG_RANGE)
    keep = weights > 1e-12 * weights.max()
    C = np.eye(dof) + np.einsum("nj,jab->nab", np.expm1(x[keep]), E)
    return weights[keep] / weights[keep].sum(), np.linalg.eigvalsh(C)


def _sf(t: float, nodes: tuple) -> float:
    """P(Σ_i λ_i χ²₁ ≥ t) averaged over the nodes, each sum by Pearson's three-moment χ²
    (``a χ²_b + c`` with the sum's first three cumulants; Imhof 1961)."""
    from scipy.stats import chi2 as chi2_dist

    weights, lam = nodes
    k1, k2, k3 = lam.sum(axis=1), 2.0 * np.sum(lam**2, axis=1), 8.0 * np.sum(lam**3, axis=1)
    a, b = k3 / (4.0 * k2), 8.0 * k2**3 / k3**2
    return float(weights @ chi2_dist.sf((t - (k1 - a * b)) / a, b))


def _reference(stat: float, dof: int, confidence: float, nodes: tuple | None) -> tuple:
    """(p value, threshold on the statistic) under χ²(dof), or the average of :func:`_scale_nodes`."""
    from scipy.optimize import brentq
    from scipy.stats import chi2 as chi2_dist

    if nodes is None:
        return float(chi2_dist.sf(stat, dof)), float(chi2_dist.ppf(confidence, dof))
    lo = hi = float(chi2_dist.ppf(confidence, dof))
    while _sf(lo, nodes) < 1.0 - confidence:
        lo /= 2.0
    while _sf(hi, nodes) > 1.0 - confidence:
        hi *= 2.0
    threshold = brentq(lambda t: _sf(t, nodes) - (1.0 - confidence), lo, hi, xtol=1e-10, rtol=1e-12)
    return _sf(stat, nodes), float(threshold)


def _parts(cal, delta, cov_delta, dof, confidence, drifted) -> tuple:
    """(parts mapping, moved) from the joint change Δ (12,) and its covariance (DriftCheck.parts)."""
    from scipy.stats import chi2 as chi2_dist

    separable = dof == 12
    parts, significant = {}, []
    for name, s in zip(cal.names, (slice(0, 6), slice(6, 12))):
        d = delta[s]
        c2 = p = None
        if separable:
            c2 = _score_test(d, cov_delta[s, s])[0]
            p = float(chi2_dist.sf(c2, 6))
            significant.append(p < 1.0 - confidence)
        parts[name] = {"rotation_deg": np.degrees(d[:3]).tolist(), "position_mm": d[3:].tolist(),
                       "angle_deg": float(np.degrees(np.linalg.norm(d[:3]))), "shift_mm": float(np.linalg.norm(d[3:])),
                       "chi2": c2, "p_value": p}
    if not drifted:
        return parts, "none"
    if not separable or not any(significant):
        return parts, "unresolved"
    return parts, "both" if all(significant) else ("camera" if significant[0] else "mask")


def _camera_change(cal, stations, delta) -> tuple:
    """rms (rotation deg, camera-centre move mm) of camera_from_mask at the stations for the change Δ."""
    X1, Y1 = increment(cal.X, delta[:6]), increment(cal.Y, delta[6:12])
    rot, pos = [], []
    for s in stations:
        C0 = invert_transform(cal.X) @ s.A @ cal.Y
        C1 = invert_transform(X1) @ s.A @ Y1
        rot.append(rotation_angle_deg(C0[:3, :3], C1[:3, :3]))
        pos.append(np.linalg.norm(invert_transform(C0)[:3, 3] - invert_transform(C1)[:3, 3]))
    return float(np.sqrt(np.mean(np.square(rot)))), float(np.sqrt(np.mean(np.square(pos))))


def _per_station(stations, lin, JVJ, JVr) -> list:
    """DriftCheck.per_station: each station's pixels through the stored chain and the camera move
    (X's change, intrinsics and mask held) that station alone implies."""
    out = []
    for k, s in enumerate(stations):
        r = lin["r"][k].reshape(-1, 2)
        d = -np.linalg.solve(JVJ[k][:6, :6], JVr[k][:6])
        out.append({"name": s.name, "n_points": len(r), "rms_px": float(np.sqrt(np.mean(np.sum(r**2, axis=1)))),
                    "max_px": float(np.linalg.norm(r, axis=1).max()), "shift_mm": float(np.linalg.norm(d[3:])),
                    "turn_deg": float(np.degrees(np.linalg.norm(d[:3])))})
    return out
