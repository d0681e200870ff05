"""The statistic of the lens-model check (calib.intrinsics.crossval): the chi-square of the
difference of two group fits over the grid against its definition and its reference
distribution, the grid pixels it covers, the two splits of the views, and seeded renders: lenses
the default terms cannot follow flagged, an adequate lens (flat or bent board) not."""

import numpy as np
import pytest
from scipy import stats

from calib.intrinsics.crossval import RATIO_LIMIT, chi_square, covered, split_views
from calib_synth.studies.intrinsics_crossval import BOW_MM, run_trial, true_camera


def _problem(rng, M=40, P=6):
    G = rng.normal(size=(M, 2, P))
    G[:, :, -1] = 0.0  # a term the projection does not see (as the board warp)
    A = rng.normal(size=(P, P))
    return G, A @ A.T + 0.1 * np.eye(P)


def test_chi_square_is_the_mahalanobis_distance_with_the_pseudo_inverse():
    rng = np.random.default_rng(0)
    G, cov = _problem(rng)
    d = rng.normal(size=(len(G), 2))
    chi2, dof = chi_square(d, G, cov)
    Gf = G.reshape(-1, G.shape[2])
    C = Gf @ cov @ Gf.T  # (2M, 2M), rank 5
    assert dof == np.linalg.matrix_rank(C) == 5
    assert chi2 == pytest.approx(d.ravel() @ np.linalg.pinv(C, rcond=1e-10, hermitian=True) @ d.ravel(), rel=1e-8)
    # in the range of G: the Mahalanobis distance of the parameter difference in the seen terms
    delta = rng.normal(size=G.shape[2])
    chi2, _ = chi_square(Gf @ delta, G, cov)
    seen = slice(0, 5)
    assert chi2 == pytest.approx(delta[seen] @ np.linalg.solve(cov[seen, seen], delta[seen]), rel=1e-8)


def test_chi_square_follows_its_reference_distribution():
    """d = G δ, δ ~ N(0, cov): chi-square with rank(G cov Gᵀ) degrees of freedom; what lies
    outside the range of G (no difference of two lenses of the model) does not count."""
    rng = np.random.default_rng(1)
    G, cov = _problem(rng)
    Gf = G.reshape(-1, G.shape[2])
    L = np.linalg.cholesky(cov)
    outside = np.linalg.svd(Gf, full_matrices=True)[0][:, 6:]  # orthogonal to the range of G
    values = []
    for _ in range(4000):
        d = Gf @ (L @ rng.normal(size=G.shape[2])) + outside @ rng.normal(size=outside.shape[1])
        values.append(chi_square(d, G, cov)[0])
    values = np.array(values)
    assert np.mean(values) == pytest.approx(5.0, rel=0.04) and np.var(values) == pytest.approx(10.0, rel=0.12)
    assert abs(np.mean(values > stats.chi2.ppf(0.95, 5)) - 0.05) < 0.012
    # the check's limit: ratio 2, chi2 over 4 r: about 1e-4 for r = 8
    assert stats.chi2.sf(4 * 8, 8) < 2e-4


def test_the_grid_pixels_inside_the_hull_of_the_points():
    from calib.camera import Camera
    from calib.intrinsics.compare import projection_diff

    camera = Camera.from_camera_matrix(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))
    diff = projection_diff(camera, camera, (640, 480), step_px=40)
    inside = covered(diff, [np.array([[100.0, 100], [500, 100]]), np.array([[500.0, 400], [100, 400]])])
    uu, vv = np.meshgrid(diff.us, diff.vs)
    assert np.array_equal(inside, (uu >= 100) & (uu <= 500) & (vv >= 100) & (vv <= 400))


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
    ("rational", 0, 6.015, "radius"), ("rational", 1, 7.9403, "radius"),
    ("thin-prism", 0, 4.0332, "radius"), ("thin-prism", 1, 5.1653, "radius"),
    ("adequate", 0, 0.6728, "order"), ("adequate", 1, 0.7913, "order"),
    ("adequate-bent", 0, 0.6734, "order"), ("adequate-bent", 1, 0.7858, "order")])
def test_seeded_renders_model_error_flagged_adequate_not(case, seed, ratio, split):
    """12 views, 0.2 px noise, calibrate_intrinsics' defaults (the warp estimated, outliers
    dropped), the check as calibrate_intrinsics runs it."""
    t = run_trial(true_camera(case), 12, 0.2, np.random.default_rng(100 + seed), bow_mm=BOW_MM.get(case))
    assert t["ratio"] == pytest.approx(ratio, rel=2e-3) and t["split"] == split
    wrong = case in ("rational", "thin-prism")
    assert t["flagged"] == (ratio > RATIO_LIMIT) == wrong
    # the default terms follow the adequate lens (and the warp the bent board) exactly; not the others
    assert (t["model_error_rms_px"] > 0.3) if wrong else (t["model_error_rms_px"] < 1e-9)


def test_the_study_refuses_an_unknown_case():
    import subprocess
    import sys

    args = [sys.executable, "-m", "calib_synth.study", "intrinsics-crossval", "--cases", "adequate,fisheye"]
    out = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "unknown case 'fisheye'" in out.stderr and "Traceback" not in out.stderr
