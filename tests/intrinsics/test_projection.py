"""Projection uncertainty: Jacobians against finite differences, the first-order σ against
sampling from the covariance, its scaling and its dependence on distance."""

import numpy as np
import pytest

from calib.camera import Camera
from calib.errors import InputError
from calib.intrinsics.projection import (
    camera_with,
    intrinsic_values,
    project_with_jacobian,
    projection_sigma_map,
    projection_sigma_px,
    projection_sigma_summary,
)
from calib.transforms import apply_transform, make_transform, matrix_from_rvec, rvec_from_matrix
from calib_synth.studies.intrinsics_accuracy import crlb

SIZE = (1280, 960)
NAMES = {"opencv": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"), "tsai": ("f", "sx", "cx", "cy", "kappa1")}


def make_camera(model):
    if model == "opencv":
        K = np.array([[1100.0, 0, 650.0], [0, 1090.0, 470.0], [0, 0, 1]])
        return Camera.from_camera_matrix(K, [-0.12, 0.08, 4e-4, -3e-4, -0.01], pixel_size_mm=0.005)
    return Camera(ncx=1280, nfx=1280, sensor_dx_mm=0.005, sensor_dy_mm=0.005, cx=645.0, cy=478.0, sx=1.01,
                  focal_mm=5.5, kappa1=4e-3)


def make_views(n_views, rng, distance_mm=500.0):
    """Tilted views of a 9 × 7 planar grid (30 mm pitch), (p_view, camera_from_view) pairs."""
    g = np.stack(np.meshgrid(np.arange(9) - 4.0, np.arange(7) - 3.0), -1).reshape(-1, 2) * 30.0
    p_view = np.column_stack([g, np.zeros(len(g))])
    views = []
    for _ in range(n_views):
        axis = rng.normal(size=3)
        axis[2] = 0.3 * axis[2]
        R = matrix_from_rvec(np.radians(rng.uniform(15, 35)) * axis / np.linalg.norm(axis))
        centre = np.array([rng.uniform(-160, 160), rng.uniform(-120, 120), distance_mm * rng.uniform(0.9, 1.1)])
        views.append((p_view, make_transform(R, centre)))
    return views


def calibration(model, n_views=6, sigma_px=0.3, seed=1):
    """The covariance σ² (JᵀJ)⁻¹ at the truth of a synthetic calibration."""
    cam = make_camera(model)
    names = NAMES[model]
    views = make_views(n_views, np.random.default_rng(seed))
    poses = [T for _, T in views]
    cov = crlb(cam, model, names, views[0][0], poses, sigma_px)[1]  # every view sees the same grid
    return cam, names, cov, poses


def perturbed_projection(cam, model, names, poses, x, p_views):
    """The pixel of each point, reprojected from each view's frame through the intrinsics and
    poses of ``x``, averaged over the views (Camera.project: independent of the Jacobians)."""
    ni = len(names)
    c = camera_with(cam, model, names, x[:ni])
    uv = 0.0
    for k, p_view in enumerate(p_views):
        T = make_transform(matrix_from_rvec(x[ni + 6 * k:ni + 6 * k + 3]), x[ni + 6 * k + 3:ni + 6 * k + 6])
        uv = uv + c.project(apply_transform(T, p_view))
    return uv / len(p_views)


def nominal_x(cam, model, names, poses):
    return np.concatenate([intrinsic_values(cam, model, names)]
                          + [np.concatenate([rvec_from_matrix(T[:3, :3]), T[:3, 3]]) for T in poses])


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_jacobian_matches_finite_differences(model):
    cam, names = make_camera(model), NAMES[model]
    p, T = make_views(1, np.random.default_rng(3))[0]
    uv, d_intr, d_pose = project_with_jacobian(cam, model, names, T, p)
    np.testing.assert_allclose(uv, cam.project(apply_transform(T, p)), atol=1e-9)
    x0 = nominal_x(cam, model, names, [T])
    values = x0[:len(names)]
    # steps 1e-6 of each parameter's scale; central differences: error ~ h², rounding ~ eps/h
    scale = np.concatenate([np.maximum(np.abs(values), 1.0), [1.0] * 3, [100.0] * 3])
    J = np.concatenate([d_intr, d_pose], axis=2)
    for i in range(len(x0)):
        h = 1e-6 * scale[i]
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        fd = (perturbed_projection(cam, model, names, [T], xp, [p])
              - perturbed_projection(cam, model, names, [T], xm, [p])) / (2 * h)
        np.testing.assert_allclose(J[:, :, i], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max() + 1e-9,
                                   err_msg=f"column {i}")


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_first_order_sigma_matches_sampling(model):
    cam, names, cov, poses = calibration(model)
    uv = np.array([[640.0, 480.0], [20.0, 15.0], [1260.0, 940.0], [300.0, 800.0]])
    distance = 700.0
    sigma = projection_sigma_px(cam, model, names, cov, poses, uv, distance)
    xy = cam.pixels_to_image_mm(uv) / cam.focal_mm
    p_cam = distance * np.column_stack([xy, np.ones(len(uv))])
    p_views = [apply_transform(np.linalg.inv(T), p_cam) for T in poses]
    x0 = nominal_x(cam, model, names, poses)
    np.testing.assert_allclose(perturbed_projection(cam, model, names, poses, x0, p_views), uv, atol=1e-6)
    rng = np.random.default_rng(7)
    n = 3000
    samples = rng.multivariate_normal(x0, cov, size=n)
    q = np.array([perturbed_projection(cam, model, names, poses, s, p_views) for s in samples])  # (n, M, 2)
    d = q - q.mean(axis=0)
    emp = []
    for m in range(len(uv)):
        C = d[:, m].T @ d[:, m] / (n - 1)
        emp.append(np.sqrt(np.linalg.eigvalsh(C)[-1]))
    # sampling error of a σ from 3000 draws: ~1.3%
    np.testing.assert_allclose(emp, sigma, rtol=0.05)
    assert 0.01 < sigma[0] < 0.5 < sigma[1]  # the centre well determined, the corner extrapolated


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_tiny_covariance_scales_linearly(model):
    cam, names, cov, poses = calibration(model)
    uv = np.array([[640.0, 480.0], [10.0, 950.0]])
    s1 = projection_sigma_px(cam, model, names, cov, poses, uv, 500.0)
    s2 = projection_sigma_px(cam, model, names, cov * 1e-8, poses, uv, 500.0)
    np.testing.assert_allclose(s2, 1e-4 * s1, rtol=1e-10)
    # and sampling agrees with the first order at that scale (no curvature left)
    xy = cam.pixels_to_image_mm(uv) / cam.focal_mm
    p_views = [apply_transform(np.linalg.inv(T), 500.0 * np.column_stack([xy, np.ones(2)])) for T in poses]
    x0 = nominal_x(cam, model, names, poses)
    samples = np.random.default_rng(2).multivariate_normal(x0, cov * 1e-8, size=1500)
    q = np.array([perturbed_projection(cam, model, names, poses, s, p_views) for s in samples])
    d = q - uv
    emp = [np.sqrt(np.linalg.eigvalsh(d[:, m].T @ d[:, m] / len(d))[-1]) for m in range(2)]
    np.testing.assert_allclose(emp, s2, rtol=0.06)


def test_distance_dependence():
    model = "opencv"
    cam, names, cov, poses = calibration(model)
    ni, k = len(names), len(poses)
    centre = np.array([[cam.cx, cam.cy]])
    # intrinsics alone: the point stays on its ray, σ does not depend on the distance
    c_intr = np.zeros_like(cov)
    c_intr[:ni, :ni] = cov[:ni, :ni]
    s = [projection_sigma_px(cam, model, names, c_intr, poses, centre, d)[0] for d in (100.0, 500.0, 1e5)]
    np.testing.assert_allclose(s, s[0], rtol=1e-9)
    np.testing.assert_allclose(s[0], np.sqrt(max(cov[2, 2], cov[3, 3])), rtol=0.2)  # the centre's σ, about
    # poses' translations alone, σ_t along x of every view, views fixed square to the camera:
    # the averaged pixel moves fx σ_t / (√K d) at the centre: ∝ 1/d
    square = [make_transform(np.eye(3), T[:3, 3]) for T in poses]
    c_t = np.zeros_like(cov)
    for j in range(k):
        c_t[ni + 6 * j + 3, ni + 6 * j + 3] = 0.04
    for d in (200.0, 800.0):
        s = projection_sigma_px(cam, model, names, c_t, square, centre, d)[0]
        np.testing.assert_allclose(s, cam.camera_matrix()[0, 0] * 0.2 / (np.sqrt(k) * d), rtol=1e-9)
    # the whole calibration: best near the views' distance (500 mm), worse far and near
    s = {d: projection_sigma_px(cam, model, names, cov, poses, centre, d)[0] for d in (50.0, 500.0, 1e6)}
    assert s[500.0] < 0.7 * s[1e6] and s[500.0] < 0.7 * s[50.0]


def test_summary_and_map_agree_with_pointwise():
    cam, names, cov, poses = calibration("tsai")
    summ = projection_sigma_summary(cam, "tsai", names, cov, poses, SIZE, 600.0)
    pts = np.array([[639.5, 479.5], [0, 0], [1279, 0], [1279, 959], [0, 959]])
    s = projection_sigma_px(cam, "tsai", names, cov, poses, pts, 600.0)
    assert summ["distance_mm"] == 600.0
    np.testing.assert_allclose(summ["center"], s[0], rtol=1e-12)
    np.testing.assert_allclose(summ["corners"], s[1:], rtol=1e-12)
    assert len(summ["edges"]) == 4 and summ["max"] >= max(s)
    us, vs, sig = projection_sigma_map(cam, "tsai", names, cov, poses, SIZE, 600.0, step_px=100)
    assert us[0] == 0 and us[-1] == 1279 and vs[-1] == 959 and np.diff(us).max() <= 100
    assert sig.shape == (len(vs), len(us))
    np.testing.assert_allclose(sig[-1, -1], s[3], rtol=1e-12)
    j, i = 3, 5
    ref = projection_sigma_px(cam, "tsai", names, cov, poses, [[us[i], vs[j]]], 600.0)[0]
    np.testing.assert_allclose(sig[j, i], ref, rtol=1e-12)
    # the corners are worse than the centre for a calibration with the target near the centre
    assert min(summ["corners"]) > summ["center"]


def test_bad_arguments():
    cam, names, cov, poses = calibration("opencv", n_views=3)
    with pytest.raises(InputError, match=r"^Expected `uv_px` to have shape \(N, 2\), got \(3,\)$"):
        projection_sigma_px(cam, "opencv", names, cov, poses, [1.0, 2.0, 3.0], 500.0)
    with pytest.raises(InputError, match=r"^Expected `cov` to have shape \(27, 27\), got \(26, 26\)$"):
        projection_sigma_px(cam, "opencv", names, cov[:-1, :-1], poses, [[1.0, 2.0]], 500.0)
    with pytest.raises(InputError, match=r"^`distance_mm` must be a number > 0, got -1.0$"):
        projection_sigma_px(cam, "opencv", names, cov, poses, [[1.0, 2.0]], -1.0)
    with pytest.raises(InputError, match=r"^Expected `model` to be 'opencv' or 'tsai', got 'mrcal'$"):
        projection_sigma_px(cam, "mrcal", names, cov, poses, [[1.0, 2.0]], 500.0)
    with pytest.raises(InputError, match=r"^unknown opencv intrinsic 'f' in `names`"):
        projection_sigma_px(cam, "opencv", ("f",) + names[1:], cov, poses, [[1.0, 2.0]], 500.0)
    with pytest.raises(InputError, match=r"^Expected `names` in the order"):
        projection_sigma_px(cam, "opencv", ("fy", "fx") + names[2:], cov, poses, [[1.0, 2.0]], 500.0)
    with pytest.raises(InputError, match=r"^Expected `camera_from_view\[1\]` to have shape \(4, 4\)"):
        projection_sigma_px(cam, "opencv", names, cov, [poses[0], np.eye(3), poses[2]], [[1.0, 2.0]], 500.0)
    with pytest.raises(InputError, match=r"^Expected `image_size` to be \(width, height\)"):
        projection_sigma_summary(cam, "opencv", names, cov, poses, (640.5, 480), 500.0)
    with pytest.raises(InputError, match=r"^`step_px` must be a number > 0, got 0$"):
        projection_sigma_map(cam, "opencv", names, cov, poses, (640, 480), 500.0, step_px=0)
