"""Intrinsics σ against the leave-one-view-out jackknife on real photos, and a Monte Carlo check.

Real sets: for each set of photos (OpenCV's left and right 13 chessboard photos, the
ROS-Industrial 10x10 circle grid and ChArUco board, the camcalibAPI asymmetric and symmetric
circle grids) calibrate_intrinsics with the opencv model and its default terms (fx, fy, cx,
cy, k1, k2, p1, p2) on calib's own detections, and the ratio of the jackknife σ (each view left
out, refitted) to the reported σ of fx, fy, cx, cy: "iid" is σ² (JᵀJ)⁻¹, the σ calib reported
before (independent pixel errors), "cr2" the view-clustered sandwich with the CR2 correction
(the default now), "vc" the variance-component model of view jitter (the route compared). The
goal is a ratio within 0.5-2 for every term on every set. Also the
prediction of a left-out view (rms px, its pose fitted with the other views' intrinsics), the
validation's time, and the valid radius of the fitted distortion (px from the centre along u,
where the radial map folds over; "no fold" when it is monotonic).

The photos are read from --data (default tests/data/images of the calib checkout, which holds
OpenCV's left 13, all 15 of the 10x10 set and a few photos of the others); a folder of the
full sets (opencv_stereo_chessboard_9x6, rosi_industrial_calibration_10x10 with images/,
rosi_industrial_calibration_charuco, camcalibAPI_asymmetric_grid_circles,
camcalibAPI_symmetric_grid_circles) gives every set. The mask files are the checkout's.
A set with fewer than --min-views views is skipped. --bootstrap N adds a parametric bootstrap on
each set's own geometry (its fitted camera and poses, iid Gaussian noise of its fitted pixel σ):
σ MC over each route's reported σ and over the rms jackknife σ, which shows whether the
linearised σ holds on that geometry when the pixel errors are independent, and how far the
jackknife itself strays there (with few views each view pulls hard on the fit, and the
jackknife over-states the spread: the Efron-Stein inequality).

Monte Carlo (--trials N, 0 to skip): projected points of a 9 x 7 board (30 mm pitch) in
--views views at 15-35 deg tilts about 550 mm from a 1280 x 960 camera (the opencv model with
k1, k2, p1, p2; fixed poses), with 0.3 px Gaussian noise and

- "iid": nothing else (an adequate model, independent noise): σ MC / reported should be 0.8-1.25
  for both routes;
- "bent": a board bent by a bow of 0.5 mm rms (z = b_x x² + b_y y² over the board, new per
  trial), one board for all views: an error the views share, which no resampling of the views
  can see (it biases every view alike; the warp term of the board is the remedy);
- "bent-per-view": the same bow drawn anew for every view (a paper target that flexes as it is
  moved);
- "view-error": errors shared within each view: every view's pixels shifted by its own random
  smooth field (an affine-quadratic shift of 0.3 px rms, new per view and trial), as a blurred
  or mis-modelled view gives.

σ MC is the standard deviation of fx, fy, cx, cy over the trials, "reported" the rms over the
trials of each route's σ.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from calib_synth.studies._common import (
    IMAGES_IN_CHECKOUT,
    MissingDataError,
    add_data,
    add_json,
    add_seed,
    add_study,
    checkout_images,
    data_folder,
    emit_json,
    fail,
    positive_int,
    print_table,
    report_missing,
)

NAME = "intrinsics-sigma"
TERMS = ("fx", "fy", "cx", "cy")
#: set name -> (folders tried under --data, image glob in it, folder of its mask in the checkout's photos)
REAL_SETS = {
    "opencv_left": (("opencv_chessboard_9x6", "opencv_stereo_chessboard_9x6"), "left*.jpg", "opencv_chessboard_9x6"),
    "opencv_right": (("opencv_stereo_chessboard_9x6",), "right*.jpg", "opencv_chessboard_9x6"),
    "rosi_10x10": (("rosi_industrial_calibration_10x10/images", "rosi_10x10"), "*.png", "rosi_10x10"),
    "rosi_charuco": (("rosi_industrial_calibration_charuco/images", "rosi_charuco"), "*.[pj][np]g", "rosi_charuco"),
    "circles_asymmetric": (("camcalibAPI_asymmetric_grid_circles", "circles_asymmetric_4x11"), "*.png",
                           "circles_asymmetric_4x11"),
    "circles_symmetric": (("camcalibAPI_symmetric_grid_circles", "circles_symmetric_5x6"), "*.png",
                          "circles_symmetric_5x6"),
}
SCENARIOS = ("iid", "bent", "bent-per-view", "view-error")
#: The covariance routes compared (:data:`calib.intrinsics.covariance.COVARIANCE_METHODS`).
ROUTES = ("iid", "cr2", "cr3", "vc")
NEEDS = (f"photos of the real sets (see --help; {IMAGES_IN_CHECKOUT} of a calib checkout holds some, and their mask "
         "files) or the full sets; give their parent folder as --data DIR")


def real_views(name: str, data: Path) -> tuple[list, list]:
    """(views, failed image names) of a real set: calib's detections of its photos."""
    from calib.targets import detect_all, load_mask, views_from_detections

    folders, pattern, ref = REAL_SETS[name]
    folder = next((data / f for f in folders if (data / f).is_dir() and any((data / f).glob(pattern))), None)
    if folder is None:
        raise MissingDataError(f"{data}: no photos {pattern} in {' or '.join(folders)}")
    masks = [m for m in (data / ref / "mask.yaml", (checkout_images() or data) / ref / "mask.yaml") if m.is_file()]
    if not masks:
        raise MissingDataError(f"{data / ref}: no mask.yaml")
    mask = load_mask(masks[0])
    detected = detect_all(sorted(str(p) for p in folder.glob(pattern)), mask)
    views, failures = views_from_detections(detected, mask)
    return views, [f.image for f in failures]


