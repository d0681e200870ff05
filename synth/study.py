"""Benchmarks and studies of calib, run as ``python -m synth.study COMMAND``.

Commands:

- ``throughput``: images per second of the command line's image path
  (:func:`calib.views.detect_all` then :func:`calib.views.solve_views`, exactly what
  ``calib extrinsics --mask ... --fix-focal --jobs N`` runs) on the 13 OpenCV
  chessboard photos of ``tests/data/images/opencv_chessboard_9x6``, repeated
  ``--repeat`` times, with ``jobs=1`` and ``jobs=2`` in the same run. Each setting
  is timed twice, in the order 1, 2, 2, 1, so that neither profits from a warm
  cache or a quiet machine more than the other; a row reports the mean of its two
  runs. ``ratio`` is images/s with 2 jobs over images/s with 1 job (the speed-up).
- ``points``: paper 2's simulation on Tsai's data (§III): pose error against the number of
  points n = 5 … 100. Random draws of n of the tsai-ncc preset's 300 world points (3 planes),
  exact pixels of the preset pose with its true camera but κ1 = 0 (distortion-free, so that
  only the chosen Gaussian pixel noise matters, 0.1 px by default, about Willson's), f
  unknown, solved by batch least squares (:func:`calib.solve_extrinsics`) and by RLS
  (:class:`calib.IncrementalExtrinsics`) on the same points. Reports the fraction of draws
  determined and the median and 90th-percentile rotation, position and f errors, and
  compares them with the paper's statement (5 points give the 8-unknown system rank 7: no
  solution; 6 non-coplanar points are the minimum). ``--plot`` needs matplotlib, which is
  not a dependency.
- ``ellipse-bias``: the area centroid of every projected dot of the tsai-ncc and tsai-cc
  presets (radius 0.25 × spacing, as synth/render.py draws them; 720 boundary points
  projected with ``camera.project``) against the projection of the dot's centre, with the
  preset's lens distortion and without it (perspective alone).

- ``crlb``: every method's accuracy against the Cramér–Rao bound. The tsai-ncc camera
  (f = 70 mm, κ1 set to 0 so that every method sees the same model) and pose (about 2 m
  away) look at a Tsai-like 8 × 7 × 3 target (8 × 7 dots at 20 mm pitch on z = 0, 20, 40 mm,
  centred where the preset's 10 × 10 grid is: 168 points). For each pixel noise σ, ``--trials``
  noisy copies of the exact pixels are solved by calib's linear method (all pairs, the paper's,
  and sparse pairs), calib refined (f free, and f fixed at the truth), cv2.solvePnP ITERATIVE and
  SQPNP (true K) and cv2.calibrateCamera on the one view (only f and the pose free; it needs an
  initial K, 1.1 × the true f, and CALIB_USE_INTRINSIC_GUESS, which OpenCV requires for a
  non-planar rig). The bound at the truth is ``σ² (JᵀJ)⁻¹`` with J the analytic Jacobian of
  the projections (:class:`calib.refine.ProjectionModel`) with respect to (rvec, tvec, f) or (rvec,
  tvec); from it the bounds on the RMSE of the rotation-vector error of camera_from_world
  (sqrt of the trace of its block), of the camera centre ``c = −Rᵀ t`` (propagated with its
  Jacobian) and of f. A row divides the method's RMSEs over the trials by the f-free bound
  when it estimates f, by the f-known bound when it is given f. Also reported: the largest
  pose difference between refined f fixed and solvePnP ITERATIVE (the same maximum-likelihood
  problem), and between refined f free and calibrateCamera. Goals (stated, not asserted): the
  refined methods within 1.10 × the bound; refined f fixed equal to solvePnP ITERATIVE.
- ``speed``: per-view solve time of calib refined (f free, its default start of 4 lines per point;
  and f fixed), calib linear (all and sparse pairs), cv2.solvePnP ITERATIVE (true K) and
  cv2.calibrateCamera on one view (f free, as in ``crlb``) on the same points in one process,
  for N = 20, 50, 150, 500, 1000 random non-coplanar points in a 200 mm box seen by Willson's
  Photometrics Star I (f = 25 mm, 0.5 px noise, fixed seed). Each sample times enough calls to
  last at least 20 ms (``time.perf_counter``); the ``--repeat`` rounds interleave the methods;
  a time is the median over the rounds. Reports ms per solve, the ratios of calib refined f free
  to solvePnP and to calibrateCamera, and each method's log-log growth exponent between N = 150
  and 1000 (1: linear cost, 2: quadratic). Goals (stated): at N = 150 refined f free at most 3 ×
  solvePnP ITERATIVE and at most 0.5 × calibrateCamera. The load average is recorded: another
  busy process on the machine disturbs the numbers (multithreaded BLAS most of all).

Each command prints a table and, with ``--json OUT``, writes its numbers as JSON (with
``--json -`` the JSON goes to stdout and the table to stderr). Nothing here asserts a
speed: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import textwrap
import time
from pathlib import Path

from calib.transforms import left_jacobian_so3

REPO = Path(__file__).resolve().parent.parent
CHESSBOARD = REPO / "tests" / "data" / "images" / "opencv_chessboard_9x6"


# -- throughput ----------------------------------------------------------------------------

def chessboard_inputs(folder: Path = CHESSBOARD):
    """(image paths, mask, camera) of the OpenCV chessboard photos."""
    from calib.camera.model import load_camera
    from calib.targets.masks import load_mask

    images = sorted(str(p) for p in folder.glob("left*.jpg"))
    if not images:
        raise SystemExit(f"synth.study: error: no left*.jpg photos in {folder}")
    return images, load_mask(folder / "mask.yaml"), load_camera(folder / "left_intrinsics.yml")


def time_batch(images: list, mask, camera, jobs: int) -> float:
    """Seconds to detect and solve every image as ``calib extrinsics --fix-focal --jobs N`` does."""
    from calib.targets.views import detect_all, solve_views

    start = time.perf_counter()
    detected = detect_all(images, mask, jobs=jobs)
    batch = solve_views(detected, mask, camera, method="linear", fix_focal=True, fix_sx=False, pivot="auto")
    seconds = time.perf_counter() - start
    if batch.errors or len(batch.views) != len(images):
        first = batch.errors[0][1] if batch.errors else "views missing"
        raise SystemExit(f"synth.study: error: {len(batch.errors)} of {len(images)} images failed: {first}")
    return seconds


def throughput(repeat: int = 4, jobs_list=(1, 2), folder: Path = CHESSBOARD) -> dict:
    """Time the image path with each number of jobs; see the module docstring.

    Returns
    -------
    dict
        ``{"study": "throughput", "photos", "repeat", "cpus", "rows": [{"jobs", "images", "seconds",
        "images_per_s"}, ...], "ratio"}``; ``seconds`` is the mean of the two runs of a row.
    """
    photos, mask, camera = chessboard_inputs(folder)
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


def _cmd_throughput(args) -> int:
    if args.repeat < 1:
        raise SystemExit(f"synth.study: error: --repeat must be at least 1, got {args.repeat}")
    data = throughput(repeat=args.repeat)
    # With --json -, stdout is the JSON alone and the table goes to stderr.
    print(throughput_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    return 0


# -- points --------------------------------------------------------------------------------

#: Numbers of points of the ``points`` study (paper 2, §III: 5 to 100 of Tsai's points).
POINTS_N = (5, 6, 7, 8, 9, 10, 12, 15, 20, 30, 50, 75, 100)
POINTS_METHODS = ("batch", "rls")
_ERRORS = ("rot_err_deg", "pos_err_rel", "f_err_rel")


def points_target(name: str = "tsai-ncc"):
    """The ``points`` study's target: (p_world (N, 3) mm, uv (N, 2) exact px, camera, world_from_camera).

    The preset's world points (tsai-ncc: 300 on 3 planes) and their exact pixels from the
    preset pose, with the preset camera's κ1 set to 0 (distortion-free, so that only the
    pixel noise the study adds matters).
    """
    import dataclasses

    import numpy as np

    from synth.presets import exact_points, preset

    p = preset(name)
    free = dataclasses.replace(p, camera=p.camera.replace(kappa1=0.0))
    per_image = exact_points(free)
    p_world = np.vstack([pw for _, pw, _ in per_image])
    uv = np.vstack([uv for _, _, uv in per_image])
    return p_world, uv, free.camera, np.linalg.inv(free.camera_from_world)


def pose_errors(result, world_from_camera_true, focal_true: float) -> tuple[float, float, float]:
    """(rotation error deg, |p − p_true| / |p_true|, |f / f_true − 1|) of a Result; p is the
    camera centre in the world."""
    import numpy as np

    from calib.transforms import rotation_angle_deg

    T = result.world_from_camera
    p_true = world_from_camera_true[:3, 3]
    return (rotation_angle_deg(T[:3, :3], world_from_camera_true[:3, :3]),
            float(np.linalg.norm(T[:3, 3] - p_true) / np.linalg.norm(p_true)),
            abs(result.focal_length_mm / focal_true - 1.0))


def _pose_difference(a, b) -> float:
    """Largest relative difference of two Results' f, centre and rotation (rad)."""
    import numpy as np

    from calib.transforms import rotation_angle_deg

    pa, pb = a.world_from_camera[:3, 3], b.world_from_camera[:3, 3]
    return max(abs(a.focal_length_mm / b.focal_length_mm - 1.0), float(np.linalg.norm(pa - pb) / np.linalg.norm(pb)),
               np.radians(rotation_angle_deg(a.world_from_camera[:3, :3], b.world_from_camera[:3, :3])))


