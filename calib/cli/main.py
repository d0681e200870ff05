"""The ``calib`` command line: dispatch to one module per command, and exit codes.

Exit codes (this module is the only place they are defined):

==  =====================================================================
0   success
1   a batch in which some inputs failed (the others are still written)
2   usage error (bad or missing options)
3   bad input: a missing, empty or malformed file, or invalid values
4   the data cannot determine the result (degenerate geometry, mask not found)
==  =====================================================================

Every error is one line on stderr, ``calib: error: <input>: <problem>``; no traceback is shown
and no partial output file is left behind.

Each command is a module of this package with a docstring (its ``--help`` description),
``add_parser(sub)`` and ``run(args)``; ``run`` returns True when every input gave a result and
raises a :class:`calib.errors.CalibrationError` or :class:`calib.errors.UsageError` otherwise.

Outputs (:mod:`calib.cli._output`): every command plans its outputs before any work. An output
that is one of the inputs, two outputs that are one file, or ``-`` (standard output) given
twice or to a folder option is a usage error (2); an output that cannot be written is an input
error (3). Files are staged and put in place only when the command succeeds, so a failed run
leaves no file and no new folder; each file put in place is announced by ``wrote PATH`` (on
stderr when an output is ``-``, so that stdout holds that output alone).
"""

from __future__ import annotations

import argparse
import os
import sys

from .. import __version__
from ..errors import CalibrationError, DegenerateConfigurationError, InputError, UsageError
from . import demo, extrinsics, handeye, render, slit
from ._parsing import CommandParser, ParseError

EXIT_OK = 0          # success
EXIT_PARTIAL = 1     # a batch in which some inputs failed; the others were written
EXIT_USAGE = 2       # bad or missing options
EXIT_INPUT = 3       # a missing, empty or malformed file, or an invalid value
EXIT_DEGENERATE = 4  # the data cannot determine the result (or the mask was not found)
EXIT_INTERRUPTED = 130  # Ctrl-C

#: The commands, in the order of ``calib --help``: name -> module.
COMMANDS = {"extrinsics": extrinsics, "handeye": handeye, "slit": slit, "render": render, "demo": demo}


def exit_code(exc: BaseException) -> int:
    """The exit code of an error that a command raised."""
    if isinstance(exc, UsageError):
        return EXIT_USAGE
    if isinstance(exc, InputError):
        return EXIT_INPUT
    if isinstance(exc, (DegenerateConfigurationError, CalibrationError)):
        return EXIT_DEGENERATE
    raise TypeError(f"not an error of calib: {type(exc).__name__}")


def build_parser() -> argparse.ArgumentParser:
    """The ``calib`` parser with every command's subparser."""
    parser = CommandParser(prog="calib", description="Camera extrinsics from 2-D/3-D line correspondences "
                           "(Tsai's camera model; paper 2), robot hand-eye calibration, and laser slit-light "
                           "sensors (paper 1).",
                           epilog="run 'calib COMMAND --help' for the options of one command; 'calib demo' to try it")
    parser.add_argument("--version", action="version", version=f"calib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CommandParser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``calib`` with the arguments ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
    except ParseError as exc:
        return _fail(str(exc), EXIT_USAGE)
    command = " ".join(c for c in ("calib", args.command, getattr(args, "slit_command", None)) if c)
    if extra:  # named with the command they were given to, not the top-level parser
        return _fail(f"unrecognized arguments: {' '.join(extra)} (see {command} --help)", EXIT_USAGE)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    missing = getattr(args, "subcommand_missing", None)  # e.g. `calib slit` alone
    if missing is not None:
        missing.print_help()
        return EXIT_USAGE
    try:
        return EXIT_OK if COMMANDS[args.command].run(args) else EXIT_PARTIAL
    except ParseError as exc:
        return _fail(str(exc), EXIT_USAGE)
    except UsageError as exc:
        return _fail(f"{exc} (see {command} --help)", EXIT_USAGE)
    except CalibrationError as exc:
        return _fail(str(exc), exit_code(exc))
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)
    except BrokenPipeError:  # e.g. `calib demo | head -1`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


def _fail(message: str, code: int) -> int:
    print(f"calib: error: {' '.join(message.split())}", file=sys.stderr)
    return code
