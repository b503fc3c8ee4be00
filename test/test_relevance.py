"""Relevance functions: closed forms, the piecewise rule, and finite values and gradients far away."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rcs_planner.core.relevance import RELEVANCE, check_relevance, relevance, relevance_numpy

Z = np.array([-800.0, -30.0, -3.0, -1.0, -0.5, -0.1, 0.0])

CLOSED = {
    "logistic_derivative": lambda z: np.exp(z) / (1 + np.exp(z)) ** 2,
    "gaussian": lambda z: np.exp(-(z**2)),
    "hat": lambda z: np.maximum(0.0, 1.0 - np.abs(z)),
    "logistic": lambda z: np.exp(z) / (1 + np.exp(z)),
    "cauchy": lambda z: 1.0 / (1.0 + z**2),
    "inverse_square": lambda z: 1.0 / (1.0 + np.abs(z)) ** 2,
}


@pytest.mark.parametrize("name", sorted(RELEVANCE))
def test_closed_forms_and_piecewise_rule(name):
    assert set(CLOSED) == set(RELEVANCE)
    with np.errstate(over="ignore", invalid="ignore"):
        expected = np.nan_to_num(CLOSED[name](Z))
    assert np.allclose(relevance_numpy(name, Z), expected, rtol=1e-12, atol=1e-300)
    # violated constraints (z > 0) take the value at 0
    at0 = relevance_numpy(name, [0.0])[0]
    assert np.allclose(relevance_numpy(name, [0.01, 0.7, 5.0, 1e4]), at0)


@pytest.mark.parametrize("name", sorted(RELEVANCE))
def test_gradient_finite_everywhere(name):
    z = ca.SX.sym("z")
    grad = ca.Function("g", [z], [ca.gradient(relevance(name, z), z)])
    values = np.array([float(grad(v)) for v in (-1e4, -800.0, -50.0, -1.0, -1e-9, 0.0, 3.0, 1e4)])
    assert np.all(np.isfinite(values))
    # away from the kinks, the gradient equals a central finite difference
    for v in (-2.0, -0.3):
        h = 1e-6
        fd = (relevance_numpy(name, [v + h])[0] - relevance_numpy(name, [v - h])[0]) / (2 * h)
        assert float(grad(v)) == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_logistic_derivative_peak_is_a_quarter():
    z = np.linspace(-10, 0, 1001)
    assert relevance_numpy("logistic_derivative", z).max() == pytest.approx(0.25)


def test_unknown_name():
    with pytest.raises(ValueError, match="unknown relevance function 'sigmoid'"):
        check_relevance("sigmoid")