def points(draws: int = 200, noise_px: float = 0.1, seed: int = 0, n_list=POINTS_N, preset_name: str = "tsai-ncc",
           pivot: str = "r22", progress=None) -> dict:
    """Pose error against the number of points, batch least squares and RLS (paper 2, §III).

    Each draw takes ``max(n_list)`` distinct points of the target in random order (a seeded
    numpy Generator) and adds Gaussian noise of ``noise_px`` px to their exact pixels; for
    every n, batch least squares (:func:`calib.solve_extrinsics`) solves the first n of
    them, and :class:`calib.IncrementalExtrinsics`, fed the same sequence one point at a
    time, is read after its n-th point, so that both methods see the same points. f is
    unknown (``camera.replace(focal_mm=None)``) and S_x is solved too. Both use ``pivot``:
    "r22" (default) is eq 9 as the paper writes it, so that RLS and batch solve the same
    normalised system and must agree to rounding; with "auto" each batch solve picks its
    own pivot and may differ a little from RLS, whose pivot was fixed at its start (such
    pairs are counted in ``rls_batch_pivot_mismatches`` and left out of
    ``rls_batch_max_rel_diff``).

    A draw whose first n points lie in one plane (classified as calib does) is solved by
    the coplanar system: such draws are counted in ``coplanar`` and kept out of the other
    statistics, which are those of the 8-unknown system that the paper's statement is about.

    Returns
    -------
    dict
        ``{"study": "points", "preset", "n_world_points", "draws", "noise_px", "seed", "pivot", "kappa1",
        "focal_true_mm", "rows": [...], "batch_degenerate_ranks", "batch_plane_plus_one", "rls_batch_max_rel_diff",
        "rls_batch_max_rel_diff_coplanar", "rls_batch_pivot_mismatches", "comparison"}``. A row
        (one per n and method) has ``n_points``, ``method`` ("batch" or "rls"), ``draws``,
        ``coplanar`` (fraction of the draws that are coplanar), ``coplanar_determined`` (fraction
        of those that the coplanar system solved, None without any), ``determined`` (fraction of
        the non-coplanar draws that returned a pose; a DegenerateConfigurationError or None is
        undetermined), and the medians ``rot_err_deg``, ``pos_err_rel``, ``f_err_rel`` and 90th
        percentiles ``*_p90`` over the determined non-coplanar draws (None without any).
        ``batch_degenerate_ranks`` maps n to {rank: count} of the batch solves that raised, and
        ``batch_plane_plus_one`` to how many of those had all points but one in one plane;
        ``rls_batch_max_rel_diff`` is the largest relative difference of f, camera centre and
        rotation (rad) between RLS and batch on the same non-coplanar draw and n, and
        ``rls_batch_max_rel_diff_coplanar`` the same on the coplanar draws (where they can differ:
        on a plane that is not a world z plane, RLS keeps the plane frame of its first 4 points
        and batch takes that of all n, so the same pivot names different normalisations).
    """
    import numpy as np

    from calib import DegenerateConfigurationError, IncrementalExtrinsics, solve_extrinsics
    from calib.extrinsics.solve import classify_points, lone_point_off_plane

    n_list = sorted(set(int(n) for n in n_list))
    p_all, uv_all, camera, world_from_camera = points_target(preset_name)
    if n_list[0] < 1 or n_list[-1] > len(p_all):
        raise SystemExit(f"synth.study: error: numbers of points must be in 1..{len(p_all)}, got {n_list}")
    focal_true = camera.focal_mm
    unknown_f = camera.replace(focal_mm=None)
    rng = np.random.default_rng(seed)
    m = n_list[-1]
    wanted = set(n_list)
    # per n: draws' classification, and per method a list of (errors or None)
    kinds = {n: [] for n in n_list}
    errors = {(n, method): [] for n in n_list for method in POINTS_METHODS}
    ranks = {n: {} for n in n_list}
    lone = {n: 0 for n in n_list}
    max_diff = {"general": 0.0, "coplanar": 0.0}
    mismatches = 0
    for d in range(draws):
        order = rng.choice(len(p_all), m, replace=False)
        p = p_all[order]
        uv = uv_all[order] + (rng.normal(0.0, noise_px, (m, 2)) if noise_px > 0 else 0.0)
        batch = {}
        for n in n_list:
            kinds[n].append(classify_points(p[:n]))
            try:
                batch[n] = solve_extrinsics(p[:n], uv[:n], unknown_f, pivot=pivot)
            except DegenerateConfigurationError as exc:
                batch[n] = None
                key = str(exc.rank)
                ranks[n][key] = ranks[n].get(key, 0) + 1
                lone[n] += lone_point_off_plane(p[:n]) is not None
            errors[n, "batch"].append(None if batch[n] is None
                                      else pose_errors(batch[n], world_from_camera, focal_true))
        inc = IncrementalExtrinsics(unknown_f, pivot=pivot)
        for k in range(m):
            try:
                result = inc.add(p[k], uv[k])
            except DegenerateConfigurationError:
                result = None
            n = k + 1
            if n not in wanted:
                continue
            if result is not None and result.n_points != n:
                result = None  # the last estimate of an earlier, coplanar start: not a pose from n points
            errors[n, "rls"].append(None if result is None else pose_errors(result, world_from_camera, focal_true))
            if result is not None and batch[n] is not None:
                if result.pivot == batch[n].pivot:
                    kind = "coplanar" if kinds[n][-1] == "coplanar" else "general"
                    max_diff[kind] = max(max_diff[kind], _pose_difference(result, batch[n]))
                else:
                    mismatches += 1
        if progress is not None:
            progress(d + 1, draws)
    rows = []
    for n in n_list:
        coplanar = np.array([k == "coplanar" for k in kinds[n]])
        for method in POINTS_METHODS:
            errs = errors[n, method]
            general = [e for e, c in zip(errs, coplanar) if not c]
            solved = np.array([e for e in general if e is not None], float).reshape(-1, 3)
            flat = [e for e, c in zip(errs, coplanar) if c]
            row = {"n_points": n, "method": method, "draws": len(errs), "coplanar": float(coplanar.mean()),
                   "coplanar_determined": (sum(e is not None for e in flat) / len(flat)) if flat else None,
                   "determined": (len(solved) / len(general)) if general else None}
            for j, key in enumerate(_ERRORS):
                row[key] = float(np.median(solved[:, j])) if len(solved) else None
            for j, key in enumerate(_ERRORS):
                row[key + "_p90"] = float(np.percentile(solved[:, j], 90)) if len(solved) else None
            rows.append(row)
    data = {"study": "points", "preset": preset_name, "n_world_points": len(p_all), "draws": draws,
            "noise_px": noise_px, "seed": seed, "pivot": pivot, "kappa1": camera.kappa1, "focal_true_mm": focal_true,
            "rows": rows, "batch_degenerate_ranks": {str(n): ranks[n] for n in n_list},
            "batch_plane_plus_one": {str(n): lone[n] for n in n_list},
            "rls_batch_max_rel_diff": max_diff["general"], "rls_batch_max_rel_diff_coplanar": max_diff["coplanar"],
            "rls_batch_pivot_mismatches": mismatches}
    data["comparison"] = points_comparison(data)
    return data


