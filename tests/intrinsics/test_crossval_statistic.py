"""The statistic of the lens-model check (calib.intrinsics.crossval): the Wald test of two group
fits' lens terms against its definition, its reference distribution and the grid's Mahalanobis
distance it equals to first order, the two splits of the views, and seeded renders: lenses the
default terms cannot follow flagged, an adequate lens (flat or bent board) not."""

import numpy as np
import pytest
from scipy import stats

from calib.intrinsics.crossval import RATIO_LIMIT, split_views, wald
from calib_synth.studies.intrinsics_crossval import BOW_MM, run_trial, true_camera


def _covariance(rng, P=8):
    A = rng.normal(size=(P, P)) * np.logspace(0, -4, P)[:, None]  # terms of very different units
    return A @ A.T + 1e-10 * np.diag(np.logspace(0, -8, P))


def test_wald_is_the_mahalanobis_distance_of_the_terms():
    rng = np.random.default_rng(0)
    cov = _covariance(rng)
    delta = rng.normal(size=8) * np.logspace(0, -4, 8)
    chi2, dof = wald(delta, cov)
    assert dof == 8 and chi2 == pytest.approx(delta @ np.linalg.solve(cov, delta), rel=1e-8)
    # a covariance of rank 5 (three combinations undetermined): the pseudo-inverse, 5 degrees of freedom
    B = rng.normal(size=(8, 5))
    low = B @ B.T
    chi2, dof = wald(B @ rng.normal(size=5), low)
    assert dof == 5
    d = B @ rng.normal(size=5)
    assert wald(d, low)[0] == pytest.approx(d @ np.linalg.pinv(low, rcond=1e-10, hermitian=True) @ d, rel=1e-7)


def test_wald_is_the_grid_mahalanobis_distance_to_first_order():
    """d = Ḡ δ over a grid, C = Ḡ Σ Ḡᵀ (rank 8 of 2M): dᵀ C⁺ d = δᵀ Σ⁻¹ δ (module docstring)."""
    rng = np.random.default_rng(2)
    cov = _covariance(rng)
    G = rng.normal(size=(2 * 50, 8)) / np.logspace(0, -4, 8)
    delta = rng.normal(size=8) * np.logspace(0, -4, 8)
    d = G @ delta
    C = G @ cov @ G.T
    assert d @ np.linalg.pinv(C, rcond=1e-12, hermitian=True) @ d == pytest.approx(wald(delta, cov)[0], rel=1e-5)


def test_wald_follows_its_reference_distribution():
    """δ ~ N(0, Σ): chi-square with 8 degrees of freedom."""
    rng = np.random.default_rng(1)
    cov = _covariance(rng)
    L = np.linalg.cholesky(cov)
    values = np.array([wald(L @ rng.normal(size=8), cov)[0] for _ in range(4000)])
    assert np.mean(values) == pytest.approx(8.0, rel=0.04) and np.var(values) == pytest.approx(16.0, rel=0.12)
    assert abs(np.mean(values > stats.chi2.ppf(0.95, 8)) - 0.05) < 0.012
    # the check's limit: ratio 2, chi2 over 4 r: about 1e-4 for r = 8
    assert stats.chi2.sf(4 * 8, 8) < 2e-4


def test_the_two_splits_of_the_views():
    size = (101, 81)
    centre = np.array([50.0, 40.0])
    offsets = [30.0, 0.0, 5.0, 20.0, 10.0, 25.0, 1.0]  # distance of each view's points from the centre
    uv = [centre + np.array([[r, 0.0], [0.0, r]]) for r in offsets]
    assert split_views(uv, size, 2, "order") == [[0, 2, 4, 6], [1, 3, 5]]
    # central views against outer ones
    assert split_views(uv, size, 2, "radius") == [[1, 2, 4, 6], [0, 3, 5]]
    assert split_views(uv, size, 3, "radius") == [[1, 2, 6], [3, 4], [0, 5]]
    with pytest.raises(ValueError, match="split"):
        split_views(uv, size, 2, "random")


@pytest.mark.parametrize("case, seed, ratio, split", [
    ("rational", 0, 6.1271, "radius"), ("rational", 1, 7.8365, "radius"),
    ("thin-prism", 0, 3.9407, "radius"), ("thin-prism", 1, 5.2793, "radius"),
    ("adequate", 0, 0.6717, "order"), ("adequate", 1, 0.7933, "order"),
    ("adequate-bent", 0, 0.6722, "order"), ("adequate-bent", 1, 0.7878, "order")])
def test_seeded_renders_model_error_flagged_adequate_not(case, seed, ratio, split):
    """12 views, 0.2 px noise, calibrate_intrinsics' defaults (the warp estimated, outliers
    dropped), the check as calibrate_intrinsics runs it."""
    t = run_trial(true_camera(case), 12, 0.2, np.random.default_rng(100 + seed), bow_mm=BOW_MM.get(case))
    assert t["ratio"] == pytest.approx(ratio, rel=2e-3) and t["split"] == split
    wrong = case in ("rational", "thin-prism")
    assert t["flagged"] == (ratio > RATIO_LIMIT) == wrong
    # the default terms follow the adequate lens (and the warp the bent board) exactly; not the others
    assert (t["model_error_rms_px"] > 0.3) if wrong else (t["model_error_rms_px"] < 1e-9)
