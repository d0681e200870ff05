"""The calibration pictures: sizes, the coverage warning, where the maps put their values, the
histogram's fit, and the files written."""

import os

import cv2
import numpy as np
import pytest

from calib.errors import InputError
from calib.intrinsics.pictures import (
    binned_residual_magnitude,
    coverage_picture,
    coverage_warning,
    empty_corners,
    picture_names,
    projection_sigma_picture,
    residual_histogram,
    residual_histogram_picture,
    residual_magnitude_picture,
    residual_vectors_picture,
    write_pictures,
)
from calib.pictures import Reprojection
from calib.pictures.kit import LEGEND_PX, TITLE_PX

SIZE = (1280, 960)
Z = 1000 / 1280  # the image area's scale for SIZE
VIRIDIS = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_VIRIDIS).reshape(256, 3)


def canvas_xy(u, v):
    """Canvas position of image pixel (u, v) for SIZE (the area fills the 1000 px width)."""
    return int(round((u + 0.5) * Z - 0.5)), int(round((v + 0.5) * Z - 0.5 + TITLE_PX))


def reddish(img):
    """Pixels of the red arrows and curves (anti-aliased: not only their exact colour)."""
    b, g, r = (img[:, :, k].astype(int) for k in range(3))
    return (r > 150) & (r - g > 80) & (r - b > 80)


def grid_points(step=40.0, size=SIZE):
    u, v = np.meshgrid(np.arange(5.0, size[0], step), np.arange(5.0, size[1], step))
    return np.column_stack([u.ravel(), v.ravel()])


@pytest.mark.parametrize("size, shape", [((1280, 960), (TITLE_PX + 750 + LEGEND_PX, 1000)),
                                         ((640, 480), (TITLE_PX + 750 + LEGEND_PX, 1000)),
                                         ((480, 640), (TITLE_PX + 1000 + LEGEND_PX, 820)),
                                         ((4000, 1000), (TITLE_PX + 250 + LEGEND_PX, 1000))])
def test_sizes_and_types(size, shape):
    uv = grid_points(size[0] / 12, size)
    r = np.random.default_rng(0).normal(0, 0.3, uv.shape)
    us, vs = np.linspace(0, size[0] - 1, 9), np.linspace(0, size[1] - 1, 7)
    sigma = 0.1 + np.add.outer(vs, us) / 1e4
    pictures = [residual_vectors_picture(size, uv, r), residual_magnitude_picture(size, uv, r),
                coverage_picture(size, uv), projection_sigma_picture(size, us, vs, sigma, distance_mm=800.0)]
    for img in pictures:
        assert img.dtype == np.uint8 and img.shape == shape + (3,)
    img = residual_histogram_picture(r)
    assert img.dtype == np.uint8 and img.shape == (600, 900, 3)


def test_coverage_warning_names_the_empty_corners():
    uv = grid_points()
    w, h = SIZE
    keep = ~(((uv[:, 0] >= 0.8 * w) & (uv[:, 1] < 0.2 * h)) | ((uv[:, 0] < 0.2 * w) & (uv[:, 1] >= 0.8 * h)))
    # points outside the image do not count
    uv_out = np.vstack([uv[keep], [[w + 5.0, -3.0], [-1.0, h + 2.0]]])
    assert empty_corners(SIZE, uv_out) == ["top-right", "bottom-left"]
    msg = coverage_warning(SIZE, uv_out)
    assert msg.startswith("no calibration points in the top-right and bottom-left corners of the image")
    assert "top-left" not in msg and "bottom-right" not in msg
    assert coverage_warning(SIZE, uv) is None
    one = uv[~((uv[:, 0] < 0.2 * w) & (uv[:, 1] < 0.2 * h))]
    assert coverage_warning(SIZE, one).startswith("no calibration points in the top-left corner of")
    assert empty_corners(SIZE, [[640.0, 480.0]]) == ["top-left", "top-right", "bottom-right", "bottom-left"]
    # the picture fills an empty corner in red, outlines a covered one in green
    img = coverage_picture(SIZE, uv_out)
    x, y = canvas_xy(0.9 * w, 0.05 * h)
    assert tuple(img[y, x]) == (190, 190, 255)
    x, y = canvas_xy(0.1 * w, 0.05 * h)
    assert tuple(img[y, x]) == (248, 248, 248)


def test_magnitude_map_puts_the_large_residuals_where_they_are():
    uv = grid_points(20.0)
    r = np.full(uv.shape, 0.1 / np.sqrt(2))
    big = (uv[:, 0] >= 880) & (uv[:, 0] < 1120) & (uv[:, 1] >= 160) & (uv[:, 1] < 320)
    r[big] = 2.0 / np.sqrt(2)  # |r| = 2 there, 0.1 elsewhere
    u_edges, v_edges, rms, counts = binned_residual_magnitude(SIZE, uv, r)
    assert rms.shape == (12, 16) and counts.sum() == len(uv)
    np.testing.assert_allclose(rms[2:4, 11:14], 2.0)  # cells of 80 px: u 880-1120, v 160-320
    rest = np.ones(rms.shape, bool)
    rest[2:4, 11:14] = False
    np.testing.assert_allclose(rms[rest], 0.1)
    img = residual_magnitude_picture(SIZE, uv, r)
    x, y = canvas_xy(885, 165)  # inside a large cell, clear of its number
    assert tuple(img[y, x]) == tuple(VIRIDIS[255])  # the colour bar's top is 2 px
    x, y = canvas_xy(85, 565)
    assert tuple(img[y, x]) == tuple(VIRIDIS[round(0.1 / 2 * 255)])
    # cells without points are grey
    img = residual_magnitude_picture(SIZE, uv[uv[:, 0] > 640], r[uv[:, 0] > 640])
    x, y = canvas_xy(85, 565)
    assert tuple(img[y, x]) == (215, 215, 215)


