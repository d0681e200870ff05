"""The 3-D pose (paper 1, section 4, eqs 29-63).

The exact model (:func:`intersect`, eqs 31-49) is where each moved feature line meets its
sensor's light plane. Its derivative A at the nominal pose (:func:`jacobian`, eq 62) gives the
paper's linearised pose ``u = A⁺ v`` (eq 63), with A⁺ computed once per setup
(:class:`SlitSetup`). :meth:`SlitSetup.estimate` returns that linear solution
(``method="linear"``) or refines it by Gauss-Newton on the exact model (``"refined"``, the
default). The pose is ``ref_from_body``, with rotation ``Rz(alpha) Ry(beta) Rx(gamma)``
(eq 29): paper 1's alpha, beta, gamma are calib's z-y-x Euler angles tilt, swing, spin.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ..checks import check_array, check_transform
from ..errors import DegenerateConfigurationError, InputError
from ..transforms import euler_zyx_from_matrix, make_transform, matrix_from_euler_zyx, rot_x, rot_y, rot_z, skew
from .sensor import sensor_to_ref

#: Names of the six pose parameters, in the order of the columns of A (eq 62).
PARAMETERS = ("alpha", "beta", "gamma", "dx", "dy", "dz")
#: Names of the z-y-x Euler angles of ref_from_body, ``R = Rz(tilt) Ry(swing) Rx(spin)``: the
#: same angles as PARAMETERS[:3] (paper 1's alpha, beta, gamma of eq 29).
EULER_ZYX_NAMES = ("tilt", "swing", "spin")
#: The pose methods: "linear" (the paper's, eq 63) and "refined" (the exact model, eqs 47-49).
METHODS = ("linear", "refined")
#: Singular values of the column-equilibrated A below this fraction of the largest count as zero.
RANK_TOLERANCE = 1e-10
#: Condition number of the column-equilibrated A above which a setup carries a warning.
CONDITION_WARNING = 1e4
#: |cos| of the angle between a feature line and its light plane's normal below which the
#: line counts as parallel to the plane (the intersection does not exist).
PARALLEL_TOLERANCE = 1e-9


class LineParallelToPlaneError(DegenerateConfigurationError):
    """A feature line is parallel to its sensor's light plane: they do not intersect (eq 43
    divides by zero)."""


def _check_planes_lines(planes, lines) -> tuple[np.ndarray, np.ndarray]:
    pl = check_array(planes, "planes", (None, 4))
    L = check_array(lines, "lines", (None, 2, 3))
    if len(pl) != len(L):
        raise InputError(f"Expected `planes` and `lines` to have the same number of sensors S, "
                         f"got {len(pl)} and {len(L)}")
    if len(pl) == 0:
        raise InputError("Expected at least one sensor, got S = 0")
    norms = np.linalg.norm(pl[:, :3], axis=1)
    if (norms == 0).any():
        i = int(np.flatnonzero(norms == 0)[0])
        raise InputError(f"plane {i + 1} has a zero normal (a, b, c) = (0, 0, 0)")
    lengths = np.linalg.norm(L[:, 1] - L[:, 0], axis=1)
    if (lengths == 0).any():
        i = int(np.flatnonzero(lengths == 0)[0])
        raise InputError(f"feature line {i + 1} has a = b = {L[i, 0].tolist()}: the two feature points must differ")
    return pl / norms[:, None], L


def _pose_parts(ref_from_body):
    if ref_from_body is None:
        return np.eye(3), np.zeros(3)
    T = check_transform(ref_from_body, "ref_from_body")
    return T[:3, :3], T[:3, 3]


def _intersect(pl: np.ndarray, L: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Eqs 36-46: body points (S, 3) and line parameters k (S,), with w = R u (S, 3)."""
    n, d = pl[:, :3], pl[:, 3]
    a, u = L[:, 0], L[:, 1] - L[:, 0]
    n_body = n @ R  # (a', b', c') of eq 37: Rᵀ n
    d_body = n @ t + d  # d' of eq 37
    den = np.einsum("ij,ij->i", n_body, u)
    cosang = np.abs(den) / np.linalg.norm(u, axis=1)
    if (cosang < PARALLEL_TOLERANCE).any():
        i = int(np.flatnonzero(cosang < PARALLEL_TOLERANCE)[0])
        raise LineParallelToPlaneError(
            f"feature line {i + 1} is parallel to the light plane of sensor {i + 1} "
            f"(angle {np.degrees(np.arcsin(min(1.0, cosang[i]))):.3g} deg): they do not intersect; "
            "turn the sensor so that its light crosses the line")
    k = -(np.einsum("ij,ij->i", n_body, a) + d_body) / den  # eq 43
    return a + k[:, None] * u, k  # eqs 44-46