def route_sigma(res, method: str) -> dict:
    """σ of the intrinsics of a result by another covariance route (:mod:`calib.intrinsics.covariance`)."""
    from calib.intrinsics.covariance import clustered
    from calib.intrinsics.model import ViewModel

    models = [ViewModel(res.model, res.names, res.values, res.camera, v.p_view_mm, v.uv_px, res.board_extent)
              for v in res.views]
    P = len(res.names)
    cov = clustered(res.covariance_blocks, models, res.x[:P], res.x[P:].reshape(-1, 6), method)
    return dict(zip(res.names, np.sqrt(np.maximum(cov.intrinsics.diagonal(), 0.0)).tolist()))


def _route_sigmas(res) -> dict:
    """{route: {term: σ}} of every route."""
    return {k: {n: s[n] for n in TERMS} for k in ROUTES for s in [route_sigma(res, k)]}


def _ratios(result, sigmas: dict) -> dict:
    jack = result.validation["sigma"]
    return {k: {n: jack[n] / sigmas[k][n] for n in TERMS} for k in ROUTES}


def bootstrap(res, trials: int, rng) -> dict:
    """A parametric bootstrap on a real set's own geometry: its fitted camera and poses, the views'
    points, iid Gaussian pixel noise of the fitted σ; σ MC of fx, fy, cx, cy over the trials and
    the rms of each route's reported σ."""
    import cv2

    from calib import calibrate_intrinsics

    K, dist = res.camera_matrix, res.dist_coeffs
    exact = [cv2.projectPoints(v.p_view_mm, v.rvec, v.tvec, K, dist)[0].reshape(-1, 2) for v in res.views]
    est, rep = [], {k: [] for k in ROUTES + ("jackknife",)}
    for _ in range(trials):
        noisy = [(v.p_view_mm, uv + rng.normal(0.0, res.sigma_px, uv.shape)) for v, uv in zip(res.views, exact)]
        r = calibrate_intrinsics(noisy, image_size=res.image_size)
        est.append([r.values[n] for n in TERMS])
        for k, s in _route_sigmas(r).items():
            rep[k].append([s[n] for n in TERMS])
        rep["jackknife"].append([r.validation["sigma"][n] for n in TERMS])
    sd = np.std(est, axis=0, ddof=1)
    out = {"trials": trials, "sigma_mc": dict(zip(TERMS, sd.tolist()))}
    for route, s in rep.items():
        out[f"ratio_{route}"] = dict(zip(TERMS, (sd / np.sqrt(np.mean(np.square(s), axis=0))).tolist()))
    return out


