"""Rotation, focal length and S_x from lines (paper 2, eq 9), end to end on exact data."""

import numpy as np
import pytest

import calib
from calib import DegenerateConfigurationError, solve_extrinsics
from calib.extrinsics.linear import analyse_system, build_system
from calib.extrinsics.lines import lines_from_explicit, lines_from_points, pair_indices
from calib.transforms import apply_transform, invert_transform, rotation_angle_deg
from calib_synth import CAMERAS, make_scene

SEEDS = range(40)


def pose_errors(result, scene):
    """(rotation error deg, position error relative to distance, f relative error)."""
    T_true = scene.world_from_camera
    rot = rotation_angle_deg(result.world_from_camera[:3, :3], T_true[:3, :3])
    centre = scene.p_world.mean(axis=0)
    pos = np.linalg.norm(result.world_from_camera[:3, 3] - T_true[:3, 3]) / np.linalg.norm(T_true[:3, 3] - centre)
    f = abs(result.focal_length_mm / scene.camera.focal_mm - 1)
    return rot, pos, f


@pytest.mark.parametrize("coplanar", [False, True], ids=["non-coplanar", "coplanar"])
def test_noise_free_recovery_many_poses_and_cameras(coplanar):
    worst = np.zeros(4)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        scene = make_scene(rng, n_points=int(rng.integers(8, 60)), coplanar=coplanar)
        guess = scene.camera.replace(focal_mm=None, sx=scene.camera.sx * (1 if coplanar else 0.97))
        result = solve_extrinsics(scene.p_world, scene.uv_px, guess, method="linear")
        assert result.system == ("coplanar" if coplanar else "general")
        rot, pos, f = pose_errors(result, scene)
        sx = abs(result.sx / scene.camera.sx - 1)
        worst = np.maximum(worst, [np.radians(rot), pos, f, sx])
        assert result.rms_px < 1e-8
    print("worst noise-free errors (rot rad, pos rel, f rel, sx rel):", worst)
    assert np.all(worst < 1e-9), worst


def test_sx_recovered_when_it_differs_from_the_camera_file():
    rng = np.random.default_rng(11)
    cam_true = CAMERAS["sony-xc57-androx"]  # S_x = 1.107914
    scene = make_scene(rng, n_points=25, camera=cam_true, focal_mm=12.5)
    result = solve_extrinsics(scene.p_world, scene.uv_px, cam_true.replace(sx=1.0), method="linear")
    assert result.sx == pytest.approx(1.107914, rel=1e-11)
    assert result.focal_length_mm == pytest.approx(12.5, rel=1e-11)
    fixed = solve_extrinsics(scene.p_world, scene.uv_px, cam_true.replace(sx=1.0), method="linear", fix_sx=True)
    assert fixed.sx == 1.0 and "sx" in fixed.fixed and fixed.rms_px > 1.0


def test_fix_focal_keeps_f_and_still_recovers_pose():
    rng = np.random.default_rng(12)
    scene = make_scene(rng, n_points=20)
    result = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", fix_focal=True)
    assert result.focal_length_mm == scene.camera.focal_mm
    rot, pos, _ = pose_errors(result, scene)
    assert rot < 1e-9 and pos < 1e-10


def test_paper_pivot_r22_and_auto_agree_on_exact_data():
    rng = np.random.default_rng(13)
    scene = make_scene(rng, n_points=15)
    a = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pivot="r22")
    b = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pivot="auto")
    assert a.pivot == "r22"
    np.testing.assert_allclose(a.world_from_camera, b.world_from_camera, atol=1e-8)


def test_auto_pivot_avoids_small_r22():
    # Camera rolled 90° about its axis relative to world y: r22 = 0 breaks the paper's division.
    rng = np.random.default_rng(14)
    scene = make_scene(rng, n_points=30)
    R = scene.world_from_camera[:3, :3]
    # rotate the world about its x axis until camera y is orthogonal to world y
    from calib.transforms import make_transform, rot_x
    angle = np.arctan2(R[1, 1], R[2, 1])  # makes (rot_x(angle) R)[1, 1] = 0
    world2_from_world = make_transform(rot_x(angle), np.zeros(3))
    p2 = apply_transform(world2_from_world, scene.p_world)
    truth = world2_from_world @ scene.world_from_camera
    assert abs(truth[1, 1]) < 1e-12
    result = solve_extrinsics(p2, scene.uv_px, scene.camera, method="linear")
    assert result.pivot != "r22"
    assert rotation_angle_deg(result.world_from_camera[:3, :3], truth[:3, :3]) < 1e-9


