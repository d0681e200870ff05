"""``calib intrinsics``: points files and images, the JSON keys, the camera file (read back by
calib.load_camera, accepted by calib extrinsics and calib handeye), and bad input."""

import json
from pathlib import Path

import numpy as np
import pytest
from badinput import EXIT_DEGENERATE, EXIT_INPUT, EXIT_PARTIAL, EXIT_USAGE, check_clean_failure, run_calib
from intrinsics_scenes import OPENCV_START, TSAI_START, TSAI_TRUE, board, project, views

from calib import calibrate_intrinsics, load_camera
from calib.io import load_points, save_points
from calib.transforms import make_transform, matrix_from_rvec

DATA = Path(__file__).resolve().parents[1] / "data"
LEFT = DATA / "images" / "opencv_chessboard_9x6"
ROSI = DATA / "images" / "rosi_10x10"


def _write_views(folder, vs):
    paths = []
    for k, (p, uv) in enumerate(vs):
        path = folder / f"view{k + 1}.txt"
        save_points(path, p, uv)
        paths.append(path)
    return paths


def _start(folder, camera=OPENCV_START):
    path = folder / "start.yaml"
    d = camera.to_dict()
    if camera.model == "opencv":
        d = {"model": "opencv", "camera_matrix": camera.camera_matrix().tolist()}
    import yaml

    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.parametrize("model", ["opencv", "tsai"])
def test_camera_file_reads_back_to_the_same_camera(tmp_path, model):
    rng = np.random.default_rng(2)
    if model == "opencv":
        vs, _ = views("opencv", ["planar"] * 5, rng)
        res = calibrate_intrinsics([(p, uv + rng.normal(0, 0.1, uv.shape)) for p, uv in vs], OPENCV_START)
    else:
        vs, _ = views("tsai", ["3d", "planar", "planar"], rng)
        res = calibrate_intrinsics(vs, TSAI_START, model="tsai")
    res.write_camera(tmp_path / "camera.yml")
    back = load_camera(tmp_path / "camera.yml")
    assert back == res.camera
    np.testing.assert_array_equal(back.camera_matrix(), res.camera_matrix)
    text = (tmp_path / "camera.yml").read_text()
    assert "image_width: 1280" in text and "image_height: 960" in text
    if model == "tsai":
        assert back.kappa1 == res.camera.kappa1 and back.sx == res.camera.sx and back.model == "tsai"


