"""Simulated laser slit-light sensors (paper 1), with exact truth.

Scenes
------
A :class:`SlitScene` is a set of sensors, each looking at one straight corner line of the
body: the line's feature points a, b and the outward normals of the two faces that meet
there (body frame), the sensor's light plane and its ref_from_sensor (x = the plane normal,
z = the viewing direction, origin at the nominal corner point, the centre of the field of
view). Made by :func:`fig6_scene` (the box of the paper's section 5), :func:`car_body_scene` (six
sensors on the corner lines of a car body on a sealing line) and :func:`random_scene`.

Measurements
------------
- :func:`measure`: the exact measured points (:func:`calib.slit.intersect`) plus Gaussian
  noise in each light plane (sensor y and z).
- :func:`stripe_polyline`, :func:`render_stripe`, :func:`measure_by_images`: the stripe the
  light draws on the two faces, rendered as the sensor's CCD image with OpenCV
  (anti-aliased polyline on a supersampled canvas, Gaussian blur, area down-sampling,
  background and grey-level noise), then measured back with the corner algorithm
  (:func:`calib.slit.corner_from_image`).

:func:`write_samples` wrote the files of ``samples/slit`` from these scenes.

The slit studies that use these scenes (``python -m calib_synth.study slit-motion | slit-sensors``)
are :mod:`calib_synth.studies.slit_motion` and :mod:`calib_synth.studies.slit_sensors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from calib.slit import SlitSetup, corner_from_image, intersect, paper_example_setup, sensor_to_ref
from calib.transforms import (
    apply_transform,
    invert_transform,
    make_transform,
    matrix_from_euler_zyx,
    matrix_from_rvec,
)


@dataclass(frozen=True)
class SlitScene:
    """Slit sensors on the corner lines of a body.

    Attributes
    ----------
    name : str
    names : tuple of str
        Sensor names.
    planes : ndarray, shape (S, 4)
        Light planes (a, b, c, d), unit normals, ref frame.
    lines : ndarray, shape (S, 2, 3)
        Feature points a, b, body frame, mm.
    face_normals : ndarray, shape (S, 2, 3)
        Outward unit normals of the two faces meeting at each feature line, body frame.
    ref_from_sensor : ndarray, shape (S, 4, 4)
        Sensor frames: x = plane normal, z = viewing direction (in the plane), origin at the
        nominal measured point.
    size_mm : float
        Length scale of the body (motion sizes are relative to it).
    """

    name: str
    names: tuple
    planes: np.ndarray
    lines: np.ndarray
    face_normals: np.ndarray
    ref_from_sensor: np.ndarray
    size_mm: float

    def __len__(self) -> int:
        return len(self.planes)

    def setup(self) -> SlitSetup:
        """The :class:`calib.slit.SlitSetup` (raises DegenerateConfigurationError at rank < 6)."""
        return SlitSetup(self.planes, self.lines, names=self.names, ref_from_sensor=list(self.ref_from_sensor))

    def subset(self, indices) -> SlitScene:
        """The scene with the sensors ``indices`` only."""
        idx = list(indices)
        return replace(self, names=tuple(self.names[i] for i in idx), planes=self.planes[idx],
                       lines=self.lines[idx], face_normals=self.face_normals[idx],
                       ref_from_sensor=self.ref_from_sensor[idx])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _sensor_frame(plane: np.ndarray, point: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """ref_from_sensor with x = plane normal, z = −outward projected into the plane, origin ``point``."""
    x = plane[:3]
    z = _unit(-(outward - (outward @ x) * x))
    return make_transform(np.column_stack([x, np.cross(z, x), z]), point)


def _make_scene(name, names, planes, lines, face_normals, size_mm) -> SlitScene:
    planes = np.asarray(planes, float)
    planes = planes / np.linalg.norm(planes[:, :3], axis=1)[:, None]
    lines = np.asarray(lines, float)
    face_normals = np.asarray(face_normals, float)
    setup_points = _nominal_points(planes, lines)
    frames = np.array([_sensor_frame(pl, p, fn.sum(axis=0)) for pl, p, fn in zip(planes, setup_points, face_normals)])
    return SlitScene(name, tuple(names), planes, lines, face_normals, frames, float(size_mm))


def _nominal_points(planes, lines) -> np.ndarray:
    return intersect(planes, lines)


def fig6_scene(scale: float = 100.0) -> SlitScene:
    """The paper's Fig 6: four sensors on the edges of the box [0, 2] × [0, 2] × [−2, 0] (× ``scale`` mm).

    Feature lines and light planes are those of section 5 (:func:`calib.slit.paper_example_setup`);
    every light plane is perpendicular to its edge, so each stripe is an L (a 90° corner).
    """
    ex = paper_example_setup(scale)
    X, Y, Z = np.eye(3)
    faces = [(Z, X), (Z, Y), (Z, -Y), (X, -Y)]  # top/front, top/left, top/right, front/right
    return _make_scene("fig6", ex.names, ex.planes, ex.lines, np.array(faces), 2 * scale)


#: The car-body edges of :func:`car_body_scene`: (name, nominal point mm, line direction,
#: outward direction, half dihedral of the face normals deg, tilt of the light plane from
#: perpendicular to the line deg).
CAR_EDGES = (
    ("a-pillar-left", (700, 720, 1150), (-0.55, -0.25, 0.80), (0.5, 0.6, 0.6), 45, 25),
    ("c-pillar-right", (-1350, -700, 1100), (-0.60, 0.20, -0.77), (-0.5, -0.7, 0.5), 40, 20),
    ("sill-left", (300, 880, 300), (1.0, 0.08, 0.05), (0.0, 1.0, -0.3), 50, 30),
    ("wheel-arch-right", (1350, -870, 650), (0.35, 0.05, -0.94), (0.2, -1.0, 0.1), 45, 15),
    ("tail-lamp-left", (-2150, 650, 850), (0.15, 0.35, 0.92), (-1.0, 0.3, 0.0), 35, 25),
    ("hood-front", (2000, -250, 800), (0.12, 0.99, -0.06), (1.0, 0.0, 0.5), 45, 20),
)


def car_body_scene(half_length_mm: float = 60.0) -> SlitScene:
    """Six sensors on the corner lines of a car body (about 4.5 × 1.8 × 1.4 m) on a sealing line.

    Body frame: x forward, y left, z up, origin on the floor under the body centre. The edges
    (:data:`CAR_EDGES`) have different directions and no symmetry; each light plane is
    tilted from perpendicular to its line, as a sensor that must look past the body would be.
    """
    names, planes, lines, faces = [], [], [], []
    for name, p0, u, out, half_deg, tilt_deg in CAR_EDGES:
        p0, u = np.array(p0, float), _unit(u)
        o = _unit(np.array(out, float) - (np.array(out, float) @ u) * u)
        h = np.radians(half_deg)
        n1, n2 = (matrix_from_rvec(s * h * u) @ o for s in (1.0, -1.0))
        q = _unit(np.cross(u, o))
        tau = np.radians(tilt_deg)
        n = np.cos(tau) * u + np.sin(tau) * q
        names.append(name)
        planes.append(np.append(n, -n @ p0))
        lines.append([p0 - half_length_mm * u, p0 + half_length_mm * u])
        faces.append([n1, n2])
    return _make_scene("car", names, planes, lines, faces, 1000.0)


def random_scene(rng: np.random.Generator, n_sensors: int, size_mm: float = 500.0,
                 min_cos: float = 0.3) -> SlitScene:
    """Random lines in a cube of ±``size_mm``, random light planes crossing them at more than
    asin(``min_cos``) from parallel, random 60–120° edges."""
    names, planes, lines, faces = [], [], [], []
    for i in range(n_sensors):
        p0 = rng.uniform(-size_mm, size_mm, 3)
        u = _unit(rng.normal(size=3))
        while True:
            n = _unit(rng.normal(size=3))
            if abs(n @ u) > min_cos:
                break
        o = _unit(np.cross(u, rng.normal(size=3)))
        h = np.radians(rng.uniform(30, 60))
        names.append(f"s{i + 1}")
        planes.append(np.append(n, -n @ p0))
        half = rng.uniform(0.05, 0.2) * size_mm
        lines.append([p0 - half * u * rng.uniform(0.3, 1.0), p0 + half * u])
        faces.append([matrix_from_rvec(h * u) @ o, matrix_from_rvec(-h * u) @ o])
    return _make_scene("random", names, planes, lines, faces, size_mm)


def motion(size: float, direction: np.ndarray, length_mm: float) -> np.ndarray:
    """ref_from_body of a motion: z-y-x angles ``size · direction[:3]`` rad and translation
    ``size · length_mm · direction[3:]`` mm. ``direction`` (6,) sets the shape of the motion."""
    d = np.asarray(direction, float)
    return make_transform(matrix_from_euler_zyx(*(size * d[:3])), size * length_mm * d[3:])


def measure(scene: SlitScene, ref_from_body: np.ndarray, noise_mm: float = 0.0,
            rng: np.random.Generator | None = None) -> np.ndarray:
    """Measured points (S, 3), ref mm: the exact intersections plus Gaussian noise of
    ``noise_mm`` on each of the sensor's y and z (so the points stay in their planes)."""
    P = intersect(scene.planes, scene.lines, ref_from_body)
    if noise_mm > 0:
        g = (rng or np.random.default_rng()).normal(0.0, noise_mm, (len(scene), 2))
        P = P + g[:, :1] * scene.ref_from_sensor[:, :3, 1] + g[:, 1:] * scene.ref_from_sensor[:, :3, 2]
    return P


