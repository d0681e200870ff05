"""Robot poses: the robot-pose CSV (one world_from_flange per image, docs/file-formats.md), and
the check that its positions are not metres read as mm (or the reverse)."""

from __future__ import annotations

import os

import numpy as np

from ..checks import COORDINATE_LIMIT, brief, check_numbers
from ..errors import InputError
from ..transforms import make_transform, nearest_rotation, rotation_class
from .controller import matrix_from_rotvec, matrix_from_zyx_deg, parse_pose_literal
from .read import csv_fields, read_text

#: Ratios of the camera-side spread of the stations to the robot's that suggest a unit error
#: (metres read as mm gives 1000; mm read as metres 1/1000).
UNITS_RATIO_RANGE = (200.0, 5000.0)


def robot_units_warning(world_from_flange, camera_from_mask, eye_in_hand: bool = True) -> list:
    """A warning when the robot positions look like metres read as mm, or the reverse.

    The stations' positions are compared on both sides: the flange positions of the robot
    poses (as read, mm), and the camera positions in the mask frame (eye-in-hand), or the
    mask positions in the camera frame (eye-to-hand), from each station's own view. Both
    spread about their mean by the same amount, up to the hand-eye lever arm; a ratio of
    about 1000 (:data:`UNITS_RATIO_RANGE`) is a unit error.

    Parameters
    ----------
    world_from_flange : sequence of ndarray (4, 4)
        The robot poses, mm as read.
    camera_from_mask : sequence of ndarray (4, 4) or None
        Each station's single-view pose, mm (None where a station has none).
    eye_in_hand : bool

    Returns
    -------
    list of str
        One warning, or none.
    """
    pairs = [(B[:3, 3], np.linalg.inv(C)[:3, 3] if eye_in_hand else C[:3, 3])
             for B, C in zip(world_from_flange, camera_from_mask) if C is not None]
    if len(pairs) < 2:
        return []
    robot, camera = (np.array(p, dtype=float) for p in zip(*pairs))

    def spread(p):
        return float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))

    s_robot, s_camera = spread(robot), spread(camera)
    if not (s_robot > 0 and s_camera > 0):
        return []
    ratio = s_camera / s_robot
    lo, hi = UNITS_RATIO_RANGE
    side = "camera" if eye_in_hand else "mask"
    seen = (f"the stations' {side} positions, from the images, spread {s_camera:.3g} mm about their mean, "
            f"the robot's flange positions {s_robot:.3g} mm")
    if lo <= ratio <= hi:
        return [(f"robot positions look like metres read as mm: {seen}, {ratio:.0f} times less; "
                 "load them with units='m' (load_robot_poses)")]
    if lo <= 1.0 / ratio <= hi:
        return [(f"robot positions look like mm read as metres: {seen}, {1.0 / ratio:.0f} times more; "
                 "load them with units='mm' (load_robot_poses, the default)")]
    return []


ROBOT_QUATERNION_COLUMNS = ("image", "x", "y", "z", "qx", "qy", "qz", "qw")
ROBOT_EULER_COLUMNS = ("image", "x", "y", "z", "rz", "ry", "rx")
ROBOT_UNITS = {"mm": 1.0, "m": 1000.0}
#: The rotation forms of a robot-pose CSV (``--robot-rotation``).
ROBOT_ROTATIONS = ("quaternion", "zyx-deg", "zyx-rad", "rotvec", "matrix")
_MATRIX_COLUMNS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))
_ROTATION_COLUMNS = {"quaternion": [("qx", "qy", "qz", "qw")], "zyx": [("rz", "ry", "rx"), ("a", "b", "c")],
                     "rotvec": [("rx", "ry", "rz")], "matrix": [_MATRIX_COLUMNS]}
_FORMS_HELP = ("quaternion: qx,qy,qz,qw; zyx-deg or zyx-rad: rz,ry,rx or KUKA a,b,c (R = Rz Ry Rx); "
               "rotvec: rx,ry,rz (UR rotation vector, rad); matrix: m00..m33 (4x4 row-major)")
#: Tolerances of the matrix form: the last row against (0, 0, 0, 1), and max |RᵀR − I|.
MATRIX_LAST_ROW_TOL = 1e-6
MATRIX_ORTHONORMAL_TOL = 1e-4


