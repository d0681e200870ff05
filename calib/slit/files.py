"""The slit files: the setup (YAML), the measurements and the path (CSV), and the pose JSON
that ``calib slit pose --json`` writes (docs/file-formats.md)."""

from __future__ import annotations

import csv
import io
import os

import numpy as np

from ..checks import brief, check_array, check_numbers, check_transform
from ..errors import DegenerateConfigurationError, InputError
from ..io.read import csv_fields, load_json, load_yaml, read_text
from .pose3d import SlitSetup
from .sensor import light_plane, sensor_transform

SETUP_KEYS = ("name", "plane", "ref_from_sensor", "calibration", "line")
CALIBRATION_KEYS = ("axis", "theta_deg", "phi_deg", "point_sensor", "point_ref", "tol_deg")


def setup_from_dict(data, source: str | None = None) -> SlitSetup:
    """A :class:`SlitSetup` from the parsed setup YAML (see :func:`load_setup`).

    Raises
    ------
    InputError
        Missing or unknown keys, wrong shapes, inconsistent calibration angles; the message
        names the sensor (and ``source``, when given).
    DegenerateConfigurationError
        rank(A) < 6, or a feature line parallel to its light plane.
    """
    try:
        return _setup_from_dict(data)
    except InputError as exc:
        raise (exc.with_source(source) if source else exc) from None
    except DegenerateConfigurationError as exc:
        if not source:
            raise
        raise type(exc)(f"{source}: {exc}", rank=exc.rank, condition_number=exc.condition_number) from None


def _setup_from_dict(data) -> SlitSetup:
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping with the key `sensors`, got {type(data).__name__}")
    unknown = set(data) - {"sensors", "robot_from_ref", "description", "units"}
    if unknown:
        raise InputError(f"unknown key {brief(min(unknown))}; expected sensors, robot_from_ref, description, units")
    if data.get("units", "mm") != "mm":
        raise InputError(f"`units` must be mm, got {brief(data['units'])}")
    sensors = data.get("sensors")
    if not isinstance(sensors, list) or not sensors:
        raise InputError("`sensors` must be a non-empty list of sensors (each with `line` and one of "
                         "`plane`, `ref_from_sensor`, `calibration`)")
    planes, lines, names, transforms = [], [], [], []
    for i, s in enumerate(sensors):
        where = f"sensor {i + 1}"
        if not isinstance(s, dict):
            raise InputError(f"{where}: expected a mapping, got {type(s).__name__}")
        name = str(s.get("name", f"s{i + 1}"))
        where = f"sensor {i + 1} ({name})"
        bad = set(s) - set(SETUP_KEYS)
        if bad:
            raise InputError(f"{where}: unknown key {brief(min(bad))}; expected {', '.join(SETUP_KEYS)}")
        given = [k for k in ("plane", "ref_from_sensor", "calibration") if k in s]
        if len(given) != 1:
            raise InputError(f"{where}: give exactly one of `plane`, `ref_from_sensor`, `calibration`, got "
                             f"{', '.join(given) if given else 'none'}")
        if "line" not in s:
            raise InputError(f"{where}: missing key `line` (the feature points a, b in the body frame, mm)")
        try:
            line = check_array(s["line"], "line", (2, 3))
            if np.array_equal(line[0], line[1]):
                raise InputError(f"`line` has a = b = {line[0].tolist()}: the two feature points must differ")
            lines.append(line)
            T = None
            if "plane" in s:
                planes.append(check_array(s["plane"], "plane", (4,)))
                if not np.any(planes[-1][:3]):
                    raise InputError("`plane` has a zero normal (a, b, c) = (0, 0, 0)")
            else:
                if "ref_from_sensor" in s:
                    T = check_transform(s["ref_from_sensor"], "ref_from_sensor")
                else:
                    T = _calibration(s["calibration"])
                planes.append(light_plane(T))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        names.append(name)
        transforms.append(T)
    robot_from_ref = None
    if "robot_from_ref" in data:
        robot_from_ref = check_transform(data["robot_from_ref"], "robot_from_ref")
    return SlitSetup(np.array(planes), np.array(lines), names=names, ref_from_sensor=transforms,
                     robot_from_ref=robot_from_ref)


