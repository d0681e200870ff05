"""A check of the lens model itself: cross-validation of disjoint groups of views (beyond the papers).

The σ of a calibration (:mod:`calib.intrinsics.projection`) assumes that the lens model and the
flat board are right. Whether they are, the data can say: the views are split into ``folds``
disjoint groups (view j in group ``j mod folds``, in the order given), the calibration is fitted
on each group alone (from the whole fit's solution; on the points of
:func:`calib.intrinsics.solver.check_points`: the rejected points a richer lens explains taken
back), and each pair of group fits is compared
over the image with :func:`calib.intrinsics.compare.projection_diff` (the implied rotation
between their camera frames fitted by default: a centre shift traded against a rotation of the
poses is no error of the lens; the fit weights each grid pixel by 1 / tr C_i of the difference
without the rotation fit, so that the well-determined middle of the image, not the extrapolated
corners, sets the rotation).

If the model is right, the two fits differ only by their noise, and the difference at grid
pixel i has, to first order, the covariance

    C_i = G_A,i Σ_A G_A,iᵀ + G_B,i Σ_B G_B,iᵀ

(G the derivatives of the difference by each fit's intrinsics, rotation fit projected out;
Σ each fit's intrinsics covariance; the groups' noise independent). The statistic is the rms
of the difference normalised by its predicted σ,

    ratio = sqrt(mean_i dᵢᵀ C_i⁻¹ dᵢ / 2)

(over the grid's pixels and every pair), about 1 for a right model. Above :data:`RATIO_LIMIT` (and a
difference over :data:`DIFF_FLOOR_PX`) the difference is more than twice what the noise explains:
the lens model (or the board, or the σ) does not fit the data, and
:meth:`CrossValidation.warning` says so. A lens the model cannot follow is fitted differently by
groups of views that see different parts of the image: the check finds it when the groups
differ in coverage, which random groups of a few views do (docs/validation/intrinsics-crossval.md
measures how often).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError
from .compare import ProjectionDiff, projection_diff

__all__ = ["CrossValidation", "cross_validate_fits", "RATIO_LIMIT", "DIFF_FLOOR_PX", "MIN_GROUP_VIEWS"]

#: The difference over its predicted σ above which the model is said not to fit.
RATIO_LIMIT = 2.0
#: ... and the difference over this, rms px (noise-free data differ by rounding, ~1e-11 px, whose
#: ratio to its predicted σ means nothing).
DIFF_FLOOR_PX = 1e-3
#: Each group needs at least this many views.
MIN_GROUP_VIEWS = 2
_RIDGE = 1e-9


@dataclass
class CrossValidation:
    """The outcome of :func:`cross_validate_fits` (module docstring).

    Attributes
    ----------
    folds : int
    fit_rotation : bool
    groups : list of list of str
        The view names of each group.
    pairs : list of dict
        Per pair of groups: ``groups`` [a, b], ``ratio``, ``observed_rms_px`` (rms |diff| over
        the grid), ``predicted_rms_px`` (sqrt of the mean trace of C_i), ``center`` (observed and
        predicted, px), ``diff`` (:meth:`ProjectionDiff.summary`).
    ratio : float or None
        Over all pairs; None when the check could not run.
    seconds : float
        Its time (the group fits and the comparisons).
    reason : str or None
        Why it did not run.
    diff : ProjectionDiff or None
        The first pair's difference (for the picture).
    predicted_px : ndarray (ny, nx) or None
        The first pair's predicted rms |diff| per grid pixel, sqrt(tr C_i), px (NaN where left out).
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

    @property
    def flagged(self) -> bool:
        """The difference is over :data:`RATIO_LIMIT` times its prediction (and over
        :data:`DIFF_FLOOR_PX`)."""
        return self.ratio is not None and self.ratio > RATIO_LIMIT and self.observed_rms_px > DIFF_FLOOR_PX

    @property
    def observed_rms_px(self) -> float | None:
        return _rms([p["observed_rms_px"] for p in self.pairs])

    @property
    def predicted_rms_px(self) -> float | None:
        return _rms([p["predicted_rms_px"] for p in self.pairs])

    def warning(self) -> str | None:
        """One line when :attr:`flagged`, else None."""
        if not self.flagged:
            return None
        return (f"the lens model (or the board) does not fit the data: fits of disjoint groups of the views project "
                f"{self.observed_rms_px:.3g} px apart (rms over the image), {self.ratio:.3g} times what their sigma "
                f"predicts ({self.predicted_rms_px:.3g} px); try more terms (--estimate, e.g. k3 or rational), "
                "another --model, a board warp (--warp), or views that cover the image better")

    def summary_line(self) -> str:
        what = "two halves" if self.folds == 2 else f"{self.folds} groups"
        if self.ratio is None:
            return f"  lens-model check ({what} of the views): not run: {self.reason}"
        verdict = "does NOT fit" if self.flagged else "fits"
        back = f", {self.restored_points} rejected points taken back" if self.restored_points else ""
        return (f"  lens-model check ({what} of the views{back}): they differ by "
                f"{self.observed_rms_px:.3g} px rms, predicted {self.predicted_rms_px:.3g} px: ratio {self.ratio:.3g} "
                f"(limit {RATIO_LIMIT:g}): the model {verdict}")

    def to_dict(self) -> dict:
        """The JSON form (docs/intrinsics.md, ``cross_validation``)."""
        return {"folds": self.folds, "fit_rotation": self.fit_rotation, "ratio": self.ratio,
                "limit": RATIO_LIMIT, "flagged": self.flagged, "observed_rms_px": self.observed_rms_px,
                "predicted_rms_px": self.predicted_rms_px, "seconds": self.seconds, "reason": self.reason,
                "restored_points": self.restored_points, "groups": self.groups, "pairs": self.pairs}


