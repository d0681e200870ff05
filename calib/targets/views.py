"""From mask images to views: detection (optionally in a process pool), and the grouping of
z-stage shots into one view (solved one by one by the single-view solver's
``solve_views``, or together by :func:`calib.calibrate_intrinsics`).

- Images listed in the mask's ``shots`` together form **one** view: the points of
  shot k are ``world_from_mask · p_mask + t_k``, a non-coplanar virtual target.
- Every other image is an independent view (a batch).
- A failed image is reported and skipped; it never loses the others.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError, DegenerateConfigurationError, InputError
from .detection import DETECT_MAX_PIXELS, ImageError, detect_file, read_image
from .masks import Mask


@dataclass
class DetectedView:
    """One view as detected (not solved): the points in the view's frame and their pixels.

    A view is one pose of the target: one image, or the z-stage shots of a mask together
    (:func:`views_from_detections`), or the points of a points file.

    Attributes
    ----------
    p_view_mm : ndarray (N, 3)
        The points in the view's frame (the world or mask frame), mm.
    uv_px : ndarray (N, 2)
        Their observed pixels (distorted).
    name : str
        For messages and results (an image path, ``a.png+b.png`` for shots, a points file, "view k").
    images : list of str
        The images it came from (one, or the shots), if any.
    image_size : (int, int) or None
        (width, height) of its images, px.
    detections : list of Detection
        One per image, in the order of ``images`` (empty for points that were not detected).
    """

    p_view_mm: np.ndarray
    uv_px: np.ndarray
    name: str = ""
    images: list = field(default_factory=list)
    image_size: tuple | None = None
    detections: list = field(default_factory=list)


@dataclass(frozen=True)
class Failure:
    """An image (or a view of several shots) that gave no result.

    Attributes
    ----------
    image : str
        The image path, or the view's name (``a.png+b.png``) for shots solved together.
    error : CalibrationError
        Why: an :class:`~calib.errors.InputError` (the image cannot be read) or another
        :class:`~calib.errors.CalibrationError` (the mask was not found, degenerate geometry).
        Its message names the image.
    """

    image: str
    error: CalibrationError

    @property
    def message(self) -> str:
        """The error as one line."""
        return " ".join(str(self.error).split())


def _detect_job(args) -> tuple:
    """(path, Detection or None, CalibrationError or None) of ``args`` = (path, mask) or
    (path, mask, gray), gray the image already read."""
    path, mask, *gray = args
    try:
        return path, detect_file(path, mask, gray=gray[0] if gray else None), None
    except CalibrationError as exc:
        return path, None, exc
    except Exception as exc:  # an OpenCV failure on a strange image must not stop the batch
        return path, None, ImageError(f"{type(exc).__name__}: {' '.join(str(exc).split())}", f"image {path}")


def _default_signals() -> None:
    """In a worker process: SIGINT ignored (Ctrl-C reaches the whole process group; the parent
    stops the workers) and SIGTERM and SIGHUP back to their default action unless they are ignored
    (``nohup``), so that the parent's ``terminate`` ends a worker at once. A handler written in
    Python, inherited through the fork, would run only when the worker's OpenCV call returns
    (seconds to minutes on a large image)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in ("SIGTERM", "SIGHUP"):
        signum = getattr(signal, name, None)
        if signum is not None and signal.getsignal(signum) != signal.SIG_IGN:
            signal.signal(signum, signal.SIG_DFL)


def _worker_start() -> None:
    """Initializer of the ``jobs`` worker processes: the signals of :func:`_default_signals`, and
    every BLAS library (threadpoolctl) on one thread for the worker's life. The workers already
    use one core each; threads of their own would compete with the other workers for the same
    cores. OpenCV's threads are left alone:
    ``cv2.setNumThreads`` in a forked worker, once the parent has run OpenCV's parallel loops,
    waits forever for the parent's pool threads, which a fork does not copy (measured: the
    second ``jobs=2`` batch of the throughput study hung)."""
    from threadpoolctl import threadpool_limits

    _default_signals()
    threadpool_limits(1)


def _child_detection(conn, path: str, mask: Mask, gray: np.ndarray) -> None:
    """The body of :func:`_detect_in_child`'s process: detect, send the result, end."""
    _default_signals()
    conn.send(_detect_job((path, mask, gray)))
    conn.close()


def _detect_in_child(path: str, mask: Mask, gray: np.ndarray) -> tuple:
    """:func:`_detect_job` in a child process, waited for in short steps, so that Ctrl-C
    (KeyboardInterrupt) stops it at once: OpenCV's detectors are C++ calls that return only
    when done (minutes on some large images). On an interrupt, or any other exception here,
    the child is killed before the exception goes on."""
    import multiprocessing  # here: its import (with socket) costs every command's start-up

    context = multiprocessing.get_context()
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_child_detection, args=(send, path, mask, gray), daemon=True)
    child.start()
    send.close()
    try:
        while not receive.poll(0.05):
            if not child.is_alive() and not receive.poll(0):
                return path, None, ImageError(f"the detection process ended without a result (exit code "
                                              f"{child.exitcode})", f"image {path}")
        return receive.recv()
    finally:
        if child.is_alive():
            child.kill()
        child.join()
        receive.close()


def _detect_here(path: str, mask: Mask) -> tuple:
    """:func:`_detect_job` in this process, but an image of more than
    :data:`~calib.targets.detection.DETECT_MAX_PIXELS` pixels in a child process
    (:func:`_detect_in_child`); the image is read here, once."""
    try:
        gray = read_image(path)
    except CalibrationError as exc:
        return path, None, exc
    if gray.size > DETECT_MAX_PIXELS:
        return _detect_in_child(path, mask, gray)
    return _detect_job((path, mask, gray))


