"""calib.calibrate_rig against cv2.stereoCalibrate on OpenCV's 13 stereo pairs, against
cv2.calibrateMultiview on a 4-camera render, and against the truth of noise-free rigs."""

import glob
import os

import cv2
import numpy as np
import pytest

from calib import calibrate_intrinsics
from calib.errors import DegenerateConfigurationError
from calib.rig import calibrate_rig
from calib.rig.model import RigModel
from calib.rig.solver import observations_of
from calib.rig.start import start_rig
from calib.targets import detect_all, load_mask, views_from_detections
from calib_synth.rig import rig_preset, rig_views
from tests.conftest import DATA

PAIRS = DATA / "images" / "opencv_chessboard_9x6"
TIGHT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-16)


@pytest.fixture(scope="module")
def opencv_pairs():
    """Each side's views by placement key and its camera from calib.calibrate_intrinsics."""
    mask = load_mask(PAIRS / "mask.yaml")
    views, cameras = {}, {}
    for side in ("left", "right"):
        images = sorted(glob.glob(str(PAIRS / f"{side}*.jpg")))
        found, failures = views_from_detections(detect_all(images, mask), mask)
        assert not failures and len(found) == 13
        views[side] = {os.path.basename(v.name)[len(side):-4]: v for v in found}
        cameras[side] = calibrate_intrinsics(found).camera
    return cameras, views


def _opencv_stereo(cameras, views, flags):
    keys = sorted(views["left"])
    obj = [views["left"][k].p_view_mm.astype(np.float32) for k in keys]
    uv = [[views[s][k].uv_px.astype(np.float32) for k in keys] for s in ("left", "right")]
    K = [cameras[s].camera_matrix() for s in ("left", "right")]
    D = [np.array(cameras[s].dist_coeffs, float) for s in ("left", "right")]
    return cv2.stereoCalibrate(obj, uv[0], uv[1], K[0], D[0], K[1], D[1], (640, 480), flags=flags, criteria=TIGHT)


def test_opencv_pairs_held_intrinsics_equal_stereo_calibrate(opencv_pairs):
    cameras, views = opencv_pairs
    result = calibrate_rig(cameras, views, validation=False)
    rms, _, _, _, _, R, T, E, F = _opencv_stereo(cameras, views, cv2.CALIB_FIX_INTRINSIC)
    stereo = result.stereo()
    assert np.abs(stereo["R"] - R).max() < 1e-6
    assert np.linalg.norm(stereo["T"] - T.ravel()) < 1e-6 * np.linalg.norm(T)
    assert np.abs(stereo["E"] - E).max() < 1e-6 * np.abs(E).max()
    assert np.abs(stereo["F"] - F).max() < 1e-6 * np.abs(F).max()
    assert result.rms_px == pytest.approx(rms, rel=1e-9)
    assert 0.1 < stereo["epipolar_error_px"] < 0.5


def test_opencv_pairs_estimated_intrinsics_equal_stereo_calibrate(opencv_pairs):
    """fx, fy, cx, cy, k1, k2, p1, p2 free, k3 held at 0: stereoCalibrate's USE_INTRINSIC_GUESS | FIX_K3."""
    cameras, views = opencv_pairs
    result = calibrate_rig(cameras, views, validation=False, estimate_intrinsics=True)
    rms, K1, D1, K2, D2, R, T, _, _ = _opencv_stereo(cameras, views, cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3)
    stereo = result.stereo()
    assert np.abs(stereo["R"] - R).max() < 1e-6
    assert np.linalg.norm(stereo["T"] - T.ravel()) < 1e-6 * np.linalg.norm(T)
    for c, (K, D) in enumerate(((K1, D1), (K2, D2))):
        K_ours, D_ours = result.opencv_camera(c)
        assert np.abs(K_ours - K).max() < 1e-6 * K.max()
        assert np.abs(D_ours - D.ravel()).max() < 1e-6
    assert result.rms_px <= rms * (1 + 1e-9)  # OpenCV stops at or above calib's minimum


