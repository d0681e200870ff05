"""Paper 1 (laser slit-light sensors): calib.slit, calib.cli.slit and calib_synth.slit.

Every number is checked against an independent truth: the defining property of the sensor
rotation (axis inclinations and sweep), exact synthetic geometry (calib_synth.slit), finite
differences of the exact model, rendered stripes with known centre lines, and the paper's
printed example (with the printed entries that the derivation contradicts listed here).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib.cli.main import EXIT_DEGENERATE, EXIT_INPUT, EXIT_USAGE
from calib.errors import DegenerateConfigurationError, InputError
from calib.slit import (
    PAPER_EQ66_A,
    PAPER_EQ67_A_PINV,
    HorizontalFeatureLineError,
    LineParallelToPlaneError,
    NoCornerError,
    SlitSetup,
    compare_with_paper,
    corner_from_image,
    correct_path,
    estimate_pose_2d,
    estimate_pose_3d,
    fit_corner,
    intersect,
    jacobian,
    light_plane,
    load_measurements,
    load_setup,
    paper_example_setup,
    row_labels,
    sensor_rotation,
    sensor_to_ref,
    sensor_transform,
    sensor_translation,
    setup_from_dict,
    stripe_centres,
)
from calib.transforms import make_transform, matrix_from_euler_zyx, rot_x, rot_y, rot_z, rotation_angle_deg
from calib_synth.slit import (
    car_body_scene,
    fig6_scene,
    measure,
    measure_by_images,
    motion,
    pixel_from_plane,
    random_scene,
    render_stripe,
    stripe_rows,
)
from calib_synth.studies.slit_motion import slit_motion
from calib_synth.studies.slit_sensors import slit_sensors

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "samples" / "slit"


def pose_errors(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error rad, translation error mm)."""
    return (np.radians(rotation_angle_deg(T_est[:3, :3], T_true[:3, :3])),
            float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])))


# -- sensor calibration (eqs 1-10) ------------------------------------------------------------

@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_sensor_rotation_has_the_measured_inclinations_and_sweep(axis):
    """For random sensor orientations: measure the axes' inclinations and the sweep of the
    chosen axis, and check that the rotation built from them has exactly those (and is the
    original orientation, which they determine)."""
    k = "xyz".index(axis)
    for R_true in Rotation.random(25, random_state=11 + k).as_matrix():
        theta = np.arcsin(R_true[2])  # inclination of sensor axis i above the horizontal plane
        phi = np.arctan2(R_true[1, k], R_true[0, k])  # sweep of the chosen axis from ref X
        R = sensor_rotation(*theta, phi, axis)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(np.arcsin(R[2]), theta, atol=1e-10)
        sweep = np.arctan2(R[1, k], R[0, k])
        assert abs(np.angle(np.exp(1j * (sweep - phi)))) < 1e-10
        assert np.allclose(R, R_true, atol=1e-10)


def test_eq6_as_printed_inclines_the_z_axis_by_minus_theta3():
    """The printed eq 6 (Rx(+theta3)) gives the sensor z axis the inclination -theta3;
    sensor_rotation(axis="z") uses Rx(-theta3) and gives +theta3 (module docstring)."""
    theta1, theta3, phi = np.radians(12.0), np.radians(-31.0), np.radians(57.0)
    tp = np.arcsin(np.sin(theta1) / np.cos(theta3))
    printed = rot_y(np.pi / 2) @ rot_z(np.pi / 2) @ rot_y(phi) @ rot_x(theta3) @ rot_z(tp)
    assert np.isclose(np.arcsin(printed[2, 2]), -theta3)
    theta2 = np.arcsin(np.sqrt(1 - np.sin(theta1) ** 2 - np.sin(theta3) ** 2))
    ours = sensor_rotation(theta1, theta2, theta3, phi, "z")
    assert np.isclose(np.arcsin(ours[2, 2]), theta3) and np.isclose(np.arcsin(ours[2, 0]), theta1)


def test_sensor_rotation_rejects_inconsistent_angles():
    t1, t2 = np.radians(20.0), np.radians(35.0)
    t3 = np.arcsin(np.sqrt(1 - np.sin(t1) ** 2 - np.sin(t2) ** 2))
    sensor_rotation(t1, t2, -t3, 0.3, "x")  # consistent: the z axis points down
    with pytest.raises(InputError, match="theta3.*disagrees"):
        sensor_rotation(t1, t2, t3 + np.radians(3), 0.3, "x")
    with pytest.raises(InputError, match="impossible inclinations"):
        sensor_rotation(np.radians(60), np.radians(50), 0.0, 0.3, "x")
    with pytest.raises(InputError, match="vertical"):
        sensor_rotation(np.pi / 2, 0.0, 0.0, 0.3, "x")
    with pytest.raises(InputError, match="'x', 'y' or 'z'"):
        sensor_rotation(t1, t2, t3, 0.3, "w")


