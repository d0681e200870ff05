"""ArUco and AprilTag masks: layout, detection on noise-free renders against their exact truth
(calib_synth.render), poses through ``calib extrinsics`` and hand-eye calibration on rendered cells.

Measured (docs/validation/markers.md): the side-line refinement of calib.targets.markers
recovers rendered corners to 0.001-0.02 px RMS; the tolerance below is 0.05 px.
"""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from calib import calibrate_hand_eye
from calib.camera import Camera
from calib.errors import InputError, MaskNotFoundError
from calib.targets.detection import detect
from calib.targets.markers import refine_marker_corners
from calib.targets.masks import Mask, mask_from_dict
from calib.transforms import invert_transform, rotation_angle_deg
from calib_synth.cell import make_cell
from calib_synth.render import camera_from_mask_looking_at, render_view

K = [[1000.0, 0.0, 642.5], [0.0, 1000.0, 481.5], [0.0, 0.0, 1.0]]
CAMERA = Camera.from_camera_matrix(K)  # f in px
SIZE = (1280, 960)
TOL_PX = 0.05

DOCS = {
    "tag": {"type": "apriltag", "rows": 1, "cols": 1, "marker_mm": 100.0, "dictionary": "36h11", "ids": [17]},
    "aruco": {"type": "aruco", "rows": 1, "cols": 1, "marker_mm": 100.0, "dictionary": "DICT_5X5_100",
              "first_id": 42},
    "tag_grid": {"type": "apriltag", "rows": 3, "cols": 4, "marker_mm": 40.0, "separation_mm": 10.0,
                 "dictionary": "DICT_APRILTAG_25h9", "first_id": 3},
    "aruco_grid": {"type": "aruco", "rows": 4, "cols": 5, "marker_mm": 36.0, "separation_mm": 9.0,
                   "dictionary": "DICT_4X4_50"},
    "tag16_grid": {"type": "apriltag", "rows": 2, "cols": 3, "marker_mm": 48.0, "separation_mm": 12.0,
                   "dictionary": "16h5", "ids": [9, 2, 5, 0, 11, 7]},
}
MASKS = {name: mask_from_dict(doc) for name, doc in DOCS.items()}
#: (distance mm, tilt deg, roll deg, azimuth deg). No pose has its edges along the pixel rows: there
#: the renderer's point sampling of a supersampled pixel puts an edge to 1/supersample px (0.08 px
#: at a frontal, unrolled view), which is the render's error, not the detector's.
POSES = [(650, 5, 10, 0), (700, 30, 100, 30), (800, 45, 200, 75), (750, 20, 290, 140)]
POSE_IDS = [f"tilt{p[1]}roll{p[2]}" for p in POSES]


def render(mask, distance, tilt, roll, azimuth=0.0, **kw):
    camera_from_mask = camera_from_mask_looking_at(mask, distance, tilt, roll, azimuth)
    image, uv = render_view(mask, CAMERA, camera_from_mask, SIZE, **kw)
    assert uv.min() > 20 and np.all(uv.max(axis=0) < np.array(SIZE) - 20), "truth not inside the image"
    return image, uv, camera_from_mask


# -- layout ------------------------------------------------------------------------------------

def test_layout_is_opencvs_grid_board():
    """points_mask() is cv2.aruco.GridBoard's object points, marker by marker, with the ids."""
    for name in ("tag_grid", "aruco_grid", "tag16_grid"):
        mask = MASKS[name]
        grid = cv2.aruco.GridBoard((mask.cols, mask.rows), mask.marker_mm, mask.separation_mm,
                                   mask.marker_dictionary(), np.array(mask.marker_ids))
        np.testing.assert_array_equal(np.concatenate(grid.getObjPoints()), mask.points_mask())
        np.testing.assert_array_equal(grid.getIds().ravel(), mask.marker_ids)
    tag = MASKS["tag_grid"]
    assert tag.n_points == 48 and tag.spacing_mm == 50.0 and tag.marker_ids == tuple(range(3, 15))
    # marker 5 = row 1, column 1; its corner 2 (bottom-right) is at (50 + 40, 50 + 40)
    np.testing.assert_array_equal(tag.points_mask()[4 * 5 + 2], [90.0, 90.0, 0.0])
    assert MASKS["aruco"].marker_ids == (42,) and MASKS["aruco"].describe() == "aruco DICT_5X5_100 marker id 42"
    # built in code: the file's defaults (ids from 0, separation = pitch - marker side)
    coded = Mask("apriltag", 3, 4, 50.0, marker_mm=40.0, dictionary="DICT_APRILTAG_25h9")
    assert coded.marker_ids == tuple(range(12)) and coded.separation_mm == 10.0
    np.testing.assert_array_equal(coded.points_mask(), tag.points_mask())


