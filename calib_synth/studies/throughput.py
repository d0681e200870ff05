"""Images/s of the CLI image path with 1 and 2 jobs; detection time against OpenCV's.

Detect and solve the 13 OpenCV chessboard photos (repeated N times) with jobs=1 and jobs=2,
timed in the order 1, 2, 2, 1.

The image path is calib.targets.detect_all then calib.extrinsics.solve_views, exactly what
"calib extrinsics --mask ... --fix-focal --jobs N" runs, on the photos
opencv_chessboard_9x6/left*.jpg (with its mask.yaml and left_intrinsics.yml) under --data
(tests/data/images in a calib checkout), repeated --repeat times. Each setting is timed
twice, in the order 1, 2, 2, 1, so that neither profits from a warm cache or a quiet machine
more than the other; a row reports the mean of its two runs. "ratio" is images/s with 2 jobs
over images/s with 1 job (the speed-up). Nothing asserts a speed: the numbers depend on the machine.

Detection: on each photo set found under --data (opencv_chessboard_9x6 left*.jpg and, if there,
right*.jpg, circles_symmetric_5x6,
circles_asymmetric_4x11, rosi_10x10), every image is detected by calib.targets.detect and by
its OpenCV peers in turn (chessboard: findChessboardCorners + cornerSubPix, and
findChessboardCornersSB with its default flags; circle grids: findCirclesGrid with its default
blob detector, on the inverted image too if that fails), --detection-repeat times; an image's
time is its best; a row gives the images each finds, the median time per image and the ratio
calib / peer of the medians. For the circle grids it also gives each detector's accuracy: the
median over the images of the per-view homography RMS, px (the RMS distance of the centres from
the best homography image of the mask's points).

Batch: "calib extrinsics --fix-focal" on the 13 photos against a plain OpenCV script
(findChessboardCorners + cornerSubPix + solvePnP with left_intrinsics.yml), each as a fresh
process (imports included), alternated --processes times; the ratio is the median of the
pairs' ratios. Both run with Python's bytecode cache on (in a temporary folder, after one
untimed run of each), as an installed calib runs: with PYTHONDONTWRITEBYTECODE set, calib's
modules, unlike numpy's and OpenCV's installed ones, would be compiled again by every process.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

from calib.errors import MaskNotFoundError
from calib_synth.studies._common import (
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
    from calib.extrinsics import solve_views
    from calib.targets import detect_all

    start = time.perf_counter()
    detected = detect_all(images, mask, jobs=jobs)
    batch = solve_views(detected, mask, camera, method="linear", fix_focal=True, fix_sx=False, pivot="auto")
    seconds = time.perf_counter() - start
    if batch.errors or len(batch.views) != len(images):
        first = batch.errors[0].message if batch.errors else "views missing"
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
        ``folder``, calib_synth is not imported from a calib checkout).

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


#: (folder under --data, image glob, label); each folder holds its mask.yaml.
DETECTION_SETS = (
    (CHESSBOARD, "left*.jpg", "OpenCV chessboard 9x6"),
    (CHESSBOARD, "right*.jpg", "OpenCV chessboard right"),  # not in the checkout
    ("circles_symmetric_5x6", "*.png", "symmetric circles 5x6"),
    ("circles_asymmetric_4x11", "*.png", "asymmetric circles 4x11"),
    ("rosi_10x10", "*.png", "ROS-I 10x10 origin dot"),
)

#: The plain OpenCV peer of "calib extrinsics --fix-focal": argv = camera file, mask's (cols, rows,
#: spacing), images.
PLAIN_OPENCV = """
import sys
import cv2
import numpy as np
fs = cv2.FileStorage(sys.argv[1], cv2.FILE_STORAGE_READ)
K, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
cols, rows, s = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
obj = np.zeros((rows * cols, 3), np.float32)
obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * s
for f in sys.argv[5:]:
    g = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, c = cv2.findChessboardCorners(g, (cols, rows), flags=flags)
    c = cv2.cornerSubPix(g, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-3))
    ok, rvec, tvec = cv2.solvePnP(obj, c, K, d)
    print(f, rvec.ravel(), tvec.ravel())
"""


def _chessboard_classic(gray, mask):
    found, corners = cv2.findChessboardCorners(
        gray, mask.pattern_size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if found:
        cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-3))
    return bool(found)


def _chessboard_sb(gray, mask):
    return bool(cv2.findChessboardCornersSB(gray, mask.pattern_size)[0])


def _circles_grid(gray, mask):
    return _circles_centres(gray, mask) is not None


def _circles_centres(gray, mask):
    """findCirclesGrid's centres (N, 2), on the image or else its inverse; None when not found."""
    flag = cv2.CALIB_CB_ASYMMETRIC_GRID if mask.type == "acircles" else cv2.CALIB_CB_SYMMETRIC_GRID
    for image in (gray, 255 - gray):
        found, centres = cv2.findCirclesGrid(image, mask.pattern_size, flags=flag)
        if found:
            return centres.reshape(-1, 2).astype(float)
    return None


