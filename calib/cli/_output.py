"""The output files of one command run: planned before any work, put in place together at the end.

A command declares its inputs and its outputs in an :class:`Outputs` plan before it reads or
computes anything: files (``-`` for standard output), folders, and the files each folder will
receive. The plan refuses:

- an output that is one of the inputs (the same path, or the same file through a symbolic or
  hard link), or two outputs that are one file; ``-`` given to two outputs (they would mix on
  standard output), or to a folder option: usage errors (:class:`calib.errors.UsageError`,
  exit 2), since the options given contradict each other;
- an output that cannot be written: its folder missing or read-only, a folder given where a
  file is written, or a file given where a folder is: input errors
  (:class:`calib.errors.InputError`, exit 3).

While the command runs, every file is written into a staging folder ``.calib-PID-*.tmp``
beside its destination (a standard-output, FIFO or device output is staged in the system's
temporary folder). :meth:`Outputs.commit` then puts everything in place, and
:meth:`Outputs.abort` throws the staging away: a run that fails, or that a signal ends, leaves
no file and no new folder behind. Used as a context manager, an :class:`Outputs` commits when
its block ends normally and aborts on an exception. Staging that a killed run left (``kill
-9``) is removed by the next run that stages in that folder: calib's own names, of this user,
older than the run, whose process (the PID in the name) is gone
(:func:`calib.io.safe.remove_stale`).

The commit is all or nothing: each file replaced is kept (a hard link in the staging folder)
until every file is in place, and should one fail, or a signal come, the files already placed
are put back as they were. Only what cannot be taken back is written after the files: FIFOs,
devices and standard output. A ``kill -9`` (or a crash of the machine) between two renames
can still leave some outputs new and the others old, each of them whole.

Putting a file in place never replaces something that is not a regular file:

- a regular file is replaced by one rename (it keeps its permissions);
- a symbolic link is written through: its target is replaced and the link stays a link; but
  a link owned by another user in a world-writable sticky folder (``/tmp``) is refused, as
  the kernel's ``protected_symlinks`` rule does (:func:`calib.io.safe.output_path`);
- a FIFO or a character or block device (``/dev/null``, ``/dev/fd/N``) is written in place;
- this process's standard output (``-``, ``/dev/stdout``, or the file stdout is redirected to)
  and standard error are written through their streams;
- a folder is an error.

Output folders that do not exist are made when their first file is put in place.
"""

from __future__ import annotations

import os
import stat
import sys
import time
import weakref

from ..errors import InputError, UsageError
from ..io import write_in_place
from ..io.safe import output_path, remove_stale, staged_prefix
from . import _progress, _signals

STDOUT = "-"


_LIVE = weakref.WeakSet()  # the Outputs with something staged, not yet committed nor aborted


def abort_all() -> None:
    """:meth:`Outputs.abort` every plan with something staged (the end of a run, however it ends)."""
    for outputs in list(_LIVE):
        outputs.abort()


def _resolved(path: str) -> str:
    """:func:`calib.io.safe.output_path` of an output, its errors an InputError naming it."""
    try:
        return output_path(path)
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None


def _key(path: str) -> tuple:
    """What identifies a file: its device and inode where it exists, else its resolved path."""
    try:
        st = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", st.st_dev, st.st_ino)


def _existing_ancestor(path: str) -> str:
    """The nearest of ``path`` and its parents that exists."""
    while not os.path.lexists(path):
        path = os.path.dirname(path)
    return path