def detect_all(paths: list, mask: Mask, *, jobs: int = 1, progress=None) -> list:
    """Detect the mask in every image.

    Ctrl-C (KeyboardInterrupt) stops the detection within a fraction of a second and goes on
    as the exception: with ``jobs`` > 1 the worker processes are terminated; with one job,
    images of more than :data:`~calib.targets.detection.DETECT_MAX_PIXELS` pixels are detected
    in a child process, which is killed (a smaller image stops when OpenCV's current call
    returns, well under a second for a photo, seconds on the hardest images measured).

    Parameters
    ----------
    paths : list of str
    mask : Mask
    jobs : int
        Worker processes (1: in this process), each with BLAS on one thread.
    progress : callable(done, total) or None

    Returns
    -------
    list of (path, Detection or None, CalibrationError or None), in the order of ``paths``.
    """
    out = []
    if jobs <= 1 or len(paths) <= 1:
        for i, path in enumerate(paths):
            out.append(_detect_here(path, mask))
            if progress:
                progress(i + 1, len(paths))
        return out
    import multiprocessing

    pool = multiprocessing.get_context().Pool(jobs, initializer=_worker_start)
    try:
        for i, item in enumerate(pool.imap(_detect_job, [(p, mask) for p in paths], chunksize=1)):
            out.append(item)
            if progress:
                progress(i + 1, len(paths))
        pool.close()
    except BaseException:  # KeyboardInterrupt above all: stop the workers now, not after their images
        pool.terminate()
        raise
    finally:
        pool.join()
    return out


def view_name(images: list) -> str:
    """The name of a view of ``images``: the image's path, or ``a.png+b.png`` for shots together."""
    return images[0] if len(images) == 1 else "+".join(os.path.basename(i) for i in images)


def views_from_detections(detected: list, mask: Mask) -> tuple[list, list]:
    """Views from :func:`detect_all`'s detections: the mask's shots together form one view
    (first), every other image one view.

    Returns
    -------
    views : list of DetectedView
    failures : list of Failure
        The images that failed, in input order.
    """
    failures, shots, singles = [], [], []
    for path, detection, error in detected:
        if error is not None:
            failures.append(Failure(path, error))
        elif mask.shot_offset(path) is not None:
            shots.append((path, detection))
        else:
            singles.append((path, detection))
    views = []
    for group in ([shots] if shots else []) + [[s] for s in singles]:
        images, detections = [p for p, _ in group], [d for _, d in group]
        p = np.vstack([mask.world_points(d.p_mask, mask.shot_offset(path)) for path, d in group])
        uv = np.vstack([d.uv_px for d in detections])
        views.append(DetectedView(p, uv, view_name(images), images, tuple(detections[0].image_size), detections))
    return views, failures


def named(exc: CalibrationError, source: str) -> CalibrationError:
    """The same error with ``source`` (the input it came from) in front of its message."""
    if isinstance(exc, InputError):
        return InputError(str(exc), source)
    if isinstance(exc, DegenerateConfigurationError):
        return type(exc)(f"{source}: {exc}", rank=exc.rank, condition_number=exc.condition_number)
    return type(exc)(f"{source}: {exc}")


def output_stems(paths: list, reserved: tuple = ()) -> dict:
    """A distinct output file stem for every image path, the same for every per-image output.

    1. The image's own stem (``left01`` for ``a/left01.jpg``) where no other image and no
       ``reserved`` name has it.
    2. Where two images share one, their paths relative to the folder they share, without
       the extension, separators as ``__`` (``a/x.png``, ``b/x.png`` -> ``a__x``, ``b__x``).
    3. Images that differ only in their extension (``x.jpg``, ``x.png``) keep it:
       ``x.jpg``, ``x.png`` (overlays ``x.jpg.png``, ``x.png.png``).
    4. A stem still taken (names that differ only in case, ``a__x.png`` beside ``a/x.png``, a
       reserved name) gets ``-2``, ``-3``... in the order of ``paths``.

    Parameters
    ----------
    paths : list of str
        Image paths; one given twice gets one stem.
    reserved : tuple of str
        Stems that other outputs use (``shots`` for the combined view's points file).

    Returns
    -------
    dict
        Image path -> stem. No two are equal, even ignoring case, and none is reserved.
    """
    paths = list(dict.fromkeys(paths))
    stems = {p: os.path.splitext(os.path.basename(p))[0] for p in paths}
    counts = {}
    for stem in stems.values():
        counts[stem] = counts.get(stem, 0) + 1
    clash = [p for p in paths if counts[stems[p]] > 1]
    if clash:
        root = os.path.commonpath([os.path.dirname(os.path.abspath(p)) for p in clash])
        bare = {p: os.path.splitext(os.path.abspath(p))[0] for p in clash}
        twins = {b for b in bare.values() if list(bare.values()).count(b) > 1}
        for p in clash:
            rel = os.path.relpath(os.path.abspath(p), root)
            stems[p] = (rel if bare[p] in twins else os.path.splitext(rel)[0]).replace(os.sep, "__")
    taken = {r.casefold() for r in reserved}
    out = {}
    for p in paths:
        stem, k = stems[p], 1
        while (stem if k == 1 else f"{stem}-{k}").casefold() in taken:
            k += 1
        out[p] = stem if k == 1 else f"{stem}-{k}"
        taken.add(out[p].casefold())
    return out
