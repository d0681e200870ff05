"""Progress: one line on a terminal's stderr for a run of more than two seconds, nothing in a pipe
or with ``--quiet``.

A run is held as long as the test wants by an image that is a FIFO (calib waits in its read
until the test writes the image), so the run takes more than two seconds by construction; the
terminal is a pseudo-terminal (``os.openpty``).
"""

from __future__ import annotations

import os
import re
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from calib.cli import _progress

SAMPLES = Path(__file__).resolve().parents[2] / "samples" / "ncc"
HANG_GUARD_S = 120
HELD_S = _progress.AFTER_S + 4 * _progress.TICK_S  # how long a run is held where nothing may show


# -- the reporter, on a pseudo-terminal, with a clock of the test's ---------------------------------

class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _read_all(fd: int) -> bytes:
    out = b""
    while select.select([fd], [], [], 0.2)[0]:
        try:
            chunk = os.read(fd, 65536)
        except OSError:  # the terminal's other end is closed
            break
        if not chunk:
            break
        out += chunk
    return out


def test_reporter_draws_after_two_seconds_in_place_and_erases():
    master, slave = os.openpty()
    with os.fdopen(slave, "w") as term:
        clock = Clock()
        rep = _progress.Reporter(term, "calib intrinsics", clock=clock)
        rep.stage("fitting 1000 views")
        clock.now += 1.9
        rep.draw()
        assert _read_all(master) == b""  # not yet 2 s
        clock.now += 0.2
        rep.draw()
        clock.now += 12
        rep.draw()
        out = _read_all(master)
        assert out == (b"\rcalib intrinsics: fitting 1000 views (2 s)\x1b[K"
                       b"\rcalib intrinsics: fitting 1000 views (14 s)\x1b[K")
        erasing = _progress.Erasing(term, rep)
        erasing.write("calib: warning: something\n")
        term.flush()
        assert _read_all(master) == b"\r\x1b[Kcalib: warning: something\r\n"  # erased first
        rep.clear()
        assert _read_all(master) == b""  # nothing drawn since: nothing to erase
    os.close(master)


def test_reporting_shows_nothing_in_a_pipe_or_when_quiet():
    read, write = os.pipe()
    with os.fdopen(write, "w") as pipe:
        with _progress.reporting("calib x", stream=pipe) as rep:
            assert rep is None and _progress.counter("detecting") is None
            _progress.stage("anything")  # does nothing
    assert os.read(read, 100) == b""
    os.close(read)
    master, slave = os.openpty()
    with os.fdopen(slave, "w") as term, _progress.reporting("calib x", quiet=True, stream=term) as rep:
        assert rep is None
    os.close(master)


# -- calib itself ---------------------------------------------------------------------------------

def _held_run(tmp: Path, *extra, stderr):
    """Start calib extrinsics on 4 images whose third is a FIFO, wait until calib reads it;
    returns (process, the FIFO's writing end)."""
    for name in ("img1.png", "img2.png", "img4.png"):
        shutil.copy(SAMPLES / "z00.png", tmp / name)
    os.mkfifo(tmp / "img3.png")
    proc = subprocess.Popen([sys.executable, "-m", "calib.cli", *extra, "extrinsics", "--camera",
                             SAMPLES / "camera.yaml", "--mask", SAMPLES / "mask.yaml", "img1.png", "img2.png",
                             "img3.png", "img4.png", "--json", "out.json"], cwd=tmp, stdout=subprocess.PIPE,
                            stderr=stderr)
    start = time.monotonic()
    while True:
        try:
            return proc, os.open(tmp / "img3.png", os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            assert proc.poll() is None and time.monotonic() - start < HANG_GUARD_S
            time.sleep(0.02)


def _release(proc, fd: int) -> None:
    os.set_blocking(fd, True)
    os.write(fd, (SAMPLES / "z00.png").read_bytes())
    os.close(fd)


def test_a_held_detection_shows_its_progress_on_a_terminal(tmp_path):
    master, slave = os.openpty()
    proc, fd = _held_run(tmp_path, stderr=slave)
    os.close(slave)
    seen, start = b"", time.monotonic()
    while b"detecting 2/4 images" not in seen:
        assert time.monotonic() - start < HANG_GUARD_S, seen
        seen += _read_all(master)
    _release(proc, fd)
    out, _ = proc.communicate(timeout=HANG_GUARD_S)
    seen += _read_all(master)
    os.close(master)
    assert proc.returncode == 0
    assert re.match(rb"\rcalib extrinsics: detecting 2/4 images \([0-9]+ s\)\x1b\[K", seen), seen
    assert seen.endswith(b"\r\x1b[K"), seen  # erased at the end
    assert b"views solved" in out and b"\r" not in out  # stdout untouched
    assert (tmp_path / "out.json").is_file()


@pytest.mark.parametrize("where", ["pipe", "quiet terminal"])
def test_nothing_shows_in_a_pipe_or_with_quiet(tmp_path, where):
    if where == "pipe":
        proc, fd = _held_run(tmp_path, stderr=subprocess.PIPE)
    else:
        master, slave = os.openpty()
        proc, fd = _held_run(tmp_path, "--quiet", stderr=slave)
        os.close(slave)
    time.sleep(HELD_S)  # well past the time the line shows on a terminal
    _release(proc, fd)
    out, err = proc.communicate(timeout=HANG_GUARD_S)
    if where != "pipe":
        err = _read_all(master)
        os.close(master)
    assert proc.returncode == 0
    assert err in (b"", None), err
    assert b"views solved" in out


@pytest.mark.parametrize("argv, quiet", [
    (["extrinsics", "--camera", "c.yaml", "--points", "p.txt"], False),
    (["--quiet", "extrinsics", "--camera", "c.yaml", "--points", "p.txt"], True),
    (["extrinsics", "--camera", "c.yaml", "--points", "p.txt", "-q"], True),
    (["slit", "pose", "--setup", "s.yaml", "--measurements", "m.csv", "--quiet"], True),
    (["-q", "slit", "example"], True),
])
def test_quiet_is_taken_before_or_after_the_command(argv, quiet):
    from calib.cli.main import build_parser

    args, extra = build_parser().parse_known_args(argv)
    assert extra == [] and args.quiet is quiet
