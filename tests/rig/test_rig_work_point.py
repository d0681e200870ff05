"""``calib rig --work-point``: the σ of a rig-frame point located through each camera of the rig,
against finite-difference propagation of the rig's pose covariance, and from the command line."""

import json

import numpy as np
import pytest

from calib.check.workpoint import work_point_sigma, world_from_camera_covariance
from calib.rig import calibrate_rig
from calib.transforms import invert_transform, make_transform, matrix_from_rvec, rvec_from_matrix
from calib_synth.rig import rig_preset, rig_views
from tests.badinput import EXIT_USAGE, check_clean_failure, run_calib
from tests.rig.test_cli_rig import _rig, workdir  # noqa: F401  (the module fixture)


def _located(x: np.ndarray, p_camera: np.ndarray) -> np.ndarray:
    """A camera-frame point located in the rig frame through camera_from_rig = (rvec, tvec) x."""
    C = make_transform(matrix_from_rvec(x[:3]), x[3:])
    return (invert_transform(C) @ np.r_[p_camera, 1.0])[:3]


def test_work_point_sigma_matches_finite_difference_propagation():
    p = rig_preset("rig4")
    result = calibrate_rig(p.cameras, rig_views(p, 0.3, np.random.default_rng(3)), validation=False)
    point = np.array([150.0, -80.0, 900.0])
    blocks = result.pose_covariances(result.covariance)
    assert len(blocks) == len(p.cameras) - 1
    for name, block in blocks.items():
        c = result.names.index(name)
        C = result.camera_from_rig(c)
        wp = work_point_sigma(result.rig_from_camera(c), world_from_camera_covariance(C, block), point, frame="rig")
        x0 = np.r_[rvec_from_matrix(C[:3, :3]), C[:3, 3]]
        p_camera = (C @ np.r_[point, 1.0])[:3]
        h = 1e-6
        J = np.column_stack([(_located(x0 + h * e, p_camera) - _located(x0 - h * e, p_camera)) / (2 * h)
                             for e in np.eye(6)])
        expected = J @ block @ J.T
        assert np.abs(wp.covariance - expected).max() < 1e-6 * np.abs(expected).max()
        assert np.allclose(wp.sigma_mm, np.sqrt(np.diag(expected)), rtol=1e-6)
        assert np.allclose(np.sort(wp.ellipsoid["semi_axes_mm"] ** 2), np.linalg.eigvalsh(expected), rtol=1e-6)


def test_cli_rig_work_point(workdir):  # noqa: F811
    proc = run_calib(*_rig("--no-validation", "--work-point=0,-20,500", "--json", "wp.json"), cwd=workdir)
    assert proc.returncode == 0, proc.stderr
    assert "through camera right: work point (0.0, -20.0, 500.0) mm in the rig frame" in proc.stdout
    data = json.loads((workdir / "wp.json").read_text())
    wp = data["work_point"]["right"]
    cov = np.array(wp["covariance_mm2"])
    assert wp["frame"] == "rig" and np.allclose(wp["sigma_mm"], np.sqrt(np.diag(cov)))
    assert 0 < min(wp["sigma_mm"]) and max(wp["sigma_mm"]) < 5.0
    assert list(data["work_point"]) == ["right"]  # the reference camera has no pose to err


def test_cli_rig_work_point_wrong_frame(workdir):  # noqa: F811
    check_clean_failure(_rig("--no-validation", "--work-point", "0,0,500", "--work-point-frame", "flange"),
                        cwd=workdir, code=EXIT_USAGE, names="--work-point-frame", problem="rig frame")


@pytest.mark.parametrize("text", ["0,0", "a,b,c"])
def test_cli_rig_work_point_bad_point(workdir, text):  # noqa: F811
    check_clean_failure(_rig("--no-validation", f"--work-point={text}"), cwd=workdir, code=EXIT_USAGE,
                        names="--work-point", problem="three numbers")


def test_cli_rig_work_point_plot(workdir):  # noqa: F811
    """--workspace with --work-point-plot: one σ map (PNG) per camera but the reference."""
    import cv2

    proc = run_calib(*_rig("--no-validation", "--work-point=0,0,500", "--workspace=-200,-200,300,200,200,300",
                           "--work-point-plot", "wpp"), cwd=workdir)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (workdir / "wpp").iterdir()) == ["right.png"]
    assert "wrote wpp/right.png" in proc.stdout
    img = cv2.imread(str(workdir / "wpp" / "right.png"))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 200
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # a colour map, not a blank picture


@pytest.mark.parametrize("given, missing", [(["--workspace=0,0,100,100,100,100"], "--work-point-plot"),
                                            (["--work-point-plot", "wpp2"], "--workspace")])
def test_cli_rig_work_point_plot_needs_both(workdir, given, missing):  # noqa: F811
    check_clean_failure(_rig("--no-validation", *given), cwd=workdir, code=EXIT_USAGE, names=missing,
                        problem="go together")
