"""Hand-eye calibration time, validation included, against the OpenCV pipeline.

Simulated cells (calib_synth.cell.make_cell) of K = 12, 25, 50, 100 and 214 stations, eye-in-hand
and eye-to-hand (--mounts), 0.3 px pixel noise, the robot poses exact and with independent robot
errors of 0.02 deg and 0.2 mm per axis (--robot-noise; each level its own rows). calib solves with
the mask pose unknown and f fixed at the truth, calibrate_hand_eye's defaults otherwise: the robot
model "auto" with its REML error model, the MAP fit when robot errors are found, the
leave-one-station-out predictions and the jackknife. The OpenCV pipeline is cv2.solvePnP
(ITERATIVE, the true K) per station and cv2.calibrateHandEye TSAI on those poses (eye-to-hand:
on the inverted robot poses, as OpenCV documents). Each round times calib and the pipeline
once, interleaved (their order alternating from round to round); a time is the median over
the --repeat rounds; the CPU time of this process (time.process_time) is recorded beside the wall
time, since on a shared machine the load stretches wall times. Reports the times (s), their
ratio, calib's robot model, each one's
log-log growth exponent between the two largest K per mount and noise level, and the rotation
(deg) and translation (mm) error of the hand-eye transform from the truth for both. Threads of
OpenCV and of numpy's and scipy's OpenBLAS are limited to --threads (default 1). Goals
(stated): 25 stations with robot errors in at most 0.3 s on either mount, 214 eye-to-hand
stations with robot errors in at most 2 s. The load average is recorded; nothing asserts a speed.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from calib.handeye import HAND_EYE_METHODS, calibrate_hand_eye, quiet_opencv
from calib.transforms import invert_transform, make_transform
from calib_synth.cell import make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    fail,
    goal_lines,
    int_list,
    limited_threads,
    load_average,
    print_table,
)
from calib_synth.studies.handeye import hand_eye_errors

NAME = "handeye-speed"

HANDEYE_SPEED_K = (12, 25, 50, 100, 214)
HANDEYE_SPEED_NOISE_PX = 0.3
#: Robot-pose error levels (deg, mm per axis): exact poses, and independent errors.
HANDEYE_SPEED_ROBOT = ((0.0, 0.0), (0.02, 0.2))
MOUNTS = ("eye-in-hand", "eye-to-hand")
#: Goals (s): 25 stations with robot errors (either mount), 214 eye-to-hand stations with robot errors.
GOAL_25_S, GOAL_214_S = 0.3, 2.0


def opencv_pipeline(cell, views) -> np.ndarray:
    """The hand-eye transform (4, 4) by cv2.solvePnP per station and cv2.calibrateHandEye TSAI:
    flange_from_camera, or eye-to-hand world_from_camera (from the inverted robot poses)."""
    K = cell.camera.camera_matrix()
    Rg, tg, Rc, tc = [], [], [], []
    for B, (p, uv) in zip(cell.world_from_flange, views):
        B = B if cell.eye_in_hand else invert_transform(B)
        _, rvec, tvec = cv2.solvePnP(p, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        Rg.append(B[:3, :3])
        tg.append(B[:3, 3].reshape(3, 1))
        Rc.append(cv2.Rodrigues(rvec)[0])
        tc.append(tvec)
    with quiet_opencv():
        R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=HAND_EYE_METHODS["TSAI"])
    return make_transform(R, t.ravel())


def calib_solution(cell, views):
    """The HandEyeResult of calibrate_hand_eye, mask pose unknown, f fixed, its defaults otherwise."""
    return calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                              eye_to_hand=not cell.eye_in_hand)


def growth_exponent(k_list, times) -> float | None:
    """log-log slope of time between the two largest K (None with one K)."""
    ks = sorted(k_list)
    if len(ks) < 2:
        return None
    a, b = ks[-2], ks[-1]
    return math.log(times[b] / times[a]) / math.log(b / a)


def _timed_row(mount: str, robot: tuple, K: int, repeat: int, noise_px: float, seed: int) -> dict:
    """One row of :func:`handeye_speed`: the cell, the interleaved timed rounds, the errors."""
    rng = np.random.default_rng([seed, K, MOUNTS.index(mount)])
    cell = make_cell(rng, K, eye_in_hand=mount == "eye-in-hand", robot_noise=robot)
    views = cell.views(noise_px, rng)
    times, cpu, solutions = {"calib": [], "opencv": []}, {"calib": [], "opencv": []}, {}
    for i in range(repeat):
        order = (("calib", calib_solution), ("opencv", opencv_pipeline))
        for name, solve in order if i % 2 == 0 else order[::-1]:
            t, p = time.perf_counter(), time.process_time()
            solutions[name] = solve(cell, views)
            times[name].append(time.perf_counter() - t)
            cpu[name].append(time.process_time() - p)
    c, o = float(np.median(times["calib"])), float(np.median(times["opencv"]))
    cc, oc = float(np.median(cpu["calib"])), float(np.median(cpu["opencv"]))
    ce = hand_eye_errors(solutions["calib"].hand_eye, cell.X)
    oe = hand_eye_errors(solutions["opencv"], cell.X)
    return {"mount": mount, "robot_noise": list(robot), "stations": K, "calib_s": c, "opencv_s": o,
            "ratio": c / o, "calib_cpu_s": cc, "opencv_cpu_s": oc, "cpu_ratio": cc / max(oc, 1e-9),
            "robot_model": solutions["calib"].robot_model,
            "calib_rot_deg": ce[0], "calib_trans_mm": ce[1], "opencv_rot_deg": oe[0], "opencv_trans_mm": oe[1]}


def handeye_speed(k_list=HANDEYE_SPEED_K, repeat: int = 3, noise_px: float = HANDEYE_SPEED_NOISE_PX,
                  robot_levels=HANDEYE_SPEED_ROBOT, seed: int = 0, threads: int | None = 1,
                  mounts=MOUNTS) -> dict:
    """Times and errors of calib and the OpenCV pipeline per mount, robot error level and K
    (module docstring).

    Returns
    -------
    dict
        ``{"study", "k_list", "mounts", "repeat", "noise_px", "robot_levels": [[deg, mm]], "seed",
        "threads", "load_average": {"before", "after"}, "rows": [{"mount", "robot_noise",
        "stations", "calib_s", "opencv_s", "ratio", "robot_model", "calib_rot_deg",
        "calib_trans_mm", "opencv_rot_deg", "opencv_trans_mm"}], "growth": [{"mount",
        "robot_noise", "from_k", "to_k", "calib", "opencv"}], "goals": [{"goal", "value",
        "met"}]}``; times are medians over the rounds, s.
    """
    k_list = sorted(set(int(k) for k in k_list))
    load_before = load_average()
    rows, growth = [], []
    with limited_threads(threads):
        _timed_row(mounts[0], (0.02, 0.2), 8, 1, noise_px, seed + 1)  # warm-up: imports, first calls
        for mount in mounts:
            for robot in robot_levels:
                group = [_timed_row(mount, tuple(robot), K, repeat, noise_px, seed) for K in k_list]
                rows += group
                if len(k_list) >= 2:
                    by_k = {r["stations"]: r for r in group}
                    growth.append({"mount": mount, "robot_noise": list(robot), "from_k": k_list[-2],
                                   "to_k": k_list[-1],
                                   **{w: growth_exponent(k_list, {k: r[f"{w}_s"] for k, r in by_k.items()})
                                      for w in ("calib", "opencv")}})
    return {"study": "handeye-speed", "k_list": k_list, "mounts": list(mounts), "repeat": repeat,
            "noise_px": noise_px, "robot_levels": [list(r) for r in robot_levels], "seed": seed,
            "threads": threads, "load_average": {"before": load_before, "after": load_average()},
            "rows": rows, "growth": growth, "goals": _goals(rows)}


def _goals(rows: list) -> list:
    """The stated goals against the rows that measure them (None when none does)."""
    def worst(pick, key):
        times = [r[key] for r in rows if pick(r)]
        return max(times) if times else None

    noisy = [r for r in rows if max(r["robot_noise"]) > 0]
    out = []
    for key, what in (("calib_s", "wall"), ("calib_cpu_s", "CPU")):
        t25 = worst(lambda r: r in noisy and r["stations"] == 25, key)
        t214 = worst(lambda r: r in noisy and r["stations"] == 214 and r["mount"] == "eye-to-hand", key)
        out += [{"goal": f"25 stations with robot errors, either mount: calib <= {GOAL_25_S:g} s ({what})",
                 "value": t25, "met": None if t25 is None else t25 <= GOAL_25_S},
                {"goal": f"214 eye-to-hand stations with robot errors: calib <= {GOAL_214_S:g} s ({what})",
                 "value": t214, "met": None if t214 is None else t214 <= GOAL_214_S}]
    return out


def handeye_speed_table(data: dict) -> str:
    """Markdown table of :func:`handeye_speed`."""
    la = data["load_average"]
    lines = [f"{data['noise_px']} px noise; mask pose unknown, f fixed; calibrate_hand_eye's defaults (validation "
             f"included); median of {data['repeat']} interleaved rounds; threads {data['threads']}; load average "
             f"{la['before']} before, {la['after']} after", "",
             "| mount | robot deg, mm | K | calib s | OpenCV s | calib / OpenCV | calib CPU s | OpenCV CPU s | "
             "CPU ratio | calib model | calib rot deg | calib trans mm | OpenCV rot deg | OpenCV trans mm |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        rn = r["robot_noise"]
        lines.append(f"| {r['mount']} | {rn[0]:g}, {rn[1]:g} | {r['stations']} | {r['calib_s']:.3f} | "
                     f"{r['opencv_s']:.4f} | {r['ratio']:.1f} | {r['calib_cpu_s']:.3f} | {r['opencv_cpu_s']:.4f} | "
                     f"{r['cpu_ratio']:.1f} | {r['robot_model']} | {r['calib_rot_deg']:.5f} | "
                     f"{r['calib_trans_mm']:.4f} | {r['opencv_rot_deg']:.5f} | {r['opencv_trans_mm']:.4f} |")
    for g in data["growth"]:
        lines.append(f"growth exponent K = {g['from_k']} to {g['to_k']} ({g['mount']}, robot "
                     f"{g['robot_noise'][0]:g} deg, {g['robot_noise'][1]:g} mm): calib {g['calib']:.2f}, "
                     f"OpenCV {g['opencv']:.2f}")
    lines += goal_lines(data["goals"], " s")
    return "\n".join(lines)


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--k-list", type=int_list, default=list(HANDEYE_SPEED_K), metavar="K1,K2,...",
                    help=f"numbers of stations (default {','.join(map(str, HANDEYE_SPEED_K))})")
    sp.add_argument("--repeat", type=int, default=3, metavar="R", help="timed rounds per K (default 3)")
    sp.add_argument("--noise-px", type=float, default=HANDEYE_SPEED_NOISE_PX, metavar="S",
                    help=f"pixel noise (default {HANDEYE_SPEED_NOISE_PX})")
    sp.add_argument("--robot-noise", type=deg_mm_levels, default=[tuple(r) for r in HANDEYE_SPEED_ROBOT],
                    metavar="DEG,MM[;DEG,MM...]",
                    help="robot pose error levels per axis, each its own rows (default 0,0;0.02,0.2)")
    sp.add_argument("--mounts", default=",".join(MOUNTS), metavar="LIST",
                    help="eye-in-hand, eye-to-hand or both (default both)")
    add_seed(sp, "seed of the cells (default 0)")
    sp.add_argument("--threads", type=int, default=1, metavar="T",
                    help="threads of OpenCV and of numpy's and scipy's OpenBLAS (default 1; 0: leave them)")
    add_json(sp)


def run(args) -> int:
    if args.repeat < 1:
        fail(f"--repeat must be at least 1, got {args.repeat}")
    if args.threads < 0:
        fail(f"--threads must be >= 0, got {args.threads}")
    if min(args.k_list) < 4:
        fail(f"--k-list: hand-eye with the mask pose unknown needs at least 4 stations, got {min(args.k_list)}")
    mounts = [m.strip() for m in args.mounts.split(",") if m.strip()]
    if not mounts or any(m not in MOUNTS for m in mounts):
        fail(f"--mounts must name {' and/or '.join(MOUNTS)}, got {args.mounts!r}")
    data = handeye_speed(args.k_list, args.repeat, args.noise_px, args.robot_noise, args.seed,
                         None if args.threads == 0 else args.threads, mounts)
    print_table(handeye_speed_table(data), args)
    emit_json(data, args.json)
    return 0
