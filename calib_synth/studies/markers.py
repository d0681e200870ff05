"""ArUco and AprilTag targets: the pose from calib's detection against the same points given exactly.

For each target (a single AprilTag 36h11, a single ArUco marker, an AprilTag 25h9 grid and an
ArUco 4x4 grid) and each trial, a random view (distance, tilt, roll, azimuth; every corner 30 px
inside the image) is rendered by calib_synth.render with a Gaussian blur and sensor noise (the realistic
image degradations); calib.targets.detect finds the corners. Then the same Gaussian corner noise
(--noise-px, default 0.3 px, one draw per trial) is added to

- the detected corners ("detected"), and to
- the exact projections of the corners ("points file": ground truth + noise, what a points file
  of perfect measurements would give),

and both are solved by calib.solve_extrinsics (refined, f kept from the camera, as
``calib extrinsics`` does for a calibrated camera). The table gives the RMS over trials of the
rotation error (deg) and of the camera position error (mm), their ratio detected / points file
(goal: within 1.1), and the detected corners' own RMS error against the truth (the image noise's
and the detector's share), beside that of cv2.aruco's own corner refinements on the same images
(CORNER_REFINE_SUBPIX, and CORNER_REFINE_APRILTAG shifted by -0.5 px: it returns corners in a
pixel-corner convention, measured +0.41 px off in u and v on every render).
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.extrinsics import solve_extrinsics
from calib.targets.detection import detect
from calib.targets.masks import mask_from_dict
from calib.transforms import invert_transform, rotation_angle_deg
from calib_synth.cell import CELL_CAMERA, CELL_IMAGE_SIZE
from calib_synth.render import camera_from_mask_looking_at, render_view
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fmt,
    goal_lines,
    load_average,
    non_negative,
    positive_int,
    print_table,
)

NAME = "markers"
#: cv2.aruco refinements compared with calib's (name, method, offset px added to its corners).
OPENCV_REFINEMENTS = (("subpix", cv2.aruco.CORNER_REFINE_SUBPIX, 0.0), ("apriltag", cv2.aruco.CORNER_REFINE_APRILTAG,
                                                                         -0.5))
#: The goal: pose errors from calib's detection within this factor of those from exact points + noise.
GOAL_RATIO = 1.1

TARGETS = {
    "tag 36h11 100 mm": {"type": "apriltag", "rows": 1, "cols": 1, "marker_mm": 100.0, "dictionary": "36h11"},
    "aruco 5x5 100 mm": {"type": "aruco", "rows": 1, "cols": 1, "marker_mm": 100.0, "dictionary": "DICT_5X5_100"},
    "tag 25h9 4x3 grid": {"type": "apriltag", "rows": 3, "cols": 4, "marker_mm": 40.0, "separation_mm": 10.0,
                          "dictionary": "25h9"},
    "aruco 4x4 5x4 grid": {"type": "aruco", "rows": 4, "cols": 5, "marker_mm": 36.0, "separation_mm": 9.0,
                           "dictionary": "DICT_4X4_50"},
}


def random_view(rng: np.random.Generator, mask, margin_px: float = 30.0) -> np.ndarray:
    """A camera_from_mask (4, 4) of CELL_CAMERA at 450-900 mm, tilted 5-50 deg, that sees every corner."""
    w, h = CELL_IMAGE_SIZE
    for _ in range(200):
        cm = camera_from_mask_looking_at(mask, rng.uniform(450, 900), rng.uniform(5, 50), rng.uniform(-180, 180),
                                         rng.uniform(-180, 180))
        uv = CELL_CAMERA.project((cm[:3, :3] @ mask.points_mask().T).T + cm[:3, 3])
        if uv.min() > margin_px and uv[:, 0].max() < w - margin_px and uv[:, 1].max() < h - margin_px:
            return cm
    raise ValueError("no view of the whole target found in 200 draws")


def opencv_corners(image: np.ndarray, mask) -> dict:
    """cv2.aruco's corners (4 M, 2) px with each of :data:`OPENCV_REFINEMENTS`, in the order of
    mask.points_mask(), or None when it does not find every marker."""
    out = {}
    for name, method, offset in OPENCV_REFINEMENTS:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = method
        corners, ids, _ = cv2.aruco.ArucoDetector(mask.marker_dictionary(), params).detectMarkers(image)
        found = [] if ids is None else ids.ravel().tolist()
        if sorted(found) != sorted(mask.marker_ids):
            out[name] = None
            continue
        by_id = dict(zip(found, np.array(corners, float).reshape(-1, 4, 2)))
        out[name] = np.concatenate([by_id[i] for i in mask.marker_ids]) + offset
    return out


def markers(trials: int = 30, noise_px: float = 0.3, blur_px: float = 0.8, sensor_noise: float = 2.0,
            seed: int = 0) -> dict:
    """The study of the module docstring; returns the JSON-ready rows."""
    rows = []
    for t, (name, doc) in enumerate(TARGETS.items()):
        mask = mask_from_dict(doc)
        rng = np.random.default_rng([seed, t])
        err = {"detected": ([], []), "points file": ([], [])}
        corner_sq, missed = [], 0
        opencv_sq = {name: [] for name, _, _ in OPENCV_REFINEMENTS}
        for _ in range(trials):
            cm = random_view(rng, mask)
            image, uv_true = render_view(mask, CELL_CAMERA, cm, CELL_IMAGE_SIZE, blur_px=blur_px, noise=sensor_noise,
                                         rng=rng)
            try:
                det = detect(image, mask)
            except Exception:  # a marker not found counts as a miss, not as an error of the study
                missed += 1
                continue
            if len(det.ids) != mask.n_points:
                missed += 1
                continue
            corner_sq.append(np.sum((det.uv_px - uv_true) ** 2, axis=1))
            for method, uv in opencv_corners(image, mask).items():
                if uv is not None:
                    opencv_sq[method].append(np.sum((uv - uv_true) ** 2, axis=1))
            noise = rng.normal(0.0, noise_px, uv_true.shape)
            truth = invert_transform(cm)
            for key, uv in (("detected", det.uv_px + noise), ("points file", uv_true + noise)):
                r = solve_extrinsics(mask.points_mask(), uv, CELL_CAMERA, method="linear", fix_focal=True)
                err[key][0].append(rotation_angle_deg(r.world_from_camera[:3, :3], truth[:3, :3]))
                err[key][1].append(float(np.linalg.norm(r.world_from_camera[:3, 3] - truth[:3, 3])))
        rms = {k: [float(np.sqrt(np.mean(np.square(v)))) if v else None for v in e] for k, e in err.items()}
        # no ratio when the exact points have no error (--noise-px 0: a noise-free comparison of the corners)
        ratio = [a / b if a is not None and b and b > 1e-9 else None for a, b in zip(rms["detected"],
                                                                                     rms["points file"])]
        rows.append({"target": name, "mask": doc, "views": trials - missed, "missed": missed,
                     "corner_rms_px": float(np.sqrt(np.mean(np.concatenate(corner_sq)))) if corner_sq else None,
                     "opencv_corner_rms_px": {k: float(np.sqrt(np.mean(np.concatenate(v)))) if v else None
                                              for k, v in opencv_sq.items()},
                     "detected": {"rot_deg": rms["detected"][0], "pos_mm": rms["detected"][1]},
                     "points_file": {"rot_deg": rms["points file"][0], "pos_mm": rms["points file"][1]},
                     "ratio": {"rot": ratio[0], "pos": ratio[1]}})
    worst = max((max(r["ratio"]["rot"], r["ratio"]["pos"]) for r in rows if None not in r["ratio"].values()),
                default=None)
    return {"study": NAME, "trials": trials, "noise_px": noise_px, "blur_px": blur_px, "sensor_noise": sensor_noise,
            "seed": seed, "camera": "calib_synth.cell CELL_CAMERA (1280x1024, f 12 mm, 4.8 um pixels)",
            "load_average": load_average(), "rows": rows, "worst_ratio": worst,
            "goal": {"ratio": GOAL_RATIO, "met": worst is not None and worst <= GOAL_RATIO}}


def markers_table(data: dict) -> str:
    lines = [f"{data['trials']} random views per target, rendered with blur {data['blur_px']} px and sensor noise "
             f"{data['sensor_noise']} grey levels; {data['noise_px']} px Gaussian noise added to the detected and "
             "to the exact corners (the same draw); RMS pose errors", "",
             "| target | views | corner rms px: calib (cv2 subpix, cv2 apriltag) | detected rot deg | pos mm | "
             "points file rot deg | pos mm | ratio rot | ratio pos |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        d, p, q = r["detected"], r["points_file"], r["ratio"]
        cv = r["opencv_corner_rms_px"]
        lines.append(f"| {r['target']} | {r['views']} | {r['corner_rms_px']:.3f} ({fmt(cv['subpix'], '.3f')}, "
                     f"{fmt(cv['apriltag'], '.3f')}) | {d['rot_deg']:.4f} | "
                     f"{d['pos_mm']:.3f} | {p['rot_deg']:.4f} | {p['pos_mm']:.3f} | {fmt(q['rot'], '.3f')} | "
                     f"{fmt(q['pos'], '.3f')} |")
    lines.append("")
    met = data["goal"]["met"] if data["worst_ratio"] is not None else None
    lines += goal_lines([{"goal": f"pose error from the detection within {GOAL_RATIO}x of exact points + noise "
                          "(worst ratio)", "met": met, "value": data["worst_ratio"]}], "x")
    lines.append(f"load average {data['load_average']}")
    return "\n".join(lines)


def add_parser(sub) -> None:
    st = add_study(sub, NAME, __doc__)
    st.add_argument("--trials", type=positive_int, default=30, metavar="N", help="views per target (default 30)")
    st.add_argument("--noise-px", type=non_negative, default=0.3, metavar="S",
                    help="Gaussian corner noise, px (default 0.3)")
    st.add_argument("--blur", type=non_negative, default=0.8, metavar="PX", help="render blur sigma, px (default 0.8)")
    st.add_argument("--sensor-noise", type=non_negative, default=2.0, metavar="G",
                    help="render grey-level noise sigma (default 2)")
    add_seed(st)
    add_json(st)


def run(args) -> int:
    data = markers(args.trials, args.noise_px, args.blur, args.sensor_noise, args.seed)
    print_table(markers_table(data), args)
    emit_json(data, args.json)
    return 0
