"""Robot controllers' pose conventions, in one place: the rotation forms of KUKA, ABB, UR, FANUC,
Yaskawa, Stäubli and ROS, both ways, and the pose literals a controller prints
(docs/file-formats.md, "Controller frames").

Each convention is a pair of functions, matrix to numbers and numbers to matrix, on scipy's
:class:`~scipy.spatial.transform.Rotation`:

- :func:`zyx_deg_from_matrix` / :func:`matrix_from_zyx_deg`: ``R = Rz(a) Ry(b) Rx(c)``, degrees:
  KUKA (A, B, C), FANUC (R, P, W: W about x, P about y, R about z), Yaskawa (Rz, Ry, Rx) and, in
  radians, URDF's fixed-axis roll-pitch-yaw (``rpy`` = (c, b, a));
- :func:`xyz_deg_from_matrix` / :func:`matrix_from_xyz_deg`: ``R = Rx(a) Ry(b) Rz(c)``, degrees:
  Stäubli VAL3 (rx, ry, rz);
- :func:`quaternion_wxyz_from_matrix` / :func:`matrix_from_quaternion_wxyz`: a unit quaternion
  (w, x, y, z) with the sign that makes the first nonzero of w, x, y, z positive: ABB (q1 = w),
  and ROS in (x, y, z, w) order;
- :func:`rotvec_from_matrix` / :func:`matrix_from_rotvec`: the rotation vector (axis × angle,
  rad): UR.

:func:`parse_pose_literal` reads one pose as the controller writes it: KUKA ``{X …,Y …,Z …,A …,B
…,C …}`` (E6POS, FRAME, POS; S, T and external axes ignored), ABB ``[[x,y,z],[q1,q2,q3,q4]]``
(robtarget, pose or tooldata's tframe), UR ``p[x,y,z,rx,ry,rz]`` (m, rad) and FANUC ``X … Y … Z
… W … P … R …`` (mm, deg).
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from ..checks import COORDINATE_LIMIT, NUMBER_LIMIT, brief
from ..errors import InputError
from ..transforms import make_transform, rotation_class

#: Controller literal forms read by :func:`parse_pose_literal`.
LITERAL_FORMS = ("kuka", "abb", "ur", "fanuc")
#: Largest |1 − length| of an ABB quaternion as read (ABB prints 4 to 6 decimals).
QUATERNION_LENGTH_TOL = 1e-3


#: For an Euler set R = R_i(a) R_j(b) R_k(c): (sin a, cos a) up to a factor cos b, from R.
_FIRST_ANGLE = {"ZYX": lambda R: (R[1, 0], R[0, 0]), "XYZ": lambda R: (-R[1, 2], R[2, 2])}
#: c from the row j of R_i(a)ᵀ R, which is R_k(c)'s row j.
_THIRD_ANGLE = {"ZYX": lambda M: np.arctan2(-M[1, 2], M[1, 1]), "XYZ": lambda M: np.arctan2(M[1, 0], M[1, 1])}


def _euler(R: np.ndarray, seq: str) -> np.ndarray:
    """Euler angles (deg) of R for ``seq`` ("ZYX" or "XYZ", intrinsic), exact to rounding everywhere.

    scipy's angles, made consistent with R near gimbal lock: within 1e-7 rad of it scipy takes
    the lock as exact (the third angle set to zero, with a warning), so that the matrix rebuilt
    from its angles is off by about twice the distance from the lock (3e-8 rad at 1e-6°). There
    the first angle is taken from R's entries (``atan2(sin a cos b, cos a cos b)``, unless cos b
    is 0 to rounding) and, always, the other two from ``R_i(a)ᵀ R = R_j(b) R_k(c)``, so that the
    three angles give R back to ~1e-15 (at the lock itself only a ∓ c is fixed; c is then scipy's
    choice, near 0)."""
    Rotation = rotation_class()
    R = np.asarray(R, float)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        r = Rotation.from_matrix(R)
        a = r.as_euler(seq)[0]
    if caught:  # scipy's gimbal lock
        s, c = _FIRST_ANGLE[seq](r.as_matrix())
        if np.hypot(s, c) > 1e-14:
            a = np.arctan2(s, c)
    M = (Rotation.from_euler(seq[0], a).inv() * r).as_matrix()
    c = _THIRD_ANGLE[seq](M)
    b = (Rotation.from_matrix(M) * Rotation.from_euler(seq[2], c).inv()).as_rotvec()["XYZ".index(seq[1])]
    return np.degrees([a, b, c])


def zyx_deg_from_matrix(R: np.ndarray) -> np.ndarray:
    """(a, b, c) deg with ``R = Rz(a) Ry(b) Rx(c)``, b in [−90, 90] (KUKA A, B, C; FANUC R, P, W).

    At b = ±90° (gimbal lock) only a ∓ c is fixed; c is then 0."""
    return _euler(R, "ZYX")


def matrix_from_zyx_deg(a: float, b: float, c: float) -> np.ndarray:
    """``Rz(a) Ry(b) Rx(c)`` (3, 3), angles in degrees."""
    return rotation_class().from_euler("ZYX", [a, b, c], degrees=True).as_matrix()


def xyz_deg_from_matrix(R: np.ndarray) -> np.ndarray:
    """(a, b, c) deg with ``R = Rx(a) Ry(b) Rz(c)``, b in [−90, 90] (Stäubli rx, ry, rz)."""
    return _euler(R, "XYZ")


def matrix_from_xyz_deg(a: float, b: float, c: float) -> np.ndarray:
    """``Rx(a) Ry(b) Rz(c)`` (3, 3), angles in degrees."""
    return rotation_class().from_euler("XYZ", [a, b, c], degrees=True).as_matrix()


def quaternion_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of R, signed so that its first nonzero element is positive
    (w ≥ 0; q and −q are one rotation)."""
    x, y, z, w = rotation_class().from_matrix(np.asarray(R, float)).as_quat()
    q = np.array([w, x, y, z])
    first = q[np.flatnonzero(np.abs(q) > 1e-15)[0]]
    return -q if first < 0 else q


