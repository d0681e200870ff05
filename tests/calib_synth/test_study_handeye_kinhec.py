"""The handeye-kinhec study's plumbing without KinHEC (an optional extra, not installed for the tests):
OpenCV's seven methods through the study's conventions recover the truth on exact poses of both mounts,
and without KinHEC the study stops with one line naming what to install."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from calib.transforms import invert_transform
from calib_synth.cell import make_cell
from calib_synth.studies import handeye_kinhec as hk


@pytest.mark.parametrize("eye_in_hand", [True, False])
def test_opencv_methods_recover_the_truth_on_exact_poses(eye_in_hand):
    cell = make_cell(np.random.default_rng(5), 10, eye_in_hand=eye_in_hand)
    A = [invert_transform(B) if eye_in_hand else B for B in cell.world_from_flange]
    C = [cell.camera_from_mask(k) for k in range(cell.n_stations)]
    out = hk.opencv_methods(A, C)
    assert sorted(out) == sorted(["cv2.TSAI", "cv2.PARK", "cv2.HORAUD", "cv2.ANDREFF", "cv2.DANIILIDIS",
                                  "cv2.SHAH", "cv2.LI"])
    for name, (T, seconds) in out.items():
        rot, mm = hk.pose_error(T, cell.X)
        assert rot < 1e-6 and mm < 1e-4, (name, rot, mm)
        assert seconds >= 0


def test_mean_pose_of_equal_poses_is_that_pose():
    cell = make_cell(np.random.default_rng(6), 3)
    T = cell.X
    np.testing.assert_allclose(hk.mean_pose([T, T, T]), T, atol=1e-12)


def test_without_kinhec_one_line(tmp_path):
    code = ("import sys; sys.modules['kinhec'] = None; import calib_synth.study as s; "
            "sys.exit(s.main(['handeye-kinhec', '--problems', '1']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == ["calib_synth.study: error: the handeye-kinhec study needs KinHEC: "
                                                "pip install kinhec (or calib[study])"]
    assert proc.stdout == ""
