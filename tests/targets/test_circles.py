"""Circle-grid centres against OpenCV's findCirclesGrid on the same photos (tests/data/images).

calib's blob detector has OpenCV's default shape filters and a wider range of thresholds
(calib.targets.circles); the grid search runs on the centres themselves (findCirclesGrid with no
detector), and light dots are dark dots of the inverted image.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from calib.targets.circles import MAX_BLOBS, find_circles, grid_of_points
from calib.targets.detection import detect, read_image
from calib.targets.masks import load_mask

IMAGES = Path(__file__).parents[1] / "data" / "images"
SETS = ["circles_symmetric_5x6", "circles_asymmetric_4x11", "rosi_10x10"]


def photos(folder: str):
    return sorted((IMAGES / folder).glob("*.png"))


def opencv_grid(gray, mask):
    """findCirclesGrid with its default blob detector, on the photo or, failing that, its inverse."""
    flag = cv2.CALIB_CB_ASYMMETRIC_GRID if mask.type == "acircles" else cv2.CALIB_CB_SYMMETRIC_GRID
    for image in (gray, 255 - gray):
        found, centres = cv2.findCirclesGrid(image, mask.pattern_size, flags=flag)
        if found:
            return centres.reshape(-1, 2).astype(float)
    return None


def homography_rms(mask, uv):
    """RMS distance, px, of the centres uv (N, 2) from the best homography image of the mask's points."""
    p = mask.points_mask()[:, :2]
    H, _ = cv2.findHomography(p, uv, 0)
    return float(np.sqrt(np.mean(np.sum((cv2.perspectiveTransform(p[None], H)[0] - uv) ** 2, axis=1))))


@pytest.mark.parametrize("folder", SETS)
def test_centres_fit_a_plane_at_least_as_well_as_opencvs(folder):
    """The same dots as findCirclesGrid's, and a per-view homography RMS no larger over the set (the
    RMS of the views' RMS; on the symmetric photos the centres are OpenCV's, so the two are equal)."""
    mask = load_mask(IMAGES / folder / "mask.yaml")
    ours_rms, theirs_rms = [], []
    for path in photos(folder):
        gray = read_image(str(path))
        ours, _ = find_circles(gray, mask)
        theirs = opencv_grid(gray, mask)
        assert ours is not None and theirs is not None, path.name
        # the same dots (the two orders may differ by a symmetry of the grid), to a fraction of a pixel
        d = np.linalg.norm(ours[:, None] - theirs[None], axis=2)
        assert len(set(np.argmin(d, axis=1).tolist())) == mask.n_points
        assert d.min(axis=1).max() < 0.5, (path.name, d.min(axis=1).max())
        ours_rms.append(homography_rms(mask, ours))
        theirs_rms.append(homography_rms(mask, theirs))
    pooled = [float(np.sqrt(np.mean(np.square(r)))) for r in (ours_rms, theirs_rms)]
    assert pooled[0] <= pooled[1], pooled


@pytest.mark.parametrize("folder", SETS)
def test_light_dots_are_the_dark_dots_of_the_inverted_photo(folder):
    """Inverting a photo gives the same centres, to rounding: light and dark dots see one detector."""
    mask = load_mask(IMAGES / folder / "mask.yaml")
    path = photos(folder)[0]
    gray = read_image(str(path))
    dark, dark_origin = find_circles(gray, mask)
    light, light_origin = find_circles(255 - gray, mask)
    np.testing.assert_allclose(light, dark, rtol=0, atol=1e-4)
    assert (dark_origin is None) == (light_origin is None) == (not mask.origin_dot)


