"""Slit sensors (paper 1): pose error against motion size.

Pose error of the linear (paper) and iterated methods against the size of the body motion,
noise-free by default; the log-log slope of the linear error (2 expected: the linearisation
error is second order).

The scenes are calib_synth.slit's: the car body (six sensors on its corner lines) or the paper's
Fig 6 box. Each trial draws a motion shape; every size scales the same shapes.
"""

from __future__ import annotations

import numpy as np

from calib.transforms import rotation_angle_deg
from calib_synth.slit import SlitScene, car_body_scene, fig6_scene, measure, motion
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, fail, positive_sizes, print_table

NAME = "slit-motion"
MOTION_SIZES = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1)
#: calib.slit's exact-model (Gauss-Newton) method, the "iterated" rows of the studies (their columns keep the
#: method's earlier name, so that tables of different dates compare).
EXACT_METHOD = "refined"


def scene_by_name(name: str) -> SlitScene:
    """The scene of ``--scene``: "car" (:func:`calib_synth.slit.car_body_scene`) or "fig6"
    (:func:`calib_synth.slit.fig6_scene`)."""
    if name == "car":
        return car_body_scene()
    if name == "fig6":
        return fig6_scene()
    fail(f"unknown scene {name!r}; expected car or fig6")


def pose_errors(pose, truth: np.ndarray) -> tuple[float, float]:
    """(rotation error, deg; translation error, mm) of a SlitPose's ref_from_body against the true (4, 4)."""
    return (rotation_angle_deg(pose.ref_from_body[:3, :3], truth[:3, :3]),
            float(np.linalg.norm(pose.ref_from_body[:3, 3] - truth[:3, 3])))


def slit_motion(sizes=MOTION_SIZES, trials: int = 20, seed: int = 0, scene: str = "car",
                noise_mm: float = 0.0) -> dict:
    """Pose error against motion size, linear (paper, eq 63) and iterated (Gauss–Newton).

    Each trial draws a motion shape d (6,) uniform in [−1, 1]⁶; the motion of size s has
    z-y-x angles s·d[:3] rad and translation s·L·d[3:] mm, L the scene's length scale (1 m
    for the car, the box's 200 mm for fig6), so that all sizes share the same shapes.

    Returns
    -------
    dict
        ``{"study": "slit-motion", "scene", "trials", "seed", "noise_mm", "length_mm",
        "rows": [{"size", "max_angle_deg", "max_translation_mm", "linear_rot_deg",
        "linear_pos_mm", "iterated_rot_deg", "iterated_pos_mm", "iterated_max_steps",
        "iterated_not_converged"}], "slope_linear_rot", "slope_linear_pos"}``; errors are
        medians over the trials, slopes those of a least-squares line through the logarithms
        of the linear medians against log(size).
    """
    sc = scene_by_name(scene)
    setup = sc.setup()
    rng = np.random.default_rng(seed)
    shapes = rng.uniform(-1, 1, (trials, 6))
    noise_rng = np.random.default_rng(seed + 1)
    rows = []
    for s in sizes:
        lin, it, steps, bad = [], [], [], 0
        for d in shapes:
            T = motion(s, d, sc.size_mm)
            P = measure(sc, T, noise_mm, noise_rng)
            lin.append(pose_errors(setup.estimate(P, "linear"), T))
            pose = setup.estimate(P, EXACT_METHOD)
            it.append(pose_errors(pose, T))
            steps.append(pose.iterations)
            bad += not pose.converged
        lin, it = np.array(lin), np.array(it)
        rows.append({"size": float(s), "max_angle_deg": float(np.degrees(s)),
                     "max_translation_mm": float(s * sc.size_mm),
                     "linear_rot_deg": float(np.median(lin[:, 0])), "linear_pos_mm": float(np.median(lin[:, 1])),
                     "iterated_rot_deg": float(np.median(it[:, 0])), "iterated_pos_mm": float(np.median(it[:, 1])),
                     "iterated_max_steps": int(max(steps)), "iterated_not_converged": int(bad)})
    x = np.log([r["size"] for r in rows])
    slope = {k: float(np.polyfit(x, np.log([r[f"linear_{k}"] for r in rows]), 1)[0]) for k in ("rot_deg", "pos_mm")}
    return {"study": "slit-motion", "scene": sc.name, "trials": trials, "seed": seed, "noise_mm": noise_mm,
            "length_mm": sc.size_mm, "rows": rows, "slope_linear_rot": slope["rot_deg"],
            "slope_linear_pos": slope["pos_mm"]}


def slit_motion_table(data: dict) -> str:
    lines = [(f"slit-motion: scene {data['scene']}, {data['trials']} motion shapes, noise {data['noise_mm']} mm; "
              f"angles up to size rad, translations up to size x {data['length_mm']:g} mm; medians"),
             (f"{'size':>6s} {'max deg':>8s} {'max mm':>7s} | {'linear rot deg':>14s} {'linear pos mm':>13s} | "
              f"{'iterated rot deg':>16s} {'iterated pos mm':>15s} {'steps':>5s}")]
    for r in data["rows"]:
        lines.append(f"{r['size']:6.3f} {r['max_angle_deg']:8.3f} {r['max_translation_mm']:7.1f} | "
                     f"{r['linear_rot_deg']:14.3e} {r['linear_pos_mm']:13.3e} | {r['iterated_rot_deg']:16.3e} "
                     f"{r['iterated_pos_mm']:15.3e} {r['iterated_max_steps']:5d}"
                     + (f"  ({r['iterated_not_converged']} not converged)" if r["iterated_not_converged"] else ""))
    lines.append(f"log-log slope of the linear error: rotation {data['slope_linear_rot']:.3f}, "
                 f"translation {data['slope_linear_pos']:.3f} (2 expected: the linearisation error is second order)")
    return "\n".join(lines)


def add_parser(sub) -> None:
    mo = add_study(sub, NAME, __doc__)
    mo.add_argument("--scene", choices=("car", "fig6"), default="car", help="car body (default) or the paper's box")
    mo.add_argument("--sizes", default=",".join(map(str, MOTION_SIZES)), metavar="S1,S2,...",
                    help="motion sizes: largest angle in rad (default %(default)s)")
    mo.add_argument("--trials", type=int, default=20, metavar="N", help="motion shapes per size (default 20)")
    mo.add_argument("--noise-mm", type=float, default=0.0, metavar="S", help="measurement noise, mm (default 0)")
    add_seed(mo)
    add_json(mo)


def run(args) -> int:
    if args.trials < 1:
        fail(f"--trials must be at least 1, got {args.trials}")
    sizes = positive_sizes(args.sizes)
    if len(sizes) < 2:
        fail("--sizes needs at least two sizes for the slope")
    data = slit_motion(sizes, trials=args.trials, seed=args.seed, scene=args.scene, noise_mm=args.noise_mm)
    print_table(slit_motion_table(data), args)
    emit_json(data, args.json)
    return 0