def intersect(planes, lines, ref_from_body=None) -> np.ndarray:
    """The exact measurement model: where each moved feature line meets its light plane (eqs 31–49).

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d), ``a X + b Y + c Z + d = 0`` in the ref frame, mm (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b of each sensor's feature line, body frame, mm (eq 38).
    ref_from_body : array_like, shape (4, 4), optional
        The body pose (eq 30); the nominal pose (identity) by default.

    Returns
    -------
    points_ref : ndarray, shape (S, 3)
        The measured points (X_i, Y_i, Z_i), ref frame, mm (eqs 47–49).

    Raises
    ------
    LineParallelToPlaneError
        A moved feature line is parallel to its light plane.
    """
    pl, L = _check_planes_lines(planes, lines)
    R, t = _pose_parts(ref_from_body)
    p_body, _ = _intersect(pl, L, R, t)
    return p_body @ R.T + t


def _euler_derivatives(e: np.ndarray) -> np.ndarray:
    """∂R/∂(alpha, beta, gamma), shape (3, 3, 3), of R = Rz(alpha) Ry(beta) Rx(gamma)."""
    Rz, Ry, Rx = rot_z(e[0]), rot_y(e[1]), rot_x(e[2])
    ex, ey, ez = np.eye(3)
    return np.array([skew(ez) @ Rz @ Ry @ Rx, Rz @ Ry @ skew(ey) @ Rx, Rz @ Ry @ Rx @ skew(ex)])


def _jacobian_at(pl: np.ndarray, L: np.ndarray, e: np.ndarray, t: np.ndarray) -> np.ndarray:
    R = matrix_from_euler_zyx(*e)
    p_body, _ = _intersect(pl, L, R, t)
    n = pl[:, :3]
    w = (L[:, 1] - L[:, 0]) @ R.T  # moved line directions, ref frame
    dR = _euler_derivatives(e)
    rows = []
    for i in range(len(pl)):
        M = np.eye(3) - np.outer(w[i], n[i]) / (n[i] @ w[i])  # projection onto the plane along the line
        J_rot = np.column_stack([M @ (dR[j] @ p_body[i]) for j in range(3)])
        rows.append(np.hstack([J_rot, M]))
    return np.vstack(rows)


def jacobian(planes, lines, ref_from_body=None) -> np.ndarray:
    """A of eq 62: the derivatives of the measured points with respect to the pose, derived
    from the geometry.

    Differentiating eqs 43–49: the measured point is ``P = R (a + k u) + t`` with
    ``n·P + d = 0``. A change (dR, dt) moves the body point p_b = a + k u to
    ``dR p_b + dt`` and changes k so that P stays in the plane, which gives

        dP = M (dR p_b + dt),   M = I − w nᵀ / (n·w),   w = R u,

    the projection onto the light plane along the moved line. At the nominal pose,
    ``dR p_b = ω × p_b`` with ω = (γ, β, α) for the z-y-x angles. Each sensor contributes
    three rows (dX_i, dY_i, dZ_i), of which only two are independent (eqs 53–61): the
    point stays in its plane.

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes, ref frame (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b, body frame, mm.
    ref_from_body : array_like, shape (4, 4), optional
        Pose at which to differentiate (default: the nominal pose, as in the paper). Its
        rotation is parameterised by its z-y-x Euler angles.

    Returns
    -------
    A : ndarray, shape (3 S, 6)
        Rows X_1, Y_1, Z_1, X_2, ...; columns alpha, beta, gamma (mm/rad) and dx, dy, dz (mm/mm).
    """
    pl, L = _check_planes_lines(planes, lines)
    R, t = _pose_parts(ref_from_body)
    return _jacobian_at(pl, L, np.array(euler_zyx_from_matrix(R)), t)


