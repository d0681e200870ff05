"""Reading points files and writing output files atomically.

Points file forms:

- Tsai's text format: one point a line, ``xw yw zw Xf Yf`` (mm, mm, mm, px, px),
  separated by spaces, tabs or commas; ``#`` starts a comment.
- CSV whose first line is the header ``x,y,z,u,v`` (extra columns such as ``id``
  are allowed and ignored).
"""

from __future__ import annotations

import csv
import errno
import json
import os
import re
import stat
import tempfile

import cv2
import numpy as np
import yaml

from ..checks import COORDINATE_LIMIT
from ..errors import InputError

_CSV_COLUMNS = ("x", "y", "z", "u", "v")


class _Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``-6e-4`` and ``1e10`` are numbers (YAML 1.1,
    which PyYAML follows, needs a dot and a signed exponent, and reads them as strings)."""


_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$"), list("-+.0123456789"))


def safe_load_yaml(text: str):
    """``yaml.safe_load`` with YAML 1.2 numbers (see :class:`_Yaml12Loader`); raises yaml.YAMLError."""
    return yaml.load(text, Loader=_Yaml12Loader)


def load_points(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a points file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    p_world : ndarray, shape (N, 3)
        World points, mm.
    uv_px : ndarray, shape (N, 2)
        Observed pixels, px.

    Raises
    ------
    InputError
        Missing or empty file, a wrong column count, a non-number, a non-finite value
        or one over :data:`COORDINATE_LIMIT` in magnitude; the message names the file and
        the line.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", f"points file {path}") from None
    try:
        rows = _parse(text)
    except InputError as exc:
        raise exc.with_source(f"points file {path}") from None
    data = np.array(rows, dtype=float).reshape(-1, 5)
    return data[:, :3].copy(), data[:, 3:].copy()


def _parse(text: str) -> list:
    lines = [(i + 1, line.split("#", 1)[0].strip()) for i, line in enumerate(text.splitlines())]
    if not any(line for _, line in lines):
        raise InputError("no points (the file is empty)" if not text.strip() else "no points (only comments)")
    lines = [(no, line) for no, line in lines if line]
    first = [f.strip().lower() for f in lines[0][1].split(",")]
    if set(first) & set(_CSV_COLUMNS):
        return _parse_csv(lines)
    rows = []
    for no, line in lines:
        fields = line.replace(",", " ").split()
        if len(fields) != 5:
            raise InputError(f"line {no}: expected 5 columns (xw yw zw Xf Yf), got {len(fields)}")
        rows.append(_point(fields, no))
    _check_repeats(rows, [no for no, _ in lines])
    return rows


def _check_repeats(rows: list, line_numbers: list) -> None:
    """A repeated world point or pixel makes a zero-length line: name both lines."""
    for cols, what in ((slice(0, 3), "world point"), (slice(3, 5), "pixel")):
        seen = {}
        for row, no in zip(rows, line_numbers):
            key = tuple(row[cols])
            if key in seen:
                raise InputError(f"line {no}: duplicate {what} {list(key)} (also on line {seen[key]}): "
                                 "every point must be distinct")
            seen[key] = no


def _parse_csv(lines: list) -> list:
    header_no, header = lines[0]
    names = [h.strip().lower() for h in next(csv.reader([header]))]
    missing = [c for c in _CSV_COLUMNS if c not in names]
    if missing:
        raise InputError(f"line {header_no}: CSV header must name the columns x,y,z,u,v; "
                         f"missing {','.join(missing)} in {header!r}")
    idx = [names.index(c) for c in _CSV_COLUMNS]
    rows = []
    for no, line in lines[1:]:
        fields = next(csv.reader([line]))
        if len(fields) != len(names):
            raise InputError(f"line {no}: expected {len(names)} columns as in the header, got {len(fields)}")
        rows.append(_point([fields[i] for i in idx], no))
    if not rows:
        raise InputError("no points (only a header)")
    _check_repeats(rows, [no for no, _ in lines[1:]])
    return rows


def _point(fields: list, no: int) -> list:
    """The five numbers of a points-file line, each finite and within :data:`COORDINATE_LIMIT`."""
    row = _numbers(fields, no)
    for k, v in enumerate(row):
        if abs(v) > COORDINATE_LIMIT:
            what, unit = ("world coordinate", "mm") if k < 3 else ("pixel coordinate", "px")
            raise InputError(f"line {no}: {what} {fields[k].strip()} is out of range (|value| <= "
                             f"{COORDINATE_LIMIT:.0e} {unit})")
    return row


def _numbers(fields: list, no: int) -> list:
    out = []
    for f in fields:
        try:
            v = float(f)
        except ValueError:
            raise InputError(f"line {no}: {f.strip()!r} is not a number") from None
        if not np.isfinite(v):
            raise InputError(f"line {no}: non-finite value {f.strip()!r}")
        out.append(v)
    return out


def save_points(path: str | os.PathLike, p_world: np.ndarray, uv_px: np.ndarray, *, header: str = "") -> None:
    """Write a points file in Tsai's ``xw yw zw Xf Yf`` format, atomically.

    Parameters
    ----------
    path : str or path-like
    p_world : ndarray, shape (N, 3), mm
    uv_px : ndarray, shape (N, 2), px
    header : str
        Comment lines to put first (each is prefixed with ``#``).
    """
    lines = [f"# {h}" for h in header.splitlines()] + ["# xw_mm yw_mm zw_mm Xf_px Yf_px"]
    lines += [" ".join(f"{v:.17g}" for v in row) for row in np.hstack([p_world, uv_px])]  # round-trips exactly
    write_atomic(path, "\n".join(lines) + "\n")


def write_atomic(path: str | os.PathLike, content: str | bytes) -> None:
    """Write ``content`` (text or bytes) to ``path`` without ever leaving a partial file or
    replacing anything that is not a regular file.

    - A regular file, or a new one: through a temporary file in the same folder and a rename,
      so that a reader never sees a partial file; an existing file keeps its permissions.
    - A symbolic link: written through. The link's target is replaced (atomically, next to the
      target) and the link stays a link; a dangling link makes its target.
    - A FIFO, character or block device (``/dev/stdout``, ``/dev/null``): written in place.

    Raises
    ------
    IsADirectoryError
        ``path`` is a folder.
    OSError
        Any other failure to write (a missing folder, no space left, no permission).
    """
    path = os.fspath(path)
    data = content if isinstance(content, bytes) else content.encode("utf-8")
    try:
        st = os.stat(path)  # through links, /dev/stdout and /dev/fd/N included
    except FileNotFoundError:
        st = None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        write_in_place(path, data)
        return
    real = os.path.realpath(path)
    fd, tmp = tempfile.mkstemp(prefix=".calib-", suffix=".tmp", dir=os.path.dirname(real))
    try:
        # mkstemp makes 0600: give the file the mode it had, or the usual one
        os.chmod(tmp, stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, real)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_in_place(path: str | os.PathLike | None, data: bytes, *, fd: int | None = None) -> None:
    """Write ``data`` into an existing file that is not a regular file (a FIFO or a device),
    without creating, truncating or replacing it; a FIFO's open waits for its reader. With
    ``fd``, write to that open file descriptor instead (left open)."""
    own = fd is None
    if own:
        fd = os.open(os.fspath(path), os.O_WRONLY | os.O_NOCTTY)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    finally:
        if own:
            os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, data) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(data, indent=2) + "\n")


#: Grid of the κ1 → OpenCV fit: points per side over the image.
DISTORTION_FIT_GRID = 41


def opencv_distortion(camera) -> tuple[np.ndarray, dict | None]:
    """OpenCV distortion coefficients of ``camera``, relative to ``camera.camera_matrix()``.

    Exact when the camera has none, or OpenCV coefficients of that same matrix. Otherwise
    (Tsai's κ1, or coefficients of another matrix) ``(k1, k2, p1, p2, k3)`` are fitted by
    linear least squares on the pixels of a 41 × 41 grid over the image (taken as
    ``[0, 2 C_x] × [0, 2 C_y]``); κ1 is radially symmetric, so its p1 = p2 = 0.

    Parameters
    ----------
    camera : Camera
        With ``focal_mm``.

    Returns
    -------
    dist : ndarray, shape (n,)
        OpenCV's coefficients.
    fit : dict or None
        For a fit: ``rms_px`` and ``max_px``, the distance on the grid between the pixels of
        OpenCV's model with ``dist`` and those of the camera's own model; ``points``; None
        when exact.
    """
    K = camera.camera_matrix()
    if not camera.has_distortion:
        return np.zeros(5), None
    if camera.dist_coeffs is not None and np.allclose(camera.distortion_matrix, K.ravel(), rtol=1e-12, atol=0):
        return np.array(camera.dist_coeffs, dtype=float), None
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    half = [c if abs(c) >= 1.0 else 100.0 for c in (abs(cx), abs(cy))]
    g = np.linspace(-1.0, 1.0, DISTORTION_FIT_GRID)
    uv_d = np.column_stack([a.ravel() for a in np.meshgrid(cx + half[0] * g, cy + half[1] * g)])
    ideal = camera.undistort_pixels(uv_d)
    x, y = (ideal[:, 0] - cx) / fx, (ideal[:, 1] - cy) / fy
    r2 = x * x + y * y
    # u_d - (fx x + cx) = fx [x r2, x r4, 2xy, r2 + 2x², x r6] . (k1, k2, p1, p2, k3), and v likewise
    A = np.vstack([fx * np.column_stack([x * r2, x * r2**2, 2 * x * y, r2 + 2 * x * x, x * r2**3]),
                   fy * np.column_stack([y * r2, y * r2**2, r2 + 2 * y * y, 2 * x * y, y * r2**3])])
    b = np.concatenate([uv_d[:, 0] - (fx * x + cx), uv_d[:, 1] - (fy * y + cy)])
    cols = [0, 1, 4] if camera.dist_coeffs is None else [0, 1, 2, 3, 4]  # κ1: radial only
    scale = np.linalg.norm(A[:, cols], axis=0)
    scale[scale == 0] = 1.0
    dist = np.zeros(5)
    dist[cols] = np.linalg.lstsq(A[:, cols] / scale, b, rcond=None)[0] / scale
    model, _ = cv2.projectPoints(np.column_stack([x, y, np.ones_like(x)]), np.zeros(3), np.zeros(3), K, dist)
    err = np.linalg.norm(model.reshape(-1, 2) - uv_d, axis=1)
    return dist, {"rms_px": float(np.sqrt(np.mean(err**2))), "max_px": float(err.max()), "points": len(err)}


def _write_camera(fs, camera) -> None:
    """camera_matrix, distortion_coefficients (with the fit's residual) and the exact camera."""
    dist, fit = opencv_distortion(camera)
    fs.write("camera_matrix", camera.camera_matrix())
    fs.write("distortion_coefficients", dist.reshape(-1, 1))
    if fit is not None:
        what = "Tsai's kappa1" if camera.kappa1 else "the coefficients of another camera matrix"
        fs.writeComment(f"distortion_coefficients (k1, k2, p1, p2, k3) fitted to {what} on {fit['points']} "
                        f"points over the image: residual rms {fit['rms_px']:.3g} px, max {fit['max_px']:.3g} px")
        fs.write("distortion_fit_rms_px", fit["rms_px"])
        fs.write("distortion_fit_max_px", fit["max_px"])
    fs.startWriteStruct("tsai_camera", cv2.FILE_NODE_MAP)
    fs.write("model", camera.model)
    for key in ("ncx", "nfx", "sensor_dx_mm", "sensor_dy_mm", "cx", "cy", "sx", "focal_mm", "kappa1"):
        fs.write(key, float(getattr(camera, key)))
    fs.write("pitch_known", int(camera.pitch_known))
    if camera.dist_coeffs is not None:
        fs.write("dist_coeffs", np.array(camera.dist_coeffs, dtype=float).reshape(-1, 1))
        fs.write("distortion_matrix", np.reshape(camera.distortion_matrix, (3, 3)))
    fs.endWriteStruct()


def write_opencv_yaml(path: str | os.PathLike, views: list, camera=None) -> None:
    """Write poses and their cameras as an OpenCV FileStorage YAML file, atomically.

    The top level holds one camera; each view holds its own. A camera is written as
    OpenCV's ``camera_matrix`` and ``distortion_coefficients`` (fitted where the model is
    not OpenCV's, with ``distortion_fit_rms_px`` / ``distortion_fit_max_px``: see
    :func:`opencv_distortion`), and as ``tsai_camera``: N_cx, N_fx, the pitches d_x', d_y,
    C_x, C_y, S_x, f and κ1, from which :func:`calib.load_camera` reads the same camera back.

    Parameters
    ----------
    views : list of (str, Result)
        Written as the sequence ``views`` of maps with image, rvec, tvec (camera_from_world,
        mm), the view's solved camera, focal_length_mm, sx, rms_px, n_points.
    camera : Camera, optional
        The top-level camera; default the first view's solved camera.
    """
    camera = views[0][1].camera if camera is None else camera
    fs = cv2.FileStorage(os.fspath(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    if len(views) > 1 and any(r.camera != camera for _, r in views):
        fs.writeComment(f"the top-level camera is that of the view {views[0][0]}; each view holds its own")
    _write_camera(fs, camera)
    fs.write("n_views", len(views))
    fs.startWriteStruct("views", cv2.FILE_NODE_SEQ)
    for name, result in views:
        fs.startWriteStruct("", cv2.FILE_NODE_MAP)
        fs.write("image", name)
        fs.write("rvec", result.rvec.reshape(3, 1))
        fs.write("tvec", result.tvec.reshape(3, 1))
        _write_camera(fs, result.camera)
        fs.write("focal_length_mm", float(result.focal_length_mm))
        fs.write("sx", float(result.sx))
        fs.write("rms_px", float(result.rms_px))
        fs.write("n_points", int(result.n_points))
        fs.endWriteStruct()
    fs.endWriteStruct()
    write_atomic(path, fs.releaseAndGetString())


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
                 "give --robot-units m (units='m')")]
    if lo <= 1.0 / ratio <= hi:
        return [(f"robot positions look like mm read as metres: {seen}, {1.0 / ratio:.0f} times more; "
                 "give --robot-units mm (units='mm', the default)")]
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
                             f"{' (not both)' if found else ''}, got {header.strip()!r}")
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
            raise InputError(f"line {header_no}: the header {header.strip()!r} does not say what rx,ry,rz are "
                             "(a UR rotation vector in radians, or Euler angles): give --robot-rotation "
                             f"({_FORMS_HELP})")
        forms.append(("zyx-deg", ("rz", "ry", "rx")))
    if len(forms) > 1:
        raise InputError(f"line {header_no}: the header {header.strip()!r} names more than one rotation form "
                         f"({', '.join(','.join(c) if len(c) < 16 else 'm00..m33' for _, c in forms)}): "
                         f"give --robot-rotation ({_FORMS_HELP})")
    if not forms:
        raise InputError(f"line {header_no}: expected a header image,x,y,z and a rotation ({_FORMS_HELP}), "
                         f"got {header.strip()!r}")
    return forms[0]


def _robot_rotation(form: str, v: np.ndarray, no: int) -> np.ndarray:
    """Rotation matrix (3, 3) of one row's rotation values ``v`` in the file's form."""
    from scipy.spatial.transform import Rotation

    from ..transforms import matrix_from_euler_zyx, matrix_from_rvec, nearest_rotation

    if form == "quaternion":
        n = float(np.linalg.norm(v))
        if abs(n - 1.0) > 1e-3:
            raise InputError(f"line {no}: quaternion (qx, qy, qz, qw) = {v.tolist()} has length {n:.6g}, expected 1")
        return Rotation.from_quat(v / n).as_matrix()
    if form == "zyx-deg":
        return matrix_from_euler_zyx(*np.radians(v))
    if form == "zyx-rad":
        if np.abs(v).max() > 2 * np.pi + 1e-9:
            raise InputError(f"line {no}: angle {v[np.argmax(np.abs(v))]:g} rad is over 2π: are the angles in "
                             "degrees? (--robot-rotation zyx-deg)")
        return matrix_from_euler_zyx(*v)
    if form == "rotvec":
        n = float(np.linalg.norm(v))
        if n > 2 * np.pi + 1e-9:
            raise InputError(f"line {no}: rotation vector (rx, ry, rz) = {v.tolist()} has length {n:.6g} rad, "
                             "over 2π: a rotation vector is in radians (as UR reports it)")
        return matrix_from_rvec(v)
    M = v.reshape(4, 4)
    if np.abs(M[3] - (0, 0, 0, 1)).max() > MATRIX_LAST_ROW_TOL:
        raise InputError(f"line {no}: the matrix's last row m30..m33 = {M[3].tolist()}, expected 0, 0, 0, 1")
    R = M[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > MATRIX_ORTHONORMAL_TOL or np.linalg.det(R) < 0:
        raise InputError(f"line {no}: the rotation m00..m22 is not a rotation matrix (max |RᵀR − I| = {err:.2g}, "
                         f"det = {np.linalg.det(R):.6g}; expected orthonormal to {MATRIX_ORTHONORMAL_TOL:g}, det +1)")
    return nearest_rotation(R)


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
      its last row must be (0, 0, 0, 1) to 1e-6 and its rotation orthonormal to 1e-4.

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
        is not of unit length (to 1e-3), a matrix that is not rigid, radians over 2π, or an
        image named twice; the message names the file and line.
    """
    from ..transforms import make_transform

    path = os.fspath(path)
    source = f"robot poses {path}"
    if units not in ROBOT_UNITS:
        raise InputError(f"unknown unit {units!r}: expected mm or m", source)
    if rotation is not None and rotation not in ROBOT_ROTATIONS:
        raise InputError(f"unknown rotation form {rotation!r}: expected one of {', '.join(ROBOT_ROTATIONS)}", source)
    try:
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", source) from None
    lines = [(no, line) for no, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    try:
        if not lines:
            raise InputError("no poses (the file is empty)")
        header_no, header = lines[0]
        names = [h.strip().lower() for h in next(csv.reader([header]))]
        form, rot_cols = _robot_form(names, rotation, header, header_no)
        pos_cols = () if form == "matrix" else ("x", "y", "z")
        missing = [c for c in ("image", *pos_cols) if c not in names]
        if missing:
            raise InputError(f"line {header_no}: the header has no column {missing[0]!r} "
                             f"(expected image{',x,y,z' if pos_cols else ''} and the rotation), got {header.strip()!r}")
        idx = [names.index(c) for c in ("image", *pos_cols, *rot_cols)]
        poses = {}
        for no, line in lines[1:]:
            fields = next(csv.reader([line]))
            if len(fields) != len(names):
                raise InputError(f"line {no}: expected {len(names)} columns as in the header, got {len(fields)}")
            image = fields[idx[0]].strip()
            if not image:
                raise InputError(f"line {no}: empty image name")
            if image in poses:
                raise InputError(f"line {no}: image {image!r} appears twice")
            v = np.array(_numbers([fields[i] for i in idx[1:]], no))
            t = v[:3] if pos_cols else v[[3, 7, 11]]
            if float(np.abs(t).max()) * ROBOT_UNITS[units] > COORDINATE_LIMIT:  # Python floats: no overflow warning
                raise InputError(f"line {no}: position {t.tolist()} is out of range (|value| <= "
                                 f"{COORDINATE_LIMIT:.0e} mm)")
            t_mm = t * ROBOT_UNITS[units]
            poses[image] = make_transform(_robot_rotation(form, v[len(pos_cols):], no), t_mm)
        if not poses:
            raise InputError("no poses (only a header)")
        return poses
    except InputError as exc:
        raise exc.with_source(source) from None
