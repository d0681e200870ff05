"""The views of a rig from image globs: each camera's images, matched across the cameras by the
part of each file name that the glob's ``*`` matched (as mrcal does): ``left*.jpg`` and
``right*.jpg`` pair ``left03.jpg`` with ``right03.jpg`` (placement ``03``)."""

from __future__ import annotations

import glob
import re

from ..errors import InputError

__all__ = ["glob_regex", "match_images"]


def glob_regex(pattern: str) -> re.Pattern:
    """A regular expression that matches what ``glob`` matches of ``pattern``, one group per ``*``.

    Raises
    ------
    InputError
        A pattern without ``*``.
    """
    if "*" not in pattern:
        raise InputError("the glob has no '*': the part of each file name that '*' matches names its "
                         "placement (e.g. 'left*.jpg')", f"--images {pattern}")
    out, i = [], 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "*":
            out.append("([^/]*)")
        elif ch == "?":
            out.append("[^/]")
        elif ch == "[" and "]" in pattern[i + 2:]:
            j = pattern.index("]", i + 2)
            body = pattern[i + 1:j]
            out.append("[" + ("^" + body[1:] if body.startswith("!") else body) + "]")
            i = j
        else:
            out.append(re.escape(ch))
        i += 1
    return re.compile("".join(out))


def match_images(pattern: str) -> dict:
    """The images of one glob: placement key (what its ``*`` parts matched, joined by ``*``) ->
    path, in sorted order.

    Raises
    ------
    InputError
        No ``*``, no file matches, or two files give one key.
    """
    regex = glob_regex(pattern)
    out = {}
    for path in sorted(glob.glob(pattern)):
        m = regex.fullmatch(path)
        if m is None:
            continue
        key = "*".join(m.groups())
        if key in out:
            raise InputError(f"{out[key]} and {path} both give the placement {key!r}", f"--images {pattern}")
        out[key] = path
    if not out:
        raise InputError("no file matches the glob", f"--images {pattern}")
    return out