def matrix_from_quaternion_wxyz(q) -> np.ndarray:
    """Rotation (3, 3) of a unit quaternion (w, x, y, z); its length must be 1 to
    :data:`QUATERNION_LENGTH_TOL` (InputError otherwise), and it is normalised."""
    q = np.asarray(q, float)
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > QUATERNION_LENGTH_TOL:
        raise InputError(f"quaternion (q1, q2, q3, q4) = {q.tolist()} has length {n:.6g}, expected 1: "
                         "not a rotation")
    w, x, y, z = q / n
    return rotation_class().from_quat([x, y, z, w]).as_matrix()


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, rad), angle in [0, π] (UR rx, ry, rz)."""
    return rotation_class().from_matrix(np.asarray(R, float)).as_rotvec()


def matrix_from_rotvec(v) -> np.ndarray:
    """Rotation (3, 3) of a rotation vector (rad); a length over 2π is an InputError (degrees?)."""
    v = np.asarray(v, float)
    if float(np.linalg.norm(v)) > 2 * np.pi + 1e-9:
        raise InputError(f"rotation vector {v.tolist()} has length {np.linalg.norm(v):.6g} rad, over 2π: "
                         "a UR rotation vector is in radians")
    return rotation_class().from_rotvec(v).as_matrix()


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_KUKA_FIELD = re.compile(rf"\b([A-Z]\w*)\s+({_NUMBER}|'[^']*')", re.IGNORECASE)
_FANUC_FIELD = re.compile(rf"\b([XYZWPR])\s*[=:]?\s*({_NUMBER})(?:\s*(?:mm|deg))?", re.IGNORECASE)


def literal_form(text: str) -> str:
    """Which controller's literal ``text`` is: "kuka" (``{X …}``), "abb" (``[[…],[…]…]``),
    "ur" (``p[…]``) or "fanuc" (``X … W … P … R …``); InputError for none of them."""
    s = text.strip()
    if s.startswith("{"):
        return "kuka"
    if s.startswith("[["):
        return "abb"
    if s.lower().startswith("p["):
        return "ur"
    if re.match(r"(?i)X\s*[=:]?\s*[-+.\d]", s):
        return "fanuc"
    raise InputError(f"pose {brief(s)} is not a controller pose: expected KUKA {{X …,Y …,Z …,A …,B …,C …}}, "
                     "ABB [[x,y,z],[q1,q2,q3,q4]], UR p[x,y,z,rx,ry,rz] or FANUC X … Y … Z … W … P … R …")


def _kuka(s: str) -> np.ndarray:
    body = s.strip()
    if not body.endswith("}"):
        raise InputError(f"KUKA pose {brief(body)} does not end with }}")
    body = re.sub(r"^\{\s*(?:E6POS|POS|FRAME|E6AXIS)\s*:", "{", body, flags=re.IGNORECASE)
    fields = {k.upper(): v for k, v in _KUKA_FIELD.findall(body)}
    missing = [k for k in "XYZABC" if k not in fields]
    if missing:
        raise InputError(f"KUKA pose {brief(body)} has no {missing[0]} (expected X, Y, Z mm and A, B, C deg)")
    try:
        v = [float(fields[k]) for k in "XYZABC"]
    except ValueError:
        raise InputError(f"KUKA pose {brief(body)}: X, Y, Z, A, B and C must be numbers") from None
    _finite(v, s)
    return make_transform(matrix_from_zyx_deg(*v[3:]), v[:3])


def _finite(values: list, s: str) -> list:
    """``values`` if every one is finite and at most NUMBER_LIMIT in magnitude; else an InputError."""
    a = np.asarray(values, float)
    if not np.all(np.isfinite(a)):
        raise InputError(f"pose {brief(s.strip())} has a number that is not finite (nan, inf or over 1e308)")
    if a.size and float(np.abs(a).max()) > NUMBER_LIMIT:
        raise InputError(f"pose {brief(s.strip())} has a number out of range (|value| <= {NUMBER_LIMIT:g})")
    return values


def _bracket_numbers(s: str) -> list:
    """The numbers of the bracketed lists in ``s``: ``[[1,2],[3]]`` -> [[1.0, 2.0], [3.0]]."""
    out = []
    for group in re.findall(r"\[([^\[\]]*)\]", s):
        items = [g.strip() for g in group.split(",")]
        try:
            numbers = [float(g) for g in items if g]
        except ValueError:
            out.append(None)  # e.g. ABB's 9E9 is a number; a name is not
            continue
        out.append(_finite(numbers, s))
    return out


def _abb(s: str) -> np.ndarray:
    groups = _bracket_numbers(s)
    if len(groups) < 2 or groups[0] is None or groups[1] is None or len(groups[0]) != 3 or len(groups[1]) != 4:
        raise InputError(f"ABB pose {brief(s.strip())} is not [[x,y,z],[q1,q2,q3,q4]] (mm; q1 = w)")
    return make_transform(matrix_from_quaternion_wxyz(groups[1]), groups[0][:3])


def _ur(s: str) -> np.ndarray:
    m = re.fullmatch(r"(?i)p\[([^\[\]]*)\]", s.strip())
    groups = _bracket_numbers(s) if m else []
    if not groups or groups[0] is None or len(groups[0]) != 6:
        raise InputError(f"UR pose {brief(s.strip())} is not p[x,y,z,rx,ry,rz] (m, rotation vector in rad)")
    v = groups[0]
    return make_transform(matrix_from_rotvec(v[3:]), np.array(v[:3]) * 1000.0)


def _fanuc(s: str) -> np.ndarray:
    fields = {}
    for k, v in _FANUC_FIELD.findall(s):
        if k.upper() in fields:
            raise InputError(f"FANUC pose {brief(s.strip())} gives {k.upper()} twice")
        fields[k.upper()] = _finite([float(v)], s)[0]
    missing = [k for k in "XYZWPR" if k not in fields]
    if missing:
        raise InputError(f"FANUC pose {brief(s.strip())} has no {missing[0]} (expected X, Y, Z mm and W, P, R deg)")
    return make_transform(matrix_from_zyx_deg(fields["R"], fields["P"], fields["W"]),
                          [fields["X"], fields["Y"], fields["Z"]])


_PARSERS = {"kuka": _kuka, "abb": _abb, "ur": _ur, "fanuc": _fanuc}


def parse_pose_literal(text: str, form: str | None = None) -> tuple[str, np.ndarray]:
    """One pose as a robot controller writes it, as a 4×4 transform in mm.

    Parameters
    ----------
    text : str
        KUKA ``{X 1,Y 2,Z 3,A 4,B 5,C 6}`` (also ``{E6POS: …}`` with S, T, E1…E6, which are
        ignored; mm, deg, R = Rz(A) Ry(B) Rx(C)); ABB ``[[x,y,z],[q1,q2,q3,q4]]`` (mm, q1 = w;
        a robtarget's further lists are ignored); UR ``p[x,y,z,rx,ry,rz]`` (m, rad rotation
        vector); FANUC ``X 1 Y 2 Z 3 W 4 P 5 R 6`` (``=``, commas and ``mm``/``deg`` allowed;
        R = Rz(R) Ry(P) Rx(W)).
    form : str, optional
        One of :data:`LITERAL_FORMS`; default: told from the text (:func:`literal_form`).

    Returns
    -------
    (str, ndarray (4, 4))
        The form and parent_from_child (e.g. world_from_flange), mm.

    Raises
    ------
    InputError
        Not one of the forms, a field missing, a quaternion not of unit length, a rotation
        vector over 2π rad, or a position over 1e9 mm.
    """
    form = form or literal_form(text)
    T = _PARSERS[form](text)
    if not np.all(np.isfinite(T)) or float(np.abs(T[:3, 3]).max()) > COORDINATE_LIMIT:
        raise InputError(f"pose {brief(text.strip())}: the position is out of range (|value| <= "
                         f"{COORDINATE_LIMIT:.0e} mm)")
    return form, T
