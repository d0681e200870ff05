"""Pose error against the number of points, batch LS and RLS (paper 2, section III).

Random subsets of the tsai-ncc preset's 300 points (true camera with kappa1 = 0, f unknown,
Gaussian pixel noise), solved by batch least squares and by RLS on the same points: fraction
determined and median / p90 errors for each number of points.

Paper 2's simulation on Tsai's data: pose error against the number of points n = 5 ... 100.
Random draws of n of the tsai-ncc preset's 300 world points (3 planes), exact pixels of the
preset pose with its true camera but kappa1 = 0 (distortion-free, so that only the chosen
Gaussian pixel noise matters, 0.1 px by default, about Willson's), f unknown, solved by batch
least squares (calib.solve_extrinsics) and by RLS (calib.IncrementalExtrinsics) on the same
points. Reports the fraction of draws determined and the median and 90th-percentile
rotation, position and f errors, and compares them with the paper's statement (5 points give
the 8-unknown system rank 7: no solution; 6 non-coplanar points are the minimum). --plot
needs matplotlib, which is not a dependency.
"""

from __future__ import annotations

import sys
import textwrap

from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    fmt,
    int_list,
    print_table,
    table_stream,
)

NAME = "points"

#: Numbers of points of the ``points`` study (paper 2, section III: 5 to 100 of Tsai's points).
POINTS_N = (5, 6, 7, 8, 9, 10, 12, 15, 20, 30, 50, 75, 100)
POINTS_METHODS = ("batch", "rls")
ERRORS = ("rot_err_deg", "pos_err_rel", "f_err_rel")


def points_target(name: str = "tsai-ncc"):
    """The ``points`` study's target: (p_world (N, 3) mm, uv (N, 2) exact px, camera, world_from_camera).

    The preset's world points (tsai-ncc: 300 on 3 planes) and their exact pixels from the
    preset pose, with the preset camera's κ1 set to 0 (distortion-free, so that only the
    pixel noise the study adds matters).
    """
    import dataclasses

    import numpy as np

    from calib_synth.presets import exact_points, preset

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
            abs(result.focal_length / focal_true - 1.0))


def pose_difference(a, b) -> float:
    """Largest relative difference of two Results' f, centre and rotation (rad)."""
    import numpy as np

    from calib.transforms import rotation_angle_deg

    pa, pb = a.world_from_camera[:3, 3], b.world_from_camera[:3, 3]
    return max(abs(a.focal_length / b.focal_length - 1.0), float(np.linalg.norm(pa - pb) / np.linalg.norm(pb)),
               np.radians(rotation_angle_deg(a.world_from_camera[:3, :3], b.world_from_camera[:3, :3])))


