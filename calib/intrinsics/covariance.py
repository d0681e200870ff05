"""The covariance of a many-view calibration, kept in blocks: O(K) memory and time in the views.

The parameter vector is ``x = [a (P intrinsics), b_1, ..., b_K (6 per view pose)]``. The normal
matrix ``JᵀJ = [[U, W], [Wᵀ, V]]`` has one 6 × 6 block V_k per pose, coupled only through the
intrinsics (:mod:`calib.intrinsics.solver`). Its inverse, by the Schur complement
``S = U − Σ_k W_k V_k⁻¹ W_kᵀ`` and ``Y_k = W_k V_k⁻¹`` (P × 6), is::

    Σ_aa = S⁻¹,   Σ_ab_k = −S⁻¹ Y_k,   Σ_bb_kl = δ_kl V_k⁻¹ + Y_kᵀ S⁻¹ Y_l

so S⁻¹, the Y_k and the V_k⁻¹ hold all of it in O(K) numbers, where the dense matrix has
(P + 6K)². The covariance of a linear function ``G x`` with ``G = [G_a, G_1, ..., G_K]``
(r rows) follows from the blocks in O(K) as well::

    G Σ Gᵀ = (G_a − H) S⁻¹ (G_a − H)ᵀ + Σ_k G_k V_k⁻¹ G_kᵀ,   H = Σ_k G_k Y_kᵀ

(expand the blocks above), which is how the projection uncertainty of a calibration of many
views is computed (:mod:`calib.intrinsics.projection`).

Errors shared within a view. ``σ² S⁻¹`` holds when the pixel errors are independent. A bent
board, blur, a lens the model cannot follow or a corner detector's bias make errors shared by
the points of a view, which averaging within the view cannot remove: then the views, not the
points, are the independent units. The cluster-robust (sandwich) covariance with the views as
clusters measures the spread of the intrinsics from the spread of the views' scores (the
gradient of each view's squared residuals by the intrinsics, its pose eliminated, as the fit
eliminates it)::

    S_k = U_k − W_k V_k⁻¹ W_kᵀ,   g_k = A_kᵀ r_k − W_k V_k⁻¹ B_kᵀ r_k,   Σ_aa = S⁻¹ (Σ_k u_k u_kᵀ) S⁻¹

with ``u_k = (I − S_k S⁻¹)^(−1/2) g_k``, Bell and McCaffrey's CR2 correction for the pull of
each view on the fit (:func:`calib.lsq.cluster_covariance`): unbiased when the errors are in
fact independent, and growing with the errors shared within views.

CR3, the default ("cr3"): the jackknife over the views of the linearised problem. Leaving view
k out of the fit at its minimum moves the intrinsics by one Gauss-Newton step
``δ_k = (S − S_k)⁻¹ g_k`` (the other poses follow; view k's own pose drops out, and
``B_kᵀ r_k = 0`` there), and::

    Σ_aa = (K − 1)/K Σ_k (δ_k − δ̄)(δ_k − δ̄)ᵀ

the delete-one-cluster jackknife that MacKinnon, Nielsen and Webb ("Cluster-robust inference:
a guide to empirical practice", J. Econometrics 2023; "Fast and reliable jackknife and bootstrap
methods for cluster-robust inference", J. Appl. Econometrics 2023) recommend over CR1 and CR2
with few or unequal clusters: a view that holds a term alone pulls on the fit more than CR2's
``(I − S_k S⁻¹)^(−1/2)`` allows for, and CR3's ``(S − S_k)⁻¹`` follows it in full. It is the
linearisation of the leave-one-view-out validation (:mod:`calib.intrinsics.validation`, its
"one-step" method equals it exactly), and conservative with independent errors and few views
(the Efron-Stein inequality: the Monte Carlo spread is 0.76-0.98 of it with 10 views of 10
intrinsics, 0.88-0.98 with 15). Its rank is at most K − 1: it needs at least as many views as
intrinsics, the one direction it leaves at zero with K = P keeping the iid variance
(:func:`view_jackknife`); with fewer views the covariance is the iid one (:func:`clustered`).

The poses keep their own part ``σ² V_k⁻¹`` and follow the intrinsics through ``Y_k``::

    Σ_ab_k = −Σ_aa Y_k,   Σ_bb_kl = δ_kl σ² V_k⁻¹ + Y_kᵀ Σ_aa Y_l

(the same blocks, with ``σ² S⁻¹`` replaced by the clustered ``Σ_aa``).

A variance-component model, the route compared with it ("vc"): each view sees intrinsics
perturbed by its own ``u_k ~ N(0, τ² K S⁻¹)`` (a jitter of the size of one view's own
information), so that ``cov(â) = S⁻¹ (σ² S + τ² K Σ_k S_k S⁻¹ S_k) S⁻¹``; τ² by the method of
moments from the CR2-adjusted scores, ``tr(S⁻¹ Σ_k u_k u_kᵀ) = σ² P + τ² K tr(S⁻¹ Σ_k S_k S⁻¹ S_k)``
(0 when the scores spread no more than independent errors make them). One component for all
the intrinsics: steadier than the sandwich with few views, but it assumes the shape of the
shared errors.
"""