def _calibration(c) -> np.ndarray:
    if not isinstance(c, dict):
        raise InputError(f"`calibration` must be a mapping with keys {', '.join(CALIBRATION_KEYS)}")
    bad = set(c) - set(CALIBRATION_KEYS)
    if bad:
        raise InputError(f"`calibration`: unknown key {brief(min(bad))}; expected {', '.join(CALIBRATION_KEYS)}")
    missing = [k for k in CALIBRATION_KEYS[:5] if k not in c]
    if missing:
        raise InputError(f"`calibration`: missing key `{missing[0]}`")
    th = np.radians(check_array(c["theta_deg"], "calibration.theta_deg", (3,)))
    phi = np.radians(float(check_array(c["phi_deg"], "calibration.phi_deg", ())))
    tol = np.radians(float(check_array(c.get("tol_deg", 1.0), "calibration.tol_deg", ())))
    return sensor_transform(th[0], th[1], th[2], phi, c["point_sensor"], c["point_ref"], axis=str(c["axis"]), tol=tol)


def load_setup(path) -> SlitSetup:
    """Read a setup YAML file.

    Format (lengths mm, angles degrees)::

        description: free text                      # optional
        robot_from_ref: [[1,0,0,0], ...]           # optional 4x4, identity by default
        sensors:
          - name: s1                               # optional, default s1, s2, ...
            plane: [0, 1, 0, -100]                 # light plane a X + b Y + c Z + d = 0, ref frame
            line: [[200, 50, 0], [200, 150, 0]]    # feature points a, b, body frame
          - name: s2
            ref_from_sensor: [[...], ...]          # or: the sensor's calibration (4x4); plane = sensor x = 0
            line: ...
          - name: s3
            calibration:                           # or: eqs 1-10
              axis: x                              # the axis whose sweep phi was measured
              theta_deg: [t1, t2, t3]              # inclinations of the sensor x, y, z axes, up positive
              phi_deg: 30
              point_sensor: [y, z]                 # a known point as the sensor measures it
              point_ref: [X, Y, Z]                 # and in the ref frame
              tol_deg: 1.0                         # optional: consistency of the three inclinations
            line: ...

    Raises
    ------
    InputError, DegenerateConfigurationError
        The message starts with ``setup file PATH:``.
    """
    path = os.fspath(path)
    source = f"setup file {path}"
    data = load_yaml(path, source)
    if data is None:
        raise InputError("the file is empty", source)
    return setup_from_dict(data, source)


def _read_csv(path, source: str) -> tuple[list, list]:
    """(header names, [(line number, fields)]) of a CSV file; '#' starts a comment."""
    text = read_text(path, source)
    lines = [(i + 1, line.split("#", 1)[0].strip()) for i, line in enumerate(text.splitlines())]
    lines = [(no, line) for no, line in lines if line]
    if not lines:
        raise InputError("the file is empty", source)
    try:
        header = [h.strip() for h in csv_fields(lines[0][1], lines[0][0])]
        rows = []
        for no, line in lines[1:]:
            fields = [f.strip() for f in csv_fields(line, no)]
            if len(fields) != len(header):
                raise InputError(f"line {no}: expected {len(header)} columns as in the header, got {len(fields)}")
            rows.append((no, fields))
    except InputError as exc:
        raise exc.with_source(source) from None
    if not rows:
        raise InputError("no rows (only a header)", source)
    return header, rows


def _number(text: str, no: int, source: str) -> float:
    try:
        return check_numbers([text], no)[0]
    except InputError as exc:
        raise exc.with_source(source) from None


