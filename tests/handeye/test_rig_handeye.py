"""A rig of cameras on a robot (calib.handeye.rig): truth, the single-camera hand-eye, derivatives, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.errors import DegenerateConfigurationError, InputError
from calib.handeye import calibrate_hand_eye
from calib.handeye.model import JointProblem, fit_joint
from calib.handeye.rig import calibrate_rig_hand_eye, rig_station
from calib.handeye.rig_model import RigCameras, load_rig_cameras
from calib.handeye.validation import transform_delta
from calib.transforms import make_transform, matrix_from_rvec
from calib_synth.rig_cell import make_rig_cell


@pytest.fixture(scope="module")
def stereo_cell():
    return make_rig_cell(np.random.default_rng(3), 14)


@pytest.mark.parametrize("eye_in_hand,n_cameras", [(True, 3), (False, 2)])
def test_noise_free_recovers_truth(eye_in_hand, n_cameras):
    rc = make_rig_cell(np.random.default_rng(3), 12, n_cameras=n_cameras, eye_in_hand=eye_in_hand)
    views = rc.views()
    assert any(len(v) < n_cameras for v in views)  # a subset of the cameras sees some stations
    r = calibrate_rig_hand_eye(rc.cell.world_from_flange, views, rc.rig, eye_to_hand=not eye_in_hand)
    assert np.abs(transform_delta(r.hand_eye, rc.cell.X)).max() < 1e-9
    assert np.abs(transform_delta(r.mask_pose, rc.cell.Y)).max() < 1e-9
    for c in range(n_cameras):
        truth = rc.cell.X @ rc.rig.rig_from_camera(c)
        assert np.abs(transform_delta(r.camera_hand_eye(c), truth)).max() < 1e-9
    data = r.to_dict()
    name = "flange_from_rig" if eye_in_hand else "world_from_rig"
    assert np.allclose(data[name], rc.cell.X, atol=1e-9)
    assert [c["name"] for c in data["cameras"]] == list(rc.rig.names)
    assert name in data["uncertainty"] and "flange_from_camera" not in data["uncertainty"]


def test_a_rig_of_one_camera_is_the_single_camera_hand_eye(stereo_cell):
    """The rig's code path on one camera gives calibrate_hand_eye's estimate and σ on the same pixels."""
    rc = stereo_cell
    cam = rc.rig.cameras[1]
    one = RigCameras(("right",), (cam,), np.array([np.eye(4)]))
    views = rc.views(0.3, np.random.default_rng(1))
    idx = [k for k, v in enumerate(views) if "right" in v]
    B = [rc.cell.world_from_flange[k] for k in idx]
    for model in ("exact", "auto"):
        single = calibrate_hand_eye(B, [views[k]["right"] for k in idx], cam, robot_model=model)
        rig = calibrate_rig_hand_eye(B, [{"right": views[k]["right"]} for k in idx], one, robot_model=model)
        assert rig.robot_model == single.robot_model
        su, ru = single.uncertainty["flange_from_camera"], rig.uncertainty["flange_from_rig"]
        # one minimum from two starts (the LM's tolerance): far below the σ
        d = transform_delta(rig.hand_eye, single.flange_from_camera)
        assert np.all(np.abs(d) < 1e-5 * np.r_[su["rotation_deg"], su["position_mm"]])
        np.testing.assert_allclose(ru["position_mm"], su["position_mm"], rtol=1e-6)
        np.testing.assert_allclose(ru["rotation_deg"], su["rotation_deg"], rtol=1e-6)


def test_rig_agrees_with_each_camera_alone(stereo_cell):
    """With noise, each camera's flange_from_camera from the rig is within the σ of the same camera's
    own hand-eye calibration on its stations, and the rig's σ is the smaller."""
    rc = stereo_cell
    views = rc.views(0.3, np.random.default_rng(2))
    rig = calibrate_rig_hand_eye(rc.cell.world_from_flange, views, rc.rig, robot_model="exact")
    for c, name in enumerate(rc.rig.names):
        idx = [k for k, v in enumerate(views) if name in v]
        single = calibrate_hand_eye([rc.cell.world_from_flange[k] for k in idx], [views[k][name] for k in idx],
                                    rc.rig.cameras[c], robot_model="exact")
        d = transform_delta(rig.camera_hand_eye(c), single.flange_from_camera)
        su = single.uncertainty["flange_from_camera"]
        sigma = np.r_[su["rotation_deg"], su["position_mm"]]
        assert np.all(np.abs(d) < 4 * sigma)
        assert np.all(np.array(rig.camera_sigma(c)["position_mm"]) < np.array(su["position_mm"]))