# --- rank facts (docs/errata.md) ---------------------------------------------------------

@pytest.mark.parametrize("n, rank", [(4, 5), (5, 7), (6, 8), (7, 8), (12, 8)])
def test_rank_of_line_system_is_min_8_2n_minus_3(n, rank):
    rng = np.random.default_rng(n)
    scene = make_scene(rng, n_points=n, noise_px=0.3)  # the rank loss is structural: noise does not hide it
    xy = scene.camera.pixels_to_image_mm(scene.uv_px)
    system = build_system(lines_from_points(scene.p_world, xy), "general", pivot="r22")
    assert analyse_system(system.A)[0] == rank


def test_five_points_raise_rank_7_and_six_are_solved():
    rng = np.random.default_rng(21)
    scene = make_scene(rng, n_points=6)
    with pytest.raises(DegenerateConfigurationError) as err:
        solve_extrinsics(scene.p_world[:5], scene.uv_px[:5], scene.camera, method="linear")
    assert err.value.rank == 7
    assert "rank 7" in str(err.value) and "at least 6" in str(err.value)
    result = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear")
    assert pose_errors(result, scene)[0] < 1e-8


def test_coplanar_data_never_reaches_the_8_unknown_system():
    rng = np.random.default_rng(22)
    scene = make_scene(rng, n_points=30, coplanar=True)
    xy = scene.camera.pixels_to_image_mm(scene.uv_px)
    rank, cond = analyse_system(build_system(lines_from_points(scene.p_world, xy), "general").A)
    assert rank <= 7  # what the 8-unknown system would face
    result = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera.replace(focal_mm=None), method="linear")
    assert result.system == "coplanar" and result.n_lines == 30 * 29 // 2
    assert "sx" in result.fixed


def test_four_coplanar_points_suffice_three_do_not():
    rng = np.random.default_rng(23)
    scene = make_scene(rng, n_points=4, coplanar=True)
    result = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera.replace(focal_mm=None), method="linear")
    assert pose_errors(result, scene)[0] < 1e-8
    with pytest.raises(DegenerateConfigurationError):
        solve_extrinsics(scene.p_world[:3], scene.uv_px[:3], scene.camera, method="linear")


def test_collinear_points_are_explained():
    cam = CAMERAS["photometrics-star-i"].replace(focal_mm=25.0)
    p = np.column_stack([np.linspace(0, 100, 8), np.linspace(5, 50, 8), np.linspace(-3, 30, 8)])
    T = calib.transforms.make_transform(np.eye(3), [40, 20, -1500])
    uv = cam.project(apply_transform(invert_transform(T), p))
    with pytest.raises(DegenerateConfigurationError, match="collinear"):
        solve_extrinsics(p, uv, cam, method="linear")


def test_mask_parallel_to_image_plane_needs_known_f():
    cam = CAMERAS["mos5300-matrox"].replace(focal_mm=16.0)
    g = np.arange(5) * 20.0
    X, Y = np.meshgrid(g, g)
    p = np.column_stack([X.ravel(), Y.ravel(), np.zeros(25)])
    from calib.transforms import make_transform, rot_z
    T = make_transform(rot_z(0.3) @ np.diag([1, -1, -1]), [40, 40, 800])  # looking straight down at the mask
    uv = cam.project(apply_transform(invert_transform(T), p))
    with pytest.raises(DegenerateConfigurationError, match="parallel to the image plane"):
        solve_extrinsics(p, uv, cam.replace(focal_mm=None), method="linear")
    result = solve_extrinsics(p, uv, cam, method="linear", fix_focal=True)
    np.testing.assert_allclose(result.world_from_camera, T, atol=1e-9)


# --- explicit line correspondences ------------------------------------------------------

