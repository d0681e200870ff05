"""Hand-eye calibration time against the OpenCV pipeline, for many stations.

Simulated eye-in-hand cells (calib_synth.cell.make_cell) of K = 30, 100 and 300 stations, 0.3 px
pixel noise, the robot poses exact unless --robot-noise is given. calib solves with the mask
pose unknown and f fixed at the truth (calibrate_hand_eye with its defaults otherwise, so
with its leave-one-station-out validation); the OpenCV pipeline is cv2.solvePnP (ITERATIVE,
the true K) per station and cv2.calibrateHandEye TSAI on those poses. Each round times calib
and the pipeline once, interleaved (their order alternating from round to round); a time is
the median over the --repeat rounds. Reports the times (s), their ratio, each one's log-log
growth exponent between K = 100 and 300 (or the two largest K), and the rotation (deg) and
translation (mm) error of flange_from_camera from the simulation's truth for both. Threads of
OpenCV and of numpy's and scipy's OpenBLAS are limited to --threads (default 1). Goals
(stated): at K = 300 calib at most 2.5 x the pipeline, growth from 100 to 300 at most K^1.3.
The load average is recorded; nothing asserts a speed.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from calib.handeye import HAND_EYE_METHODS, calibrate_hand_eye, quiet_opencv
from calib.transforms import make_transform
from calib_synth.cell import make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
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

HANDEYE_SPEED_K = (30, 100, 300)
HANDEYE_SPEED_NOISE_PX = 0.3
#: Goals: calib over the OpenCV pipeline at the largest K, and calib's growth exponent.
GOAL_RATIO, GOAL_GROWTH = 2.5, 1.3


def opencv_pipeline(cell, views) -> np.ndarray:
    """flange_from_camera (4, 4) by cv2.solvePnP per station and cv2.calibrateHandEye TSAI."""
    K = cell.camera.camera_matrix()
    Rg, tg, Rc, tc = [], [], [], []
    for B, (p, uv) in zip(cell.world_from_flange, views):
        _, rvec, tvec = cv2.solvePnP(p, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        Rg.append(B[:3, :3])
        tg.append(B[:3, 3].reshape(3, 1))
        Rc.append(cv2.Rodrigues(rvec)[0])
        tc.append(tvec)
    with quiet_opencv():
        R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=HAND_EYE_METHODS["TSAI"])
    return make_transform(R, t.ravel())


def calib_solution(cell, views) -> np.ndarray:
    """flange_from_camera (4, 4) of calibrate_hand_eye, mask pose unknown, f fixed."""
    return calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True).flange_from_camera


def growth_exponent(k_list, times) -> float | None:
    """log-log slope of time between K = 100 and 300, or the two largest K (None with one K)."""
    ks = sorted(k_list)
    if len(ks) < 2:
        return None
    a, b = (100, 300) if 100 in ks and 300 in ks else (ks[-2], ks[-1])
    return math.log(times[b] / times[a]) / math.log(b / a)


def handeye_speed(k_list=HANDEYE_SPEED_K, repeat: int = 3, noise_px: float = HANDEYE_SPEED_NOISE_PX,
                  robot_noise: tuple = (0.0, 0.0), seed: int = 0, threads: int | None = 1) -> dict:
    """Times and errors of calib and the OpenCV pipeline per K (module docstring).

    Returns
    -------
    dict
        ``{"study", "k_list", "repeat", "noise_px", "robot_noise": {"rotation_deg", "translation_mm"},
        "seed", "threads", "load_average": {"before", "after"}, "rows": [{"stations", "calib_s",
        "opencv_s", "ratio", "calib_rot_deg", "calib_trans_mm", "opencv_rot_deg", "opencv_trans_mm"}],
        "growth": {"from_k", "to_k", "calib", "opencv"}, "goals": [{"goal", "value", "met"}]}``;
        times are medians over the rounds, s.
    """
    k_list = sorted(set(int(k) for k in k_list))
    load_before = load_average()
    rows = []
    with limited_threads(threads):
        for K in k_list:
            rng = np.random.default_rng([seed, K])
            cell = make_cell(rng, K, robot_noise=robot_noise)
            views = cell.views(noise_px, rng)
            times = {"calib": [], "opencv": []}
            solutions = {}
            for i in range(repeat):
                order = (("calib", calib_solution), ("opencv", opencv_pipeline))
                for name, solve in order if i % 2 == 0 else order[::-1]:
                    t = time.perf_counter()
                    solutions[name] = solve(cell, views)
                    times[name].append(time.perf_counter() - t)
            c, o = float(np.median(times["calib"])), float(np.median(times["opencv"]))
            ce, oe = hand_eye_errors(solutions["calib"], cell.X), hand_eye_errors(solutions["opencv"], cell.X)
            rows.append({"stations": K, "calib_s": c, "opencv_s": o, "ratio": c / o,
                         "calib_rot_deg": ce[0], "calib_trans_mm": ce[1],
                         "opencv_rot_deg": oe[0], "opencv_trans_mm": oe[1]})
    by_k = {r["stations"]: r for r in rows}
    growth = None
    if len(k_list) >= 2:
        a, b = (100, 300) if 100 in by_k and 300 in by_k else (k_list[-2], k_list[-1])
        growth = {"from_k": a, "to_k": b,
                  "calib": growth_exponent(k_list, {k: r["calib_s"] for k, r in by_k.items()}),
                  "opencv": growth_exponent(k_list, {k: r["opencv_s"] for k, r in by_k.items()})}
    big = by_k.get(300)
    goals = [{"goal": f"K = 300: calib <= {GOAL_RATIO:g} x the OpenCV pipeline",
              "value": None if big is None else big["ratio"],
              "met": None if big is None else big["ratio"] <= GOAL_RATIO},
             {"goal": f"growth from K = 100 to 300 <= K^{GOAL_GROWTH:g}",
              "value": None if growth is None or growth["from_k"] != 100 else growth["calib"],
              "met": None if growth is None or growth["from_k"] != 100 else growth["calib"] <= GOAL_GROWTH}]
    return {"study": "handeye-speed", "k_list": k_list, "repeat": repeat, "noise_px": noise_px,
            "robot_noise": {"rotation_deg": robot_noise[0], "translation_mm": robot_noise[1]}, "seed": seed,
            "threads": threads, "load_average": {"before": load_before, "after": load_average()},
            "rows": rows, "growth": growth, "goals": goals}


def handeye_speed_table(data: dict) -> str:
    """Markdown table of :func:`handeye_speed`."""
    rn, la = data["robot_noise"], data["load_average"]
    lines = [f"eye-in-hand cells, {data['noise_px']} px noise, robot noise {rn['rotation_deg']} deg / "
             f"{rn['translation_mm']} mm; mask pose unknown, f fixed; median of {data['repeat']} interleaved "
             f"rounds; threads {data['threads']}; load average {la['before']} before, {la['after']} after", "",
             "| K | calib s | OpenCV s | calib / OpenCV | calib rot deg | calib trans mm | OpenCV rot deg | "
             "OpenCV trans mm |", "|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        lines.append(f"| {r['stations']} | {r['calib_s']:.3f} | {r['opencv_s']:.3f} | {r['ratio']:.2f} | "
                     f"{r['calib_rot_deg']:.5f} | {r['calib_trans_mm']:.4f} | {r['opencv_rot_deg']:.5f} | "
                     f"{r['opencv_trans_mm']:.4f} |")
    g = data["growth"]
    if g is not None:
        lines += ["", f"growth exponent K = {g['from_k']} to {g['to_k']}: calib {g['calib']:.2f}, "
                      f"OpenCV {g['opencv']:.2f}"]
    lines += goal_lines(data["goals"])
    return "\n".join(lines)


def _deg_mm(text: str) -> tuple:
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(text)
    return float(parts[0]), float(parts[1])


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--k-list", type=int_list, default=list(HANDEYE_SPEED_K), metavar="K1,K2,...",
                    help=f"numbers of stations (default {','.join(map(str, HANDEYE_SPEED_K))})")
    sp.add_argument("--repeat", type=int, default=3, metavar="R", help="timed rounds per K (default 3)")
    sp.add_argument("--noise-px", type=float, default=HANDEYE_SPEED_NOISE_PX, metavar="S",
                    help=f"pixel noise (default {HANDEYE_SPEED_NOISE_PX})")
    sp.add_argument("--robot-noise", type=_deg_mm, default=(0.0, 0.0), metavar="DEG,MM",
                    help="robot pose noise per axis (default 0,0: exact poses)")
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
    data = handeye_speed(args.k_list, args.repeat, args.noise_px, args.robot_noise, args.seed,
                         None if args.threads == 0 else args.threads)
    print_table(handeye_speed_table(data), args)
    emit_json(data, args.json)
    return 0
