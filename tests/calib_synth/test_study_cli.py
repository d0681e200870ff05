"""``python -m calib_synth.study`` as a dispatcher: every study of calib_synth.studies registered, in order, with
its docstring as --help; the studies that read the test photos fail with one line, exit code 3, when
the photos are not there (from a process whose cwd is outside the repo, and from a copy of calib_synth
outside any checkout, as an installed wheel is); the studies' functions are their modules' own."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import calib_synth.study as dispatcher
from calib_synth import studies

REPO = Path(__file__).resolve().parents[2]
NAMES = ["throughput", "points", "ellipse-bias", "crlb", "speed", "robust", "handeye", "cartesian", "handeye-sigma",
         "handeye-real", "handeye-kinhec", "slit-motion", "slit-sensors", "handeye-speed", "intrinsics",
         "intrinsics-accuracy", "intrinsics-crossval", "intrinsics-sigma", "intrinsics-warp", "markers", "huge",
         "scale", "fuzz", "rig", "check-drift", "work-point", "rig-handeye",
         "handeye-auto",
         "handeye-reml"]
#: The studies that read photos, and a path that their missing-data error names.
NEED_PHOTOS = {"throughput": "tests/data/images/opencv_chessboard_9x6",
               "handeye-real": "tests/data/images/rosi_charuco", "rig": "opencv_chessboard_9x6",
               "intrinsics-sigma": "tests/data/images"}


def run(args, cwd: Path, pythonpath: Path | None = None, code: str | None = None) -> subprocess.CompletedProcess:
    """``python -m calib_synth.study ARGS`` (or ``python -c CODE ARGS``) in ``cwd``, with ``pythonpath`` first on
    the module path when given."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), *filter(None, [env.get("PYTHONPATH")])])
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", "calib_synth.study"]
    return subprocess.run([*cmd, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_every_study_module_is_registered_in_order():
    modules = sorted(p.stem for p in (REPO / "calib_synth" / "studies").glob("*.py") if not p.stem.startswith("_"))
    assert sorted(m.__name__.rsplit(".", 1)[1] for m in dispatcher.STUDIES) == modules
    assert [m.NAME for m in dispatcher.STUDIES] == NAMES
    for m in dispatcher.STUDIES:
        assert m.NAME.replace("-", "_") == m.__name__.rsplit(".", 1)[1]
        assert callable(m.add_parser) and callable(m.run) and m.__doc__.strip()


def test_the_listing_and_every_help_from_outside_the_repo(tmp_path):
    proc = run(["--help"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    listed = [line.split()[0] for line in proc.stdout.splitlines() if line.startswith("    ") and line.split()]
    assert [n for n in listed if n in NAMES] == NAMES
    for name in NAMES:
        proc = run([name, "--help"], tmp_path)
        assert proc.returncode == 0, (name, proc.stderr)
        assert proc.stdout.startswith(f"usage: python -m calib_synth.study {name} ")
        first = dispatcher.BY_NAME[name].__doc__.strip().splitlines()[0]
        assert first in proc.stdout, name  # the docstring is the description
        if name in NEED_PHOTOS:
            assert "--data DIR" in proc.stdout


@pytest.mark.parametrize("name", sorted(NEED_PHOTOS))
def test_missing_photos_are_one_line_from_outside_the_repo(tmp_path, name):
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = run([name, "--data", empty, "--json", "-"], tmp_path)
    assert proc.returncode == 3, proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"calib_synth.study: error: {name} needs ") and NEED_PHOTOS[name] in lines[0]
    assert str(empty) in lines[0] and "--data DIR" in lines[0]


def test_handeye_real_without_camera_files_is_one_line(tmp_path):
    """A set's folder without its camera and mask files (the upstream layout) outside a checkout."""
    site = copy_of_synth(tmp_path)
    data = tmp_path / "data"
    (data / "rosi_industrial_calibration_charuco").mkdir(parents=True)
    (data / "rosi_10x10").mkdir()
    proc = run(["handeye-real", "--data", data], tmp_path, pythonpath=site)
    assert proc.returncode == 3 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no camera.yaml and mask.yaml" in lines[0], lines


def copy_of_synth(tmp_path: Path) -> Path:
    """A folder holding a copy of the calib_synth package and nothing of the checkout (as site-packages)."""
    site = tmp_path / "site"
    shutil.copytree(REPO / "calib_synth", site / "calib_synth", ignore=shutil.ignore_patterns("__pycache__"))
    return site


def test_outside_a_checkout_the_photos_must_be_given(tmp_path):
    """calib_synth imported from outside a checkout (as from an installed wheel): --help works, and a study
    that needs photos says so when --data is not given, in one line, exit code 3."""
    site = copy_of_synth(tmp_path)
    where = run([], tmp_path, pythonpath=site, code="import calib_synth.studies._common as c; print(c.__file__)")
    assert where.returncode == 0 and where.stdout.strip().startswith(str(site)), where
    for name in NAMES:
        assert run([name, "--help"], tmp_path, pythonpath=site).returncode == 0, name
    for name in NEED_PHOTOS:
        proc = run([name], tmp_path, pythonpath=site)
        assert proc.returncode == 3 and "Traceback" not in proc.stderr, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "not imported from a calib checkout" in lines[0], lines
        assert NEED_PHOTOS[name] in lines[0]


def test_a_study_runs_outside_a_checkout(tmp_path):
    site = copy_of_synth(tmp_path)
    proc = run(["slit-motion", "--trials", 2, "--sizes", "0.01,0.04", "--json", "-"], tmp_path, pythonpath=site)
    assert proc.returncode == 0, proc.stderr
    assert '"study": "slit-motion"' in proc.stdout and "log-log slope" in proc.stderr


def test_the_dispatcher_only_dispatches():
    """calib_synth.study gives the studies' modules, not their functions: those are the study modules' own."""
    for name in ("crlb", "crlb_bounds", "points", "handeye", "np", "fail"):
        assert not hasattr(dispatcher, name), name
    assert set(dispatcher.BY_NAME.values()) == set(dispatcher.STUDIES)
    assert studies.__doc__


def test_rig_handeye_study_runs_and_writes_its_numbers(tmp_path):
    """The rig-on-a-robot study, one trial: the noise-free rig recovers the truth to 1e-9."""
    out = tmp_path / "rh.json"
    proc = run(["rig-handeye", "--trials", "2", "--stations", "8", "--sections", "noise-free,pixel", "--json", out],
               tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert all(r["max_position_mm"] < 1e-9 and r["max_rotation_deg"] < 1e-9 for r in data["noise_free"])
    assert {r["mount"] for r in data["pixel_noise"]} == {"eye-in-hand", "eye-to-hand"}
    assert "camera left" in proc.stdout
