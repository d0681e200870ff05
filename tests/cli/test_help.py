"""Each command's ``--help`` is its module's docstring, and each command module has the
shape that :mod:`calib.cli.main` dispatches to."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from calib.cli import build_parser
from calib.cli.main import COMMANDS


def subparsers(parser: argparse.ArgumentParser) -> dict:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_help_of_a_command_is_its_module_docstring(name):
    module = COMMANDS[name]
    doc = module.__doc__.strip()
    sub = subparsers(build_parser())[name]
    assert sub.description == doc
    assert callable(module.add_parser) and callable(module.run)
    text = subprocess.run([sys.executable, "-m", "calib.cli", name, "--help"], capture_output=True, text=True,
                          check=True).stdout
    assert doc.splitlines()[0] in text  # the summary line, as the user sees it
    assert f"usage: calib {name}" in text


def test_the_top_level_help_lists_each_command_with_its_summary_line():
    text = build_parser().format_help()
    for name, module in COMMANDS.items():
        first = " ".join(module.__doc__.strip().splitlines()[0].rstrip(".").split()[:3])
        assert name in text and first in " ".join(text.split())


def test_a_command_given_no_subcommand_prints_its_help_and_exits_2():
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "slit"], capture_output=True, text=True)
    assert proc.returncode == 2 and "usage: calib slit" in proc.stdout and proc.stderr == ""
