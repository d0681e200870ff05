"""Detection on noise-free calib_synth renders, against their exact truth (calib_synth.render).

Measured accuracy of the simple renderer: circle centres about 0.04 px, chessboard and
ChArUco corners 0.1-0.3 px; the tolerances below are 0.1 px and 0.35 px.
"""

import os

import cv2
import numpy as np
import pytest

from calib.camera import Camera
from calib.extrinsics import solve_extrinsics, solve_views
from calib.targets.detection import Detection, ImageError, MaskNotFoundError, detect, detect_file, read_image
from calib.targets.masks import Mask
from calib.targets.views import detect_all
from calib.transforms import invert_transform, make_transform, matrix_from_rvec, rotation_angle_deg
from calib_synth.render import camera_from_mask_looking_at, render_view

K = [[800.0, 0.0, 322.5], [0.0, 800.0, 241.5], [0.0, 0.0, 1.0]]
CAMERA = Camera.from_camera_matrix(K)  # f in px
SIZE = (640, 480)

MASKS = {
    "chessboard": Mask("chessboard", rows=6, cols=9, spacing_mm=25.0),
    "circles": Mask("circles", rows=6, cols=5, spacing_mm=30.0),
    "acircles": Mask("acircles", rows=11, cols=4, spacing_mm=10.0),
    "origin_dot": Mask("circles", rows=10, cols=10, spacing_mm=15.0, origin_dot=True),
    "charuco": Mask("charuco", rows=7, cols=5, spacing_mm=30.0, square_mm=30.0, marker_mm=22.0,
                    dictionary="DICT_6X6_250"),
}
TOL_PX = {"chessboard": 0.35, "charuco": 0.35, "circles": 0.1, "acircles": 0.1, "origin_dot": 0.1}
#: (distance mm, tilt deg, roll deg, azimuth deg). ChArUco markers of 22 mm (~17 px at 1000 mm) are
#: not all decoded at 1000 mm with a 25-40 deg tilt, hence the far view is the least tilted.
POSES = [(700, 20, 0, 0), (850, 25, 100, 30), (900, 40, 190, 75), (1000, 10, 280, 140)]
POSE_IDS = [f"roll{p[2]}" for p in POSES]


def render(mask, distance, tilt, roll, azimuth=0.0, **kw):
    """(image, exact uv of mask.points_mask(), camera_from_mask); all points well inside."""
    camera_from_mask = camera_from_mask_looking_at(mask, distance, tilt, roll, azimuth)
    image, uv = render_view(mask, CAMERA, camera_from_mask, SIZE, **kw)
    assert uv.min() > 20 and np.all(uv.max(axis=0) < np.array(SIZE) - 20), "truth not inside the image"
    return image, uv, camera_from_mask


def nearest_truth(det, uv):
    """For each detected point, the index of the nearest exact projection, and that distance."""
    d = np.linalg.norm(det.uv_px[:, None] - uv[None], axis=2)
    return np.argmin(d, axis=1), np.min(d, axis=1)


def symmetric_candidates(mask):
    """Index grids (rows, cols) of the order-preserving symmetries of a plain grid:
    identity and 180 deg, plus +-90 deg when square (no mirror: handedness is kept)."""
    idx = np.arange(mask.rows * mask.cols).reshape(mask.rows, mask.cols)
    out = [idx, idx[::-1, ::-1]]
    if mask.rows == mask.cols:
        out += [np.rot90(idx, 1), np.rot90(idx, 3)]
    return out


def assert_top_left_rule(det, uv, mask, tol):
    """The documented rule for grids that look the same turned: the order is one of the
    symmetries of the truth order, and it is the one whose point 0 has the smallest u + v."""
    near, dist = nearest_truth(det, uv)
    assert dist.max() < tol, dist.max()
    cands = symmetric_candidates(mask)
    matches = [i for i, c in enumerate(cands) if np.array_equal(near, c.ravel())]
    assert len(matches) == 1, f"order is not a rotation of the truth order: {near}"
    best = min(range(len(cands)), key=lambda i: uv[cands[i][0, 0]].sum())
    assert matches[0] == best


