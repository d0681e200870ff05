"""The fast per-view path against independent references: calib's own Levenberg–Marquardt
against scipy.optimize.least_squares and cv2.solvePnPRefineLM on the same problems, the
analytic covariance and camera-centre uncertainty against finite differences, and the
leaner linear start (compressed line system, closed-form translation, sort-based duplicate
check, lone-point test) against the direct computations they replace. No test times
anything."""

import cv2
import numpy as np
import pytest
from conftest import camera_from_world_vector, sd_distance
from scipy.optimize import least_squares

import calib
from calib import DegenerateConfigurationError, InputError, solve_extrinsics
from calib.camera.projection import ProjectionModel, parameter_names
from calib.extrinsics.geometry import lone_point_off_plane
from calib.extrinsics.linear import build_system, rotation_from_lines, solve_system
from calib.extrinsics.lines import choose_pairs, lines_from_points, sparse_pair_indices
from calib.extrinsics.options import START_LINES_PER_POINT
from calib.extrinsics.refine import refine, uncertainty
from calib.extrinsics.translation import translation_from_points, translation_system
from calib.lsq import SIGMA_TOL, levenberg_marquardt
from calib.transforms import (
    invert_transform,
    make_transform,
    matrix_from_rvec,
    rvec_from_matrix,
)
from calib_synth import CAMERAS, make_scene

OPENCV_CAMERA = calib.Camera.from_camera_matrix([[810, 0, 322.5], [0, 790, 241.5], [0, 0, 1]],
                                                [-0.21, 0.09, 0.001, -0.0007, 0.01], pixel_size_mm=0.0055)


def _camera_at(camera: calib.Camera, names, x) -> calib.Camera:
    """The camera of parameter vector x, built without calib.refine (for the reference residuals)."""
    v = dict(zip(names, x))
    changes = {k: float(v[n]) for k, n in (("focal_mm", "f"), ("sx", "sx"), ("cx", "cx"), ("cy", "cy"),
                                           ("kappa1", "kappa1")) if n in v}
    if camera.dist_coeffs is not None:
        dist = list(camera.dist_coeffs)
        dist[0], dist[1] = float(v.get("k1", dist[0])), float(v.get("k2", dist[1]))
        cam = camera.replace(dist_coeffs=tuple(dist), distortion_matrix=None, **changes)
        return cam.replace(distortion_matrix=tuple(cam.camera_matrix().ravel()))
    return camera.replace(**changes)


def _reference_residuals(camera, names, p, uv):
    """Projected minus observed px (u, v of each point in turn) by Camera.project."""
    def fun(x):
        p_cam = p @ matrix_from_rvec(x[:3]).T + x[3:6]
        return (_camera_at(camera, names, x).project(p_cam) - uv).ravel()
    return fun


def _reference_minimum(fun, jac, x0):
    """scipy's MINPACK LM (tolerances 1e-15), then Gauss–Newton steps by least squares on J
    (QR, not the normal equations) until they stop shrinking the cost: MINPACK alone stops
    on its ftol test up to ~1e-7 short of the minimum in flat valleys (k1 with k2, f with
    distance on a plane)."""
    sol = least_squares(fun, x0, jac=jac, method="lm", x_scale=np.maximum(np.abs(x0), 1e-3), xtol=1e-15,
                        ftol=1e-15, gtol=1e-15, max_nfev=1000)
    x, r = sol.x, fun(sol.x)
    for _ in range(10):
        step = np.linalg.lstsq(jac(x), -r, rcond=None)[0]
        r_new = fun(x + step)
        if r_new @ r_new > r @ r * (1 + 1e-13):
            break
        x, r = x + step, r_new
        if np.all(np.abs(step) <= 1e-15 * np.maximum(np.abs(x), 1.0)):
            break
    return x, r


def _jacobian_of(model, uv):
    return lambda x: model.residuals_and_jacobian(x, uv)[1]


