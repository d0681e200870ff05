"""A check of the lens model itself: cross-validation of disjoint groups of views (beyond the papers).

The σ of a calibration (:mod:`calib.intrinsics.projection`) assumes that the lens model and the
flat board are right. Whether they are, the data can say: the views are split into ``folds``
disjoint groups, the calibration is fitted on each group alone (from the whole fit's solution;
on the points of :func:`calib.intrinsics.solver.check_points`: the rejected points a richer lens
explains taken back), and each pair of group fits is compared over the image with
:func:`calib.intrinsics.compare.projection_diff` (the implied rotation between their camera
frames fitted by default: a centre shift traded against a rotation of the poses is no error of
the lens; the fit weights each grid pixel by 1 / tr C_i of the difference without the rotation
fit, so that the well-determined middle of the image, not the extrapolated corners, sets the
rotation).

The views are split twice (:data:`SPLITS`): in the order given (view j in group ``j mod
folds``), and by where their points lie (the views sorted by the mean squared distance of their
points from the image centre, cut into ``folds`` runs: the central views against the outer
ones). A lens the model cannot follow is fitted differently by groups that see different parts
of the image; the second split makes them differ for certain, the first keeps a split that
does not depend on the geometry. Either split depends only on where the points are, so under
a right model its groups' fits are independent and the reference distribution below holds for
each.

If the model is right, two group fits A and B differ only by their noise: to first order the
difference over the grid (its valid pixels inside the convex hull of every view's points,
stacked, 2M) is ``d = Ḡ (a_B − a_A)``, with ``Ḡ = (G_B − G_A) / 2`` (G the derivatives of the
difference by each fit's intrinsics, rotation fit projected out; G_A ≈ −G_B) and the covariance

    C = Ḡ (Σ_A + Σ_B) Ḡᵀ

(Σ each fit's intrinsics covariance σ² S⁻¹, the groups' noise independent), of rank r (the
intrinsics the projection sees: not the board warp). The statistic is the Mahalanobis distance
of the difference over the grid, ``χ² = dᵀ C⁺ d``, distributed as χ² with r degrees of freedom,
and

    ratio = sqrt(χ² / r)

(the pairs of a split pooled: Σχ² / Σr), about 1 for a right model: the difference in units of
its predicted σ, per degree of freedom. The check's ``ratio`` is the larger of the two splits'.
Above :data:`RATIO_LIMIT` (and a difference over :data:`DIFF_FLOOR_PX`) the difference is more
than twice what the noise explains: the lens model (or the board, or the σ) does not fit the
data, and :meth:`CrossValidation.warning` says so. For a right model a ratio over 2 (χ² over
4r) has a probability of about 1e-4 per split for r = 8 (docs/validation/intrinsics-crossval.md
measures the flag rates).

- The whole-grid form weighs every direction of the difference by its own σ. A mean over the
  grid of each pixel's own dᵢᵀ C_i⁻¹ dᵢ (the statistic before) scatters more, because the
  pixels' differences are strongly correlated: it has few effective degrees of freedom.
- The pixels beyond the hull of the points are left out of χ² and of the rms (not of the picture):
  there both fits extrapolate, and a group of central views extrapolates its distortion so far
  that the first order above fails.
- To first order χ² is the Wald test of a_A = a_B (``δᵀ (Σ_A + Σ_B)⁻¹ δ`` when Ḡ has full column
  rank), but the projections, not the terms, are compared: the terms of a rich model (k1-k6)
  can differ far beyond their linearised σ while the lenses they describe agree.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError
from .compare import ProjectionDiff, projection_diff

__all__ = ["CrossValidation", "cross_validate_fits", "split_views", "chi_square", "covered", "RATIO_LIMIT",
           "DIFF_FLOOR_PX", "MIN_GROUP_VIEWS", "SPLITS"]

#: The difference over its predicted σ above which the model is said not to fit.
RATIO_LIMIT = 2.0
#: ... and the difference over this, rms px (noise-free data differ by rounding, ~1e-11 px, whose
#: ratio to its predicted σ means nothing).
DIFF_FLOOR_PX = 1e-3
#: Each group needs at least this many views.
MIN_GROUP_VIEWS = 2
#: The two ways the views are split (module docstring): in the order given, and by the distance
#: of their points from the image centre.
SPLITS = ("order", "radius")
#: Singular values of the whitened Ḡ below this fraction of the largest are directions the
#: projection does not see (the board warp), left out of χ² and its degrees of freedom.
RANK_TOL = 1e-6
_RIDGE = 1e-9


@dataclass
class CrossValidation:
    """The outcome of :func:`cross_validate_fits` (module docstring).

    Attributes
    ----------
    folds : int
    fit_rotation : bool
    groups : list of list of str
        The view names of each group: ``folds`` groups of each split in turn (:data:`SPLITS`).
    pairs : list of dict
        Per pair of groups of one split: ``split``, ``groups`` [a, b] (into ``groups``), ``ratio``
        (sqrt(χ² / dof)), ``chi2``, ``dof``, ``covered`` (the grid pixels inside the points'
        hull, over which χ² and the rms are taken), ``observed_rms_px`` (rms |diff| there),
        ``predicted_rms_px`` (sqrt of the mean trace of C_i there), ``center`` (observed and
        predicted, px), ``diff`` (:meth:`ProjectionDiff.summary`).
    ratio : float or None
        The larger of the splits' ratios; None when the check could not run.
    split : str or None
        The split that gives ``ratio``.
    splits : list of dict
        Per split that ran: ``split``, ``ratio``, ``chi2``, ``dof`` (its pairs pooled).
    seconds : float
        Its time (the group fits and the comparisons).
    reason : str or None
        Why it did not run (or why a split did not).
    diff : ProjectionDiff or None
        The difference of the first pair of the split that gives ``ratio`` (for the picture).
    predicted_px : ndarray (ny, nx) or None
        That pair's predicted rms |diff| per grid pixel, sqrt(tr C_i), px (NaN where left out).
    restored_points : int
        The points the calibration rejected as outliers that the groups' fits take back
        (:func:`calib.intrinsics.solver.check_points`).
    """

    folds: int
    fit_rotation: bool
    groups: list
    pairs: list = field(default_factory=list)
    ratio: float | None = None
    seconds: float = 0.0
    reason: str | None = None
    diff: ProjectionDiff | None = field(default=None, repr=False)
    predicted_px: np.ndarray | None = field(default=None, repr=False)
    restored_points: int = 0
    split: str | None = None
    splits: list = field(default_factory=list)

    @property
    def flagged(self) -> bool:
        """The difference is over :data:`RATIO_LIMIT` times its prediction (and over
        :data:`DIFF_FLOOR_PX`)."""
        return self.ratio is not None and self.ratio > RATIO_LIMIT and self.observed_rms_px > DIFF_FLOOR_PX

    @property
    def observed_rms_px(self) -> float | None:
        """rms |diff| over the grid of the pairs of the split that gives ``ratio``."""
        return _rms([p["observed_rms_px"] for p in self.pairs if p["split"] == self.split])

    @property
    def predicted_rms_px(self) -> float | None:
        return _rms([p["predicted_rms_px"] for p in self.pairs if p["split"] == self.split])

    @property
    def split_label(self) -> str:
        """How the deciding split groups the views, in words."""
        return "in order" if self.split == "order" else "central against outer views"

    def warning(self, warp_estimated: bool = False) -> str | None:
        """One line when :attr:`flagged`, else None; ``warp_estimated``: the fit has the board warp
        already, so the line does not suggest it."""
        if not self.flagged:
            return None
        s = next(s for s in self.splits if s["split"] == self.split)
        warp = "" if warp_estimated else ", a board warp (--warp)"
        return (f"the lens model (or the board) does not fit the data: fits of disjoint groups of the views "
                f"({self.split_label}) differ by {self.ratio:.3g} times their sigma (chi-square {s['chi2']:.3g} on "
                f"{s['dof']} lens terms, each direction against its own sigma) and project {self.observed_rms_px:.3g} "
                f"px apart where the views have points ({self.predicted_rms_px:.3g} px rms expected from their sigma "
                f"alone); try more terms (--estimate, e.g. k3 or rational), another --model{warp}, or views that "
                "cover the image better")

    def summary_line(self) -> str:
        what = "two halves" if self.folds == 2 else f"{self.folds} groups"
        if self.ratio is None:
            return f"  lens-model check ({what} of the views): not run: {self.reason}"
        verdict = "does NOT fit" if self.flagged else "fits"
        back = f", {self.restored_points} rejected points taken back" if self.restored_points else ""
        return (f"  lens-model check ({what} of the views, {self.split_label}{back}): they differ by {self.ratio:.3g} "
                f"times their sigma (limit {RATIO_LIMIT:g}) and project {self.observed_rms_px:.3g} px apart, "
                f"predicted {self.predicted_rms_px:.3g} px rms: the model {verdict}")

    def to_dict(self) -> dict:
        """The JSON form (docs/intrinsics.md, ``cross_validation``)."""
        return {"folds": self.folds, "fit_rotation": self.fit_rotation, "ratio": self.ratio,
                "limit": RATIO_LIMIT, "flagged": self.flagged, "observed_rms_px": self.observed_rms_px,
                "predicted_rms_px": self.predicted_rms_px, "seconds": self.seconds, "reason": self.reason,
                "restored_points": self.restored_points, "split": self.split, "splits": self.splits,
                "groups": self.groups, "pairs": self.pairs}


def _rms(values) -> float | None:
    return float(np.sqrt(np.mean(np.square(values)))) if values else None


def split_views(uv_px: list, image_size, folds: int, split: str) -> list:
    """The groups of one split (module docstring).

    Parameters
    ----------
    uv_px : list of ndarray (N_k, 2)
        Each view's observed points, px.
    image_size : (int, int)
    folds : int
    split : {"order", "radius"}

    Returns
    -------
    list of list of int
        ``folds`` groups of view indices, each in increasing order.
    """
    n = len(uv_px)
    if split == "order":
        return [list(range(j, n, folds)) for j in range(folds)]
    if split != "radius":
        raise ValueError(f"`split` must be one of {SPLITS}, got {split!r}")
    centre = (np.asarray(image_size, float) - 1) / 2
    spread = [float(np.mean(np.sum((np.asarray(uv, float) - centre) ** 2, axis=1))) for uv in uv_px]
    return [sorted(g.tolist()) for g in np.array_split(np.argsort(spread, kind="stable"), folds)]


def cross_validate_fits(result, refit, *, folds: int = 2, fit_rotation: bool = True,
                        step_px: float | None = None) -> CrossValidation:
    """Fit each group of views of each split alone and compare the groups' projections (module
    docstring).

    Parameters
    ----------
    result : IntrinsicsResult
        The calibration of all the views.
    refit : callable
        ``refit(indices) -> (camera, intrinsics covariance (P, P))``: the calibration of the views
        ``result.views[indices]`` alone (:func:`calib.intrinsics.solver.cross_validate` gives it).
    folds : int
        Groups per split, >= 2.
    fit_rotation : bool
        Fit the rotation between the groups' camera frames (default; see
        :mod:`calib.intrinsics.compare`).
    step_px : float, optional
        The grid's spacing (default: the longer side over 40).

    Returns
    -------
    CrossValidation
        With ``ratio`` None and a ``reason`` when a group has fewer than
        :data:`MIN_GROUP_VIEWS` views, or no split's groups can be fitted alone and compared.
    """
    start = time.perf_counter()
    folds = int(folds)
    if folds < 2:
        raise ValueError(f"`folds` must be at least 2, got {folds}")
    names = [v.name for v in result.views]
    splits = [split_views([v.uv_px for v in result.views], result.image_size, folds, s) for s in SPLITS]
    out = CrossValidation(folds, bool(fit_rotation), [[names[k] for k in g] for groups in splits for g in groups])
    if min(len(g) for g in splits[0]) < MIN_GROUP_VIEWS:
        out.reason = (f"{len(names)} views: each of the {folds} groups needs at least {MIN_GROUP_VIEWS}")
        return out
    fits, reasons = {}, []
    for s, (split, groups) in enumerate(zip(SPLITS, splits)):
        try:
            pairs = _compare_split(result, refit, groups, fit_rotation, step_px, fits)
        except CalibrationError as exc:  # a group cannot be fitted alone, or its distortion folds over the image
            reasons.append(f"{split}: {exc}")
            continue
        chi2, dof = sum(p["chi2"] for p, _ in pairs), sum(p["dof"] for p, _ in pairs)
        ratio = float(np.sqrt(chi2 / dof))
        out.splits.append({"split": split, "ratio": ratio, "chi2": chi2, "dof": dof})
        for pair, _ in pairs:
            pair.update(split=split, groups=[s * folds + g for g in pair["groups"]])
            out.pairs.append(pair)
        if out.ratio is None or ratio > out.ratio:
            out.ratio, out.split, (out.diff, out.predicted_px) = ratio, split, pairs[0][1]
    if reasons:
        out.reason = "groups of views cannot be fitted alone or compared (" + "; ".join(reasons) + ")"
    out.seconds = time.perf_counter() - start
    return out


def _compare_split(result, refit, groups, fit_rotation, step_px, fits):
    """Every pair of the groups of one split: [(JSON row, (diff, sqrt(tr C_i) map))]; ``fits``
    caches the group fits by their views."""
    for g in groups:
        if tuple(g) not in fits:
            fits[tuple(g)] = refit(g)
    out = []
    for a in range(len(groups)):
        for b in range(a + 1, len(groups)):
            pair, diff, predicted = _compare(result, fits[tuple(groups[a])], fits[tuple(groups[b])], fit_rotation,
                                             step_px)
            pair["groups"] = [a, b]
            out.append((pair, (diff, predicted)))
    return out


def _compare(result, fit_a, fit_b, fit_rotation, step_px):
    """One pair: its JSON row (with χ² and its dof), the difference, sqrt(tr C_i)."""
    (camera_a, cov_a), (camera_b, cov_b) = fit_a, fit_b
    kw = {"step_px": step_px, "names_a": result.names, "names_b": result.names, "model": result.model}
    weights = None
    if fit_rotation:  # weight the rotation fit by the precision of the difference without it
        raw = projection_diff(camera_a, camera_b, result.image_size, fit_rotation=False, **kw)
        weights = np.zeros(raw.valid.shape)
        weights[raw.jacobians[2]] = 1.0 / np.maximum(_trace(raw.jacobians, cov_a, cov_b), 1e-300)
    diff = projection_diff(camera_a, camera_b, result.image_size, fit_rotation=fit_rotation, weights=weights, **kw)
    G_a, G_b, valid = diff.jacobians
    tr = _trace((G_a, G_b), cov_a, cov_b)
    d = diff.diff_px[valid]
    seen = covered(diff, [v.uv_px for v in result.views])[valid]
    seen = seen if seen.any() else np.ones(len(d), bool)  # points in a sliver between grid pixels: every pixel
    chi2, dof = chi_square(d[seen], ((G_b - G_a) / 2)[seen], cov_a + cov_b)
    predicted = np.full(valid.shape, np.nan)
    predicted[valid] = np.sqrt(tr)
    centre = diff.summary()["center_px"]
    # the predicted σ at the image centre: the grid pixel nearest it
    du, dv = np.meshgrid(diff.us - (diff.image_size[0] - 1) / 2, diff.vs - (diff.image_size[1] - 1) / 2)
    j, i = np.unravel_index(np.argmin(np.hypot(du, dv)), valid.shape)
    pair = {"ratio": float(np.sqrt(chi2 / dof)), "chi2": chi2, "dof": dof, "covered": int(seen.sum()),
            "observed_rms_px": float(np.sqrt(np.mean(np.sum(d[seen] ** 2, 1)))),
            "predicted_rms_px": float(np.sqrt(np.mean(tr[seen]))),
            "center": {"observed_px": centre, "predicted_px": float(predicted[j, i])}, "diff": diff.summary()}
    return pair, diff, predicted


def covered(diff: ProjectionDiff, uv_px: list) -> np.ndarray:
    """(ny, nx) bool: the grid pixels inside the convex hull of every view's points (where the
    calibration has data; beyond it both fits extrapolate)."""
    import cv2

    hull = cv2.convexHull(np.vstack([np.asarray(uv, np.float32).reshape(-1, 2) for uv in uv_px]))
    uu, vv = np.meshgrid(diff.us, diff.vs)
    inside = [cv2.pointPolygonTest(hull, (float(u), float(v)), False) >= 0 for u, v in zip(uu.ravel(), vv.ravel())]
    return np.array(inside).reshape(uu.shape)


def chi_square(d: np.ndarray, G: np.ndarray, cov: np.ndarray) -> tuple[float, int]:
    """``dᵀ C⁺ d`` and the rank r of ``C = G cov Gᵀ`` (module docstring).

    Parameters
    ----------
    d : ndarray (M, 2)
        The difference at the grid's pixels, px.
    G : ndarray (M, 2, P)
        Its derivatives by the intrinsics (Ḡ), px per unit.
    cov : ndarray (P, P)
        The covariance of the difference of the intrinsics (Σ_A + Σ_B).

    Returns
    -------
    chi2 : float
    dof : int
        r: the singular values of ``G L`` (``L Lᵀ = cov``) over :data:`RANK_TOL` of the largest.
    """
    w, Q = np.linalg.eigh((cov + cov.T) / 2)
    L = G.reshape(-1, G.shape[2]) @ (Q * np.sqrt(np.maximum(w, 0.0)))
    U, s, _ = np.linalg.svd(L, full_matrices=False)
    keep = s > RANK_TOL * s[0]
    c = (U[:, keep].T @ np.asarray(d, float).reshape(-1)) / s[keep]
    return float(c @ c), int(keep.sum())


def _trace(jacobians, cov_a, cov_b):
    """tr C_i (M,) of the difference at each valid grid pixel: G_A Σ_A G_Aᵀ + G_B Σ_B G_Bᵀ."""
    G_a, G_b = jacobians[:2]
    return (np.einsum("mip,pq,miq->m", G_a, cov_a, G_a) + np.einsum("mip,pq,miq->m", G_b, cov_b, G_b))
