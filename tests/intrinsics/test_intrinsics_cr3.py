"""The "cr3" covariance of the intrinsics, the linearised delete-one-view jackknife: against its
definition (each view left out, one Gauss-Newton step of the dense problem without it), its
completion by the iid σ when the views are as many as the intrinsics, and the CLI option (the
left photos against the refitted jackknife: test_intrinsics_sigma.py)."""

import json

import numpy as np
import pytest
from badinput import run_calib
from intrinsics_scenes import SIZE, board, project, random_pose

from calib import calibrate_intrinsics
from calib.intrinsics.covariance import ViewBlockCovariance, view_jackknife
from calib.intrinsics.model import ViewModel
from calib.intrinsics.validation import jackknife_covariance, one_step_intrinsics
from calib.io import save_points

TERMS = ("fx", "fy", "cx", "cy")


def _noisy_views(rng, n_views, noise_px=0.3, shared_px=0.3):
    """Views of a 9 x 7 board with iid noise plus a smooth shift of each view's own."""
    p = board()
    out = []
    for _ in range(n_views):
        uv = project("opencv", random_pose(rng), p)
        c = (uv - uv.mean(axis=0)) / 300.0
        basis = np.column_stack([np.ones(len(c)), c, c * c])
        out.append((p, uv + rng.normal(0, noise_px, uv.shape) + basis @ rng.normal(0, shared_px / 2, (5, 2))))
    return out


def _models_a_poses(res):
    models = [ViewModel(res.model, res.names, res.values, res.camera, v.p_view_mm, v.uv_px, res.board_extent)
              for v in res.views]
    P = len(res.names)
    return models, res.x[:P].copy(), res.x[P:].reshape(-1, 6).copy()


def _dense_gauss_newton_jackknife(models, a, poses):
    """Each view k left out: one Gauss-Newton step of the dense problem (intrinsics and the other
    poses) from the full minimum; the jackknife covariance of the intrinsics' steps."""
    P, K = len(a), len(models)
    steps = []
    for k in range(K):
        rest = [j for j in range(K) if j != k]
        rows, res = [], []
        for i, j in enumerate(rest):
            r, B, A = models[j].evaluate(a, poses[j])
            J = np.zeros((len(r), P + 6 * len(rest)))
            J[:, :P], J[:, P + 6 * i:P + 6 * i + 6] = A, B
            rows.append(J)
            res.append(r)
        J, r = np.vstack(rows), np.concatenate(res)
        steps.append(np.linalg.solve(J.T @ J, -J.T @ r)[:P])
    return jackknife_covariance(a + np.array(steps))


def test_cr3_is_the_dense_gauss_newton_delete_one_view_jackknife():
    rng = np.random.default_rng(31)
    res = calibrate_intrinsics(_noisy_views(rng, 10, 0.1, 0.5), image_size=SIZE, warp=False, covariance="cr3",
                               validation=False)
    cov = res.covariance_blocks
    assert cov.method == "cr3" and cov.n_views - 1 >= cov.n_intrinsics  # full rank: no completion
    models, a, poses = _models_a_poses(res)
    dense = _dense_gauss_newton_jackknife(models, a, poses)
    np.testing.assert_allclose(cov.intrinsics, dense, rtol=1e-6, atol=1e-9 * np.abs(dense).max())
    # the one-step leave-one-view-out validation is the same jackknife
    one = jackknife_covariance(one_step_intrinsics(models, a, poses, cov.V_inv))
    np.testing.assert_allclose(cov.intrinsics, one, rtol=1e-8, atol=1e-12 * np.abs(one).max())
    # shared errors: larger than the iid σ; and so the projection σ (the blocks follow Σ_aa)
    assert all(res.sigma[n] > 1.2 * res.sigma_iid[n] for n in TERMS)
    assert "CR3" in res.summary() and res.to_dict()["uncertainty"]["method"] == "cr3"