def test_grid_search_on_points_is_findcirclesgrid_on_the_image():
    """grid_of_points on the centres of OpenCV's default blob detector gives findCirclesGrid's grid."""
    mask = load_mask(IMAGES / "rosi_10x10" / "mask.yaml")
    for path in photos("rosi_10x10")[:3]:
        gray = read_image(str(path))
        pts = np.array([k.pt for k in cv2.SimpleBlobDetector_create().detect(gray)])
        found, grid = grid_of_points(pts, gray.shape, mask.pattern_size, cv2.CALIB_CB_SYMMETRIC_GRID)
        ok, centres = cv2.findCirclesGrid(gray, mask.pattern_size, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        assert found and ok
        np.testing.assert_allclose(grid.reshape(-1, 2), centres.reshape(-1, 2), rtol=0, atol=1e-4)
    assert grid_of_points(pts[:50], gray.shape, mask.pattern_size, cv2.CALIB_CB_SYMMETRIC_GRID) == (False, None)


def _jittered_dots(image, x_range, n_side, radius, value, rng):
    """Draw n_side² dots of ``radius`` px and grey ``value`` on a jittered lattice over columns x_range."""
    (x0, x1), (h, _) = x_range, image.shape
    for x in np.linspace(x0 + 10, x1 - 10, n_side):
        for y in np.linspace(10, h - 10, n_side):
            cx, cy = np.array([x, y]) + rng.uniform(-3, 3, 2)
            cv2.circle(image, (int(16 * cx), int(16 * cy)), 16 * radius, value, -1, cv2.LINE_AA, 4)


def test_grid_search_starts_only_within_the_blob_bound(monkeypatch):
    """The grid search (which once ran for minutes on noise) is started only for a polarity whose
    blob count is within the bound, and at most twice there (all the blobs, then those of about
    the dots' size); the polarity with more blobs than the bound is refused before it."""
    import calib.targets.detection as detection
    from calib.errors import MaskNotFoundError
    from calib.targets.masks import Mask

    calls = []
    monkeypatch.setattr(detection.cv2, "findCirclesGrid", lambda *a, **k: calls.append(1) or (False, None))
    rng = np.random.default_rng(3)
    image = np.full((480, 640), 255, np.uint8)
    _jittered_dots(image, (0, 440), 25, 4, 0, rng)  # 625 dark dots
    image[:, 440:] = 0
    _jittered_dots(image, (440, 640), 10, 4, 255, rng)  # 100 light dots
    mask = Mask("acircles", rows=11, cols=4, spacing_mm=10.0)
    bound = max(detection.MAX_BLOBS, 8 * mask.n_points)
    counts = [len(detection.blob_detector(True, image.size).detect(im)) for im in (image, 255 - image)]
    assert counts[0] > bound >= counts[1] >= mask.n_points, counts
    with pytest.raises(MaskNotFoundError):
        detect(image, mask)
    assert len(calls) == 2


def test_a_dot_is_centred_from_the_thresholds_at_which_it_is_whole():
    """Dots (radius 12 px, anti-aliased, at known sub-pixel centres) whose left half is grey 45 up
    to the edge: at the dark thresholds 10-40 each is a half disc, centred 4r/(3 pi) = 5.1 px off;
    from 50 it is whole. detect_blobs leaves the dark thresholds out for such a dot, as it keeps
    them for plain dots, and finds the drawn centres: measured within 0.041 px (plain) and 0.058 px
    (half grey; all thresholds 10-220 in one run: 0.077-0.129 px)."""
    from calib.targets.circles import DARK_THRESHOLDS, blob_detector, detect_blobs

    rng = np.random.default_rng(7)
    centres = np.array([[x, y] for x in (40.0, 100.0, 160.0) for y in (40.0, 100.0)]) + rng.uniform(-0.5, 0.5, (6, 2))
    plain = np.full((140, 200), 255, np.uint8)
    for cx, cy in centres:
        cv2.circle(plain, (int(round(16 * cx)), int(round(16 * cy))), 16 * 12, 0, -1, cv2.LINE_AA, 4)
    half = plain.copy()
    left = np.zeros(plain.shape, bool)
    for cx, cy in centres:
        yy, xx = np.ogrid[:140, :200]
        left |= (xx < cx) & ((xx - cx) ** 2 + (yy - cy) ** 2 < 14 ** 2)
    half[left] = np.maximum(half[left], 45)
    for image in (plain, half):
        pts, sizes = detect_blobs(image, MAX_BLOBS)
        d = np.linalg.norm(pts[:, None] - centres[None], axis=2)
        assert len(pts) == len(centres) and d.min(axis=0).max() < 0.07, d.min(axis=0)
    dark = np.array([k.pt for k in blob_detector(True, half.size, DARK_THRESHOLDS).detect(half)])
    assert len(dark) == len(centres)
    offset = np.linalg.norm(dark[:, None] - centres[None], axis=2).min(axis=1)
    assert np.all(np.abs(offset - 4 * 12 / (3 * np.pi)) < 0.5), offset