def _robot_form(names: list, rotation: str | None, header: str, header_no: int) -> tuple[str, tuple]:
    """(rotation form, rotation column names) of a robot-pose header; see :func:`load_robot_poses`."""
    have = set(names)
    if rotation is not None:
        kind = "zyx" if rotation.startswith("zyx") else rotation
        found = [cols for cols in _ROTATION_COLUMNS[kind] if have >= set(cols)]
        if len(found) != 1:
            want = " or ".join(",".join(c) if len(c) < 16 else "m00..m33" for c in _ROTATION_COLUMNS[kind])
            raise InputError(f"line {header_no}: --robot-rotation {rotation} needs the columns {want}"
                             f"{' (not both)' if found else ''}, got {brief(header.strip())}")
        return rotation, found[0]
    forms = []
    if have >= {"qx", "qy", "qz", "qw"}:
        forms.append(("quaternion", ("qx", "qy", "qz", "qw")))
    if have >= {"a", "b", "c"}:
        forms.append(("zyx-deg", ("a", "b", "c")))
    if have >= set(_MATRIX_COLUMNS):
        forms.append(("matrix", _MATRIX_COLUMNS))
    if have >= {"rx", "ry", "rz"}:
        if not names.index("rz") < names.index("ry") < names.index("rx"):
            raise InputError(f"line {header_no}: the header {brief(header.strip())} does not say what rx,ry,rz are "
                             "(a UR rotation vector in radians, or Euler angles): give --robot-rotation "
                             f"({_FORMS_HELP})")
        forms.append(("zyx-deg", ("rz", "ry", "rx")))
    if len(forms) > 1:
        raise InputError(f"line {header_no}: the header {brief(header.strip())} names more than one rotation form "
                         f"({', '.join(','.join(c) if len(c) < 16 else 'm00..m33' for _, c in forms)}): "
                         f"give --robot-rotation ({_FORMS_HELP})")
    if not forms:
        raise InputError(f"line {header_no}: expected a header image,x,y,z and a rotation ({_FORMS_HELP}), "
                         f"or image,pose (a KUKA, ABB, UR or FANUC pose), got {brief(header.strip())}")
    return forms[0]


