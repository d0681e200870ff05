"""Points files: one world point and its pixel per line.

Forms:

- Tsai's text format: one point a line, ``xw yw zw Xf Yf`` (mm, mm, mm, px, px),
  separated by spaces, tabs or commas; ``#`` starts a comment.
- CSV whose first line is the header ``x,y,z,u,v`` (extra columns such as ``id``
  are allowed and ignored).
"""

from __future__ import annotations

import os

import numpy as np

from ..checks import COORDINATE_LIMIT, brief, check_numbers
from ..errors import InputError
from .read import csv_fields, read_text
from .safe import write_atomic

_CSV_COLUMNS = ("x", "y", "z", "u", "v")


def load_points(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a points file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    p_world : ndarray, shape (N, 3)
        World points, mm.
    uv_px : ndarray, shape (N, 2)
        Observed pixels, px.

    Raises
    ------
    InputError
        Missing or empty file, a wrong column count, a non-number, a non-finite value
        or one over :data:`COORDINATE_LIMIT` in magnitude; the message names the file and
        the line.
    """
    path = os.fspath(path)
    text = read_text(path, f"points file {path}")
    try:
        rows = _parse(text)
    except InputError as exc:
        raise exc.with_source(f"points file {path}") from None
    data = np.array(rows, dtype=float).reshape(-1, 5)
    return data[:, :3].copy(), data[:, 3:].copy()


def _parse(text: str) -> list:
    lines = [(i + 1, line.split("#", 1)[0].strip()) for i, line in enumerate(text.splitlines())]
    if not any(line for _, line in lines):
        raise InputError("no points (the file is empty)" if not text.strip() else "no points (only comments)")
    lines = [(no, line) for no, line in lines if line]
    first = [f.strip().lower() for f in lines[0][1].split(",")]
    if set(first) & set(_CSV_COLUMNS):
        return _parse_csv(lines)
    rows = []
    for no, line in lines:
        fields = line.replace(",", " ").split()
        if len(fields) != 5:
            raise InputError(f"line {no}: expected 5 columns (xw yw zw Xf Yf), got {len(fields)}")
        rows.append(_point(fields, no))
    _check_repeats(rows, [no for no, _ in lines])
    return rows


def _check_repeats(rows: list, line_numbers: list) -> None:
    """A repeated world point or pixel makes a zero-length line: name both lines."""
    for cols, what in ((slice(0, 3), "world point"), (slice(3, 5), "pixel")):
        seen = {}
        for row, no in zip(rows, line_numbers):
            key = tuple(row[cols])
            if key in seen:
                raise InputError(f"line {no}: duplicate {what} {list(key)} (also on line {seen[key]}): "
                                 "every point must be distinct")
            seen[key] = no


def _parse_csv(lines: list) -> list:
    header_no, header = lines[0]
    names = [h.strip().lower() for h in csv_fields(header, header_no)]
    missing = [c for c in _CSV_COLUMNS if c not in names]
    if missing:
        raise InputError(f"line {header_no}: CSV header must name the columns x,y,z,u,v; "
                         f"missing {','.join(missing)} in {brief(header)}")
    idx = [names.index(c) for c in _CSV_COLUMNS]
    rows = []
    for no, line in lines[1:]:
        fields = csv_fields(line, no)
        if len(fields) != len(names):
            raise InputError(f"line {no}: expected {len(names)} columns as in the header, got {len(fields)}")
        rows.append(_point([fields[i] for i in idx], no))
    if not rows:
        raise InputError("no points (only a header)")
    _check_repeats(rows, [no for no, _ in lines[1:]])
    return rows


def _point(fields: list, no: int) -> list:
    """The five numbers of a points-file line, each finite and within :data:`COORDINATE_LIMIT`."""
    row = check_numbers(fields, no, limit=None)  # COORDINATE_LIMIT, below
    for k, v in enumerate(row):
        if abs(v) > COORDINATE_LIMIT:
            what, unit = ("world coordinate", "mm") if k < 3 else ("pixel coordinate", "px")
            raise InputError(f"line {no}: {what} {fields[k].strip()} is out of range (|value| <= "
                             f"{COORDINATE_LIMIT:.0e} {unit})")
    return row


def save_points(path: str | os.PathLike, p_world: np.ndarray, uv_px: np.ndarray, *, header: str = "") -> None:
    """Write a points file in Tsai's ``xw yw zw Xf Yf`` format, atomically.

    Parameters
    ----------
    path : str or path-like
    p_world : ndarray, shape (N, 3), mm
    uv_px : ndarray, shape (N, 2), px
    header : str
        Comment lines to put first (each is prefixed with ``#``).
    """
    lines = [f"# {h}" for h in header.splitlines()] + ["# xw_mm yw_mm zw_mm Xf_px Yf_px"]
    lines += [" ".join(f"{v:.17g}" for v in row) for row in np.hstack([p_world, uv_px])]  # round-trips exactly
    write_atomic(path, "\n".join(lines) + "\n")
