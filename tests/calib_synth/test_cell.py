"""calib_synth.cell's kinematic robot: forward and inverse kinematics, and cells whose robot
reports its flange poses from a nominal model while a perturbed one moves it."""

from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import make_transform, rotation_angle_deg, rvec_from_matrix
from calib_synth.cell import IRB4600, KinematicErrors, make_cell


def test_forward_kinematics_matches_the_published_dimensions():
    # at q = 0: upper arm vertical (shoulder 495 mm up, 175 mm out, 900 mm long), forearm 175 mm higher and
    # 960 mm long, flange 135 mm further along +x, facing +x
    T = IRB4600.forward(np.zeros(6))
    assert np.allclose(T[:3, 3], [175 + 960 + 135, 0, 495 + 900 + 175], atol=1e-9)
    assert np.allclose(T[:3, 2], [1, 0, 0], atol=1e-12)
    # joint 1 turns the arm about world z; joint 6 spins the flange about its own axis
    q = np.radians([30, 0, 0, 0, 0, 0])
    assert np.allclose(IRB4600.forward(q)[:3, 3], [1270 * np.cos(q[0]), 1270 * np.sin(q[0]), 1570], atol=1e-9)
    T6 = IRB4600.forward(np.radians([0, 0, 0, 0, 0, 40]))
    assert np.allclose(T6[:3, 3], T[:3, 3], atol=1e-9)
    assert abs(rotation_angle_deg(T6[:3, :3], T[:3, :3]) - 40) < 1e-9


def test_jacobian_matches_finite_differences():
    q = np.radians([20, -10, 30, 40, -60, 15])
    J = IRB4600.jacobian(q)
    T0 = IRB4600.forward(q)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        T1 = IRB4600.forward(q + dq)
        w = rvec_from_matrix(T1[:3, :3] @ T0[:3, :3].T) / h
        v = (T1[:3, 3] - T0[:3, 3]) / h
        assert np.allclose(J[:3, i], w, atol=1e-5) and np.allclose(J[3:, i], v, atol=1e-3)


def test_inverse_kinematics_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.radians(rng.uniform([-150, -60, -120, -150, -110, -150], [150, 120, 60, 150, -10, 150]))
        T = IRB4600.forward(q)
        q_back = IRB4600.inverse(T, [q + rng.normal(0, 0.05, 6)])
        assert np.max(np.abs(q_back - q)) < 1e-9
        # from the default seeds: possibly another arm configuration, the same flange pose
        T_back = IRB4600.forward(IRB4600.inverse(T))
        assert np.max(np.abs(T_back[:3, 3] - T[:3, 3])) < 1e-9
        assert rotation_angle_deg(T_back[:3, :3], T[:3, :3]) < 1e-9


def test_out_of_reach_is_a_clear_error():
    far = make_transform(np.eye(3), [3000.0, 0.0, 500.0])
    with pytest.raises(ValueError, match=r"flange pose at \(3000, 0, 500\) mm is out of reach"):
        IRB4600.inverse(far)
    # a cell whose stations include one beside the robot's column
    with pytest.raises(ValueError, match=r"^station 15: flange pose at .* out of reach"):
        make_cell(np.random.default_rng(7), 16, kinematic_errors=KinematicErrors())


def test_kinematic_cell_truth_and_reported_poses():
    errors = KinematicErrors(joint_deg=0.03, link_mm=0.3, encoder_deg=0.005)
    cell = make_cell(np.random.default_rng(1), 12, kinematic_errors=errors)
    plain = make_cell(np.random.default_rng(1), 12)
    # the same stations as without the robot (the robot is drawn after them): exact truth unchanged
    assert np.allclose(np.array(cell.world_from_flange_true), np.array(plain.world_from_flange_true), atol=0)
    assert np.allclose(cell.X, plain.X, atol=0) and np.allclose(cell.Y, plain.Y, atol=0)
    for k in range(12):
        T_true = cell.robot_true.forward(cell.joints_rad[k])
        assert np.max(np.abs(T_true - cell.world_from_flange_true[k])) < 1e-9
        assert np.max(np.abs(cell.robot_nominal.forward(cell.joints_reported_rad[k]) -
                             cell.world_from_flange[k])) < 1e-12
    noise = np.degrees(cell.joints_reported_rad - cell.joints_rad)
    assert 0.002 < noise.std() < 0.01
    # one arm configuration: no wrist flip, base, shoulder and elbow within a quarter turn between stations
    assert len(set(np.sign(cell.joints_rad[:, 4]))) == 1
    assert np.all(np.abs(np.diff(cell.joints_rad[:, :3], axis=0)) < np.pi / 2)
    truth = cell.truth()
    assert truth["robot"]["kinematic_errors"] == errors.to_dict()
    assert np.allclose(truth["robot"]["true"]["a_mm"], cell.robot_true.a_mm)
    assert plain.robot_true is None and "robot" not in plain.truth()


def _pose_errors(cell):
    """Reported-minus-true flange errors per station: rotation deg, position mm."""
    return (np.array([rotation_angle_deg(B[:3, :3], T[:3, :3])
                      for B, T in zip(cell.world_from_flange, cell.world_from_flange_true)]),
            np.array([np.linalg.norm(B[:3, 3] - T[:3, 3])
                      for B, T in zip(cell.world_from_flange, cell.world_from_flange_true)]))


def test_zero_errors_report_the_true_pose():
    cell = make_cell(np.random.default_rng(2), 10, kinematic_errors=KinematicErrors(0.0, 0.0))
    deg, mm = _pose_errors(cell)
    assert deg.max() < 1e-9 and mm.max() < 1e-9


def test_pose_error_scales_with_the_error_sigma():
    # the same seed draws the same standard normals, so parameter errors 4x larger give pose errors
    # 4x larger to first order
    small = make_cell(np.random.default_rng(3), 10, kinematic_errors=KinematicErrors(0.01, 0.1))
    large = make_cell(np.random.default_rng(3), 10, kinematic_errors=KinematicErrors(0.04, 0.4))
    (ds, ms), (dl, ml) = _pose_errors(small), _pose_errors(large)
    assert np.allclose(dl / ds, 4.0, rtol=1e-3) and np.allclose(ml / ms, 4.0, rtol=1e-3)
    # sizes: 0.01 deg per joint over a ~1.5 m arm is some tenths of a mm
    assert 0.05 < np.median(ms) < 2.0 and 0.003 < np.median(ds) < 0.05
    # systematic: one draw of the robot, so the position errors of stations are correlated, unlike the
    # independent Gaussian robot_noise; their mean is a large part of their size
    e = np.array([B[:3, 3] - T[:3, 3] for B, T in zip(large.world_from_flange, large.world_from_flange_true)])
    assert np.linalg.norm(e.mean(axis=0)) > 0.5 * np.sqrt(np.mean(np.sum(e**2, axis=1)))
