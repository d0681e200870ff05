"""The robot-pose error model estimated from the data (REML), and the cluster-robust
(sandwich) covariance with the stations as clusters (:func:`calib.lsq.cluster_covariance`).
"""

from __future__ import annotations

import numpy as np

from ..lsq import cluster_covariance, equilibrated_inverse

__all__ = ["cluster_covariance", "estimate_error_model", "ols_covariance", "ols_covariance_parts", "profiled_reml",
           "reml_terms", "robot_weighted_blocks", "scaled_blocks", "whitening", "pose_distances",
           "correction_structure", "correction_trend", "station_corrections", "SIGMA_BOUNDS",
           "ROBOT_LR_THRESHOLD"]

# --- the robot-pose error model, estimated from the data ------------------------------------
#
# Linearised at a fit, station k's pixel residuals r_k (2N_k,) are
#     r_k = J_k δθ + G_k b_k + e_k,   e_k ~ N(0, σ_p² I),   b_k ~ N(0, D),  D = diag(σ_r² I₃, σ_t² I₃)
# with J_k the Jacobian in the calibration's parameters θ (X, Y, intrinsics) and G_k the
# Jacobian in a correction b_k of the station's reported robot pose (a rotation about the base
# axes, rad, and a translation, mm). So r_k ~ N(J_k δθ, V_k), V_k = σ_p² I + G_k D G_kᵀ: the
# variance components (σ_p, σ_r, σ_t) are estimated by restricted (marginal) maximum
# likelihood, REML, which integrates δθ out as well. With Woodbury's identity every term is a
# sum over stations of 6×6 and P×P products, so the estimate costs nothing next to one fit.
# The blocks (``lin`` below) are :meth:`calib.handeye.model.JointProblem.linearise`'s.


def whitening(lin, sigma_px, deg, mm) -> list:
    """Per station (U, c) with ``V_k^(-1/2) r = (r + U (c ⊙ Uᵀ r)) / σ_p``, ``V_k = σ_p² I + G_k D G_kᵀ``.

    From the thin SVD ``G_k D^(1/2) = U S Wᵀ``: ``V_k = σ_p² (I − U Uᵀ) + U (σ_p² + S²) Uᵀ``, so
    ``c = σ_p (σ_p² + S²)^(-1/2) − 1``, applied on top of the plain 1/σ_p weighting.
    """
    d = np.r_[np.full(3, np.radians(deg)), np.full(3, mm)]
    out = []
    for G in lin["G"]:
        U, S, _ = np.linalg.svd(G * d, full_matrices=False)
        out.append((U, sigma_px / np.sqrt(sigma_px**2 + S**2) - 1.0))
    return out


def scaled_blocks(lin, sigma_px, sigma_rad, sigma_mm):
    """Per-station V_k⁻¹ products: JᵀV⁻¹J (K,P,P), JᵀV⁻¹r (K,P), rᵀV⁻¹r (K,), log|V_k| (K,)."""
    sp = sigma_px**2
    d = np.r_[np.full(3, sigma_rad), np.full(3, sigma_mm)]
    GtG = lin["GtG"] * np.outer(d, d)
    GtJ, Gtr = lin["GtJ"] * d[:, None], lin["Gtr"] * d
    C = np.eye(6) + GtG / sp                                    # I + Gsᵀ Gs / σ_p²
    Ci = np.linalg.inv(C)
    CiGJ, CiGr = Ci @ GtJ, np.einsum("kij,kj->ki", Ci, Gtr)
    JVJ = (lin["JtJ"] - np.einsum("kip,kiq->kpq", GtJ, CiGJ) / sp) / sp
    JVr = (lin["Jtr"] - np.einsum("kip,ki->kp", GtJ, CiGr) / sp) / sp
    rVr = (lin["rtr"] - np.einsum("ki,ki->k", Gtr, CiGr) / sp) / sp
    logdet = lin["n"] * np.log(sp) + np.linalg.slogdet(C)[1]
    return JVJ, JVr, rVr, logdet


