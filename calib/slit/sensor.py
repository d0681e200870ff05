"""Sensor calibration (paper 1, eqs 1-10): ref_from_sensor from the measured inclinations
of the sensor axes, one sweep angle and one known point.

A sensor's frame ({s}) has z along the light, x along the sensor's long side, y = z × x, and
its origin at the centre of the field of view. The light plane is x = 0, so a measurement is
a pair (y, z), mm.

Sign of eq 6 (z-axis sweep)
---------------------------
Eq 6 prints ``R = Ry(90°) Rz(90°) Ry(φ) Rx(θ3) Rz(θ')``. Its sensor z axis is
``(cos θ3 cos φ, cos θ3 sin φ, −sin θ3)``: inclined by −θ3, i.e. *below* the horizontal
plane for a positive (upward, as the paper defines it) θ3. :func:`sensor_rotation` uses
``Rx(−θ3)``, the same sign correction that eq 1 makes with ``Ry(−θ1)``; then every axis has
its measured inclination. θ' = asin(sin θ1 / cos θ3) is unchanged by this.
"""

from __future__ import annotations

import numpy as np

from ..checks import check_array, check_transform
from ..errors import InputError
from ..transforms import apply_transform, make_transform, rot_x, rot_y, rot_z


def _check_angle(x, name: str) -> float:
    a = check_array(x, name, ())
    return float(a)


def sensor_rotation(theta1: float, theta2: float, theta3: float, phi: float, axis: str = "x", *,
                    tol: float = np.radians(1.0)) -> np.ndarray:
    """Rotation of ref_from_sensor from the measured axis inclinations and one sweep angle (eqs 1–6).

    Parameters
    ----------
    theta1, theta2, theta3 : float
        Inclinations of the sensor x, y and z axes above the horizontal plane (the ref XY
        plane), rad, upward positive: ``sin θ_i`` is the ref Z component of sensor axis i.
    phi : float
        Sweep angle, rad: the angle from the ref X axis to the horizontal projection of the
        sensor axis named by ``axis`` (counter-clockwise about ref Z).
    axis : {"x", "y", "z"}
        The sensor axis whose sweep was measured:

        - "x": eqs 1–4, ``R = Rz(φ) Ry(−θ1) Rx(θ')``, ``θ' = asin(sin θ2 / cos θ1)``;
        - "y": eq 5, ``R = Rz(φ − 90°) Rx(θ2) Ry(θ')``, ``θ' = −asin(sin θ1 / cos θ2)``;
        - "z": eq 6 with its sign corrected (module docstring),
          ``R = Ry(90°) Rz(90°) Ry(φ) Rx(−θ3) Rz(θ')``, ``θ' = asin(sin θ1 / cos θ3)``.
    tol : float
        The three inclinations are not independent: the Z components of three orthonormal
        axes satisfy ``sin²θ1 + sin²θ2 + sin²θ3 = 1``. Two of them and the sweep fix R up to
        one sign; the third angle (θ3 for "x" and "y", θ2 for "z") must agree with the other
        two to ``tol`` rad, and its sign chooses the branch ``θ'`` or ``π − θ'`` of the
        arcsine (the paper takes the principal branch, which makes that axis point upward).

    Returns
    -------
    R : ndarray, shape (3, 3)
        Rotation of ref_from_sensor: column i is sensor axis i in the ref frame. Its third row
        is ``(sin θ1, sin θ2, sin θ3)`` and the chosen column's horizontal part points at φ.

    Raises
    ------
    InputError
        An unknown ``axis``; impossible inclinations (``sin²`` of the two used exceeding 1);
        the third inclination disagreeing with them by more than ``tol``; or a vertical
        sweep axis (its sweep angle is undefined).
    """
    t1, t2, t3, ph = (_check_angle(v, n) for v, n in ((theta1, "theta1"), (theta2, "theta2"),
                                                        (theta3, "theta3"), (phi, "phi")))
    if axis not in ("x", "y", "z"):
        raise InputError(f"Expected `axis` to be 'x', 'y' or 'z', got {axis!r}")
    # (sweep axis, the other used angle, the dependent angle) for each variant
    used, other, dep, dep_name = {"x": (t1, t2, t3, "theta3"), "y": (t2, t1, t3, "theta3"),
                                  "z": (t3, t1, t2, "theta2")}[axis]
    c_used = np.cos(used)
    if abs(c_used) < 1e-9:
        raise InputError(f"the sweep axis {axis} is vertical (inclination {np.degrees(used):.6g} deg): "
                         "its sweep angle is undefined; measure the sweep of another axis")
    ratio = np.sin(other) / c_used
    if abs(ratio) > 1 + 1e-12:
        raise InputError(f"impossible inclinations: sin^2 of {np.degrees(used):.6g} deg and "
                         f"{np.degrees(other):.6g} deg add up to more than 1")
    ratio = float(np.clip(ratio, -1.0, 1.0))
    implied = float(np.arcsin(np.sqrt(max(0.0, 1.0 - np.sin(used) ** 2 - np.sin(other) ** 2))))
    if abs(abs(dep) - implied) > tol:
        raise InputError(f"`{dep_name}` = {np.degrees(dep):.6g} deg disagrees with the other inclinations, "
                         f"which imply |{dep_name}| = {np.degrees(implied):.6g} deg (sin^2 of the three "
                         "inclinations must add up to 1)")
    principal = np.arcsin(ratio)
    down = dep < 0  # the dependent axis points below the horizontal plane: other branch of asin
    if axis == "x":  # eqs 1-4
        tp = np.pi - principal if down else principal
        return rot_z(ph) @ rot_y(-t1) @ rot_x(tp)
    if axis == "y":  # eq 5
        tp = -principal
        tp = np.pi - tp if down else tp
        return rot_z(ph - np.pi / 2) @ rot_x(t2) @ rot_y(tp)
    tp = np.pi - principal if down else principal  # eq 6, with Rx(-theta3)
    return rot_y(np.pi / 2) @ rot_z(np.pi / 2) @ rot_y(ph) @ rot_x(-t3) @ rot_z(tp)


