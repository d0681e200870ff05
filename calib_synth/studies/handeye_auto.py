"""Which robot model calibrate_hand_eye's default ("auto") keeps, on independent against kinematic robot errors.

Simulated cells (calib_synth.cell.make_cell) of K stations each (--k-list), eye-in-hand and
eye-to-hand, 0.3 px pixel noise, --problems cells per case, the robot's reported poses off by
one of two kinds of error:

- ``independent``: 0.02 deg and 0.2 mm per axis, independent from station to station (the
  handeye-speed study's level);
- ``kinematic``: eye-in-hand, the IRB4600 arm with KinematicErrors (joint offsets 0.03 deg, link
  lengths 0.3 mm, encoder noise 0.002 deg: the handeye-sigma study's arm); eye-to-hand (where
  that arm cannot reach the stations), the flange poses off by a smooth function of the pose,
  about 0.04 deg and 0.7 mm per axis.

calib solves each with f fixed at the truth and its defaults otherwise. Reports per case the
share of the cells where "auto" kept the MAP ("estimated", the right choice on independent
errors) or the robot-exact estimate ("exact+robot", the right one on kinematic errors), what
the rule of calib 747ed92 would have kept from the same checks (the MAP only with
``structure_p`` ≥ ``structure_level``, ``disagreement`` ≤ 3 and ``loo_rms_px`` ≤
``loo_exact_rms_px``), how often each check set the MAP aside, and the median error of the
hand-eye transform (flange_from_camera or world_from_camera) against the truth.
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibrationError
from calib.handeye import calibrate_hand_eye
from calib.handeye.refine import AUTO_DISAGREEMENT, AUTO_LOO_TIE_P, AUTO_LOO_Z, structured
from calib.transforms import make_transform, matrix_from_rvec
from calib_synth.cell import KinematicErrors, make_cell
from calib_synth.studies._common import (
    add_json,
    add_seed,
    add_study,
    emit_json,
    fail,
    int_list,
    positive_int,
    print_table,
)
from calib_synth.studies.handeye import hand_eye_errors

NAME = "handeye-auto"

KINDS = ("independent", "kinematic")
MOUNTS = ("eye-in-hand", "eye-to-hand")
AUTO_K = (12, 25, 50, 100, 300)
NOISE_PX = 0.3
INDEPENDENT = (0.02, 0.2)
KINEMATIC = KinematicErrors(0.03, 0.3, encoder_deg=0.002)


def smooth_errors_eye_to_hand(rng: np.random.Generator, K: int):
    """An eye-to-hand cell whose reported flange poses are off by a smooth function of the pose (as a
    robot's kinematic errors are): about 0.04 deg and 0.7 mm per axis, no independent part."""
    cell = make_cell(rng, K, eye_in_hand=False)
    c = np.mean([B[:3, 3] for B in cell.world_from_flange_true], axis=0)
    Mr, Mt = rng.normal(0, 0.04 / 300, (3, 3)), rng.normal(0, 0.7 / 300, (3, 3))
    reported = []
    for B in cell.world_from_flange_true:
        d = B[:3, 3] - c
        w = np.radians(Mr @ d + 0.3 * Mr @ np.sin(d / 150.0) * 300 / 150)
        reported.append(make_transform(matrix_from_rvec(w) @ B[:3, :3], B[:3, 3] + Mt @ d + 0.002 * d @ d / 300))
    cell.world_from_flange[:] = reported
    return cell


def auto_cell(seed: int, K: int, mount: str, kind: str):
    """(cell, views) of one problem (module docstring)."""
    eye_in_hand = mount == "eye-in-hand"
    rng = np.random.default_rng([seed, K, 24, eye_in_hand, kind == "kinematic"])
    if kind == "independent":
        cell = make_cell(rng, K, eye_in_hand=eye_in_hand, robot_noise=INDEPENDENT)
    elif not eye_in_hand:
        cell = smooth_errors_eye_to_hand(rng, K)
    else:
        for _ in range(200):
            try:
                cell = make_cell(rng, K, kinematic_errors=KINEMATIC)
                break
            except ValueError:  # a station out of the arm's reach: draw again
                continue
        else:
            raise CalibrationError(f"no kinematic cell of {K} stations within the arm's reach")
    return cell, cell.views(NOISE_PX, rng)


def rule_747ed92(checks: dict) -> str:
    """The model calib 747ed92's "auto" kept from these checks."""
    keep = (checks["structure_p"] >= checks["structure_level"] and checks["disagreement"] <= 3.0
            and checks["loo_rms_px"] <= checks["loo_exact_rms_px"])
    return "estimated" if keep else "exact+robot"


def solve(seed: int, K: int, mount: str, kind: str) -> dict:
    """One problem's record: the model kept now and by the 747ed92 rule, the checks, the error."""
    cell, views = auto_cell(seed, K, mount, kind)
    r = calibrate_hand_eye(cell.world_from_flange, views, cell.camera, fix_focal=True,
                           eye_to_hand=mount == "eye-to-hand")
    checks = r.validation.get("auto_checks")
    rot, mm = hand_eye_errors(r.hand_eye, cell.X)
    return {"seed": seed, "model": r.robot_model, "model_747ed92": rule_747ed92(checks) if checks else r.robot_model,
            "checks": checks, "rotation_deg": rot, "position_mm": mm}


def held_out_passes(checks: dict) -> bool:
    """Whether the MAP passes the held-out px check of "auto": no worse than the robot-exact fit, or
    not significantly worse with the corrections' structure p at least AUTO_LOO_TIE_P."""
    return checks["loo_z"] <= 0.0 or (checks["loo_z"] <= AUTO_LOO_Z and checks["structure_p"] >= AUTO_LOO_TIE_P)


def summary(records: list) -> dict:
    """Shares of the models kept and of the checks that set the MAP aside, median errors."""
    n = len(records)
    checked = [r["checks"] for r in records if r["checks"]]
    out = {"problems": n, "estimated": sum(r["model"] == "estimated" for r in records) / n,
           "estimated_747ed92": sum(r["model_747ed92"] == "estimated" for r in records) / n,
           "structure": np.mean([structured(c) for c in checked]) if checked else None,
           "disagreement": np.mean([c["disagreement"] > AUTO_DISAGREEMENT for c in checked]) if checked else None,
           "loo": np.mean([not held_out_passes(c) for c in checked]) if checked else None,
           "rotation_deg_median": float(np.median([r["rotation_deg"] for r in records])),
           "position_mm_median": float(np.median([r["position_mm"] for r in records]))}
    return {k: float(v) if isinstance(v, np.floating) else v for k, v in out.items()}


def handeye_auto(problems: int = 30, k_list=AUTO_K, mounts=MOUNTS, kinds=KINDS, seed: int = 0) -> dict:
    """The study's numbers (module docstring): one row per kind of robot error, mount and K."""
    rows = []
    for K in k_list:
        for kind in kinds:
            for mount in mounts:
                records = [solve(seed + i, K, mount, kind) for i in range(problems)]
                rows.append({"kind": kind, "mount": mount, "stations": K, **summary(records), "records": records})
    return {"study": NAME, "problems": problems, "k_list": list(k_list), "seed": seed, "noise_px": NOISE_PX,
            "independent": list(INDEPENDENT), "kinematic": KINEMATIC.to_dict(), "rows": rows}


def handeye_auto_table(data: dict) -> str:
    """Markdown: per kind, mount and K, the share of MAP picks now and by the 747ed92 rule."""
    lines = [f"{data['problems']} cells per row, {data['noise_px']} px; share of the cells where auto kept the MAP "
             "(right on independent errors, wrong on kinematic ones); the checks' shares of cells where each set "
             "the MAP aside", "",
             "| robot errors | mount | K | MAP kept | MAP kept by the 747ed92 rule | structure | disagreement | "
             "held-out px | rotation deg median | position mm median |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        f = [("" if r[k] is None else f"{r[k]:.2f}") for k in ("structure", "disagreement", "loo")]
        lines.append(f"| {r['kind']} | {r['mount']} | {r['stations']} | {r['estimated']:.2f} | "
                     f"{r['estimated_747ed92']:.2f} | {' | '.join(f)} | {r['rotation_deg_median']:.4f} | "
                     f"{r['position_mm_median']:.3f} |")
    return "\n".join(lines)


def add_parser(sub) -> None:
    sp = add_study(sub, NAME, __doc__)
    sp.add_argument("--problems", type=positive_int, default=30, metavar="N", help="cells per row (default 30)")
    sp.add_argument("--k-list", type=int_list, default=list(AUTO_K), metavar="K1,K2,...",
                    help=f"numbers of stations (default {','.join(map(str, AUTO_K))})")
    sp.add_argument("--mounts", default=",".join(MOUNTS), metavar="LIST", help="eye-in-hand and/or eye-to-hand")
    sp.add_argument("--kinds", default=",".join(KINDS), metavar="LIST", help="independent and/or kinematic")
    sp.add_argument("--records", action="store_true", help="include every cell's checks in the JSON")
    add_seed(sp, "first seed (default 0)")
    add_json(sp)


def run(args) -> int:
    mounts = [m.strip() for m in args.mounts.split(",") if m.strip()]
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    if not mounts or any(m not in MOUNTS for m in mounts):
        fail(f"--mounts must name {' and/or '.join(MOUNTS)}, got {args.mounts!r}")
    if not kinds or any(k not in KINDS for k in kinds):
        fail(f"--kinds must name {' and/or '.join(KINDS)}, got {args.kinds!r}")
    if min(args.k_list) < 4:
        fail(f"--k-list: hand-eye with the mask pose unknown needs at least 4 stations, got {min(args.k_list)}")
    data = handeye_auto(args.problems, args.k_list, mounts, kinds, args.seed)
    print_table(handeye_auto_table(data), args)
    if not args.records:
        for row in data["rows"]:
            row.pop("records")
    emit_json(data, args.json)
    return 0