def test_sensor_transform_from_a_known_point():
    """Eqs 7-10: ref_from_sensor maps the sensor's (y, z) of the known point onto its ref
    coordinates; its light plane (sensor x = 0) contains every mapped measurement."""
    t1, t2 = np.radians(-25.0), np.radians(40.0)
    t3 = -np.arcsin(np.sqrt(1 - np.sin(t1) ** 2 - np.sin(t2) ** 2))
    known_yz, known_ref = np.array([3.5, -12.25]), np.array([812.0, -143.5, 966.0])
    T = sensor_transform(t1, t2, t3, np.radians(123.0), known_yz, known_ref, axis="x")
    assert np.allclose(sensor_to_ref(T, known_yz[None])[0], known_ref, atol=1e-9)
    R = T[:3, :3]
    assert np.allclose(sensor_translation(R, known_yz, known_ref), known_ref - R @ [0, *known_yz])
    plane = light_plane(T)
    pts = sensor_to_ref(T, np.array([[0.0, 0.0], [10.0, -4.0], [-7.5, 30.0]]))
    assert np.allclose(pts @ plane[:3] + plane[3], 0.0, atol=1e-9)
    with pytest.raises(InputError, match=r"Expected `points_sensor` to have shape \(N, 2\), got \(3,\)"):
        sensor_to_ref(T, [1.0, 2.0, 3.0])


# -- corner algorithm ---------------------------------------------------------------------------

def v_profile(corner, dir1, dir2, n1, n2, length1, length2):
    """Points ordered along a stripe: branch 1 from far to the corner, then branch 2 outwards."""
    corner = np.asarray(corner, float)
    d1, d2 = (np.asarray(d, float) / np.linalg.norm(d) for d in (dir1, dir2))
    b1 = corner + np.linspace(length1, 0, n1, endpoint=False)[:, None] * d1
    b2 = corner + np.linspace(0, length2, n2)[:, None] * d2
    return np.vstack([b1, b2])


@pytest.mark.parametrize("dir1, dir2, angle_deg", [((-1.0, 1.2), (1.0, 0.7), None),  # V
                                                   ((-1.0, 0.0), (0.0, 1.0), 90.0)])  # L
def test_fit_corner_exact(dir1, dir2, angle_deg):
    corner = (3.25, -7.5)
    p = v_profile(corner, dir1, dir2, 37, 23, 9.0, 5.5)
    c = fit_corner(p)
    assert np.allclose(c.point, corner, atol=1e-9)
    want = np.degrees(np.arccos(np.dot(dir1, dir2) / np.linalg.norm(dir1) / np.linalg.norm(dir2)))
    assert np.isclose(np.degrees(c.angle), want if angle_deg is None else angle_deg, atol=1e-7)
    assert c.split in (37, 38) and c.rms < 1e-9


def test_fit_corner_is_robust_to_outliers():
    rng = np.random.default_rng(5)
    corner = np.array([-1.75, 4.5])
    p = v_profile(corner, (-1.0, 0.8), (1.0, 1.3), 60, 45, 10.0, 8.0)
    p = p + rng.normal(0, 0.01, p.shape)
    bad = rng.choice(len(p), 10, replace=False)
    p[bad] += rng.uniform(0.5, 2.0, (10, 2)) * rng.choice([-1, 1], (10, 2))  # reflections
    c = fit_corner(p)
    assert np.linalg.norm(c.point - corner) < 0.01
    assert (c.weights[bad] == 0).all() and (np.delete(c.weights, bad) > 0).mean() > 0.95
    # without the robust rounds (plain least squares on the same split) the corner is far off
    plain = fit_corner(p, iterations=0)
    assert np.linalg.norm(plain.point - corner) > 5 * np.linalg.norm(c.point - corner)


def test_fit_corner_without_a_corner():
    straight = np.column_stack([np.linspace(0, 10, 40), 0.3 * np.linspace(0, 10, 40) + 2])
    with pytest.raises(NoCornerError, match="no corner"):
        fit_corner(straight)
    with pytest.raises(NoCornerError, match="at least 6 stripe points"):
        fit_corner(straight[:5])
    with pytest.raises(InputError, match=r"Expected `profile` to have shape \(N, 2\)"):
        fit_corner(np.zeros((10, 3)))


