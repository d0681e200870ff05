"""Safe writes (reading is :mod:`.read`): writes that never leave a partial file nor replace
what is not a regular file (atomic writes through a temporary file and a rename; FIFOs and
devices written in place), that never follow a symbolic link planted by another user in a
shared sticky folder (:func:`output_path`), and whose temporaries a killed run left behind the
next run removes (:func:`remove_stale`)."""

from __future__ import annotations

import errno
import os
import re
import stat

#: What calib's temporaries are named: ``.calib-PID-XXXXXXXX.tmp`` (PID: the process that made
#: it), files or folders, in the output folder or the system's temporary folder.
STAGED_NAME = re.compile(r"\.calib-([0-9]+)-[A-Za-z0-9_]+\.tmp")


def staged_prefix() -> str:
    """The prefix of this process's temporaries (see :data:`STAGED_NAME`)."""
    return f".calib-{os.getpid()}-"


def output_path(path: str | os.PathLike) -> str:
    """The resolved path of the output ``path`` (as :func:`os.path.realpath`), after checking
    each symbolic link on the way as the kernel's ``protected_symlinks`` rule does.

    A link in a world-writable sticky folder (such as ``/tmp``) is followed only when it is
    owned by the user running calib or by that folder's owner: anyone can plant a link in such
    a folder, and following it would write onto whatever file it names. Links elsewhere are
    followed.

    Raises
    ------
    PermissionError
        A link on the way that the rule refuses (its message names the link and its owner).
    OSError
        A loop of links.
    """
    path = os.fspath(path)
    _check_links(path if os.path.isabs(path) else os.path.join(os.getcwd(), path), 0)
    return os.path.realpath(path)


def _check_links(path: str, depth: int) -> str:
    """Walk ``path`` (absolute, not normalised: ``..`` applies after a link is followed, as in
    the kernel) component by component, checking each link (:func:`output_path`); return
    where it leads (the rest joined as is from the first missing component)."""
    current, parts = os.sep, path.split(os.sep)
    for i, part in enumerate(parts):
        if part in ("", "."):
            continue
        if part == "..":
            current = os.path.dirname(current)
            continue
        candidate = os.path.join(current, part)
        try:
            st = os.lstat(candidate)
        except OSError:  # missing (or no access): nothing more to follow
            return os.path.join(candidate, *parts[i + 1:])
        if not stat.S_ISLNK(st.st_mode):
            current = candidate
            continue
        folder = os.stat(current)
        shared = folder.st_mode & stat.S_ISVTX and folder.st_mode & stat.S_IWOTH
        if shared and st.st_uid not in (os.geteuid(), folder.st_uid):
            raise PermissionError(errno.EACCES, f"{candidate} is a symbolic link owned by another user (uid "
                                  f"{st.st_uid}) in the world-writable sticky folder {current}: not followed",
                                  path)
        if depth >= 40:
            raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), path)
        target = os.readlink(candidate)
        current = _check_links(target if os.path.isabs(target) else os.path.join(current, target), depth + 1)
    return current


def remove_stale(folder: str | os.PathLike, started: float) -> list:
    """Remove the temporaries that a killed calib left in ``folder`` (not below it): entries
    named as :data:`STAGED_NAME`, files or folders (never a link), owned by this user, last
    changed before ``started`` (a :func:`time.time`), whose process is no longer running.
    Returns the paths removed; what cannot be removed is left."""
    import shutil

    try:
        names = os.listdir(folder)
    except OSError:
        return []
    removed = []
    for name in names:
        match = STAGED_NAME.fullmatch(name)
        if match is None or _alive(int(match[1])):
            continue
        path = os.path.join(folder, name)
        try:
            st = os.lstat(path)
            if st.st_uid != os.geteuid() or st.st_mtime >= started:
                continue
            if stat.S_ISDIR(st.st_mode):
                shutil.rmtree(path)
            elif stat.S_ISREG(st.st_mode):
                os.unlink(path)
            else:
                continue
        except OSError:
            continue
        removed.append(path)
    return removed


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (this one included; another user's counts)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0
    return True


def write_atomic(path: str | os.PathLike, content: str | bytes) -> None:
    """Write ``content`` (text or bytes) to ``path`` without ever leaving a partial file or
    replacing anything that is not a regular file.

    - A regular file, or a new one: through a temporary file in the same folder and a rename,
      so that a reader never sees a partial file; an existing file keeps its permissions.
    - A symbolic link: written through. The link's target is replaced (atomically, next to the
      target) and the link stays a link; a dangling link makes its target. But a link that
      another user owns in a world-writable sticky folder is refused (:func:`output_path`).
    - A FIFO, character or block device (``/dev/stdout``, ``/dev/null``): written in place.

    Raises
    ------
    IsADirectoryError
        ``path`` is a folder.
    PermissionError
        A symbolic link on the way that :func:`output_path` refuses.
    OSError
        Any other failure to write (a missing folder, no space left, no permission).
    """
    path = os.fspath(path)
    data = content if isinstance(content, bytes) else content.encode("utf-8")
    real = output_path(path)
    try:
        st = os.stat(path)  # through links, /dev/stdout and /dev/fd/N included
    except FileNotFoundError:
        st = None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        write_in_place(path, data)
        return
    import tempfile  # here, as shutil and csv elsewhere: a command that writes nothing does not import them

    fd, tmp = tempfile.mkstemp(prefix=staged_prefix(), suffix=".tmp", dir=os.path.dirname(real))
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