def load_measurements(path, setup: SlitSetup) -> np.ndarray:
    """Read a measurements CSV: one row per sensor.

    Header ``sensor,X,Y,Z``: the measured point in the ref frame, mm; or ``sensor,y,z``: the
    sensor's own measurement in its light plane, mm, mapped through the sensor's
    ref_from_sensor (which the setup must give, directly or by calibration). The sensor
    column names the setup's sensors, in any order; every sensor needs exactly one row.

    Returns
    -------
    points_ref : ndarray, shape (S, 3)
        In the order of ``setup.names``.
    """
    path = os.fspath(path)
    source = f"measurements file {path}"
    header, rows = _read_csv(path, source)
    if "sensor" not in header:
        raise InputError(f"the header must have a `sensor` column (then X,Y,Z or y,z), got {','.join(header)}", source)
    ref_cols, sensor_cols = all(c in header for c in "XYZ"), all(c in header for c in "yz")
    if ref_cols == sensor_cols:
        raise InputError("the header must have either the columns X,Y,Z (ref frame) or y,z (sensor frame), "
                         f"got {','.join(header)}", source)
    cols = "XYZ" if ref_cols else "yz"
    idx = [header.index(c) for c in cols]
    si = header.index("sensor")
    values, seen = {}, {}
    for no, fields in rows:
        name = fields[si]
        if name not in setup.names:
            raise InputError(f"line {no}: unknown sensor {brief(name)}; the setup has {', '.join(setup.names)}", source)
        if name in seen:
            raise InputError(f"line {no}: sensor {brief(name)} again (also on line {seen[name]}): one row per sensor",
                             source)
        seen[name] = no
        values[name] = [_number(fields[j], no, source) for j in idx]
    missing = [n for n in setup.names if n not in values]
    if missing:
        raise InputError(f"{len(values)} rows for {len(setup)} sensors: no row for sensor "
                         f"{', '.join(missing)}", source)
    data = np.array([values[n] for n in setup.names])
    if cols == "XYZ":
        return data
    try:
        return setup.points_from_sensor(data)
    except InputError as exc:
        raise exc.with_source(source) from None


def load_path(path) -> tuple[np.ndarray, list, list]:
    """Read a path CSV with the columns x, y, z (robot frame, mm); other columns are kept.

    Returns
    -------
    points : ndarray, shape (N, 3)
    header : list of str
    rows : list of list of str
        The fields of every row, as read (for :func:`save_path`).
    """
    path = os.fspath(path)
    source = f"path file {path}"
    header, rows = _read_csv(path, source)
    missing = [c for c in "xyz" if c not in header]
    if missing:
        raise InputError(f"the header must name the columns x,y,z; missing {','.join(missing)} in {','.join(header)}",
                         source)
    idx = [header.index(c) for c in "xyz"]
    pts = np.array([[_number(f[j], no, source) for j in idx] for no, f in rows])
    return pts, header, [f for _, f in rows]


def save_path(path, points, header: list, rows: list) -> None:
    """Write a path CSV atomically: ``rows`` with their x, y, z replaced by ``points`` (N, 3) mm."""
    from ..io import write_atomic

    idx = [header.index(c) for c in "xyz"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for p, fields in zip(points, rows):
        out = list(fields)
        for j, v in zip(idx, p):
            out[j] = f"{v:.9f}"
        w.writerow(out)
    write_atomic(path, buf.getvalue())


def load_pose_json(path) -> np.ndarray:
    """ref_from_body (4, 4) from a JSON file with the key ``ref_from_body`` (as ``calib slit pose --json`` writes)."""
    path = os.fspath(path)
    source = f"pose file {path}"
    data = load_json(path, source)
    if not isinstance(data, dict) or "ref_from_body" not in data:
        raise InputError("missing key `ref_from_body`", source)
    try:
        return check_transform(data["ref_from_body"], "ref_from_body")
    except InputError as exc:
        raise exc.with_source(source) from None