def test_validation_and_uncertainty_on_opencv_pairs(opencv_pairs):
    cameras, views = opencv_pairs
    result = calibrate_rig(cameras, views, reference="right")
    data = result.to_dict()
    assert data["reference"] == "right"
    assert np.allclose(data["cameras"][1]["rig_from_camera"], np.eye(4))
    pose = data["uncertainty"]["relative_poses"][0]
    assert pose["camera"] == "left" and len(pose["jackknife_sigma_translation_mm"]) == 3
    v = data["validation"]
    assert len(v["left_out"]) == 13 and v["points"] == 2 * 13 * 54
    assert result.rms_px < v["rms_px"] < 1.0
    assert v["headline"].startswith("a board seen by one camera is placed in the others to within")


def _perturbed(camera, scale):
    K = camera.camera_matrix() * [[1 + scale, 1, 1], [1, 1 - scale, 1], [1, 1, 1]]
    K[:2, 2] += [3 * scale * 100, -2 * scale * 100]
    d = np.array(camera.dist_coeffs) * (1 + scale)
    return camera.from_camera_matrix(K, d)


@pytest.mark.parametrize("name", ["stereo", "rig4"])
@pytest.mark.parametrize("estimate", [False, True])
def test_noise_free_recovery(name, estimate):
    p = rig_preset(name)
    cameras = {n: _perturbed(c, 0.01) for n, c in p.cameras.items()} if estimate else p.cameras
    result = calibrate_rig(cameras, rig_views(p), estimate_intrinsics=estimate, validation=False)
    for c, n in enumerate(p.cameras):
        T_true = p.camera_from_rig[n]
        T = result.camera_from_rig(c)
        assert np.abs(T[:3, :3] - T_true[:3, :3]).max() < 1e-9
        assert np.abs(T[:3, 3] - T_true[:3, 3]).max() < 1e-9 * max(1.0, np.linalg.norm(T_true[:3, 3]))
        K, D = result.opencv_camera(c)
        assert np.abs(K - p.cameras[n].camera_matrix()).max() < 1e-9 * K.max()
        assert np.abs(D[:4] - np.array(p.cameras[n].dist_coeffs)[:4]).max() < 1e-9
    assert result.rms_px < 1e-9


def test_rig4_equals_calibrate_multiview():
    """The 4-camera render with partial overlap, intrinsics held: the same minimum as OpenCV's
    calibrateMultiview, or a lower one where OpenCV stops short of it."""
    p = rig_preset("rig4")
    views = rig_views(p, 0.3, np.random.default_rng(1))
    names, keys = list(p.cameras), sorted({k for n in p.cameras for k in views[n]})
    mask = np.array([[k in views[n] for k in keys] for n in names], np.uint8)
    empty = np.full((len(p.mask.points_mask()), 2), -1.0, np.float32)
    uv = [[views[n][k][1].astype(np.float32) if k in views[n] else empty for k in keys] for n in names]
    obj = [(p.mask.points_mask() / 1000.0).astype(np.float32)] * len(keys)  # metres: OpenCV's normalisation
    Ks = [p.cameras[n].camera_matrix() for n in names]
    Ds = [np.array(p.cameras[n].dist_coeffs, float).reshape(1, -1) for n in names]
    rms, _, _, Rs, Ts = cv2.calibrateMultiview(obj, uv, [p.image_size] * 4, mask, np.zeros(4, np.uint8), Ks, Ds,
                                               None, None, np.full(4, cv2.CALIB_FIX_INTRINSIC, np.int32),
                                               cv2.CALIB_USE_INTRINSIC_GUESS, TIGHT)
    result = calibrate_rig(p.cameras, views, validation=False)
    assert result.rms_px <= rms * (1 + 1e-9)
    for c in range(1, 4):
        T = result.camera_from_rig(c)
        cov = result.pose_covariances(result.covariance)[names[c]]
        sigma = np.sqrt(np.diag(cov))
        rvec = cv2.Rodrigues(T[:3, :3])[0].ravel()  # Rs are OpenCV's rotation vectors
        assert (np.abs(np.asarray(Rs[c]).ravel() - rvec) < 0.5 * sigma[:3]).all()
        assert (np.abs(1000.0 * np.asarray(Ts[c]).ravel() - T[:3, 3]) < 0.5 * sigma[3:]).all()


