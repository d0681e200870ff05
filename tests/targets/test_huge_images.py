"""Images above calib.targets.detection.DETECT_MAX_PIXELS: searched on a reduced copy, refined
on the full image, against the exact truth of large renders (calib_synth.studies.huge.render_large).

Truth: the corners' projections; for dots, the centres of their images (the ellipse of each
circle, calib_synth.studies.huge.dot_centres), which differ from the projected dot centres by up to
0.6 px in these views. The tolerances are those of the small renders in test_detection.py
(0.35 px for corners, 0.1 px for dots); measured: chessboard corners 0.12 px RMS, dot
centres 0.01 px.
"""

import cv2
import numpy as np
import pytest

from calib.targets import detection
from calib.targets.charuco import refine_charuco_corners
from calib.targets.circles import refine_centres
from calib.targets.detection import DETECT_MAX_PIXELS, MaskNotFoundError, detect, detect_reduced
from calib.targets.masks import Mask
from calib_synth.render import camera_from_mask_looking_at
from calib_synth.studies.huge import MASKS, POSE, dot_centres, large_camera, render_large

TOL_PX = {"chessboard": 0.35, "circles": 0.1, "charuco": 0.35, "apriltag": 0.1}
CHARUCO = Mask("charuco", rows=7, cols=5, spacing_mm=30.0, square_mm=30.0, marker_mm=22.0, dictionary="DICT_6X6_250")
APRILTAG = Mask("apriltag", rows=3, cols=4, spacing_mm=40.0, marker_mm=30.0, dictionary="36h11")


def scene(kind: str, size: tuple, blur_px: float = 1.5):
    """(image, truth uv (N, 2), mask) of the study's view of ``kind`` at ``size``."""
    mask = {"charuco": CHARUCO, "apriltag": APRILTAG}.get(kind) or MASKS[kind]
    camera = large_camera(size)
    camera_from_mask = camera_from_mask_looking_at(mask, *POSE)
    image, uv = render_large(mask, camera, camera_from_mask, size, blur_px=blur_px * size[0] / 5472)
    if kind in ("circles", "acircles"):
        uv = dot_centres(mask, camera, camera_from_mask)
    return image, uv, mask


@pytest.fixture(scope="module")
def chessboard_20mp():
    return scene("chessboard", (5472, 3648))


@pytest.mark.parametrize("kind, size", [("chessboard", (5000, 4000)), ("chessboard", (8000, 8000)),
                                        ("circles", (5000, 4000)), ("circles", (8000, 8000)),
                                        ("charuco", (5472, 3648)), ("apriltag", (5472, 3648))])
def test_large_render_points_match_the_truth(kind, size):
    image, uv, mask = scene(kind, size)
    assert image.size > DETECT_MAX_PIXELS
    found = detect(image, mask)
    assert found.image_size == size
    n = mask.n_points if kind != "charuco" else (mask.rows - 1) * (mask.cols - 1)  # every marker's 4 corners
    assert len(found.ids) == n
    err = np.linalg.norm(found.uv_px - uv[found.ids], axis=1)
    assert np.sqrt(np.mean(err ** 2)) < TOL_PX[kind]
    assert err.max() < 2 * TOL_PX[kind]


def test_reduced_path_agrees_with_the_full_resolution_detection(chessboard_20mp, monkeypatch):
    image, uv, mask = chessboard_20mp
    reduced = detect(image, mask)
    monkeypatch.setattr(detection, "DETECT_MAX_PIXELS", image.size)  # the detectors on the full image
    direct = detect(image, mask)
    np.testing.assert_array_equal(reduced.ids, direct.ids)
    # the same cornerSubPix window on the same image from starts a pixel apart: the same corners
    assert np.max(np.linalg.norm(reduced.uv_px - direct.uv_px, axis=1)) < 0.02