def _row(data: dict, n: int, method: str = "batch") -> dict | None:
    return next((r for r in data["rows"] if r["n_points"] == n and r["method"] == method), None)


def points_comparison(data: dict) -> str:
    """A short paragraph comparing the table with paper 2's §III, computed from its numbers (batch rows;
    RLS equals them)."""
    parts = ["Paper 2 (§III, Tsai's data): relative error large between 5 and 6 points, nearly flat from "
             "6 to 7, close to the true values from 8 on."]
    r5, r6 = _row(data, 5), _row(data, 6)
    ranks = data["batch_degenerate_ranks"]
    if r5 is not None and r5["determined"] is not None:
        rank_text = ", ".join(f"rank {k} in {v}" for k, v in sorted(ranks["5"].items())) or "no rank loss"
        never = r5["determined"] == 0 and _row(data, 5, "rls")["determined"] == 0
        parts.append(f"Here 5 non-coplanar points were {'never' if never else 'sometimes'} solved: batch "
                     f"{r5['determined']:.0%} and RLS {_row(data, 5, 'rls')['determined']:.0%} of those draws "
                     f"(batch: {rank_text}); the 8-unknown system of n points has rank 2n - 3 = 7 < 8 at n = 5, "
                     "so 6 non-coplanar points are the minimum and no 5-point result can come "
                     "from eq 9.")
    if r6 is not None and r6["determined"] is not None and r6["rot_err_deg"] is not None:
        undetermined = 1.0 - r6["determined"]
        rank_text = ", ".join(f"rank {k} in {v}" for k, v in sorted(ranks["6"].items()))
        lone = data["batch_plane_plus_one"]["6"]
        parts.append(f"At 6 points {undetermined:.1%} of the non-coplanar draws are still undetermined"
                     + (f" ({rank_text}; {lone} of them with all points but one in one plane)" if rank_text else "")
                     + (" and the errors are the largest" if all(r6[k] >= r[k] for r in data["rows"] for k in _ERRORS
                                                                 if r["method"] == "batch" and r[k] is not None)
                        else " and the errors are large")
                     + f": median {r6['rot_err_deg']:.3g} deg, "
                     f"{r6['pos_err_rel']:.1%} in position, {r6['f_err_rel']:.1%} in f.")
    ratios = []
    for a, b in ((6, 7), (7, 8), (8, 10), (8, 20)):
        ra, rb = _row(data, a), _row(data, b)
        if ra is None or rb is None or any(ra[k] is None or not rb[k] for k in _ERRORS):
            continue
        ratios.append((a, b, {k: ra[k] / rb[k] for k in _ERRORS}))
    if ratios:
        text = "; ".join(f"{a}->{b}: rotation x{q['rot_err_deg']:.2f}, position x{q['pos_err_rel']:.2f}, "
                         f"f x{q['f_err_rel']:.2f}" for a, b, q in ratios)
        parts.append(f"Median errors fall by these factors: {text}.")
        q67 = next((q for a, b, q in ratios if (a, b) == (6, 7)), None)
        q78 = next((q for a, b, q in ratios if (a, b) == (7, 8)), None)
        if q67 is not None:
            drop = max(q67.values())
            parts.append(f"From 6 to 7 points the error {'is nearly flat' if drop < 1.5 else 'is not flat'} "
                         f"(largest factor {drop:.2f}; 'flat' taken as below 1.5)"
                         + (f", and it falls {'more' if drop < max(q78.values()) else 'less'} from 7 to 8 "
                            f"(largest factor {max(q78.values()):.2f})" if q78 is not None else "")
                         + (": the paper's flat step is not reproduced." if drop >= 1.5 else "."))
    r8, rlast = _row(data, 8), _row(data, max(r["n_points"] for r in data["rows"]))
    if (r8 is not None and rlast is not None and rlast["n_points"] > 8
            and all(r8[k] is not None and rlast[k] for k in _ERRORS)):
        parts.append(f"At 8 points the median errors are {r8['rot_err_deg']:.3g} deg, {r8['pos_err_rel']:.2%} in "
                     f"position and {r8['f_err_rel']:.2%} in f (p90 {r8['rot_err_deg_p90']:.3g} deg, "
                     f"{r8['pos_err_rel_p90']:.2%}, {r8['f_err_rel_p90']:.2%}), "
                     f"{min(r8[k] / rlast[k] for k in _ERRORS):.1f} to {max(r8[k] / rlast[k] for k in _ERRORS):.1f} "
                     f"times those at {rlast['n_points']} points ({rlast['rot_err_deg']:.3g} deg, "
                     f"{rlast['pos_err_rel']:.2%}, {rlast['f_err_rel']:.2%}), with {data['noise_px']:g} px noise"
                     + (": the error keeps falling with n rather than settling at 8."
                        if min(r8[k] / rlast[k] for k in _ERRORS) > 2 else ", close to them as the paper says."))
    mismatch = data["rls_batch_pivot_mismatches"]
    parts.append(f"RLS equals batch least squares on the same non-coplanar points (largest relative difference "
                 f"{data['rls_batch_max_rel_diff']:.1e}" + (f"; {mismatch} solves with another pivot left out)."
                                                           if mismatch else ")."))
    if data["rls_batch_max_rel_diff_coplanar"] > 1e-6:
        parts.append(f"On the coplanar draws they differ by up to {data['rls_batch_max_rel_diff_coplanar']:.1e}: "
                     "on a tilted plane RLS keeps the plane frame of its first 4 points.")
    return " ".join(parts)


def _fmt(v, spec: str) -> str:
    """``format(v, spec)``, or "-" right-aligned to the spec's width when v is None."""
    return format(v, spec) if v is not None else "-".rjust(int(spec.split(".")[0] or 0))


def points_table(data: dict) -> str:
    lines = [f"points: {data['preset']} target ({data['n_world_points']} world points, 3 planes), true camera with "
             f"kappa1 = 0 (distortion-free), f = {data['focal_true_mm']:g} mm unknown; exact pixels + Gaussian "
             f"noise {data['noise_px']:g} px (about Willson's noise level); {data['draws']} draws, seed "
             f"{data['seed']}, pivot {data['pivot']}",
             "determined: fraction of the non-coplanar draws solved; errors: median (p90) over them; "
             "coplanar: fraction of draws in one plane (coplanar system, left out of the errors)",
             f"{'n':>3s}  {'method':6s}  {'determ.':>7s}  {'copl.':>5s}  {'rot deg':>9s} {'(p90)':>9s}  "
             f"{'pos rel':>9s} {'(p90)':>9s}  {'f rel':>9s} {'(p90)':>9s}"]
    for r in data["rows"]:
        lines.append(f"{r['n_points']:3d}  {r['method']:6s}  {_fmt(r['determined'], '7.3f')}  {r['coplanar']:5.3f}  "
                     + "  ".join(f"{_fmt(r[k], '9.2e')} {_fmt(r[k + '_p90'], '9.2e')}" for k in _ERRORS))
    return "\n".join(lines) + "\n\n" + textwrap.fill(data["comparison"], 100)


