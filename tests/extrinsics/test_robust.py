"""Robust extrinsics (MSAC, calib.robust) against gross outliers."""

import json
import subprocess
import sys

import numpy as np
import pytest

import calib
from calib import solve_extrinsics
from calib.io import save_points
from calib.transforms import rotation_angle_deg
from calib_synth import make_scene


def _corrupt(scene, fraction, seed):
    rng = np.random.default_rng(seed)
    uv = scene.uv_px.copy()
    n = len(uv)
    bad = rng.choice(n, int(round(fraction * n)), replace=False)
    uv[bad] += rng.uniform(20, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
    truth = np.ones(n, bool)
    truth[bad] = False
    return uv, truth


@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.4])
def test_outliers_are_found_and_the_pose_matches_the_clean_solve(coplanar, fraction):
    scene = make_scene(np.random.default_rng(7), n_points=80, noise_px=0.3, focal_mm=25.0, coplanar=coplanar)
    uv, truth = _corrupt(scene, fraction, 8)
    r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
    clean = solve_extrinsics(scene.p_world[truth], scene.uv_px[truth], scene.camera, fix_focal=True,
                             method="refined")
    np.testing.assert_array_equal(r.inliers, truth)
    assert rotation_angle_deg(r.world_from_camera[:3, :3], clean.world_from_camera[:3, :3]) < 1e-6
    assert r.n_points == truth.sum() and r.residuals_px.shape == (80, 2)
    assert r.rms_px < 0.6
    plain = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined")
    assert rotation_angle_deg(plain.world_from_camera[:3, :3], scene.world_from_camera[:3, :3]) > \
        5 * rotation_angle_deg(r.world_from_camera[:3, :3], scene.world_from_camera[:3, :3])


def test_robust_is_reproducible_and_reports_inliers_in_json(tmp_path):
    scene = make_scene(np.random.default_rng(9), n_points=40, noise_px=0.3, focal_mm=25.0)
    uv, truth = _corrupt(scene, 0.2, 10)
    a = solve_extrinsics(scene.p_world, uv, scene.camera, method="linear", robust=True)
    b = solve_extrinsics(scene.p_world, uv, scene.camera, method="linear", robust=True)
    np.testing.assert_array_equal(a.world_from_camera, b.world_from_camera)
    pts = tmp_path / "p.txt"
    save_points(pts, scene.p_world, uv)
    cam = tmp_path / "cam.yaml"
    c = scene.camera
    cam.write_text(f"model: tsai\nncx: {c.ncx}\nnfx: {c.nfx}\nsensor_dx_mm: {c.sensor_dx_mm}\n"
                   f"sensor_dy_mm: {c.sensor_dy_mm}\ncx: {c.cx}\ncy: {c.cy}\nsx: {c.sx}\nfocal_mm: {c.focal_mm}\n")
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(cam), "--points", str(pts),
                           "--robust", "--fix-focal", "--json", "-"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["inliers"] == truth.tolist()
    assert "outliers" in proc.stderr  # the warning line


def test_too_many_outliers_is_an_explained_error():
    scene = make_scene(np.random.default_rng(11), n_points=20, focal_mm=25.0)
    uv = np.random.default_rng(12).uniform(0, 500, scene.uv_px.shape)
    with pytest.raises(calib.DegenerateConfigurationError, match="inliers|minimal"):
        solve_extrinsics(scene.p_world, uv, scene.camera, method="linear", robust=True, ransac_threshold_px=0.5)


# -- the batched minimal solves and LO-MSAC ---------------------------------------------------