@pytest.mark.parametrize("doc, message", [
    ({"dictionary": "DICT_9X9_50"}, r"unknown ArUco `dictionary` 'DICT_9X9_50'"),
    ({"type": "apriltag", "dictionary": "36h12"}, r"unknown AprilTag family `dictionary` '36h12'"),
    ({"dictionary": "DICT_APRILTAG_36h11"}, r"is an AprilTag family: use type apriltag"),
    ({"ids": [1, 2, 3]}, r"`ids` lists 3 ids but rows x cols = 2x3 makes 6 markers"),
    ({"ids": [0, 1, 2, 3, 4, 50]}, r"`ids`: marker id 50 is not in DICT_4X4_50 \(ids 0..49\)"),
    ({"ids": [0, 1, 2, 3, 4, 4]}, r"marker id 4 is listed twice"),
    ({"first_id": 45}, r"`first_id` 45 \+ 6 markers runs past the 50 ids of DICT_4X4_50"),
    ({"ids": [0, 1, 2, 3, 4, 5], "first_id": 0}, r"give `ids` or `first_id`, not both"),
    ({"separation_mm": None}, r"missing key 'separation_mm'"),
    ({"rows": 0}, r"`rows` must be an integer ≥ 1"),
    ({"spacing_mm": 30.0}, r"the pitch is `marker_mm` \+ `separation_mm`"),
])
def test_bad_marker_mask_files(doc, message):
    base = {"type": "aruco", "rows": 2, "cols": 3, "marker_mm": 30.0, "separation_mm": 5.0, "dictionary": "DICT_4X4_50"}
    data = {k: v for k, v in {**base, **doc}.items() if v is not None}
    with pytest.raises(InputError, match=message):
        mask_from_dict(data)


# -- detection against the truth ----------------------------------------------------------------

@pytest.mark.parametrize("pose", POSES, ids=POSE_IDS)
@pytest.mark.parametrize("name", list(DOCS))
def test_detected_corners_match_the_render(name, pose):
    mask = MASKS[name]
    image, uv, _ = render(mask, *pose)
    det = detect(image, mask)
    np.testing.assert_array_equal(det.ids, np.arange(mask.n_points))  # every marker, in layout order
    np.testing.assert_array_equal(det.p_mask, mask.points_mask())
    err = np.linalg.norm(det.uv_px - uv, axis=1)
    assert np.sqrt(np.mean(err**2)) < TOL_PX and err.max() < 3 * TOL_PX, (np.sqrt(np.mean(err**2)), err.max())


def test_refinement_beats_opencvs_subpix():
    """The side-line refinement against cv2.aruco's CORNER_REFINE_SUBPIX on the same render: OpenCV's
    corners of a marker's square (an L-corner next to the data bits) are 0.1-0.3 px off."""
    mask = MASKS["tag"]
    image, uv, _ = render(mask, *POSES[1])
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    corners, ids, _ = cv2.aruco.ArucoDetector(mask.marker_dictionary(), params).detectMarkers(image)
    assert ids.ravel().tolist() == [17]
    subpix = np.sqrt(np.mean(np.sum((corners[0].reshape(4, 2) - uv) ** 2, axis=1)))
    ours = refine_marker_corners(image, corners[0].reshape(1, 4, 2), 8)[0]
    rms = np.sqrt(np.mean(np.sum((ours - uv) ** 2, axis=1)))
    assert rms < TOL_PX < subpix, (rms, subpix)


def test_light_on_dark_and_blurred_markers():
    mask = MASKS["aruco_grid"]
    image, uv, _ = render(mask, *POSES[1], blur_px=1.2, noise=1.0)
    det = detect(image, mask)
    assert len(det.ids) == mask.n_points
    assert np.sqrt(np.mean(np.sum((det.uv_px - uv) ** 2, axis=1))) < 0.1


def test_partial_board_gives_the_markers_seen():
    mask = MASKS["aruco_grid"]
    image, uv, _ = render(mask, *POSES[1])
    # cover (to the background) every marker whose centre has u below the board's middle
    centres = uv.reshape(-1, 4, 2).mean(axis=1)
    middle = np.median(centres[:, 0])
    hidden = centres[:, 0] < middle
    for quad in uv.reshape(-1, 4, 2)[hidden]:
        cv2.fillConvexPoly(image, np.round(quad).astype(np.int32), 128)
    det = detect(image, mask)
    seen = np.flatnonzero(~hidden)
    np.testing.assert_array_equal(det.ids, (4 * seen[:, None] + np.arange(4)).ravel())
    assert np.sqrt(np.mean(np.sum((det.uv_px - uv[det.ids]) ** 2, axis=1))) < TOL_PX


