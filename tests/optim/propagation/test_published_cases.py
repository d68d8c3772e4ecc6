"""Published metrology cases reproduced through the core's generic routines."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.propagation import (
    correlated_quantities,
    correlation,
    estimator_jacobian,
    monte_carlo,
    propagate_covariance,
    standard_uncertainty,
)


def _model(expr_fn):  # type: ignore[no-untyped-def]
    x = ca.SX.sym("x", 3 if expr_fn.__name__ == "impedance" else 2)
    q = expr_fn(x)
    b = ca.SX.sym("b", 0)
    jac = ca.Function("j", [x, b], [ca.densify(ca.jacobian(q, x)), ca.densify(ca.jacobian(q, b))])
    return ca.Function("q", [x], [q]), jac


def impedance(x):  # type: ignore[no-untyped-def]
    v, i, phi = x[0], x[1], x[2]
    return ca.vertcat(v / i * ca.cos(phi), v / i * ca.sin(phi), v / i)


def test_gum_h2_resistance_reactance_impedance() -> None:
    """JCGM 100 H.2: five simultaneous observations of V, I, phi (Table H.2) give correlated
    means (H.2.2); propagation gives R, X, Z of Table H.4 (approach 2)."""
    obs = np.array(
        [
            [5.007, 4.994, 5.005, 4.990, 4.999],  # V
            [19.663e-3, 19.639e-3, 19.640e-3, 19.685e-3, 19.678e-3],  # A
            [1.0456, 1.0438, 1.0468, 1.0428, 1.0433],  # rad
        ]
    )
    mean = obs.mean(axis=1)
    cov_in = np.cov(obs) / obs.shape[1]  # covariance of the means
    np.testing.assert_allclose(
        correlation(cov_in)[[0, 0, 1], [1, 2, 2]], [-0.36, 0.86, -0.65], atol=0.006
    )  # Table H.3
    f, jac = _model(impedance)
    jm, _ = estimator_jacobian(jac, mean, np.zeros(0))
    q = np.asarray(f(mean).full()).ravel()
    cov = propagate_covariance(jm, cov_in)
    np.testing.assert_allclose(q, [127.732, 219.847, 254.260], atol=6e-4)
    np.testing.assert_allclose(standard_uncertainty(cov), [0.071, 0.295, 0.236], atol=1e-3)
    rq = correlation(cov)
    assert rq[0, 1] == pytest.approx(-0.588, abs=6e-4)
    assert rq[0, 2] == pytest.approx(-0.485, abs=6e-4)
    assert rq[1, 2] == pytest.approx(0.993, abs=6e-4)


def polar(x):  # type: ignore[no-untyped-def]
    return ca.vertcat(ca.sqrt(x[0] ** 2 + x[1] ** 2), ca.atan2(x[1], x[0]))


def _polar_rows(x: np.ndarray) -> np.ndarray:
    return np.stack([np.hypot(x[:, 0], x[:, 1]), np.arctan2(x[:, 1], x[:, 0])], axis=1)


def test_jcgm102_9_3_magnitude_and_phase_near_the_origin() -> None:
    """JCGM 102 9.3: x = (0.001, 0), u = 0.010 each.  First order gives u(phase) = 10 rad;
    the Monte Carlo check must flag the linearisation as inadequate."""
    x0 = np.array([0.001, 0.0])
    cov_in = np.diag([0.01**2, 0.01**2])
    _, jac = _model(polar)
    jm, _ = estimator_jacobian(jac, x0, np.zeros(0))
    cov = propagate_covariance(jm, cov_in)
    np.testing.assert_allclose(standard_uncertainty(cov), [0.010, 10.0], rtol=1e-9)
    block = correlated_quantities(["X1", "X2"], ["1", "1"], x0, cov_in)
    res = monte_carlo(
        _polar_rows,
        [block],
        estimate=np.array([0.001, 0.0]),
        covariance=cov,
        samples=100_000,
        seed=0,
        probability=0.95,
        angular=[False, True],
    )
    assert not res.adequate.any()
    assert res.mean[0] == pytest.approx(0.0125, abs=0.0005)  # Rayleigh-like magnitude
    assert res.std[1] == pytest.approx(math.pi / math.sqrt(3), rel=0.05)  # phase ~ uniform


def test_monte_carlo_of_a_linear_model_agrees_with_first_order() -> None:
    a = np.array([[2.0, -1.0, 0.5], [0.0, 3.0, 1.0]])
    block = correlated_quantities(["a", "b", "c"], ["1"] * 3, np.zeros(3), np.diag([1.0, 4.0, 9.0]))
    cov = propagate_covariance(a, block.covariance)
    res = monte_carlo(
        lambda x: x @ a.T,
        [block],
        estimate=np.zeros(2),
        covariance=cov,
        samples=200_000,
        seed=3,
        probability=0.95,
        region=[0, 1],
    )
    assert res.adequate.all()
    assert res.interval_validated.all()
    np.testing.assert_allclose(res.std_ratio, 1.0, atol=0.01)
    assert res.region_coverage == pytest.approx(0.95, abs=0.003)