# -- stripe images ----------------------------------------------------------------------------

def pixel_from_plane(mm_per_px: float = 0.05, shape: tuple = (480, 640),
                     perspective_per_mm: tuple = (0.0, 1e-3)) -> np.ndarray:
    """Homography (3, 3) from light-plane (y, z, 1) mm to pixels (u, v, 1) of a CCD of ``shape``
    (rows, columns): the field-of-view centre (y = z = 0) at the image centre, ``mm_per_px``
    there, rows increasing with z (away from the sensor), a small projective term as a
    Scheimpflug sensor has. Its inverse is the sensor's ``plane_from_pixel``."""
    h, w = shape
    k = 1.0 / mm_per_px
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    p1, p2 = perspective_per_mm
    return np.array([[k + cx * p1, cx * p2, cx], [cy * p1, k + cy * p2, cy], [p1, p2, 1.0]])


def _apply_h(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    q = np.column_stack([p, np.ones(len(p))]) @ H.T
    return q[:, :2] / q[:, 2:]


def stripe_polyline(scene: SlitScene, i: int, ref_from_body: np.ndarray, length_mm: float = 8.0) -> np.ndarray:
    """The stripe of sensor ``i`` on the moved body: (3, 2) = (branch end, corner, branch end)
    in its light plane, sensor (y, z) mm.

    Each branch is the light plane's cut of one face: from the exact measured point along
    ``n_plane × n_face`` (the face normal moved with the body), into the face.
    """
    R = ref_from_body[:3, :3]
    P = measure(scene.subset([i]), ref_from_body)[0]
    n = scene.planes[i, :3]
    w = R @ (scene.lines[i, 1] - scene.lines[i, 0])
    nf = scene.face_normals[i] @ R.T
    ends = []
    for j in range(2):
        f = np.cross(w, nf[j])
        if f @ nf[1 - j] > 0:  # the face goes away from the edge, behind the other face
            f = -f
        d = _unit(np.cross(n, nf[j]))
        if d @ f < 0:
            d = -d
        ends.append(P + length_mm * d)
    pts = np.array([ends[0], P, ends[1]])
    yz = apply_transform(invert_transform(scene.ref_from_sensor[i]), pts)[:, 1:]
    return yz if yz[0, 0] <= yz[2, 0] else yz[::-1]


def render_stripe(polyline_px: np.ndarray, shape: tuple = (480, 640), *, sigma_px: float = 1.5,
                  peak: float = 200.0, background: float = 12.0, noise: float = 0.0, supersample: int = 4,
                  rng: np.random.Generator | None = None) -> np.ndarray:
    """A CCD image (uint8, ``shape``) of a laser stripe along a polyline, rendered with OpenCV.

    The polyline (K, 2) in px (u, v; integers at pixel centres) is drawn anti-aliased, 1
    canvas pixel wide, on a canvas ``supersample`` times finer, blurred with a Gaussian of
    ``sigma_px`` pixels, reduced by area averaging (pixel integration), scaled so that the brightest pixel
    is ``peak`` grey levels above ``background``, given Gaussian
    grey-level noise ``noise`` and rounded to 8 bits.
    """
    h, w = shape
    S = int(supersample)
    canvas = np.zeros((h * S, w * S), np.uint8)
    hr = (np.asarray(polyline_px, float) * S + (S - 1) / 2.0) * 16  # 4 fractional bits
    cv2.polylines(canvas, [np.round(hr).astype(np.int32).reshape(-1, 1, 2)], False, 255, 1, cv2.LINE_AA, 4)
    # optical blur, then pixel integration (area reduction). The blur is split: 0.8 px on the
    # fine canvas, so that the reduced image is already smooth, and the rest at the image's
    # resolution (all of it on the fine canvas is many times slower, and gives the same)
    first = min(sigma_px, 0.8)
    img = cv2.GaussianBlur(canvas.astype(np.float32) / 255.0, (0, 0), first * S)
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    if sigma_px > first:
        img = cv2.GaussianBlur(img, (0, 0), math.sqrt(sigma_px ** 2 - first ** 2))
    img = background + img * (peak / max(float(img.max()), 1e-12))
    if noise > 0:
        img = img + (rng or np.random.default_rng()).normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def stripe_rows(polyline_px: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The exact row v (px) of the polyline (K, 2) at columns ``u`` (a polyline monotonic in u)."""
    p = np.asarray(polyline_px, float)
    order = np.argsort(p[:, 0])
    return np.interp(u, p[order, 0], p[order, 1])


def measure_by_images(scene: SlitScene, ref_from_body: np.ndarray, rng: np.random.Generator | None = None, *,
                      noise: float = 2.0, mm_per_px: float = 0.05, shape: tuple = (480, 640),
                      sigma_px: float = 1.5, method: str = "centroid") -> tuple[np.ndarray, list]:
    """Measured points (S, 3), ref mm, through rendered stripe images and the corner algorithm.

    Returns
    -------
    points_ref : ndarray, shape (S, 3)
    images : list of ndarray
        The rendered images, one per sensor.
    """
    H = pixel_from_plane(mm_per_px, shape)
    plane_from_pixel = np.linalg.inv(H)
    points, images = [], []
    for i in range(len(scene)):
        yz = stripe_polyline(scene, i, ref_from_body)
        img = render_stripe(_apply_h(H, yz), shape, sigma_px=sigma_px, noise=noise, rng=rng)
        corner = corner_from_image(img, plane_from_pixel, method=method)
        points.append(sensor_to_ref(scene.ref_from_sensor[i], corner.point[None])[0])
        images.append(img)
    return np.array(points), images


# -- samples/slit -----------------------------------------------------------------------------

#: The body poses of the bundled samples: z-y-x angles in degrees and translations in mm.
SAMPLE_POSES = {"fig6": ((0.8, -0.5, 0.3), (1.2, -0.7, 0.4)), "car": ((0.3, 0.2, -0.4), (3.0, -2.0, 1.5))}
#: robot_from_ref of the fig6 sample: the robot base 1.5 m in front of the box, turned 90 deg.
SAMPLE_ROBOT_FROM_REF = make_transform(matrix_from_euler_zyx(np.pi / 2, 0.0, 0.0), [1500.0, 200.0, -750.0])


def _yaml_list(a, fmt: str = "{:.10g}") -> str:
    a = np.asarray(a, float)
    a = np.where(np.abs(a) < 1e-12, 0.0, a)
    if a.ndim == 1:
        return "[" + ", ".join(fmt.format(float(v) + 0.0) for v in a) + "]"
    return "[" + ", ".join(_yaml_list(r, fmt) for r in a) + "]"


def write_samples(folder) -> list:
    """Write the files of ``samples/slit`` (see its SOURCE.txt) into ``folder``; return their paths.

    - ``fig6_setup.yaml``: the paper's Fig 6 box at 100 mm per unit (a 200 mm box), light planes
      as planes, and a robot_from_ref; ``fig6_measurements.csv`` (sensor,X,Y,Z) at
      SAMPLE_POSES["fig6"], exact to 1e-6 mm; ``fig6_path.csv``, a sealing path along the box's
      top edges taught at the nominal pose (robot frame).
    - ``car_setup.yaml``: the six car-body sensors with their ref_from_sensor (the first by its
      calibration angles and a known point instead, eqs 1-10); ``car_measurements_yz.csv``
      (sensor,y,z in each light plane) at SAMPLE_POSES["car"] with 0.02 mm noise, rounded to 1e-4 mm.
    - ``truth.json``: the true poses.
    """
    import json
    import os

    from calib.io import write_atomic

    written = []

    def put(name, text):
        path = os.path.join(folder, name)
        write_atomic(path, text)
        written.append(path)

    os.makedirs(folder, exist_ok=True)
    truth = {}
    for key in ("fig6", "car"):
        ang, t = SAMPLE_POSES[key]
        truth[key] = make_transform(matrix_from_euler_zyx(*np.radians(ang)), t)
    fig = fig6_scene(100.0)
    lines = ["description: paper 1, Fig 6 (section 5) at 100 mm per unit, a 200 mm box; "
             "made by calib_synth.slit.write_samples",
             "units: mm", f"robot_from_ref: {_yaml_list(SAMPLE_ROBOT_FROM_REF)}", "sensors:"]
    for name, pl, ln in zip(fig.names, fig.planes, fig.lines):
        lines += [f"  - name: {name}", f"    plane: {_yaml_list(pl)}", f"    line: {_yaml_list(ln)}"]
    put("fig6_setup.yaml", "\n".join(lines) + "\n")
    P = measure(fig, truth["fig6"])
    put("fig6_measurements.csv", "sensor,X,Y,Z\n" + "".join(
        f"{n},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}\n" for n, p in zip(fig.names, P)))
    body = [(200, y, 0) for y in range(0, 201, 50)] + [(x, 200, 0) for x in range(150, -1, -50)]
    path_robot = apply_transform(SAMPLE_ROBOT_FROM_REF, np.array(body, float))
    put("fig6_path.csv", "id,x,y,z\n" + "".join(f"p{i + 1},{p[0]:.3f},{p[1]:.3f},{p[2]:.3f}\n"
                                               for i, p in enumerate(path_robot)))
    car = car_body_scene()
    lines = [("description: six slit sensors on the corner lines of a car body on a sealing line "
              "(calib_synth.slit.car_body_scene); made by calib_synth.slit.write_samples"), "units: mm", "sensors:"]
    for i, (name, T, ln) in enumerate(zip(car.names, car.ref_from_sensor, car.lines)):
        lines.append(f"  - name: {name}")
        if i == 0:  # the sensor calibration of eqs 1-10: the axes' inclinations, the x sweep, a known point
            R = T[:3, :3]
            theta = np.degrees(np.arcsin(R[2]))
            phi = np.degrees(np.arctan2(R[1, 0], R[0, 0]))
            yz = np.array([3.0, 2.0])
            known = apply_transform(T, np.array([[0.0, *yz]]))[0]
            lines += ["    calibration:", "      axis: x", f"      theta_deg: {_yaml_list(theta, '{:.12f}')}",
                      f"      phi_deg: {phi:.12f}", f"      point_sensor: {_yaml_list(yz)}",
                      f"      point_ref: {_yaml_list(known, '{:.12f}')}"]
        else:
            lines.append(f"    ref_from_sensor: {_yaml_list(T, '{:.12g}')}")
        lines.append(f"    line: {_yaml_list(ln, '{:.12g}')}")
    put("car_setup.yaml", "\n".join(lines) + "\n")
    P = measure(car, truth["car"], 0.02, np.random.default_rng(7))
    yz = [apply_transform(invert_transform(T), p[None])[0, 1:] for T, p in zip(car.ref_from_sensor, P)]
    put("car_measurements_yz.csv", "sensor,y,z\n" + "".join(f"{n},{v[0]:.4f},{v[1]:.4f}\n"
                                                            for n, v in zip(car.names, yz)))
    put("truth.json", json.dumps({k: {"ref_from_body": T.tolist(), "euler_zyx_deg": list(SAMPLE_POSES[k][0]),
                                      "translation_mm": list(SAMPLE_POSES[k][1])} for k, T in truth.items()},
                                 indent=2) + "\n")
    return written