def robot_weighted_blocks(lin, sigma_px, sigma_rad, sigma_mm) -> tuple:
    """Per station ``W_k = G_sᵀ V_k⁻¹ J_k`` (K, 6, P) and ``G_sᵀ V_k⁻¹ G_s`` (K, 6, 6), with
    ``G_s = G_k D^(1/2)`` (the robot Jacobian scaled by σ_r, σ_t) and ``V_k = σ_p² I + G_s G_sᵀ``.

    ``V_kj = G_s,j G_s,jᵀ`` (j: the rotation rows 0:3 or the position rows 3:6 of G_s) is the
    derivative of V_k with respect to log σ_j², so ``Σ_k J_kᵀ V_k⁻¹ V_kj V_k⁻¹ J_k`` is
    ``Σ_k W_k[j]ᵀ W_k[j]``: the robot variance's share in a score's covariance.
    """
    sp = sigma_px**2
    d = np.r_[np.full(3, sigma_rad), np.full(3, sigma_mm)]
    GtG, GtJ = lin["GtG"] * np.outer(d, d), lin["GtJ"] * d[:, None]
    Ci = np.linalg.inv(np.eye(6) + GtG / sp)
    return (GtJ - GtG @ Ci @ GtJ / sp) / sp, (GtG - GtG @ Ci @ GtG / sp) / sp


def _reml(lin, sigma_px, sigma_rad, sigma_mm) -> float:
    """−2 log restricted likelihood of the variance components (up to a constant)."""
    JVJ, JVr, rVr, logdet = scaled_blocks(lin, sigma_px, sigma_rad, sigma_mm)
    H, b = JVJ.sum(axis=0), JVr.sum(axis=0)
    d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H * np.outer(d, d)
    sign, logdet_H = np.linalg.slogdet(Hs)
    if sign <= 0:
        return np.inf
    quad = float(b @ (d * np.linalg.solve(Hs, d * b)))
    return float(logdet.sum() + logdet_H - 2 * np.log(d).sum() + rVr.sum() - quad)


#: Bounds of the estimated components: pixel σ (px), robot rotation σ (deg), robot position σ (mm).
SIGMA_BOUNDS = {"px": (1e-4, 1e3), "deg": (1e-5, 5.0), "mm": (1e-4, 100.0)}
#: The robot components count as present when they lower −2 log L (REML) by more than this
#: (a likelihood-ratio test; about p < 0.002 for the boundary mixture of χ²₁ and χ²₂).
ROBOT_LR_THRESHOLD = 10.0


def reml_terms(lin) -> dict:
    """The sums and stacked blocks of ``lin`` that :func:`profiled_reml` needs, once per fit:
    ``GtG`` (K, 6, 6), ``rhs`` (K, 6, P + 1) = [GᵀJ | Gᵀr], ``JtJ`` (P, P), ``Jtr`` (P,), ``rtr``,
    ``n`` (pixel coordinates)."""
    return {"GtG": lin["GtG"], "rhs": np.concatenate([lin["GtJ"], lin["Gtr"][:, :, None]], axis=2),
            "JtJ": lin["JtJ"].sum(axis=0), "Jtr": lin["Jtr"].sum(axis=0), "rtr": float(lin["rtr"].sum()),
            "n": float(lin["n"].sum())}


