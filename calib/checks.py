"""Validators used at the public boundary (``check_*``, as in pytransform3d).

Each returns a float64 copy of its argument in the expected shape, or raises
:class:`calib.errors.InputError` with a message of the form
"Expected `x` to have shape (N, 3), got (4,)".
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError

#: Largest magnitude of a coordinate: 1e9 mm (1000 km) for points, 1e9 px for pixels. Beyond it
#: a value is a unit or typing error, and squares of it overflow in the solvers.
COORDINATE_LIMIT = 1e9
#: Largest magnitude of any number read from a file (YAML, JSON, CSV): 1e12. A larger value is a
#: typing or unit error in every file calib reads, and its squares and products would overflow.
NUMBER_LIMIT = 1e12


def brief(value, limit: int = 40) -> str:
    """A short printable form of ``value`` for an error message: its ``repr`` (a string in
    quotes), non-printable characters escaped, cut at ``limit`` characters with "...".
    Messages never show more of a file than this.

    >>> brief("x" * 50)
    "'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...'"
    """
    if isinstance(value, str):
        cut = value[:limit]
        return repr(cut)[:-1] + "...'" if len(value) > limit else repr(cut)
    text = repr(value)
    text = text if text.isprintable() else text.encode("unicode_escape").decode("ascii")
    return text if len(text) <= limit else text[:limit] + "..."


def check_array(x, name: str, shape: tuple) -> np.ndarray:
    """Return ``x`` as a finite float64 array of the given shape.

    Parameters
    ----------
    x : array_like
    name : str
        Name used in messages.
    shape : tuple
        Expected shape; ``None`` entries match any length (shown as N).
    """
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"Expected `{name}` to be numeric, got {type(x).__name__} "
                         f"({brief(str(exc), 80)[1:-1]})") from None
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"Expected `{name}` to have shape {want}, got {a.shape}")
    if not np.isfinite(a).all():
        idx = np.argwhere(~np.isfinite(a))[0]
        raise InputError(f"`{name}` has a non-finite value ({a[tuple(idx)]}) at index {tuple(int(i) for i in idx)}")
    return a


def check_numbers(fields: list, line_no: int, limit: float | None = NUMBER_LIMIT) -> list:
    """The fields of one line of a text file as finite floats.

    Parameters
    ----------
    fields : list of str
    line_no : int
        The line's number (1-based), used in messages.
    limit : float or None
        The largest magnitude allowed (default :data:`NUMBER_LIMIT`); None for the caller's own
        check, made before any arithmetic.

    Returns
    -------
    list of float

    Raises
    ------
    InputError
        "line N: 'x' is not a number", a non-finite value (nan, inf), or one over
        :data:`NUMBER_LIMIT` in magnitude.
    """
    out = []
    for f in fields:
        try:
            v = float(f)
        except ValueError:
            raise InputError(f"line {line_no}: {brief(f.strip())} is not a number") from None
        if "_" in f:  # Python's float() reads 1_000 as 1000
            raise InputError(f"line {line_no}: {brief(f.strip())} is not a number")
        if not math.isfinite(v):
            raise InputError(f"line {line_no}: non-finite value {brief(f.strip())}")
        if limit is not None and abs(v) > limit:
            raise InputError(f"line {line_no}: {f.strip()[:40]} is out of range (|value| <= {limit:g})")
        out.append(v)
    return out


def check_correspondences(p_world, uv_px,
                          names: tuple[str, str] = ("p_world", "uv_px")) -> tuple[np.ndarray, np.ndarray]:
    """Validate matched world points and pixels.

    Parameters
    ----------
    p_world : array_like, shape (N, 3)
        Points in the world frame, mm.
    uv_px : array_like, shape (N, 2)
        Their frame-buffer coordinates, px.
    names : (str, str)
        The caller's argument names, used in messages.

    Returns
    -------
    p_world : ndarray, shape (N, 3)
    uv_px : ndarray, shape (N, 2)

    Raises
    ------
    InputError
        Wrong shapes, different N, non-finite values, a magnitude over
        :data:`COORDINATE_LIMIT`, or a repeated world point or pixel (a repeated point makes a line of zero length).
    """
    p = check_array(p_world, names[0], (None, 3))
    uv = check_array(uv_px, names[1], (None, 2))
    for arr, name, unit in ((p, names[0], "mm"), (uv, names[1], "px")):
        big = np.abs(arr) > COORDINATE_LIMIT
        if big.any():
            i, j = np.argwhere(big)[0]
            raise InputError(f"`{name}` value {arr[i, j]:g} at point {i} (0-based) is out of range "
                             f"(|value| <= {COORDINATE_LIMIT:.0e} {unit})")
    if len(p) != len(uv):
        raise InputError(f"Expected `{names[0]}` and `{names[1]}` to have the same N, got {len(p)} and {len(uv)}")
    for arr, what in ((p, "world point"), (uv, "pixel")):
        _check_unique(arr, what)
    return p, uv


def _check_unique(a: np.ndarray, what: str) -> None:
    """Raise on a repeated row of ``a`` (N, k), finite.

    Equal rows have equal keys ``Σ_j w_j a_ij`` (the same elementwise operations on the
    same numbers; not a BLAS product, whose kernels may round rows differently), so when
    the sorted keys are all distinct no row repeats; otherwise (a repeat, or keys that
    collide) one lexicographic sort and a comparison of neighbours decide."""
    if len(a) < 2:
        return
    keys = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        keys += _KEY_WEIGHTS[j] * a[:, j]
    keys.sort()
    if not np.count_nonzero(keys[1:] == keys[:-1]):
        return
    order = np.lexsort(a.T[::-1])
    s = a[order]
    same = np.all(s[1:] == s[:-1], axis=1)
    if same.any():
        dup_value = s[int(np.argmax(same))]  # the smallest repeated row, as np.unique would find it
        rows = np.flatnonzero((a == dup_value).all(axis=1))
        raise InputError(
            f"duplicate {what} {np.array2string(dup_value, separator=', ')} at points {rows[0]} and {rows[1]} "
            "(0-based): every point must be distinct")


#: Weights of the sort keys of :func:`_check_unique` (any fixed, unrelated numbers).
_KEY_WEIGHTS = (1.0, 0.7548776662466927, 0.5698402909980532, 0.4301597090019468)


def check_transform(T, name: str = "transform", tol: float = 1e-6) -> np.ndarray:
    """Validate a 4×4 rigid transform ``a_from_b``.

    Raises
    ------
    InputError
        Wrong shape, a last row other than (0, 0, 0, 1), or a rotation block that
        is not orthonormal with det +1 (to ``tol``).
    """
    T = check_array(T, name, (4, 4))
    if not np.allclose(T[3], [0, 0, 0, 1], atol=tol):
        raise InputError(f"Expected `{name}` to have last row (0, 0, 0, 1), got {T[3].tolist()}")
    R = T[:3, :3]
    if np.abs(R).max() > 2.0:  # not a rotation; and its RᵀR could overflow
        raise InputError(f"Expected the rotation of `{name}` to be orthonormal with det +1 "
                         f"(an entry is {np.abs(R).max():.3g} in magnitude)")
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > tol or np.linalg.det(R) < 0:
        raise InputError(f"Expected the rotation of `{name}` to be orthonormal with det +1 "
                         f"(max |RᵀR − I| = {err:.2g}, det = {np.linalg.det(R):.6g})")
    return T


def check_image_size(image_size) -> tuple[int, int]:
    """``image_size`` as (width, height), two ints > 0, px; raises InputError otherwise."""
    try:
        w, h = (int(v) for v in image_size)
        ok = w > 0 and h > 0 and (w, h) == tuple(image_size)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"Expected `image_size` to be (width, height), two integers > 0 px, got {image_size!r}")
    return w, h
