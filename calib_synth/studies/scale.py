"""Time and memory of the linear method at N points and of many-view intrinsics, and their accuracy.

The linear method (paper 2: the 8-unknown line system, then the translation) on one view of N
random points (--n, default 1000, 3000, 10000) in a 1.5 m box, 3 m from a 2448 x 2048 px camera
(3.45 um pixels, f = 12 mm, f estimated, S_x solved), with Gaussian pixel noise (--noise-px,
default 0.3): calib.solve_extrinsics with its default line set and with all N(N-1)/2 pairs
(pairs="all"), and method="refined" with its default. Each case runs in a child process of its
own (OMP_NUM_THREADS=1), which reports the wall time of the call (time.perf_counter, the median
of --repeat calls, default 3, after one warm-up call on 50 of the points), the peak
resident memory of the process (ru_maxrss, the interpreter and its imports included) and its
growth during the call, the peak of the memory the call allocates through Python (tracemalloc,
numpy's arrays included; a second call, untimed), the number of lines, and the errors of the camera centre (mm), the
rotation (deg) and f (relative) against the truth; the centre error is also given over its
Cramer-Rao bound at the truth (f free; calib_synth.studies.crlb). Cases that the code of --before
would need more than --before-max-lines lines for at once (its all-pairs system is held whole,
about 300 bytes a line) are not run there and are reported as skipped.

Accuracy against the bound (--trials noisy copies of one scene of --mc-n points, default 40
trials of 1000 points, every method on the same copies): the RMSE of the camera centre over
its Cramer-Rao bound for k = 12, 32, 100 (the linear default) and 200 lines per point, all
pairs, and the refined method.

Intrinsics: `calib intrinsics --points` (model opencv, the default terms) on --views K (default
200 and 1000) views of a 9 x 6 chessboard (calib_synth.studies.intrinsics.make_views, 0.3 px noise),
one points file a view, in a child process: the time of the command inside the process (its
imports, reading the files, the fit, the uncertainty and writing the JSON) and its peak memory,
and the growth exponent log(t_hi / t_lo) / log(K_hi / K_lo) (goal: at most 1.2).

--before DIR runs every child case again with PYTHONPATH=DIR (an unpacked copy of an older calib
with its calib_synth) and reports both. Nothing asserts a speed: the numbers depend on the machine and
its load (the load average is recorded).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile

from calib_synth.studies._common import (
    CHECKOUT,
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    fmt,
    goal_lines,
    int_list,
    load_average,
    positive_int,
    print_table,
)

NAME = "scale"

SCALE_N = (1000, 3000, 10000)
SCALE_VIEWS = (200, 1000)
#: The scene: a box of this size (mm), the camera this far from its centre (mm), f (mm).
EXTENT_MM, DISTANCE_MM, FOCAL_MM = 1500.0, 3000.0, 12.0
#: The camera (Camera's arguments): 2448 x 2048 px of 3.45 um.
CAMERA = {"ncx": 2448, "nfx": 2448, "sensor_dx_mm": 0.00345, "sensor_dy_mm": 0.00345, "cx": 1224.0, "cy": 1024.0,
          "sx": 1.0}
NOISE_PX = 0.3
#: The cases of the linear method: (name, solve_extrinsics keywords).
CASES = (("linear default", {"method": "linear"}), ("linear all pairs", {"method": "linear", "pairs": "all"}),
         ("refined default", {"method": "refined"}))
#: Lines per point compared with all pairs and the bound (LINEAR_LINES_PER_POINT is 100).
MC_LINES_PER_POINT = (12, 32, 100, 200)
#: Largest all-pairs system the --before code is asked to hold (lines; N = 3000 has 4.5 million).
BEFORE_MAX_LINES = 5_000_000
#: The goals of the issue: default at 10,000 points under 10 s and 1 GB, centre within 5 mm;
#: intrinsics growth exponent at most 1.2.
GOAL_N, GOAL_S, GOAL_MB, GOAL_MM, GOAL_EXPONENT = 10000, 10.0, 1024.0, 5.0, 1.2

_LINEAR_CHILD = r"""
import json, resource, sys, time, tracemalloc
import numpy as np
import calib
from calib.camera import Camera
from calib.transforms import rotation_angle_deg
from calib_synth.scenes import make_scene
a = json.loads(sys.argv[1])
camera = Camera(**a["camera"])
s = make_scene(np.random.default_rng(a["seed"]), n_points=a["n"], noise_px=a["noise_px"], camera=camera,
               focal_mm=a["focal_mm"], extent_mm=a["extent_mm"], distance_mm=a["distance_mm"])
