"""The residual pictures read together: one arrow scale, the views ranked in index.html, legends
clear of the colour bar on portrait images; the lens-model check's picture; --no-validation."""

import json
import re
from pathlib import Path

import cv2
import numpy as np
from badinput import run_calib

from calib.intrinsics.pictures import (
    arrow_gain,
    index_page,
    picture_names,
    projection_diff_picture,
    residual_magnitude_picture,
    write_pictures,
)
from calib.pictures import Reprojection, kit

LEFT = Path(__file__).resolve().parents[1] / "data" / "images" / "opencv_chessboard_9x6"


def _views(rng, scales=(0.1, 0.5, 0.2)):
    uv = np.stack(np.meshgrid(np.linspace(50, 1200, 8), np.linspace(50, 900, 6)), -1).reshape(-1, 2)
    out = []
    for k, s in enumerate(scales):
        r = rng.normal(0, s, uv.shape)
        out.append(Reprojection(f"v{k}", uv, r, float(np.sqrt(np.mean(np.sum(r**2, 1))))))
    return out


def test_one_arrow_scale_and_the_views_ranked_by_rms(tmp_path):
    views = _views(np.random.default_rng(0))
    pooled = np.vstack([v.residual_px for v in views])
    gain = arrow_gain((1280, 960), pooled)
    assert gain == kit.nice_floor(0.05 * 1280 / np.percentile(np.hypot(*pooled.T), 95))
    paths = write_pictures(tmp_path, image_size=(1280, 960), views=views)
    html = Path(paths[-1]).read_text()
    ranked = re.findall(r"<tr><td>(\d+)</td><td>([^<]+)</td><td>([0-9.]+)</td>", html)
    assert [name for _, name, _ in ranked] == ["v1", "v2", "v0"]  # rms 0.5, 0.2, 0.1 px
    assert [float(rms) for _, _, rms in ranked] == sorted([round(v.rms_px, 4) for v in views], reverse=True)
    assert f"magnified {gain:g} times in every view" in html
    assert index_page(views, picture_names(["v0", "v1", "v2"]), gain) == html
    # the same gain drawn in each: the picture of a view equals one drawn with that gain by hand
    from calib.intrinsics.pictures import residual_vectors_picture
    for k, v in enumerate(views):
        rank = {0: 3, 1: 1, 2: 2}[k]
        expected = residual_vectors_picture((1280, 960), v.uv_px, v.residual_px, gain=gain,
                                            scale_note="the same in every view's picture",
                                            title=f"Residuals (projected - observed), view v{k}, rms rank {rank} of 3")
        assert np.array_equal(cv2.imread(paths[k]), expected)


def test_portrait_legends_keep_clear_of_the_colour_bar():
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [1200, 1600], (400, 2))
    r = rng.normal(0, 0.3, uv.shape)
    blank = kit.Layout((1200, 1600), "x", colour_bar=True)
    img = residual_magnitude_picture((1200, 1600), uv, r)
    band = img[blank.legend_y + 2:, :]  # below the image area's frame
    # the legend text ends at text_right, the bar's first number starts after bar_left - 16: white between
    gap = band[:, blank.text_right + 1:blank.bar_left - 16]
    assert gap.min() == 255 and blank.text_right < blank.bar_left
    long = kit.Layout((1200, 1600), "x", colour_bar=True)
    long.line(0, "a very long legend line " * 6)
    assert long.canvas[long.legend_y:, long.text_right + 1:].min() == 255


def test_the_diff_picture_marks_twice_the_prediction():
    us, vs = np.linspace(0, 1279, 9), np.linspace(0, 959, 7)
    uu, vv = np.meshgrid(us, vs)
    diff = 0.01 + np.hypot(uu - 640, vv - 480) / 400  # up to 2 px in the corners
    predicted = np.full_like(diff, 0.5)
    img = projection_diff_picture((1280, 960), us, vs, diff, predicted)
    red = (img[..., 2] > 200) & (img[..., 1] < 80) & (img[..., 0] < 80)
    assert red.sum() > 500  # the |diff| = 1 px circle, twice 0.5
    none = projection_diff_picture((1280, 960), us, vs, diff, np.full_like(diff, 5.0))
    assert ((none[..., 2] > 200) & (none[..., 1] < 80) & (none[..., 0] < 80)).sum() < 50
    grey = diff.copy()
    grey[0, 0] = np.nan
    projection_diff_picture((1280, 960), us, vs, grey)


def test_the_cli_writes_the_check_and_its_picture_unless_no_validation(tmp_path):
    images = sorted(LEFT.glob("left*.jpg"))
    proc = run_calib("intrinsics", "--mask", LEFT / "mask.yaml", *images, "--json", "r.json", "--plot", "p",
                     cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "r.json").read_text())
    check = data["cross_validation"]
    # the halves in order agree; the central views against the outer ones do not (docs/validation)
    ratios = {s["split"]: s["ratio"] for s in check["splits"]}
    assert check["folds"] == 2 and check["fit_rotation"] and ratios["order"] < 2 < ratios["radius"]
    assert check["flagged"] and check["split"] == "radius" and check["ratio"] == ratios["radius"]
    assert [len(g) for g in check["groups"]] == [7, 6, 7, 6]
    assert "lens-model check (two halves of the views, central against outer views)" in proc.stdout
    assert "lens-model check took" in proc.stdout
    assert cv2.imread(str(tmp_path / "p" / "cross_validation.png")) is not None
    html = (tmp_path / "p" / "index.html").read_text()
    worst = max(data["views"], key=lambda v: v["rms_px"])
    assert re.search(r"<tr><td>1</td><td>([^<]+)</td>", html).group(1) == Path(worst["image"]).stem
    proc = run_calib("intrinsics", "--mask", LEFT / "mask.yaml", *images, "--json", "n.json", "--plot", "q",
                     "--no-validation", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "n.json").read_text())["cross_validation"] is None
    assert not (tmp_path / "q" / "cross_validation.png").exists() and "lens-model" not in proc.stdout