def check_detection(det, mask, uv):
    assert isinstance(det, Detection)
    assert det.image_size == SIZE
    assert det.uv_px.shape == (len(det.ids), 2) and det.p_mask.shape == (len(det.ids), 3)
    assert len(np.unique(det.ids)) == len(det.ids)
    np.testing.assert_array_equal(det.p_mask, mask.points_mask()[det.ids])


# -- every type, several rolls ----------------------------------------------------------------

@pytest.mark.parametrize("pose", POSES, ids=POSE_IDS)
@pytest.mark.parametrize("name", ["chessboard", "acircles", "origin_dot", "charuco"])
def test_unambiguous_types_give_each_physical_point_its_model_point(name, pose):
    mask = MASKS[name]
    image, uv, _ = render(mask, *pose)
    det = detect(image, mask)
    check_detection(det, mask, uv)
    assert len(det.ids) == mask.n_points
    err = np.linalg.norm(det.uv_px - uv[det.ids], axis=1)
    assert err.max() < TOL_PX[name], f"{name}: max error {err.max():.3f} px"
    near, _ = nearest_truth(det, uv)
    np.testing.assert_array_equal(det.ids, near)  # the same physical point has the same id
    if name != "charuco":
        np.testing.assert_array_equal(det.ids, np.arange(mask.n_points))
    else:
        np.testing.assert_array_equal(np.sort(det.ids), np.arange(mask.n_points))


@pytest.mark.parametrize("pose", POSES, ids=POSE_IDS)
def test_symmetric_circles_follow_the_top_left_rule(pose):
    mask = MASKS["circles"]
    image, uv, _ = render(mask, *pose)
    det = detect(image, mask)
    check_detection(det, mask, uv)
    np.testing.assert_array_equal(det.ids, np.arange(mask.n_points))
    assert_top_left_rule(det, uv, mask, TOL_PX["circles"])


def test_symmetric_circles_rule_sees_both_orders():
    """The rolls used above include views where the order is the truth's and views where
    it is turned by 180 deg (so the rule is really exercised)."""
    mask = MASKS["circles"]
    seen = set()
    for pose in POSES:
        image, uv, _ = render(mask, *pose)
        near, _ = nearest_truth(detect(image, mask), uv)
        seen.add("same" if near[0] == 0 else "turned" if near[0] == mask.n_points - 1 else "other")
    assert seen == {"same", "turned"}


@pytest.mark.parametrize("rows, cols", [(5, 7), (6, 6), (4, 4)],
                         ids=["chessboard5x7", "chessboard6x6", "chessboard4x4"])
@pytest.mark.parametrize("roll", [0, 100, 190, 280])
def test_even_chessboard_follows_the_top_left_rule(rows, cols, roll):
    mask = Mask("chessboard", rows=rows, cols=cols, spacing_mm=30.0)
    image, uv, _ = render(mask, 800, 25, roll, 20)
    det = detect(image, mask)
    check_detection(det, mask, uv)
    assert len(det.ids) == mask.n_points
    assert_top_left_rule(det, uv, mask, TOL_PX["chessboard"])


@pytest.mark.parametrize("roll", [0, 100, 190, 280])
def test_square_circles_follow_the_top_left_rule(roll):
    mask = Mask("circles", rows=4, cols=4, spacing_mm=25.0)
    image, uv, _ = render(mask, 800, 25, roll, 20)
    assert_top_left_rule(detect(image, mask), uv, mask, TOL_PX["circles"])


@pytest.mark.parametrize("roll", [0, 100, 190, 280])
def test_non_square_origin_dot_grid_is_unambiguous(roll):
    mask = Mask("circles", rows=5, cols=7, spacing_mm=20.0, origin_dot=True)
    image, uv, _ = render(mask, 800, 30, roll, 60)
    det = detect(image, mask)
    err = np.linalg.norm(det.uv_px - uv[det.ids], axis=1)
    assert len(det.ids) == mask.n_points and err.max() < TOL_PX["origin_dot"]


