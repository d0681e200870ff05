"""Hand-eye calibration (calib.handeye) against synthetic truth, OpenCV and the real
ROS-Industrial eye-in-hand set."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import calib
from calib.errors import DegenerateConfigurationError, InputError
from calib.handeye import calibrate_hand_eye, joint_residuals, rotation_diversity
from calib.handeye.model import DifferentiablePose, Station, parameter_layout
from calib.handeye.sensor import CameraSensor
from calib.io import load_robot_poses
from calib.targets.detection import detect_file
from calib.transforms import (
    invert_transform,
    make_transform,
    matrix_from_euler_zyx,
    matrix_from_rvec,
    mean_transform,
    rotation_angle_deg,
)
from calib_synth.cell import make_cell
from calib_synth.studies.handeye import opencv_hand_eye

ROSI = Path(__file__).parents[1] / "data" / "images" / "rosi_10x10"


def errors(X, X_true):
    return rotation_angle_deg(X[:3, :3], X_true[:3, :3]), float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]))


def known_kwargs(cell, known):
    if not known:
        return {}
    return {"world_from_mask": cell.Y} if cell.eye_in_hand else {"flange_from_mask": cell.Y}


@pytest.mark.parametrize("eye_in_hand", [True, False])
@pytest.mark.parametrize("known", [True, False])
def test_noise_free_recovery(eye_in_hand, known):
    """Exact detections and robot poses: X, Y and f to near machine precision, from a wrong f."""
    cell = make_cell(np.random.default_rng(11), 8, eye_in_hand=eye_in_hand)
    r = calibrate_hand_eye(cell.world_from_flange, cell.views(), cell.camera.replace(focal_mm=10.7),
                           eye_to_hand=not eye_in_hand, **known_kwargs(cell, known))
    rot, trans = errors(r.hand_eye, cell.X)
    assert rot < 1e-9 and trans < 1e-8
    Y = r.world_from_mask if eye_in_hand else r.flange_from_mask
    assert errors(Y, cell.Y)[0] < 1e-9 and errors(Y, cell.Y)[1] < 1e-8
    assert r.focal_length_mm == pytest.approx(cell.camera.focal_mm, rel=1e-11)
    assert r.rms_px < 1e-9 and r.mask_known is known
    for k, st in enumerate(r.stations):
        np.testing.assert_allclose(st["camera_from_mask"], cell.camera_from_mask(k), atol=1e-8)
    if not known:
        assert r.initialisation.startswith("cv2.")
        assert min(v for v in r.candidates.values() if isinstance(v, float)) < 1e-6


def test_paper_mode_is_eq18():
    """One station, mask pose known: flange_from_camera = inv(world_from_flange) @ world_from_camera,
    with world_from_camera from solve_extrinsics on the mask's world points."""
    cell = make_cell(np.random.default_rng(2), 1)
    (p, uv), = cell.views(0.2, np.random.default_rng(0))
    r = calibrate_hand_eye(cell.world_from_flange, [(p, uv)], cell.camera, world_from_mask=cell.Y, fix_focal=True)
    world = p @ cell.Y[:3, :3].T + cell.Y[:3, 3]
    wc = calib.solve_extrinsics(world, uv, cell.camera, method="refined", fix_focal=True).world_from_camera
    np.testing.assert_allclose(r.paper["transform"], invert_transform(cell.world_from_flange[0]) @ wc, atol=1e-9)
    np.testing.assert_allclose(r.flange_from_camera, r.paper["transform"], atol=1e-6)  # same ML problem
    assert r.initialisation == "eq18-mean"