def test_histogram_fit_is_the_sample_sigma():
    rng = np.random.default_rng(4)
    r = rng.normal(0.02, 0.4, (20000, 2))
    hist = residual_histogram(r)
    c = r.ravel()
    assert hist["sigma"] == pytest.approx(np.std(c, ddof=1), rel=1e-12)
    assert hist["mean"] == pytest.approx(np.mean(c), rel=1e-12)
    assert hist["n"] == 40000 and hist["counts"].sum() + hist["outside"] == 40000
    assert hist["edges"][-1] >= 4.5 * hist["sigma"]
    # the fitted Gaussian's expected count per bin matches the counts of a Gaussian sample
    e = hist["expected"]
    assert np.all(np.abs(hist["counts"] - e) <= 5 * np.sqrt(e) + 3)
    # and is drawn: the red curve's top is at the peak count
    img = residual_histogram_picture(r)
    x0, x1, y0, y1 = 80, 870, 70, 510  # the plot box
    red = reddish(img)
    red[:, :x0 + 100] = False  # not the legend's line
    top_row = np.flatnonzero(red.any(axis=1))[0]
    xs = np.flatnonzero(red[top_row])
    # the y axis' top: 1.08 × the highest bar or curve, rounded up to a multiple of 1000 here
    top = np.ceil(max(hist["counts"].max(), e.max()) * 1.08 / 1000) * 1000
    pdf_peak = 40000 * (hist["edges"][1] - hist["edges"][0]) / (hist["sigma"] * np.sqrt(2 * np.pi))
    assert abs(top_row - (y1 - pdf_peak / top * (y1 - y0))) <= 2
    assert abs(xs.mean() - (x0 + (hist["mean"] - hist["edges"][0]) / (2 * hist["edges"][-1]) * (x1 - x0))) <= 4


def test_residual_arrow_points_along_the_residual():
    uv = np.array([[300.0, 300.0], [900.0, 600.0]])
    r = np.array([[0.0, 0.0], [1.0, -0.5]])
    img = residual_vectors_picture(SIZE, uv, r, gain=100.0)
    red = reddish(img)
    for t in (0.3, 0.6):
        x, y = canvas_xy(900 + 100 * t, 600 - 50 * t)
        assert red[y - 1:y + 2, x - 1:x + 2].any()
    x, y = canvas_xy(900 - 40, 600 + 20)  # not the opposite way
    assert not red[y - 2:y + 3, x - 2:x + 3].any()
    bg = np.full((SIZE[1], SIZE[0]), 0, np.uint8)
    img = residual_vectors_picture(SIZE, uv, r, background=bg)
    x, y = canvas_xy(100, 800)
    assert tuple(img[y, x]) == (140, 140, 140)  # the photograph, faded
    with pytest.raises(InputError, match=r"^Expected `background` to be a uint8 image of 1280 x 960 px"):
        residual_vectors_picture(SIZE, uv, r, background=bg[:10])
    with pytest.raises(InputError, match=r"^Expected `uv_px` and `residual_px` to have the same N, got 2 and 1$"):
        residual_vectors_picture(SIZE, uv, r[:1])


def test_projection_sigma_picture_colours_where_sigma_is():
    us, vs = np.linspace(0, 1279, 17), np.linspace(0, 959, 13)
    sigma = np.tile(0.1 + 0.9 * us / 1279, (len(vs), 1))  # 0.1 at the left to 1.0 at the right: linear
    img = projection_sigma_picture(SIZE, us, vs, sigma, distance_mm=1000.0)
    for x in (5, 300, 990):  # canvas columns, clear of the frame and the corner labels
        u = (x + 0.5) / Z - 0.5
        expected = VIRIDIS[round((0.1 + 0.9 * u / 1279) * 255)]
        assert np.abs(img[TITLE_PX + 300, x].astype(int) - expected).max() <= 3
    with pytest.raises(InputError, match=r"^Expected `sigma` to have shape \(13, 17\), got \(17, 13\)$"):
        projection_sigma_picture(SIZE, us, vs, sigma.T, distance_mm=1000.0)


def test_write_pictures(tmp_path):
    uv = grid_points(60.0)
    rng = np.random.default_rng(1)
    views = [Reprojection("a/1", uv[:100], rng.normal(0, 0.3, (100, 2)), 0.3),
             Reprojection("b", uv[100:], rng.normal(0, 0.3, (len(uv) - 100, 2)), 0.3)]
    us, vs = np.linspace(0, 1279, 5), np.linspace(0, 959, 4)
    paths = write_pictures(tmp_path / "pics", image_size=SIZE, views=views,
                           projection=(us, vs, np.ones((4, 5)), 500.0))
    names = ["residuals_a_1.png", "residuals_b.png", "residual_magnitude.png", "residual_histogram.png",
             "coverage.png", "projection_sigma.png", "index.html"]
    assert [os.path.basename(p) for p in paths] == names == picture_names(["a/1", "b"], projection=True)
    assert sorted(os.listdir(tmp_path / "pics")) == sorted(names)
    for p in paths[:-1]:
        img = cv2.imread(p)
        assert img is not None and img.shape[2] == 3
    assert cv2.imread(paths[3]).shape == (600, 900, 3)
    assert "projection_sigma.png" not in picture_names(["a"])
    with pytest.raises(InputError, match=r"^views 'a/1' and 'a:1' would both write residuals_a_1.png$"):
        picture_names(["a/1", "a:1"])
    with pytest.raises(InputError, match=r"^Expected `views` to hold at least one view$"):
        write_pictures(tmp_path / "none", image_size=SIZE, views=[])
    assert not (tmp_path / "none").exists()