def rendered_v(rng, slopes, noise=0.0, length=110):
    """A rendered V stripe (640 x 480) with its polyline (px) and the exact corner (px)."""
    c = np.array([320.0, 300.0]) + rng.uniform(-1, 1, 2)
    poly = np.array([c + [-length, -length * slopes[0]], c, c + [length, length * slopes[1]]])
    return render_stripe(poly, sigma_px=1.5, noise=noise, rng=rng), poly, c


@pytest.mark.parametrize("method", ["gaussian", "parabola", "centroid"])
def test_stripe_centres_subpixel_on_rendered_stripes(method):
    """Per-column centres against the exact centre line, away from the rounded apex, and
    the corner against the exact corner: noise-free renders (OpenCV, blur 1.5 px)."""
    rng = np.random.default_rng(21)
    for slopes in ((0.55, -0.8), (1.4, -0.35), (0.0, -1.0)):
        img, poly, c = rendered_v(rng, slopes)
        cen = stripe_centres(img, method=method)
        assert len(cen) >= 215
        sel = (np.abs(cen[:, 0] - c[0]) > 10) & (np.abs(cen[:, 0] - c[0]) < 105)
        err = cen[sel, 1] - stripe_rows(poly, cen[sel, 0])
        assert np.sqrt(np.mean(err ** 2)) < 0.03, (slopes, np.sqrt(np.mean(err ** 2)))
        assert np.abs(err).max() < 0.11
        corner = fit_corner(cen)
        assert np.linalg.norm(corner.point - c) < 0.05, (slopes, corner.point - c)
        assert abs(np.degrees(corner.angle) - np.degrees(np.pi - np.arctan(slopes[0]) + np.arctan(slopes[1]))) < 0.1


def test_corner_from_image_with_noise_and_the_plane_homography():
    """With 2 grey levels of noise the corner stays within 0.1 px; through the sensor's
    plane_from_pixel homography it comes out in mm in the light plane."""
    rng = np.random.default_rng(8)
    H = pixel_from_plane(0.05, (480, 640))
    for slopes in ((0.7, -0.9), (1.2, -0.5)):
        img, _, c = rendered_v(rng, slopes, noise=2.0)
        assert np.linalg.norm(corner_from_image(img).point - c) < 0.1
        q = np.linalg.inv(H) @ np.append(c, 1.0)
        corner_mm = corner_from_image(img, np.linalg.inv(H)).point
        assert np.linalg.norm(corner_mm - q[:2] / q[2]) < 0.1 * 0.05


def test_measure_by_images_end_to_end():
    """Body pose -> rendered stripe images -> corner algorithm -> measured points -> pose."""
    scene = fig6_scene(100.0)
    T = motion(0.008, np.array([0.6, -0.9, 0.4, 0.8, -0.3, 0.5]), scene.size_mm)
    P, images = measure_by_images(scene, T, np.random.default_rng(3), noise=2.0)
    assert len(images) == 4 and images[0].dtype == np.uint8
    assert np.linalg.norm(P - measure(scene, T), axis=1).max() < 0.004  # mm; 0.05 mm/px
    rot, pos = pose_errors(scene.setup().estimate(P, "refined").ref_from_body, T)
    assert np.degrees(rot) < 0.005 and pos < 0.01


# -- 2-D pose (eqs 11-28) ---------------------------------------------------------------------

def test_pose_2d_exact():
    rng = np.random.default_rng(2)
    for trial in range(20):
        lines = rng.uniform(-400, 400, (2, 2, 3))
        if trial % 4 == 0:
            lines[0, 1, 1] = lines[0, 0, 1]  # y_a = y_b: eqs 19-20
        if trial % 4 == 1:
            lines[1, 1, :2] = lines[1, 0, :2]  # a vertical line: eq 15 is 0/0, the geometry is fine
        theta, dx, dy = rng.uniform(-0.6, 0.6), rng.uniform(-50, 50), rng.uniform(-50, 50)
        T = make_transform(rot_z(theta), [dx, dy, 0.0])
        planes = []
        for a, b in lines:
            n = rng.normal(size=3)
            n[2] *= 0.2  # a light plane that is not horizontal
            planes.append(np.append(n, -n @ (0.4 * a + 0.6 * b)))
        P = intersect(np.array(planes), lines, T)
        pose = estimate_pose_2d(lines, P)
        assert abs(pose.theta - theta) < 1e-12 and abs(pose.dx - dx) < 1e-9 and abs(pose.dy - dy) < 1e-9
        assert np.allclose(pose.ref_from_body, T, atol=1e-9)
        t, x, y = pose  # unpacks as (theta, dx, dy)
        assert (t, x, y) == (pose.theta, pose.dx, pose.dy)


