from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation import (
    budget,
    coverage_factor,
    implicit_jacobian,
    independent_readings,
    numerical_tolerance,
    propagate_covariance,
    standard_from_resolution,
    welch_satterthwaite,
    worst_case,
)


def test_resolution_readings() -> None:
    assert standard_from_resolution(3.0, "rectangular") == pytest.approx(3 / np.sqrt(3))
    assert standard_from_resolution(3.0, "quantization") == pytest.approx(3 / np.sqrt(12))
    assert standard_from_resolution(3.0, "normal") == 3.0
    with pytest.raises(InvalidInput, match="distribution"):
        standard_from_resolution(1.0, "triangular")


def test_budget_rows_sum_to_the_totals() -> None:
    rng = np.random.default_rng(0)
    j = rng.normal(size=(3, 5))
    a = rng.normal(size=(5, 5))
    cov = a @ a.T
    delta = rng.uniform(0.1, 1.0, 5)
    b = budget(j, cov, delta)
    np.testing.assert_allclose(b.worst_case.sum(axis=1), worst_case(j, delta))
    np.testing.assert_allclose(b.variance_share.sum(axis=1), 1.0)
    np.testing.assert_allclose(b.standard, np.abs(j) * np.sqrt(np.diag(cov)))


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 100.0))
def test_errors_scale_linearly_with_resolutions(scale: float) -> None:
    rng = np.random.default_rng(1)
    j = rng.normal(size=(2, 4))
    delta = np.array([1.0, 2.0, 0.5, 3.0])
    blk1 = independent_readings(
        "abcd", ["mm"] * 4, ["length"] * 4, np.zeros(4), delta, ["rectangular"] * 4
    )
    blk2 = independent_readings(
        "abcd", ["mm"] * 4, ["length"] * 4, np.zeros(4), delta * scale, ["rectangular"] * 4
    )
    np.testing.assert_allclose(worst_case(j, blk2.half_widths), scale * worst_case(j, delta))
    np.testing.assert_allclose(
        propagate_covariance(j, blk2.covariance),
        scale**2 * propagate_covariance(j, blk1.covariance),
        rtol=1e-12,
    )


def test_coverage_factor() -> None:
    assert coverage_factor(0.95) == pytest.approx(1.959964, abs=1e-6)
    with pytest.raises(InvalidInput, match="coverage"):
        coverage_factor(1.0)


def test_numerical_tolerance_jcgm101() -> None:
    assert numerical_tolerance(0.028, 2) == pytest.approx(0.0005)  # JCGM 101 7.9.2: 28 x 10^-3
    assert numerical_tolerance(0.0101, 2) == pytest.approx(0.0005)
    assert numerical_tolerance(0.236, 2) == pytest.approx(0.005)
    assert numerical_tolerance(0.236, 1) == pytest.approx(0.05)


def test_implicit_jacobian_square_is_the_inverse() -> None:
    rng = np.random.default_rng(2)
    h = rng.normal(size=(3, 3))
    hb = rng.normal(size=(3, 2))
    w = np.diag(rng.uniform(1, 1e6, 3))
    du_dm, du_db = implicit_jacobian(h, hb, w)
    np.testing.assert_allclose(du_dm, np.linalg.inv(h), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(du_db, -np.linalg.inv(h) @ hb, rtol=1e-9, atol=1e-12)


def test_implicit_jacobian_redundant_is_weighted_least_squares() -> None:
    rng = np.random.default_rng(3)
    h = rng.normal(size=(6, 3))
    w = np.diag(rng.uniform(0.5, 5.0, 6))
    du_dm, _ = implicit_jacobian(h, np.zeros((6, 0)), w)
    np.testing.assert_allclose(du_dm, np.linalg.solve(h.T @ w @ h, h.T @ w), rtol=1e-9)


def test_welch_satterthwaite_and_the_t_coverage_factor() -> None:
    """GUM G.4: two equal parts, one from 5 readings (nu 4), one type B: u_c^2 = 2 and
    nu_eff = 2^2 / (1 / 4) = 16, whose 95 % factor is t_0.975(16) = 2.120 (GUM Table G.2).
    A fractional nu_eff is truncated; every part type B leaves the normal factor."""
    nu = welch_satterthwaite(
        np.array([np.sqrt(2.0)]), np.array([[1.0, 1.0]]), np.array([4, np.inf])
    )
    assert nu[0] == pytest.approx(16.0)
    assert coverage_factor(0.95, nu[0]) == pytest.approx(2.120, abs=5e-4)
    assert coverage_factor(0.95, 16.9) == coverage_factor(0.95, 16.0)
    assert welch_satterthwaite(np.ones(2), np.ones((2, 3)), np.full(3, np.inf)).tolist() == [
        np.inf,
        np.inf,
    ]
    assert coverage_factor(0.95) == pytest.approx(1.959964, abs=1e-6)
    assert coverage_factor(0.95, np.inf) == coverage_factor(0.95)
