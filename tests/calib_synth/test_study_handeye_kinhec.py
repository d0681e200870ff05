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


def test_track_cells_and_goals_of_the_tracks():
    """Every track per mount, the noise track per kind of robot error; the stated goals are the noise
    track's, the other tracks' the same comparison without a goal."""
    cells = hk.track_cells(tracks=hk.TRACKS)
    names = [c[0] for c in cells]
    assert names[:4] == ["eye-in-hand, independent", "eye-in-hand, kinematic", "eye-to-hand, independent",
                         "eye-to-hand, kinematic"]
    assert ("eye-to-hand, outliers", "outliers", "independent-r2") in cells and len(cells) == 10
    assert all(kind in hk.ROBOT_NOISE for _, _, kind in cells)
    summary = {"methods": {"calib auto (default)": {"rotation_deg_median": 0.01, "position_mm_median": 0.3},
                           "cv2.SHAH": {"rotation_deg_median": 0.02, "position_mm_median": 0.2}}}
    out = hk.goals({"eye-in-hand, independent": summary, "eye-in-hand, pnp": summary},
                   {"eye-in-hand, independent": "noise", "eye-in-hand, pnp": "pnp"})
    assert [(g["stated"], g["met"]) for g in out] == [(True, True), (True, False), (False, True), (False, False)]


def test_a_reflection_is_a_failed_solution():
    T = np.eye(4)
    assert hk.is_pose(T)
    T[2, 2] = -1.0
    assert not hk.is_pose(T) and not hk.is_pose(None) and not hk.is_pose(np.full((4, 4), np.nan))