def profiled_reml(lin, ratio_rad: float, ratio_mm: float, terms: dict | None = None) -> tuple:
    """−2 log restricted likelihood minimised over σ_p in closed form, at fixed robot-to-pixel ratios.

    With ``V_k = σ_p² W_k``, ``W_k = I + G_k Λ G_kᵀ``, ``Λ = diag(ρ_r² I₃, ρ_t² I₃)``
    (``ρ_r = σ_r / σ_p`` rad/px, ``ρ_t = σ_t / σ_p`` mm/px, both > 0), the criterion of
    :func:`_reml` is ``(n − p) log σ_p² + Σ_k log|W_k| + log|Jᵀ W⁻¹ J| + Q / σ_p²`` with
    ``Q = rᵀW⁻¹r − (JᵀW⁻¹r)ᵀ (JᵀW⁻¹J)⁻¹ (JᵀW⁻¹r)``; so ``σ_p² = Q / (n − p)`` exactly, and
    the criterion there is ``(n − p)(log σ_p² + 1) + Σ_k log|W_k| + log|JᵀW⁻¹J|``, the same
    number :func:`_reml` gives at that σ_p. By Woodbury, ``GᵀW⁻¹`` terms come from
    ``M_k = Λ⁻¹ + G_kᵀG_k`` (6 × 6, one batched Cholesky factor): ``JᵀW⁻¹J = JᵀJ − Σ_k
    (G_kᵀJ_k)ᵀ M_k⁻¹ (G_kᵀJ_k)`` and ``log|W_k| = log|M_k| + log|Λ|``.

    Parameters
    ----------
    lin : dict
        :meth:`~calib.handeye.model.JointProblem.linearise` blocks.
    ratio_rad, ratio_mm : float
        ρ_r (rad per px) and ρ_t (mm per px).
    terms : dict, optional
        :func:`reml_terms` of ``lin``, when the caller evaluates many ratios.

    Returns
    -------
    value : float
        The profiled criterion (inf when a matrix is not positive definite or Q ≤ 0).
    sigma_px : float
        The σ_p (px) that attains it (NaN with an infinite value).
    """
    t = reml_terms(lin) if terms is None else terms
    d2 = np.r_[np.full(3, ratio_rad), np.full(3, ratio_mm)] ** 2
    try:
        L = np.linalg.cholesky(t["GtG"] + np.diag(1.0 / d2))              # M_k = Λ⁻¹ + GᵀG, (K, 6, 6)
    except np.linalg.LinAlgError:
        return np.inf, np.nan
    Z = np.linalg.inv(L) @ t["rhs"]                                        # L_k⁻¹ [GᵀJ | Gᵀr]
    m = Z.shape[2]
    S = Z.reshape(-1, m).T @ Z.reshape(-1, m)                              # Σ_k [GᵀJ | Gᵀr]ᵀ M_k⁻¹ [GᵀJ | Gᵀr]
    H, b = t["JtJ"] - S[:-1, :-1], t["Jtr"] - S[:-1, -1]
    rWr = t["rtr"] - S[-1, -1]
    logdet_w = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum() + len(L) * np.log(d2).sum()
    dsc = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H * np.outer(dsc, dsc)
    sign, logdet_h = np.linalg.slogdet(Hs)
    dof = t["n"] - len(H)
    if sign <= 0 or dof <= 0:
        return np.inf, np.nan
    Q = rWr - float(b @ (dsc * np.linalg.solve(Hs, dsc * b)))
    if not Q > 0:
        return np.inf, np.nan
    sp = Q / dof
    return float(dof * (np.log(sp) + 1.0) + logdet_w + logdet_h - 2 * np.log(dsc).sum()), float(np.sqrt(sp))


