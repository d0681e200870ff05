"""Huge images: wall time, peak memory and accuracy of "calib extrinsics" on 20 MP and 64 MP renders.

Renders a chessboard and a circle grid (noise-free apart from 8-bit rounding, a light blur) at
5472 x 3648 px (a 20 MP photo) and 8000 x 8000 px, writes each as a PNG with its mask and camera
files, and runs "calib extrinsics --mask M --camera C --points-out DIR IMAGE" on each as a
fresh process (imports included), --repeat times. A row gives the median wall time, the peak
resident memory of that process (with the detection process it waited for), and the RMS
distance of the points written to the truth, px (the corners' projections; for dots, the
centres of their images, the ellipses of their circles). Its peer is a plain OpenCV script on
the same image, also a fresh process: cv2.imread greyscale, then findChessboardCorners +
cornerSubPix (chessboard) or findCirclesGrid (circles), run in turn with calib, pair by pair;
"ratio" is the median of the pairs' wall-time ratios calib / peer. A peer that runs longer than
--peer-timeout seconds is stopped and shown as such (nan). Nothing asserts a speed: the numbers
depend on the machine.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile

import cv2
import numpy as np

from calib.camera import Camera
from calib.targets.masks import Mask
from calib_synth.render import camera_from_mask_looking_at
from calib_synth.studies._common import add_json, add_study, emit_json, fmt, load_average, positive_int, print_table

NAME = "huge"
#: (width, height) of the renders, px.
SIZES = ((5472, 3648), (8000, 8000))
#: The masks rendered.
MASKS = {
    "chessboard": Mask("chessboard", rows=7, cols=10, spacing_mm=25.0),
    "circles": Mask("circles", rows=7, cols=6, spacing_mm=30.0),
}


def large_camera(size: tuple) -> Camera:
    """A distortion-free camera for an image of ``size`` (width, height), px: a 50 deg
    horizontal field of view, the centre near the middle."""
    w, h = size
    f = 0.5 * w / np.tan(np.radians(25.0))
    return Camera.from_camera_matrix([[f, 0.0, w / 2 - 0.5 + 3.25], [0.0, f, h / 2 - 0.5 - 2.5], [0.0, 0.0, 1.0]])


def render_large(mask: Mask, camera: Camera, camera_from_mask: np.ndarray, size: tuple, *, supersample: int = 2,
                 blur_px: float = 0.0, background: int = 128) -> tuple:
    """A large render of the mask for a camera without distortion, as
    :func:`calib_synth.render.render_view` makes small ones, but by one ``cv2.warpPerspective`` of the
    drawn sheet (bilinear) on a canvas ``supersample`` times finer, reduced by area averaging,
    then a Gaussian blur of ``blur_px`` and rounding to 8 bits; render_view's per-pixel maps
    would take gigabytes at 64 MP. The sheet is drawn at 1.5 sheet pixels per canvas pixel at
    the nearest point (at most 30000 px a side, as warpPerspective needs).

    Returns
    -------
    image : ndarray (height, width), uint8
    uv_true : ndarray (N, 2)
        Exact projections of ``mask.points_mask()``, px.
    """
    from calib.transforms import apply_transform
    from calib_synth.render import draw_mask

    if camera.has_distortion:
        raise ValueError("render_large renders cameras without distortion only")
    w, h = size
    ss = supersample
    K = camera.camera_matrix()
    R, t = camera_from_mask[:3, :3], camera_from_mask[:3, 3]
    image_from_mask = K @ np.column_stack([R[:, 0], R[:, 1], t])
    p_camera = apply_transform(camera_from_mask, mask.points_mask())
    px_per_mm = 1.5 * ss * K[1, 1] / p_camera[:, 2].min()
    extent_mm = np.ptp(mask.points_mask()[:, :2], axis=0).max() + 6 * mask.spacing_mm
    px_per_mm = min(px_per_mm, 30000 / extent_mm)
    sheet, sheet_from_mask = draw_mask(mask, px_per_mm)
    # canvas pixel centres: u_canvas = ss (u + 0.5) - 0.5
    canvas_from_image = np.array([[ss, 0, (ss - 1) / 2], [0, ss, (ss - 1) / 2], [0, 0, 1.0]])
    sheet_from_canvas = sheet_from_mask @ np.linalg.inv(canvas_from_image @ image_from_mask)
    canvas = cv2.warpPerspective(sheet, sheet_from_canvas, (w * ss, h * ss),
                                 flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                                 borderValue=background)
    del sheet
    image = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA) if ss > 1 else canvas
    del canvas
    if blur_px > 0:
        image = cv2.GaussianBlur(image.astype(np.float32), (0, 0), blur_px)
        image = np.clip(np.round(image), 0, 255).astype(np.uint8)
    return image, camera.project(p_camera)


def dot_centres(mask: Mask, camera: Camera, camera_from_mask: np.ndarray) -> np.ndarray:
    """The centres of the dots' images, px, for a camera without distortion: each dot's
    circle maps to an ellipse (the conic ``H^-T C H^-1`` of its circle ``C`` under the plane's
    homography ``H = K [r1 r2 t]``), whose centre, its area centroid, is not the projection of
    the dot's centre when the mask is tilted (by about 0.6 px for 15 mm dots at 450 mm and
    25 deg on a 20 MP image).

    Returns
    -------
    ndarray, shape (N, 2), px
        One per point of ``mask.points_mask()``.
    """
    K = camera.camera_matrix()
    R, t = camera_from_mask[:3, :3], camera_from_mask[:3, 3]
    H_inv = np.linalg.inv(K @ np.column_stack([R[:, 0], R[:, 1], t]))
    radius = (0.25 if mask.type == "circles" else 0.35) * mask.spacing_mm
    out = []
    for k, (x, y, _) in enumerate(mask.points_mask()):
        r = 2 * radius if mask.origin_dot and k == 0 else radius
        C = np.array([[1.0, 0.0, -x], [0.0, 1.0, -y], [-x, -y, x * x + y * y - r * r]])
        E = H_inv.T @ C @ H_inv
        out.append(np.linalg.solve(E[:2, :2], -E[:2, 2]))
    return np.array(out)


#: The view of every render: (distance mm at 64 MP (scaled with the image width), tilt deg,
#: roll deg, azimuth deg), the board about half the image wide.
POSE = (450.0, 25.0, 10.0, 30.0)


def write_scene(kind: str, size: tuple, folder: str, *, blur_px: float | None = None) -> tuple:
    """Render ``MASKS[kind]`` at ``size`` and write ``image.png``, ``mask.yaml`` and ``camera.yaml``
    into ``folder``.

    The view is :data:`POSE` with the distance scaled so that the board covers the same part of
    the image at any size (the field of view is fixed), blurred by a Gaussian of ``blur_px``
    (default 1.5 px per 5472 px of width, as a lens at about that resolution).

    Returns
    -------
    (image path, mask path, camera path, truth (N, 2) px)
        Truth: the corners' projections, or the dots' image centres (:func:`dot_centres`).
    """
    mask = MASKS[kind]
    camera = large_camera(size)
    distance, tilt, roll, azimuth = POSE
    camera_from_mask = camera_from_mask_looking_at(mask, distance, tilt, roll, azimuth)
    image, uv = render_large(mask, camera, camera_from_mask, size,
                             blur_px=1.5 * size[0] / 5472 if blur_px is None else blur_px)
    if kind != "chessboard":
        uv = dot_centres(mask, camera, camera_from_mask)
    os.makedirs(folder, exist_ok=True)
    paths = tuple(os.path.join(folder, n) for n in ("image.png", "mask.yaml", "camera.yaml"))
    cv2.imwrite(paths[0], image)
    with open(paths[1], "w") as fh:
        fh.write(f"type: {mask.type}\nrows: {mask.rows}\ncols: {mask.cols}\nspacing_mm: {mask.spacing_mm}\n")
    K = camera.camera_matrix()
    with open(paths[2], "w") as fh:
        fh.write(f"model: opencv\ncamera_matrix: {K.tolist()}\n")
    return (*paths, uv)


#: The OpenCV peer, run as ``python -c PEER KIND IMAGE ROWS COLS``: prints the points as JSON (or null).
PEER = """
import json, sys
import cv2
kind, path, rows, cols = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
if kind == "chessboard":
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, pts = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    if found:
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.001)
        pts = cv2.cornerSubPix(gray, pts, (11, 11), (-1, -1), criteria)
