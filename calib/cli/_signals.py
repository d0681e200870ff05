"""Signals: SIGTERM and SIGHUP end a command as Ctrl-C does.

:func:`handling` installs, for the run of one command, a handler of SIGINT, SIGTERM and SIGHUP
that raises :class:`Interrupted` (a KeyboardInterrupt, so that every cleanup that Ctrl-C runs,
the staged outputs thrown away above all, runs for the other two as well); ``calib`` then
exits with 128 + the signal's number (130, 143, 129) and one line on stderr. A signal that is
ignored when calib starts (``nohup`` ignores SIGHUP) stays ignored.

Inside :func:`deferred` (putting outputs in place, or taking them back) a signal is held and
raised when the block ends, so that the block is never cut in the middle. A process forked
from calib (a detection worker) that gets one of these signals ends as the signal's default.
"""

from __future__ import annotations

import contextlib
import os
import signal

#: The signals handled, by name (those that this platform has).
NAMES = ("SIGINT", "SIGTERM", "SIGHUP")


class Interrupted(KeyboardInterrupt):
    """A signal that ends the command: ``signum`` is its number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _State:
    pid = None        # the process that installed the handlers
    depth = 0         # nesting of deferred()
    pending = None    # a signal held by deferred()


def _handler(signum, frame):
    if os.getpid() != _State.pid:  # a forked child: end as the signal's default action does
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _State.depth:
        _State.pending = _State.pending or signum
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def handling():
    """Handle the signals of :data:`NAMES` in this block (in the main thread; elsewhere, or
    for a signal ignored already, nothing changes); the previous handlers come back after it."""
    previous = {}
    _State.pid, _State.pending = os.getpid(), None
    for name in NAMES:
        signum = getattr(signal, name, None)
        if signum is None or signal.getsignal(signum) == signal.SIG_IGN:
            continue
        try:
            previous[signum] = signal.signal(signum, _handler)
        except ValueError:  # not the main thread
            break
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


@contextlib.contextmanager
def deferred():
    """Hold the handled signals in this block; one that came is raised as it ends (when it ends
    on an exception, that exception goes on and the signal stays in :func:`pending`)."""
    _State.depth += 1
    try:
        yield
    finally:
        _State.depth -= 1
    if not _State.depth and _State.pending:
        signum, _State.pending = _State.pending, None
        raise Interrupted(signum)


def pending() -> int | None:
    """The signal held by :func:`deferred` and not raised yet (its number), if any; cleared."""
    signum, _State.pending = _State.pending, None
    return signum


def exit_status(exc: KeyboardInterrupt) -> tuple:
    """(exit code, message) of a command ended by ``exc``: 128 + the signal's number."""
    signum = getattr(exc, "signum", signal.SIGINT)
    if signum == signal.SIGINT:
        return 128 + signum, "interrupted"
    return 128 + signum, f"interrupted by {signal.Signals(signum).name}"