def estimate_error_model(lin, start: dict | None = None) -> dict:
    """REML estimate of (σ_p px, σ_r deg, σ_t mm) from :meth:`~calib.handeye.model.JointProblem.linearise` blocks.

    σ_p is profiled out in closed form (:func:`profiled_reml`), so the search is over the two
    ratios σ_r/σ_p and σ_t/σ_p only (log scale, Nelder–Mead from the best of a grid of
    RATIO_GRID_DEG_PER_PX × RATIO_GRID_MM_PER_PX): from the lower bounds of SIGMA_BOUNDS over the
    pixel-only model's σ_p (that model, the null, is the criterion there) up to the upper bounds
    over the pixel σ's lower bound; the reported σ are clipped to SIGMA_BOUNDS.

    The upper ratios are not taken at the pixel-only model's σ_p: with robot errors that σ_p
    holds them (tens of px against a pixel noise of tenths), and bounds taken there cut a robot
    error of 0.5 deg / 5 mm per axis down to a tenth of it.

    ``start``: an error model (a dict as returned) near this one, e.g. from the same data linearised
    elsewhere: the search starts at its ratios instead of the grid's best.

    Returns ``pixel_sigma_px``, ``rotation_deg``, ``position_mm``, ``lr`` (the drop of −2 log L
    against the pixel-only model), ``pixel_only_sigma_px`` (σ_p of that model) and
    ``log_sigma_covariance`` (:func:`_log_sigma_covariance`).
    """
    from scipy.optimize import minimize

    lo = np.log([SIGMA_BOUNDS[k][0] for k in ("px", "deg", "mm")])
    hi = np.log([SIGMA_BOUNDS[k][1] for k in ("px", "deg", "mm")])
    # the robot σ per pixel σ on a log scale, rotation in deg (converted to rad per evaluation)
    terms = reml_terms(lin)
    with np.errstate(all="ignore"):
        _, sp0 = profiled_reml(lin, np.radians(np.exp(lo[1])), np.exp(lo[2]), terms)
    if not np.isfinite(sp0):
        raise np.linalg.LinAlgError("the pixel-only model has no finite REML estimate")
    sp0 = float(np.clip(sp0, np.exp(lo[0]), np.exp(hi[0])))
    zlo, zhi = lo[1:] - np.log(sp0), hi[1:] - lo[0]

    def profiled(z):
        z = np.clip(z, zlo, zhi)
        with np.errstate(all="ignore"):
            return profiled_reml(lin, np.radians(np.exp(z[0])), np.exp(z[1]), terms)

    def cost(z):
        v = profiled(z)[0]
        return v if np.isfinite(v) else 1e300

    null_value, null_px = profiled(zlo)  # the pixel-only model
    null = null_value if np.isfinite(null_value) else 1e300
    if start is None:
        z0 = min((np.log([r, m]) for r in RATIO_GRID_DEG_PER_PX for m in RATIO_GRID_MM_PER_PX), key=cost)
    else:
        z0 = np.clip(np.log([start["rotation_deg"], start["position_mm"]]) - np.log(start["pixel_sigma_px"]), zlo, zhi)
    best = minimize(cost, z0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 2000})
    z = np.clip(best.x, zlo, zhi)
    _, px = profiled(z)
    deg, mm = np.exp(z) * px
    clipped = not (lo[1] < np.log(deg) < hi[1] and lo[2] < np.log(mm) < hi[2])
    px, deg, mm = (float(np.clip(v, *SIGMA_BOUNDS[k])) for k, v in zip(("px", "deg", "mm"), (px, deg, mm)))
    return {"pixel_sigma_px": px, "rotation_deg": deg, "position_mm": mm,
            "lr": float(null - best.fun), "pixel_only_sigma_px": float(null_px),
            "log_sigma_covariance": None if clipped else _log_sigma_covariance(cost, z, zlo, zhi)}


def station_corrections(lin, components: dict) -> np.ndarray:
    """Each station's robot-pose correction (K, 6: ω rad, τ mm) most likely under the error model
    ``components`` (:func:`estimate_error_model`), the calibration held at the linearisation ``lin``:
    ``b_k = −(G_kᵀG_k + σ_p² D⁻¹)⁻¹ G_kᵀ r_k``, the minimum of ``|r_k + G_k b|² + σ_p² bᵀD⁻¹b``
    (a Gauss–Newton step of the corrections; with ``lin`` linearised at corrections, whose ``r``
    is the working residual, the next step). :meth:`~calib.handeye.model.JointProblem.linearise`
    at them is where the error model is estimated again when the robot errors are large."""
    d2 = np.r_[np.full(3, np.radians(components["rotation_deg"])), np.full(3, components["position_mm"])] ** 2
    M = lin["GtG"] + np.diag(components["pixel_sigma_px"] ** 2 / d2)
    return -np.linalg.solve(M, lin["Gtr"][:, :, None])[:, :, 0]


#: The start grid of :func:`estimate_error_model`: robot rotation σ (deg) and position σ (mm) per px of
#: pixel σ, a decade apart (a robot of 1e-3 deg, 0.01 mm to 1 deg, 10 mm at 0.1 px to 1 px of noise).
RATIO_GRID_DEG_PER_PX = (1e-3, 1e-2, 0.1, 1.0, 10.0)
RATIO_GRID_MM_PER_PX = (1e-2, 0.1, 1.0, 10.0, 100.0)


#: Step (natural log) of the finite-difference Hessian of the REML criterion.
_LOG_STEP = 0.05


