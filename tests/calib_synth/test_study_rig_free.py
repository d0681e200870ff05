"""The rig study's intrinsics-free section: calib.calibrate_rig(estimate_intrinsics=True) against
cv2.calibrateMultiview on the same points of the 4-camera render with partial overlap, at a fixed seed.

calibrateMultiview (OpenCV 5.1) never refines the intrinsics in its joint fit: without
CALIB_USE_INTRINSIC_GUESS it calibrates each camera on its own views and holds the result; with the
guess it holds the guess. calib fits them jointly with the poses, so its sum of squares is at or
below OpenCV's, and with its intrinsics held at OpenCV's it finds OpenCV's poses."""

import cv2
import numpy as np
import pytest

from calib.camera import Camera
from calib.rig import calibrate_rig
from calib_synth.rig import rig_preset, rig_views
from calib_synth.studies.rig import (
    FREE_FLAGS,
    intrinsics_free,
    multiview_free,
    multiview_guess_moves,
    multiview_inputs,
    off_start,
    sum_of_squares,
)


@pytest.fixture(scope="module")
def rig4_free():
    p = rig_preset("rig4")
    views = rig_views(p, 0.3, np.random.default_rng(7))
    start = {n: off_start(c, 0.01) for n, c in p.cameras.items()}
    r = calibrate_rig(start, views, estimate_intrinsics=True, validation=False)
    return p, views, start, r, multiview_free(p, views)


def test_sum_of_squares_is_calibs_own_at_its_solution(rig4_free):
    _, views, _, r, _ = rig4_free
    cams = [r.opencv_camera(c) for c in range(4)]
    poses = [r.camera_from_rig(c) for c in range(4)]
    own = float(np.sum(np.concatenate(r.residuals) ** 2))
    assert sum_of_squares(cams, poses, views) == pytest.approx(own, rel=1e-9)


def test_calib_at_or_below_calibrate_multiview(rig4_free):
    _, views, _, r, (cams, poses) = rig4_free
    ours = sum_of_squares([r.opencv_camera(c) for c in range(4)], [r.camera_from_rig(c) for c in range(4)], views)
    theirs = sum_of_squares(cams, poses, views)
    assert ours <= theirs * (1 + 1e-9)


def test_opencv_intrinsics_are_each_cameras_own_calibration(rig4_free):
    p, views, _, _, (cams, _) = rig4_free
    obj, uv, sizes, mask, _, _ = multiview_inputs(p, views)
    for c in range(4):
        seen = np.flatnonzero(mask[c])
        rms, K, D, _, _ = cv2.calibrateCamera([obj[i] for i in seen], [uv[c][i] for i in seen], sizes[c], None,
                                              None, flags=FREE_FLAGS)
        assert np.abs(K - cams[c][0]).max() < 1e-6 * K.max()


def test_calib_with_opencvs_intrinsics_held_finds_opencvs_poses(rig4_free):
    p, views, _, _, (cams, poses) = rig4_free
    names = list(p.cameras)
    held = {n: Camera.from_camera_matrix(K, D[:5]) for n, (K, D) in zip(names, cams)}
    r = calibrate_rig(held, views, validation=False)
    covs = r.pose_covariances(r.covariance)
    for c in range(1, 4):
        sigma = np.sqrt(np.diag(covs[names[c]]))
        T = r.camera_from_rig(c)
        d_rot = cv2.Rodrigues(T[:3, :3])[0].ravel() - cv2.Rodrigues(poses[c][:3, :3])[0].ravel()
        assert (np.abs(d_rot) < 0.5 * sigma[:3]).all()
        assert (np.abs(T[:3, 3] - poses[c][:3, 3]) < 0.5 * sigma[3:]).all()


def test_calibrate_multiview_holds_an_intrinsics_guess(rig4_free):
    p, views, start, _, _ = rig4_free
    assert multiview_guess_moves(p, views, list(start.values())) == 0.0


def test_intrinsics_free_section_rows():
    d = intrinsics_free(2, 0.3, 3)
    assert [r["camera"] for r in d["rows"]] == ["cam1", "cam2", "cam3", "cam4"]
    assert d["calib_at_or_below"] == 2 and d["ss_calib_minus_opencv_max_px2"] <= 0.0
    assert d["rows"][0]["calib_rotation_deg"] == d["rows"][0]["opencv_rotation_deg"] == 0.0
    assert all(r["calib_fx_px"] > 0 and r["opencv_fx_px"] > 0 for r in d["rows"])