def sensor_translation(rotation, point_sensor, point_ref) -> np.ndarray:
    """Translation of ref_from_sensor from one known point measured by the sensor (eqs 7–10).

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        Rotation of ref_from_sensor (:func:`sensor_rotation`).
    point_sensor : array_like, shape (2,)
        The sensor's measurement (y, z) of the point, sensor frame, mm (x is always 0).
    point_ref : array_like, shape (3,)
        The point's known coordinates (X, Y, Z), ref frame, mm.

    Returns
    -------
    t : ndarray, shape (3,)
        (dx, dy, dz), mm: ``dx = X − r11 x − r12 y − r13 z`` and so on (eqs 8–10; eq 7 prints
        r31 where r13 is meant).
    """
    R = check_array(rotation, "rotation", (3, 3))
    yz = check_array(point_sensor, "point_sensor", (2,))
    P = check_array(point_ref, "point_ref", (3,))
    return P - R @ np.array([0.0, yz[0], yz[1]])


def sensor_transform(theta1: float, theta2: float, theta3: float, phi: float, point_sensor, point_ref, *,
                     axis: str = "x", tol: float = np.radians(1.0)) -> np.ndarray:
    """ref_from_sensor (eq 7) from the measured angles and one known point (eqs 1–10).

    Parameters are those of :func:`sensor_rotation` (angles in rad) and
    :func:`sensor_translation` (``point_sensor`` (2,) = (y, z) mm in the sensor frame,
    ``point_ref`` (3,) mm in the ref frame).

    Returns
    -------
    ref_from_sensor : ndarray, shape (4, 4)
    """
    R = sensor_rotation(theta1, theta2, theta3, phi, axis, tol=tol)
    return make_transform(R, sensor_translation(R, point_sensor, point_ref))


def sensor_to_ref(ref_from_sensor, points_sensor) -> np.ndarray:
    """Map sensor measurements (y, z), with x = 0, into the ref frame (eq 7).

    Parameters
    ----------
    ref_from_sensor : array_like, shape (4, 4)
    points_sensor : array_like, shape (N, 2)
        (y, z) in the light plane, sensor frame, mm.

    Returns
    -------
    points_ref : ndarray, shape (N, 3)
        (X, Y, Z), ref frame, mm.
    """
    T = check_transform(ref_from_sensor, "ref_from_sensor")
    yz = check_array(points_sensor, "points_sensor", (None, 2))
    return apply_transform(T, np.column_stack([np.zeros(len(yz)), yz]))


def light_plane(ref_from_sensor) -> np.ndarray:
    """The sensor's light plane (sensor x = 0) in the ref frame, as in eq 31.

    Parameters
    ----------
    ref_from_sensor : array_like, shape (4, 4)

    Returns
    -------
    plane : ndarray, shape (4,)
        (a, b, c, d) with ``a X + b Y + c Z + d = 0`` for ref points (X, Y, Z) in mm;
        (a, b, c) is the sensor x axis (a unit vector).
    """
    T = check_transform(ref_from_sensor, "ref_from_sensor")
    n = T[:3, 0]
    return np.append(n, -n @ T[:3, 3])
