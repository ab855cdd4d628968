"""Variable-step BDF weights and the Milne error-estimate factor."""

import numpy as np
import pytest

from feseg.stepping.timestepping import bdf_weights, lagrange_weights, milne_factor, next_step


def test_constant_step_weights_are_the_classical_bdf():
    k = 0.3
    np.testing.assert_allclose(bdf_weights(1.0, [1.0 - k]), [1 / k, -1 / k])
    np.testing.assert_allclose(bdf_weights(1.0, [1.0 - k, 1.0 - 2 * k]),
                               np.array([1.5, -2.0, 0.5]) / k)


def test_variable_step_bdf2_is_exact_for_quadratics():
    t_new, hist = 2.0, [1.7, 0.9]
    w = bdf_weights(t_new, hist)
    u = lambda t: 3 * t**2 - t + 2
    assert w @ np.array([u(t_new), *map(u, hist)]) == pytest.approx(6 * t_new - 1, rel=1e-12)


def test_milne_factor_matches_the_constant_step_values():
    """BE with a linear predictor: 1/3; BDF2 with a quadratic predictor: (2/9)/(2/9 + 1) = 2/11."""
    assert milne_factor(1.0, [0.9, 0.8]) == pytest.approx(1 / 3, rel=1e-12)
    assert milne_factor(1.0, [0.9, 0.8, 0.7]) == pytest.approx(2 / 11, rel=1e-12)


def test_extrapolation_and_controller():
    np.testing.assert_allclose(lagrange_weights([0.0, 1.0], 2.0), [-1.0, 2.0])
    assert next_step(1.0, 1.0, 2) == pytest.approx(0.9)
    assert next_step(1.0, 1e-12, 2) == 2.0 and next_step(1.0, 1e6, 2) == 0.2
