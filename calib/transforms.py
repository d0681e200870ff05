"""Rotations and rigid transforms.

Conventions (README, "Conventions"):

- A transform is a 4×4 homogeneous array named ``a_from_b``:
  ``p_a = a_from_b @ p_b`` and ``a_from_c = a_from_b @ b_from_c``.
- Euler angles are z-y-x: ``R = Rz(alpha) @ Ry(beta) @ Rx(gamma)`` (paper 2, eq 5,
  calls alpha, beta, gamma tilt, swing and spin). Radians in the API.

scipy's :class:`~scipy.spatial.transform.Rotation` is imported on first use (:func:`rotation_class`):
importing scipy.spatial takes about 0.4 s, more than the rest of calib, and ``calib --help`` needs none of it.
"""

from __future__ import annotations

import cv2
import numpy as np


def rotation_class():
    """scipy's :class:`scipy.spatial.transform.Rotation`, imported on the first call."""
    from scipy.spatial.transform import Rotation

    return Rotation


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad, shape (3, 3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def matrix_from_euler_zyx(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``Rz(alpha) @ Ry(beta) @ Rx(gamma)`` (paper 2, eq 5), shape (3, 3); angles in rad."""
    return rot_z(alpha) @ rot_y(beta) @ rot_x(gamma)


def euler_zyx_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`matrix_from_euler_zyx`.

    Returns
    -------
    (alpha, beta, gamma) : floats, rad, with beta in [-pi/2, pi/2].
    At gimbal lock (|beta| = pi/2) gamma is set to 0.
    """
    R = np.asarray(R, dtype=float)
    beta = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:
        return float(np.arctan2(-R[0, 1], R[1, 1])), beta, 0.0
    return float(np.arctan2(R[1, 0], R[0, 0])), beta, float(np.arctan2(R[2, 1], R[2, 2]))


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation closest to ``M`` in the Frobenius norm (polar decomposition by SVD).

    Parameters
    ----------
    M : ndarray, shape (3, 3)

    Returns
    -------
    R : ndarray, shape (3, 3), orthonormal with det R = +1.
    """
    _, U, Vt = cv2.SVDecomp(np.asarray(M, dtype=np.float64))  # OpenCV's 3×3 SVD: a fifth of numpy's call cost
    if cv2.determinant(U @ Vt) < 0:
        U = U * np.array([1.0, 1.0, -1.0])
    return U @ Vt


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4×4 transform from rotation ``R`` (3, 3) and translation ``t`` (3,)."""
    T = np.zeros((4, 4))
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t).reshape(3)
    T[3, 3] = 1.0
    return T


def invert_transform(a_from_b: np.ndarray) -> np.ndarray:
    """``b_from_a`` from ``a_from_b`` (4, 4), using Rᵀ rather than a general inverse."""
    R, t = a_from_b[:3, :3], a_from_b[:3, 3]
    return make_transform(R.T, -R.T @ t)


def apply_transform(a_from_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Map points ``p_b`` (N, 3) in frame b to frame a, returning (N, 3)."""
    return p_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]


def rvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, rad), shape (3,), as OpenCV's Rodrigues, of a rotation matrix R (3, 3).

    The angle is ``atan2(sin θ, cos θ)`` from the skew-symmetric part and the trace (accurate at
    every angle); the axis comes from the skew-symmetric part up to 120° and, beyond, from the
    symmetric part ``(R + Rᵀ)/2 − cos θ I = (1 − cos θ) u uᵀ`` (the skew part vanishes at 180°).
    In numpy: scipy's Rotation (0.07 s to import) is not needed for one matrix.
    """
    R = np.asarray(R, float)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin θ u
    s, c = float(np.linalg.norm(v)), 0.5 * (float(np.trace(R)) - 1.0)
    theta = float(np.arctan2(s, c))
    if c > -0.5:
        return v * (theta / s) if s > 0 else np.zeros(3)
    B = 0.5 * (R + R.T) - c * np.eye(3)
    i = int(np.argmax(np.diag(B)))
    u = B[i] / np.sqrt(B[i, i] * (1.0 - c))
    return theta * (-u if u @ v < 0 else u)


def matrix_from_rvec(rvec: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) from a rotation vector (3,) in rad."""
    return rotation_class().from_rotvec(np.ravel(rvec)).as_matrix()


def matrices_from_rvecs(rvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) from rotation vectors (K, 3), rad (Rodrigues' formula,
    batched in numpy; ``I + sin θ/θ W + (1 − cos θ)/θ² W²`` with W the cross-product matrix).
    Below θ = 1e-6 rad the series ``I + W + W²/2`` is used (exact to rounding there)."""
    w = np.asarray(rvecs, float).reshape(-1, 3)
    theta = np.sqrt(np.sum(w * w, axis=1))
    small = theta < 1e-6
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0, np.sin(th) / th)
    b = np.where(small, 0.5, (1.0 - np.cos(th)) / th**2)
    W = skew(w)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of the rotation ``R_a @ R_bᵀ`` in degrees: the distance between two rotations."""
    return float(np.degrees(rotation_class().from_matrix(R_a @ R_b.T).magnitude()))


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix (3, 3) of v (3,), or matrices (..., 3, 3) of vectors (..., 3):
    ``skew(a) @ b == np.cross(a, b)``."""
    v = np.asarray(v, float)
    if v.ndim == 1:  # one vector: a third of the stacked form's time
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    W = np.zeros(v.shape + (3,))
    W[..., 0, 1], W[..., 0, 2], W[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    W[..., 1, 0], W[..., 2, 0], W[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return W


def left_jacobian_so3(rvec: np.ndarray) -> np.ndarray:
    """Left Jacobian J_l (3, 3) of SO(3) at ``rvec`` (rad).

    ``Exp(rvec + d) = Exp(J_l d) Exp(rvec)`` to first order in d: a small change d of a
    rotation vector rotates the matrix by ``J_l d`` on the left.
    """
    r = np.asarray(rvec, float)
    theta = float(np.linalg.norm(r))
    W = skew(r)
    if theta < 1e-6:
        return np.eye(3) + 0.5 * W + (W @ W) / 6.0
    return np.eye(3) + (1 - np.cos(theta)) / theta**2 * W + (theta - np.sin(theta)) / theta**3 * (W @ W)


def left_jacobians_so3(rvecs: np.ndarray) -> np.ndarray:
    """Left Jacobians (K, 3, 3) of SO(3) at rotation vectors (K, 3), rad: :func:`left_jacobian_so3`
    batched in numpy (the same series below θ = 1e-6 rad)."""
    w = np.asarray(rvecs, float).reshape(-1, 3)
    theta = np.sqrt(np.sum(w * w, axis=1))
    small = theta < 1e-6
    th = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1 - np.cos(th)) / th**2)
    b = np.where(small, 1.0 / 6.0, (th - np.sin(th)) / th**3)
    W = skew(w)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def left_jacobian_so3_inv(rvec: np.ndarray) -> np.ndarray:
    """Inverse of :func:`left_jacobian_so3` (3, 3): maps a left rotation increment φ to
    the change of the rotation vector, ``d rvec = J_l⁻¹ φ`` (defined for |rvec| < π)."""
    r = np.asarray(rvec, float)
    theta = float(np.linalg.norm(r))
    W = skew(r)
    if theta < 1e-6:
        return np.eye(3) - 0.5 * W + (W @ W) / 12.0
    c = 1.0 / theta**2 - (1 + np.cos(theta)) / (2 * theta * np.sin(theta))
    return np.eye(3) - 0.5 * W + c * (W @ W)


def mean_transform(transforms) -> tuple[np.ndarray, dict]:
    """Mean of rigid transforms on SE(3), and their spread about it.

    The rotation is the Karcher (geodesic L2) mean on SO(3), started from the chordal
    mean (the rotation nearest to the sum of the matrices); the translation is the
    arithmetic mean. An average of the 4×4 matrices themselves is not a rotation.

    Parameters
    ----------
    transforms : sequence of ndarray (4, 4)

    Returns
    -------
    mean : ndarray (4, 4)
    spread : dict
        ``rotation_deg_rms``, ``rotation_deg_max``: angles of each rotation from the mean;
        ``translation_mm_rms``, ``translation_mm_max``: distances of each translation from the mean.
    """
    T = np.asarray(transforms, float).reshape(-1, 4, 4)
    R = nearest_rotation(T[:, :3, :3].sum(axis=0))
    for _ in range(20):
        d = rotation_class().from_matrix(T[:, :3, :3] @ R.T).as_rotvec().mean(axis=0)
        R = matrix_from_rvec(d) @ R
        if np.linalg.norm(d) < 1e-15:
            break
    t = T[:, :3, 3].mean(axis=0)
    angles = np.degrees(rotation_class().from_matrix(T[:, :3, :3] @ R.T).magnitude())
    dist = np.linalg.norm(T[:, :3, 3] - t, axis=1)
    spread = {"rotation_deg_rms": float(np.sqrt(np.mean(angles**2))), "rotation_deg_max": float(angles.max()),
              "translation_mm_rms": float(np.sqrt(np.mean(dist**2))), "translation_mm_max": float(dist.max())}
    return make_transform(R, t), spread


def transform_from_quaternion(t: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """4×4 transform from a translation (3,) and a unit quaternion (x, y, z, w)."""
    return make_transform(rotation_class().from_quat(np.asarray(q_xyzw, float)).as_matrix(), t)


def quaternion_from_transform(T: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a transform's rotation, with w ≥ 0."""
    q = rotation_class().from_matrix(T[:3, :3]).as_quat()
    return -q if q[3] < 0 else q
