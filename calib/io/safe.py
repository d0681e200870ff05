"""Safe writes (reading is :mod:`.read`): writes that never leave a partial file nor replace
what is not a regular file (atomic writes through a temporary file and a rename; FIFOs and
devices written in place)."""

from __future__ import annotations

import errno
import os
import stat


def write_atomic(path: str | os.PathLike, content: str | bytes) -> None:
    """Write ``content`` (text or bytes) to ``path`` without ever leaving a partial file or
    replacing anything that is not a regular file.

    - A regular file, or a new one: through a temporary file in the same folder and a rename,
      so that a reader never sees a partial file; an existing file keeps its permissions.
    - A symbolic link: written through. The link's target is replaced (atomically, next to the
      target) and the link stays a link; a dangling link makes its target.
    - A FIFO, character or block device (``/dev/stdout``, ``/dev/null``): written in place.

    Raises
    ------
    IsADirectoryError
        ``path`` is a folder.
    OSError
        Any other failure to write (a missing folder, no space left, no permission).
    """
    path = os.fspath(path)
    data = content if isinstance(content, bytes) else content.encode("utf-8")
    try:
        st = os.stat(path)  # through links, /dev/stdout and /dev/fd/N included
    except FileNotFoundError:
        st = None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        write_in_place(path, data)
        return
    real = os.path.realpath(path)
    import tempfile  # here, as shutil and csv elsewhere: a command that writes nothing does not import them

    fd, tmp = tempfile.mkstemp(prefix=".calib-", suffix=".tmp", dir=os.path.dirname(real))
    try:
        # mkstemp makes 0600: give the file the mode it had, or the usual one
        os.chmod(tmp, stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, real)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_in_place(path: str | os.PathLike | None, data: bytes, *, fd: int | None = None) -> None:
    """Write ``data`` into an existing file that is not a regular file (a FIFO or a device),
    without creating, truncating or replacing it; a FIFO's open waits for its reader. With
    ``fd``, write to that open file descriptor instead (left open)."""
    own = fd is None
    if own:
        fd = os.open(os.fspath(path), os.O_WRONLY | os.O_NOCTTY)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    finally:
        if own:
            os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, data) -> None:
    """Write ``data`` as indented strict JSON (:func:`.strict_json.dumps`: a non-finite number is
    ``null`` with a warning), atomically."""
    from .strict_json import dumps

    write_atomic(path, dumps(data, indent=2) + "\n")
