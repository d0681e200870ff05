"""What the studies share: registering a study with its docstring as --help, --seed and
--json, the table on stdout (stderr with ``--json -``), the JSON output, the parsing of
comma-separated lists, thread limits of OpenCV and BLAS, and where the test photos are.

Package-private: only the modules of :mod:`calib_synth.studies` import it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from pathlib import Path

#: The root of the calib checkout this file is in (meaningful only when :func:`checkout_images`
#: finds the photos there: an installed wheel has no tests/ folder).
CHECKOUT = Path(__file__).resolve().parents[2]
#: Where the test photos are in a calib checkout, relative to its root.
IMAGES_IN_CHECKOUT = "tests/data/images"
#: The exit code of a study whose input data is not there (as calib's input errors).
EXIT_NO_DATA = 3


# -- parsers ---------------------------------------------------------------------------------

def add_study(sub, name: str, doc: str) -> argparse.ArgumentParser:
    """Add the study ``name`` whose module docstring ``doc`` is its --help: the first line (without
    its final full stop) is the one-line summary of ``python -m calib_synth.study --help``, the whole
    docstring the description."""
    doc = doc.strip()
    return sub.add_parser(name, help=doc.splitlines()[0].rstrip("."), description=doc,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def add_seed(parser: argparse.ArgumentParser, help: str = "seed (default 0)") -> None:
    """``--seed K`` (int, default 0)."""
    parser.add_argument("--seed", type=int, default=0, metavar="K", help=help)


def add_json(parser: argparse.ArgumentParser, what: str = "the rows") -> None:
    """``--json OUT``: write ``what`` as JSON to OUT, '-' for stdout (see :func:`emit_json`)."""
    parser.add_argument("--json", metavar="OUT", help=f"write {what} as JSON to OUT ('-' for stdout)")


# -- output ----------------------------------------------------------------------------------

def table_stream(args):
    """Where the table goes: stderr with ``--json -`` (so that stdout is the JSON alone), else stdout."""
    return sys.stderr if getattr(args, "json", None) == "-" else sys.stdout


def print_table(text: str, args) -> None:
    """Print a study's table to :func:`table_stream`."""
    print(text, file=table_stream(args))


def emit_json(data: dict, target: str | None) -> None:
    """Write ``data`` as JSON to ``target`` (a path, printing ``wrote PATH``), to stdout for '-',
    or nowhere for None."""
    if not target:
        return
    if target == "-":
        print(json.dumps(data, indent=2))
        return
    from calib.io import write_json

    write_json(target, data)
    print(f"wrote {target}")


def fmt(v, spec: str) -> str:
    """``format(v, spec)``, or "-" right-aligned to the spec's width when v is None."""
    return format(v, spec) if v is not None else "-".rjust(int(spec.split(".")[0] or 0))


def fail(message: str):
    """Stop the study with the one line ``calib_synth.study: error: MESSAGE`` (exit code 1)."""
    raise SystemExit(f"calib_synth.study: error: {message}")


# -- option values -----------------------------------------------------------------------------