def _problem(seed, kind):
    """(scene, starting camera, estimate, fix_focal) for one of the reference cases."""
    rng = np.random.default_rng(500 + seed)
    if kind == "f free":
        scene = make_scene(rng, n_points=int(rng.integers(12, 200)), noise_px=0.5)
        return scene, scene.camera.replace(focal_mm=None), (), False
    if kind == "f fixed":
        scene = make_scene(rng, n_points=int(rng.integers(12, 200)), noise_px=0.5)
        return scene, scene.camera, (), True
    if kind == "coplanar":
        scene = make_scene(rng, n_points=int(rng.integers(12, 200)), noise_px=0.5, coplanar=True)
        return scene, scene.camera.replace(focal_mm=None), (), False
    if kind == "sx":
        cam = CAMERAS["sony-xc57-androx"]
        scene = make_scene(rng, n_points=int(rng.integers(30, 200)), noise_px=0.3, camera=cam)
        return scene, cam.replace(sx=1.0, focal_mm=None), ("sx",), False
    if kind == "kappa1":
        cam = CAMERAS["mos5300-matrox"].replace(kappa1=-2e-3)
        scene = make_scene(rng, n_points=int(rng.integers(30, 200)), noise_px=0.3, camera=cam, focal_mm=12.0)
        return scene, scene.camera.replace(focal_mm=None, kappa1=-1e-3), ("kappa1",), False
    if kind == "opencv k1 k2":
        scene = make_scene(rng, n_points=int(rng.integers(30, 200)), noise_px=0.3, camera=OPENCV_CAMERA,
                           focal_mm=OPENCV_CAMERA.focal_mm, distance_mm=700.0)
        return scene, OPENCV_CAMERA, ("k1", "k2"), True
    raise ValueError(kind)


def _start(scene, camera, estimate, fix_focal):
    lin = solve_extrinsics(scene.p_world, scene.uv_px, camera, method="linear", fix_focal=fix_focal, pairs="sparse",
                           fix_sx="sx" not in estimate)
    start = lin.camera if "sx" in estimate else lin.camera.replace(sx=camera.sx)
    return start, lin.camera_from_world


@pytest.mark.parametrize("kind", ["f free", "f fixed", "coplanar", "sx", "kappa1", "opencv k1 k2"])
def test_levenberg_marquardt_reaches_scipys_minimum(kind):
    """On 12 noisy scenes per case, calib's LM stops at the minimum found by scipy's MINPACK LM
    polished by Gauss–Newton (:func:`_reference_minimum`), on residuals computed independently
    by Camera.project with calib's analytic Jacobian (checked against finite differences in
    test_refine). Run to the numerical minimum (sigma_tol=0): parameters within 1e-9 relative
    (absolute 1e-9 for the rotation vector), and a cost no higher. With the default
    statistical stop: within SIGMA_TOL standard deviations of every parameter, a cost within
    SIGMA_TOL² of it, and residuals that are those of the returned parameters."""
    worst = worst_sd = 0.0
    for seed in range(12):
        scene, camera, estimate, fix_focal = _problem(seed, kind)
        start, cfw = _start(scene, camera, estimate, fix_focal)
        exact = refine(scene.p_world, scene.uv_px, start, cfw, fix_focal=fix_focal, estimate=estimate, sigma_tol=0)
        ours = refine(scene.p_world, scene.uv_px, start, cfw, fix_focal=fix_focal, estimate=estimate)
        assert ours.iterations <= exact.iterations
        names = parameter_names(fix_focal, estimate)
        model = ProjectionModel(start, names, scene.p_world)
        x0 = np.concatenate([rvec_from_matrix(cfw[:3, :3]), cfw[:3, 3], [model.camera_values[n] for n in names[6:]]])
        fun = _reference_residuals(start, names, scene.p_world, scene.uv_px)
        x_ref, r_ref = _reference_minimum(fun, _jacobian_of(model, scene.uv_px), x0)
        scale = np.maximum(np.abs(x_ref), 1.0)
        scale[:3] = 1.0
        worst = max(worst, np.max(np.abs(exact.x - x_ref) / scale))
        assert np.sum(fun(exact.x) ** 2) <= (r_ref @ r_ref) * (1 + 1e-12)
        worst_sd = max(worst_sd, sd_distance(ours.x, x_ref, ours.covariance))
        assert np.sum(fun(ours.x) ** 2) <= (r_ref @ r_ref) * (1 + SIGMA_TOL**2)
        for run in (exact, ours):
            np.testing.assert_allclose(run.residuals_px.ravel(), fun(run.x), rtol=0, atol=1e-9)
    print(f"\n{kind}: largest parameter difference from the reference {worst:.2e} (relative) with sigma_tol=0, "
          f"{worst_sd:.2e} standard deviations with the default")
    assert worst < 1e-9, worst
    assert worst_sd < SIGMA_TOL, worst_sd