def test_cartesian_mode_recovers_f_and_sx():
    """Pure translations of a view square to the mask (no single view gives f): the stations
    stack into one non-coplanar target, and f and S_x come out exactly (paper 2's application)."""
    cell = make_cell(np.random.default_rng(5), 5, n_cartesian=4, max_tilt_deg=1e-6)
    start = cell.camera.replace(focal_mm=11.0, sx=1.02)
    r = calibrate_hand_eye(cell.world_from_flange, cell.views(), start, world_from_mask=cell.Y)
    assert r.initialisation == "cartesian" and r.cartesian_groups == [[0, 1, 2, 3, 4]]
    rot, trans = errors(r.flange_from_camera, cell.X)
    assert rot < 1e-9 and trans < 1e-8
    assert r.focal_length_mm == pytest.approx(12.0, rel=1e-11) and r.sx == pytest.approx(1.0, abs=1e-11)
    # a single square-on view cannot give f: the paper's eq-9 check says so
    with pytest.raises(DegenerateConfigurationError, match="parallel"):
        calib.solve_extrinsics(*cell.views()[0], cell.camera.replace(focal_mm=11.0), method="linear")
    # the same stations with the mask pose unknown: AX = XB has no rotation to work with
    with pytest.raises(DegenerateConfigurationError, match="pure translations"):
        calibrate_hand_eye(cell.world_from_flange, cell.views(), start)
    # and OpenCV is degenerate on them
    cv = opencv_hand_eye(cell, cell.views())
    assert all(X is None or errors(X, cell.X)[1] > 1.0 for X in cv.values())


def test_cartesian_with_noise():
    """0.3 px: with f free, f and the camera's distance along its axis trade off (the error is
    along z, within the reported σ); with f known the translation is sub-millimetre."""
    cell = make_cell(np.random.default_rng(6), 6, n_cartesian=5, max_tilt_deg=1e-6)
    views = cell.views(0.3, np.random.default_rng(1))
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera.replace(focal_mm=11.0), world_from_mask=cell.Y)
    d = r.flange_from_camera[:3, 3] - cell.X[:3, 3]
    sd = np.array(r.uncertainty["flange_from_camera"]["position_mm"])
    assert errors(r.flange_from_camera, cell.X)[0] < 0.05 and abs(r.focal_length_mm - 12.0) < 0.1
    assert np.all(np.abs(d) < 3.5 * sd) and sd[2] > 3 * max(sd[:2])
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, world_from_mask=cell.Y, fix_focal=True)
    assert errors(r.flange_from_camera, cell.X)[1] < 1.0


def test_rotation_checks_with_unknown_mask():
    cell = make_cell(np.random.default_rng(3), 6)
    B = cell.world_from_flange
    # rotations about one axis only: flange turned about its own z
    one_axis = [B[0] @ make_transform(matrix_from_euler_zyx(np.radians(10 * k), 0, 0), [0, 0, 0]) for k in range(4)]
    n_axes, _ = rotation_diversity([invert_transform(T) for T in one_axis])
    assert n_axes == 1
    n_axes, max_angle = rotation_diversity([invert_transform(T) for T in B])
    assert n_axes == 2 and max_angle > 10
    views = cell.views()[:4]
    with pytest.raises(DegenerateConfigurationError, match="one axis"):
        calibrate_hand_eye(one_axis, views, cell.camera, fix_focal=True)
    with pytest.raises(DegenerateConfigurationError, match="at least 3 stations"):
        calibrate_hand_eye(B[:2], cell.views()[:2], cell.camera)


def test_input_errors():
    cell = make_cell(np.random.default_rng(4), 3)
    views = cell.views()
    with pytest.raises(InputError, match="one world_from_flange per view"):
        calibrate_hand_eye(cell.world_from_flange[:2], views, cell.camera)
    bad = [T.copy() for T in cell.world_from_flange]
    bad[1][:3, :3] *= 1.1
    with pytest.raises(InputError, match=r"world_from_flange\[1\]"):
        calibrate_hand_eye(bad, views, cell.camera)
    with pytest.raises(InputError, match="flange_from_mask"):
        calibrate_hand_eye(cell.world_from_flange, views, cell.camera, eye_to_hand=True, world_from_mask=cell.Y)
    with pytest.raises(InputError, match=r"Expected `views\[0\] pixels` to have shape \(N, 2\)"):
        calibrate_hand_eye(cell.world_from_flange, [(views[0][0], views[0][1][:, :1])] + views[1:], cell.camera)
    with pytest.raises(InputError, match="robot_sigma"):
        calibrate_hand_eye(cell.world_from_flange, views, cell.camera, robot_sigma=(0.0, 1.0))
    with pytest.raises(DegenerateConfigurationError, match="no stations"):
        calibrate_hand_eye([], [], cell.camera)