def test_images_up_to_the_limit_are_detected_as_before(monkeypatch):
    image, uv, mask = scene("chessboard", (2000, 2000))
    assert image.size == DETECT_MAX_PIXELS
    before = detect(image, mask)

    def fail(*args, **kwargs):
        raise AssertionError("the reduced path ran on an image within the limit")

    monkeypatch.setattr(detection, "detect_reduced", fail)
    again = detect(image, mask)
    np.testing.assert_array_equal(again.uv_px, before.uv_px)
    assert np.sqrt(np.mean(np.sum((again.uv_px - uv) ** 2, axis=1))) < TOL_PX["chessboard"]


def test_reduced_copy_size_follows_max_pixels(chessboard_20mp):
    image, uv, mask = chessboard_20mp
    for max_pixels in (4_000_000, 1_000_000):
        ids, found = detect_reduced(image, mask, max_pixels=max_pixels)
        assert np.sqrt(np.mean(np.sum((found - uv[ids]) ** 2, axis=1))) < TOL_PX["chessboard"]


def test_no_chessboard_in_large_uniform_noise():
    noise = np.random.default_rng(0).integers(0, 256, (6000, 6000), dtype=np.uint8)
    with pytest.raises(MaskNotFoundError, match="no chessboard"):
        detect(noise, MASKS["chessboard"])


@pytest.mark.parametrize("light_on_dark", [False, True])
def test_refine_centres_finds_a_dot_from_a_start_pixels_away(light_on_dark):
    ss, centres = 8, np.array([[60.3, 71.7], [160.9, 70.2], [110.45, 150.05]])
    big = np.full((220 * ss, 220 * ss), 230, np.uint8)
    for (x, y), r in zip(centres, (20.0, 25.0, 30.0)):
        # the supersampled disc's centre at ss (x + 0.5) - 0.5, in 1/16 px
        cv2.circle(big, (int(round((ss * (x + 0.5) - 0.5) * 16)), int(round((ss * (y + 0.5) - 0.5) * 16))),
                   int(round(ss * r * 16)), 30, -1, cv2.LINE_AA, 4)
    image = cv2.resize(big, (220, 220), interpolation=cv2.INTER_AREA)
    image = cv2.GaussianBlur(image, (0, 0), 1.5)
    if light_on_dark:
        image = 255 - image
    start = centres + [[2.5, -1.5], [-3.0, 2.0], [1.0, 3.5]]
    refined = refine_centres(image, start, radius_px=[32, 38, 44])
    np.testing.assert_allclose(refined, centres, atol=0.02)


def test_refine_centres_keeps_a_start_whose_disc_leaves_the_image():
    image = np.full((100, 100), 200, np.uint8)
    cv2.circle(image, (10, 50), 8, 20, -1)
    np.testing.assert_array_equal(refine_centres(image, [[11.0, 50.0]], radius_px=20), [[11.0, 50.0]])


def test_refine_charuco_corners_moves_starts_onto_the_corners():
    image, uv, mask = scene("charuco", (1600, 1200), blur_px=3.0)
    found = detect(image, mask)
    start = found.uv_px + np.random.default_rng(1).uniform(-1.5, 1.5, found.uv_px.shape)
    refined = refine_charuco_corners(image, start)
    assert np.sqrt(np.mean(np.sum((refined - uv[found.ids]) ** 2, axis=1))) < TOL_PX["charuco"]
    assert np.max(np.linalg.norm(refined - found.uv_px, axis=1)) < 0.05


def test_dot_centres_are_the_projections_face_on_and_not_when_tilted():
    mask, size = MASKS["circles"], (5472, 3648)
    camera = large_camera(size)
    from calib.transforms import apply_transform

    for tilt, differ in ((0.0, False), (25.0, True)):
        camera_from_mask = camera_from_mask_looking_at(mask, 450.0, tilt, 10.0, 30.0)
        projected = camera.project(apply_transform(camera_from_mask, mask.points_mask()))
        offset = np.linalg.norm(dot_centres(mask, camera, camera_from_mask) - projected, axis=1)
        assert (offset.max() > 0.1) if differ else (offset.max() < 1e-6)
