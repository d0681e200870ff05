"""The hardened readers (calib/io/read.py) and strict JSON output (calib/io/strict_json.py): each
class of hostile input gives one InputError line with the number it is about (the cap, the byte
offset, the line), through the library and, for the cases of the issue, through the command line."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from calib import load_camera, load_mask
from calib.checks import NUMBER_LIMIT, brief, check_numbers
from calib.errors import DegenerateConfigurationError, InputError
from calib.io import load_points, load_robot_poses, strict_json
from calib.io.read import (
    MAX_DOCUMENT_BYTES,
    MAX_FILESTORAGE_BYTES,
    MAX_LINE_CHARS,
    MAX_NESTING,
    MAX_TABLE_BYTES,
    csv_fields,
    load_json,
    parse_yaml,
    read_bytes,
    read_text,
)
from calib.slit.files import load_measurements, load_path, load_pose_json, load_setup
from tests.badinput import EXIT_INPUT, check_clean_failure, run_calib

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
CAMERA = (SAMPLES / "ncc" / "camera.yaml").read_text()
SETUP = SAMPLES / "slit" / "fig6_setup.yaml"
MEASUREMENTS = (SAMPLES / "slit" / "fig6_measurements.csv").read_text()
LAUGHS = "a: &a [lol,lol,lol,lol,lol,lol,lol,lol,lol]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
POSE = {"ref_from_body": [[1.0, 0.0, 0.0, 1.2], [0.0, 1.0, 0.0, -0.7], [0.0, 0.0, 1.0, 0.4], [0.0, 0.0, 0.0, 1.0]]}


def _write(tmp_path, name, data) -> Path:
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    return p


def _error(func, *args) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError) as info:
            func(*args)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


# -- YAML ------------------------------------------------------------------------------------

def test_billion_laughs_under_model_is_refused_as_an_alias(tmp_path):
    assert len(LAUGHS + "model: *i\n") < 700
    msg = _error(load_camera, _write(tmp_path, "cam.yaml", LAUGHS + "model: *i\n"))
    assert msg.startswith(f"camera file {tmp_path / 'cam.yaml'}: ")
    assert "line 2: YAML aliases (*name) are not allowed" in msg


def test_one_alias_anywhere_is_refused_with_its_line():
    with pytest.raises(InputError, match=r"line 3: YAML aliases"):
        parse_yaml("a: &x 1\nb: 2\nc: *x\n")


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 1000, 100_000])
def test_deep_nesting_is_one_line(tmp_path, depth):
    msg = _error(load_camera, _write(tmp_path, "cam.yaml", "model: " + "[" * depth + "]" * depth + "\n"))
    assert f"nested deeper than {MAX_NESTING} levels" in msg and "line 1" in msg


def test_nesting_up_to_the_cap_is_read():
    assert parse_yaml("a: " + "[" * (MAX_NESTING - 1) + "1" + "]" * (MAX_NESTING - 1)) is not None


@pytest.mark.parametrize("value", ["!!int x", "!!float y", "!!timestamp 2020-13-45", "!!binary zz*"])
def test_a_bad_tag_is_one_line_with_its_line(tmp_path, value):
    msg = _error(load_camera, _write(tmp_path, "cam.yaml", CAMERA.replace("ncx: 576", f"ncx: {value}")))
    assert ": line 3: " in msg, msg


def test_a_python_tag_is_refused():
    with pytest.raises(InputError, match="line 1"):
        parse_yaml("a: !!python/object/apply:os.system [ls]\n")


@pytest.mark.parametrize("text, shown", [("-9223372036854775809", "-9.22337e+18"), ("1e308", "1e+308"),
                                         ("1000000000001", "1e+12")])
def test_numbers_out_of_range_are_refused_in_yaml(tmp_path, text, shown):
    mask = f"type: aruco\nrows: 2\ncols: 2\nmarker_mm: {text}\nseparation_mm: 5\ndictionary: DICT_4X4_50\n"
    msg = _error(load_mask, _write(tmp_path, "mask.yaml", mask))
    assert f"line 4: `marker_mm`: the number {shown} is out of range (|value| <= 1e+12)" in msg


def test_the_number_limit_itself_is_read():
    assert parse_yaml(f"a: {NUMBER_LIMIT:.0f}\nb: -1e12\n") == {"a": 10 ** 12, "b": -1e12}


@pytest.mark.parametrize("text", ["1e400", ".inf", "-.inf", ".nan"])
def test_non_finite_yaml_numbers_are_refused(text):
    with pytest.raises(InputError, match="line 1: `a`: non-finite number"):
        parse_yaml(f"a: {text}\n")


def test_a_huge_integer_is_refused_by_its_digit_count():
    with pytest.raises(InputError, match="line 1: `a`: an integer of 5000 digits is out of range"):
        parse_yaml("a: " + "9" * 5000)


def test_mapping_keys_are_text():
    assert parse_yaml("1: a\n~: b\n2.5: c\n") == {"1": "a", "None": "b", "2.5": "c"}


def test_yaml_errors_do_not_quote_the_file(tmp_path):
    secret = "s3cr3t-" * 20
    msg = _error(load_setup, _write(tmp_path, "setup.yaml", f"sensors: [{secret}\n  : : ]\n"))
    assert "s3cr3t" not in msg and "not valid YAML at line" in msg


# -- sizes, lines, encodings ------------------------------------------------------------------

def test_a_document_over_the_size_cap_names_the_limit(tmp_path):
    assert MAX_DOCUMENT_BYTES == 262_144
    p = _write(tmp_path, "mask.yaml", "type: circles\nrows: 10\ncols: 10\nspacing_mm: 20\ndescription: "
               + "x" * 2_000_000 + "\n")
    msg = _error(load_mask, p)
    assert f"the file is {p.stat().st_size:,} bytes, over the limit of 262,144 bytes" in msg


def test_a_filestorage_camera_over_its_cap_names_the_limit(tmp_path):
    assert MAX_FILESTORAGE_BYTES == 4 * 1024 * 1024 and MAX_TABLE_BYTES == 256 * 1024 * 1024
    p = _write(tmp_path, "cam.yml", "%YAML:1.0\n---\nx: [" + "1, " * 1_500_000 + "1]\n")
    msg = _error(load_camera, p)
    assert msg.endswith(f"the file is {p.stat().st_size:,} bytes, over the limit of 4,194,304 bytes")
    p = _write(tmp_path, "cam.yaml", "model: tsai\nname: [" + "1, " * 100_000 + "1]\n")
    assert _error(load_camera, p).endswith("over the limit of 262,144 bytes for a YAML camera file")


def test_a_fifo_over_the_cap_is_refused_without_its_size(tmp_path):
    with pytest.raises(InputError, match="over the limit of 10 bytes"):
        read_bytes("/dev/zero", "zeros", 10)


def test_the_size_cap_itself_is_read(tmp_path):
    p = _write(tmp_path, "a.json", json.dumps(POSE).ljust(MAX_DOCUMENT_BYTES))
    assert load_json(p, "pose") == POSE


@pytest.mark.parametrize("reader, name, text", [
    (load_camera, "camera.yaml", CAMERA), (load_setup, "setup.yaml", SETUP.read_text()),
    (load_pose_json, "pose.json", json.dumps(POSE, indent=2)), (load_points, "points.csv", "x,y,z,u,v\n1,2,3,4,5\n"),
    (load_robot_poses, "poses.csv", "image,x,y,z,qx,qy,qz,qw\na,0,0,0,0,0,0,1\n"),
    (load_path, "path.csv", "x,y,z\n1,2,3\n")])
def test_a_non_utf8_byte_is_reported_with_its_byte_offset(tmp_path, reader, name, text):
    data = text.encode()
    at = data.index(b"\n", len(data) // 2) + 1
    p = _write(tmp_path, name, data[:at] + b"\xff" + data[at:])
    msg = _error(reader, p)
    line = data[:at].count(b"\n") + 1
    assert msg == f"{name.split('.')[0].replace('poses', 'robot poses').replace('path', 'path file')} {p}: " \
                  f"not UTF-8 text: byte 0xff at byte offset {at} (line {line})" or \
        msg.endswith(f"not UTF-8 text: byte 0xff at byte offset {at} (line {line})"), msg


def test_measurements_with_a_bad_byte_name_the_offset(tmp_path):
    p = _write(tmp_path, "m.csv", MEASUREMENTS.encode() + b"# \xc3\n")
    msg = _error(load_measurements, p, load_setup(SETUP))
    assert msg.endswith(f"byte 0xc3 at byte offset {len(MEASUREMENTS) + 2} (line 6)")


def test_a_byte_order_mark_is_allowed(tmp_path):
    p = _write(tmp_path, "points.csv", b"\xef\xbb\xbfx,y,z,u,v\n1,2,3,4,5\n")
    assert load_points(p)[0].tolist() == [[1.0, 2.0, 3.0]]


@pytest.mark.parametrize("reader, name, head", [
    (load_points, "points.csv", "x,y,z,u,v\n1,2,3,4,"),
    (load_robot_poses, "poses.csv", "image,x,y,z,qx,qy,qz,qw\na,0,0,0,0,0,0,"),
    (load_path, "path.csv", "x,y,z\n1,2,")])
def test_a_field_over_the_csv_limit_is_one_line(tmp_path, reader, name, head):
    assert MAX_LINE_CHARS == 65_536 < 131_072  # the csv module's field limit is never reached
    p = _write(tmp_path, name, head + "1" * 140_000 + "\n")
    n = len(head.splitlines()[-1]) + 140_000
    assert _error(reader, p).endswith(f"line 2 is {n:,} characters long, over the limit of 65,536")


def test_a_line_at_the_limit_is_read(tmp_path):
    p = _write(tmp_path, "t.csv", "x,y,z\n1,2," + "3".rjust(MAX_LINE_CHARS - 4) + "\n")
    assert len(read_text(p, "t").splitlines()[1]) == MAX_LINE_CHARS


def test_csv_errors_are_input_errors():
    assert csv_fields('a,"b,c",d', 1) == ["a", "b,c", "d"]


# -- numbers ---------------------------------------------------------------------------------

@pytest.mark.parametrize("text", ["1e308", "-1e308", "1.5e12"])
def test_csv_numbers_out_of_range(text):
    with pytest.raises(InputError, match=rf"line 7: {text} is out of range \(\|value\| <= 1e\+12\)"):
        check_numbers(["1", text], 7)


def test_csv_numbers_with_underscores_are_not_numbers():
    with pytest.raises(InputError, match="'1_000' is not a number"):
        check_numbers(["1_000"], 2)


def test_slit_measurement_minus_1e308_is_refused_before_any_arithmetic(tmp_path):
    p = _write(tmp_path, "m.csv", MEASUREMENTS.replace("199.801278", "-1e308"))
    msg = _error(load_measurements, p, load_setup(SETUP))
    assert msg.endswith("line 2: -1e308 is out of range (|value| <= 1e+12)")


def test_pose_json_numbers(tmp_path):
    big = json.dumps(POSE).replace("[[1.0,", "[[" + "9" * 5000 + ",", 1)
    assert "an integer of 5000 digits is out of range" in _error(load_pose_json, _write(tmp_path, "p.json", big))
    p308 = json.dumps(POSE).replace("[[1.0,", "[[1e308,", 1)
    assert _error(load_pose_json, _write(tmp_path, "q.json", p308)).endswith(
        "the number 1e+308 is out of range (|value| <= 1e+12)")
    nan = json.dumps(POSE).replace("[[1.0,", "[[NaN,", 1)
    assert "NaN is not a number" in _error(load_pose_json, _write(tmp_path, "r.json", nan))
    deep = '{"ref_from_body": ' + "[" * 1000 + "]" * 1000 + "}"
    assert f"nested deeper than {MAX_NESTING} levels" in _error(load_pose_json, _write(tmp_path, "s.json", deep))


def test_setup_and_poses_with_1e308(tmp_path):
    setup = SETUP.read_text().replace("plane: [0, 1, 0, -100]", "plane: [0, 1e308, 0, -100]")
    assert "line 6: the number 1e+308 is out of range" in _error(load_setup, _write(tmp_path, "s.yaml", setup))
    poses = _write(tmp_path, "poses.csv", "image,x,y,z,qx,qy,qz,qw\na,0,0,0,1e308,0,0,1\n")
    assert _error(load_robot_poses, poses).endswith("line 2: 1e308 is out of range (|value| <= 1e+12)")


# -- what messages show ------------------------------------------------------------------------

def test_brief_cuts_at_40_characters_and_escapes():
    assert brief("x" * 50) == "'" + "x" * 40 + "...'"
    assert brief("short") == "'short'"
    assert brief("a\x1b[2Jb") == "'a\\x1b[2Jb'"
    assert len(brief(list(range(100)))) == 43


def test_an_unknown_key_is_cut_at_40_characters(tmp_path):
    shadow = "_apt:*:20228:0:99999:7:::" * 10
    msg = _error(load_setup, _write(tmp_path, "setup.yaml", f"{shadow}: 1\nsensors: []\n"))
    assert "unknown key '_apt:*:20228:0:99999:7:::_apt:*:20228:0:...'" in msg and len(msg) < 200 + len(str(tmp_path))


def test_errors_are_one_line_even_when_an_array_is_printed():
    err = DegenerateConfigurationError("a\n  b   c")
    assert str(err) == "a b   c"
    assert str(InputError("[1.,  2.]")) == "[1.,  2.]"


# -- strict JSON -----------------------------------------------------------------------------

def test_strict_json_writes_null_with_a_warning():
    data = {"a": 1.0, "b": [np.float64("nan"), 2.0], "c": {"d": math.inf}, "warnings": ["w"]}
    text = strict_json.dumps(data)
    out = json.loads(text, parse_constant=lambda c: pytest.fail(c))
    assert out["b"] == [None, 2.0] and out["c"]["d"] is None and out["a"] == 1.0
    assert out["warnings"] == ["w", "not a finite number, written as null: b[0], c.d"]
    assert data["warnings"] == ["w"]  # the result itself is left alone


def test_strict_json_without_non_finite_numbers_is_plain_json():
    data = {"a": [1, 2.5, True, None, "x"], "n": np.int64(3)}
    assert json.loads(strict_json.dumps(data)) == {"a": [1, 2.5, True, None, "x"], "n": 3}


def test_every_json_dump_in_calib_is_strict():
    root = Path(__file__).resolve().parents[2] / "calib"
    for path in root.rglob("*.py"):
        for no, line in enumerate(path.read_text().splitlines(), start=1):
            if re.search(r"(?<![\w.])json\.dumps?\(", line):
                assert "allow_nan=False" in line, f"{path}:{no}: {line.strip()}"


# -- through the command line -------------------------------------------------------------------

def test_cli_slit_measurement_minus_1e308(tmp_path):
    m = _write(tmp_path, "m.csv", MEASUREMENTS.replace("199.801278", "-1e308"))
    out = tmp_path / "pose.json"
    check_clean_failure(["slit", "pose", "--setup", SETUP, "--measurements", m, "--json", out], cwd=tmp_path,
                        code=EXIT_INPUT, names=m, problem=r"line 2: -1e308 is out of range \(\|value\| <= 1e\+12\)",
                        inputs=[m], outputs=[out])


def test_cli_billion_laughs_and_deep_nesting(tmp_path):
    for name, text, problem in (("laughs.yaml", LAUGHS + "model: *i\n", "YAML aliases"),
                                ("deep.yaml", "model: " + "[" * 1000 + "]" * 1000 + "\n", "nested deeper than 64")):
        cam = _write(tmp_path, name, text)
        check_clean_failure(["extrinsics", "--camera", cam, "--points", SAMPLES / "ncc" / "points.txt"],
                            cwd=tmp_path, code=EXIT_INPUT, names=cam, problem=problem, inputs=[cam], timeout=60)


def test_cli_json_output_of_a_pose_is_strict(tmp_path):
    proc = run_calib("slit", "pose", "--setup", SETUP, "--measurements", SAMPLES / "slit" / "fig6_measurements.csv",
                     "--json", "-", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    json.loads(proc.stdout[proc.stdout.index("{"):], parse_constant=lambda c: pytest.fail(c))