@pytest.mark.parametrize("name", ["circles", "acircles", "origin_dot"])
@pytest.mark.parametrize("roll", [30, 210])
def test_light_on_dark_circles_are_found(name, roll):
    mask = MASKS[name]
    image, uv, _ = render(mask, 800, 25, roll, 10, light_on_dark=True)
    assert image[int(uv[0, 1]), int(uv[0, 0])] > 200  # a light dot indeed
    det = detect(image, mask)
    check_detection(det, mask, uv)
    assert len(det.ids) == mask.n_points
    near, dist = nearest_truth(det, uv)
    assert dist.max() < TOL_PX[name]
    if name == "circles":
        assert_top_left_rule(det, uv, mask, TOL_PX[name])
    else:
        np.testing.assert_array_equal(near, det.ids)


# -- charuco partial board -----------------------------------------------------------------

@pytest.mark.parametrize("roll", [0, 100, 190, 280])
def test_partial_charuco_gives_the_corners_seen(roll):
    mask = MASKS["charuco"]
    image, uv, _ = render(mask, 750, 20, roll)
    # black out (to the background) the third of the board with the smallest u
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    cut = int(lo[0] + (hi[0] - lo[0]) / 3) + 1
    image[:, :cut] = 128
    det = detect(image, mask)
    check_detection(det, mask, uv)
    visible = np.flatnonzero(uv[:, 0] > cut + 3)
    assert 6 <= len(det.ids) < mask.n_points
    assert set(det.ids) <= set(visible.tolist())
    err = np.linalg.norm(det.uv_px - uv[det.ids], axis=1)
    assert err.max() < TOL_PX["charuco"]


def test_charuco_with_too_few_corners_is_not_found():
    mask = MASKS["charuco"]
    image, uv, _ = render(mask, 750, 20, 0)
    keep = uv[:, 0].max() - 0.1 * (uv[:, 0].max() - uv[:, 0].min())
    image[:, : int(keep)] = 128
    with pytest.raises(MaskNotFoundError, match=r"no charuco 5x7 .*ChArUco corners; at least 6 corners are needed"):
        detect(image, mask)


# -- poses from detections: handedness --------------------------------------------------------

def solve(mask, det):
    return solve_extrinsics(mask.world_points(det.p_mask), det.uv_px, CAMERA, method="linear", fix_focal=True)


#: Pose tolerance (deg, fraction of distance). ChArUco gives only 24 corners at 0.15-0.2 px;
#: paper 2's linear (algebraic) solve then misses by up to 0.73 deg / 1.3 % at these poses
#: (measured; cv2.solvePnP on the same detections: 0.27 deg / 0.47 %, asserted below), so
#: charuco gets twice the others' 0.5 deg / 1 %. A mirrored order is off by tens of degrees.
POSE_TOL = {"chessboard": (0.5, 0.01), "acircles": (0.5, 0.01), "origin_dot": (0.5, 0.01), "charuco": (1.0, 0.02)}