def real_rows(data, sets, min_views: int, trials: int = 0, seed: int = 0) -> list:
    """One row per real set: σ (iid, cr2), jackknife σ, their ratios, prediction, times."""
    from calib import calibrate_intrinsics

    data = data_folder(data)
    rows = []
    for name in sets:
        views, failed = real_views(name, data)
        if len(views) < min_views:
            rows.append({"set": name, "n_views": len(views), "skipped": f"fewer than {min_views} views"})
            continue
        t0 = time.perf_counter()
        res = calibrate_intrinsics(views, validation=False)
        t_fit = time.perf_counter() - t0
        res = calibrate_intrinsics(views)
        sigmas = _route_sigmas(res)
        rows.append({"set": name, "n_views": len(views), "failed": failed, "rms_px": res.rms_px,
                     "default": res.covariance_blocks.method, "sigma": sigmas,
                     "jackknife": {n: res.validation["sigma"][n] for n in TERMS}, "ratio": _ratios(res, sigmas),
                     "prediction_rms_px": res.validation["prediction_rms_px"], "fit_s": t_fit,
                     "validation_s": res.validation["time_s"], "fold": res.fold, "warnings": res.warnings})
        if trials > 0:
            rows[-1]["bootstrap"] = bootstrap(res, trials, np.random.default_rng(seed))
    return rows


# -- Monte Carlo -------------------------------------------------------------------------------

def _scene(n_views: int, rng):
    import cv2

    from calib.transforms import matrix_from_rvec

    g = np.stack(np.meshgrid(np.arange(9) - 4.0, np.arange(7) - 3.0), -1).reshape(-1, 2) * 30.0
    poses = []
    for _ in range(n_views):
        axis = rng.normal(size=3)
        axis[2] *= 0.3
        R = matrix_from_rvec(np.radians(rng.uniform(15, 35)) * axis / np.linalg.norm(axis))
        t = np.array([rng.uniform(-100, 100), rng.uniform(-80, 80), 550.0 * rng.uniform(0.9, 1.1)])
        poses.append((cv2.Rodrigues(R)[0].ravel(), t))
    return g, poses


_K = np.array([[1100.0, 0, 650.0], [0, 1090.0, 470.0], [0, 0, 1]])
_DIST = np.array([-0.12, 0.08, 4e-4, -3e-4, 0.0])


def mc_views(g, poses, scenario: str, rng, noise_px: float = 0.3) -> list:
    """One trial's views of ``scenario`` (module docstring)."""
    import cv2

    p = np.column_stack([g, np.zeros(len(g))])
    x, y = g[:, 0] / 120.0, g[:, 1] / 90.0

    def bent():  # a bow of 0.5 mm rms over the board
        bow = rng.normal(0.0, 0.5, 2)
        return np.column_stack([g, bow[0] * (x * x - np.mean(x * x)) + bow[1] * (y * y - np.mean(y * y))])

    p_true = bent() if scenario == "bent" else p
    out = []
    for rvec, tvec in poses:
        p_view = bent() if scenario == "bent-per-view" else p_true
        uv = cv2.projectPoints(p_view, rvec, tvec, _K, _DIST)[0].reshape(-1, 2)
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        if scenario == "view-error":
            c = (uv - uv.mean(axis=0)) / 300.0
            basis = np.column_stack([np.ones(len(c)), c, c * c, c[:, :1] * c[:, 1:]])  # 1, x, y, x², y², xy
            uv = uv + basis @ rng.normal(0.0, 0.3 / np.sqrt(3), (6, 2))
        out.append((p, uv))
    return out


def mc_rows(trials: int, n_views: int, seed: int) -> list:
    """σ MC over the reported σ of each route, per scenario (module docstring)."""
    from calib import calibrate_intrinsics

    rng = np.random.default_rng(seed)
    g, poses = _scene(n_views, rng)
    rows = []
    for scenario in SCENARIOS:
        est, rep = [], {k: [] for k in ROUTES}
        for _ in range(trials):
            res = calibrate_intrinsics(mc_views(g, poses, scenario, rng), image_size=(1280, 960), validation=False)
            est.append([res.values[n] for n in TERMS])
            for k, s in _route_sigmas(res).items():
                rep[k].append([s[n] for n in TERMS])
        sd = np.std(est, axis=0, ddof=1)
        row = {"scenario": scenario, "trials": trials, "n_views": n_views, "sigma_mc": dict(zip(TERMS, sd.tolist()))}
        for route, s in rep.items():
            r = np.sqrt(np.mean(np.square(s), axis=0))
            row[f"reported_{route}"] = dict(zip(TERMS, r.tolist()))
            row[f"ratio_{route}"] = dict(zip(TERMS, (sd / r).tolist()))
        rows.append(row)
    return rows


