"""Per-view solve time of calib against solvePnP and calibrateCamera.

Solve time per view of calib refined (f free and fixed) and linear (all and sparse pairs),
cv2.solvePnP ITERATIVE and cv2.calibrateCamera on the same random points, for several numbers
of points; medians of interleaved samples.

calib refined f free starts from its default of 4 lines per point; calibrateCamera solves one
view with f free, as in the crlb study. The points: N = 20, 50, 150, 500, 1000 random
non-coplanar points in a 200 mm box seen by Willson's Photometrics Star I (f = 25 mm, 0.5 px
noise, fixed seed). Each sample times enough calls to last at least 20 ms
(time.perf_counter); the --repeat rounds interleave the methods; a time is the median over
the rounds. Reports ms per solve, the ratios of calib refined f free to solvePnP and to
calibrateCamera, and each method's log-log growth exponent between N = 150 and 1000 (1:
linear cost, 2: quadratic). Also, unless turned off: a planar view of --planar-n points (2000;
the same camera, a 200 mm square, 0.5 px noise) solved by calib refined f fixed and by solvePnP
ITERATIVE, timed the same way; and the start-up, the wall-clock time of "python -m calib.cli
--help" over that of python -c "import cv2, numpy" (--startup-runs runs of each, interleaved,
medians). Goals (stated): at N = 150 refined f free at most 3 x solvePnP ITERATIVE and at most
0.5 x calibrateCamera, refined f fixed at most 1.5 x solvePnP ITERATIVE; the planar view f fixed
at most 2 x solvePnP ITERATIVE; calib --help at most 2 x the import of cv2 and numpy. The load
average is recorded: another busy process on the machine disturbs the numbers (multithreaded
BLAS most of all). Nothing asserts a speed: the numbers depend on the machine.
"""

from __future__ import annotations

import os
import time

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    fmt,
    goal_lines,
    int_list,
    limited_threads,
    load_average,
    print_table,
)
from calib_synth.studies.crlb import CALIBRATE_F0, pose_diff, solve_view, solver_context

NAME = "speed"

#: Numbers of points of the ``speed`` study.
SPEED_N = (20, 50, 150, 500, 1000)
SPEED_METHODS = ("calib refined f free", "calib refined f fixed", "calib linear all pairs", "calib linear sparse pairs",
                 "solvePnP ITERATIVE", "calibrateCamera")
_SPEED_SOLVE = {"calib refined f free": "refined f free", "calib refined f fixed": "refined f fixed",
                "calib linear all pairs": "linear (paper, all pairs)",
                "calib linear sparse pairs": "linear (sparse pairs)",
                "solvePnP ITERATIVE": "solvePnP ITERATIVE", "calibrateCamera": "calibrateCamera"}
#: Shortest timed batch of calls, s: fast solves are repeated within a sample to reach it.
SPEED_MIN_BATCH_S = 0.02
SPEED_CAMERA = "photometrics-star-i"
SPEED_FOCAL_MM = 25.0
SPEED_NOISE_PX = 0.5


def speed_scene(n: int, seed: int = 0):
    """Random non-coplanar points in a 200 mm box seen by Willson's Photometrics Star I at
    f = 25 mm, with 0.5 px noise (:func:`calib_synth.scenes.make_scene`, seeded by (seed, n))."""
    import numpy as np

    from calib_synth.scenes import CAMERAS, make_scene

    return make_scene(np.random.default_rng([seed, n]), n_points=n, noise_px=SPEED_NOISE_PX,
                      camera=CAMERAS[SPEED_CAMERA], focal_mm=SPEED_FOCAL_MM, extent_mm=200.0)


#: Points of the planar view (0: not measured).
SPEED_PLANAR_N = 2000
#: Runs of each start-up command (0: not measured).
SPEED_STARTUP_RUNS = 10


def planar_scene(n: int, seed: int = 0):
    """Random points of a 200 mm square on a randomly oriented plane, seen as :func:`speed_scene`
    sees its box (:func:`calib_synth.scenes.make_scene` with coplanar=True, seeded by (seed, n, 1))."""
    import numpy as np

    from calib_synth.scenes import CAMERAS, make_scene

    return make_scene(np.random.default_rng([seed, n, 1]), n_points=n, coplanar=True, noise_px=SPEED_NOISE_PX,
                      camera=CAMERAS[SPEED_CAMERA], focal_mm=SPEED_FOCAL_MM, extent_mm=200.0)


