"""joint_orientation (thesis 4.3.1, 5.3.1, B.4): round trips, derivatives, Monte Carlo,
the thesis's trend, the design, and the misalignment terms of 4.3.10-4.3.11."""

from __future__ import annotations

import itertools
import math

import casadi as ca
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
from caldoe.optim.design import DesignSettings, Objective, optimize
from caldoe.optim.design.optimize import design_problem
from caldoe.optim.design.problem import feasible_minimum
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import JOINT_ORIENTATION, PRECALIBRATION
from caldoe.optim.studies.joint_orientation import misalignment_terms, positions

DEG = math.pi / 180
B0 = np.array([1609.9, -1.489 * DEG, 1.356 * DEG])


def _random_geometries(built, n_pos: int, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Unknown vectors (theta_x, theta_y, theta_z, centre, R_p, phi_1..phi_n) of random
    valid set-ups, with misalignments of the size Fig. 5.10 measured (up to 1.2 deg)."""
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < count:
        tx, ty = rng.uniform(-1.2, 1.2, 2) * DEG
        tz = rng.uniform(-np.pi, np.pi)
        c = [rng.uniform(-1500, 3000), rng.uniform(2000, 4000), rng.uniform(-800, 800)]
        r = rng.uniform(150, 1200)
        start = rng.uniform(-np.pi, np.pi)
        phis = start + np.sort(rng.uniform(0, 2 * np.pi, n_pos))
        if np.min(np.diff(np.concatenate([phis, [phis[0] + 2 * np.pi]]))) < 0.3:
            continue
        s = np.array([r, *c, tx, ty, tz, *phis, *np.zeros(6 - n_pos)])
        dom = np.asarray(built.domain(s, B0).full()).ravel()
        if np.all(dom > 0):
            rows.append(np.asarray(built.truth(s, B0).full()).ravel())
    return np.array(rows), np.tile(B0, (count, 1))


def _close(got: np.ndarray, want: np.ndarray) -> None:
    """Within 1e-9 relative per column (angles: 1e-9 rad)."""
    scale = np.maximum(np.abs(want).max(axis=0), 1.0)
    assert np.all(np.abs(got - want) <= 1e-9 * scale), np.abs(got - want).max(axis=0)


@pytest.mark.parametrize(("axis", "n_pos"), [("z", 4), ("z", 3), ("x", 5), ("y", 6)])
def test_round_trip_both_estimators(axis: str, n_pos: int) -> None:
    built = structure(JOINT_ORIENTATION, Instrument(), {"positions": n_pos, "axis": axis})
    u, b = _random_geometries(built, n_pos, 300, seed=n_pos)
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0]
    _close(q, u[:, :7])
    start = u * (1 + np.random.default_rng(2).uniform(-0.01, 0.01, u.shape))
    w = np.diag(np.concatenate([np.full(3, 1 / 1.5e-5**2), [1 / 1e-4**2]] * n_pos))
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    _close(res.u, u)


def test_four_positions_at_right_angles_are_the_thesis_differences() -> None:
    """4.3.2: with P2, P3 and P1, P4 opposite, theta_z is the direction of P2 - P3 and the
    tilts follow from the Z differences; the closed form reduces to exactly that."""
    built = structure(JOINT_ORIENTATION, Instrument(), {"positions": 4})
    s = setup_vector(
        JOINT_ORIENTATION,
        resolve_setup(
            JOINT_ORIENTATION,
            {
                "theta_x": 0.8,
                "theta_y": -0.6,
                "theta_z": 12.0,
                "phi_1": -90,
                "phi_2": 0,
                "phi_3": 180,
                "phi_4": 90,
            },
        ),
    )
    u = np.asarray(built.truth(s, B0).full()).ravel()

    pts = [
        np.asarray(ca.evalf(p)).ravel()
        for p in positions(ca.DM(u), (("positions", 4), ("axis", "z")))
    ]
    p1, p2, p3, p4 = pts
    d, e = p2 - p3, p4 - p1
    theta_z = math.atan2(d[1], d[0])
    theta_y = math.atan2(-d[2], math.hypot(d[0], d[1]))
    theta_x = math.asin(e[2] / (np.linalg.norm(e) * math.cos(theta_y)))
    m = np.asarray(built.readings(s, B0).full()).ravel()
    q = np.asarray(built.closed_form(m, B0).full()).ravel()
    assert q[:3] == pytest.approx([theta_x, theta_y, theta_z], abs=1e-12)
    assert q[:3] == pytest.approx([0.8 * DEG, -0.6 * DEG, 12.0 * DEG], abs=1e-12)


def test_sensitivities_match_central_differences() -> None:
    inst = Instrument()
    built = structure(JOINT_ORIENTATION, inst, {"positions": 4})
    pre = analyze(PRECALIBRATION)
    s = setup_vector(
        JOINT_ORIENTATION,
        resolve_setup(JOINT_ORIENTATION, {"theta_x": 0.3, "theta_y": -0.2, "theta_z": 5.0}),
    )
    cf = linearize(built, s, inst, pre.source, "closed_form")
    m0 = cf.own.values
    b0 = pre.source.values
    x0 = np.concatenate([b0, m0])
    h = np.full(x0.size, 1e-6)
    h[0] = 1e-4  # L in mm
    rows = np.vstack([x0 + np.diag(h), x0 - np.diag(h)])
    q = evaluate_rows(built.closed_form, rows[:, 3:], rows[:, :3])[0]
    k = x0.size
    fd = ((q[:k] - q[k:]) / (2 * h[:, None])).T  # dq/d(b, m)
    jq_db, jq_dm = fd[:, :3], fd[:, 3:]
    scale = np.abs(jq_dm).max(axis=1, keepdims=True)
    np.testing.assert_allclose(cf.jacobian[:, -m0.size :] / scale, jq_dm / scale, atol=1e-6)
    # the baseline part: dq/db . db/d(primitives) against the chain's own product
    np.testing.assert_allclose(
        cf.jacobian[:, : pre.source.n_primitives],
        jq_db @ pre.source.jacobian,
        rtol=1e-5,
        atol=1e-9 * np.abs(cf.jacobian).max(),
    )


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_monte_carlo_agrees_with_first_order(estimator: str) -> None:
    """25,000 draws of every raw reading (ruler marks, baseline, circle, encoder) through
    the real estimators, pre-calibration included: four standard errors of the ratio of
    standard deviations, 4 / sqrt(2 N) = 0.018, leave 0.012 of the 0.03 for first order."""
    pre = analyze(PRECALIBRATION, estimator=estimator)
    a = analyze(
        JOINT_ORIENTATION,
        setup={"theta_x": 0.3, "theta_y": -0.2},
        inputs=pre.source,
        estimator=estimator,
        monte_carlo=(25_000, 4),
    )
    assert a.monte_carlo is not None
    for name, ratio in a.monte_carlo.std_ratio.items():
        assert ratio == pytest.approx(1.0, abs=0.03), name


def test_orientation_errors_fall_with_r_p_then_flatten() -> None:
    """Fig. 5.5-5.6's trend: larger R_p, smaller orientation errors, with diminishing
    returns (the baseline's own error is a floor)."""
    pre = analyze(PRECALIBRATION)
    radii = [100, 200, 400, 700, 1000, 1200]
    err = []
    for r in radii:
        a = analyze(JOINT_ORIENTATION, setup={"R_p": r}, inputs=pre.source)
        err.append(a.estimate("theta_x").worst_case + a.estimate("theta_y").worst_case)
    assert all(x > y for x, y in zip(err, err[1:]))
    gains = -np.diff(err)
    assert gains[0] > 5 * gains[-1]


def test_optimize_is_no_worse_than_a_grid_over_the_same_box() -> None:
    pre = analyze(PRECALIBRATION)
    bounds = {"R_p": (300, 1200), "X_c": (-1000, 1500), "Y_c": (1500, 3500)}
    free = ["R_p", "X_c", "Y_c"]
    weights = {"theta_x": 1, "theta_y": 1, "theta_z": 0}
    res = optimize(
        JOINT_ORIENTATION,
        inputs=pre.source,
        free=free,
        bounds=bounds,
        objective=Objective(weights=weights),
        settings=DesignSettings(starts=6),
    )
    assert res.status == "optimal"
    nlp, p, _, _ = design_problem(
        JOINT_ORIENTATION,
        analyze(JOINT_ORIENTATION, inputs=pre.source),
        instrument=Instrument(),
        inputs=pre.source,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(JOINT_ORIENTATION, None),
        weights=np.array([1.0, 1.0, 0, 0, 0, 0, 0]),
    )
    s0 = setup_vector(JOINT_ORIENTATION, resolve_setup(JOINT_ORIENTATION, None))
    axes = [np.linspace(*bounds[n], 12) for n in free]
    idx = [JOINT_ORIENTATION.setup_names.index(n) for n in free]
    grid = np.tile(s0, (12**3, 1))
    grid[:, idx] = np.array(list(itertools.product(*axes)))  # mm: internal units
    best, feasible = feasible_minimum(nlp, grid, p)
    assert feasible > 100
    assert res.objective_value <= best * (1 + 1e-6)


def test_misalignment_terms_of_4_3_10_and_4_3_11() -> None:
    t = misalignment_terms((0.010, 0.004, -0.003), (0.002, 0.001, 0.001))
    assert t["delta_alpha"] == pytest.approx(0.008)
    assert abs(t["delta_theta"]) == pytest.approx(math.hypot(0.003, 0.004))
    assert t["delta_theta"] < 0


def test_bad_options_name_the_field() -> None:
    with pytest.raises(InvalidInput) as e:
        analyze(JOINT_ORIENTATION, inputs=analyze(PRECALIBRATION).source, options={"positions": 2})
    assert e.value.field == "positions"
    with pytest.raises(InvalidInput) as e:
        analyze(
            JOINT_ORIENTATION,
            setup={"phi_1": 0, "phi_2": 0, "phi_3": 0, "phi_4": 0},
            inputs=analyze(PRECALIBRATION).source,
        )
    assert e.value.field == "setup"