def test_levenberg_marquardt_on_an_ill_conditioned_problem_matches_the_reference_within_its_spread():
    """Tsai's NCC data with kappa1, centre and S_x (condition number of JᵀJ ~1e9): the rounding
    of the cost bounds any minimiser; calib's and the reference agree to a millionth of the
    standard deviations."""
    from conftest import DATA

    from calib.io import load_points

    p, uv = load_points(DATA / "NCC_CD.DAT")
    cam = calib.Camera(ncx=576, nfx=576, sensor_dx_mm=0.023, sensor_dy_mm=0.023, cx=262, cy=212)
    estimate = ("kappa1", "center", "sx")
    start, cfw = _start(type("S", (), {"p_world": p, "uv_px": uv})(), cam.replace(focal_mm=None), estimate, False)
    ours = refine(p, uv, start, cfw, estimate=estimate)
    names = parameter_names(False, estimate)
    model = ProjectionModel(start, names, p)
    fun = _reference_residuals(start, names, p, uv)
    x0 = np.concatenate([rvec_from_matrix(cfw[:3, :3]), cfw[:3, 3], [model.camera_values[n] for n in names[6:]]])
    x_ref, r_ref = _reference_minimum(fun, lambda x: model.residuals_and_jacobian(x, uv)[1], x0)
    assert sd_distance(ours.x, x_ref, ours.covariance) < SIGMA_TOL
    exact = refine(p, uv, start, cfw, estimate=estimate, sigma_tol=0)
    assert sd_distance(exact.x, x_ref, exact.covariance) < 1e-6
    assert np.sum(fun(exact.x) ** 2) <= (r_ref @ r_ref) * (1 + 1e-12)


def test_refined_f_fixed_equals_solvepnp_refine_lm_to_1e7():
    """cv2.solvePnP ITERATIVE, then cv2.solvePnPRefineLM to machine-epsilon criteria: the same
    maximum-likelihood pose as refined with f fixed run to the numerical minimum, to 1e-7
    (rotation, rad; translation, relative); and solve_extrinsics (the default statistical
    stop) within SIGMA_TOL standard deviations of it."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, np.finfo(float).eps)
    worst = worst_sd = 0.0
    for seed in range(20):
        scene = make_scene(np.random.default_rng(700 + seed), n_points=int(10 + 10 * seed), noise_px=0.5, focal_mm=25.0)
        start, cfw0 = _start(scene, scene.camera, (), True)
        exact = refine(scene.p_world, scene.uv_px, start, cfw0, fix_focal=True, sigma_tol=0)
        ours = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, fix_focal=True, method="refined")
        K = scene.camera.camera_matrix()
        _, rvec, tvec = cv2.solvePnP(scene.p_world, scene.uv_px, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        rvec, tvec = cv2.solvePnPRefineLM(scene.p_world, scene.uv_px, K, None, rvec, tvec, criteria=crit)
        cfw = exact.camera_from_world
        R = matrix_from_rvec(rvec.ravel())
        worst = max(worst, np.linalg.norm(rvec_from_matrix(cfw[:3, :3] @ R.T)),
                    np.linalg.norm(cfw[:3, 3] - tvec.ravel()) / np.linalg.norm(tvec))
        x_cv = np.concatenate([rvec.ravel(), tvec.ravel()])
        worst_sd = max(worst_sd, sd_distance(camera_from_world_vector(ours.camera_from_world), x_cv,
                                             ours.uncertainty["covariance"]["matrix"]))
    assert worst < 1e-7, worst
    assert worst_sd < SIGMA_TOL, worst_sd


@pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_levenberg_marquardt_from_a_poor_start_and_a_bad_one():
    """A start 10° and 10 % off (the first Gauss–Newton steps overshoot, damping takes over)
    reaches the same minimum as from the linear start; a start that puts a point on the
    camera's focal plane is refused."""
    scene = make_scene(np.random.default_rng(31), n_points=60, noise_px=0.5, focal_mm=16.0)
    start, cfw = _start(scene, scene.camera.replace(focal_mm=None), (), False)
    good = refine(scene.p_world, scene.uv_px, start, cfw)
    from calib.transforms import matrix_from_euler_zyx

    far = make_transform(matrix_from_euler_zyx(0.1, -0.12, 0.15) @ cfw[:3, :3], cfw[:3, 3] * 1.1)
    poor = refine(scene.p_world, scene.uv_px, start.replace(focal_mm=start.focal_mm * 1.3), far)
    assert sd_distance(poor.x, good.x, good.covariance) < 2 * SIGMA_TOL  # each within SIGMA_TOL of the minimum
    assert poor.iterations > good.iterations
    exact = [refine(scene.p_world, scene.uv_px, cam, T, sigma_tol=0)
             for cam, T in ((start, cfw), (start.replace(focal_mm=start.focal_mm * 1.3), far))]
    np.testing.assert_allclose(exact[1].x, exact[0].x, rtol=1e-9, atol=1e-11)
    on_plane = make_transform(np.eye(3), -scene.p_world[0])  # point 0 at the camera centre
    with pytest.raises(DegenerateConfigurationError, match="non-finite"):
        refine(scene.p_world, scene.uv_px, start, on_plane)


