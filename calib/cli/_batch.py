"""The image batch of the commands that read mask images (``extrinsics``, ``intrinsics``,
``handeye``): the per-image outputs planned before any work, the detection, and the images that
failed, each said once on stderr.

An image that fails is reported and skipped: it never loses the others. Only when nothing is
left to go on with does the command fail, with the first failure's error (the others printed).
"""

from __future__ import annotations

import sys

from ..targets import Failure, detect_all
from ..targets.views import output_stems
from . import _progress


def plan_image_outputs(outputs, images: list, *, overlay: str | None, points_out: str | None, mask=None) -> dict:
    """One output stem per image, shared by ``--overlay`` (``<stem>.png``, every image) and
    ``--points-out`` (``<stem>.txt``, every view), both folders planned in ``outputs``.

    With ``mask``, images in its ``shots`` (two or more) form one view: its points file is
    ``shots.txt`` (a stem no image gets), not one per shot.

    Returns
    -------
    dict
        Image path -> stem (:func:`calib.targets.views.output_stems`).
    """
    images = list(dict.fromkeys(images))
    shots = [p for p in images if mask is not None and mask.shot_offset(p) is not None]
    combined = len(shots) > 1
    stems = output_stems(images, reserved=("shots",) if combined else ())
    outputs.folder("--overlay", overlay, [stems[p] + ".png" for p in images])
    outputs.folder("--points-out", points_out, [stems[p] + ".txt" for p in images if not (combined and p in shots)]
                   + (["shots.txt"] if combined else []))
    return stems


def detect_images(images: list, mask, jobs: int) -> list:
    """:func:`calib.targets.detect_all` in ``jobs`` processes, with its progress on a terminal
    (:mod:`calib.cli._progress`)."""
    detected = detect_all(images, mask, jobs=jobs, progress=_progress.counter("detecting", "images"))
    _progress.stage(f"solving the views of {len(images)} images")
    return detected


def split_detections(detected: list) -> tuple[list, list]:
    """(path, Detection) of every image in which the mask was found, and a
    :class:`~calib.targets.Failure` for every other one, both in input order."""
    found = [(path, det) for path, det, err in detected if err is None]
    return found, [Failure(path, err) for path, _, err in detected if err is not None]


def report_failures(failures: list, *, fatal: bool) -> None:
    """Print each failure as one ``calib: error:`` line on stderr. With ``fatal`` (nothing was
    solved), raise the first one's error instead of printing it."""
    for failure in failures[1:] if fatal else failures:
        print(f"calib: error: {failure.message}", file=sys.stderr)
    if fatal:
        raise failures[0].error
