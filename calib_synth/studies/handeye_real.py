"""Hand-eye σ against the station jackknife, and held-out prediction, on the real ROS-Industrial sets.

For the real eye-in-hand 10x10 and eye-to-hand ChArUco sets: reported σ, jackknife σ and
leave-one-station-out prediction, before (robot exact, f free), robot exact (f kept), the
default (robot-pose errors estimated) and --robot-sigma.

For each set (eye-in-hand 10x10 circle grid on a Kinect, eye-to-hand ChArUco on an AVT Mako)
and each way of running calibrate_hand_eye:

- "before": the robot poses taken as exact and f free (the old default for every camera
  file), σ from the pixels alone;
- "exact": the robot poses taken as exact, f kept (the camera files are calibrated opencv
  matrices);
- "default": the default (robot-pose errors estimated from the data, f following the camera
  file);
- "robot-sigma": the MAP with a fixed robot prior (--robot-sigma, default 0.02 deg, 0.2 mm);

the table gives the reported σ of the hand-eye transform (rms over its 3 axes), the jackknife
σ over stations (leave each out, refit from the full solution), their ratio, and the
leave-one-station-out prediction of the left-out station's mask pose.

The photos and poses are read from --data (default tests/data/images of the calib checkout
calib_synth is imported from): its rosi_10x10 and rosi_charuco folders, with poses.csv, camera.yaml
and mask.yaml. A folder of the full upstream sets (rosi_industrial_calibration_10x10 and
..._charuco, with poses/N.yaml and images/N.png) works too; their camera and mask files are
then those of the checkout's tests/data/images.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from calib_synth.studies._common import (
    IMAGES_IN_CHECKOUT,
    MissingDataError,
    add_data,
    add_json,
    add_study,
    checkout_images,
    data_folder,
    deg_mm_levels,
    emit_json,
    print_table,
    report_missing,
)

NAME = "handeye-real"
#: set name -> (folder names tried under --data, folder of the camera and mask files, eye-to-hand)
REAL_SETS = {"rosi_10x10": (("rosi_10x10", "rosi_industrial_calibration_10x10"), "rosi_10x10", False),
             "rosi_charuco": (("rosi_charuco", "rosi_industrial_calibration_charuco"), "rosi_charuco", True)}
CONFIGS = ("before", "exact", "default", "robot-sigma")
#: What the study needs, for its missing-data error.
NEEDS = (f"the ROS-Industrial hand-eye photos rosi_10x10/ and rosi_charuco/ (images, poses.csv, camera.yaml, "
         f"mask.yaml; {IMAGES_IN_CHECKOUT}/rosi_10x10 and {IMAGES_IN_CHECKOUT}/rosi_charuco in a calib checkout; "
         "give their parent folder as --data DIR)")


def _set_files(name: str, data: Path) -> tuple:
    """(folder of the photos and poses, camera file, mask file) of a real set under ``data``."""
    folders, ref, _ = REAL_SETS[name]
    folder = next((data / f for f in folders if (data / f).is_dir()), None)
    if folder is None:
        raise MissingDataError(f"{data}: no folder {' or '.join(folders)}")
    bases = [data / ref]
    if checkout_images() is not None:  # the upstream layout has no camera and mask files
        bases.append(checkout_images() / ref)
    for base in bases:
        if (base / "camera.yaml").is_file() and (base / "mask.yaml").is_file():
            return folder, base / "camera.yaml", base / "mask.yaml"
    raise MissingDataError(f"{data / ref}: no camera.yaml and mask.yaml")


def load_real_set(name: str, data: Path | None = None):
    """(camera, world_from_flange list, views, image names, eye_to_hand) of a real set.

    ``data`` is the folder holding the sets (default: the checkout's tests/data/images);
    MissingDataError when the set's folder, or its camera and mask files, are not there.
    """
    import calib
    from calib.io import load_robot_poses
    from calib.targets import detect_file
    from calib.transforms import transform_from_quaternion

    folder, camera_file, mask_file = _set_files(name, data_folder(data))
    eye_to_hand = REAL_SETS[name][2]
    camera = calib.load_camera(camera_file)
    mask = calib.load_mask(mask_file)
    if (folder / "poses.csv").exists():
        poses = load_robot_poses(folder / "poses.csv", "m")
        images = {n: folder / n for n in poses}
    else:  # upstream layout: poses/N.yaml (metres, quaternion x y z w), images/N.png
        poses, images = {}, {}
        for p in (folder / "poses").glob("*.yaml"):
            d = yaml.safe_load(p.read_text())
            poses[p.stem] = transform_from_quaternion(np.array([d["x"], d["y"], d["z"]]) * 1000.0,
                                                      [d["qx"], d["qy"], d["qz"], d["qw"]])
            images[p.stem] = folder / "images" / f"{p.stem}.png"
    if not poses:
        raise MissingDataError(f"{folder}: no robot poses (poses.csv or poses/*.yaml)")
    names = sorted(poses, key=lambda n: int(Path(n).stem))
    missing = [str(images[n]) for n in names if not images[n].is_file()]
    if missing:
        raise MissingDataError(f"{folder}: no photo {missing[0]}")
    dets = [detect_file(str(images[n]), mask) for n in names]
    return camera, [poses[n] for n in names], [(d.p_mask, d.uv_px) for d in dets], names, eye_to_hand


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def handeye_real(data: Path | None = None, sets=tuple(REAL_SETS), robot_sigma=(0.02, 0.2)) -> dict:
    """Rows of the σ and held-out tables (see the module docstring); ``data`` as :func:`load_real_set`
    (MissingDataError when a set's files are not there, before any fit)."""
    from calib.handeye import calibrate_hand_eye

    data = data_folder(data)
    out = {"study": "handeye-real", "data": str(data), "robot_sigma": list(robot_sigma), "sets": {}}
    kwargs = {"before": {"robot_model": "exact", "estimate": ("f",)}, "exact": {"robot_model": "exact"},
              "default": {}, "robot-sigma": {"robot_sigma": robot_sigma}}
    loaded = {name: load_real_set(name, data) for name in sets}  # every set's files checked before any fit
    for name in sets:
        camera, B, views, names, e2h = loaded[name]
        rows = {}
        for config in CONFIGS:
            r = calibrate_hand_eye(B, views, camera, eye_to_hand=e2h, names=names, **kwargs[config])
            X = "world_from_camera" if e2h else "flange_from_camera"
            u, v = r.uncertainty[X], r.validation
            jk = v["jackknife"][X]
            rows[config] = {"robot_model": r.robot_model, "focal": r.focal_length, "rms_px": r.rms_px,
                            "reported_rotation_deg": _rms(u["rotation_deg"]),
                            "reported_position_mm": _rms(u["position_mm"]),
                            "jackknife_rotation_deg": _rms(jk["rotation_deg"]),
                            "jackknife_position_mm": _rms(jk["position_mm"]),
                            "jackknife_over_reported": [v["jackknife_ratio"][X]["rotation_deg"],
                                                        v["jackknife_ratio"][X]["position_mm"]],
                            "loo_translation_mm": v["loo"]["translation_mm"],
                            "loo_rotation_deg": v["loo"]["rotation_deg"],
                            "loo_rms_px": v["loo"]["rms_px"], "robot_sigma_estimated": v["robot_sigma"],
                            "pixel_sigma_px": v["pixel_sigma_px"], "warnings": len(r.warnings)}
        out["sets"][name] = {"stations": len(B), "eye_to_hand": e2h, "rows": rows}
    out["goals"] = real_goals(out)
    return out
def real_goals(data: dict) -> list:
    goals = []
    for name, s in data["sets"].items():
        d, e = s["rows"]["default"], s["rows"]["exact"]
        lo, hi = min(d["jackknife_over_reported"]), max(d["jackknife_over_reported"])
        goals.append({"goal": f"{name}: jackknife / reported sigma within 0.5-2", "value": [lo, hi],
                      "met": 0.5 <= lo and hi <= 2.0})
        for key in ("loo_translation_mm", "loo_rotation_deg", "loo_rms_px"):
            goals.append({"goal": f"{name}: default {key} <= robot-exact", "value": [d[key], e[key]],
                          "met": d[key] <= e[key] * (1 + 1e-9)})
    return goals


def handeye_real_table(data: dict) -> str:
    lines = [(f"real sets from {data['data']}; robot-sigma row: {data['robot_sigma'][0]} deg, "
              f"{data['robot_sigma'][1]} mm"), "",
             ("| set | run | model | f px | fit rms px | σ rot deg | jackknife rot deg | σ pos mm | jackknife pos mm | "
              "jackknife / σ (rot, pos) | held-out mm | held-out deg | held-out px |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in data["sets"].items():
        for config, r in s["rows"].items():
            q = r["jackknife_over_reported"]
            lines.append(f"| {name} ({s['stations']}) | {config} | {r['robot_model']} | {r['focal']:.1f} | "
                         f"{r['rms_px']:.2f} | {r['reported_rotation_deg']:.4f} | {r['jackknife_rotation_deg']:.4f} | "
                         f"{r['reported_position_mm']:.3f} | {r['jackknife_position_mm']:.3f} | "
                         f"{q[0]:.2f}, {q[1]:.2f} | "
                         f"{r['loo_translation_mm']:.2f} | {r['loo_rotation_deg']:.3f} | {r['loo_rms_px']:.2f} |")
    lines.append("")
    for name, s in data["sets"].items():
        rs = s["rows"]["default"]["robot_sigma_estimated"]
        lines.append(f"- {name}: estimated robot-pose σ {rs['rotation_deg']:.3g} deg, {rs['position_mm']:.3g} mm per "
                     f"axis, pixel σ {s['rows']['default']['pixel_sigma_px']:.3g} px")
    for g in data["goals"]:
        lines.append(f"- {g['goal']}: {', '.join(f'{v:.3g}' for v in g['value'])} ({'met' if g['met'] else 'NOT met'})")
    return "\n".join(lines)


def robot_sigma_pair(text: str) -> tuple:
    """argparse type: DEG,MM (the first pair of a DEG,MM[;DEG,MM...] list)."""
    return deg_mm_levels(text)[0]


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    add_data(p, "rosi_10x10/ and rosi_charuco/ (or the upstream rosi_industrial_calibration_* folders)")
    p.add_argument("--robot-sigma", type=robot_sigma_pair, default=(0.02, 0.2), metavar="DEG,MM",
                   help="the fixed robot prior of the robot-sigma row (default 0.02,0.2)")
    add_json(p)


def run(args) -> int:
    try:
        data = handeye_real(args.data, robot_sigma=args.robot_sigma)
    except MissingDataError as exc:
        return report_missing(NAME, NEEDS, exc)
    print_table(handeye_real_table(data), args)
    emit_json(data, args.json)
    return 0