def _rms(values) -> float | None:
    return float(np.sqrt(np.mean(np.square(values)))) if values else None


def cross_validate_fits(result, refit, *, folds: int = 2, fit_rotation: bool = True,
                        step_px: float | None = None) -> CrossValidation:
    """Fit each group of views alone and compare the groups' projections (module docstring).

    Parameters
    ----------
    result : IntrinsicsResult
        The calibration of all the views.
    refit : callable
        ``refit(indices) -> (camera, intrinsics covariance (P, P))``: the calibration of the views
        ``result.views[indices]`` alone (:func:`calib.intrinsics.solver.cross_validate` gives it).
    folds : int
        Groups, >= 2.
    fit_rotation : bool
        Fit the rotation between the groups' camera frames (default; see
        :mod:`calib.intrinsics.compare`).
    step_px : float, optional
        The grid's spacing (default: the longer side over 40).

    Returns
    -------
    CrossValidation
        With ``ratio`` None and a ``reason`` when a group has fewer than
        :data:`MIN_GROUP_VIEWS` views or cannot be fitted alone.
    """
    start = time.perf_counter()
    folds = int(folds)
    if folds < 2:
        raise ValueError(f"`folds` must be at least 2, got {folds}")
    names = [v.name for v in result.views]
    groups = [list(range(j, len(names), folds)) for j in range(folds)]
    out = CrossValidation(folds, bool(fit_rotation), [[names[k] for k in g] for g in groups])
    if min(len(g) for g in groups) < MIN_GROUP_VIEWS:
        out.reason = (f"{len(names)} views: each of the {folds} groups needs at least {MIN_GROUP_VIEWS}")
        return out
    try:
        fits = [refit(g) for g in groups]
    except CalibrationError as exc:
        out.reason = f"a group of views cannot be fitted alone ({exc})"
        out.seconds = time.perf_counter() - start
        return out
    z_all = []
    for a in range(folds):
        for b in range(a + 1, folds):
            try:
                pair, z, diff, predicted = _compare(result, fits[a], fits[b], fit_rotation, step_px)
            except CalibrationError as exc:  # e.g. a group's distortion folds over the whole image
                out.pairs, out.diff, out.predicted_px = [], None, None
                out.reason = f"groups {a + 1} and {b + 1} cannot be compared ({exc})"
                out.seconds = time.perf_counter() - start
                return out
            pair["groups"] = [a, b]
            out.pairs.append(pair)
            z_all.append(z)
            if out.diff is None:
                out.diff, out.predicted_px = diff, predicted
    out.ratio = float(np.sqrt(np.mean(np.concatenate(z_all)) / 2))
    out.seconds = time.perf_counter() - start
    return out


def _compare(result, fit_a, fit_b, fit_rotation, step_px):
    """One pair: its JSON row, dᵢᵀ C_i⁻¹ dᵢ at the valid grid pixels, the difference, sqrt(tr C_i)."""
    (camera_a, cov_a), (camera_b, cov_b) = fit_a, fit_b
    kw = {"step_px": step_px, "names_a": result.names, "names_b": result.names, "model": result.model}
    weights = None
    if fit_rotation:  # weight the rotation fit by the precision of the difference without it
        raw = projection_diff(camera_a, camera_b, result.image_size, fit_rotation=False, **kw)
        weights = np.zeros(raw.valid.shape)
        weights[raw.jacobians[2]] = 1.0 / np.maximum(_trace(raw.jacobians, cov_a, cov_b), 1e-300)
    diff = projection_diff(camera_a, camera_b, result.image_size, fit_rotation=fit_rotation, weights=weights, **kw)
    C = _covariance(diff.jacobians, cov_a, cov_b)
    tr = np.trace(C, axis1=1, axis2=2)
    C = C + (_RIDGE * tr + 1e-300)[:, None, None] * np.eye(2)
    valid = diff.jacobians[2]
    d = diff.diff_px[valid]
    z = np.einsum("mi,mij,mj->m", d, np.linalg.inv(C), d)
    predicted = np.full(valid.shape, np.nan)
    predicted[valid] = np.sqrt(tr)
    centre = diff.summary()["center_px"]
    # the predicted σ at the image centre: the grid pixel nearest it
    du, dv = np.meshgrid(diff.us - (diff.image_size[0] - 1) / 2, diff.vs - (diff.image_size[1] - 1) / 2)
    j, i = np.unravel_index(np.argmin(np.hypot(du, dv)), valid.shape)
    pair = {"ratio": float(np.sqrt(np.mean(z) / 2)), "observed_rms_px": float(np.sqrt(np.mean(np.sum(d**2, 1)))),
            "predicted_rms_px": float(np.sqrt(np.mean(tr))),
            "center": {"observed_px": centre, "predicted_px": float(predicted[j, i])}, "diff": diff.summary()}
    return pair, z, diff, predicted


def _covariance(jacobians, cov_a, cov_b):
    """C_i (M, 2, 2) of the difference at the valid grid pixels (module docstring)."""
    G_a, G_b = jacobians[:2]
    return G_a @ cov_a @ G_a.transpose(0, 2, 1) + G_b @ cov_b @ G_b.transpose(0, 2, 1)


def _trace(jacobians, cov_a, cov_b):
    return np.trace(_covariance(jacobians, cov_a, cov_b), axis1=1, axis2=2)
