"""The board warp (mrcal's two-parameter bow of a planar board) and the outliers dropped by
default: the warp's Jacobian against finite differences, a bent board's warp recovered from
noise-free views to near machine precision, a flat board giving a warp of zero and the flat
fit, and no false rejection on clean views with pixel noise."""

import json

import cv2
import numpy as np
import pytest
from badinput import run_calib
from intrinsics_scenes import OPENCV_START, SIZE, TSAI_START, TSAI_TRUE, board, project, random_pose, views

from calib.errors import InputError
from calib.intrinsics import calibrate_intrinsics
from calib.intrinsics.model import (
    WARP_TERMS,
    ViewModel,
    board_bend,
    board_extent,
    parameter_names,
    start_values,
    warped_points,
)

BOW_MM = (0.8, -0.3)


def _bent_views(model, n, rng, bow=BOW_MM, noise_px=0.0):
    """Views of a board bent by ``bow`` (warp_x, warp_y, mm) and its true poses."""
    p = board()
    extent = board_extent([p])
    out, poses = [], []
    for _ in range(n):
        T = random_pose(rng)
        uv = project(model, T, warped_points(p, extent, bow))
        out.append((p, uv + rng.normal(0, noise_px, uv.shape) if noise_px else uv))
        poses.append(T)
    return out, poses


