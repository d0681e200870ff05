"""The joint hand-eye model: stations, the chain ``camera_from_mask_k = inv(X) @ A_k @ Y``
with its analytic Jacobian, and the Levenberg–Marquardt fit over all stations' pixels.

:class:`JointProblem` holds the problem (the stations, the start X0, Y0 and the sensor, which
intrinsics are estimated: the layout) with its residuals, Jacobian and linearisation;
:func:`fit_joint` solves it into a :class:`JointFit`. The sensor is one camera or a rig of
cameras (:mod:`calib.handeye.sensor`): the chain then gives camera_from_mask or rig_from_mask,
and the sensor projects the points in its frame; the model calls its methods, never asks which.

Jacobian: poses are carried with their derivatives (:class:`DifferentiablePose`) as left
rotation increments ``δR = [φ]× R`` and translation increments ``δt``, through products and
inverses; the projection's derivative is the sensor's analytic one
(:class:`calib.camera.projection.ProjectionModel`'s) at a zero pose on the points in its frame,
so no rotation-vector Jacobian is singular at 180° (a camera looking down at a mask on a table
sits near there).

Parameter vector (:func:`parameter_layout`): X's (ω, τ) increments (6), Y's (6, when Y is
estimated), the intrinsics, then per station a correction (6) of the reported robot pose
(with a robot-pose prior). A station's correction touches only its own pixels and prior, so
the MAP's normal matrix is bordered (one 6 × 6 block per station, coupled through the shared
parameters): its fit eliminates the blocks by the Schur complement (:func:`map_normal_blocks`,
:func:`bordered_condition_number`), never forming the 12 + 6K columns.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from ..errors import DegenerateConfigurationError
from ..lsq import schur_levenberg_marquardt
from ..transforms import (
    apply_transform,
    left_jacobian_so3,
    left_jacobians_so3,
    make_transform,
    matrices_from_rvecs,
    matrix_from_rvec,
    skew,
)


def _mv(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """R @ t for a rotation (3, 3) or a stack (K, 3, 3) and a vector (3,) or a stack (K, 3)."""
    return (R @ t[..., None])[..., 0]


class DifferentiablePose:
    """A rigid pose (R, t) with its derivatives with respect to a parameter vector.

    ``dphi`` (3, P): left rotation increment per parameter (δR = [dphi·δx]× R);
    ``dt`` (3, P): translation increment per parameter. Every array may carry a leading
    station axis (R (K, 3, 3), t (K, 3), dphi and dt (K, 3, P)): products and inverses then
    apply per station, a pose without that axis being shared by all.
    """

    def __init__(self, R, t, dphi, dt):
        self.R, self.t, self.dphi, self.dt = R, t, dphi, dt

    @classmethod
    def constant(cls, T: np.ndarray, n_params: int) -> DifferentiablePose:
        """A pose T (4, 4) (or a stack (K, 4, 4)) that does not depend on the P = ``n_params`` parameters."""
        return cls(T[..., :3, :3], T[..., :3, 3], np.zeros((3, n_params)), np.zeros((3, n_params)))

    @classmethod
    def leaf(cls, T0: np.ndarray, x: np.ndarray, start: int, n_params: int) -> DifferentiablePose:
        """``R = Exp(ω) R0``, ``t = t0 + τ`` with (ω, τ) = x[start:start+6]; T0 (4, 4), or a stack
        (K, 4, 4) whose poses all take the same increment."""
        w, tau = x[start:start + 3], x[start + 3:start + 6]
        dphi, dt = np.zeros((3, n_params)), np.zeros((3, n_params))
        dphi[:, start:start + 3] = left_jacobian_so3(w)
        dt[:, start + 3:start + 6] = np.eye(3)
        return cls(matrix_from_rvec(w) @ T0[..., :3, :3], T0[..., :3, 3] + tau, dphi, dt)

    @classmethod
    def leaves(cls, T0: np.ndarray, increments: np.ndarray, start: int, n_params: int) -> DifferentiablePose:
        """A stack of poses T0 (K, 4, 4), each with its own increment ``increments[k]`` = (ω_k, τ_k)
        (K, 6): ``R_k = Exp(ω_k) R0_k``, ``t_k = t0_k + τ_k``, the derivative of pose k with
        respect to its own increment in columns ``start:start+6`` (one station's layout)."""
        w, tau = increments[:, :3], increments[:, 3:]
        dphi, dt = np.zeros((len(T0), 3, n_params)), np.zeros((len(T0), 3, n_params))
        dphi[:, :, start:start + 3] = left_jacobians_so3(w)
        dt[:, :, start + 3:start + 6] = np.eye(3)
        return cls(matrices_from_rvecs(w) @ T0[:, :3, :3], T0[:, :3, 3] + tau, dphi, dt)

    def __matmul__(self, other: DifferentiablePose) -> DifferentiablePose:
        """The product ``self @ other``, with its derivatives."""
        Rt2 = _mv(self.R, other.t)
        return DifferentiablePose(self.R @ other.R, Rt2 + self.t, self.dphi + self.R @ other.dphi,
                                  -skew(Rt2) @ self.dphi + self.R @ other.dt + self.dt)

    def inv(self) -> DifferentiablePose:
        """The inverse pose, with its derivatives."""
        Rt = np.swapaxes(self.R, -1, -2)
        return DifferentiablePose(Rt, -_mv(Rt, self.t), -Rt @ self.dphi,
                                  -Rt @ skew(self.t) @ self.dphi - Rt @ self.dt)

    def matrix(self) -> np.ndarray:
        """The pose as a (4, 4) transform."""
        return make_transform(self.R, self.t)


@dataclass
class Station:
    """One robot station: a view of the mask and the robot's reported pose.

    Attributes
    ----------
    name : str
        For messages (e.g. the image path).
    p_mask : ndarray (N, 3)
        Detected mask points, mask frame, mm.
    uv : ndarray (N, 2)
        Their observed pixels.
    B : ndarray (4, 4)
        world_from_flange as reported, mm.
    A : ndarray (4, 4)
        The chain's A_k: inv(B) (eye-in-hand) or B (eye-to-hand).
    eye_in_hand : bool
    camera_from_mask : ndarray (4, 4) or None
        The station's own single-view pose, when it has one (set by the starts).
    single_view_camera : Camera or RigCameras or None
        The intrinsics of that pose when it was solved with f fixed (set by the starts; a rig's
        station: the rig). The sensor's ``observed_pose`` (:mod:`calib.handeye.sensor`) keeps the
        pose when they are its own.
    camera_index : ndarray (N,) of int or None
        A rig's station (:mod:`calib.handeye.rig_model`): each point's camera; the chain then
        gives rig_from_mask (camera_from_mask is the rig's).
    """

    name: str
    p_mask: np.ndarray
    uv: np.ndarray
    B: np.ndarray            # world_from_flange as given
    A: np.ndarray            # inv(B) (eye-in-hand) or B
    eye_in_hand: bool
    camera_from_mask: np.ndarray | None = None  # its single-view pose, when it has one
    single_view_camera: object | None = None  # that pose's intrinsics, when f was fixed (a rig's: the rig)
    camera_index: np.ndarray | None = None  # a rig's station: each point's camera


def station_residuals(sensor, sensor_from_mask: np.ndarray, s: Station) -> np.ndarray:
    """Projected minus observed pixels (N, 2) of station s through sensor_from_mask (4, 4), mm
    (camera_from_mask, a rig's rig_from_mask), by the chain's sensor (:mod:`calib.handeye.sensor`)."""
    return sensor.points_residuals(apply_transform(sensor_from_mask, s.p_mask), s.uv, [s])


def pose_jacobian(sensor, sensor_from_mask: np.ndarray, s: Station) -> tuple:
    """Station s's residuals r (2N,) through sensor_from_mask (4, 4), px, and their derivative J (2N, 6)
    with respect to its left rotation increment and translation (``δR = [φ]× R``, ``δt``, rad and
    mm), the sensor's intrinsics held: the sensor's derivative at a zero pose on the points in its
    frame, ``J_ω + J_t [t]×`` for the rotation (its increment is about the sensor's origin)."""
    r, J = sensor.points_jacobian(apply_transform(sensor_from_mask, s.p_mask), s.uv, [s], (), np.zeros(0))
    J[:, :3] += J[:, 3:] @ skew(sensor_from_mask[:3, 3])
    return r, J


def uncertainty_summary(cov, lay, intr, eye_in_hand, sigma_px) -> dict:
    """σ of the transforms and intrinsics from a covariance over (X, Y, intrinsics) (module docstring)."""
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    X_name, Y_name = ("flange_from_camera", "world_from_mask") if eye_in_hand else \
        ("world_from_camera", "flange_from_mask")
    unc = {X_name: {"rotation_deg": np.degrees(sd[0:3]).tolist(), "position_mm": sd[3:6].tolist()}}
    if lay["y"] is not None:
        unc[Y_name] = {"rotation_deg": np.degrees(sd[6:9]).tolist(), "position_mm": sd[9:12].tolist()}
    for i, n in enumerate(intr):
        unc["focal_length" if n == "f" else n] = float(sd[lay["intr"] + i])
    if sigma_px is not None:
        unc["pixel_sigma_px"] = float(sigma_px)
        names = lay["names"][:len(cov)]
        unc["covariance"] = {"parameters": [n.replace("X.", X_name + ".").replace("Y.", Y_name + ".")
                                            for n in names], "matrix": np.asarray(cov).tolist()}
    return unc


def parameter_layout(n_stations: int, fix_y: bool, intr: list, robot: bool) -> dict:
    """Where each unknown sits in the joint parameter vector.

    Parameters
    ----------
    n_stations : int
    fix_y : bool
        Y (world_from_mask or flange_from_mask) is known: no Y parameters.
    intr : list of str
        Estimated intrinsics (names of :func:`calib.extrinsics.refine.parameter_names`).
    robot : bool
        A correction (6) of each station's robot pose follows.

    Returns
    -------
    dict
        ``names`` (P,) parameter names (``X.wx`` ... ``Y.tz``, the intrinsics,
        ``robot<k>.wx`` ...), ``y`` (index of Y's first, or None), ``intr`` (index of the
        first intrinsic), ``robot`` (index of station 0's correction, or None).
    """
    names = [f"X.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    if not fix_y:
        names += [f"Y.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    i0 = len(names)
    names += intr
    r0 = len(names)
    if robot:
        for k in range(n_stations):
            names += [f"robot{k}.{a}" for a in ("wx", "wy", "wz", "tx", "ty", "tz")]
    return {"names": names, "y": None if fix_y else 6, "intr": i0, "robot": r0 if robot else None}


def chain_poses(x, stations, X0, Y0, lay) -> list:
    """camera_from_mask DifferentiablePose of every station at parameters x."""
    P = len(x)
    Xp = DifferentiablePose.leaf(X0, x, 0, P)
    Xi = Xp.inv()
    Yp = DifferentiablePose.constant(Y0, P) if lay["y"] is None else DifferentiablePose.leaf(Y0, x, lay["y"], P)
    out = []
    for k, s in enumerate(stations):
        if lay["robot"] is None:
            A = DifferentiablePose.constant(s.A, P)
        else:
            B = DifferentiablePose.leaf(s.B, x, lay["robot"] + 6 * k, P)
            A = B.inv() if s.eye_in_hand else B
        out.append(Xi @ A @ Yp)
    return out


def stacked_chain(x, stations, X0, Y0, lay, corrections=None) -> DifferentiablePose:
    """camera_from_mask of every station at parameters x as one stacked DifferentiablePose (K stations).

    Without robot corrections (``lay["robot"]`` None) the A_k are constants; with a layout of
    one station's correction (``parameter_layout(1, ..., robot=True)``) every station's robot
    pose takes that same correction, so the last 6 columns of each station's Jacobian are its
    derivative with respect to a correction of its own reported pose (:func:`calib.handeye.
    uncertainty.linearise`). ``corrections`` (K, 6): each station's own correction instead
    (the values of those 6 columns in x are then not used; :func:`fit_joint`'s MAP).
    """
    P = len(x)
    Xi = DifferentiablePose.leaf(X0, x, 0, P).inv()
    Yp = DifferentiablePose.constant(Y0, P) if lay["y"] is None else DifferentiablePose.leaf(Y0, x, lay["y"], P)
    if lay["robot"] is None:
        A = DifferentiablePose.constant(np.array([s.A for s in stations]), P)
    else:
        B0 = np.array([s.B for s in stations])
        B = DifferentiablePose.leaf(B0, x, lay["robot"], P) if corrections is None else \
            DifferentiablePose.leaves(B0, corrections, lay["robot"], P)
        A = B.inv() if stations[0].eye_in_hand else B
    return Xi @ A @ Yp


def stacked_residuals(x, stations, sensor, X0, Y0, lay, intr, sigma_px, corrections=None) -> tuple:
    """The pixel rows of :func:`joint_residuals` of all stations in one projection (no prior rows).

    The chain of every station comes from :func:`stacked_chain` (so ``lay`` has no robot
    corrections, or one station's correction shared as there). Each point is taken to the
    sensor's frame, ``p_cam = R_k p + t_k``, and projected there by the sensor at a zero pose
    (:mod:`calib.handeye.sensor`: one camera, or a rig's cameras); the derivative with
    respect to the left rotation increment of C_k is then ``J_ω + J_t [t_k]×`` (the projection's
    rotation derivative is about the sensor's origin, C_k's about its translation). Returns
    r (M,) and J (M, P), the rows in the order of :func:`joint_residuals`. ``corrections``: as
    in :func:`stacked_chain`.
    """
    P = len(x)
    i0, n_intr = lay["intr"], len(intr)
    C = stacked_chain(x, stations, X0, Y0, lay, corrections)
    idx = np.repeat(np.arange(len(stations)), [len(s.p_mask) for s in stations])
    p_cam = np.einsum("nij,nj->ni", C.R[idx], np.concatenate([s.p_mask for s in stations])) + C.t[idx]
    uv = np.concatenate([s.uv for s in stations])
    r, Jm = sensor.points_jacobian(p_cam, uv, stations, intr, x[i0:i0 + n_intr])
    Jm = Jm.reshape(len(idx), 2, -1)
    # J_ω dφ_k + J_t ([t_k]× dφ_k + dt_k): one (2N_k, 6) @ (6, P) product per station
    dphi = np.broadcast_to(C.dphi, (len(stations), 3, P))
    M = np.concatenate([dphi, skew(C.t) @ dphi + C.dt], axis=1)
    J = _by_station(Jm[:, :, :6], M, [len(s.p_mask) for s in stations])
    J[:, :, i0:i0 + n_intr] += Jm[:, :, 6:]
    return r / sigma_px, J.reshape(2 * len(idx), P) / sigma_px


def _by_station(A: np.ndarray, M: np.ndarray, counts: list) -> np.ndarray:
    """``A[n] @ M[k(n)]`` for the points n of each station k (A (N, 2, 6), M (K, 6, P), ``counts``
    points per station, in order): (N, 2, P), one matrix product per station (all at once when
    the stations have as many points)."""
    K, P = len(M), M.shape[2]
    if len(set(counts)) == 1:
        return (A.reshape(K, 2 * counts[0], 6) @ M).reshape(-1, 2, P)
    ends = np.cumsum(counts)
    return np.concatenate([(A[e - n:e].reshape(-1, 6) @ M[k]).reshape(-1, 2, P)
                           for k, (e, n) in enumerate(zip(ends, counts))])


def joint_residuals(x, stations, sensor, X0, Y0, lay, intr, w_prior, sigma_px) -> tuple:
    """Weighted residuals and their analytic Jacobian for the joint refinement.

    Pixel residuals (projected − observed, px) of every station divided by ``sigma_px``,
    then, with the robot prior (``w_prior`` (6K,) = 1/σ per correction), the prior
    residuals. Returns r (M,) and J (M, P). ``sensor``: the chain's sensor
    (:mod:`calib.handeye.sensor`). Without robot corrections all stations are projected at once
    (:func:`stacked_residuals`); with them each station is, with its own correction's columns.
    """
    if lay["robot"] is None:
        return stacked_residuals(x, stations, sensor, X0, Y0, lay, intr, sigma_px)
    r_all, J_all = [], []
    for k, s in enumerate(stations):
        r, J = stacked_residuals(x, [s], sensor, X0, Y0, dict(lay, robot=lay["robot"] + 6 * k), intr, sigma_px)
        r_all.append(r)
        J_all.append(J)
    if w_prior is not None:
        Jr = np.zeros((len(w_prior), len(x)))
        Jr[:, lay["robot"]:] = np.diag(w_prior)
        r_all.append(x[lay["robot"]:] * w_prior)
        J_all.append(Jr)
    return np.concatenate(r_all), np.vstack(J_all)


@dataclass(frozen=True)
class JointProblem:
    """The joint hand-eye problem: the stations, the start, the layout and the sensor.

    Attributes
    ----------
    stations : list of Station
    sensor : CameraSensor or RigCameras
        The chain's sensor (:mod:`calib.handeye.sensor`) with the start's intrinsics: one camera
        (:class:`calib.handeye.sensor.CameraSensor`) or a rig (:class:`calib.handeye.rig_model.RigCameras`).
    X0, Y0 : ndarray (4, 4)
        The start: the hand-eye transform and the mask pose (module docstring), mm.
    fix_y : bool
        Y is known (the mask pose given): no Y parameters.
    intr : tuple of str
        The estimated intrinsics (names of :func:`calib.extrinsics.refine.parameter_names`).
    """

    stations: list
    sensor: object
    X0: np.ndarray
    Y0: np.ndarray
    fix_y: bool
    intr: tuple

    @property
    def eye_in_hand(self) -> bool:
        return self.stations[0].eye_in_hand

    def layout(self, robot: bool = False, n_stations: int | None = None) -> dict:
        """:func:`parameter_layout` of this problem (``n_stations`` corrections with ``robot``)."""
        return parameter_layout(len(self.stations) if n_stations is None else n_stations, self.fix_y,
                                list(self.intr), robot)

    def start_vector(self, lay: dict) -> np.ndarray:
        """The parameter vector of the start (zero increments, the intrinsics' values) for ``lay``."""
        x = np.zeros(len(lay["names"]))
        x[lay["intr"]:lay["intr"] + len(self.intr)] = self.sensor.intrinsic_values(self.intr)
        return x

    def sensor_at(self, values: np.ndarray):
        """The sensor with the estimated intrinsics at ``values`` (n,) (a fit's)."""
        return self.sensor.with_intrinsics(self.intr, values)

    def residuals(self, x, lay, w_prior, sigma_px) -> tuple:
        """:func:`joint_residuals` at parameters x."""
        return joint_residuals(x, self.stations, self.sensor, self.X0, self.Y0, lay, list(self.intr), w_prior,
                               sigma_px)

    def stacked(self, x, lay, sigma_px, corrections=None) -> tuple:
        """:func:`stacked_residuals` at parameters x."""
        return stacked_residuals(x, self.stations, self.sensor, self.X0, self.Y0, lay, list(self.intr), sigma_px,
                                 corrections)

    def linearise(self, corrections=None) -> dict:
        """Per-station blocks of the linearised model at the start (robot poses as reported).

        With ``corrections`` (K, 6: each station's ω rad, τ mm, a MAP's ``JointFit.robot``) the
        model is linearised at the corrected poses instead, and ``r`` is the working residual
        ``r(b̂) − G b̂`` (Lindstrom and Bates 1990): the residual at the reported poses again, to
        first order about b̂ instead of about zero, so that large robot errors stay linear.

        Returns a dict of stacked arrays: ``JtJ`` (K, P, P), ``GtJ`` (K, 6, P), ``GtG`` (K, 6, 6),
        ``Jtr`` (K, P), ``Gtr`` (K, 6), ``rtr`` (K,), ``n`` (K,) pixel coordinates, and ``J``,
        ``r``, ``G`` (lists of the per-station (2N_k, P), (2N_k,) and (2N_k, 6) arrays, px,
        unweighted): J in the calibration's parameters, G in a correction of the station's
        robot pose (:mod:`calib.handeye.uncertainty`).
        """
        lay = self.layout(robot=True, n_stations=1)
        P0 = lay["robot"]
        b = None if corrections is None else np.asarray(corrections, float).reshape(-1, 6)
        r_all, J_all = self.stacked(self.start_vector(lay), lay, 1.0, b)
        out = {k: [] for k in ("JtJ", "GtJ", "GtG", "Jtr", "Gtr", "rtr", "n", "J", "r", "G")}
        i = 0
        for k, s in enumerate(self.stations):
            n = 2 * len(s.uv)
            r, J, G = r_all[i:i + n], J_all[i:i + n, :P0], J_all[i:i + n, P0:]
            if b is not None:
                r = r - G @ b[k]
            i += n
            for key, v in (("JtJ", J.T @ J), ("GtJ", G.T @ J), ("GtG", G.T @ G), ("Jtr", J.T @ r),
                           ("Gtr", G.T @ r), ("rtr", r @ r), ("n", n), ("J", J), ("r", r), ("G", G)):
                out[key].append(v)
        return {k: (v if k in ("J", "r", "G") else np.array(v)) for k, v in out.items()}

    def restart(self, fit: JointFit) -> JointProblem:
        """The same problem started from a fit's X, Y and sensor."""
        return replace(self, sensor=fit.sensor, X0=fit.X, Y0=fit.Y)

    def without(self, k: int) -> JointProblem:
        """The problem without station k."""
        return replace(self, stations=[s for i, s in enumerate(self.stations) if i != k])


@dataclass
class JointFit:
    """A solution of the joint problem (:func:`fit_joint`).

    Attributes
    ----------
    X, Y : ndarray (4, 4)
        The hand-eye transform and the mask pose, mm.
    sensor : CameraSensor or RigCameras
        The chain's sensor with the fitted intrinsics (:mod:`calib.handeye.sensor`; a camera's
        ``sensor.camera``).
    residuals : list of ndarray (N_k, 2) or None
        Projected minus observed px per station (None for a ``light`` fit, as below).
    sigma_px : float or None
        The pixel σ estimated from the pixel residuals (their degrees of freedom).
    uncertainty : dict or None
        :func:`uncertainty_summary` of (X, Y, intrinsics).
    camera_from_mask : list of ndarray (4, 4) or None
        Each station's pose through the fitted chain (with its robot correction).
    robot : list of ndarray (6,) or None
        Each station's robot-pose correction (ω rad, τ mm), with a robot prior.
    condition_number : float or None
        Of the equilibrated normal matrix.
    iterations : int or None
        Evaluations of the minimiser.
    lay : dict or None
        :func:`parameter_layout` of the fit.
    """

    X: np.ndarray
    Y: np.ndarray
    sensor: object
    residuals: list | None = None
    sigma_px: float | None = None
    uncertainty: dict | None = None
    camera_from_mask: list | None = None
    robot: list | None = None
    condition_number: float | None = None
    iterations: int | None = None
    lay: dict | None = None


def fit_joint(problem: JointProblem, robot_sigma, sigma_px, *, given_sigma=False, light=False, whiten=None,
              dense=False) -> JointFit:
    """Levenberg–Marquardt of the joint problem from its start. ``light``: only the solution (X, Y,
    sensor, and the MAP's robot corrections), without the covariance, for leave-one-out refits. ``whiten``: per station
    (U (2N_k, 6), c (6,)) of :func:`calib.handeye.uncertainty.whitening`: the robot-pose errors
    integrated out (generalised least squares with V_k fixed at a linearisation) instead of
    estimated per station; it needs ``robot_sigma`` None and ``sigma_px`` = σ_p of the whitening.

    With ``robot_sigma`` (the MAP) each step eliminates the stations' 6 × 6 correction blocks
    by the Schur complement (:func:`calib.extrinsics.lm.schur_step`), batched over the
    stations, and the covariance of (X, Y, intrinsics) is the inverse of the Schur complement
    at the minimum: time and memory grow linearly with the number of stations.
    ``dense=True`` solves the same problem with MINPACK's LM on the dense Jacobian (12 + 6K
    columns) instead (the tests compare the two). Without robot corrections the fit is
    MINPACK's LM (:func:`_minpack_fit`, which says why)."""
    lay = problem.layout(robot=robot_sigma is not None)
    P = len(lay["names"])
    w_prior = None
    if robot_sigma is not None:
        w_prior = np.tile(np.r_[np.full(3, 1.0 / np.radians(robot_sigma[0])), np.full(3, 1.0 / robot_sigma[1])],
                          len(problem.stations))
    n_obs = sum(2 * len(s.uv) for s in problem.stations)
    if n_obs <= P:
        raise DegenerateConfigurationError(f"{n_obs} pixel coordinates for {P} parameters: add stations or points")
    if robot_sigma is not None and not dense and whiten is None:
        return _fit_map(problem, lay, w_prior[:6] ** 2, sigma_px, n_obs, light)
    x, r, J, nfev = _minpack_fit(problem, lay, w_prior, sigma_px, whiten)
    X = DifferentiablePose.leaf(problem.X0, x, 0, P).matrix()
    Y = problem.Y0 if lay["y"] is None else DifferentiablePose.leaf(problem.Y0, x, lay["y"], P).matrix()
    cam = problem.sensor_at(x[lay["intr"]:lay["intr"] + len(problem.intr)])
    if light:
        return JointFit(X, Y, cam)
    cond, cov, est_sigma = _dense_covariance(r, J, n_obs, sigma_px, lay["names"],
                                             scaled=not (given_sigma or robot_sigma is not None))
    keep = [i for i, n in enumerate(lay["names"]) if not n.startswith("robot")]
    unc = uncertainty_summary(cov[np.ix_(keep, keep)], lay, list(problem.intr), problem.eye_in_hand,
                              sigma_px if (given_sigma or robot_sigma is not None) else est_sigma)
    robot = [x[lay["robot"] + 6 * k:lay["robot"] + 6 * k + 6] for k in range(len(problem.stations))] \
        if robot_sigma is not None else None
    poses = chain_poses(x, problem.stations, problem.X0, problem.Y0, lay)
    return JointFit(X, Y, cam, _split_stations(r, problem.stations, sigma_px), est_sigma, unc,
                    [C.matrix() for C in poses], robot, cond, nfev, lay)


def _split_stations(r, stations, sigma_px) -> list:
    """The pixel rows of weighted residuals r (px / σ_p) as each station's (N_k, 2) px."""
    residuals, i = [], 0
    for s in stations:
        n = 2 * len(s.uv)
        residuals.append(r[i:i + n].reshape(-1, 2) * sigma_px)
        i += n
    return residuals


def apply_whitening(r, J, stations, whiten) -> None:
    """Whiten the pixel rows r (M,) and J (M, P) of ``stations`` in place, station k's rows by
    ``I + U_k diag(c_k) U_kᵀ`` (``whiten[k]`` = (U_k, c_k) of
    :func:`calib.handeye.uncertainty.whitening`)."""
    i = 0
    for s, (U, c) in zip(stations, whiten):
        n = 2 * len(s.uv)
        r[i:i + n] += U @ (c * (U.T @ r[i:i + n]))
        J[i:i + n] += U @ (c[:, None] * (U.T @ J[i:i + n]))
        i += n


def _minpack_fit(problem, lay, w_prior, sigma_px, whiten) -> tuple:
    """(x, r, J, evaluations): MINPACK's LM (scipy ``least_squares(method="lm")``) on the dense Jacobian.

    MINPACK rather than calib's own dense LM (:func:`calib.extrinsics.lm.levenberg_marquardt`,
    run to the numerical minimum, ``sigma_tol=0``): measured on every robot-exact and
    leave-one-out fit of the hand-eye studies (handeye 2 × 10 trials, cartesian 10,
    handeye-sigma 4; 1842 fits, seed 0), the two agree to a median 3e-13 relative on the
    fitted transforms, but 66 fits (3.6 %) differ by more than 1e-9 (up to 1.3e-7 with f and
    S_x free, Cartesian mode; 1.2e-8 on a rotation matrix), at 0.77× MINPACK's time. Not the
    same results to 1e-9, so MINPACK stays (it is what the recorded values were made with).
    """
    cache = {}

    def evaluate(x):
        if "x" not in cache or not np.array_equal(cache["x"], x):
            cache["x"] = x.copy()
            r, J = problem.residuals(x, lay, w_prior, sigma_px)
            if whiten is not None:
                apply_whitening(r, J, problem.stations, whiten)
            cache["r"], cache["J"] = r, J
        return cache["r"], cache["J"]

    x0 = problem.start_vector(lay)
    scale = np.ones(len(x0))
    for i, n in enumerate(problem.intr):
        scale[lay["intr"] + i] = max(abs(x0[lay["intr"] + i]), 1e-3) if n != "kappa1" else 1e-4
    sol = least_squares(lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1], method="lm",
                        x_scale=scale, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    r, J = evaluate(sol.x)
    return sol.x, r, J, int(sol.nfev)


def _dense_covariance(r, J, n_obs, sigma_px, names, scaled) -> tuple:
    """(condition number, covariance (P, P), pixel σ) at a dense fit's minimum; ``scaled``: the
    covariance scaled by the estimated pixel σ (else by the given ``sigma_px``)."""
    JtJ = J.T @ J
    d = 1.0 / np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    eq = JtJ * np.outer(d, d)
    cond = float(np.linalg.cond(eq))
    _check_condition(cond, names)
    cov_unit = np.linalg.inv(eq) * np.outer(d, d)
    sse_pix = float(np.sum(r[:n_obs] ** 2)) * sigma_px**2
    # pixel degrees of freedom: n − tr(J_pixᵀJ_pix (JᵀJ)⁻¹), the parameters the pixels pay for
    Jp = J[:n_obs]
    dof = n_obs - float(np.sum((Jp.T @ Jp) * cov_unit))
    est_sigma = float(np.sqrt(sse_pix / max(dof, 1.0)))
    factor = (est_sigma / sigma_px) ** 2 if scaled else 1.0
    return cond, factor * cov_unit, est_sigma


#: The joint problem is refused above this condition number of its equilibrated normal matrix.
MAX_JOINT_CONDITION = 1e14
#: The MAP's Levenberg–Marquardt (:func:`fit_joint`) stops when a step with damping below 1
#: lowered χ² by less than this fraction (near the rounding of χ²; the steps then contract by
#: about 1e-5 in χ², so what is left is far below 1e-6 of every parameter's σ) or moved no
#: shared parameter by more than 1e-12 of its start (nor a correction by more than 1e-24), or when a
#: rejected step raised χ² by no more than this fraction (its rounding floor: there every step
#: moves χ² by rounding alone, ~1e-15, and λ would go up and down until MAP_MAX_ITERATIONS) ...
MAP_COST_TOL = 1e-12
MAP_MAX_ITERATIONS = 200
#: ... or when the pixel RMS is below this (px; noise-free data).
MAP_ZERO_RMS_PX = 1e-12


def _check_condition(cond, names) -> None:
    if not np.isfinite(cond) or cond > MAX_JOINT_CONDITION:
        raise DegenerateConfigurationError(
            f"the joint hand-eye problem is singular (condition number {cond:.3g}): the stations do not determine "
            f"all of {', '.join(n for n in names if not n.startswith('robot'))}; add tilted stations or estimate "
            "fewer parameters", condition_number=cond)


def map_normal_blocks(stations, sensor, X0, Y0, lay1, intr, prior_w2, sigma_px, a, b) -> tuple:
    """The normal equations of the MAP at shared parameters a and corrections b, by station.

    Parameters
    ----------
    lay1 : dict
        :func:`parameter_layout` of one station's correction (P0 shared parameters, then 6).
    prior_w2 : ndarray (6,)
        1/σ² of a correction (rad⁻², mm⁻²), the same for every station.
    a : ndarray (P0,)
        X's and Y's increments and the intrinsics.
    b : ndarray (K, 6)
        Each station's correction (ω rad, τ mm) of its reported robot pose.

    Returns
    -------
    r : ndarray (M,)
        The weighted pixel residuals (px / σ_p) of all stations, in :func:`joint_residuals`' order.
    blocks : tuple
        (U (P0, P0), W (K, P0, 6), V (K, 6, 6), g_a (P0,), g_b (K, 6)) of
        :func:`calib.extrinsics.lm.schur_step`, the prior included in V and g_b.
    chi2 : float
        The weighted sum of squares, prior included.
    """
    P0 = len(a)
    r, J = stacked_residuals(np.r_[a, np.zeros(6)], stations, sensor, X0, Y0, lay1, intr, sigma_px, b)
    M = np.concatenate([J, r[:, None]], axis=1)
    n = [2 * len(s.uv) for s in stations]
    if len(set(n)) == 1:
        Mk = M.reshape(len(stations), n[0], -1)
        G = np.swapaxes(Mk, 1, 2) @ Mk
    else:
        ends = np.cumsum(n)
        G = np.array([M[e - m:e].T @ M[e - m:e] for e, m in zip(ends, n)])
    U, W, V = G[:, :P0, :P0].sum(axis=0), G[:, :P0, P0:P0 + 6], G[:, P0:P0 + 6, P0:P0 + 6] + np.diag(prior_w2)
    ga, gb = G[:, :P0, -1].sum(axis=0), G[:, P0:P0 + 6, -1] + prior_w2 * b
    return r, (U, W, V, ga, gb), float(G[:, -1, -1].sum() + np.sum(prior_w2 * b * b))


def bordered_condition_number(blocks) -> tuple:
    """Condition number of the column-equilibrated normal matrix of a bordered problem, without forming it.

    ``blocks`` as :func:`calib.extrinsics.lm.schur_step`'s. The matrix ``H~ = D H D``
    (``D = diag(H)^(-1/2)``) is applied block by block and its inverse through the Schur
    complement; its largest eigenvalue and its inverse's come from Lanczos (ARPACK). Returns
    (condition number, S⁻¹ (P, P): the inverse Schur complement, the shared parameters'
    block of H⁻¹, V_k⁻¹ (K, 6, 6), W_k V_k⁻¹ (K, P, 6)), the condition number inf and S⁻¹
    None when S is singular.
    """
    from scipy.sparse.linalg import LinearOperator, eigsh  # here: only the MAP needs it (12 ms to import)

    U, W, V, _, _ = blocks
    P, K = len(U), len(V)
    n = P + 6 * K
    Vinv = np.linalg.inv(V)
    Y = W @ Vinv                                                     # W_k V_k⁻¹, (K, P, 6)
    S = U - np.einsum("kpi,kqi->pq", Y, W)
    ds = 1.0 / np.sqrt(np.maximum(S.diagonal(), 1e-300))
    w, Q = np.linalg.eigh(S * np.outer(ds, ds))
    if not w[0] > w[-1] * 1e-15:
        return np.inf, None, Vinv, Y
    Sinv = (Q / w) @ Q.T * np.outer(ds, ds)
    d = 1.0 / np.sqrt(np.maximum(np.r_[U.diagonal(), np.einsum("kii->ki", V).ravel()], 1e-300))
    da, db = d[:P], d[P:].reshape(K, 6)

    def normal(v):
        va, vb = da * v[:P], db * v[P:].reshape(K, 6)
        ha = U @ va + np.einsum("kpi,ki->p", W, vb)
        hb = np.einsum("kpi,p->ki", W, va) + np.einsum("kij,kj->ki", V, vb)
        return np.r_[da * ha, (db * hb).ravel()]

    def inverse(v):
        ua, ub = v[:P] / da, v[P:].reshape(K, 6) / db
        xa = Sinv @ (ua - np.einsum("kpi,ki->p", Y, ub))
        xb = np.einsum("kij,kj->ki", Vinv, ub - np.einsum("kpi,p->ki", W, xa))
        return np.r_[xa / da, (xb / db).ravel()]

    def largest(f):
        op = LinearOperator((n, n), matvec=f, dtype=float)
        return float(eigsh(op, k=1, which="LA", v0=np.ones(n) / np.sqrt(n), tol=1e-12, maxiter=100 * n,
                           return_eigenvectors=False)[0])

    return largest(normal) * largest(inverse), Sinv, Vinv, Y


def _fit_map(problem, lay, prior_w2, sigma_px, n_obs, light) -> JointFit:
    """:func:`fit_joint` with robot corrections: Levenberg–Marquardt with the stations' blocks eliminated."""
    stations, X0, Y0, intr = problem.stations, problem.X0, problem.Y0, list(problem.intr)
    K, P0 = len(stations), lay["robot"]
    P = P0 + 6 * K
    lay1 = problem.layout(robot=True, n_stations=1)
    a0 = problem.start_vector(lay)[:P0]

    def linear(a, b):
        return map_normal_blocks(stations, problem.sensor, X0, Y0, lay1, intr, prior_w2, sigma_px, a, b)

    scale = np.r_[np.abs(a0), np.zeros(6 * K)] + 1e-12
    a, b, (r, blocks, _), nfev = schur_levenberg_marquardt(
        linear, a0, np.zeros((K, 6)), scale=scale, cost_tol=MAP_COST_TOL, step_tol=1e-12,
        max_iterations=MAP_MAX_ITERATIONS, floor=(MAP_ZERO_RMS_PX / sigma_px) ** 2 * n_obs, rise_tol=MAP_COST_TOL)
    C = stacked_chain(np.r_[a, np.zeros(6)], stations, X0, Y0, lay1, b)
    X = DifferentiablePose.leaf(X0, a, 0, P0).matrix()
    Y = Y0 if lay["y"] is None else DifferentiablePose.leaf(Y0, a, lay["y"], P0).matrix()
    cam = problem.sensor_at(a[lay["intr"]:])
    if light:
        return JointFit(X, Y, cam, robot=list(b.copy()))
    cond, Sinv, Vinv, Yk = bordered_condition_number(blocks)
    _check_condition(cond, lay["names"])
    # pixel degrees of freedom n − tr(J_pixᵀJ_pix H⁻¹) = n − P + Σ_k tr(Λ (H⁻¹)_kk), Λ the prior's
    # 1/σ², (H⁻¹)_kk = V_k⁻¹ + Y_kᵀ S⁻¹ Y_k
    Hbb = np.einsum("kii->i", Vinv) + np.einsum("kpi,pq,kqi->i", Yk, Sinv, Yk)
    dof = n_obs - P + float(prior_w2 @ Hbb)
    est_sigma = float(np.sqrt(float(r @ r) * sigma_px**2 / max(dof, 1.0)))
    unc = uncertainty_summary(Sinv, lay, intr, problem.eye_in_hand, sigma_px)
    return JointFit(X, Y, cam, _split_stations(r, stations, sigma_px), est_sigma, unc,
                    [make_transform(R, t) for R, t in zip(C.R, C.t)], list(b.copy()), cond, nfev, lay)
