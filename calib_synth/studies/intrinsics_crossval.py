"""The lens-model check of calib intrinsics (cross-validation of two halves) on synthetic lenses.

Does the check flag a lens that the fitted model cannot represent, and leave an adequate one
alone? Each trial draws --views random tilted views (15-40 deg, any spin, 450-650 mm away) of a
9 x 7 planar target at 40 mm pitch, every point inside a 1280 x 960 image, projects the known
points with the true lens of the case, adds Gaussian pixel noise (--sigma, default 0.2 px), and
runs calib.calibrate_intrinsics with its defaults (the board warp estimated, outliers dropped;
--pinned: warp=False, robust=False) and the default opencv terms (fx, fy, cx, cy, k1, k2, p1, p2),
then its default lens-model check (calib.intrinsics.solver.cross_validate, as
calibrate_intrinsics runs it; the leave-one-view-out jackknife, which does not enter the check,
is skipped): the two halves of the views, split in order and by the distance of their points
from the image centre, fitted alone and compared over the image, the implied rotation fitted
(calib.intrinsics.crossval). A trial is flagged when the difference is more than 2 times its
predicted sigma (sqrt(chi^2 / dof) over 2). Cases (all fx 1100, fy 1095, cx 650, cy 470 px,
k1 -0.12, k2 0.08, p1 4e-4, p2 -3e-4):

- adequate: that lens (the fitted model is the true one); goal: flagged in at most 5% of trials;
- adequate-bent: that lens, the board bent by the warp study's bow (warp_x 0.8, warp_y -0.3 mm;
  the warp estimated by default follows it); goal: flagged in at most 5% of trials;
- rational: with OpenCV's rational denominator k4 = 1 (the plain model leaves ~0.2 px of
  model error noise-free); goal: flagged in at least 95% of trials;
- thin-prism: with thin-prism terms s1 = 0.03, s3 = -0.02 (~0.3 px of model error noise-free,
  partly absorbed by p1, p2 and the centre); goal: flagged in at least 95% of trials.

The table gives per case the noise-free rms of the fit (the model error), the flag rate, the
median and 5-95% range of the ratio over the trials, and the check's median time. The views
are point projections (no image rendering): the check sees only the corners, as from a
detector.
"""

from __future__ import annotations

import datetime
import time

import numpy as np

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    goal_lines,
    limited_threads,
    load_average,
    positive_int,
    print_table,
)

NAME = "intrinsics-crossval"

IMAGE_SIZE = (1280, 960)
K_TRUE = ((1100.0, 0.0, 650.0), (0.0, 1095.0, 470.0), (0.0, 0.0, 1.0))
_BASE = (-0.12, 0.08, 4e-4, -3e-4, 0.0)
#: The true dist_coeffs of each case.
CASES = {"adequate": _BASE, "adequate-bent": _BASE, "rational": _BASE + (1.0, 0.0, 0.0),
         "thin-prism": _BASE + (0.0, 0.0, 0.0, 0.03, 0.0, -0.02, 0.0)}
#: The bow of the board (warp_x, warp_y, mm) of each case (default flat).
BOW_MM = {"adequate-bent": (0.8, -0.3)}
#: Flag-rate goals: (case, at most / at least, rate).
GOALS = (("adequate", "at most", 0.05), ("adequate-bent", "at most", 0.05), ("rational", "at least", 0.95),
         ("thin-prism", "at least", 0.95))


def true_camera(case: str):
    from calib.camera import Camera

    return Camera.from_camera_matrix(np.array(K_TRUE), list(CASES[case]))


def run_trial(camera, n_views: int, sigma_px: float, rng, pinned: bool = False, bow_mm=None) -> dict:
    """One trial: the noise-free fit's rms (the model error) and the noisy fit's check; with
    ``pinned`` the board taken as flat and every point kept (warp=False, robust=False), else
    calibrate_intrinsics' defaults (the warp estimated, the outliers dropped); ``bow_mm``
    (warp_x, warp_y) bends the board that is projected (the calibration is given it flat)."""
    from calib.intrinsics import calibrate_intrinsics
    from calib.intrinsics.model import board_extent, warped_points
    from calib.intrinsics.solver import cross_validate
    from calib.transforms import apply_transform
    from calib_synth.studies.intrinsics_accuracy import draw_views, target_points

    p = target_points("planar")
    seen = p if bow_mm is None else warped_points(p, board_extent([p]), bow_mm)
    poses = draw_views(camera, seen, n_views, rng)
    exact = [(p, camera.project(apply_transform(T, seen))) for T in poses]
    settings = {"warp": False, "robust": False} if pinned else {}
    model_error = calibrate_intrinsics(exact, image_size=IMAGE_SIZE, validation=False, warp=bow_mm is not None,
                                       robust=False).rms_px
    noisy = [(q, uv + rng.normal(0.0, sigma_px, uv.shape)) for q, uv in exact]
    result = calibrate_intrinsics(noisy, image_size=IMAGE_SIZE, validation=False, **settings)
    check = cross_validate(result)
    return {"model_error_rms_px": model_error, "ratio": check.ratio, "flagged": check.flagged,
            "observed_rms_px": check.observed_rms_px, "predicted_rms_px": check.predicted_rms_px,
            "seconds": check.seconds, "rejected_points": len(result.rejected["points"]),
            "restored_points": check.restored_points, "split": check.split}