def startup(runs: int = SPEED_STARTUP_RUNS) -> dict:
    """Wall-clock seconds of ``python -m calib.cli --help`` and of ``python -c "import cv2, numpy"``
    (this interpreter, new processes, run in turn), medians of ``runs`` each, and their ratio."""
    import statistics
    import subprocess
    import sys

    commands = {"calib --help": [sys.executable, "-m", "calib.cli", "--help"],
                "import cv2, numpy": [sys.executable, "-c", "import cv2, numpy"]}
    times = {k: [] for k in commands}
    for _ in range(runs):
        for k, command in commands.items():
            start = time.perf_counter()
            subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            times[k].append(time.perf_counter() - start)
    med = {k: statistics.median(v) for k, v in times.items()}
    return {"runs": runs, "help_s": med["calib --help"], "import_cv2_numpy_s": med["import cv2, numpy"],
            "ratio": med["calib --help"] / med["import cv2, numpy"]}


def speed(repeat: int = 15, n_list=SPEED_N, seed: int = 0, threads: int | None = 1,
          planar_n: int = SPEED_PLANAR_N, startup_runs: int = SPEED_STARTUP_RUNS) -> dict:
    """Per-view solve time of each method on the same points, ms; see the module docstring.

    Before timing, one call of each (method, N) sets how many calls make a sample (enough
    for ``SPEED_MIN_BATCH_S``); then ``repeat`` rounds each take one sample of every
    (N, method), the methods in an order rotated from round to round. A row's ``ms`` is
    the median over the rounds of the sample's time per call.

    ``threads`` limits OpenCV (``cv2.setNumThreads``) and the BLAS libraries loaded by numpy,
    scipy and OpenCV (threadpoolctl; calib_synth.studies' limited_threads) for the run, and restores
    them after: 1 by default, so that every method solves a view on one core. Left alone (None), idle OpenBLAS
    worker threads and OpenCV's parallel loops make times erratic on a 2-core machine (measured:
    calibrateCamera at N = 500 took 22–25 ms against 3.3 ms on one thread, slower than at N = 1000).

    Returns
    -------
    dict
        ``{"study": "speed", "repeat", "seed", "cpus", "threads", "blas_limited", "camera", "focal_mm",
        "noise_px", "n_list", "rows": [{"n_points", "method", "ms", "calls_per_sample", "rot_err_deg",
        "trans_err_rel"}], "ratios": [{"n_points", "refined_over_solvepnp", "refined_over_calibrate",
        "fixed_over_solvepnp"}], "growth": {"from_n", "to_n", "exponents": {method: slope}},
        "load_average": {"before", "after"}, "goals": [{"goal", "value", "met"}]}``; the errors
        (rotation angle, deg, and |t − t_true| / |t_true| of camera_from_world) are those of the
        warm-up solve against the truth, to show that each method solved the view; ``growth`` is the
        log-log slope of time between N = 150 and 1000 (or the smallest and largest N when those are
        not both in ``n_list``; None with one N); a goal's ``met`` is None when N = 150 was not
        measured; ``blas_limited`` names the BLAS libraries whose threads were limited.
    """
    n_list = sorted(set(int(n) for n in n_list))
    with limited_threads(threads) as limited:
        data = _speed_run(repeat, n_list, seed)
        data["planar"] = _planar_run(repeat, planar_n, seed) if planar_n else None
    data["startup"] = startup(startup_runs) if startup_runs else None
    data["threads"] = threads
    data["blas_limited"] = limited
    extra = []
    if data["planar"] is not None:
        extra.append((f"a planar view of N = {planar_n} calib refined f fixed at most 2x solvePnP ITERATIVE",
                      data["planar"]["fixed_over_solvepnp"], 2.0))
    if data["startup"] is not None:
        extra.append(("calib --help at most 2x python -c 'import cv2, numpy'", data["startup"]["ratio"], 2.0))
    data["goals"] += [{"goal": g, "value": v, "met": v <= limit} for g, v, limit in extra]
    return data


def _planar_run(repeat: int, n: int, seed: int) -> dict:
    """ms per solve of calib refined f fixed and solvePnP ITERATIVE on :func:`planar_scene`, timed as the rows."""
    import math

    import numpy as np

    scene = planar_scene(n, seed)
    cam = scene.camera
    ctx = solver_context(cam, (round(2 * cam.cx), round(2 * cam.cy)))
    methods = ("calib refined f fixed", "solvePnP ITERATIVE")
    calls = {}
    for m in methods:
        solve_view(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)
        start = time.perf_counter()
        solve_view(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)
        calls[m] = max(1, math.ceil(SPEED_MIN_BATCH_S / max(time.perf_counter() - start, 1e-6)))
    samples = {m: [] for m in methods}
    for r in range(repeat):
        for m in (methods if r % 2 == 0 else methods[::-1]):
            start = time.perf_counter()
            for _ in range(calls[m]):
                solve_view(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)
            samples[m].append((time.perf_counter() - start) / calls[m])
    ms = {m: 1e3 * float(np.median(samples[m])) for m in methods}
    return {"n_points": n, "ms": ms, "fixed_over_solvepnp": ms["calib refined f fixed"] / ms["solvePnP ITERATIVE"]}