def _log_sigma_covariance(cost, z, zlo, zhi) -> list | None:
    """Cov of (log σ_r, log σ_t) (2 × 2) from the curvature of the profiled −2 log L at its minimum z:
    ``2 H⁻¹`` (H its central-difference Hessian in z = log(σ/σ_p); σ_p's own spread, from
    thousands of pixel coordinates, is negligible next to it). None when a component sits at its
    bound or H is not positive definite (the robot σ is then not estimated at all)."""
    h = _LOG_STEP
    if np.any(z - h <= zlo) or np.any(z + h >= zhi):
        return None
    E = np.eye(2) * h
    H = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            H[i, j] = (cost(z + E[i] + E[j]) - cost(z + E[i] - E[j]) - cost(z - E[i] + E[j])
                       + cost(z - E[i] - E[j])) / (4 * h * h)
    w = np.linalg.eigvalsh(H)
    if not np.all(w > 0):
        return None
    return (2.0 * np.linalg.inv(H)).tolist()


def ols_covariance(lin, deg, mm, sigma_px) -> np.ndarray:
    """Covariance of the robot-exact (unweighted) estimate under the robot error model:
    ``H⁻¹ (Σ_k J_kᵀ V_k J_k) H⁻¹`` with ``H = Σ_k J_kᵀ J_k``."""
    return sum(ols_covariance_parts(lin, deg, mm, sigma_px))


def ols_covariance_parts(lin, deg, mm, sigma_px) -> tuple:
    """:func:`ols_covariance` as its three terms, linear in σ_p², σ_r² and σ_t²: (pixel part,
    robot rotation part, robot position part), each (P, P)."""
    Hi = equilibrated_inverse(lin["JtJ"].sum(axis=0))
    parts = [sigma_px**2 * lin["JtJ"].sum(axis=0)]
    for sl, v in ((slice(0, 3), np.radians(deg)), (slice(3, 6), mm)):
        G = lin["GtJ"][:, sl]
        parts.append(v**2 * np.einsum("kip,kiq->pq", G, G))
    return tuple(Hi @ m @ Hi for m in parts)


# --- independent or systematic: the structure of the robot-pose corrections ------------------
#
# Independent robot-pose errors (encoder noise, a controller's rounding) give corrections that
# are independent from station to station. A robot's kinematic errors (joint offsets, link
# lengths: Denavit–Hartenberg errors) give errors that are smooth functions of the joint angles,
# so stations with nearby poses have similar corrections. The test compares the corrections of
# each station and its nearest neighbours in pose space with the same over random relabellings of
# the stations (a permutation test: exact under independence, whatever the corrections' spread).

#: Each station is compared with this many nearest neighbours in pose space.
STRUCTURE_NEIGHBOURS = 2
#: Random relabellings of the stations in the permutation test (seeded: the same data give the
#: same answer).
STRUCTURE_PERMUTATIONS = 999


def pose_distances(world_from_flange: list) -> np.ndarray:
    """(K, K) distances between flange poses: position distance over its median between two
    stations, and rotation angle over its median, combined as the root sum of squares."""
    p = np.array([B[:3, 3] for B in world_from_flange])
    R = np.array([B[:3, :3] for B in world_from_flange])
    dp = np.linalg.norm(p[:, None] - p[None], axis=2)
    # the angle from |R_i − R_j|_F² = 8 sin²(θ/2): exact near 0, where arccos of the trace is not
    dr = 2.0 * np.arcsin(np.clip(np.linalg.norm(R[:, None] - R[None], axis=(2, 3)) / np.sqrt(8.0), 0.0, 1.0))
    off = ~np.eye(len(p), dtype=bool)
    return np.hypot(dp / max(np.median(dp[off]), 1e-12), dr / max(np.median(dr[off]), 1e-12))


def _centred_in_sigma(corrections, deg: float, mm: float) -> np.ndarray:
    """(K, 6) robot-pose corrections (ω rad, τ mm) in units of the robot σ per axis, less their mean."""
    z = np.asarray(corrections, dtype=float) / np.r_[np.full(3, np.radians(deg)), np.full(3, mm)]
    return z - z.mean(axis=0)


def _relabellings(K: int) -> np.ndarray:
    """(STRUCTURE_PERMUTATIONS, K) seeded permutations of the K stations."""
    return np.random.default_rng(0).permuted(np.tile(np.arange(K), (STRUCTURE_PERMUTATIONS, 1)), axis=1)