def _robot_rotation(form: str, v: np.ndarray, no: int) -> np.ndarray:
    """Rotation matrix (3, 3) of one row's rotation values ``v`` in the file's form."""
    if form == "quaternion":
        n = float(np.linalg.norm(v))
        if abs(n - 1.0) > 1e-3:
            raise InputError(f"line {no}: quaternion (qx, qy, qz, qw) = {v.tolist()} has length {n:.6g}, expected 1")
        return rotation_class().from_quat(v / n).as_matrix()
    if form == "zyx-deg":  # KUKA's A, B, C: one convention, one place (calib.io.controller)
        return matrix_from_zyx_deg(*v)
    if form == "zyx-rad":
        if np.abs(v).max() > 2 * np.pi + 1e-9:
            raise InputError(f"line {no}: angle {v[np.argmax(np.abs(v))]:g} rad is over 2π: are the angles in "
                             "degrees? (--robot-rotation zyx-deg)")
        return matrix_from_zyx_deg(*np.degrees(v))
    if form == "rotvec":
        n = float(np.linalg.norm(v))
        if n > 2 * np.pi + 1e-9:
            raise InputError(f"line {no}: rotation vector (rx, ry, rz) = {v.tolist()} has length {n:.6g} rad, "
                             "over 2π: a rotation vector is in radians (as UR reports it)")
        return matrix_from_rotvec(v)
    M = v.reshape(4, 4)
    if np.abs(M[3] - (0, 0, 0, 1)).max() > MATRIX_LAST_ROW_TOL:
        raise InputError(f"line {no}: the matrix's last row m30..m33 = {M[3].tolist()}, expected 0, 0, 0, 1")
    R = M[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > MATRIX_ORTHONORMAL_TOL or np.linalg.det(R) < 0:
        raise InputError(f"line {no}: the rotation m00..m22 is not a rotation matrix (max |RᵀR − I| = {err:.2g}, "
                         f"det = {np.linalg.det(R):.6g}; expected orthonormal to {MATRIX_ORTHONORMAL_TOL:g}, det +1)")
    return nearest_rotation(R)


_LITERAL_NAMES = {"kuka": "KUKA", "abb": "ABB", "ur": "UR", "fanuc": "FANUC"}


def _row_fields(line: str, no: int, names: list) -> list:
    """The fields of one row; with ``pose`` the last column, the commas of an unquoted pose
    (KUKA's ``{X 1,Y 2,...}``, ABB's ``[[...],[...]]``) are the pose's own."""
    fields = csv_fields(line, no)
    if names[-1] == "pose" and len(fields) > len(names):
        fields = fields[:len(names) - 1] + [",".join(fields[len(names) - 1:])]
    if len(fields) != len(names):
        raise InputError(f"line {no}: expected {len(names)} columns as in the header, got {len(fields)}")
    return fields


def _literal_poses(lines: list, names: list, units: str, rotation: str | None) -> dict:
    """Image -> world_from_flange (mm) of a file whose ``pose`` column holds controller literals
    (:func:`calib.io.controller.parse_pose_literal`), one form for the whole file."""
    header_no = lines[0][0]
    other = [c for c in ("x", "y", "z", "qx", "qw", "a", "rx", "m00") if c in names]
    if other:
        raise InputError(f"line {header_no}: the header has a pose column and the column {brief(other[0])}: "
                         "give each pose one way, a controller pose or x,y,z and a rotation")
    if rotation is not None:
        raise InputError(f"line {header_no}: a pose column says its own rotation form: leave out --robot-rotation "
                         f"{rotation} (rotation={rotation!r})")
    if "image" not in names:
        raise InputError(f"line {header_no}: the header has no column 'image' (expected image,pose)")
    i_image, i_pose = names.index("image"), names.index("pose")
    poses, first = {}, None
    for no, line in lines[1:]:
        fields = _row_fields(line, no, names)
        image = fields[i_image].strip()
        if not image:
            raise InputError(f"line {no}: empty image name")
        if image in poses:
            raise InputError(f"line {no}: image {brief(image)} appears twice")
        try:
            form, T = parse_pose_literal(fields[i_pose])
        except InputError as exc:
            raise InputError(f"line {no}: {exc.detail}") from None
        if first is None:
            first = (form, no)
            if units == "m" and form != "ur":
                raise InputError(f"line {no}: a {_LITERAL_NAMES[form]} pose is in mm by definition: leave out "
                                 "--robot-units m (units='m'; only UR's p[...] is in metres, and is read so)")
        elif form != first[0]:
            raise InputError(f"line {no}: this pose is in {_LITERAL_NAMES[form]} form, line {first[1]}'s in "
                             f"{_LITERAL_NAMES[first[0]]} form: one controller form per file")
        poses[image] = T
    if not poses:
        raise InputError("no poses (only a header)")
    return poses


def load_robot_poses(path: str | os.PathLike, units: str = "mm", rotation: str | None = None) -> dict:
    """Read a robot-pose CSV: one world_from_flange per image (docs/file-formats.md).

    The header names the columns (order free, extra columns ignored, ``#`` comments and a
    UTF-8 byte-order mark allowed): ``image``, the position ``x,y,z`` and one rotation form:

    - ``qx,qy,qz,qw``: unit quaternion (x, y, z, w);
    - ``rz,ry,rx`` (in this order) or KUKA's ``a,b,c``: z-y-x Euler angles in degrees,
      ``R = Rz(rz) Ry(ry) Rx(rx)`` (KUKA: A about z, B about y, C about x);
    - ``rx,ry,rz`` in any other order is ambiguous: UR writes a rotation vector in radians
      under these names, so ``rotation`` must say which is meant;
    - ``m00..m33``: the 4×4 matrix, row-major (no x,y,z: the position is m03, m13, m23);
      its last row must be (0, 0, 0, 1) to 1e-6 and its rotation orthonormal to 1e-4;
    - ``pose`` instead of the position and rotation: each pose as its controller writes it
      (:data:`~calib.io.controller.LITERAL_FORMS`): KUKA ``{X …,Y …,Z …,A …,B …,C …}`` or E6POS,
      ABB ``[[x,y,z],[q1,q2,q3,q4]]``, UR ``p[x,y,z,rx,ry,rz]`` (m, rad: read as such) or FANUC
      ``X … Y … Z … W … P … R …``; one form for the whole file. As the last column it needs no
      CSV quotes.

    Parameters
    ----------
    path : str or path-like
    units : {"mm", "m"}
        Unit of the positions in the file; poses are returned in mm.
    rotation : {"quaternion", "zyx-deg", "zyx-rad", "rotvec", "matrix"}, optional
        The rotation form (``--robot-rotation``); needed when the header is ambiguous.
        ``zyx-*`` reads ``rz,ry,rx`` (any order) or ``a,b,c``; ``rotvec`` reads ``rx,ry,rz``
        as a rotation vector in radians.

    Returns
    -------
    dict
        Image name (as written in the file) → world_from_flange (4, 4), mm, in file order.

    Raises
    ------
    InputError
        Unreadable file, an ambiguous or incomplete header, a bad number, a quaternion that
        is not of unit length (to 1e-3), a matrix that is not rigid, radians over 2π, an
        image named twice, or a pose column mixing controller forms (or given beside x,y,z);
        the message names the file and line.
    """
    path = os.fspath(path)
    source = f"robot poses {path}"
    if units not in ROBOT_UNITS:
        raise InputError(f"unknown unit {units!r}: expected mm or m", source)
    if rotation is not None and rotation not in ROBOT_ROTATIONS:
        raise InputError(f"unknown rotation form {rotation!r}: expected one of {', '.join(ROBOT_ROTATIONS)}", source)
    text = read_text(path, source)
    lines = [(no, line) for no, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    try:
        if not lines:
            raise InputError("no poses (the file is empty)")
        header_no, header = lines[0]
        names = [h.strip().lower() for h in csv_fields(header, header_no)]
        if "pose" in names:
            return _literal_poses(lines, names, units, rotation)
        form, rot_cols = _robot_form(names, rotation, header, header_no)
        pos_cols = () if form == "matrix" else ("x", "y", "z")
        missing = [c for c in ("image", *pos_cols) if c not in names]
        if missing:
            raise InputError(f"line {header_no}: the header has no column {brief(missing[0])} (expected "
                             f"image{',x,y,z' if pos_cols else ''} and the rotation), got {brief(header.strip())}")
        idx = [names.index(c) for c in ("image", *pos_cols, *rot_cols)]
        poses = {}
        for no, line in lines[1:]:
            fields = _row_fields(line, no, names)
            image = fields[idx[0]].strip()
            if not image:
                raise InputError(f"line {no}: empty image name")
            if image in poses:
                raise InputError(f"line {no}: image {brief(image)} appears twice")
            v = np.array(check_numbers([fields[i] for i in idx[1:]], no, limit=None))
            t = v[:3] if pos_cols else v[[3, 7, 11]]
            if float(np.abs(t).max()) * ROBOT_UNITS[units] > COORDINATE_LIMIT:  # Python floats: no overflow warning
                raise InputError(f"line {no}: position {t.tolist()} is out of range (|value| <= "
                                 f"{COORDINATE_LIMIT:.0e} mm)")
            check_numbers([fields[i] for i in idx[1:]], no)  # the rotation too, before any arithmetic
            t_mm = t * ROBOT_UNITS[units]
            poses[image] = make_transform(_robot_rotation(form, v[len(pos_cols):], no), t_mm)
        if not poses:
            raise InputError("no poses (only a header)")
        return poses
    except InputError as exc:
        raise exc.with_source(source) from None


def pose_for_image(path: str, poses: dict, source: str) -> tuple[str, np.ndarray]:
    """The row of :func:`load_robot_poses`'s mapping that names the image ``path``.

    Parameters
    ----------
    path : str
        An image path; a row matches it by the whole path, the file name or the file stem,
        else by the stem of the row's own file name whatever its extension (a row
        ``pos0.bmp`` names the image ``pos0.png``). Two rows with that one stem are an
        :class:`~calib.errors.InputError` naming both.
    poses : dict
        Row name -> world_from_flange (4, 4), mm.
    source : str
        The robot-poses file, named in the error.

    Returns
    -------
    (str, (4, 4) array)
        The row name and its world_from_flange.
    """
    name = os.path.basename(path)
    stem = os.path.splitext(name)[0]
    for key in (path, name, stem):
        if key in poses:
            return key, poses[key]
    rows = [k for k in poses if os.path.splitext(os.path.basename(k))[0] == stem]
    if len(rows) > 1:
        raise InputError(f"image {path!r} matches the rows {brief(rows[0])} and {brief(rows[1])} by its stem "
                         f"{stem!r}: one station has one row", source)
    if rows:
        return rows[0], poses[rows[0]]
    raise InputError(f"no row for image {path!r} (rows name e.g. {brief(next(iter(poses)))})", source)


def poses_for_images(paths: list, poses: dict, source: str) -> list:
    """world_from_flange (4, 4), mm, of each image, matched as :func:`pose_for_image` does.

    Two images matched to one row (the same file name in two folders, two images with one stem
    and different extensions, or an image given twice) are an
    :class:`~calib.errors.InputError`, not two stations at one pose.
    """
    rows, out = {}, []
    for path in paths:
        key, pose = pose_for_image(path, poses, source)
        if key in rows:
            raise InputError(f"images {rows[key]!r} and {path!r} both match the row {brief(key)}: one row is one "
                             "station (name the rows by the images' paths or file names to tell them apart)", source)
        rows[key] = path
        out.append(pose)
    return out
