"""link_compliance (thesis 4.6, eq. 4.6.1): E I of a link from dial-gauge deflections."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, linearize, resolve_setup, setup_vector, structure
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import LINK_COMPLIANCE

DEG = math.pi / 180
EI_UNIT = 1e6  # N*mm^2 per N*m^2
K_UNIT = 1000.0 / DEG  # N*mm/rad per N*m/deg


def _cantilever_by_quadrature(x: float, L: float, P: float, ei: float) -> float:
    """Deflection of the cantilever by integrating the moment equation E I y'' = P (L - s)
    twice numerically (an independent check of eq. 4.6.1's closed integral)."""
    s = np.linspace(0.0, x, 20001)
    slope = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * ((L - s[1:]) + (L - s[:-1])))])
    slope *= P / ei
    return float(np.trapezoid(slope, s))


def test_the_bending_term_is_the_integrated_moment_equation_of_4_6_1() -> None:
    built = structure(LINK_COMPLIANCE, Instrument(), {"gauges": 3, "loads": 1})
    setup = {"L": 900, "x_1": 200, "x_2": 500, "x_3": 900, "P_1": 80, "K": 1e6}
    s = setup_vector(LINK_COMPLIANCE, resolve_setup(LINK_COMPLIANCE, setup))
    m = np.asarray(built.readings(s, np.zeros(0)).full()).ravel()
    ei = s[LINK_COMPLIANCE.setup_names.index("EI")]
    k = s[LINK_COMPLIANCE.setup_names.index("K")]
    for i, x in enumerate((200.0, 500.0, 900.0)):
        turn = 80 * 900 * x / k
        assert m[i] - turn == pytest.approx(_cantilever_by_quadrature(x, 900, 80, ei), rel=1e-7)
    # thesis form, X from the load: Y = (-P X^3/6 + P L^2 X/2 - P L^3/3) / E I, upwards
    X = 900.0 - 200.0
    thesis = (-80 * X**3 / 6 + 80 * 900**2 * X / 2 - 80 * 900**3 / 3) / ei
    assert m[0] - 80 * 900 * 200 / k == pytest.approx(-thesis, rel=1e-12)


@pytest.mark.parametrize(("gauges", "loads"), [(2, 1), (3, 2), (6, 4)])
def test_round_trip_both_estimators(gauges: int, loads: int) -> None:
    opts = {"gauges": gauges, "loads": loads}
    built = structure(LINK_COMPLIANCE, Instrument(), opts)
    rng = np.random.default_rng(gauges * 10 + loads)
    rows = []
    while len(rows) < 200:
        L = rng.uniform(300, 1500)
        x = np.sort(rng.uniform(20, L, gauges))
        if np.diff(x).min(initial=np.inf) < 50:  # the lab's smallest gauge spacing
            continue
        setup = {
            "L": L,
            **{f"x_{i + 1}": x[i] for i in range(gauges)},
            **{f"P_{k + 1}": rng.uniform(5, 500) for k in range(loads)},
            "EI": rng.uniform(1e3, 1e6),
            "K": rng.uniform(50, 1e4),
        }
        s = setup_vector(LINK_COMPLIANCE, resolve_setup(LINK_COMPLIANCE, setup))
        if np.all(np.asarray(built.domain(s, np.zeros(0)).full()) > 0):
            rows.append(np.asarray(built.truth(s, np.zeros(0)).full()).ravel())
    u = np.array(rows)
    b = np.zeros((len(rows), 0))
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0]
    np.testing.assert_allclose(q, u[:, :2], rtol=1e-9)  # exact deflections give E I back
    n_obs = m.shape[1]
    w = np.diag(np.full(n_obs, 1.0))
    start = u * (1 + np.random.default_rng(5).uniform(-0.01, 0.01, u.shape))
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    np.testing.assert_allclose(res.u[:, :2], u[:, :2], rtol=1e-9)