def test_points_files_give_the_json_keys(tmp_path):
    rng = np.random.default_rng(3)
    vs, _ = views("tsai", ["3d", "planar", "planar", "planar"], rng)
    paths = _write_views(tmp_path, vs)
    start = _start(tmp_path, TSAI_START)
    proc = run_calib("intrinsics", "--camera", start, "--points", *paths, "--image-size", "1280,960", "--model", "tsai",
                     "--json", tmp_path / "out.json", "--yaml", tmp_path / "cam.yml", "--distance", "400", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "model tsai: 4 views, 249 points" in proc.stdout and f"wrote {tmp_path / 'out.json'}" in proc.stdout
    d = json.loads((tmp_path / "out.json").read_text())
    for key in ("camera_matrix", "dist_coeffs", "focal_mm", "sx", "cx", "cy", "kappa1", "rms_px", "n_views", "views",
                "rejected", "uncertainty"):
        assert key in d
    assert d["focal_mm"] == pytest.approx(TSAI_TRUE.focal_mm, rel=1e-6)  # the points files hold 6 decimals
    assert d["kappa1"] == pytest.approx(TSAI_TRUE.kappa1, rel=1e-4)
    assert d["n_views"] == 4 and d["views"][1]["source"] == str(paths[1])
    assert np.array(d["views"][0]["camera_from_view"]).shape == (4, 4) and len(d["views"][0]["rvec"]) == 3
    u = d["uncertainty"]
    assert u["covariance"]["names"] == ["f", "sx", "cx", "cy", "kappa1"]
    assert np.array(u["covariance"]["matrix"]).shape == (5, 5)
    assert set(u["sigma"]) == {"f", "sx", "cx", "cy", "kappa1"}
    assert u["projection_sigma_px"]["distance_mm"] == 400.0 and "corners" in u["projection_sigma_px"]
    assert load_camera(tmp_path / "cam.yml").focal_mm == pytest.approx(d["focal_mm"], rel=1e-15)


def test_images_camera_file_accepted_by_extrinsics_and_handeye(tmp_path):
    cam = tmp_path / "rosi.yml"
    images = sorted(ROSI.glob("[0-9]*.png"), key=lambda p: int(p.stem))
    proc = run_calib("intrinsics", "--camera", ROSI / "camera.yaml", "--mask", ROSI / "mask.yaml", *images,
                     "--yaml", cam, "--points-out", tmp_path / "pts", "--overlay", tmp_path / "ov", "--plot",
                     tmp_path / "plots", "--jobs", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "pts").glob("*.txt"))) == 15 and len(list((tmp_path / "ov").glob("*.png"))) == 15
    assert (tmp_path / "plots" / "coverage.png").exists() and (tmp_path / "plots" / "residuals_0.png").exists()
    camera = load_camera(cam)
    proc = run_calib("extrinsics", "--camera", cam, "--points", tmp_path / "pts" / "3.txt", "--json",
                     tmp_path / "e.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    e = json.loads((tmp_path / "e.json").read_text())
    assert e["focal_length"] == pytest.approx(camera.focal_mm, rel=1e-12)  # a calibrated matrix: f kept
    proc = run_calib("handeye", "--camera", cam, "--mask", ROSI / "mask.yaml", "--robot", ROSI / "poses.csv",
                     "--robot-units", "m", *images[:10], "--json", tmp_path / "he.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "flange_from_camera" in json.loads((tmp_path / "he.json").read_text())


def test_a_failed_image_is_listed_and_does_not_lose_the_others(tmp_path):
    blank = tmp_path / "blank.png"
    import cv2

    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    images = sorted(LEFT.glob("left0*.jpg"))
    proc = run_calib("intrinsics", "--camera", LEFT / "left_intrinsics.yml", "--mask", LEFT / "mask.yaml", *images,
                     blank, "--json", tmp_path / "out.json", cwd=tmp_path)
    assert proc.returncode == EXIT_PARTIAL, proc.stderr
    d = json.loads((tmp_path / "out.json").read_text())
    assert d["n_views"] == 9 and [e["image"] for e in d["errors"]] == [str(blank)]
    assert "blank.png" in proc.stderr


def test_an_image_that_is_not_one_is_one_line(tmp_path):
    """The only image fails: its error once (one stderr line), exit 3, nothing written."""
    fake = tmp_path / "fake.png"
    fake.write_text("model: opencv\n")
    start = _start(tmp_path)
    out = tmp_path / "out.json"
    check_clean_failure(["intrinsics", "--camera", start, "--mask", LEFT / "mask.yaml", fake, "--json", out],
                        cwd=tmp_path, code=EXIT_INPUT, names=fake, problem="not an image OpenCV can decode",
                        inputs=[start, fake], outputs=[out])


def _parallel_views(n):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        R = matrix_from_rvec(np.array([np.radians(25), 0.0, 0.0])) @ matrix_from_rvec(np.array([0, 0, 0.3 * k]))
        T = make_transform(R, [rng.uniform(-50, 50), rng.uniform(-50, 50), 500.0 + 30 * k])
        out.append((board(), project("opencv", T, board())))
    return out


@pytest.mark.parametrize("case, code, names, problem", [
    ("one view", EXIT_DEGENERATE, "the 1 view of the points files", "1 planar view cannot determine"),
    ("parallel", EXIT_DEGENERATE, "the 4 views of the points files", "all 4 views are parallel"),
    ("unknown", EXIT_USAGE, "--estimate", "unknown term 'k9'"),
    ("lacks", EXIT_USAGE, "--estimate", "the opencv model has no term 'kappa1'"),
])
def test_bad_input(tmp_path, case, code, names, problem):
    rng = np.random.default_rng(1)
    vs = {"one view": views("opencv", ["planar"], rng)[0], "parallel": _parallel_views(4)}.get(
        case, views("opencv", ["planar"] * 3, rng)[0])
    paths = _write_views(tmp_path, vs)
    start = _start(tmp_path)
    options = {"unknown": ["--estimate", "k1,k9"], "lacks": ["--estimate", "kappa1"]}.get(case, [])
    out, cam = tmp_path / "out.json", tmp_path / "cam.yml"
    check_clean_failure(["intrinsics", "--camera", start, "--points", *paths, "--image-size", "1280,960", *options,
                         "--json", out, "--yaml", cam],
                        cwd=tmp_path, code=code, names=names, problem=problem, inputs=[start, *paths],
                        outputs=[out, cam])


def test_points_without_a_start_camera_equal_those_with_one(tmp_path):
    """With --image-size and no --camera, the start is Zhang's closed form: the same minimum as from
    a start camera file; the coverage warning is in the JSON, and the summary has the per-view table."""
    rng = np.random.default_rng(2)
    vs, _ = views("opencv", ["planar"] * 5, rng)
    paths = _write_views(tmp_path, [(p, uv + rng.normal(0, 0.1, uv.shape)) for p, uv in vs])
    start = _start(tmp_path)
    ref = calibrate_intrinsics([(p, uv) for p, uv in (load_points(q) for q in paths)], OPENCV_START,
                               image_size=(1280, 960))
    outs = {}
    for case, camera in (("with", ["--camera", start]), ("without", [])):
        out = tmp_path / f"{case}.json"
        proc = run_calib("intrinsics", *camera, "--points", *paths, "--image-size", "1280,960", "--json", out,
                         cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        outs[case] = json.loads(out.read_text())
        lines = proc.stdout.splitlines()
        header = next(i for i, line in enumerate(lines) if line.split()[:3] == ["view", "rms", "px"])
        rows = [line.split() for line in lines[header + 1:header + 6]]
        assert [r[0] for r in rows] == [f"view{k + 1}.txt" for k in range(5)]
        for r, v in zip(rows, ref.views):
            e = np.hypot(*v.residuals_px.T)
            assert float(r[1]) == pytest.approx(v.rms_px, abs=1e-4) and float(r[2]) == pytest.approx(e.max(), abs=1e-4)
            assert int(r[3]) == len(e) and r[4] == "0"
        warning = next(w for w in outs[case]["warnings"] if w.startswith("no calibration points in the"))
        assert f"calib: warning: {warning}" in proc.stderr
    assert outs["with"]["image_size"] == outs["without"]["image_size"] == [1280, 960]
    np.testing.assert_allclose(outs["without"]["camera_matrix"], ref.camera_matrix, rtol=1e-9)
    np.testing.assert_allclose(outs["with"]["camera_matrix"], ref.camera_matrix, rtol=1e-9)
    np.testing.assert_allclose(outs["without"]["dist_coeffs"], ref.dist_coeffs, rtol=1e-7, atol=1e-12)


def test_images_without_a_start_camera_equal_opencv(tmp_path):
    """From images, no start camera: the size is the images', the minimum cv2.calibrateCamera's."""
    import cv2

    images = sorted(str(p) for p in LEFT.glob("left*.jpg"))
    out = tmp_path / "out.json"
    proc = run_calib("intrinsics", "--mask", LEFT / "mask.yaml", *images, "--json", out, "--no-warp", "--points-out",
                     tmp_path / "pts", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    assert d["image_size"] == [640, 480]
    obj, img = [], []
    for path in sorted((tmp_path / "pts").glob("*.txt")):
        p, uv = load_points(path)
        obj.append(p.astype(np.float32))
        img.append(uv.astype(np.float32))
    flags = cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 500, 1e-15)
    _, K, dist, _, _ = cv2.calibrateCamera(obj, img, (640, 480), None, None, flags=flags, criteria=crit)
    np.testing.assert_allclose(d["camera_matrix"], K, rtol=1e-6)


@pytest.mark.parametrize("size, names, problem", [
    ("640", "--image-size", "must be W,H, two integers > 0 px, got '640'"),
    ("640,0", "--image-size", "must be W,H, two integers > 0 px"),
    ("640.5,480", "--image-size", "must be W,H, two integers > 0 px"),
    (None, "--image-size", "needed with --points"),
])
def test_bad_image_size_is_one_line(tmp_path, size, names, problem):
    rng = np.random.default_rng(1)
    paths = _write_views(tmp_path, views("opencv", ["planar"] * 3, rng)[0])
    start = _start(tmp_path)
    out = tmp_path / "out.json"
    option = [] if size is None else ["--image-size", size]
    check_clean_failure(["intrinsics", "--camera", start, "--points", *paths, *option, "--json", out],
                        cwd=tmp_path, code=EXIT_USAGE, names=names, problem=problem, inputs=[start, *paths],
                        outputs=[out])


def test_image_size_that_is_not_the_images_is_one_line(tmp_path):
    images = sorted(str(p) for p in LEFT.glob("left*.jpg"))[:4]
    out = tmp_path / "out.json"
    check_clean_failure(["intrinsics", "--mask", LEFT / "mask.yaml", *images, "--image-size", "1280,960", "--json",
                         out], cwd=tmp_path, code=EXIT_USAGE, names="--image-size",
                        problem="the image size 1280x960 is not that of the images \\(640x480\\)",
                        inputs=[LEFT / "mask.yaml", *images], outputs=[out])


def test_the_image_size_of_the_start_camera_file(tmp_path):
    """A camera file written by --yaml gives --points its image size."""
    rng = np.random.default_rng(2)
    vs, _ = views("opencv", ["planar"] * 5, rng)
    vs = [(p, uv + rng.normal(0, 0.1, uv.shape)) for p, uv in vs]
    paths = _write_views(tmp_path, vs)
    calibrate_intrinsics(vs, OPENCV_START, image_size=(1280, 960)).write_camera(tmp_path / "cam.yml")
    out = tmp_path / "out.json"
    proc = run_calib("intrinsics", "--camera", tmp_path / "cam.yml", "--points", *paths, "--json", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["image_size"] == [1280, 960]
