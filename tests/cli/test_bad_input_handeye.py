"""The bad-input corpus: hand-eye options (``calib handeye``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE, check_clean_failure

ROSI = Path(__file__).resolve().parents[1] / "data" / "images" / "rosi_10x10"


@pytest.mark.parametrize("options, names, problem", [
    (["--fix-focal", "--estimate", "f"], "--estimate f", "contradict"),
    (["--estimate", "f,zoom"], "--estimate", "cannot estimate 'zoom'"),
    (["--robot-sigma", "0.02,0.2", "--robot-exact"], "--robot-exact", "not both"),
])
def test_contradictory_or_unknown_handeye_options(tmp_path, options, names, problem):
    out = tmp_path / "he.json"
    inputs = [ROSI / "camera.yaml", ROSI / "mask.yaml", ROSI / "poses.csv", ROSI / "0.png", ROSI / "1.png",
              ROSI / "2.png"]
    check_clean_failure(["handeye", "--camera", inputs[0], "--mask", inputs[1], "--robot", inputs[2],
                         "--robot-units", "m", *inputs[3:], *options, "--json", out],
                        cwd=tmp_path, code=EXIT_USAGE, names=names, problem=problem, inputs=inputs, outputs=[out])


# -- --overlay and --points-out ---------------------------------------------------------------

def _run(tmp_path):
    """A copy of three stations in tmp_path/photos (so that outputs can collide with them)."""
    photos = tmp_path / "photos"
    photos.mkdir()
    inputs = []
    for name in ("camera.yaml", "mask.yaml", "poses.csv", "0.png", "1.png", "2.png"):
        (photos / name).write_bytes((ROSI / name).read_bytes())
        inputs.append(photos / name)
    args = ["handeye", "--camera", inputs[0], "--mask", inputs[1], "--robot", inputs[2], "--robot-units", "m",
            *inputs[3:]]
    return inputs, args


def test_overlay_folder_is_an_input_file(tmp_path):
    inputs, args = _run(tmp_path)
    check_clean_failure([*args, "--overlay", inputs[2]], cwd=tmp_path, code=EXIT_INPUT, names=inputs[2],
                        problem=r"output .*poses\.csv: is not a folder", inputs=inputs)


def test_overlay_into_the_photos_folder_onto_an_image(tmp_path):
    """An overlay is <stem>.png: in the photos' own folder it would replace the input 0.png."""
    inputs, args = _run(tmp_path)
    check_clean_failure([*args, "--overlay", inputs[0].parent], cwd=tmp_path, code=EXIT_USAGE, names="0.png",
                        problem=r"--overlay would overwrite the image", inputs=inputs, folders=[inputs[0].parent])


def test_points_out_onto_the_mask_file(tmp_path):
    """--points-out writes <stem>.txt: a mask file named 1.txt beside 1.png is refused."""
    inputs, args = _run(tmp_path)
    mask = inputs[0].parent / "1.txt"
    mask.write_bytes(inputs[1].read_bytes())
    args = [mask if a == inputs[1] else a for a in args]
    check_clean_failure([*args, "--points-out", inputs[0].parent], cwd=tmp_path, code=EXIT_USAGE, names=mask,
                        problem=r"--points-out would overwrite the mask file", inputs=[*inputs, mask],
                        folders=[inputs[0].parent])


def test_points_out_cannot_be_stdout(tmp_path):
    inputs, args = _run(tmp_path)
    check_clean_failure([*args, "--points-out", "-"], cwd=tmp_path, code=EXIT_USAGE, names="--points-out",
                        problem=r"--points-out takes a folder; only a file output can be '-'", inputs=inputs,
                        folders=[tmp_path])


def test_overlay_under_a_file(tmp_path):
    inputs, args = _run(tmp_path)
    taken = tmp_path / "pts"
    taken.write_text("not a folder\n")
    check_clean_failure([*args, "--overlay", taken / "ov"], cwd=tmp_path, code=EXIT_INPUT, names="pts/ov",
                        problem=r"cannot make the folder: .*pts is not a folder", inputs=[*inputs, taken])


def test_json_into_the_overlay_folder_onto_an_overlay(tmp_path):
    inputs, args = _run(tmp_path)
    ov = tmp_path / "ov"
    out = ov / "2.png"
    check_clean_failure([*args, "--overlay", ov, "--json", out], cwd=tmp_path, code=EXIT_USAGE, names=out,
                        problem=r"--json and --overlay would both write it", inputs=inputs, folders=[ov])


def test_failed_run_makes_no_output_folder(tmp_path):
    """The mask found in no image: exit 4 with that image's error, and neither --overlay's nor --points-out's folder
    (nor their missing parent) is made."""
    inputs, args = _run(tmp_path)
    new = tmp_path / "new"
    blank = inputs[0].parent / "0.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    args = ["handeye", "--camera", inputs[0], "--mask", inputs[1], "--robot", inputs[2], "--robot-units", "m", blank,
            "--overlay", new / "ov", "--points-out", new / "pts", "--json", tmp_path / "he.json"]
    check_clean_failure(args, cwd=tmp_path, code=EXIT_DEGENERATE, names=blank,
                        problem=r"not found|no .*found", inputs=inputs, outputs=[tmp_path / "he.json"],
                        folders=[new, tmp_path])


def test_two_images_with_one_stem(tmp_path):
    """Rows match images by stem whatever the extension: 0.png and 0.jpg both name the row 0.png."""
    inputs, args = _run(tmp_path)
    twin = inputs[3].with_suffix(".jpg")
    twin.write_bytes(inputs[3].read_bytes())
    out = tmp_path / "he.json"
    check_clean_failure([*args, twin, "--json", out], cwd=tmp_path, code=EXIT_INPUT, names="0.jpg",
                        problem=r"images .*0\.png.* and .*0\.jpg.* both match the row .?0\.png",
                        inputs=[*inputs, twin], outputs=[out])


def test_two_rows_with_one_stem(tmp_path):
    """An image matched by its stem alone to the rows 0.bmp and 0.tif: ambiguous, both named."""
    inputs, args = _run(tmp_path)
    lines = inputs[2].read_text().splitlines()
    row = next(line for line in lines if line.startswith("0.png,"))
    rows = [row.replace("0.png", "0.bmp", 1), row.replace("0.png", "0.tif", 1)]
    inputs[2].write_text("\n".join([line for line in lines if line != row] + rows) + "\n")
    check_clean_failure(args, cwd=tmp_path, code=EXIT_INPUT, names="0.tif",
                        problem=r"0\.png.* matches the rows .?0\.bmp.? and .?0\.tif.? by its stem", inputs=inputs)