def _speed_run(repeat: int, n_list: list, seed: int) -> dict:
    import math

    import numpy as np

    load_before = load_average()
    cases = {}
    for n in n_list:
        scene = speed_scene(n, seed)
        cam = scene.camera
        ctx = solver_context(cam, (round(2 * cam.cx), round(2 * cam.cy)))
        cases[n] = (scene, ctx)
    calls, rows_extra = {}, {}
    for n in n_list:
        scene, ctx = cases[n]
        cfw_true = np.linalg.inv(scene.world_from_camera)
        for m in SPEED_METHODS:
            solve_view(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)  # first call: imports, set-up
            start = time.perf_counter()
            out = solve_view(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)
            seconds = time.perf_counter() - start
            calls[n, m] = max(1, math.ceil(SPEED_MIN_BATCH_S / max(seconds, 1e-6)))
            rot, trans = pose_diff(out[0], cfw_true) if out is not None else (None, None)
            rows_extra[n, m] = {"rot_err_deg": None if rot is None else float(np.degrees(rot)), "trans_err_rel": trans}
    samples = {key: [] for key in calls}
    for r in range(repeat):
        order = SPEED_METHODS[r % len(SPEED_METHODS):] + SPEED_METHODS[:r % len(SPEED_METHODS)]
        for n in n_list:
            scene, ctx = cases[n]
            for m in order:
                k, name = calls[n, m], _SPEED_SOLVE[m]
                start = time.perf_counter()
                for _ in range(k):
                    solve_view(name, scene.p_world, scene.uv_px, ctx)
                samples[n, m].append((time.perf_counter() - start) / k)
    rows = [{"n_points": n, "method": m, "ms": 1e3 * float(np.median(samples[n, m])), "calls_per_sample": calls[n, m],
             **rows_extra[n, m]} for n in n_list for m in SPEED_METHODS]
    ms = {(r["n_points"], r["method"]): r["ms"] for r in rows}
    ratios = [{"n_points": n, "refined_over_solvepnp": ms[n, "calib refined f free"] / ms[n, "solvePnP ITERATIVE"],
               "refined_over_calibrate": ms[n, "calib refined f free"] / ms[n, "calibrateCamera"],
               "fixed_over_solvepnp": ms[n, "calib refined f fixed"] / ms[n, "solvePnP ITERATIVE"]} for n in n_list]
    a, b = (150, 1000) if {150, 1000} <= set(n_list) else (n_list[0], n_list[-1])
    growth = {"from_n": a, "to_n": b,
              "exponents": {m: (math.log(ms[b, m] / ms[a, m]) / math.log(b / a)) if b > a else None
                            for m in SPEED_METHODS}}
    data = {"study": "speed", "repeat": repeat, "seed": seed, "cpus": os.cpu_count(), "camera": SPEED_CAMERA,
            "focal_mm": SPEED_FOCAL_MM, "noise_px": SPEED_NOISE_PX, "calibrate_f0": CALIBRATE_F0, "n_list": n_list,
            "rows": rows, "ratios": ratios, "growth": growth,
            "load_average": {"before": load_before, "after": load_average()}}
    goals = []
    at = next((q for q in ratios if q["n_points"] == 150), None)
    for key, limit, text in (("refined_over_solvepnp", 3.0, "f free at most {}x solvePnP ITERATIVE"),
                             ("refined_over_calibrate", 0.5, "f free at most {}x calibrateCamera"),
                             ("fixed_over_solvepnp", 1.5, "f fixed at most {}x solvePnP ITERATIVE")):
        value = at[key] if at is not None else None
        goals.append({"goal": f"at N = 150 calib refined {text.format(f'{limit:g}')}", "value": value,
                      "met": None if value is None else value <= limit})
    data["goals"] = goals
    return data


