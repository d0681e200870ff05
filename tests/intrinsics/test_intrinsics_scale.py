"""Many views: the covariance kept in its view blocks (O(K)), the projection uncertainty from
them equal to the dense product, and the results those of the code before."""

import numpy as np
import pytest
from intrinsics_scenes import OPENCV_START, SIZE, TSAI_START, views

from calib import calibrate_intrinsics
from calib.intrinsics import projection_sigma_px
from calib.intrinsics.covariance import ViewBlockCovariance
from calib.intrinsics.solver import covariance_blocks, covariance_of
from calib_synth.studies.intrinsics import IMAGE_SIZE, make_views

#: calibrate_intrinsics(make_views(30, 0.3, default_rng(2103)), f = 1000 px start, image_size=IMAGE_SIZE)
#: by the code before the covariance was kept in blocks: fx, fy, cx, cy, k1, k2, p1, p2; their sigmas;
#: projection sigma (px) at the centre, its max, the four corners.
BEFORE_VALUES = [1099.634300109801, 1089.610840832945, 651.7725584013974, 470.1609290147851, -0.12115765754402961,
                 0.08241238520581776, 0.0003902350925185416, 1.2156124042126458e-05]
BEFORE_SIGMAS = [1.2008370657403207, 1.1601617992723499, 1.5421242489421632, 1.1300405717186504,
                 0.0024322056358510933, 0.010540071614291642, 0.00025139997983658933, 0.00033629358520294615]
BEFORE_PROJECTION = [0.020652507205104614, 2.294019039276944, 2.0868360824781593, 1.803541197707383,
                     2.0007790646389996, 2.294019039276944]
TERMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def _study_calibration():
    from calib.camera import Camera

    start = Camera.from_camera_matrix(np.array([[1000.0, 0, 640], [0, 1000.0, 480], [0, 0, 1]]))
    return calibrate_intrinsics(make_views(30, 0.3, np.random.default_rng(2103)), start, image_size=IMAGE_SIZE,
                                warp=False)


def test_results_are_those_before():
    """The fit and its iid sigmas bitwise, the projection sigma (now from the blocks) to 1e-9."""
    res = _study_calibration()
    assert [res.values[n] for n in TERMS] == BEFORE_VALUES
    assert [res.sigma_iid[n] for n in TERMS] == BEFORE_SIGMAS
    res.covariance_blocks = res.covariance_blocks.iid()
    ps = res.projection_sigma()
    np.testing.assert_allclose([ps["center"], ps["max"], *ps["corners"]], BEFORE_PROJECTION, rtol=1e-9)


def test_json_and_projection_map_never_make_the_dense_covariance(monkeypatch):
    res = _study_calibration()
    dense = res.covariance_blocks.dense()

    def refuse(self):
        raise AssertionError("the dense (P + 6K)^2 covariance was made")

    monkeypatch.setattr(ViewBlockCovariance, "dense", refuse)
    d = res.to_dict()
    res.projection_sigma_map()
    P = len(res.names)
    assert d["uncertainty"]["covariance"]["matrix"] == dense[:P, :P].tolist()
    assert res.sigma == dict(zip(res.names, np.sqrt(dense.diagonal()[:P]).tolist()))


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_projection_sigma_from_blocks_equals_the_dense_product(model):
    rng = np.random.default_rng(31 if model == "opencv" else 32)
    kinds = ["planar"] * 7 if model == "opencv" else ["3d", "planar", "planar", "3d", "planar"]
    vs, _ = views(model, kinds, rng)
    noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
    res = calibrate_intrinsics(noisy, OPENCV_START if model == "opencv" else TSAI_START, model=model,
                               image_size=SIZE)
    uv = rng.uniform([0, 0], SIZE, (300, 2))
    args = (res.camera, model, res.names)
    for distance in (300.0, 550.0, 2000.0):
        blocked = projection_sigma_px(*args, res.covariance_blocks, res.camera_from_view, uv, distance)
        dense = projection_sigma_px(*args, res.covariance, res.camera_from_view, uv, distance)
        np.testing.assert_allclose(blocked, dense, rtol=1e-9)


def test_block_covariance_is_the_dense_one_and_its_quadratic_form():
    """dense() is covariance_of's matrix; G Σ Gᵀ from the blocks equals the dense product for any G."""
    rng = np.random.default_rng(5)
    vs, _ = views("opencv", ["planar"] * 6, rng)
    res = calibrate_intrinsics([(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs], OPENCV_START, warp=False)
    from calib.intrinsics.model import ViewModel, start_values
    from calib.intrinsics.solver import linearise

    fixed = start_values("opencv", OPENCV_START)
    models = [ViewModel("opencv", res.names, fixed, OPENCV_START, f.p_view_mm, f.uv_px) for f in res.views]
    _, blocks, _ = linearise(models, res.x[:8], res.x[8:].reshape(-1, 6))
    cov, cond = covariance_blocks(blocks, res.names, 0.7)
    dense, cond_dense = covariance_of(blocks, res.names, 0.7)
    assert cond == cond_dense and np.array_equal(cov.dense(), dense)
    assert cov.shape == dense.shape and np.array_equal(cov.intrinsics, dense[:8, :8])
    G = rng.normal(size=(50, 3, dense.shape[0]))
    H, D = np.zeros((50, 3, 8)), np.zeros((50, 3, 3))
    for k in range(cov.n_views):
        cov.pose_terms(k, G[:, :, 8 + 6 * k:14 + 6 * k], H, D)
    expected = G @ dense @ G.transpose(0, 2, 1)
    np.testing.assert_allclose(cov.quadratic_form(G[:, :, :8], H, D), expected, rtol=1e-9,
                               atol=1e-12 * np.abs(expected).max())
