"""The chessboard detectors' chain (calib.targets.detection.chessboard_corners): the fast
classic path gives the corners of the accurate path, a board beside another is found, and on
the bundled photos calib finds every board OpenCV's default findChessboardCornersSB finds."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from calib.camera import Camera
from calib.targets.detection import CHESSBOARD_DETECTORS, chessboard_corners, detect, read_image
from calib.targets.masks import Mask
from calib_synth.render import camera_from_mask_looking_at, render_view

K = [[800.0, 0.0, 400.0], [0.0, 800.0, 300.0], [0.0, 0.0, 1.0]]
CAMERA = Camera.from_camera_matrix(K)
SIZE = (800, 600)
MASK = Mask("chessboard", rows=6, cols=9, spacing_mm=25.0)
#: (distance mm, tilt deg, roll deg, azimuth deg, blur px, noise grey levels)
VIEWS = [(700, 20, 0, 0, 0.0, 0.0), (850, 25, 100, 30, 0.8, 2.0), (900, 40, 190, 75, 0.0, 0.0),
         (1000, 10, 280, 140, 1.2, 3.0)]
PHOTOS = Path(__file__).resolve().parents[1] / "data" / "images" / "opencv_chessboard_9x6"


def as_set(corners):
    """Corners as a set-like array sorted by (v, u) rounded, so that two orders compare."""
    return corners[np.lexsort((corners[:, 0], np.round(corners[:, 1] / 4)))]


def matched(a, b):
    """Largest distance from each corner of a to the nearest corner of b, px."""
    return np.min(np.linalg.norm(a[:, None] - b[None], axis=2), axis=1).max()


@pytest.mark.parametrize("view", VIEWS, ids=[f"roll{v[2]}" for v in VIEWS])
def test_fast_path_gives_the_accurate_paths_corners(view):
    distance, tilt, roll, azimuth, blur, noise = view
    image, uv = render_view(MASK, CAMERA, camera_from_mask_looking_at(MASK, distance, tilt, roll, azimuth), SIZE,
                            blur_px=blur, noise=noise)
    fast = chessboard_corners(image, MASK, ("classic",))
    default = chessboard_corners(image, MASK, ("sb",))
    accurate = chessboard_corners(image, MASK, ("sb_accurate",))
    assert fast is not None and default is not None and accurate is not None
    assert matched(fast, accurate) < 0.05 and matched(accurate, fast) < 0.05
    assert matched(default, accurate) < 0.05
    assert matched(fast, uv) < 0.35  # against the exact truth, as in test_detection
    # the chain (what detect uses) returns the fast path's corners
    np.testing.assert_array_equal(chessboard_corners(image, MASK), fast)


def test_unknown_detector_name_is_a_value_error():
    with pytest.raises(ValueError, match="unknown chessboard detector 'fast'"):
        chessboard_corners(np.zeros((100, 100), np.uint8), MASK, ("fast",))
    assert CHESSBOARD_DETECTORS == ("classic", "sb", "sb_accurate")


def two_walls(second: Mask, gap_squares: float, yaw_deg: float = 35.0):
    """MASK on a wall seen nearly frontally and ``second`` on a second wall hinged
    ``gap_squares`` squares beyond MASK's outer squares, turned by ``yaw_deg``, rows aligned:
    (image, exact uv of MASK's corners)."""
    s = MASK.spacing_mm
    t = np.radians(10.0)
    R = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    camera_from_a = np.eye(4)
    camera_from_a[:3, :3] = R
    camera_from_a[:3, 3] = R @ -np.array([10 * s, 2.5 * s, 0]) + [0, 0, 1000]
    a, uv = render_view(MASK, CAMERA, camera_from_a, SIZE, background=255)
    th = np.radians(yaw_deg)
    a_from_b = np.eye(4)
    a_from_b[:3, :3] = [[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]]
    a_from_b[:3, 3] = [(MASK.cols + gap_squares) * s, 0, 0]
    shift = np.eye(4)
    shift[0, 3] = s  # the second board's outer squares start at its x = -s
    b, _ = render_view(second, CAMERA, camera_from_a @ a_from_b @ shift, SIZE, background=255)
    return np.minimum(a, b), uv


@pytest.mark.parametrize("cols, gap", [(9, 0.45), (7, 0.6), (7, 1.5)])
def test_board_beside_another_board_is_found(cols, gap):
    """A second board on a second wall, its squares continuing the first's alternation across
    a narrow gap (cols 9, gap 0.45 square: once refused as "part of a larger chessboard"; cols
    7: once refused as not a plane grid, the SB detector's grid spanning both boards)."""
    image, uv = two_walls(Mask("chessboard", rows=6, cols=cols, spacing_mm=25.0), gap)
    det = detect(image, MASK)
    assert matched(det.uv_px, uv) < 0.35


#: The bundled left photos OpenCV's default findChessboardCornersSB does not find (OpenCV 4.x/5.x).
SB_DEFAULT_MISSES = ["left04.jpg", "left05.jpg"]


def test_photo_rate_is_at_least_opencv_default_sb():
    names = sorted(p.name for p in PHOTOS.glob("left*.jpg"))
    assert len(names) == 13
    sb_found, calib_found = [], []
    for name in names:
        gray = read_image(str(PHOTOS / name))
        if cv2.findChessboardCornersSB(gray, MASK.pattern_size)[0]:
            sb_found.append(name)
        detect(gray, MASK)  # raises if not found
        calib_found.append(name)
    assert sorted(set(names) - set(sb_found)) == SB_DEFAULT_MISSES
    assert calib_found == names  # 13 of 13 against SB default's 11


@pytest.mark.parametrize("folder", ["circles_symmetric_5x6", "circles_asymmetric_4x11", "rosi_10x10"])
def test_circle_photos_found_where_opencv_finds_them(folder):
    """Every bundled circle-grid photo that cv2.findCirclesGrid (default blob detector) finds,
    calib finds, with centres within 3 px of OpenCV's (the same dots)."""
    from calib.targets import load_mask

    root = PHOTOS.parent / folder
    mask = load_mask(root / "mask.yaml")
    flag = cv2.CALIB_CB_ASYMMETRIC_GRID if mask.type == "acircles" else cv2.CALIB_CB_SYMMETRIC_GRID
    names = sorted(p.name for p in root.glob("*.png"))
    assert names
    for name in names:
        gray = read_image(str(root / name))
        found, centres = cv2.findCirclesGrid(gray, mask.pattern_size, flags=flag)
        assert found, name  # all of them, in OpenCV 4.x/5.x
        det = detect(gray, mask)
        assert matched(centres.reshape(-1, 2).astype(float), det.uv_px) < 3.0, name