@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fix_focal", [True, False])
def test_batched_minimal_solve_equals_the_single_solve_of_each_set(coplanar, fix_focal):
    from calib.extrinsics import plane_frame
    from calib.extrinsics.minimal import MinimalSolver, draw_minimal_sets
    from calib.extrinsics.pose import solve_pose

    scene = make_scene(np.random.default_rng(3), n_points=40, focal_mm=25.0, coplanar=coplanar)  # exact data
    p, uv, m = scene.p_world, scene.uv_px, 4 if coplanar else 6
    solver = MinimalSolver(p, uv, scene.camera, "coplanar" if coplanar else "general",
                           plane_frame(p) if coplanar else None, focal_mm=25.0 if fix_focal else None, polish=False)
    idx = draw_minimal_sets(np.random.default_rng(1), len(p), m, 200)
    assert all(len(set(row)) == m for row in idx)
    hyp = solver.solve(idx)
    e2 = solver.squared_errors(hyp, np.arange(len(idx)))
    compared = 0
    for k, sample in enumerate(idx):
        try:
            single = solve_pose(p[sample], uv[sample], scene.camera, method="linear", fix_focal=fix_focal)
        except calib.CalibrationError:
            assert not hyp.valid[k]
            continue
        assert hyp.valid[k] and not hyp.fallback[k]
        if single.condition_number > 1e4:  # a nearly collinear set: both agree only to its conditioning
            continue
        compared += 1
        W = single.world_from_camera
        # the batched solve works on the normal matrix, which squares the condition number
        tol = 1e-10 + 1e-14 * single.condition_number**2
        np.testing.assert_allclose(hyp.R[k], W[:3, :3], rtol=0, atol=tol)
        np.testing.assert_allclose(hyp.t[k], W[:3, 3], rtol=tol, atol=tol * np.linalg.norm(W[:3, 3]))
        assert hyp.focal_mm[k] == pytest.approx(single.focal_length_mm, rel=tol)
        assert hyp.sx[k] == pytest.approx(single.sx, rel=tol)
        e = single.camera.project((p - W[:3, 3]) @ W[:3, :3]) - uv
        np.testing.assert_allclose(np.sqrt(e2[k]), np.hypot(e[:, 0], e[:, 1]), rtol=0, atol=1e-6)
    assert compared > 150


@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fix_focal", [True, False])
def test_polished_hypotheses_are_exact_on_exact_data(coplanar, fix_focal):
    from calib.extrinsics import plane_frame
    from calib.extrinsics.minimal import MinimalSolver, draw_minimal_sets

    scene = make_scene(np.random.default_rng(4), n_points=40, focal_mm=25.0, coplanar=coplanar)  # exact data
    p, uv, m = scene.p_world, scene.uv_px, 4 if coplanar else 6
    solver = MinimalSolver(p, uv, scene.camera, "coplanar" if coplanar else "general",
                           plane_frame(p) if coplanar else None, focal_mm=25.0 if fix_focal else None)
    hyp = solver.solve(draw_minimal_sets(np.random.default_rng(2), len(p), m, 200))
    good = hyp.valid & ~hyp.fallback
    assert good.sum() > 150
    W = scene.world_from_camera
    err_R = np.abs(hyp.R[good] - W[:3, :3]).max(axis=(1, 2))
    err_t = np.abs(hyp.t[good] - W[:3, 3]).max(axis=1) / np.linalg.norm(W[:3, 3])
    # all but the few nearly collinear sets recover the truth to rounding
    assert np.quantile(err_R, 0.95) < 1e-9 and np.quantile(err_t, 0.95) < 1e-9
    assert np.quantile(np.abs(hyp.focal_mm[good] / 25.0 - 1.0), 0.95) < 1e-9


