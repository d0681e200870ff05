"""Symbolic links on output in a world-writable sticky folder (such as ``/tmp``): followed only
when owned by the user running calib or by the folder's owner, as the kernel's
``protected_symlinks`` rule does; elsewhere calib writes through links as before.

A link of "another user" is made for real: as root, ``os.lchown`` gives it to another uid;
otherwise a link of ours in the system's ``/tmp`` (root's sticky folder) is looked at by a
calib that runs, in this process, as another uid (``os.geteuid`` replaced).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from badinput import EXIT_INPUT, check_clean_failure, run_calib

from calib.cli._output import Outputs
from calib.errors import InputError
from calib.io import write_atomic
from calib.io.safe import output_path

SLIT = Path(__file__).resolve().parents[2] / "samples" / "slit"
OTHER_UID = 4321
ROOT = os.geteuid() == 0


def _shared(tmp: Path) -> Path:
    shared = tmp / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    return shared


def _victim(tmp: Path) -> Path:
    victim = tmp / "victim.txt"
    victim.write_text("the victim's data\n")
    return victim


def _planted(tmp: Path, monkeypatch, target: Path, name: str = "out.json") -> Path:
    """A link to ``target``, in a world-writable sticky folder, owned by neither the user calib
    runs as nor the folder's owner."""
    if ROOT:
        link = _shared(tmp) / name
        link.symlink_to(target)
        os.lchown(link, OTHER_UID, OTHER_UID)
        return link
    link = Path("/tmp") / f"calib-test-{os.getpid()}-{name}"
    link.symlink_to(target)
    monkeypatch.setattr(os, "geteuid", lambda: os.getuid() + 1)  # calib runs as someone else
    return link


def test_write_atomic_refuses_another_user_s_link_in_a_sticky_folder(tmp_path, monkeypatch):
    victim = _victim(tmp_path)
    link = _planted(tmp_path, monkeypatch, victim)
    try:
        with pytest.raises(PermissionError, match=r"symbolic link owned by another user .* sticky folder"):
            write_atomic(link, "attack")
        with pytest.raises(InputError, match=r"output .*: cannot write: .* not followed"):
            Outputs().file("--json", str(link))
    finally:
        monkeypatch.undo()
        link.unlink()
    assert victim.read_text() == "the victim's data\n"


def test_a_planted_link_to_a_folder_on_the_way_is_refused(tmp_path, monkeypatch):
    victims = tmp_path / "victims"
    victims.mkdir()
    link = _planted(tmp_path, monkeypatch, victims, "dir")
    try:
        with pytest.raises(PermissionError):
            write_atomic(link / "out.json", "attack")
        with pytest.raises(PermissionError):
            output_path(link / ".." / "x" / ".." / link.name / "out.json")
    finally:
        monkeypatch.undo()
        link.unlink()
    assert list(victims.iterdir()) == []


def test_links_of_the_user_or_of_the_folder_s_owner_and_links_elsewhere_are_followed(tmp_path, monkeypatch):
    victim = _victim(tmp_path)
    shared = _shared(tmp_path)
    mine = shared / "mine.json"  # made by this user, who owns the folder too
    mine.symlink_to(victim)
    write_atomic(mine, "mine\n")
    assert victim.read_text() == "mine\n" and mine.is_symlink()
    monkeypatch.setattr(os, "geteuid", lambda: os.getuid() + 1)  # another user follows the folder owner's link
    assert output_path(mine) == str(victim)
    monkeypatch.undo()
    plain = tmp_path / "plain"
    plain.mkdir()  # not world-writable: any link is followed
    elsewhere = plain / "other.json"
    elsewhere.symlink_to(victim)
    if ROOT:
        os.lchown(elsewhere, OTHER_UID, OTHER_UID)
    write_atomic(elsewhere, "through\n")
    assert victim.read_text() == "through\n"
    (shared / "chain.json").symlink_to(elsewhere)  # a chain: each link checked in its own folder
    write_atomic(shared / "chain.json", "chain\n")
    assert victim.read_text() == "chain\n"


def test_cli_refuses_a_planted_link_before_any_work(tmp_path, monkeypatch, capsys):
    victim = _victim(tmp_path)
    link = _planted(tmp_path, monkeypatch, victim)
    args = ["slit", "pose", "--setup", SLIT / "fig6_setup.yaml", "--measurements", SLIT / "fig6_measurements.csv",
            "--json", link]
    problem = (r"cannot write: .* is a symbolic link owned by another user \(uid [0-9]+\) in the world-writable "
               r"sticky folder .*: not followed")
    if not ROOT:  # calib, in this process, as another uid
        from calib.cli.main import main

        try:
            assert main([str(a) for a in args]) == EXIT_INPUT
        finally:
            monkeypatch.undo()
            link.unlink()
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and __import__("re").search(problem, err[0]), err
        assert victim.read_text() == "the victim's data\n"
        return
    check_clean_failure(args, cwd=tmp_path, code=EXIT_INPUT, names=link, problem=problem, inputs=[victim],
                        folders=[link.parent])
    os.lchown(link, os.getuid(), os.getgid())  # the user's own link: written through
    proc = run_calib(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert '"ref_from_body"' in victim.read_text() and link.is_symlink()