def test_pose_chain_derivatives():
    """DifferentiablePose products and inverses carry the right derivatives (against central differences)."""
    rng = np.random.default_rng(7)
    P = 12
    T1 = make_transform(matrix_from_rvec(rng.normal(size=3)), rng.normal(size=3) * 100)
    T2 = make_transform(matrix_from_rvec(rng.normal(size=3)), rng.normal(size=3) * 100)
    x = rng.normal(size=P) * 0.1

    def chain(x):
        a, b = DifferentiablePose.leaf(T1, x, 0, P), DifferentiablePose.leaf(T2, x, 6, P)
        return a.inv() @ b @ a

    C = chain(x)
    for k in range(P):
        h = 1e-6
        e = np.zeros(P)
        e[k] = h
        Cp, Cm = chain(x + e), chain(x - e)
        dR = (Cp.R - Cm.R) / (2 * h) @ C.R.T  # = [dphi_k]x
        np.testing.assert_allclose([dR[2, 1], dR[0, 2], dR[1, 0]], C.dphi[:, k], atol=1e-6)
        np.testing.assert_allclose((Cp.t - Cm.t) / (2 * h), C.dt[:, k], atol=1e-5)


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_joint_jacobian_against_finite_differences(eye_in_hand):
    """The joint refinement's analytic Jacobian (X, Y, f, S_x, centre, kappa1, robot corrections)."""
    cell = make_cell(np.random.default_rng(8), 3, eye_in_hand=eye_in_hand)
    cam = cell.camera.replace(kappa1=-2e-4)
    stations = [Station(f"#{k}", p, uv, B, invert_transform(B) if eye_in_hand else B, eye_in_hand)
                for k, ((p, uv), B) in enumerate(zip(cell.views(), cell.world_from_flange))]
    intr = ["f", "sx", "cx", "cy", "kappa1"]
    lay = parameter_layout(3, False, intr, True)
    rng = np.random.default_rng(0)
    x = rng.normal(size=len(lay["names"])) * 1e-3
    x[lay["intr"]:lay["intr"] + 5] = [12.1, 1.01, 650.0, 512.0, -2.2e-4]
    w = np.tile(np.r_[np.full(3, 1 / np.radians(0.05)), np.full(3, 1 / 0.2)], 3)
    _, J = joint_residuals(x, stations, CameraSensor(cam), cell.X, cell.Y, lay, intr, w, 0.5)
    for k in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[k])) if lay["names"][k] != "kappa1" else 1e-10
        e = np.zeros(len(x))
        e[k] = h
        rp, _ = joint_residuals(x + e, stations, CameraSensor(cam), cell.X, cell.Y, lay, intr, w, 0.5)
        rm, _ = joint_residuals(x - e, stations, CameraSensor(cam), cell.X, cell.Y, lay, intr, w, 0.5)
        fd = (rp - rm) / (2 * h)
        scale = max(1.0, np.abs(fd).max())
        assert np.abs(fd - J[:, k]).max() / scale < 1e-5, lay["names"][k]


def test_better_than_opencv_with_the_mask_known():
    """12 stations, 0.3 px, exact robot: calib's joint estimate beats every cv2.calibrateHandEye
    method by a wide margin with the mask pose known, and in translation with it unknown."""
    rng = np.random.default_rng(21)
    e = {"known": [], "unknown": [], "cv2": []}
    for _ in range(6):
        cell = make_cell(rng, 12)
        views = cell.views(0.3, rng)
        cv = [errors(X, cell.X) for X in opencv_hand_eye(cell, views).values() if X is not None]
        e["cv2"].append(min(cv, key=lambda v: v[1]))
        for k, known in (("known", True), ("unknown", False)):
            r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, validation=False,
                                   **known_kwargs(cell, known))
            e[k].append(errors(r.flange_from_camera, cell.X))
    rms = {k: np.sqrt(np.mean(np.square(v), axis=0)) for k, v in e.items()}
    assert rms["known"][0] < 0.5 * rms["cv2"][0] and rms["known"][1] < 0.5 * rms["cv2"][1]
    assert rms["unknown"][0] < 1.1 * rms["cv2"][0] and rms["unknown"][1] < 0.5 * rms["cv2"][1]


