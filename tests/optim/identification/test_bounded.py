"""Identification with tolerances (bounds) and a prior: each Gauss-Newton step a QP."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from caldoe.optim.identification import identify
from caldoe.optim.identification.identify import bounded_step, column_scales
from tests.optim.identification.conftest import thesis_model

RNG = np.random.default_rng(0)
JOINTS = RNG.uniform(-np.pi, np.pi, (30, 6))


@pytest.fixture(scope="module")
def measured(pair):  # type: ignore[no-untyped-def]
    model = thesis_model()
    truth = model.nominal + np.linspace(-1.0, 1.0, len(model.identify))
    pts = model.positions(JOINTS, truth)
    cov = pair.covariances(pts)
    noisy = pts + np.random.default_rng(1).normal(size=pts.shape) * 0.05
    return model, noisy, cov


def test_bounds_that_do_not_bind_give_todays_answer(measured) -> None:  # type: ignore[no-untyped-def]
    model, pts, cov = measured
    plain = identify(model, JOINTS, pts, cov)
    k = len(model.identify)
    wide = np.column_stack([model.nominal - 50.0, model.nominal + 50.0])  # finite: the QP runs
    boxed = identify(model, JOINTS, pts, cov, bounds=wide)
    assert boxed.active_bounds == ()
    assert np.max(np.abs(boxed.estimates - plain.estimates)) < 1e-9
    assert np.allclose(boxed.covariance, plain.covariance, rtol=1e-9, atol=1e-15)
    assert k == len(boxed.estimates)


def test_an_active_bound_holds_the_parameter_and_kkt_holds(measured) -> None:  # type: ignore[no-untyped-def]
    model, pts, cov = measured
    plain = identify(model, JOINTS, pts, cov)
    k = len(model.identify)
    i = int(np.argmax(np.abs(plain.estimates - model.nominal)))  # the one that moves most
    bounds = np.tile([-np.inf, np.inf], (k, 1))
    bounds[i] = [model.nominal[i] - 0.2, model.nominal[i] + 0.2]
    r = identify(model, JOINTS, pts, cov, bounds=bounds)
    name = model.identify[i]
    assert r.active_bounds == (name,) and r.std[i] == 0.0
    assert r.estimates[i] == pytest.approx(
        bounds[i][0] if plain.estimates[i] < model.nominal[i] else bounds[i][1], abs=1e-12
    )
    # KKT at the answer: the gradient of the weighted residual sum of squares vanishes in
    # the free parameters and pushes the held one outwards, against its bound
    from caldoe.optim.identification.identify import whitener

    winv = whitener(cov, len(JOINTS))
    res = winv @ (model.positions(JOINTS, r.estimates).reshape(-1) - pts.reshape(-1))
    jw = winv @ model.jacobians(JOINTS, r.estimates).reshape(3 * len(JOINTS), -1)
    grad = jw.T @ res
    free = [j for j in range(k) if j != i]
    scale = np.abs(jw).max() * np.abs(res).max()
    assert np.max(np.abs(grad[free])) < 1e-8 * scale
    toward = np.sign(plain.estimates[i] - r.estimates[i])
    assert -grad[i] * toward > 0  # the bound stops a descent direction


def test_the_qp_step_equals_a_dense_reference() -> None:
    rng = np.random.default_rng(5)
    jw = rng.normal(size=(40, 6)) * [1, 10, 1, 1000, 1, 1]
    r = rng.normal(size=40)
    theta = rng.normal(size=6)
    lo = theta - np.array([0.1, 0.01, np.inf, 1e-4, 0.5, np.inf])
    hi = theta + np.array([0.1, 0.01, np.inf, 1e-4, 0.5, 0.02])
    prior = np.diag([0.0, 1.0, 0.0, 0.0, 4.0, 0.0])
    mean = theta + 0.3
    scale = np.array([1.0, 1.0, 1.0, 1000.0, 1.0, 1.0])
    step, active = bounded_step(jw, r, theta, lo, hi, prior, mean, scale)
    d = cp.Variable(6)
    objective = 0.5 * cp.sum_squares(jw @ d + r) + 0.5 * cp.quad_form(theta + d - mean, prior)
    cons = [theta[j] + d[j] >= lo[j] for j in range(6) if np.isfinite(lo[j])]
    cons += [theta[j] + d[j] <= hi[j] for j in range(6) if np.isfinite(hi[j])]
    cp.Problem(cp.Minimize(objective), cons).solve(solver="CLARABEL")
    assert np.allclose(step, d.value, atol=1e-6 * np.abs(d.value).max())
    assert active.any()


def test_a_prior_regularizes_and_a_vague_one_changes_nothing(measured) -> None:  # type: ignore[no-untyped-def]
    model, pts, cov = measured
    plain = identify(model, JOINTS, pts, cov)
    k = len(model.identify)
    vague = identify(model, JOINTS, pts, cov, prior_covariance=np.eye(k) * 1e12)
    assert np.max(np.abs(vague.estimates - plain.estimates)) < 1e-6
    tight = identify(model, JOINTS, pts, cov, prior_covariance=np.eye(k) * 1e-8)
    assert np.max(np.abs(tight.estimates - model.nominal)) < 1e-3
    assert np.all(tight.std < plain.std)
    assert column_scales(model.identify).shape == (k,)
