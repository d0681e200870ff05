"""The 2-D pose (paper 1, section 3, eqs 11-28): the planar pose (θ, dx, dy) of a body in
closed form from two sensors that each see a feature line."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import check_array
from ..errors import DegenerateConfigurationError
from ..transforms import make_transform, rot_z


class HorizontalFeatureLineError(DegenerateConfigurationError):
    """2-D pose: a feature line is horizontal (z_a = z_b), so under planar motion the
    measured Z does not fix the point on the line (section 3, the assumption under eqs 16, 18)."""


@dataclass(frozen=True)
class Pose2D:
    """Planar pose of the body: rotation θ about ref Z and translation (dx, dy) (eqs 23–24).

    Unpacks as ``theta, dx, dy`` (rad, mm, mm).
    """

    theta: float
    dx: float
    dy: float

    def __iter__(self):
        return iter((self.theta, self.dx, self.dy))

    @property
    def ref_from_body(self) -> np.ndarray:
        """ref_from_body (4, 4) of eq 23."""
        return make_transform(rot_z(self.theta), [self.dx, self.dy, 0.0])


def estimate_pose_2d(lines, points_ref) -> Pose2D:
    """Planar pose from two sensors that each see a feature line (section 3, eqs 11–28).

    Planar motion keeps Z, so the measured point of sensor i lies on its feature line at
    body height ``z_i = Z_i`` (eqs 13–22, with the cases ``y_a = y_b`` included); the two
    body points and the two measured points then give θ, dx, dy in closed form (eqs 25–28,
    with eq 26 corrected: ``sθ = [(x1−x2)(Y1−Y2) − (y1−y2)(X1−X2)] / [(x1−x2)² + (y1−y2)²]``).
    θ is ``atan2(sθ, cθ)``, and dx, dy follow from point 1 (eqs 27–28).

    Parameters
    ----------
    lines : array_like, shape (2, 2, 3)
        Feature points a–b (sensor 1) and c–d (sensor 2), body frame, mm.
    points_ref : array_like, shape (2, 3)
        The measured points (X, Y, Z), ref frame, mm (eq 11).

    Returns
    -------
    Pose2D
        θ (rad), dx, dy (mm): ``P_ref = Rz(θ) p_body + (dx, dy, 0)``.

    Raises
    ------
    HorizontalFeatureLineError
        A feature line has z_a = z_b.
    DegenerateConfigurationError
        The two body points coincide in XY (θ undefined).
    """
    L = check_array(lines, "lines", (2, 2, 3))
    P = check_array(points_ref, "points_ref", (2, 3))
    body = np.empty((2, 3))
    for i in range(2):
        a, b = L[i]
        dz = b[2] - a[2]
        if abs(dz) <= 1e-12 * max(1.0, np.abs(L[i]).max()):
            raise HorizontalFeatureLineError(
                f"feature line {i + 1} is horizontal (z_a = z_b = {a[2]:.6g} mm): under planar motion the "
                "measured Z does not fix the point on it; choose a feature line that is not parallel to the XY plane")
        body[i] = a + (P[i, 2] - a[2]) / dz * (b - a)  # eqs 15-16 (and 19-22): the point at z = Z_i
    d_body, d_ref = body[0] - body[1], P[0] - P[1]
    den = d_body[0] ** 2 + d_body[1] ** 2
    if den <= 1e-24 * max(1.0, np.abs(body).max()) ** 2:
        raise DegenerateConfigurationError("the two measured body points coincide in XY: the rotation is undefined; "
                                           "use feature lines farther apart")
    c = (d_body[0] * d_ref[0] + d_body[1] * d_ref[1]) / den  # eq 25
    s = (d_body[0] * d_ref[1] - d_body[1] * d_ref[0]) / den  # eq 26, corrected
    theta = float(np.arctan2(s, c))
    ct, st = np.cos(theta), np.sin(theta)
    x1, y1 = body[0, 0], body[0, 1]
    return Pose2D(theta=theta, dx=float(P[0, 0] - ct * x1 + st * y1),  # eq 27
                  dy=float(P[0, 1] - st * x1 - ct * y1))  # eq 28