def homography_rms(mask, uv) -> float:
    """RMS distance, px, of grid points uv (N, 2), in the mask's order, from the best homography
    image of the mask's points (the per-view accuracy of a planar target's detector)."""
    import numpy as np

    p = mask.points_mask()[:, :2]
    H, _ = cv2.findHomography(p, uv, 0)
    return float(np.sqrt(np.mean(np.sum((cv2.perspectiveTransform(p[None], H)[0] - uv) ** 2, axis=1))))


def circles_rms(grays, mask) -> tuple:
    """(calib's, findCirclesGrid's) median per-view homography RMS, px, over the images each finds."""
    from calib.targets.circles import find_circles

    ours, theirs = [], []
    for gray in grays:
        try:
            grid, _ = find_circles(gray, mask)
        except MaskNotFoundError:
            grid = None
        peer = _circles_centres(gray, mask)
        if grid is not None:
            ours.append(homography_rms(mask, grid))
        if peer is not None:
            theirs.append(homography_rms(mask, peer))
    return (statistics.median(ours) if ours else None), (statistics.median(theirs) if theirs else None)


def _best_times(fn, grays, mask, repeat: int):
    """(found per image, best seconds per image) of fn(gray, mask) -> bool."""
    found, best = [], []
    for gray in grays:
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            ok = fn(gray, mask)
            times.append(time.perf_counter() - start)
        found.append(ok)
        best.append(min(times))
    return found, best


def detection_times(data: Path, repeat: int = 3) -> list:
    """One row per photo set under ``data`` (sets not there are left out): calib's and its OpenCV
    peers' images found and median best time per image; see the module docstring."""
    from calib.targets import load_mask
    from calib.targets.detection import detect, read_image

    def calib_detect(gray, mask):
        try:
            detect(gray, mask)
        except MaskNotFoundError:
            return False
        return True

    rows = []
    for folder, pattern, label in DETECTION_SETS:
        paths = sorted((Path(data) / folder).glob(pattern))
        if not paths or not (Path(data) / folder / "mask.yaml").is_file():
            continue
        mask = load_mask(Path(data) / folder / "mask.yaml")
        grays = [read_image(str(p)) for p in paths]
        peers = [("findCirclesGrid", _circles_grid)]
        if mask.type == "chessboard":
            peers = [("findChessboardCorners+cornerSubPix", _chessboard_classic),
                     ("findChessboardCornersSB", _chessboard_sb)]
        calib_detect(grays[0], mask)  # warm-up
        # interleaved: calib, then each peer, per round
        results = {"calib": ([], [])} | {name: ([], []) for name, _ in peers}
        for gray in grays:
            for name, fn in [("calib", calib_detect), *peers]:
                f, t = _best_times(fn, [gray], mask, repeat)
                results[name][0].extend(f)
                results[name][1].extend(t)
        calib_ms = 1e3 * statistics.median(results["calib"][1])
        rms = circles_rms(grays, mask) if mask.type != "chessboard" else (None, None)
        for name, _ in peers:
            peer_ms = 1e3 * statistics.median(results[name][1])
            rows.append({"set": label, "images": len(grays), "peer": name,
                         "calib_found": sum(results["calib"][0]), "peer_found": sum(results[name][0]),
                         "peer_missed": [p.name for p, ok in zip(paths, results[name][0]) if not ok],
                         "calib_missed": [p.name for p, ok in zip(paths, results["calib"][0]) if not ok],
                         "calib_ms": calib_ms, "peer_ms": peer_ms, "ratio": calib_ms / peer_ms,
                         "calib_rms_px": rms[0], "peer_rms_px": rms[1]})
    return rows


