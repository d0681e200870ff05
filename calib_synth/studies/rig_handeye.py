"""A rig of cameras on a robot: calib.calibrate_rig_hand_eye against truth, the CRLB, Monte Carlo and each camera alone.

Simulated rig cells (calib_synth.rig_cell: the hand-eye cell's camera and one or two more beside
it on the same mount, each seeing the stations where the whole mask is in its image, so any subset
of the cameras sees a station), eye-in-hand (flange_from_rig) and eye-to-hand (world_from_rig), the
mask pose estimated.

1. Noise-free: the largest error of the rig's hand-eye transform and of every camera's
   (flange_from_camera = flange_from_rig @ rig_from_camera), 2 and 3 cameras.
2. Monte Carlo over --trials pixel-noise draws (--noise-px) on one cell per mount, the robot poses exact:
   RMSE / CRLB per axis (the CRLB: the covariance at the truth with the true pixel sigma),
   Monte Carlo sigma / reported sigma, and each camera's hand-eye transform from the rig against
   calib.calibrate_hand_eye on that camera's stations alone (RMSE of the position, mm).
3. The same with robot-pose noise (--robot-noise DEG,MM per axis, new draws each trial) and the
   default robot model (auto): Monte Carlo sigma / reported sigma.
Figures are the rms over the 3 axes of rotation and of position. --sections runs a part.
"""

from __future__ import annotations

import argparse

import numpy as np

from calib.handeye import calibrate_hand_eye
from calib.handeye.rig import calibrate_rig_hand_eye
from calib.handeye.validation import transform_delta
from calib_synth.cell import perturb_pose
from calib_synth.rig_cell import make_rig_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    deg_mm_levels,
    emit_json,
    non_negative,
    positive_int,
    print_table,
)

NAME = "rig-handeye"
MOUNTS = (("eye-in-hand", True), ("eye-to-hand", False))


def _rms3(v) -> np.ndarray:
    """(rotation, position): the rms over the 3 axes of each half of v (..., 6)."""
    v = np.asarray(v, float)
    return np.array([np.sqrt(np.mean(v[..., :3] ** 2)), np.sqrt(np.mean(v[..., 3:] ** 2))])


def _sigma6(result) -> np.ndarray:
    u = result.uncertainty[result.x_name]
    return np.r_[u["rotation_deg"], u["position_mm"]]


def noise_free(seed: int, stations: int) -> list:
    """Largest errors (deg, mm) of the rig's transform and of each camera's, noise-free."""
    rows = []
    for mount, eih in MOUNTS:
        for n_cameras in (2, 3):
            rc = make_rig_cell(np.random.default_rng(seed), stations, n_cameras=n_cameras, eye_in_hand=eih)
            r = calibrate_rig_hand_eye(rc.cell.world_from_flange, rc.views(), rc.rig, eye_to_hand=not eih)
            d = [transform_delta(r.hand_eye, rc.cell.X)]
            d += [transform_delta(r.camera_hand_eye(c), rc.cell.X @ rc.rig.rig_from_camera(c))
                  for c in range(n_cameras)]
            d = np.abs(np.array(d))
            rows.append({"mount": mount, "cameras": n_cameras, "stations": stations,
                         "max_rotation_deg": float(d[:, :3].max()), "max_position_mm": float(d[:, 3:].max()),
                         "rms_px": r.rms_px})
    return rows


def _trial(rc, eih, views, B, robot_model):
    """The rig's error (6,) and reported σ (6,), and per camera the position error (3,) of its
    transform from the rig and from the camera alone."""
    r = calibrate_rig_hand_eye(B, views, rc.rig, eye_to_hand=not eih, robot_model=robot_model,
                               validation=robot_model != "exact")
    out = {"rig": transform_delta(r.hand_eye, rc.cell.X), "sigma": _sigma6(r), "from_rig": [], "alone": [],
           "kind": r.robot_model}
    for c, name in enumerate(rc.rig.names):
        truth = rc.cell.X @ rc.rig.rig_from_camera(c)
        idx = [k for k, v in enumerate(views) if name in v]
        single = calibrate_hand_eye([B[k] for k in idx], [views[k][name] for k in idx], rc.rig.cameras[c],
                                    eye_to_hand=not eih, robot_model=robot_model, validation=robot_model != "exact")
        out["from_rig"].append(transform_delta(r.camera_hand_eye(c), truth)[3:])
        out["alone"].append(transform_delta(single.hand_eye, truth)[3:])
        if c == 0:  # the first camera alone: its error and reported σ, for its Monte Carlo ratio
            u = single.uncertainty[single_name(eih)]
            out["first_alone"] = (transform_delta(single.hand_eye, truth), np.r_[u["rotation_deg"], u["position_mm"]])
    return out


def single_name(eye_in_hand: bool) -> str:
    return "flange_from_camera" if eye_in_hand else "world_from_camera"


def _mc_ratio(err, sig) -> list:
    """Monte Carlo σ over the rms reported σ, (rotation, position)."""
    err, sig = np.asarray(err), np.asarray(sig)
    return (_rms3(err.std(axis=0, ddof=1)) / _rms3(np.sqrt(np.mean(sig**2, axis=0)))).tolist()


