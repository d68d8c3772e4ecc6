"""joint_stiffness (thesis 4.5, 5.5): K = N L cos(theta_i) / theta_n end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, linearize, resolve_setup, setup_vector, structure
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import JOINT_STIFFNESS, PRECALIBRATION
from caldoe.optim.studies.joint_stiffness import PUMA_JOINT4_STIFFNESS

DEG = math.pi / 180
B0 = np.array([1609.9, -1.489 * DEG, 1.356 * DEG])
K_UNIT = 1000.0 / DEG  # N*mm/rad per N*m/deg


@pytest.mark.parametrize("axis", ["y", "z"])
def test_round_trip_both_estimators(axis: str) -> None:
    built = structure(JOINT_STIFFNESS, Instrument(), {"axis": axis})
    rng = np.random.default_rng(3)
    rows = []
    while len(rows) < 300:
        setup = {
            "load_N": rng.uniform(20, 1000),
            "L_j": rng.uniform(100, 1500),
            "theta_i": rng.uniform(-60, 60),
            "X_t": rng.uniform(-500, 2000),
            "Y_t": rng.uniform(2000, 4000),
            "Z_t": rng.uniform(-500, 500),
            "R_d": rng.uniform(200, 1500),
            "K": rng.uniform(200, 20000),
        }
        s = setup_vector(JOINT_STIFFNESS, resolve_setup(JOINT_STIFFNESS, setup))
        if np.all(np.asarray(built.domain(s, B0).full()) > 0):
            rows.append(np.asarray(built.truth(s, B0).full()).ravel())
    u, b = np.array(rows), np.tile(B0, (len(rows), 1))
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0][:, 0]
    assert np.abs(q / u[:, 0] - 1).max() < 1e-8  # a difference of two angles: 1e-8 relative
    w = np.diag(np.concatenate([np.full(12, 1 / 1.5e-5**2), [1 / 0.3**2, 1 / 0.3**2]]))
    start = u * (1 + np.random.default_rng(4).uniform(-0.002, 0.002, u.shape))
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    assert np.abs(res.u[:, 0] / u[:, 0] - 1).max() < 1e-8


def test_stiffness_sensitivity_matches_central_differences() -> None:
    pre = analyze(PRECALIBRATION)
    inst = Instrument()
    built = structure(JOINT_STIFFNESS, inst, {"axis": "y"})
    s = setup_vector(JOINT_STIFFNESS, resolve_setup(JOINT_STIFFNESS, {"load_N": 200, "L_j": 400}))
    cf = linearize(built, s, inst, pre.source, "closed_form")
    m0 = cf.own.values
    h = np.where(np.arange(m0.size) < 12, 1e-8, 1e-4)
    rows = np.vstack([m0 + np.diag(h), m0 - np.diag(h)])
    b = np.tile(pre.source.values, (rows.shape[0], 1))
    q = evaluate_rows(built.closed_form, rows, b)[0][:, 0]
    fd = (q[: m0.size] - q[m0.size :]) / (2 * h)
    np.testing.assert_allclose(
        cf.jacobian[0, -m0.size :], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max()
    )
    # N and L enter K linearly: dK/dN = K / N
    assert cf.jacobian[0, -2] == pytest.approx(PUMA_JOINT4_STIFFNESS * K_UNIT / 200, rel=1e-3)


def test_the_default_stiffness_is_the_thesis_measurement_of_puma_joint_4() -> None:
    """Issue 16 defect 7: thesis 5.5.2 measured joint 4 at 2.275e5 lb*in/rad below 45 lb*in
    (1 lbf*in = 0.1129848 N*m): 448.6 N*m/deg, not 2450.  At 45 lb*in (load 10.17 N at
    500 mm) the worst case is then 206 % of K, not 1102 %."""
    default = next(v for v in JOINT_STIFFNESS.setup if v.name == "K").default
    assert default == pytest.approx(2.275e5 * 0.1129848 * DEG, rel=1e-4)  # to 0.1 N*m/deg
    assert default == pytest.approx(448.6, abs=0.05)
    pre = analyze(PRECALIBRATION)
    torque = 45 * 0.1129848  # N*m
    for k, share in ((None, 2.06), (2450.0, 11.02)):
        setup = {"load_N": torque / 0.5, "L_j": 500, **({"K": k} if k else {})}
        est = analyze(JOINT_STIFFNESS, setup=setup, inputs=pre.source).estimates[0]
        assert est.worst_case / est.value == pytest.approx(share, abs=0.01)


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_monte_carlo_agrees_with_first_order(estimator: str) -> None:
    """A heavy load keeps the deflection well above its error, where first order holds."""
    pre = analyze(PRECALIBRATION, estimator=estimator)
    a = analyze(
        JOINT_STIFFNESS,
        setup={"load_N": 300, "L_j": 300, "K": 500, "R_d": 1500, "Y_t": 1500},
        lab={"max_torque_Nm": 1000},
        inputs=pre.source,
        estimator=estimator,
        monte_carlo=(25_000, 9),
    )
    assert a.monte_carlo is not None
    assert a.monte_carlo.std_ratio["K"] == pytest.approx(1.0, abs=0.03)


def test_the_design_keeps_the_torque_limit_and_beats_its_start() -> None:
    pre = analyze(PRECALIBRATION)
    res = optimize(
        JOINT_STIFFNESS,
        inputs=pre.source,
        lab={"max_torque_Nm": 80},
        settings=DesignSettings(starts=6),
    )
    assert res.status == "optimal"
    s = res.setup
    torque = s["load_N"] * s["L_j"] * math.cos(math.radians(s["theta_i"])) / 1000
    assert torque <= 80 * (1 + 1e-6)
    assert any(c.name == "max_torque" for c in res.active_constraints)
    assert res.objective_value < 0.2 * res.initial_objective_value
    # A finer instrument buys less than a stronger joint: the torque limit's multiplier
    # says what one more N*m is worth.
    (torque_c,) = [c for c in res.active_constraints if c.name == "max_torque"]
    assert torque_c.multiplier < 0


def test_the_design_is_no_worse_than_a_grid_over_the_same_box() -> None:
    pre = analyze(PRECALIBRATION)
    free = ["load_N", "L_j", "Y_t"]
    bounds = {"load_N": (50, 400), "L_j": (200, 1000), "Y_t": (1500, 3000)}
    res = optimize(
        JOINT_STIFFNESS,
        inputs=pre.source,
        free=free,
        bounds=bounds,
        settings=DesignSettings(starts=6),
    )
    assert res.status == "optimal"
    best = np.inf
    for n_ in np.linspace(50, 400, 8):
        for lj in np.linspace(200, 1000, 8):
            for y in np.linspace(1500, 3000, 6):
                a = analyze(
                    JOINT_STIFFNESS, setup={"load_N": n_, "L_j": lj, "Y_t": y}, inputs=pre.source
                )
                if any("lab constraint" in w for w in a.warnings):
                    continue
                best = min(best, a.estimate("K").worst_case ** 2)
    assert res.objective_value <= best * (1 + 1e-6)
