"""Quintic guiding path: boundary conditions, straight continuation, closed form, guards."""

import numpy as np
import pytest

from hpamoec.control import (
    MAX_START_HEADING,
    path_curvature_terms,
    path_point,
    path_points,
    quintic_coefficients,
)


def _random_paths(rng, b=200):
    y0 = rng.uniform(-2.0, 10.0, b)
    psi0 = rng.uniform(-0.5, 0.5, b)
    l = rng.uniform(5.0, 150.0, b)
    y_end = y0 + rng.choice([-4.0, 0.0, 4.0], b) + rng.uniform(-1.0, 1.0, b)
    return y0, psi0, l, y_end


def test_six_boundary_conditions_random():
    rng = np.random.default_rng(0)
    y0, psi0, l, y_end = _random_paths(rng)
    c = quintic_coefficients(y0, psi0, l, y_end)
    assert c.shape == (200, 6)
    # At the start: position, slope tan(psi0), zero curvature.
    y, slope, heading = path_point(c, l, y_end, np.zeros_like(l))
    d2, _ = path_curvature_terms(c, np.zeros_like(l))
    np.testing.assert_allclose(y, y0, atol=1e-9, rtol=0)
    np.testing.assert_allclose(slope, np.tan(psi0), atol=1e-9, rtol=0)
    np.testing.assert_allclose(heading, psi0, atol=1e-9, rtol=0)
    np.testing.assert_allclose(d2, 0.0, atol=1e-9, rtol=0)
    # At the end (evaluate the polynomial itself, l is inside [0, l]): y_end, slope 0, zero curvature.
    y, slope, _ = path_point(c, l, y_end, l)
    d2, _ = path_curvature_terms(c, l)
    np.testing.assert_allclose(y, y_end, atol=1e-9, rtol=0)
    np.testing.assert_allclose(slope, 0.0, atol=1e-9, rtol=0)
    np.testing.assert_allclose(d2, 0.0, atol=1e-9, rtol=0)


def test_closed_form_matches_linear_solve():
    rng = np.random.default_rng(1)
    y0, psi0, l, y_end = _random_paths(rng, b=20)
    c = quintic_coefficients(y0, psi0, l, y_end)
    for i in range(20):
        L = l[i]
        a = np.array(
            [
                [1, 0, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                [0, 0, 2, 0, 0, 0],
                [1, L, L**2, L**3, L**4, L**5],
                [0, 1, 2 * L, 3 * L**2, 4 * L**3, 5 * L**4],
                [0, 0, 2, 6 * L, 12 * L**2, 20 * L**3],
            ]
        )
        rhs = np.array([y0[i], np.tan(psi0[i]), 0, y_end[i], 0, 0])
        np.testing.assert_allclose(c[i], np.linalg.solve(a, rhs), rtol=1e-8, atol=1e-14)


def test_standard_10_15_6_profile_from_rest():
    # psi0 = 0: y = y0 + D (10 u^3 - 15 u^4 + 6 u^5), u = s / l; at u = 1/2 exactly halfway.
    c = quintic_coefficients(0.0, 0.0, 40.0, 4.0)
    y, slope, _ = path_point(c, 40.0, 4.0, 20.0)
    assert y == pytest.approx(2.0, abs=1e-12)
    assert slope == pytest.approx(4.0 * 30 * (1 / 16) / 40.0, abs=1e-12)  # D * 30 u^2 (1-u)^2 / l


def test_straight_continuation_and_start_tangent():
    y0, psi0, l, y_end = np.array([1.0, 5.0]), np.array([0.1, -0.2]), np.array([30.0, 60.0]), np.array([4.0, 0.0])
    c = quintic_coefficients(y0, psi0, l, y_end)
    s = np.stack([l + 0.001, l + 500.0], axis=1)  # [B, K]
    y, slope, heading = path_point(c, l, y_end, s)
    assert y.shape == (2, 2)
    np.testing.assert_array_equal(y, np.repeat(y_end[:, None], 2, axis=1))
    np.testing.assert_array_equal(slope, 0.0)
    np.testing.assert_array_equal(heading, 0.0)
    # Behind the start: the start tangent.
    y, slope, _ = path_point(c, l, y_end, np.array([-3.0, -3.0]))
    np.testing.assert_allclose(y, y0 - 3.0 * np.tan(psi0), atol=1e-12)
    np.testing.assert_allclose(slope, np.tan(psi0), atol=1e-12)


def test_path_is_continuous_at_the_end_point():
    c = quintic_coefficients(0.0, 0.2, 50.0, -4.0)
    eps = 1e-6
    y_in, s_in, _ = path_point(c, 50.0, -4.0, 50.0 - eps)
    y_out, s_out, _ = path_point(c, 50.0, -4.0, 50.0 + eps)
    assert abs(y_in - y_out) < 1e-9 and abs(s_in - s_out) < 1e-6


def test_path_points_shapes_and_ends():
    c = quintic_coefficients(np.array([0.0, 4.0]), 0.0, np.array([40.0, 80.0]), np.array([4.0, 0.0]))
    x, y = path_points(np.array([100.0, 5.0]), c, np.array([40.0, 80.0]), np.array([4.0, 0.0]), num=30, extend=10.0)
    assert x.shape == y.shape == (2, 30)
    np.testing.assert_allclose(x[:, 0], [100.0, 5.0])
    np.testing.assert_allclose(x[:, -1], [150.0, 95.0])
    np.testing.assert_allclose(y[:, 0], [0.0, 4.0])
    np.testing.assert_allclose(y[:, -1], [4.0, 0.0])
    assert np.all(np.diff(y[0]) >= -1e-12)  # monotone for a start parallel to the lane


def test_single_road_shapes():
    c = quintic_coefficients(0.0, 0.0, 40.0, 4.0)
    assert c.shape == (6,)
    y, slope, heading = path_point(c, 40.0, 4.0, np.linspace(0, 60, 7))
    assert y.shape == slope.shape == heading.shape == (7,)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_length_must_be_positive(bad):
    with pytest.raises(ValueError, match="path length l"):
        quintic_coefficients(np.zeros(3), np.zeros(3), np.array([10.0, bad, 10.0]), np.zeros(3))


def test_large_start_heading_is_clipped_and_wrapped():
    c = quintic_coefficients([0.0, 0.0, 0.0], [np.pi / 2, -3.0, 2 * np.pi + 0.1], 50.0, 4.0)
    assert np.all(np.isfinite(c))
    np.testing.assert_allclose(c[:, 1], [np.tan(MAX_START_HEADING), -np.tan(MAX_START_HEADING), np.tan(0.1)])
    with pytest.raises(ValueError, match="max_start_heading"):
        quintic_coefficients(0.0, 0.0, 10.0, 0.0, max_start_heading=np.pi / 2)


def test_bad_coeffs_shape():
    with pytest.raises(ValueError, match="last axis of 6"):
        path_point(np.zeros((3, 5)), np.ones(3), np.zeros(3), np.zeros(3))