def test_robot_noise_model_helps_and_reports_corrections():
    rng = np.random.default_rng(9)
    plain, modelled = [], []
    for _ in range(4):
        cell = make_cell(rng, 12, robot_noise=(0.02, 0.1))
        views = cell.views(0.3, rng)
        a = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, world_from_mask=cell.Y,
                               robot_model="exact", validation=False)
        b = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, world_from_mask=cell.Y,
                               robot_sigma=(0.02, 0.1), validation=False)
        plain.append(errors(a.flange_from_camera, cell.X))
        modelled.append(errors(b.flange_from_camera, cell.X))
        assert all("robot_correction_deg" in s for s in b.stations)
        # the estimated pixel noise comes back near the true 0.3 px once the robot errors are modelled
        assert 0.25 < b.uncertainty["pixel_sigma_px"] < 0.36
    assert np.mean(modelled, axis=0)[0] < 0.5 * np.mean(plain, axis=0)[0]
    assert np.mean(modelled, axis=0)[1] < 0.5 * np.mean(plain, axis=0)[1]


def test_uncertainty_matches_monte_carlo():
    """Predicted σ of flange_from_camera against the spread over noise draws (fixed cell)."""
    cell = make_cell(np.random.default_rng(12), 8)
    rng = np.random.default_rng(0)
    rot, trans, pred = [], [], None
    for _ in range(40):
        r = calibrate_hand_eye(cell.world_from_flange, cell.views(0.5, rng), cell.camera, fix_focal=True,
                               world_from_mask=cell.Y, pixel_sigma=0.5, robot_model="exact", validation=False)
        d = invert_transform(cell.X) @ r.flange_from_camera
        rot.append(cv2.Rodrigues(d[:3, :3])[0].ravel())
        trans.append(r.flange_from_camera[:3, 3] - cell.X[:3, 3])
        pred = r.uncertainty["flange_from_camera"]
    # rotation σ is reported about the flange axes: rotate the camera-frame draws there
    rot_flange = np.array(rot) @ cell.X[:3, :3].T
    ratio_rot = np.degrees(np.std(rot_flange, axis=0)) / np.array(pred["rotation_deg"])
    ratio_pos = np.std(trans, axis=0) / np.array(pred["position_mm"])
    assert np.all((ratio_rot > 0.6) & (ratio_rot < 1.5)), ratio_rot
    assert np.all((ratio_pos > 0.6) & (ratio_pos < 1.5)), ratio_pos


def test_result_outputs():
    cell = make_cell(np.random.default_rng(13), 5)
    r = calibrate_hand_eye(cell.world_from_flange, cell.views(0.2, np.random.default_rng(0)), cell.camera,
                           world_from_mask=cell.Y)
    d = json.loads(json.dumps(r.to_dict()))
    for key in ("flange_from_camera", "world_from_mask", "rms_px", "stations", "uncertainty", "hand_eye",
                "paper", "focal_length_mm", "camera_matrix"):
        assert key in d
    assert len(d["stations"]) == 5 and {"rms_px", "max_px", "camera_from_mask"} <= set(d["stations"][0])
    e = r.to_easy_handeye()
    t = e["transformation"]
    assert e["eye_on_hand"] is True
    np.testing.assert_allclose([t["x"], t["y"], t["z"]], r.flange_from_camera[:3, 3] / 1000.0)
    q = np.array([t["qx"], t["qy"], t["qz"], t["qw"]])
    from scipy.spatial.transform import Rotation
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), r.flange_from_camera[:3, :3], atol=1e-12)
    np.testing.assert_allclose(r.predict_camera_from_mask(cell.world_from_flange[2]),
                               r.stations[2]["camera_from_mask"], atol=1e-9)


def test_mean_transform():
    rng = np.random.default_rng(3)
    R0 = matrix_from_rvec([0.3, -2.0, 1.0])  # far from identity: a matrix average would fail
    Ts = [make_transform(matrix_from_rvec(d) @ R0, [1, 2, 3] + rng.normal(size=3)) for d in
          rng.normal(0, 0.05, (50, 3))]
    M, spread = mean_transform(Ts)
    d = np.array([cv2.Rodrigues(T[:3, :3] @ M[:3, :3].T)[0].ravel() for T in Ts])
    np.testing.assert_allclose(d.mean(axis=0), 0, atol=1e-12)  # the Karcher mean's defining property
    assert abs(np.linalg.det(M[:3, :3]) - 1) < 1e-12
    assert 2.0 < spread["rotation_deg_rms"] < 8.0


