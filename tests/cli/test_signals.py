"""Signals and kills: a run that a signal ends leaves nothing, and what a ``kill -9`` leaves the
next run removes.

- SIGTERM and SIGHUP end ``python -m calib ...`` as Ctrl-C does: exit 128 + the signal's number,
  one line on stderr, no staged ``.calib-*.tmp`` folder and no output, three times out of three,
  during the detection of several images and while the outputs are put in place;
- the outputs are put in place all or nothing: a signal, or a failure, between two renames
  puts back the files already replaced;
- a staging folder that a ``kill -9`` left is removed by the next run that writes in that
  folder, but never one of a live run, of another user, or newer than the run.

Where calib is when the signal comes is made certain, not timed: an image that is a FIFO holds
the detection (the test waits until calib has opened it), and a ``--json`` that is a FIFO holds
the commit after the files are renamed (FIFOs are written after the files).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from calib.cli import _signals
from calib.cli._output import Outputs
from calib.errors import InputError
from calib.io.safe import remove_stale

SAMPLES = Path(__file__).resolve().parents[2] / "samples" / "ncc"
HANG_GUARD_S = 120  # what a wait below may take before the test fails (a hang, not a speed)
IMAGES = [f"img{i}.png" for i in range(1, 5)]


def _folder(tmp: Path) -> Path:
    for name in IMAGES:
        shutil.copy(SAMPLES / "z00.png", tmp / name)
    return tmp


def _start(cwd: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", SAMPLES / "camera.yaml",
                             "--mask", SAMPLES / "mask.yaml", *map(str, args)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _until(condition, proc: subprocess.Popen) -> None:
    """Wait until ``condition()`` holds (the run is where the test wants it)."""
    start = time.monotonic()
    while not condition():
        assert proc.poll() is None, f"calib ended first: {proc.communicate()}"
        assert time.monotonic() - start < HANG_GUARD_S, "calib never got there"
        time.sleep(0.02)


def _when_read(fifo: Path, proc: subprocess.Popen) -> int:
    """The FIFO's writing end, opened once calib has opened it for reading."""
    start = time.monotonic()
    while True:
        try:
            return os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:  # no reader yet
            assert proc.poll() is None, f"calib ended first: {proc.communicate()}"
            assert time.monotonic() - start < HANG_GUARD_S, "calib never got there"
            time.sleep(0.02)


def _staging(folder: Path) -> list:
    return sorted(p.name for p in folder.rglob(".calib-*"))


def _ended_by(proc: subprocess.Popen, signum: int) -> None:
    out, err = proc.communicate(timeout=HANG_GUARD_S)
    assert proc.returncode == 128 + signum, (proc.returncode, err)
    name = signal.Signals(signum).name
    assert err.splitlines() == [f"calib: error: interrupted by {name}"], err


@pytest.mark.parametrize("signum, times", [(signal.SIGTERM, 3), (signal.SIGHUP, 1)])
def test_signal_during_detection_leaves_nothing(tmp_path, signum, times):
    folder = _folder(tmp_path)
    os.mkfifo(folder / "held.png")
    for _ in range(times):
        proc = _start(folder, *IMAGES[:3], "held.png", IMAGES[3], "--json", "out.json", "--yaml", "out.yml",
                      "--overlay", "ov", "--points-out", "pts")
        fd = _when_read(folder / "held.png", proc)
        proc.send_signal(signum)  # calib waits in the 4th image's read
        _ended_by(proc, signum)
        os.close(fd)
        assert sorted(p.name for p in folder.iterdir()) == sorted([*IMAGES, "held.png"])


@pytest.mark.parametrize("signum, times", [(signal.SIGTERM, 3), (signal.SIGHUP, 1)])
def test_signal_while_writing_puts_every_file_back(tmp_path, signum, times):
    """Old out.yml and ov/img1.png exist; the run has renamed its new ones into place and waits
    to write --json (a FIFO): the signal puts the old files back and removes the new ones."""
    folder = _folder(tmp_path)
    os.mkfifo(folder / "out.json")
    (folder / "ov").mkdir()
    (folder / "out.yml").write_text("old yaml\n")
    (folder / "ov" / "img1.png").write_bytes(b"old png")
    for _ in range(times):
        proc = _start(folder, *IMAGES[:2], "--yaml", "out.yml", "--json", "out.json", "--overlay", "ov")
        _until(lambda: (folder / "ov" / "img2.png").exists(), proc)  # the renames are done
        proc.send_signal(signum)
        _ended_by(proc, signum)
        assert (folder / "out.yml").read_text() == "old yaml\n"
        assert sorted(os.listdir(folder / "ov")) == ["img1.png"]
        assert (folder / "ov" / "img1.png").read_bytes() == b"old png"
        assert _staging(folder) == []


