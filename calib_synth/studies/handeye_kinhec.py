"""Hand-eye accuracy on KinHEC problems: calib's robot models against OpenCV's and KinHEC's solvers.

Problems from the KinHEC benchmark generator (PyPI ``kinhec``, the study's optional extra:
``pip install calib[study]``): a real arm's kinematics (UR5e, Panda, iiwa 14 in turn), its
look-at capture session of --stations stations, eye-in-hand (a 9x6 25 mm checkerboard on the
table) and eye-to-hand (KinHEC's 3x3 30 mm flange marker seen by a fixed camera 0.8-1.6 m
away). The pixels are rebuilt from KinHEC's true camera_from_mask poses with its camera's
matrix, plus Gaussian noise of 0.1-0.25 px (drawn per problem); the robot reports its poses
with one of two kinds of error:

- ``independent``: KinHEC's se3_gaussian robot noise, independent per station (0.0002 rad,
  0.1 mm per axis: its r1 level);
- ``kinematic``: KinHEC's dh_error (every DH length 0.3 mm, every angle 0.03 deg off the
  nominal model the robot reports with) plus 2e-5 rad of encoder noise: smooth, systematic
  errors along the joint space.

That is the ``noise`` track (KinHEC's name); --tracks adds KinHEC's other tracks that apply to
a pixel-based method, each at its own level of KinHEC's (independent robot noise, se3_gaussian):

- ``motion``: motion degeneracy, KinHEC's cartesian_cone family on its free 6-DOF robot: every
  rotation 3-8 deg about an axis within a cone of 2 deg half-angle (small rotations, near-parallel
  axes), positions within 0.15 m; its r2 robot noise (0.0005 rad, 0.3 mm);
- ``outliers``: KinHEC's gross outliers on 10% of the stations (the view's pose off by a
  twist of 0.3 rad and 0.1 m σ): those stations' pixels are rebuilt from the wrong pose, so their
  image does not agree with the robot pose (a pose recorded at the wrong time, a wrong detection);
  its r2 robot noise;
- ``pnp``: 1 px pixel noise (the upper level of KinHEC's pnp track), its r1 robot noise.

Every method sees the same pixels and robot poses: calib's default (robot_model "auto"), each
robot model ("exact", "estimated"), OpenCV's five cv2.calibrateHandEye and two
cv2.calibrateRobotWorldHandEye methods and KinHEC's reference solvers (its five AX = XB and two
AX = YB methods), all three from per-station cv2.solvePnP with the true matrix (calib gets f
fixed at the truth too). The error is that of the hand-eye transform (flange_from_camera,
or world_from_camera eye-to-hand) against KinHEC's truth: median and 90th percentile of the
rotation angle (deg) and the position distance (mm), and the median time per problem (calib:
the whole calibrate_hand_eye with its validation; the others: their solver, given the
solvePnP poses, whose time is a row of its own).
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calib.camera import Camera
from calib.errors import CalibrationError, DegenerateConfigurationError
from calib.handeye import HAND_EYE_METHODS, ROBOT_WORLD_METHODS, calibrate_hand_eye, quiet_opencv
from calib.transforms import invert_transform, make_transform, rotation_angle_deg
from calib_synth.studies._common import add_json, add_seed, add_study, emit_json, fail, positive_int, print_table

NAME = "handeye-kinhec"

ROBOTS = ("ur5e", "panda", "iiwa14")
KINDS = ("independent", "kinematic")
#: KinHEC's tracks that a pixel-based method can run (module docstring), the noise track first.
TRACKS = ("noise", "motion", "outliers", "pnp")
MOUNTS = ("eye-in-hand", "eye-to-hand")
CALIB_MODELS = ("auto", "exact", "estimated")
#: KinHEC robot_noise of each kind of robot error.
ROBOT_NOISE = {
    "independent": {"models": ["se3_gaussian"], "rot_std_rad": 0.0002, "trans_std_m": 0.0001},
    "kinematic": {"models": ["dh_error", "joint_gaussian"], "joint_std_rad": 2e-5, "dh_len_std_m": 0.0003,
                  "dh_ang_std_rad": float(np.radians(0.03))},
    "independent-r2": {"models": ["se3_gaussian"], "rot_std_rad": 0.0005, "trans_std_m": 0.0003},
}
#: Per track: the kinds of robot error it runs (ROBOT_NOISE), its KinHEC SequenceConfig settings
#: (robot, family, family_params, outliers) and its pixel noise (px; None: 0.1-0.25 drawn per problem).
TRACK_SETUP = {
    "noise": {"kinds": KINDS},
    "motion": {"kinds": ("independent-r2",), "robot": "free6d", "family": "cartesian_cone",
               "family_params": {"cone_half_angle_deg": 2.0, "rot_angle_deg": [3.0, 8.0], "trans_range_m": 0.15}},
    "outliers": {"kinds": ("independent-r2",), "outliers": {"fraction": 0.1, "model": "gross"}},
    "pnp": {"kinds": ("independent",), "noise_px": 1.0},
}
TARGETS = {"eye-in-hand": "checker_9x6_25mm", "eye-to-hand": "marker_3x3_30mm"}
POSE_COMPONENTS = ("px", "py", "pz", "qw", "qx", "qy", "qz")


def _kinhec():
    try:
        import kinhec
    except ImportError:
        fail("the handeye-kinhec study needs KinHEC: pip install kinhec (or calib[study])")
    return kinhec


def _poses_mm(se3, rows: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms, mm, from KinHEC pose rows (N, 7): position m, quaternion w x y z."""
    T = se3.pq_to_pose(np.atleast_2d(rows))
    T[:, :3, 3] *= 1000.0
    return T


