"""End-to-end tests of ``calib extrinsics --mask MASK IMAGE...`` on real photos, run as a
real subprocess (as tests/cli/test_cli.py does for points files).

Photos: OpenCV's 13 ``left*.jpg`` chessboard samples (9x6 inner corners, 25 mm squares)
with their OpenCV calibration ``left_intrinsics.yml``; ``--fix-focal`` keeps its focal
length, so each view is a pose solve.

Contract (calib/cli.py, calib/views.py, docs/cli.md):

- a batch reports each failed image as one line ``calib: error: image <path>: <reason>``
  on stderr, keeps the others and exits 1; the JSON lists the views and the errors;
- a single image that fails exits 3 (unreadable) or 4 (mask not found), writing nothing;
- usage errors exit 2; a bad mask file exits 3;
- no traceback, and no ``.calib-*.tmp`` temporary is ever left behind.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
PHOTOS = TESTS / "data" / "images" / "opencv_chessboard_9x6"
CAMERA = PHOTOS / "left_intrinsics.yml"
MASK = PHOTOS / "mask.yaml"
GOOD = sorted(PHOTOS.glob("left*.jpg"))

EXIT_OK, EXIT_PARTIAL, EXIT_USAGE, EXIT_INPUT, EXIT_DEGENERATE = 0, 1, 2, 3, 4

#: Keys (docs/file-formats.md) of one view's result (extra keys are allowed).
RESULT_KEYS = {"world_from_camera", "camera_from_world", "focal_length_mm", "sx", "euler_zyx_deg",
               "camera_matrix", "rms_px", "n_points", "n_lines", "method"}

N_CORNERS = 9 * 6


def test_premise_13_photos():
    assert len(GOOD) == 13, [p.name for p in GOOD]
    assert CAMERA.exists() and MASK.exists()


# ---------------------------------------------------------------------------
# helpers

def assert_no_tmp(root: Path) -> None:
    left = list(root.rglob(".calib-*.tmp"))
    assert not left, f"temporary files left behind: {left}"


def run_cli(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m calib.cli ARGS`` in ``cwd`` (a tmp folder that holds every output);
    afterwards no ``.calib-*.tmp`` may be left anywhere under it."""
    proc = subprocess.run([sys.executable, "-m", "calib.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stdout, proc.stdout
    assert_no_tmp(cwd)
    return proc


def extrinsics(*args, cwd: Path, mask: Path = MASK, camera: Path = CAMERA, fix_focal: bool = True):
    flags = ["--fix-focal"] if fix_focal else []
    return run_cli("extrinsics", "--camera", camera, "--mask", mask, *flags, *args, cwd=cwd)


def error_lines(stderr: str) -> list[str]:
    lines = stderr.splitlines()
    assert all(line.startswith("calib: error: ") for line in lines), stderr
    return lines


def one_error_line(stderr: str) -> str:
    lines = error_lines(stderr)
    assert len(lines) == 1, f"expected exactly one stderr line, got {len(lines)}:\n{stderr}"
    assert stderr in (lines[0], lines[0] + "\n")
    return lines[0]


def copy_good(folder: Path, photos=GOOD) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [Path(shutil.copy(p, folder / p.name)) for p in photos]


def write_mask(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# -- bad image files: name -> (builder(folder) -> path, exit code alone, keywords of the reason)

def bad_empty(folder: Path) -> Path:
    p = folder / "empty.jpg"
    p.write_bytes(b"")
    assert p.stat().st_size == 0
    return p


def bad_truncated(folder: Path) -> Path:
    data = GOOD[3].read_bytes()
    p = folder / "truncated.jpg"
    p.write_bytes(data[: int(len(data) * 0.6)])
    return p


def bad_text_png(folder: Path) -> Path:
    p = folder / "notes.png"
    p.write_text("this is a text file, not a picture\n" * 20)
    return p


def bad_grey(folder: Path) -> Path:
    p = folder / "grey.png"
    assert cv2.imwrite(str(p), np.full((480, 640), 128, np.uint8))
    return p


def bad_blurred(folder: Path) -> Path:
    p = folder / "blurred.png"
    assert cv2.imwrite(str(p), cv2.GaussianBlur(cv2.imread(str(GOOD[4])), (0, 0), 25))
    return p


def bad_missing(folder: Path) -> Path:
    p = folder / "missing.jpg"
    assert not p.exists()
    return p


BAD = {
    "empty": (bad_empty, EXIT_INPUT, ["empty", "0 bytes"]),
    "truncated": (bad_truncated, EXIT_INPUT, ["truncated", "jpeg"]),
    "text-png": (bad_text_png, EXIT_INPUT, ["not an image"]),
    "grey": (bad_grey, EXIT_DEGENERATE, ["no chessboard 9x6", "found"]),
    "missing": (bad_missing, EXIT_INPUT, ["No such file"]),
}
#: Also alone: a real photo blurred beyond detection.
BAD_ALONE = {**BAD, "blurred": (bad_blurred, EXIT_DEGENERATE, ["no chessboard 9x6", "found"])}


def assert_names_with_reason(line: str, path: Path, keywords) -> None:
    assert line.startswith(f"calib: error: image {path}: "), line
    for word in keywords:
        assert word.lower() in line.lower(), f"{word!r} not in: {line}"


# ---------------------------------------------------------------------------
# bad input in a batch

def _bad_batch(tmp_path: Path, jobs: int):
    folder = tmp_path / "images"
    good = copy_good(folder, GOOD[:3])
    bad = {name: build(folder) for name, (build, _, _) in BAD.items()}
    # bad files between the good ones, so that the order of the output is checked
    images = [good[0], bad["empty"], bad["truncated"], good[1], bad["text-png"], bad["grey"], good[2],
              bad["missing"]]
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "poses.json"
    proc = extrinsics(*images, "--json", out, "--jobs", jobs, cwd=tmp_path)
    return proc, out, good, bad


@pytest.fixture(scope="module")
def bad_batches(tmp_path_factory):
    """The batch with bad files, run with --jobs 1 and with --jobs 2: jobs -> (proc, out, good, bad, root)."""
    runs = {}
    for jobs in (1, 2):
        root = tmp_path_factory.mktemp(f"bad_batch_jobs{jobs}")
        runs[jobs] = (*_bad_batch(root, jobs), root)
    return runs


@pytest.mark.parametrize("jobs", [1, 2])
def test_batch_with_bad_files(bad_batches, jobs):
    proc, out, good, bad, _ = bad_batches[jobs]
    assert proc.returncode == EXIT_PARTIAL, proc.stderr

    lines = error_lines(proc.stderr)
    assert len(lines) == len(BAD), f"expected one line per bad file:\n{proc.stderr}"
    for line, (name, path) in zip(lines, bad.items()):
        assert_names_with_reason(line, path, BAD[name][2])

    assert f"wrote {out}" in proc.stdout.splitlines()
    assert "3 views solved, 5 failed" in proc.stdout
    data = json.loads(out.read_text())
    assert set(data) == {"views", "errors"}
    assert [v["image"] for v in data["views"]] == [str(p) for p in good]
    for v in data["views"]:
        assert RESULT_KEYS <= set(v)
        assert v["n_points"] == N_CORNERS
    assert [e["image"] for e in data["errors"]] == [str(p) for p in bad.values()]
    for e, line in zip(data["errors"], lines):
        assert set(e) == {"image", "error"}
        assert line == "calib: error: " + " ".join(e["error"].split())
    assert list(out.parent.iterdir()) == [out]


def test_batch_jobs_2_reports_like_jobs_1(bad_batches):
    (p1, out1, *_, root1), (p2, out2, *_, root2) = bad_batches[1], bad_batches[2]
    assert p1.returncode == p2.returncode == EXIT_PARTIAL

    def strip(text, root):
        return text.replace(str(root), "ROOT")

    assert strip(p1.stderr, root1) == strip(p2.stderr, root2)
    assert strip(p1.stdout, root1) == strip(p2.stdout, root2)
    assert json.loads(strip(out1.read_text(), root1)) == json.loads(strip(out2.read_text(), root2))


# ---------------------------------------------------------------------------
# a single bad image alone

@pytest.mark.parametrize("name", list(BAD_ALONE))
def test_single_bad_image(tmp_path, name):
    build, code, keywords = BAD_ALONE[name]
    path = build(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "pose.json"
    proc = extrinsics(path, "--json", out, cwd=tmp_path)
    line = one_error_line(proc.stderr)
    assert proc.returncode == code, f"exit {proc.returncode}, expected {code}: {line}"
    assert_names_with_reason(line, path, keywords)
    assert "wrote" not in proc.stdout
    assert not out.exists()
    assert list(out_dir.iterdir()) == []


def test_single_bad_image_json_to_stdout_writes_no_json(tmp_path):
    path = bad_grey(tmp_path)
    proc = extrinsics(path, "--json", "-", cwd=tmp_path)
    one_error_line(proc.stderr)
    assert proc.returncode == EXIT_DEGENERATE
    assert proc.stdout == ""


# ---------------------------------------------------------------------------
# mask file problems

def test_mask_unknown_type(tmp_path):
    mask = write_mask(tmp_path / "hexagons.yaml", "type: hexagons\nrows: 6\ncols: 9\nspacing_mm: 25\n")
    out = tmp_path / "pose.json"
    proc = extrinsics(GOOD[0], GOOD[1], "--json", out, mask=mask, cwd=tmp_path)
    line = one_error_line(proc.stderr)
    assert proc.returncode == EXIT_INPUT
    assert line.startswith(f"calib: error: mask file {mask}: "), line
    assert "unknown mask type" in line and "hexagons" in line
    assert proc.stdout == "" and not out.exists()


def test_mask_missing(tmp_path):
    mask = tmp_path / "no_mask.yaml"
    proc = extrinsics(GOOD[0], mask=mask, cwd=tmp_path)
    line = one_error_line(proc.stderr)
    assert proc.returncode == EXIT_INPUT
    assert str(mask) in line and "No such file" in line


MASK_9x7 = "type: chessboard\nrows: 7\ncols: 9\nspacing_mm: 25.0\n"


def test_mask_rows_cols_not_matching_batch(tmp_path):
    """rows 7 cols 9 on 9x6 photos: every image fails (detection in 2 processes)."""
    mask = write_mask(tmp_path / "board_9x7.yaml", MASK_9x7)
    photos = GOOD[:3]
    out = tmp_path / "poses.json"
    proc = extrinsics(*photos, "--json", out, "--jobs", 2, mask=mask, cwd=tmp_path)
    assert proc.returncode == EXIT_PARTIAL, proc.stderr
    lines = error_lines(proc.stderr)
    assert len(lines) == len(photos)
    for line, photo in zip(lines, photos):
        assert_names_with_reason(line, photo, ["no chessboard 9x7"])
    data = json.loads(out.read_text())
    assert data["views"] == []
    assert [e["image"] for e in data["errors"]] == [str(p) for p in photos]


def test_mask_rows_cols_not_matching_single(tmp_path):
    mask = write_mask(tmp_path / "board_9x7.yaml", MASK_9x7)
    out = tmp_path / "pose.json"
    proc = extrinsics(GOOD[0], "--json", out, mask=mask, cwd=tmp_path)
    line = one_error_line(proc.stderr)
    assert proc.returncode == EXIT_DEGENERATE
    assert_names_with_reason(line, GOOD[0], ["no chessboard 9x7"])
    assert not out.exists()


# ---------------------------------------------------------------------------
# usage errors

@pytest.mark.parametrize("args, words", [
    pytest.param(["--mask", MASK], ["--mask", "IMAGE"], id="mask-without-images"),
    pytest.param(["--points", TESTS / "data" / "NCC_CD.DAT", GOOD[0]], ["--points", "images"],
                 id="points-with-image"),
    pytest.param(["--mask", MASK, GOOD[0], "--jobs", "0"], ["--jobs", "0"], id="jobs-0"),
    pytest.param(["--points", TESTS / "data" / "NCC_CD.DAT", "--overlay", "ov"], ["--overlay"],
                 id="overlay-with-points"),
])
def test_usage_errors(tmp_path, args, words):
    proc = run_cli("extrinsics", "--camera", CAMERA, *args, cwd=tmp_path)
    line = one_error_line(proc.stderr)
    assert proc.returncode == EXIT_USAGE, line
    for w in words:
        assert w in line, line
    assert proc.stdout == ""
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# outputs of the 13 good photos

@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    """All 13 photos with --json, --yaml, --overlay and --points-out, --jobs 1."""
    tmp = tmp_path_factory.mktemp("good")
    out = {"json": tmp / "poses.json", "yaml": tmp / "poses.yml", "overlay": tmp / "overlays",
           "points": tmp / "points"}
    proc = extrinsics(*GOOD, "--json", out["json"], "--yaml", out["yaml"], "--overlay", out["overlay"],
                      "--points-out", out["points"], cwd=tmp)
    assert proc.returncode == EXIT_OK, proc.stderr
    return tmp, proc, out, json.loads(out["json"].read_text())


def test_good_run_json_batch_format(good_run):
    _, proc, _, data = good_run
    assert proc.stderr == ""
    assert set(data) == {"views", "errors"}
    assert data["errors"] == []
    assert [v["image"] for v in data["views"]] == [str(p) for p in GOOD]
    for v in data["views"]:
        assert RESULT_KEYS <= set(v), RESULT_KEYS - set(v)
        assert set(v["camera_from_world"]) == {"rvec", "tvec"}
        assert set(v["euler_zyx_deg"]) == {"tilt", "swing", "spin"}
        assert v["n_points"] == N_CORNERS
        assert v["n_lines"] > 0
        assert v["method"] == "refined"
        T = np.array(v["world_from_camera"])
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        R_cw, _ = cv2.Rodrigues(np.array(v["camera_from_world"]["rvec"]))
        np.testing.assert_allclose(R_cw, T[:3, :3].T, atol=1e-9)
        np.testing.assert_allclose(v["camera_from_world"]["tvec"], -T[:3, :3].T @ T[:3, 3], atol=1e-6)
        assert np.array(v["camera_matrix"]).shape == (3, 3)
        # --fix-focal: the camera file's fx = 535.9 px; a good chessboard view reprojects to under 2 px
        assert v["focal_length"] == pytest.approx(535.91573396163199) and v["focal_length_mm"] is None
        assert 0 < v["rms_px"] < 2.0
        assert 200 < v["camera_from_world"]["tvec"][2] < 600  # the board is 0.3-0.4 m away


def test_good_run_wrote_lines_on_stdout(good_run):
    _, proc, out, _ = good_run
    stems = [p.stem for p in GOOD]
    expected = {out["json"], out["yaml"]} | {out["points"] / f"{s}.txt" for s in stems} | \
               {out["overlay"] / f"{s}.png" for s in stems}
    wrote = [line[len("wrote "):] for line in proc.stdout.splitlines() if line.startswith("wrote ")]
    assert sorted(wrote) == sorted(map(str, expected))
    assert "13 views solved, 0 failed" in proc.stdout


def test_good_run_yaml_opencv_filestorage(good_run):
    _, _, out, data = good_run
    fs = cv2.FileStorage(str(out["yaml"]), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    try:
        K = fs.getNode("camera_matrix").mat()
        assert K.shape == (3, 3)
        ref = cv2.FileStorage(str(CAMERA), cv2.FILE_STORAGE_READ)
        np.testing.assert_allclose(K, ref.getNode("camera_matrix").mat(), rtol=1e-12)
        dist = fs.getNode("distortion_coefficients").mat()
        np.testing.assert_allclose(dist.ravel(), ref.getNode("distortion_coefficients").mat().ravel(), rtol=1e-12)
        ref.release()
        views = fs.getNode("views")
        assert views.isSeq() and views.size() == len(data["views"]) == 13
        for i, v in enumerate(data["views"]):
            node = views.at(i)
            assert node.getNode("image").string() == v["image"]
            np.testing.assert_allclose(node.getNode("rvec").mat().ravel(), v["camera_from_world"]["rvec"],
                                       rtol=0, atol=1e-9)
            np.testing.assert_allclose(node.getNode("tvec").mat().ravel(), v["camera_from_world"]["tvec"],
                                       rtol=0, atol=1e-9)
            for key in ("focal_length", "sx", "rms_px"):
                assert node.getNode(key).real() == pytest.approx(v[key], abs=1e-9), key
            np.testing.assert_allclose(node.getNode("camera_matrix").mat(), v["camera_matrix"], atol=1e-9)
            assert int(node.getNode("n_points").real()) == N_CORNERS
    finally:
        fs.release()


def test_good_run_overlays(good_run):
    _, _, out, _ = good_run
    assert sorted(p.name for p in out["overlay"].iterdir()) == sorted(f"{p.stem}.png" for p in GOOD)
    for photo in GOOD:
        png = out["overlay"] / f"{photo.stem}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        picture = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        assert picture is not None, png
        source = cv2.imread(str(photo), cv2.IMREAD_UNCHANGED)
        assert picture.shape[:2] == source.shape[:2]
        assert picture.ndim == 3 and picture.shape[2] == 3 and picture.dtype == np.uint8
        # colour drawn on the grey photo: some pixels are not grey
        b, g, r = (picture[..., k].astype(int) for k in range(3))
        assert np.count_nonzero((abs(b - g) > 30) | (abs(g - r) > 30)) > 100


def _points_files(good_run):
    from calib.camera import load_camera
    from calib.io import load_points

    _, _, out, data = good_run
    assert sorted(p.name for p in out["points"].iterdir()) == sorted(f"{p.stem}.txt" for p in GOOD)
    camera = load_camera(CAMERA)
    for v in data["views"]:
        p_world, uv = load_points(out["points"] / f"{Path(v['image']).stem}.txt")
        yield v, p_world, uv, camera


def _pose_difference(view: dict, result) -> float:
    return max(np.abs(result.world_from_camera - np.array(view["world_from_camera"])).max(),
               np.abs(result.rvec - np.array(view["camera_from_world"]["rvec"])).max(),
               np.abs(result.tvec - np.array(view["camera_from_world"]["tvec"])).max())


def test_good_run_points_out(good_run):
    """Each view's points file reads back to its 54 correspondences, and solving it gives
    the JSON's pose (to 1e-9: the file keeps 17 significant digits)."""
    from calib import solve_extrinsics

    for v, p_world, uv, camera in _points_files(good_run):
        assert p_world.shape == (v["n_points"], 3) and uv.shape == (v["n_points"], 2)
        # the 9x6 board's corners, 25 mm apart, in the mask's plane z = 0
        assert set(np.unique(p_world[:, 0])) == {25.0 * k for k in range(9)}
        assert set(np.unique(p_world[:, 1])) == {25.0 * k for k in range(6)}
        assert np.all(p_world[:, 2] == 0)
        assert np.all((uv >= 0) & (uv < [640, 480]))
        result = solve_extrinsics(p_world, uv, camera, fix_focal=True, method="refined")
        assert _pose_difference(v, result) <= 1e-9, v["image"]
        assert result.rms_px == pytest.approx(v["rms_px"], abs=1e-9)


def test_json_to_stdout_is_json_only(good_run, tmp_path):
    """--json - with --yaml, --overlay and --points-out: stdout is the JSON alone, the "wrote"
    lines go to stderr; the numbers are those of the run with --json OUT (4 of its photos)."""
    _, _, _, data = good_run
    photos = GOOD[:4]
    yml, ov, pts = tmp_path / "poses.yml", tmp_path / "ov", tmp_path / "pts"
    proc = extrinsics(*photos, "--json", "-", "--yaml", yml, "--overlay", ov, "--points-out", pts, cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    # the whole of stdout, nothing else
    assert json.loads(proc.stdout) == {"views": data["views"][:len(photos)], "errors": []}
    wrote = proc.stderr.splitlines()
    assert all(line.startswith("wrote ") for line in wrote), proc.stderr
    expected = {yml} | {ov / f"{p.stem}.png" for p in photos} | {pts / f"{p.stem}.txt" for p in photos}
    assert sorted(line[len("wrote "):] for line in wrote) == sorted(map(str, expected))
    assert all(p.exists() for p in expected)
    assert not (tmp_path / "-").exists()


def test_single_image_plain_result(good_run, tmp_path):
    _, _, _, data = good_run
    out = tmp_path / "pose.json"
    proc = extrinsics(GOOD[0], "--json", out, cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert proc.stderr == ""
    assert f"wrote {out}" in proc.stdout.splitlines()
    d = json.loads(out.read_text())
    assert "views" not in d and "errors" not in d
    assert d["image"] == str(GOOD[0])
    assert RESULT_KEYS <= set(d)
    assert d == data["views"][0]

    proc = extrinsics(GOOD[0], "--json", "-", cwd=tmp_path)
    assert proc.returncode == EXIT_OK and proc.stderr == ""
    assert json.loads(proc.stdout) == d


def test_jobs_2_same_numbers_as_jobs_1(good_run, tmp_path):
    _, _, _, data = good_run
    out = tmp_path / "poses_jobs2.json"
    proc = extrinsics(*GOOD, "--json", out, "--jobs", 2, cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert json.loads(out.read_text()) == data  # exactly, not approximately


def test_no_tmp_files_anywhere(good_run):
    tmp, _, _, _ = good_run
    assert_no_tmp(tmp)
    assert_no_tmp(PHOTOS)


# ---------------------------------------------------------------------------
# cases that once failed

def _with_trailer(folder: Path, source: Path, name: str) -> Path:
    """A valid image file followed by 4 KiB of extra bytes after its end marker (as phones'
    "motion photos" or camera trailers append): OpenCV decodes it as the original."""
    p = folder / name
    p.write_bytes(source.read_bytes() + b"\0" * 4096)
    assert cv2.imread(str(p)) is not None
    return p


@pytest.mark.parametrize("kind", ["jpg", "png"])
def test_image_with_trailing_bytes_is_read(tmp_path, kind):
    source = GOOD[5]
    if kind == "png":
        source = tmp_path / "left06.png"
        assert cv2.imwrite(str(source), cv2.imread(str(GOOD[5])))
    path = _with_trailer(tmp_path, source, f"trailer.{kind}")
    proc = extrinsics(path, "--json", "-", cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert json.loads(proc.stdout)["n_points"] == N_CORNERS


def test_same_image_name_in_two_folders_loses_no_output(tmp_path):
    a = copy_good(tmp_path / "a", [GOOD[0]])[0]  # a/left01.jpg
    (tmp_path / "b").mkdir()
    b = tmp_path / "b" / GOOD[0].name  # b/left01.jpg, another photo (left02)
    shutil.copy(GOOD[1], b)
    ov, pts = tmp_path / "ov", tmp_path / "pts"
    proc = extrinsics(a, b, "--json", tmp_path / "poses.json", "--overlay", ov, "--points-out", pts, cwd=tmp_path)
    wrote = [line for line in proc.stdout.splitlines() if line.startswith("wrote ")]
    assert proc.returncode == EXIT_OK, proc.stderr
    assert len(set(wrote)) == len(wrote), wrote
    assert sorted(p.name for p in ov.iterdir()) == ["a__left01.png", "b__left01.png"]
    assert sorted(p.name for p in pts.iterdir()) == ["a__left01.txt", "b__left01.txt"]


# ---------------------------------------------------------------------------
# calib_synth.study throughput (structure only; no timing threshold)

def test_study_throughput_json_structure(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "throughput", "--repeat", "1", "--json", "-"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    data = json.loads(proc.stdout)  # stdout is the JSON alone (the table is on stderr)
    assert {"rows", "ratio"} <= set(data)
    assert [r["jobs"] for r in data["rows"]] == [1, 2]
    for r in data["rows"]:
        assert set(r) == {"jobs", "images", "seconds", "images_per_s"}
        assert r["images"] == len(GOOD)
        assert r["seconds"] > 0
        assert r["images_per_s"] == pytest.approx(r["images"] / r["seconds"])
    assert data["ratio"] == pytest.approx(data["rows"][1]["images_per_s"] / data["rows"][0]["images_per_s"])
    assert "images/s" in proc.stderr and "ratio" in proc.stderr
