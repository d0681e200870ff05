"""Images/s of the CLI image path with 1 and 2 jobs.

Detect and solve the 13 OpenCV chessboard photos (repeated N times) with jobs=1 and jobs=2,
timed in the order 1, 2, 2, 1.

The image path is calib.targets.detect_all then calib.targets.solve_views, exactly what
"calib extrinsics --mask ... --fix-focal --jobs N" runs, on the photos
opencv_chessboard_9x6/left*.jpg (with its mask.yaml and left_intrinsics.yml) under --data
(tests/data/images in a calib checkout), repeated --repeat times. Each setting is timed
twice, in the order 1, 2, 2, 1, so that neither profits from a warm cache or a quiet machine
more than the other; a row reports the mean of its two runs. "ratio" is images/s with 2 jobs
over images/s with 1 job (the speed-up). Nothing asserts a speed: the numbers depend on the machine.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from synth.studies._common import (
    IMAGES_IN_CHECKOUT,
    MissingDataError,
    add_data,
    add_json,
    add_study,
    data_folder,
    emit_json,
    fail,
    print_table,
    report_missing,
)

NAME = "throughput"
#: The photos' folder under --data.
CHESSBOARD = "opencv_chessboard_9x6"
#: What the study needs, for its missing-data error.
NEEDS = (f"the 13 OpenCV chessboard photos {CHESSBOARD}/left*.jpg with mask.yaml and left_intrinsics.yml "
         f"({IMAGES_IN_CHECKOUT}/{CHESSBOARD} in a calib checkout; give their parent folder as --data DIR)")


def chessboard_inputs(folder: Path):
    """(image paths, mask, camera) of the OpenCV chessboard photos in ``folder``; MissingDataError
    when the photos or their mask and camera files are not there."""
    from calib.camera import load_camera
    from calib.targets import load_mask

    folder = Path(folder)
    images = sorted(str(p) for p in folder.glob("left*.jpg"))
    if not images:
        raise MissingDataError(f"no left*.jpg photos in {folder}")
    for name in ("mask.yaml", "left_intrinsics.yml"):
        if not (folder / name).is_file():
            raise MissingDataError(f"no {name} in {folder}")
    return images, load_mask(folder / "mask.yaml"), load_camera(folder / "left_intrinsics.yml")


def time_batch(images: list, mask, camera, jobs: int) -> float:
    """Seconds to detect and solve every image as ``calib extrinsics --fix-focal --jobs N`` does."""
    from calib.targets import detect_all, solve_views

    start = time.perf_counter()
    detected = detect_all(images, mask, jobs=jobs)
    batch = solve_views(detected, mask, camera, method="linear", fix_focal=True, fix_sx=False, pivot="auto")
    seconds = time.perf_counter() - start
    if batch.errors or len(batch.views) != len(images):
        first = batch.errors[0][1] if batch.errors else "views missing"
        fail(f"{len(batch.errors)} of {len(images)} images failed: {first}")
    return seconds


def throughput(repeat: int = 4, jobs_list=(1, 2), folder: Path | None = None) -> dict:
    """Time the image path with each number of jobs; see the module docstring.

    Parameters
    ----------
    folder : path, optional
        The photos' folder (default: ``opencv_chessboard_9x6`` of the checkout's test photos).

    Raises
    ------
    MissingDataError
        When the photos, or their mask and camera files, are not in the folder (or, without
        ``folder``, synth is not imported from a calib checkout).

    Returns
    -------
    dict
        ``{"study": "throughput", "photos", "repeat", "cpus", "rows": [{"jobs", "images", "seconds",
        "images_per_s"}, ...], "ratio"}``; ``seconds`` is the mean of the two runs of a row.
    """
    photos, mask, camera = chessboard_inputs(data_folder(None) / CHESSBOARD if folder is None else folder)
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


def add_parser(sub) -> None:
    tp = add_study(sub, NAME, __doc__)
    tp.add_argument("--repeat", type=int, default=4, metavar="N",
                    help="use the 13 photos N times (default 4: 52 images)")
    add_data(tp, f"{CHESSBOARD}/ (the OpenCV chessboard photos)")
    add_json(tp, "the rows and the ratio")


def run(args) -> int:
    if args.repeat < 1:
        fail(f"--repeat must be at least 1, got {args.repeat}")
    try:
        data = throughput(repeat=args.repeat, folder=data_folder(args.data) / CHESSBOARD)
    except MissingDataError as exc:
        return report_missing(NAME, NEEDS, exc)
    print_table(throughput_table(data), args)  # with --json -, stdout is the JSON alone
    emit_json(data, args.json)
    return 0