def _table_poses(se3, table, prefix: str) -> np.ndarray:
    return _poses_mm(se3, np.stack([table.column(f"{prefix}_{c}").to_numpy() for c in POSE_COMPONENTS], axis=1))


def kinhec_problem(seed: int, mount: str = "eye-in-hand", kind: str = "independent", n_stations: int = 25,
                   noise_px: float | None = None, robot: str | None = None, track: str = "noise") -> dict:
    """One KinHEC problem of ``track`` (module docstring): ``world_from_flange`` (reported, mm),
    ``views`` ((p_mask (N, 3) mm, uv (N, 2) px) per station), ``camera`` (the true matrix),
    ``hand_eye`` (the true flange_from_camera, or world_from_camera eye-to-hand),
    ``noise_px``, ``robot``, the true flange poses ``world_from_flange_true`` and ``outliers``
    (the stations whose pixels come from KinHEC's outlier pose). Stations where KinHEC finds
    the target out of view, or where an outlier pose puts a mask point behind the camera, are
    dropped."""
    kh = _kinhec()
    from kinhec.camera import CAMERAS
    from kinhec.camera import TARGETS as KH_TARGETS

    setup = TRACK_SETUP[track]
    rng = np.random.default_rng([seed, 24])
    noise_px = float(rng.uniform(0.1, 0.25)) if noise_px is None and setup.get("noise_px") is None else \
        (noise_px if noise_px is not None else setup["noise_px"])
    robot = robot or setup.get("robot") or ROBOTS[seed % len(ROBOTS)]
    rn = {"models": ["none"], "rot_std_rad": 0.0, "trans_std_m": 0.0, "joint_std_rad": 0.0, "dh_len_std_m": 0.0,
          "dh_ang_std_rad": 0.0, "student_t_dof": None, **ROBOT_NOISE[kind]}
    family = setup.get("family", "lookat")
    sid = f"{mount}-{kind}-{seed}" if track == "noise" else f"{track}-{mount}-{kind}-{seed}"
    cfg = kh.SequenceConfig(
        sequence_id=sid, track="calib", level=kind, seed=int(seed), robot=robot,
        configuration=mount.replace("-", "_"), family=family,
        family_params={"n_waypoints": n_stations, **setup.get("family_params", {})},
        sampling={"mode": "stations", "duration_s": 20.0, "camera_rate_hz": 30.0, "robot_rate_hz": None,
                  "sync": "synchronous", "n_stations": n_stations},
        robot_noise=rn, camera_noise={"model": "none", "rot_std_rad": [0.0] * 3, "trans_std_m": [0.0] * 3,
                                      "pixel_std": 0.0, "student_t_dof": None},
        outliers=setup.get("outliers", {"fraction": 0.0, "model": "random_pose"}), target=TARGETS[mount])
    rec = kh.generate_sequence(cfg)
    se3 = kh.se3
    B = _table_poses(se3, rec.robot_table, "base_ee_meas")
    B_true = _table_poses(se3, rec.robot_table, "base_ee_gt")
    C = _table_poses(se3, rec.camera_table, "cam_target_gt")
    seen = rec.camera_table.column("visible").to_numpy(zero_copy_only=False)
    bad = rec.camera_table.column("outlier").to_numpy(zero_copy_only=False)
    cam = CAMERAS[cfg.camera]
    K = np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])
    p = KH_TARGETS[cfg.target].points * 1000.0
    if bad.any():
        C[bad] = _table_poses(se3, rec.camera_table.filter(bad), "cam_target_meas")
    views, keep, outliers = [], [], []
    for k in range(len(C)):
        pc = p @ C[k][:3, :3].T + C[k][:3, 3]
        if not seen[k] or np.any(pc[:, 2] <= 0):
            continue
        uv = (pc[:, :2] / pc[:, 2:]) * [cam.fx, cam.fy] + [cam.cx, cam.cy]
        if bad[k]:
            outliers.append(len(keep))
        keep.append(k)
        views.append((p, uv + rng.normal(0.0, noise_px, uv.shape)))
    m = rec.manifest
    X, Y = (_poses_mm(se3, np.array([m[f"{w}_{c}"] for c in POSE_COMPONENTS]))[0] for w in "XY")
    return {"world_from_flange": list(B[keep]), "world_from_flange_true": list(B_true[keep]), "views": views,
            "camera": Camera.from_camera_matrix(K), "matrix": K, "noise_px": noise_px, "robot": robot,
            "hand_eye": X if mount == "eye-in-hand" else Y, "eye_in_hand": mount == "eye-in-hand",
            "outliers": outliers}