def test_levenberg_marquardt_on_a_linear_problem_is_one_gauss_newton_step():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(40, 5))
    b = rng.normal(size=40)
    x, _, _, _, evaluations = levenberg_marquardt(lambda x: (A @ x - b, A), np.zeros(5))
    np.testing.assert_allclose(x, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-12)
    assert evaluations == 2  # the start and the step; the negligible step after it needs no evaluation


@pytest.mark.parametrize("case", ["tsai", "tsai estimate", "opencv"])
def test_analytic_covariance_and_centre_uncertainty_match_finite_differences(case):
    """σ²(JᵀJ)⁻¹ from the analytic J at the minimum against the same from a central-difference
    Jacobian of the independent residuals, and the camera centre's σ (analytic Jacobian of
    c = −Rᵀt) against finite differences of c."""
    rng = np.random.default_rng(41)
    if case == "opencv":
        scene = make_scene(rng, n_points=50, noise_px=0.3, camera=OPENCV_CAMERA, focal_mm=OPENCV_CAMERA.focal_mm,
                           distance_mm=700.0)
        camera, estimate = OPENCV_CAMERA, ("center", "k1", "k2")
    elif case == "tsai estimate":
        cam = CAMERAS["sony-xc75-matrox"].replace(kappa1=-3e-3, sx=1.03)
        scene = make_scene(rng, n_points=80, noise_px=0.3, camera=cam, focal_mm=12.0, distance_mm=700.0)
        camera, estimate = scene.camera.replace(focal_mm=None), ("sx", "center", "kappa1")
    else:
        scene = make_scene(rng, n_points=50, noise_px=0.5, focal_mm=25.0)
        camera, estimate = scene.camera.replace(focal_mm=None), ()
    start, cfw = _start(scene, camera, estimate, False)
    # at the numerical minimum, so that the finite differences are taken where J was
    ref = refine(scene.p_world, scene.uv_px, start, cfw, estimate=estimate, sigma_tol=0)
    names = ref.names
    fun = _reference_residuals(start, names, scene.p_world, scene.uv_px)
    J = np.empty((2 * len(scene.p_world), len(names)))
    for k in range(len(names)):
        h = 1e-6 * max(1.0, abs(ref.x[k])) if names[k] not in ("kappa1", "k1", "k2") else 1e-7
        e = np.zeros(len(names))
        e[k] = h
        J[:, k] = (fun(ref.x + e) - fun(ref.x - e)) / (2 * h)
    cov_fd = ref.sigma_px**2 * np.linalg.inv(J.T @ J)
    sd = np.sqrt(np.diag(cov_fd))
    np.testing.assert_allclose(ref.covariance / np.outer(sd, sd), cov_fd / np.outer(sd, sd), atol=2e-5)
    u = uncertainty(ref)

    def centre(x):
        return -matrix_from_rvec(x[:3]).T @ x[3:6]

    G = np.zeros((3, 6))
    for k in range(6):
        h = 1e-7 * max(1.0, abs(ref.x[k]))
        e = np.zeros(6)
        e[k] = h
        G[:, k] = (centre(ref.x[:6] + e) - centre(ref.x[:6] - e)) / (2 * h)
    np.testing.assert_allclose(u["position_mm"], np.sqrt(np.diag(G @ ref.covariance[:6, :6] @ G.T)), rtol=1e-6)
    np.testing.assert_allclose(u["rotation_deg"], np.degrees(np.sqrt(np.diag(ref.covariance)[:3])), rtol=1e-12)
    assert u["covariance"]["parameters"] == list(names)