def test_jacobian_matches_finite_differences():
    p = rig_preset("stereo")
    cameras = dict(p.cameras)
    observations, keys, _ = observations_of(list(cameras), rig_views(p, 0.5, np.random.default_rng(3)))
    model = RigModel(list(cameras.values()), observations, len(keys), 1, True)
    T, b, _, _ = start_rig(model.cameras, model.observations, len(keys), 1)
    a = model.start_shared(T)
    _, (U, W, V, ga, gb), _ = model.linearise(a, b)
    x = np.concatenate([a, b.ravel()])

    def res(x):
        return np.concatenate(model.residuals(x[:len(a)], x[len(a):].reshape(-1, 6)))

    J = np.empty((len(res(x)), len(x)))
    for j in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros(len(x))
        e[j] = h
        J[:, j] = (res(x + e) - res(x - e)) / (2 * h)
    Ja = J[:, :len(a)]
    assert np.allclose(U, Ja.T @ Ja, rtol=1e-5, atol=1e-6 * np.abs(U).max())
    assert np.allclose(ga, Ja.T @ res(x), rtol=1e-5, atol=1e-6 * np.abs(ga).max())
    Jb = J[:, len(a):].reshape(len(J), -1, 6)
    assert np.allclose(V, np.einsum("mki,mkj->kij", Jb, Jb), rtol=1e-5, atol=1e-6 * np.abs(V).max())
    assert np.allclose(W, np.einsum("mp,mki->kpi", Ja, Jb), rtol=1e-5, atol=1e-6 * np.abs(W).max())
    assert np.allclose(gb, np.einsum("mki,m->ki", Jb, res(x)), rtol=1e-5, atol=1e-6 * np.abs(gb).max())


def test_monte_carlo_sigma_matches_reported():
    """The model sigma of the stereo render's relative pose against the spread of 60 noisy fits."""
    p = rig_preset("stereo")
    rng = np.random.default_rng(7)
    fits, reported = [], None
    for _ in range(60):
        r = calibrate_rig(p.cameras, rig_views(p, 0.2, rng), validation=False)
        fits.append(r.a[:6].copy())
        reported = np.sqrt(np.diag(r.covariance)[:6]) if reported is None else reported
    ratio = np.std(fits, axis=0, ddof=1) / reported
    assert (ratio > 0.7).all() and (ratio < 1.4).all(), ratio


def test_disconnected_cameras_are_named():
    p = rig_preset("stereo")
    views = rig_views(p)
    views["right"] = {f"r{k}": v for k, v in views["right"].items()}
    with pytest.raises(DegenerateConfigurationError, match="camera left: none of its 13 views shares"):
        calibrate_rig(p.cameras, views, validation=False)
    q = rig_preset("rig4")
    views = rig_views(q)
    groups = {"cam1": "a", "cam2": "a", "cam3": "b", "cam4": "b"}
    split = {n: {groups[n] + k: v for k, v in views[n].items()} for n in views}
    with pytest.raises(DegenerateConfigurationError, match=r"2 groups that share no placement: \{cam1, cam2\} and "
                       r"\{cam3, cam4\}"):
        calibrate_rig(q.cameras, split, validation=False)


def test_view_of_one_camera_alone_is_warned_about():
    p = rig_preset("stereo")
    views = rig_views(p)
    views["left"]["extra"] = views["left"]["01"]
    result = calibrate_rig(p.cameras, views, validation=False)
    assert any("placement 'extra'" in w and "adds nothing" in w for w in result.warnings)
    assert result.rms_px < 1e-9


def test_wrongly_paired_view_is_warned_about():
    p = rig_preset("stereo")
    views = rig_views(p, 0.1, np.random.default_rng(2))
    views["right"]["01"], views["right"]["02"] = views["right"]["02"], views["right"]["01"]
    result = calibrate_rig(p.cameras, views, validation=False)
    flagged = [w for w in result.warnings if "is it paired with the right image" in w]
    assert {w.split("'")[1] for w in flagged} == {"01", "02"}, result.warnings