def test_jacobian_against_finite_differences(stereo_cell):
    rc = stereo_cell
    s = rig_station(0, rc.cell.world_from_flange[0], rc.views()[0], "s0", rc.rig, False)
    T = s.camera_from_mask @ make_transform(matrix_from_rvec([0.01, -0.02, 0.005]), [1.0, -2.0, 3.0])
    r0, J = rc.rig.pose_jacobian(T, s.p_mask, s.uv, s.camera_index)
    h = 1e-6
    for j in range(6):
        d = np.zeros(6)
        d[j] = h
        Tp = make_transform(matrix_from_rvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])
        Tm = make_transform(matrix_from_rvec(-d[:3]) @ T[:3, :3], T[:3, 3] - d[3:])
        num = (rc.rig.pose_jacobian(Tp, s.p_mask, s.uv, s.camera_index)[0]
               - rc.rig.pose_jacobian(Tm, s.p_mask, s.uv, s.camera_index)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, j], num, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    assert np.allclose(r0.reshape(-1, 2), rc.rig.residuals(T, s.p_mask, s.uv, s.camera_index))


def test_map_schur_equals_dense(stereo_cell):
    """The MAP with a robot prior: the Schur-complement fit equals MINPACK on the dense Jacobian (a rig's
    stations, one correction per station shared by its cameras)."""
    rc = stereo_cell
    views = rc.views(0.2, np.random.default_rng(4))
    stations = [rig_station(k, B, v, f"s{k}", rc.rig, False) for k, (B, v) in
                enumerate(zip(rc.cell.world_from_flange, views))]
    problem = JointProblem(stations, rc.rig, rc.cell.X, rc.cell.Y, False, ())
    a = fit_joint(problem, (0.02, 0.2), 0.2)
    b = fit_joint(problem, (0.02, 0.2), 0.2, dense=True)
    ca, cb = (np.array(f.uncertainty["covariance"]["matrix"]) for f in (a, b))
    sd = np.sqrt(np.diag(cb))
    assert np.all(np.abs(np.r_[transform_delta(a.X, b.X), transform_delta(a.Y, b.Y)]) / np.degrees(1) ** np.r_[
        1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0] < 1e-5 * sd)
    assert np.abs(ca - cb).max() < 1e-6 * np.abs(cb).max()
    assert np.abs(np.array(a.robot)).max() > 1e-4  # the corrections are not trivially zero


def test_station_seen_by_no_camera(stereo_cell):
    rc = stereo_cell
    views = rc.views()
    views[2] = {}
    with pytest.raises(DegenerateConfigurationError, match="station #2: seen by no camera"):
        calibrate_rig_hand_eye(rc.cell.world_from_flange, views, rc.rig)


def test_camera_not_in_the_rig(stereo_cell):
    rc = stereo_cell
    views = rc.views()
    views[0] = {"middle": views[0]["left"]}
    with pytest.raises(InputError, match="camera 'middle' is not in the rig"):
        calibrate_rig_hand_eye(rc.cell.world_from_flange, views, rc.rig)


def test_rig_file_of_the_wrong_kind(tmp_path, stereo_cell):
    path = tmp_path / "handeye.json"
    path.write_text(json.dumps({"flange_from_camera": np.eye(4).tolist(), "rms_px": 0.1}))
    with pytest.raises(InputError, match="not a calib rig result .*a hand-eye result"):
        load_rig_cameras(path)
    good = tmp_path / "rig.json"
    good.write_text(json.dumps(stereo_cell.rig_json()))
    rig = load_rig_cameras(good)
    assert rig.names == ("left", "right")
    np.testing.assert_allclose(rig.camera_from_rig, stereo_cell.rig.camera_from_rig, atol=1e-12)


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_noise_free_with_the_mask_pose_known(eye_in_hand):
    rc = make_rig_cell(np.random.default_rng(3), 8, eye_in_hand=eye_in_hand)
    known = {"world_from_mask": rc.cell.Y} if eye_in_hand else {"flange_from_mask": rc.cell.Y}
    r = calibrate_rig_hand_eye(rc.cell.world_from_flange, rc.views(), rc.rig, eye_to_hand=not eye_in_hand, **known)
    assert r.initialisation == "eq18-mean" and r.mask_known
    assert np.abs(transform_delta(r.hand_eye, rc.cell.X)).max() < 1e-9
