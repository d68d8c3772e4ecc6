"""joint_angle (thesis 4.4, 5.4, B.7): round trips, derivatives, Monte Carlo, the thesis's
trends and its optimum's order."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from caldoe.optim.analysis import (
    analyze,
    linearize,
    resolve_lab,
    resolve_setup,
    setup_vector,
    structure,
)
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.design.optimize import design_problem
from caldoe.optim.design.problem import feasible_minimum
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import JOINT_ANGLE, PRECALIBRATION

DEG = math.pi / 180
B0 = np.array([1609.9, -1.489 * DEG, 1.356 * DEG])


@pytest.fixture(scope="module")
def pre():  # type: ignore[no-untyped-def]
    return analyze(PRECALIBRATION)


@pytest.mark.parametrize("axis", ["z", "x", "y"])
def test_round_trip_both_estimators(axis: str) -> None:
    built = structure(JOINT_ANGLE, Instrument(), {"axis": axis})
    rng = np.random.default_rng(len(axis) + ord(axis))
    rows = []
    while len(rows) < 500:
        s = np.array(
            [
                rng.uniform(-1000, 2500),
                rng.uniform(2200, 4000),
                rng.uniform(-800, 800),
                rng.uniform(100, 1500),
                rng.uniform(-np.pi, np.pi),
            ]
        )
        if np.all(np.asarray(built.domain(s, B0).full()) > 0):
            rows.append(np.asarray(built.truth(s, B0).full()).ravel())
    u, b = np.array(rows), np.tile(B0, (500, 1))
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0]
    assert np.abs(q[:, 0] - u[:, 0]).max() < 1e-9 and np.abs(q[:, 1] / u[:, 1] - 1).max() < 1e-9
    w = np.diag(np.full(6, 1 / 1.5e-5**2))
    start = u * (1 + np.random.default_rng(1).uniform(-0.01, 0.01, u.shape))
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    assert np.abs(res.u - u).max(axis=0) == pytest.approx(np.zeros(5), abs=1e-9 * 4000)


def test_sensitivities_match_central_differences(pre) -> None:  # type: ignore[no-untyped-def]
    inst = Instrument()
    built = structure(JOINT_ANGLE, inst, {"axis": "z"})
    s = setup_vector(JOINT_ANGLE, resolve_setup(JOINT_ANGLE, None))
    cf = linearize(built, s, inst, pre.source, "closed_form")
    ls = linearize(built, s, inst, pre.source, "least_squares")
    np.testing.assert_allclose(ls.jacobian, cf.jacobian, atol=1e-9 * np.abs(cf.jacobian).max())
    x0 = np.concatenate([pre.source.values, cf.own.values])
    h = np.full(x0.size, 1e-7)
    h[0] = 1e-4
    rows = np.vstack([x0 + np.diag(h), x0 - np.diag(h)])
    q = evaluate_rows(built.closed_form, rows[:, 3:], rows[:, :3])[0]
    fd = ((q[: x0.size] - q[x0.size :]) / (2 * h[:, None])).T
    np.testing.assert_allclose(
        cf.jacobian[:, -6:], fd[:, 3:], rtol=1e-5, atol=1e-9 * np.abs(fd).max()
    )
    np.testing.assert_allclose(
        cf.jacobian[:, :-6],
        fd[:, :3] @ pre.source.jacobian,
        rtol=1e-5,
        atol=1e-9 * np.abs(cf.jacobian).max(),
    )


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_monte_carlo_agrees_with_first_order(estimator: str) -> None:
    pre = analyze(PRECALIBRATION, estimator=estimator)
    a = analyze(JOINT_ANGLE, inputs=pre.source, estimator=estimator, monte_carlo=(25_000, 7))
    assert a.monte_carlo is not None
    for name, ratio in a.monte_carlo.std_ratio.items():
        assert ratio == pytest.approx(1.0, abs=0.03), name


def test_error_falls_with_r_d_and_grows_with_y(pre) -> None:  # type: ignore[no-untyped-def]
    """Fig. 5.11: more R_d helps, quickly and then less; more Y hurts, monotonically."""
    by_rd = [
        analyze(JOINT_ANGLE, setup={"R_d": r}, inputs=pre.source).estimate("theta").worst_case
        for r in (100, 200, 400, 800, 1500)
    ]
    assert all(a > b for a, b in zip(by_rd, by_rd[1:]))
    assert by_rd[0] - by_rd[1] > 5 * (by_rd[3] - by_rd[4])
    by_y = [
        analyze(JOINT_ANGLE, setup={"Y_t": y}, inputs=pre.source).estimate("theta").worst_case
        for y in (1500, 2000, 3000, 4000)
    ]
    assert all(a < b for a, b in zip(by_y, by_y[1:]))


def test_optimum_beats_a_grid_and_is_of_the_thesis_order(pre) -> None:  # type: ignore[no-untyped-def]
    res = optimize(JOINT_ANGLE, inputs=pre.source, settings=DesignSettings(starts=8))
    assert res.status == "optimal"
    nlp, p, _, _ = design_problem(
        JOINT_ANGLE,
        analyze(JOINT_ANGLE, inputs=pre.source),
        instrument=Instrument(),
        inputs=pre.source,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(JOINT_ANGLE, None),
        weights=np.array([1.0, 0.0]),
    )
    axes = [np.linspace(*v.bounds, 9) for v in JOINT_ANGLE.setup[:4]]
    grid = np.array([[*g, 30 * DEG] for g in itertools.product(*axes)])
    best, feasible = feasible_minimum(nlp, grid, p)
    assert feasible > 100
    assert res.objective_value <= best * (1 + 1e-6)
    # 5.4.1: "the minimum error attainable ... is 0.015 deg"
    best = res.analysis.estimate("theta").worst_case
    assert 0.005 < best < 0.045