def test_kill_9_leftovers_are_removed_by_the_next_run_but_a_live_run_s_are_kept(tmp_path):
    folder = _folder(tmp_path)
    os.mkfifo(folder / "held.json")
    killed = _start(folder, IMAGES[0], "--json", "held.json", "--yaml", "out.yml")
    _until(lambda: (folder / "out.yml").exists(), killed)  # staged, renamed, waiting for the FIFO's reader
    left = _staging(folder)
    assert len(left) == 1 and left[0].startswith(f".calib-{killed.pid}-"), left
    killed.kill()
    killed.communicate()
    assert _staging(folder) == left  # what kill -9 leaves
    os.unlink(folder / "out.yml")
    live = _start(folder, IMAGES[1], "--json", "held.json", "--yaml", "live.yml")
    _until(lambda: (folder / "live.yml").exists(), live)
    live_staging = [n for n in _staging(folder) if n.startswith(f".calib-{live.pid}-")]
    assert len(live_staging) == 1
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", SAMPLES / "camera.yaml",
                           "--mask", SAMPLES / "mask.yaml", IMAGES[2], "--yaml", "next.yml"], cwd=folder,
                          capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    assert _staging(folder) == live_staging  # the killed run's staging is gone, the live run's kept
    with open(folder / "held.json", "rb") as fh:  # let the live run finish
        assert b'"world_from_camera"' in fh.read()
    assert live.wait(HANG_GUARD_S) == 0
    assert _staging(folder) == []


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_remove_stale_removes_only_calib_s_own_old_dead_entries(tmp_path):
    dead, now = _dead_pid(), time.time()
    made = {}
    for name, kind in [(f".calib-{dead}-old.tmp", "dir"), (f".calib-{dead}-oldfile.tmp", "file"),
                       (f".calib-{dead}-new.tmp", "dir"), (f".calib-{os.getpid()}-live.tmp", "dir"),
                       (f".calib-{dead}-link.tmp", "link"), (f".calib-{dead}-x.tmp.keep", "dir"),
                       (".calib-abcdefgh.tmp", "dir"), (f"calib-{dead}-x.tmp", "dir")]:
        path = tmp_path / name
        if kind == "dir":
            path.mkdir()
            (path / "staged.json").write_text("{}")
        elif kind == "file":
            path.write_text("partial")
        else:
            path.symlink_to(tmp_path / f".calib-{dead}-old.tmp")
        made[name] = path
    for name, path in made.items():
        if "-new." not in name:
            os.utime(path, (now - 60, now - 60), follow_symlinks=False)
    removed = remove_stale(tmp_path, now)
    assert sorted(Path(p).name for p in removed) == sorted([f".calib-{dead}-old.tmp", f".calib-{dead}-oldfile.tmp"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(set(made) - {Path(p).name for p in removed})
    if os.geteuid() == 0:  # another user's is kept
        other = tmp_path / f".calib-{dead}-other.tmp"
        other.mkdir()
        os.chown(other, 4321, 4321)
        os.utime(other, (now - 60, now - 60))
        assert remove_stale(tmp_path, now) == [] and other.is_dir()


# -- all or nothing, in this process ---------------------------------------------------------

def _two_outputs(tmp: Path) -> Outputs:
    for name in ("a.json", "b.json"):
        (tmp / name).write_text(f"old {name}\n")
    outputs = Outputs()
    for name in ("a.json", "b.json", "c.json"):
        outputs.file("--" + name, str(tmp / name))
    for name in ("a.json", "b.json", "c.json"):
        outputs.write_bytes(str(tmp / name), f"new {name}\n")
    return outputs


def _unchanged(tmp: Path) -> None:
    assert sorted(p.name for p in tmp.iterdir()) == ["a.json", "b.json"]
    assert [(tmp / n).read_text() for n in ("a.json", "b.json")] == ["old a.json\n", "old b.json\n"]


def _replace_failing_at(n: int, exc: BaseException, monkeypatch) -> None:
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == n:
            raise exc
        return real(src, dst)
    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_failed_rename_puts_the_others_back(tmp_path, monkeypatch, n):
    outputs = _two_outputs(tmp_path)
    _replace_failing_at(n, OSError(28, "No space left on device"), monkeypatch)
    with pytest.raises(InputError, match="No space left on device"):
        outputs.commit()
    monkeypatch.undo()
    _unchanged(tmp_path)


def test_an_interrupt_between_renames_puts_the_others_back(tmp_path, monkeypatch):
    outputs = _two_outputs(tmp_path)
    _replace_failing_at(2, KeyboardInterrupt(), monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        outputs.commit()
    monkeypatch.undo()
    _unchanged(tmp_path)


def test_a_signal_during_the_renames_waits_for_them_then_undoes_them(tmp_path, monkeypatch):
    """SIGTERM sent during the first rename: the renames are not cut; the signal is raised after
    them, and the three files are taken back."""
    outputs = _two_outputs(tmp_path)
    real, calls = os.replace, []

    def replace(src, dst):
        if not calls:
            os.kill(os.getpid(), signal.SIGTERM)
        calls.append(dst)
        return real(src, dst)
    with _signals.handling():
        monkeypatch.setattr(os, "replace", replace)
        with pytest.raises(_signals.Interrupted) as info:
            outputs.commit()
        monkeypatch.undo()
    assert info.value.signum == signal.SIGTERM
    assert len(calls) >= 3  # every rename ran before the signal was raised
    _unchanged(tmp_path)


def test_commit_places_everything_when_nothing_fails(tmp_path):
    outputs = _two_outputs(tmp_path)
    outputs.commit()
    assert [(tmp_path / n).read_text() for n in ("a.json", "b.json", "c.json")] == \
        ["new a.json\n", "new b.json\n", "new c.json\n"]
    assert _staging(tmp_path) == []
