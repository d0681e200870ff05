"""The least-squares floor (:mod:`calib.lsq`): the one Marquardt minimiser with a dense or a
Schur-complement step, the normal-matrix check, and the layout that puts it and the
projection model below every solver."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from calib import DegenerateConfigurationError
from calib.lsq import dense_problem, dense_step, inverse_normal, minimise, schur_levenberg_marquardt, schur_step

ROOT = Path(__file__).resolve().parents[1]


def _exponentials(rng, m=60):
    """A small nonlinear problem: y = a0 exp(-a1 t) + a2, with its Jacobian."""
    t = np.linspace(0.0, 3.0, m)
    truth = np.array([2.0, 1.3, 0.5])
    y = truth[0] * np.exp(-truth[1] * t) + truth[2] + rng.normal(0.0, 1e-3, m)

    def fun(a):
        e = np.exp(-a[1] * t)
        return a[0] * e + a[2] - y, np.column_stack([e, -a[0] * t * e, np.ones_like(t)])

    return fun, truth


def test_minimise_with_a_dense_step_reaches_the_least_squares_minimum():
    fun, truth = _exponentials(np.random.default_rng(0))
    x, (r, (JtJ, g), sse), iterations = minimise(dense_problem(fun), np.array([1.0, 0.5, 0.0]), dense_step,
                                                 scale=np.ones(3), cost_tol=1e-15, step_tol=1e-12,
                                                 max_iterations=100)
    assert np.allclose(x, truth, atol=5e-3) and 1 < iterations < 100
    # at the minimum the gradient vanishes (relative to the curvature) and sse is r·r
    assert np.abs(np.linalg.solve(JtJ, g)).max() < 1e-9
    assert sse == pytest.approx(float(r @ r), rel=1e-15)


def test_minimise_of_a_linear_problem_is_its_least_squares_solution():
    rng = np.random.default_rng(1)
    A, b = rng.normal(size=(40, 5)), rng.normal(size=40)
    x = minimise(dense_problem(lambda v: (A @ v - b, A)), np.zeros(5), dense_step, scale=np.ones(5),
                 cost_tol=1e-15, step_tol=1e-14, max_iterations=50)[0]
    np.testing.assert_allclose(x, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-9, atol=1e-12)


def _bordered(rng, k=7, p=2):
    """A linear bordered problem: residuals A_k a + B_k b_k - y_k per block k, and its dense form."""
    A, B = rng.normal(size=(k, 12, p)), rng.normal(size=(k, 12, 6))
    y = rng.normal(size=(k, 12))

    def linearise(a, b):
        r = np.einsum("kmp,p->km", A, a) + np.einsum("kmi,ki->km", B, b) - y
        blocks = (np.einsum("kmp,kmq->pq", A, A), np.einsum("kmp,kmi->kpi", A, B), np.einsum("kmi,kmj->kij", B, B),
                  np.einsum("kmp,km->p", A, r), np.einsum("kmi,km->ki", B, r))
        return r, blocks, float(np.sum(r * r))

    J = np.zeros((12 * k, p + 6 * k))
    for j in range(k):
        J[12 * j:12 * j + 12, :p] = A[j]
        J[12 * j:12 * j + 12, p + 6 * j:p + 6 * j + 6] = B[j]
    return linearise, J, y.ravel()


def test_the_schur_step_is_the_dense_step_of_the_same_normal_equations():
    linearise, J, y = _bordered(np.random.default_rng(2))
    p = J.shape[1] - 6 * 7
    a, b = np.zeros(p), np.zeros((7, 6))
    r, blocks, _ = linearise(a, b)
    for lam in (0.0, 1e-3, 10.0):
        da, db = schur_step(blocks, lam)
        h = dense_step((J.T @ J, J.T @ r.ravel()), lam)
        np.testing.assert_allclose(np.concatenate([da, db.ravel()]), h, rtol=1e-9, atol=1e-12)


def test_schur_levenberg_marquardt_is_minimise_with_the_schur_step():
    linearise, J, y = _bordered(np.random.default_rng(3))
    p = J.shape[1] - 6 * 7
    a, b, (r, _, sse), iterations = schur_levenberg_marquardt(linearise, np.zeros(p), np.zeros((7, 6)),
                                                              scale=np.ones(J.shape[1]), cost_tol=1e-15,
                                                              step_tol=1e-13, max_iterations=50)
    np.testing.assert_allclose(np.concatenate([a, b.ravel()]), np.linalg.lstsq(J, y, rcond=None)[0],
                               rtol=1e-9, atol=1e-11)
    assert b.shape == (7, 6) and b.flags.c_contiguous and iterations >= 2


def test_inverse_normal_inverts_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(30, 4)) * [1.0, 1e3, 1e-3, 5.0]  # badly scaled columns: equilibrated first
    inverse, cond = inverse_normal(J.T @ J, ("a", "b", "c", "d"))
    np.testing.assert_allclose(inverse @ (J.T @ J), np.eye(4), atol=1e-9)
    assert 1.0 <= cond < 100.0
    J[:, 3] = J[:, 0] * 2.0  # d is 2 a: not determined
    with pytest.raises(DegenerateConfigurationError, match="do not determine all of a, b, c, d"):
        inverse_normal(J.T @ J, ("a", "b", "c", "d"))


def _imports(package: str) -> set:
    """The absolute modules imported by the modules of ``calib.<package>``."""
    out = set()
    for path in (ROOT / "calib" / package).glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 2:
                out.add("calib." + (node.module or ""))
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module)
    return out


@pytest.mark.parametrize("package", ["intrinsics", "handeye", "camera"])
def test_the_solvers_take_the_core_from_the_floor_below_them(package):
    # the projection model and the minimisers are the camera's and calib.lsq's, not extrinsics'
    assert not {"calib.extrinsics.refine", "calib.extrinsics.lm", "calib.extrinsics.geometry"} & _imports(package)
    if package == "camera":
        assert not any(m.startswith("calib.extrinsics") or m.startswith("calib.lsq") for m in _imports(package))


def test_a_singular_gauss_newton_step_is_damped_instead():
    # at x = 0 the Jacobian of r = (x0 x1 - 1, x0 - x1) has the rank 1: the undamped step does not exist
    def fun(x):
        return np.array([x[0] * x[1] - 1.0, x[0] - x[1]]), np.array([[x[1], x[0]], [1.0, -1.0]])

    assert np.isnan(dense_step((np.zeros((2, 2)), np.ones(2)), 0.0)).all()
    x = minimise(dense_problem(fun), np.array([0.5, 2.0]), dense_step, scale=np.ones(2), cost_tol=1e-15,
                 step_tol=1e-14, max_iterations=100)[0]
    np.testing.assert_allclose(np.abs(x), [1.0, 1.0], rtol=1e-9)