def pose_error(T: np.ndarray, T_true: np.ndarray) -> tuple:
    return rotation_angle_deg(T[:3, :3], T_true[:3, :3]), float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))


def _chain(prob: dict) -> tuple:
    """The chain's A_k (flange_from_world eye-in-hand, world_from_flange eye-to-hand) and the solvePnP
    camera_from_mask of every station, and the solvePnP time (s)."""
    t0 = time.perf_counter()
    C = []
    for p, uv in prob["views"]:
        _, rvec, tvec = cv2.solvePnP(p, uv, prob["matrix"], None, flags=cv2.SOLVEPNP_ITERATIVE)
        C.append(make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel()))
    dt = time.perf_counter() - t0
    A = [invert_transform(B) if prob["eye_in_hand"] else B for B in prob["world_from_flange"]]
    return A, C, dt


def _timed(fn) -> tuple:
    t0 = time.perf_counter()
    try:
        out = fn()
    except (cv2.error, ValueError, np.linalg.LinAlgError, CalibrationError):
        out = None
    return out, time.perf_counter() - t0


def opencv_methods(A: list, C: list) -> dict:
    """{"cv2.NAME": (hand-eye transform or None, seconds)}: A = inv(X) A_k Y, the chain of calib."""
    Rg = [a[:3, :3].T for a in A]
    tg = [(-a[:3, :3].T @ a[:3, 3]).reshape(3, 1) for a in A]
    Rc, tc = [c[:3, :3] for c in C], [c[:3, 3].reshape(3, 1) for c in C]
    Rb, tb = [a[:3, :3] for a in A], [a[:3, 3].reshape(3, 1) for a in A]
    out = {}
    for name, flag in HAND_EYE_METHODS.items():
        def run(flag=flag):
            with quiet_opencv():
                R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=flag)
            return make_transform(R, t.ravel())
        out["cv2." + name] = _timed(run)
    for name, flag in ROBOT_WORLD_METHODS.items():
        def run(flag=flag):
            with quiet_opencv():
                _, _, R, t = cv2.calibrateRobotWorldHandEye(Rc, tc, Rb, tb, method=flag)
            return invert_transform(make_transform(R, t.ravel()))
        out["cv2." + name] = _timed(run)
    return out