def _kind(path: str) -> str:
    """What ``path`` is, after following links (``/dev/stdout`` and ``/dev/fd/N`` too):

    ``"stdout"`` or ``"stderr"``: this process's standard output or error (a terminal, a pipe
    or a redirected file: written through the stream, never renamed over); ``"special"``: a
    FIFO, socket or device (written in place); ``"folder"``; ``"file"``: a regular file
    (replaced by a rename onto its resolved path); ``"new"``: nothing there yet (or a dangling
    link, whose target will be made).

    Raises
    ------
    OSError
        ``path`` cannot be looked up: a loop of links, a file where a folder should be, no access.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "new"
    for fd, name in ((1, "stdout"), (2, "stderr")):
        try:
            stream = os.fstat(fd)
        except OSError:
            continue
        if (stream.st_dev, stream.st_ino) == (st.st_dev, st.st_ino):
            return name
    if stat.S_ISDIR(st.st_mode):
        return "folder"
    return "file" if stat.S_ISREG(st.st_mode) else "special"


class Outputs:
    """The plan of one run's outputs.

    Parameters
    ----------
    inputs : iterable of (str, str or None)
        Every input, as (what it is, path): ``("points file", "pts.txt")``. None paths are
        skipped.

    Attributes
    ----------
    to_stdout : str or None
        The option whose output is standard output (``-``), if any: the caller then prints
        nothing else on stdout, and ``wrote PATH`` lines go to stderr.
    """

    def __init__(self, inputs=()):
        self._started = time.time()
        self._inputs = {}
        for what, path in inputs:
            if path is not None:
                self._inputs.setdefault(_key(os.fspath(path)), f"{what} {path}")
        self._planned = {}        # key -> option
        self._planned_paths = {}  # key -> path, as given
        self._folders = set()     # realpaths of the planned output folders
        self._staged = {}         # destination as given -> staged path, in the order written
        self._stage_dirs = {}     # existing folder -> its staging folder
        self._created = []        # folders made by commit(), outermost first
        self._stdout_paths = {STDOUT}
        self.to_stdout = None

    @classmethod
    def plan(cls, args, inputs, *, files=(), folders=()) -> Outputs:
        """The plan of a parsed command line: ``inputs`` as for the constructor, and the
        names (argparse ``dest``) of its file and folder output options; options not given
        are skipped. Folders are planned first, so that a file may go into one."""
        outputs = cls(inputs)
        for dest in folders:
            outputs.folder("--" + dest.replace("_", "-"), getattr(args, dest))
        for dest in files:
            outputs.file("--" + dest.replace("_", "-"), getattr(args, dest))
        return outputs

    # -- the plan --------------------------------------------------------------------------

    @property
    def stream(self):
        """Where human-readable lines go: stderr when an output is standard output."""
        return sys.stderr if self.to_stdout else sys.stdout

    def add_input(self, what: str, path: str) -> None:
        """Add an input found after planning (a file named inside another): refused, as in the
        constructor, when it is one of the outputs planned."""
        path = os.fspath(path)
        key = _key(path)
        if key in self._planned:
            raise UsageError(f"output {self._planned_paths[key]}: {self._planned[key]} would overwrite the "
                             f"{what} {path}; calib never writes over an input")
        self._inputs.setdefault(key, f"{what} {path}")

    def file(self, option: str, path: str | None) -> None:
        """Plan the file output of ``option`` (``-``: standard output; None: not given)."""
        if path is None:
            return
        path = os.fspath(path)
        if path != STDOUT:
            _resolved(path)  # a link planted in a shared sticky folder is refused here, before any work
        try:
            kind = "stdout" if path == STDOUT else _kind(path)
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None
        if kind == "stdout":  # '-', or /dev/stdout
            if self.to_stdout:
                raise UsageError(f"{self.to_stdout} and {option} both write to standard output ('-'): "
                                 "give one of them a file")
            self.to_stdout = option
            self._stdout_paths.add(path)
            return
        if kind == "folder":
            raise InputError(f"is a folder; {option} writes a file", f"output {path}")
        self._claim(option, path)
        if kind in ("special", "stderr"):
            if not os.access(path, os.W_OK):
                raise InputError("is not writable", f"output {path}")
            return
        parent = os.path.dirname(os.path.realpath(path))
        if not any(parent == f or parent.startswith(f + os.sep) for f in self._folders):
            if not os.path.isdir(parent):
                raise InputError(f"folder {parent} does not exist", f"output {path}")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(f"folder {parent} is not writable", f"output {path}")

    def folder(self, option: str, path: str | None, names=()) -> None:
        """Plan the output folder of ``option`` and the files ``names`` it will receive."""
        if path is None:
            return
        path = os.fspath(path)
        if path == STDOUT:
            raise UsageError(f"{option} takes a folder; only a file output can be '-' (standard output)")
        real = _resolved(path)
        base = _existing_ancestor(real)
        if not os.path.isdir(base):
            raise InputError("is not a folder" if base == real else f"cannot make the folder: {base} is not a folder",
                             f"output {path}")
        if not os.access(base, os.W_OK | os.X_OK):
            raise InputError(f"folder {base} is not writable", f"output {path}")
        self._folders.add(real)
        for name in names:
            self.file(option, os.path.join(path, name))

    def _claim(self, option: str, path: str) -> None:
        key = _key(path)
        if key in self._inputs:
            raise UsageError(f"output {path}: {option} would overwrite the {self._inputs[key]}; "
                             "calib never writes over an input")
        if key in self._planned:
            other = self._planned[key]
            both = f"{other} and {option} would both write it" if other != option else \
                f"{option} would write it twice"
            raise UsageError(f"output {path}: {both}")
        self._planned[key] = option
        self._planned_paths[key] = path

    # -- writing ---------------------------------------------------------------------------

    def write(self, path: str, writer, *args) -> None:
        """Stage one planned output: ``writer(staged_path, *args)`` writes it now, and
        :meth:`commit` puts it at ``path``. An OSError becomes an InputError naming ``path``."""
        try:
            writer(self._stage(path), *args)
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None

    def write_bytes(self, path: str, content: bytes | str) -> None:
        """Stage ``content`` for ``path`` (a writer for :func:`calib.pictures.write_overlays`)."""
        from ..io import write_atomic

        self.write(path, write_atomic, content)

    def stage_folder(self, path: str) -> str:
        """A staging folder that stands for the planned folder ``path``: files written into
        it are put into ``path`` by :meth:`commit` once named with :meth:`add_staged`."""
        try:
            return self._staging_for(output_path(path), folder=True)
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None

    def add_staged(self, path: str, staged: str) -> None:
        """Name the destination ``path`` of a file written into a :meth:`stage_folder`."""
        self._staged[os.fspath(path)] = os.fspath(staged)

    def _stage(self, path: str) -> str:
        path = os.fspath(path)
        if path in self._staged:  # written again (an image given twice): the last one wins
            return self._staged[path]
        try:
            if path in self._stdout_paths or _kind(path) in ("special", "stderr"):
                import tempfile

                remove_stale(tempfile.gettempdir(), self._started)
                private = tempfile.mkdtemp(prefix=staged_prefix(), suffix=".tmp")
                self._stage_dirs[private] = private
                _LIVE.add(self)
                staged = os.path.join(private, "stdout" if path == STDOUT else os.path.basename(path))
            else:
                staged = self._staging_for(output_path(path))
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None
        self._staged[path] = staged
        return staged

    def _staging_for(self, real: str, *, folder: bool = False) -> str:
        """The staged path of the destination ``real`` (a resolved path): in a staging folder
        made in the nearest existing folder, at the same relative place."""
        anchor = _existing_ancestor(real if folder else os.path.dirname(real))
        if anchor not in self._stage_dirs:
            import tempfile

            remove_stale(anchor, self._started)
            self._stage_dirs[anchor] = tempfile.mkdtemp(prefix=staged_prefix(), suffix=".tmp", dir=anchor)
            _LIVE.add(self)
        staged = os.path.normpath(os.path.join(self._stage_dirs[anchor], os.path.relpath(real, anchor)))
        os.makedirs(staged if folder else os.path.dirname(staged), exist_ok=True)
        return staged

    # -- the end ---------------------------------------------------------------------------

    def commit(self) -> None:
        """Put every staged file in place, all or nothing, then print ``wrote PATH`` for each
        (on :attr:`stream`).

        Files are renamed into place first, each file they replace kept (:meth:`_place`); then
        FIFOs and devices are written (they can fail: ``/dev/full``), then standard output.
        On a failure, or a signal, the files placed are put back as they were (:meth:`_undo`),
        the rest is thrown away, and an InputError names the output. A closed standard output
        (BrokenPipeError) keeps the files: the reader stopped, nothing failed."""
        path, placed = None, []
        try:
            specials, files, stdout = self._sorted()
            with _signals.deferred():  # a signal during the renames is raised after them, and undoes them
                for path, staged, real in files:  # noqa: B007 -- `path` names the output in the except below
                    self._place(staged, real, placed)
            for path, staged, kind in specials:
                with open(staged, "rb") as fh:
                    data = fh.read()
                if kind == "stderr":
                    sys.stderr.flush()
                    write_in_place(None, data, fd=2)
                else:
                    write_in_place(path, data)
            placed_paths = [p for p in self._staged if p not in self._stdout_paths]
            for path, staged in stdout:  # noqa: B007 -- `path` names the output in the except below
                with open(staged, encoding="utf-8") as fh:
                    sys.stdout.write(fh.read())
                sys.stdout.flush()
        except BrokenPipeError:
            self.abort()
            raise
        except OSError as exc:
            self._undo(placed)
            raise InputError(f"cannot write: {exc.strerror or exc}", f"output {path}") from None
        except BaseException:
            self._undo(placed)
            raise
        self._discard_staging()  # with the files replaced, no longer needed
        self._staged.clear()
        self._created.clear()
        for path in placed_paths:
            print(f"wrote {path}", file=self.stream)

    def _sorted(self) -> tuple:
        """The staged outputs by how they are put in place: (specials, files, stdout)."""
        specials, files, stdout = [], [], []
        for path, staged in self._staged.items():
            kind = "stdout" if path in self._stdout_paths else _kind(path)
            if kind == "folder":
                raise InputError("is a folder; calib writes a file there", f"output {path}")
            if kind == "stdout":
                stdout.append((path, staged))
            elif kind in ("special", "stderr"):
                specials.append((path, staged, kind))
            else:
                files.append((path, staged, _resolved(path)))
        return specials, files, stdout

    def _place(self, staged: str, real: str, placed: list) -> None:
        """Rename ``staged`` onto ``real``, keeping the file it replaces (its mode given to the
        new one) as a hard link (else a copy) beside ``staged``; add (real, kept or None) to
        ``placed`` first."""
        import shutil

        self._make_folders(os.path.dirname(real))
        kept = None
        try:
            st = os.stat(real)
        except FileNotFoundError:
            st = None
        if st is not None:
            os.chmod(staged, stat.S_IMODE(st.st_mode))
            kept = staged + ".calib-old"
            try:
                os.link(real, kept)
            except OSError:
                shutil.copy2(real, kept)
        placed.append((real, kept))
        os.replace(staged, real)

    def _undo(self, placed: list) -> None:
        """Put back the files that :meth:`_place` replaced (a new file is removed), then
        :meth:`abort`; no signal cuts it short."""
        with _signals.deferred():
            for real, kept in reversed(placed):
                try:
                    if kept is None:
                        os.unlink(real)
                    else:
                        os.replace(kept, real)
                except OSError:
                    pass
            self.abort()

    def abort(self) -> None:
        """Throw away everything staged and the folders that :meth:`commit` made (if empty)."""
        with _signals.deferred():
            self._discard_staging()
            self._staged.clear()
            for folder in reversed(self._created):
                try:
                    os.rmdir(folder)
                except OSError:
                    pass
            self._created.clear()

    def _make_folders(self, folder: str) -> None:
        missing = []
        while not os.path.lexists(folder):
            missing.append(folder)
            folder = os.path.dirname(folder)
        for f in reversed(missing):
            os.mkdir(f)
            self._created.append(f)

    def _discard_staging(self) -> None:
        import shutil

        for staging in self._stage_dirs.values():
            shutil.rmtree(staging, ignore_errors=True)
        self._stage_dirs.clear()
        _LIVE.discard(self)

    def __enter__(self):
        _progress.stage("writing the outputs")
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False
