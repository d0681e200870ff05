"""The projection difference of two cameras (calib.intrinsics.compare) and calib intrinsics --compare."""

import json

import cv2
import numpy as np
import pytest
from badinput import EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

from calib.camera import Camera
from calib.errors import InputError
from calib.intrinsics.compare import compare_camera_files, projection_diff, unproject
from calib.io.opencv_yaml import write_camera_yaml
from calib.transforms import matrices_from_rvecs

SIZE = (1280, 960)
K = np.array([[1100.0, 0, 650.0], [0, 1090.0, 470.0], [0, 0, 1]])
DIST = [-0.12, 0.08, 4e-4, -3e-4, 0.0]
NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def _camera(K=K, dist=DIST):
    return Camera.from_camera_matrix(np.asarray(K, float), dist)


def _direct(camera_a, camera_b, q, R=None):
    """OpenCV alone: undistort with A, rotate, project with B."""
    xy = cv2.undistortPoints(q.reshape(-1, 1, 2), camera_a.camera_matrix(), np.array(camera_a.dist_coeffs),
                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)).reshape(-1, 2)
    p = np.column_stack([xy, np.ones(len(xy))]) @ (np.eye(3) if R is None else R).T
    uv = cv2.projectPoints(p, np.zeros(3), np.zeros(3), camera_b.camera_matrix(), np.array(camera_b.dist_coeffs))[0]
    return uv.reshape(-1, 2) - q


def test_a_camera_against_itself_differs_by_nothing():
    for fit in (True, False):
        d = projection_diff(_camera(), _camera(), SIZE, fit_rotation=fit)
        s = d.summary()
        assert s["max_px"] < 1e-9 and s["center_px"] < 1e-9 and max(s["corners_px"]) < 1e-9
        assert s["rotation_deg"] < 1e-9 and s["left_out"] == 0 and s["grid"] == [41, 31]


def test_two_known_cameras_equal_the_direct_computation():
    K2 = K.copy()
    K2[0, 0], K2[1, 2] = 1104.0, 473.0
    a, b = _camera(), _camera(K2, [-0.10, 0.05, 0.0, 2e-4, 0.01])
    d = projection_diff(a, b, SIZE, fit_rotation=False)
    uu, vv = np.meshgrid(d.us, d.vs)
    q = np.column_stack([uu.ravel(), vv.ravel()])
    assert np.abs(d.diff_px.reshape(-1, 2) - _direct(a, b, q)).max() < 1e-6
    # with the rotation fitted: the direct computation at its rotation, which lowers the sum of squares
    f = projection_diff(a, b, SIZE)
    assert np.abs(f.diff_px.reshape(-1, 2) - _direct(a, b, q, f.b_from_a)).max() < 1e-6
    assert np.sum(f.magnitude_px**2) < np.sum(d.magnitude_px**2)
    for rvec in np.eye(3) * 1e-5:  # a minimum: any small extra rotation raises it
        assert np.sum(_direct(a, b, q, matrices_from_rvecs(rvec)[0] @ f.b_from_a) ** 2) > np.sum(f.magnitude_px**2)


def test_a_centre_shift_is_a_uniform_difference_and_nearly_a_rotation():
    K2 = K.copy()
    K2[0, 2] += 2.0
    a, b = _camera(dist=None), _camera(K2, None)
    d = projection_diff(a, b, SIZE, fit_rotation=False)
    assert np.abs(d.diff_px - (2.0, 0.0)).max() < 1e-9
    f = projection_diff(a, b, SIZE)
    # a rotation by θ about y moves a pixel by f θ (1 + x²): θ a little under 2 px / f fits best
    assert 0.8 < f.summary()["rotation_deg"] / np.degrees(2.0 / 1100.0) < 1.0
    assert f.summary()["rms_px"] < 0.2 * d.summary()["rms_px"]


