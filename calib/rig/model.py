"""The parameters of a camera rig and the projection of every view with its Jacobian.

A rig is N cameras that see one target in K placements; placement k is seen by any subset of
the cameras. The rig frame is the reference camera's. The parameter vector is bordered::

    a = [rvec_c, tvec_c of camera_c_from_rig for every camera c but the reference,
         the estimated intrinsics of camera 0, of camera 1, ...]
    b_k = rvec, tvec of rig_from_board_k          (one 6-block per placement)

Camera c sees the point p_board of placement k at ``project_c(camera_c_from_rig ·
rig_from_board_k · p_board)``; the composed pose and its derivatives by both factors are
OpenCV's (``cv2.composeRT``, as ``cv2.stereoCalibrate`` composes them), the projection and its
Jacobian those of a many-view calibration (:class:`calib.intrinsics.model.ViewModel`: OpenCV's
model by ``cv2.projectPoints``, Tsai's analytically). The normal matrix has one 6 × 6 block per
placement, coupled only through a: the blocks that :func:`calib.lsq.schur_step` eliminates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..intrinsics.model import ViewModel, camera_from_values, parameter_names, start_values
from ..lsq import schur_levenberg_marquardt
from .projection import CameraBatch, rotations

__all__ = ["Observation", "RigModel", "camera_model", "intrinsic_names", "refine_rig", "MAX_ITERATIONS",
           "RELATIVE_COST_TOL"]

MAX_ITERATIONS = 200
#: Converged when a near-Gauss-Newton step lowers the sum of squares by less than this fraction:
#: what is left of the next step is then ~1e-5 of every parameter's sigma (on OpenCV's pairs the
#: step after it moves T by 2e-9 of itself).
RELATIVE_COST_TOL = 1e-10
_STEP_TOL = 1e-12
_ZERO_RMS_PX = 1e-12

#: The terms that ``estimate_intrinsics`` frees, per camera model: OpenCV's default (fx, fy, cx, cy,
#: k1, k2, p1, p2: k3 and the others held at the camera file's values), and Tsai's f, C_x, C_y, κ1
#: (S_x needs a non-coplanar target).
ESTIMATED_TERMS = {"opencv": None, "tsai": ("f", "cx", "cy", "kappa1")}


@dataclass
class Observation:
    """One camera's view of one placement.

    Attributes
    ----------
    camera : int
        Index of the camera.
    placement : int
        Index of the placement.
    p_board_mm : ndarray (N, 3)
        The target's points in the board (mask or world) frame, mm.
    uv_px : ndarray (N, 2)
        Their observed pixels (distorted).
    name : str
        The view's name (an image path), for messages and results.
    """

    camera: int
    placement: int
    p_board_mm: np.ndarray
    uv_px: np.ndarray
    name: str = ""


def camera_model(camera: Camera) -> str:
    """The many-view model of a camera: "tsai" for Tsai's κ1 camera, else "opencv"."""
    return "tsai" if camera.model == "tsai" and camera.dist_coeffs is None else "opencv"


def intrinsic_names(camera: Camera, estimate: bool) -> tuple:
    """The estimated intrinsics of one camera (:data:`ESTIMATED_TERMS`), or () when held."""
    if not estimate:
        return ()
    model = camera_model(camera)
    return parameter_names(model, ESTIMATED_TERMS[model])