from __future__ import annotations

import numpy as np

from ..lsq import MAX_NORMAL_CONDITION, cluster_covariance

__all__ = ["ViewBlockCovariance", "view_scores", "COVARIANCE_METHODS", "clustered", "view_jackknife", "MIN_CR3_VIEWS",
           "DEFAULT_COVARIANCE"]

#: How the covariance of the intrinsics is estimated: "cr3", the linearised delete-one-view
#: jackknife (the default); "cr2", the view-clustered sandwich with the CR2 correction; "iid",
#: ``σ² S⁻¹``, independent pixel errors; "vc", the variance-component model of view jitter
#: (module docstring).
COVARIANCE_METHODS = ("cr2", "cr3", "iid", "vc")
#: The default of :func:`calib.calibrate_intrinsics` and ``calib intrinsics --covariance``.
DEFAULT_COVARIANCE = "cr3"
#: The fewest views of the "cr3" jackknife (each left-out fit keeps at least two); it also needs
#: at least as many views as intrinsics (:func:`clustered`).
MIN_CR3_VIEWS = 3


class ViewBlockCovariance:
    """``scale · (JᵀJ)⁻¹`` of ``x = [intrinsics, pose_1, ..., pose_K]`` in its blocks (module docstring).

    Parameters
    ----------
    S_inv : ndarray (P, P)
        The inverse of the Schur complement S (unscaled).
    Y : ndarray (K, P, 6)
        ``W_k V_k⁻¹``.
    V_inv : ndarray (K, 6, 6)
        The inverse pose blocks.
    scale : float
        σ², px²: the covariance is ``scale`` times the inverse normal matrix.
    intrinsics : ndarray (P, P), optional
        ``Σ_aa``, when it is not ``scale · S⁻¹`` (the view-clustered sandwich, module docstring).
    method : str
        How ``Σ_aa`` was estimated (:data:`COVARIANCE_METHODS`).
    """

    def __init__(self, S_inv: np.ndarray, Y: np.ndarray, V_inv: np.ndarray, scale: float,
                 intrinsics: np.ndarray | None = None, method: str = "iid"):
        self.S_inv, self.Y, self.V_inv, self.scale = S_inv, Y, V_inv, float(scale)
        self._aa = S_inv * self.scale if intrinsics is None else np.asarray(intrinsics, dtype=float)
        self.method = method
        #: True when "cr3" was asked for but leaving some view out leaves the intrinsics
        #: undetermined (no jackknife exists): the covariance is then the iid one.
        self.undetermined = False

    def with_intrinsics(self, intrinsics: np.ndarray, method: str) -> ViewBlockCovariance:
        """The same blocks with ``Σ_aa`` replaced (module docstring)."""
        return ViewBlockCovariance(self.S_inv, self.Y, self.V_inv, self.scale, intrinsics, method)

    def iid(self) -> ViewBlockCovariance:
        """The model covariance ``σ² (JᵀJ)⁻¹`` of independent pixel errors."""
        return ViewBlockCovariance(self.S_inv, self.Y, self.V_inv, self.scale)

    @property
    def n_intrinsics(self) -> int:
        return len(self.S_inv)

    @property
    def n_views(self) -> int:
        return len(self.V_inv)

    @property
    def shape(self) -> tuple[int, int]:
        """(P + 6K, P + 6K), the dense matrix's."""
        n = self.n_intrinsics + 6 * self.n_views
        return n, n

    @property
    def intrinsics(self) -> np.ndarray:
        """The (P, P) block of the intrinsics, ``Σ_aa`` (``scale · S⁻¹`` for "iid"): the leading
        block of :meth:`dense`, bitwise."""
        return self._aa.copy()

    def dense(self) -> np.ndarray:
        """The whole (P + 6K, P + 6K) matrix (O(K²) memory: 0.3 GB at 1000 views)."""
        P, K = self.n_intrinsics, self.n_views
        Saa = self._aa
        Z = self.Y.transpose(1, 0, 2).reshape(P, 6 * K)  # [Y_1 ... Y_K]
        cov = np.empty((P + 6 * K, P + 6 * K))
        cov[:P, :P] = Saa
        cov[:P, P:] = -Saa @ Z
        cov[P:, :P] = cov[:P, P:].T
        cov[P:, P:] = Z.T @ Saa @ Z
        for k in range(K):
            s = slice(P + 6 * k, P + 6 * k + 6)
            cov[s, s] += self.V_inv[k] * self.scale
        return cov

    def quadratic_form(self, G_a: np.ndarray, H: np.ndarray, D: np.ndarray) -> np.ndarray:
        """``G Σ Gᵀ`` for stacks of G (module docstring), from its sums over the views.

        Parameters
        ----------
        G_a : ndarray (M, r, P)
            The intrinsics columns of each G.
        H : ndarray (M, r, P)
            ``Σ_k G_k Y_kᵀ`` (:meth:`pose_terms` adds one view's).
        D : ndarray (M, r, r)
            ``Σ_k G_k V_k⁻¹ G_kᵀ``.

        Returns
        -------
        ndarray (M, r, r)
        """
        E = G_a - H
        return np.einsum("mip,pq,mjq->mij", E, self._aa, E) + D * self.scale

    def pose_terms(self, k: int, G_k: np.ndarray, H: np.ndarray, D: np.ndarray) -> None:
        """Add view k's ``G_k Y_kᵀ`` to H (M, r, P) and ``G_k V_k⁻¹ G_kᵀ`` to D (M, r, r), in place;
        ``G_k`` (M, r, 6) are the columns of its pose."""
        H += G_k @ self.Y[k].T
        D += (G_k @ self.V_inv[k]) @ G_k.transpose(0, 2, 1)


