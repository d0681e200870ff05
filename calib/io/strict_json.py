"""Strict JSON output: every JSON that calib writes parses with a strict parser (no NaN, no
Infinity). A non-finite number in a result is written as ``null``, and the result's
``warnings`` list says which keys (docs/file-formats.md, "Limits")."""

from __future__ import annotations

import json
import math

import numpy as np


def finite_or_null(data, path: str = "") -> tuple[object, list]:
    """``data`` (nested dicts, lists, tuples, numbers, numpy values) with every non-finite
    number replaced by None, and the key paths (``a.b[2]``) of the replaced numbers."""
    if isinstance(data, dict):
        out, where = {}, []
        for k, v in data.items():
            out[k], w = finite_or_null(v, f"{path}.{k}" if path else str(k))
            where += w
        return out, where
    if isinstance(data, (list, tuple, np.ndarray)):
        out, where = [], []
        for i, v in enumerate(data.tolist() if isinstance(data, np.ndarray) else data):
            item, w = finite_or_null(v, f"{path}[{i}]")
            out.append(item)
            where += w
        return out, where
    if isinstance(data, (float, np.floating)):
        return (float(data), []) if math.isfinite(data) else (None, [path or "value"])
    if isinstance(data, np.integer):
        return int(data), []
    if isinstance(data, np.bool_):
        return bool(data), []
    return data, []


def dumps(data, indent: int | None = 2) -> str:
    """``data`` as strict JSON (``allow_nan=False``). Non-finite numbers become ``null``; when
    ``data`` is a mapping, its ``warnings`` list (made if absent) names them."""
    clean, where = finite_or_null(data)
    if where and isinstance(clean, dict):
        shown = ", ".join(where[:5]) + (f" and {len(where) - 5} more" if len(where) > 5 else "")
        warnings = clean.get("warnings")
        warnings = list(warnings) if isinstance(warnings, list) else []
        warnings.append(f"not a finite number, written as null: {shown}")
        clean["warnings"] = warnings
    return json.dumps(clean, indent=indent, allow_nan=False)