def batch_processes(folder: Path, processes: int = 5) -> dict:
    """Seconds of ``calib extrinsics --fix-focal`` on the chessboard photos and of the plain OpenCV
    script, fresh processes alternated ``processes`` times (after one untimed run of each, with the
    bytecode cache in a temporary folder); ``ratio`` is the median pair ratio."""
    images, mask, _ = chessboard_inputs(folder)
    camera = str(Path(folder) / "left_intrinsics.yml")
    calib_cmd = [sys.executable, "-m", "calib.cli", "extrinsics", "--camera", camera, "--mask",
                 str(Path(folder) / "mask.yaml"), *images, "--fix-focal"]
    plain_cmd = [sys.executable, "-c", PLAIN_OPENCV, camera, str(mask.cols), str(mask.rows), str(mask.spacing_mm),
                 *images]
    pairs = []
    with tempfile.TemporaryDirectory(prefix="calib-pycache-") as cache:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"} | {"PYTHONPYCACHEPREFIX": cache}
        for timed in [False] + [True] * processes:
            pair = []
            for cmd in (calib_cmd, plain_cmd):
                start = time.perf_counter()
                proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
                pair.append(time.perf_counter() - start)
                if proc.returncode != 0:
                    fail(f"{cmd[1:3]} failed: {proc.stderr.strip().splitlines()[-1:]}")
            if timed:
                pairs.append(pair)
    return {"images": len(images), "processes": processes,
            "calib_s": statistics.median(p[0] for p in pairs), "opencv_s": statistics.median(p[1] for p in pairs),
            "ratio": statistics.median(p[0] / p[1] for p in pairs)}


def throughput_table(data: dict) -> str:
    lines = [f"throughput: {data['photos']} OpenCV chessboard photos x {data['repeat']}, "
             f"detect_all + solve_views (--fix-focal), mean of 2 runs, {data['cpus']} CPUs",
             f"{'jobs':>4s}  {'images':>6s}  {'seconds':>8s}  {'images/s':>8s}"]
    for r in data["rows"]:
        lines.append(f"{r['jobs']:4d}  {r['images']:6d}  {r['seconds']:8.3f}  {r['images_per_s']:8.2f}")
    lines.append(f"ratio jobs2/jobs1 (images/s): {data['ratio']:.3f}")
    if data.get("detection"):
        lines += ["", f"detection per image, best of {data['detection_repeat']}, median over the images",
                  f"{'set':24s} {'peer':36s} {'found calib/peer/n':>18s} {'calib ms':>8s} {'peer ms':>8s} "
                  f"{'ratio':>6s} {'RMS calib/peer px':>17s}  peer misses"]
        for r in data["detection"]:
            found = f"{r['calib_found']}/{r['peer_found']}/{r['images']}"
            rms = "-" if r.get("calib_rms_px") is None or r.get("peer_rms_px") is None else \
                f"{r['calib_rms_px']:.4f}/{r['peer_rms_px']:.4f}"
            lines.append(f"{r['set']:24s} {r['peer']:36s} {found:>18s} {r['calib_ms']:8.1f} {r['peer_ms']:8.1f} "
                         f"{r['ratio']:6.2f} {rms:>17s}  {' '.join(r['peer_missed']) or '-'}")
    if data.get("batch"):
        b = data["batch"]
        lines += ["", f"batch of {b['images']} photos, fresh processes, median of {b['processes']}: calib extrinsics "
                  f"--fix-focal {b['calib_s']:.2f} s, plain OpenCV {b['opencv_s']:.2f} s, ratio {b['ratio']:.2f}"]
    return "\n".join(lines)


def add_parser(sub) -> None:
    tp = add_study(sub, NAME, __doc__)
    tp.add_argument("--repeat", type=int, default=4, metavar="N",
                    help="use the 13 photos N times (default 4: 52 images)")
    tp.add_argument("--detection-repeat", type=int, default=3, metavar="N",
                    help="detect each image N times, keep the best (default 3; 0: no detection table)")
    tp.add_argument("--processes", type=int, default=5, metavar="N",
                    help="run the batch as fresh processes N times (default 5; 0: no batch row)")
    add_data(tp, f"{CHESSBOARD}/ (the OpenCV chessboard photos) and the circle-grid sets")
    add_json(tp, "the rows and the ratio")


def run(args) -> int:
    if args.repeat < 1:
        fail(f"--repeat must be at least 1, got {args.repeat}")
    if args.detection_repeat < 0 or args.processes < 0:
        fail("--detection-repeat and --processes must be at least 0")
    try:
        data = throughput(repeat=args.repeat, folder=data_folder(args.data) / CHESSBOARD)
        if args.detection_repeat:
            data["detection_repeat"] = args.detection_repeat
            data["detection"] = detection_times(data_folder(args.data), args.detection_repeat)
        if args.processes:
            data["batch"] = batch_processes(data_folder(args.data) / CHESSBOARD, args.processes)
    except MissingDataError as exc:
        return report_missing(NAME, NEEDS, exc)
    print_table(throughput_table(data), args)  # with --json -, stdout is the JSON alone
    emit_json(data, args.json)
    return 0
