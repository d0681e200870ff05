"""Starting values of the joint hand-eye fit.

- **Paper mode** (the mask pose known, paper 2): each station's camera pose gives eq 18,
  ``flange_from_camera = inv(world_from_flange) @ world_from_camera``; stations whose flange
  rotations agree differ by a pure translation and are stacked into one virtual target
  (Cartesian mode, :func:`cartesian_groups`); the SE(3) mean of the estimates is the start.
- **Mask pose unknown**: every method of cv2.calibrateHandEye and
  cv2.calibrateRobotWorldHandEye (:data:`HAND_EYE_METHODS`, :data:`ROBOT_WORLD_METHODS`);
  the candidate with the smallest pixel RMS wins. This needs rotations about two
  non-parallel axes (:func:`rotation_diversity`).
"""

from __future__ import annotations

from contextlib import contextmanager

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..camera import Camera
from ..camera.points import rms_px
from ..errors import CalibrationError, DegenerateConfigurationError
from ..extrinsics.solve import solve_extrinsics
from ..transforms import (
    apply_transform,
    invert_transform,
    make_transform,
    mean_transform,
)
from .model import Station

HAND_EYE_METHODS = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK,
                    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD, "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
                    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
#: OpenCV's AX = ZB (robot-world) solvers.
ROBOT_WORLD_METHODS = {"SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}

#: Flange rotations closer than this (deg) count as equal: such stations differ by a pure translation.
CARTESIAN_TOL_DEG = 0.1
#: With the mask pose unknown, relative rotations below this angle (deg) carry no information.
MIN_MOTION_DEG = 2.0
#: Two rotation axes closer than this angle (deg) count as parallel.
MIN_AXIS_ANGLE_DEG = 5.0
#: OpenCV's solvers start from at most this many stations, spread in rotation
#: (:func:`spread_stations`); the joint fit then refines on all of them.
START_STATIONS = 30


@contextmanager
def quiet_opencv():
    """Silence OpenCV's own log lines (calibrateHandEye prints "[ERROR...] Not enough informative
    motions" on stderr); calib reports failures itself, in one line."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def cartesian_groups(stations: list, tol_deg: float) -> list:
    """Indices of stations whose flange rotations agree to ``tol_deg``, in groups of two or more.

    Each station in turn joins the first group (in order of creation) whose first station's
    flange rotation is within ``tol_deg`` of its own, or starts a new group. The angles to the
    groups' first stations are computed in one batch per station.
    """
    if not stations:
        return []
    R = np.array([s.B[:3, :3] for s in stations])
    groups, leaders = [], np.empty((0, 3, 3))
    for k in range(len(R)):
        if len(leaders):
            # the angle of R_k R_gᵀ for every group's first station g, as rotation_angle_deg
            angles = np.degrees(Rotation.from_matrix(R[k] @ leaders.transpose(0, 2, 1)).magnitude())
            hit = np.flatnonzero(angles < tol_deg)
            if len(hit):
                groups[hit[0]].append(k)
                continue
        groups.append([k])
        leaders = np.concatenate([leaders, R[k][None]])
    return [g for g in groups if len(g) >= 2]


def _world_points(s: Station, Y: np.ndarray, eye_in_hand: bool) -> np.ndarray:
    """Mask points of a station in the world (eye-in-hand: Y = world_from_mask) or in the
    flange-independent world of a fixed camera (eye-to-hand: B_k @ Y, Y = flange_from_mask)."""
    return apply_transform(Y if eye_in_hand else s.B @ Y, s.p_mask)


def known_mask_start(stations, camera, Y, eye_in_hand, groups, fix_focal, warnings):
    """Paper mode: X by eq 18 per station, or from stacked virtual targets; their SE(3) mean."""
    estimates, used, auto_sx = [], [], False
    if eye_in_hand:
        targets = [(g, np.concatenate([_world_points(stations[k], Y, True) - (stations[k].B[:3, 3] -
                                                                               stations[g[0]].B[:3, 3]) for k in g]))
                   for g in groups]
    else:  # the fixed camera sees the mask points of every station in the world: one target
        targets = [(list(range(len(stations))), np.concatenate([_world_points(s, Y, False) for s in stations]))]
    stacked = []
    for g, p in targets:
        what = ("Cartesian group " if eye_in_hand else "stations ") + ", ".join(stations[k].name for k in g)
        try:
            r = solve_extrinsics(p, np.concatenate([stations[k].uv for k in g]), camera, method="refined",
                                 fix_focal=fix_focal)
        except CalibrationError as exc:
            warnings.append(f"{what}: {exc}")
            continue
        stacked.append((g, r))
        auto_sx |= r.system == "general"
        # eq 18 for the group's first station: its camera pose is that of the virtual target
        estimates.append(stations[g[0]].A @ r.world_from_camera if eye_in_hand else r.world_from_camera)
    if stacked:
        camera = max(stacked, key=lambda gr: len(gr[0]))[1].camera
        used = [g for g, _ in stacked if len(g) >= 2]
    # with f from a stacked target, the stations' own poses use it; else they solve their own f
    camera = single_view_poses(stations, camera, fix_focal or bool(stacked), warnings)
    per = {k: s.A @ Y @ invert_transform(s.camera_from_mask)
           for k, s in enumerate(stations) if s.camera_from_mask is not None}
    grouped = {k for g, _ in stacked for k in g}
    estimates += [X for k, X in per.items() if k not in grouped]
    if not estimates:
        raise DegenerateConfigurationError("no station gave a camera pose: " + "; ".join(warnings))
    X0, _ = mean_transform(estimates)
    spread = mean_transform(list(per.values()))[1] if per else None
    return X0, camera, {"transform": X0, "spread": spread}, used, auto_sx


def single_view_poses(stations, camera, fix_focal, warnings) -> Camera:
    """camera_from_mask of each station from its own view (paper 2's per-station solve).

    With f free each station solves its own f, and the median is returned as the common
    start; a station that cannot (a mask parallel to the image plane determines no f)
    is solved again with f fixed at that median.
    """
    retry, f = [], []
    for s in stations:
        try:
            r = solve_extrinsics(s.p_mask, s.uv, camera, method="refined", fix_focal=fix_focal)
            s.camera_from_mask = r.camera_from_world
            s.single_view_camera = r.camera if fix_focal else None
            f.append(r.focal_length)
        except CalibrationError:
            s.camera_from_mask = s.single_view_camera = None
            retry.append(s)
    if not fix_focal:
        if f:
            camera = camera.replace(focal_mm=float(np.median(f)))
        elif camera.focal_mm is None:
            raise DegenerateConfigurationError("no station determines the focal length on its own: tilt the mask "
                                               "in some views, or give focal_mm")
    for s in retry:
        try:
            r = solve_extrinsics(s.p_mask, s.uv, camera, method="refined", fix_focal=True)
            s.camera_from_mask, s.single_view_camera = r.camera_from_world, r.camera
        except CalibrationError as exc:
            warnings.append(f"station {s.name}: no single-view pose ({exc})")
    return camera


def rotation_diversity(A_list: list) -> tuple[int, float]:
    """How many independent rotation axes the relative motions of the stations span.

    Parameters
    ----------
    A_list : list of ndarray (4, 4)
        The stations' A_k (module docstring).

    Returns
    -------
    n_axes : int
        0, 1 or 2+ (reported as 2): the rank of the set of rotation axes of the relative
        motions ``inv(A_0) A_k`` that turn by more than MIN_MOTION_DEG.
    max_angle_deg : float
        The largest relative rotation.
    """
    R = np.array([A[:3, :3] for A in A_list]).reshape(-1, 3, 3)
    i, j = np.triu_indices(len(R), 1)  # every pair i < j, in the order of a double loop
    if not len(i):
        return 0, 0.0
    rv = Rotation.from_matrix(R[i].transpose(0, 2, 1) @ R[j]).as_rotvec()
    a = np.degrees(np.linalg.norm(rv, axis=1))
    max_angle = float(a.max())
    moving = a > MIN_MOTION_DEG
    if not moving.any():
        return 0, max_angle
    axes = rv[moving] / np.linalg.norm(rv[moving], axis=1)[:, None]
    sv = np.linalg.svd(axes, compute_uv=False)
    return (2 if len(sv) > 1 and sv[1] / sv[0] > np.sin(np.radians(MIN_AXIS_ANGLE_DEG)) else 1), max_angle


def spread_stations(A_list: list, n: int) -> list:
    """Indices of at most ``n`` stations spread in rotation (farthest-point order).

    Station 0 first, then each time the station whose rotation is farthest from all those
    chosen so far (the angle of ``R_iᵀ R_j``, via the trace; ties to the lowest index), so the
    result is deterministic. All stations, in order, when there are at most ``n``.

    Parameters
    ----------
    A_list : list of ndarray (4, 4)
        The stations' A_k (module docstring).
    n : int

    Returns
    -------
    list of int
        Sorted station indices.
    """
    K = len(A_list)
    if K <= n:
        return list(range(K))
    R = np.array([A[:3, :3] for A in A_list]).reshape(K, 9)
    # cos of the angle between rotations i and j is (tr(R_iᵀ R_j) − 1) / 2, tr(R_iᵀ R_j) = Σ R_i ⊙ R_j
    chosen = [0]
    nearest = R @ R[0]  # the largest trace to a chosen station: the smallest angle
    nearest[0] = np.inf
    for _ in range(n - 1):
        k = int(np.argmin(nearest))
        chosen.append(k)
        nearest = np.maximum(nearest, R @ R[k])
        nearest[chosen] = np.inf
    return sorted(chosen)


def chain_rms_px(sensor, X: np.ndarray, Y: np.ndarray, stations) -> float:
    """Pixel RMS over all stations of the chain ``camera_from_mask_k = inv(X) A_k Y``, as
    :func:`calib.handeye.model.station_residuals` of every station gives it, in one projection.

    Parameters
    ----------
    sensor : CameraSensor or RigCameras
        The chain's sensor (:mod:`calib.handeye.sensor`): the chain gives its sensor_from_mask.
    X, Y : ndarray (4, 4)
        The hand-eye transform and the mask pose (module docstring), mm.
    stations : list of Station
    """
    chain = invert_transform(X) @ np.array([s.A for s in stations]) @ Y      # (K, 4, 4) camera_from_mask
    counts = [len(s.p_mask) for s in stations]
    T = np.repeat(chain, counts, axis=0)                                      # (N, 4, 4), a pose per point
    p = np.concatenate([s.p_mask for s in stations])
    p_cam = np.einsum("nij,nj->ni", T[:, :3, :3], p) + T[:, :3, 3]
    return rms_px(sensor.points_residuals(p_cam, np.concatenate([s.uv for s in stations]), stations))


def unknown_mask_start(stations, sensor, warnings):
    """X from OpenCV's hand-eye solvers (best pixel RMS of the chain through ``sensor``,
    :mod:`calib.handeye.sensor`), Y by the SE(3) mean.

    The solvers see at most START_STATIONS stations, spread in rotation
    (:func:`spread_stations`); Y and the pixel RMS that ranks their answers use all.
    """
    good = [s for s in stations if s.camera_from_mask is not None]
    if len(good) < 3:
        raise DegenerateConfigurationError(
            f"{len(good)} station(s) with a camera pose: with the mask pose unknown, hand-eye calibration needs at "
            "least 3 stations, turned about 2 non-parallel axes")
    n_axes, max_angle = rotation_diversity([s.A for s in good])
    if n_axes < 2:
        what = ("the flange never turns (pure translations)" if n_axes == 0 else
                "the flange turns about one axis only")
        raise DegenerateConfigurationError(
            f"{what} (largest relative rotation {max_angle:.2f}°): with the mask pose unknown the hand-eye "
            f"transform needs rotations of over {MIN_MOTION_DEG:g}° about 2 non-parallel axes; add tilted stations, "
            "or give the mask pose (world_from_mask) to use the paper's Cartesian mode", rank=n_axes)
    sub = [good[k] for k in spread_stations([s.A for s in good], START_STATIONS)]
    Rg = [s.A[:3, :3].T for s in sub]          # "gripper2base" of OpenCV: inv(A)
    tg = [(-s.A[:3, :3].T @ s.A[:3, 3]).reshape(3, 1) for s in sub]
    Rc = [s.camera_from_mask[:3, :3] for s in sub]
    tc = [s.camera_from_mask[:3, 3].reshape(3, 1) for s in sub]
    candidates, results = {}, []
    for name, flag in HAND_EYE_METHODS.items():
        try:
            with quiet_opencv():
                R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=flag)
            results.append(("cv2." + name, make_transform(R, t.ravel())))
        except cv2.error as exc:
            candidates["cv2." + name] = f"failed: {str(exc).strip().splitlines()[-1]}"
    Rb = [s.A[:3, :3] for s in sub]
    tb = [s.A[:3, 3].reshape(3, 1) for s in sub]
    for name, flag in ROBOT_WORLD_METHODS.items():
        try:
            with quiet_opencv():
                _, _, R, t = cv2.calibrateRobotWorldHandEye(Rc, tc, Rb, tb, method=flag)
            results.append(("cv2." + name, invert_transform(make_transform(R, t.ravel()))))
        except cv2.error as exc:
            candidates["cv2." + name] = f"failed: {str(exc).strip().splitlines()[-1]}"
    best = None
    for name, X in results:
        if not np.all(np.isfinite(X)) or abs(np.linalg.det(X[:3, :3]) - 1) > 1e-3:
            candidates[name] = "failed: returned NaN or not a rotation"
            continue
        Y, _ = mean_transform([invert_transform(s.A) @ X @ s.camera_from_mask for s in good])
        rms = chain_rms_px(sensor, X, Y, stations)
        candidates[name] = rms
        if best is None or rms < best[0]:
            best = (rms, name, X, Y)
    if best is None:
        raise DegenerateConfigurationError("every OpenCV hand-eye initialiser failed: " +
                                           "; ".join(f"{k}: {v}" for k, v in candidates.items()))
    return best[2], best[3], candidates, best[1]