# --- robot pose files -------------------------------------------------------------------

def test_robot_pose_csv_forms(tmp_path):
    R = matrix_from_euler_zyx(*np.radians([30.0, -20.0, 110.0]))
    from scipy.spatial.transform import Rotation
    q = Rotation.from_matrix(R).as_quat()
    (tmp_path / "q.csv").write_text("# base -> flange\nimage,x,y,z,qx,qy,qz,qw\n"
                                    "a.png,0.1,0.2,0.3," + ",".join(repr(float(v)) for v in q) + "\n")
    (tmp_path / "e.csv").write_text("image,x,y,z,rz,ry,rx\na.png,100,200,300,30,-20,110\n")
    a = load_robot_poses(tmp_path / "q.csv", "m")["a.png"]
    b = load_robot_poses(tmp_path / "e.csv")["a.png"]
    np.testing.assert_allclose(a[:3, 3], [100, 200, 300])
    np.testing.assert_allclose(a, b, atol=1e-12)
    # KUKA A, B, C = rz, ry, rx: the same as scipy's intrinsic ZYX
    np.testing.assert_allclose(b[:3, :3], Rotation.from_euler("ZYX", [30, -20, 110], degrees=True).as_matrix(),
                               atol=1e-12)


@pytest.mark.parametrize("text, message", [
    ("", "no poses"),
    ("image,x,y,z\na,1,2,3\n", "expected a header"),
    ("image,x,y,z,qx,qy,qz,qw\na,1,2,3,0,0,0,2\n", "has length 2"),
    ("image,x,y,z,rz,ry,rx\na,1,2,3,0,0,0\na,1,2,3,0,0,0\n", "appears twice"),
    ("image,x,y,z,rz,ry,rx\na,1,2,nan,0,0,0\n", "line 2: non-finite"),
    ("image,x,y,z,rz,ry,rx\na,1,2,3,0,0\n", "line 2: expected 7 columns"),
])
def test_robot_pose_csv_errors(tmp_path, text, message):
    f = tmp_path / "poses.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_robot_poses(f)
    assert str(f) in str(info.value)


# --- the real ROS-Industrial eye-in-hand set --------------------------------------------

@pytest.fixture(scope="module")
def rosi():
    camera = calib.load_camera(ROSI / "camera.yaml")
    mask = calib.load_mask(ROSI / "mask.yaml")
    poses = load_robot_poses(ROSI / "poses.csv", "m")
    names = [f"{k}.png" for k in range(15)]
    dets = [detect_file(ROSI / n, mask) for n in names]
    return camera, [poses[n] for n in names], [(d.p_mask, d.uv_px) for d in dets]