def _cells(ratios: dict, routes) -> str:
    return " ".join(f"{' '.join(f'{ratios[k][n]:5.2f}' for n in TERMS):<24}" for k in routes)


def table(data: dict) -> str:
    head = " ".join(f"{k:<24}" for k in ROUTES)
    lines = ["jackknife / reported sigma (fx, fy, cx, cy) on real photos; opencv model, calib's defaults",
             f"{'set':<20} {'views':>5} {'rms px':>7} {'default':>7}  {head} {'predict px':>10} {'valid. s':>8}  "
             "valid radius px"]
    for r in data["real"]:
        if "skipped" in r:
            lines.append(f"{r['set']:<20} {r['n_views']:>5}  skipped: {r['skipped']}")
            continue
        fold = f"{r['fold']['px'][0]:.0f} ({r['fold']['corners_beyond']} corners beyond)" if r["fold"]["folds"] \
            else "no fold"
        lines.append(f"{r['set']:<20} {r['n_views']:>5} {r['rms_px']:7.3f} {r['default']:>7}  "
                     f"{_cells(r['ratio'], ROUTES)} {r['prediction_rms_px']:10.3f} {r['validation_s']:8.2f}  {fold}")
    boot = [r for r in data["real"] if "bootstrap" in r]
    if boot:
        lines += ["", "parametric bootstrap on each set's geometry (iid noise of its sigma): sigma MC / reported",
                  f"{'set':<20} {'trials':>6}  {head} {'jackknife':<24}"]
        for r in boot:
            b = r["bootstrap"]
            f = {k: {n: b[f"ratio_{k}"][n] for n in TERMS} for k in ROUTES + ("jackknife",)}
            lines.append(f"{r['set']:<20} {b['trials']:>6}  {_cells(f, ROUTES + ('jackknife',))}")
    if data["monte_carlo"]:
        lines += ["", "Monte Carlo: sigma MC / reported (fx, fy, cx, cy)",
                  f"{'scenario':<13} {'trials':>6}  {head}"]
        for r in data["monte_carlo"]:
            f = {k: {n: r[f"ratio_{k}"][n] for n in TERMS} for k in ROUTES}
            lines.append(f"{r['scenario']:<13} {r['trials']:>6}  {_cells(f, ROUTES)}")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    add_data(p, "the real photos")
    p.add_argument("--sets", default=",".join(REAL_SETS), help=f"real sets, comma-separated (default all: "
                   f"{', '.join(REAL_SETS)}; '' for none)")
    p.add_argument("--min-views", type=positive_int, default=8, metavar="N",
                   help="skip a set of fewer views (default 8)")
    p.add_argument("--bootstrap", type=int, default=0, metavar="N",
                   help="parametric bootstrap trials on each real set's own geometry (default 0: none)")
    p.add_argument("--trials", type=int, default=200, metavar="N", help="Monte Carlo trials (default 200; 0: none)")
    p.add_argument("--views", type=positive_int, default=15, metavar="K", help="Monte Carlo views (default 15)")
    add_seed(p)
    add_json(p)


def run(args) -> int:
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    unknown = [s for s in sets if s not in REAL_SETS]
    if unknown:
        fail(f"--sets: unknown set {unknown[0]!r} (known: {', '.join(REAL_SETS)})")
    try:
        real = real_rows(args.data, sets, args.min_views, args.bootstrap, args.seed)
    except MissingDataError as exc:
        return report_missing(NAME, NEEDS, exc)
    data = {"real": real, "monte_carlo": mc_rows(args.trials, args.views, args.seed) if args.trials > 0 else []}
    print_table(table(data), args)
    emit_json(data, args.json)
    return 0
