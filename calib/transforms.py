"""Rotations and rigid transforms.

Conventions (README, "Conventions"):

- A transform is a 4×4 homogeneous array named ``a_from_b``:
  ``p_a = a_from_b @ p_b`` and ``a_from_c = a_from_b @ b_from_c``.
- Euler angles are z-y-x: ``R = Rz(alpha) @ Ry(beta) @ Rx(gamma)`` (paper 2, eq 5,
  calls alpha, beta, gamma tilt, swing and spin). Radians in the API.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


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
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4×4 transform from rotation ``R`` (3, 3) and translation ``t`` (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.ravel(t)
    return T


def invert_transform(a_from_b: np.ndarray) -> np.ndarray:
    """``b_from_a`` from ``a_from_b`` (4, 4), using Rᵀ rather than a general inverse."""
    R, t = a_from_b[:3, :3], a_from_b[:3, 3]
    return make_transform(R.T, -R.T @ t)


def apply_transform(a_from_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Map points ``p_b`` (N, 3) in frame b to frame a, returning (N, 3)."""
    return p_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]


def rvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, rad), shape (3,), as OpenCV's Rodrigues."""
    return Rotation.from_matrix(R).as_rotvec()


def matrix_from_rvec(rvec: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) from a rotation vector (3,) in rad."""
    return Rotation.from_rotvec(np.ravel(rvec)).as_matrix()


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of the rotation ``R_a @ R_bᵀ`` in degrees: the distance between two rotations."""
    return float(np.degrees(Rotation.from_matrix(R_a @ R_b.T).magnitude()))
