"""Triangulation (A.2, B.3) and chaining the pre-calibration into it."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, linearize, setup_vector, structure
from caldoe.optim.chain import given
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.propagation import stack
from caldoe.optim.studies import POINT, PRECALIBRATION

PRE = {"L": 1610, "R": 1850, "r1": 900, "X1": 100, "Y1": 1500, "Y2": 1500}
TARGET = {"X": 800, "Y": 1500, "Z": 300}
NAMES, UNITS = ["L", "gamma1", "gamma2"], ["mm", "deg", "deg"]


def _baseline(L: float = 1610.0, g1: float = -1.489, g2: float = 1.356):  # type: ignore[no-untyped-def]
    cov = [[0.01, 0.0, 0.0], [0.0, 4.6e-5, 0.0], [0.0, 0.0, 4.7e-5]]
    return given(NAMES, UNITS, [L, g1, g2], cov)


def _random_targets(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    L = rng.uniform(500, 3000, n)
    u = np.stack(
        [rng.uniform(-1000, 4000, n), rng.uniform(100, 4000, n), rng.uniform(-1500, 1500, n)],
        axis=1,
    )
    b = np.stack([L, rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)], axis=1)
    return u, b


def test_round_trip_both_estimators_1000_targets() -> None:
    built = structure(POINT, Instrument())
    u, b = _random_targets(1000, 0)
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0]
    np.testing.assert_allclose(q, u, rtol=1e-9, atol=1e-9 * np.abs(u).max())
    start = u + np.random.default_rng(1).uniform(-50, 50, u.shape)
    w = np.diag(1 / np.full(3, 1.5e-5) ** 2)
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    np.testing.assert_allclose(res.u, u, rtol=1e-9, atol=1e-9 * np.abs(u).max())


def test_sensitivities_match_central_differences_and_agree() -> None:
    inst = Instrument()
    built = structure(POINT, inst)
    src = _baseline()
    s = setup_vector(POINT, TARGET)
    cf = linearize(built, s, inst, src, "closed_form")
    ls = linearize(built, s, inst, src, "least_squares")
    # round-off relative to the matrix: its entries reach 2e3 (mm/rad), so an entry that is
    # 0 by geometry comes out of least squares as ~1e-12 on some BLAS kernels
    scale = float(np.abs(cf.jacobian).max())
    np.testing.assert_allclose(ls.jacobian, cf.jacobian, rtol=1e-9, atol=1e-15 * scale)
    x0 = np.concatenate([src.values, cf.own.values])  # (b, m)
    h = np.full(6, 1e-6)
    rows = np.vstack([x0 + np.diag(h), x0 - np.diag(h)])
    q = evaluate_rows(built.closed_form, rows[:, 3:], rows[:, :3])[0]
    fd = ((q[:6] - q[6:]) / (2 * h[:, None])).T
    scale = np.abs(cf.jacobian).max(axis=1, keepdims=True)
    np.testing.assert_allclose(cf.jacobian / scale, fd / scale, atol=1e-6)


def test_thesis_b3_partial_derivatives() -> None:
    """B.3: dX/dL = X / L and dY/dX-chain; the AD sensitivities obey them."""
    inst = Instrument()
    built = structure(POINT, inst)
    s = setup_vector(POINT, TARGET)
    cf = linearize(built, s, inst, _baseline(), "closed_form")
    assert cf.jacobian[0, 0] == pytest.approx(800 / 1610, rel=1e-12)
    assert cf.jacobian[1, 0] == pytest.approx(1500 / 1610, rel=1e-12)


def test_offsets_do_not_change_the_errors() -> None:
    a = analyze(POINT, setup=TARGET, inputs=_baseline(g1=0.0, g2=0.0))
    b = analyze(POINT, setup=TARGET, inputs=_baseline(g1=37.0, g2=-120.0))
    for ea, eb in zip(a.estimates, b.estimates):
        assert eb.value == pytest.approx(ea.value, rel=1e-12)
        assert eb.standard_uncertainty == pytest.approx(ea.standard_uncertainty, rel=1e-9)


def test_nested_precalibration_equals_its_covariance_given_directly() -> None:
    """First order, chaining the primitives or carrying the covariance is the same."""
    pre = analyze(PRECALIBRATION, setup=PRE)
    nested = analyze(POINT, setup=TARGET, inputs=pre.source)
    direct = analyze(
        POINT,
        setup=TARGET,
        inputs=given(NAMES, UNITS, [e.value for e in pre.estimates], pre.covariance),
    )
    np.testing.assert_allclose(nested.covariance, direct.covariance, rtol=1e-9, atol=1e-15)
    assert len(nested.observations) == 8 + 3
    assert nested.inputs_origin == "precalibration"


def test_shared_baseline_correlates_two_points() -> None:
    """Two targets measured with the same pre-calibration share its errors: the chain's
    cross-covariance J1 Sigma J2^T matches a joint Monte Carlo through the real estimators."""
    pre = analyze(PRECALIBRATION, setup=PRE)
    p1 = analyze(POINT, setup=TARGET, inputs=pre.source)
    p2 = analyze(POINT, setup={"X": -400, "Y": 2500, "Z": -200}, inputs=pre.source)
    n_pre = pre.source.n_primitives
    sigma_pre = stack(pre.source.blocks).covariance
    cross = p1.source.jacobian[:, :n_pre] @ sigma_pre @ p2.source.jacobian[:, :n_pre].T
    rng = np.random.default_rng(5)
    n = 100_000
    draws_pre = pre.source.blocks[0].sample(rng, n)
    own1 = p1.source.blocks[-1].sample(rng, n)
    own2 = p2.source.blocks[-1].sample(rng, n)
    q1 = p1.source.estimator(np.hstack([draws_pre, own1]))
    q2 = p2.source.estimator(np.hstack([draws_pre, own2]))
    emp = (q1 - q1.mean(0)).T @ (q2 - q2.mean(0)) / (n - 1)
    assert abs(cross[0, 0]) > 0.01  # mm^2: strongly correlated through L and the gammas
    np.testing.assert_allclose(emp, cross, atol=0.03 * np.abs(cross).max())


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_monte_carlo_end_to_end_from_raw_readings(estimator: str) -> None:
    pre = analyze(PRECALIBRATION, setup=PRE, estimator=estimator)
    p = analyze(
        POINT, setup=TARGET, inputs=pre.source, estimator=estimator, monte_carlo=(100_000, 3)
    )
    assert p.monte_carlo is not None
    for name, ratio in p.monte_carlo.std_ratio.items():
        assert ratio == pytest.approx(1.0, abs=0.02), name
    assert p.monte_carlo.region_coverage is not None


def test_ellipsoids_are_reported() -> None:
    p = analyze(POINT, setup=TARGET, inputs=_baseline(), coverage=0.9)
    assert p.ellipsoid is not None and p.zonotope_ellipsoid is not None
    assert p.ellipsoid.coverage == 0.9 and len(p.ellipsoid.radii) == 3
    assert list(p.ellipsoid.radii) == sorted(p.ellipsoid.radii, reverse=True)
    axes = np.array(p.ellipsoid.axes)
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    # the ellipsoid's principal variances are the covariance's eigenvalues
    lam = np.sort(np.linalg.eigvalsh(np.array(p.covariance)))[::-1]
    np.testing.assert_allclose(
        np.array(p.ellipsoid.radii) ** 2 / p.ellipsoid.quantile, lam, rtol=1e-9
    )


def test_target_behind_the_baseline_is_refused() -> None:
    with pytest.raises(InvalidInput) as info:
        analyze(POINT, setup={"X": 800, "Y": -20, "Z": 0}, inputs=_baseline())
    assert info.value.field == "setup.Y"


def test_inputs_are_required_and_checked() -> None:
    with pytest.raises(InvalidInput, match="baseline"):
        analyze(POINT, setup=TARGET)
    with pytest.raises(InvalidInput) as info:
        given(NAMES, UNITS, [1610, 0, 0], [[1, 2, 0], [2, 1, 0], [0, 0, 1]])
    assert info.value.field == "baseline.covariance"
    with pytest.raises(InvalidInput) as info:
        analyze(POINT, setup=TARGET, inputs=_baseline(L=-5.0))
    assert info.value.field == "baseline.L"