@pytest.mark.parametrize("backend", ["tsai", "tsai kappa1", "opencv"])
def test_model_row_orders_agree(backend):
    """evaluate() (the minimiser's row order, with [Jᵀ; rᵀ] for Tsai) and
    residuals_and_jacobian() (u, v of each point in turn) are the same numbers."""
    rng = np.random.default_rng(5)
    if backend == "opencv":
        scene = make_scene(rng, n_points=20, camera=OPENCV_CAMERA, focal_mm=OPENCV_CAMERA.focal_mm, distance_mm=700.0)
        estimate = ("sx", "center", "k1", "k2")
    else:
        cam = CAMERAS["sony-xc75-matrox"].replace(kappa1=-3e-3 if backend == "tsai kappa1" else 0.0)
        scene = make_scene(rng, n_points=20, camera=cam, focal_mm=12.0)
        estimate = ("sx", "center") + (("kappa1",) if backend == "tsai kappa1" else ())
    names = parameter_names(False, estimate)
    model = ProjectionModel(scene.camera, names, scene.p_world)
    cfw = invert_transform(scene.world_from_camera)
    x = np.concatenate([rvec_from_matrix(cfw[:3, :3]) + 0.01, cfw[:3, 3] + 1.0,
                        [model.camera_values[n] * 1.01 for n in names[6:]]])
    r, J = model.residuals_and_jacobian(x, scene.uv_px)
    out = model.evaluate(x, model.observed(scene.uv_px))
    r2, J2 = out[:2]
    np.testing.assert_allclose(model.residuals_px(r2).ravel(), r, rtol=0, atol=1e-12)
    if len(out) == 3:  # [Jᵀ; rᵀ], whose Gram matrix holds JᵀJ, Jᵀr, rᵀr
        G = out[2] @ out[2].T
        np.testing.assert_allclose(G[:-1, :-1], J2.T @ J2, rtol=1e-12)
        np.testing.assert_allclose(G[:-1, -1], J2.T @ r2, rtol=1e-12, atol=1e-9)
        assert G[-1, -1] == pytest.approx(r2 @ r2, rel=1e-12)
    order = np.arange(2 * len(scene.p_world)).reshape(-1, 2) if backend == "opencv" else \
        np.arange(2 * len(scene.p_world)).reshape(2, -1).T
    np.testing.assert_array_equal(J2[order.ravel()], J)


# -- the linear start -------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["general", "coplanar"])
def test_compressed_line_system_solves_as_the_full_one(kind):
    """The triangular factor of the M line equations gives the same pivot, rank, condition
    number and least-squares solution as the M equations themselves."""
    for seed in range(15):
        rng = np.random.default_rng(900 + seed)
        scene = make_scene(rng, n_points=int(rng.integers(8, 300)), noise_px=0.5, coplanar=kind == "coplanar")
        p = scene.p_world
        if kind == "coplanar":
            from calib.camera.points import plane_frame
            from calib.transforms import apply_transform

            p = apply_transform(invert_transform(plane_frame(p)), p)
        xy = scene.camera.pixels_to_image_mm(scene.uv_px)
        lines = lines_from_points(p, xy, choose_pairs(len(p), "sparse"))
        full = build_system(lines, kind)
        small = build_system(lines, kind, compress=True)
        assert small.pivot == full.pivot and small.n_equations == len(full.A) == len(lines)
        assert small.A.shape[0] <= small.A.shape[1] + 1
        q_full, rank_full, cond_full = solve_system(full)
        q, rank, cond = solve_system(small)
        assert rank == rank_full
        assert cond == pytest.approx(cond_full, rel=1e-9)
        np.testing.assert_allclose(q, q_full, rtol=1e-9, atol=1e-12 * np.abs(q_full).max())
        sol = rotation_from_lines(lines, kind)
        assert sol.condition_number == pytest.approx(cond_full, rel=1e-9)