def points_plot(data: dict, path: str) -> None:
    """Median error (batch and RLS) against n, log y, one panel per error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"rot_err_deg": "rotation error, deg", "pos_err_rel": "|p - p_true| / |p_true|",
              "f_err_rel": "|f / f_true - 1|"}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for ax, key in zip(axes, _ERRORS):
        for method, style in (("batch", "o-"), ("rls", "x--")):
            rows = [r for r in data["rows"] if r["method"] == method and r[key] is not None and r[key] > 0]
            ax.plot([r["n_points"] for r in rows], [r[key] for r in rows], style, label=f"{method} median")
            ax.plot([r["n_points"] for r in rows], [r[key + "_p90"] for r in rows], style, alpha=0.4,
                    label=f"{method} p90")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("points")
        ax.set_ylabel(labels[key])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{data['preset']}, f unknown, {data['noise_px']:g} px noise, {data['draws']} draws")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _parse_n_list(text: str) -> list:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _cmd_points(args) -> int:
    if args.draws < 1:
        raise SystemExit(f"synth.study: error: --draws must be at least 1, got {args.draws}")
    if not args.noise_px >= 0:
        raise SystemExit(f"synth.study: error: --noise-px must be >= 0, got {args.noise_px}")
    if args.plot:
        try:
            import matplotlib  # noqa: F401  (not a dependency of calib)
        except ImportError:
            print("synth.study: error: --plot needs matplotlib, which is not installed", file=sys.stderr)
            return 2
    data = points(draws=args.draws, noise_px=args.noise_px, seed=args.seed, n_list=args.n_list, pivot=args.pivot)
    print(points_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    if args.plot:
        points_plot(data, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr if args.json == "-" else sys.stdout)
    return 0


# -- ellipse-bias --------------------------------------------------------------------------

#: Boundary samples of a dot for its projected area centroid.
DOT_SAMPLES = 720


def dot_centroid_bias(camera, camera_from_mask, centres_mask, radius_mm: float, n_samples: int = DOT_SAMPLES):
    """Bias of the projected dots' area centroids from the projections of their centres.

    Each dot is a circle of ``radius_mm`` about a centre in the mask plane (z = 0 of the
    mask frame); ``n_samples`` points of its boundary are projected with
    ``camera.project`` (lens distortion included when the camera has it) and the area
    centroid of that polygon is compared with the projected centre.

    Parameters
    ----------
    camera : Camera
        With ``focal_mm``.
    camera_from_mask : ndarray (4, 4)
    centres_mask : ndarray (N, 3), mm
    radius_mm : float

    Returns
    -------
    bias : ndarray (N, 2), px
        Centroid minus projected centre.
    centre_uv : ndarray (N, 2), px
        Projected centres.
    area : ndarray (N,), px²
        Area of each projected dot.
    """
    import numpy as np

    from calib.transforms import apply_transform

    centres = np.asarray(centres_mask, float).reshape(-1, 3)
    theta = 2.0 * np.pi * np.arange(n_samples) / n_samples
    ring = radius_mm * np.column_stack([np.cos(theta), np.sin(theta), np.zeros(n_samples)])
    boundary = (centres[:, None, :] + ring[None]).reshape(-1, 3)
    uv = camera.project(apply_transform(camera_from_mask, boundary)).reshape(len(centres), n_samples, 2)
    centre_uv = camera.project(apply_transform(camera_from_mask, centres))
    x, y = (uv - centre_uv[:, None, :]).transpose(2, 0, 1)  # about the projected centre, against cancellation
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = cross.sum(axis=1) / 2.0
    bias = np.column_stack([((x + xn) * cross).sum(axis=1), ((y + yn) * cross).sum(axis=1)]) / (6.0 * area[:, None])
    return bias, centre_uv, np.abs(area)


def ellipse_bias(presets=("tsai-ncc", "tsai-cc")) -> dict:
    """Centroid bias of every dot of each preset, with and without its lens distortion.

    Dots are circles of radius 0.25 × spacing (as synth/render.py draws them) about the
    mask points, at every shot offset (as :func:`synth.presets.exact_points`).

    Returns
    -------
    dict
        ``{"study": "ellipse-bias", "samples", "rows": [{"preset", "distortion", "kappa1",
        "n_dots", "dot_diameter_px", "bias_mean_px", "bias_median_px", "bias_max_px",
        "bias_mean_vec_px"}, ...]}``; bias magnitudes are |centroid − projected centre|, px,
        and ``dot_diameter_px`` is the mean diameter of a circle of the dots' area.
    """
    import numpy as np

    from calib.transforms import make_transform
    from synth.presets import preset

    rows = []
    for name in presets:
        p = preset(name)
        radius = 0.25 * p.mask.spacing_mm
        centres = p.mask.points_mask()
        world_from_mask = p.mask.world_from_mask
        for distortion in (True, False):
            camera = p.camera if distortion else p.camera.replace(kappa1=0.0)
            bias, area = [], []
            for offset in p.offsets():
                camera_from_mask = p.camera_from_world @ make_transform(world_from_mask[:3, :3],
                                                                        world_from_mask[:3, 3] + offset)
                b, _, a = dot_centroid_bias(camera, camera_from_mask, centres, radius)
                bias.append(b)
                area.append(a)
            bias, area = np.vstack(bias), np.concatenate(area)
            size = np.linalg.norm(bias, axis=1)
            rows.append({"preset": name, "distortion": distortion, "kappa1": camera.kappa1, "n_dots": len(bias),
                         "dot_diameter_px": float(np.mean(2.0 * np.sqrt(area / np.pi))),
                         "bias_mean_px": float(size.mean()), "bias_median_px": float(np.median(size)),
                         "bias_max_px": float(size.max()), "bias_mean_vec_px": bias.mean(axis=0).tolist()})
    return {"study": "ellipse-bias", "samples": DOT_SAMPLES, "rows": rows}


def ellipse_bias_table(data: dict) -> str:
    lines = [f"ellipse-bias: area centroid of each projected dot (radius 0.25 x spacing, {data['samples']} boundary "
             "points, camera.project) minus the projection of its centre, px",
             f"{'preset':8s}  {'distortion':10s}  {'dots':>4s}  {'diam px':>7s}  {'mean':>8s}  {'median':>8s}  "
             f"{'max':>8s}  {'mean vector (u, v)':>22s}"]
    for r in data["rows"]:
        du, dv = r["bias_mean_vec_px"]
        dist = f"k1={r['kappa1']:g}" if r["distortion"] else "none"
        lines.append(f"{r['preset']:8s}  {dist:10s}  {r['n_dots']:4d}  {r['dot_diameter_px']:7.2f}  "
                     f"{r['bias_mean_px']:8.5f}  {r['bias_median_px']:8.5f}  {r['bias_max_px']:8.5f}  "
                     f"({du:+9.5f}, {dv:+9.5f})")
    return "\n".join(lines)


def _cmd_ellipse_bias(args) -> int:
    data = ellipse_bias()
    print(ellipse_bias_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    return 0


# -- crlb ----------------------------------------------------------------------------------

#: Pixel noise levels of the ``crlb`` study, px.
CRLB_SIGMAS = (0.1, 0.5, 1.0)
#: The ``crlb`` study's methods: (name, estimates f). f-free methods are compared with the
#: f-free bound, f-known ones (given the true f or K) with the f-known bound.
CRLB_METHODS = (("linear (paper, all pairs)", True), ("linear (sparse pairs)", True), ("refined f free", True),
                ("refined f fixed", False), ("solvePnP ITERATIVE", False), ("solvePnP SQPNP", False),
                ("calibrateCamera", True))
#: calibrateCamera's starting focal length, relative to the true one (it needs an initial K).
CALIBRATE_F0 = 1.1
#: Pose difference below which two methods count as giving the same minimum.
SAME_POSE_TOL = 1e-6
#: The refined methods' goal: RMSE within this factor of the bound.
CRLB_GOAL = 1.10


def crlb_target(name: str = "tsai-ncc"):
    """The ``crlb`` study's scene: (p_world (168, 3) mm, uv (168, 2) exact px, camera, camera_from_world).

    A Tsai-like 8 x 7 x 3 target: 8 x 7 dots at 20 mm pitch on the planes z = 0, 20, 40 mm,
    centred where the preset's 10 x 10 grid is (x, y = 10 ... 190 mm, centre (100, 100)): x =
    30 ... 170 mm, y = 40 ... 160 mm. The preset's camera (f = 70 mm) with kappa1 = 0 and its
    pose (about 2000 mm away).
    """
    import numpy as np

    from calib.transforms import apply_transform
    from synth.presets import preset
    from synth.scenes import tsai_target

    p = preset(name)
    camera = p.camera.replace(kappa1=0.0)
    grid = tsai_target(8, 7, 20.0, (0.0, 20.0, 40.0))
    big = tsai_target(10, 10, 20.0, (0.0,))
    centre = big[:, :2].mean(axis=0) - grid[:, :2].mean(axis=0)
    p_world = grid + np.array([centre[0], centre[1], 0.0])
    camera_from_world = p.camera_from_world.copy()
    return p_world, camera.project(apply_transform(camera_from_world, p_world)), camera, camera_from_world


def centre_jacobian(x6):
    """d c / d (rvec, t), shape (3, 6), of the camera centre c = −Rᵀ t of camera_from_world (rvec, t)."""
    import cv2
    import numpy as np

    rvec, t = np.asarray(x6[:3], float), np.asarray(x6[3:6], float)
    R, dR = cv2.Rodrigues(rvec)  # dR (3, 9): d vec(R) (row-major) / d rvec
    G = np.zeros((3, 6))
    for k, dRk in enumerate(dR.reshape(3, 3, 3)):
        G[:, k] = -dRk.T @ t
    G[:, 3:] = -R.T
    return G


def crlb_bounds(camera, camera_from_world, p_world, sigma: float) -> dict:
    """Cramér–Rao bounds at the truth for Gaussian pixel noise of ``sigma`` px per coordinate.

    ``cov = σ² (JᵀJ)⁻¹`` with J the Jacobian of the exact pixel projections (calib.refine's
    analytic one) with respect to (rvec, tvec, f) ("f_free") or (rvec, tvec) ("f_known");
    rvec, tvec are those of camera_from_world. The inverse is taken on the equilibrated
    matrix, as :func:`calib.refine.refine` does.

    Returns
    -------
    dict
        Per key "f_free" and "f_known": ``names``, ``covariance`` (P, P), ``rot_rad`` =
        sqrt(trace) of the rotation block (the bound on the RMSE of |rvec − rvec_true|),
        ``rot_angle_rad`` (the same for the angle of R R_trueᵀ, through J_l), ``pos_mm`` =
        sqrt(trace) of the camera centre's covariance ``G cov G ᵀ`` (G from
        :func:`centre_jacobian`), ``position_sd_mm`` (its diagonal's square roots) and
        ``f_mm`` (None for "f_known").
    """
    import numpy as np

    from calib.extrinsics.refine import ProjectionModel, parameter_names
    from calib.transforms import rvec_from_matrix

    p_world = np.asarray(p_world, float)
    x_true = np.concatenate([rvec_from_matrix(camera_from_world[:3, :3]), camera_from_world[:3, 3],
                             [camera.focal_mm]])
    uv = camera.project(p_world @ camera_from_world[:3, :3].T + camera_from_world[:3, 3])
    G = centre_jacobian(x_true[:6])
    Jl = left_jacobian_so3(x_true[:3])
    out = {}
    for key, fix in (("f_free", False), ("f_known", True)):
        names = parameter_names(fix, ())
        _, J = ProjectionModel(camera, names, p_world).residuals_and_jacobian(x_true[:len(names)], uv)
        JtJ = J.T @ J
        d = 1.0 / np.sqrt(np.diag(JtJ))
        cov = sigma**2 * (np.linalg.inv(JtJ * np.outer(d, d)) * np.outer(d, d))
        cov_c = G @ cov[:6, :6] @ G.T
        out[key] = {"names": list(names), "covariance": cov, "rot_rad": float(np.sqrt(np.trace(cov[:3, :3]))),
                    "rot_angle_rad": float(np.sqrt(np.trace(Jl @ cov[:3, :3] @ Jl.T))),
                    "pos_mm": float(np.sqrt(np.trace(cov_c))),
                    "position_sd_mm": np.sqrt(np.diag(cov_c)),
                    "f_mm": None if fix else float(np.sqrt(cov[6, 6]))}
    return out


def _solver_context(camera, image_size) -> dict:
    """What the methods of ``crlb`` and ``speed`` are given: the camera with f unknown, with the
    true f, the true K, calibrateCamera's starting K and flags, the image size."""
    import cv2

    K = camera.camera_matrix()
    K0 = K.copy()
    K0[0, 0] *= CALIBRATE_F0
    K0[1, 1] *= CALIBRATE_F0
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
             | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3
             | cv2.CALIB_FIX_K4 | cv2.CALIB_FIX_K5 | cv2.CALIB_FIX_K6)
    return {"camera": camera, "free": camera.replace(focal_mm=None), "K": K, "K0": K0, "flags": flags,
            "image_size": tuple(int(v) for v in image_size)}


