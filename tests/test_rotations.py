"""Rotation maps against independent references: scipy's Rotation, long series, quadrature."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rodsim import rotations

RNG = np.random.default_rng(7)


def _long_series(t: float, offset: int) -> float:
    """sum_k (-1)^k t^2k / (2k + offset)! to 30 terms (exact to rounding for t <= 3)."""
    return math.fsum((-1) ** k * t ** (2 * k) / math.factorial(2 * k + offset) for k in range(30))


def _vectors(angles: np.ndarray) -> np.ndarray:
    axes = RNG.normal(size=(angles.size, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]


ANGLES = np.concatenate([[0.0, 1e-12, 1e-8, 1e-4], np.linspace(0.01, 3.0, 301),
                         rotations.SERIES_ANGLE * (1 + np.array([-1e-9, 0, 1e-9]))])


def test_coefficients_match_long_series_at_every_angle():
    a, b, c = rotations.rotation_coefficients(_vectors(ANGLES))
    reference = np.array([[_long_series(t, k) for t in ANGLES] for k in (1, 2, 3)])
    # A few ulp: the direct formula for c loses ~6 eps / t^2 ~ 2.6e-15 relative just above
    # SERIES_ANGLE; 1e-14 leaves room and still catches a wrong series term (>= 1e-13).
    for got, want in zip((a, b, c), reference, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


def test_exp_map_matches_scipy():
    w = _vectors(ANGLES)
    expected = Rotation.from_rotvec(w).as_matrix()
    # Both are rounding-accurate orthogonal matrices: entries agree to a few ulp of 1.
    np.testing.assert_allclose(rotations.exp_map(w), expected, rtol=0, atol=2e-15)


def test_left_jacobian_is_the_integral_of_the_exponential():
    """R~(w) = integral_0^1 exp(s [w]) ds (Gauss-Legendre, 24 points: exact to 1e-16)."""
    w = _vectors(ANGLES[::10])
    nodes, weights = np.polynomial.legendre.leggauss(24)
    s = 0.5 * (nodes + 1.0)
    quadrature = sum(0.5 * weight * rotations.exp_map(w * si) for si, weight in zip(
        s, weights, strict=True))
    np.testing.assert_allclose(rotations.left_jacobian(w), quadrature, rtol=0, atol=1e-14)
    # and the identity the warp relies on: R~(w) [w]x = exp([w]) - I (rigid motion exact).
    np.testing.assert_allclose(rotations.left_jacobian(w) @ rotations.skew(w),
                               rotations.exp_map(w) - np.eye(3), rtol=0, atol=1e-14)


def test_right_jacobian_is_the_derivative_of_the_exponential():
    w = _vectors(np.array([1e-6, 0.3, 1.0, 2.5]))
    delta = 1e-6 * RNG.normal(size=3)
    for wi in w:
        moved = rotations.exp_map(wi + delta)
        predicted = rotations.exp_map(wi) @ rotations.exp_map(
            rotations.right_jacobian(wi) @ delta)
        # First-order map: the error is O(|delta|^2) ~ 1e-12.
        np.testing.assert_allclose(moved, predicted, rtol=0, atol=1e-11)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-3, 0.4999, 0.5, 1.0, 3.0, np.pi - 1e-6,
                                   np.pi - 1e-10])
def test_log_inverts_exp(angle):
    w = _vectors(np.full(20, angle))
    recovered = rotations.log_map(rotations.exp_map(w))
    # Near pi the axis comes from the symmetric part: ~sqrt(eps) loss is not acceptable,
    # we require 1e-9 absolute even at pi - 1e-10.
    np.testing.assert_allclose(recovered, w, rtol=0, atol=1e-9 if angle > 3 else 1e-14)


def test_log_of_half_turn_has_angle_pi():
    w = np.array([[np.pi, 0, 0], [0, 0, -np.pi], [np.pi / np.sqrt(2), np.pi / np.sqrt(2), 0]])
    recovered = rotations.log_map(rotations.exp_map(w))
    np.testing.assert_allclose(np.linalg.norm(recovered, axis=1), np.pi, atol=1e-12)
    np.testing.assert_allclose(rotations.exp_map(recovered), rotations.exp_map(w), atol=1e-14)


def test_vector_forms_equal_matrix_forms():
    w = _vectors(ANGLES)
    v = RNG.normal(size=w.shape)
    np.testing.assert_allclose(rotations.rotate(w, v),
                               np.einsum("nij,nj->ni", rotations.exp_map(w), v), atol=1e-14)
    np.testing.assert_allclose(rotations.apply_left_jacobian(w, v),
                               np.einsum("nij,nj->ni", rotations.left_jacobian(w), v),
                               atol=1e-14)


def test_compose_matches_scipy():
    a, b = _vectors(np.full(10, 1.2)), _vectors(np.full(10, 0.7))
    expected = (Rotation.from_rotvec(a) * Rotation.from_rotvec(b)).as_rotvec()
    np.testing.assert_allclose(rotations.compose(a, b), expected, atol=1e-13)


def test_compose_is_the_product_of_the_matrices_at_every_angle():
    """From 0 through small angles (1e-12) to pi, a fixed turn times many (the stored
    rotations on a moving support): the rotation of the product of the two matrices, its
    angle in [0, pi]."""
    second = _vectors(ANGLES)
    for first in (np.zeros(3), np.array([1e-9, 0.0, 0.0]), np.array([0.3, -1.1, 0.5])):
        result = rotations.compose(first, second)
        product = rotations.exp_map(first) @ rotations.exp_map(second)
        np.testing.assert_allclose(rotations.exp_map(result), product, rtol=0, atol=2e-15)
        assert np.all(np.linalg.norm(result, axis=1) <= np.pi + 1e-15)
    # a product near a half turn, and one exactly the identity
    third = rotations.compose(np.array([0.0, 0.0, 1.6]), np.array([[0.0, 0.0, 1.5415926],
                                                                   [0.0, 0.0, -1.6]]))
    np.testing.assert_allclose(third, [[0.0, 0.0, 3.1415926], [0.0, 0.0, 0.0]], atol=1e-15)