calib.solve_extrinsics(s.p_world[:50], s.uv_px[:50], s.camera, **a["kw"])  # warm: imports and caches
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times = []
for _ in range(a["repeat"]):
    t = time.perf_counter()
    r = calib.solve_extrinsics(s.p_world, s.uv_px, s.camera, **a["kw"])
    times.append(time.perf_counter() - t)
dt = float(np.median(times))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
calib.solve_extrinsics(s.p_world, s.uv_px, s.camera, **a["kw"])
traced = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
T = s.world_from_camera
print(json.dumps({"s": dt, "peak_mb": peak / 1024, "growth_mb": (peak - base) / 1024, "traced_mb": traced / 2**20,
                  "lines": r.n_lines,
                  "centre_mm": float(np.linalg.norm(r.world_from_camera[:3, 3] - T[:3, 3])),
                  "rot_deg": float(rotation_angle_deg(r.world_from_camera[:3, :3], T[:3, :3])),
                  "f_rel": abs(r.focal_length_mm / a["focal_mm"] - 1)}))
"""

_INTRINSICS_CHILD = r"""
import contextlib, io, json, resource, sys, time
a = json.loads(sys.argv[1])
t = time.perf_counter()
from calib.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(["intrinsics", "--camera", a["camera"], "--points", *a["files"], "--json", a["out"]])
dt = time.perf_counter() - t
print(json.dumps({"s": dt, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "exit": code}))
"""


def _child(code: str, args: dict, path: str) -> dict:
    """Run ``code`` in a new interpreter with ``PYTHONPATH=path`` and one thread; its last stdout line (JSON)."""
    env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(args)], env=env, capture_output=True, text=True,
                          cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def scale_scene(n: int, seed: int, noise_px: float = NOISE_PX):
    """The study's scene of n points (:func:`calib_synth.scenes.make_scene`, seeded by (seed, n)); its camera is tsai's
    (f is estimated, as ``calib.solve_extrinsics(world, px, scene.camera)`` does)."""
    import numpy as np

    from calib.camera import Camera
    from calib_synth.scenes import make_scene

    return make_scene(np.random.default_rng([seed, n]), n_points=n, noise_px=noise_px, camera=Camera(**CAMERA),
                      focal_mm=FOCAL_MM, extent_mm=EXTENT_MM, distance_mm=DISTANCE_MM)


def centre_bound_mm(n: int, seed: int, noise_px: float = NOISE_PX) -> float:
    """The Cramer-Rao bound (f free) on the RMSE of the camera centre of :func:`scale_scene`, mm."""
    import numpy as np

    from calib_synth.studies.crlb import crlb_bounds

    s = scale_scene(n, seed, noise_px)
    return crlb_bounds(s.camera, np.linalg.inv(s.world_from_camera), s.p_world, noise_px)["f_free"]["pos_mm"]


def linear_rows(n_list, seed: int, noise_px: float, before: str | None, before_max_lines: int,
                repeat: int = 3) -> list:
    """One row per N, case and code ("after", and "before" with --before)."""
    rows = []
    for n in n_list:
        bound = centre_bound_mm(n, seed, noise_px)
        for case, kw in CASES:
            args = {"n": n, "seed": [seed, n], "noise_px": noise_px, "camera": CAMERA, "focal_mm": FOCAL_MM,
                    "extent_mm": EXTENT_MM, "distance_mm": DISTANCE_MM, "kw": kw, "repeat": repeat}
            for code, path in (("after", str(CHECKOUT)), ("before", before)):
                if path is None:
                    continue
                all_pairs = kw.get("pairs") == "all" or (code == "before" and kw["method"] == "linear")
                if code == "before" and all_pairs and n * (n - 1) // 2 > before_max_lines:
                    out = {"skipped": f"{n * (n - 1) // 2} lines held at once (more than {before_max_lines})"}
                else:
                    out = _child(_LINEAR_CHILD, args, path)
                if "centre_mm" in out:
                    out["centre_over_bound"] = out["centre_mm"] / bound
                rows.append({"n": n, "case": case, "code": code, "centre_bound_mm": bound, **out})
    return rows


def accuracy(n: int, trials: int, seed: int, noise_px: float) -> dict:
    """RMSE of the camera centre over its Cramer-Rao bound, per line set and the refined method."""
    import numpy as np

    from calib import solve_extrinsics

    s = scale_scene(n, seed, 0.0)
    bound = centre_bound_mm(n, seed, noise_px)
    methods = [(f"linear, {k} per point", {"method": "linear", "pairs": k}) for k in MC_LINES_PER_POINT]
    methods += [("linear, all pairs", {"method": "linear", "pairs": "all"}), ("refined", {"method": "refined"})]
    rng = np.random.default_rng([seed, n, 2])
    sq = {name: [] for name, _ in methods}
    lines = {}
    for _ in range(trials):
        uv = s.uv_exact + rng.normal(0.0, noise_px, s.uv_exact.shape)
        for name, kw in methods:
            r = solve_extrinsics(s.p_world, uv, s.camera, **kw)
            sq[name].append(float(np.sum((r.world_from_camera[:3, 3] - s.world_from_camera[:3, 3]) ** 2)))
            lines[name] = r.n_lines
    rows = [{"method": name, "lines": lines[name], "centre_rmse_mm": math.sqrt(np.mean(v)),
             "over_bound": math.sqrt(np.mean(v)) / bound} for name, v in sq.items()]
    return {"n": n, "trials": trials, "centre_bound_mm": bound, "rows": rows}


def intrinsics_rows(views_list, seed: int, before: str | None) -> list:
    """`calib intrinsics --points` on K views, after (and before)."""
    import numpy as np

    from calib.io import save_points
    from calib_synth.studies.intrinsics import make_views

    rows = []
    with tempfile.TemporaryDirectory(prefix="calib-scale-") as tmp:
        start = os.path.join(tmp, "start.yaml")
        with open(start, "w", encoding="utf-8") as f:
            f.write("model: opencv\ncamera_matrix: [[1000.0, 0, 640.0], [0, 1000.0, 480.0], [0, 0, 1]]\n"
                    "image_size: [1280, 960]\n")
        for k in views_list:
            folder = os.path.join(tmp, f"views{k}")
            os.makedirs(folder)
            files = []
            for i, (p, uv) in enumerate(make_views(k, NOISE_PX, np.random.default_rng([seed, k]))):
                files.append(os.path.join(folder, f"view{i:04d}.txt"))
                save_points(files[-1], p, uv)
            for code, path in (("after", str(CHECKOUT)), ("before", before)):
                if path is not None:
                    out = _child(_INTRINSICS_CHILD, {"camera": start, "files": files,
                                                     "out": os.path.join(tmp, f"{code}{k}.json")}, path)
                    rows.append({"views": k, "code": code, **out})
    return rows


def exponents(rows: list) -> dict:
    """Per code, log(t_hi / t_lo) / log(K_hi / K_lo) between its fewest and most views."""
    out = {}
    for code in ("after", "before"):
        timed = sorted((r["views"], r["s"]) for r in rows if r["code"] == code and "s" in r)
        if len(timed) > 1:
            (k0, t0), (k1, t1) = timed[0], timed[-1]
            out[code] = math.log(t1 / t0) / math.log(k1 / k0)
    return out


def scale(n_list=SCALE_N, views_list=SCALE_VIEWS, trials: int = 40, mc_n: int = 1000, seed: int = 0,
          noise_px: float = NOISE_PX, before: str | None = None, before_max_lines: int = BEFORE_MAX_LINES,
          repeat: int = 3) -> dict:
    """Run the study (module docstring); the JSON."""
    data = {"study": NAME, "seed": seed, "noise_px": noise_px, "scene": {"extent_mm": EXTENT_MM,
            "distance_mm": DISTANCE_MM, "focal_mm": FOCAL_MM, "camera": CAMERA}, "before": before,
            "repeat": repeat, "load_average_start": load_average()}
    data["linear"] = linear_rows(n_list, seed, noise_px, before, before_max_lines, repeat)
    data["accuracy"] = accuracy(mc_n, trials, seed, noise_px) if trials else None
    data["intrinsics"] = intrinsics_rows(views_list, seed, before)
    data["intrinsics_exponent"] = exponents(data["intrinsics"])
    data["load_average_end"] = load_average()
    data["goals"] = scale_goals(data)
    return data


def scale_goals(data: dict) -> list:
    goals = []
    for case in ("linear default", "refined default"):
        row = next((r for r in data["linear"] if r["n"] == GOAL_N and r["case"] == case and r["code"] == "after"
                    and "s" in r), None)
        met = None if row is None else (row["s"] < GOAL_S and row["peak_mb"] < GOAL_MB
                                        and row["centre_mm"] < GOAL_MM)
        goals.append({"goal": f"{case} at {GOAL_N} points: under {GOAL_S:g} s and {GOAL_MB:g} MB, centre within "
                      f"{GOAL_MM:g} mm", "met": met, "value": None if row is None else row["centre_mm"]})
    e = data["intrinsics_exponent"].get("after")
    goals.append({"goal": f"intrinsics time grows at most as K^{GOAL_EXPONENT:g}", "value": e,
                  "met": None if e is None else e <= GOAL_EXPONENT})
    return goals


def scale_table(data: dict) -> str:
    lines = [f"linear method: {data['scene']['extent_mm']:g} mm box, camera {data['scene']['distance_mm']:g} mm away, "
             f"f {data['scene']['focal_mm']:g} mm, {data['noise_px']:g} px noise; one child process per row, "
             f"time: median of {data['repeat']} calls",
             f"{'N':>6} {'case':17} {'code':6} {'time s':>7} {'peak MB':>8} {'+MB':>7} {'traced MB':>9} {'lines':>9} "
             f"{'centre mm':>9} "
             f"{'/CRLB':>6} {'rot deg':>8}"]
    for r in data["linear"]:
        if "s" not in r:
            lines.append(f"{r['n']:>6} {r['case']:17} {r['code']:6} {r.get('skipped') or r.get('error')}")
            continue
        lines.append(f"{r['n']:>6} {r['case']:17} {r['code']:6} {r['s']:>7.3f} {r['peak_mb']:>8.0f} "
                     f"{r['growth_mb']:>7.0f} {r['traced_mb']:>9.1f} {r['lines']:>9} {r['centre_mm']:>9.3f} "
                     f"{r['centre_over_bound']:>6.2f} "
                     f"{r['rot_deg']:>8.4f}")
    acc = data["accuracy"]
    if acc:
        lines += ["", f"accuracy at {acc['n']} points, {acc['trials']} trials: camera centre RMSE over its "
                  f"Cramer-Rao bound ({acc['centre_bound_mm']:.3f} mm)",
                  f"{'method':24} {'lines':>8} {'RMSE mm':>8} {'/CRLB':>6}"]
        lines += [f"{r['method']:24} {r['lines']:>8} {r['centre_rmse_mm']:>8.3f} {r['over_bound']:>6.2f}"
                  for r in acc["rows"]]
    lines += ["", "calib intrinsics --points (9 x 6 board a view, opencv default terms)",
              f"{'views':>6} {'code':6} {'time s':>7} {'peak MB':>8}"]
    for r in data["intrinsics"]:
        lines.append(f"{r['views']:>6} {r['code']:6} " + (f"{r['s']:>7.2f} {r['peak_mb']:>8.0f}" if "s" in r
                                                          else str(r.get("error"))))
    for code, e in data["intrinsics_exponent"].items():
        lines.append(f"growth exponent ({code}): {fmt(e, '.2f')}")
    lines.append(f"load average {fmt(data['load_average_start'], '.2f')} at the start, "
                 f"{fmt(data['load_average_end'], '.2f')} at the end")
    return "\n".join(lines + goal_lines(data["goals"]))


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--n", type=int_list, default=list(SCALE_N), metavar="N1,N2,...",
                    help=f"numbers of points of the linear method (default {','.join(map(str, SCALE_N))})")
    sp.add_argument("--views", type=int_list, default=list(SCALE_VIEWS), metavar="K1,K2,...",
                    help=f"numbers of intrinsics views (default {','.join(map(str, SCALE_VIEWS))})")
    sp.add_argument("--trials", type=int, default=40, metavar="T",
                    help="noisy trials of the accuracy comparison (default 40; 0: not run)")
    sp.add_argument("--mc-n", type=positive_int, default=1000, metavar="N",
                    help="points of the accuracy comparison (default 1000)")
    sp.add_argument("--noise-px", type=float, default=NOISE_PX, metavar="S", help=f"pixel noise (default {NOISE_PX})")
    sp.add_argument("--before", metavar="DIR", help="also run the cases with PYTHONPATH=DIR (an older calib)")
    sp.add_argument("--before-max-lines", type=positive_int, default=BEFORE_MAX_LINES, metavar="M",
                    help=f"skip --before's all-pairs cases above M lines (default {BEFORE_MAX_LINES})")
    sp.add_argument("--repeat", type=positive_int, default=3, metavar="R",
                    help="timed calls of each linear-method case, the median reported (default 3)")
    add_seed(sp, "seed of the scenes and views (default 0)")
    add_json(sp)


def run(args) -> int:
    if args.trials < 0:
        fail(f"--trials must be >= 0, got {args.trials}")
    if not args.noise_px > 0:
        fail(f"--noise-px must be > 0, got {args.noise_px}")
    if min(args.n) < 6 or min(args.views) < 3:
        fail("--n: at least 6 points; --views: at least 3 views")
    if args.before is not None and not os.path.isdir(os.path.join(args.before, "calib")):
        fail(f"--before {args.before}: no calib package in it")
    data = scale(args.n, args.views, args.trials, args.mc_n, args.seed, args.noise_px, args.before,
                 args.before_max_lines, args.repeat)
    print_table(scale_table(data), args)
    emit_json(data, args.json)
    return 0
