"""The ``calib`` command line: dispatch to one module per command, and exit codes.

Exit codes (this module is the only place they are defined):

==  =====================================================================
0   success
1   a batch in which some inputs failed (the others are still written)
2   usage error (bad or missing options)
3   bad input: a missing, empty or malformed file, or invalid values
4   the data cannot determine the result (degenerate geometry, mask not found)
130 interrupted by Ctrl-C (SIGINT); 143 by SIGTERM, 129 by SIGHUP: 128 + the signal's number
==  =====================================================================

Every error is one line on stderr, ``calib: error: <input>: <problem>``; no traceback is shown
and no partial output file is left behind. A signal (Ctrl-C, SIGTERM, SIGHUP) ends the
command the same way (:mod:`calib.cli._signals`). On a terminal, a command that runs more than
two seconds shows what it is doing on stderr (:mod:`calib.cli._progress`); ``--quiet`` turns
that off.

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
from collections.abc import Mapping

from .. import __version__
from ..errors import CalibrationError, DegenerateConfigurationError, InputError, UsageError
from . import _progress, _signals
from ._parsing import CommandParser, ParseError, add_quiet, command_summary

EXIT_OK = 0          # success
EXIT_PARTIAL = 1     # a batch in which some inputs failed; the others were written
EXIT_USAGE = 2       # bad or missing options
EXIT_INPUT = 3       # a missing, empty or malformed file, or an invalid value
EXIT_DEGENERATE = 4  # the data cannot determine the result (or the mask was not found)
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT); SIGTERM and SIGHUP: 128 + their number


def command_module(name: str):
    """The module of the command ``name``, imported on first use (KeyError for another name).

    Each command imports its own machinery (the solvers, scipy, OpenCV's image code); ``calib
    --help`` imports none of them, and ``calib NAME`` only that command's."""
    if name == "extrinsics":
        from . import extrinsics as module
    elif name == "intrinsics":
        from . import intrinsics as module
    elif name == "handeye":
        from . import handeye as module
    elif name == "slit":
        from . import slit as module
    elif name == "render":
        from . import render as module
    elif name == "export":
        from . import export as module
    elif name == "demo":
        from . import demo as module
    else:
        raise KeyError(name)
    return module


class _Commands(Mapping):
    """name -> command module, in the order of ``calib --help``; a module is imported when it is looked up."""

    def __init__(self, names: tuple):
        self._names = names

    def __getitem__(self, name: str):
        if name not in self._names:
            raise KeyError(name)
        return command_module(name)

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


#: The commands, in the order of ``calib --help``: name -> module (imported on lookup: :func:`command_module`).
COMMANDS = _Commands(("extrinsics", "intrinsics", "handeye", "export", "slit", "render", "demo"))


def exit_code(exc: BaseException) -> int:
    """The exit code of an error that a command raised."""
    if isinstance(exc, UsageError):
        return EXIT_USAGE
    if isinstance(exc, InputError):
        return EXIT_INPUT
    if isinstance(exc, (DegenerateConfigurationError, CalibrationError)):
        return EXIT_DEGENERATE
    raise TypeError(f"not an error of calib: {type(exc).__name__}")


def build_parser(commands=None) -> argparse.ArgumentParser:
    """The ``calib`` parser with every command's subparser.

    ``commands``: the names whose subparsers are built in full (default: all); the others
    get a subparser with their summary line alone, read from their module's docstring without
    importing it (what ``calib --help`` shows of them)."""
    full = set(COMMANDS) if commands is None else set(commands)
    parser = CommandParser(prog="calib", description="Camera extrinsics from 2-D/3-D line correspondences "
                           "(Tsai's camera model; paper 2), robot hand-eye calibration, and laser slit-light "
                           "sensors (paper 1).",
                           epilog="run 'calib COMMAND --help' for the options of one command; 'calib demo' to try it")
    parser.add_argument("--version", action="version", version=f"calib {__version__}")
    add_quiet(parser, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CommandParser)
    for name in COMMANDS:
        if name in full:
            COMMANDS[name].add_parser(sub)
        else:
            sub.add_parser(name, help=command_summary(f"{__package__}.{name}"))
    return parser


def _command_named(argv: list) -> list:
    """The command that ``argv`` names, as a list of none or one: its first word that is not an option."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return [first] if first in COMMANDS else []


def main(argv: list[str] | None = None) -> int:
    """Run ``calib`` with the arguments ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_named(argv))  # only the command given is imported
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
    with _signals.handling(), _progress.reporting(command, quiet=args.quiet):
        code = _run(args, command)
        held = _signals.pending()  # a signal that came while an error's outputs were taken back
    return _fail(_signals.exit_status(_signals.Interrupted(held))[1], 128 + held) if held else code


def _run(args, command: str) -> int:
    """Run the parsed command; its exit code (after one line on stderr for an error)."""
    try:
        return EXIT_OK if COMMANDS[args.command].run(args) else EXIT_PARTIAL
    except ParseError as exc:
        return _fail(str(exc), EXIT_USAGE)
    except UsageError as exc:
        return _fail(f"{exc} (see {command} --help)", EXIT_USAGE)
    except CalibrationError as exc:
        return _fail(str(exc), exit_code(exc))
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
        code, message = _signals.exit_status(exc)
        return _fail(message, code)
    except BrokenPipeError:  # e.g. `calib demo | head -1`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    finally:  # throw away what a command left staged (it aborts its own on an exception)
        outputs = sys.modules.get(f"{__package__}._output")  # not imported: nothing staged
        if outputs is not None:
            outputs.abort_all()


def _fail(message: str, code: int) -> int:
    print(f"calib: error: {' '.join(message.split())}", file=sys.stderr)
    return code