def test_cr3_with_as_many_views_as_intrinsics_is_completed_by_the_iid_sigma():
    """K = P views (the board warp on): the jackknife has rank K − 1, and in the metric of σ² S⁻¹
    its one zero eigenvalue is raised to 1; the others are its own. One view fewer: the iid σ."""
    rng = np.random.default_rng(32)
    vs = _noisy_views(rng, 10)
    res = calibrate_intrinsics(vs, image_size=SIZE, covariance="cr3", validation=False)
    cov = res.covariance_blocks
    P, K = cov.n_intrinsics, cov.n_views
    assert (P, K) == (10, 10) and cov.method == "cr3"
    models, a, poses = _models_a_poses(res)
    jack = _dense_gauss_newton_jackknife(models, a, poses)
    L = np.linalg.cholesky(cov.scale * cov.S_inv)
    Li = np.linalg.inv(L)
    w_jack = np.linalg.eigvalsh(Li @ jack @ Li.T)
    w_out = np.linalg.eigvalsh(Li @ cov.intrinsics @ Li.T)
    assert np.all(np.abs(w_jack[:P - K + 1]) < 1e-8 * w_jack[-1])  # rank K − 1
    expected = np.sort(np.concatenate([np.ones(P - K + 1), w_jack[P - K + 1:]]))
    np.testing.assert_allclose(w_out, expected, rtol=1e-6)
    # the completion only adds: Σ − jackknife is positive semi-definite
    assert np.linalg.eigvalsh(cov.intrinsics - jack).min() > -1e-6 * np.abs(jack).max()
    fewer = calibrate_intrinsics(vs[:9], image_size=SIZE, covariance="cr3", validation=False)
    assert fewer.covariance_blocks.method == "iid" and fewer.sigma == fewer.sigma_iid


def test_cr3_is_undefined_when_leaving_a_view_out_leaves_the_intrinsics_undetermined():
    """Two intrinsics; the second seen by one view only: without it S − S_k is singular."""
    blocks = np.array([np.diag([1.0, 1.0]), np.diag([1.0, 0.0]), np.diag([1.0, 0.0])])
    scores = np.array([[0.1, 0.2], [-0.05, 0.0], [-0.05, -0.2]])
    S_inv = np.linalg.inv(blocks.sum(axis=0))
    cov = ViewBlockCovariance(S_inv, np.zeros((3, 2, 6)), np.tile(np.eye(6), (3, 1, 1)), 1.0)
    assert view_jackknife(cov, scores, blocks) is None


def test_too_few_views_for_cr3_keep_the_iid_sigma():
    rng = np.random.default_rng(33)
    vs = _noisy_views(rng, 3)
    res = calibrate_intrinsics(vs[:2], image_size=SIZE, estimate="fx,fy", warp=False, covariance="cr3",
                               validation=False)
    assert len(res.names) == 2 and res.covariance_blocks.method == "iid"  # 2 views: below MIN_CR3_VIEWS
    res = calibrate_intrinsics(vs, image_size=SIZE, estimate="fx,fy", warp=False, covariance="cr3",
                               validation=False)
    assert res.covariance_blocks.method == "cr3"


def test_cli_covariance_option(tmp_path):
    rng = np.random.default_rng(34)
    paths = []
    for k, (p, uv) in enumerate(_noisy_views(rng, 9)):
        paths.append(tmp_path / f"v{k}.txt")
        save_points(paths[-1], p, uv)
    sigma = {}
    for method in ("cr2", "cr3", "iid", "vc"):
        out = run_calib("intrinsics", "--points", *paths, "--image-size", "1280,960", "--no-warp", "--no-validation",
                        "--covariance", method, "--json", tmp_path / f"{method}.json", cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        unc = json.loads((tmp_path / f"{method}.json").read_text())["uncertainty"]
        assert unc["method"] == method
        sigma[method] = unc["sigma"]
    views = [(np.loadtxt(p)[:, :3], np.loadtxt(p)[:, 3:5]) for p in paths]
    api = calibrate_intrinsics(views, image_size=SIZE, warp=False, covariance="cr3", validation=False)
    assert sigma["cr3"] == pytest.approx(api.sigma, rel=1e-9)
    assert sigma["iid"] == pytest.approx(api.sigma_iid, rel=1e-9)
    bad = run_calib("intrinsics", "--points", *paths, "--image-size", "1280,960", "--covariance", "cr9", cwd=tmp_path)
    assert bad.returncode != 0 and "--covariance" in bad.stderr and "Traceback" not in bad.stderr