@pytest.mark.parametrize("coplanar", [False, True])
def test_the_polish_brings_each_hypothesis_near_its_sets_maximum_likelihood_pose(coplanar):
    """One Gauss–Newton step from the linear solution of a minimal set brings the set's own
    reprojection error near that of its maximum-likelihood pose (solve_pose refined, f fixed),
    and the pose much nearer to it than the linear solution."""
    from calib.extrinsics import plane_frame
    from calib.extrinsics.minimal import MinimalSolver, draw_minimal_sets, squared_errors
    from calib.extrinsics.pose import solve_pose

    scene = make_scene(np.random.default_rng(5), n_points=60, noise_px=0.3, focal_mm=25.0, coplanar=coplanar)
    p, uv, m, cam = scene.p_world, scene.uv_px, 4 if coplanar else 6, scene.camera
    kind, frame = ("coplanar", plane_frame(p)) if coplanar else ("general", None)
    idx = draw_minimal_sets(np.random.default_rng(6), len(p), m, 60)
    linear = MinimalSolver(p, uv, cam, kind, frame, focal_mm=25.0, polish=False).solve(idx)
    polished = MinimalSolver(p, uv, cam, kind, frame, focal_mm=25.0).solve(idx)

    def sse(h, k, sample):
        return squared_errors(cam, h.R[k:k + 1], h.t[k:k + 1], h.focal_mm[k:k + 1], h.sx[k:k + 1], p[sample],
                              uv[sample]).sum()

    excess_linear, excess_polished, moved_linear, moved_polished = [], [], [], []
    for k, sample in enumerate(idx):
        if not (linear.valid[k] and polished.valid[k]):
            continue
        try:
            ml = solve_pose(p[sample], uv[sample], cam, method="refined", fix_focal=True)
        except calib.CalibrationError:
            continue
        sse_ml = np.sum(ml.residuals_px**2)
        excess_linear.append(sse(linear, k, sample) - sse_ml)
        excess_polished.append(sse(polished, k, sample) - sse_ml)
        moved_linear.append(np.linalg.norm(linear.t[k] - ml.world_from_camera[:3, 3]))
        moved_polished.append(np.linalg.norm(polished.t[k] - ml.world_from_camera[:3, 3]))
    assert len(excess_linear) > 40
    assert all(b <= a for a, b in zip(excess_linear, excess_polished))  # a step never raises the error
    halved = np.mean(np.array(excess_polished) < 0.5 * np.array(excess_linear))
    if coplanar:  # four coplanar points fix the distance poorly: from a far start the step often overshoots
        assert halved > 0.25
    else:
        assert halved > 0.9
        assert np.median(excess_polished) < 0.05 * np.median(excess_linear)
        assert np.median(moved_polished) < 0.1 * np.median(moved_linear)


def _recall(inliers, truth):
    return np.count_nonzero(inliers & truth) / truth.sum()


@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fraction", [0.1, 0.4])
def test_inlier_recall_on_seeded_scenes_of_100_points(coplanar, fraction):
    for seed in range(6):
        scene = make_scene(np.random.default_rng(100 + seed), n_points=100, noise_px=0.3, focal_mm=25.0,
                           coplanar=coplanar)
        uv, truth = _corrupt(scene, fraction, 200 + seed)
        r = solve_extrinsics(scene.p_world, uv, scene.camera, fix_focal=True, method="refined", robust=True)
        assert _recall(r.inliers, truth) >= 0.99
        assert np.count_nonzero(r.inliers & ~truth) == 0  # precision 1: the outliers are 20-80 px off


def test_the_final_pose_is_the_method_on_the_true_inliers():
    """Linear: the final solve is solve_extrinsics on the inliers, bit for bit."""
    scene = make_scene(np.random.default_rng(21), n_points=100, noise_px=0.3, focal_mm=25.0)
    uv, truth = _corrupt(scene, 0.4, 22)
    r = solve_extrinsics(scene.p_world, uv, scene.camera, method="linear", robust=True)
    np.testing.assert_array_equal(r.inliers, truth)
    clean = solve_extrinsics(scene.p_world[truth], uv[truth], scene.camera, method="linear")
    np.testing.assert_allclose(r.world_from_camera, clean.world_from_camera, rtol=0, atol=1e-12)
    assert r.focal_length_mm == pytest.approx(clean.focal_length_mm, rel=1e-12)
    assert r.sx == pytest.approx(clean.sx, rel=1e-12)