def _solve(method: str, p_world, uv, ctx: dict):
    """One view by ``method``: (camera_from_world (4, 4), f mm or None), or None when it fails."""
    import cv2
    import numpy as np

    from calib import DegenerateConfigurationError, solve_extrinsics
    from calib.transforms import make_transform, matrix_from_rvec

    try:
        if method == "linear (paper, all pairs)":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="linear", pairs="all")
        elif method == "linear (sparse pairs)":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="linear", pairs="sparse")
        elif method == "refined f free":
            r = solve_extrinsics(p_world, uv, ctx["free"], method="refined")
        elif method == "refined f fixed":
            r = solve_extrinsics(p_world, uv, ctx["camera"], method="refined", fix_focal=True)
            return r.camera_from_world, None
        else:
            r = None
    except DegenerateConfigurationError:
        return None
    if r is not None:
        return r.camera_from_world, float(r.focal_length_mm)
    if method in ("solvePnP ITERATIVE", "solvePnP SQPNP"):
        flag = cv2.SOLVEPNP_ITERATIVE if method == "solvePnP ITERATIVE" else cv2.SOLVEPNP_SQPNP
        try:
            ok, rvec, tvec = cv2.solvePnP(p_world, uv, ctx["K"], None, flags=flag)
        except cv2.error:
            return None
        return (make_transform(matrix_from_rvec(rvec), tvec), None) if ok else None
    if method == "calibrateCamera":
        try:
            _, K, _, rvecs, tvecs = cv2.calibrateCamera([p_world], [uv], ctx["image_size"], ctx["K0"].copy(),
                                                        np.zeros(5), flags=ctx["flags"])
        except cv2.error:
            return None
        return make_transform(matrix_from_rvec(rvecs[0]), tvecs[0]), float(K[1, 1] * ctx["camera"].sensor_dy_mm)
    raise ValueError(f"unknown method {method!r}")


def _pose_diff(cfw_a, cfw_b) -> tuple[float, float]:
    """(rotation angle of R_a R_bᵀ, rad; |t_a − t_b| / |t_b|) of two camera_from_world."""
    import numpy as np

    from calib.transforms import rotation_angle_deg

    return (float(np.radians(rotation_angle_deg(cfw_a[:3, :3], cfw_b[:3, :3]))),
            float(np.linalg.norm(cfw_a[:3, 3] - cfw_b[:3, 3]) / np.linalg.norm(cfw_b[:3, 3])))