def test_too_few_lines_still_names_the_count():
    scene = make_scene(np.random.default_rng(1), n_points=4)
    xy = scene.camera.pixels_to_image_mm(scene.uv_px)
    lines = lines_from_points(scene.p_world, xy)  # 6 lines for 8 unknowns
    with pytest.raises(DegenerateConfigurationError, match="6 line equations for the 8-unknown"):
        rotation_from_lines(lines, "general")


def test_closed_form_translation_equals_least_squares_on_eq_14():
    for seed in range(10):
        scene = make_scene(np.random.default_rng(1000 + seed), n_points=30, noise_px=0.5)
        R = scene.world_from_camera[:3, :3]
        xy = scene.camera.pixels_to_image_mm(scene.uv_px)
        A, b = translation_system(R, scene.camera.focal_mm, scene.p_world, xy)
        expected = R @ np.linalg.lstsq(A, b, rcond=None)[0]
        np.testing.assert_allclose(translation_from_points(R, scene.camera.focal_mm, scene.p_world, xy), expected,
                                   rtol=1e-10)


def _unique_reference(a):
    _, first, counts = np.unique(a, axis=0, return_index=True, return_counts=True)
    if not (counts > 1).any():
        return None
    dup = a[first[counts > 1][0]]
    return dup, np.flatnonzero((a == dup).all(axis=1))[:2]