@pytest.mark.parametrize("fix_focal", [True, False])
@pytest.mark.parametrize("coplanar", [False, True])
def test_the_refined_pose_is_the_maximum_likelihood_fit_on_the_true_inliers(fix_focal, coplanar):
    """Refined: the fit on the inliers starts from the best hypothesis instead of the linear
    solution, so it stops at another point within the refinement's tolerance of the same
    minimum (SIGMA_TOL σ of each parameter from it): the two agree to a few thousandths of a σ,
    and both are that minimum when run to the numerical end."""
    from calib.extrinsics.refine import refine
    from calib.lsq import SIGMA_TOL
    from calib.transforms import rvec_from_matrix

    scene = make_scene(np.random.default_rng(21), n_points=100, noise_px=0.3, focal_mm=25.0, coplanar=coplanar)
    uv, truth = _corrupt(scene, 0.4, 22)
    r = solve_extrinsics(scene.p_world, uv, scene.camera, method="refined", fix_focal=fix_focal, robust=True)
    np.testing.assert_array_equal(r.inliers, truth)
    clean = solve_extrinsics(scene.p_world[truth], uv[truth], scene.camera, method="refined", fix_focal=fix_focal)
    cov = clean.uncertainty["covariance"]
    assert r.n_points == clean.n_points and r.uncertainty["covariance"]["parameters"] == cov["parameters"]
    sigma = np.sqrt(np.diag(cov["matrix"]))  # of (rvec, t) of camera_from_world, then f
    d_rot = rvec_from_matrix(r.camera_from_world[:3, :3]) - rvec_from_matrix(clean.camera_from_world[:3, :3])
    d_t = r.camera_from_world[:3, 3] - clean.camera_from_world[:3, 3]
    assert np.all(np.abs(d_rot) < 3 * SIGMA_TOL * sigma[:3])
    assert np.all(np.abs(d_t) < 3 * SIGMA_TOL * sigma[3:6])
    if not fix_focal:
        assert abs(r.focal_length_mm - clean.focal_length_mm) < 3 * SIGMA_TOL * sigma[6]
    assert r.rms_px == pytest.approx(clean.rms_px, rel=1e-6)
    # run to the numerical minimum from both, they are the same point
    ends = [refine(scene.p_world[truth], uv[truth], x.camera, x.camera_from_world, fix_focal=fix_focal, sigma_tol=0)
            for x in (r, clean)]
    a, b = (e.camera_from_world for e in ends)
    if fix_focal:
        np.testing.assert_allclose(a[:3, :3], b[:3, :3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(a[:3, 3], b[:3, 3], rtol=0, atol=1e-9 * np.linalg.norm(b[:3, 3]))
    else:  # f against depth: the numerical end itself is known to about 1e-4 σ along that direction
        assert np.all(np.abs(a[:3, 3] - b[:3, 3]) < 1e-4 * sigma[3:6])


def test_the_draws_are_counted_in_the_errors():
    """The behind rule stops after exactly BEHIND_DRAWS draws, the outlier rule after MAX_ITERATIONS."""
    from calib.extrinsics.robust import BEHIND_DRAWS, MAX_ITERATIONS
    from calib.transforms import apply_transform, invert_transform

    scene = make_scene(np.random.default_rng(3), n_points=30, noise_px=0.1)
    p_camera = -apply_transform(invert_transform(scene.world_from_camera), scene.p_world)
    with pytest.raises(calib.PointsBehindCameraError,
                       match=f"^{BEHIND_DRAWS} of {BEHIND_DRAWS} minimal sets of 6 points put all their points"):
        solve_extrinsics(apply_transform(scene.world_from_camera, p_camera), scene.uv_px, scene.camera, method="linear",
                         robust=True)
    scene = make_scene(np.random.default_rng(11), n_points=20, focal_mm=25.0)
    uv = np.random.default_rng(12).uniform(0, 500, scene.uv_px.shape)
    with pytest.raises(calib.DegenerateConfigurationError,
                       match=f"within 0.5 px after {MAX_ITERATIONS} draws: too many outliers, or raise the threshold"):
        solve_extrinsics(scene.p_world, uv, scene.camera, method="linear", robust=True, ransac_threshold_px=0.5)


def test_draws_are_distinct_points():
    from calib.extrinsics.minimal import draw_minimal_sets

    idx = draw_minimal_sets(np.random.default_rng(0), 7, 6, 500)
    assert idx.shape == (500, 6) and idx.min() >= 0 and idx.max() <= 6
    assert all(len(set(row)) == 6 for row in idx)
    assert len({tuple(sorted(row)) for row in idx}) == 7  # every 6-subset of 7 points is drawn


@pytest.mark.parametrize("coplanar", [False, True])
@pytest.mark.parametrize("fix_focal", [True, False])
def test_the_subset_solves_of_msac_are_solve_pose_without_its_checks(coplanar, fix_focal):
    # MSAC's solves on inliers (solve_prepared) and its local optimisation's fits (linear)
    # skip the input checks; the numbers must be solve_pose's own
    from calib.extrinsics.options import ViewOptions
    from calib.extrinsics.pose import linear, solve_pose, solve_prepared

    scene = make_scene(np.random.default_rng(11), n_points=60, noise_px=0.3, focal_mm=25.0, coplanar=coplanar)
    p, uv, camera = scene.p_world, scene.uv_px, scene.camera
    for method in ("linear", "refined"):
        a = solve_pose(p, uv, camera, method=method, fix_focal=fix_focal)
        b = solve_prepared(p, uv, camera, ViewOptions.build(camera, method=method, fix_focal=fix_focal))
        np.testing.assert_array_equal(a.world_from_camera, b.world_from_camera)
        assert (a.focal_length_mm, a.sx, a.rms_px) == (b.focal_length_mm, b.sx, b.rms_px)
    lin = solve_pose(p, uv, camera, method="linear", fix_focal=fix_focal, pairs=4)
    from calib.transforms import make_transform

    fit = linear(p, uv, camera, ViewOptions.build(camera, method="linear", fix_focal=fix_focal), pairs=4)
    world_from_camera = make_transform(fit.R, fit.t)
    np.testing.assert_array_equal(world_from_camera, lin.world_from_camera)
    assert camera.replace(focal_mm=fit.solution.focal_mm, sx=fit.sx) == lin.camera
    assert (fit.solution.condition_number, fit.solution.pivot, fit.n_lines) == (lin.condition_number, lin.pivot,
                                                                                 lin.n_lines)
    # and the linear fit is the truth to the linear method's accuracy (0.6° coplanar with f free)
    assert rotation_angle_deg(world_from_camera[:3, :3], scene.world_from_camera[:3, :3]) < 2.0


def test_ransac_extrinsics_checks_the_points_it_is_given():
    from calib.errors import InputError
    from calib.extrinsics import ransac_extrinsics

    scene = make_scene(np.random.default_rng(12), n_points=30, noise_px=0.3, focal_mm=25.0)
    uv = scene.uv_px.copy()
    uv[4, 1] = np.nan
    with pytest.raises(InputError, match="pixels"):
        ransac_extrinsics(scene.p_world.tolist(), uv, scene.camera, method="refined")
    with pytest.raises(InputError, match="unknown method"):
        ransac_extrinsics(scene.p_world, scene.uv_px, scene.camera, method="best")


def test_the_robust_study_goal_line_follows_its_rows():
    from calib_synth.studies.robust import robust_goals

    def rows(fraction, ratio, recall):
        return [{"method": "calib robust refined", "outlier_fraction": fraction, "ratio_to_cv2_median": ratio,
                 "recall_min": recall},
                {"method": "cv2.solvePnPRansac", "outlier_fraction": fraction, "ratio_to_cv2_median": 1.0,
                 "recall_min": 0.5}]

    assert robust_goals(rows(0.1, 2.9, 1.0))[0]["met"] is True
    assert robust_goals(rows(0.1, 3.1, 1.0))[0] | {"goal": ""} == {"goal": "", "value": 3.1, "met": False}
    assert robust_goals(rows(0.1, 2.0, 0.98))[0]["met"] is False
    assert robust_goals(rows(0.3, 2.0, 1.0))[0]["met"] is None


@pytest.mark.parametrize("fix_focal", [True, False])
@pytest.mark.parametrize("threshold", [None, 2.0])
def test_z_flipped_points_are_refused_not_fitted(fix_focal, threshold):
    """World points with z negated fit no pose in front of the camera. The refinement started
    from MSAC's best hypothesis finds a pose 10 px off that explains every point at a derived
    threshold of 33 px; the robust solve must instead fall back to the linear method on the
    inliers, whose check names the sign error."""
    from calib.errors import PointsBehindCameraError

    scene = make_scene(np.random.default_rng(5), n_points=80, noise_px=0.3, focal_mm=25.0)
    with pytest.raises(PointsBehindCameraError, match="behind the camera.*z flipped"):
        solve_extrinsics(scene.p_world * [1.0, 1.0, -1.0], scene.uv_px, scene.camera, method="refined",
                         fix_focal=fix_focal, robust=True, ransac_threshold_px=threshold)