def _explicit_lines(scene, use_def):
    """World lines through pairs of scene points, given as point + direction, with image
    lines as two (other) image points or as D, E, F."""
    rng = np.random.default_rng(0)
    pairs = pair_indices(len(scene.p_world))[:40]
    P0, P1 = scene.p_world[pairs[:, 0]], scene.p_world[pairs[:, 1]]
    direction = (P1 - P0) * rng.uniform(0.5, 3, (len(P0), 1))  # any length
    s, t = rng.uniform(-1, 2, (2, len(P0), 1))
    cam = scene.camera

    def to_mm(P):
        return cam.project(apply_transform(invert_transform(scene.world_from_camera), P), distort=False)

    a_mm = cam.pixels_to_image_mm(to_mm(P0 + s * (P1 - P0)))
    b_mm = cam.pixels_to_image_mm(to_mm(P0 + t * (P1 - P0)))
    if use_def:
        DEF = np.cross(np.hstack([a_mm, np.ones((len(a_mm), 1))]), np.hstack([b_mm, np.ones((len(b_mm), 1))]))
        return lines_from_explicit(P0, direction, image_lines=DEF * 7.3)
    return lines_from_explicit(P0, direction, image_points_a=a_mm, image_points_b=b_mm)


@pytest.mark.parametrize("use_def", [False, True], ids=["two-points", "DEF"])
def test_explicit_lines_recover_pose_and_focal(use_def):
    scene = make_scene(np.random.default_rng(31), n_points=12)
    lines = _explicit_lines(scene, use_def)
    result = calib.solve_extrinsics_from_lines(lines, scene.camera.replace(focal_mm=None))
    rot, pos, f = pose_errors(result, scene)
    assert rot < 1e-9 and pos < 1e-10 and f < 1e-10
    assert result.rms_px < 1e-8


def test_explicit_lines_all_parallel_to_one_plane_are_rejected():
    scene = make_scene(np.random.default_rng(32), n_points=12)
    lines = _explicit_lines(scene, False)
    flat = lines_from_explicit(lines.points_world, lines.directions_world * [1, 1, 0] + [1e-3, 0, 0],
                               image_lines=lines.lines_image)
    with pytest.raises(DegenerateConfigurationError, match="parallel to one plane"):
        calib.solve_extrinsics_from_lines(flat, scene.camera)


def test_pixel_lines_convert_to_mm_lines():
    from calib.extrinsics.lines import image_lines_px_to_mm
    cam = CAMERAS["sony-xc75-matrox"].replace(focal_mm=10.0, sx=1.03)
    a_mm, b_mm = np.array([[0.4, -0.3]]), np.array([[-0.2, 0.25]])
    a_px, b_px = cam.image_mm_to_pixels(a_mm), cam.image_mm_to_pixels(b_mm)
    line_px = np.cross(np.append(a_px, 1), np.append(b_px, 1))[None]
    line_mm = image_lines_px_to_mm(line_px, cam)
    for p in (a_mm, b_mm):
        assert abs(line_mm[0, :2] @ p[0] + line_mm[0, 2]) < 1e-12


@pytest.mark.parametrize("n_off, solvable", [(1, False), (2, True)])
def test_a_plane_plus_one_point_is_rank_7_plus_two_is_solved(n_off, solvable):
    rng = np.random.default_rng(33)
    scene = make_scene(rng, n_points=40, coplanar=True)
    off = scene.p_world[:n_off] + rng.normal(0, 30, (n_off, 3))
    p = np.vstack([scene.p_world, off])
    uv = scene.camera.project(apply_transform(invert_transform(scene.world_from_camera), p))
    uv_noisy = uv + rng.normal(0, 0.2, uv.shape)  # noise would hide the rank loss from the SVD
    xy = scene.camera.pixels_to_image_mm(uv)
    assert analyse_system(build_system(lines_from_points(p, xy), "general").A)[0] == (8 if solvable else 7)
    if solvable:
        result = solve_extrinsics(p, uv, scene.camera.replace(focal_mm=None), method="linear")
        assert pose_errors(result, scene)[0] < 1e-8
    else:
        with pytest.raises(DegenerateConfigurationError, match=r"only one of the 41 points \(point 40"):
            solve_extrinsics(p, uv_noisy, scene.camera.replace(focal_mm=None), method="linear")


@pytest.mark.parametrize("pivot", ["r33/f", "q7", 99, 2.0, True])
def test_bad_pivot_is_an_input_error(pivot):
    scene = make_scene(np.random.default_rng(34), n_points=10)
    with pytest.raises(calib.InputError, match="Expected `pivot`"):
        solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pivot=pivot)


def test_reported_pivot_name_can_be_passed_back():
    scene = make_scene(np.random.default_rng(35), n_points=10)
    first = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pivot="r12")
    assert first.pivot == "r12"
    again = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pivot=first.pivot)
    np.testing.assert_array_equal(again.world_from_camera, first.world_from_camera)