def test_sensitivities_match_central_differences() -> None:
    inst = Instrument()
    built = structure(LINK_COMPLIANCE, inst, {})
    s = setup_vector(LINK_COMPLIANCE, resolve_setup(LINK_COMPLIANCE, {}))
    cf = linearize(built, s, inst, None, "closed_form")
    m0 = cf.own.values
    h = 1e-6 * np.maximum(np.abs(m0), 1e-3)
    rows = np.vstack([m0 + np.diag(h), m0 - np.diag(h)])
    b = np.zeros((rows.shape[0], 0))
    q = evaluate_rows(built.closed_form, rows, b)[0]
    fd = (q[: m0.size] - q[m0.size :]) / (2 * h[:, None])
    np.testing.assert_allclose(cf.jacobian.T, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_the_uncertainty_follows_the_gauges_resolution() -> None:
    others = {"lever_mm": 0.01, "load_N": 0.01}
    coarse = analyze(LINK_COMPLIANCE, instrument=Instrument(dial_gauge_mm=0.01, **others))
    fine = analyze(LINK_COMPLIANCE, instrument=Instrument(dial_gauge_mm=0.001, **others))
    ei_c, ei_f = coarse.estimate("EI"), fine.estimate("EI")
    assert ei_c.value == pytest.approx(LINK_COMPLIANCE.setup_variable("EI").default, rel=1e-9)
    assert ei_f.standard_uncertainty < ei_c.standard_uncertainty
    # the gauges dominate: a tenth of the resolution, close to a tenth of the uncertainty
    assert 0.08 < ei_f.standard_uncertainty / ei_c.standard_uncertainty < 0.2


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_monte_carlo_agrees_with_first_order(estimator: str) -> None:
    """A heavy load and fine gauges keep the bending well above its error (first order)."""
    a = analyze(
        LINK_COMPLIANCE,
        setup={"P_1": 120, "P_2": 100, "EI": 5e4},
        instrument=Instrument(dial_gauge_mm=0.001, lever_mm=0.2, load_N=0.2),
        estimator=estimator,
        monte_carlo=(40_000, 7),
    )
    assert a.monte_carlo is not None
    assert a.monte_carlo.std_ratio["EI"] == pytest.approx(1.0, abs=0.03)


def test_the_study_refuses_what_it_cannot_measure() -> None:
    with pytest.raises(InvalidInput) as err:
        analyze(LINK_COMPLIANCE, options={"gauges": 1})
    assert err.value.field == "gauges"
    with pytest.raises(InvalidInput) as err:
        analyze(LINK_COMPLIANCE, setup={"x_1": 300, "x_2": 300, "x_3": 300})
    assert "gauges_apart" in str(err.value) or "different distances" in str(err.value)


def _grid_best(lab: dict[str, float]) -> float:
    best = math.inf
    for L, x1, x2, p in itertools.product(
        np.linspace(300, 900, 7), np.linspace(50, 850, 9), np.linspace(100, 900, 9), (40, 80, 110)
    ):
        if not (x2 - x1 >= 50 and x2 <= L and p * L / 1000 <= lab["max_torque_Nm"]):
            continue
        a = analyze(
            LINK_COMPLIANCE,
            setup={"L": L, "x_1": x1, "x_2": x2, "P_1": p},
            lab=lab,
            options={"gauges": 2, "loads": 1},
        )
        best = min(best, a.estimate("EI").worst_case ** 2)
    return best


def test_the_optimized_gauge_layout_is_no_worse_than_a_grid() -> None:
    lab = {"max_torque_Nm": 100.0, "link_length_mm": 900.0, "min_gauge_spacing_mm": 50.0}
    res = optimize(
        LINK_COMPLIANCE,
        lab=lab,
        options={"gauges": 2, "loads": 1},
        settings=DesignSettings(starts=8),
    )
    assert res.status == "optimal"
    s = res.setup
    assert s["x_2"] - s["x_1"] >= 50 - 1e-6 and s["x_2"] <= s["L"] + 1e-6
    assert s["P_1"] * s["L"] / 1000 <= 100 * (1 + 1e-6)
    assert res.objective_value <= _grid_best(lab) * (1 + 1e-6)
    # the largest torque the joint takes: its limit is active and worth something
    torque = [c for c in res.active_constraints if c.name == "max_torque_1"]
    assert torque and torque[0].multiplier < 0
