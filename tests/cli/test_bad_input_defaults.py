"""The bad-input corpus, extrinsics defaults and solver options: the f rule's override flags,
points behind the camera, the robust threshold, and the other extrinsics options.

Each case runs ``calib extrinsics`` as a subprocess through :func:`badinput.check_clean_failure`:
the exit code, one stderr line naming the input and the problem, no traceback or Python warning,
inputs unchanged, no output left behind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE, check_clean_failure

from calib.io import save_points
from calib.transforms import apply_transform, invert_transform
from calib_synth import make_scene

TESTS = Path(__file__).resolve().parents[1]
NCC = TESTS / "data" / "NCC_CD.DAT"
STAR = TESTS.parent / "samples" / "camera_star1.yaml"  # tsai, focal_mm 70 (a nominal start)
CHESS = TESTS / "data" / "images" / "opencv_chessboard_9x6"


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def _tsai_camera(path: Path, camera) -> Path:
    c = camera
    path.write_text(f"model: tsai\nncx: {c.ncx}\nnfx: {c.nfx}\nsensor_dx_mm: {c.sensor_dx_mm}\n"
                    f"sensor_dy_mm: {c.sensor_dy_mm}\ncx: {c.cx}\ncy: {c.cy}\nsx: {c.sx}\nfocal_mm: {c.focal_mm}\n")
    return path


def _behind_scene(tmp_path: Path, n_behind: int | None = None):
    """A box scene whose points are reflected through the camera centre (same pixels):
    every point (or the first n_behind) behind the camera. Returns (camera file, points file)."""
    scene = make_scene(np.random.default_rng(3), n_points=30, noise_px=0.1)
    p_camera = apply_transform(invert_transform(scene.world_from_camera), scene.p_world)
    p_camera[: len(p_camera) if n_behind is None else n_behind] *= -1
    points = tmp_path / "behind.txt"
    save_points(points, apply_transform(scene.world_from_camera, p_camera), scene.uv_px)
    return _tsai_camera(tmp_path / "camera.yaml", scene.camera), points


def _ncc(tmp_path: Path):
    return _copy(STAR, tmp_path / "camera.yaml"), _copy(NCC, tmp_path / "ncc.txt")


# -- the f rule's overrides -----------------------------------------------------------------

def test_fix_focal_and_estimate_f_together(tmp_path):
    camera, points = _ncc(tmp_path)
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--fix-focal", "--estimate", "f",
                         "--json", out], cwd=tmp_path, code=EXIT_USAGE, names="--estimate f",
                        problem="--fix-focal and --estimate f contradict", inputs=[camera, points], outputs=[out])


def test_fix_focal_without_focal_in_a_tsai_camera(tmp_path):
    _, points = _ncc(tmp_path)
    camera = tmp_path / "nofocal.yaml"
    camera.write_text("\n".join(ln for ln in STAR.read_text().splitlines() if not ln.startswith("focal_mm")) + "\n")
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--fix-focal", "--json", out],
                        cwd=tmp_path, code=EXIT_INPUT, names=camera, problem="--fix-focal needs focal_mm",
                        inputs=[camera, points], outputs=[out])


def test_estimate_unknown_parameter(tmp_path):
    camera, points = _ncc(tmp_path)
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--estimate", "f,zoom"],
                        cwd=tmp_path, code=EXIT_USAGE, names="--estimate", problem="cannot estimate 'zoom'",
                        inputs=[camera, points])


def test_estimate_sx_with_linear_method(tmp_path):
    camera, points = _ncc(tmp_path)
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--method", "linear",
                         "--estimate", "f,sx"], cwd=tmp_path, code=EXIT_USAGE, names="--estimate sx",
                        problem="needs --method refined", inputs=[camera, points])


# -- points behind the camera ---------------------------------------------------------------

@pytest.mark.parametrize("method", ["linear", "refined"])
def test_all_points_behind_the_camera(tmp_path, method):
    camera, points = _behind_scene(tmp_path)
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--method", method, "--json", out],
                        cwd=tmp_path, code=EXIT_DEGENERATE, names=points, problem="all 30 points are behind the camera",
                        inputs=[camera, points], outputs=[out])


def test_all_points_behind_the_camera_robust(tmp_path):
    camera, points = _behind_scene(tmp_path)
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--robust", "--json", out],
                        cwd=tmp_path, code=EXIT_DEGENERATE, names=points, problem="minimal sets .* behind the camera",
                        inputs=[camera, points], outputs=[out])


# -- the robust options ---------------------------------------------------------------------

@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_ransac_threshold_not_positive(tmp_path, value):
    camera, points = _ncc(tmp_path)
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--robust",
                         f"--ransac-threshold={value}"], cwd=tmp_path, code=EXIT_USAGE, names="--ransac-threshold",
                        problem="must be a number > 0", inputs=[camera, points])


def test_robust_with_too_few_points(tmp_path):
    camera = _copy(STAR, tmp_path / "camera.yaml")
    points = tmp_path / "four.txt"
    points.write_text("\n".join(NCC.read_text().splitlines()[:4]) + "\n")  # coplanar: minimal sets of 4
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--robust"], cwd=tmp_path,
                        code=EXIT_DEGENERATE, names=points, problem="robust estimation needs more than 4 points",
                        inputs=[camera, points])


def test_robust_with_a_threshold_no_pose_fits(tmp_path):
    scene = make_scene(np.random.default_rng(11), n_points=20, focal_mm=25.0)
    points = tmp_path / "random.txt"
    save_points(points, scene.p_world, np.random.default_rng(12).uniform(0, 500, scene.uv_px.shape))
    camera = _tsai_camera(tmp_path / "camera.yaml", scene.camera)
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--robust", "--ransac-threshold",
                         "0.5", "--json", out], cwd=tmp_path, code=EXIT_DEGENERATE, names=points,
                        problem="too many outliers, or raise the threshold", inputs=[camera, points], outputs=[out])


# -- other extrinsics options and degenerate points -----------------------------------------

def test_pixel_sigma_zero(tmp_path):
    camera, points = _ncc(tmp_path)
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--pixel-sigma", "0"],
                        cwd=tmp_path, code=EXIT_USAGE, names="--pixel-sigma", problem="must be a number > 0",
                        inputs=[camera, points])


def test_jobs_zero(tmp_path):
    camera = _copy(CHESS / "left_intrinsics.yml", tmp_path / "left_intrinsics.yml")
    mask = _copy(CHESS / "mask.yaml", tmp_path / "mask.yaml")
    image = _copy(CHESS / "left01.jpg", tmp_path / "left01.jpg")
    check_clean_failure(["extrinsics", "--camera", camera, "--mask", mask, image, "--jobs", "0"], cwd=tmp_path,
                        code=EXIT_USAGE, names="--jobs", problem="at least 1", inputs=[camera, mask, image])


def test_overlay_with_points(tmp_path):
    camera, points = _ncc(tmp_path)
    overlay = tmp_path / "overlays"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--overlay", overlay],
                        cwd=tmp_path, code=EXIT_USAGE, names="--overlay", problem="applies to --mask images only",
                        inputs=[camera, points], folders=[overlay])


def test_images_with_points(tmp_path):
    camera, points = _ncc(tmp_path)
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "left01.jpg"], cwd=tmp_path,
                        code=EXIT_USAGE, names="left01.jpg", problem="images are given with --mask",
                        inputs=[camera, points])


def test_mask_without_images(tmp_path):
    camera = _copy(CHESS / "left_intrinsics.yml", tmp_path / "left_intrinsics.yml")
    mask = _copy(CHESS / "mask.yaml", tmp_path / "mask.yaml")
    check_clean_failure(["extrinsics", "--camera", camera, "--mask", mask], cwd=tmp_path, code=EXIT_USAGE,
                        names="--mask", problem="needs at least one IMAGE", inputs=[camera, mask])


def test_five_points_in_general_position(tmp_path):
    scene = make_scene(np.random.default_rng(5), n_points=5)
    camera = _tsai_camera(tmp_path / "camera.yaml", scene.camera)
    points = tmp_path / "five.txt"
    save_points(points, scene.p_world, scene.uv_px)
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--json", out], cwd=tmp_path,
                        code=EXIT_DEGENERATE, names=points, problem="at least 6 in general position",
                        inputs=[camera, points], outputs=[out])


def test_one_point_off_the_plane(tmp_path):
    camera = _copy(STAR, tmp_path / "camera.yaml")
    lines = [ln for ln in NCC.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    z = [float(ln.split()[2]) for ln in lines]
    plane = [ln for ln, zi in zip(lines, z) if zi == z[0]]
    other = next(ln for ln, zi in zip(lines, z) if zi != z[0])
    points = tmp_path / "lone.txt"
    points.write_text("\n".join(plane + [other]) + "\n")
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points], cwd=tmp_path,
                        code=EXIT_DEGENERATE, names=points, problem="only one of the .* points .* lies off the plane",
                        inputs=[camera, points])


def test_duplicate_point(tmp_path):
    camera = _copy(STAR, tmp_path / "camera.yaml")
    lines = NCC.read_text().splitlines()[:20]
    points = tmp_path / "dup.txt"
    points.write_text("\n".join(lines + [lines[3]]) + "\n")
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--json", out], cwd=tmp_path,
                        code=EXIT_INPUT, names=points, problem="duplicate", inputs=[camera, points], outputs=[out])
