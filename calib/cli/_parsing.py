"""Option parsing shared by the commands: the parser class and the checks of option values.

Every check raises :class:`calib.errors.UsageError` (exit code 2), which :mod:`calib.cli.main`
turns into one line naming the command's ``--help``.
"""

from __future__ import annotations

import argparse
import math

from ..errors import UsageError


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
    parser = sub.add_parser(name, help=summary_line(doc), description=doc, epilog=epilog,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    add_quiet(parser)
    return parser


def add_quiet(parser: argparse.ArgumentParser, default=argparse.SUPPRESS) -> None:
    """Add ``--quiet`` to ``parser``: ``calib``'s (``default`` False) and every command's (not
    set unless given, so that ``calib --quiet COMMAND`` and ``calib COMMAND --quiet`` both count)."""
    parser.add_argument("-q", "--quiet", action="store_true", default=default,
                        help="show no progress on the terminal (shown on stderr, when it is a terminal, "
                        "for a job that runs more than 2 s)")


def summary_line(doc: str) -> str:
    """The one-line summary of a command in ``calib --help``: its docstring's first line, without the full stop."""
    return doc.strip().splitlines()[0].rstrip(".")


def command_summary(module_name: str) -> str:
    """:func:`summary_line` of the module ``module_name``'s docstring, read from its source
    without importing it (its first token is the docstring); the module is imported where
    its source cannot be read."""
    import ast
    import importlib
    import importlib.util
    import tokenize

    spec = importlib.util.find_spec(module_name)
    try:
        with tokenize.open(spec.origin) as fh:
            for tok in tokenize.generate_tokens(fh.readline):
                if tok.type == tokenize.STRING:
                    return summary_line(ast.literal_eval(tok.string))
                if tok.type not in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE):
                    break
    except (OSError, TypeError, SyntaxError, ValueError):
        pass
    return summary_line(importlib.import_module(module_name).__doc__)


def parse_estimate(text: str | None, *, fix_focal: bool) -> tuple | None:
    """The ``--estimate`` list (``f`` and any of :data:`calib.extrinsics.ESTIMABLE`), or None when not given."""
    if text is None:
        return None
    from ..camera.projection import ESTIMABLE  # here, not at the top: `calib --help` needs no solver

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


def check_image_source(args) -> None:
    """The inputs of a command that takes ``--points FILE...`` or ``--mask MASK IMAGE...``: images
    only with --mask, at least one with it, the image-only options (--overlay, --points-out,
    --jobs) not with --points, and --jobs at least 1."""
    if args.points and args.images:
        raise UsageError(f"images are given with --mask, not with --points (got {args.images[0]!r})")
    if args.mask and not args.images:
        raise UsageError("--mask needs at least one IMAGE after the options")
    for name in ("overlay", "points_out", "jobs"):
        if args.points and getattr(args, name) not in (None, 1):
            raise UsageError(f"--{name.replace('_', '-')} applies to --mask images only")
    check_jobs(args.jobs)