else:
    found, pts = cv2.findCirclesGrid(gray, (cols, rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
print(json.dumps(pts.reshape(-1, 2).tolist() if found else None))
"""


#: Runs ``argv[2:]`` and writes its wall time, s, and peak resident memory, KB, to ``argv[1]``: a
#: small launcher, so that the peak is the command's own (a process forked from the study would
#: count the study's memory as its own until it execs).
LAUNCHER = """
import resource, subprocess, sys, time
start = time.perf_counter()
code = subprocess.run(sys.argv[2:]).returncode
seconds = time.perf_counter() - start
with open(sys.argv[1], "w") as fh:
    fh.write(f"{seconds} {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}")
sys.exit(code)
"""


def run_process(command: list, timeout_s: float) -> tuple:
    """Run ``command`` as a fresh process through :data:`LAUNCHER`: (wall s, peak resident memory
    MB, stdout), stdout None when it failed; (nan, nan, None) when it ran over ``timeout_s``
    seconds (it is killed). The peak is ``ru_maxrss`` of the command and of the children it
    waited for (a detection process)."""
    with tempfile.TemporaryDirectory() as tmp:
        figures = os.path.join(tmp, "figures")
        with open(os.path.join(tmp, "stdout"), "w+") as out:
            process = subprocess.Popen([sys.executable, "-c", LAUNCHER, figures, *command], stdout=out,
                                       stderr=subprocess.DEVNULL, start_new_session=True)
            try:
                process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
                return float("nan"), float("nan"), None
            out.seek(0)
            text = out.read()
        with open(figures) as fh:
            seconds, peak_kb = (float(x) for x in fh.read().split())
    return seconds, peak_kb / 1024, text if process.returncode == 0 else None


def point_rms(uv_px, truth) -> float:
    """RMS distance, px, of each point to its nearest truth point (nan for no points)."""
    if uv_px is None or len(uv_px) == 0:
        return float("nan")
    uv = np.asarray(uv_px, float).reshape(-1, 2)
    d = np.min(np.linalg.norm(uv[:, None] - np.asarray(truth)[None], axis=2), axis=1)
    return float(np.sqrt(np.mean(d ** 2)))


def calib_points(folder: str):
    """The pixels of the points file that ``calib extrinsics --points-out`` wrote (Tsai lines
    'xw yw zw Xf Yf'), or None."""
    path = os.path.join(folder, "image.txt")
    if not os.path.exists(path):
        return None
    return np.loadtxt(path, ndmin=2)[:, 3:5]


def measure(kind: str, size: tuple, folder: str, repeat: int, peer_timeout_s: float) -> list:
    """The two rows (calib, OpenCV) of one render; see the module docstring."""
    image, mask_path, camera_path, truth = write_scene(kind, size, folder)
    mask = MASKS[kind]
    runs = {"calib": [], "opencv": []}
    points = {"calib": None, "opencv": None}
    for k in range(repeat):
        out_dir = os.path.join(folder, f"points{k}")
        s, mb, text = run_process([sys.executable, "-m", "calib.cli", "extrinsics", "--mask", mask_path,
                                   "--camera", camera_path, "--points-out", out_dir, image], 600)
        runs["calib"].append((s, mb))
        points["calib"] = calib_points(out_dir) if text is not None else None
        s, mb, text = run_process([sys.executable, "-c", PEER, kind, image, str(mask.rows), str(mask.cols)],
                                  peer_timeout_s)
        runs["opencv"].append((s, mb))
        points["opencv"] = None if text is None else json.loads(text)
    ratios = [c[0] / o[0] for c, o in zip(runs["calib"], runs["opencv"])]
    rows = []
    for tool in ("calib", "opencv"):
        seconds = statistics.median(r[0] for r in runs[tool])
        found = points[tool] is not None
        rows.append({"image": f"{size[0]}x{size[1]}", "kind": kind, "tool": tool, "found": found,
                     "seconds": seconds, "peak_mb": max(r[1] for r in runs[tool]),
                     "rms_px": point_rms(points[tool], truth) if found else float("nan"),
                     "ratio": statistics.median(ratios) if tool == "calib" else 1.0})
    return rows


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--repeat", type=positive_int, default=3, metavar="N", help="runs of each (default 3)")
    p.add_argument("--peer-timeout", type=float, default=300.0, metavar="S",
                   help="stop the OpenCV peer after S seconds (default 300)")
    p.add_argument("--kinds", default="chessboard,circles", metavar="LIST",
                   help="masks to render, of chessboard,circles (default both)")
    add_json(p)


def run(args) -> int:
    load_before = load_average()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in SIZES:
            for kind in args.kinds.split(","):
                rows += measure(kind, size, os.path.join(tmp, f"{kind}_{size[0]}"), args.repeat, args.peer_timeout)
    load = load_average()
    lines = [f"{'image':>10} {'mask':>10} {'tool':>7} {'found':>5} {'wall s':>7} {'peak MB':>8} {'rms px':>7} "
             f"{'ratio':>6}"]
    for r in rows:
        lines.append(f"{r['image']:>10} {r['kind']:>10} {r['tool']:>7} {'yes' if r['found'] else 'no':>5} "
                     f"{fmt(r['seconds'], '7.2f')} {fmt(r['peak_mb'], '8.0f')} {fmt(r['rms_px'], '7.3f')} "
                     f"{fmt(r['ratio'], '6.2f')}")
    lines.append(f"median of {args.repeat} fresh processes each, calib and OpenCV in turn; ratio = calib / OpenCV "
                 f"wall time (median of the pairs); load average {fmt(load_before, '.2f')} before, "
                 f"{fmt(load, '.2f')} after")
    print_table("\n".join(lines), args)
    emit_json({"study": NAME, "repeat": args.repeat, "load_average": [load_before, load], "rows": rows}, args.json)
    return 0
