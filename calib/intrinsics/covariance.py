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
"""

from __future__ import annotations

import numpy as np

__all__ = ["ViewBlockCovariance"]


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
    """

    def __init__(self, S_inv: np.ndarray, Y: np.ndarray, V_inv: np.ndarray, scale: float):
        self.S_inv, self.Y, self.V_inv, self.scale = S_inv, Y, V_inv, float(scale)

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
        """The (P, P) block of the intrinsics, ``scale · S⁻¹``: the leading block of :meth:`dense`, bitwise."""
        return self.S_inv * self.scale

    def dense(self) -> np.ndarray:
        """The whole (P + 6K, P + 6K) matrix (O(K²) memory: 0.3 GB at 1000 views)."""
        P, K = self.n_intrinsics, self.n_views
        Saa = self.S_inv
        Z = self.Y.transpose(1, 0, 2).reshape(P, 6 * K)  # [Y_1 ... Y_K]
        cov = np.empty((P + 6 * K, P + 6 * K))
        cov[:P, :P] = Saa
        cov[:P, P:] = -Saa @ Z
        cov[P:, :P] = cov[:P, P:].T
        cov[P:, P:] = Z.T @ Saa @ Z
        for k in range(K):
            s = slice(P + 6 * k, P + 6 * k + 6)
            cov[s, s] += self.V_inv[k]
        return cov * self.scale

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
        return (np.einsum("mip,pq,mjq->mij", E, self.S_inv, E) + D) * self.scale

    def pose_terms(self, k: int, G_k: np.ndarray, H: np.ndarray, D: np.ndarray) -> None:
        """Add view k's ``G_k Y_kᵀ`` to H (M, r, P) and ``G_k V_k⁻¹ G_kᵀ`` to D (M, r, r), in place;
        ``G_k`` (M, r, 6) are the columns of its pose."""
        H += G_k @ self.Y[k].T
        D += (G_k @ self.V_inv[k]) @ G_k.transpose(0, 2, 1)
