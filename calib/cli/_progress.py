"""Progress of a command on a terminal: one line on stderr, for a run of more than two seconds.

:func:`reporting` wraps the run of one command. When stderr is a terminal (and ``--quiet`` is
not given), a timer thread draws one line, ``calib intrinsics: fitting 1000 views (14 s)``,
once the run has taken :data:`AFTER_S` seconds, and redraws it in place (a carriage return)
every :data:`TICK_S`; anything else the command prints first erases it, and it is erased when
the run ends. In a pipe or a file nothing at all is shown, so that scripts and tests see no
change.

Commands announce what they do with :func:`stage` (the text of the line) and :func:`counter`
(a ``done/total`` callback, as :func:`calib.targets.detect_all` takes); both do nothing
outside :func:`reporting` or when nothing is shown.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time

AFTER_S = 2.0  # a run shows its progress once it has taken this long
TICK_S = 0.5   # then the line is redrawn this often


class Reporter:
    """The progress line of one run, drawn on ``stream`` by :meth:`draw`.

    Parameters
    ----------
    stream : text stream
        A terminal.
    command : str
        What runs (``calib intrinsics``): the start of the line.
    after_s : float
        The line is drawn only once the run has taken this long.
    clock : callable
        Seconds (monotonic).
    """

    def __init__(self, stream, command: str, *, after_s: float = AFTER_S, clock=time.monotonic):
        self.stream, self.command, self.after_s, self.clock = stream, command, after_s, clock
        self.started = clock()
        self.lock = threading.RLock()
        self.text = "working"
        self.shown = False

    def stage(self, text: str) -> None:
        """What the run does now (shown at the next :meth:`draw`)."""
        with self.lock:
            self.text = text

    def draw(self) -> None:
        """Draw the line in place, if the run has taken :attr:`after_s`."""
        with self.lock:
            elapsed = self.clock() - self.started
            if elapsed < self.after_s:
                return
            self.stream.write(f"\r{self.command}: {self.text} ({int(elapsed)} s)\x1b[K")
            self.stream.flush()
            self.shown = True

    def clear(self) -> None:
        """Erase the line, if drawn (before other output, and at the end)."""
        with self.lock:
            if self.shown:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
                self.shown = False


class Erasing:
    """A text stream that erases the progress line before each write to it."""

    def __init__(self, stream, reporter: Reporter):
        self._stream, self._reporter = stream, reporter

    def write(self, text: str) -> int:
        with self._reporter.lock:
            self._reporter.clear()
            return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


_current: Reporter | None = None


@contextlib.contextmanager
def reporting(command: str, *, quiet: bool = False, stream=None):
    """Show the progress of the run of ``command`` in this block on ``stream`` (default
    stderr) when it is a terminal and not ``quiet``; sys.stdout and sys.stderr erase the line
    before they write."""
    global _current
    stream = sys.stderr if stream is None else stream
    if quiet or not _isatty(stream):
        yield None
        return
    reporter = Reporter(stream, command)
    stop = threading.Event()
    thread = threading.Thread(target=_tick, args=(reporter, stop), name="calib-progress", daemon=True)
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Erasing(sys.stdout, reporter), Erasing(sys.stderr, reporter)
    _current = reporter
    thread.start()
    try:
        yield reporter
    finally:
        stop.set()
        thread.join()
        _current = None
        sys.stdout, sys.stderr = saved
        reporter.clear()


def _tick(reporter: Reporter, stop: threading.Event) -> None:
    if hasattr(signal, "pthread_sigmask"):  # signals go to the main thread, whose waits they cut short
        signal.pthread_sigmask(signal.SIG_BLOCK, {getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                                                  if hasattr(signal, n)})
    while not stop.wait(TICK_S):
        reporter.draw()


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def stage(text: str) -> None:
    """Announce what the current run does now (``fitting 1000 views``)."""
    if _current is not None:
        _current.stage(text)


def counter(text: str, unit: str = ""):
    """A ``progress(done, total)`` callback that shows ``text: done/total unit``, or None
    outside :func:`reporting` (no progress shown)."""
    if _current is None:
        return None
    reporter = _current
    reporter.stage(text)

    def show(done: int, total: int) -> None:
        reporter.stage(f"{text} {done}/{total}{' ' + unit if unit else ''}")
    return show
