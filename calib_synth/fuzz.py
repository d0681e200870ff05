"""A seeded mutational fuzzer of calib's input readers (the test ``tests/io/test_fuzz.py`` and
the study ``python -m calib_synth.study fuzz``).

Each *target* is one reader with a valid seed file: the camera file (``model: tsai``,
``model: opencv``, OpenCV FileStorage YAML and XML), the mask (every type), the points file
(Tsai's text and CSV), the robot poses (quaternion, Euler, matrix), the slit setup (planes,
calibration), measurements, path and pose JSON. A *case* is a seed mutated by one to three
seeded mutations (:data:`MUTATIONS`): byte flips, truncation, huge and non-finite numbers,
deep nesting, YAML aliases and tags, bad encodings, long lines and fields, lines removed or
repeated, values of the wrong type.

:func:`run_case` runs one case in this process and classifies it (:data:`OUTCOMES`):

- ``clean``: a :class:`calib.errors.CalibrationError` of one short line that names the file and
  shows no long piece of it;
- ``ok``: a valid result (finite numbers; the slit pose's JSON strict);
- ``traceback``: any other exception, or an error of several lines or that echoes the file;
- ``warning``: a Python warning (numpy's RuntimeWarning included);
- ``hang``: over the time bound (a SIGALRM stops it);
- ``changed``: the input file changed;
- ``bad-json``: a JSON output with NaN or Infinity.

:func:`run_cli_case` runs a case as ``calib ...`` in a fresh process with the contract of
tests/badinput.py (one ``calib: error:`` line and exit 3 or 4, or exit 0 with strict JSON).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: The outcomes of a case; all but ``clean`` and ``ok`` are failures.
OUTCOMES = ("clean", "ok", "traceback", "warning", "hang", "changed", "bad-json")
#: Seconds after which a case counts as a hang.
HANG_S = 20.0

_CAMERA_TSAI = ("model: tsai\nncx: 576\nnfx: 576\nsensor_dx_mm: 0.023\nsensor_dy_mm: 0.023\nsx: 1.0\ncx: 262.0\n"
                "cy: 212.0\nfocal_mm: 70.0\nkappa1: -0.0006\n")
_CAMERA_OPENCV = ("model: opencv\ncamera_matrix: [[3000.0, 0, 640.5], [0, 3000.0, 480.5], [0, 0, 1]]\n"
                  "dist_coeffs: [-0.1, 0.01, 0, 0, 0]\npixel_size_mm: 0.005\nimage_size: [1280, 960]\n")
_CAMERA_FS = ("%YAML:1.0\n---\nimage_width: 1280\nimage_height: 960\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
              "   cols: 3\n   dt: d\n   data: [ 3000., 0., 640.5, 0., 3000., 480.5, 0., 0., 1. ]\n"
              "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
              "   data: [ -0.1, 0.01, 0., 0., 0. ]\npixel_size_mm: 0.005\n")
_CAMERA_XML = ('<?xml version="1.0"?>\n<opencv_storage>\n<camera_matrix type_id="opencv-matrix">\n  <rows>3</rows>\n'
               "  <cols>3</cols>\n  <dt>d</dt>\n  <data>3000. 0. 640.5 0. 3000. 480.5 0. 0. 1.</data></camera_matrix>\n"
               "</opencv_storage>\n")
_FRAME = "world_from_mask: [[1, 0, 0, 10], [0, -1, 0, 190], [0, 0, -1, 0], [0, 0, 0, 1]]\n"
_MASKS = {
    "circles": "type: circles\nrows: 10\ncols: 10\nspacing_mm: 20.0\norigin_dot: true\n" + _FRAME
               + "shots:\n  z00.png: [0, 0, 0]\n  z20.png: [0, 0, 20.0]\n",
    "acircles": "type: acircles\nrows: 11\ncols: 4\nspacing_mm: 10\n",
    "chessboard": "type: chessboard\nrows: 7\ncols: 9\nspacing_mm: 25.0\n" + _FRAME,
    "charuco": "type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\ndictionary: DICT_6X6_250\n",
    "aruco": "type: aruco\nrows: 2\ncols: 3\nmarker_mm: 40\nseparation_mm: 10\ndictionary: DICT_4X4_50\n"
             "first_id: 0\n",
    "apriltag": "type: apriltag\nrows: 2\ncols: 2\nmarker_mm: 50\nseparation_mm: 12.5\n"
                "dictionary: DICT_APRILTAG_36h11\nids: [3, 4, 5, 6]\n",
}
_POINTS_TEXT = "# xw yw zw Xf Yf\n" + "".join(
    f"{x} {y} {z} {100 + 3.1 * x + 0.2 * y:.6f} {90 + 2.9 * y - 0.1 * z:.6f}\n"
    for x, y, z in ((10, 10, 0), (30, 10, 0), (10, 50, 20), (70, 30, 40), (50, 90, 0), (90, 70, 20), (30, 70, 40)))
_POINTS_CSV = "id,x,y,z,u,v\n" + "".join(
    f"p{i},{x},{y},{z},{100 + 3.1 * x:.4f},{90 + 2.9 * y:.4f}\n"
    for i, (x, y, z) in enumerate(((10, 10, 0), (30, 10, 0), (10, 50, 20), (70, 30, 40), (50, 90, 0), (90, 70, 20))))
_POSES_QUAT = ("image,x,y,z,qx,qy,qz,qw\nz00.png,100.0,20.0,500.0,0,0,0,1\n"
               "z20.png,110.5,-20.0,480.0,0.0871557,0,0,0.9961947\nz40.png,90.0,0.0,510.0,0,0.1305262,0,0.9914449\n")
_POSES_EULER = "image,x,y,z,a,b,c\nz00,100,20,500,0,0,0\nz20,110.5,-20,480,10,0,5\nz40,90,0,510,0,15,-3\n"
_POSES_MATRIX = ("image," + ",".join(f"m{i}{j}" for i in range(4) for j in range(4)) + "\n"
                 "z00,1,0,0,100,0,1,0,20,0,0,1,500,0,0,0,1\nz20,0,-1,0,10,1,0,0,20,0,0,1,480,0,0,0,1\n")


def samples_dir() -> Path:
    """The bundled samples/ folder of this checkout (the seeds and the other inputs of the cases)."""
    return Path(__file__).resolve().parents[1] / "samples"


@dataclass(frozen=True)
class Target:
    """One reader and its seed: ``name``, the file's name, the seed text, and ``kind`` (which
    reader, :func:`_read`); ``form`` is the family of mutations that fit (yaml, json, csv, text)."""

    name: str
    filename: str
    seed: str
    kind: str
    form: str


def targets() -> list:
    """Every input reader of calib with a valid seed (see the module docstring)."""
    s = samples_dir() / "slit"
    setup = (s / "fig6_setup.yaml").read_text(encoding="utf-8")
    pose = {"setup": "setup.yaml", "ref_from_body": [[0.9998644508, -0.0140076753, -0.0086524597, 1.2],
                                                     [0.0139616477, 0.9998881797, -0.0053572891, -0.7],
                                                     [0.0087265354, 0.0052357604, 0.9999482159, 0.4],
                                                     [0.0, 0.0, 0.0, 1.0]]}
    out = [Target("camera-tsai", "camera.yaml", _CAMERA_TSAI, "camera", "yaml"),
           Target("camera-opencv", "camera.yaml", _CAMERA_OPENCV, "camera", "yaml"),
           Target("camera-filestorage", "camera.yml", _CAMERA_FS, "camera", "yaml"),
           Target("camera-xml", "camera.xml", _CAMERA_XML, "camera", "text")]
    out += [Target(f"mask-{k}", "mask.yaml", v, "mask", "yaml") for k, v in _MASKS.items()]
    out += [Target("points-tsai", "points.txt", _POINTS_TEXT, "points", "text"),
            Target("points-csv", "points.csv", _POINTS_CSV, "points", "csv"),
            Target("robot-quaternion", "poses.csv", _POSES_QUAT, "robot", "csv"),
            Target("robot-euler", "poses.csv", _POSES_EULER, "robot", "csv"),
            Target("robot-matrix", "poses.csv", _POSES_MATRIX, "robot", "csv"),
            Target("slit-setup", "setup.yaml", setup, "setup", "yaml"),
            Target("slit-setup-calibration", "setup.yaml", (s / "car_setup.yaml").read_text(encoding="utf-8"),
                   "setup", "yaml"),
            Target("slit-measurements", "measurements.csv", (s / "fig6_measurements.csv").read_text(encoding="utf-8"),
                   "measurements", "csv"),
            Target("slit-measurements-yz", "measurements.csv",
                   (s / "car_measurements_yz.csv").read_text(encoding="utf-8"), "measurements-yz", "csv"),
            Target("slit-path", "path.csv", (s / "fig6_path.csv").read_text(encoding="utf-8"), "path", "csv"),
            Target("slit-pose", "pose.json", json.dumps(pose, indent=2) + "\n", "pose", "json")]
    return out


# -- mutations -------------------------------------------------------------------------------

_HUGE = ("1e308", "-1e308", "1e400", "-1e400", "-9223372036854775809", "18446744073709551616", "9" * 5000,
         "nan", ".nan", "inf", "-.inf", "Infinity", "NaN", "1e12", "1.0000001e12", "4.9e-324", "-0", "0", "1_000",
         "0x7fffffffffffffff", "1e-400")
_TAGS = ("!!int x", "!!float y", "!!binary zz*", "!!timestamp 2020-13-45", "!!python/object:os.system ls",
         "!!set {a, b}", "!!omap [a: 1, a: 2]", "!!str", "!<tag:yaml.org,2002:int> 1.5", "!local 3", "!!null x",
         "!!bool maybe", "!!map [1, 2]", "!!seq {a: 1}")
_VALUES = ("~", "null", "[]", "{}", "[1, 2]", "{a: 1}", "true", "''", '"x"', "[[1, [2, [3]]]]", "- a", "? x",
           "-", ": x", "\t1", "|\n  text", "'unterminated", "[1, 2", "{a: 1", "<<: {a: 1}")
_BAD_BYTES = (b"\xff", b"\xc3", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\x00", b"\xef\xbb\xbf", b"\xc0\xaf",
              b"\x1b[2J", b"\r", b"\x85", b"\xe2\x80\xa8")
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _flip(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        if b:
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[:rng.randrange(len(data) + 1)]


def _insert(data: bytes, payload: bytes, rng: random.Random) -> bytes:
    at = rng.randrange(len(data) + 1)
    return data[:at] + payload + data[at:]


def _huge_number(data: bytes, rng: random.Random) -> bytes:
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return _insert(data, rng.choice(_HUGE).encode(), rng)
    a, b = rng.choice(spans)
    return data[:a] + rng.choice(_HUGE).encode() + data[b:]


def _value(data: bytes, rng: random.Random) -> bytes:
    """Replace a number or a word by a value of another type, a tag, or broken syntax."""
    spans = [m.span() for m in re.finditer(rb"[-\w.]+", data)]
    pool = _VALUES + _TAGS
    if not spans:
        return _insert(data, rng.choice(pool).encode(), rng)
    a, b = rng.choice(spans)
    return data[:a] + rng.choice(pool).encode() + data[b:]


def _nesting(data: bytes, rng: random.Random) -> bytes:
    k = rng.choice((70, 1000, 5000, 100000))
    kind = rng.choice(("[]", "{}", "block"))
    if kind == "block":
        payload = b"".join(b"  " * i + b"k:\n" for i in range(min(k, 3000))) + b"  " * min(k, 3000) + b"1\n"
        return data + b"\nnest:\n" + payload
    o, c = kind.encode()[:1], kind.encode()[1:]
    inner = o * k + c * k if kind == "[]" else b'{"a":' * k + b"1" + b"}" * k
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return _insert(data, inner, rng)
    a, b = rng.choice(spans)
    return data[:a] + inner + data[b:]


def _aliases(data: bytes, rng: random.Random) -> bytes:
    laughs = b'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + b"".join(
        f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n".encode() for p, c in zip("abcdefgh", "bcdefghi"))
    key = rng.choice((b"model", b"type", b"sensors", b"rows", b"camera_matrix", b"ref_from_body", b"x"))
    choice = rng.randrange(3)
    if choice == 0:
        return laughs + key + b": *i\n" + data
    if choice == 1:
        return data + b"\n" + laughs + key + b": *i\n"
    return _insert(data, b"&x 1 *x *undefined ", rng)


def _encoding(data: bytes, rng: random.Random) -> bytes:
    choice = rng.randrange(4)
    if choice == 0:
        return _insert(data, rng.choice(_BAD_BYTES), rng)
    if choice == 1:
        return data.decode("utf-8", "replace").encode("utf-16")
    if choice == 2:
        return data.decode("utf-8", "replace").replace("e", "\xe9").encode("latin-1", "replace")
    return _insert(data, "\u202e\u0301\U0001F600\ufeff".encode(), rng)


def _long(data: bytes, rng: random.Random) -> bytes:
    n = rng.choice((70_000, 140_000, 300_000, 2_000_000))
    unit = rng.choice((b"x", b"1", b"1,", b"1, ", b'"', b" ", b"#"))
    payload = (unit * (n // len(unit)))[:n]
    if rng.random() < 0.5:
        at = data.find(b"\n", rng.randrange(len(data) + 1))
        at = len(data) if at < 0 else at
        return data[:at] + b"," + payload + data[at:]
    return _insert(data, payload, rng)


def _lines(data: bytes, rng: random.Random) -> bytes:
    lines = data.split(b"\n")
    i = rng.randrange(len(lines))
    choice = rng.randrange(4)
    if choice == 0:
        del lines[i]
    elif choice == 1:
        lines.insert(i, lines[rng.randrange(len(lines))])
    elif choice == 2:
        lines *= rng.choice((2, 50)) if len(data) < 100_000 else 2
    else:
        lines[i] = lines[i] * rng.randint(2, 5)
    return b"\n".join(lines)


#: The mutations, by name.
MUTATIONS = {"flip": _flip, "truncate": _truncate, "huge-number": _huge_number, "value": _value,
             "nesting": _nesting, "aliases": _aliases, "encoding": _encoding, "long": _long, "lines": _lines}


def mutate(seed: bytes, rng: random.Random) -> tuple[bytes, list]:
    """``seed`` after one to three random mutations, and their names."""
    data, names = seed, []
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        name = rng.choice(tuple(MUTATIONS))
        data = MUTATIONS[name](data, rng)
        names.append(name)
    return data, names


# -- running ---------------------------------------------------------------------------------

class _Hang(Exception):
    pass


@contextlib.contextmanager
def _alarm(seconds: float):
    """Raise :class:`_Hang` in this (main) thread after ``seconds``."""
    def handler(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _strict_loads(text: str):
    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _finite(*arrays) -> bool:
    return all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays)


def _read(kind: str, path: str, folder: Path):
    """Run the reader ``kind`` on ``path`` (and what consumes its result); True when the result is
    valid, else a str saying why not; the JSON written, if any, as second item."""
    import calib
    from calib.io import load_points, load_robot_poses, strict_json
    from calib.slit import files as slit_files

    if kind == "camera":
        cam = calib.load_camera(path)  # a tsai camera without focal_mm has no matrix until f is estimated
        return _finite(cam.cx, cam.cy, cam.dx_mm, *(cam.camera_matrix() if cam.focal_mm else ())), None
    if kind == "mask":
        mask = calib.load_mask(path)
        return _finite(mask.points_mask()), None
    if kind == "points":
        p, uv = load_points(path)
        return _finite(p, uv) and len(p) == len(uv) > 0, None
    if kind == "robot":
        poses = load_robot_poses(path)
        return _finite(*poses.values()), None
    if kind == "setup":
        setup = slit_files.load_setup(path)
        return _finite(setup.planes, setup.lines), None
    if kind in ("measurements", "measurements-yz"):
        sample = "fig6_setup.yaml" if kind == "measurements" else "car_setup.yaml"
        setup = slit_files.load_setup(samples_dir() / "slit" / sample)
        points = slit_files.load_measurements(path, setup)
        pose = setup.estimate(points, "refined")
        text = strict_json.dumps(pose.to_dict())
        return _finite(points, pose.ref_from_body), text
    if kind == "path":
        points, header, rows = slit_files.load_path(path)
        return _finite(points) and len(points) == len(rows), None
    if kind == "pose":
        T = slit_files.load_pose_json(path)
        return _finite(T), None
    raise ValueError(f"unknown reader {kind!r}")


def _echoes(message: str, data: bytes) -> bool:
    """Whether ``message`` shows over 60 characters in a row of the file ``data``."""
    text = data.decode("utf-8", "replace")
    return any(message[i:i + 61] in text for i in range(0, max(len(message) - 60, 0), 20))


def run_case(target: Target, data: bytes, folder: Path, hang_s: float = HANG_S) -> dict:
    """Run ``target``'s reader on ``data`` (written to ``folder / target.filename``) and classify
    the outcome (:data:`OUTCOMES`); returns {outcome, seconds, detail}."""
    from calib.errors import CalibrationError

    path = folder / target.filename
    path.write_bytes(data)
    digest = hashlib.sha256(data).hexdigest()
    outcome, detail, text = "ok", "", None
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with _alarm(hang_s):
                try:
                    valid, text = _read(target.kind, str(path), folder)
                finally:
                    seconds = time.perf_counter() - t0
            if valid is not True:
                outcome, detail = "traceback", f"invalid result accepted: {valid}"
        except _Hang:
            outcome, detail = "hang", f"over {hang_s:g} s"
        except CalibrationError as exc:
            msg = str(exc)
            outcome, detail = "clean", msg
            if "\n" in msg or len(msg) > 1000 + len(str(path)) or str(path) not in msg or _echoes(msg, data):
                outcome = "traceback"
        except Exception as exc:  # noqa: BLE001 -- any other exception is the failure being looked for
            outcome, detail = "traceback", f"{type(exc).__name__}: {str(exc)[:200]}"
    if outcome == "hang":
        seconds = time.perf_counter() - t0
    if caught and outcome not in ("hang", "traceback"):
        outcome, detail = "warning", f"{caught[0].category.__name__}: {str(caught[0].message)[:200]}"
    if text is not None and outcome == "ok":
        try:
            _strict_loads(text)
        except ValueError as exc:
            outcome, detail = "bad-json", str(exc)
    if hashlib.sha256(path.read_bytes()).hexdigest() != digest:
        outcome, detail = "changed", "the input file changed"
    return {"outcome": outcome, "seconds": seconds, "detail": detail[:300]}


def cases(n: int, seed: int, selected: list | None = None):
    """``n`` seeded cases: (case number, target, mutated bytes, mutation names), the targets in turn."""
    rng = random.Random(seed)
    pool = selected or targets()
    for i in range(n):
        target = pool[i % len(pool)]
        data, names = mutate(target.seed.encode("utf-8"), rng)
        yield i, target, data, names


# -- the command line ------------------------------------------------------------------------

def cli_args(kind: str, name: str, folder: Path) -> list:
    """The ``calib`` arguments that read the file ``name`` (in ``folder``) with the reader ``kind``;
    the other inputs are the bundled samples."""
    s = samples_dir()
    cam, mask = str(s / "ncc" / "camera.yaml"), str(s / "ncc" / "mask.yaml")
    setup, meas = str(s / "slit" / "fig6_setup.yaml"), str(s / "slit" / "fig6_measurements.csv")
    if kind == "camera":
        return ["extrinsics", "--camera", name, "--points", str(s / "ncc" / "points.txt"), "--json", "-"]
    if kind == "mask":
        return ["extrinsics", "--camera", cam, "--mask", name, str(s / "ncc" / "z00.png"), "--json", "-"]
    if kind == "points":
        return ["extrinsics", "--camera", cam, "--points", name, "--json", "-"]
    if kind == "robot":
        return ["handeye", "--camera", cam, "--mask", mask, "--robot", name, *(str(s / "ncc" / f"z{z}.png")
                                                                            for z in ("00", "20", "40"))]
    if kind == "setup":
        return ["slit", "pose", "--setup", name, "--measurements", meas, "--json", "-"]
    if kind == "measurements":
        return ["slit", "pose", "--setup", setup, "--measurements", name, "--json", "-"]
    if kind == "measurements-yz":
        return ["slit", "pose", "--setup", str(s / "slit" / "car_setup.yaml"), "--measurements", name, "--json", "-"]
    if kind == "path":
        return ["slit", "correct-path", "--setup", setup, "--measurements", meas, "--path", name, "--out", "out.csv"]
    if kind == "pose":
        (folder / "setup.yaml").write_bytes((s / "slit" / "fig6_setup.yaml").read_bytes())
        return ["slit", "correct-path", "--pose", name, "--path", str(s / "slit" / "fig6_path.csv"),
                "--out", "out.csv"]
    raise ValueError(kind)


def run_cli_case(target: Target, data: bytes, folder: Path, timeout: float = 60.0,
                 calib_path: str | None = None) -> dict:
    """Run the case as ``python -m calib.cli ...`` in ``folder`` and classify it: one
    ``calib: error:`` line with exit 3 or 4 (``clean``), exit 0 or 1 with strict JSON (``ok``),
    anything else a failure (:data:`OUTCOMES`). With ``calib_path``, the calib package in that
    folder runs (another checkout)."""
    path = folder / target.filename
    path.write_bytes(data)
    digest = hashlib.sha256(data).hexdigest()
    args = cli_args(target.kind, target.filename, folder)
    env = dict(os.environ, PYTHONWARNINGS="default", OMP_NUM_THREADS="1")
    if calib_path:
        env["PYTHONPATH"] = calib_path
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "calib.cli", *args], cwd=folder, env=env, capture_output=True,
                              timeout=timeout, preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        return {"outcome": "hang", "seconds": time.perf_counter() - t0, "detail": f"over {timeout:g} s"}
    seconds = time.perf_counter() - t0
    err = proc.stderr.decode("utf-8", "replace")
    out = proc.stdout.decode("utf-8", "replace")
    lines = err.splitlines()
    outcome, detail = ("ok", "") if proc.returncode in (0, 1) else ("clean", lines[0] if lines else "")
    if "Traceback" in err or proc.returncode not in (0, 1, 3, 4):
        outcome, detail = "traceback", f"exit {proc.returncode}: {err[-300:]}"
    elif re.search(r"\w+Warning\b", err):
        outcome, detail = "warning", err[:300]
    elif outcome == "clean" and (len(lines) != 1 or not lines[0].startswith("calib: error: ")
                                 or _echoes(lines[0], data)):  # (the error may name another input)
        outcome, detail = "traceback", err[:300]
    elif outcome == "ok" and "--json" in args:
        try:
            _strict_loads(out[out.index("{"):out.rindex("}") + 1])
        except ValueError as exc:
            outcome, detail = "bad-json", str(exc)
    if hashlib.sha256(path.read_bytes()).hexdigest() != digest:
        outcome, detail = "changed", "the input file changed"
    return {"outcome": outcome, "seconds": seconds, "detail": detail[:300], "exit": proc.returncode,
            "args": args}


def summarise(results: list) -> dict:
    """Counts of each outcome over ``results`` (dicts of :func:`run_case`), and the slowest case."""
    counts = {k: 0 for k in OUTCOMES}
    for r in results:
        counts[r["outcome"]] += 1
    slowest = max((r["seconds"] for r in results), default=math.nan)
    return {"cases": len(results), **counts, "slowest_s": slowest}


# -- the known cases -------------------------------------------------------------------------

def known_cases(folder: Path) -> list:
    """Write the hostile files of the known cases into ``folder`` (billion laughs, deep nesting, a
    bad tag, non-UTF-8 bytes, CSV fields over 131,072 characters, huge integers, 2 MB and 10 MB
    lines, 1e308 and -1e308); return [(name, calib arguments)], to run in ``folder``."""
    s = samples_dir()
    setup = (s / "slit" / "fig6_setup.yaml").read_text(encoding="utf-8")
    meas = (s / "slit" / "fig6_measurements.csv").read_text(encoding="utf-8")
    path_csv = (s / "slit" / "fig6_path.csv").read_text(encoding="utf-8")
    cam = (s / "ncc" / "camera.yaml").read_text(encoding="utf-8")
    pose = json.dumps({"setup": "setup.yaml", "ref_from_body": [[1.0, 0.0, 0.0, 1.2], [0.0, 1.0, 0.0, -0.7],
                                                                [0.0, 0.0, 1.0, 0.4], [0.0, 0.0, 0.0, 1.0]]})
    laughs = "a: &a [lol,lol,lol,lol,lol,lol,lol,lol,lol]\n" + "".join(
        f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
    big, mask = "x" * 140_000, "type: circles\nrows: 10\ncols: 10\nspacing_mm: 20\nworld_from_mask: ["
    files = {"setup.yaml": setup, "meas.csv": meas, "path.csv": path_csv, "camera.yaml": cam, "pose.json": pose,
             "points.txt": (s / "ncc" / "points.txt").read_text(encoding="utf-8"),
             "laughs.yaml": laughs + "model: *i\n", "deep.yaml": "model: " + "[" * 1000 + "]" * 1000 + "\n",
             "tag.yaml": cam.replace("ncx: 576", "ncx: !!int x"),
             "setup_bad.yaml": setup.replace("units: mm", "units: mm # \xff").encode("latin-1"),
             "meas_bad.csv": meas.encode() + b"# \xff\n", "pose_bad.json": pose.encode().replace(b'"setup"',
                                                                                                  b'"setup\xff"'),
             "points_big.csv": "x,y,z,u,v\n1,2,3,4," + big + "\n",
             "poses_big.csv": "image,x,y,z,qx,qy,qz,qw\nz00.png,0,0,0,0,0,0," + big + "\n",
             "meas_big.csv": meas + "s9," + big + ",1,1\n", "path_big.csv": path_csv + "p9," + big + ",1,1\n",
             "aruco.yaml": "type: aruco\nrows: 2\ncols: 2\nmarker_mm: -9223372036854775809\nseparation_mm: 5\n"
                           "dictionary: DICT_4X4_50\n",
             "pose_5000.json": pose.replace('"ref_from_body": [[', '"ref_from_body": [[' + "9" * 5000 + ", ", 1),
             "mask_2mb.yaml": mask + "1, " * 660_000 + "1]\n", "mask_10mb.yaml": mask + "1, " * 3_300_000 + "1]\n",
             "meas_m1e308.csv": meas.replace("199.801278", "-1e308"),
             "poses_1e308.csv": "image,x,y,z,qx,qy,qz,qw\nz00.png,0,0,0,1e308,0,0,1\n",
             "setup_1e308.yaml": setup.replace("plane: [0, 1, 0, -100]", "plane: [0, 1e308, 0, -100]"),
             "pose_1e308.json": pose.replace("[[1.0,", "[[1e308,", 1)}
    for name, data in files.items():
        (folder / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    (folder / "z00.png").write_bytes((s / "ncc" / "z00.png").read_bytes())
    x, he = ["extrinsics", "--camera"], ["handeye", "--camera", "camera.yaml", "--mask", str(s / "ncc" / "mask.yaml")]
    pose_cmd = ["slit", "pose", "--setup"]
    return [("billion laughs under model:", x + ["laughs.yaml", "--points", "points.txt"]),
            ("1000-deep YAML nesting", x + ["deep.yaml", "--points", "points.txt"]),
            ("ncx: !!int x", x + ["tag.yaml", "--points", "points.txt"]),
            ("non-UTF-8 byte in a slit setup", pose_cmd + ["setup_bad.yaml", "--measurements", "meas.csv"]),
            ("non-UTF-8 byte in measurements", pose_cmd + ["setup.yaml", "--measurements", "meas_bad.csv"]),
            ("non-UTF-8 byte in a pose JSON", ["slit", "correct-path", "--pose", "pose_bad.json", "--path", "path.csv",
                                               "--out", "out.csv"]),
            ("CSV field > 131072 in a points CSV", x + ["camera.yaml", "--points", "points_big.csv"]),
            ("CSV field > 131072 in robot poses", he + ["--robot", "poses_big.csv", "z00.png"]),
            ("CSV field > 131072 in measurements", pose_cmd + ["setup.yaml", "--measurements", "meas_big.csv"]),
            ("CSV field > 131072 in a slit path", ["slit", "correct-path", "--setup", "setup.yaml", "--measurements",
                                                   "meas.csv", "--path", "path_big.csv", "--out", "out.csv"]),
            ("marker_mm: -9223372036854775809", x + ["camera.yaml", "--mask", "aruco.yaml", "z00.png"]),
            ("5000-digit integer in a pose JSON", ["slit", "correct-path", "--pose", "pose_5000.json", "--path",
                                                   "path.csv", "--out", "out.csv"]),
            ("2 MB line in a mask", x + ["camera.yaml", "--mask", "mask_2mb.yaml", "z00.png"]),
            ("10 MB line in a mask", x + ["camera.yaml", "--mask", "mask_10mb.yaml", "z00.png"]),
            ("measurement -1e308, --json -", pose_cmd + ["setup.yaml", "--measurements", "meas_m1e308.csv",
                                                         "--json", "-"]),
            ("1e308 in poses.csv", he + ["--robot", "poses_1e308.csv", "z00.png"]),
            ("1e308 in a slit setup", pose_cmd + ["setup_1e308.yaml", "--measurements", "meas.csv"]),
            ("1e308 in a pose JSON", ["slit", "correct-path", "--pose", "pose_1e308.json", "--path", "path.csv",
                                      "--out", "out.csv"])]


def _limit_memory() -> None:
    """In the child: at most 3 GB of address space (a billion laughs grows without end)."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def run_known(args: list, folder: Path, timeout: float, calib_path: str | None = None) -> dict:
    """Run ``calib ARGS`` in ``folder`` (with ``calib_path`` first on the module path, to measure
    another checkout); exit code (or "hang"), seconds, stderr's line count and first line, whether
    it holds a traceback or a warning, and whether a JSON on stdout is strict (None: no JSON)."""
    env = dict(os.environ, PYTHONWARNINGS="default", OMP_NUM_THREADS="1")
    if calib_path:
        env["PYTHONPATH"] = calib_path
    (folder / "out.csv").unlink(missing_ok=True)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "calib.cli", *args], cwd=folder, env=env, capture_output=True,
                              timeout=timeout, preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        return {"exit": "hang", "seconds": timeout, "lines": 0, "first": "", "traceback": False, "warning": False,
                "strict_json": None}
    err, out = proc.stderr.decode("utf-8", "replace"), proc.stdout.decode("utf-8", "replace")
    strict = None
    if "--json" in args and "{" in out:
        try:
            _strict_loads(out[out.index("{"):out.rindex("}") + 1])
            strict = True
        except ValueError:
            strict = False
    lines = err.splitlines()
    return {"exit": proc.returncode, "seconds": time.perf_counter() - t0, "lines": len(lines),
            "first": lines[0][:200] if lines else "", "traceback": "Traceback" in err,
            "warning": bool(re.search(r"\w+Warning\b", err)), "strict_json": strict}
