"""Recursive least squares (paper 2, eqs 19–20) against batch least squares."""

import numpy as np
import pytest

from calib import IncrementalExtrinsics, RecursiveLeastSquares, solve_extrinsics
from calib.transforms import rotation_angle_deg
from calib_synth import make_scene, tsai_target


def test_rls_equals_batch_at_every_step_after_the_first_estimate():
    rng = np.random.default_rng(41)
    scene = make_scene(rng, n_points=40, noise_px=0.5)
    inc = IncrementalExtrinsics(scene.camera.replace(focal_mm=None))
    first = None
    worst = 0.0
    for k, (p, uv) in enumerate(zip(scene.p_world, scene.uv_px), start=1):
        res = inc.add(p, uv)
        if k < 6:
            assert res is None
            continue
        first = first or k
        batch = solve_extrinsics(scene.p_world[:k], scene.uv_px[:k], scene.camera.replace(focal_mm=None),
                                 method="linear", pivot=res.pivot)
        assert res.n_lines == batch.n_lines == k * (k - 1) // 2
        worst = max(worst, np.abs(res.world_from_camera - batch.world_from_camera).max() / 1000,
                    abs(res.focal_length_mm / batch.focal_length_mm - 1), abs(res.sx / batch.sx - 1))
    assert first == 6
    assert worst < 1e-9, worst


def test_rls_with_forgetting_equals_exponentially_weighted_batch():
    rng = np.random.default_rng(42)
    A = rng.normal(size=(60, 8)) * rng.uniform(0.1, 10, 8)
    b = A @ rng.normal(size=8) + rng.normal(0, 0.1, 60)
    lam = 0.9
    rls = RecursiveLeastSquares(A[:10], b[:10], forgetting=lam)
    for k in range(10, 60):
        x = rls.update(A[k], b[k])
        age = np.concatenate([np.full(10, k - 9), np.arange(k - 10, -1, -1)])  # first block ages together
        w = np.sqrt(lam ** age)
        x_batch = np.linalg.lstsq(A[: k + 1] * w[:, None], b[: k + 1] * w, rcond=None)[0]
        np.testing.assert_allclose(x, x_batch, rtol=1e-9, atol=1e-12)


def test_incremental_on_coplanar_then_non_coplanar_target():
    # Willson's target order: the z = 0 plane first; RLS starts coplanar, then restarts general.
    rng = np.random.default_rng(43)
    p = tsai_target(5, 5, 20.0, (0.0, 20.0))
    scene = make_scene(rng, n_points=3)
    from calib.transforms import apply_transform, invert_transform
    cam = scene.camera
    uv = cam.project(apply_transform(invert_transform(scene.world_from_camera), p - p.mean(0) + scene.p_world.mean(0)))
    p_world = p - p.mean(0) + scene.p_world.mean(0)
    inc = IncrementalExtrinsics(cam.replace(focal_mm=None))
    systems = []
    for pk, uvk in zip(p_world, uv):
        res = inc.add(pk, uvk)
        systems.append(None if res is None else res.system)
        if res is not None:
            assert rotation_angle_deg(res.world_from_camera[:3, :3], scene.world_from_camera[:3, :3]) < 1e-8
    # The first 5 points are collinear (one grid row), so the pose is first determined by
    # the 7th point (two points of the second row); from then on every point gives a result.
    first = systems.index("coplanar")
    assert first == 6
    assert systems[first:25] == ["coplanar"] * (25 - first)
    assert systems[25] == "coplanar"  # one point off the plane does not yet fix the general system
    assert systems[26:] == ["general"] * 24


def test_forgetting_factor_is_checked():
    from calib import InputError
    with pytest.raises(InputError, match="forgetting"):
        RecursiveLeastSquares(np.eye(3), np.ones(3), forgetting=1.5)


def test_incremental_on_willsons_data_in_file_order_ends_equal_to_batch(data_dir):
    from calib import load_camera
    from calib.io import load_points
    p, uv = load_points(data_dir / "NCC_CD.DAT")
    cam = load_camera(data_dir.parent.parent / "samples" / "camera_star1.yaml").replace(focal_mm=None)
    inc = IncrementalExtrinsics(cam)
    results = [inc.add(pk, uvk) for pk, uvk in zip(p, uv)]
    assert results[99].system == "coplanar"  # the z = 0 plane: 100 points
    assert results[100].system == "coplanar"  # one point off it cannot start the general system (rank 7)
    assert results[101].system == "general"
    batch = solve_extrinsics(p, uv, cam, method="linear")
    last = results[-1]
    assert last.pivot == batch.pivot == "r22"
    np.testing.assert_allclose(last.world_from_camera, batch.world_from_camera, rtol=1e-9, atol=1e-8)
    assert last.focal_length_mm == pytest.approx(batch.focal_length_mm, rel=1e-10)


def test_rls_equals_batch_on_a_tilted_plane():
    """The plane frame depends on the plane only, so RLS (frame fixed by its first points)
    and a batch solve of more points use the same unknowns."""
    rng = np.random.default_rng(44)
    scene = make_scene(rng, n_points=25, coplanar=True, noise_px=0.3)
    cam = scene.camera.replace(focal_mm=None)
    inc = IncrementalExtrinsics(cam, pivot="r22")
    for k, (p, uv) in enumerate(zip(scene.p_world, scene.uv_px), start=1):
        res = inc.add(p, uv)
        if res is None:
            continue
        batch = solve_extrinsics(scene.p_world[:k], scene.uv_px[:k], cam, method="linear", pivot="r22")
        assert res.system == batch.system == "coplanar"
        assert res.focal_length_mm == pytest.approx(batch.focal_length_mm, rel=1e-9)
        np.testing.assert_allclose(res.world_from_camera, batch.world_from_camera, rtol=1e-9, atol=1e-7)