def intrinsics_crossval(trials: int = 200, n_views: int = 20, sigma_px: float = 0.2, seed: int = 0,
                        cases=tuple(CASES), pinned: bool = False) -> dict:
    """Every case (module docstring); returns the JSON document."""
    from calib.errors import DegenerateConfigurationError

    rng = np.random.default_rng(seed)
    rows = []
    start = time.perf_counter()
    with limited_threads(1):
        for case in cases:
            camera, out, failed = true_camera(case), [], 0
            while len(out) < trials:
                try:
                    out.append(run_trial(camera, n_views, sigma_px, rng, pinned, BOW_MM.get(case)))
                except DegenerateConfigurationError:
                    failed += 1
            ratio = np.array([t["ratio"] for t in out])
            rows.append({"case": case, "dist_coeffs": list(CASES[case]), "trials": trials, "failed_trials": failed,
                         "model_error_rms_px": float(np.median([t["model_error_rms_px"] for t in out])),
                         "flag_rate": float(np.mean([t["flagged"] for t in out])),
                         "ratio_median": float(np.median(ratio)), "ratio_5_95": np.percentile(ratio, [5, 95]).tolist(),
                         "check_seconds_median": float(np.median([t["seconds"] for t in out])),
                         "rejected_points_mean": float(np.mean([t["rejected_points"] for t in out])),
                         "restored_points_mean": float(np.mean([t["restored_points"] for t in out])),
                         "radius_split_decides": float(np.mean([t["split"] == "radius" for t in out]))})
    by_case = {r["case"]: r for r in rows}
    goals = [{"goal": f"{case}: flagged in {how} {rate:.0%} of trials", "value": 100 * by_case[case]["flag_rate"],
              "met": (by_case[case]["flag_rate"] <= rate) if how == "at most" else (by_case[case]["flag_rate"] >= rate)}
             for case, how, rate in GOALS if case in by_case]
    return {"study": NAME, "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "load_average": load_average(), "pinned": pinned, "trials": trials, "views": n_views, "sigma_px": sigma_px,
            "seed": seed,
            "image_size": list(IMAGE_SIZE), "camera_matrix": [list(r) for r in K_TRUE], "cases": rows,
            "goals": goals, "seconds": time.perf_counter() - start}


def table(data: dict) -> str:
    settings = "warp=False, robust=False (--pinned)" if data["pinned"] else "the defaults"
    lines = [f"intrinsics-crossval: {data['trials']} trials of {data['views']} views, pixel noise "
             f"{data['sigma_px']} px, seed {data['seed']}, {settings}, load average {data['load_average']}",
             "case          model error   flagged   ratio median   ratio 5-95%    check time   rejected / taken",
             "              (rms px)                                              (median s)   back (mean pts)"]
    for r in data["cases"]:
        lo, hi = r["ratio_5_95"]
        lines.append(f"{r['case']:12s}  {r['model_error_rms_px']:11.3f}   {100 * r['flag_rate']:6.1f}%   "
                     f"{r['ratio_median']:12.2f}   {lo:5.2f}-{hi:5.2f}    {r['check_seconds_median']:10.3f}   "
                     f"{r['rejected_points_mean']:.1f} / {r['restored_points_mean']:.1f}")
    return "\n".join(lines + goal_lines(data["goals"], "%"))


def _cases(text: str) -> list:
    import argparse

    cases = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        raise argparse.ArgumentTypeError(f"unknown case {', '.join(bad) or text!r}: "
                                         f"expected some of {', '.join(CASES)}")
    return cases


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    p.add_argument("--trials", type=positive_int, default=200, metavar="N", help="trials per case (default 200)")
    p.add_argument("--views", type=positive_int, default=20, metavar="K", help="views per trial (default 20)")
    p.add_argument("--sigma", type=float, default=0.2, metavar="PX", help="pixel noise sigma, px (default 0.2)")
    p.add_argument("--cases", type=_cases, default=list(CASES), metavar="C1,C2",
                   help=f"the cases to run (default all: {','.join(CASES)})")
    p.add_argument("--pinned", action="store_true",
                   help="fit with the board flat and every point kept (warp=False, robust=False), not the defaults")
    add_seed(p)
    add_json(p)


def run(args) -> int:
    if not args.sigma > 0:
        fail(f"--sigma must be a number > 0, got {args.sigma}")
    if args.views < 6:
        fail(f"--views must be at least 6 (3 per half), got {args.views}")
    data = intrinsics_crossval(trials=args.trials, n_views=args.views, sigma_px=args.sigma, seed=args.seed,
                              pinned=args.pinned, cases=tuple(args.cases))
    print_table(table(data), args)
    emit_json(data, args.json)
    return 0
