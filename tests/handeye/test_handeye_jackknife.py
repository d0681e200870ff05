"""The station jackknife at any number of stations: the one the calibration reports (every
station left out, one Gauss–Newton step each above 50 stations) and the subsampled one (50
exact refits, scaled for n) against the full jackknife of exact leave-one-out refits."""

from __future__ import annotations

import numpy as np
import pytest

import calib.handeye.validation as validation
from calib.handeye import calibrate_hand_eye
from calib_synth.cell import make_cell

#: The band the jackknife σ must keep around the full exact-refit one, per axis. The one-step
#: refits agree with it to 5e-4 (measured at n = 60, 120, 250); a subsample of 50 stations
#: carries a sampling error of about 1/sqrt(2·49) = 10 % of σ.
BAND = (0.8, 1.25)


def _validation(cell, views, monkeypatch, refit_max, max_folds):
    """The validation with exact refits up to ``refit_max`` stations (else the reported steps)."""
    monkeypatch.setattr(validation, "EXACT_LOO_REFITS", len(views) <= refit_max)
    monkeypatch.setattr(validation, "MAX_LOO_FOLDS", max_folds)
    return calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                              robot_model="exact").validation


def _ratios(a, b):
    """a's jackknife σ over b's, every axis of every transform."""
    return np.concatenate([np.divide(a["jackknife"][name][k], b["jackknife"][name][k])
                           for name in b["jackknife"] for k in ("rotation_deg", "position_mm")])


@pytest.mark.parametrize("n", [60, 120, 250])
def test_jackknife_matches_the_full_exact_refit_jackknife(n, monkeypatch):
    rng = np.random.default_rng(7)
    cell = make_cell(rng, n, robot_noise=(0.002, 0.01))
    views = cell.views(0.3, rng)
    reported = _validation(cell, views, monkeypatch, 50, 50)
    full = _validation(cell, views, monkeypatch, 10**6, 10**6)  # n exact refits
    sampled = _validation(cell, views, monkeypatch, 10**6, 50)  # 50 exact refits, evenly spaced
    assert reported["loo"]["one_step"] and reported["loo"]["n_folds"] == full["loo"]["n_folds"] == n
    assert not reported["loo"]["subsampled"] and sampled["loo"]["subsampled"]
    assert sampled["loo"]["n_folds"] == 50
    np.testing.assert_allclose(_ratios(reported, full), 1.0, atol=5e-3)
    q = _ratios(sampled, full)
    assert BAND[0] < q.min() and q.max() < BAND[1], q
    # the subsample's own (K-1)/K scaling, as before, understates σ by sqrt((K-1)/(n-1))
    K = 50
    old = q * np.sqrt((K - 1) / K * n * (K - 1)) / (n - 1)
    if n >= 120:
        assert old.max() < BAND[0], old