def test_pose_2d_rejects_a_horizontal_feature_line():
    lines = np.array([[[0, 0, 5.0], [10, 3, 5.0]], [[50, 0, 0], [52, 1, 20]]])
    with pytest.raises(HorizontalFeatureLineError, match="feature line 1 is horizontal"):
        estimate_pose_2d(lines, [[1, 1, 5], [51, 0.5, 10]])
    with pytest.raises(InputError, match=r"Expected `lines` to have shape \(2, 2, 3\), got \(2, 3\)"):
        estimate_pose_2d(lines[0], [[1, 1, 5], [51, 0.5, 10]])


# -- 3-D pose (eqs 29-63) ---------------------------------------------------------------------

def numeric_jacobian(planes, lines, e0, t0, h=1e-6):
    J = np.empty((3 * len(planes), 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = h
        up = intersect(planes, lines, make_transform(matrix_from_euler_zyx(*(e0 + d[:3])), t0 + d[3:]))
        dn = intersect(planes, lines, make_transform(matrix_from_euler_zyx(*(e0 - d[:3])), t0 - d[3:]))
        J[:, j] = (up - dn).ravel() / (2 * h)
    return J


def test_jacobian_against_finite_differences():
    rng = np.random.default_rng(13)
    for S in (3, 4, 6):
        sc = random_scene(rng, S, 400.0)
        A = jacobian(sc.planes, sc.lines)
        assert A.shape == (3 * S, 6)
        fd = numeric_jacobian(sc.planes, sc.lines, np.zeros(3), np.zeros(3))
        assert np.allclose(A, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
        e, t = np.array([0.21, -0.13, 0.08]), np.array([12.0, -7.5, 3.25])  # away from the nominal pose
        At = jacobian(sc.planes, sc.lines, make_transform(matrix_from_euler_zyx(*e), t))
        fd = numeric_jacobian(sc.planes, sc.lines, e, t)
        assert np.allclose(At, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
        # two independent rows per sensor: the point stays in its light plane
        n = sc.planes[:, :3] / np.linalg.norm(sc.planes[:, :3], axis=1)[:, None]
        for i in range(S):
            assert np.allclose(n[i] @ A[3 * i:3 * i + 3], 0.0, atol=1e-9)


def test_paper_example_section5():
    """rank 6; the derived A+ reproduces 70 of the 72 printed entries of eq 67 to 4 decimals.

    Contradicted, with the reason:
    - A (eq 66) at (X1, alpha) and (X4, beta): printed +1, derived -1. Rotating (2, 1, 0) by
      alpha about Z moves it by -alpha along X; rotating (2, 0, -1) by beta about Y moves it
      by -beta along X (finite differences agree).
    - v (eq 66) Z4: printed 1, but the point lies on the plane Z = -1.
    - A+ (eq 67) at (beta, X4) and (gamma, Z3): printed +0.2727 and +0.5, derived -0.2727 and
      -0.5; the printed values break A+ A = I (the derived ones satisfy it).
    The pseudo-inverse of the printed A reproduces only 56 printed A+ entries: the printed A+
    was computed from the correct A, and the printed A's two signs are misprints.
    """
    setup = paper_example_setup()
    assert setup.rank == 6 and setup.A.shape == (12, 6) and setup.A_pinv.shape == (6, 12)
    assert np.allclose(setup.A_pinv @ setup.A, np.eye(6), atol=1e-12)
    assert np.allclose(setup.A_pinv, np.linalg.pinv(setup.A), atol=1e-12)
    assert [np.linalg.matrix_rank(setup.A[3 * i:3 * i + 3]) for i in range(4)] == [2, 2, 2, 2]
    assert np.allclose(setup.points_nominal, [[2, 1, 0], [1, 2, 0], [1, 0, 0], [2, 0, -1]])
    assert np.allclose(setup.A, numeric_jacobian(setup.planes, setup.lines, np.zeros(3), np.zeros(3)), atol=1e-8)
    rows, cols = row_labels(4), ["alpha", "beta", "gamma", "dx", "dy", "dz"]

    differ = np.abs(np.round(setup.A_pinv, 4) - PAPER_EQ67_A_PINV) > 5e-5
    assert differ.sum() == 2
    assert sorted((cols[i], rows[j]) for i, j in zip(*np.nonzero(differ))) == [("beta", "X4"), ("gamma", "Z3")]
    assert np.isclose(setup.A_pinv[1, 9], -3 / 11) and np.isclose(setup.A_pinv[2, 8], -0.5)
    for i, j in zip(*np.nonzero(differ)):
        trial = setup.A_pinv.copy()
        trial[i, j] = PAPER_EQ67_A_PINV[i, j]
        assert np.abs(trial @ setup.A - np.eye(6)).max() > 0.4

    differ_A = np.abs(setup.A - PAPER_EQ66_A) > 1e-12
    assert sorted((rows[i], cols[j]) for i, j in zip(*np.nonzero(differ_A))) == [("X1", "alpha"), ("X4", "beta")]
    assert setup.A[0, 0] == -1 and setup.A[9, 1] == -1

    cmp = compare_with_paper(setup)
    assert (cmp["A"]["confirmed"], cmp["v"]["confirmed"], cmp["A_pinv"]["confirmed"]) == (70, 11, 70)
    assert [(c["row"], c["column"]) for c in cmp["A_pinv"]["contradicted"]] == [("beta", "X4"), ("gamma", "Z3")]
    assert [c["row"] for c in cmp["v"]["contradicted"]] == ["Z4"]
    assert cmp["pinv_of_printed_A"]["reproduced"] == 56


def test_three_of_the_fig6_sensors():
    """The paper adds a fourth sensor because three lose rank: true for three of the four
    triples; sensors 1, 3, 4 (three edges of one vertex of the box) reach rank 6."""
    full = paper_example_setup()
    ranks = {}
    for drop in range(4):
        keep = [i for i in range(4) if i != drop]
        try:
            ranks[tuple(k + 1 for k in keep)] = SlitSetup(full.planes[keep], full.lines[keep]).rank
        except DegenerateConfigurationError as exc:
            ranks[tuple(k + 1 for k in keep)] = exc.rank
    assert ranks == {(2, 3, 4): 5, (1, 3, 4): 6, (1, 2, 4): 5, (1, 2, 3): 5}


def test_rank_deficient_setups_are_rejected():
    full = paper_example_setup()
    with pytest.raises(DegenerateConfigurationError,
                       match=r"rank\(A\) = 5 < 6.*s2-s3 are parallel.*add a sensor") as exc:
        SlitSetup(full.planes[:3], full.lines[:3])
    assert exc.value.rank == 5 and exc.value.condition_number > 1e10
    # three parallel feature lines: a translation along them is never seen
    lines = np.array([[[0, 0, 0], [0, 0, 1.0]], [[5, 1, 0], [5, 1, 1.0]], [[2, 7, 0], [2, 7, 1.0]]])
    planes = np.array([[0.1, 0.2, 1, -0.5], [0.3, -0.1, 1, -0.4], [-0.2, 0.1, 1, -0.6]])
    with pytest.raises(DegenerateConfigurationError, match="parallel") as exc:
        estimate_pose_3d(planes, lines, intersect(planes, lines))
    assert exc.value.rank < 6
    with pytest.raises(LineParallelToPlaneError, match="feature line 2 is parallel to the light plane"):
        intersect(np.array([[1.0, 0, 0, -1], [0, 0, 1, -3]]),
                  np.array([[[0, 0, 0], [2, 0, 0]], [[0, 0, 0], [1, 2, 0]]]))
    with pytest.raises(InputError, match=r"Expected `planes` to have shape \(N, 4\), got \(4,\)"):
        SlitSetup([0, 1, 0, -1], full.lines)
    with pytest.raises(InputError, match="same number of sensors"):
        SlitSetup(full.planes[:3], full.lines)


@pytest.mark.parametrize("scene_name", ["car", "random"])
def test_refined_recovers_large_motions_exactly(scene_name):
    rng = np.random.default_rng(4)
    sc = car_body_scene() if scene_name == "car" else random_scene(rng, 5, 300.0)
    setup = sc.setup()
    for _ in range(5):
        e = np.radians(rng.uniform(-10, 10, 3))
        T = make_transform(matrix_from_euler_zyx(*e), rng.uniform(-0.1, 0.1, 3) * sc.size_mm)
        P = measure(sc, T)
        pose = setup.estimate(P, "refined")
        rot, pos = pose_errors(pose.ref_from_body, T)
        assert pose.converged and rot < 1e-10 and pos < 1e-10 * sc.size_mm
        assert np.allclose(pose.euler_zyx, e, atol=1e-10) and pose.rms_mm < 1e-9
        lin = setup.estimate(P, "linear")
        assert pose_errors(lin.ref_from_body, T)[0] > 1e-5  # the linearisation error at up to 10 degrees
        assert lin.iterations == 0 and pose.iterations >= 2


def test_linear_is_the_papers_formula_and_its_error_is_quadratic():
    sc = car_body_scene()
    setup = sc.setup()
    T = motion(0.003, np.array([0.3, -0.8, 0.5, -0.2, 0.9, 0.4]), sc.size_mm)
    P = measure(sc, T)
    u = setup.A_pinv @ (P - setup.points_nominal).ravel()
    pose = setup.estimate(P, "linear")
    assert np.allclose(pose.euler_zyx, u[:3], rtol=0, atol=1e-15) and np.allclose(pose.translation, u[3:])
    assert np.allclose(pose.noise_gain, np.linalg.norm(setup.A_pinv, axis=1))
    data = slit_motion(sizes=(0.002, 0.005, 0.01, 0.02, 0.05), trials=4, scene="car")
    assert 1.8 < data["slope_linear_rot"] < 2.2 and 1.8 < data["slope_linear_pos"] < 2.2
    assert max(r["iterated_rot_deg"] for r in data["rows"]) < 1e-10
    assert max(r["iterated_pos_mm"] for r in data["rows"]) < 1e-9


def test_off_plane_measurements_are_warned_about():
    setup = paper_example_setup(100.0)
    P = setup.points_nominal.copy()
    P[1, 0] += 0.5  # sensor 2's plane is X = 100
    assert any("s2 is 0.5 mm off its light plane" in w for w in setup.estimate(P).warnings)
    with pytest.raises(InputError, match="`method` to be one of linear, refined"):
        setup.estimate(P, "exact")
    with pytest.raises(InputError, match=r"shape \(4, 3\), got \(3, 3\)"):
        setup.estimate(P[:3])


# -- path correction (eqs 64-65) ------------------------------------------------------------------

def test_correct_path():
    """The taught path follows the body: a body point that the robot reached at the nominal
    pose is reached again after the body moved."""
    rng = np.random.default_rng(6)
    robot_from_ref = make_transform(matrix_from_euler_zyx(0.7, -0.2, 0.1), [1500.0, -300.0, 250.0])
    ref_from_body = make_transform(matrix_from_euler_zyx(0.02, 0.01, -0.03), [4.0, -2.5, 1.0])
    body_points = rng.uniform(-500, 500, (7, 3))  # fixed on the body
    taught = (robot_from_ref @ np.column_stack([body_points, np.ones(7)]).T).T[:, :3]  # at the nominal pose
    moved = (robot_from_ref @ ref_from_body @ np.column_stack([body_points, np.ones(7)]).T).T[:, :3]
    assert np.allclose(correct_path(taught, ref_from_body, robot_from_ref), moved, atol=1e-9)
    assert np.allclose(correct_path(taught, np.eye(4), robot_from_ref), taught)
    shift = make_transform(np.eye(3), [1.0, 2.0, 3.0])
    assert np.allclose(correct_path(taught, shift) - taught, [1.0, 2.0, 3.0])  # robot frame = ref frame
    with pytest.raises(InputError, match="orthonormal"):
        correct_path(taught, np.diag([2.0, 1, 1, 1]))


# -- files ------------------------------------------------------------------------------------------

def test_sample_files():
    truth = json.loads((SAMPLES / "truth.json").read_text())
    setup = load_setup(SAMPLES / "fig6_setup.yaml")
    assert setup.names == ["s1", "s2", "s3", "s4"] and not np.allclose(setup.robot_from_ref, np.eye(4))
    pose = setup.estimate(load_measurements(SAMPLES / "fig6_measurements.csv", setup), "refined")
    rot, pos = pose_errors(pose.ref_from_body, np.array(truth["fig6"]["ref_from_body"]))
    assert rot < 1e-8 and pos < 1e-5  # the file has 6 decimals
    car = load_setup(SAMPLES / "car_setup.yaml")
    scene = car_body_scene()
    assert car.ref_from_sensor[0] is not None  # built from the calibration angles and a known point
    assert np.allclose(car.ref_from_sensor[0], scene.ref_from_sensor[0], atol=1e-9)
    assert np.allclose(car.planes, scene.planes, atol=1e-9)
    pose = car.estimate(load_measurements(SAMPLES / "car_measurements_yz.csv", car), "refined")
    rot, pos = pose_errors(pose.ref_from_body, np.array(truth["car"]["ref_from_body"]))
    assert np.degrees(rot) < 0.01 and pos < 0.05  # 0.02 mm noise


def test_setup_validation(tmp_path):
    base = {"plane": [0, 1, 0, -1], "line": [[2, 0.5, 0], [2, 1.5, 0]]}
    cases = [
        ({"sensors": []}, "non-empty list"),
        ({"sensors": [{"line": base["line"]}]}, "exactly one of `plane`, `ref_from_sensor`, `calibration`, got none"),
        ({"sensors": [{**base, "ref_from_sensor": np.eye(4).tolist()}]}, "got plane, ref_from_sensor"),
        ({"sensors": [{"plane": base["plane"]}]}, "missing key `line`"),
        ({"sensors": [{**base, "lien": 1}]}, "unknown key 'lien'"),
        ({"sensors": [{**base, "line": [[1, 2, 3]]}]},
         r"sensor 1 \(s1\): Expected `line` to have shape \(2, 3\), got \(1, 3\)"),
        ({"sensors": [{"line": base["line"], "calibration": {"axis": "x"}}]}, "missing key `theta_deg`"),
        ({"sensros": []}, "unknown key 'sensros'"),
    ]
    for data, message in cases:
        with pytest.raises(InputError, match=message):
            setup_from_dict(data, "setup file S.yaml")
    with pytest.raises(InputError, match="^setup file S.yaml: sensor 2"):
        setup_from_dict({"sensors": [base, {"plane": [0, 0, 0, 1], "line": base["line"]}]}, "setup file S.yaml")
    ex = paper_example_setup()
    setup = setup_from_dict({"sensors": [{"plane": pl.tolist(), "line": ln.tolist()}
                                         for pl, ln in zip(ex.planes, ex.lines)]})
    m = tmp_path / "m.csv"
    m.write_text("sensor,y,z\ns1,0,0\ns2,0,0\ns3,0,0\ns4,0,0\n")
    with pytest.raises(InputError, match="sensor s1 has no ref_from_sensor"):
        load_measurements(m, setup)
    m.write_text("sensor,X,Y,Z\ns1,2,1,0\ns1,2,1,0\n")
    with pytest.raises(InputError, match="line 3: sensor 's1' again"):
        load_measurements(m, setup)
    m.write_text("sensor,X,Y\ns1,2,1\n")
    with pytest.raises(InputError, match="either the columns X,Y,Z"):
        load_measurements(m, setup)


# -- command line ------------------------------------------------------------------------------------

def run_cli(argv, capsys):
    """``calib ARGV`` in-process, through :func:`calib.cli.main`. Returns (exit code, stdout, stderr)."""
    from calib.cli import main

    try:
        code = main(list(argv))
    except SystemExit as exc:  # --help
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_example(capsys, tmp_path):
    code, out, err = run_cli(["slit", "example"], capsys)
    assert code == 0 and err == ""
    assert "rank(A) = 6" in out and "A (66)          72        70" in out and "A+ (67)         72        70" in out
    assert "beta/X4: +0.2727 -> -0.2727" in out and "1+3+4: 6" in out
    code, out, err = run_cli(["slit", "example", "--json", "-"], capsys)
    data = json.loads(out)  # stdout is the JSON alone
    assert code == 0 and {"A", "A_pinv", "rank"} <= set(data) and data["rank"] == 6
    assert np.allclose(data["A"], paper_example_setup().A) and np.array(data["A_pinv"]).shape == (6, 12)
    target = tmp_path / "ex.json"
    code, out, _ = run_cli(["slit", "example", "--json", str(target)], capsys)
    assert code == 0 and f"wrote {target}" in out and json.loads(target.read_text())["rank"] == 6


def test_cli_pose_and_correct_path(capsys, tmp_path):
    setup, meas = str(SAMPLES / "fig6_setup.yaml"), str(SAMPLES / "fig6_measurements.csv")
    code, out, err = run_cli(["slit", "pose", "--setup", setup, "--measurements", meas, "--method", "refined",
                              "--json", "-"], capsys)
    data = json.loads(out)
    assert code == 0 and err == "" and data["method"] == "refined" and data["rank"] == 6
    e = data["euler_zyx_deg"]
    assert np.allclose([e["tilt"], e["swing"], e["spin"]], [0.8, -0.5, 0.3], atol=1e-6)
    assert np.allclose(data["translation_mm"], [1.2, -0.7, 0.4], atol=1e-5)
    pose_json = tmp_path / "pose.json"
    code, out, _ = run_cli(["slit", "pose", "--setup", setup, "--measurements", meas, "--json", str(pose_json)], capsys)
    assert code == 0 and "euler z-y-x deg" in out and f"wrote {pose_json}" in out
    out_csv = tmp_path / "corrected.csv"
    code, out, _ = run_cli(["slit", "correct-path", "--pose", str(pose_json), "--setup", setup,
                            "--path", str(SAMPLES / "fig6_path.csv"), "--out", str(out_csv)], capsys)
    assert code == 0 and f"wrote {out_csv}" in out
    lines = out_csv.read_text().splitlines()
    assert lines[0] == "id,x,y,z" and lines[1].startswith("p1,") and len(lines) == 10
    # independent truth: the box's top-edge points moved with the body, in the robot frame
    truth = np.array(json.loads((SAMPLES / "truth.json").read_text())["fig6"]["ref_from_body"])
    robot_from_ref = load_setup(setup).robot_from_ref
    body = np.array([(200, y, 0) for y in range(0, 201, 50)] + [(x, 200, 0) for x in range(150, -1, -50)], float)
    want = (robot_from_ref @ truth @ np.column_stack([body, np.ones(len(body))]).T).T[:, :3]
    got = np.array([[float(v) for v in line.split(",")[1:]] for line in lines[1:]])
    assert np.allclose(got, want, atol=1e-5)


def test_cli_errors(capsys, tmp_path):
    setup, meas = str(SAMPLES / "fig6_setup.yaml"), str(SAMPLES / "fig6_measurements.csv")
    out_json = tmp_path / "pose.json"
    short = tmp_path / "short.csv"
    short.write_text("sensor,X,Y,Z\ns1,200,100,0\ns2,100,200,0\n")
    degenerate = tmp_path / "three.yaml"
    ex = paper_example_setup(100.0)
    degenerate.write_text("sensors:\n" + "".join(
        f"  - plane: {pl.tolist()}\n    line: {ln.tolist()}\n" for pl, ln in zip(ex.planes[:3], ex.lines[:3])))
    cases = [
        (["slit", "pose", "--setup", str(tmp_path / "nope.yaml"), "--measurements", meas], EXIT_INPUT,
         "setup file .*nope.yaml: cannot read"),
        (["slit", "pose", "--setup", setup, "--measurements", str(short)], EXIT_INPUT,
         "measurements file .*short.csv: 2 rows for 4 sensors: no row for sensor s3, s4"),
        (["slit", "pose", "--setup", str(degenerate), "--measurements", meas], EXIT_DEGENERATE,
         r"setup file .*three.yaml: rank\(A\) = 5 < 6 .* add a sensor"),
        (["slit", "pose", "--setup", setup, "--measurements", meas, "--method", "exact"], EXIT_USAGE,
         "invalid choice: 'exact'.*see calib slit pose --help"),
        (["slit", "correct-path", "--measurements", meas, "--path", meas, "--out", str(tmp_path / "o.csv")],
         EXIT_USAGE, "--measurements needs --setup .see calib slit correct-path --help"),
        (["slit", "pose", "--setup", setup, "--measurements", meas, "--json", str(tmp_path / "no" / "x.json")],
         EXIT_INPUT, "folder .* does not exist"),
    ]
    for argv, want_code, pattern in cases:
        code, out, err = run_cli(argv + (["--json", str(out_json)] if "--json" not in argv and argv[1] == "pose"
                                         else []), capsys)
        assert code == want_code, (argv, code, err)
        assert err.count("\n") == 1 and err.startswith("calib: error: ") and "Traceback" not in err, err
        assert re.search(pattern, err), err
        assert not out_json.exists()  # no partial output file
    code, out, _ = run_cli(["slit"], capsys)
    assert code == EXIT_USAGE and "example" in out and "correct-path" in out
    assert list(tmp_path.glob(".calib-*")) == []


# -- studies ---------------------------------------------------------------------------------------

def test_slit_sensors_study():
    data = slit_sensors(trials=4, noise_mm=0.05, seed=1)
    rows = {r["sensors"]: r for r in data["rows"]}
    assert set(rows) == {3, 4, 6}
    assert (rows[3]["subsets"], rows[4]["subsets"], rows[6]["subsets"]) == (20, 15, 1)
    assert rows[6]["rank6"] == 1 and rows[3]["rank6"] == 20  # the car's lines: no parallels, no symmetry
    assert rows[3]["linear_rot_deg"] > rows[4]["linear_rot_deg"] > rows[6]["linear_rot_deg"]
    assert rows[3]["condition_median"] > rows[6]["condition_median"]
    assert {tuple(f["sensors"]): f["rank"] for f in data["fig6"]}[(1, 3, 4)] == 6
    assert "more sensors reduce the error" in data["comparison"]


def test_study_commands_are_registered():
    proc = subprocess.run([sys.executable, "-m", "calib_synth.study", "slit-motion", "--trials", "2", "--sizes",
                           "0.01,0.04", "--json", "-"], cwd=REPO, capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["study"] == "slit-motion" and len(data["rows"]) == 2 and "log-log slope" in proc.stderr
    assert 1.8 < data["slope_linear_rot"] < 2.2
