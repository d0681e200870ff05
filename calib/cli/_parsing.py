"""Option parsing shared by the commands: the parser class and the checks of option values.

Every check raises :class:`calib.errors.UsageError` (exit code 2), which :mod:`calib.cli.main`
turns into one line naming the command's ``--help``.
"""

from __future__ import annotations

import argparse
import math

from ..errors import UsageError
from ..extrinsics import ESTIMABLE


class ParseError(UsageError):
    """Options that argparse refuses; the message already names the (sub)command's ``--help``."""


class CommandParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a :class:`ParseError`, one line naming the (sub)command's own help."""

    def error(self, message):
        raise ParseError(f"{message} (see {self.prog} --help)")


def add_command(sub, name: str, module, *, epilog: str | None = None) -> argparse.ArgumentParser:
    """Add the command ``name`` whose module docstring is its ``--help``: the first line is the
    one-line summary in ``calib --help``, the whole docstring the description."""
    doc = module.__doc__.strip()
    return sub.add_parser(name, help=doc.splitlines()[0].rstrip("."), description=doc, epilog=epilog,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def parse_estimate(text: str | None, *, fix_focal: bool) -> tuple | None:
    """The ``--estimate`` list (``f`` and any of :data:`calib.extrinsics.ESTIMABLE`), or None when not given."""
    if text is None:
        return None
    estimate = tuple(dict.fromkeys(e.strip() for e in text.split(",") if e.strip()))
    unknown = [e for e in estimate if e not in ("f", *ESTIMABLE)]
    if unknown:
        raise UsageError(f"--estimate: cannot estimate {unknown[0]!r}; expected any of f,{','.join(ESTIMABLE)}")
    if fix_focal and "f" in estimate:
        raise UsageError("--fix-focal and --estimate f contradict each other: give one of them")
    return estimate


def check_positive(option: str, value: float | None) -> None:
    """``value`` of ``option`` is None or a finite number > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option} must be a number > 0, got {value}")


def check_jobs(jobs: int) -> None:
    """``--jobs`` is at least 1."""
    if jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {jobs}")
