"""A file named inside another file: the setup that a pose JSON names (``calib slit correct-path
--pose``).

- the name is read relative to the pose file's folder, and what ``calib slit pose --json``
  writes there is relative to the JSON's folder, so the pair works from any working folder;
- an absolute name, one that leaves the folder (``../``, a symbolic link out of it) is refused
  unread, with one line that shows the name (cut) and never the named file's content; the
  named file is not even opened (a FIFO there would hang calib);
- ``--setup`` given on the command line overrides it, wherever it is;
- the named setup is an input: ``--out`` naming it is refused before any work.

The refusals go through :func:`badinput.check_clean_failure`.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from badinput import EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

SLIT = Path(__file__).resolve().parents[2] / "samples" / "slit"
HANG_GUARD_S = 120  # a run that opens the FIFO named in the pose file would wait forever


def _pose_folder(tmp: Path, named: str) -> tuple:
    """tmp/poses/pose.json naming ``named``, beside a taught path; returns (args, pose, inputs, out)."""
    folder = tmp / "poses"
    folder.mkdir()
    proc = run_calib("slit", "pose", "--setup", SLIT / "fig6_setup.yaml", "--measurements",
                     SLIT / "fig6_measurements.csv", "--json", folder / "base.json", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((folder / "base.json").read_text())
    (folder / "base.json").unlink()
    data["setup"] = named
    pose = folder / "pose.json"
    pose.write_text(json.dumps(data))
    shutil.copy(SLIT / "fig6_path.csv", folder / "path.csv")
    out = folder / "corrected.csv"
    args = ["slit", "correct-path", "--pose", pose, "--path", folder / "path.csv", "--out", out]
    return args, pose, [pose, folder / "path.csv"], out


def test_absolute_name_is_refused_unopened_and_unechoed(tmp_path):
    secret = tmp_path / "secret"
    os.mkfifo(secret)  # opened for reading, it would block calib for ever
    args, pose, inputs, out = _pose_folder(tmp_path, str(secret))
    line = check_clean_failure(args, cwd=tmp_path, code=EXIT_INPUT, names=pose, inputs=inputs, outputs=[out],
                               problem=r"names the setup by an absolute path \('.*'\); .*give --setup",
                               timeout=HANG_GUARD_S)
    assert "...')" in line  # the long name, cut at 40 characters


def test_absolute_name_of_a_readable_file_shows_none_of_its_content(tmp_path):
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$SECRETHASH:20228:0:99999:7:::\n")
    args, pose, inputs, out = _pose_folder(tmp_path, str(secret))
    line = check_clean_failure(args, cwd=tmp_path, code=EXIT_INPUT, names=pose, inputs=[*inputs, secret],
                               outputs=[out], problem=r"absolute path")
    assert "SECRETHASH" not in line and "root:" not in line


def test_long_unprintable_name_is_cut(tmp_path):
    args, pose, inputs, out = _pose_folder(tmp_path, "/" + "\x1b[2J" + "a" * 500)
    line = check_clean_failure(args, cwd=tmp_path, code=EXIT_INPUT, names=pose, inputs=inputs, outputs=[out],
                               problem=r"absolute path \('/\?\[2Ja+\.\.\.'\)")
    assert "\x1b" not in line and "a" * 41 not in line


@pytest.mark.parametrize("how", ["dotdot", "link", "link-to-folder"])
def test_name_that_leaves_the_folder_is_refused(tmp_path, how):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(SLIT / "fig6_setup.yaml", elsewhere / "setup.yaml")
    named = {"dotdot": "../elsewhere/setup.yaml", "link": "setup.yaml", "link-to-folder": "sub/setup.yaml"}[how]
    args, pose, inputs, out = _pose_folder(tmp_path, named)
    if how == "link":
        os.symlink(elsewhere / "setup.yaml", pose.parent / "setup.yaml")
    elif how == "link-to-folder":
        os.symlink(elsewhere, pose.parent / "sub")
    check_clean_failure(args, cwd=pose.parent, code=EXIT_INPUT, names=pose, inputs=[*inputs, elsewhere / "setup.yaml"],
                        outputs=[out], problem=rf"names the setup '{named}', which is outside the pose file's folder: "
                        "give --setup")
    # named on the command line, the same setup is taken
    proc = run_calib(*args, "--setup", elsewhere / "setup.yaml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()


def test_named_setup_is_an_input_that_no_output_overwrites(tmp_path):
    args, pose, inputs, out = _pose_folder(tmp_path, "corrected.csv")
    shutil.copy(SLIT / "fig6_setup.yaml", out)  # the setup, named as the output
    check_clean_failure(args, cwd=tmp_path, code=EXIT_USAGE, names=out, inputs=[*inputs, out], outputs=[],
                        problem=r"--out would overwrite the setup file .*corrected.csv; calib never writes over")
    assert out.read_text() == (SLIT / "fig6_setup.yaml").read_text()


def test_pose_json_names_its_setup_relative_to_itself(tmp_path):
    """pose --json into a folder writes the setup's name relative to it; correct-path finds it
    from another working folder, and the result is the one --setup gives."""
    work = tmp_path / "cell"
    (work / "runs").mkdir(parents=True)
    shutil.copy(SLIT / "fig6_setup.yaml", work / "runs" / "setup.yaml")
    proc = run_calib("slit", "pose", "--setup", "runs/setup.yaml", "--measurements", SLIT / "fig6_measurements.csv",
                     "--json", "runs/pose.json", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((work / "runs" / "pose.json").read_text())["setup"] == "setup.yaml"
    a = run_calib("slit", "correct-path", "--pose", work / "runs" / "pose.json", "--path", SLIT / "fig6_path.csv",
                  "--out", "a.csv", cwd=tmp_path)
    b = run_calib("slit", "correct-path", "--pose", work / "runs" / "pose.json", "--setup", SLIT / "fig6_setup.yaml",
                  "--path", SLIT / "fig6_path.csv", "--out", "b.csv", cwd=tmp_path)
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    assert f"setup {work / 'runs' / 'setup.yaml'} (named in" in a.stdout
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
