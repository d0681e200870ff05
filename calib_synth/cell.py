"""A simulated robot cell for hand-eye calibration, with exact truth.

Eye-in-hand (paper 2): a camera on the robot flange looks at a calibration mask fixed
in the world (robot base) frame. Eye-to-hand: a fixed camera looks at a mask carried on
the flange. Stations are chosen as camera views of the mask (distance, tilt off the
mask normal, azimuth, roll), and the flange poses follow from the true transforms;
"Cartesian" stations are pure translations of a first station (the paper's set-up).

The robot reports each flange pose with optional noise (``robot_noise``: rotation deg,
translation mm, Gaussian per axis, independent between stations); the calibration sees
only the reported poses.

With ``kinematic_errors`` the cell also has a 6-axis serial arm (:class:`DHRobot`,
standard Denavit-Hartenberg): the TRUE arm, whose Denavit-Hartenberg parameters differ
from the nominal ones by joint-offset and link-length (optionally twist) errors, is
driven to each station's flange pose by inverse kinematics, and the robot reports the
flange pose its NOMINAL model gives for those joint angles (plus optional encoder noise).
The reported-minus-true pose error is then systematic, as on a real robot: a smooth
function of the joint configuration, correlated between stations.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.camera import Camera
from calib.targets.masks import Mask
from calib.transforms import (
    apply_transform,
    invert_transform,
    make_transform,
    matrix_from_euler_zyx,
    matrix_from_rvec,
    rvec_from_matrix,
)
from calib_synth.render import camera_from_mask_looking_at, render_view

#: A 1280×1024 industrial camera with a 12 mm lens (4.8 µm pixels).
CELL_CAMERA = Camera(ncx=1280, nfx=1280, sensor_dx_mm=0.0048, sensor_dy_mm=0.0048, cx=652.0, cy=509.0, sx=1.0,
                     focal_mm=12.0)
CELL_IMAGE_SIZE = (1280, 1024)
#: A 10×10 circle grid of 25 mm pitch with the ROS-Industrial origin dot.
CELL_MASK = Mask("circles", 10, 10, 25.0, origin_dot=True)


@dataclass(frozen=True)
class DHRobot:
    """A 6-axis serial arm in standard Denavit-Hartenberg form.

    Link i (1…6) is ``Rz(q_i + theta_offset_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i)``;
    ``forward(q)`` is the product of the six links, world (robot base) → flange.

    Attributes
    ----------
    a_mm, d_mm : ndarray (6,)
        Link lengths and offsets, mm.
    alpha_rad, theta_offset_rad : ndarray (6,)
        Link twists and joint zero offsets, rad.
    limits_rad : ndarray (6, 2)
        Joint ranges (low, high), rad.
    name : str
    """

    a_mm: np.ndarray
    alpha_rad: np.ndarray
    d_mm: np.ndarray
    theta_offset_rad: np.ndarray
    limits_rad: np.ndarray
    name: str = "robot"

    def links(self, q_rad: np.ndarray) -> np.ndarray:
        """The six link transforms (6, 4, 4) at joint angles ``q_rad`` (6,) rad; mm."""
        th = np.asarray(q_rad, dtype=float) + self.theta_offset_rad
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(self.alpha_rad), np.sin(self.alpha_rad)
        T = np.zeros((6, 4, 4))
        T[:, 0, 0], T[:, 0, 1], T[:, 0, 2], T[:, 0, 3] = ct, -st * ca, st * sa, self.a_mm * ct
        T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = st, ct * ca, -ct * sa, self.a_mm * st
        T[:, 2, 1], T[:, 2, 2], T[:, 2, 3] = sa, ca, self.d_mm
        T[:, 3, 3] = 1.0
        return T

    def frames(self, q_rad: np.ndarray) -> np.ndarray:
        """world_from_link_i (7, 4, 4) for i = 0 (base) … 6 (flange), mm."""
        out = np.empty((7, 4, 4))
        out[0] = np.eye(4)
        for i, L in enumerate(self.links(q_rad)):
            out[i + 1] = out[i] @ L
        return out

    def forward(self, q_rad: np.ndarray) -> np.ndarray:
        """world_from_flange (4, 4), mm, at joint angles ``q_rad`` (6,) rad."""
        return self.frames(q_rad)[6]

    def jacobian(self, q_rad: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, 6) at ``q_rad``: rows 0-2 the flange's angular velocity
        (rad per rad, world axes), rows 3-5 its origin's velocity (mm per rad)."""
        F = self.frames(q_rad)
        z, o = F[:6, :3, 2], F[:6, :3, 3]
        return np.vstack([z.T, np.cross(z, F[6, :3, 3] - o).T])

    def inverse(self, world_from_flange: np.ndarray, seeds_rad=None, *, tol_mm: float = 1e-10,
                max_iter: int = 200) -> np.ndarray:
        """Joint angles (6,) rad whose :meth:`forward` is ``world_from_flange`` (4, 4), mm.

        Damped least squares (Levenberg-Marquardt on the pose error, rotation weighted
        by 1000 mm/rad, to 1e-10 mm) from each seed in turn (default: :meth:`seeds`);
        the first solution within the joint limits (each joint wrapped by 2π into its
        range, nearest its seed) is returned, so a seed near the previous station keeps one arm
        configuration.

        Raises
        ------
        ValueError
            If no seed converges to the pose within the joint limits (out of reach).
        """
        T = np.asarray(world_from_flange, dtype=float)
        w = np.r_[np.full(3, 1000.0), np.ones(3)]
        for seed in (self.seeds(T) if seeds_rad is None else seeds_rad):
            q = np.array(seed, dtype=float)
            e = self._pose_error(T, q) * w
            lam = 1e-3
            for _ in range(max_iter):
                if np.max(np.abs(e)) < tol_mm:
                    break
                J = self.jacobian(q) * w[:, None]
                q_new = q + np.linalg.solve(J.T @ J + lam * np.eye(6), J.T @ e)
                e_new = self._pose_error(T, q_new) * w
                if np.linalg.norm(e_new) < np.linalg.norm(e):
                    q, e, lam = q_new, e_new, max(lam * 0.1, 1e-12)
                else:
                    lam *= 10.0
                    if lam > 1e8:
                        break
            if np.max(np.abs(e)) > 1e-7:
                continue
            q = _wrap_into(q, self.limits_rad, np.asarray(seed, dtype=float))
            if q is not None:
                return q
        p = T[:3, 3]
        raise ValueError(f"flange pose at ({p[0]:.0f}, {p[1]:.0f}, {p[2]:.0f}) mm is out of reach of "
                         f"{self.name} (no inverse kinematics within the joint limits)")

    def _pose_error(self, T: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(rotation vector rad, translation mm) (6,) taking forward(q) to T, world axes."""
        F = self.forward(q)
        return np.r_[rvec_from_matrix(T[:3, :3] @ F[:3, :3].T), T[:3, 3] - F[:3, 3]]

    def seeds(self, world_from_flange: np.ndarray) -> list:
        """Starting joint angles (rad) for :meth:`inverse`: base turned to the wrist centre,
        elbow up, a few shoulder, elbow and wrist angles."""
        T = np.asarray(world_from_flange, dtype=float)
        wc = T[:3, 3] - self.d_mm[5] * T[:3, 2]
        q1 = np.arctan2(wc[1], wc[0]) - self.theta_offset_rad[0]
        out = []
        for q5 in (-np.pi / 2, np.pi / 2):
            for q2 in (0.0, 0.5, -0.5):
                for q3 in (0.0, 0.5, -0.5):
                    for q4 in (0.0, np.pi):
                        out.append(np.array([q1, q2, q3, q4, q5, 0.0]))
        return out

    def perturbed(self, errors: KinematicErrors, rng: np.random.Generator) -> DHRobot:
        """A copy with Gaussian parameter errors drawn from ``rng``: joint offsets
        (σ ``errors.joint_deg``), every a and d (σ ``errors.link_mm``), twists
        (σ ``errors.twist_deg``)."""
        return replace(self, theta_offset_rad=self.theta_offset_rad + np.radians(rng.normal(0, errors.joint_deg, 6)),
                       a_mm=self.a_mm + rng.normal(0, errors.link_mm, 6),
                       d_mm=self.d_mm + rng.normal(0, errors.link_mm, 6),
                       alpha_rad=self.alpha_rad + np.radians(rng.normal(0, errors.twist_deg, 6)),
                       name=f"{self.name} (true)")

    def to_dict(self) -> dict:
        return {"name": self.name, "a_mm": self.a_mm.tolist(), "alpha_deg": np.degrees(self.alpha_rad).tolist(),
                "d_mm": self.d_mm.tolist(), "theta_offset_deg": np.degrees(self.theta_offset_rad).tolist()}


def _wrap_into(q: np.ndarray, limits: np.ndarray, near: np.ndarray) -> np.ndarray | None:
    """q with each joint moved by a multiple of 2π into its range (the value nearest ``near``), or None."""
    out = np.empty(6)
    for i, (v, (lo, hi)) in enumerate(zip(q, limits)):
        cands = v + 2 * np.pi * np.arange(-3, 4)
        cands = cands[(cands >= lo) & (cands <= hi)]
        if cands.size == 0:
            return None
        out[i] = cands[np.argmin(np.abs(cands - near[i]))]
    return out


#: A 6-axis industrial arm of 2.05 m reach with the dimensions of an ABB IRB 4600-60/2.05
#: (from its product specification: shoulder 495 mm up and 175 mm out, upper arm 900 mm,
#: elbow offset 175 mm, forearm 960 mm, wrist to flange 135 mm) and its axis ranges. At
#: q = 0 the upper arm is vertical, the forearm horizontal along world x and the flange
#: faces +x: flange at (1270, 0, 1570) mm. Representative of the robots that carry a
#: calibration camera over a bench; not ABB's own controller model.
IRB4600 = DHRobot(a_mm=np.array([175.0, 900.0, 175.0, 0.0, 0.0, 0.0]),
                  alpha_rad=np.radians([-90.0, 0.0, -90.0, 90.0, -90.0, 0.0]),
                  d_mm=np.array([495.0, 0.0, 0.0, 960.0, 0.0, 135.0]),
                  theta_offset_rad=np.radians([0.0, -90.0, 0.0, 0.0, 0.0, 180.0]),
                  limits_rad=np.radians([[-180, 180], [-90, 150], [-180, 75], [-400, 400], [-125, 120],
                                         [-400, 400]]),
                  name="IRB 4600-60/2.05-like arm")


@dataclass(frozen=True)
class KinematicErrors:
    """σ of a robot's systematic kinematic errors, and of its encoder noise.

    Attributes
    ----------
    joint_deg : float
        Joint zero-offset error, per joint, deg (typical after mastering: 0.01-0.05).
    link_mm : float
        Error of every Denavit-Hartenberg length (a and d), mm (typical: 0.1-0.5).
    twist_deg : float
        Error of every link twist α, deg (default 0).
    encoder_deg : float
        Independent noise of each joint reading at each station, deg (default 0).
    """

    joint_deg: float = 0.03
    link_mm: float = 0.3
    twist_deg: float = 0.0
    encoder_deg: float = 0.0

    def to_dict(self) -> dict:
        return {"joint_deg": self.joint_deg, "link_mm": self.link_mm, "twist_deg": self.twist_deg,
                "encoder_deg": self.encoder_deg}


@dataclass
class Cell:
    """A robot cell and its stations.

    Attributes
    ----------
    camera : Camera
        True intrinsics.
    mask : Mask
    eye_in_hand : bool
    X : ndarray (4, 4)
        True flange_from_camera (eye-in-hand) or world_from_camera (eye-to-hand), mm.
    Y : ndarray (4, 4)
        True world_from_mask (eye-in-hand) or flange_from_mask (eye-to-hand), mm.
    world_from_flange_true : list of ndarray (4, 4)
    world_from_flange : list of ndarray (4, 4)
        As the robot reports them (with ``robot_noise``).
    image_size : (int, int)
    cartesian : list of int
        Stations that are pure translations of station 0.
    robot_nominal, robot_true : DHRobot or None
        With ``kinematic_errors``: the arm as its controller models it, and as it is.
    joints_rad : ndarray (n, 6) or None
        With ``kinematic_errors``: the true joint angles at each station, rad
        (``robot_true.forward(joints_rad[k]) == world_from_flange_true[k]``).
    joints_reported_rad : ndarray (n, 6) or None
        The encoder readings (``joints_rad`` plus encoder noise);
        ``world_from_flange[k] == robot_nominal.forward(joints_reported_rad[k])`` (before
        any ``robot_noise``).
    """

    camera: Camera
    mask: Mask
    eye_in_hand: bool
    X: np.ndarray
    Y: np.ndarray
    world_from_flange_true: list
    world_from_flange: list
    image_size: tuple
    cartesian: list
    robot_nominal: DHRobot | None = None
    robot_true: DHRobot | None = None
    joints_rad: np.ndarray | None = None
    joints_reported_rad: np.ndarray | None = None
    kinematic_errors: KinematicErrors | None = field(default=None)

    @property
    def n_stations(self) -> int:
        return len(self.world_from_flange)

    def camera_from_mask(self, k: int) -> np.ndarray:
        """True camera_from_mask (4, 4) at station k."""
        B = self.world_from_flange_true[k]
        if self.eye_in_hand:
            return invert_transform(self.X) @ invert_transform(B) @ self.Y
        return invert_transform(self.X) @ B @ self.Y

    def pixels(self, k: int, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> tuple:
        """Mask points (N, 3) mm and their exact (or noisy) pixels (N, 2) at station k."""
        p = self.mask.points_mask()
        uv = self.camera.project(apply_transform(self.camera_from_mask(k), p))
        if noise_px > 0:
            uv = uv + (rng or np.random.default_rng(k)).normal(0, noise_px, uv.shape)
        return p, uv

    def views(self, noise_px: float = 0.0, rng: np.random.Generator | None = None) -> list:
        """``[(points_mask, pixels)]`` for every station (calib.calibrate_hand_eye's ``views``)."""
        rng = rng or np.random.default_rng(0)
        return [self.pixels(k, noise_px, rng) for k in range(self.n_stations)]

    def render(self, k: int, *, blur_px: float = 0.8, noise: float = 2.0, seed: int = 0,
               supersample: int = 2) -> np.ndarray:
        """The image (h, w) uint8 the camera takes at station k (calib_synth.render.render_view)."""
        image, _ = render_view(self.mask, self.camera, self.camera_from_mask(k), self.image_size, blur_px=blur_px,
                               vignetting=0.2, noise=noise, rng=np.random.default_rng(seed + 1000 * k),
                               supersample=supersample)
        return image

    def truth(self) -> dict:
        """JSON-ready truth."""
        x_name, y_name = ("flange_from_camera", "world_from_mask") if self.eye_in_hand else \
            ("world_from_camera", "flange_from_mask")
        out = {"eye_in_hand": self.eye_in_hand, x_name: self.X.tolist(), y_name: self.Y.tolist(),
               "focal_mm": self.camera.focal_mm, "world_from_flange_true": [B.tolist() for B in
                                                                            self.world_from_flange_true]}
        if self.robot_true is not None:
            out["robot"] = {"nominal": self.robot_nominal.to_dict(), "true": self.robot_true.to_dict(),
                            "kinematic_errors": self.kinematic_errors.to_dict(),
                            "joints_deg": np.degrees(self.joints_rad).tolist(),
                            "joints_reported_deg": np.degrees(self.joints_reported_rad).tolist()}
        return out


def perturb_pose(T: np.ndarray, rot_deg: float, trans_mm: float, rng: np.random.Generator) -> np.ndarray:
    """T with a random rotation (about the base axes, σ ``rot_deg`` per axis) and translation
    (σ ``trans_mm`` per axis): the error model of a robot's reported pose."""
    R = matrix_from_rvec(rng.normal(0, np.radians(rot_deg), 3)) @ T[:3, :3] if rot_deg > 0 else T[:3, :3]
    t = T[:3, 3] + (rng.normal(0, trans_mm, 3) if trans_mm > 0 else 0.0)
    return make_transform(R, t)


def draw_camera_from_mask(rng: np.random.Generator, mask: Mask = CELL_MASK, camera: Camera = CELL_CAMERA,
                          image_size: tuple = CELL_IMAGE_SIZE, distance_mm: tuple = (700.0, 950.0),
                          max_tilt_deg: float = 35.0, *, first: bool = False, station: int = 0) -> np.ndarray:
    """One random station of :func:`make_cell`: a camera_from_mask (4, 4), mm, that sees the
    whole mask (40 px margin), tilted 8 deg to ``max_tilt_deg`` from the mask normal (0 to
    ``max_tilt_deg`` if ``first``).

    Raises
    ------
    ValueError
        If no such view is found in 100 draws (names ``station``).
    """
    for _ in range(100):
        tilt = rng.uniform(0.0 if first else min(8.0, max_tilt_deg), max_tilt_deg)
        cm = camera_from_mask_looking_at(mask, rng.uniform(*distance_mm), tilt, rng.uniform(-180, 180),
                                         rng.uniform(-180, 180))
        uv = camera.project(apply_transform(cm, mask.points_mask()))
        margin = 40
        if (uv.min(axis=0) > margin).all() and (uv.max(axis=0) < np.array(image_size) - margin).all():
            return cm
    raise ValueError(f"no view of the whole mask found for station {station} in 100 draws: widen distance_mm")


def make_cell(rng: np.random.Generator, n_stations: int = 12, *, eye_in_hand: bool = True, n_cartesian: int = 0,
              robot_noise: tuple = (0.0, 0.0), distance_mm: tuple = (700.0, 950.0), max_tilt_deg: float = 35.0,
              camera: Camera = CELL_CAMERA, mask: Mask = CELL_MASK, image_size: tuple = CELL_IMAGE_SIZE,
              cartesian_step_mm: float = 60.0, kinematic_errors: KinematicErrors | None = None,
              robot: DHRobot = IRB4600, world_from_camera: np.ndarray | None = None,
              flange_from_mask: np.ndarray | None = None) -> Cell:
    """A random cell whose stations all see the whole mask.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_stations : int
        Stations in all.
    eye_in_hand : bool
    n_cartesian : int
        How many of them (after station 0) are pure translations of station 0, each
        moved by up to ``cartesian_step_mm`` along x, y and the mask normal.
    robot_noise : (float, float)
        σ of the reported flange rotation (deg) and position (mm).
    distance_mm : (float, float)
        Range of camera-to-mask-centre distances.
    max_tilt_deg : float
        Largest angle between the camera axis and the mask normal.
    kinematic_errors : KinematicErrors, optional
        Give the cell a kinematic arm (``robot``) with these errors, drawn from ``rng``
        after the stations: the true arm reaches each station, the nominal one reports
        it (module docstring). ``robot_noise``, if also given, is added on top. Meant for
        eye-in-hand cells: eye-to-hand stations mostly turn the flange (and the mask on it)
        back towards the arm's base, out of its reach.
    robot : DHRobot
        The nominal arm (default :data:`IRB4600`).

    Raises
    ------
    ValueError
        If no view of the whole mask is found, or (with ``kinematic_errors``) a
        station is out of the arm's reach.
    """
    centre = mask.points_mask().mean(axis=0)
    # the hand-eye transform: camera 80-120 mm out on the flange, looking roughly along flange z
    X_hand = make_transform(matrix_from_euler_zyx(*np.radians(rng.uniform(-15, 15, 3) + [90, 0, 0])),
                            rng.uniform([-60, -40, 80], [60, 40, 120]))
    # the mask, somewhere in front of the robot, face up (its z axis, out of the printed face, near world +z)
    Y_world = make_transform(matrix_from_euler_zyx(*np.radians([rng.uniform(-180, 180), rng.uniform(-5, 5),
                                                                rng.uniform(-5, 5)])),
                             rng.uniform([700, -300, 0], [1000, 300, 100]))
    poses_cm = [draw_camera_from_mask(rng, mask, camera, image_size, distance_mm, max_tilt_deg, first=k == 0,
                                      station=k) for k in range(n_stations)]
    if eye_in_hand:
        X, Y = X_hand, Y_world
        # world_from_flange = world_from_mask @ mask_from_camera @ camera_from_flange
        B = [Y @ invert_transform(cm) @ invert_transform(X) for cm in poses_cm]
    else:
        # a fixed camera 1.2-1.6 m from the base, looking at the working volume; the mask on the flange
        X = make_transform(matrix_from_euler_zyx(*np.radians([rng.uniform(-30, 30), rng.uniform(-10, 10), -120])),
                           rng.uniform([600, -200, 1200], [900, 200, 1500])) if world_from_camera is None \
            else np.asarray(world_from_camera, dtype=float)
        Y = np.asarray(flange_from_mask, dtype=float) if flange_from_mask is not None else \
            make_transform(matrix_from_euler_zyx(*np.radians(rng.uniform(-20, 20, 3))),
                           rng.uniform([-80, -80, 60], [80, 80, 120]) - centre * [1, 1, 0])
        B = [X @ cm @ invert_transform(Y) for cm in poses_cm]
    cartesian = []
    for k in range(1, min(n_cartesian, n_stations - 1) + 1):
        for _ in range(100):
            delta = rng.uniform(-1, 1, 3) * cartesian_step_mm
            Bk = B[0].copy()
            Bk[:3, 3] += delta
            cm = (invert_transform(X) @ invert_transform(Bk) @ Y) if eye_in_hand else (invert_transform(X) @ Bk @ Y)
            uv = camera.project(apply_transform(cm, mask.points_mask()))
            if (uv.min(axis=0) > 20).all() and (uv.max(axis=0) < np.array(image_size) - 20).all():
                break
        else:
            raise ValueError(f"no pure translation of station 0 keeps the mask in view (station {k})")
        B[k] = Bk
        cartesian.append(k)
    if kinematic_errors is None:
        reported = [perturb_pose(T, robot_noise[0], robot_noise[1], rng) for T in B]
        return Cell(camera, mask, eye_in_hand, X, Y, B, reported, tuple(image_size), cartesian)
    true_robot = robot.perturbed(kinematic_errors, rng)
    joints = robot_joints(true_robot, B)
    read = joints + (np.radians(rng.normal(0, kinematic_errors.encoder_deg, joints.shape))
                     if kinematic_errors.encoder_deg > 0 else 0.0)
    reported = [perturb_pose(robot.forward(q), robot_noise[0], robot_noise[1], rng) for q in read]
    return Cell(camera, mask, eye_in_hand, X, Y, B, reported, tuple(image_size), cartesian, robot, true_robot,
                joints, read, kinematic_errors)


def robot_joints(robot: DHRobot, world_from_flange: list) -> np.ndarray:
    """Joint angles (n, 6) rad that take ``robot`` to each pose, one arm configuration
    throughout (each station's inverse kinematics seeded with the previous solution).

    Raises
    ------
    ValueError
        If a pose is out of reach (names the station).
    """
    out = []
    for k, T in enumerate(world_from_flange):
        seeds = robot.seeds(T)
        if out:
            seeds = [out[-1]] + seeds
        try:
            out.append(robot.inverse(T, seeds))
        except ValueError as e:
            raise ValueError(f"station {k}: {e}") from None
    return np.array(out)