@pytest.mark.parametrize("pose", POSES, ids=POSE_IDS)
@pytest.mark.parametrize("name", ["chessboard", "acircles", "origin_dot", "charuco"])
def test_pose_from_detection_matches_render(name, pose):
    mask = MASKS[name]
    image, uv, camera_from_mask = render(mask, *pose)
    det = detect(image, mask)
    result = solve(mask, det)
    R = result.world_from_camera[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)  # right-handed
    truth = invert_transform(camera_from_mask)
    distance = np.linalg.norm(truth[:3, 3] - mask.points_mask().mean(axis=0))

    def errors(world_from_camera):
        return (rotation_angle_deg(world_from_camera[:3, :3], truth[:3, :3]),
                np.linalg.norm(world_from_camera[:3, 3] - truth[:3, 3]) / distance)

    rot, pos = errors(result.world_from_camera)
    max_rot, max_pos = POSE_TOL[name]
    assert rot < max_rot and pos < max_pos, f"{name}: {rot:.3f} deg, {pos:.2%} of distance"
    # the camera is on the side of the printed face: z < 0 in OpenCV's frame, z > 0 for origin_dot
    assert np.sign(result.world_from_camera[2, 3]) == (1 if mask.origin_dot else -1)
    # the same detections give solvePnP the pose within 0.5 deg / 1 %
    ok, rvec, tvec = cv2.solvePnP(mask.world_points(det.p_mask), det.uv_px, CAMERA.camera_matrix(), None)
    assert ok
    rot, pos = errors(invert_transform(make_transform(matrix_from_rvec(rvec), tvec)))
    assert rot < 0.5 and pos < 0.01, f"{name} solvePnP: {rot:.3f} deg, {pos:.2%} of distance"


@pytest.mark.parametrize("pose", POSES, ids=POSE_IDS)
def test_symmetric_circles_pose_is_the_truth_or_its_180_degree_twin(pose):
    mask = MASKS["circles"]
    image, uv, camera_from_mask = render(mask, *pose)
    result = solve(mask, detect(image, mask))
    X, Y = (mask.cols - 1) * mask.spacing_mm, (mask.rows - 1) * mask.spacing_mm
    turn = make_transform(np.diag([-1.0, -1.0, 1.0]), [X, Y, 0])  # the grid's 180 deg symmetry
    truths = [invert_transform(camera_from_mask), invert_transform(camera_from_mask @ turn)]
    distance = np.linalg.norm(truths[0][:3, 3] - mask.points_mask().mean(axis=0))
    errs = [(rotation_angle_deg(result.world_from_camera[:3, :3], t[:3, :3]),
             np.linalg.norm(result.world_from_camera[:3, 3] - t[:3, 3]) / distance) for t in truths]
    assert min(e[0] for e in errs) < 0.5 and min(e[1] for e in errs) < 0.01


def test_a_mirrored_order_gives_a_wrong_pose():
    """Sanity of the handedness checks above: the same pixels with the rows numbered the
    other way (a mirror image of the order) fit as well (a planar target seen from behind)
    but give a pose turned by about 180 deg, so only the right handedness passes."""
    mask = MASKS["chessboard"]
    image, uv, camera_from_mask = render(mask, *POSES[1])
    det = detect(image, mask)
    mirrored = np.arange(mask.n_points).reshape(mask.rows, mask.cols)[::-1].ravel()
    result = solve_extrinsics(mask.world_points(mask.points_mask()[mirrored]), det.uv_px, CAMERA, method="linear",
                              fix_focal=True)
    truth = invert_transform(camera_from_mask)
    assert rotation_angle_deg(result.world_from_camera[:3, :3], truth[:3, :3]) > 90
    assert result.rms_px < 0.5  # the fit alone would not tell


# -- mask not found -----------------------------------------------------------------------------