def test_no_marker_is_not_found():
    mask = MASKS["tag"]
    image, _, _ = render(mask, *POSES[0])
    with pytest.raises(MaskNotFoundError, match=r"no apriltag 36h11 marker id 17 found \(no DICT_APRILTAG_36h11"):
        detect(np.full_like(image, 200), mask)


def test_a_board_larger_than_the_mask_file_is_refused():
    """A 2x3 mask file on the 4x5 board: the other markers' ids are not in its layout."""
    board = MASKS["aruco_grid"]
    image, _, _ = render(board, *POSES[0])
    small = mask_from_dict({**DOCS["aruco_grid"], "rows": 2, "cols": 3})
    with pytest.raises(MaskNotFoundError, match=r"marker id \d+ is not in the mask's layout .*check ids/rows/cols"):
        detect(image, small)


def test_wrong_separation_is_not_the_image_of_a_plane():
    """The same ids with a pitch 2.5x too large: the corners fit no homography of the layout."""
    image, _, _ = render(MASKS["aruco_grid"], *POSES[1])
    wrong = mask_from_dict({**DOCS["aruco_grid"], "separation_mm": 80.0})
    with pytest.raises(MaskNotFoundError, match=r"not the image of the layout's plane"):
        detect(image, wrong)


def test_a_marker_seen_twice_is_refused():
    mask = MASKS["tag"]
    image, _, _ = render(mask, 1300, 0, 0)
    h, w = image.shape
    twice = np.full_like(image, 255)
    twice[:, : w // 2] = image[:, w // 4: w // 4 + w // 2]
    twice[:, w // 2:] = image[:, w // 4: w // 4 + w // 2]
    with pytest.raises(MaskNotFoundError, match=r"marker id 17 is seen 2 times"):
        detect(twice, mask)


# -- poses: calib extrinsics on renders ------------------------------------------------------------

def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "calib.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


@pytest.mark.parametrize("name", ["tag", "aruco", "tag_grid", "aruco_grid"])
def test_extrinsics_cli_pose_matches_the_render(tmp_path, name):
    mask = MASKS[name]
    (tmp_path / "mask.yaml").write_text(yaml.safe_dump(DOCS[name]))
    (tmp_path / "camera.yaml").write_text(f"model: opencv\ncamera_matrix: {K}\n")
    truths = []
    for k, pose in enumerate(POSES[1:]):
        image, _, camera_from_mask = render(mask, *pose)
        cv2.imwrite(str(tmp_path / f"{k}.png"), image)
        truths.append(invert_transform(camera_from_mask))
    out = run_cli("extrinsics", "--camera", tmp_path / "camera.yaml", "--mask", tmp_path / "mask.yaml",
                  *[tmp_path / f"{k}.png" for k in range(len(truths))], "--json", tmp_path / "pose.json")
    assert out.returncode == 0, out.stderr
    views = json.loads((tmp_path / "pose.json").read_text())
    views = views if isinstance(views, list) else views["views"]
    assert len(views) == len(truths)
    for view, truth in zip(views, truths):
        world_from_camera = np.array(view["world_from_camera"])
        rot = rotation_angle_deg(world_from_camera[:3, :3], truth[:3, :3])
        pos = np.linalg.norm(world_from_camera[:3, 3] - truth[:3, 3])
        # a single 100 mm marker at 700-800 mm gives 4 points: 0.05 deg, 0.5 mm (measured 0.002-0.02 deg)
        assert rot < 0.05 and pos < 0.5, (view.get("image"), rot, pos)


# -- hand-eye on rendered cells --------------------------------------------------------------------

@pytest.mark.parametrize("eye_in_hand, name", [(True, "tag_grid"), (False, "aruco_grid")])
def test_handeye_on_rendered_marker_cells(eye_in_hand, name):
    mask = MASKS[name]
    cell = make_cell(np.random.default_rng(3), 6, eye_in_hand=eye_in_hand, mask=mask, distance_mm=(450.0, 600.0))
    dets = [detect(cell.render(k, blur_px=0.8, noise=1.0), mask) for k in range(cell.n_stations)]
    for k, d in enumerate(dets):
        assert len(d.ids) == mask.n_points
        assert np.sqrt(np.mean(np.sum((d.uv_px - cell.pixels(k)[1]) ** 2, axis=1))) < 0.15  # blur, noise
    r = calibrate_hand_eye(cell.world_from_flange, [(d.p_mask, d.uv_px) for d in dets], cell.camera,
                           eye_to_hand=not eye_in_hand, fix_focal=True)
    X = r.flange_from_camera if eye_in_hand else r.world_from_camera
    rot = rotation_angle_deg(X[:3, :3], cell.X[:3, :3])
    trans = np.linalg.norm(X[:3, 3] - cell.X[:3, 3])
    assert rot < 0.05 and trans < 0.5, (rot, trans)
