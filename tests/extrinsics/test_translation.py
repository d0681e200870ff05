"""Translation by point least squares (paper 2, eqs 11–16)."""

import numpy as np
import pytest

from calib import DegenerateConfigurationError
from calib.extrinsics.translation import translation_from_points, translation_system
from calib.transforms import matrix_from_euler_zyx

R = matrix_from_euler_zyx(0.4, -0.25, 2.7)
P_TRUE = np.array([120.0, -340.0, 910.0])
F = 35.0


def image_mm(p_world):
    p_cam = (p_world - P_TRUE) @ R  # p_s = Rᵀ (p_w − p), eq 10
    return F * p_cam[:, :2] / p_cam[:, 2:3]


def test_two_point_minimal_case_is_exact():
    p_world = np.array([[10.0, 20.0, -5.0], [-30.0, 45.0, 12.0]])
    xy = image_mm(p_world)
    np.testing.assert_allclose(translation_from_points(R, F, p_world, xy), P_TRUE, rtol=1e-13)


@pytest.mark.parametrize("seed", range(5))
def test_determinant_of_eq15(seed):
    rng = np.random.default_rng(seed)
    p_world = rng.uniform(-50, 50, (2, 3))
    xy = image_mm(p_world)
    A, _ = translation_system(R, F, p_world, xy)
    expected = 2 * F**4 * ((xy[0, 0] - xy[1, 0]) ** 2 + (xy[0, 1] - xy[1, 1]) ** 2)
    assert np.linalg.det(A.T @ A) == pytest.approx(expected, rel=1e-9)


def test_least_squares_over_many_points():
    rng = np.random.default_rng(7)
    p_world = rng.uniform(-100, 100, (60, 3))
    np.testing.assert_allclose(translation_from_points(R, F, p_world, image_mm(p_world)), P_TRUE, rtol=1e-12)


def test_one_point_or_one_image_point_is_degenerate():
    p_world = np.array([[10.0, 20.0, -5.0]])
    with pytest.raises(DegenerateConfigurationError, match="two distinct image points"):
        translation_from_points(R, F, p_world, image_mm(p_world))
