"""The bad-input corpus: hand-eye options (``calib handeye``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

from calib.io import save_points
from calib.targets import load_mask
from calib.targets.detection import detect_file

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


# -- --points ---------------------------------------------------------------------------------

def _points_run(tmp_path):
    """Six stations as points files (written from the images' detections) and the rest of a run."""
    inputs, args = _run(tmp_path)
    mask = load_mask(inputs[1])
    points = []
    for image in [*inputs[3:], ROSI / "6.png", ROSI / "9.png", ROSI / "12.png"]:
        d = detect_file(image, mask)
        points.append(inputs[0].parent / (image.stem + ".txt"))
        save_points(points[-1], d.p_mask, d.uv_px)
    return inputs[:3] + points, ["handeye", "--camera", inputs[0], "--robot", inputs[2], "--robot-units", "m",
                                 "--points", *points]


@pytest.mark.parametrize("options, names, problem", [
    (["--overlay", "ov"], "--overlay", "cannot be given with --points"),
    (["--jobs", "2"], "--jobs", "does nothing with --points"),
])
def test_image_only_options_with_points(tmp_path, options, names, problem):
    inputs, args = _points_run(tmp_path)
    out = tmp_path / "he.json"
    check_clean_failure([*args, *options, "--json", out], cwd=tmp_path, code=EXIT_USAGE, names=names,
                        problem=problem, inputs=inputs, outputs=[out], folders=[tmp_path / "ov"])


def test_images_and_points_together(tmp_path):
    inputs, args = _points_run(tmp_path)
    image = ROSI / "0.png"
    check_clean_failure([*args[:7], "--mask", ROSI / "mask.yaml", image, *args[7:]], cwd=tmp_path,
                        code=EXIT_USAGE, names="0.png", problem="images or --points, not both", inputs=inputs)


def test_images_without_a_mask(tmp_path):
    inputs, args = _run(tmp_path)
    check_clean_failure([a for a in args if a not in ("--mask", inputs[1])], cwd=tmp_path, code=EXIT_USAGE,
                        names="--mask", problem="images need --mask", inputs=inputs)


def test_a_bad_points_file_among_good_ones(tmp_path):
    """A points file that cannot be read is reported and skipped: the station is lost, not the run."""
    inputs, args = _points_run(tmp_path)
    inputs[4].write_text("1 2 3 4\n")
    proc = run_calib(*args, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("calib: error:")]
    assert len(lines) == 1 and "1.txt" in lines[0] and "line 1" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