class RigModel:
    """The residuals of every view of a rig and their normal-equation blocks (module docstring).

    Parameters
    ----------
    cameras : list of Camera
        The start cameras (their held terms are kept).
    observations : list of Observation
    n_placements : int
    reference : int
        The camera whose frame is the rig's.
    estimate : bool
        Estimate every camera's intrinsics (:func:`intrinsic_names`).
    """

    def __init__(self, cameras: list, observations: list, n_placements: int, reference: int, estimate: bool):
        self.cameras, self.observations, self.reference = list(cameras), list(observations), reference
        self.n_placements = n_placements
        self.models = [camera_model(c) for c in self.cameras]
        self.names = [intrinsic_names(c, estimate) for c in self.cameras]
        self.fixed = [start_values(m, c) for m, c in zip(self.models, self.cameras)]
        others = [c for c in range(len(self.cameras)) if c != reference]
        self.pose_index = {c: 6 * i for i, c in enumerate(others)}
        start, self.intrinsic_index = 6 * len(others), []
        for n in self.names:
            self.intrinsic_index.append(np.arange(start, start + len(n)))
            start += len(n)
        self.n_shared = start
        batched = {c for c in range(len(self.cameras)) if self.models[c] == "opencv"}
        # one projection per view for the cameras that are not batched (Tsai's)
        self.view_models = [None if o.camera in batched else
                            ViewModel(self.models[o.camera], self.names[o.camera], self.fixed[o.camera],
                                      self.cameras[o.camera], o.p_board_mm, o.uv_px) for o in self.observations]
        self.shared_columns = [np.concatenate([self._pose_columns(o.camera), self.intrinsic_index[o.camera]])
                               .astype(int) for o in self.observations]
        # per observation: the Jacobian's buffer [shared | placement | r] and where its blocks go
        self._buffers = [(np.empty((2 * len(o.uv_px), len(cols) + 7)), cols, np.ix_(cols, cols))
                         for o, cols in zip(self.observations, self.shared_columns)]
        # the OpenCV-model cameras' views, projected together (calib.rig.projection)
        self.batches = {c: CameraBatch([(i, o) for i, o in enumerate(self.observations) if o.camera == c],
                                       self.names[c], self.fixed[c])
                        for c in sorted(batched) if any(o.camera == c for o in self.observations)}

    def _pose_columns(self, c: int) -> np.ndarray:
        return np.zeros(0) if c == self.reference else np.arange(self.pose_index[c], self.pose_index[c] + 6)

    def parameter_names(self, cameras: list) -> list:
        """The names of a's entries (``right rx``, ``left fx``...) for the camera names ``cameras``."""
        out = [""] * self.n_shared
        for c, i in self.pose_index.items():
            for j, p in enumerate(("rx", "ry", "rz", "tx", "ty", "tz")):
                out[i + j] = f"{cameras[c]} {p}"
        for c, terms in enumerate(self.names):
            for i, t in zip(self.intrinsic_index[c], terms):
                out[i] = f"{cameras[c]} {t}"
        return out

    @property
    def n_residuals(self) -> int:
        return 2 * sum(len(o.uv_px) for o in self.observations)

    def start_shared(self, camera_from_rig: list) -> np.ndarray:
        """The vector a of camera poses (4 × 4 camera_c_from_rig, mm) and the start intrinsics."""
        a = np.zeros(self.n_shared)
        for c, i in self.pose_index.items():
            a[i:i + 3] = cv2.Rodrigues(np.asarray(camera_from_rig[c][:3, :3], dtype=float))[0].ravel()
            a[i + 3:i + 6] = camera_from_rig[c][:3, 3]
        for c, names in enumerate(self.names):
            a[self.intrinsic_index[c]] = [self.fixed[c][n] for n in names]
        return a

    def camera_pose(self, a: np.ndarray, c: int) -> np.ndarray:
        """camera_c_from_rig (4, 4), mm, of the vector a."""
        T = np.eye(4)
        if c != self.reference:
            i = self.pose_index[c]
            T[:3, :3] = cv2.Rodrigues(a[i:i + 3])[0]
            T[:3, 3] = a[i + 3:i + 6]
        return T

    def camera(self, a: np.ndarray, c: int) -> Camera:
        """The solved Camera c of the vector a (the start camera when its intrinsics are held)."""
        if not self.names[c]:
            return self.cameras[c]
        values = dict(self.fixed[c])
        values.update(zip(self.names[c], a[self.intrinsic_index[c]].tolist()))
        return camera_from_values(self.models[c], values, self.cameras[c])

    def composed(self, a: np.ndarray, b: np.ndarray, o: int, jacobian: bool = True):
        """The pose (6,) of camera_from_board of observation o, and with ``jacobian`` its
        derivatives (6, 6) by b_k and by the camera's pose in a (None for the reference)."""
        ob = self.observations[o]
        pose = b[ob.placement]
        if ob.camera == self.reference:
            return (pose, np.eye(6), None) if jacobian else pose
        i = self.pose_index[ob.camera]
        r, t, dr1, dt1r, dr2, dt2r, dtr1, dtt1, dtr2, dtt2 = cv2.composeRT(pose[:3], pose[3:], a[i:i + 3],
                                                                           a[i + 3:i + 6])
        out = np.concatenate([r.ravel(), t.ravel()])
        if not jacobian:
            return out
        d_board, d_camera = np.zeros((6, 6)), np.empty((6, 6))
        d_board[:3, :3], d_board[3:, :3], d_board[3:, 3:] = dr1, dtr1, dtt1  # the rotation is t₁'s free
        d_camera[:3, :3], d_camera[:3, 3:], d_camera[3:, :3], d_camera[3:, 3:] = dr2, dt2r, dtr2, dtt2
        return out, d_board, d_camera

    def _camera_rotation(self, a: np.ndarray, c: int):
        """(R_c, t_c, ∂R_c/∂r_c) of camera_from_rig, or None for the reference."""
        if c == self.reference:
            return None
        i = self.pose_index[c]
        R, jac = cv2.Rodrigues(a[i:i + 3])
        return R, a[i + 3:i + 6], jac.reshape(3, 3, 3)

    def residuals(self, a: np.ndarray, b: np.ndarray) -> list:
        """Projected minus observed px (2 N_o,) of every observation."""
        out = [None] * len(self.observations)
        R_k, dR_k = rotations(b[:, :3])
        for c, batch in self.batches.items():
            r = batch.evaluate(a[self.intrinsic_index[c]], self._camera_rotation(a, c), R_k, b[:, 3:], dR_k, False)
            for i, rows in zip(batch.indices, batch.rows):
                out[i] = r[rows]
        for i, (m, o) in enumerate(zip(self.view_models, self.observations)):
            if out[i] is None:
                out[i] = m.evaluate(a[self.intrinsic_index[o.camera]], self.composed(a, b, i, False), jacobian=False)
        return out

    def linearise(self, a: np.ndarray, b: np.ndarray):
        """Residuals and the normal blocks (U, W, V, g_a, g_b) of :func:`calib.lsq.schur_step`.

        Returns
        -------
        state : (residuals, per-placement gradients)
            The residuals (list of (2 N_o,) px) and ``g_a`` of each placement alone (K, P).
        blocks : tuple
        sse : float
        """
        P, K = self.n_shared, self.n_placements
        blocks = (np.zeros((P, P)), np.zeros((K, P, 6)), np.zeros((K, 6, 6)), np.zeros((K, P)), np.zeros((K, 6)))
        residuals, sse = [None] * len(self.observations), 0.0
        R_k, dR_k = rotations(b[:, :3])
        for c, batch in self.batches.items():
            r, Jc, A, Jb = batch.evaluate(a[self.intrinsic_index[c]], self._camera_rotation(a, c), R_k, b[:, 3:], dR_k)
            for i, rows in zip(batch.indices, batch.rows):
                residuals[i] = r[rows]
            sse += self._accumulate_camera(c, batch, [A, Jb, r[:, None]] if Jc is None else [Jc, A, Jb, r[:, None]],
                                           blocks)
        for i, (m, ob) in enumerate(zip(self.view_models, self.observations)):
            if residuals[i] is None:
                pose, d_board, d_camera = self.composed(a, b, i)
                r, B, A = m.evaluate(a[self.intrinsic_index[ob.camera]], pose)
                residuals[i] = r
                sse += self._accumulate(i, None if d_camera is None else B @ d_camera, A, B @ d_board, r, blocks)
        U, W, V, ga_k, gb = blocks
        return (residuals, ga_k), (U, W, V, ga_k.sum(axis=0), gb), float(sse)

    def _accumulate_camera(self, c: int, batch, columns: list, blocks) -> float:
        """Add the Gram blocks of every view of camera c (``columns``: its Jacobian's blocks, shared
        first, then the placement's, then r) to ``blocks``; their sse. A camera sees each placement
        once, so its views' placements are distinct."""
        U, W, V, ga_k, gb = blocks
        M = np.hstack(columns)
        n = {rows.stop - rows.start for rows in batch.rows}
        if len(n) == 1:  # views of as many points each: one batched product
            Mv = M.reshape(len(batch.rows), n.pop(), M.shape[1])
            G = Mv.transpose(0, 2, 1) @ Mv
        else:
            G = np.array([M[rows].T @ M[rows] for rows in batch.rows])
        k = np.array([self.observations[i].placement for i in batch.indices])
        cols = self.shared_columns[batch.indices[0]]
        s = len(cols)
        U[np.ix_(cols, cols)] += G[:, :s, :s].sum(axis=0)
        W[k[:, None], cols] += G[:, :s, s:s + 6]
        V[k] += G[:, s:s + 6, s:s + 6]
        ga_k[k[:, None], cols] += G[:, :s, -1]
        gb[k] += G[:, s:s + 6, -1]
        return float(G[:, -1, -1].sum())

    def _accumulate(self, i: int, J_camera, A, J_board, r, blocks) -> float:
        """Add observation i's Gram blocks to ``blocks`` (U, W, V, per-placement g_a, g_b); its sse."""
        U, W, V, ga_k, gb = blocks
        M, cols, grid = self._buffers[i]
        s = len(cols)
        if J_camera is None:
            M[:, :s] = A
        else:
            M[:, :6] = J_camera
            M[:, 6:s] = A
        M[:, s:s + 6] = J_board
        M[:, -1] = r
        G = M.T @ M
        k = self.observations[i].placement
        U[grid] += G[:s, :s]
        W[k, cols] += G[:s, s:s + 6]
        V[k] += G[s:s + 6, s:s + 6]
        ga_k[k, cols] += G[:s, -1]
        gb[k] += G[s:s + 6, -1]
        return float(G[-1, -1])


def refine_rig(model: RigModel, a0: np.ndarray, b0: np.ndarray, *, max_iterations: int = MAX_ITERATIONS) -> tuple:
    """Levenberg-Marquardt over a (camera poses, intrinsics) and b (placements).

    Returns
    -------
    a : ndarray (P,)
    b : ndarray (K, 6)
    state : tuple
        ``model.linearise(a, b)`` at the minimum: ((residuals, per-placement g_a), blocks, sse).
    iterations : int
    """
    floor = _ZERO_RMS_PX**2 * model.n_residuals / 2
    scale = np.concatenate([np.abs(a0), np.abs(b0).ravel()]) + 1e-12
    a, b, state, iterations = schur_levenberg_marquardt(
        model.linearise, a0, b0, scale=scale, cost_tol=RELATIVE_COST_TOL, step_tol=_STEP_TOL,
        max_iterations=max_iterations, floor=floor)
    return a, b, state, iterations