def view_scores(models, a: np.ndarray, poses: np.ndarray, V_inv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each view's score and Schur block by the intrinsics, its pose eliminated (module docstring).

    Parameters
    ----------
    models : list of ViewModel
    a : ndarray (P,)
        The intrinsics at the minimum.
    poses : ndarray (K, 6)
    V_inv : ndarray (K, 6, 6)
        The inverse pose blocks ``(B_kᵀ B_k)⁻¹``.

    Returns
    -------
    scores : ndarray (K, P)
        ``g_k = A_kᵀ r_k − W_k V_k⁻¹ B_kᵀ r_k``, px².
    blocks : ndarray (K, P, P)
        ``S_k = A_kᵀ A_k − W_k V_k⁻¹ W_kᵀ``; their sum is the Schur complement S.
    """
    P = len(a)
    scores, blocks = np.empty((len(models), P)), np.empty((len(models), P, P))
    for k, (m, pose) in enumerate(zip(models, poses)):
        r, B, A = m.evaluate(a, pose)
        Y = (A.T @ B) @ V_inv[k]
        scores[k] = A.T @ r - Y @ (B.T @ r)
        blocks[k] = A.T @ A - Y @ (B.T @ A)
    return scores, 0.5 * (blocks + blocks.transpose(0, 2, 1))


def clustered(cov: ViewBlockCovariance, models, a: np.ndarray, poses: np.ndarray,
              method: str = "cr2") -> ViewBlockCovariance:
    """``cov`` (the iid blocks of the fit) with ``Σ_aa`` estimated by ``method`` (:data:`COVARIANCE_METHODS`).

    "cr2": the view-clustered sandwich with the CR2 correction (module docstring); "vc": the
    variance-component model of view jitter; with fewer views than intrinsics + 1 (the
    sandwich's rank is at most K − 1) both keep "iid". "cr3": the linearised delete-one-view
    jackknife (:func:`view_jackknife`), with at least as many views as intrinsics (its rank K − 1
    then misses one direction at most) and MIN_CR3_VIEWS; with fewer, "iid": a jackknife of a
    few views over-states the spread many times (the Efron-Stein inequality; 7× for fx with 3
    views of 8 intrinsics and independent errors, docs/validation/intrinsics-sigma.md).
    """
    P, K = cov.n_intrinsics, cov.n_views
    few = K < max(P, MIN_CR3_VIEWS) if method == "cr3" else K <= P
    if method == "iid" or few:
        return cov.iid()
    scores, blocks = view_scores(models, a, poses, cov.V_inv)
    if method == "cr3":
        jack = view_jackknife(cov, scores, blocks)
        if jack is None:
            out = cov.iid()
            out.undetermined = True
            return out
        return cov.with_intrinsics(jack, method)
    sandwich = cluster_covariance(scores, blocks, correction="cr2")
    if method == "vc":
        return cov.with_intrinsics(_view_jitter(cov, blocks, sandwich), method)
    return cov.with_intrinsics(0.5 * (sandwich + sandwich.T), method)


def view_jackknife(cov: ViewBlockCovariance, scores: np.ndarray, blocks: np.ndarray) -> np.ndarray | None:
    """``Σ_aa`` of CR3, the linearised delete-one-view jackknife (module docstring), (P, P).

    ``(K − 1)/K Σ_k (δ_k − δ̄)(δ_k − δ̄)ᵀ``, ``δ_k = (S − S_k)⁻¹ g_k`` (the Gauss-Newton step of
    the intrinsics when view k is left out, :func:`calib.lsq.cluster_covariance`). Its rank is
    at most K − 1: with fewer views than intrinsics + 1 the directions it leaves at zero keep
    the iid variance (in the metric of ``σ² S⁻¹``: its eigenvalues there below 1 among the
    P − K + 1 smallest are raised to 1; one with K = P views, as :func:`clustered` uses it).
    None when leaving some view out leaves the intrinsics undetermined (``S − S_k``
    near-singular): no jackknife exists.
    """
    S = blocks.sum(axis=0)
    for Sk in blocks:
        d = 1.0 / np.sqrt(np.maximum(np.diag(S - Sk), 1e-300))
        if np.linalg.cond((S - Sk) * np.outer(d, d)) > MAX_NORMAL_CONDITION:
            return None
    jack = cluster_covariance(scores, blocks, correction="jackknife")
    jack = 0.5 * (jack + jack.T)
    P, K = cov.n_intrinsics, cov.n_views
    if K - 1 >= P:
        return jack
    L = np.linalg.cholesky(cov.scale * cov.S_inv)
    Li = np.linalg.inv(L)
    w, Q = np.linalg.eigh(Li @ jack @ Li.T)
    w[:P - K + 1] = np.maximum(w[:P - K + 1], 1.0)
    out = (L @ Q) * w @ (L @ Q).T
    return 0.5 * (out + out.T)


def _view_jitter(cov: ViewBlockCovariance, blocks: np.ndarray, sandwich: np.ndarray) -> np.ndarray:
    """``Σ_aa`` of the variance-component model (module docstring) from the sandwich's meat."""
    S_inv, K, P = cov.S_inv, cov.n_views, cov.n_intrinsics
    S = np.linalg.inv(S_inv)
    meat = S @ sandwich @ S  # Σ_k u_k u_kᵀ
    shape = K * np.einsum("kpq,qr,krs->ps", blocks, S_inv, blocks)  # K Σ_k S_k S⁻¹ S_k
    tau2 = max(0.0, (np.trace(S_inv @ meat) - cov.scale * P) / np.trace(S_inv @ shape))
    out = S_inv @ (cov.scale * S + tau2 * shape) @ S_inv
    return 0.5 * (out + out.T)
