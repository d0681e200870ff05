"""Slit sensors (paper 1): pose error against the number of sensors.

Every subset of 3, 4 and 6 of the car-body sensors: rank, and RMS pose error with measurement
noise and from the linearisation; ranks of the Fig 6 sensors.

How many 3-sensor subsets reach rank 6, the median over the rank-6 subsets of each subset's
RMS error for the linear (paper) and the iterated method, and the ranks of the paper's Fig 6
sensors taken 3 and 4 at a time.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from calib.errors import DegenerateConfigurationError
from calib.transforms import make_transform, matrix_from_euler_zyx
from calib_synth.slit import CAR_EDGES, car_body_scene, fig6_scene, measure
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, fail, print_table
from calib_synth.studies.slit_motion import EXACT_METHOD, pose_errors

NAME = "slit-sensors"
SENSOR_COUNTS = (3, 4, 6)


def slit_sensors(trials: int = 200, noise_mm: float = 0.05, seed: int = 0, counts=SENSOR_COUNTS,
                 motion_deg: float = 0.5, motion_mm: float = 2.0) -> dict:
    """Pose error against the number of sensors: every subset of ``counts`` sensors of the car body.

    For each subset of rank 6, ``trials`` random small motions (angles uniform within
    ±``motion_deg``, translations within ±``motion_mm``) are measured with Gaussian noise
    ``noise_mm`` on each sensor's y and z and solved by both methods (RMS errors over the
    trials); and the noise-free linearisation error of the linear method is measured on the
    same motions. Subsets below rank 6 are counted, not solved.

    Returns
    -------
    dict
        ``{"study": "slit-sensors", ..., "rows": [{"sensors", "subsets", "rank6", "ranks",
        "condition_median", "linear_rot_deg", "linear_pos_mm", "iterated_rot_deg",
        "iterated_pos_mm", "linearisation_rot_deg", "linearisation_pos_mm", "best", "worst"}],
        "fig6": [{"sensors", "rank"}], "comparison"}``; a row's errors are medians over its
        rank-6 subsets of the per-subset RMS errors; ``best``/``worst`` name the subsets of
        least and largest linear rotation error.
    """
    sc = car_body_scene()
    rng = np.random.default_rng(seed)
    shapes = rng.uniform(-1, 1, (trials, 6))
    truths = [make_transform(matrix_from_euler_zyx(*np.radians(motion_deg * d[:3])), motion_mm * d[3:])
              for d in shapes]
    rows = []
    for k in counts:
        per, ranks = [], {}
        for idx in itertools.combinations(range(len(sc)), k):
            sub = sc.subset(idx)
            try:
                setup = sub.setup()
            except DegenerateConfigurationError as exc:
                ranks[exc.rank] = ranks.get(exc.rank, 0) + 1
                continue
            ranks[6] = ranks.get(6, 0) + 1
            noise_rng = np.random.default_rng([seed, *idx])
            e = {"linear": [], "iterated": [], "linearisation": []}
            for T in truths:
                P = measure(sub, T, noise_mm, noise_rng)
                e["linear"].append(pose_errors(setup.estimate(P, "linear"), T))
                e["iterated"].append(pose_errors(setup.estimate(P, EXACT_METHOD), T))
                e["linearisation"].append(pose_errors(setup.estimate(measure(sub, T), "linear"), T))
            rms = {m: np.sqrt(np.mean(np.square(v), axis=0)) for m, v in e.items()}
            per.append({"sensors": list(sub.names), "condition": setup.condition_number, **rms})
        row = {"sensors": k, "subsets": math.comb(len(sc), k), "rank6": len(per),
               "ranks": {str(r): c for r, c in sorted(ranks.items())}}
        if per:
            row["condition_median"] = float(np.median([p["condition"] for p in per]))
            for m in ("linear", "iterated", "linearisation"):
                row[f"{m}_rot_deg"] = float(np.median([p[m][0] for p in per]))
                row[f"{m}_pos_mm"] = float(np.median([p[m][1] for p in per]))
            order = sorted(per, key=lambda p: p["linear"][0])
            row["best"] = {"sensors": order[0]["sensors"], "linear_rot_deg": float(order[0]["linear"][0])}
            row["worst"] = {"sensors": order[-1]["sensors"], "linear_rot_deg": float(order[-1]["linear"][0])}
        rows.append(row)
    fig = fig6_scene(1.0)
    fig6 = []
    for k in (3, 4):
        for idx in itertools.combinations(range(len(fig)), k):
            try:
                rank = fig.subset(idx).setup().rank
            except DegenerateConfigurationError as exc:
                rank = exc.rank
            fig6.append({"sensors": [i + 1 for i in idx], "rank": rank})
    solved = [r for r in rows if r["rank6"]]
    lin = [r["linear_rot_deg"] for r in solved]
    decreasing = all(a > b for a, b in itertools.pairwise(lin))
    comparison = (f"median linear rotation error {' -> '.join(f'{v:.4f}' for v in lin)} deg for "
                  f"{' -> '.join(str(r['sensors']) for r in solved)} sensors: "
                  + ("more sensors reduce the error, as the paper says" if decreasing else
                     "the error does NOT decrease monotonically with the number of sensors"))
    return {"study": "slit-sensors", "scene": sc.name, "trials": trials, "noise_mm": noise_mm, "seed": seed,
            "motion_deg": motion_deg, "motion_mm": motion_mm, "rows": rows, "fig6": fig6, "comparison": comparison}


def slit_sensors_table(data: dict) -> str:
    lines = [(f"slit-sensors: car body, every subset of k of its {len(CAR_EDGES)} sensors; {data['trials']} motions "
              f"within +-{data['motion_deg']:g} deg, +-{data['motion_mm']:g} mm; noise {data['noise_mm']} mm on "
              "sensor y and z; RMS errors, median over the rank-6 subsets"),
             (f"{'k':>2s} {'rank 6':>9s} {'cond':>7s} | {'linear deg':>10s} {'linear mm':>9s} | {'iterated deg':>12s} "
              f"{'iterated mm':>11s} | {'lin.err deg':>11s} {'lin.err mm':>10s}")]
    for r in data["rows"]:
        head = f"{r['sensors']:2d} {r['rank6']:4d}/{r['subsets']:<4d}"
        if not r["rank6"]:
            lines.append(f"{head} (no subset of rank 6: ranks {r['ranks']})")
            continue
        lines.append(f"{head} {r['condition_median']:7.1f} | {r['linear_rot_deg']:10.5f} {r['linear_pos_mm']:9.4f} | "
                     f"{r['iterated_rot_deg']:12.5f} {r['iterated_pos_mm']:11.4f} | "
                     f"{r['linearisation_rot_deg']:11.2e} {r['linearisation_pos_mm']:10.2e}")
    for r in data["rows"]:
        if r["rank6"] and r["subsets"] > 1:
            lines.append(f"k = {r['sensors']}: best {'+'.join(r['best']['sensors'])} "
                         f"({r['best']['linear_rot_deg']:.5f} deg), worst {'+'.join(r['worst']['sensors'])} "
                         f"({r['worst']['linear_rot_deg']:.5f} deg); ranks {r['ranks']}")
    lines.append("paper's Fig 6 box: rank of A for its sensors taken 3 and 4 at a time: "
                 + ", ".join(f"{'+'.join(map(str, f['sensors']))}: {f['rank']}" for f in data["fig6"]))
    lines.append(data["comparison"])
    return "\n".join(lines)


def add_parser(sub) -> None:
    se = add_study(sub, NAME, __doc__)
    se.add_argument("--trials", type=int, default=200, metavar="N", help="motions per subset (default 200)")
    se.add_argument("--noise-mm", type=float, default=0.05, metavar="S",
                    help="noise on each sensor's y and z, mm (default 0.05)")
    add_seed(se)
    add_json(se)


def run(args) -> int:
    if args.trials < 1:
        fail(f"--trials must be at least 1, got {args.trials}")
    if not args.noise_mm > 0:
        fail(f"--noise-mm must be > 0, got {args.noise_mm}")
    data = slit_sensors(trials=args.trials, noise_mm=args.noise_mm, seed=args.seed)
    print_table(slit_sensors_table(data), args)
    emit_json(data, args.json)
    return 0
