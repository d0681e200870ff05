"""Benchmarks and studies of calib, run as ``python -m synth.study COMMAND``.

Commands:

- ``throughput``: images per second of the command line's image path
  (:func:`calib.views.detect_all` then :func:`calib.views.solve_views`, exactly what
  ``calib extrinsics --mask ... --fix-focal --jobs N`` runs) on the 13 OpenCV
  chessboard photos of ``tests/data/images/opencv_chessboard_9x6``, repeated
  ``--repeat`` times, with ``jobs=1`` and ``jobs=2`` in the same run. Each setting
  is timed twice, in the order 1, 2, 2, 1, so that neither profits from a warm
  cache or a quiet machine more than the other; a row reports the mean of its two
  runs. ``ratio`` is images/s with 2 jobs over images/s with 1 job (the speed-up).

Later issues add ``points``, ``crlb`` and ``speed`` as further subcommands.

Nothing here asserts a speed: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CHESSBOARD = REPO / "tests" / "data" / "images" / "opencv_chessboard_9x6"


# -- throughput ----------------------------------------------------------------------------

def chessboard_inputs(folder: Path = CHESSBOARD):
    """(image paths, mask, camera) of the OpenCV chessboard photos."""
    from calib.camera import load_camera
    from calib.masks import load_mask

    images = sorted(str(p) for p in folder.glob("left*.jpg"))
    if not images:
        raise SystemExit(f"synth.study: error: no left*.jpg photos in {folder}")
    return images, load_mask(folder / "mask.yaml"), load_camera(folder / "left_intrinsics.yml")


def time_batch(images: list, mask, camera, jobs: int) -> float:
    """Seconds to detect and solve every image as ``calib extrinsics --fix-focal --jobs N`` does."""
    from calib.views import detect_all, solve_views

    start = time.perf_counter()
    detected = detect_all(images, mask, jobs=jobs)
    batch = solve_views(detected, mask, camera, method="linear", fix_focal=True, fix_sx=False, pivot="auto")
    seconds = time.perf_counter() - start
    if batch.errors or len(batch.views) != len(images):
        first = batch.errors[0][1] if batch.errors else "views missing"
        raise SystemExit(f"synth.study: error: {len(batch.errors)} of {len(images)} images failed: {first}")
    return seconds


def throughput(repeat: int = 4, jobs_list=(1, 2), folder: Path = CHESSBOARD) -> dict:
    """Time the image path with each number of jobs; see the module docstring.

    Returns
    -------
    dict
        ``{"study": "throughput", "photos", "repeat", "cpus", "rows": [{"jobs", "images", "seconds",
        "images_per_s"}, ...], "ratio"}``; ``seconds`` is the mean of the two runs of a row.
    """
    photos, mask, camera = chessboard_inputs(folder)
    images = photos * repeat
    time_batch(photos[:1], mask, camera, jobs=1)  # warm-up: imports, OpenCV's first-call set-up
    order = list(jobs_list) + list(reversed(jobs_list))  # 1, 2, 2, 1
    runs = {j: [] for j in jobs_list}
    for jobs in order:
        runs[jobs].append(time_batch(images, mask, camera, jobs))
    rows = []
    for jobs in jobs_list:
        seconds = sum(runs[jobs]) / len(runs[jobs])
        rows.append({"jobs": jobs, "images": len(images), "seconds": seconds,
                     "images_per_s": len(images) / seconds})
    by_jobs = {r["jobs"]: r for r in rows}
    ratio = by_jobs[jobs_list[-1]]["images_per_s"] / by_jobs[jobs_list[0]]["images_per_s"]
    return {"study": "throughput", "photos": len(photos), "repeat": repeat, "cpus": os.cpu_count(),
            "rows": rows, "ratio": ratio}


def throughput_table(data: dict) -> str:
    lines = [f"throughput: {data['photos']} OpenCV chessboard photos x {data['repeat']}, "
             f"detect_all + solve_views (--fix-focal), mean of 2 runs, {data['cpus']} CPUs",
             f"{'jobs':>4s}  {'images':>6s}  {'seconds':>8s}  {'images/s':>8s}"]
    for r in data["rows"]:
        lines.append(f"{r['jobs']:4d}  {r['images']:6d}  {r['seconds']:8.3f}  {r['images_per_s']:8.2f}")
    lines.append(f"ratio jobs2/jobs1 (images/s): {data['ratio']:.3f}")
    return "\n".join(lines)


def _cmd_throughput(args) -> int:
    if args.repeat < 1:
        raise SystemExit(f"synth.study: error: --repeat must be at least 1, got {args.repeat}")
    data = throughput(repeat=args.repeat)
    # With --json -, stdout is the JSON alone and the table goes to stderr.
    print(throughput_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    return 0


# -- common --------------------------------------------------------------------------------

def _emit_json(data: dict, target: str | None) -> None:
    if not target:
        return
    if target == "-":
        print(json.dumps(data, indent=2))
        return
    from calib.io import write_json

    write_json(target, data)
    print(f"wrote {target}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m synth.study", description="Benchmarks and studies of calib.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    tp = sub.add_parser("throughput", help="images/s of the CLI image path with 1 and 2 jobs",
                        description="Detect and solve the 13 OpenCV chessboard photos (repeated N times) "
                        "with jobs=1 and jobs=2, timed in the order 1, 2, 2, 1.")
    tp.add_argument("--repeat", type=int, default=4, metavar="N",
                    help="use the 13 photos N times (default 4: 52 images)")
    tp.add_argument("--json", metavar="OUT", help="write the rows and the ratio as JSON to OUT ('-' for stdout)")
    tp.set_defaults(func=_cmd_throughput)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