def speed_table(data: dict) -> str:
    lines = [f"speed: per-view solve time, ms (median of {data['repeat']} interleaved samples, time.perf_counter); "
             f"random non-coplanar points in a 200 mm box, {data['camera']} at f = {data['focal_mm']:g} mm, "
             f"{data['noise_px']:g} px noise, seed {data['seed']}, {data['cpus']} CPUs",
             "calib refined f free: 4 lines per point (its default start) then LM; linear sparse: 12 per point; "
             "solvePnP ITERATIVE: true K (f known); "
             f"calibrateCamera: one view, only f and the pose free, started at {data['calibrate_f0']:g} x the true f",
             (f"threads: {data['threads']} (OpenCV and OpenBLAS: {', '.join(data['blas_limited']) or 'none found'})"
              if data["threads"] is not None else "threads: the libraries' own settings"),
             ""]
    methods = list(dict.fromkeys(r["method"] for r in data["rows"]))
    ms = {(r["n_points"], r["method"]): r["ms"] for r in data["rows"]}
    width = max(len(m) for m in methods + ["refined f free / calibrateCamera"])
    lines.append(f"{'method':{width}s}  " + "  ".join(f"{'N=' + str(n):>9s}" for n in data["n_list"])
                 + f"  {'exponent':>8s}")
    for m in methods:
        e = data["growth"]["exponents"][m]
        lines.append(f"{m:{width}s}  " + "  ".join(f"{ms[n, m]:9.3f}" for n in data["n_list"]) + f"  {fmt(e, '8.2f')}")
    ratios = {q["n_points"]: q for q in data["ratios"]}
    lines.append(f"{'refined f free / solvePnP':{width}s}  "
                 + "  ".join(f"{ratios[n]['refined_over_solvepnp']:9.2f}" for n in data["n_list"]))
    lines.append(f"{'refined f free / calibrateCamera':{width}s}  "
                 + "  ".join(f"{ratios[n]['refined_over_calibrate']:9.2f}" for n in data["n_list"]))
    lines.append(f"{'refined f fixed / solvePnP':{width}s}  "
                 + "  ".join(f"{ratios[n]['fixed_over_solvepnp']:9.2f}" for n in data["n_list"]))
    g, load = data["growth"], data["load_average"]
    lines += ["", f"exponent: log-log slope of time between N = {g['from_n']} and N = {g['to_n']} "
              "(1: linear cost, 2: quadratic)",
              f"load average (1 min) before / after: {fmt(load['before'], '.2f')} / {fmt(load['after'], '.2f')}"
              + (" (the machine may have been busy before the run: other processes disturb these times)"
                 if (load["before"] or 0.0) > 0.5 else ""), ""]
    planar, up = data.get("planar"), data.get("startup")
    if planar is not None:
        lines.append(f"planar view, N = {planar['n_points']}: calib refined f fixed "
                     f"{planar['ms']['calib refined f fixed']:.3f} ms, solvePnP ITERATIVE "
                     f"{planar['ms']['solvePnP ITERATIVE']:.3f} ms, ratio {planar['fixed_over_solvepnp']:.2f}")
    if up is not None:
        lines.append(f"start-up (median of {up['runs']} runs each, interleaved): python -m calib.cli --help "
                     f"{1e3 * up['help_s']:.0f} ms, python -c 'import cv2, numpy' "
                     f"{1e3 * up['import_cv2_numpy_s']:.0f} ms, ratio {up['ratio']:.2f}")
    if planar is not None or up is not None:
        lines.append("")
    lines += goal_lines(data["goals"], unit='x')
    return "\n".join(lines)


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--repeat", type=int, default=15, metavar="R", help="timed samples per method and N (default 15)")
    sp.add_argument("--n-list", type=int_list, default=list(SPEED_N), metavar="N1,N2,...",
                    help=f"numbers of points (default {','.join(map(str, SPEED_N))})")
    add_seed(sp, "seed of the scenes (default 0)")
    sp.add_argument("--threads", type=int, default=1, metavar="T",
                    help="threads of OpenCV and of numpy's and scipy's OpenBLAS during the run (default 1: every "
                    "method on one core; 0: leave the libraries' own settings)")
    sp.add_argument("--planar-n", type=int, default=SPEED_PLANAR_N, metavar="N",
                    help=f"points of the planar view (default {SPEED_PLANAR_N}; 0: not measured)")
    sp.add_argument("--startup-runs", type=int, default=SPEED_STARTUP_RUNS, metavar="K",
                    help=f"runs of each start-up command (default {SPEED_STARTUP_RUNS}; 0: not measured)")
    add_json(sp)


def run(args) -> int:
    if args.repeat < 1:
        fail(f"--repeat must be at least 1, got {args.repeat}")
    if args.threads < 0:
        fail(f"--threads must be >= 0, got {args.threads}")
    if args.planar_n < 0 or args.startup_runs < 0:
        fail("--planar-n and --startup-runs must be >= 0")
    data = speed(repeat=args.repeat, n_list=args.n_list, seed=args.seed,
                 threads=None if args.threads == 0 else args.threads, planar_n=args.planar_n,
                 startup_runs=args.startup_runs)
    print_table(speed_table(data), args)
    emit_json(data, args.json)
    return 0