def test_sort_based_duplicate_check_reports_as_np_unique_did():
    rng = np.random.default_rng(8)
    for _trial in range(30):
        n = int(rng.integers(2, 60))
        p = np.round(rng.uniform(-5, 5, (n, 3)))  # small integers: chance duplicates
        uv = rng.uniform(0, 500, (n, 2))
        expected = _unique_reference(p)
        if expected is None:
            calib.checks.check_correspondences(p, uv)
            continue
        dup, rows = expected
        text = f"duplicate world point {np.array2string(dup, separator=', ')} at points {rows[0]} and {rows[1]}"
        with pytest.raises(InputError, match=text.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
            calib.checks.check_correspondences(p, uv)
    with pytest.raises(InputError, match=r"duplicate pixel \[1\., 2\.\] at points 0 and 3"):
        calib.checks.check_correspondences(rng.normal(size=(4, 3)), [[1, 2], [3, 4], [5, 6], [1, 2]])
    p = rng.normal(size=(5, 3))
    p[4] = p[1] * np.array([1.0, 1.0, 1.0])
    p[4, 2] = -0.0 if p[1, 2] == 0 else p[4, 2]
    with pytest.raises(InputError, match="at points 1 and 4"):
        calib.checks.check_correspondences(p, rng.normal(size=(5, 2)))


def _lone_reference(p):
    n = len(p)
    if n < 5:
        return None
    d = p - p.mean(axis=0)
    loo = (d.T @ d)[None] - (n / (n - 1)) * d[:, :, None] * d[:, None, :]
    ev = np.linalg.eigvalsh(loo)
    flat = ev[:, 0] <= 1e-12 * ev[:, 2]
    return int(np.argmax(flat)) if flat.any() else None


def test_lone_point_test_agrees_with_the_leave_one_out_eigenvalues():
    rng = np.random.default_rng(9)
    for trial in range(200):
        n = int(rng.integers(5, 80))
        p = rng.normal(size=(n, 3)) * rng.uniform(1, 300, 3)
        if trial % 3 == 0:
            p[:, 2] = 0.0
            p[int(rng.integers(n)), 2] = rng.uniform(-50, 50)  # one point off the plane
        elif trial % 3 == 1:
            p[:, 2] *= 10.0 ** -rng.uniform(2, 8)  # a thin box
        assert lone_point_off_plane(p) == _lone_reference(p), trial


def test_sparse_pairs_are_cached_read_only_and_linear_in_n():
    a, b = sparse_pair_indices(500), sparse_pair_indices(500)
    assert a is b and not a.flags.writeable
    assert len(sparse_pair_indices(1000)) <= 12 * 1000
    assert len(choose_pairs(150, 4)) == 600 and len(choose_pairs(150, "sparse")) == len(sparse_pair_indices(150))
    assert len(choose_pairs(7, 4)) == 21  # all pairs when they are fewer
    for bad in (0, -2, True, 2.5, "some"):
        with pytest.raises(InputError, match="Expected `pairs` to be 'all', 'sparse' or a number of lines per point"):
            choose_pairs(150, bad)


@pytest.mark.parametrize("coplanar", [False, True])
def test_refined_minimum_does_not_depend_on_the_starting_line_set(coplanar):
    """The linear step only starts the refinement: from 4 lines per point (its default), from
    "sparse" (12) and from all pairs it reaches the same maximum-likelihood minimum (each
    stops within SIGMA_TOL standard deviations of it), on 12 scenes of 8 to 200 points."""
    worst = 0.0
    for seed in range(12):
        rng = np.random.default_rng(770 + seed)
        n = int(rng.integers(8, 200))
        scene = make_scene(rng, n_points=n, noise_px=0.5, focal_mm=25.0, coplanar=coplanar)
        cam = scene.camera.replace(focal_mm=None)
        default = solve_extrinsics(scene.p_world, scene.uv_px, cam, method="refined")
        assert default.n_lines == len(sparse_pair_indices(n, START_LINES_PER_POINT))
        cov = default.uncertainty["covariance"]["matrix"]
        for pairs in ("sparse", "all"):
            other = solve_extrinsics(scene.p_world, scene.uv_px, cam, method="refined", pairs=pairs)
            assert other.n_lines == (n * (n - 1) // 2 if pairs == "all" else len(sparse_pair_indices(n)))
            x = [np.concatenate([camera_from_world_vector(r.camera_from_world), [r.focal_length_mm]])
                 for r in (default, other)]
            worst = max(worst, sd_distance(x[1], x[0], cov))
    print(f"\nlargest difference between the starts' minima: {worst:.2e} standard deviations")
    assert worst < 2 * SIGMA_TOL


def test_statistical_stop_saves_jacobian_evaluations():
    """The design that makes the per-view solve fast, pinned without timing anything: from
    the 4-lines-per-point start, the default stop needs 2–3 residual-and-Jacobian evaluations
    (measured on these 60 general and coplanar scenes of 20–500 points at 0.1–1 px: 2 in 27,
    3 in 32, 5 in one), at least one fewer on average than running to the numerical minimum
    (3–6)."""
    default, exact = [], []
    for seed in range(60):
        rng = np.random.default_rng(1200 + seed)
        scene = make_scene(rng, n_points=int(rng.integers(20, 500)), noise_px=float(rng.uniform(0.1, 1.0)),
                           focal_mm=25.0, coplanar=seed % 3 == 0)
        cam = scene.camera.replace(focal_mm=None)
        lin = solve_extrinsics(scene.p_world, scene.uv_px, cam, method="linear", pairs=START_LINES_PER_POINT)
        for out, tol in ((default, SIGMA_TOL), (exact, 0)):
            out.append(refine(scene.p_world, scene.uv_px, cam, lin.camera_from_world, focal_mm=lin.focal_length_mm,
                              sigma_tol=tol).iterations)
    default, exact = np.array(default), np.array(exact)
    assert np.all(default <= exact)
    assert np.mean(default <= 3) >= 0.95 and default.max() <= 5
    assert exact.mean() - default.mean() >= 1.0, (default.mean(), exact.mean())


def test_the_line_systems_qr_is_the_same_with_and_without_scipy(monkeypatch):
    """calib.extrinsics.linear takes scipy's dgeqrf when scipy.linalg is loaded, numpy's
    otherwise (no scipy import for the command line): the same linear and refined solutions
    of a view, to rounding."""
    import sys

    import scipy.linalg.lapack  # noqa: F401  (loaded: the scipy path)

    from calib import solve_extrinsics
    from calib_synth.scenes import CAMERAS, make_scene

    scene = make_scene(np.random.default_rng(9), n_points=60, noise_px=0.3, camera=CAMERAS["photometrics-star-i"])
    before = [solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method=m) for m in ("linear", "refined")]
    monkeypatch.delitem(sys.modules, "scipy.linalg.lapack")
    for m, a in zip(("linear", "refined"), before):
        b = solve_extrinsics(scene.p_world, scene.uv_px, scene.camera, method=m)
        np.testing.assert_allclose(b.world_from_camera, a.world_from_camera, rtol=0, atol=1e-9)
        assert abs(b.focal_length_mm - a.focal_length_mm) < 1e-9 * a.focal_length_mm