def int_list(text: str) -> list:
    """argparse type: comma-separated positive integers (``--n-list 5,6,8``)."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def positive_list(text: str) -> list:
    """argparse type: comma-separated finite numbers > 0 (``--sigmas 0.1,0.5``)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or not all(v > 0 and v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def float_list(text: str) -> list:
    """argparse type: comma-separated numbers (``--fractions 0.1,0.2``)."""
    return [float(x) for x in text.split(",")]


def positive_sizes(text: str) -> list:
    """Comma-separated finite numbers > 0, checked when the study runs (a one-line error, exit 1)."""
    try:
        vals = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        fail(f"expected comma-separated numbers, got {text!r}")
    if not vals or any(not (v > 0 and math.isfinite(v)) for v in vals):
        fail(f"expected numbers > 0, got {text!r}")
    return vals


def deg_mm_levels(text: str) -> list:
    """argparse type: ``DEG,MM[;DEG,MM...]``, a list of (deg, mm) pairs."""
    try:
        out = []
        for item in text.split(";"):
            deg, mm = (float(v) for v in item.split(","))
            out.append((deg, mm))
        return out
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected DEG,MM[;DEG,MM...], got {text!r}") from None


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def non_negative(text: str) -> float:
    """argparse type: a number >= 0."""
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return v


# -- data --------------------------------------------------------------------------------------

class MissingDataError(FileNotFoundError):
    """A study's input photos are not where it looked; the message is the one line to print."""


def checkout_images() -> Path | None:
    """The test photos (``tests/data/images``) of the calib checkout calib_synth is imported from, or None
    when calib_synth is not imported from a checkout (an installed wheel) or the folder is missing."""
    folder = CHECKOUT / IMAGES_IN_CHECKOUT
    if (CHECKOUT / "pyproject.toml").is_file() and (CHECKOUT / "calib").is_dir() and folder.is_dir():
        return folder
    return None


def add_data(parser: argparse.ArgumentParser, holds: str) -> None:
    """``--data DIR`` (default: the checkout's tests/data/images, see :func:`checkout_images`)."""
    parser.add_argument("--data", default=None, metavar="DIR",
                        help=f"folder holding {holds}; default {IMAGES_IN_CHECKOUT} of the calib checkout that "
                        "calib_synth is imported from")


def data_folder(data) -> Path:
    """``--data``'s folder, or the checkout's photos when it was not given; MissingDataError when
    it was not given and calib_synth is not in a checkout."""
    if data is not None:
        return Path(data)
    found = checkout_images()
    if found is None:
        raise MissingDataError(f"no --data DIR given and calib_synth is not imported from a calib checkout (no "
                               f"{IMAGES_IN_CHECKOUT} next to it)")
    return found


def report_missing(name: str, needs: str, exc: Exception) -> int:
    """Print the one-line error of a study whose photos are missing; return :data:`EXIT_NO_DATA`."""
    print(f"calib_synth.study: error: {name} needs {needs}: {exc}", file=sys.stderr)
    return EXIT_NO_DATA


# -- threads -----------------------------------------------------------------------------------

@contextlib.contextmanager
def limited_threads(threads: int | None):
    """Limit OpenCV (``cv2.setNumThreads``) and the BLAS libraries loaded in this process
    (threadpoolctl: numpy's, scipy's and OpenCV's OpenBLAS) to ``threads`` threads (None: leave
    them), restoring them on exit; yields the file names of the BLAS libraries limited.

    numpy and scipy each load their own OpenBLAS before this can run, so the environment
    variables (OPENBLAS_NUM_THREADS, ...) would come too late; threadpoolctl finds the loaded
    libraries and calls their own thread setters. scipy's LAPACK is imported first, so that its
    BLAS is among them."""
    import cv2
    import scipy.linalg.lapack  # noqa: F401  (loads scipy's BLAS)
    from threadpoolctl import threadpool_info, threadpool_limits

    previous = cv2.getNumThreads()
    if threads is not None:
        cv2.setNumThreads(int(threads))
    try:
        if threads is None:
            yield []
        else:
            names = [os.path.basename(i["filepath"]) for i in threadpool_info() if i["user_api"] == "blas"]
            with threadpool_limits(limits=int(threads), user_api="blas"):
                yield names
    finally:
        cv2.setNumThreads(previous)


def load_average() -> float | None:
    """The 1-minute load average, or None where the system does not report it."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def goal_lines(goals: list, unit: str = "") -> list:
    """The table lines of a study's goals: ``goal: TEXT: met|NOT met|not measured (VALUE<unit>)``,
    from dicts with the keys ``goal``, ``met`` (bool or None) and ``value`` (float or None)."""
    lines = []
    for goal in goals:
        state = "not measured" if goal["met"] is None else "met" if goal["met"] else "NOT met"
        value = "" if goal["value"] is None else f" ({goal['value']:.2f}{unit})"
        lines.append(f"goal: {goal['goal']}: {state}{value}")
    return lines
