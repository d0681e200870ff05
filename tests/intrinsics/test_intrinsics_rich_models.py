"""OpenCV's rational (k4-k6), thin prism (s1-s4) and tilted-sensor (tau_x, tau_y) terms: the
Jacobian against finite differences, noise-free recovery, cv2.calibrateCamera with the same
flags on OpenCV's 13 left photos, and the camera file."""

import cv2
import numpy as np
import pytest
from intrinsics_scenes import K_TRUE, board, random_pose
from test_intrinsics_validation import START, TIGHT, as_float32, left_views  # noqa: F401 (a fixture)

from calib import calibrate_intrinsics, load_camera
from calib.intrinsics.model import OPENCV_TERMS, ViewModel, parameter_names, start_values

DIST = {"rational": [-0.12, 0.08, 4e-4, -3e-4, 0.01, 0.02, -0.01, 0.005],
        "thin_prism": [-0.12, 0.08, 4e-4, -3e-4, 0.01, 0, 0, 0, 2e-3, -1e-3, 1.5e-3, 5e-4],
        "tilted": [-0.12, 0.08, 4e-4, -3e-4, 0.01, 0, 0, 0, 0, 0, 0, 0, 0.01, -0.008]}
FLAGS = {"rational": cv2.CALIB_RATIONAL_MODEL, "thin_prism": cv2.CALIB_THIN_PRISM_MODEL,
         "tilted": cv2.CALIB_TILTED_MODEL}


def test_aliases_name_opencvs_groups():
    assert parameter_names("opencv", "k1,rational")[-3:] == ("k4", "k5", "k6")
    assert parameter_names("opencv", "thin_prism,tilted")[4:] == ("s1", "s2", "s3", "s4", "tau_x", "tau_y")


def test_jacobian_of_every_term_matches_finite_differences():
    rng = np.random.default_rng(4)
    names = OPENCV_TERMS
    dist = np.array(DIST["rational"] + DIST["thin_prism"][8:] + DIST["tilted"][12:])
    fixed = dict(zip(names, [K_TRUE[0, 0], K_TRUE[1, 1], K_TRUE[0, 2], K_TRUE[1, 2], *dist]))
    T = random_pose(rng)
    m = ViewModel("opencv", names, fixed, START, board(), np.zeros((len(board()), 2)))
    a = np.array([fixed[n] for n in names])
    pose = np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])
    _, B, A = m.evaluate(a, pose)
    x = np.concatenate([a, pose])
    J = np.hstack([A, B])
    # steps: 1e-6 of fx, fy, cx, cy and of the pose's scale, 1e-4 for the (unitless) distortion
    # terms, whose pixels move little (r⁶ k3 at r 0.3 is 7e-4 k3): central differences, error ~ h²
    steps = np.concatenate([1e-6 * a[:4], [1e-4] * (len(a) - 4), [1e-6] * 3, [1e-4] * 3])
    for i in range(len(x)):
        h = steps[i]
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        fd = (m.evaluate(xp[:len(a)], xp[len(a):], jacobian=False)
              - m.evaluate(xm[:len(a)], xm[len(a):], jacobian=False)) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max() + 1e-9,
                                   err_msg=names[i] if i < len(names) else f"pose {i - len(names)}")


def _noise_free_views(dist, n=12, distance_mm=300.0):
    """Views of the board over the whole image (and beyond it, as a wide lens would see them)."""
    rng = np.random.default_rng(7)
    vs = []
    for _ in range(n):
        T = random_pose(rng, distance_mm=distance_mm, tilt_deg=(20, 45))
        T[:2, 3] = rng.uniform(-1, 1, 2) * np.array([0.3, 0.25]) * distance_mm
        uv = cv2.projectPoints(board(), cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], K_TRUE, dist)[0].reshape(-1, 2)
        vs.append((board(), uv))
    return vs


@pytest.mark.parametrize("group", ["rational", "thin_prism", "tilted"])
def test_noise_free_views_recover_the_truth(group):
    """The camera matrix to 1e-9 and the lens's pixels over the image to 1e-6 px; the terms
    themselves too, but for the rational model's: its numerator and denominator trade off (k1
    against k4, ...; a condition number of 2e13 here), so only their ratio is determined."""
    dist = np.array(DIST[group])
    res = calibrate_intrinsics(_noise_free_views(dist), START, estimate=f"k1,k2,p1,p2,k3,{group}",
                               image_size=(1280, 960), warp=False)
    np.testing.assert_allclose(res.camera_matrix, K_TRUE, rtol=1e-9)
    # rational: the refinement stops in the flat valley at a relative gain of 1e-12 (measured 3e-8 px)
    assert res.rms_px < (1e-7 if group == "rational" else 1e-9) and len(res.camera.dist_coeffs) == len(dist)
    u, v = np.meshgrid(np.linspace(0, 1279, 17), np.linspace(0, 959, 13))
    rays = np.column_stack([(u.ravel() - K_TRUE[0, 2]) / K_TRUE[0, 0], (v.ravel() - K_TRUE[1, 2]) / K_TRUE[1, 1],
                            np.ones(u.size)])
    pixels = [cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.asarray(d, dtype=float))[0]
              for K, d in ((K_TRUE, dist), (res.camera_matrix, res.dist_coeffs))]
    np.testing.assert_allclose(pixels[1], pixels[0], atol=1e-6)
    if group != "rational":
        truth = dict(zip(OPENCV_TERMS[4:], dist))
        for n in res.names[4:]:
            assert res.values[n] == pytest.approx(truth[n], rel=1e-7, abs=1e-11), n


@pytest.mark.parametrize("group", ["rational", "thin_prism", "tilted"])
def test_left_photos_equal_opencv_with_the_same_flag(left_views, group):  # noqa: F811
    """The same minimum as cv2.calibrateCamera: the same rms to 1e-12 px, every term within
    1e-3 of its σ (measured: 5e-5 σ). The minimum is flat along these terms (a condition number
    of 3e9 for rational): both solvers stop where the sum of squares agrees to ~1e-12 relative,
    which leaves the terms 1e-5 to 2e-4 apart relative."""
    pairs = [(as_float32(v.p_view_mm), as_float32(v.uv_px)) for v in left_views]
    res = calibrate_intrinsics(pairs, START, estimate=f"k1,k2,p1,p2,k3,{group}", warp=False)
    rms, K, dist, _, _ = cv2.calibrateCamera([p.astype(np.float32) for p, _ in pairs],
                                             [uv.astype(np.float32) for _, uv in pairs], (640, 480), None, None,
                                             flags=FLAGS[group], criteria=TIGHT)
    ref = dict(zip(OPENCV_TERMS, [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *dist.ravel()]))
    assert res.rms_px == pytest.approx(rms, abs=1e-12)
    for n in res.names:
        assert abs(res.values[n] - ref[n]) < 1e-3 * res.sigma[n], n
    np.testing.assert_allclose(res.camera_matrix, K, rtol=5e-6)  # measured: 1.4e-6


def test_camera_file_keeps_all_fourteen_terms(tmp_path):
    res = calibrate_intrinsics(_noise_free_views(np.array(DIST["tilted"])), START, estimate="k1,k2,p1,p2,k3,tilted",
                               image_size=(1280, 960), warp=False)
    res.write_camera(tmp_path / "camera.yml")
    back = load_camera(tmp_path / "camera.yml")
    assert back == res.camera and len(back.dist_coeffs) == 14
    assert start_values("opencv", back)["tau_y"] == res.values["tau_y"]
