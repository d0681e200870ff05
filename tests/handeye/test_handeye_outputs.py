"""``calib handeye --overlay`` and ``--points-out``, and the per-station views they draw
(calib.handeye.overlay), on the ROS-Industrial eye-in-hand set."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import calib
from calib.handeye import calibrate_hand_eye, station_reprojections
from calib.io import load_points, load_robot_poses
from calib.targets.detection import detect_file
from calib.transforms import apply_transform

ROSI = Path(__file__).parents[1] / "data" / "images" / "rosi_10x10"
STATIONS = [0, 3, 6, 9, 12, 14]


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "calib.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


@pytest.fixture(scope="module")
def rosi_stations():
    camera = calib.load_camera(ROSI / "camera.yaml")
    mask = calib.load_mask(ROSI / "mask.yaml")
    poses = load_robot_poses(ROSI / "poses.csv", "m")
    names = [f"{k}.png" for k in STATIONS]
    dets = [detect_file(ROSI / n, mask) for n in names]
    return camera, mask, [poses[n] for n in names], names, dets


def test_overlay_points_are_reprojected_through_the_hand_eye_chain(rosi_stations):
    """The overlay's red dots (detected + residual) are the mask points projected through
    inv(flange_from_camera) @ inv(world_from_flange_k) @ world_from_mask with the calibrated
    camera: the joint solution, not each station's own pose."""
    camera, mask, B, names, dets = rosi_stations
    result = calibrate_hand_eye(B, [(d.p_mask, d.uv_px) for d in dets], camera, fix_focal=True,
                                robot_model="exact", names=names, validation=False)
    records = station_reprojections(result, names, dets, mask)
    assert [r.image for r in records] == names
    for record, det, Bk in zip(records, dets, B):
        np.testing.assert_array_equal(record.uv_px, det.uv_px)
        chain = result.predict_camera_from_mask(Bk)
        expected = result.camera.project(apply_transform(chain, det.p_mask))
        np.testing.assert_allclose(record.reprojected_px, expected, atol=1e-6)
        # the axes are the mask's, placed by the same chain, 3 spacings long
        np.testing.assert_allclose(record.world_from_camera @ chain, np.eye(4), atol=1e-9)
        assert record.camera is result.camera and record.axis_mm == 3 * mask.spacing_mm
    single = [r["rms_px"] for r in result.stations]
    assert [r.rms_px for r in records] == single


def test_station_reprojections_need_one_image_per_station(rosi_stations):
    camera, mask, B, names, dets = rosi_stations
    result = calibrate_hand_eye(B, [(d.p_mask, d.uv_px) for d in dets], camera, fix_focal=True,
                                robot_model="exact", validation=False)
    with pytest.raises(ValueError, match="6 stations, 5 images"):
        station_reprojections(result, names[:5], dets[:5], mask)


def test_cli_writes_one_overlay_and_one_points_file_per_image(tmp_path, rosi_stations):
    """Files named by the image stems; a points file holds exactly the station's detections
    (mask frame, mm, and pixels); an overlay is a picture of the image's size."""
    _, _, _, names, dets = rosi_stations
    ov, pts = tmp_path / "new" / "ov", tmp_path / "pts"
    out = run_cli("handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot",
                  ROSI / "poses.csv", "--robot-units", "m", "--fix-focal", *(ROSI / n for n in names),
                  "--overlay", ov, "--points-out", pts, "--json", "-")
    assert out.returncode == 0, out.stderr
    assert out.stdout.lstrip().startswith("{")  # --json - : the JSON alone on stdout
    stems = sorted(str(k) for k in STATIONS)
    assert sorted(p.stem for p in ov.iterdir()) == stems and all(p.suffix == ".png" for p in ov.iterdir())
    assert sorted(p.stem for p in pts.iterdir()) == stems and all(p.suffix == ".txt" for p in pts.iterdir())
    for name, det in zip(names, dets):
        p, uv = load_points(pts / (Path(name).stem + ".txt"))
        np.testing.assert_array_equal(p, det.p_mask)
        np.testing.assert_array_equal(uv, det.uv_px)
        picture = cv2.imread(str(ov / (Path(name).stem + ".png")))
        assert picture.shape[1::-1] == det.image_size


def test_cli_skips_the_image_without_the_mask(tmp_path):
    """An image in which the mask is not found gives no overlay and no points file; the others
    do, and the exit code is 1."""
    for k in STATIONS:
        shutil.copy(ROSI / f"{k}.png", tmp_path / f"{k}.png")
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((480, 640), 128, np.uint8))
    rows = (ROSI / "poses.csv").read_text().splitlines()
    (tmp_path / "poses.csv").write_text("\n".join(rows + ["blank.png" + rows[2][rows[2].index(","):]]) + "\n")
    out = run_cli("handeye", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", "--robot",
                  tmp_path / "poses.csv", "--robot-units", "m", "--fix-focal", "blank.png",
                  *(f"{k}.png" for k in STATIONS), "--overlay", "ov", "--points-out", "pts", cwd=tmp_path)
    assert out.returncode == 1, out.stderr
    assert "blank.png" in out.stderr
    assert sorted(p.name for p in (tmp_path / "ov").iterdir()) == sorted(f"{k}.png" for k in STATIONS)
    assert sorted(p.name for p in (tmp_path / "pts").iterdir()) == sorted(f"{k}.txt" for k in STATIONS)


def test_euler_angles_are_tilt_swing_spin():
    """pose_summary: R = Rz(tilt) Ry(swing) Rx(spin), under these three names only."""
    from calib.handeye import pose_summary
    from calib.transforms import make_transform, matrix_from_euler_zyx

    T = make_transform(matrix_from_euler_zyx(*np.radians([30.0, -20.0, 110.0])), [1.0, 2.0, 3.0])
    e = pose_summary(T)["euler_zyx_deg"]
    assert [e["tilt"], e["swing"], e["spin"]] == pytest.approx([30.0, -20.0, 110.0], abs=1e-12)
    assert sorted(e) == ["spin", "swing", "tilt"]


def test_json_focal_length_unit_follows_the_camera(rosi_stations, tmp_path):
    """An OpenCV camera matrix (no pixel pitch): f in px, focal_length_unit "px", focal_length_mm
    null; with the pitch known, f in mm under both names."""
    camera, _, B, names, dets = rosi_stations
    result = calibrate_hand_eye(B, [(d.p_mask, d.uv_px) for d in dets], camera, fix_focal=True,
                                robot_model="exact", validation=False)
    d = result.to_dict()
    assert not camera.pitch_known
    assert d["focal_length_unit"] == "px" and d["focal_length"] == camera.focal_mm and d["focal_length_mm"] is None
    assert result.focal_length_unit == "px"
    mm = calibrate_hand_eye(B, [(d.p_mask, d.uv_px) for d in dets], camera.replace(pitch_known=True),
                            fix_focal=True, robot_model="exact", validation=False)
    d = mm.to_dict()
    assert d["focal_length_unit"] == "mm" and d["focal_length_mm"] == d["focal_length"] == mm.focal_length_mm