def crlb(trials: int = 200, sigmas=CRLB_SIGMAS, seed: int = 0, preset_name: str = "tsai-ncc") -> dict:
    """RMSE of each method's pose and f over the Cramér–Rao bound, on the 8 x 7 x 3 target.

    For every sigma, ``trials`` copies of the exact pixels with Gaussian noise of sigma px
    (one seeded numpy Generator for the whole run; every method solves the same copies).
    Errors: the rotation-vector error of camera_from_world, rvec − rvec_true (rad; and the
    angle of R R_trueᵀ), the camera centre c − c_true (mm), f − f_true (mm). A row's RMSEs
    are over the trials the method solved; its ratios divide them by the f-free bound
    (methods that estimate f) or the f-known bound (methods given the true f or K).
    Also: the largest pose difference between "refined f fixed" and "solvePnP ITERATIVE"
    (both maximum likelihood with f known) and between "refined f free" and
    "calibrateCamera" (both with f free) over all trials.

    Returns
    -------
    dict
        ``{"study": "crlb", "preset", "n_points", "trials", "sigmas", "seed", "focal_true_mm",
        "distance_mm", "calibrate_f0", "bounds": [{"sigma", "f_free": {...}, "f_known": {...}}],
        "rows": [...], "agreement": [...], "goals": [...]}``. A row: ``sigma``, ``method``,
        ``estimates_f``, ``bound`` ("f free" or "f known"), ``trials``, ``failures``,
        ``rot_rmse_rad``, ``rot_angle_rmse_rad``, ``pos_rmse_mm``, ``f_rmse_mm`` (None when f is
        given), and ``rot_ratio``, ``rot_angle_ratio``, ``pos_ratio``, ``f_ratio`` (RMSE / bound).
        ``agreement``: per sigma and pair, ``max_rot_rad``, ``max_trans_rel``, ``max_pose_diff``
        (the larger of the two) and ``compared`` (trials both solved).
    """
    import numpy as np

    from calib.transforms import rotation_angle_deg, rvec_from_matrix
    from synth.presets import preset

    sigmas = [float(s) for s in sigmas]
    p_world, uv_exact, camera, cfw_true = crlb_target(preset_name)
    ctx = _solver_context(camera, preset(preset_name).image_size)
    rvec_true = rvec_from_matrix(cfw_true[:3, :3])
    c_true = -cfw_true[:3, :3].T @ cfw_true[:3, 3]
    f_true = camera.focal_mm
    rng = np.random.default_rng(seed)
    pairs = (("refined f fixed", "solvePnP ITERATIVE"), ("refined f free", "calibrateCamera"))
    bounds, rows, agreement = [], [], []
    for sigma in sigmas:
        b = crlb_bounds(camera, cfw_true, p_world, sigma)
        bounds.append({"sigma": sigma, **{k: {q: b[k][q] for q in ("rot_rad", "rot_angle_rad", "pos_mm", "f_mm")}
                                          for k in ("f_free", "f_known")}})
        errs = {m: [] for m, _ in CRLB_METHODS}
        diffs = {pair: [] for pair in pairs}
        for _ in range(trials):
            uv = uv_exact + rng.normal(0.0, sigma, uv_exact.shape)
            solved = {m: _solve(m, p_world, uv, ctx) for m, _ in CRLB_METHODS}
            for m, _ in CRLB_METHODS:
                if solved[m] is None:
                    errs[m].append(None)
                    continue
                cfw, f = solved[m]
                R, t = cfw[:3, :3], cfw[:3, 3]
                drot = rvec_from_matrix(R) - rvec_true
                angle = np.radians(rotation_angle_deg(R, cfw_true[:3, :3]))
                errs[m].append((float(drot @ drot), angle**2, float(np.sum((-R.T @ t - c_true) ** 2)),
                                None if f is None else (f - f_true) ** 2))
            for a, c in pairs:
                if solved[a] is not None and solved[c] is not None:
                    diffs[a, c].append(_pose_diff(solved[a][0], solved[c][0]))
        for m, estimates_f in CRLB_METHODS:
            bound = b["f_free" if estimates_f else "f_known"]
            ok = [e for e in errs[m] if e is not None]
            row = {"sigma": sigma, "method": m, "estimates_f": estimates_f,
                   "bound": "f free" if estimates_f else "f known", "trials": trials,
                   "failures": trials - len(ok)}
            for j, (key, bkey) in enumerate((("rot", "rot_rad"), ("rot_angle", "rot_angle_rad"), ("pos", "pos_mm"),
                                             ("f", "f_mm"))):
                unit = "mm" if key in ("pos", "f") else "rad"
                vals = [e[j] for e in ok if e[j] is not None]
                rmse = float(np.sqrt(np.mean(vals))) if vals else None
                row[f"{key}_rmse_{unit}"] = rmse
                row[f"{key}_ratio"] = rmse / bound[bkey] if rmse is not None and bound[bkey] else None
            rows.append(row)
        for (a, c), d in diffs.items():
            d = np.array(d, float).reshape(-1, 2)
            agreement.append({"sigma": sigma, "methods": [a, c], "compared": len(d),
                              "max_rot_rad": float(d[:, 0].max()) if len(d) else None,
                              "max_trans_rel": float(d[:, 1].max()) if len(d) else None,
                              "max_pose_diff": float(d.max()) if len(d) else None})
    data = {"study": "crlb", "preset": preset_name, "n_points": len(p_world), "trials": trials, "sigmas": sigmas,
            "seed": seed, "focal_true_mm": f_true, "distance_mm": float(np.linalg.norm(c_true - p_world.mean(axis=0))),
            "calibrate_f0": CALIBRATE_F0, "bounds": bounds, "rows": rows, "agreement": agreement}
    data["goals"] = crlb_goals(data)
    return data


def crlb_goals(data: dict) -> list:
    """The study's goals, each ``{"goal", "value", "met"}`` (stated, not asserted)."""
    goals = []
    refined = [r for r in data["rows"] if r["method"] in ("refined f free", "refined f fixed")]
    worst = max((r[k] for r in refined for k in ("rot_ratio", "pos_ratio", "f_ratio") if r[k] is not None),
                default=None)
    goals.append({"goal": f"refined (f free and f fixed) within {CRLB_GOAL:.2f}x the CRLB (rotation, position, f)",
                  "value": worst, "met": worst is not None and worst <= CRLB_GOAL})
    diff = [a["max_pose_diff"] for a in data["agreement"] if a["methods"] == ["refined f fixed", "solvePnP ITERATIVE"]]
    worst = max((d for d in diff if d is not None), default=None)
    goals.append({"goal": f"refined f fixed equals solvePnP ITERATIVE (max pose difference < {SAME_POSE_TOL:g})",
                  "value": worst, "met": worst is not None and worst < SAME_POSE_TOL})
    return goals


def crlb_table(data: dict) -> str:
    lines = [f"crlb: {data['preset']} camera and pose (f = {data['focal_true_mm']:g} mm, kappa1 = 0), 8 x 7 x 3 target "
             f"({data['n_points']} points, 20 mm pitch, z = 0, 20, 40 mm) at {data['distance_mm']:.0f} mm; "
             f"{data['trials']} trials per sigma, seed {data['seed']}",
             "ratio = RMSE over trials / Cramer-Rao bound at the truth (f-free bound for methods that estimate f, "
             "f-known bound for those given the true f or K); rot: rotation vector of camera_from_world, rad; "
             "pos: camera centre, mm; f: mm; calibrateCamera: one view, only f and the pose free, "
             f"started at {data['calibrate_f0']:g} x the true f",
             ""]
    for b in data["bounds"]:
        ff, fk = b["f_free"], b["f_known"]
        lines.append(f"sigma {b['sigma']:g} px: CRLB f free: rot {ff['rot_rad']:.3e} rad, pos {ff['pos_mm']:.3e} mm, "
                     f"f {ff['f_mm']:.3e} mm; f known: rot {fk['rot_rad']:.3e} rad, pos {fk['pos_mm']:.3e} mm")
    lines += ["", f"{'sigma':>5s}  {'method':26s}  {'bound':7s}  {'fail':>4s}  {'rot/CRLB':>8s}  {'pos/CRLB':>8s}  "
              f"{'f/CRLB':>8s}  {'rot RMSE rad':>12s}  {'pos RMSE mm':>11s}  {'f RMSE mm':>9s}"]
    for r in data["rows"]:
        lines.append(f"{r['sigma']:5g}  {r['method']:26s}  {r['bound']:7s}  {r['failures']:4d}  "
                     f"{_fmt(r['rot_ratio'], '8.3f')}  {_fmt(r['pos_ratio'], '8.3f')}  {_fmt(r['f_ratio'], '8.3f')}  "
                     f"{_fmt(r['rot_rmse_rad'], '12.3e')}  {_fmt(r['pos_rmse_mm'], '11.3e')}  "
                     f"{_fmt(r['f_rmse_mm'], '9.3e')}")
    lines.append("")
    for a in data["agreement"]:
        lines.append(f"sigma {a['sigma']:g} px: {a['methods'][0]} vs {a['methods'][1]}: max pose difference over "
                     f"{a['compared']} trials: rotation {_fmt(a['max_rot_rad'], '.2e')} rad, translation "
                     f"{_fmt(a['max_trans_rel'], '.2e')} relative")
    lines.append("")
    for g in data["goals"]:
        lines.append(f"goal: {g['goal']}: {'met' if g['met'] else 'NOT met'} "
                     f"(worst {_fmt(g['value'], '.3g')})")
    return "\n".join(lines)


