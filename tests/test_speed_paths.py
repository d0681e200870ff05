"""The fast paths give the results the code gave before them: on two seeded scenes (a planar
view of 2000 points, a non-coplanar view of 150), the refined pose and f equal to 1e-9 the
values that calib 0.2.0.dev0 computed before the thin SVD of the plane frame and the other
speed changes (recorded with that code, commit 236f26c), and the library's thread limit leaves
the results and the caller's BLAS threads as they were."""

from __future__ import annotations

import numpy as np
import pytest

from calib import solve_extrinsics
from calib.extrinsics import plane_frame
from calib.lsq import SIGMA_TOL
from calib.transforms import rvec_from_matrix
from calib_synth.scenes import CAMERAS, make_scene
from calib_synth.studies.speed import speed_scene

#: (scene, f): (rvec, t) of camera_from_world (rad, mm) and f (mm, None when fixed), from commit 236f26c
BEFORE = {
    ("planar2000", "fixed"): ([-1.8023729332173402, 2.17041604765635, 0.5830898672468736],
                              [-43.39169241929442, 23.325963071904173, 852.8139082277966], None),
    ("planar2000", "free"): ([-1.8023740750363082, 2.1704174088289245, 0.583088604457808],
                             [-43.3915285314287, 23.326339764940897, 852.8983036178821], 25.002842528183823),
    ("n150", "fixed"): ([-0.5044137231447938, -0.11004459461836145, -0.18263148151682154],
                        [-86.74573868650725, 21.064061206319163, 708.0214527206533], None),
    ("n150", "free"): ([-0.5044246321948487, -0.11009097616212307, -0.18264348340355546],
                       [-86.74410294717151, 21.06289150127072, 710.7889887905764], 25.093787767981148),
}


def scene(name: str):
    if name == "planar2000":
        return make_scene(np.random.default_rng([0, 2000, 1]), n_points=2000, coplanar=True, noise_px=0.5,
                          camera=CAMERAS["photometrics-star-i"], focal_mm=25.0, extent_mm=200.0)
    return speed_scene(150)


@pytest.mark.parametrize("name,focal", sorted(BEFORE))
def test_the_refined_minimum_is_the_one_before(name, focal):
    sc = scene(name)
    camera = sc.camera if focal == "fixed" else sc.camera.replace(focal_mm=None)
    r = solve_extrinsics(sc.p_world, sc.uv_px, camera, method="refined", fix_focal=focal == "fixed")
    rvec, t, f = BEFORE[name, focal]
    cfw = r.camera_from_world
    np.testing.assert_allclose(rvec_from_matrix(cfw[:3, :3]), rvec, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cfw[:3, 3], t, rtol=0, atol=1e-9 * np.linalg.norm(t))
    if f is not None:
        assert r.focal_length_mm == pytest.approx(f, rel=1e-9, abs=0)


#: MSAC (refined, f known) on the robust study's first scene with 10% outliers (its seed 0): rvec and t of
#: camera_from_world, the derived threshold (px) and the rejected points, computed before the speed-ups of
#: MSAC's subset solves (points checked once, the local optimisation's fits without a Result). Since the
#: refinement on the inliers starts from the best hypothesis rather than from the linear solution, it
#: stops at another point within its tolerance (SIGMA_TOL σ) of the same minimum: the pose is compared
#: in σ, the threshold (5 robust σ of the residuals) to 1e-5.
ROBUST_BEFORE = ([0.41522798143014983, -2.6848894991052035, -0.569308559987347],
                 [-75.60503861682372, 38.51850890039771, 1007.5256975410247], 1.6515338962815973,
                 [1, 3, 7, 17, 25, 28, 47, 57, 64, 80])


def test_the_robust_pose_is_the_one_before():
    rng = np.random.default_rng(0)
    sc = make_scene(np.random.default_rng(rng.integers(1 << 31)), n_points=100, noise_px=0.3, focal_mm=25.0)
    uv = sc.uv_px.copy()
    bad = rng.choice(100, 10, replace=False)
    uv[bad] += rng.uniform(20, 80, (10, 2)) * rng.choice([-1, 1], (10, 2))
    r = solve_extrinsics(sc.p_world, uv, sc.camera, fix_focal=True, method="refined", robust=True)
    rvec, t, threshold, rejected = ROBUST_BEFORE
    assert np.flatnonzero(~r.inliers).tolist() == rejected == sorted(bad.tolist())
    assert r.inlier_threshold_px == pytest.approx(threshold, rel=1e-5)
    cfw = r.camera_from_world
    sigma = np.sqrt(np.diag(r.uncertainty["covariance"]["matrix"]))  # of rvec and t of camera_from_world
    assert np.all(np.abs(rvec_from_matrix(cfw[:3, :3]) - rvec) < SIGMA_TOL * sigma[:3])
    assert np.all(np.abs(cfw[:3, 3] - t) < SIGMA_TOL * sigma[3:6])


def test_the_thin_svd_plane_frame_is_the_full_one():
    # the frame from the full SVD (as before), written out: the normal is V's last row
    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    p = np.column_stack([rng.uniform(-100, 100, (300, 2)), np.zeros(300)]) @ R.T + [5.0, -7.0, 400.0]
    c = p.mean(axis=0)
    normal = np.linalg.svd(p - c)[2][2]
    normal = normal if normal[np.argmax(np.abs(normal))] > 0 else -normal
    T = plane_frame(p)
    np.testing.assert_allclose(T[:3, 2], normal, rtol=0, atol=1e-14)
    np.testing.assert_allclose(T[:3, 3], (c @ normal) * normal, rtol=0, atol=1e-11)
    np.testing.assert_allclose((p - T[:3, 3]) @ T[:3, 2], 0.0, atol=1e-10)  # z = 0 in the plane frame


def test_single_threaded_sets_one_blas_thread_and_restores_the_callers():
    from threadpoolctl import threadpool_info, threadpool_limits

    from calib.lsq import blas_libraries, single_threaded

    assert blas_libraries(), "no BLAS library found (numpy's at least is loaded)"
    with threadpool_limits(2, user_api="blas"):
        before = {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
        with single_threaded():
            inside = {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
            with single_threaded():  # nested, as MSAC's minimal solves are
                pass
            assert {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"} == inside
        after = {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    assert set(inside.values()) == {1}
    assert after == before
