"""Against cv2.solvePnP, given the true f, on the same noisy points."""

import cv2
import numpy as np
import pytest

from calib import solve_extrinsics
from calib.transforms import invert_transform, make_transform, matrix_from_rvec, rotation_angle_deg
from calib_synth import make_scene

NOISE_PX = 0.5


def _errors(world_from_camera, scene):
    rot = rotation_angle_deg(world_from_camera[:3, :3], scene.world_from_camera[:3, :3])
    pos = np.linalg.norm(world_from_camera[:3, 3] - scene.world_from_camera[:3, 3])
    return rot, pos


@pytest.mark.parametrize("coplanar", [False, True], ids=["non-coplanar", "coplanar"])
def test_linear_pose_close_to_truth_and_to_solvePnP(coplanar):
    rows = []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        scene = make_scene(rng, n_points=40, noise_px=NOISE_PX, coplanar=coplanar, focal_mm=25.0)
        ours = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="linear", fix_focal=True)
        ok, rvec, tvec = cv2.solvePnP(scene.p_world, scene.uv_px, scene.camera.camera_matrix(), None,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        theirs = invert_transform(make_transform(matrix_from_rvec(rvec), tvec))
        distance = np.linalg.norm(scene.world_from_camera[:3, 3] - scene.p_world.mean(0))
        r1, p1 = _errors(ours.world_from_camera, scene)
        r2, p2 = _errors(theirs, scene)
        rg = rotation_angle_deg(ours.world_from_camera[:3, :3], theirs[:3, :3])
        pg = np.linalg.norm(ours.world_from_camera[:3, 3] - theirs[:3, 3])
        rows.append((r1, p1 / distance, r2, p2 / distance, rg, pg / distance))
    rows = np.array(rows)
    med = np.median(rows, axis=0)
    print(f"\n{'coplanar' if coplanar else 'non-coplanar'}, {NOISE_PX} px, 20 seeds, medians: "
          f"calib rot {med[0]:.4f} deg pos {med[1]:.2e} rel | solvePnP rot {med[2]:.4f} deg pos {med[3]:.2e} rel | "
          f"gap rot {med[4]:.4f} deg pos {med[5]:.2e} rel; worst gap rot {rows[:, 4].max():.4f} deg "
          f"pos {rows[:, 5].max():.2e} rel")
    # Measured (this scene: 40 points in a 200 mm box filling half of a 576-px-wide image,
    # 0.5 px noise): calib's median rotation error 0.70° (non-coplanar) / 1.19° (coplanar)
    # against solvePnP's 0.088° / 0.16°, i.e. 8× worse: the paper's unweighted algebraic
    # line system is not maximum-likelihood (solvePnP minimises pixel error). Both are
    # asserted near the truth, and the gap is bounded so that a regression shows.
    assert rows[:, 0].max() < 4.0 and rows[:, 2].max() < 0.5
    assert rows[:, 1].max() < 0.08 and rows[:, 3].max() < 0.01
    assert med[0] < 12 * med[2] and med[1] < 12 * med[3]
    assert rows[:, 4].max() < 4.0 and rows[:, 5].max() < 0.08