def _parse_sigmas(text: str) -> list:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or not all(v > 0 and v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def _cmd_crlb(args) -> int:
    if args.trials < 1:
        raise SystemExit(f"synth.study: error: --trials must be at least 1, got {args.trials}")
    data = crlb(trials=args.trials, sigmas=args.sigmas, seed=args.seed)
    print(crlb_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    return 0


# -- speed ---------------------------------------------------------------------------------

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
    f = 25 mm, with 0.5 px noise (:func:`synth.scenes.make_scene`, seeded by (seed, n))."""
    import numpy as np

    from synth.scenes import CAMERAS, make_scene

    return make_scene(np.random.default_rng([seed, n]), n_points=n, noise_px=SPEED_NOISE_PX,
                      camera=CAMERAS[SPEED_CAMERA], focal_mm=SPEED_FOCAL_MM, extent_mm=200.0)


def speed(repeat: int = 15, n_list=SPEED_N, seed: int = 0, threads: int | None = 1) -> dict:
    """Per-view solve time of each method on the same points, ms; see the module docstring.

    Before timing, one call of each (method, N) sets how many calls make a sample (enough
    for ``SPEED_MIN_BATCH_S``); then ``repeat`` rounds each take one sample of every
    (N, method), the methods in an order rotated from round to round. A row's ``ms`` is
    the median over the rounds of the sample's time per call.

    ``threads`` limits OpenCV (``cv2.setNumThreads``) and the OpenBLAS libraries loaded by
    numpy and scipy (:func:`_limited_blas_threads`) for the run, and restores them after: 1 by
    default, so that every method solves a view on one core. Left alone (None), idle OpenBLAS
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
    import cv2

    n_list = sorted(set(int(n) for n in n_list))
    previous = cv2.getNumThreads()
    if threads is not None:
        cv2.setNumThreads(int(threads))
    try:
        with _limited_blas_threads(threads) as limited:
            data = _speed_run(repeat, n_list, seed)
    finally:
        cv2.setNumThreads(previous)
    data["threads"] = threads
    data["blas_limited"] = limited
    return data


@contextlib.contextmanager
def _limited_blas_threads(threads: int | None):
    """Limit the OpenBLAS libraries mapped into this process to ``threads`` threads (None: leave
    them), restoring their counts on exit; yields the names of the libraries limited.

    numpy and scipy each load their own OpenBLAS before this can run, so the environment
    variables would come too late; as threadpoolctl does, the libraries are found in
    /proc/self/maps and their ``[scipy_]openblas_set_num_threads[64_]`` called. Elsewhere than
    Linux, or for another BLAS, nothing is changed (an empty list)."""
    import ctypes

    changed = []
    if threads is not None:
        try:
            with open("/proc/self/maps", encoding="utf-8") as fh:
                paths = sorted({line.split()[-1] for line in fh
                                if "openblas" in line.lower() and line.split()[-1].startswith("/")})
        except OSError:
            paths = []
        for path in paths:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in ("scipy_openblas", "openblas"):
                for suffix in ("64_", ""):
                    get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                    put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                    if get is not None and put is not None:
                        break
                else:
                    continue
                break
            else:
                continue
            get.restype = ctypes.c_int
            before = int(get())
            put(ctypes.c_int(int(threads)))
            changed.append((os.path.basename(path), put, before))
    try:
        yield [name for name, _, _ in changed]
    finally:
        for _, put, before in changed:
            put(ctypes.c_int(before))


def _speed_run(repeat: int, n_list: list, seed: int) -> dict:
    import math

    import numpy as np

    load_before = _load_average()
    cases = {}
    for n in n_list:
        scene = speed_scene(n, seed)
        cam = scene.camera
        ctx = _solver_context(cam, (round(2 * cam.cx), round(2 * cam.cy)))
        cases[n] = (scene, ctx)
    calls, rows_extra = {}, {}
    for n in n_list:
        scene, ctx = cases[n]
        cfw_true = np.linalg.inv(scene.world_from_camera)
        for m in SPEED_METHODS:
            _solve(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)  # first call: imports, set-up
            start = time.perf_counter()
            out = _solve(_SPEED_SOLVE[m], scene.p_world, scene.uv_px, ctx)
            seconds = time.perf_counter() - start
            calls[n, m] = max(1, math.ceil(SPEED_MIN_BATCH_S / max(seconds, 1e-6)))
            rot, trans = _pose_diff(out[0], cfw_true) if out is not None else (None, None)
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
                    _solve(name, scene.p_world, scene.uv_px, ctx)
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
            "load_average": {"before": load_before, "after": _load_average()}}
    goals = []
    at = next((q for q in ratios if q["n_points"] == 150), None)
    for key, limit, text in (("refined_over_solvepnp", 3.0, "solvePnP ITERATIVE"),
                             ("refined_over_calibrate", 0.5, "calibrateCamera")):
        value = at[key] if at is not None else None
        goals.append({"goal": f"at N = 150 calib refined f free at most {limit:g}x {text}", "value": value,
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
        lines.append(f"{m:{width}s}  " + "  ".join(f"{ms[n, m]:9.3f}" for n in data["n_list"]) + f"  {_fmt(e, '8.2f')}")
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
              f"load average (1 min) before / after: {_fmt(load['before'], '.2f')} / {_fmt(load['after'], '.2f')}"
              + (" (the machine may have been busy before the run: other processes disturb these times)"
                 if (load["before"] or 0.0) > 0.5 else ""), ""]
    for goal in data["goals"]:
        state = "not measured" if goal["met"] is None else ("met" if goal["met"] else "NOT met")
        lines.append(f"goal: {goal['goal']}: {state}" + ("" if goal["value"] is None else f" ({goal['value']:.2f}x)"))
    return "\n".join(lines)


def _load_average() -> float | None:
    """The 1-minute load average, or None where the system does not report it."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def _cmd_speed(args) -> int:
    if args.repeat < 1:
        raise SystemExit(f"synth.study: error: --repeat must be at least 1, got {args.repeat}")
    if args.threads < 0:
        raise SystemExit(f"synth.study: error: --threads must be >= 0, got {args.threads}")
    data = speed(repeat=args.repeat, n_list=args.n_list, seed=args.seed,
                 threads=None if args.threads == 0 else args.threads)
    print(speed_table(data), file=sys.stderr if args.json == "-" else sys.stdout)
    _emit_json(data, args.json)
    return 0


# -- common --------------------------------------------------------------------------------

def _emit_json(data: dict, target: str | None) -> None:
    if not target:
        return
    if target == "-":
        print(json.dumps(data, indent=2))
        return
    from calib.io.files import write_json

    write_json(target, data)
    print(f"wrote {target}")


ROBUST_FRACTIONS = (0.1, 0.2, 0.3, 0.4)


def _cmd_robust(args) -> int:
    """Gross outliers: calib robust (MSAC + refined, f fixed) against cv2.solvePnPRansac."""
    import cv2
    import numpy as np

    from calib import solve_extrinsics
    from calib.transforms import matrix_from_rvec, rotation_angle_deg
    from synth.scenes import make_scene

    out = sys.stderr if args.json == "-" else sys.stdout
    rng = np.random.default_rng(args.seed)
    rows = []
    print(f"robust: {args.trials} scenes of 100 points (box, f = 25 mm, 0.3 px noise), a fraction replaced by "
          "gross outliers (20-80 px); calib's threshold derived from the data, solvePnPRansac's 2 px; f known",
          file=out)
    print(f"{'outliers':>8s}  {'method':24s} {'rot med deg':>11s} {'rot max deg':>11s} {'inliers right':>13s} "
          f"{'ms med':>7s}", file=out)
    for frac in args.fractions:
        res = {"calib robust refined": [], "cv2.solvePnPRansac": []}
        for _trial in range(args.trials):
            scene = make_scene(np.random.default_rng(rng.integers(1 << 31)), n_points=100, noise_px=0.3,
                               focal_mm=25.0)
            uv = scene.uv_px.copy()
            bad = rng.choice(100, int(round(frac * 100)), replace=False)
            uv[bad] += rng.uniform(20, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
            truth = np.ones(100, bool)
            truth[bad] = False
            R_true = scene.world_from_camera[:3, :3]
            t0 = time.perf_counter()
            r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
            t1 = time.perf_counter()
            res["calib robust refined"].append((rotation_angle_deg(r.world_from_camera[:3, :3], R_true),
                                                float(np.mean(r.inliers == truth)), t1 - t0))
            t0 = time.perf_counter()
            ok, rvec, tvec, inl = cv2.solvePnPRansac(scene.p_world, uv, scene.camera.camera_matrix(), None,
                                                     reprojectionError=2.0, confidence=0.999, iterationsCount=2000)
            t1 = time.perf_counter()
            mask = np.zeros(100, bool)
            if inl is not None:
                mask[inl.ravel()] = True
            res["cv2.solvePnPRansac"].append((rotation_angle_deg(matrix_from_rvec(rvec).T, R_true) if ok else 180.0,
                                              float(np.mean(mask == truth)), t1 - t0))
        for method, vals in res.items():
            v = np.array(vals)
            row = {"outlier_fraction": frac, "method": method, "rot_err_deg_median": float(np.median(v[:, 0])),
                   "rot_err_deg_max": float(v[:, 0].max()), "inlier_agreement": float(v[:, 1].mean()),
                   "ms_median": float(np.median(v[:, 2]) * 1000)}
            rows.append(row)
            print(f"{frac:8.2f}  {method:24s} {row['rot_err_deg_median']:11.4f} {row['rot_err_deg_max']:11.4f} "
                  f"{row['inlier_agreement']:13.3f} {row['ms_median']:7.1f}", file=out)
    _emit_json({"study": "robust", "trials": args.trials, "rows": rows}, args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m synth.study", description="Benchmarks and studies of calib.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    tp = sub.add_parser("throughput", help="images/s of the CLI image path with 1 and 2 jobs",
                        description="Detect and solve the 13 OpenCV chessboard photos (repeated N times) "
                        "with jobs=1 and jobs=2, timed in the order 1, 2, 2, 1.")
    tp.add_argument("--repeat", type=int, default=4, metavar="N",
                    help="use the 13 photos N times (default 4: 52 images)")
    tp.add_argument("--json", metavar="OUT", help="write the rows and the ratio as JSON to OUT ('-' for stdout)")
    tp.set_defaults(func=_cmd_throughput)

    pt = sub.add_parser("points", help="pose error against the number of points, batch LS and RLS (paper 2, §III)",
                        description="Random subsets of the tsai-ncc preset's 300 points (true camera with kappa1 = 0, "
                        "f unknown, Gaussian pixel noise), solved by batch least squares and by RLS on the same "
                        "points: fraction determined and median / p90 errors for each number of points.")
    pt.add_argument("--draws", type=int, default=200, metavar="N",
                    help="random draws per number of points (default 200)")
    pt.add_argument("--noise-px", type=float, default=0.1, metavar="S",
                    help="standard deviation of the pixel noise, px (default 0.1, about Willson's)")
    pt.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the numpy Generator (default 0)")
    pt.add_argument("--n-list", type=_parse_n_list, default=list(POINTS_N), metavar="N1,N2,...",
                    help=f"numbers of points (default {','.join(map(str, POINTS_N))})")
    pt.add_argument("--pivot", choices=("r22", "auto"), default="r22",
                    help="normalisation of the line system for both methods (default r22: eq 9 as in the paper)")
    pt.add_argument("--json", metavar="OUT", help="write the rows as JSON to OUT ('-' for stdout)")
    pt.add_argument("--plot", metavar="PNG", help="plot the errors against n (needs matplotlib, not a dependency)")
    pt.set_defaults(func=_cmd_points)

    eb = sub.add_parser("ellipse-bias", help="centroid bias of the projected dots of the tsai presets",
                        description="For every dot of the tsai-ncc and tsai-cc presets, the area centroid of the "
                        "projected circle minus the projection of its centre, with and without lens distortion.")
    eb.add_argument("--json", metavar="OUT", help="write the rows as JSON to OUT ('-' for stdout)")
    eb.set_defaults(func=_cmd_ellipse_bias)

    cr = sub.add_parser("crlb", help="RMSE of pose and f over the Cramer-Rao bound, calib and OpenCV",
                        description="The tsai-ncc camera and pose (kappa1 = 0) looking at an 8 x 7 x 3 target "
                        "(168 points): per pixel noise sigma, the RMSE over noisy trials of the rotation, camera "
                        "centre and f of calib's linear and refined methods, cv2.solvePnP and cv2.calibrateCamera, "
                        "over the Cramer-Rao bound at the truth (f-free or f-known).")
    cr.add_argument("--trials", type=int, default=200, metavar="N", help="noisy trials per sigma (default 200)")
    cr.add_argument("--sigmas", type=_parse_sigmas, default=list(CRLB_SIGMAS), metavar="S1,S2,...",
                    help="pixel noise levels, px (default 0.1,0.5,1)")
    cr.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the numpy Generator (default 0)")
    cr.add_argument("--json", metavar="OUT", help="write the rows as JSON to OUT ('-' for stdout)")
    cr.set_defaults(func=_cmd_crlb)

    sp = sub.add_parser("speed", help="per-view solve time of calib against solvePnP and calibrateCamera",
                        description="Solve time per view of calib refined (f free and fixed) and linear (all and "
                        "sparse pairs), cv2.solvePnP ITERATIVE and cv2.calibrateCamera on the same random points, "
                        "for several numbers of points; medians of interleaved samples.")
    sp.add_argument("--repeat", type=int, default=15, metavar="R", help="timed samples per method and N (default 15)")
    sp.add_argument("--n-list", type=_parse_n_list, default=list(SPEED_N), metavar="N1,N2,...",
                    help=f"numbers of points (default {','.join(map(str, SPEED_N))})")
    sp.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the scenes (default 0)")
    sp.add_argument("--threads", type=int, default=1, metavar="T",
                    help="threads of OpenCV and of numpy's and scipy's OpenBLAS during the run (default 1: every "
                    "method on one core; 0: leave the libraries' own settings)")
    sp.add_argument("--json", metavar="OUT", help="write the rows as JSON to OUT ('-' for stdout)")
    sp.set_defaults(func=_cmd_speed)

    rb = sub.add_parser("robust", help="gross outliers: calib --robust against cv2.solvePnPRansac",
                        description="Scenes of 100 points with 10-40%% gross outliers: rotation error, inlier "
                        "agreement with the truth and time of calib robust (MSAC, refined, f known) and "
                        "cv2.solvePnPRansac on the same points.")
    rb.add_argument("--trials", type=int, default=30, metavar="N", help="scenes per outlier fraction (default 30)")
    rb.add_argument("--fractions", type=lambda t: [float(x) for x in t.split(",")], default=list(ROBUST_FRACTIONS),
                    metavar="F1,F2,...", help="outlier fractions (default 0.1,0.2,0.3,0.4)")
    rb.add_argument("--seed", type=int, default=0, metavar="K", help="seed (default 0)")
    rb.add_argument("--json", metavar="OUT", help="write the rows as JSON to OUT ('-' for stdout)")
    rb.set_defaults(func=_cmd_robust)
    from synth import study_handeye, study_handeye_real
    study_handeye.add_parsers(sub)
    study_handeye_real.add_parsers(sub)
    from synth.slit import add_study_parsers  # paper 1 (slit-light sensors): slit-motion, slit-sensors
    add_study_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
