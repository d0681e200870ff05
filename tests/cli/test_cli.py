"""End-to-end tests of the ``calib`` command line, run as a real subprocess.

Contract (calib/cli.py docstring, docs/cli.md): exit 0 ok, 2 usage, 3 bad input,
4 degenerate geometry; every error is exactly one line on stderr,
``calib: error: <input>: <problem>``, without a traceback, and no output file
(nor a ``.calib-*.tmp`` temporary) is left behind.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
NCC = TESTS / "data" / "NCC_CD.DAT"
CAMERA = REPO / "samples" / "camera_star1.yaml"

EXIT_OK, EXIT_USAGE, EXIT_INPUT, EXIT_DEGENERATE = 0, 2, 3, 4

#: Keys of the JSON result (docs/file-formats.md) of ``calib extrinsics`` (extra keys are allowed).
CONTRACT_KEYS = {"world_from_camera", "camera_from_world", "focal_length_mm", "sx", "euler_zyx_deg",
                 "camera_matrix", "rms_px", "n_points", "n_lines", "method", "uncertainty"}

#: Lines (1-based) of NCC_CD.DAT: two points on each of the planes z = 0 and z = 40, one on z = 20,
#: no three collinear and no four coplanar.
FIVE_POINT_LINES = (1, 28, 166, 212, 289)


def run_cli(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m calib.cli ARGS`` in ``cwd``."""
    return subprocess.run([sys.executable, "-m", "calib.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def ncc_lines() -> list[str]:
    return NCC.read_text().splitlines()


def ncc_array() -> np.ndarray:
    return np.loadtxt(NCC)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def camera_variant(tmp_path: Path, name: str, edit) -> Path:
    """A copy of the sample camera file, its mapping changed by ``edit(dict)``."""
    data = yaml.safe_load(CAMERA.read_text())
    edit(data)
    return write(tmp_path / name, yaml.safe_dump(data, sort_keys=False))


def camera_text_variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    """A copy of the sample camera file with one textual replacement."""
    text = CAMERA.read_text()
    assert old in text, f"sample camera file changed: {old!r} not found"
    return write(tmp_path / name, text.replace(old, new, 1))


def good_points(tmp_path: Path) -> Path:
    return write(tmp_path / "points.txt", NCC.read_text())


def good_camera(tmp_path: Path) -> Path:
    return write(tmp_path / "camera.yaml", CAMERA.read_text())


def replace_field(line: str, index: int, token: str) -> str:
    fields = line.split()
    fields[index] = token
    return " ".join(fields)


# ---------------------------------------------------------------------------
# Bad-input cases. Each builder returns (camera, points, extra_args, offending_file).

def case_points_missing(tmp_path):
    return good_camera(tmp_path), tmp_path / "missing_points.txt", [], tmp_path / "missing_points.txt"


def case_points_empty(tmp_path):
    p = write(tmp_path / "empty_points.txt", "")
    assert p.stat().st_size == 0
    return good_camera(tmp_path), p, [], p


def case_points_only_comments(tmp_path):
    p = write(tmp_path / "comments_only.txt", "# xw yw zw Xf Yf\n\n   # nothing but comments\n#\n")
    return good_camera(tmp_path), p, [], p


def case_points_wrong_columns(tmp_path):
    lines = ncc_lines()[:10]
    lines[6] = " ".join(lines[6].split()[:4])  # line 7 has 4 columns
    p = write(tmp_path / "bad_columns.txt", "\n".join(lines) + "\n")
    return good_camera(tmp_path), p, [], p


def case_points_nan(tmp_path):
    lines = ncc_lines()[:10]
    lines[3] = replace_field(lines[3], 1, "nan")  # line 4, yw
    p = write(tmp_path / "bad_nan.txt", "\n".join(lines) + "\n")
    return good_camera(tmp_path), p, [], p


def case_points_non_number(tmp_path):
    lines = ncc_lines()[:10]
    lines[4] = replace_field(lines[4], 3, "12x.5")  # line 5, Xf
    p = write(tmp_path / "bad_token.txt", "\n".join(lines) + "\n")
    return good_camera(tmp_path), p, [], p


def case_five_non_coplanar(tmp_path):
    lines = ncc_lines()
    chosen = [lines[i - 1] for i in FIVE_POINT_LINES]
    pts = np.array([[float(v) for v in line.split()[:3]] for line in chosen])
    # The premise of the case: the points span the three z planes and are in general position.
    assert set(pts[:, 2]) == {0.0, 20.0, 40.0}
    for quad in itertools.combinations(pts, 4):
        assert abs(np.linalg.det(np.c_[np.array(quad), np.ones(4)])) > 1e-6
    for a, b, c in itertools.combinations(pts, 3):
        assert np.linalg.norm(np.cross(b - a, c - a)) > 1e-6
    p = write(tmp_path / "five_points.txt", "\n".join(chosen) + "\n")
    return good_camera(tmp_path), p, [], p


def case_points_duplicate(tmp_path):
    lines = ncc_lines()[:20]
    lines.append(lines[2])  # line 3 repeated as line 21
    p = write(tmp_path / "duplicate_points.txt", "\n".join(lines) + "\n")
    return good_camera(tmp_path), p, [], p


def case_points_collinear(tmp_path):
    d = ncc_array()
    rows = [line for line, r in zip(ncc_lines(), d) if r[0] == 10.0 and r[2] == 0.0]  # the line x=10, z=0
    assert len(rows) >= 6
    p = write(tmp_path / "collinear_points.txt", "\n".join(rows) + "\n")
    return good_camera(tmp_path), p, [], p


def case_camera_missing(tmp_path):
    return tmp_path / "missing_camera.yaml", good_points(tmp_path), [], tmp_path / "missing_camera.yaml"


def case_camera_missing_key(tmp_path):
    c = camera_variant(tmp_path, "cam_missing_key.yaml", lambda d: d.pop("sensor_dx_mm"))
    return c, good_points(tmp_path), [], c


def case_camera_negative_pitch(tmp_path):
    c = camera_text_variant(tmp_path, "cam_negative_pitch.yaml", "sensor_dx_mm: 0.023", "sensor_dx_mm: -0.023")
    return c, good_points(tmp_path), [], c


def case_camera_unknown_key(tmp_path):
    c = camera_text_variant(tmp_path, "cam_unknown_key.yaml", "focal_mm:", "focal_lenght:")
    return c, good_points(tmp_path), [], c


def case_camera_not_mapping(tmp_path):
    c = write(tmp_path / "cam_not_mapping.yaml", "- model: tsai\n- ncx: 576\n- nfx: 576\n")
    return c, good_points(tmp_path), [], c


def case_camera_model_pinhole(tmp_path):
    c = camera_text_variant(tmp_path, "cam_pinhole.yaml", "model: tsai", "model: pinhole")
    return c, good_points(tmp_path), [], c


def case_fix_focal_without_focal(tmp_path):
    c = camera_variant(tmp_path, "cam_no_focal.yaml", lambda d: d.pop("focal_mm"))
    return c, good_points(tmp_path), ["--fix-focal"], c


def case_csv_bad_header(tmp_path):
    rows = ["x,y,z,u"] + [",".join(line.split()[:4]) for line in ncc_lines()[:10]]
    p = write(tmp_path / "bad_header.csv", "\n".join(rows) + "\n")
    return good_camera(tmp_path), p, [], p


BAD_INPUT_CASES = [
    pytest.param(case_points_missing, EXIT_INPUT, ["no such file"], id="points-missing"),
    pytest.param(case_points_empty, EXIT_INPUT, ["no points", "empty"], id="points-empty-0-bytes"),
    pytest.param(case_points_only_comments, EXIT_INPUT, ["no points", "only comments"], id="points-only-comments"),
    pytest.param(case_points_wrong_columns, EXIT_INPUT, ["line 7", "5 columns", "got 4"],
                 id="points-4-columns-on-line-7"),
    pytest.param(case_points_nan, EXIT_INPUT, ["line 4", "non-finite", "nan"], id="points-nan"),
    pytest.param(case_points_non_number, EXIT_INPUT, ["line 5", "'12x.5'", "not a number"],
                 id="points-non-number-token"),
    pytest.param(case_five_non_coplanar, EXIT_DEGENERATE, ["rank 7", "at least 6"],
                 id="points-5-non-coplanar"),
    pytest.param(case_points_duplicate, EXIT_INPUT, ["line 21", "duplicate", "also on line 3"],
                 id="points-duplicate-line"),
    pytest.param(case_points_collinear, EXIT_DEGENERATE, ["collinear"], id="points-collinear"),
    pytest.param(case_camera_missing, EXIT_INPUT, ["no such file"], id="camera-missing"),
    pytest.param(case_camera_missing_key, EXIT_INPUT, ["missing key", "sensor_dx_mm"],
                 id="camera-missing-sensor_dx_mm"),
    pytest.param(case_camera_negative_pitch, EXIT_INPUT, ["sensor_dx_mm", "> 0", "-0.023"],
                 id="camera-negative-pitch"),
    pytest.param(case_camera_unknown_key, EXIT_INPUT, ["unknown key", "focal_lenght"],
                 id="camera-unknown-key-typo"),
    pytest.param(case_camera_not_mapping, EXIT_INPUT, ["mapping"], id="camera-not-a-mapping"),
    pytest.param(case_camera_model_pinhole, EXIT_INPUT, ["model", "pinhole"], id="camera-model-pinhole"),
    pytest.param(case_fix_focal_without_focal, EXIT_INPUT, ["focal_mm"], id="fix-focal-without-focal_mm"),
    pytest.param(case_csv_bad_header, EXIT_INPUT, ["header", "missing v"], id="csv-header-without-v"),
]


def assert_one_error_line(stderr: str) -> str:
    """stderr is exactly one non-empty line starting with ``calib: error:``; return it."""
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, f"expected exactly one stderr line, got {len(lines)}:\n{stderr}"
    line = lines[0]
    assert line.strip(), "empty error line"
    assert line.startswith("calib: error: "), line
    assert stderr in (line, line + "\n"), repr(stderr)
    return line


@pytest.mark.parametrize("build, code, keywords", BAD_INPUT_CASES)
def test_bad_input(tmp_path, build, code, keywords):
    camera, points, extra, offending = build(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "result.json"

    proc = run_cli("extrinsics", "--camera", camera, "--points", points, *extra, "--json", out, cwd=tmp_path)

    line = assert_one_error_line(proc.stderr)
    assert proc.returncode == code, f"exit {proc.returncode}, expected {code}: {line}"
    assert offending.name in line, f"error does not name {offending.name}: {line}"
    for word in keywords:
        assert word.lower() in line.lower(), f"{word!r} not in: {line}"
    assert "wrote" not in proc.stdout
    assert not out.exists()
    assert list(out_dir.iterdir()) == [], "files left in the output folder"
    assert not list(tmp_path.glob(".calib-*.tmp"))


def test_usage_error_is_one_line_exit_2(tmp_path):
    proc = run_cli("extrinsics", "--camera", good_camera(tmp_path), cwd=tmp_path)
    line = assert_one_error_line(proc.stderr)
    assert proc.returncode == EXIT_USAGE
    assert "--points" in line


@pytest.mark.parametrize("args, hint", [
    (("extrinsics", "-o", "x.json"), "see calib extrinsics --help"),
    (("extrinsics", "--camera", "c.yaml", "--points", "p.txt", "--zzz"), "see calib extrinsics --help"),
    (("slit", "example", "--zzz"), "see calib slit example --help"),
    (("--bogus",), "see calib --help"),
    (("slit", "pose", "--zzz", "1"), "see calib slit pose --help"),
    (("extrinsics", "--method", "fast"), "see calib extrinsics --help"),
])
def test_usage_errors_name_the_help_of_the_command_given(tmp_path, args, hint):
    proc = run_cli(*args, cwd=tmp_path)
    line = assert_one_error_line(proc.stderr)
    assert proc.returncode == EXIT_USAGE and proc.stdout == ""
    assert line.endswith(f"({hint})"), line


def test_unwritable_output_is_one_line_error(tmp_path):
    out = tmp_path / "no_such_folder" / "result.json"
    proc = run_cli("extrinsics", "--camera", good_camera(tmp_path), "--points", good_points(tmp_path),
                   "--json", out, cwd=tmp_path)
    line = assert_one_error_line(proc.stderr)
    assert proc.returncode == EXIT_INPUT
    assert "result.json" in line and "does not exist" in line
    assert proc.stdout == ""  # checked before any work
    assert not out.exists()


# ---------------------------------------------------------------------------
# Good runs

@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    """``calib extrinsics`` on the sample camera and NCC_CD.DAT with ``--json OUT``."""
    tmp = tmp_path_factory.mktemp("good")
    out_dir = tmp / "out"
    out_dir.mkdir()
    out = out_dir / "pose.json"
    proc = run_cli("extrinsics", "--camera", good_camera(tmp), "--points", good_points(tmp), "--json", out,
                   cwd=tmp)
    return proc, out


def test_good_run_exit_0_and_wrote_message(good_run):
    proc, out = good_run
    assert proc.returncode == EXIT_OK, proc.stderr
    assert proc.stderr == ""
    assert f"wrote {out}" in proc.stdout.splitlines()
    assert out.exists()
    assert list(out.parent.iterdir()) == [out], "temporary files left next to the output"


def test_good_run_json_contract(good_run):
    proc, out = good_run
    assert proc.returncode == EXIT_OK, proc.stderr
    d = json.loads(out.read_text())
    assert CONTRACT_KEYS <= set(d), f"missing keys: {CONTRACT_KEYS - set(d)}"
    assert set(d["camera_from_world"]) == {"rvec", "tvec"}
    assert set(d["euler_zyx_deg"]) == {"tilt", "swing", "spin"}

    T = np.array(d["world_from_camera"], dtype=float)
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)

    rvec = np.array(d["camera_from_world"]["rvec"], dtype=float)
    tvec = np.array(d["camera_from_world"]["tvec"], dtype=float)
    assert rvec.shape == (3,) and tvec.shape == (3,)
    import cv2
    R_cw, _ = cv2.Rodrigues(rvec)
    np.testing.assert_allclose(R_cw, R.T, atol=1e-9)
    np.testing.assert_allclose(tvec, -R.T @ T[:3, 3], atol=1e-6)

    K = np.array(d["camera_matrix"], dtype=float)
    assert K.shape == (3, 3)
    np.testing.assert_allclose(K[2], [0, 0, 1])
    assert K[0, 2] == pytest.approx(262.0) and K[1, 2] == pytest.approx(212.0)

    # Willson's generating values are f = 70 mm, S_x = 1. The default method is refined; with
    # kappa1 ignored its maximum-likelihood f is 67.83 mm (the linear one 69.77).
    assert d["focal_length_mm"] == pytest.approx(67.83, abs=0.01)
    assert d["sx"] == pytest.approx(1.0, abs=1e-2)
    assert 0 < d["rms_px"] < 1.0
    assert d["n_points"] == 300
    assert d["n_lines"] == 1200  # refined starts from 4 lines per point (START_LINES_PER_POINT; all pairs: 44850)
    assert d["method"] == "refined"
    u = d["uncertainty"]
    assert len(u["rotation_deg"]) == 3 and len(u["position_mm"]) == 3 and u["focal_length"] > 0
    assert u["covariance"]["parameters"] == ["rx", "ry", "rz", "tx", "ty", "tz", "f"]
    assert all(isinstance(v, float) for v in d["euler_zyx_deg"].values())


def test_json_to_stdout_is_json_only(tmp_path, good_run):
    proc = run_cli("extrinsics", "--camera", good_camera(tmp_path), "--points", good_points(tmp_path),
                   "--json", "-", cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert proc.stderr == ""
    d = json.loads(proc.stdout)  # the whole of stdout, nothing else
    assert CONTRACT_KEYS <= set(d)
    assert not (tmp_path / "-").exists()
    assert not list(tmp_path.glob(".calib-*.tmp"))
    _, out = good_run
    assert_same_result(d, json.loads(out.read_text()), atol=1e-12)


def numeric_leaves(obj, prefix=""):
    """(path, value) for every number in a JSON tree."""
    if isinstance(obj, dict):
        for k in sorted(obj):
            yield from numeric_leaves(obj[k], f"{prefix}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from numeric_leaves(v, f"{prefix}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix, float(obj)


def assert_same_result(a: dict, b: dict, atol: float):
    assert set(a) == set(b)
    la, lb = dict(numeric_leaves(a)), dict(numeric_leaves(b))
    assert set(la) == set(lb)
    for key in la:
        assert abs(la[key] - lb[key]) <= atol, f"{key}: {la[key]!r} != {lb[key]!r}"
    assert a["method"] == b["method"]


def test_csv_with_id_column_matches_tsai_format(tmp_path, good_run):
    rows = ["id,x,y,z,u,v"] + [f"{i}," + ",".join(line.split()) for i, line in enumerate(ncc_lines(), 1)]
    csv_path = write(tmp_path / "points.csv", "\n".join(rows) + "\n")
    out = tmp_path / "pose_csv.json"
    proc = run_cli("extrinsics", "--camera", good_camera(tmp_path), "--points", csv_path, "--json", out,
                   cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    _, tsai_out = good_run
    assert_same_result(json.loads(out.read_text()), json.loads(tsai_out.read_text()), atol=1e-12)


def test_demo(tmp_path):
    proc = run_cli("demo", cwd=tmp_path)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "Willson generating values" in proc.stdout


def test_console_script(tmp_path):
    """The installed ``calib`` entry point (next to the interpreter) behaves like ``python -m calib.cli``."""
    bindir = Path(sys.executable).parent
    script = next((bindir / n for n in ("calib", "calib.exe") if (bindir / n).exists()), None)
    assert script is not None, f"no calib console script in {bindir}: install the project (pip install '.[test]')"
    version = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=120)
    assert version.returncode == EXIT_OK
    assert version.stdout.startswith("calib ")
    camera, points, _, offending = case_points_wrong_columns(tmp_path)
    out = tmp_path / "result.json"
    proc = subprocess.run([str(script), "extrinsics", "--camera", str(camera), "--points", str(points),
                           "--json", str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ})
    line = assert_one_error_line(proc.stderr)
    assert proc.returncode == EXIT_INPUT
    assert offending.name in line and "line 7" in line
    assert not out.exists()


def test_closed_stdout_pipe_gives_no_traceback():
    """`calib demo | head -1`: a reader that goes away must not cause a BrokenPipeError traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "calib.cli", "demo"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=REPO)
    proc.stdout.close()  # the reader is gone before calib writes anything
    stderr = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in stderr and stderr == ""
    assert proc.returncode == EXIT_OK
