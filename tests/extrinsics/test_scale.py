"""The linear method at scale: its line system accumulated block by block (O(N) memory for any
set of pairs, all pairs unchanged), and the default line set of O(N) lines for many points."""

import numpy as np
import pytest

import calib.extrinsics.linear as linear
from calib import solve_extrinsics
from calib.camera.points import plane_frame
from calib.errors import DegenerateConfigurationError, InputError
from calib.extrinsics.linear import accumulate_system, rotation_from_lines, rotation_from_points, system_matrix
from calib.extrinsics.lines import (
    BLOCK_PAIRS,
    LINEAR_ALL_PAIRS_POINTS,
    LINEAR_LINES_PER_POINT,
    choose_pairs,
    lines_from_points,
    pair_blocks,
    sparse_pair_indices,
)
from calib.transforms import apply_transform, invert_transform
from calib_synth.scenes import make_scene

#: Linear all-pairs solutions of the code before the system was accumulated in blocks (one QR of
#: all N(N-1)/2 rows), on make_scene(default_rng(seed), n_points=N, noise_px=0.3[, coplanar]):
#: world_from_camera[:3] (row-major), f mm, S_x, condition number, lines. Both have more lines
#: than one block (BLOCK_PAIRS), so that the blocks are folded.
BEFORE_ALL_PAIRS = {
    (500, False, 2101): ([0.09575544232937713, 0.26495082205470755, 0.9594956785503728, -994.1362520207921,
                          0.2809183729037138, 0.9175495690186664, -0.2814030137699127, 342.2712256998793,
                          -0.954942806156178, 0.29648583488287333, 0.013430811009401694, -102.5537058020107],
                         27.183361000454124, 1.0787027681280983, 1.7069437181959497, 124750),
    (420, True, 2102): ([0.2088068950634875, -0.36538365307510123, 0.9071353077901002, -347.0381082515314,
                         -0.5152372714190118, -0.8295075758923535, -0.21551736746230762, 63.67147391261206,
                         0.8312221331958367, -0.4223884084615555, -0.36146617778524837, 168.2824122043696],
                        9.205139321251316, 1.0, 2.4803883811216827, 87990),
}


def _frame_points(scene, kind):
    p = scene.p_world
    return p if kind == "general" else apply_transform(invert_transform(plane_frame(p)), p)


@pytest.mark.parametrize("key", sorted(BEFORE_ALL_PAIRS))
def test_all_pairs_solution_is_the_one_before_to_1e12(key):
    n, coplanar, seed = key
    T, f, sx, cond, n_lines = BEFORE_ALL_PAIRS[key]
    scene = make_scene(np.random.default_rng(seed), n_points=n, noise_px=0.3, coplanar=coplanar)
    r = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pairs="all")
    assert r.n_lines == n_lines > BLOCK_PAIRS
    np.testing.assert_allclose(r.world_from_camera[:3].ravel(), T, rtol=0, atol=1e-12 * np.abs(T).max())
    assert r.focal_length_mm == pytest.approx(f, rel=1e-12)
    assert r.sx == pytest.approx(sx, rel=1e-12)
    assert r.condition_number == pytest.approx(cond, rel=1e-12)


@pytest.mark.parametrize("kind", ["general", "coplanar"])
def test_blocks_fold_to_the_explicit_all_pairs_system(kind):
    """Small blocks (many folds) against the explicit build of all N(N−1)/2 lines at once: the
    triangular factor has the same normal matrix, and the rotation, f, S_x ratio and condition
    number are the same to 1e-12."""
    for seed in range(6):
        rng = np.random.default_rng(2200 + seed)
        scene = make_scene(rng, n_points=int(rng.integers(10, 160)), noise_px=0.5, coplanar=kind == "coplanar")
        p, xy = _frame_points(scene, kind), scene.camera.pixels_to_image_mm(scene.uv_px)
        lines = lines_from_points(p, xy)
        H = system_matrix(lines, kind)
        block = int(rng.integers(1, 300))
        T, m, _ = accumulate_system((lines_from_points(p, xy, b) for b in pair_blocks(len(p), "all", block)), kind)
        assert m == len(H) and T.shape[0] <= T.shape[1]
        np.testing.assert_allclose(T.T @ T, H.T @ H, rtol=0, atol=1e-12 * np.abs(H.T @ H).max())
        explicit = rotation_from_lines(lines, kind)
        blocked, n_lines = rotation_from_points(p, xy, kind, "all", block=block)
        assert n_lines == len(lines)
        for a, b in zip(blocked.candidates, explicit.candidates):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        assert blocked.focal_mm == pytest.approx(explicit.focal_mm, rel=1e-12)
        assert blocked.sx_ratio == pytest.approx(explicit.sx_ratio, rel=1e-12)
        assert blocked.condition_number == pytest.approx(explicit.condition_number, rel=1e-12)
        assert (blocked.rank, blocked.pivot) == (explicit.rank, explicit.pivot)


