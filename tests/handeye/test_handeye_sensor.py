"""The hand-eye chain's sensor (calib.handeye.sensor): one camera and a rig of cameras answer the
same methods, against each other, against finite differences and against truth; the core
modules never ask which sensor they have."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from calib.errors import InputError
from calib.handeye.model import Station, pose_jacobian, station_residuals
from calib.handeye.rig import rig_station
from calib.handeye.rig_model import RigCameras
from calib.handeye.sensor import CameraSensor
from calib.transforms import invert_transform, make_transform, matrix_from_rvec
from calib_synth.cell import make_cell
from calib_synth.rig_cell import make_rig_cell

CORE = Path(__file__).resolve().parents[2] / "calib" / "handeye"


@pytest.fixture(scope="module")
def rig_cell():
    return make_rig_cell(np.random.default_rng(3), 6)


def single_station(cell, k, noise_px=0.0):
    p, uv = cell.views(noise_px, np.random.default_rng(k))[k]
    B = cell.world_from_flange[k]
    return Station(f"#{k}", p, uv, B, invert_transform(B), True)


def moved(T, d):
    """T with a left rotation increment d[:3] (rad) and a translation d[3:] (mm)."""
    return make_transform(matrix_from_rvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])


def test_a_one_camera_rig_is_the_camera(rig_cell):
    """The rig's methods on one camera at camera_from_rig = I give the camera's: residuals and the
    pose Jacobian to rounding, the same observed pose."""
    cam = rig_cell.rig.cameras[1]
    one = RigCameras(("right",), (cam,), np.array([np.eye(4)]))
    s = rig_station(2, rig_cell.cell.world_from_flange[2], {"right": rig_cell.views(0.3)[2]["right"]}, "s2", one,
                    False)
    T = moved(s.camera_from_mask, np.r_[0.01, -0.02, 0.005, 1.0, -2.0, 3.0])
    camera = CameraSensor(cam)
    np.testing.assert_allclose(station_residuals(one, T, s), station_residuals(camera, T, s), rtol=0, atol=1e-9)
    (r1, J1), (r2, J2) = pose_jacobian(one, T, s), pose_jacobian(camera, T, s)
    np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(J1, J2, rtol=0, atol=1e-9 * np.abs(J2).max())
    s.single_view_camera = None  # neither keeps the start pose: both solve the station again
    np.testing.assert_allclose(one.observed_pose(s), camera.observed_pose(s), atol=1e-6)


@pytest.mark.parametrize("kind", ["camera", "rig"])
def test_pose_jacobian_against_finite_differences(kind, rig_cell):
    if kind == "camera":
        cell = make_cell(np.random.default_rng(4), 3)
        sensor = CameraSensor(cell.camera.replace(kappa1=-2e-4))
        s = single_station(cell, 1)
        T0 = cell.camera_from_mask(1)
    else:
        sensor = rig_cell.rig
        s = rig_station(0, rig_cell.cell.world_from_flange[0], rig_cell.views()[0], "s0", sensor, False)
        T0 = s.camera_from_mask
        assert len(set(s.camera_index)) == 2  # both cameras see it
    T = moved(T0, np.r_[0.01, -0.02, 0.005, 1.0, -2.0, 3.0])
    r, J = pose_jacobian(sensor, T, s)
    np.testing.assert_allclose(r.reshape(-1, 2), station_residuals(sensor, T, s), rtol=0, atol=1e-9)
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1e-6
        num = (station_residuals(sensor, moved(T, d), s) - station_residuals(sensor, moved(T, -d), s)).ravel() / 2e-6
        np.testing.assert_allclose(J[:, j], num, rtol=1e-5, atol=1e-6 * np.abs(J).max())


def test_intrinsics_of_a_camera_and_of_a_rig(rig_cell):
    cell = make_cell(np.random.default_rng(4), 3)
    cam = cell.camera
    sensor = CameraSensor(cam)
    intr = ("f", "sx", "cx", "cy")
    np.testing.assert_array_equal(sensor.intrinsic_values(intr), [cam.focal_mm, cam.sx, cam.cx, cam.cy])
    moved_cam = sensor.with_intrinsics(intr, [cam.focal_mm * 1.01, 1.002, cam.cx + 3.0, cam.cy - 2.0]).camera
    assert (moved_cam.focal_mm, moved_cam.sx, moved_cam.cx, moved_cam.cy) == \
        (cam.focal_mm * 1.01, 1.002, cam.cx + 3.0, cam.cy - 2.0)
    assert sensor.with_intrinsics((), np.zeros(0)).camera is cam  # nothing estimated: the camera itself
    rig = rig_cell.rig
    assert rig.intrinsic_values(()).shape == (0,) and rig.with_intrinsics((), np.zeros(0)) is rig
    with pytest.raises(InputError, match="held"):
        rig.intrinsic_values(("f",))


def test_observed_pose_against_truth(rig_cell):
    """Noise-free: each sensor's own pose of a station is the true one; a start pose solved with the
    sensor's own intrinsics is kept as it is."""
    cell = make_cell(np.random.default_rng(4), 3)
    s = single_station(cell, 2)
    sensor = CameraSensor(cell.camera)
    truth = cell.camera_from_mask(2)
    assert np.abs(sensor.observed_pose(s) - truth).max() < 1e-8
    s.camera_from_mask, s.single_view_camera = truth.copy(), cell.camera
    assert sensor.observed_pose(s) is s.camera_from_mask
    rig = rig_cell.rig
    r = rig_station(3, rig_cell.cell.world_from_flange[3], rig_cell.views()[3], "s3", rig, False)
    assert rig.observed_pose(r) is r.camera_from_mask
    r.single_view_camera = None
    assert np.abs(rig.observed_pose(r) - rig_cell.rig_from_mask(3)).max() < 1e-8


@pytest.mark.parametrize("module", ["model", "starts", "validation", "refine", "uncertainty"])
def test_the_core_never_asks_which_sensor(module):
    """The shared hand-eye core reaches the rig only through the sensor's methods: it neither imports
    the rig's model nor names RigCameras."""
    tree = ast.parse((CORE / f"{module}.py").read_text(encoding="utf-8"))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "rig_model" not in imported and "rig" not in imported
    assert not any(isinstance(n, ast.Name) and n.id == "RigCameras" for n in ast.walk(tree))