def mean_pose(Ts: list) -> np.ndarray:
    U, _, Vt = np.linalg.svd(sum(T[:3, :3] for T in Ts))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_transform(R, np.mean([T[:3, 3] for T in Ts], axis=0))


def kinhec_methods(prob: dict, C: list) -> dict:
    """{"kinhec.NAME": (hand-eye transform or None, seconds)} of KinHEC's reference solvers, on its
    own conventions (A_i = base_from_flange, B_i = mask_from_camera eye-in-hand, camera_from_mask
    eye-to-hand; AX = XB on consecutive stations). Eye-to-hand their X is flange_from_mask: the
    camera pose is then the mean of A_i X B_i⁻¹ over the stations."""
    from kinhec import se3, solvers

    def to_m(Ts):
        T = np.array(Ts)
        T[:, :3, 3] /= 1000.0
        return T

    Aa = to_m(prob["world_from_flange"])
    Ba = to_m([invert_transform(c) if prob["eye_in_hand"] else c for c in C])
    pairs = np.c_[np.arange(len(Aa) - 1), np.arange(1, len(Aa))]
    Ar, Br = se3.relative_motions(Aa, pairs), se3.relative_motions(Ba, pairs)

    def to_mm(T):
        T = T.copy()
        T[:3, 3] *= 1000.0
        return T

    def hand_eye(X, Y=None):
        if prob["eye_in_hand"]:
            return to_mm(X)
        return to_mm(Y if Y is not None else mean_pose([a @ X @ se3.inverse(b) for a, b in zip(Aa, Ba)]))

    out = {}
    for name, fn in solvers.AXXB_SOLVERS.items():
        out["kinhec." + name] = _timed(lambda fn=fn: hand_eye(fn(Ar, Br)))
    for name, fn in solvers.AXYB_SOLVERS.items():
        out["kinhec." + name] = _timed(lambda fn=fn: hand_eye(*fn(Aa, Ba)))
    return out


def calib_methods(prob: dict) -> tuple:
    """{"calib MODEL": (hand-eye transform or None, seconds)} and the model "auto" used ("refused
    (degenerate)" when calib stops on degenerate motion with its explanation, "failed" otherwise)."""
    out, used = {}, None
    for model in CALIB_MODELS:
        refused = []

        def run(model=model, refused=refused):
            try:
                return calibrate_hand_eye(prob["world_from_flange"], prob["views"], prob["camera"], fix_focal=True,
                                          eye_to_hand=not prob["eye_in_hand"], robot_model=model)
            except DegenerateConfigurationError:
                refused.append(model)
                raise
        r, dt = _timed(run)
        out[f"calib {model}" + (" (default)" if model == "auto" else "")] = (None if r is None else r.hand_eye, dt)
        if model == "auto":
            used = r.robot_model if r is not None else "refused (degenerate)" if refused else "failed"
    return out, used


def is_pose(T) -> bool:
    """A finite rigid transform (a solver that fails on degenerate motion may return a reflection)."""
    return T is not None and bool(np.all(np.isfinite(T))) and np.linalg.det(T[:3, :3]) > 0.5