def test_bend_is_mrcals_bow():
    p = board()  # 9 x 7 points, 30 mm pitch: x in [-120, 120], y in [-90, 90]
    centre, half = board_extent([p])
    np.testing.assert_array_equal(centre, [0, 0]) and np.testing.assert_array_equal(half, [120, 90])
    b = board_bend(p, (centre, half))
    i = np.arange(9) / 8  # mrcal: 4 x_r (1 - x_r) with x_r = i / (N - 1)
    np.testing.assert_allclose(b[:9, 0], 4 * i * (1 - i), atol=1e-15)
    assert np.all(b[:, 1][np.abs(p[:, 1]) == 90] == 0) and b[31, 0] == b[31, 1] == 1.0  # edge 0, centre 1


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_warp_jacobian_equals_finite_differences(model):
    rng = np.random.default_rng(3)
    p = board()
    extent = board_extent([p])
    camera = OPENCV_START if model == "opencv" else TSAI_START
    names = parameter_names(model, None) + WARP_TERMS
    fixed = start_values(model, camera)
    uv = rng.uniform(0, 900, (len(p), 2))
    m = ViewModel(model, names, fixed, camera, p, uv, extent)
    a = np.array([fixed[n] for n in names[:-2]] + [0.7, -0.4])
    if model == "opencv":
        a[4:6] = [-0.1, 0.05]
    T = random_pose(rng)
    pose = np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])
    r, B, A = m.evaluate(a, pose)
    for j in (len(a) - 2, len(a) - 1):
        h = 1e-4
        up, down = a.copy(), a.copy()
        up[j] += h
        down[j] -= h
        fd = (m.evaluate(up, pose, jacobian=False) - m.evaluate(down, pose, jacobian=False)) / (2 * h)
        np.testing.assert_allclose(A[:, j], fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())
    for j in range(6):  # the pose columns with the board bent
        h = 1e-6
        up, down = pose.copy(), pose.copy()
        up[j] += h
        down[j] -= h
        fd = (m.evaluate(a, up, jacobian=False) - m.evaluate(a, down, jacobian=False)) / (2 * h)
        np.testing.assert_allclose(B[:, j], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    np.testing.assert_allclose(r, m.evaluate(a, pose, jacobian=False), rtol=0, atol=0)


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_noise_free_bent_board_is_recovered(model):
    rng = np.random.default_rng(11)
    vs, poses = _bent_views(model, 10, rng)
    camera = OPENCV_START if model == "opencv" else TSAI_START.replace(sx=TSAI_TRUE.sx)
    estimate = None if model == "opencv" else "f,cx,cy,kappa1"  # S_x needs a non-coplanar view
    res = calibrate_intrinsics(vs, camera, model=model, estimate=estimate, image_size=SIZE)
    assert res.names[-2:] == WARP_TERMS
    w = res.board_warp
    assert abs(w["x_mm"] - BOW_MM[0]) < 1e-9 and abs(w["y_mm"] - BOW_MM[1]) < 1e-9
    assert res.rms_px < 1e-9 and w["extent_mm"] == [[-120.0, 120.0], [-90.0, 90.0]]
    if model == "opencv":
        np.testing.assert_allclose(res.camera_matrix, [[1100, 0, 650], [0, 1090, 470], [0, 0, 1]], rtol=1e-10)
    else:
        assert res.camera.focal_mm == pytest.approx(TSAI_TRUE.focal_mm, rel=1e-10)
    for fit, T in zip(res.views, poses):
        np.testing.assert_allclose(fit.camera_from_view, T, atol=1e-9 * 600)
    flat = calibrate_intrinsics(vs, camera, model=model, estimate=estimate, image_size=SIZE, warp=False)
    assert flat.rms_px > 0.05 and flat.board_warp is None  # the bend is seen, the flat board cannot fit it


def test_flat_board_gives_no_warp_and_the_flat_fit():
    rng = np.random.default_rng(5)
    vs, _ = views("opencv", ["planar"] * 12, rng)
    noisy = [(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs]
    warped = calibrate_intrinsics(noisy, OPENCV_START, image_size=SIZE)
    flat = calibrate_intrinsics(noisy, OPENCV_START, image_size=SIZE, warp=False)
    w = warped.board_warp
    assert abs(w["x_mm"]) < 3 * w["sigma_x_mm"] and abs(w["y_mm"]) < 3 * w["sigma_y_mm"] and w["sigma_x_mm"] < 0.05
    for n in flat.names:  # the same camera within its sigma (the warp adds its own variance)
        assert abs(warped.values[n] - flat.values[n]) < flat.sigma[n], n
    exact = calibrate_intrinsics(vs, OPENCV_START, image_size=SIZE)
    assert abs(exact.board_warp["x_mm"]) < 1e-10 and abs(exact.board_warp["y_mm"]) < 1e-10
    np.testing.assert_allclose(exact.camera_matrix, calibrate_intrinsics(vs, OPENCV_START, warp=False).camera_matrix,
                               rtol=1e-11)


def test_warp_needs_a_planar_board_and_is_off_for_3d_targets():
    rng = np.random.default_rng(2)
    vs, _ = views("opencv", ["3d"] * 4, rng)
    assert calibrate_intrinsics(vs, OPENCV_START).board_warp is None
    with pytest.raises(InputError, match="planar views"):
        calibrate_intrinsics(vs, OPENCV_START, warp=True)


def test_no_false_rejection_on_clean_noisy_views():
    """Gaussian noise, 0.3 px: 5 robust sigmas of a Rayleigh length is exceeded with probability
    exp(-12.5) = 4e-6 per point; 20 calibrations of 15 views of 63 points (18900 points)."""
    rng = np.random.default_rng(8)
    rejected = 0
    for _ in range(20):
        vs, _ = views("opencv", ["planar"] * 15, rng)
        res = calibrate_intrinsics([(p, uv + rng.normal(0, 0.3, uv.shape)) for p, uv in vs], OPENCV_START,
                                   image_size=SIZE)
        rejected += len(res.rejected["points"]) + 63 * len(res.rejected["views"])
    assert rejected <= 1


def test_cli_warp_options_and_outliers(tmp_path):
    rng = np.random.default_rng(9)
    vs, _ = _bent_views("opencv", 8, rng, noise_px=0.2)
    p, uv = vs[3]
    uv = uv.copy()
    uv[10] += [5.0, -6.0]
    vs[3] = (p, uv)
    paths = []
    for k, (p, uv) in enumerate(vs):
        path = tmp_path / f"v{k}.txt"
        np.savetxt(path, np.column_stack([p, uv]), delimiter=",")
        paths.append(path.name)
    outs = {}
    for label, extra in (("default", ()), ("flat", ("--no-warp",)), ("keep", ("--keep-outliers",)),
                         ("robust", ("--robust", "--warp"))):
        proc = run_calib("intrinsics", "--points", *paths, "--image-size", "1280,960", "--json", f"{label}.json",
                         *extra, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        outs[label] = json.loads((tmp_path / f"{label}.json").read_text())
        if label == "default":
            assert "board warp (bow, mm): x 0.8" in proc.stdout and "v3.txt point 10" in proc.stdout
    d = outs["default"]
    assert abs(d["board_warp"]["x_mm"] - 0.8) < 4 * d["board_warp"]["sigma_x_mm"]
    assert d["estimated"][-2:] == ["warp_x", "warp_y"] and d["uncertainty"]["sigma"]["warp_y"] > 0
    assert [(q["view"], q["point"]) for q in d["rejected"]["points"]] == [("v3.txt", 10)] and d["rejected"]["dropped"]
    assert d["n_points"] == 8 * 63 - 1 and outs["robust"]["n_points"] == d["n_points"]
    assert outs["keep"]["n_points"] == 8 * 63 and not outs["keep"]["rejected"]["dropped"]
    assert [(q["view"], q["point"]) for q in outs["keep"]["rejected"]["points"]] == [("v3.txt", 10)]
    assert outs["flat"]["board_warp"] is None and outs["flat"]["rms_px"] > 1.2 * d["rms_px"]
    proc = run_calib("intrinsics", "--points", *paths, "--image-size", "1280,960", "--robust", "--keep-outliers",
                     cwd=tmp_path)
    assert proc.returncode != 0 and "contradict" in proc.stderr