def smooth_noise(seed):
    rng = np.random.default_rng(seed)
    field = cv2.GaussianBlur(rng.uniform(0, 255, SIZE[::-1]).astype(np.float32), (0, 0), 3)
    return cv2.normalize(field, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


@pytest.mark.parametrize("name", list(MASKS))
def test_no_mask_in_noise_or_flat_image(name):
    mask = MASKS[name]
    for image in (smooth_noise(7), np.full(SIZE[::-1], 200, np.uint8)):
        with pytest.raises(MaskNotFoundError) as info:
            detect(image, mask)
        assert f"no {mask.describe()} found" in str(info.value)


@pytest.mark.parametrize("name", ["chessboard", "charuco"])
def test_no_mask_in_uniform_noise(name):
    mask = MASKS[name]
    image = np.random.default_rng(3).integers(0, 256, SIZE[::-1], dtype=np.uint8)
    with pytest.raises(MaskNotFoundError, match=f"no {mask.type} "):
        detect(image, mask)


@pytest.mark.parametrize("rows, cols", [(6, 10), (7, 9), (5, 9), (6, 8)])
def test_chessboard_with_wrong_rows_or_cols_is_not_found(rows, cols):
    image, _, _ = render(MASKS["chessboard"], 800, 20, 30, 10)
    wrong = Mask("chessboard", rows=rows, cols=cols, spacing_mm=25.0)
    with pytest.raises(MaskNotFoundError, match=rf"no chessboard {cols}x{rows} \(points: cols x rows\) found"):
        detect(image, wrong)


@pytest.mark.parametrize("rows, cols", [(7, 5), (6, 6), (6, 4)])
def test_circles_with_wrong_rows_or_cols_are_not_found(rows, cols):
    image, _, _ = render(MASKS["circles"], 800, 20, 30, 10)
    with pytest.raises(MaskNotFoundError, match=rf"no circles {cols}x{rows} "):
        detect(image, Mask("circles", rows=rows, cols=cols, spacing_mm=30.0))


def test_detect_file_names_the_image(tmp_path):
    path = tmp_path / "no board.png"
    cv2.imwrite(str(path), smooth_noise(11))
    with pytest.raises(MaskNotFoundError) as info:
        detect_file(str(path), MASKS["chessboard"])
    assert str(info.value) == f"image {path}: no chessboard 9x6 (points: cols x rows) found"


def test_detect_file_reads_and_detects(tmp_path):
    mask = MASKS["origin_dot"]
    image, uv, _ = render(mask, 800, 20, 45)
    path = tmp_path / "view.png"
    cv2.imwrite(str(path), image)
    det = detect_file(str(path), mask)
    assert np.linalg.norm(det.uv_px - uv[det.ids], axis=1).max() < TOL_PX["origin_dot"]


# -- read_image ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def picture():
    image, _, _ = render(MASKS["chessboard"], 800, 20, 30, 10)
    return image


def _encoded(image, ext):
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("case, message", [
    ("empty.png", "the file is empty (0 bytes)"),
    ("cut.jpg", "truncated JPEG"),
    ("cut.png", "truncated PNG (no IEND chunk)"),
    ("notes.png", "not an image OpenCV can decode"),
    ("missing.png", "cannot read: No such file or directory"),
])
def test_read_image_errors_name_the_file(tmp_path, picture, case, message):
    path = tmp_path / case
    if case == "empty.png":
        path.write_bytes(b"")
    elif case == "cut.jpg":
        data = _encoded(picture, ".jpg")
        path.write_bytes(data[: len(data) // 2])
    elif case == "cut.png":
        data = _encoded(picture, ".png")
        path.write_bytes(data[: len(data) // 2])
    elif case == "notes.png":
        path.write_text("type: circles\nthis is not a picture\n")
    with pytest.raises(ImageError) as info:
        read_image(str(path))
    assert str(info.value).startswith(f"image {path}: ")
    assert message in str(info.value)


def test_read_image_on_a_folder_is_an_image_error(tmp_path):
    with pytest.raises(ImageError, match="cannot read"):
        read_image(str(tmp_path))


def test_read_image_keeps_8_bit_grey(tmp_path, picture):
    for ext in (".png", ".bmp"):
        path = tmp_path / f"grey{ext}"
        cv2.imwrite(str(path), picture)
        out = read_image(str(path))
        assert out.dtype == np.uint8 and out.shape == picture.shape
        np.testing.assert_array_equal(out, picture)
    path = tmp_path / "grey.jpg"
    cv2.imwrite(str(path), picture)
    out = read_image(str(path))
    assert out.dtype == np.uint8 and out.shape == picture.shape
    assert np.abs(out.astype(int) - picture).mean() < 2


def test_read_16_bit_png_as_8_bit_grey(tmp_path, picture):
    assert picture.min() == 0 and picture.max() == 255
    path = tmp_path / "deep.png"
    cv2.imwrite(str(path), picture.astype(np.uint16) * 257)
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    out = read_image(str(path))
    assert out.dtype == np.uint8 and out.shape == picture.shape
    assert np.abs(out.astype(int) - picture).max() <= 1


def test_read_colour_png_as_grey(tmp_path, picture):
    rng = np.random.default_rng(5)
    colour = np.dstack([picture, 255 - picture, rng.integers(0, 256, picture.shape, dtype=np.uint8)])
    path = tmp_path / "colour.png"
    cv2.imwrite(str(path), colour)
    out = read_image(str(path))
    assert out.dtype == np.uint8 and out.shape == picture.shape
    np.testing.assert_array_equal(out, cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY))
    rgba = np.dstack([colour, np.full(picture.shape, 255, np.uint8)])
    cv2.imwrite(str(path), rgba)
    np.testing.assert_array_equal(read_image(str(path)), cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY))


def test_read_image_allows_bytes_after_the_end(tmp_path, picture):
    for ext in (".jpg", ".png"):
        path = tmp_path / f"trailer{ext}"
        path.write_bytes(_encoded(picture, ext) + b"\0" * 200)
        out = read_image(str(path))
        assert out.shape == picture.shape


def test_detection_on_a_colour_file_read_back(tmp_path):
    mask = MASKS["charuco"]
    image, uv, _ = render(mask, 800, 25, 100, 30)
    path = tmp_path / "charuco.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    det = detect_file(str(path), mask)
    assert len(det.ids) == mask.n_points
    assert np.linalg.norm(det.uv_px - uv[det.ids], axis=1).max() < TOL_PX["charuco"]


# -- z-stage shots: one non-coplanar view ----------------------------------------------------

ZSTAGE = (800, 30, 20, 30)  # distance, tilt, roll, azimuth


@pytest.fixture(scope="module")
def zstage(tmp_path_factory):
    """Three PNGs of a planar 8x7 circle grid moved 0, 20, 40 mm along its normal (away from
    the camera), with a Tsai camera (f = 8 mm, pitch 0.01 mm)."""
    folder = tmp_path_factory.mktemp("zstage")
    camera = Camera.from_camera_matrix(K, pixel_size_mm=0.01)
    plain = Mask("circles", rows=7, cols=8, spacing_mm=20.0)
    camera_from_world = camera_from_mask_looking_at(plain, *ZSTAGE)  # world = the mask frame of shot 0
    paths, shots, truths = [], {}, []
    for z in (0.0, 20.0, 40.0):
        t = np.array([0.0, 0.0, z])
        camera_from_mask = camera_from_world @ make_transform(np.eye(3), t)
        image, uv = render_view(plain, camera, camera_from_mask, SIZE)
        path = str(folder / f"z{int(z):02d}.png")
        assert cv2.imwrite(path, image)
        paths.append(path)
        shots[os.path.basename(path)] = t
        truths.append((camera_from_mask, uv))
    shot_mask = Mask("circles", rows=7, cols=8, spacing_mm=20.0, shots=shots)
    return dict(camera=camera, plain=plain, shot_mask=shot_mask, paths=paths, truths=truths,
                camera_from_world=camera_from_world)


def test_zstage_depths_differ(zstage):
    depths = [np.mean((T[:3, :3] @ zstage["plain"].points_mask().T + T[:3, 3:])[2]) for T, _ in zstage["truths"]]
    assert depths[0] < depths[1] < depths[2]
    assert np.diff(depths) == pytest.approx([20 * np.cos(np.radians(ZSTAGE[1]))] * 2, rel=1e-6)


def test_zstage_shots_make_one_general_view(zstage):
    camera, mask = zstage["camera"], zstage["shot_mask"]
    assert camera.focal_mm == pytest.approx(8.0) and camera.sx == pytest.approx(1.0)
    detected = detect_all(zstage["paths"], mask)
    assert all(err is None for _, _, err in detected)
    for (_path, det, _), (_, uv) in zip(detected, zstage["truths"]):  # at this roll: the truth order
        assert len(det.ids) == 56
        assert np.linalg.norm(det.uv_px - uv[det.ids], axis=1).max() < TOL_PX["circles"]
    # an opencv camera: f is kept unless asked
    batch = solve_views(detected, mask, camera, method="linear", estimate=("f",))
    assert batch.errors == []
    assert len(batch.views) == 1
    view = batch.views[0]
    assert view.images == zstage["paths"]
    assert [list(t) for t in view.offsets_mm] == [[0, 0, 0], [0, 0, 20], [0, 0, 40]]
    result = view.result
    assert result.system == "general"
    assert result.n_points == 3 * 56
    assert "focal" not in result.fixed and "sx" not in result.fixed
    assert result.focal_length_mm == pytest.approx(8.0, rel=0.01)
    assert result.sx == pytest.approx(1.0, rel=0.005)
    truth = invert_transform(zstage["camera_from_world"])
    distance = np.linalg.norm(truth[:3, 3] - zstage["plain"].points_mask().mean(axis=0))
    assert rotation_angle_deg(result.world_from_camera[:3, :3], truth[:3, :3]) < 0.5
    assert np.linalg.norm(result.world_from_camera[:3, 3] - truth[:3, 3]) < 0.01 * distance
    assert result.rms_px < 0.1


def test_zstage_images_without_shots_are_three_coplanar_views(zstage):
    camera, plain = zstage["camera"], zstage["plain"]
    batch = solve_views(detect_all(zstage["paths"], plain), plain, camera, method="linear")
    assert batch.errors == []
    assert [v.images for v in batch.views] == [[p] for p in zstage["paths"]]
    for view in batch.views:
        assert view.result.system == "coplanar"
        assert view.result.n_points == 56
        assert view.offsets_mm == [None]


def test_failed_images_are_reported_and_do_not_stop_the_others(zstage, tmp_path):
    camera, mask = zstage["camera"], zstage["shot_mask"]
    missing = str(tmp_path / "gone.png")
    blank = str(tmp_path / "blank.png")
    cv2.imwrite(blank, smooth_noise(2))
    detected = detect_all([zstage["paths"][0], missing, blank, *zstage["paths"][1:]], mask)
    errors = {path: err for path, _, err in detected if err is not None}
    assert isinstance(errors[missing], ImageError)
    assert str(errors[missing]) == f"image {missing}: cannot read: No such file or directory"
    assert isinstance(errors[blank], MaskNotFoundError)
    assert str(errors[blank]) == f"image {blank}: no circles 8x7 (points: cols x rows) found"
    batch = solve_views(detected, mask, camera, method="linear")
    assert len(batch.views) == 1 and batch.views[0].result.n_points == 3 * 56
    assert sorted(f.image for f in batch.errors) == sorted([missing, blank])
    assert batch.to_dict()["errors"][0] == {"image": missing, "error": str(errors[missing])}


# -- cases that once failed -------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["chessboard4x4-in-9x6", "chessboard5x5-in-9x6", "circles4x4-in-5x6",
                                  "circles5x5-in-5x6"])
def test_smaller_mask_than_the_printed_grid_is_not_found(kind):
    n = int(kind.split("x")[0][-1])  # the wrong mask is n x n
    if kind.startswith("chessboard"):
        image, _, _ = render(MASKS["chessboard"], 800, 20, 30, 10)
        wrong = Mask("chessboard", rows=n, cols=n, spacing_mm=25.0)
    else:
        image, _, _ = render(MASKS["circles"], 800, 20, 30, 10)
        wrong = Mask("circles", rows=n, cols=n, spacing_mm=30.0)
    with pytest.raises(MaskNotFoundError):
        detect(image, wrong)