def solve_problem(prob: dict) -> dict:
    """Every method's (rotation deg, position mm, seconds) on one problem, or None where it failed
    (no finite rotation)."""
    A, C, t_pnp = _chain(prob)
    calib_rows, used = calib_methods(prob)
    rows = {**calib_rows, **opencv_methods(A, C), **kinhec_methods(prob, C)}
    out = {name: (*pose_error(T, prob["hand_eye"]), dt) if is_pose(T) else None for name, (T, dt) in rows.items()}
    return {"errors": out, "solvepnp_s": t_pnp, "auto_used": used, "noise_px": prob["noise_px"],
            "robot": prob["robot"], "n_stations": len(prob["views"])}


def _summary(records: list) -> dict:
    names = list(records[0]["errors"])
    out = {}
    for name in names:
        v = np.array([r["errors"][name] for r in records if r["errors"][name] is not None])
        if not len(v):
            out[name] = {"failed": len(records)}
            continue
        q = {"rotation_deg": v[:, 0], "position_mm": v[:, 1]}
        out[name] = {**{f"{k}_{s}": float(f(a)) for k, a in q.items()
                        for s, f in (("median", np.median), ("p90", lambda a: np.percentile(a, 90)))},
                     "time_s_median": float(np.median(v[:, 2])), "failed": len(records) - len(v)}
    out["solvePnP (every station)"] = {"time_s_median": float(np.median([r["solvepnp_s"] for r in records]))}
    used = [str(r["auto_used"]) for r in records]
    return {"methods": out, "auto_used": {k: used.count(k) for k in sorted(set(map(str, used)))}}


def goals(cells: dict, tracks: dict | None = None) -> list:
    """The default's median rotation and position error against the best OpenCV method's: on
    independent robot errors eye-in-hand, and on both kinds eye-to-hand (the noise track: the
    stated goals; ``tracks`` maps a cell to its track, default all "noise"; on another track's
    cells the same comparison, ``"goal": False``). (Eye-in-hand with kinematic errors the
    default keeps the robot-exact estimate, which converges to the best transform for the poses
    the robot reports, not to the true one that this study measures.)"""
    out = []
    for key, cell in cells.items():
        if key == "eye-in-hand, kinematic":
            continue
        m = cell["methods"]
        d = m.get("calib auto (default)", {})
        cv = {k: v for k, v in m.items() if k.startswith("cv2.") and "rotation_deg_median" in v}
        if "rotation_deg_median" not in d or not cv:
            continue
        stated = (tracks or {}).get(key, "noise") == "noise"
        # calib's median is over the problems it solved (it refuses degenerate motion), OpenCV's over all
        solved = "" if not d.get("failed") else f" (default: over the {cell['problems'] - d['failed']} of " \
            f"{cell['problems']} problems it solved)"
        for q in ("rotation_deg_median", "position_mm_median"):
            best = min(v[q] for v in cv.values())
            out.append({"goal": f"{key}: default {q.replace('_median', '')} median <= best OpenCV's{solved}",
                        "value": [d[q], best], "met": d[q] <= best, "stated": stated})
    return out


def track_cells(mounts=MOUNTS, kinds=KINDS, tracks=("noise",)) -> list:
    """(cell name, track, kind of robot error) of every cell: the noise track per mount and
    kind ("eye-in-hand, independent"), every other track per mount ("eye-to-hand, outliers")."""
    out = []
    for track in tracks:
        for mount in mounts:
            if track == "noise":
                out += [(f"{mount}, {kind}", track, kind) for kind in kinds]
            else:
                out.append((f"{mount}, {track}", track, TRACK_SETUP[track]["kinds"][0]))
    return out


