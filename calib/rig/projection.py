"""All the views of one OpenCV-model camera of a rig, projected at once with their Jacobian.

Camera c sees point p of placement k at ``X = R_c (R_k p + t_k) + t_c`` in its frame. One call of
``cv2.projectPoints`` on every X of the camera (at rvec = tvec = 0) gives the pixels, their
derivatives by X (the columns of tvec) and by the intrinsics; the chain rule gives the rest,
batched over the points with numpy::

    ∂X/∂t_c = I,   ∂X/∂r_c = (∂R_c/∂r_c) y,   ∂X/∂t_k = R_c,   ∂X/∂r_k = R_c (∂R_k/∂r_k) p,   y = R_k p + t_k

with ∂R/∂r Rodrigues' derivative (``cv2.Rodrigues``' Jacobian). The same model as projecting each
view by its composed pose (:class:`calib.intrinsics.model.ViewModel`), without a call per view.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..intrinsics.model import OPENCV_TERMS, dist_length

__all__ = ["CameraBatch", "rotations"]


def _products(D: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``D_p Q_pᵀ`` (N, 2, 3) of D (N, 2, 3) and Q (N, 3 j, 3 a): ``Σ_a D[p, i, a] Q[p, j, a]``, by
    three element-wise products (faster than a stack of 2 × 3 matrix products)."""
    return (D[:, :, None, 0] * Q[:, None, :, 0] + D[:, :, None, 1] * Q[:, None, :, 1]
            + D[:, :, None, 2] * Q[:, None, :, 2])


def rotations(rvecs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R (K, 3, 3) of the rotation vectors (K, 3) and their derivatives dR[k, j] = ∂R_k/∂r_j (K, 3, 3, 3)."""
    R, dR = np.empty((len(rvecs), 3, 3)), np.empty((len(rvecs), 3, 3, 3))
    for k, r in enumerate(rvecs):
        m, jac = cv2.Rodrigues(np.ascontiguousarray(r))
        R[k], dR[k] = m, jac.reshape(3, 3, 3)
    return R, dR


class CameraBatch:
    """The views (observations) of one OpenCV-model camera, stacked.

    Parameters
    ----------
    views : list of (int, Observation)
        The observations' indices in the rig and the observations.
    names : tuple of str
        The camera's estimated intrinsics (OpenCV's terms).
    fixed : dict
        Every term's value.
    """

    def __init__(self, views: list, names: tuple, fixed: dict):
        self.indices = [i for i, _ in views]
        self.p = np.vstack([o.p_board_mm for _, o in views]).astype(float)
        self.obs = np.vstack([o.uv_px for _, o in views]).astype(float).ravel()
        ends = np.cumsum([2 * len(o.uv_px) for _, o in views])
        self.rows = [slice(int(e - 2 * len(o.uv_px)), int(e)) for e, (_, o) in zip(ends, views)]
        self.points = [slice(r.start // 2, r.stop // 2) for r in self.rows]
        self.placements = [o.placement for _, o in views]
        used = [i for i, n in enumerate(OPENCV_TERMS[4:]) if n in names or fixed[n]]
        self.ndist = dist_length(used)
        self.cols = [6 + OPENCV_TERMS.index(n) for n in names]
        self.index = [OPENCV_TERMS.index(n) for n in names]
        self.base = np.array([fixed[n] for n in OPENCV_TERMS])

    def _project(self, intrinsics: np.ndarray, X: np.ndarray):
        v = self.base.copy()
        v[self.index] = intrinsics
        K = np.array([[v[0], 0.0, v[2]], [0.0, v[1], v[3]], [0.0, 0.0, 1.0]])
        return cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, v[4:4 + self.ndist])

    def evaluate(self, intrinsics: np.ndarray, camera_pose, R_k: np.ndarray, t_k: np.ndarray, dR_k, jacobian=True):
        """Residuals (2N,) px of every point of the camera and with ``jacobian`` their derivatives:
        by the camera's pose (2N, 6; None for the reference: ``camera_pose`` None), by its
        estimated intrinsics (2N, P_c) and by each point's placement (2N, 6).

        ``camera_pose``: (R_c (3, 3), t_c (3,), dR_c (3, 3, 3)) of camera_from_rig; ``R_k``, ``t_k``,
        ``dR_k``: every placement's rig_from_board rotation, translation and derivative."""
        R_c, t_c = (np.eye(3), np.zeros(3)) if camera_pose is None else camera_pose[:2]
        y, dRp = np.empty((len(self.p), 3)), np.empty((len(self.p), 9))
        for pts, k in zip(self.points, self.placements):  # a product per view, by BLAS
            y[pts] = self.p[pts] @ R_k[k].T + t_k[k]
            if jacobian:
                dRp[pts] = self.p[pts] @ (R_c @ dR_k[k]).reshape(9, 3).T  # R_c ∂R_k/∂r_j p, as [j, a]
        X = y @ R_c.T + t_c
        uv, jac = self._project(intrinsics, X)
        r = uv.reshape(-1) - self.obs
        if not jacobian:
            return r
        D = jac[:, 3:6].reshape(-1, 2, 3)  # ∂uv/∂X
        board = np.empty((len(D), 2, 6))
        board[:, :, :3] = _products(D, dRp.reshape(-1, 3, 3))
        board[:, :, 3:] = (D.reshape(-1, 3) @ R_c).reshape(-1, 2, 3)
        camera = None
        if camera_pose is not None:
            camera = np.empty((len(D), 2, 6))
            camera[:, :, :3] = _products(D, (y @ camera_pose[2].reshape(9, 3).T).reshape(-1, 3, 3))
            camera[:, :, 3:] = D
            camera = camera.reshape(-1, 6)
        return r, camera, jac[:, self.cols], board.reshape(-1, 6)