def _permutation_p(null: np.ndarray, stat: float) -> float:
    """The permutation p-value: the share of the relabellings ``null`` (and the data) at least ``stat``."""
    return float((1 + np.sum(null >= stat - 1e-12 * abs(stat))) / (STRUCTURE_PERMUTATIONS + 1))


def correction_structure(corrections, world_from_flange: list, deg: float, mm: float) -> dict:
    """How much the robot-pose corrections of stations with nearby poses agree, against chance.

    Parameters
    ----------
    corrections : sequence of ndarray (6,)
        Each station's estimated robot-pose correction (ω rad, τ mm: the MAP's
        :attr:`calib.handeye.model.JointFit.robot`).
    world_from_flange : list of ndarray (4, 4)
        The stations' reported flange poses, mm.
    deg, mm : float
        The estimated robot σ: each correction is divided by it per axis.

    Returns
    -------
    dict
        ``neighbour_correlation``: the mean over the pairs (each station and its
        STRUCTURE_NEIGHBOURS nearest in :func:`pose_distances`) of ``z_i · z_j``, over the
        mean ``|z|²`` (z: the corrections in σ, less their mean); about 0 for independent
        errors, towards 1 for smooth ones. ``p_value``: the fraction of STRUCTURE_PERMUTATIONS
        relabellings (and the data) at least as high (small: the corrections follow the poses).
    """
    z = _centred_in_sigma(corrections, deg, mm)
    K = len(z)
    D = pose_distances(world_from_flange) + np.diag(np.full(K, np.inf))
    near = np.argsort(D, axis=1)[:, :STRUCTURE_NEIGHBOURS]
    W = np.zeros((K, K))
    W[np.arange(K)[:, None], near] = 1.0
    i, j = np.nonzero(np.triu(W + W.T, 1))          # each neighbouring pair once
    G = z @ z.T
    scale = max(np.trace(G) / K, 1e-300) * len(i)
    stat = G[i, j].sum() / scale
    perms = _relabellings(K)
    null = G[perms[:, i], perms[:, j]].sum(axis=1) / scale
    return {"neighbour_correlation": float(stat),
            "p_value": _permutation_p(null, stat)}


def correction_trend(corrections, world_from_flange: list, deg: float, mm: float) -> dict:
    """How much of the robot-pose corrections a linear function of the flange position explains, against chance.

    A robot's link-length and joint-offset errors move the flange by amounts that grow with its
    reach, so over a cell's stations the corrections carry a trend in the flange position that a
    comparison of nearby stations (:func:`correction_structure`) sees only through their few
    nearest neighbours. The statistic is the least-squares R² of all six corrections (each in
    σ, less its mean) on the three flange position coordinates (less their mean), pooled:
    ``‖Qᵀz‖² / ‖z‖²`` with Q an orthonormal basis of the centred positions; about 3/(K − 1)
    for K independent corrections. Its p-value is the same permutation test as
    :func:`correction_structure`'s (STRUCTURE_PERMUTATIONS seeded relabellings of the stations).

    Parameters
    ----------
    corrections : sequence of ndarray (6,)
        Each station's estimated robot-pose correction (ω rad, τ mm).
    world_from_flange : list of ndarray (4, 4)
        The stations' reported flange poses, mm.
    deg, mm : float
        The estimated robot σ: each correction is divided by it per axis.

    Returns
    -------
    dict
        ``trend_share``: the R² above; ``p_value``: the fraction of the relabellings (and the
        data) at least as high (small: the corrections follow the flange position).
    """
    z = _centred_in_sigma(corrections, deg, mm)
    p = np.array([B[:3, 3] for B in world_from_flange], dtype=float)
    Q, _ = np.linalg.qr(p - p.mean(axis=0))
    K = len(z)
    total = max(float(np.sum(z * z)), 1e-300)
    stat = float(np.sum((Q.T @ z) ** 2)) / total
    perms = _relabellings(K)
    null = np.sum(np.einsum("nki,kj->nij", Q[perms], z) ** 2, axis=(1, 2)) / total
    return {"trend_share": stat,
            "p_value": _permutation_p(null, stat)}