def monte_carlo(seed: int, stations: int, trials: int, noise_px: float, robot_noise: tuple) -> list:
    """Section 2 (robot_noise (0, 0)) or 3: one row per mount."""
    rows = []
    for mount, eih in MOUNTS:
        rc = make_rig_cell(np.random.default_rng(seed + (0 if eih else 100)), stations, eye_in_hand=eih)
        rng = np.random.default_rng(seed + 1)
        model = "exact" if robot_noise == (0.0, 0.0) else "auto"
        crlb = None
        if model == "exact":
            exact = calibrate_rig_hand_eye(rc.cell.world_from_flange_true, rc.views(), rc.rig, eye_to_hand=not eih,
                                           robot_model="exact", pixel_sigma=noise_px, validation=False)
            crlb = _sigma6(exact)
        runs = []
        for _ in range(trials):
            B = [perturb_pose(T, *robot_noise, rng) for T in rc.cell.world_from_flange_true]
            runs.append(_trial(rc, eih, rc.views(noise_px, rng), B, model))
        err = np.array([t["rig"] for t in runs])
        sig = np.array([t["sigma"] for t in runs])
        row = {"mount": mount, "trials": trials, "stations": stations, "noise_px": noise_px,
               "robot_noise": list(robot_noise), "robot_model": model,
               "mc_over_reported": _mc_ratio(err, sig),
               "first_camera_alone_mc_over_reported": _mc_ratio([t["first_alone"][0] for t in runs],
                                                                [t["first_alone"][1] for t in runs]),
               "rig_models": {k: sum(t["kind"] == k for t in runs) for k in sorted({t["kind"] for t in runs})}}
        if crlb is not None:
            row["rmse_over_crlb"] = (_rms3(np.sqrt(np.mean(err**2, axis=0))) / _rms3(crlb)).tolist()
        row["cameras"] = [{"name": n, **{f"rmse_mm_{k}": float(np.sqrt(np.mean([t[k][c] ** 2 for t in runs])))
                                         for k in ("from_rig", "alone")}} for c, n in enumerate(rc.rig.names)]
        rows.append(row)
    return rows


SECTIONS = ("noise-free", "pixel", "robot")


def rig_handeye(seed: int, stations: int, trials: int, noise_px: float, robot_noise: tuple,
                sections=SECTIONS) -> dict:
    return {"seed": seed, "trials": trials, "sections": list(sections),
            "noise_free": noise_free(seed, stations) if "noise-free" in sections else [],
            "pixel_noise": monte_carlo(seed, stations, trials, noise_px, (0.0, 0.0)) if "pixel" in sections else [],
            "robot_noise": monte_carlo(seed, stations, trials, noise_px, tuple(robot_noise))
            if any(robot_noise) and "robot" in sections else []}


def rig_handeye_table(data: dict) -> str:
    lines = ["noise-free recovery (largest error of the rig's transform and every camera's):",
             "mount        cameras  stations  rotation deg  position mm     rms px"] if data["noise_free"] else []
    for r in data["noise_free"]:
        lines.append(f"{r['mount']:12s} {r['cameras']:7d} {r['stations']:9d} {r['max_rotation_deg']:13.2e} "
                     f"{r['max_position_mm']:12.2e} {r['rms_px']:10.2e}")
    for key, title in (("pixel_noise", "pixel noise, robot poses exact"), ("robot_noise", "robot-pose noise")):
        for r in data[key]:
            lines.append(f"\n{title}: {r['mount']}, {r['trials']} trials, {r['stations']} stations, "
                         f"{r['noise_px']:g} px, robot {r['robot_noise'][0]:g} deg {r['robot_noise'][1]:g} mm, "
                         f"robot model {r['robot_model']}")
            q, q1 = r["mc_over_reported"], r["first_camera_alone_mc_over_reported"]
            text = (f"  Monte Carlo sigma / reported: rotation {q[0]:.3f}, position {q[1]:.3f} (the first camera "
                    f"alone: {q1[0]:.3f}, {q1[1]:.3f})")
            if "rmse_over_crlb" in r:
                text += f"; RMSE / CRLB: rotation {r['rmse_over_crlb'][0]:.3f}, position {r['rmse_over_crlb'][1]:.3f}"
            lines.append(text)
            lines.append("  the rig's robot model: " + ", ".join(f"{k} {n}" for k, n in r["rig_models"].items()))
            for c in r["cameras"]:
                a, b = c["rmse_mm_from_rig"], c["rmse_mm_alone"]
                lines.append(f"  camera {c['name']}: hand-eye position RMSE {a:.4f} mm from the rig, {b:.4f} mm alone "
                             f"({b / a:.2f}×)")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = add_study(sub, NAME, __doc__)
    add_seed(p)
    p.add_argument("--stations", type=positive_int, default=20, metavar="K", help="stations (default 20)")
    p.add_argument("--trials", type=positive_int, default=100, metavar="N", help="Monte Carlo trials (default 100)")
    p.add_argument("--noise-px", type=non_negative, default=0.2, metavar="S", help="pixel noise (default 0.2)")
    p.add_argument("--robot-noise", type=deg_mm_levels, default=[(0.01, 0.1)], metavar="DEG,MM",
                   help="robot-pose noise per axis of section 3 (default 0.01,0.1; 0,0 skips it)")
    p.add_argument("--sections", type=_sections, default=SECTIONS, metavar="LIST",
                   help="which of noise-free,pixel,robot to run (default all)")
    add_json(p)


def _sections(text: str) -> tuple:
    """argparse type: a comma-separated subset of SECTIONS."""
    out = tuple(t.strip() for t in text.split(",") if t.strip())
    if not out or any(t not in SECTIONS for t in out):
        raise argparse.ArgumentTypeError(f"expected a comma-separated subset of {','.join(SECTIONS)}, got {text!r}")
    return out


def run(args) -> int:
    data = rig_handeye(args.seed, args.stations, args.trials, args.noise_px, tuple(args.robot_noise[0]),
                       args.sections)
    print_table(rig_handeye_table(data), args)
    emit_json(data, args.json)
    return 0