def handeye_kinhec(problems: int = 12, stations: int = 25, seed: int = 0, mounts=MOUNTS, kinds=KINDS,
                   tracks=("noise",)) -> dict:
    """The study's numbers (module docstring): per track, mount and kind of robot error,
    ``problems`` KinHEC problems of ``stations`` stations (seeds ``seed`` ...)."""
    cells, of_track = {}, {}
    for key, track, kind in track_cells(mounts, kinds, tracks):
        mount = key.split(",")[0]
        records, skipped = [], 0
        for i in range(problems):
            try:
                prob = kinhec_problem(seed + i, mount, kind, stations, track=track)
            except Exception:  # KinHEC's own generator found no feasible session for this seed
                skipped += 1
                continue
            records.append({**solve_problem(prob), "outliers": len(prob["outliers"])})
        summary = _summary(records) if records else {"methods": {}, "auto_used": {}}
        cells[key] = {**summary, "track": track, "kind": kind, "problems": len(records), "skipped": skipped,
                      "records": records}
        of_track[key] = track
    return {"study": NAME, "problems": problems, "stations": stations, "seed": seed, "tracks": list(tracks),
            "robot_noise": ROBOT_NOISE, "track_setup": TRACK_SETUP, "targets": TARGETS, "cells": cells,
            "goals": goals(cells, of_track)}


def handeye_kinhec_table(data: dict) -> str:
    """Markdown: one table per mount and kind of robot error."""
    lines = []
    for key, cell in data["cells"].items():
        lines += [f"### {key} ({cell['problems']} problems, {data['stations']} stations; calib auto chose "
                  + ", ".join(f"{k} {n}" for k, n in cell["auto_used"].items()) + ")", "",
                  "| method | rotation deg median | p90 | position mm median | p90 | time ms | failed |",
                  "|---|---|---|---|---|---|---|"]
        for name, v in cell["methods"].items():
            if "rotation_deg_median" not in v:
                lines.append(f"| {name} | | | | | {1000 * v['time_s_median']:.3g} | {v.get('failed', '')} |"
                             if "time_s_median" in v else f"| {name} | | | | | | {v['failed']} |")
                continue
            lines.append(f"| {name} | {v['rotation_deg_median']:.4f} | {v['rotation_deg_p90']:.4f} | "
                         f"{v['position_mm_median']:.3f} | {v['position_mm_p90']:.3f} | "
                         f"{1000 * v['time_s_median']:.3g} | {v['failed']} |")
        lines.append("")
    for g in data["goals"]:
        verdict = ("met" if g["met"] else "NOT met") if g.get("stated", True) else \
            ("so" if g["met"] else "not so") + ", no stated goal"
        lines.append(f"- {g['goal']}: {g['value'][0]:.4g} against {g['value'][1]:.4g} ({verdict})")
    return "\n".join(lines)


def run(args) -> int:
    tracks = [t.strip() for t in args.tracks.split(",") if t.strip()]
    if not tracks or any(t not in TRACKS for t in tracks):
        fail(f"--tracks must name some of {', '.join(TRACKS)}, got {args.tracks!r}")
    data = handeye_kinhec(args.problems, args.stations, args.seed, tracks=tracks)
    print_table(handeye_kinhec_table(data), args)
    if not args.records:
        for cell in data["cells"].values():
            cell.pop("records")
    emit_json(data, args.json)
    return 0


def add_parser(sub) -> None:
    hk = add_study(sub, NAME, __doc__)
    hk.add_argument("--problems", type=positive_int, default=12, metavar="N",
                    help="problems per mount and kind of robot error (default 12)")
    hk.add_argument("--stations", type=positive_int, default=25, metavar="K", help="stations per problem (default 25)")
    hk.add_argument("--tracks", default=",".join(TRACKS), metavar="LIST",
                    help=f"KinHEC tracks, among {', '.join(TRACKS)} (default all)")
    add_seed(hk, "first KinHEC seed (default 0)")
    hk.add_argument("--records", action="store_true", help="include every problem's errors in the JSON")
    add_json(hk)
