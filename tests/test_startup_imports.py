"""What ``calib extrinsics`` imports: scipy's heavy subpackages and the hand-eye and slit machinery
are not needed to solve views of a mask, and each of them costs tens of milliseconds of start-up
(scipy.spatial.transform about 0.07 s, scipy.optimize more). Checked in a fresh interpreter, by
``sys.modules``, so that a new top-level import cannot bring them back unnoticed; no timing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

BOARD = Path(__file__).parent / "data" / "images" / "opencv_chessboard_9x6"
#: Module prefixes that the extrinsics path must not import.
NOT_NEEDED = ("scipy.spatial", "scipy.optimize", "scipy.special", "scipy.sparse", "calib.handeye", "calib.slit",
              "calib_synth")


def _modules_after(code: str) -> list:
    """The names in sys.modules after running ``code`` in a fresh interpreter."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=BOARD)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _unwanted(modules: list, prefixes=NOT_NEEDED) -> list:
    return [m for m in modules if any(m == p or m.startswith(p + ".") for p in prefixes)]


def test_importing_the_extrinsics_command_imports_no_scipy():
    modules = _modules_after("import calib.cli.extrinsics")
    assert "calib.cli.extrinsics" in modules and "cv2" in modules  # the probe did import the command
    assert _unwanted(modules, ("scipy", *NOT_NEEDED)) == []


def test_solving_images_imports_no_rotation_or_optimisation_machinery():
    code = ("import contextlib, io\nfrom calib.cli.main import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    code = main(['extrinsics', '--camera', 'left_intrinsics.yml', '--mask', 'mask.yaml', '--fix-focal',"
            " '--json', '-', 'left01.jpg'])\nassert code == 0, code\n")
    modules = _modules_after(code)
    assert "calib.extrinsics.pose" in modules and "calib.targets.chessboard" in modules  # it did solve the view
    assert _unwanted(modules, ("scipy", *NOT_NEEDED)) == []  # no scipy at all: the line system's QR is numpy's


def test_rvec_without_scipy_matches_opencv_rodrigues_at_every_angle():
    """calib.transforms.rvec_from_matrix (numpy) against cv2.Rodrigues of the same matrix, from
    1e-9 rad to π (where the axis comes from the symmetric part)."""
    import cv2

    from calib.transforms import rvec_from_matrix

    rng = np.random.default_rng(7)
    for angle in (0.0, 1e-9, 1e-4, 0.3, 1.5, 2.0, 2.5, 3.0, np.pi - 1e-3, np.pi - 1e-7):
        axis = rng.normal(size=3)
        rvec = angle * axis / np.linalg.norm(axis)
        R = cv2.Rodrigues(rvec)[0]
        np.testing.assert_allclose(rvec_from_matrix(R), rvec, rtol=0, atol=1e-12)
    half_turn = rvec_from_matrix(np.diag([-1.0, 1.0, -1.0]))  # 180° about y: ±π y
    np.testing.assert_allclose(np.abs(half_turn), [0, np.pi, 0], rtol=0, atol=1e-15)


def test_batched_rodrigues_matches_opencv_at_every_angle():
    """calib.transforms.matrices_from_rvecs (numpy, batched) against cv2.Rodrigues of each
    vector, from 0 through the small-angle series (below 1e-6 rad) to π and beyond."""
    import cv2

    from calib.transforms import matrices_from_rvecs

    rng = np.random.default_rng(8)
    angles = [0.0, 1e-12, 1e-9, 9.9e-7, 1.01e-6, 1e-4, 0.3, 1.5, 3.0, np.pi, 4.0, 7.0]
    axes = rng.normal(size=(len(angles), 3))
    rvecs = np.array(angles)[:, None] * axes / np.linalg.norm(axes, axis=1, keepdims=True)
    R = matrices_from_rvecs(rvecs)
    assert R.shape == (len(angles), 3, 3)
    for k, rvec in enumerate(rvecs):
        np.testing.assert_allclose(R[k], cv2.Rodrigues(rvec)[0], rtol=0, atol=2e-15)
        np.testing.assert_allclose(R[k] @ R[k].T, np.eye(3), rtol=0, atol=2e-15)
