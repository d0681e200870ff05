"""The start of a rig calibration: every view's pose alone, then the cameras chained through a
spanning tree of shared placements (as OpenCV's ``calibrateMultiview`` starts), and every
placement placed by the first camera of the tree that sees it.

1. Each view's camera_from_board by the single-view solver (:func:`calib.extrinsics.solve_pose`,
   the camera's intrinsics held).
2. The cameras are the nodes of a graph whose edges are the placements two cameras share; the
   tree is the maximum spanning tree of it (Prim's, edges weighed by the number of shared
   placements), grown from the reference camera. A camera that shares no placement, or cameras
   in two groups that share none, leave the rig undetermined: an error names them.
3. Along each edge (parent p, child c), camera_c_from_camera_p is the mean on SE(3)
   (:func:`calib.transforms.mean_transform`) of ``camera_c_from_board_k · board_k_from_camera_p``
   over the placements k they share.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import CalibrationError, DegenerateConfigurationError
from ..extrinsics import solve_pose
from ..targets.views import named
from ..transforms import (
    invert_transform,
    make_transform,
    matrix_from_rvec,
    mean_transform,
    nearest_rotation,
    rvec_from_matrix,
)
from .model import camera_model

__all__ = ["view_poses", "spanning_tree", "start_rig", "check_connected"]


def view_poses(cameras: list, observations: list) -> list:
    """camera_from_board (4, 4), mm, of every observation alone: OpenCV's PnP for an
    OpenCV-model camera (``cv2.solvePnP``, IPPE for a planar target, SQPnP otherwise, refined by
    0.05 ms a view: the joint fit refines it), else calib's single-view solver
    (:func:`calib.extrinsics.solve_pose`, f held).

    Raises
    ------
    CalibrationError
        A view the solver cannot solve, named by the view.
    """
    out = []
    for o in observations:
        camera = cameras[o.camera]
        pose = _opencv_pnp(o, camera) if camera_model(camera) == "opencv" else None
        if pose is None:
            try:
                pose = solve_pose(o.p_board_mm, o.uv_px, camera, fix_focal=True).camera_from_world
            except CalibrationError as exc:
                raise named(exc, o.name) from None
        out.append(pose)
    return out


def _opencv_pnp(o, camera) -> np.ndarray | None:
    """camera_from_board by ``cv2.solvePnP``, or None where OpenCV
    fails (the single-view solver then says why)."""
    K, dist = camera.camera_matrix(), np.asarray(camera.dist_coeffs if camera.dist_coeffs is not None else (), float)
    p, uv = np.ascontiguousarray(o.p_board_mm, float), np.ascontiguousarray(o.uv_px, float)
    planar = len(p) >= 4 and np.ptp(p[:, 2]) == 0.0
    if len(p) < (4 if planar else 6):
        return None
    try:
        ok, r, t = cv2.solvePnP(p, uv, K, dist, flags=cv2.SOLVEPNP_IPPE if planar else cv2.SOLVEPNP_SQPNP)
        if not ok:
            return None
    except cv2.error:
        return None
    if not (np.isfinite(r).all() and np.isfinite(t).all()) or t[2, 0] <= 0:
        return None
    return make_transform(cv2.Rodrigues(r)[0], t.ravel())


def _shared(observations: list, n_cameras: int) -> list:
    """Placements seen by each camera: a list of sets."""
    seen = [set() for _ in range(n_cameras)]
    for o in observations:
        seen[o.camera].add(o.placement)
    return seen


def check_connected(observations: list, names: list) -> None:
    """Raise when a camera shares no placement with another, or the cameras form groups that share none.

    Raises
    ------
    DegenerateConfigurationError
        Naming the camera, or the groups.
    """
    seen = _shared(observations, len(names))
    for c, s in enumerate(seen):
        if not any(s & t for d, t in enumerate(seen) if d != c):
            raise DegenerateConfigurationError(
                f"camera {names[c]}: none of its {len(s)} views shares a placement with another camera's, so its "
                f"pose in the rig is undetermined; add views of the target that it sees with another camera")
    groups, left = [], set(range(len(names)))
    while left:
        group, todo = set(), [min(left)]
        while todo:
            c = todo.pop()
            if c not in group:
                group.add(c)
                todo += [d for d in left if seen[c] & seen[d] and d not in group]
        groups.append(sorted(group))
        left -= group
    if len(groups) > 1:
        text = " and ".join("{" + ", ".join(names[c] for c in g) + "}" for g in groups)
        raise DegenerateConfigurationError(
            f"the cameras form {len(groups)} groups that share no placement: {text}; their relative pose is "
            f"undetermined: add views of the target that cameras of both groups see")


def spanning_tree(observations: list, n_cameras: int, reference: int) -> list:
    """The maximum spanning tree of shared placements from the reference: (parent, child, shared) edges
    in the order they are grown (:func:`check_connected` first)."""
    seen = _shared(observations, n_cameras)
    tree, inside = [], {reference}
    while len(inside) < n_cameras:
        best = max((len(seen[p] & seen[c]), -p, -c) for p in inside for c in range(n_cameras) if c not in inside)
        p, c = -best[1], -best[2]
        tree.append((p, c, sorted(seen[p] & seen[c])))
        inside.add(c)
    return tree


def start_rig(cameras: list, observations: list, n_placements: int, reference: int) -> tuple:
    """The start camera_c_from_rig (list of (4, 4)) and rig_from_board_k ((K, 6): rvec, tvec).

    Returns
    -------
    camera_from_rig : list of ndarray (4, 4)
    placements : ndarray (K, 6)
    order : list of int
        The cameras in the order the tree reached them (the reference first).
    outliers : list of (parent, child, placement, angle deg, distance mm)
        Placements whose relative pose of an edge lies far from the others'
        (:data:`OUTLIER_RATIO` times their median deviation, and OUTLIER_FLOOR): a view paired with
        the wrong placement, or a board that moved between the cameras' shots.
    """
    poses = view_poses(cameras, observations)
    by_pair = {(o.camera, o.placement): T for o, T in zip(observations, poses)}
    camera_from_rig = [None] * len(cameras)
    camera_from_rig[reference] = np.eye(4)
    order = [reference]
    outliers = []
    for p, c, shared in spanning_tree(observations, len(cameras), reference):
        relative = [by_pair[c, k] @ invert_transform(by_pair[p, k]) for k in shared]
        keep, bad = _consistent(relative)
        outliers += [(p, c, shared[i], angle, dist) for i, angle, dist in bad]
        camera_from_rig[c] = mean_transform([relative[i] for i in keep])[0] @ camera_from_rig[p]
        order.append(c)
    placements = np.zeros((n_placements, 6))
    for k in range(n_placements):
        c = next(c for c in order if (c, k) in by_pair)
        T = invert_transform(camera_from_rig[c]) @ by_pair[c, k]
        placements[k, :3] = rvec_from_matrix(T[:3, :3])
        placements[k, 3:] = T[:3, 3]
    return camera_from_rig, placements, order, outliers


#: A placement's relative pose this many times the median deviation from the others' is an outlier ...
OUTLIER_RATIO = 10.0
#: ... and at least this far: (deg, mm).
OUTLIER_FLOOR = (0.5, 5.0)


def _consistent(relative: list) -> tuple[list, list]:
    """The indices of the relative poses (4, 4) that agree with their element-wise median, and
    (index, deg, mm) of those that do not (:data:`OUTLIER_RATIO`)."""
    T = np.array(relative)
    if len(T) < 3:
        return list(range(len(T))), []
    centre = make_transform(nearest_rotation(np.median(T[:, :3, :3], axis=0)), np.median(T[:, :3, 3], axis=0))
    angle = np.degrees([np.arccos(np.clip((np.trace(R @ centre[:3, :3].T) - 1) / 2, -1, 1)) for R in T[:, :3, :3]])
    dist = np.linalg.norm(T[:, :3, 3] - centre[:3, 3], axis=1)
    bad = (angle > max(OUTLIER_RATIO * np.median(angle), OUTLIER_FLOOR[0])) | \
          (dist > max(OUTLIER_RATIO * np.median(dist), OUTLIER_FLOOR[1]))
    return [i for i in range(len(T)) if not bad[i]], [(i, float(angle[i]), float(dist[i])) for i in np.flatnonzero(bad)]


def pose_matrix(pose: np.ndarray) -> np.ndarray:
    """(4, 4) of an rvec, tvec (6,)."""
    return make_transform(matrix_from_rvec(pose[:3]), pose[3:])