@pytest.mark.parametrize("pairs", ["all", "sparse", 3, LINEAR_LINES_PER_POINT])
def test_pair_blocks_are_the_chosen_pairs_in_order(pairs):
    for n in (2, 3, 7, 40, 203, 1000):
        for block in (1, 5, 64, 4096):
            blocks = list(pair_blocks(n, pairs, block))
            np.testing.assert_array_equal(np.concatenate(blocks), choose_pairs(n, pairs))
            # whole rows of points: a block exceeds `block` only by one point's pairs
            assert max(len(b) for b in blocks) <= max(block, n - 1, LINEAR_LINES_PER_POINT)


def test_bad_pairs_are_refused_before_any_work():
    scene = make_scene(np.random.default_rng(3), n_points=20)
    with pytest.raises(InputError, match="Expected `pairs` to be 'all', 'sparse' or a number of lines per point"):
        solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pairs="every")


def _record_blocks(monkeypatch):
    """The sizes of the line blocks the linear method builds."""
    sizes = []

    def counting(p, xy, pairs=None):
        sizes.append(len(pairs))
        return lines_from_points(p, xy, pairs)

    monkeypatch.setattr(linear, "lines_from_points", counting)
    return sizes


def test_all_pairs_never_builds_more_than_a_block_of_lines(monkeypatch):
    sizes = _record_blocks(monkeypatch)
    n = 1500
    scene = make_scene(np.random.default_rng(4), n_points=n, noise_px=0.3)
    r = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", pairs="all")
    assert r.n_lines == sum(sizes) == n * (n - 1) // 2
    assert len(sizes) > 30 and max(sizes) <= BLOCK_PAIRS


@pytest.mark.parametrize("coplanar", [False, True])
def test_default_line_set_is_linear_in_n_and_exact_without_noise(monkeypatch, coplanar):
    """Above LINEAR_ALL_PAIRS_POINTS points the default is about LINEAR_LINES_PER_POINT lines per
    point (all pairs below), built in blocks; noise-free it recovers the truth."""
    sizes = _record_blocks(monkeypatch)
    for n in (150, LINEAR_ALL_PAIRS_POINTS, LINEAR_ALL_PAIRS_POINTS + 1, 12000):
        sizes.clear()
        scene = make_scene(np.random.default_rng([5, n]), n_points=n, coplanar=coplanar, focal_mm=25.0)
        r = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear")
        if n <= LINEAR_ALL_PAIRS_POINTS:
            assert r.n_lines == sum(sizes) == n * (n - 1) // 2
        else:
            assert r.n_lines == sum(sizes) == len(sparse_pair_indices(n, LINEAR_LINES_PER_POINT)) \
                <= n * LINEAR_LINES_PER_POINT
        assert max(sizes) <= BLOCK_PAIRS
        T = scene.world_from_camera
        np.testing.assert_allclose(r.world_from_camera[:3, :3], T[:3, :3], rtol=0, atol=1e-9)
        assert np.linalg.norm(r.world_from_camera[:3, 3] - T[:3, 3]) < 1e-9 * np.linalg.norm(T[:3, 3])
        assert r.focal_length_mm == pytest.approx(25.0, rel=1e-9)


def test_flat_directions_are_refused_from_folded_blocks_as_from_one():
    """Every world direction parallel to one plane: the check decides on the SVD of all M
    directions, which several blocks give through their folded triangular factor."""
    scene = make_scene(np.random.default_rng(6), n_points=60, coplanar=True)
    p = _frame_points(scene, "coplanar")  # z = 0: the directions span only x and y
    xy = scene.camera.pixels_to_image_mm(scene.uv_px)
    messages = []
    for block in (BLOCK_PAIRS, 50):
        with pytest.raises(DegenerateConfigurationError, match="parallel to one plane") as exc:
            rotation_from_points(p, xy, "general", "all", block=block)
        messages.append(str(exc.value).replace("-0.", "0."))
    assert messages[0] == messages[1]


def test_points_with_one_image_position_are_named_whichever_block_they_are_in():
    scene = make_scene(np.random.default_rng(7), n_points=30)
    xy = scene.camera.pixels_to_image_mm(scene.uv_px)
    xy[11] = xy[4]
    for block in (BLOCK_PAIRS, 7):
        with pytest.raises(InputError, match="points 4 and 11 have the same image position"):
            rotation_from_points(scene.p_world, xy, "general", "all", block=block)