@pytest.mark.parametrize("fit", [False, True])
def test_the_jacobians_equal_finite_differences(fit):
    a = _camera()
    d0 = projection_diff(a, a, SIZE, fit_rotation=fit, names_a=NAMES, names_b=NAMES)
    G_a, G_b, valid = d0.jacobians
    base = np.array([1100.0, 1090.0, 650.0, 470.0, *DIST[:4]])
    for j, step in enumerate([0.01, 0.01, 0.01, 0.01, 1e-6, 1e-6, 1e-7, 1e-7]):
        x = base.copy()
        x[j] += step
        pert = _camera([[x[0], 0, x[2]], [0, x[1], x[3]], [0, 0, 1]], [*x[4:], 0.0])
        for G, (ca, cb) in ((G_a, (pert, a)), (G_b, (a, pert))):
            fd = projection_diff(ca, cb, SIZE, fit_rotation=fit).diff_px[valid] / step
            assert np.abs(fd - G[:, :, j]).max() < 2e-3 * np.abs(G[:, :, j]).max() + 1e-9


def test_pixels_beyond_the_fold_over_are_left_out():
    folding = _camera(dist=[0.0, -1.5, 0.0, 0.0, 0.0])  # r + k2 r^5 turns back at r = 0.57
    p, valid = unproject(folding, np.array([[650.0, 470.0], [1279.0, 959.0]]))
    assert valid.tolist() == [True, False]
    d = projection_diff(folding, _camera(), SIZE)
    assert d.summary()["left_out"] > 0 and np.isnan(d.diff_px[-1, -1]).all()
    with pytest.raises(InputError, match="Expected `camera_b` to be a calib.Camera"):
        projection_diff(folding, "b.yml", SIZE)


def _write(path, camera, size=SIZE):
    write_camera_yaml(str(path), camera, image_size=size)
    return path


def test_compare_camera_files_and_the_cli(tmp_path):
    K2 = K.copy()
    K2[1, 1] = 1093.0
    a, b = _write(tmp_path / "a.yml", _camera()), _write(tmp_path / "b.yml", _camera(K2, DIST))
    same = compare_camera_files(a, a).summary()
    assert same["max_px"] < 1e-9
    direct = projection_diff(_camera(), _camera(K2, DIST), SIZE).summary()
    proc = run_calib("intrinsics", "--compare", a, b, "--json", "d.json", "--plot", "pics", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "d.json").read_text())
    assert data["rms_px"] == pytest.approx(direct["rms_px"], rel=1e-9)
    assert data["corners_px"] == pytest.approx(direct["corners_px"], rel=1e-9) and data["fit_rotation"]
    assert "rms" in proc.stdout and "corners" in proc.stdout
    assert cv2.imread(str(tmp_path / "pics" / "projection_diff.png")) is not None
    proc = run_calib("intrinsics", "--compare", a, b, "--no-fit-rotation", "--json", "-", cwd=tmp_path)
    raw = json.loads(proc.stdout)
    assert raw["fit_rotation"] is False and raw["rotation_deg"] == 0.0 and raw["max_px"] > direct["max_px"]


def test_compare_bad_input(tmp_path):
    a = _write(tmp_path / "a.yml", _camera())
    small = _write(tmp_path / "small.yml", _camera(), size=(640, 480))
    text = tmp_path / "notes.yml"
    text.write_text("hello: 1\n")
    out = tmp_path / "d.json"
    check_clean_failure(["intrinsics", "--compare", a, small, "--json", out], cwd=tmp_path, code=EXIT_INPUT,
                        names=small, problem="image size 640x480 is not that of", inputs=[a, small], outputs=[out])
    check_clean_failure(["intrinsics", "--compare", a, text, "--json", out], cwd=tmp_path, code=EXIT_INPUT,
                        names=text, problem="camera", inputs=[a, text], outputs=[out])
    check_clean_failure(["intrinsics", "--compare", a, a, "--yaml", tmp_path / "c.yml"], cwd=tmp_path,
                        code=EXIT_USAGE, names="--yaml", problem="does not apply to --compare", inputs=[a])