def _rank_and_condition(A: np.ndarray) -> tuple[int, float, np.ndarray, np.ndarray]:
    """Numerical rank and 2-norm condition number of the column-equilibrated A, its
    singular values, and the null direction (6,) of A (unit, in the original columns)."""
    scale = np.linalg.norm(A, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    _, s, Vt = np.linalg.svd(A / scale, full_matrices=False)
    rank = int(np.sum(s > s[0] * RANK_TOLERANCE)) if s[0] > 0 else 0
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    null = Vt[-1] / scale
    return rank, cond, s, null / np.linalg.norm(null)


def _parallel_pairs(L: np.ndarray) -> list:
    u = L[:, 1] - L[:, 0]
    u = u / np.linalg.norm(u, axis=1)[:, None]
    return [(i, j) for i, j in itertools.combinations(range(len(u)), 2) if np.linalg.norm(np.cross(u[i], u[j])) < 1e-9]


@dataclass
class SlitPose:
    """The body pose from slit sensors: the paper's linear solution (eq 63) or its refinement
    on the exact model (eqs 47-49).

    Attributes
    ----------
    ref_from_body : ndarray, shape (4, 4)
        ʳ_bT: ``p_ref = ref_from_body @ p_body``, mm. The identity at the nominal pose.
    euler_zyx : ndarray, shape (3,)
        The estimated angle parameters (alpha, beta, gamma), rad, the columns of A (eq 62):
        the rotation of ref_from_body is exactly ``Rz(alpha) Ry(beta) Rx(gamma)`` (eq 29),
        for both methods. They are the z-y-x Euler angles (tilt, swing, spin) of
        :attr:`euler_zyx_deg`, up to the principal range (|beta| <= 90°, angles in (-180°, 180°]).
    translation : ndarray, shape (3,)
        (dx, dy, dz), ref frame, mm.
    method : str
        What was run: "linear" (the paper's ``u = A⁺ v``) or "refined" (Gauss–Newton on the
        exact model, eqs 47–49, from the linear solution). "linear" also when "refined" was
        asked for and did not converge (see ``converged`` and ``warnings``).
    rank : int
        Of A at the nominal pose (6).
    condition_number : float
        Of A after column equilibration (unit-free).
    noise_gain : ndarray, shape (6,)
        Row norms of A⁺: the standard deviation of each parameter (rad, rad, rad, mm, mm, mm)
        per mm of independent noise on every measured coordinate.
    residuals : ndarray, shape (S, 3)
        Measured minus modelled points at the estimate (exact model, eqs 47–49), ref frame, mm.
        For "linear" they include the linearisation error.
    rms_mm : float
        RMS of the residual vectors' lengths, mm.
    iterations : int
        Gauss–Newton steps taken (0 when only "linear" was asked for).
    converged : bool
        False when "refined" was asked for and did not converge (the linear solution is
        then reported); True otherwise.
    sensors : list of str
    warnings : list of str
    """

    ref_from_body: np.ndarray
    euler_zyx: np.ndarray
    translation: np.ndarray
    method: str
    rank: int
    condition_number: float
    noise_gain: np.ndarray
    residuals: np.ndarray
    rms_mm: float
    iterations: int
    converged: bool
    sensors: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def euler_zyx_deg(self) -> dict:
        """z-y-x Euler angles of ref_from_body's rotation, degrees:
        ``R = Rz(tilt) Ry(swing) Rx(spin)`` (exact, from the matrix; swing in [-90°, 90°])."""
        a, b, g = np.degrees(euler_zyx_from_matrix(self.ref_from_body[:3, :3]))
        return {"tilt": float(a), "swing": float(b), "spin": float(g)}

    def to_dict(self) -> dict:
        """JSON-ready dict: lengths in mm, angles in degrees.

        ``euler_zyx_deg`` holds ``tilt``, ``swing``, ``spin``; ``noise_gain`` holds
        ``tilt_deg_per_mm``, ``swing_deg_per_mm``, ``spin_deg_per_mm`` and ``dx_mm_per_mm``, ...
        """
        gain = {f"{p}_deg_per_mm": float(np.degrees(g)) for p, g in zip(EULER_ZYX_NAMES, self.noise_gain[:3])}
        gain.update({f"{p}_mm_per_mm": float(g) for p, g in zip(PARAMETERS[3:], self.noise_gain[3:])})
        return {"ref_from_body": self.ref_from_body.tolist(), "euler_zyx_deg": self.euler_zyx_deg,
                "translation_mm": self.translation.tolist(), "method": self.method, "rank": self.rank,
                "condition_number": self.condition_number, "noise_gain": gain,
                "residuals_mm": self.residuals.tolist(), "rms_mm": self.rms_mm, "iterations": self.iterations,
                "converged": self.converged, "sensors": list(self.sensors), "warnings": list(self.warnings)}

    def summary(self) -> str:
        """A few lines for the terminal."""
        e = self.euler_zyx_deg
        if self.method == "refined":
            how = f" ({self.iterations} Gauss-Newton steps on the exact model, eqs 47-49)"
        else:
            how = " (u = A+ v, eq 63" + ("" if self.converged else "; the refinement did not converge") + ")"
        lines = [f"method {self.method}{how}",
                 f"euler z-y-x deg: tilt {e['tilt']:.6f}  swing {e['swing']:.6f}  spin {e['spin']:.6f}",
                 "translation mm:  dx {:.6f}  dy {:.6f}  dz {:.6f}".format(*self.translation),
                 f"rank(A) {self.rank}, condition number {self.condition_number:.4g} (column-equilibrated)",
                 "noise gain per mm: tilt {:.4g} deg, swing {:.4g} deg, spin {:.4g} deg, dx {:.4g}, dy {:.4g}, "
                 "dz {:.4g} mm".format(*np.degrees(self.noise_gain[:3]), *self.noise_gain[3:]),
                 f"residuals (measured - model) rms {self.rms_mm:.3g} mm",
                 "ref_from_body:"]
        lines += ["  " + " ".join(f"{v:12.6f}" for v in row) for row in self.ref_from_body]
        return "\n".join(lines)


class SlitSetup:
    """The sensors of a cell and their feature lines, with A and A⁺ computed once (section 4).

    The paper computes A⁺ off-line, once per setup (after eq 63); :meth:`estimate` then
    costs one matrix-vector product per measurement (``method="linear"``).

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d) in the ref frame (eq 31); stored with unit normals.
    lines : array_like, shape (S, 2, 3)
        Feature points a, b of each sensor's feature line, body frame, mm.
    names : list of str, optional
        Sensor names (default s1, s2, ...).
    ref_from_sensor : list of (4, 4) arrays or None, optional
        Each sensor's calibration, where known (needed to map (y, z) measurements).
    robot_from_ref : array_like, shape (4, 4), optional
        The robot base frame's relation to ref (eqs 64–65), identity by default.

    Attributes
    ----------
    planes : ndarray (S, 4)
    lines : ndarray (S, 2, 3)
    points_nominal : ndarray (S, 3)
        The measured points at the nominal pose, ref mm (the k_i10 terms of eqs 53–61).
    A : ndarray (3 S, 6)
        :func:`jacobian` at the nominal pose.
    A_pinv : ndarray (6, 3 S)
        ``(Aᵀ A)⁻¹ Aᵀ`` (eq 63).
    rank : int
    condition_number : float
        Of A after column equilibration.
    singular_values : ndarray (6,)
        Of the column-equilibrated A.
    noise_gain : ndarray (6,)
        Row norms of A⁺ (see :class:`SlitPose`).
    warnings : list of str

    Raises
    ------
    DegenerateConfigurationError
        rank(A) < 6: the sensors do not determine the pose.
    LineParallelToPlaneError
        A feature line is parallel to its light plane.
    """

    def __init__(self, planes, lines, *, names=None, ref_from_sensor=None, robot_from_ref=None):
        self.planes, self.lines = _check_planes_lines(planes, lines)
        S = len(self.planes)
        self.names = [f"s{i + 1}" for i in range(S)] if names is None else [str(n) for n in names]
        if len(self.names) != S:
            raise InputError(f"Expected {S} sensor names, got {len(self.names)}")
        if len(set(self.names)) != S:
            raise InputError(f"sensor names must be distinct, got {self.names}")
        self.ref_from_sensor = [None] * S if ref_from_sensor is None else [
            None if T is None else check_transform(T, f"ref_from_sensor[{i}]") for i, T in enumerate(ref_from_sensor)]
        if len(self.ref_from_sensor) != S:
            raise InputError(f"Expected {S} ref_from_sensor entries, got {len(self.ref_from_sensor)}")
        self.robot_from_ref = np.eye(4) if robot_from_ref is None else check_transform(robot_from_ref,
                                                                                        "robot_from_ref")
        self.points_nominal = _intersect(self.planes, self.lines, np.eye(3), np.zeros(3))[0]
        self.A = _jacobian_at(self.planes, self.lines, np.zeros(3), np.zeros(3))
        self.rank, self.condition_number, self.singular_values, null = _rank_and_condition(self.A)
        if self.rank < 6:
            pairs = _parallel_pairs(self.lines)
            par = ("; feature lines " + ", ".join(f"{self.names[i]}-{self.names[j]}" for i, j in pairs)
                   + " are parallel") if pairs else ""
            motion = ", ".join(f"{v:+.3f}" for v in np.round(null, 3) + 0.0)
            raise DegenerateConfigurationError(
                f"rank(A) = {self.rank} < 6 with {S} sensors: the feature lines do not fix the body pose{par}; "
                f"the motion (alpha, beta, gamma, dx, dy, dz) ~ ({motion}) (rad, mm) changes no measurement. "
                "Parallel or symmetric feature lines lose rank (paper 1, section 4): add a sensor whose "
                "feature line is not parallel to the others, or choose other feature lines",
                rank=self.rank, condition_number=self.condition_number)
        self.A_pinv = np.linalg.solve(self.A.T @ self.A, self.A.T)  # eq 63
        self.noise_gain = np.linalg.norm(self.A_pinv, axis=1)
        self.warnings = []
        if self.condition_number > CONDITION_WARNING:
            self.warnings.append(f"A is near-singular (condition number {self.condition_number:.3g}): the pose is "
                                 "sensitive to noise; move the sensors or add one")

    def __len__(self) -> int:
        return len(self.planes)

    def predict(self, ref_from_body) -> np.ndarray:
        """The exact measured points (S, 3), ref mm, for a body pose (4, 4) (:func:`intersect`)."""
        R, t = _pose_parts(ref_from_body)
        p_body, _ = _intersect(self.planes, self.lines, R, t)
        return p_body @ R.T + t

    def points_from_sensor(self, measurements_yz) -> np.ndarray:
        """Sensor measurements (S, 2) = (y, z) mm, one per sensor, mapped to the ref frame (S, 3)."""
        yz = check_array(measurements_yz, "measurements_yz", (len(self), 2))
        out = np.empty((len(self), 3))
        for i, T in enumerate(self.ref_from_sensor):
            if T is None:
                raise InputError(f"sensor {self.names[i]} has no ref_from_sensor: its (y, z) measurement cannot be "
                                 "mapped to the ref frame")
            out[i] = sensor_to_ref(T, yz[i:i + 1])[0]
        return out

    def estimate(self, points_ref, method: str = "refined", *, max_iterations: int = 50,
                 tol: float = 1e-12) -> SlitPose:
        """The body pose from the measured points.

        Parameters
        ----------
        points_ref : array_like, shape (S, 3)
            The measured points, ref frame, mm, in the order of the sensors.
        method : {"refined", "linear"}
            "linear": the paper's ``u = A⁺ v`` with ``v = P − P_nominal`` (eqs 62–63);
            "refined" (default): Gauss–Newton on the exact model (eqs 47–49), started from
            the linear solution, with the Jacobian of :func:`jacobian` at the current pose,
            until the largest step is below ``tol`` (rad, and mm relative to the body size).
            Should it not converge (or leave the model's domain: a moved line parallel to its
            plane), the linear solution is returned, with ``method="linear"``,
            ``converged=False`` and a warning: "refined" works wherever "linear" does.
        max_iterations : int
        tol : float

        Returns
        -------
        SlitPose
        """
        method = _method(method)
        P = check_array(points_ref, "points_ref", (len(self), 3))
        notes = list(self.warnings)
        off = np.abs(np.einsum("ij,ij->i", P, self.planes[:, :3]) + self.planes[:, 3])
        size = max(1.0, float(np.abs(self.points_nominal).max()))
        for i in np.flatnonzero(off > 1e-6 * size + 1e-3):
            notes.append(f"the point of sensor {self.names[i]} is {off[i]:.3g} mm off its light plane")
        u = self.A_pinv @ (P - self.points_nominal).ravel()  # eq 63
        e, t = u[:3].copy(), u[3:].copy()
        iterations, converged = 0, True
        if method == "refined":
            scale = np.concatenate([np.ones(3), np.full(3, size)])
            iterations, found, failure = self._refine(P, e, t, scale, max_iterations, tol)
            if found is None:
                converged, method = False, "linear"
                notes.append(f"the refinement (Gauss-Newton on the exact model) {failure}: the linear solution "
                             "(u = A+ v, eq 63) is reported")
            else:
                e, t = found
        T = make_transform(matrix_from_euler_zyx(*e), t)
        residuals = P - self.predict(T)
        return SlitPose(ref_from_body=T, euler_zyx=e, translation=t, method=method, rank=self.rank,
                        condition_number=self.condition_number, noise_gain=self.noise_gain.copy(),
                        residuals=residuals, rms_mm=float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=1)))),
                        iterations=iterations, converged=converged, sensors=list(self.names), warnings=notes)

    def _refine(self, P: np.ndarray, e: np.ndarray, t: np.ndarray, scale: np.ndarray, max_iterations: int,
                tol: float) -> tuple[int, tuple | None, str]:
        """Gauss–Newton on the exact model from (e, t): (steps, (e, t) or None, why it failed)."""
        steps = 0
        try:
            with np.errstate(over="raise", divide="raise", invalid="raise"):
                for steps in range(1, max_iterations + 1):  # noqa: B007 -- the count is returned
                    R = matrix_from_euler_zyx(*e)
                    p_body, _ = _intersect(self.planes, self.lines, R, t)
                    r = (P - (p_body @ R.T + t)).ravel()
                    J = _jacobian_at(self.planes, self.lines, e, t)
                    step = np.linalg.lstsq(J, r, rcond=None)[0]
                    e, t = e + step[:3], t + step[3:]
                    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(t))):
                        return steps, None, f"diverged after {steps} steps"
                    if np.max(np.abs(step) / scale) < tol:
                        return steps, (e, t), ""
        except LineParallelToPlaneError:
            return steps, None, f"moved a feature line parallel to its light plane at step {steps}"
        except (FloatingPointError, np.linalg.LinAlgError):
            return steps, None, f"diverged after {steps} steps"
        return steps, None, f"did not converge in {max_iterations} steps"


def _method(method: str) -> str:
    """``method`` checked: one of :data:`METHODS`."""
    if method not in METHODS:
        raise InputError(f"Expected `method` to be one of {', '.join(METHODS)}, got {method!r}")
    return method


def estimate_pose_3d(planes, lines, points_ref, method: str = "refined", **options) -> SlitPose:
    """The 3-D body pose from S slit sensors (section 4): ``SlitSetup(planes, lines).estimate(points_ref, method)``.

    Parameters
    ----------
    planes : array_like, shape (S, 4)
        Light planes (a, b, c, d), ref frame (eq 31).
    lines : array_like, shape (S, 2, 3)
        Feature points a, b, body frame, mm.
    points_ref : array_like, shape (S, 3)
        Measured points, ref frame, mm.
    method : {"refined", "linear"}
        As for :meth:`SlitSetup.estimate`.
    **options
        ``max_iterations``, ``tol`` of :meth:`SlitSetup.estimate`.

    Returns
    -------
    SlitPose

    Raises
    ------
    DegenerateConfigurationError
        rank(A) < 6.
    """
    method = _method(method)
    return SlitSetup(planes, lines).estimate(points_ref, method, **options)