def points(draws: int = 200, noise_px: float = 0.1, seed: int = 0, n_list=POINTS_N, preset_name: str = "tsai-ncc",
           pivot: str = "r22", progress=None) -> dict:
    """Pose error against the number of points, batch least squares and RLS (paper 2, section III).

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
    from calib.extrinsics import classify_points, lone_point_off_plane

    n_list = sorted(set(int(n) for n in n_list))
    p_all, uv_all, camera, world_from_camera = points_target(preset_name)
    if n_list[0] < 1 or n_list[-1] > len(p_all):
        fail(f"numbers of points must be in 1..{len(p_all)}, got {n_list}")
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
                batch[n] = solve_extrinsics(p[:n], uv[:n], unknown_f, method="linear", pivot=pivot)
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
                    max_diff[kind] = max(max_diff[kind], pose_difference(result, batch[n]))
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
            for j, key in enumerate(ERRORS):
                row[key] = float(np.median(solved[:, j])) if len(solved) else None
            for j, key in enumerate(ERRORS):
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


def points_row(data: dict, n: int, method: str = "batch") -> dict | None:
    return next((r for r in data["rows"] if r["n_points"] == n and r["method"] == method), None)


def points_comparison(data: dict) -> str:
    """A short paragraph comparing the table with paper 2's section III, computed from its numbers (batch rows;
    RLS equals them)."""
    parts = ["Paper 2 (§III, Tsai's data): relative error large between 5 and 6 points, nearly flat from "
             "6 to 7, close to the true values from 8 on."]
    r5, r6 = points_row(data, 5), points_row(data, 6)
    ranks = data["batch_degenerate_ranks"]
    if r5 is not None and r5["determined"] is not None:
        rank_text = ", ".join(f"rank {k} in {v}" for k, v in sorted(ranks["5"].items())) or "no rank loss"
        never = r5["determined"] == 0 and points_row(data, 5, "rls")["determined"] == 0
        parts.append(f"Here 5 non-coplanar points were {'never' if never else 'sometimes'} solved: batch "
                     f"{r5['determined']:.0%} and RLS {points_row(data, 5, 'rls')['determined']:.0%} of those draws "
                     f"(batch: {rank_text}); the 8-unknown system of n points has rank 2n - 3 = 7 < 8 at n = 5, "
                     "so 6 non-coplanar points are the minimum and no 5-point result can come "
                     "from eq 9.")
    if r6 is not None and r6["determined"] is not None and r6["rot_err_deg"] is not None:
        undetermined = 1.0 - r6["determined"]
        rank_text = ", ".join(f"rank {k} in {v}" for k, v in sorted(ranks["6"].items()))
        lone = data["batch_plane_plus_one"]["6"]
        parts.append(f"At 6 points {undetermined:.1%} of the non-coplanar draws are still undetermined"
                     + (f" ({rank_text}; {lone} of them with all points but one in one plane)" if rank_text else "")
                     + (" and the errors are the largest" if all(r6[k] >= r[k] for r in data["rows"] for k in ERRORS
                                                                 if r["method"] == "batch" and r[k] is not None)
                        else " and the errors are large")
                     + f": median {r6['rot_err_deg']:.3g} deg, "
                     f"{r6['pos_err_rel']:.1%} in position, {r6['f_err_rel']:.1%} in f.")
    ratios = []
    for a, b in ((6, 7), (7, 8), (8, 10), (8, 20)):
        ra, rb = points_row(data, a), points_row(data, b)
        if ra is None or rb is None or any(ra[k] is None or not rb[k] for k in ERRORS):
            continue
        ratios.append((a, b, {k: ra[k] / rb[k] for k in ERRORS}))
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
    r8, rlast = points_row(data, 8), points_row(data, max(r["n_points"] for r in data["rows"]))
    if (r8 is not None and rlast is not None and rlast["n_points"] > 8
            and all(r8[k] is not None and rlast[k] for k in ERRORS)):
        parts.append(f"At 8 points the median errors are {r8['rot_err_deg']:.3g} deg, {r8['pos_err_rel']:.2%} in "
                     f"position and {r8['f_err_rel']:.2%} in f (p90 {r8['rot_err_deg_p90']:.3g} deg, "
                     f"{r8['pos_err_rel_p90']:.2%}, {r8['f_err_rel_p90']:.2%}), "
                     f"{min(r8[k] / rlast[k] for k in ERRORS):.1f} to {max(r8[k] / rlast[k] for k in ERRORS):.1f} "
                     f"times those at {rlast['n_points']} points ({rlast['rot_err_deg']:.3g} deg, "
                     f"{rlast['pos_err_rel']:.2%}, {rlast['f_err_rel']:.2%}), with {data['noise_px']:g} px noise"
                     + (": the error keeps falling with n rather than settling at 8."
                        if min(r8[k] / rlast[k] for k in ERRORS) > 2 else ", close to them as the paper says."))
    mismatch = data["rls_batch_pivot_mismatches"]
    parts.append(f"RLS equals batch least squares on the same non-coplanar points (largest relative difference "
                 f"{data['rls_batch_max_rel_diff']:.1e}" + (f"; {mismatch} solves with another pivot left out)."
                                                           if mismatch else ")."))
    if data["rls_batch_max_rel_diff_coplanar"] > 1e-6:
        parts.append(f"On the coplanar draws they differ by up to {data['rls_batch_max_rel_diff_coplanar']:.1e}: "
                     "on a tilted plane RLS keeps the plane frame of its first 4 points.")
    return " ".join(parts)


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
        lines.append(f"{r['n_points']:3d}  {r['method']:6s}  {fmt(r['determined'], '7.3f')}  {r['coplanar']:5.3f}  "
                     + "  ".join(f"{fmt(r[k], '9.2e')} {fmt(r[k + '_p90'], '9.2e')}" for k in ERRORS))
    return "\n".join(lines) + "\n\n" + textwrap.fill(data["comparison"], 100)


def points_plot(data: dict, path: str) -> None:
    """Median error (batch and RLS) against n, log y, one panel per error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"rot_err_deg": "rotation error, deg", "pos_err_rel": "|p - p_true| / |p_true|",
              "f_err_rel": "|f / f_true - 1|"}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for ax, key in zip(axes, ERRORS):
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


def add_parser(sub) -> None:
    pt = add_study(sub, NAME, __doc__)
    pt.add_argument("--draws", type=int, default=200, metavar="N",
                    help="random draws per number of points (default 200)")
    pt.add_argument("--noise-px", type=float, default=0.1, metavar="S",
                    help="standard deviation of the pixel noise, px (default 0.1, about Willson's)")
    add_seed(pt, "seed of the numpy Generator (default 0)")
    pt.add_argument("--n-list", type=int_list, default=list(POINTS_N), metavar="N1,N2,...",
                    help=f"numbers of points (default {','.join(map(str, POINTS_N))})")
    pt.add_argument("--pivot", choices=("r22", "auto"), default="r22",
                    help="normalisation of the line system for both methods (default r22: eq 9 as in the paper)")
    add_json(pt)
    pt.add_argument("--plot", metavar="PNG", help="plot the errors against n (needs matplotlib, not a dependency)")


def run(args) -> int:
    if args.draws < 1:
        fail(f"--draws must be at least 1, got {args.draws}")
    if not args.noise_px >= 0:
        fail(f"--noise-px must be >= 0, got {args.noise_px}")
    if args.plot:
        try:
            import matplotlib  # noqa: F401  (not a dependency of calib)
        except ImportError:
            print("calib_synth.study: error: --plot needs matplotlib, which is not installed", file=sys.stderr)
            return 2
    data = points(draws=args.draws, noise_px=args.noise_px, seed=args.seed, n_list=args.n_list, pivot=args.pivot)
    print_table(points_table(data), args)
    emit_json(data, args.json)
    if args.plot:
        points_plot(data, args.plot)
        print(f"wrote {args.plot}", file=table_stream(args))
    return 0