def test_rosi_eye_in_hand(rosi):
    """Upstream's test (industrial_calibration, ModifiedCircleGridTarget) asserts rms < 1.5 px per
    observation and a mean |T_pnp − T_cal| under 20 mm and 3° on held-out... here: leave-one-out."""
    camera, B, views = rosi
    r = calibrate_hand_eye(B, views, camera, fix_focal=True)
    assert r.rms_px < 2.0
    # OpenCV's best AX = XB start, then our refinement, improves on every OpenCV method alone
    assert all(r.rms_px < v for v in r.candidates.values() if isinstance(v, float))
    # camera about 87 mm out on the wrist, axis nearly along the flange z (upstream's guess: a -90° turn about z)
    assert 80 < r.flange_from_camera[2, 3] < 95
    assert rotation_angle_deg(r.flange_from_camera[:3, :3], matrix_from_euler_zyx(-np.pi / 2, 0, 0)) < 3
    rot, trans, held_out, shift = [], [], [], []
    for k in range(0, 15, 2):
        idx = [i for i in range(15) if i != k]
        rk = calibrate_hand_eye([B[i] for i in idx], [views[i] for i in idx], camera, fix_focal=True)
        pred = rk.predict_camera_from_mask(B[k])
        obs = calib.solve_extrinsics(*views[k], camera, method="refined", fix_focal=True).camera_from_world
        rot.append(rotation_angle_deg(pred[:3, :3], obs[:3, :3]))
        trans.append(np.linalg.norm(pred[:3, 3] - obs[:3, 3]))
        e = camera.project(views[k][0] @ pred[:3, :3].T + pred[:3, 3]) - views[k][1]
        held_out.append(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        shift.append(errors(rk.flange_from_camera, r.flange_from_camera)[1])
    # the held-out station's mask pixels, predicted from its robot pose alone, within a few px
    assert np.mean(held_out) < 3.0 and max(held_out) < 6.0
    assert np.median(shift) < 3.0  # leaving one station out moves X by a few mm at most (station 9: 15 mm)
    assert np.mean(rot) < 3.0 and np.mean(trans) < 20.0


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "calib.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def test_cli_handeye_rosi(tmp_path):
    images = [ROSI / f"{k}.png" for k in range(15)]
    out = run_cli("handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot",
                  ROSI / "poses.csv", "--robot-units", "m", "--fix-focal", *images, "--json", tmp_path / "he.json",
                  "--yaml", tmp_path / "he.yaml")
    assert out.returncode == 0, out.stderr
    assert "flange_from_camera =" in out.stdout and f"wrote {tmp_path / 'he.json'}" in out.stdout
    d = json.loads((tmp_path / "he.json").read_text())
    assert len(d["stations"]) == 15 and d["mask_known"] is False
    y = yaml.safe_load((tmp_path / "he.yaml").read_text())
    assert y["eye_on_hand"] is True
    np.testing.assert_allclose([y["transformation"][k] for k in "xyz"],
                               np.array(d["flange_from_camera"])[:3, 3] / 1000, rtol=1e-12)


def test_cli_handeye_errors(tmp_path):
    images = [ROSI / f"{k}.png" for k in range(3)]
    common = ["handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--json",
              tmp_path / "he.json"]
    out = run_cli(*common, "--robot", tmp_path / "missing.csv", *images)
    assert out.returncode == 3 and out.stderr.count("\n") == 1 and "missing.csv: cannot read" in out.stderr
    (tmp_path / "few.csv").write_text("image,x,y,z,rz,ry,rx\n0.png,0,0,0,0,0,0\n")
    out = run_cli(*common, "--robot", tmp_path / "few.csv", *images)
    assert out.returncode == 3 and "no row for image" in out.stderr and "1.png" in out.stderr
    # every flange pose the same rotation: pure translations with the mask pose unknown
    (tmp_path / "trans.csv").write_text("image,x,y,z,rz,ry,rx\n" + "".join(
        f"{k}.png,{10 * k},{5 * k},{500 + 7 * k},0,180,0\n" for k in range(3)))
    out = run_cli(*common, "--robot", tmp_path / "trans.csv", *images)
    assert out.returncode == 4 and "pure translations" in out.stderr and out.stderr.count("\n") == 1
    out = run_cli(*common, "--robot", ROSI / "poses.csv", "--robot-sigma", "0.1", *images)
    assert out.returncode == 2 and "--robot-sigma" in out.stderr
    assert not (tmp_path / "he.json").exists()


# --- the real ROS-Industrial eye-to-hand ChArUco set ---------------------------------------

CHARUCO = Path(__file__).parents[1] / "data" / "images" / "rosi_charuco"


def test_rosi_charuco_eye_to_hand(tmp_path):
    """Static camera, board on the flange. Upstream (industrial_calibration, ChArUcoGridTarget)
    asserts a mean |T_pnp − T_cal| under 6 mm and 1.5°; the shipped guesses (legacy board frame,
    rounded, not converged) must agree to about 1 cm and 2°."""
    images = sorted(CHARUCO.glob("*.jpg"), key=lambda p: int(p.stem))
    out = run_cli("handeye", "--camera", CHARUCO / "camera.yaml", "--mask", CHARUCO / "mask.yaml", "--robot",
                  CHARUCO / "poses.csv", "--robot-units", "m", "--eye-to-hand", "--fix-focal", *images,
                  "--json", tmp_path / "he.json", "--yaml", tmp_path / "he.yaml")
    assert out.returncode == 0, out.stderr
    d = json.loads((tmp_path / "he.json").read_text())
    assert d["eye_in_hand"] is False and d["flange_from_camera"] is None and len(d["stations"]) == 8
    world_from_camera, flange_from_mask = np.array(d["world_from_camera"]), np.array(d["flange_from_mask"])
    poses = load_robot_poses(CHARUCO / "poses.csv", "m")
    camera, mask = calib.load_camera(CHARUCO / "camera.yaml"), calib.load_mask(CHARUCO / "mask.yaml")
    rot, trans = [], []
    for image in images:
        det = detect_file(image, mask)
        pred = invert_transform(world_from_camera) @ poses[image.name] @ flange_from_mask
        obs = calib.solve_extrinsics(det.p_mask, det.uv_px, camera, method="refined",
                                     fix_focal=True).camera_from_world
        rot.append(rotation_angle_deg(pred[:3, :3], obs[:3, :3]))
        trans.append(np.linalg.norm(pred[:3, 3] - obs[:3, 3]))
    assert np.mean(trans) < 6.0 and np.mean(rot) < 1.5
    from calib.transforms import transform_from_quaternion
    guess_camera = transform_from_quaternion(np.array([-0.019646, 1.27843, 0.283965]) * 1000,
                                             [-0.048080, -0.558686, 0.827604, -0.025104])
    legacy = transform_from_quaternion(np.array([0.063314, 0.119958, 0.211056]) * 1000,
                                       [-0.633597, 0.262427, 0.664998, 0.295794])
    new_from_old = make_transform(np.diag([1.0, -1.0, -1.0]), [0, 7 * 36.195, 0])
    guess_mask = legacy @ invert_transform(new_from_old)
    assert errors(world_from_camera, guess_camera)[1] < 15 and errors(world_from_camera, guess_camera)[0] < 1.0
    assert errors(flange_from_mask, guess_mask)[1] < 15 and errors(flange_from_mask, guess_mask)[0] < 2.5
    y = yaml.safe_load((tmp_path / "he.yaml").read_text())
    assert y["eye_on_hand"] is False
    np.testing.assert_allclose(y["transformation"]["y"], world_from_camera[1, 3] / 1000, rtol=1e-12)


def test_rendered_cell_end_to_end():
    """Images rendered by calib_synth.cell, found by calib.detection, calibrated: the truth to a small
    fraction of a degree and a millimetre (eye-in-hand, mask pose known, f free from a wrong start)."""
    from calib.targets.detection import detect

    cell = make_cell(np.random.default_rng(1), 5)
    dets = [detect(cell.render(k), cell.mask) for k in range(cell.n_stations)]
    for k, d in enumerate(dets):
        assert len(d.ids) == 100
        assert np.abs(d.uv_px - cell.pixels(k)[1][d.ids]).max() < 0.5
    r = calibrate_hand_eye(cell.world_from_flange, [(d.p_mask, d.uv_px) for d in dets],
                           cell.camera.replace(focal_mm=11.0), world_from_mask=cell.Y)
    rot, trans = errors(r.flange_from_camera, cell.X)
    assert rot < 0.03 and trans < 0.5 and abs(r.focal_length_mm - 12.0) < 0.02


def test_inexact_robot_poses_are_flagged():
    cell = make_cell(np.random.default_rng(14), 8, robot_noise=(0.05, 0.3))
    views = cell.views(0.1, np.random.default_rng(2))
    a = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, world_from_mask=cell.Y,
                           robot_model="exact")
    assert any("robot poses and the camera model disagree" in w for w in a.warnings) and a.robot_exact_rms_px is None
    b = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True, world_from_mask=cell.Y,
                           robot_sigma=(0.05, 0.3))
    assert not any("disagree" in w for w in b.warnings)
    assert b.robot_exact_rms_px == pytest.approx(a.rms_px, rel=1e-6) and b.rms_px < 0.5 * b.robot_exact_rms_px
    assert "robot poses corrected" in b.summary()
    # exact robot: no warning
    c = calibrate_hand_eye(cell.world_from_flange_true, views, cell.camera, fix_focal=True, world_from_mask=cell.Y)
    assert not c.warnings
    v = c.validate(cell.world_from_flange_true[0], *views[0])
    assert v["rms_px"] < 0.2 and v["rotation_deg"] < 0.05 and v["translation_mm"] < 1.0
